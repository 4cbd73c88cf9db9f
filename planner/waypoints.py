"""From a grid path to the few waypoints a mission needs.

The A* path is a chain of cell centres, one every cell; a fixed-wing mission wants a
handful of turns. :func:`path_to_waypoints` maps the chain to ENU metres, replaces its
ends by the exact start (the agent) and end (the target) positions, and prunes by line
of sight: from each kept point the next kept point is the farthest one of the chain
still in sight. "In sight" is :func:`segment_clear`: the straight segment touches no
blocked cell, closed cells taken (grazing an obstacle's edge or corner counts as
touching); only the start's and the end's own cells may be blocked (an agent that
overshot into an obstacle, a target over one).
"""

from __future__ import annotations

import numpy as np

from . import _grid_search as k
from .grid import OccupancyGrid

__all__ = ["path_to_waypoints", "segment_clear"]


def segment_clear(grid: OccupancyGrid, p0, p1, *, allow_cells=()) -> bool:
    """Whether the ENU segment ``p0 -> p1`` touches no blocked cell.

    Parameters
    ----------
    grid : OccupancyGrid
    p0, p1 : array_like of shape (2,)
        Segment ends, ENU metres.
    allow_cells : sequence of (row, col), at most two
        Cells that count as free (the segment's own end cells, typically).
    """
    geom = grid.geometry
    (u0, v0), (u1, v1) = geom.to_grid_units(np.array([p0, p1], dtype=float))
    ok = list(allow_cells)[:2] + [(-1, -1)] * (2 - min(2, len(allow_cells)))
    return bool(k.segment_clear(grid.cells_u8, u0, v0, u1, v1, ok[0][0], ok[0][1], ok[1][0], ok[1][1]))


def path_to_waypoints(grid: OccupancyGrid, cells: np.ndarray, *, start_xy=None, end_xy=None,
                      prune: bool = True, penalty=None) -> np.ndarray:
    """Waypoints (ENU m) of a grid path.

    Parameters
    ----------
    grid : OccupancyGrid
    cells : ndarray of int, shape (K, 2)
        ``(row, col)`` chain from the start cell to the end cell, K >= 1.
    start_xy, end_xy : array_like of shape (2,), optional
        Exact positions replacing the first and last cell centres (the agent's position
        and the target's); each must lie in its end cell.
    prune : bool
        Line-of-sight pruning; ``False`` returns every cell centre (raw output).
    penalty : ndarray of float, shape ``grid.shape``, optional
        Danger zones' per-cell extra cost (:meth:`planner.danger.DangerMap.penalty`): a
        shortcut is then in sight only if it also flies no more danger than the chain it
        replaces (:func:`planner._grid_search.prune_path_danger`), so pruning never adds
        danger to the path.

    Returns
    -------
    ndarray of float64, shape (W, 2)
        From the start to the end, both included; ``W = K`` when not pruned, except
        that a one-cell path with both exact ends gives the two ends.
    """
    cells = np.asarray(cells, dtype=np.int64).reshape(-1, 2)
    if len(cells) == 0:
        raise ValueError("empty path: the target is unreachable")
    geom = grid.geometry
    pts = geom.cell_to_world(cells)
    for xy, idx, name in ((start_xy, 0, "start_xy"), (end_xy, -1, "end_xy")):
        if xy is None:
            continue
        xy = np.asarray(xy, dtype=float)
        if not np.array_equal(geom.world_to_cell(xy), cells[idx]):
            raise ValueError(f"{name} {tuple(xy)} is not in the path's end cell {tuple(cells[idx])}")
        pts[idx] = xy
    if len(cells) == 1:
        # Start and end share a cell: a one-leg mission from the start to the end.
        if start_xy is not None and end_xy is not None:
            return np.array([start_xy, end_xy], dtype=float)
        return pts
    if not prune:
        return pts
    uv = np.ascontiguousarray(geom.to_grid_units(pts))
    r0, c0 = cells[0]
    r1, c1 = cells[-1]
    if penalty is not None:
        pen = np.ascontiguousarray(penalty, dtype=np.float64)
        keep = k.prune_path_danger(grid.cells_u8, pen, uv, int(r0), int(c0), int(r1), int(c1))
        return pts[keep]
    keep = k.prune_path(grid.cells_u8, uv, int(r0), int(c0), int(r1), int(c1))
    return pts[keep]
