"""Where an agent waits short of its target: a point on its path, and a loiter clear of cells.

Under ``[planner] priority_order = "strict"`` an agent sent to a target less important than
one not yet reached circles short of its own target until it is released. The point is
``short_m`` of path before the target on the agent's planned path (so the wait costs no
detour: the agent goes on along the same path), or, when the path is shorter than that
(a target coming toward its agent), as far back beyond the path's start along its first
leg. :func:`hold_point` tries points from there on back, a few steps of path, and keeps the
first whose loiter (:func:`planner.loiter.plan_loiter`: centred on the point, or moved off
it by up to 0.6 of its radius) and centre are clear of blocked cells and of the circles
already given out; where none is, the one over the fewest. The hold is that loiter's
centre: planned to as an aim, the circle centred on it is the one found clear.
"""

from __future__ import annotations

import numpy as np

from .grid import OccupancyGrid
from .loiter import LoiterPlan, plan_loiter

__all__ = ["HOLD_STEPS", "hold_point", "point_short_of"]

#: Points tried by :func:`hold_point`, one every ``step_m`` back from the first: 0 to 7 steps
#: (with 50 m cells, 0 to 350 m of path farther from the target than asked: past a block of
#: a few cells along the path, where the circle cannot be beside it).
HOLD_STEPS = 8


def point_short_of(waypoints, short_m: float) -> np.ndarray:
    """The point ``short_m`` of path before the end of the polyline ``waypoints`` (W, 2).

    Where the polyline is shorter than ``short_m`` (or a single point), the point is beyond
    its start, back along its first leg (away from the end when there is no leg).
    """
    wps = np.asarray(waypoints, dtype=float).reshape(-1, 2)
    if not short_m >= 0:
        raise ValueError("short_m must be >= 0")
    left = float(short_m)
    for k in range(len(wps) - 1, 0, -1):
        leg = wps[k - 1] - wps[k]
        length = float(np.hypot(*leg))
        if length >= left and length > 0:
            return wps[k] + leg * (left / length)
        left -= length
    # Back along the first leg of any length (a path may repeat its start).
    legs = [wps[0] - wps[k] for k in range(1, len(wps)) if np.hypot(*(wps[0] - wps[k])) > 0]
    if not legs:
        # No direction to go back along: the path's own point (nothing better is known).
        return wps[0].copy()
    return wps[0] + legs[0] * (left / float(np.hypot(*legs[0])))


def _clear(grid: OccupancyGrid, loiter: LoiterPlan) -> bool:
    centre_free = not grid.is_blocked(grid.geometry.world_to_cell(loiter.centre))
    return loiter.clear and centre_free


def hold_point(grid: OccupancyGrid, waypoints, *, short_m: float, radius_m: float, step_m: float,
               bounds, taken=(), separation_m: float = 50.0):
    """Where to hold ``short_m`` (or a few steps more) of path before the end of ``waypoints``.

    Parameters
    ----------
    grid : OccupancyGrid
    waypoints : array_like of shape (W, 2)
        The agent's planned path to its target (ENU m), its last point the target.
    short_m : float, keyword-only
        The least distance of path before the target (m), > 0.
    radius_m : float, keyword-only
        The aircraft's loiter radius (m), as for :func:`planner.loiter.plan_loiter`.
    step_m : float, keyword-only
        Spacing (m) of the points tried, :data:`HOLD_STEPS` of them.
    bounds : (xmin, ymin, xmax, ymax), keyword-only
        The area: points beyond it are brought back inside, and a loiter's centre is kept
        inside it.
    taken, separation_m
        As for :func:`planner.loiter.plan_loiter`: the other aircraft's circles at this
        altitude and the separation minimum.

    Returns
    -------
    (ndarray of shape (2,), LoiterPlan)
        The hold (its loiter's centre) and the loiter: the first point's whose loiter and
        centre are clear of blocked cells and apart from ``taken``, else the one whose
        loiter crosses the fewest (``LoiterPlan.clear`` says which).
    """
    if not (short_m > 0 and radius_m > 0 and step_m > 0):
        raise ValueError("short_m, radius_m and step_m must be > 0")
    xmin, ymin, xmax, ymax = bounds
    eps = 1e-6
    best = None
    for k in range(HOLD_STEPS):
        point = np.clip(point_short_of(waypoints, short_m + k * step_m), [xmin + eps, ymin + eps],
                        [xmax - eps, ymax - eps])
        loiter = plan_loiter(grid, point, min_radius_m=radius_m, taken=taken, separation_m=separation_m)
        if not (xmin < loiter.centre[0] < xmax and ymin < loiter.centre[1] < ymax):
            # Moved off the point beyond the area: the hold must be a point the planner plans to.
            loiter = plan_loiter(grid, point, min_radius_m=radius_m, taken=taken, separation_m=separation_m,
                                 max_offset_m=0.0)
        if _clear(grid, loiter):
            return loiter.centre.copy(), loiter
        key = (not loiter.separated, loiter.blocked_fraction, k)
        if best is None or key < best[0]:
            best = (key, loiter)
    return best[1].centre.copy(), best[1]

