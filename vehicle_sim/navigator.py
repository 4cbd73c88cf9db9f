"""Route following for N aircraft: the active point, switching, loiter at the end.

A route is a tuple of :class:`NavPoint` (the navigation items of a mission, in ENU, each
with the MAVLink ``seq`` it came from). Per aircraft the navigator is in one of three
states:

``ROUTE``
    Fly at the active point; within its acceptance radius the point is *reached*
    (reported with its ``seq``) and the next one becomes active. A ``loiter`` point
    (``NAV_LOITER_UNLIM``) is reached the same way and then circled forever.
``LOITER``
    Circle a centre (after the last point, in LOITER mode, at the end of RTL, or with no
    mission: the start point).
``HOLD``
    Keep the current heading (MANUAL mode).

The distance checks are one array operation for all aircraft; only the (rare) switches
run per aircraft.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from .guidance import DEFAULT_LOITER_RADIUS_M, loiter_heading, waypoint_heading

__all__ = ["HOLD", "LOITER", "NavPoint", "Navigator", "ROUTE", "Reached"]

ROUTE, LOITER, HOLD = 0, 1, 2


@dataclass(frozen=True)
class NavPoint:
    """One navigation point.

    Parameters
    ----------
    x, y : float
        ENU position (m).
    seq : int
        Mission item sequence number it came from (``-1``: not a mission item, never
        reported as reached).
    acceptance_m : float
        Reached within this distance (m), > 0.
    loiter : bool
        Circle here once reached (``NAV_LOITER_UNLIM``) instead of moving on.
    loiter_radius_m : float
        Radius of that circle, and of the loiter after the last point (m), > 0.
    direction : int
        ``+1`` clockwise, ``-1`` counter-clockwise.
    alt_m : float, optional
        Altitude to fly toward this point and while circling it (m above the origin);
        None keeps the altitude commanded before.
    """

    x: float
    y: float
    seq: int = -1
    acceptance_m: float = 50.0
    loiter: bool = False
    loiter_radius_m: float = DEFAULT_LOITER_RADIUS_M
    direction: int = 1
    alt_m: float | None = None

    def __post_init__(self) -> None:
        if not (math.isfinite(self.x) and math.isfinite(self.y)):
            raise ValueError("NavPoint position must be finite")
        if self.alt_m is not None and not math.isfinite(self.alt_m):
            raise ValueError("alt_m must be finite")
        if not self.acceptance_m > 0:
            raise ValueError("acceptance_m must be > 0")
        if not self.loiter_radius_m > 0:
            raise ValueError("loiter_radius_m must be > 0")
        if self.direction not in (1, -1):
            raise ValueError("direction must be +1 or -1")


@dataclass(frozen=True)
class Reached:
    """Aircraft ``agent`` reached mission item ``seq`` at simulated time ``t`` (s)."""

    agent: int
    seq: int
    t: float


class Navigator:
    """Guidance state of N aircraft.

    Parameters
    ----------
    start_xy : ndarray (N, 2)
        Launch points (ENU m); each aircraft starts circling its own.
    """

    def __init__(self, start_xy: np.ndarray) -> None:
        start_xy = np.asarray(start_xy, dtype=float).reshape(-1, 2)
        n = start_xy.shape[0]
        self.mode = np.full(n, LOITER, dtype=np.int8)
        self.point = start_xy.copy()          # active point (ROUTE) or circle centre (LOITER)
        self.accept = np.full(n, 50.0)
        self.radius = np.full(n, DEFAULT_LOITER_RADIUS_M)
        self.direction = np.ones(n)
        self.hold_heading = np.zeros(n)
        self.routes: list[tuple[NavPoint, ...]] = [() for _ in range(n)]
        self.index = np.zeros(n, dtype=np.int64)  # active index into routes[i]
        self.alt_cmd = np.full(n, np.nan)         # commanded altitude; NaN: none yet
        self.complete = np.zeros(n, dtype=bool)   # the route's last point was reached

    @property
    def n(self) -> int:
        return self.point.shape[0]

    # -- commands ------------------------------------------------------------------------
    def set_route(self, i: int, route: tuple[NavPoint, ...], *, index: int = 0) -> None:
        """Fly ``route`` from ``route[index]`` (the index is clamped into the route).

        An empty route loiters where the aircraft's current circle centre or point is.
        """
        route = tuple(route)
        self.routes[i] = route
        if not route:
            self.complete[i] = True
            self._loiter_at(i, self.point[i], self.radius[i], int(self.direction[i]))
            return
        index = min(max(int(index), 0), len(route) - 1)
        self.index[i] = index
        self.complete[i] = False
        self._activate(i)

    def loiter(self, i: int, centre, *, radius_m: float = DEFAULT_LOITER_RADIUS_M, direction: int = 1) -> None:
        """Circle ``centre`` (ENU m)."""
        self._loiter_at(i, centre, radius_m, direction)

    def hold(self, i: int, heading: float) -> None:
        """Keep flying ``heading`` (rad)."""
        self.mode[i] = HOLD
        self.hold_heading[i] = heading

    def current_seq(self, i: int) -> int:
        """``seq`` of the active route point of aircraft ``i`` (-1 without a route)."""
        route = self.routes[i]
        if not route:
            return -1
        return route[int(self.index[i])].seq

    # -- stepping ------------------------------------------------------------------------
    def update(self, xy: np.ndarray, t: float, *, active: np.ndarray | None = None) -> list[Reached]:
        """Switch points for the aircraft inside their acceptance radius.

        Parameters
        ----------
        xy : ndarray (N, 2)
            Current positions (ENU m).
        t : float
            Simulated time (s), stamped on the events.
        active : ndarray of bool (N,), optional
            Aircraft to consider (dead ones are skipped).

        Returns
        -------
        list of Reached
            In the order they happened (by aircraft index within one step).
        """
        d = xy - self.point
        inside = (self.mode == ROUTE) & (d[:, 0] * d[:, 0] + d[:, 1] * d[:, 1] <= self.accept * self.accept)
        if active is not None:
            inside &= active
        if not inside.any():
            return []
        events = []
        for i in np.flatnonzero(inside):
            i = int(i)
            p = self.routes[i][int(self.index[i])]
            if p.seq >= 0:
                events.append(Reached(agent=i, seq=p.seq, t=t))
            if p.loiter:
                self.complete[i] = self.index[i] == len(self.routes[i]) - 1
                self._loiter_at(i, (p.x, p.y), p.loiter_radius_m, p.direction)
            elif self.index[i] + 1 < len(self.routes[i]):
                self.index[i] += 1
                self._activate(i)
            else:
                # A fixed-wing cannot stop: after the last point it circles it.
                self.complete[i] = True
                self._loiter_at(i, (p.x, p.y), p.loiter_radius_m, p.direction)
        return events

    def headings(self, xy: np.ndarray, speed: np.ndarray, current_heading: np.ndarray, *, lag_s: float) -> np.ndarray:
        """Heading commands (N,) (rad, cw from north) for the current modes."""
        out = waypoint_heading(xy, self.point)
        loit = self.mode == LOITER
        if loit.any():
            out = np.where(loit, loiter_heading(xy, self.point, self.radius, self.direction,
                                                speed=speed, lag_s=lag_s), out)
        hold = self.mode == HOLD
        if hold.any():
            out = np.where(hold, self.hold_heading, out)
        return out

    # -- internals -----------------------------------------------------------------------
    def _activate(self, i: int) -> None:
        p = self.routes[i][int(self.index[i])]
        if p.alt_m is not None:
            self.alt_cmd[i] = p.alt_m
        self.mode[i] = ROUTE
        self.point[i] = (p.x, p.y)
        self.accept[i] = p.acceptance_m
        self.radius[i] = p.loiter_radius_m
        self.direction[i] = p.direction

    def _loiter_at(self, i: int, centre, radius_m: float, direction: int) -> None:
        self.mode[i] = LOITER
        self.point[i] = np.asarray(centre, dtype=float)
        self.radius[i] = float(radius_m)
        self.direction[i] = float(direction)
