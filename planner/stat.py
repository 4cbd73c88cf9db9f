"""STAT: simultaneous target assignment and trajectory (the paper's planner).

One call does the paper's steps 2-4: the agent x target matrix of A* path lengths
(from one cost field per target, see :mod:`planner.cost_field`), the Hungarian
assignment on it (:mod:`planner.assignment`), and each assigned agent's path turned into
waypoints (:mod:`planner.waypoints`). :class:`StatPlanner` keeps the cost fields between
calls, so a replan after one target moved grows one field.

Given the agents' headings and turn radii, the waypoints sent are checked against the
cells as the aircraft would fly them (:func:`planner.flyable.check_flyable`) and the plan
says, per agent, whether they are flyable and why not. Under ``path_model = "flyable"``
an agent whose grid path fails the check gets a path searched forward from its position
and heading with turns it can fly (:func:`planner.flyable.forward_path`, steered by the
same target field) when one is found. Under ``path_model = "fitted"`` (with the agents'
speeds too) each grid path's waypoints and acceptance distances are fitted to ArduPlane's
L1 flight as :mod:`planner.flight_model` predicts it from the aircraft's state, and that
prediction is the check.

The cost matrix stays the grid's exact shortest-path lengths: the assignment needs all
``N x M`` pairs within milliseconds, and a forward search per pair costs a hundred times
more. It is exact for grid paths and an approximation of flyable ones, bounded on one
side: a path of length ``L`` that keeps out of blocked cells (and never grazes a cell
boundary back and forth) passes through a chain of edge-neighbour cells with at most
``sqrt(2) L / cell_m + 2`` moves, a legal grid path, so ``cost <= sqrt(2) L + 2 cell_m``
(:func:`flyable_length_bound`); the tests check the bound on random maps and measure how
close the two are.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from .assignment import assign_targets
from .astar import GridPath
from .cost_field import CostFieldCache, DistanceField
from .danger import DangerMap
from .flight_model import FIT_MARGIN_M, closest_approach, fit_waypoints
from .flyable import Flyability, LegIssue, check_flyable, forward_path, proximity_map
from .grid import OccupancyGrid
from .mission import G0, PlannerConfig
from .waypoints import path_to_waypoints, segment_clear

__all__ = ["AgentPlan", "Plan", "StatPlanner", "flyable_length_bound"]


def flyable_length_bound(cost_m, cell_m: float):
    """Shortest length (m) any obstacle-free path can have, given its grid cost (m).

    A path of length ``L`` crosses the grid's lines at most ``(|du| + |dv|) / cell_m +
    2 <= sqrt(2) L / cell_m + 2`` times (summed over its straight pieces, for a path that
    does not graze a line back and forth), and the chain of cells it crosses is a legal
    grid path, so ``cost <= sqrt(2) L + 2 cell_m``.
    """
    return np.maximum(0.0, (np.asarray(cost_m, dtype=float) - 2.0 * cell_m) / np.sqrt(2.0))

#: Forward-search attempts, in order: (plan radius factor, clearance scale). The first
#: keeps a 10 % margin on the turn radius and the full clearance; the second plans at
#: the aircraft's turn radius with no clearance (a U-turn in a street two radii wide).
SEARCH_LADDER = ((1.1, 1.0), (1.0, 0.0))

#: Extra cost per metre flown against an obstacle (proximity 1), falling linearly to 0 a
#: turn radius away: the forward path keeps to the middle of a street that has room.
PROXIMITY_COST = 0.5

#: A fitted path must be predicted to pass within this fraction of the acceptance radius of
#: its aim point: a track that arrives at the edge of the radius misses a target that moved.
ARRIVE_FRACTION = 0.5

#: Where the fit from the lead point is not clear, lead points this many times as far
#: along the heading are tried in turn (path_model = "fitted").
LEAD_STEPS = (2.0, 3.0, 4.0)

#: A fitted path that turns back at its lead point by more than this (degrees) is not
#: flyable: the autopilot may take the turn either way round.
REVERSAL_DEG = 160.0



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
    flyability : Flyability, optional
        Whether the waypoints are flyable at the agent's turn radius from its heading
        (None when the plan was made without headings).
    source : {"grid", "forward"}
        What drew the waypoints: the grid path, or the forward search.
    length_m : float, optional
        Length of the forward search's path (m); None for a grid path.
    acceptance_m : ndarray of shape (W,), optional
        Per-waypoint acceptance distances (m) fitted to the L1 flight model
        (``path_model = "fitted"``; 0: the autopilot's own turn distance); None: the
        mission's one acceptance radius.
    """

    agent: int
    target: int
    path: GridPath
    waypoints: np.ndarray
    flyability: Flyability | None = None
    source: str = "grid"
    length_m: float | None = None
    acceptance_m: np.ndarray | None = None

    @property
    def path_m(self) -> float:
        """Length of the path the waypoints follow (m)."""
        return self.path.length_m if self.length_m is None else self.length_m

    @property
    def flyable(self) -> bool | None:
        return None if self.flyability is None else self.flyability.flyable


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
        The path-length matrix (m) the assignment was solved on; with danger zones active,
        the path costs (m, :attr:`planner.astar.GridPath.cost_m`).
    """

    assignments: tuple[AgentPlan, ...]
    unassigned_targets: tuple[int, ...]
    idle_agents: tuple[int, ...]
    cost: np.ndarray

    def to_json(self) -> dict:
        """The ``plan --json`` object (docs/run.md)."""
        return {
            "assignments": [
                {"agent": a.agent, "target": a.target, "path_m": round(a.path_m, 3), "source": a.source,
                 "flyable": a.flyable,
                 **({"not_flyable": a.flyability.summary()} if a.flyable is False else {}),
                 **({"caution": a.flyability.caution_summary()}
                    if a.flyability is not None and a.flyability.cautions and a.flyable else {}),
                 **({"acceptance_m": [round(float(v), 1) for v in a.acceptance_m]}
                    if a.acceptance_m is not None else {}),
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
    danger : sequence of DangerZone, optional
        The mission's danger zones (:mod:`planner.danger`). The ones active at the plan
        time (:meth:`set_time`; 0 until it is called) add their cost to every search,
        weighted by ``config.danger_weight``; without any (or with weight 0) the planner
        is exactly the one without zones.
    """

    def __init__(self, grid: OccupancyGrid, config: PlannerConfig | None = None, *, workers: int | None = None,
                 danger=()) -> None:
        self.grid = grid
        self.config = config if config is not None else PlannerConfig()
        self._workers = workers
        self.fields = CostFieldCache(grid, workers=workers)
        self._proximity: np.ndarray | None = None
        self.danger = DangerMap(grid.geometry, danger) if len(danger) else None
        self.penalty: np.ndarray | None = None     # per-cell extra cost of the active zones
        self._active: tuple[int, ...] = ()
        self.set_time(0.0)

    def set_time(self, t: float) -> None:
        """Plan at mission time ``t`` (s): the danger zones active then count, the others
        not (a zone's window is taken as it is at plan time, not as the flight goes on).
        The cost fields are regrown only when the set of active zones changes."""
        if self.danger is None:
            return
        active = self.danger.active(t)
        if active == self._active:
            return
        self._active = active
        self.penalty = self.danger.penalty(active, self.config.danger_weight)
        self.fields = CostFieldCache(self.grid, workers=self._workers, penalty=self.penalty)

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

    def paths(self, agent_xy, goal_xy, pairs, *, headings=None, turn_radius_m=None,
              speeds=None, origins=None, turn_rates=None, models=None) -> tuple[AgentPlan, ...]:
        """Paths and waypoints for chosen ``(agent, target)`` pairs.

        Parameters
        ----------
        agent_xy : array_like of shape (N, 2)
        goal_xy : array_like of shape (M, 2)
            Where each target's path ends (its position, or an intercept point).
        pairs : iterable of (int, int)
        headings : array_like of shape (N,), optional
            Agent headings (rad, clockwise from north). With ``turn_radius_m``, enables
            the forward search (``path_model = "flyable"``) and the flyability check.
        turn_radius_m : array_like of shape (N,), optional
            Agent turn radii (m), e.g. :attr:`planner.mission.AgentSpec.turn_radius_m`.
        speeds : array_like of shape (N,), optional
            Agent ground speeds (m/s); with headings and turn radii, ``path_model =
            "fitted"`` fits each path to the L1 flight model at that speed and the bank
            the turn radius implies.
        origins : array_like of shape (N, 2), optional
            Where each aircraft is, when ``agent_xy`` is a lead point ahead of it: the
            fitted path's predicted flight starts there.
        turn_rates : array_like of shape (N,), optional
            Each aircraft's turn rate at the start (rad/s, clockwise positive), for the
            prediction.
        models : sequence of L1Model or None, length N, optional
            Each aircraft's own L1 tuning and waypoint radius (from its parameters), for
            the prediction; None (or an entry None) is ArduPlane's defaults.

        Returns
        -------
        tuple of AgentPlan
            Unreachable pairs are left out.
        """
        agent_xy, agent_rc = self._cells("agent", agent_xy)
        goal_xy, goal_rc = self._cells("goal", goal_xy)
        kinematic = headings is not None and turn_radius_m is not None
        if kinematic and self.config.path_model == "fitted" and speeds is None:
            raise ValueError('path_model "fitted" needs the agents\' speeds')
        if kinematic:
            headings = np.asarray(headings, dtype=float).reshape(len(agent_xy))
            radii = np.broadcast_to(np.asarray(turn_radius_m, dtype=float), (len(agent_xy),))
        out = []
        for a, t in pairs:
            path = self.fields.path(agent_rc[a], goal_rc[t])
            if not path.reachable:
                continue
            wps = path_to_waypoints(self.grid, path.cells, start_xy=agent_xy[a], end_xy=goal_xy[t],
                                    prune=self.config.prune_waypoints, penalty=self.penalty)
            if not kinematic:
                out.append(AgentPlan(int(a), int(t), path, wps))
                continue
            if self.config.path_model == "fitted":
                out.append(self._fitted(a, t, path, agent_xy[a], goal_xy[t], float(headings[a]), float(radii[a]),
                                        float(np.broadcast_to(speeds, (len(agent_xy),))[a]),
                                        None if origins is None else np.asarray(origins, dtype=float)[a],
                                        0.0 if turn_rates is None else float(np.asarray(turn_rates)[a]),
                                        None if models is None else models[a], goal_rc[t]))
                continue
            source, length = "grid", None
            check = check_flyable(self.grid, wps, turn_radius_m=float(radii[a]), start_heading=float(headings[a]),
                                  goal_free_m=self.config.acceptance_radius_m)
            # The grid path, when it passes the check: its few long legs are what a line-following
            # autopilot tracks best (measured, docs/planner.md); the forward path where it fails.
            if self.config.path_model == "flyable" and not check.flyable:
                found = self._forward(agent_xy[a], float(headings[a]), goal_xy[t], goal_rc[t], agent_rc[a],
                                      float(radii[a]))
                if found is not None:
                    fwd = check_flyable(self.grid, found.waypoints, turn_radius_m=float(radii[a]),
                                        start_heading=float(headings[a]), goal_free_m=self.config.acceptance_radius_m)
                    if fwd.flyable or not check.flyable:
                        wps, source, length, check = found.waypoints, "forward", found.length_m, fwd
            out.append(AgentPlan(int(a), int(t), path, wps, check, source, length))
        return tuple(out)

    def _fitted(self, a: int, t: int, path, start_xy, goal_xy, heading: float, radius: float,
                speed: float, origin, rate: float, model=None, goal_rc=None) -> AgentPlan:
        """The grid path fitted to the L1 flight model (:func:`planner.flight_model.fit_waypoints`).

        Where it is not clear and the mission starts at a lead point ahead of the aircraft
        (``origin``), the lead point is taken further along the heading (:data:`LEAD_STEPS`,
        while that leg is clear): the grid path from a lead point a turn radius or two on
        often turns at the next crossing instead of reversing in the street, which the
        aircraft cannot (the first clear fit is kept)."""
        plan = self._fitted_from(a, t, path, start_xy, goal_xy, heading, radius, speed, origin, rate, model)
        if origin is None or goal_rc is None:
            return plan
        plan = _flag_reversal(plan, origin, radius)
        if plan.flyable:
            return plan
        origin = np.asarray(origin, dtype=float)
        step = np.asarray(start_xy, dtype=float) - origin
        if not np.hypot(*step) > 1e-6:
            return plan
        geom = self.grid.geometry
        own = tuple(int(v) for v in geom.world_to_cell(origin)) if geom.contains(origin[None, :])[0] else None
        for k in LEAD_STEPS:
            lead = origin + k * step
            if not geom.contains(lead[None, :])[0] or not segment_clear(self.grid, origin, lead,
                                                                       allow_cells=[own] if own else ()):
                break
            far = self.fields.path(geom.world_to_cell(lead), goal_rc)
            if not far.reachable:
                continue
            other = _flag_reversal(self._fitted_from(a, t, far, lead, goal_xy, heading, radius, speed, origin, rate,
                                                     model), origin, radius)
            if other.flyable:
                return other
        return plan

    def _fitted_from(self, a: int, t: int, path, start_xy, goal_xy, heading: float, radius: float,
                     speed: float, origin, rate: float, model=None) -> AgentPlan:
        chain = path_to_waypoints(self.grid, path.cells, start_xy=start_xy, end_xy=goal_xy, prune=False)
        pruned = path_to_waypoints(self.grid, path.cells, start_xy=start_xy, end_xy=goal_xy, prune=True,
                                   penalty=self.penalty)
        keep = _indices_in(chain, pruned)
        bank = math.degrees(math.atan(speed * speed / (G0 * radius)))
        kw = dict(speed=speed, bank_limit_deg=bank, start_heading=heading, goal_free_m=self.config.acceptance_radius_m,
                  origin=origin, start_turn_rate=rate, arrive_m=ARRIVE_FRACTION * self.config.acceptance_radius_m,
                  model=model)
        # Clear with the margin if it can be, else fitted without it (dense fields leave no
        # room for it) and, where that is clear, polished to keep as far into the margin as
        # it can (else it flies along the first cell edge it may), reported with its first
        # entry if still not clear. (Fitting the forward search's track where the grid
        # chain's start fails cost 20-30 % more time to complete on the random maps for no
        # fewer entries; keeping the margin up to where its fit failed, no fewer either:
        # measured, docs/planner.md.)
        fit = fit_waypoints(self.grid, chain, keep, margin_m=FIT_MARGIN_M, **kw)
        if not fit.clear:
            fit = fit_waypoints(self.grid, chain, keep, margin_m=0.0, polish_margin_m=FIT_MARGIN_M, **kw)
        cautions = ()
        if fit.clear:
            issues = ()
            if fit.margin_m < FIT_MARGIN_M:
                cautions = _cautions(self.grid, fit.track, goal_xy, self.config.acceptance_radius_m)
        elif fit.missed_by_m is not None:
            issues = (LegIssue(fit.entry_leg, f"the predicted L1 track passes its goal {fit.missed_by_m:.0f} m off"),)
        elif fit.entry_cell is not None:
            issues = (LegIssue(fit.entry_leg, f"the predicted L1 track enters blocked cell {fit.entry_cell}",
                               fit.entry_cell),)
        else:
            close = f"comes within {fit.margin_m:.0f} m of a blocked cell or " if fit.margin_m > 0 else ""
            issues = (LegIssue(fit.entry_leg, f"the predicted L1 track {close}leaves the area"),)
        check = Flyability(fit.clear, issues, radius, cautions)
        return AgentPlan(int(a), int(t), path, fit.waypoints, check, "fitted", None, fit.acceptance_m)

    def _forward(self, start_xy, heading: float, goal_xy, goal_rc, agent_rc, radius: float):
        """The forward search along :data:`SEARCH_LADDER`; the first flyable result, else None."""
        (field,) = self.fields.fields_for(np.asarray([goal_rc]), np.asarray([agent_rc]), keep_only=False)
        h = _heuristic_cells(field)
        if self._proximity is None:
            # Centre paths within a turn radius of the walls, where there is room.
            self._proximity = proximity_map(self.grid, radius)
        for factor, clear in SEARCH_LADDER:
            found = forward_path(self.grid, start_xy, heading, goal_xy, turn_radius_m=radius,
                                 goal_radius_m=self.config.acceptance_radius_m, heuristic=h,
                                 plan_radius_factor=factor, clearance_m=clear * self.config.path_clearance_m,
                                 max_expand=self.config.search_budget, proximity=self._proximity,
                                 proximity_cost=PROXIMITY_COST)
            if found is not None:
                return found
        return None

    def plan(self, agent_xy, target_xy, *, headings=None, turn_radius_m=None, speeds=None) -> Plan:
        """Assign targets and plan a path for every assigned agent.

        Parameters
        ----------
        agent_xy : array_like of shape (N, 2)
            Agent positions, ENU metres (inside the grid).
        target_xy : array_like of shape (M, 2)
            Target positions, ENU metres (inside the grid).
        headings, turn_radius_m, speeds : array_like of shape (N,), optional
            See :meth:`paths`.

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
        plans = self.paths(agent_xy, target_xy, result.pairs(), headings=headings, turn_radius_m=turn_radius_m,
                           speeds=speeds)
        idle = tuple(int(a) for a in np.flatnonzero(result.target_of_agent < 0))
        return Plan(plans, result.unassigned_targets, idle, cost)


def _flag_reversal(plan: AgentPlan, origin, radius: float) -> AgentPlan:
    """``plan``, not flyable if it turns back at its lead point by more than
    :data:`REVERSAL_DEG`: a line-following autopilot may take that turn either way (the L1
    demand saturates with the new leg almost behind), so its prediction is not to be trusted
    (measured: predicted clear, flown the other way round into a block)."""
    wps = plan.waypoints
    if len(wps) < 2:
        return plan
    a, b = wps[0] - np.asarray(origin, dtype=float), wps[1] - wps[0]
    if not (np.hypot(*a) > 1e-6 and np.hypot(*b) > 1e-6):
        return plan
    turn = abs(math.degrees(math.remainder(math.atan2(b[0], b[1]) - math.atan2(a[0], a[1]), 2 * math.pi)))
    if turn <= REVERSAL_DEG:
        return plan
    issue = LegIssue(0, f"it turns back {turn:.0f} degrees at its lead point (either way round)")
    old = plan.flyability.issues if plan.flyability is not None and not plan.flyability.flyable else ()
    return AgentPlan(plan.agent, plan.target, plan.path, wps, Flyability(False, (issue,) + tuple(old), radius),
                     plan.source, plan.length_m, plan.acceptance_m)


def _cautions(grid: OccupancyGrid, track, goal_xy, goal_free_m: float) -> tuple[LegIssue, ...]:
    """The caution of a fitted track that is clear but not by :data:`FIT_MARGIN_M`: its
    closest approach to a blocked cell, on the leg it is flown on (the model's own error
    is a few metres, so the aircraft may graze that cell)."""
    near = closest_approach(grid, track, goal_xy=goal_xy, goal_free_m=goal_free_m, margin_m=FIT_MARGIN_M)
    if near is None:
        return ()
    d, cell, i = near
    leg = max(int(track.active[i]) - 1, 0)
    return (LegIssue(leg, f"the predicted L1 track passes {d:.1f} m from blocked cell {cell}, within the "
                          f"flight model's {FIT_MARGIN_M:.0f} m margin", cell),)


def _indices_in(chain: np.ndarray, points: np.ndarray) -> list[int]:
    """Index in ``chain`` of each of ``points`` (a subsequence of it), in order."""
    out, j = [], 0
    for p in points:
        while j < len(chain) - 1 and not np.allclose(chain[j], p):
            j += 1
        out.append(j)
        j += 1
    out[-1] = len(chain) - 1
    return sorted(set(out))


def _heuristic_cells(field: DistanceField) -> np.ndarray:
    """The field's shortest-path lengths (cells), -1 where not settled."""
    ns = field.n_straight
    return np.where(ns >= 0, ns + field.n_diagonal * np.sqrt(2.0), -1.0)
