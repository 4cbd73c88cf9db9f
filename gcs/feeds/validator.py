"""Feed v1 ingest: validate scans (datagrams or ``.jsonl`` lines), count what is refused.

The schema is in ``docs/feed.md``. :class:`FeedValidator` is the one gate every scan goes
through, live or replayed: a bad scan raises nothing, it is refused with a short reason
(``"json"``, ``"version"``, ``"seq-order"``, ...), counted, and the caller keeps running.
Nothing here executes or evaluates input: ``json.loads`` parses it, then each field is
checked by type and range before any number reaches a filter.
"""

from __future__ import annotations

from collections import Counter
from dataclasses import dataclass

import numpy as np

from feedwire import MAX_DATAGRAM, MAX_DETECTIONS, FeedRejected, MacError, decode_header, verify_datagram
from feedwire.wire import is_finite_number
from planner.geodesy import LocalFrame

from ..brain.records import ScanInput

__all__ = ["DecodedScan", "FeedValidator", "decode_scan"]


@dataclass(frozen=True, eq=False)
class DecodedScan:
    """A valid feed v1 scan: its sensor and the brain's input (ENU)."""

    sensor: str
    scan: ScanInput


def decode_scan(data: bytes | str, *, frame: LocalFrame) -> DecodedScan:
    """Validate one feed v1 object and convert its detections to ENU.

    Raises
    ------
    FeedRejected
    """
    obj, sensor, seq, t = decode_header(data, kind="scan")
    fr = obj.get("frame")
    if fr not in ("enu", "wgs84"):
        raise FeedRejected("field-frame", f"frame must be 'enu' or 'wgs84', got {fr!r}")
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


class FeedValidator:
    """The gate of the feed: decodes, checks order per sensor, counts refusals by reason.

    Parameters
    ----------
    frame : LocalFrame
        The mission's origin, for ``wgs84`` scans.
    key : bytes, optional
        Shared feed key: scans without a valid ``mac`` member are refused
        (:mod:`feedwire.mac`).
    """

    def __init__(self, *, frame: LocalFrame, key: bytes | None = None) -> None:
        self.frame = frame
        self._key = key
        self.accepted = 0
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
        """The scan if it is well-formed and newer than the last one of its sensor; else None."""
        try:
            self.authenticate(data.encode("utf-8", errors="surrogatepass") if isinstance(data, str) else data)
            dec = decode_scan(data, frame=self.frame)
            last = self._last.get(dec.sensor)
            if last is not None:
                if dec.scan.seq <= last[0]:
                    raise FeedRejected("seq-order", f"seq {dec.scan.seq} after {last[0]} (duplicate or out of order)")
                if dec.scan.t < last[1]:
                    raise FeedRejected("time-order", f"t {dec.scan.t} before {last[1]}")
        except FeedRejected as exc:
            self.rejected[exc.reason] += 1
            self.last_error = str(exc)
            return None
        self._last[dec.sensor] = (dec.scan.seq, dec.scan.t)
        self.accepted += 1
        return dec.scan
