"""Safety truth the simulator records: closest approach, arrival, obstacle entries.

Per (agent, target) pair the minimum distance and the first time the agent came within
``arrival_radius_m`` of the live target; per agent every entry into a blocked cell of the
occupancy grid the GCS plans on (:func:`planner.grid.build_occupancy`), with its time and
cell. An agent's *assigned* target is not known to the simulator; :meth:`SafetyMonitor.summary`
reports, per agent, the target closest to the last point of its route (what the GCS sent
it to) next to the full matrices.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from planner.grid import OccupancyGrid

__all__ = ["ObstacleEntry", "SafetyMonitor"]


@dataclass(frozen=True)
class ObstacleEntry:
    """Agent ``agent`` entered blocked cell ``(row, col)`` at time ``t`` (s)."""

    agent: int
    t: float
    row: int
    col: int


class SafetyMonitor:
    """Accumulates the safety truth step by step.

    Parameters
    ----------
    grid : OccupancyGrid
    n_agents, n_targets : int
    arrival_radius_m : float
        Arrival means coming this close to a live target (m).
    start_xy : ndarray (N, 2)
        Agent launch points; their cells are free by construction.
    """

    def __init__(self, grid: OccupancyGrid, n_agents: int, n_targets: int, *, arrival_radius_m: float,
                 start_xy: np.ndarray) -> None:
        self.grid = grid
        self.arrival_radius_m = float(arrival_radius_m)
        self.min_dist = np.full((n_agents, n_targets), np.inf)
        self.t_min_dist = np.full((n_agents, n_targets), np.nan)
        self.t_arrival = np.full((n_agents, n_targets), np.nan)
        self.entries: list[ObstacleEntry] = []
        self._in_blocked = grid.is_blocked(grid.geometry.world_to_cell(start_xy)).copy()

    def update(self, t: float, agent_xy: np.ndarray, agent_alive: np.ndarray, target_xy: np.ndarray,
               target_alive: np.ndarray) -> None:
        """Record one step at simulated time ``t``; positions are (N, 2) and (M, 2) ENU m."""
        if target_xy.shape[0]:
            dx = agent_xy[:, None, 0] - target_xy[None, :, 0]
            dy = agent_xy[:, None, 1] - target_xy[None, :, 1]
            d = np.sqrt(dx * dx + dy * dy)
            live = agent_alive[:, None] & target_alive[None, :]
            closer = (d < self.min_dist) & live
            if closer.any():
                self.min_dist[closer] = d[closer]
                self.t_min_dist[closer] = t
                arrived = closer & (d <= self.arrival_radius_m) & np.isnan(self.t_arrival)
                if arrived.any():
                    self.t_arrival[arrived] = t
        # Cell lookup inline (this runs at 100 Hz for every agent): same cells as
        # GridGeometry.world_to_cell, points outside the grid never count as entries.
        g = self.grid.geometry
        col = np.floor((agent_xy[:, 0] - g.xmin) / g.cell_m).astype(np.int64)
        row = np.floor((agent_xy[:, 1] - g.ymin) / g.cell_m).astype(np.int64)
        inside = (col >= 0) & (col < g.n_cols) & (row >= 0) & (row < g.n_rows)
        if not inside.all():
            col = np.where(inside, col, 0)
            row = np.where(inside, row, 0)
        blocked = self.grid.blocked[row, col] & inside & agent_alive
        new = blocked & ~self._in_blocked
        if new.any():
            for i in np.flatnonzero(new):
                self.entries.append(ObstacleEntry(agent=int(i), t=float(t), row=int(row[i]), col=int(col[i])))
        self._in_blocked = blocked

    def summary(self, route_ends: np.ndarray | None = None) -> dict:
        """JSON-ready summary.

        Parameters
        ----------
        route_ends : ndarray (N, 2), optional
            Last route point of each agent (NaN without a route); picks the assigned target.
        """
        def clean(a):
            return [[None if not np.isfinite(v) else round(float(v), 3) for v in row] for row in a]

        out = {
            "arrival_radius_m": self.arrival_radius_m,
            "min_dist_m": clean(self.min_dist),
            "t_min_dist_s": clean(self.t_min_dist),
            "t_arrival_s": clean(self.t_arrival),
            "obstacle_entries": [e.__dict__ for e in self.entries],
        }
        return out
