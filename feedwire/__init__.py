"""The measurement feed's wire format (feed v1), owned in one place.

The sender (``vehicle_sim``'s sensor, or any third-party sensor) and the receiver (the
ground station's ``gcs.feeds``) both import this package, as both ends of MAVLink signing
import :mod:`mavsign`: the datagram limit, the header checks, the scan encoding and the
shared-key MAC are defined here and nowhere else. The format is described in
``docs/feed.md``.

Modules
-------
wire
    Limits (:data:`MAX_DATAGRAM`, :data:`MAX_DETECTIONS`), :class:`FeedRejected`,
    :func:`decode_header` (the checks every feed object shares), :func:`encode_scan`, and
    for obstacle reports :func:`encode_obstacle` and :func:`check_rect`.
mac
    The optional ``mac`` member: :func:`sign_datagram`, :func:`verify_datagram`.
"""

from .mac import MAC_TAIL_LEN, MacError, sign_datagram, verify_datagram
from .wire import (
    MAX_DATAGRAM,
    MAX_DETECTIONS,
    MAX_ID_LEN,
    FeedRejected,
    check_rect,
    decode_header,
    encode_obstacle,
    encode_scan,
)

__all__ = [
    "MAC_TAIL_LEN",
    "MAX_DATAGRAM",
    "MAX_DETECTIONS",
    "MAX_ID_LEN",
    "FeedRejected",
    "MacError",
    "check_rect",
    "decode_header",
    "encode_obstacle",
    "encode_scan",
    "sign_datagram",
    "verify_datagram",
]
