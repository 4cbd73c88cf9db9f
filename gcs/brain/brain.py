"""The brain: the paper's algorithm loop, stepped on feed time, with no I/O.

Inputs are scans (:class:`ScanInput`) and vehicle telemetry (:class:`VehicleState`);
outputs are :class:`MissionOrder` s. Per scan both GLMB filters step (the target filter
optionally without the detections the agents explain); every ``replan_period_s`` of feed
time the agents' and targets' estimates are compared with what the last plan was made
from, and a replan assigns and plans again when a target moved at least
``move_threshold_m``, appeared or vanished, or an agent was lost (the paper's trigger,
extended). Only the agents whose target changed, or whose target moved and whose path
changed with it, get a new mission.

Decisions beyond the paper, each documented in :class:`BrainConfig` (the pure parts in
:mod:`gcs.brain.stability`): plans start from a lead point ahead of each fixed-wing; the
assignment kept from the last plan is repaired and kept unless a fresh one saves enough
seconds of flight, turns included; an agent keeping its target is sent a new mission only
when its path changed; moving targets are met where they will be (intercept); an agent
that reached its target stays on it (a captured target is no longer reassigned); a vehicle
whose link is lost keeps its target for ``link_grace_s`` and is never sent a mission while
offline; a vehicle that left its mission by itself (a failsafe, a fence breach, its pilot)
is released at once: its target goes to another agent at the next check, and it is sent
nothing until it flies its mission again. Under ``[planner] priority_order = "strict"`` an
agent whose target is less important than one not yet reached holds short of its own
target until released (:mod:`gcs.brain.hold`).
"""

from __future__ import annotations

import math
import time
from dataclasses import replace

import numpy as np

from planner.assignment import InfeasibleAssignmentError, assign_targets, objective_cost, unserved_charge
from planner.flight_model import L1Model, fly_l1
from planner.frames import heading_vector
from planner.grid import OccupancyGrid, build_occupancy, with_blocked_rect
from planner.hold import hold_point
from planner.loiter import LOITER_MARGIN_M, Approach, first_entry_s, plan_loiter, plan_station
from planner.mission import G0, agent_altitudes, turn_radius_m
from planner.replan import PlanBasis, replan_decision
from planner.stat import ARRIVE_FRACTION, StatPlanner
from planner.waypoints import segment_clear

from ..missions.items import waypoint_param2
from ..scenario import Scenario
from .config import BrainConfig
from .hold import PriorityHolds
from .identity import AgentRegistry, TargetRegistry
from .intercept import intercept_points
from .records import MissionOrder, ObstacleReport, ReplanRecord, ScanInput, VehicleState
from .stability import keep_or_switch, path_change, remaining_path, repair_kept, switch_cost_s, turn_time_s
from .trackers import TrackerPair

__all__ = ["Brain", "LOITER_RADIUS_FACTOR"]

#: Loiter radius over a target as a multiple of the agent's turn radius.
LOITER_RADIUS_FACTOR = 1.25


def _loiter_near_cells(note: str) -> bool:
    """Whether a loiter's note (:func:`planner.loiter.plan_station`) says its predicted
    entry and circle enter a blocked cell or come within the margin of one."""
    return "enter" in note or "come within" in note


def _misses_target(note: str) -> bool:
    """Whether a loiter's note (:func:`planner.loiter.plan_station`) says its predicted
    track passes its target too far off to reach it."""
    return "passes its target" in note


def _predicted_into_cells(order) -> bool:
    """Whether ``order``'s path, or its loiter's entry and circle, is predicted into a
    blocked cell (not only near one)."""
    return order.flyable is False or "enter" in order.loiter_note


def _loiter_caution(loiter, *, leg: int) -> str:
    """The caution of a predicted loiter that keeps clear of the cells but by less than
    :data:`planner.loiter.LOITER_MARGIN_M` (the prediction's own error is of that order);
    ``""`` otherwise (a loiter whose note names a fault says it there)."""
    c = loiter.clearance_m
    if c is None or loiter.track_note or c >= LOITER_MARGIN_M:
        return ""
    return (f"leg {leg}: its predicted entry and circle keep {c:.0f} m from the blocked cells, within the flight "
            f"model's {LOITER_MARGIN_M:.0f} m margin")


class Brain:
    """Decisions of the ground station.

    Parameters
    ----------
    scenario : Scenario
    config : BrainConfig, optional
    rng : numpy.random.Generator
        Source of the trackers' randomness (Gibbs sampling).
    grid : OccupancyGrid, optional
        Defaults to the scenario's obstacle map.
    truth_oracle : callable, optional
        ``f(t) -> (target_ids, target_xy (M, 2), target_v (M, 2), agent_xy (N, 2),
        agent_heading (N,), agent_alive (N,))``: plan on these instead of the trackers'
        estimates (the offline runner's ``--truth-planning``: the same missions with
        perfect knowledge). The trackers still run, for the metrics.
    loiter_entry : {"capture", "centre"}, optional
        How the vehicles fly into the loiter over their target. ``"capture"`` (ArduPlane,
        PX4): toward the loiter point as a waypoint until a few radii from it, then onto
        the circle from outside, never over its centre; each loiter is then chosen by
        predicting that flight (:func:`planner.loiter.plan_station`: radius from the
        preferred down to the turn radius, direction, centre), so that it and its entry
        keep clear of blocked cells and the circle passes over the target.
        ``"centre"`` (the paper's aircraft): to the loiter point, then out onto the circle,
        which is centred on the target where it can be (:func:`planner.loiter.plan_loiter`).
        Default: ``"capture"`` under ``path_model = "fitted"`` (missions fitted to
        ArduPlane's L1), else ``"centre"``.
    """

    def __init__(self, scenario: Scenario, *, rng: np.random.Generator, config: BrainConfig | None = None,
                 grid: OccupancyGrid | None = None, truth_oracle=None, loiter_entry: str | None = None) -> None:
        self.scenario = scenario
        self.config = config if config is not None else BrainConfig()
        if loiter_entry is None:
            loiter_entry = "capture" if scenario.planner.path_model == "fitted" else "centre"
        if loiter_entry not in ("capture", "centre"):
            raise ValueError(f'loiter_entry must be "capture" or "centre", not {loiter_entry!r}')
        self.loiter_entry = loiter_entry
        mission = scenario.mission
        self.bounds = mission.area.bounds_m
        self.grid = grid if grid is not None else build_occupancy(mission)
        self.planner = StatPlanner(self.grid, scenario.planner, danger=mission.danger)
        self.obstacles: list[ObstacleReport] = []    # reported during the mission (add_obstacle)
        self.trackers = TrackerPair(scenario.tracker_agents, scenario.tracker_targets, bounds=self.bounds, rng=rng,
                                    drop_agent_detections=self.config.drop_agent_detections,
                                    partitioned_targets=scenario.targets_partitioned)
        self.truth_oracle = truth_oracle
        n = len(mission.agents)
        self.speeds = np.array([a.speed for a in mission.agents], dtype=float)
        self.turn_radii = np.array([a.turn_radius_m for a in mission.agents], dtype=float)
        # A loiter a quarter wider than the tightest turn, and never inside the capture
        # radius: 80 m at 25 m/s and 45 degrees of bank.
        self.loiter_radii = np.maximum(LOITER_RADIUS_FACTOR * self.turn_radii,
                                       scenario.planner.acceptance_radius_m)
        self.altitudes = agent_altitudes(mission, scenario.planner)
        self._models: list[L1Model | None] = [None] * n   # each aircraft's own L1 tuning, once known
        self._loiters: dict[int, tuple] = {}      # agent -> (centre, radius, direction) of its loiter
        self._last_heading: dict[int, tuple[float, float]] = {}   # agent -> (t, heading) of its last report
        self._turn_rate: dict[int, float] = {}   # agent -> turn rate from its last two reports (rad/s)
        self.alts = np.array([a.alt for a in mission.agents], dtype=float)
        self._start_xy = np.array([[a.x, a.y] for a in mission.agents], dtype=float)
        self._start_heading = np.array([a.heading_rad for a in mission.agents], dtype=float)
        self.agents: AgentRegistry | None = None
        self.targets: TargetRegistry | None = None
        self.assignment: dict[int, int] = {}          # agent -> target id
        self.captured: dict[int, float] = {}          # agent -> feed time it reached its target
        self.lost: set[int] = set()
        self.offline: dict[int, float] = {}       # agent -> feed time its link was lost
        self.released: dict[int, tuple[float, str]] = {}   # agent -> (feed time, why) it left its mission
        self._takeoff_m: dict[int, float] = {}    # agent on the ground -> its takeoff run (m)
        self.orders: list[MissionOrder] = []
        self.replans: list[ReplanRecord] = []
        self.agent_estimates: list = []
        self.target_estimates: list = []
        self.t: float | None = None
        self._basis: PlanBasis | None = None
        self._next_check = math.inf
        self._plan_index = 0
        self._n = n
        self._aims: dict[int, np.ndarray] = {}     # agent -> where its current mission ends
        self._missed: dict[int, float] = {}        # agent -> distance to its target, at its aim point
        self._redo: dict[int, str] = {}            # agent -> why its mission must be sent again
        self._flown: dict[int, np.ndarray] = {}    # agent -> waypoints of the last mission sent to it
        self._station_aims: dict[int, np.ndarray] = {}   # agent -> the aim its last planned loiter is over
        self._flown_clear: dict[int, bool] = {}   # agent -> its last mission sent was predicted clear of cells
        self._flown_into: dict[int, bool] = {}    # agent -> ... was predicted into a cell
        self._flown_orders: dict[int, MissionOrder] = {}   # agent -> the last mission sent to it
        self._stale_since: dict[int, float] = {}   # agent -> since when its kept circle misses its aim
        pc = scenario.planner
        # [planner] priority_order = "strict": agents of less important targets wait (gcs.brain.hold).
        self._holds = (PriorityHolds(hold_m=pc.priority_hold_m, max_s=pc.priority_hold_max_s)
                       if pc.priority_order == "strict" else None)

    # -- inputs --------------------------------------------------------------------------
    def start(self, t0: float = 0.0) -> list[MissionOrder]:
        """The initial plan: launch points to the mission's targets (nominal positions)."""
        mission = self.scenario.mission
        cfg = self.config
        self.t = float(t0)
        self.agents = AgentRegistry(self._start_xy, self._start_heading, self.speeds, t0=t0, gate_m=cfg.agent_gate_m)
        seeds = np.array([[tg.x, tg.y] for tg in mission.targets], dtype=float)
        # The initial plan knows positions, not motion: velocities come from the tracker.
        self.targets = TargetRegistry(seeds, np.zeros_like(seeds), [tg.t_birth for tg in mission.targets], t0=t0,
                                      gate_m=cfg.target_gate_m, confirm_scans=cfg.confirm_scans,
                                      drop_scans=cfg.drop_scans, bounds=self.bounds,
                                      seeds_sigma_m=[tg.sigma_pos_m for tg in mission.targets],
                                      seeds_sigma_v=[tg.sigma_vel for tg in mission.targets],
                                      acquire_s=cfg.target_acquire_s)
        self._next_check = t0 + self.scenario.planner.replan_period_s
        return self._replan(t0, ("initial plan",), initial=True)

    def on_vehicle_state(self, state: VehicleState) -> None:
        """Telemetry from a vehicle (ignored in the measurement-only mode)."""
        if self.agents is None:
            raise RuntimeError("call start() first")
        if not 0 <= state.agent < self._n:
            return
        if self.config.position_source == "tracker":
            # Not even kept: the agent registry matches tracks to vehicles by telemetry when
            # it has some, so telemetry far from the truth would unbind every agent track and
            # declare the agents lost in a mode whose point is not to depend on it.
            return
        self.agents.on_telemetry(state.agent, state.t, (state.x, state.y), state.heading)
        # Turn rate from successive headings (rad/s), for the flight prediction of the next
        # mission: an aircraft circling when it arrives rolls out first.
        last = self._last_heading.get(state.agent)
        if last is None or state.t > last[0]:          # a repeated or older report changes nothing
            dt = math.inf if last is None else state.t - last[0]
            self._turn_rate[state.agent] = (math.remainder(state.heading - last[1], 2.0 * math.pi) / dt
                                            if dt <= 2.0 else 0.0)
            self._last_heading[state.agent] = (state.t, state.heading)
        if state.agent in self.lost:
            self.lost.discard(state.agent)  # it is back; the next check plans it in

    def set_flight_params(self, agent: int, params) -> list[str]:
        """Plan ``agent`` with its aircraft's own parameters from now on.

        Parameters
        ----------
        agent : int
        params : gcs.mavlink.flight_params.FlightParams
            What the vehicle's parameters say (None fields: keep the scenario's value).

        Returns
        -------
        list of str
            Where the vehicle differs from what the scenario (or the flight model's
            ArduPlane defaults) assumed, one line each, for the operator's log.

        The cruise speed and bank limit set the agent's speed and turn radius (the
        assignment's flight times, the lead point, the flyability check, the fitted
        paths); the loiter radius over a target is at least the vehicle's own; the
        waypoint radius and L1 tuning shape the fitted paths' flight prediction.
        """
        if not 0 <= agent < self._n:
            raise ValueError(f"agent {agent} is not in the mission (0..{self._n - 1})")
        spec = self.scenario.mission.agents[agent]
        src = dict(params.sources)
        notes = []
        speed = params.cruise_speed_mps if params.cruise_speed_mps is not None else spec.speed
        bank = params.bank_limit_deg if params.bank_limit_deg is not None else spec.bank_limit_deg
        if abs(speed - spec.speed) > 0.05:
            notes.append(f"{src['cruise_speed_mps']} {speed:g} m/s (the scenario's speed is {spec.speed:g} m/s)")
        if abs(bank - spec.bank_limit_deg) > 0.05:
            notes.append(f"{src['bank_limit_deg']} {bank:g} deg (the scenario's bank_limit_deg is "
                         f"{spec.bank_limit_deg:g} deg)")
        self.speeds[agent] = speed
        self.turn_radii[agent] = turn_radius_m(speed, bank)
        if self.agents is not None:
            self.agents.set_speed(agent, speed)
        loiter = max(LOITER_RADIUS_FACTOR * self.turn_radii[agent], self.scenario.planner.acceptance_radius_m)
        # WP_LOITER_RAD is whole metres: one within a metre of the plan's own asks nothing wider.
        if params.loiter_radius_m is not None and params.loiter_radius_m > math.ceil(loiter):
            notes.append(f"{src['loiter_radius_m']} {params.loiter_radius_m:g} m: loiters over targets that wide "
                         f"(the plan's own would be {loiter:.0f} m)")
            loiter = params.loiter_radius_m
        self.loiter_radii[agent] = loiter
        default = L1Model()
        model = L1Model(period_s=params.l1_period_s or default.period_s, damping=params.l1_damping or default.damping,
                        wp_radius_m=params.wp_radius_m or default.wp_radius_m, roll_lag_s=default.roll_lag_s,
                        dt_s=default.dt_s)
        for quantity, attr, unit in (("wp_radius_m", "wp_radius_m", " m"), ("l1_period_s", "period_s", " s"),
                                     ("l1_damping", "damping", "")):
            if getattr(model, attr) != getattr(default, attr):
                notes.append(f"{src[quantity]} {getattr(model, attr):g}{unit} (the flight model's ArduPlane default "
                             f"is {getattr(default, attr):g}{unit})")
        self._models[agent] = model
        notes.extend(params.problems)
        return notes

    def turn_rate(self, agent: int) -> float:
        """``agent``'s turn rate (rad/s, clockwise positive) from its last two telemetry
        reports at most 2 s apart; 0 without them. The fitted path's flight prediction
        starts from it (``path_model = "fitted"``)."""
        return self._turn_rate.get(agent, 0.0)

    def _heading_now(self, agent: int, state, t: float) -> float:
        """The heading of ``state`` (``agent_state``'s) carried forward from when it was
        reported to ``t`` at the agent's turn rate, as its position is carried forward.

        The flight prediction starts from it. A scan is planned on before the telemetry of
        its tick arrives (and live, a report is latency old), so the heading is up to a
        report period old; at the bank limit that is 5 degrees, and an aircraft joining a
        loiter from inside the circle is that sensitive to it (measured on the street grid:
        predicted 10 m clear of a building, flown 12 m into it from a heading 4.8 degrees
        behind). Not carried beyond ``telemetry_fresh_s``."""
        _, heading, seen = state
        lag = t - seen
        if not 0.0 < lag <= self.config.telemetry_fresh_s:
            return float(heading)
        return float(math.remainder(heading + self.turn_rate(agent) * lag, 2.0 * math.pi))

    def on_link(self, agent: int, *, ok: bool, t: float | None = None, mission_intact: bool = True) -> None:
        """The MAVLink layer's view of a vehicle's link.

        Parameters
        ----------
        agent : int
        ok : bool
            False when the link was lost, True when it is back.
        t : float, optional
            Feed time of the change (default: the brain's time).
        mission_intact : bool, keyword-only
            With ``ok=True``: whether the mission downloaded from the vehicle is the one
            last uploaded (the ground station reconciles before the vehicle rejoins). A
            vehicle that lost or changed its mission gets a new one at the next check.
        """
        if not 0 <= agent < self._n:
            return
        t = (self.t if self.t is not None else 0.0) if t is None else float(t)
        if not ok:
            self.offline.setdefault(agent, t)
            return
        self.offline.pop(agent, None)
        if not mission_intact:
            self._redo[agent] = "its mission on the vehicle differs from the plan"

    def on_control(self, agent: int, *, commandable: bool, t: float | None = None, why: str = "") -> None:
        """Whether ``agent``'s vehicle flies the ground station's missions.

        Parameters
        ----------
        agent : int
        commandable : bool, keyword-only
            False when the vehicle left its mission by itself (a failsafe's RTL, a fence
            breach, a pilot's mode change): the agent is released at once, gives up its
            target and capture (another agent is assigned at the next check) and is sent
            no mission. True when it flies its mission again: it rejoins as a free agent
            and is planned at the next check (its mission on board is a stale one).
        t : float, optional
            Feed time of the change (default: the brain's time).
        why : str
            In words, for the replan's reasons.
        """
        if not 0 <= agent < self._n:
            return
        t = (self.t if self.t is not None else 0.0) if t is None else float(t)
        if not commandable:
            if agent not in self.released:
                self.released[agent] = (t, why)
                self.captured.pop(agent, None)
                self._redo.pop(agent, None)
            return
        if self.released.pop(agent, None) is not None:
            self._redo[agent] = "back on its mission" + (f" ({why})" if why else "")

    def add_obstacle(self, report: ObstacleReport) -> dict:
        """An obstacle appeared (the feed's or the operator's report): its cells are blocked
        from now on, and every agent whose mission crosses them is planned again at the
        next check (within one replan period); the others keep what they fly.

        Parameters
        ----------
        report : ObstacleReport

        Returns
        -------
        dict
            ``cells`` (newly blocked, count), ``touched`` (agents whose mission crosses
            them, replanned), ``inside`` (agents whose last known position is in them:
            reported, they fly on until replanned).
        """
        grid, new = with_blocked_rect(self.grid, report.rect_m)
        out = {"cells": int(len(new)), "touched": [], "inside": []}
        self.obstacles.append(report)
        if not len(new):
            return out
        mask = np.zeros(grid.shape, dtype=bool)
        mask[new[:, 0], new[:, 1]] = True
        only_new = OccupancyGrid(grid.geometry, mask)
        self.grid = grid
        self.planner = StatPlanner(self.grid, self.scenario.planner, danger=self.scenario.mission.danger)
        label = report.name or f"[{', '.join(f'{v:.0f}' for v in report.rect_m)}]"
        current = {}
        for o in self.orders:
            current[o.agent] = o
        for agent, order in sorted(current.items()):
            wps = np.asarray(order.waypoints, dtype=float)
            legs = any(not segment_clear(only_new, wps[k], wps[k + 1]) for k in range(len(wps) - 1))
            if legs or only_new.is_blocked(only_new.geometry.world_to_cell(wps[-1])):
                out["touched"].append(agent)
                if agent not in self.released:
                    self._redo[agent] = f"its path crosses a new obstacle ({report.source} {label})"
        for agent in range(self._n):
            if agent in self.lost:
                continue
            xy = self.agent_state(agent)[0]
            if only_new.geometry.contains(xy) and only_new.is_blocked(only_new.geometry.world_to_cell(xy)):
                out["inside"].append(agent)
        return out

    def set_takeoff(self, agent: int, distance_m: float | None) -> None:
        """``agent`` is on the ground and will take off straight ahead, covering
        ``distance_m`` before its mission's first waypoint (its climb to the flight
        altitude); None once it is airborne. Its missions start that far along its
        heading (halved while obstacles are in the way), the initial plan's too. Once
        airborne it is planned again at the next check, from where it is.
        """
        if not 0 <= agent < self._n:
            raise ValueError(f"agent {agent} is not in the mission (0..{self._n - 1})")
        if distance_m is None:
            if self._takeoff_m.pop(agent, None) is not None and agent not in self.released:
                # Its takeoff run was an estimate (a runway's roll, a climb steeper or not):
                # the next check plans it again from where it really is.
                self._redo[agent] = "airborne: planned again from where it is"
            return
        if not 0 <= distance_m < 1e5:
            raise ValueError("distance_m must be in [0, 1e5) m")
        self._takeoff_m[agent] = float(distance_m)

    def on_ground(self, agent: int) -> bool:
        """Whether ``agent`` is planned as taking off (:meth:`set_takeoff`)."""
        return agent in self._takeoff_m

    def on_upload_failed(self, agent: int, why: str) -> None:
        """An order did not reach its vehicle (timeouts, refusals): the agent is planned
        again at the next check, once per check at most (no retry storm)."""
        if 0 <= agent < self._n and agent not in self.released:
            self._redo[agent] = f"its last mission did not reach it ({why})"

    def on_scan(self, scan: ScanInput) -> list[MissionOrder]:
        """Step both trackers on a scan; replan when a check is due and the trigger fires."""
        if self.agents is None:
            raise RuntimeError("call start() first")
        cfg = self.config
        t = scan.t
        self.t = t
        # Agents' positions as known before this scan explain their detections; in the
        # measurement-only mode the agent filter's own estimates do.
        known = fresh = None
        if cfg.position_source != "tracker":
            states = [self.agents.state(i, t, source="telemetry", fresh_s=cfg.telemetry_fresh_s)
                      for i in range(self._n) if i not in self.lost]
            known = np.array([s[0] for s in states]).reshape(-1, 2)
            fresh = np.array([t - s[2] <= cfg.telemetry_fresh_s for s in states], dtype=bool)
        agent_est, target_est = self.trackers.step(t, scan.detections, agent_positions=known, polar=scan.polar,
                                                   pairing=cfg.pairing, agent_fresh=fresh, agent_speeds=self.speeds)
        self.agent_estimates = agent_est
        self.target_estimates = target_est
        self.agents.update(t, [e.label for e in agent_est], [e.position for e in agent_est],
                           [e.velocity for e in agent_est], fresh_s=cfg.telemetry_fresh_s,
                           reach=cfg.pairing.registry_reach)
        self.targets.update(t, [e.label for e in target_est], [e.position for e in target_est],
                            [e.velocity for e in target_est])
        self._update_lost(t)
        self._expire_offline(t)
        self._update_captures(t)
        if t + 1e-9 < self._next_check:
            return []
        period = self.scenario.planner.replan_period_s
        while self._next_check <= t + 1e-9:
            self._next_check += period
        decision = self._decide(t)
        missed = {i: d for i, d in self._missed.items() if i in self.assignment and i not in self.captured}
        self._missed = {}
        # A mission cannot reach an offline vehicle: its redo waits until the link is back.
        # A released vehicle is sent nothing; it is planned again when it is back.
        redo = {i: why for i, why in self._redo.items() if i not in self.offline and i not in self.released}
        self._redo = {i: why for i, why in self._redo.items() if i in self.offline and i not in self.released}
        holds_due = self._holds is not None and self._holds.changing(t, self.assignment, **self._hold_state(t))
        if decision is None and not missed and not redo and not holds_due:
            return []
        reasons = tuple(decision.reasons) if decision is not None else ()
        reasons += tuple(f"agent {i} at its aim point, target {self.assignment[i]} {d:.0f} m away"
                         for i, d in sorted(missed.items()))
        reasons += tuple(f"agent {i}: {why}" for i, why in sorted(redo.items()))
        return self._replan(t, reasons, decision=decision, redo=set(missed) | set(redo))

    # -- state ---------------------------------------------------------------------------
    def agent_state(self, agent: int, t: float | None = None):
        """``(xy, heading, last_seen)`` under the configured position source."""
        t = self.t if t is None else t
        if self.truth_oracle is not None:
            _, _, _, axy, ahead, _ = self.truth_oracle(t)
            return axy[agent].copy(), float(ahead[agent]), t
        return self.agents.state(agent, t, source=self.config.position_source, fresh_s=self.config.telemetry_fresh_s)

    def live_targets(self, t: float | None = None):
        """``(ids, xy (K, 2), v (K, 2))`` the planner works on now."""
        t = self.t if t is None else t
        if self.truth_oracle is not None:
            ids, xy, v, *_ = self.truth_oracle(t)
            return tuple(ids), np.asarray(xy, float).reshape(-1, 2), np.asarray(v, float).reshape(-1, 2)
        return self.targets.live(t)

    def target_ids_by_label(self) -> dict[tuple, int]:
        """The mission target id each target track's label stands for (the registry's binding)."""
        return {} if self.targets is None else self.targets.ids_by_label()

    def priorities(self, target_ids) -> np.ndarray:
        """Priority of each target id, shape (K,): the scenario's ``[[targets]] priority`` for
        its targets (ids ``0..M-1``), ``[planner] unknown_target_priority`` for a target found
        during the mission. Only ``[planner] objective = "weighted-time"`` counts them."""
        listed = self.scenario.mission.targets
        unknown = self.scenario.planner.unknown_target_priority
        return np.array([listed[t].priority if 0 <= t < len(listed) else unknown for t in target_ids], dtype=float)

    def found_targets(self) -> list[tuple[int, float, np.ndarray]]:
        """Targets the scenario did not list that the target registry confirmed:
        ``(id, feed time confirmed (s), estimate then (2,) ENU m)``, by id; none when
        planning on truth."""
        if self.targets is None or self.truth_oracle is not None:
            return []
        return self.targets.found()

    def alive_agents(self) -> list[int]:
        if self.truth_oracle is not None:
            alive = self.truth_oracle(self.t)[5]
            return [i for i in range(self._n) if alive[i]]
        return [i for i in range(self._n) if i not in self.lost]

    def planning_agents(self) -> list[int]:
        """Agents the plan counts on: alive, not released (:meth:`on_control`), and
        commandable or offline for less than ``link_grace_s`` (still flying the last
        mission they were sent)."""
        alive = [i for i in self.alive_agents() if i not in self.released]
        if not self.offline:
            return alive
        t = self.t if self.t is not None else 0.0
        grace = self.config.link_grace_s
        return [i for i in alive if i not in self.offline or t - self.offline[i] <= grace]

    @property
    def mission_complete(self) -> bool:
        """Every agent planned on has reached its target, and as many targets are reached as can be."""
        alive = self.planning_agents()
        if not alive:
            return False
        ids, _, _ = self.live_targets()
        reached = {self.assignment[i] for i in alive if i in self.captured and i in self.assignment}
        need = min(len(alive), len(ids))
        return all(i in self.captured for i in alive if i in self.assignment) and len(reached) >= need

    # -- internals -----------------------------------------------------------------------
    def _update_lost(self, t: float) -> None:
        if self.truth_oracle is not None:
            return
        src = self.config.position_source
        for i in range(self._n):
            fresh = t - self.agents.last_seen(i, source=src) <= self.config.agent_timeout_s
            if i not in self.lost and not fresh:
                self.lost.add(i)
            elif i in self.lost and fresh and src == "tracker":
                # From the sensor alone nothing else brings it back: the agent registry
                # bound a track to it again (re-acquisition). The next check plans it in.
                self.lost.discard(i)

    def _expire_offline(self, t: float) -> None:
        """An agent offline past the grace period gives up its target and its capture:
        another agent will be sent, and it rejoins as a new agent when its link is back."""
        grace = self.config.link_grace_s
        for i, since in self.offline.items():
            if t - since > grace:
                self.captured.pop(i, None)

    def _update_captures(self, t: float) -> None:
        ids, xy, _ = self.live_targets(t)
        where = dict(zip(ids, xy))
        radius = self.scenario.planner.acceptance_radius_m
        for i, tid in self.assignment.items():
            if i in self.captured or i in self.lost or i in self.released or tid not in where:
                continue
            pos, _, _ = self.agent_state(i, t)
            d = float(np.hypot(*(pos - where[tid])))
            if d <= radius:
                self.captured[i] = t
                self._missed.pop(i, None)
            elif i in self._aims and not self.holding(i) and np.hypot(*(pos - self._aims[i])) <= radius:
                # At its aim point and the target is not there: the intercept was aimed on a
                # velocity estimate that did not hold. Without this, an agent would circle
                # the wrong point for as long as its target stays within the move threshold.
                self._missed[i] = d

    def _decide(self, t: float):
        ids, xy, _ = self.live_targets(t)
        decision = replan_decision(self._basis, target_ids=ids, target_xy=xy, agent_ids=tuple(self.planning_agents()),
                                   move_threshold_m=self.scenario.planner.move_threshold_m)
        return decision if decision.replan else None

    def _lead_point(self, xy: np.ndarray, heading: float, speed: float, *, at_least_m: float = 0.0) -> np.ndarray:
        """Where the vehicle will be after ``lead_time_s`` on its heading (``at_least_m``
        ahead: an aircraft's takeoff run), kept in the area and short of any obstacle in
        the way (halved until the straight leg is clear)."""
        xmin, ymin, xmax, ymax = self.bounds
        eps = 1e-6
        xy = np.clip(xy, [xmin + eps, ymin + eps], [xmax - eps, ymax - eps])
        step = heading_vector(heading) * max(speed * self.config.lead_time_s, at_least_m)
        geom = self.grid.geometry
        own = tuple(int(v) for v in geom.world_to_cell(xy))
        for _ in range(6):
            lead = np.clip(xy + step, [xmin + eps, ymin + eps], [xmax - eps, ymax - eps])
            if segment_clear(self.grid, xy, lead, allow_cells=[own]):
                return lead
            step = step / 2.0
        return xy

    def _replan(self, t: float, reasons, *, initial: bool = False, decision=None,
                redo: set[int] = frozenset()) -> list[MissionOrder]:
        t_start = time.perf_counter()  # compute time of the decision, for the log; decisions never read it
        self.planner.set_time(t)       # the danger zones active now
        alive = self.planning_agents()
        # Agents that reached their target stay on it, and so do offline agents in their
        # grace period (they fly their last mission and cannot be re-tasked); the others
        # are (re)assigned.
        locked = {i: self.assignment[i] for i in alive
                  if (i in self.captured or i in self.offline) and i in self.assignment}
        ids, txy, tv = self.live_targets(t)
        where = {tid: k for k, tid in enumerate(ids)}
        locked = {i: tid for i, tid in locked.items() if tid in where}
        free_agents = [i for i in alive if i not in locked]
        free_targets = [k for k, tid in enumerate(ids) if tid not in set(locked.values())]
        states = {i: self.agent_state(i, t) for i in alive}
        new_assignment: dict[int, int] = dict(locked)
        aims: dict[int, np.ndarray] = {i: txy[where[tid]] for i, tid in locked.items()}
        kept = False
        if free_agents and free_targets:
            f_ids = [ids[k] for k in free_targets]
            pairs, aim, kept = self._assign(free_agents, txy[free_targets], tv[free_targets], f_ids, states,
                                            initial=initial)
            for a, k in pairs:
                agent = free_agents[a]
                new_assignment[agent] = f_ids[k]
                aims[agent] = aim[a, k]
        if self._holds is not None:
            reasons, redo = self._apply_holds(t, new_assignment, aims, states, reasons, redo, initial=initial)
        self._plan_index += 0 if initial else 1
        orders, planned = self._issue(t, new_assignment, aims, states, reasons, initial=initial, decision=decision,
                                      redo=redo)
        if self._holds is not None:
            orders = [replace(o, reason=f"{o.reason}; {self._hold_note(o.agent)}") if self.holding(o.agent) else o
                      for o in orders]
        self.assignment = new_assignment
        # The basis of a target is where it was when its agents' missions were last planned
        # (sent, or found equal to the one flown), or when a plan left it unassigned: a
        # target whose missions were not planned again keeps its old basis, so slow drift
        # accumulates until it crosses the threshold instead of being forgotten at every
        # replan another target triggers. An unassigned target that moved would otherwise
        # fire a replan at every check.
        assigned = set(new_assignment.values())
        moved = set(decision.moved) if decision is not None else set()
        fresh = planned | {tid for tid in moved if tid not in assigned}
        old = dict(zip(self._basis.target_ids, self._basis.target_xy)) if self._basis is not None else {}
        basis_xy = np.array([old[tid] if tid in old and tid not in fresh else txy[k] for k, tid in enumerate(ids)])
        self._basis = PlanBasis(target_ids=ids, target_xy=basis_xy.reshape(-1, 2), agent_ids=tuple(alive))
        self.orders.extend(orders)
        self.replans.append(ReplanRecord(t=t, plan_index=self._plan_index, reasons=tuple(reasons),
                                         assignments=tuple(sorted(new_assignment.items())), kept_previous=kept,
                                         compute_s=time.perf_counter() - t_start))
        return orders

    # -- priority_order = "strict" (gcs.brain.hold) ---------------------------------------
    def holding(self, agent: int) -> bool:
        """Whether ``agent`` holds short of its target (``[planner] priority_order = "strict"``)."""
        return self._holds is not None and agent in self._holds.held

    def _hold_state(self, t: float) -> dict:
        ids, _, _ = self.live_targets(t)
        return dict(captured=set(self.captured), live_ids=set(ids),
                    priority_of=lambda tid: float(self.priorities([tid])[0]))

    def _apply_holds(self, t, new_assignment, aims, states, reasons, redo, *, initial: bool):
        """Take the holds ``new_assignment`` calls for: every agent that starts or stops
        holding is planned again (``redo``) with the reason, and a held agent's aim is its
        hold point (:meth:`_hold_aim`). Returns the reasons and ``redo``, extended."""
        why = self._holds.update(t, new_assignment, **self._hold_state(t))
        ids, txy, _ = self.live_targets(t)
        where = dict(zip(ids, txy))
        for agent, hold in self._holds.held.items():
            if agent in states and hold.target in where:
                aims[agent] = self._hold_aim(agent, where[hold.target], states[agent], lead=not initial)
        return tuple(reasons) + tuple(why[a] for a in sorted(why)), set(redo) | set(why)

    def _hold_aim(self, agent: int, target_xy: np.ndarray, state, *, lead: bool) -> np.ndarray:
        """Where ``agent`` holds: ``priority_hold_m`` of its path short of ``target_xy``
        (where the target is now, not an intercept: the agent waits), at a point whose
        loiter keeps clear of the cells and of the others' circles (:func:`planner.hold.hold_point`)."""
        xy, heading, _ = state
        pc = self.scenario.planner
        # A target's estimate may stray outside the area (an edge target): plan to the edge.
        xmin, ymin, xmax, ymax = self.bounds
        target_xy = np.clip(target_xy, [xmin + 1e-6, ymin + 1e-6], [xmax - 1e-6, ymax - 1e-6])
        lead = lead or agent in self._takeoff_m
        start = self._lead_point(xy, heading, self.speeds[agent], at_least_m=self._takeoff_m.get(agent, 0.0)) \
            if lead else np.asarray(xy, dtype=float)
        plans = self.planner.paths(np.array([start]), np.array([target_xy]), [(0, 0)])
        wps = plans[0].waypoints if plans else np.vstack([start, target_xy])
        sep = pc.min_separation_m
        taken = [c for a, c in self._loiters.items()
                 if a != agent and a not in self.lost and abs(self.altitudes[a] - self.altitudes[agent]) < sep]
        point, _ = hold_point(self.grid, wps, short_m=pc.priority_hold_m, radius_m=float(self.loiter_radii[agent]),
                              step_m=self.grid.geometry.cell_m, bounds=self.bounds, taken=taken, separation_m=sep)
        return point

    def _hold_note(self, agent: int) -> str:
        hold = self._holds.held[agent]
        return (f"holding {self._holds.hold_m:.0f} m short of target {hold.target}: waits for "
                + ", ".join(f"target {j}" for j in hold.waits_for))

    def _assign(self, free_agents, f_xy, f_v, f_ids, states, *, initial: bool):
        """Targets for the free agents: ``(pairs (agent row, target column), aim (N, M, 2), kept)``.

        The initial plan is the paper's (path lengths to the nominal positions). A replan
        plans from the lead points, to the intercept points, in seconds of flight with the
        turn of every agent sent to another target (:mod:`gcs.brain.stability`), and keeps
        the last assignment, repaired, unless the fresh one is worth the switch.
        """
        cfg = self.config
        planner_cfg = self.scenario.planner
        policies = dict(spare_agents=planner_cfg.spare_agents, extra_targets=planner_cfg.extra_targets)
        xy = np.array([states[i][0] for i in free_agents]).reshape(-1, 2)
        heading = np.array([states[i][1] for i in free_agents], dtype=float)
        speeds = self.speeds[free_agents]
        # An aircraft on the ground is planned from the end of its takeoff, the first plan too.
        start_xy = np.array([xy[k] if initial and a not in self._takeoff_m else
                             self._lead_point(xy[k], heading[k], speeds[k], at_least_m=self._takeoff_m.get(a, 0.0))
                             for k, a in enumerate(free_agents)]).reshape(-1, 2)
        xmin, ymin, xmax, ymax = self.bounds
        start_xy = np.clip(start_xy.reshape(-1, 2), [xmin, ymin], [xmax, ymax])
        cost = self.planner.cost_matrix(start_xy, f_xy)
        if cfg.intercept and not initial:
            aim, length = intercept_points(start_xy, speeds, f_xy, f_v, cost, bounds=self.bounds,
                                           iterations=cfg.intercept_iterations, horizon_s=cfg.intercept_horizon_s)
        else:
            aim = np.broadcast_to(f_xy[None, :, :], cost.shape + (2,))
            length = cost
        objective, priority = planner_cfg.objective, self.priorities(f_ids)
        if initial:
            # Under "weighted-time" the initial plan weighs times-to-reach (s), as replans do.
            base = length if objective == "time" else length / speeds[:, None]
            try:
                return assign_targets(base, **policies, objective=objective, priority=priority).pairs(), aim, False
            except InfeasibleAssignmentError:
                return [], aim, False
        flight = length / speeds[:, None]
        previous = np.array([f_ids.index(self.assignment[i]) if self.assignment.get(i) in f_ids else -1
                             for i in free_agents], dtype=np.int64)
        cost_s = switch_cost_s(flight, turn_time_s(xy, heading, aim, speeds, self.turn_radii[free_agents]), previous)
        # One objective for the fresh, the kept and the comparison (planner.assignment.objective_cost).
        weights = dict(objective=objective, priority=priority, unserved_cost=unserved_charge(cost_s))
        try:
            candidate = assign_targets(cost_s, **policies, **weights).target_of_agent
        except InfeasibleAssignmentError:
            candidate = np.full(len(free_agents), -1, dtype=np.int64)
        # An agent whose target vanished or is out of reach from its lead point keeps
        # nothing; the others keep theirs, and the open agents are given open targets.
        # Comparing only what survived with a fresh assignment would let one such agent
        # adopt the fresh one for the whole swarm.
        rows = np.arange(len(free_agents))
        reachable = np.isfinite(cost_s[rows, np.maximum(previous, 0)])
        kept = repair_kept(np.where((previous >= 0) & reachable, previous, -1), cost_s, **policies, **weights)
        choice = keep_or_switch(candidate, kept, objective_cost(cost_s, **weights), flight, gain_s=cfg.reassign_gain_s,
                                margin=cfg.switch_margin)
        pairs = [(int(a), int(k)) for a, k in enumerate(choice.choice) if k >= 0]
        return pairs, aim, bool((previous >= 0).any() and not choice.switched)

    def _issue(self, t, new_assignment, aims, states, reasons, *, initial: bool, decision, redo):
        """The missions to send, and the targets whose agents' missions were planned.

        New or changed assignments, failed or lost uploads (``redo``) and joining agents
        are always sent. An agent keeping a target that moved gets a new mission only when
        its path changed (:meth:`_path_changed`); otherwise the one it flies is as good.
        """
        moved = set(decision.moved) if decision is not None else set()
        joined = set(decision.agents_joined) if decision is not None else set()
        orders, planned = [], set()
        for agent in sorted(new_assignment):
            tid = new_assignment[agent]
            old = self.assignment.get(agent)
            if agent in self.offline:
                continue   # no link: nothing can be sent; it rejoins through on_link()
            keeping = not initial and old == tid and agent not in redo and agent not in joined
            if keeping and tid not in moved:
                continue
            why = ("initial plan" if initial else
                   f"assigned target {tid}" + (f" (was {old})" if old is not None and old != tid else "")
                   + "; " + "; ".join(reasons))
            loiters = getattr(self, "_loiters", {})
            flown_loiter = loiters.get(agent)       # _order records the loiter it plans
            order = self._order(agent, tid, aims[agent], states[agent], t, why, lead=not initial)
            if order is None:
                continue
            planned.add(tid)
            if keeping and (not self._path_changed(agent, order, states[agent][0])
                            or self._keeps_clear_flight(agent, order, states[agent], flown_loiter, t,
                                                        aims[agent])):
                # Not sent: the vehicle still flies its old mission and circles its old loiter,
                # which the other agents' loiters must go on avoiding.
                if flown_loiter is not None:
                    loiters[agent] = flown_loiter
                continue
            orders.append(order)
            # A loiter joined from outside is not centred on the aim: the aim is where it must pass.
            self._aims[agent] = self._station_aims.pop(agent, order.waypoints[-1]).copy()
            self._flown[agent] = order.waypoints.copy()
            self._flown_clear[agent] = order.flyable is not False and not _loiter_near_cells(order.loiter_note)
            self._flown_into[agent] = _predicted_into_cells(order)
            self._flown_orders[agent] = order
            self._stale_since.pop(agent, None)
        return orders, planned

    def _path_changed(self, agent: int, order: MissionOrder, xy) -> bool:
        """Whether ``order`` is worth sending to ``agent``, which keeps its target.

        Yes when its aim, within the next ``path_window_s`` of flight, moved at least the move
        threshold scaled by the aim's distance over the window's length
        (:meth:`gcs.brain.stability.PathChange.aim_moved`), or when over that window the new
        path is more than ``path_change_m`` from the flown one and faster, by more than
        ``path_gain_s``, than staying on the flown one to the window's end and going on to
        the new aim from there (:func:`gcs.brain.stability.path_change`). Through a dense
        obstacle field successive plans often take another route of about the same length;
        that is not worth an upload.
        """
        flown = self._flown.get(agent)
        if flown is None:
            return True
        cfg = self.config
        change = path_change(order.waypoints, flown, xy, window_m=float(self.speeds[agent]) * cfg.path_window_s)
        if change.aim_moved(self.scenario.planner.move_threshold_m):
            return True
        if change.distance_m <= cfg.path_change_m:
            return False
        xmin, ymin, xmax, ymax = self.bounds
        ends = np.clip(change.window_ends, [xmin, ymin], [xmax, ymax])
        rest = self.planner.cost_matrix(ends, order.waypoints[-1:])[:, 0]     # new, flown: on to the new aim
        saving_s = (change.window_lengths_m[1] + rest[1] - change.window_lengths_m[0] - rest[0]) / self.speeds[agent]
        return bool(saving_s > cfg.path_gain_s)

    def _order(self, agent, tid, aim, state, t, why, *, lead: bool) -> MissionOrder | None:
        if self.scenario.planner.path_model == "fitted":
            state = (state[0], self._heading_now(agent, state, t), state[2])
        xy, heading, _ = state
        lead = lead or agent in self._takeoff_m
        start = self._lead_point(xy, heading, self.speeds[agent], at_least_m=self._takeoff_m.get(agent, 0.0)) \
            if lead else xy
        # The lead point is on the current heading, so the path leaves it on that heading.
        plans = self.planner.paths(np.array([start]), np.array([aim]), [(0, 0)], headings=[heading],
                                   turn_radius_m=[self.turn_radii[agent]], speeds=[self.speeds[agent]],
                                   origins=np.array([xy]) if lead else None,
                                   turn_rates=[self.turn_rate(agent)], models=[self._models[agent]])
        if not plans:
            return None
        plan = plans[0]
        wps = plan.waypoints
        acceptance = plan.acceptance_m
        if lead:
            wps = np.vstack([xy[None, :], wps])
            # The lead point is on the heading: flown straight, reached on ArduPlane's own rule.
            acceptance = None if acceptance is None else np.concatenate([[0.0], acceptance])
        if len(wps) < 2:
            wps = np.vstack([xy[None, :], aim[None, :]])
            acceptance = None
        flyable, not_flyable = plan.flyable, plan.flyability.summary() if plan.flyable is False else ""
        caution = plan.flyability.caution_summary() if plan.flyability is not None else ""
        if self.loiter_entry == "capture":
            loiter = self._station_for(agent, aim, state, wps, acceptance)
            direct = loiter.approach == 0
            # The aim kept as a waypoint before the loiter has an acceptance of its own.
            if len(loiter.waypoints) > (2 if direct else len(wps)) or acceptance is not None:
                acceptance = loiter.acceptance_m
            elif direct:
                acceptance = None
            wps = loiter.waypoints
            if direct:
                # Straight into the loiter from where it is: the prediction is the check.
                flyable = "enter" not in loiter.track_note
                not_flyable = "" if flyable else f"leg 0: {loiter.track_note}"
                caution = ""
            caution = "; ".join(c for c in (caution, _loiter_caution(loiter, leg=0 if direct else len(wps) - 2))
                                if c) if flyable else ""
        else:
            loiter = self._loiter_for(agent, aim, wps[-2])
            wps = np.vstack([wps[:-1], loiter.centre[None, :]])
        return MissionOrder(agent=agent, t=t, waypoints=wps, target_id=int(tid), reason=why,
                            plan_index=self._plan_index, flyable=flyable, not_flyable=not_flyable, caution=caution,
                            loiter_radius_m=loiter.radius_m, loiter_note="" if loiter.clear else loiter.summary(),
                            acceptance_m=acceptance, loiter_direction=loiter.direction,
                            loiter_clearance_m=loiter.clearance_m)

    def _keeps_clear_flight(self, agent: int, order: MissionOrder, state, flown_loiter, t: float,
                            aim=None) -> bool:
        """Whether ``agent``, circling, should go on with the mission it flies rather than
        ``order``: loiters joined from outside only. An aircraft circling a target that
        moved on is then left on its circle until a check finds a way onto the next one
        that keeps out of the buildings (one replan period later, from another point of its
        circle).

        On station over its target: when the flown mission was predicted clear of blocked
        cells and ``order`` (its path, or its loiter's entry) is predicted into one or
        within the loiter's margin of one (the prediction's error is about that margin:
        such circles were flown into cells).

        Also on station, and on the circle of the loiter it was sent (within a quarter
        radius of it) while its target, moving, is not yet reached: when ``order`` is
        predicted *into* a cell and the flown mission was not (measured on the street grid: aircraft circling in a
        150 m street, sent loiters after a target 20 m/s away whose entries crossed the
        street's edge, breached a fence and flew 112 m into a building). Where the scenario
        fences the obstacles (``[run] fence = "area+obstacles"``), also when ``order``'s
        loiter keeps less than :data:`planner.loiter.LOITER_MARGIN_M` from the cells (the
        fallback's 5 m, or none) while the flown circle still passes over ``aim``: circles
        predicted that close have been flown 12.5 m into a building, and there a breach
        sends the aircraft home. Unfenced, that hold cost single seeds of the paper's
        maps minutes, and an entry is only an entry.

        An agent still on its way: when ``order``, its flight predicted from the aircraft's
        state now, enters a blocked cell within ``imminent_entry_s`` and the rest of the
        mission it flies, predicted from the same state, does not (:meth:`_entry_within_s`;
        both judged alike, from now), while that mission still serves the target: it was
        predicted to reach it, and its circle still passes over ``aim`` (within its radius
        and the arrival distance of its centre). A later plan cannot mend an entry that
        close; one further ahead is sent. Held back from every mission predicted into a
        cell, aircraft flew on to where their targets no longer were (missions on the
        paper's maps 10-15 % longer); without the two conditions on the flown mission, the
        paper's maps lost 9 % of mission time on paper-random and single seeds of
        paper-horizontal up to 90 s, holding aircraft on missions that no longer led to
        their targets."""
        if self.loiter_entry != "capture":
            return False
        xy = state[0]
        into = _predicted_into_cells(order)
        fenced = self.scenario.run.fence == "area+obstacles"
        serves = self._serves(flown_loiter, aim)
        circling = agent in self.captured or not (
            flown_loiter is None or abs(float(np.hypot(*(np.asarray(xy, dtype=float) - flown_loiter[0])))
                                        - flown_loiter[1]) > 0.25 * flown_loiter[1])
        if not circling:
            return into and serves and self._imminent_entry_avoided(agent, order, state, t)
        # A circle is worth keeping while it still passes over the aim, and for
        # stale_circle_s after it stopped (another check, from another point of the circle,
        # may find a clear way on): unfenced, an aircraft held on a circle its target had left
        # circled there for minutes (the paper's maps, a target driving on at 10 m/s: every
        # new loiter near it was predicted into or near a cell, so no mission was sent for
        # 160-400 s). Where the obstacles are fenced, a mission predicted into a cell is still
        # refused (a breach sends the aircraft home).
        if serves:
            self._stale_since.pop(agent, None)
        # Against a mission predicted into a cell for longer (stale_into_s): released after
        # 5 s from those too, two street-grid seeds of 20 entered a building.
        limit = self.config.stale_into_s if into else self.config.stale_circle_s
        worth = serves or t - self._stale_since.setdefault(agent, t) < limit
        if agent in self.captured:
            if (self._flown_clear.get(agent, False) and (into or _loiter_near_cells(order.loiter_note))
                    and (worth or (fenced and into))):
                return True
        # Where the obstacles are fenced a breach ends the agent's mission (FENCE_ACTION):
        # a circle that keeps less than the first margin is not worth the risk either, while
        # the flown circle still passes over the aim (else the aircraft would circle on while
        # its target drives off).
        tight = (fenced and order.loiter_clearance_m is not None
                 and order.loiter_clearance_m < LOITER_MARGIN_M and serves)
        return ((into and (worth or fenced)) or tight) and not self._flown_into.get(agent, True)

    def _serves(self, loiter, aim) -> bool:
        """Whether the circle ``loiter`` (centre, radius, direction) still passes over or
        near ``aim``: within its radius and the arrival distance of its centre."""
        if loiter is None or aim is None:
            return False
        reach = ARRIVE_FRACTION * self.scenario.planner.acceptance_radius_m
        return float(np.hypot(*(np.asarray(aim, dtype=float) - loiter[0]))) <= loiter[1] + reach

    def _imminent_entry_avoided(self, agent: int, order: MissionOrder, state, t: float) -> bool:
        """Whether ``order`` is predicted into a blocked cell within ``imminent_entry_s`` of
        flight from the aircraft's state now while the rest of the mission it flies is not."""
        horizon = self.config.imminent_entry_s
        flown = self._flown_orders.get(agent)
        if horizon <= 0 or flown is None or _misses_target(flown.loiter_note):
            return False
        if self.scenario.planner.path_model == "fitted":
            state = (state[0], self._heading_now(agent, state, t), state[2])
        new = self._entry_within_s(agent, order.waypoints, order.acceptance_m, order, state, horizon)
        if new is None:
            return False
        rest = remaining_path(flown.waypoints, state[0])
        acc = None if flown.acceptance_m is None else np.concatenate([[0.0], flown.acceptance_m[len(flown.waypoints)
                                                                                               - len(rest) + 1:]])
        return self._entry_within_s(agent, rest, acc, flown, state, None) is None

    def _entry_within_s(self, agent: int, wps, acceptance, order: MissionOrder, state, horizon_s: float | None):
        """Seconds of flight to the first blocked cell entered, flying ``wps`` (the first
        point where the aircraft is) and ``order``'s loiter from ``state`` for at most
        ``horizon_s`` (:func:`planner.loiter.first_entry_s`); None when none is entered.
        ``horizon_s`` None: the whole mission and a lap and a quarter of its loiter."""
        pc = self.scenario.planner
        speed, radius = float(self.speeds[agent]), float(self.turn_radii[agent])
        wps = np.vstack([np.asarray(state[0], dtype=float)[None, :], np.asarray(wps, dtype=float)[1:]])
        if len(wps) < 2:
            return None
        param2 = waypoint_param2(len(wps), order_acceptance_m=acceptance, waypoint_radius_m=pc.waypoint_radius_m,
                                 acceptance_radius_m=pc.acceptance_radius_m,
                                 vehicle_radius_known=self._models[agent] is not None)
        loiter_r = order.loiter_radius_m if order.loiter_radius_m is not None else float(self.loiter_radii[agent])
        lap_s = 1.25 * 2.0 * math.pi * max(loiter_r, radius) / speed
        track = fly_l1(wps, speed=speed, bank_limit_deg=math.degrees(math.atan(speed * speed / (G0 * radius))),
                       start_heading=float(state[1]), acceptance_m=param2, model=self._models[agent],
                       start_turn_rate=self.turn_rate(agent), max_time_s=horizon_s, loiter_radius_m=loiter_r,
                       loiter_direction=order.loiter_direction, loiter_time_s=lap_s if horizon_s is None else horizon_s)
        entry = first_entry_s(self.grid, track)
        return entry if entry is not None and (horizon_s is None or entry <= horizon_s) else None

    def _station_for(self, agent: int, aim: np.ndarray, state, wps: np.ndarray, acceptance):
        """The loiter over ``aim`` for an aircraft that joins it from outside
        (:func:`planner.loiter.plan_station`): straight into it from where the aircraft is
        when that is within three preferred radii of the aim, else at the end of ``wps``
        (the planned mission). The circle passes within half the acceptance radius of the
        aim, and keeps apart from the other agents' loiters at its altitude."""
        xy, heading, _ = state
        pc = self.scenario.planner
        sep = pc.min_separation_m
        taken = [c for a, c in self._loiters.items()
                 if a != agent and a not in self.lost and abs(self.altitudes[a] - self.altitudes[agent]) < sep]
        speed, radius = float(self.speeds[agent]), float(self.turn_radii[agent])
        bank = math.degrees(math.atan(speed * speed / (G0 * radius)))
        preferred = float(self.loiter_radii[agent])
        # A vehicle whose own loiter radius is wider than the plan's keeps to it.
        smallest = radius if preferred <= max(LOITER_RADIUS_FACTOR * radius, pc.acceptance_radius_m) + 1e-6 \
            else preferred
        param2 = waypoint_param2(len(wps), order_acceptance_m=acceptance, waypoint_radius_m=pc.waypoint_radius_m,
                                 acceptance_radius_m=pc.acceptance_radius_m,
                                 vehicle_radius_known=self._models[agent] is not None)
        kw = dict(speed=speed, bank_limit_deg=bank, heading=float(heading), turn_rate=self.turn_rate(agent),
                  model=self._models[agent])
        approaches = [Approach(wps, acceptance_m=param2, **kw)]
        if np.hypot(*(np.asarray(xy) - aim)) <= 3.0 * preferred:
            approaches.insert(0, Approach(np.vstack([xy, aim]), **kw))
        # Over the aim, within half the acceptance radius: on station too (a target that moves
        # on), so the circle passes over the target even where the estimate that counted it
        # reached was some way off (measured, 5-20 m on the street maps).
        loiter = plan_station(self.grid, approaches, turn_radius_m=smallest, radius_m=preferred,
                              reach_m=ARRIVE_FRACTION * pc.acceptance_radius_m, taken=taken, separation_m=sep)
        if len(approaches) == 1:
            loiter = replace(loiter, approach=1)
        self._loiters[agent] = (loiter.centre, loiter.radius_m, loiter.direction)
        self._station_aims[agent] = np.asarray(aim, dtype=float).copy()
        return loiter

    def _loiter_for(self, agent: int, aim: np.ndarray, leg_from: np.ndarray):
        """The loiter over ``aim``: off blocked cells where it can be, and apart from the
        loiters of the other agents at this agent's altitude (two aircraft never circle
        one circle at one altitude). A centre moved off the aim must keep the mission's
        last leg (from ``leg_from``) clear of blocked cells, or the loiter stays centred."""
        sep = self.scenario.planner.min_separation_m
        # Every other agent's last ordered loiter counts, in this replan's orders too (an
        # agent no longer assigned keeps its entry: conservative, never too close).
        taken = [c for a, c in self._loiters.items()
                 if a != agent and a not in self.lost and abs(self.altitudes[a] - self.altitudes[agent]) < sep]
        # The aircraft flies to the centre before circling: keep it inside the capture radius.
        reach = 0.8 * self.scenario.planner.acceptance_radius_m
        loiter = plan_loiter(self.grid, aim, min_radius_m=self.loiter_radii[agent], taken=taken, separation_m=sep,
                             max_offset_m=reach)
        ends = [tuple(int(v) for v in self.grid.geometry.world_to_cell(p)) for p in (leg_from, loiter.centre)]
        if not np.array_equal(loiter.centre, aim) and not segment_clear(self.grid, leg_from, loiter.centre,
                                                                          allow_cells=ends):
            loiter = plan_loiter(self.grid, aim, min_radius_m=self.loiter_radii[agent], taken=taken,
                                 separation_m=sep, max_offset_m=0.0)
        self._loiters[agent] = (loiter.centre, loiter.radius_m, loiter.direction)
        return loiter
