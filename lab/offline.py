"""The offline (lockstep) mission runner: the simulator's world and the brain in one
process, no sockets, deterministic for a seed.

A lab composition root: it hands missions straight to the simulated aircraft
(``vehicle_sim``) and scans straight to the ground station's brain (``gcs.brain``).
Telemetry is delivered at 4 Hz (as the simulated vehicles send ``GLOBAL_POSITION_INT``),
scans at the sensor's rate, both on simulated time, so a run takes as long as the CPU
needs and not a second more.
"""

from __future__ import annotations

import json
import math
import time
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from gcs.brain import Brain, BrainConfig, ScanInput, VehicleState
from gcs.brain.records import ObstacleReport, PolarPlots
from gcs.live.ground_start import GroundStartConfig, takeoff_run_m
from gcs.missions import waypoint_param2
from gcs.runfolder import RunRecord, mission_event, order_churn, replan_event, track_line
from gcs.scenario import Scenario, load_scenario
from planner.danger import DangerMeter
from planner.fence import plan_fence
from planner.mission import agent_altitudes
from planner.radar import RadarGeometry
from vehicle_sim.feed import encode_sim_obstacle, encode_sim_scan
from vehicle_sim.fence import FenceZones
from vehicle_sim.scenario import load_sim_scenario
from vehicle_sim.sensor import ObstacleMessage
from vehicle_sim.world import World

from .evaluation import MissionJudge, TrackingScore, UnknownTargetJudge, summarise

__all__ = ["OfflineRun", "run_offline", "run_seeds"]

TELEMETRY_PERIOD_S = 0.25


@dataclass
class OfflineRun:
    """Everything one run produced (what the report and the tests read).

    Attributes
    ----------
    metrics : dict
        JSON-ready metrics of the run.
    truth : list of dict
        Per scan: true agent and target positions (``t``, ``agents``, ``targets``).
    scans : list of (t, detections (K, 2), clutter mask (K,))
    estimates : list of dict
        Per scan: the two trackers' estimates (the ``track`` output format).
    orders : list of MissionOrder
    replans : list of ReplanRecord
    events : list of dict
        The ``events.jsonl`` lines.
    """

    metrics: dict
    truth: list = field(default_factory=list)
    scans: list = field(default_factory=list)
    estimates: list = field(default_factory=list)
    orders: list = field(default_factory=list)
    replans: list = field(default_factory=list)
    events: list = field(default_factory=list)
    feed_lines: list = field(default_factory=list)
    truth_lines: list = field(default_factory=list)
    grid: object = None
    scenario: Scenario | None = None
    obstacle_entries: list = field(default_factory=list)

    def record(self) -> RunRecord:
        """What the report reads."""
        return RunRecord(scenario=self.scenario, grid=self.grid, metrics=self.metrics, orders=self.orders,
                         scans=self.scans, estimates=self.estimates, truth=self.truth,
                         obstacle_entries=self.obstacle_entries)


def run_offline(scenario_path, *, seed: int | None = None, truth_planning: bool = False,
                brain_config: BrainConfig | None = None, duration_s: float | None = None,
                keep_history: bool = True) -> OfflineRun:
    """Fly one mission in lockstep.

    Parameters
    ----------
    scenario_path : path
    seed : int, optional
        Overrides the scenario's ``[run] seed`` (the world's and the trackers' streams).
    truth_planning : bool
        Plan on true positions instead of the trackers' estimates.
    brain_config : BrainConfig, optional
    duration_s : float, optional
        Overrides ``[run] duration_s``.
    keep_history : bool
        Keep per-scan truth, scans and estimates (for the report); off for long sweeps.

    Returns
    -------
    OfflineRun
    """
    lockstep = _Lockstep(scenario_path, seed=seed, truth_planning=truth_planning, brain_config=brain_config,
                         keep_history=keep_history)
    duration = lockstep.sc.run.duration_s if duration_s is None else float(duration_s)
    lockstep.fly(duration)
    return lockstep.result()


class _Lockstep:
    """One offline mission: the world, the brain, the judges; one method per step."""

    def __init__(self, scenario_path, *, seed, truth_planning: bool, brain_config, keep_history: bool) -> None:
        self.sim_sc = load_sim_scenario(scenario_path)
        sc = self.sc = load_scenario(scenario_path)
        self.seed = sc.run.seed if seed is None else int(seed)
        self.truth_planning, self.keep_history = truth_planning, keep_history
        world = self.world = World(self.sim_sc, seed=self.seed)
        self.n = world.n_agents
        # The world flies every target, the brain knows the listed ones ([[targets]] known):
        # the schema lists the unknown ones last, so the brain's ids 0..n_listed-1 are the
        # world's too, and the world's ids from n_listed on are targets only the feed shows.
        self.n_listed = len(sc.mission.targets)
        listed = np.array([t.known for t in self.sim_sc.mission.targets], dtype=bool)
        self.altitudes = agent_altitudes(sc.mission, sc.planner)
        # A radar's scans reach the brain as its plots (range, azimuth), as the live ground
        # station's ASTERIX feed hands them over.
        self.radar = RadarGeometry(sc.radar, sc.mission.area.origin) if sc.radar is not None else None
        # The trackers' stream is separate from the world's, so truth planning and tracking
        # runs of the same seed see the same world.
        # The simulated autopilot joins a loiter from outside under L1 guidance (ArduPlane's),
        # and flies to its centre first under pursuit (the paper's): the brain plans for it.
        self.brain = Brain(sc, rng=np.random.default_rng([self.seed, 0x6C4D]), config=brain_config, grid=world.grid,
                           truth_oracle=self._oracle if truth_planning else None,
                           loiter_entry="capture" if self.sim_sc.sim.guidance == "l1" else "centre")
        self.judge = MissionJudge(self.n, world.n_targets, radius_m=sc.planner.acceptance_radius_m, listed=listed)
        self.unknown = UnknownTargetJudge(np.flatnonzero(~listed), n_listed=self.n_listed,
                                          radius_m=sc.planner.acceptance_radius_m)
        self.score_agents, self.score_targets = TrackingScore(), TrackingScore()
        self.run = OfflineRun(metrics={}, grid=world.grid, scenario=sc)
        self.flown = np.zeros(self.n)
        # Metres flown inside each [[danger]] zone while it is active, per agent.
        self.danger = DangerMeter(world.grid.geometry, sc.mission.danger, self.n) if sc.mission.danger else None
        self.last_xy = world.agent_xy.copy()
        self.brain_s: list[float] = []
        self.replans_seen = 0
        self.t_wall0 = time.perf_counter()
        # Aircraft parked at the start are armed and take off once ready, as the live ground
        # station does (gcs.live.ground_start), on simulated time: their missions wait.
        self.ground_cfg = GroundStartConfig()
        self.on_ground = {int(i) for i in np.flatnonzero(world.ground.on_ground)}
        self.held: dict[int, object] = {}          # agent on the ground -> its latest order
        self.given_up: dict[int, str] = {}
        for i in sorted(self.on_ground):
            self.brain.set_takeoff(i, takeoff_run_m(float(self.altitudes[i]), self.ground_cfg.takeoff_pitch_deg))
        # Each aircraft's fence, as the live ground station sets it up ([run] fence), enabled;
        # what the aircraft decide by themselves (a breach's RTL, a battery failsafe, the
        # pilot) releases them from the brain as the live run's ControlWatch does.
        if sc.run.fence != "none":
            plan = plan_fence(world.grid, obstacles=sc.run.fence == "area+obstacles", margin_m=sc.run.fence_margin_m)
            zones = FenceZones(inclusion=(plan.inclusion,), exclusion=tuple(plan.exclusions))
            for i in range(self.n):
                world.set_fence(i, zones)
                world.set_parameter(i, "FENCE_ENABLE", 1)
        self.events_seen = 0
        self.released: dict[int, str] = {}
        self.released_t: dict[int, float] = {}     # agent -> simulated time it was last released
        self.found: dict[int, dict] = {}           # target id not in the scenario -> when and what it was

    def _oracle(self, t):
        world = self.world
        # Truth of the listed targets only: an unknown target is for the feed to reveal.
        alive = world.target_alive & (np.arange(world.n_targets) < self.n_listed)
        ids = tuple(int(j) for j in np.flatnonzero(alive))
        return (ids, world.target_xy[alive].copy(), world.target_velocity[alive].copy(),
                world.agent_xy.copy(), world.agent_heading.copy(), world.agent_alive.copy())

    def apply(self, orders) -> None:
        for o in orders:
            if o.agent in self.on_ground:
                self.held[o.agent] = o          # flown once it is airborne (start_ground)
            elif self.world.agent_alive[o.agent]:
                # Item 0 of a mission is home, not flown: the world takes items 1.. .
                kw = {} if o.loiter_radius_m is None else {"loiter_radius_m": float(o.loiter_radius_m),
                                                           "loiter_direction": int(o.loiter_direction)}
                # What the live ground station writes into param2 (gcs/missions/items.py), for
                # a vehicle whose parameters it has not read (the offline brain reads none).
                pc = self.sc.planner
                kw["acceptance_m"] = waypoint_param2(len(o.waypoints), order_acceptance_m=o.acceptance_m,
                                                     waypoint_radius_m=pc.waypoint_radius_m,
                                                     acceptance_radius_m=pc.acceptance_radius_m,
                                                     vehicle_radius_known=False)[1:]
                self.world.set_mission(o.agent, o.waypoints[1:], alt_m=float(self.altitudes[o.agent]), **kw)
            self.run.orders.append(o)
            self.run.events.append(mission_event(o))

    def fly(self, duration: float) -> None:
        """Telemetry ticks until ``duration`` or the mission is complete."""
        t0 = time.perf_counter()
        self.apply(self.brain.start(0.0))
        self.brain_s.append(time.perf_counter() - t0)
        self.replans_seen = len(self.brain.replans)
        world = self.world
        for tick in range(1, int(math.floor(duration / TELEMETRY_PERIOD_S + 1e-9)) + 1):
            world.run_until(tick * TELEMETRY_PERIOD_S)
            self.watch_autopilots()      # before the tick's scans: a released agent gets nothing
            xy = world.agent_xy
            self.flown += np.hypot(*(xy - self.last_xy).T) * world.agent_alive
            if self.danger is not None:
                self.danger.add(world.t, self.last_xy, xy, world.agent_alive)
            self.last_xy = xy.copy()
            # The feed in its order (pop-up obstacle reports among the scans), with the true
            # state at each scan's instant, one per scan.
            truths = iter(world.drain_truth())
            for msg in world.drain_feed():
                if isinstance(msg, ObstacleMessage):
                    self.on_obstacle(msg)
                else:
                    self.on_scan(msg, next(truths))
            for rec in self.brain.replans[self.replans_seen:]:
                self.run.events.append(replan_event(rec))
            self.replans_seen = len(self.brain.replans)
            self.telemetry(world.t, xy)
            if self.on_ground:
                self.start_ground(world.t)
            if self.judge_tick(world.t):
                return

    def watch_autopilots(self) -> None:
        """The aircraft's own mode changes (fence breach, failsafe, pilot) since the last tick:
        one that left AUTO is released from the brain, one back in AUTO rejoins."""
        events = self.world.safety.autopilot_records()
        for ev in events[self.events_seen:]:
            i, mode = int(ev["agent"]), ev.get("mode")
            if mode is None:
                continue
            if mode != "AUTO" and i not in self.released:
                why = f"left its mission for {mode}" + (f' after "{ev["text"]}"' if ev.get("text") else "")
                self.released[i] = why
                self.released_t[i] = float(ev["t"])
                self.brain.on_control(i, commandable=False, t=float(ev["t"]), why=why)
            elif mode == "AUTO" and i in self.released:
                del self.released[i]
                self.brain.on_control(i, commandable=True, t=float(ev["t"]), why="back in AUTO")
        self.events_seen = len(events)

    def start_ground(self, t: float) -> None:
        """Aircraft on the ground: armed and started once ready; given their mission once
        airborne; given up after the ready timeout (simulated seconds here)."""
        world, g, cfg = self.world, self.world.ground, self.ground_cfg
        for i in sorted(self.on_ground):
            if g.parked(i) and not g.armed[i]:
                if world.arm(i) is None:
                    world.takeoff(i, alt_m=float(self.altitudes[i]), pitch_deg=cfg.takeoff_pitch_deg, seq=1)
                elif t > cfg.ready_timeout_s:
                    why = f"not armed {cfg.ready_timeout_s:.0f} s after the start ({g.prearm_failure(i, t)})"
                    self.brain.on_control(i, commandable=False, t=t, why=why)
                    self.given_up[i] = why
                    self.on_ground.discard(i)
            elif g.airborne[i]:
                self.on_ground.discard(i)
                self.brain.set_takeoff(i, None)      # planned again from where it is
                o = self.held.pop(i, None)
                if o is None:
                    world.loiter(i)                  # no target yet: circle where it is
                    continue
                self.apply([o])
                self.run.orders.pop()                # recorded once, when it was ordered
                self.run.events.pop()

    def on_obstacle(self, msg: ObstacleMessage) -> None:
        """A pop-up obstacle the sensor reported: the brain blocks its cells and replans the
        agents it touches at its next check, as the live ground station does with the feed's
        ``obstacle`` message; recorded as the live run's ``obstacle`` event."""
        report = ObstacleReport(t=float(msg.t), rect_m=np.array(msg.rect, dtype=float), source="feed", name=msg.id)
        out = self.brain.add_obstacle(report)
        if self.keep_history:       # feed.jsonl has it where it arrived, as a live run's
            self.run.feed_lines.append(encode_sim_obstacle(msg, sensor=self.sim_sc.sensor.name).decode())
        self.run.events.append({"kind": "obstacle", "t": float(msg.t), "source": "feed", "name": msg.id,
                                "rect": [float(v) for v in msg.rect], "feed_t": float(msg.t), "cells": out["cells"],
                                "touched": [a + 1 for a in out["touched"]], "inside": [a + 1 for a in out["inside"]]})

    def on_scan(self, s, snap: dict) -> None:
        brain, run = self.brain, self.run
        t0 = time.perf_counter()
        orders = brain.on_scan(_scan_input(s, self.radar))
        self.brain_s.append(time.perf_counter() - t0)
        self.apply(orders)
        truth_agents = {a["id"]: np.array([a["x"], a["y"]]) for a in snap["agents"] if a["alive"]}
        truth_targets = {g["id"]: np.array([g["x"], g["y"]]) for g in snap["targets"] if g["alive"]}
        self.score_agents.update(s.t, {e.label: e.position for e in brain.agent_estimates}, truth_agents)
        self.score_targets.update(s.t, {e.label: e.position for e in brain.target_estimates}, truth_targets)
        line = track_line(s.t, brain.agent_estimates, brain.target_estimates, target_ids=brain.target_ids_by_label())
        run.events.append({"kind": "estimates", **line})
        if self.keep_history:
            run.feed_lines.append(encode_sim_scan(s, sensor=self.sim_sc.sensor.name)[0].decode())
            run.truth_lines.append(snap)
            run.estimates.append(line)
            run.scans.append((s.t, s.detections.copy(), s.source < 0))
            run.truth.append({
                "t": s.t,
                "agents": np.array([[a["x"], a["y"]] for a in snap["agents"]]).reshape(-1, 2),
                "agent_alive": np.array([a["alive"] for a in snap["agents"]], dtype=bool),
                "targets": np.array([[g["x"], g["y"]] for g in snap["targets"]]).reshape(-1, 2),
                "target_alive": np.array([g["alive"] for g in snap["targets"]], dtype=bool)})

    def telemetry(self, t: float, xy: np.ndarray) -> None:
        world = self.world
        for i in range(self.n):
            if world.agent_alive[i]:
                self.brain.on_vehicle_state(VehicleState(i, t, float(xy[i, 0]), float(xy[i, 1]),
                                                         float(world.agent_heading[i])))

    def judge_tick(self, t: float) -> bool:
        """Score captures against truth; True when the mission is complete."""
        brain, world = self.brain, self.world
        ids, est_xy, _ = brain.live_targets(t)
        est = dict(zip(ids, est_xy))
        assigned = np.array([self.judge.true_target_of(brain.assignment[i], est.get(brain.assignment[i]),
                                                       world.target_xy, world.target_alive)
                             if i in brain.assignment else -1 for i in range(self.n)])
        self.judge.update(t, assigned, world.agent_xy, world.agent_alive, world.target_xy, world.target_alive)
        if self.unknown.unknown:
            self.unknown.update(t, [brain.assignment.get(i, -1) for i in range(self.n)], assigned, world.agent_xy,
                                world.agent_alive, world.target_xy, world.target_alive)
        for tid, t_conf, xy in brain.found_targets():
            if tid not in self.found:
                # What it was when confirmed (this tick, within 0.25 s): the true target within
                # the judge's gate of the estimate, or -1 (a false target, clutter-born).
                self.found[tid] = {"id": tid, "t_confirmed_s": round(t_conf, 3), "x": round(float(xy[0]), 1),
                                   "y": round(float(xy[1]), 1), "true_target": self.judge.true_target_of(
                                       tid, xy, world.target_xy, world.target_alive)}
                self.unknown.on_found(tid, t_conf, self.found[tid]["true_target"])
        # With unknown targets the run goes on after completion (of the listed targets) until
        # each is reached or gone: whether the found ones get reached is what is measured.
        return self.judge.complete and self.unknown.settled(t, world.targets.t_death)

    def result(self) -> OfflineRun:
        wall = time.perf_counter() - self.t_wall0
        brain, world, judge, run = self.brain, self.world, self.judge, self.run
        sim_t = world.t
        safety = world.safety_summary()
        per_scan = np.array(self.brain_s[1:]) if len(self.brain_s) > 1 else np.zeros(1)
        sa, st = self.score_agents, self.score_targets
        run.replans = list(brain.replans)
        run.obstacle_entries = list(safety["obstacle_entries"])
        run.metrics = {
            "seed": self.seed,
            "truth_planning": self.truth_planning,
            "completed": judge.complete,
            "t_complete_s": None if not judge.complete else round(judge.t_complete, 3),
            "capture_t_s": [None if np.isnan(v) else round(float(v), 3) for v in judge.capture_t],
            **_found_metrics(self.found, brain.replans),
            **(_unknown_metrics(self.unknown, world.targets.t_birth) if self.unknown.unknown else {}),
            "path_flown_m": [round(float(v), 1) for v in self.flown],
            **({"danger": self.danger.metrics()} if self.danger is not None else {}),
            "obstacle_entries": int(len(safety.get("obstacle_entries", []))),
            "obstacle_entries_transit": safety["obstacle_entries_transit"],
            "obstacle_entries_station": safety["obstacle_entries_station"],
            "obstacle_time_transit_s": safety["obstacle_time_transit_s"],
            "obstacle_depth_transit_max_m": safety["obstacle_depth_transit_max_m"],
            "min_separation_3d_m": safety["separation"]["min_3d_m"],
            "time_below_separation_s": safety["separation"]["time_below_s"],
            "min_separation_m": safety["separation"]["min_separation_m"],
            **order_churn(run.orders, n_vehicles=self.n, duration_s=sim_t),
            "replans": len(brain.replans) - 1,
            "agents": sa.summary(),
            "targets": st.summary(),
            "brain_s_per_scan_median": float(np.median(per_scan)),
            "brain_s_per_scan_max": float(np.max(per_scan)),
            "sim_time_s": round(sim_t, 3),
            "wall_s": round(wall, 3),
            "real_time_factor": round(sim_t / wall, 2) if wall > 0 else None,
            "brain_real_time_factor": round(sim_t / max(float(np.sum(self.brain_s)), 1e-9), 2),
            "lost_agents": sorted(int(i) for i in brain.lost),
            "killed_agents": {str(k): v for k, v in world.killed_at.items()},
            "fence_breaches": safety.get("fence_breaches", []),
            "released_agents": {str(k): v for k, v in self.released.items()},
            "released_t_s": {str(k): round(v, 3) for k, v in self.released_t.items() if k in self.released},
            "ground_start": [g for g in safety.get("ground", []) if g["on_ground"]],
            "given_up_agents": {str(k): v for k, v in self.given_up.items()},
            "ospa_series": {"t": st.t, "agents": sa.ospa, "targets": st.ospa,
                            "agents_ospa2": sa.ospa2, "targets_ospa2": st.ospa2,
                            "agents_card": [sa.n_est, sa.n_true], "targets_card": [st.n_est, st.n_true]},
        }
        return run


def _found_metrics(found: dict[int, dict], replans) -> dict:
    """``found_targets``: each target the scenario did not list that the brain confirmed
    (``id``, ``t_confirmed_s``, its estimate ``x``, ``y`` then, ``true_target``: the true
    target it was then, -1 for none, and ``assigned``: whether any plan gave it an agent);
    ``found_targets_count``, and ``found_false_assigned``: how many of those with no true
    target got an agent."""
    assigned = {tid for rec in replans for _, tid in rec.assignments}
    rows = [{**found[k], "assigned": k in assigned} for k in sorted(found)]
    return {"found_targets": rows, "found_targets_count": len(rows),
            "found_false_assigned": sum(1 for r in rows if r["true_target"] < 0 and r["assigned"])}


def _unknown_metrics(judge: UnknownTargetJudge, t_birth) -> dict:
    """``unknown_targets``: per target the scenario did not give the ground station
    (``[[targets]] known = false``), :meth:`UnknownTargetJudge.metrics`; and
    ``unknown_found_reached``: how many of them were found and reached. Only in runs that
    have such targets."""
    rows = judge.metrics(t_birth)
    return {"unknown_targets": rows, "unknown_found_reached": sum(1 for r in rows if r["found_reached"])}


def _scan_input(s, radar: RadarGeometry | None) -> ScanInput:
    """The brain's input of a simulated scan; with the radar's polar plots for a radar."""
    if radar is None:
        return ScanInput(s.t, s.seq, s.detections)
    rng, az = radar.mission_polar(s.detections)
    polar = PolarPlots(radar.xy, rng, az, radar.radar.sigma_range_m, radar.radar.sigma_azimuth_rad)
    return ScanInput(s.t, s.seq, polar.cartesian(), polar=polar)


def run_seeds(scenario_path, *, seeds, truth_planning: bool = False, brain_config: BrainConfig | None = None,
              duration_s: float | None = None, progress=None) -> dict:
    """Runs over several seeds and their summary (mean, median, 90 % interval)."""
    runs = []
    for s in seeds:
        r = run_offline(scenario_path, seed=s, truth_planning=truth_planning, brain_config=brain_config,
                        duration_s=duration_s, keep_history=False)
        m = dict(r.metrics)
        m.pop("ospa_series", None)
        runs.append(m)
        if progress is not None:
            progress(m)
    return {"runs": runs, "summary": summarise_runs(runs)}


def summarise_runs(runs: list[dict]) -> dict:
    done = [r for r in runs if r["completed"]]
    out = {
        "n_runs": len(runs),
        "completion_rate": len(done) / len(runs) if runs else None,
        "t_complete_s": summarise([r["t_complete_s"] for r in done]),
        "replans": summarise([r["replans"] for r in runs]),
        "obstacle_entries": summarise([r["obstacle_entries"] for r in runs]),
        "obstacle_entries_transit": summarise([r["obstacle_entries_transit"] for r in runs]),
        "obstacle_entries_station": summarise([r["obstacle_entries_station"] for r in runs]),
        "min_separation_3d_m": summarise([r["min_separation_3d_m"] for r in runs]),
        "time_below_separation_s": summarise([r["time_below_separation_s"] for r in runs]),
        "target_switches_per_agent_min": summarise([r["target_switches_per_agent_min"] for r in runs]),
        "uploads_per_vehicle_min": summarise([r["uploads_per_vehicle_min"] for r in runs]),
        "path_flown_m": summarise([float(np.mean(r["path_flown_m"])) for r in runs]),
        "targets_ospa_m": summarise([r["targets"]["ospa_mean_m"] for r in runs]),
        "targets_ospa2_m": summarise([r["targets"]["ospa2_mean_m"] for r in runs]),
        "targets_card_error": summarise([r["targets"]["cardinality_error_mean"] for r in runs]),
        "agents_ospa_m": summarise([r["agents"]["ospa_mean_m"] for r in runs]),
        "agents_ospa2_m": summarise([r["agents"]["ospa2_mean_m"] for r in runs]),
        "agents_card_error": summarise([r["agents"]["cardinality_error_mean"] for r in runs]),
        # Older per-seed files (resumed runs) have no identity switches: left out.
        "agents_identity_switches": summarise([r["agents"]["identity_switches"] for r in runs
                                               if "identity_switches" in r["agents"]]),
        "targets_identity_switches": summarise([r["targets"]["identity_switches"] for r in runs
                                                if "identity_switches" in r["targets"]]),
        # Older per-seed files (resumed runs) have no found targets: left out.
        "found_targets": summarise([r["found_targets_count"] for r in runs if "found_targets_count" in r]),
        "found_false_assigned": summarise([r["found_false_assigned"] for r in runs if "found_false_assigned" in r]),
        "brain_s_per_scan": summarise([r["brain_s_per_scan_median"] for r in runs]),
        "real_time_factor": summarise([r["real_time_factor"] for r in runs]),
    }
    # Runs with targets the ground station was not told of: the share of those found and
    # reached (absent otherwise, so the summaries of other scenarios stay as they were).
    unknown = [u for r in runs for u in r.get("unknown_targets", ())]
    if unknown:
        out["unknown_targets"] = len(unknown)
        out["unknown_found_share"] = sum(u["found"] for u in unknown) / len(unknown)
        out["unknown_found_reached_share"] = sum(u["found_reached"] for u in unknown) / len(unknown)
    return out


def write_run_folder(run: OfflineRun, out_dir: Path, scenario_path) -> None:
    """The run folder (:mod:`gcs.runfolder`), less what only a live run has (tlogs, the
    journal): the scenario, ``feed.jsonl``, ``truth.jsonl``, ``events.jsonl`` (report and
    metrics come from :func:`gcs.report.write_report`)."""
    out_dir = Path(out_dir)
    out_dir.mkdir(parents=True, exist_ok=True)
    (out_dir / "scenario.toml").write_text(Path(scenario_path).read_text())
    (out_dir / "feed.jsonl").write_text("".join(line + "\n" for line in run.feed_lines))
    (out_dir / "truth.jsonl").write_text("".join(json.dumps(t) + "\n" for t in run.truth_lines))
    with open(out_dir / "events.jsonl", "w") as f:
        for e in run.events:
            f.write(json.dumps(e) + "\n")
