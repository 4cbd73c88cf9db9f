"""Agent x target path-length matrices from one shortest-path field per target.

The paper runs one A* per agent-target pair (``O(n_agents * n_targets)`` searches) and
names that loop its bottleneck. Here each target gets one Dijkstra field over the grid,
grown from the target's cell until every agent cell is settled; a column of the cost
matrix is then a lookup, and the assigned agents' paths are read off the same fields by
descending them (:func:`planner._grid_search.field_path`). Moves on the grid are
symmetric, so the field's distance from the target equals A*'s from the agent, exactly:
both keep integer move counts and compute the float length from them the same way.

:class:`CostFieldCache` keeps the fields between replans and recomputes only the fields
of targets whose cell changed (or whose early-exited field does not reach a new agent
cell), which is what makes a replan after one target moved cost one field.
"""

from __future__ import annotations

import os
from concurrent.futures import ThreadPoolExecutor
from dataclasses import dataclass

import numpy as np

from . import _grid_search as k
from .astar import GridPath, _check_penalty, path_length_m
from .grid import OccupancyGrid

__all__ = ["CostFieldCache", "DistanceField", "distance_field"]


@dataclass(frozen=True, eq=False)
class DistanceField:
    """Exact shortest-path move counts from every settled cell to ``source``.

    Parameters
    ----------
    source : (int, int)
        The cell the field was grown from (a target's cell).
    n_straight, n_diagonal : ndarray of int32, shape (n_rows, n_cols)
        Move counts of a shortest path from each cell to the source; -1 where the cell is
        unreachable, blocked or was not settled before the early exit.
    complete : bool
        True when every reachable cell is settled.
    cost : ndarray of float64, shape (n_rows, n_cols), optional
        With danger zones: the least cost (cells) from each settled cell to the source,
        ``inf`` elsewhere; the move counts are then those of that least-cost path.
        None without (the cost is the length).
    next_cell : ndarray of int64, shape (n_rows, n_cols), optional
        With danger zones: flat index of the next cell towards the source on that path.
    """

    source: tuple[int, int]
    n_straight: np.ndarray
    n_diagonal: np.ndarray
    complete: bool
    cost: np.ndarray | None = None
    next_cell: np.ndarray | None = None

    def covers(self, cells: np.ndarray) -> bool:
        """Whether every cell in ``cells`` (shape (G, 2)) is settled (or known unreachable)."""
        if self.complete or len(cells) == 0:
            return True
        return bool(np.all(self.n_straight[cells[:, 0], cells[:, 1]] >= 0))


def _goal_cells(grid: OccupancyGrid, cells: np.ndarray) -> np.ndarray:
    """Cells a field must settle to answer queries from ``cells``.

    A free cell is its own goal; a blocked one (an agent inside an obstacle) is answered
    from its neighbours, so those become the goals.
    """
    cells = np.asarray(cells, dtype=np.int64).reshape(-1, 2)
    blocked = grid.blocked
    free = ~blocked[cells[:, 0], cells[:, 1]]
    goals = [cells[free]]
    rows, cols = grid.shape
    for r, c in cells[~free]:
        for dr in (-1, 0, 1):
            for dc in (-1, 0, 1):
                rr, cc = r + dr, c + dc
                if (dr or dc) and 0 <= rr < rows and 0 <= cc < cols and not blocked[rr, cc]:
                    goals.append(np.array([[rr, cc]], dtype=np.int64))
    out = np.concatenate(goals) if goals else np.empty((0, 2), dtype=np.int64)
    return np.ascontiguousarray(out, dtype=np.int64)


def distance_field(grid: OccupancyGrid, source_rc, *, goals=None, penalty=None) -> DistanceField:
    """Grow the shortest-path field of ``source_rc``.

    Parameters
    ----------
    grid : OccupancyGrid
    source_rc : (int, int)
        Source cell; may be blocked (a target on an obstacle).
    goals : array_like of int, shape (G, 2), optional
        Stop once these cells can be answered; default: settle the whole grid.
    penalty : ndarray of float, shape ``grid.shape``, optional
        Danger zones' extra cost per unit length per cell (:meth:`planner.danger.DangerMap.penalty`):
        the least-cost field instead (:func:`planner._grid_search.weighted_field`).

    Returns
    -------
    DistanceField
    """
    sr, sc = int(source_rc[0]), int(source_rc[1])
    rows, cols = grid.shape
    if not (0 <= sr < rows and 0 <= sc < cols):
        raise ValueError(f"source cell ({sr}, {sc}) is outside the {rows}x{cols} grid")
    goal_cells = np.empty((0, 2), dtype=np.int64) if goals is None else _goal_cells(grid, goals)
    if goals is not None and len(goal_cells) == 0:
        # Every query cell is walled in: nothing to settle for them, but keep the field valid.
        goal_cells = np.array([[sr, sc]], dtype=np.int64)
    if penalty is not None:
        ns, nd, cost, nxt, complete = k.weighted_field(grid.cells_u8, _check_penalty(grid, penalty), sr, sc,
                                                       goal_cells)
        return DistanceField((sr, sc), ns, nd, bool(complete), cost, nxt)
    ns, nd, complete = k.distance_field(grid.cells_u8, sr, sc, goal_cells)
    return DistanceField((sr, sc), ns, nd, bool(complete))


class CostFieldCache:
    """Shortest-path fields per target cell over one grid, reused across replans.

    Parameters
    ----------
    grid : OccupancyGrid
        Fields are only valid for this grid; build a new cache when obstacles change.
    workers : int, optional
        Threads used to grow missing fields (the kernel releases the GIL);
        default: the number of CPUs.
    penalty : ndarray of float, shape ``grid.shape``, optional
        Danger zones' per-cell extra cost (:meth:`planner.danger.DangerMap.penalty`): the
        fields, the matrix and the paths are then least-cost ones and the matrix holds
        costs (m), not lengths. Fields are only valid for this penalty too.

    Attributes
    ----------
    fields_computed, fields_reused : int
        Running counts, for benchmarks and logs.
    """

    def __init__(self, grid: OccupancyGrid, *, workers: int | None = None, penalty=None) -> None:
        self.grid = grid
        self.penalty = None if penalty is None else _check_penalty(grid, penalty)
        self.workers = max(1, workers if workers is not None else (os.cpu_count() or 1))
        self._fields: dict[tuple[int, int], DistanceField] = {}
        self.fields_computed = 0
        self.fields_reused = 0

    def __len__(self) -> int:
        return len(self._fields)

    def fields_for(self, target_rc: np.ndarray, agent_rc: np.ndarray, *, keep_only: bool = True) -> list[DistanceField]:
        """One field per target cell that answers every agent cell.

        Parameters
        ----------
        target_rc : ndarray of int, shape (M, 2)
        agent_rc : ndarray of int, shape (N, 2)
        keep_only : bool
            Drop cached fields of cells not in ``target_rc`` (targets that moved away),
            which bounds memory by the number of live targets.
        """
        target_rc = np.asarray(target_rc, dtype=np.int64).reshape(-1, 2)
        agent_rc = np.asarray(agent_rc, dtype=np.int64).reshape(-1, 2)
        goals = _goal_cells(self.grid, agent_rc)
        keys = [(int(r), int(c)) for r, c in target_rc]
        missing = []
        for key in dict.fromkeys(keys):
            f = self._fields.get(key)
            if f is not None and f.covers(goals):
                self.fields_reused += 1
            else:
                missing.append(key)
        if missing:
            def grow(key):
                return key, distance_field(self.grid, key, goals=agent_rc, penalty=self.penalty)

            if self.workers > 1 and len(missing) > 1:
                with ThreadPoolExecutor(max_workers=min(self.workers, len(missing))) as pool:
                    grown = list(pool.map(grow, missing))
            else:
                grown = [grow(key) for key in missing]
            for key, f in grown:
                self._fields[key] = f
            self.fields_computed += len(missing)
        if keep_only:
            live = set(keys)
            for key in list(self._fields):
                if key not in live:
                    del self._fields[key]
        return [self._fields[key] for key in keys]

    def cost_matrix(self, agent_rc, target_rc) -> np.ndarray:
        """Shortest path lengths (m) from each agent cell to each target cell.

        Parameters
        ----------
        agent_rc : array_like of int, shape (N, 2)
        target_rc : array_like of int, shape (M, 2)

        Returns
        -------
        ndarray of float64, shape (N, M)
            ``inf`` where a target cannot be reached from an agent. Equal, bit for bit,
            to :func:`planner.astar.astar` run on each pair.
        """
        agent_rc = np.asarray(agent_rc, dtype=np.int64).reshape(-1, 2)
        target_rc = np.asarray(target_rc, dtype=np.int64).reshape(-1, 2)
        fields = self.fields_for(target_rc, agent_rc)
        cost = np.full((len(agent_rc), len(target_rc)), np.inf)
        u8 = self.grid.cells_u8
        cell_m = self.grid.geometry.cell_m
        rows, cols = agent_rc[:, 0], agent_rc[:, 1]
        inside = self.grid.blocked[rows, cols]
        for j, f in enumerate(fields):
            if f.cost is not None:
                cost[:, j] = self._weighted_column(f, rows, cols, inside)
                continue
            n_s = f.n_straight[rows, cols].astype(np.int64)
            n_d = f.n_diagonal[rows, cols].astype(np.int64)
            # An agent inside an obstacle (blocked cell) leaves it by its best legal move.
            sr, sc = f.source
            for i in np.flatnonzero(inside):
                n_s[i], n_d[i] = k.field_query(u8, f.n_straight, f.n_diagonal, int(rows[i]), int(cols[i]), sr, sc)
            ok = n_s >= 0
            # Same expression as path_length_m, vectorised: bit-identical lengths.
            cost[ok, j] = path_length_m(n_s[ok], n_d[ok], cell_m)
        return cost

    def _weighted_column(self, f: DistanceField, rows, cols, inside) -> np.ndarray:
        """Costs (m) from the agent cells to a least-cost field's source."""
        col = f.cost[rows, cols].copy()
        sr, sc = f.source
        for i in np.flatnonzero(inside):
            col[i] = k.weighted_query(self.grid.cells_u8, self.penalty, f.n_straight, f.n_diagonal, f.cost,
                                      int(rows[i]), int(cols[i]), sr, sc)[2]
        return col * self.grid.geometry.cell_m

    def path(self, agent_rc, target_rc) -> GridPath:
        """A shortest path from an agent cell to a target cell, read off the target's field."""
        (field,) = self.fields_for(np.asarray([target_rc]), np.asarray([agent_rc]), keep_only=False)
        r, c = int(agent_rc[0]), int(agent_rc[1])
        sr, sc = field.source
        u8 = self.grid.cells_u8
        if field.cost is not None:
            pen = self.penalty
            cells = k.weighted_path(u8, pen, field.n_straight, field.n_diagonal, field.cost, field.next_cell,
                                    r, c, sr, sc)
            n_s, n_d, cost, _ = k.weighted_query(u8, pen, field.n_straight, field.n_diagonal, field.cost, r, c, sr, sc)
            if len(cells) == 0:
                return GridPath(cells, -1, -1, np.inf, np.inf)
            cell_m = self.grid.geometry.cell_m
            return GridPath(cells, int(n_s), int(n_d), path_length_m(int(n_s), int(n_d), cell_m), float(cost) * cell_m)
        cells = k.field_path(u8, field.n_straight, field.n_diagonal, r, c, sr, sc)
        n_s, n_d = k.field_query(u8, field.n_straight, field.n_diagonal, r, c, sr, sc)
        if len(cells) == 0:
            n_s = n_d = -1
        return GridPath(cells, int(n_s), int(n_d), path_length_m(int(n_s), int(n_d), self.grid.geometry.cell_m))
