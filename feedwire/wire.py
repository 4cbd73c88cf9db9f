"""Feed v1 on the wire: limits, the checks every scan object shares, and the scan encoding.

One scan is one UTF-8 JSON object::

    {"type": "scan", "v": 1, "sensor": "central-1", "seq": 17, "t": 17.0,
     "frame": "enu", "detections": [[512.3, -88.1], [1204.9, 330.0]]}

over UDP one per datagram, in a ``.jsonl`` recording one per line (``docs/feed.md``).
"""

from __future__ import annotations

import json
import math

import numpy as np

from .mac import MAC_TAIL_LEN, sign_datagram

__all__ = ["MAX_DATAGRAM", "MAX_DETECTIONS", "FeedRejected", "decode_header", "encode_scan", "is_finite_number"]

#: The largest feed datagram, octets: the IPv4 UDP payload limit (65535 - 8 - 20). A
#: receiver reads one octet more to tell an oversize record (from a file) from a full one.
MAX_DATAGRAM = 65507
#: Most detections (or plots) one scan may carry; more is refused as ``too-many-detections``.
MAX_DETECTIONS = 5000


class FeedRejected(ValueError):
    """A scan was refused; ``reason`` is a short, countable code (``docs/feed.md``)."""

    def __init__(self, reason: str, detail: str) -> None:
        self.reason = reason
        super().__init__(f"{reason}: {detail}")


def is_finite_number(v) -> bool:
    """A JSON number (not a bool) that is finite."""
    return isinstance(v, (int, float)) and not isinstance(v, bool) and math.isfinite(v)


def decode_header(data: bytes | str, *, kind: str) -> tuple[dict, str, int, float]:
    """The checks every scan object shares: size, JSON, ``type == kind``, ``v == 1``,
    ``sensor``, ``seq`` and ``t``.

    Parameters
    ----------
    data : bytes or str
        One datagram or one recorded line.
    kind : str
        The expected ``type`` (``"scan"``, ``"polar-scan"``).

    Returns
    -------
    (dict, str, int, float)
        The object, its sensor, seq and t.

    Raises
    ------
    FeedRejected
    """
    if isinstance(data, str):
        data = data.encode("utf-8", errors="surrogatepass")
    if len(data) > MAX_DATAGRAM:
        raise FeedRejected("oversize", f"{len(data)} bytes > {MAX_DATAGRAM}")
    try:
        obj = json.loads(data.decode("utf-8"))
    except UnicodeDecodeError as exc:
        raise FeedRejected("utf8", str(exc)) from None
    except (ValueError, RecursionError) as exc:
        raise FeedRejected("json", str(exc)[:120]) from None
    if not isinstance(obj, dict):
        raise FeedRejected("not-object", f"top level is {type(obj).__name__}")
    if obj.get("type") != kind:
        raise FeedRejected("type", f"type is {obj.get('type')!r}, not {kind!r}")
    if obj.get("v") != 1 or isinstance(obj.get("v"), bool):
        raise FeedRejected("version", f"v is {obj.get('v')!r}; this ground station reads {kind} v1")
    sensor = obj.get("sensor")
    if not isinstance(sensor, str) or not 0 < len(sensor) <= 64:
        raise FeedRejected("field-sensor", "sensor must be a string of 1-64 characters")
    seq = obj.get("seq")
    if isinstance(seq, bool) or not isinstance(seq, int) or not 0 <= seq < 2**63:
        raise FeedRejected("field-seq", f"seq must be a non-negative integer, got {seq!r}")
    t = obj.get("t")
    if not is_finite_number(t):
        raise FeedRejected("field-t", f"t must be a finite number, got {t!r}")
    return obj, sensor, seq, float(t)


def encode_scan(*, sensor: str, seq: int, t: float, detections, key: bytes | None = None) -> tuple[bytes, int]:
    """Feed v1 JSON (UTF-8, no newline) of one scan in the mission's ENU frame.

    Coordinates are rounded to millimetres. A scan that would not fit in
    :data:`MAX_DATAGRAM` octets (with its ``mac`` member, when signed) is cut to the
    detections that fit: a datagram over the limit would be dropped whole.

    Parameters
    ----------
    sensor : str
    seq : int
    t : float
        Scan time (s).
    detections : array_like of shape (K, 2)
        ENU metres.
    key : bytes, optional
        Shared feed key: the object ends with a ``mac`` member (:mod:`feedwire.mac`).

    Returns
    -------
    (bytes, int)
        The datagram, and how many detections it carries (``< K`` when cut).
    """
    limit = MAX_DATAGRAM - (MAC_TAIL_LEN if key is not None else 0)
    dets = np.round(np.asarray(detections, dtype=float).reshape(-1, 2), 3).tolist()
    obj = {"type": "scan", "v": 1, "sensor": sensor, "seq": int(seq), "t": round(float(t), 6),
           "frame": "enu", "detections": dets}
    data = json.dumps(obj, separators=(",", ":")).encode("utf-8")
    while len(data) > limit and obj["detections"]:
        keep = max(0, int(len(obj["detections"]) * limit / len(data)) - 1)
        obj["detections"] = obj["detections"][:keep]
        data = json.dumps(obj, separators=(",", ":")).encode("utf-8")
    if key is not None:
        data = sign_datagram(data, key)
    return data, len(obj["detections"])
