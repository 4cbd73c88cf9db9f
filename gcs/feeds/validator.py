"""Feed v1 ingest: validate scans and obstacle reports (datagrams or ``.jsonl`` lines), count what is refused.

The schema is in ``docs/feed.md``. :class:`FeedValidator` is the one gate every scan and
``obstacle`` message goes through, live or replayed: a bad one raises nothing, it is
refused with a short reason (``"json"``, ``"version"``, ``"seq-order"``, ``"field-rect"``,
...), counted, and the caller keeps running. Nothing here executes or evaluates input:
``json.loads`` parses it, then each field is checked by type and range before any number
reaches a filter or the grid.
"""

from __future__ import annotations

from collections import Counter
from dataclasses import dataclass

import numpy as np

from feedwire import (
    MAX_DATAGRAM,
    MAX_DETECTIONS,
    MAX_ID_LEN,
    FeedRejected,
    MacError,
    check_rect,
    decode_header,
    verify_datagram,
)
from feedwire.wire import is_finite_number
from planner.geodesy import LocalFrame

from ..brain.records import ObstacleReport, ScanInput

__all__ = ["DecodedObstacle", "DecodedScan", "FeedValidator", "decode_message", "decode_obstacle", "decode_scan"]


@dataclass(frozen=True, eq=False)
class DecodedScan:
    """A valid feed v1 scan: its sensor and the brain's input (ENU)."""

    sensor: str
    scan: ScanInput

    @property
    def seq(self) -> int:
        return self.scan.seq

    @property
    def t(self) -> float:
        return self.scan.t


@dataclass(frozen=True, eq=False)
class DecodedObstacle:
    """A valid feed v1 ``obstacle`` message: its sensor, seq and the report (ENU)."""

    sensor: str
    seq: int
    obstacle: ObstacleReport

    @property
    def t(self) -> float:
        return self.obstacle.t


def decode_scan(data: bytes | str, *, frame: LocalFrame) -> DecodedScan:
    """Validate one feed v1 scan and convert its detections to ENU.

    Raises
    ------
    FeedRejected
    """
    obj, sensor, seq, t = decode_header(data, kind="scan")
    return _scan(obj, sensor, seq, t, frame)


def decode_obstacle(data: bytes | str, *, frame: LocalFrame) -> DecodedObstacle:
    """Validate one feed v1 ``obstacle`` message and convert its rect to ENU.

    A ``wgs84`` rect ``[lat0, lon0, lat1, lon1]`` (south-west and north-east corners) becomes
    the ENU bounding box of its four corners, converted as ``wgs84`` detections are.

    Raises
    ------
    FeedRejected
    """
    obj, sensor, seq, t = decode_header(data, kind="obstacle")
    return _obstacle(obj, sensor, seq, t, frame)


def decode_message(data: bytes | str, *, frame: LocalFrame) -> DecodedScan | DecodedObstacle:
    """Validate one feed v1 object of either type (``scan`` or ``obstacle``).

    Raises
    ------
    FeedRejected
    """
    obj, sensor, seq, t = decode_header(data, kind=("scan", "obstacle"))
    if obj["type"] == "obstacle":
        return _obstacle(obj, sensor, seq, t, frame)
    return _scan(obj, sensor, seq, t, frame)


def _frame(obj: dict) -> str:
    fr = obj.get("frame")
    if fr not in ("enu", "wgs84"):
        raise FeedRejected("field-frame", f"frame must be 'enu' or 'wgs84', got {fr!r}")
    return fr


def _scan(obj: dict, sensor: str, seq: int, t: float, frame: LocalFrame) -> DecodedScan:
    fr = _frame(obj)
    dets = obj.get("detections")
    if not isinstance(dets, list):
        raise FeedRejected("field-detections", "detections must be an array")
    if len(dets) > MAX_DETECTIONS:
        raise FeedRejected("too-many-detections", f"{len(dets)} > {MAX_DETECTIONS}")
    for d in dets:
        if not (isinstance(d, list) and len(d) == 2 and is_finite_number(d[0]) and is_finite_number(d[1])):
            raise FeedRejected("detection", f"each detection must be [a, b] with finite numbers, got {str(d)[:40]}")
    arr = np.array(dets, dtype=float).reshape(-1, 2)
    if fr == "wgs84":
        if len(arr) and (np.any(np.abs(arr[:, 0]) > 90) or np.any(np.abs(arr[:, 1]) > 180)):
            raise FeedRejected("detection", "wgs84 detections must be [lat_deg, lon_deg]")
        arr = frame.latlon_to_xy(arr) if len(arr) else arr
    return DecodedScan(sensor, ScanInput(float(t), int(seq), arr))


def _obstacle(obj: dict, sensor: str, seq: int, t: float, frame: LocalFrame) -> DecodedObstacle:
    fr = _frame(obj)
    name = obj.get("id", "")
    if "id" in obj and not (isinstance(name, str) and 0 < len(name) <= MAX_ID_LEN):
        raise FeedRejected("field-id", f"id must be a string of 1-{MAX_ID_LEN} characters, got {str(name)[:40]!r}")
    rect = np.array(check_rect(obj.get("rect"), frame=fr), dtype=float)
    if fr == "wgs84":
        lat0, lon0, lat1, lon1 = rect
        xy = frame.latlon_to_xy(np.array([[lat0, lon0], [lat0, lon1], [lat1, lon0], [lat1, lon1]]))
        rect = np.concatenate([xy.min(axis=0), xy.max(axis=0)])
        if not (np.all(np.isfinite(rect)) and rect[0] < rect[2] and rect[1] < rect[3]):
            raise FeedRejected("field-rect", "the wgs84 rect has no area in the mission frame")
    return DecodedObstacle(sensor, int(seq), ObstacleReport(float(t), rect, source="feed", name=name))


class FeedValidator:
    """The gate of the feed: decodes, checks order per sensor, counts refusals by reason.

    Scans and ``obstacle`` messages of one sensor share its order rule: ``seq`` increases
    and ``t`` does not decrease across both.

    Parameters
    ----------
    frame : LocalFrame
        The mission's origin, for ``wgs84`` scans and obstacle rects.
    key : bytes, optional
        Shared feed key: scans without a valid ``mac`` member are refused
        (:mod:`feedwire.mac`).
    """

    def __init__(self, *, frame: LocalFrame, key: bytes | None = None) -> None:
        self.frame = frame
        self._key = key
        self.accepted = 0          # scans
        self.obstacles = 0         # obstacle reports
        self.rejected: Counter[str] = Counter()
        self._last: dict[str, tuple[int, float]] = {}
        self.last_error: str | None = None

    def authenticate(self, raw: bytes) -> None:
        """Raise :class:`FeedRejected` unless ``raw`` carries a valid ``mac`` (no-op without a key).

        For other objects carried by the same feed (``gcs.feeds`` polar-scan lines), so a
        keyed feed refuses them unsigned too.
        """
        if self._key is None:
            return
        if len(raw) > MAX_DATAGRAM:
            raise FeedRejected("oversize", f"{len(raw)} bytes > {MAX_DATAGRAM}")
        try:
            verify_datagram(raw, self._key)
        except MacError as exc:
            raise FeedRejected(exc.reason, str(exc)) from None

    def accept(self, data: bytes | str) -> ScanInput | None:
        """The scan if it is well-formed and newer than the last one of its sensor; else None.

        Scans only: an ``obstacle`` message is refused here as ``type`` (read both with
        :meth:`accept_item`)."""
        return self._accept(data, decode_scan)

    def accept_item(self, data: bytes | str) -> ScanInput | ObstacleReport | None:
        """The scan or obstacle report if it is well-formed and newer than the last object of
        its sensor; else None (refused, counted)."""
        return self._accept(data, decode_message)

    def _accept(self, data, decode):
        try:
            self.authenticate(data.encode("utf-8", errors="surrogatepass") if isinstance(data, str) else data)
            dec = decode(data, frame=self.frame)
            last = self._last.get(dec.sensor)
            if last is not None:
                if dec.seq <= last[0]:
                    raise FeedRejected("seq-order", f"seq {dec.seq} after {last[0]} (duplicate or out of order)")
                if dec.t < last[1]:
                    raise FeedRejected("time-order", f"t {dec.t} before {last[1]}")
        except FeedRejected as exc:
            self.rejected[exc.reason] += 1
            self.last_error = str(exc)
            return None
        self._last[dec.sensor] = (dec.seq, dec.t)
        if isinstance(dec, DecodedObstacle):
            self.obstacles += 1
            return dec.obstacle
        self.accepted += 1
        return dec.scan
