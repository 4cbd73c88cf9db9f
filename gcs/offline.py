"""The offline (lockstep) mission runner: the simulator's world and the brain in one
process, no sockets, deterministic for a seed.

This is the one module of ``gcs`` that imports ``vehicle_sim``: it is a composition root
that hands missions straight to the simulated aircraft and scans straight to the brain.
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

from planner.radar import RadarGeometry
from vehicle_sim.feed import encode_scan
from vehicle_sim.scenario import load_sim_scenario
from vehicle_sim.world import World

from .brain import Brain, BrainConfig, MissionOrder, ScanInput, VehicleState
from .brain.events import PolarPlots
from .evaluation import MissionJudge, TrackingScore, summarise
from .scenario import Scenario, load_scenario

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


def estimates_line(t: float, agents, targets) -> dict:
    """One line of the ``track`` output (DESIGN.md): labels and ``[x, vx, y, vy]``."""
    def row(e):
        return {"label": list(e.label), "x": round(float(e.mean[0]), 3), "y": round(float(e.mean[2]), 3),
                "vx": round(float(e.mean[1]), 3), "vy": round(float(e.mean[3]), 3),
                "r": round(float(e.existence), 4)}
    return {"t": round(float(t), 6), "agents": [row(e) for e in agents], "targets": [row(e) for e in targets]}


def _order_event(o: MissionOrder) -> dict:
    return {"t": round(o.t, 3), "kind": "mission", "agent": o.agent, "sysid": o.agent + 1, "target": o.target_id,
            "plan": o.plan_index, "reason": o.reason,
            "waypoints": [[round(float(x), 2), round(float(y), 2)] for x, y in o.waypoints]}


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
    sim_sc = load_sim_scenario(scenario_path)
    sc = load_scenario(scenario_path)
    seed = sc.run.seed if seed is None else int(seed)
    duration = sc.run.duration_s if duration_s is None else float(duration_s)
    world = World(sim_sc, seed=seed)
    n, m = world.n_agents, world.n_targets

    def oracle(t):
        alive = world.target_alive
        ids = tuple(int(j) for j in np.flatnonzero(alive))
        return (ids, world.target_xy[alive].copy(), world.target_velocity[alive].copy(),
                world.agent_xy.copy(), world.agent_heading.copy(), world.agent_alive.copy())

    # The trackers' stream is separate from the world's, so truth planning and tracking
    # runs of the same seed see the same world.
    # A radar's scans reach the brain as its plots (range, azimuth), as the live ground
    # station's ASTERIX feed hands them over.
    radar = RadarGeometry(sc.radar, sc.mission.area.origin) if sc.radar is not None else None
    brain = Brain(sc, rng=np.random.default_rng([seed, 0x6C4D]), config=brain_config, grid=world.grid,
                  truth_oracle=oracle if truth_planning else None)
    judge = MissionJudge(n, m, radius_m=sc.planner.acceptance_radius_m)
    score_agents, score_targets = TrackingScore(), TrackingScore()
    run = OfflineRun(metrics={}, grid=world.grid, scenario=sc)
    flown = np.zeros(n)
    last_xy = world.agent_xy.copy()
    brain_s: list[float] = []
    t_wall0 = time.perf_counter()

    def apply(orders):
        for o in orders:
            if world.agent_alive[o.agent]:
                # Item 0 of a mission is home, not flown: the world takes items 1.. .
                world.set_mission(o.agent, o.waypoints[1:])
            run.orders.append(o)
            run.events.append(_order_event(o))

    t0 = time.perf_counter()
    apply(brain.start(0.0))
    brain_s.append(time.perf_counter() - t0)
    n_ticks = int(math.floor(duration / TELEMETRY_PERIOD_S + 1e-9))
    n_replans_seen = len(brain.replans)
    for tick in range(1, n_ticks + 1):
        world.run_until(tick * TELEMETRY_PERIOD_S)
        t = world.t
        xy = world.agent_xy
        flown += np.hypot(*(xy - last_xy).T) * world.agent_alive
        last_xy = xy.copy()
        scans = world.drain_scans()
        truths = world.drain_truth()  # the true state at each scan's instant, one per scan
        for s, snap in zip(scans, truths):
            t0 = time.perf_counter()
            orders = brain.on_scan(_scan_input(s, radar))
            brain_s.append(time.perf_counter() - t0)
            apply(orders)
            truth_agents = {a["id"]: np.array([a["x"], a["y"]]) for a in snap["agents"] if a["alive"]}
            truth_targets = {g["id"]: np.array([g["x"], g["y"]]) for g in snap["targets"] if g["alive"]}
            score_agents.update(s.t, {e.label: e.position for e in brain.agent_estimates}, truth_agents)
            score_targets.update(s.t, {e.label: e.position for e in brain.target_estimates}, truth_targets)
            line = estimates_line(s.t, brain.agent_estimates, brain.target_estimates)
            run.events.append({"kind": "estimates", **line})
            if keep_history:
                run.feed_lines.append(encode_scan(s, sensor=sim_sc.sensor.name).decode())
                run.truth_lines.append(snap)
                run.estimates.append(line)
                run.scans.append((s.t, s.detections.copy(), s.source < 0))
                run.truth.append({
                    "t": s.t,
                    "agents": np.array([[a["x"], a["y"]] for a in snap["agents"]]).reshape(-1, 2),
                    "agent_alive": np.array([a["alive"] for a in snap["agents"]], dtype=bool),
                    "targets": np.array([[g["x"], g["y"]] for g in snap["targets"]]).reshape(-1, 2),
                    "target_alive": np.array([g["alive"] for g in snap["targets"]], dtype=bool)})
        for rec in brain.replans[n_replans_seen:]:
            run.events.append({"t": round(rec.t, 3), "kind": "replan", "plan": rec.plan_index, "reasons": list(rec.reasons),
                               "assignments": [[a, tid] for a, tid in rec.assignments], "kept": rec.kept_previous,
                               "compute_ms": round(rec.compute_s * 1e3, 2)})
        n_replans_seen = len(brain.replans)
        alive = world.agent_alive
        for i in range(n):
            if alive[i]:
                brain.on_vehicle_state(VehicleState(i, t, float(xy[i, 0]), float(xy[i, 1]),
                                                    float(world.agent_heading[i])))
        ids, est_xy, _ = brain.live_targets(t)
        est = dict(zip(ids, est_xy))
        assigned = np.array([judge.true_target_of(brain.assignment[i], est.get(brain.assignment[i]),
                                                  world.target_xy, world.target_alive)
                             if i in brain.assignment else -1 for i in range(n)])
        judge.update(t, assigned, world.agent_xy, alive, world.target_xy, world.target_alive)
        if judge.complete:
            break
    wall = time.perf_counter() - t_wall0
    sim_t = world.t
    safety = world.safety_summary()
    per_scan = np.array(brain_s[1:]) if len(brain_s) > 1 else np.zeros(1)
    run.replans = list(brain.replans)
    run.metrics = {
        "seed": seed,
        "truth_planning": truth_planning,
        "completed": judge.complete,
        "t_complete_s": None if not judge.complete else round(judge.t_complete, 3),
        "capture_t_s": [None if np.isnan(v) else round(float(v), 3) for v in judge.capture_t],
        "path_flown_m": [round(float(v), 1) for v in flown],
        "obstacle_entries": int(len(safety.get("obstacle_entries", []))),
        "replans": len(brain.replans) - 1,
        "agents": score_agents.summary(),
        "targets": score_targets.summary(),
        "brain_s_per_scan_median": float(np.median(per_scan)),
        "brain_s_per_scan_max": float(np.max(per_scan)),
        "sim_time_s": round(sim_t, 3),
        "wall_s": round(wall, 3),
        "real_time_factor": round(sim_t / wall, 2) if wall > 0 else None,
        "brain_real_time_factor": round(sim_t / max(float(np.sum(brain_s)), 1e-9), 2),
        "lost_agents": sorted(int(i) for i in brain.lost),
        "killed_agents": {str(k): v for k, v in world.killed_at.items()},
    }
    run.metrics["ospa_series"] = {"t": score_targets.t, "agents": score_agents.ospa, "targets": score_targets.ospa,
                                  "agents_ospa2": score_agents.ospa2, "targets_ospa2": score_targets.ospa2,
                                  "agents_card": [score_agents.n_est, score_agents.n_true],
                                  "targets_card": [score_targets.n_est, score_targets.n_true]}
    return run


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
    return {
        "n_runs": len(runs),
        "completion_rate": len(done) / len(runs) if runs else None,
        "t_complete_s": summarise([r["t_complete_s"] for r in done]),
        "replans": summarise([r["replans"] for r in runs]),
        "obstacle_entries": summarise([r["obstacle_entries"] for r in runs]),
        "path_flown_m": summarise([float(np.mean(r["path_flown_m"])) for r in runs]),
        "targets_ospa_m": summarise([r["targets"]["ospa_mean_m"] for r in runs]),
        "targets_ospa2_m": summarise([r["targets"]["ospa2_mean_m"] for r in runs]),
        "targets_card_error": summarise([r["targets"]["cardinality_error_mean"] for r in runs]),
        "agents_ospa_m": summarise([r["agents"]["ospa_mean_m"] for r in runs]),
        "agents_ospa2_m": summarise([r["agents"]["ospa2_mean_m"] for r in runs]),
        "agents_card_error": summarise([r["agents"]["cardinality_error_mean"] for r in runs]),
        "brain_s_per_scan": summarise([r["brain_s_per_scan_median"] for r in runs]),
        "real_time_factor": summarise([r["real_time_factor"] for r in runs]),
    }


def write_run_folder(run: OfflineRun, out_dir: Path, scenario_path) -> None:
    """The run folder of DESIGN.md, less the tlogs (no MAVLink offline): the scenario,
    ``feed.jsonl``, ``truth.jsonl``, ``events.jsonl`` (report and metrics come from
    :func:`gcs.report.write_report`)."""
    out_dir = Path(out_dir)
    out_dir.mkdir(parents=True, exist_ok=True)
    (out_dir / "scenario.toml").write_text(Path(scenario_path).read_text())
    (out_dir / "feed.jsonl").write_text("".join(line + "\n" for line in run.feed_lines))
    (out_dir / "truth.jsonl").write_text("".join(json.dumps(t) + "\n" for t in run.truth_lines))
    with open(out_dir / "events.jsonl", "w") as f:
        for e in run.events:
            f.write(json.dumps(e) + "\n")
