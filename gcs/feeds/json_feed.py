"""The JSON feed behind the adapter interface: feed v1 scans and obstacle reports, and
recorded ``polar-scan`` lines.

Feed v1 objects (``scan`` and ``obstacle``) go through :class:`gcs.feeds.FeedValidator`
unchanged (same checks, same reasons, same counts); an obstacle report comes out as a
:class:`gcs.feeds.FeedObstacle` among the scans, in arrival order. Lines of
``type = "polar-scan"`` (what a run records for radar plots,
:mod:`gcs.feeds.polar_record`) are validated here with the same order rule per sensor
(``seq`` increasing, ``t`` not decreasing), so a recorded ASTERIX run replays through the
same adapter as a JSON one; with a feed key they need a valid ``mac`` too.
"""

from __future__ import annotations

from collections import Counter

from feedwire import FeedRejected

from ..brain.records import ObstacleReport
from .base import FeedAdapter, FeedObstacle, FeedScan
from .polar_record import decode_polar_record
from .validator import FeedValidator

__all__ = ["JsonFeedAdapter"]

_POLAR_TAG = b'"polar-scan"'


class JsonFeedAdapter(FeedAdapter):
    """Feed v1 datagrams (and ``polar-scan`` records) to scans and obstacle reports.

    ``accepted`` counts scans only; ``obstacles`` the obstacle reports handed out.

    Parameters
    ----------
    validator : FeedValidator
        The feed v1 gate (it holds the mission frame, and any feed key).
    """

    def __init__(self, validator: FeedValidator) -> None:
        self.validator = validator
        self._polar_accepted = 0
        self._polar_rejected: Counter[str] = Counter()
        self._last: dict[str, tuple[int, float]] = {}
        self._polar_error: str | None = None
        self._error_from_polar = False

    @property
    def accepted(self) -> int:
        return self.validator.accepted + self._polar_accepted

    @property
    def obstacles(self) -> int:
        """Obstacle reports handed out so far."""
        return self.validator.obstacles

    @property
    def rejected(self) -> Counter:
        return self.validator.rejected + self._polar_rejected

    @property
    def last_error(self) -> str | None:
        return self._polar_error if self._error_from_polar else self.validator.last_error

    def status(self) -> dict:
        return {**super().status(), "obstacles_accepted": self.obstacles}

    def accept(self, data: bytes | str) -> list[FeedScan | FeedObstacle]:
        """A :class:`FeedScan` for a scan, a :class:`FeedObstacle` for an ``obstacle``
        message (its record the datagram line), nothing for a refusal."""
        raw = data.encode("utf-8", errors="surrogatepass") if isinstance(data, str) else bytes(data)
        if _POLAR_TAG in raw:
            return self._accept_polar(raw)
        self._error_from_polar = False
        item = self.validator.accept_item(raw)
        if item is None:
            return []
        if isinstance(item, ObstacleReport):
            return [FeedObstacle(item, raw.rstrip(b"\n"))]
        return [FeedScan(item, raw.rstrip(b"\n"))]

    def _accept_polar(self, raw: bytes) -> list[FeedScan]:
        try:
            # A keyed feed takes nothing unsigned, polar-scan lines included.
            self.validator.authenticate(raw)
            sensor, scan = decode_polar_record(raw)
            last = self._last.get(sensor)
            if last is not None:
                if scan.seq <= last[0]:
                    raise FeedRejected("seq-order", f"seq {scan.seq} after {last[0]} (duplicate or out of order)")
                if scan.t < last[1]:
                    raise FeedRejected("time-order", f"t {scan.t} before {last[1]}")
        except FeedRejected as exc:
            self._polar_rejected[exc.reason] += 1
            self._polar_error = str(exc)
            self._error_from_polar = True
            return []
        self._last[sensor] = (scan.seq, scan.t)
        self._polar_accepted += 1
        return [FeedScan(scan, raw.rstrip(b"\n"))]
