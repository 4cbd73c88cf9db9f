"""Where an aircraft circles its target: a loiter that keeps clear of the cells.

A fixed-wing on station circles (``NAV_LOITER_UNLIM``). Centred on a target that sits on
or beside an obstacle, the circle crosses blocked cells on every lap. :func:`plan_loiter`
tries circles of a few radii (from the aircraft's smallest) centred on the target and
around it, close enough that the target stays inside the circle, and keeps the one that
crosses the fewest blocked cells (ties: the smallest offset, then the smallest radius).
Where no candidate is clear, the best one is returned with the share of its track over
blocked cells, for the report; nothing is hidden.

Two aircraft on one target at one altitude (spare agents sent to their closest target,
with no altitude layers) would circle the same circle. ``taken`` lists the circles
already given out at that altitude; a candidate is kept only if it is at least
``separation_m`` from each of them everywhere: circles whose centres are farther apart
than both radii plus the separation, or concentric ones whose radii differ by at least
the separation (their aircraft never come closer than that, whatever their phase).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from . import _forward_search as k
from .grid import OccupancyGrid

__all__ = ["LoiterPlan", "circles_separated", "plan_loiter"]

#: Candidate radii, as multiples of the smallest radius.
RADIUS_STEPS = (1.0, 1.25, 1.5, 2.0)
#: Candidate centre offsets from the target, as fractions of the radius (< 1: the target
#: stays inside the circle, within sensor range of the aircraft on every lap).
OFFSET_STEPS = (0.0, 0.3, 0.6)
#: Directions of the offset centres.
N_DIRECTIONS = 8


@dataclass(frozen=True, eq=False)
class LoiterPlan:
    """A loiter circle.

    Parameters
    ----------
    centre : ndarray of shape (2,)
        ENU m.
    radius_m : float
    direction : int
        +1 clockwise (ArduPlane's positive loiter radius), -1 counter-clockwise.
    blocked_fraction : float
        Share of the circle's track over blocked cells, in ``[0, 1]``.
    separated : bool
        Whether the circle keeps ``separation_m`` from every circle in ``taken``.
    """

    centre: np.ndarray
    radius_m: float
    direction: int
    blocked_fraction: float
    separated: bool = True

    @property
    def clear(self) -> bool:
        return self.blocked_fraction == 0.0 and self.separated

    def summary(self) -> str:
        """One line for the log and the report."""
        where = f"loiter r={self.radius_m:.0f} m at ({self.centre[0]:.0f}, {self.centre[1]:.0f})"
        notes = []
        if self.blocked_fraction > 0:
            notes.append(f"{100 * self.blocked_fraction:.0f} % of it over blocked cells")
        if not self.separated:
            notes.append("closer than the separation minimum to another loiter at this altitude")
        return where + (": " + "; ".join(notes) if notes else "")


def circles_separated(c1, r1: float, d1: int, c2, r2: float, d2: int, separation_m: float) -> bool:
    """Whether two aircraft circling ``(c1, r1, d1)`` and ``(c2, r2, d2)`` stay apart.

    Apart circles (centres more than ``r1 + r2 + separation_m`` apart) always are;
    concentric ones are when their radii differ by at least ``separation_m``. Anything
    else may bring the two aircraft together at some phase. ``d1`` and ``d2`` (the
    directions) do not change the answer; they are taken so callers pass whole circles.
    """
    gap = math.hypot(c1[0] - c2[0], c1[1] - c2[1])
    if gap >= r1 + r2 + separation_m:
        return True
    # Two points on concentric circles are never closer than the radii's difference,
    # whichever way and however fast each circle is flown.
    return gap < 1e-6 and abs(r1 - r2) >= separation_m


def _blocked_fraction(grid: OccupancyGrid, centre, radius: float) -> float:
    geom = grid.geometry
    n = max(16, int(math.ceil(2 * math.pi * radius / (geom.cell_m / 5.0))))
    a = np.linspace(0.0, 2 * math.pi, n, endpoint=False)
    pts = np.column_stack([centre[0] + radius * np.sin(a), centre[1] + radius * np.cos(a)])
    uv = np.ascontiguousarray(geom.to_grid_units(pts))
    return float(np.mean(k.points_hit(grid.cells_u8, uv, 0.0, -1, -1)))


def plan_loiter(grid: OccupancyGrid, target_xy, *, min_radius_m: float, direction: int = 1,
                taken=(), separation_m: float = 50.0, max_offset_m: float | None = None) -> LoiterPlan:
    """The loiter over a target that crosses the fewest blocked cells.

    Parameters
    ----------
    grid : OccupancyGrid
    target_xy : array_like of shape (2,)
        ENU m.
    min_radius_m : float, keyword-only
        The smallest circle the aircraft holds (m), > 0.
    direction : int
        +1 clockwise, -1 counter-clockwise.
    taken : iterable of (centre (2,), radius_m, direction)
        Circles already given to other aircraft at this altitude.
    separation_m : float
        The separation minimum (m).
    max_offset_m : float, optional
        Largest distance (m) of the centre from the target: the aircraft flies to the
        centre first, so within the capture radius of the target it counts as arrived.

    Returns
    -------
    LoiterPlan
        The best candidate; ``clear`` says whether it is clear of cells and of ``taken``.
    """
    if not min_radius_m > 0:
        raise ValueError("min_radius_m must be > 0")
    if direction not in (1, -1):
        raise ValueError("direction must be +1 or -1")
    target = np.asarray(target_xy, dtype=float).reshape(2)
    taken = [(np.asarray(c, dtype=float), float(r), int(d)) for c, r, d in taken]
    radii = [min_radius_m * s for s in RADIUS_STEPS]
    # Concentric with what is taken, one separation out: the first place a second
    # aircraft on the same target can circle it.
    radii += [r + separation_m for c, r, d in taken if math.hypot(*(c - target)) < 1e-6]
    best = None
    for offset in OFFSET_STEPS:
        n_dir = 1 if offset == 0.0 else N_DIRECTIONS
        for m in range(n_dir):
            ang = 2 * math.pi * m / n_dir
            for radius in sorted(radii):
                if max_offset_m is not None and offset * radius > max_offset_m:
                    continue
                centre = target + offset * radius * np.array([math.sin(ang), math.cos(ang)])
                sep = all(circles_separated(centre, radius, direction, c, r, d, separation_m) for c, r, d in taken)
                frac = _blocked_fraction(grid, centre, radius)
                key = (not sep, frac, offset, radius)
                if best is None or key < best[0]:
                    best = (key, LoiterPlan(centre, float(radius), direction, frac, sep))
                if sep and frac == 0.0 and offset == 0.0:
                    return best[1]
    return best[1]
