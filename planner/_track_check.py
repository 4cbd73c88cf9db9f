"""Compiled checks of a predicted track against the grid; private to ``planner``.

One pass over the samples does what several array operations did (the cell test, the
margin test, the distances to the start and to the goal): a flight is predicted and
checked a few hundred times per replan, and at that rate the array operations' own cost
was most of the check's. The public entry points are :func:`planner.flight_model.entries`
and the loiter's judge in :mod:`planner.loiter`, which document what is checked.
"""

from __future__ import annotations

import math

import numba as nb
import numpy as np

from ._forward_search import point_hits

_jit = nb.njit(cache=True, nogil=True)


@_jit
def transit_hits(blocked, xy, xmin, ymin, cell_m, margin_m, ok_r, ok_c, gx, gy, goal_free_m):
    """(K,) bool: sample ``i`` of ``xy`` (K, 2) is inside a blocked cell (or outside the
    grid), or, once more than ``2 * margin_m`` from the first sample, closer than
    ``margin_m`` to one; and farther than ``goal_free_m`` from ``(gx, gy)``. Cell
    ``(ok_r, ok_c)`` counts as free."""
    n = xy.shape[0]
    out = np.zeros(n, dtype=np.bool_)
    clearance = margin_m / cell_m
    x0, y0 = xy[0, 0], xy[0, 1]
    for i in range(n):
        x, y = xy[i, 0], xy[i, 1]
        if math.hypot(x - gx, y - gy) <= goal_free_m:
            continue
        u, v = (x - xmin) / cell_m, (y - ymin) / cell_m
        if point_hits(blocked, u, v, 0.0, ok_r, ok_c):
            out[i] = True
        elif margin_m > 0.0 and math.hypot(x - x0, y - y0) > 2.0 * margin_m:
            out[i] = point_hits(blocked, u, v, clearance, ok_r, ok_c)
    return out


@_jit
def loiter_hits(blocked, xy, active, from_active, xmin, ymin, cell_m, margin_m, ok_r, ok_c, ax, ay, reach_m):
    """Of the samples of ``xy`` (K, 2) whose ``active`` waypoint is at least ``from_active``:
    how many are inside a blocked cell (or outside the grid), how many, once more than
    ``2 * margin_m`` from the first sample, are closer than ``margin_m`` to one, and the
    first inside (-1: none); over every sample, the least distance to ``(ax, ay)`` and the
    first sample within ``reach_m`` of it (-1: none, or ``reach_m < 0``). Cell
    ``(ok_r, ok_c)`` counts as free."""
    n = xy.shape[0]
    clearance = margin_m / cell_m
    x0, y0 = xy[0, 0], xy[0, 1]
    n_inside, n_near, first_inside, first_reach = 0, 0, -1, -1
    gap = math.inf
    for i in range(n):
        x, y = xy[i, 0], xy[i, 1]
        d = math.hypot(x - ax, y - ay)
        if d < gap:
            gap = d
        if first_reach < 0 and reach_m >= 0.0 and d <= reach_m:
            first_reach = i
        if active[i] < from_active:
            continue
        u, v = (x - xmin) / cell_m, (y - ymin) / cell_m
        if point_hits(blocked, u, v, 0.0, ok_r, ok_c):
            n_inside += 1
            if first_inside < 0:
                first_inside = i
        if math.hypot(x - x0, y - y0) > 2.0 * margin_m and point_hits(blocked, u, v, clearance, ok_r, ok_c):
            n_near += 1
    return n_inside, n_near, first_inside, gap, first_reach


@_jit
def rows_clear(blocked, uv, n_rows, per_row, clearance):
    """(n_rows,) bool: no point of row ``i`` (points ``i * per_row`` to ``(i + 1) * per_row - 1``
    of ``uv``, grid units) is within ``clearance`` (cells) of a blocked cell or outside the
    grid; a row is left at its first such point."""
    out = np.ones(n_rows, dtype=np.bool_)
    for i in range(n_rows):
        for j in range(i * per_row, (i + 1) * per_row):
            if point_hits(blocked, uv[j, 0], uv[j, 1], clearance, -1, -1):
                out[i] = False
                break
    return out
