"""STAT: simultaneous target assignment and trajectory (the paper's planner).

One call does the paper's steps 2-4: the agent x target matrix of A* path lengths
(from one cost field per target, see :mod:`planner.cost_field`), the Hungarian
assignment on it (:mod:`planner.assignment`), and each assigned agent's path turned into
waypoints (:mod:`planner.waypoints`). :class:`StatPlanner` keeps the cost fields between
calls, so a replan after one target moved grows one field.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from .assignment import assign_targets
from .astar import GridPath
from .cost_field import CostFieldCache
from .grid import OccupancyGrid
from .mission import PlannerConfig
from .waypoints import path_to_waypoints

__all__ = ["AgentPlan", "Plan", "StatPlanner"]


@dataclass(frozen=True, eq=False)
class AgentPlan:
    """One agent's part of a plan.

    Parameters
    ----------
    agent, target : int
        Indices into the agent and target arrays given to :meth:`StatPlanner.plan`.
    path : GridPath
        The A* cell path.
    waypoints : ndarray of shape (W, 2)
        ENU metres from the agent's position to the target's, both included.
    """

    agent: int
    target: int
    path: GridPath
    waypoints: np.ndarray

    @property
    def path_m(self) -> float:
        return self.path.length_m


@dataclass(frozen=True, eq=False)
class Plan:
    """A whole swarm plan.

    Parameters
    ----------
    assignments : tuple of AgentPlan
        One per agent that has a target, by increasing agent index.
    unassigned_targets : tuple of int
    idle_agents : tuple of int
        Agents without a target (spare agents under ``"loiter"``, or agents that reach
        no target).
    cost : ndarray of shape (N, M)
        The path-length matrix (m) the assignment was solved on.
    """

    assignments: tuple[AgentPlan, ...]
    unassigned_targets: tuple[int, ...]
    idle_agents: tuple[int, ...]
    cost: np.ndarray

    def to_json(self) -> dict:
        """The ``plan --json`` object (docs/run.md)."""
        return {
            "assignments": [
                {"agent": a.agent, "target": a.target, "path_m": round(a.path_m, 3),
                 "waypoints": [[round(float(x), 3), round(float(y), 3)] for x, y in a.waypoints]}
                for a in self.assignments
            ],
            "unassigned_targets": list(self.unassigned_targets),
            "idle_agents": list(self.idle_agents),
        }


class StatPlanner:
    """Assignment and paths for a swarm on one occupancy grid.

    Parameters
    ----------
    grid : OccupancyGrid
    config : PlannerConfig, optional
        Count policies and waypoint pruning; defaults as documented there.
    workers : int, optional
        Threads for growing cost fields (see :class:`~planner.cost_field.CostFieldCache`).
    """

    def __init__(self, grid: OccupancyGrid, config: PlannerConfig | None = None, *, workers: int | None = None) -> None:
        self.grid = grid
        self.config = config if config is not None else PlannerConfig()
        self.fields = CostFieldCache(grid, workers=workers)

    def _cells(self, name: str, xy) -> tuple[np.ndarray, np.ndarray]:
        geom = self.grid.geometry
        xy = np.asarray(xy, dtype=float).reshape(-1, 2)
        outside = np.flatnonzero(~geom.contains(xy))
        if len(outside):
            i = int(outside[0])
            raise ValueError(f"{name} {i} at {tuple(np.round(xy[i], 1))} is outside the planning grid")
        return xy, geom.world_to_cell(xy)

    def cost_matrix(self, agent_xy, target_xy) -> np.ndarray:
        """Shortest path lengths (m), shape (N, M), ``inf`` where unreachable."""
        _, agent_rc = self._cells("agent", agent_xy)
        _, target_rc = self._cells("target", target_xy)
        return self.fields.cost_matrix(agent_rc, target_rc)

    def paths(self, agent_xy, goal_xy, pairs) -> tuple[AgentPlan, ...]:
        """Paths and waypoints for chosen ``(agent, target)`` pairs.

        Parameters
        ----------
        agent_xy : array_like of shape (N, 2)
        goal_xy : array_like of shape (M, 2)
            Where each target's path ends (its position, or an intercept point).
        pairs : iterable of (int, int)

        Returns
        -------
        tuple of AgentPlan
            Unreachable pairs are left out.
        """
        agent_xy, agent_rc = self._cells("agent", agent_xy)
        goal_xy, goal_rc = self._cells("goal", goal_xy)
        out = []
        for a, t in pairs:
            path = self.fields.path(agent_rc[a], goal_rc[t])
            if not path.reachable:
                continue
            wps = path_to_waypoints(self.grid, path.cells, start_xy=agent_xy[a], end_xy=goal_xy[t],
                                    prune=self.config.prune_waypoints)
            out.append(AgentPlan(int(a), int(t), path, wps))
        return tuple(out)

    def plan(self, agent_xy, target_xy) -> Plan:
        """Assign targets and plan a path for every assigned agent.

        Parameters
        ----------
        agent_xy : array_like of shape (N, 2)
            Agent positions, ENU metres (inside the grid).
        target_xy : array_like of shape (M, 2)
            Target positions, ENU metres (inside the grid).

        Returns
        -------
        Plan

        Raises
        ------
        planner.assignment.InfeasibleAssignmentError
            When no agent can reach any target.
        ValueError
            When a position lies outside the grid.
        """
        cost = self.cost_matrix(agent_xy, target_xy)
        result = assign_targets(cost, spare_agents=self.config.spare_agents,
                                extra_targets=self.config.extra_targets)
        plans = self.paths(agent_xy, target_xy, result.pairs())
        idle = tuple(int(a) for a in np.flatnonzero(result.target_of_agent < 0))
        return Plan(plans, result.unassigned_targets, idle, cost)
