"""Feed time for telemetry that arrives on the wall clock."""

from __future__ import annotations

from collections import deque

__all__ = ["FeedClock"]


class FeedClock:
    """Feed time now, from the last scans and the feed's measured rate (feed s per wall s).

    The brain runs on feed time; telemetry is stamped on the wall clock, so it is mapped
    onto the feed's: the last scan's ``t`` plus the wall time since it arrived, scaled by
    the feed's rate (a simulator at ``--speedup 5`` runs five feed seconds per wall second).

    Parameters
    ----------
    history : int
        Scans the rate is measured over.
    max_extrapolation_s : float
        Wall seconds past the last scan that :meth:`now` extrapolates at most: a stalled
        feed must not make telemetry look newer than anything the trackers have seen.
    """

    def __init__(self, *, history: int = 10, max_extrapolation_s: float = 2.0) -> None:
        if history < 2:
            raise ValueError("history must be >= 2 scans")
        self._hist: deque[tuple[float, float]] = deque(maxlen=history)
        self.max_extrapolation_s = float(max_extrapolation_s)

    def on_scan(self, t: float, wall: float) -> None:
        """A scan of feed time ``t`` arrived at wall instant ``wall``."""
        self._hist.append((t, wall))

    @property
    def rate(self) -> float:
        """Feed seconds per wall second over the last scans (1 until two scans arrived),
        clipped to [0.05, 1000]."""
        if len(self._hist) < 2:
            return 1.0
        (t0, w0), (t1, w1) = self._hist[0], self._hist[-1]
        if w1 - w0 <= 1e-6 or t1 <= t0:
            return 1.0
        return float(min(max((t1 - t0) / (w1 - w0), 0.05), 1000.0))

    def now(self, wall: float) -> float:
        """Feed time at wall-clock instant ``wall`` (before or after the last scan)."""
        if not self._hist:
            return 0.0
        t, w = self._hist[-1]
        return t + min(wall - w, self.max_extrapolation_s) * self.rate
