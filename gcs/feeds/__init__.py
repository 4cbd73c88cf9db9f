"""Everything about how scans reach the ground station.

Sources hand out raw datagrams (:class:`UdpFeed`, :class:`JsonlReplay`); adapters turn
them into validated scans. The wire format itself is :mod:`feedwire`'s.

:class:`FeedAdapter` is the interface (bytes in, validated scans out, refusals counted by
reason); :class:`JsonFeedAdapter` reads feed v1 JSON (and recorded ``polar-scan`` lines),
:class:`AsterixFeedAdapter` a radar's ASTERIX CAT034/CAT048 stream (``docs/asterix.md``).
"""

from .base import FeedAdapter, FeedObstacle, FeedScan
from .factory import FEED_FORMATS, make_adapter, recorded_chunks, recording_kind
from .json_feed import JsonFeedAdapter
from .polar_record import decode_polar_record, encode_polar_record
from .sources import JsonlReplay, UdpFeed
from .validator import DecodedScan, FeedValidator, decode_scan


def __getattr__(name: str):
    # The ASTERIX adapter loads libasterix's generated editions, seconds of start-up that a
    # JSON feed (most runs) never needs: it is imported on first use.
    if name in ("AsterixFeedAdapter", "AsterixOptions"):
        from . import asterix

        return getattr(asterix, name)
    raise AttributeError(f"module {__name__!r} has no attribute {name!r}")

__all__ = [
    "FeedObstacle",
           "FEED_FORMATS",
           "AsterixFeedAdapter",
           "AsterixOptions",
           "FeedAdapter",
           "DecodedScan",
           "FeedScan",
           "FeedValidator",
           "JsonFeedAdapter",
           "JsonlReplay",
           "UdpFeed",
           "decode_polar_record",
           "decode_scan",
           "encode_polar_record",
           "make_adapter",
           "recorded_chunks",
           "recording_kind",
]
