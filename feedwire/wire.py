"""Feed v1 on the wire: limits, the checks every object shares, the scan and obstacle encodings.

One scan is one UTF-8 JSON object::

    {"type": "scan", "v": 1, "sensor": "central-1", "seq": 17, "t": 17.0,
     "frame": "enu", "detections": [[512.3, -88.1], [1204.9, 330.0]]}

over UDP one per datagram, in a ``.jsonl`` recording one per line (``docs/feed.md``). An
obstacle that appeared during the mission is one ``obstacle`` object of the same sensor,
in the same ``seq`` sequence as its scans::

    {"type": "obstacle", "v": 1, "sensor": "central-1", "seq": 18, "t": 30.0,
     "frame": "enu", "id": "o1", "rect": [900.0, 300.0, 1000.0, 500.0]}
"""

from __future__ import annotations

import json
import math

import numpy as np

from .mac import MAC_TAIL_LEN, sign_datagram

__all__ = ["MAX_DATAGRAM", "MAX_DETECTIONS", "MAX_ID_LEN", "FeedRejected", "check_rect", "decode_header",
           "encode_obstacle", "encode_scan", "is_finite_number"]

#: The largest feed datagram, octets: the IPv4 UDP payload limit (65535 - 8 - 20). A
#: receiver reads one octet more to tell an oversize record (from a file) from a full one.
MAX_DATAGRAM = 65507
#: Most detections (or plots) one scan may carry; more is refused as ``too-many-detections``.
MAX_DETECTIONS = 5000
#: Longest ``sensor`` name and obstacle ``id`` (characters).
MAX_ID_LEN = 64


class FeedRejected(ValueError):
    """A scan was refused; ``reason`` is a short, countable code (``docs/feed.md``)."""

    def __init__(self, reason: str, detail: str) -> None:
        self.reason = reason
        super().__init__(f"{reason}: {detail}")


def is_finite_number(v) -> bool:
    """A JSON number (not a bool) that is finite."""
    return isinstance(v, (int, float)) and not isinstance(v, bool) and math.isfinite(v)


def decode_header(data: bytes | str, *, kind: str | tuple[str, ...]) -> tuple[dict, str, int, float]:
    """The checks every feed object shares: size, JSON, ``type`` (``kind``), ``v == 1``,
    ``sensor``, ``seq`` and ``t``.

    Parameters
    ----------
    data : bytes or str
        One datagram or one recorded line.
    kind : str or tuple of str
        The expected ``type`` (``"scan"``, ``"polar-scan"``, ``"obstacle"``), or the types
        accepted (the caller then reads ``obj["type"]``).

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
    kinds = (kind,) if isinstance(kind, str) else tuple(kind)
    typ = obj.get("type")
    if not isinstance(typ, str) or typ not in kinds:
        raise FeedRejected("type", f"type is {typ!r}, not {' or '.join(map(repr, kinds))}")
    if obj.get("v") != 1 or isinstance(obj.get("v"), bool):
        raise FeedRejected("version", f"v is {obj.get('v')!r}; this ground station reads {typ} v1")
    sensor = obj.get("sensor")
    if not isinstance(sensor, str) or not 0 < len(sensor) <= MAX_ID_LEN:
        raise FeedRejected("field-sensor", f"sensor must be a string of 1-{MAX_ID_LEN} characters")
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


def check_rect(rect, *, frame: str = "enu") -> tuple[float, float, float, float]:
    """An obstacle's ``rect`` as the wire carries it, checked: four finite numbers
    ``[x0, y0, x1, y1]`` (``enu``, metres) or ``[lat0, lon0, lat1, lon1]`` (``wgs84``,
    degrees: the south-west and north-east corners) with ``x0 < x1`` and ``y0 < y1``.

    Raises
    ------
    FeedRejected
        ``field-rect``.
    """
    if not (isinstance(rect, (list, tuple)) and len(rect) == 4 and all(is_finite_number(v) for v in rect)):
        raise FeedRejected("field-rect", f"rect must be an array of 4 finite numbers, got {str(rect)[:60]}")
    a, b, c, d = (float(v) for v in rect)
    if frame == "wgs84":
        if not (-90.0 <= a < c <= 90.0 and -180.0 <= b < d <= 180.0):
            raise FeedRejected("field-rect", "a wgs84 rect is [lat0, lon0, lat1, lon1] (south-west, north-east "
                                             f"corners, degrees) with lat0 < lat1 and lon0 < lon1, got {[a, b, c, d]}")
    elif not (a < c and b < d):
        raise FeedRejected("field-rect", f"rect must be [x0, y0, x1, y1] with x0 < x1 and y0 < y1, got {[a, b, c, d]}")
    return a, b, c, d


def encode_obstacle(*, sensor: str, seq: int, t: float, rect, id: str = "", frame: str = "enu",
                    key: bytes | None = None) -> bytes:
    """Feed v1 JSON (UTF-8, no newline) of one obstacle report.

    The rect's numbers are written exactly (shortest round-trip form, not rounded), so the
    receiver blocks exactly the cells the sender meant, even on cell edges.

    Parameters
    ----------
    sensor : str
    seq : int
        The next ``seq`` of ``sensor``: scans and obstacle reports share one sequence.
    t : float
        When the obstacle appeared (s, the sensor's clock).
    rect : sequence of 4 numbers
        ``[x0, y0, x1, y1]`` ENU metres (``frame="enu"``) or ``[lat0, lon0, lat1, lon1]``
        degrees (``frame="wgs84"``), ``x0 < x1``, ``y0 < y1``.
    id : str
        The sensor's name for the obstacle (1-64 characters); ``""`` leaves the member out.
    frame : {"enu", "wgs84"}
    key : bytes, optional
        Shared feed key: the object ends with a ``mac`` member (:mod:`feedwire.mac`).

    Raises
    ------
    ValueError
        A rect, frame or id the receiver would refuse.
    """
    if frame not in ("enu", "wgs84"):
        raise ValueError(f"frame must be 'enu' or 'wgs84', got {frame!r}")
    if not isinstance(id, str) or len(id) > MAX_ID_LEN:
        raise ValueError(f"id must be a string of at most {MAX_ID_LEN} characters")
    try:
        r = check_rect([float(v) for v in rect], frame=frame)
    except FeedRejected as exc:
        raise ValueError(str(exc)) from None
    obj = {"type": "obstacle", "v": 1, "sensor": sensor, "seq": int(seq), "t": round(float(t), 6), "frame": frame}
    if id:
        obj["id"] = id
    obj["rect"] = list(r)
    data = json.dumps(obj, separators=(",", ":")).encode("utf-8")
    return sign_datagram(data, key) if key is not None else data
