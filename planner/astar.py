"""A* between two cells of an occupancy grid (the paper's path search).

8-connected; a straight move costs one cell and a diagonal one sqrt(2) cells; a diagonal
move may not cut the corner of a blocked cell (both cells it passes between must be
free); the heuristic is the Euclidean distance between cell centres, the paper's choice,
which is admissible and consistent for these move costs, so the path is optimal.

The goal cell may be blocked: a target may sit on an obstacle (the paper lets targets
overfly obstacles), so a path may *end* in it but never passes through any other blocked
cell. The start cell may be blocked too (an agent that overshot a turn into an
obstacle): the search simply leaves it.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from . import _grid_search as k
from .grid import OccupancyGrid

__all__ = ["GridPath", "astar"]


@dataclass(frozen=True, eq=False)
class GridPath:
    """A path on the grid.

    Parameters
    ----------
    cells : ndarray of int64, shape (K, 2)
        ``(row, col)`` from start to goal inclusive; shape (0, 2) when unreachable.
    n_straight, n_diagonal : int
        Move counts (-1 when unreachable).
    length_m : float
        ``(n_straight + sqrt(2) * n_diagonal) * cell_m``; ``inf`` when unreachable.
    cost_m : float, optional
        Its cost (m) with danger zones (:mod:`planner.danger`): each cell's length times
        ``1 + danger_weight * cost_per_m``; None when planned without (the cost is the length).
    """

    cells: np.ndarray
    n_straight: int
    n_diagonal: int
    length_m: float
    cost_m: float | None = None

    @property
    def reachable(self) -> bool:
        return self.n_straight >= 0


def path_length_m(n_straight, n_diagonal, cell_m: float):
    """Length (m) of paths with these move counts; ``inf`` where ``n_straight < 0``.

    The one formula every search reports its lengths with, so that equal move counts give
    bit-identical lengths (scalars or arrays of counts).
    """
    n_s = np.asarray(n_straight, dtype=np.float64)
    n_d = np.asarray(n_diagonal, dtype=np.float64)
    out = np.where(n_s < 0, np.inf, (n_s + n_d * k.SQRT2) * cell_m)
    return float(out) if out.ndim == 0 else out


def _check_cell(grid: OccupancyGrid, rc, name: str) -> tuple[int, int]:
    r, c = (int(v) for v in rc)
    rows, cols = grid.shape
    if not (0 <= r < rows and 0 <= c < cols):
        raise ValueError(f"{name} cell ({r}, {c}) is outside the {rows}x{cols} grid")
    return r, c


def _check_penalty(grid: OccupancyGrid, penalty) -> np.ndarray:
    """``penalty`` as the kernels take it (C-contiguous float64 of the grid's shape, finite, >= 0)."""
    pen = np.ascontiguousarray(penalty, dtype=np.float64)
    if pen.shape != grid.shape:
        raise ValueError(f"penalty has shape {pen.shape}, the grid {grid.shape}")
    if not (np.all(np.isfinite(pen)) and np.all(pen >= 0)):
        raise ValueError("penalty must be finite and >= 0")
    return pen


def astar(grid: OccupancyGrid, start_rc, goal_rc, *, penalty=None) -> GridPath:
    """Shortest 8-connected path from ``start_rc`` to ``goal_rc``.

    Parameters
    ----------
    grid : OccupancyGrid
    start_rc, goal_rc : (int, int)
        ``(row, col)`` cells.
    penalty : ndarray of float, shape ``grid.shape``, optional
        Danger zones' extra cost per unit length in each cell (>= 0,
        :meth:`planner.danger.DangerMap.penalty`): the least-cost path instead, with its
        ``cost_m``.

    Returns
    -------
    GridPath
        With ``length_m = inf`` and no cells when the goal cannot be reached.
    """
    sr, sc = _check_cell(grid, start_rc, "start")
    gr, gc = _check_cell(grid, goal_rc, "goal")
    if penalty is not None:
        pen = _check_penalty(grid, penalty)
        cells, n_s, n_d, cost = k.astar_weighted(grid.cells_u8, pen, sr, sc, gr, gc)
        return GridPath(cells, int(n_s), int(n_d), path_length_m(int(n_s), int(n_d), grid.geometry.cell_m),
                        float(cost) * grid.geometry.cell_m)
    cells, n_s, n_d = k.astar(grid.cells_u8, sr, sc, gr, gc)
    return GridPath(cells, int(n_s), int(n_d), path_length_m(int(n_s), int(n_d), grid.geometry.cell_m))
