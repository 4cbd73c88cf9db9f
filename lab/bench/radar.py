"""Radar benchmark: ASTERIX plots fused in polar coordinates against plots converted to ENU
with a fixed covariance; decode throughput.

The simulated radar of a radar scenario (default ``scenarios/radar-horizontal.toml``) is
played through the whole wire path: the simulator's CAT034/CAT048 encoder, then the ground
station's ASTERIX adapter (decoding, grouping by north marker, slant-to-ground range,
change of frame). The missions are planned on the truth (the brain's truth oracle), so
every tracker below sees the same flights and the same scans:

* ``polar``: both GLMB filters with the range-bearing EKF model
  (:mod:`tracker.range_bearing`), each plot with its own covariance (``sigma_range`` along
  the line of sight, ``range * sigma_azimuth`` across it);
* ``ENU, sigma S``: the same plots' ENU positions with the linear position model and a
  fixed isotropic noise of ``S`` metres (the scenario's ``sigma_meas_m`` and others).

Agent plots are removed from the target filters' input with the agents' true positions
(as telemetry would give them). Columns: mean OSPA (c = 100 m, p = 1) of the targets and
of the agents over the scans, target OSPA(2) (10-scan window), mean absolute target
cardinality error, median milliseconds per scan (both filters). Below the table: the
adapter's throughput in plots per second (decoding, grouping and geometry), and the
decoder's alone.
"""

from __future__ import annotations

import argparse
import dataclasses
import math
import statistics
import time
from pathlib import Path

import numpy as np

__all__ = ["main", "run_case"]

DEFAULT_SCENARIO = Path(__file__).resolve().parents[2] / "scenarios" / "radar-horizontal.toml"
TELEMETRY_PERIOD_S = 0.25


def run_case(scenario_path, *, seed: int, duration_s: float, sigmas=(10.0, 25.0, 40.0)) -> dict:
    """One seed: every tracker's scores and the adapter's timings (JSON-ready)."""
    from gcs.brain import Brain, ScanInput
    from gcs.brain.trackers import TrackerPair
    from gcs.feeds import AsterixFeedAdapter
    from gcs.feeds.asterix_codec import decode_datagram
    from gcs.scenario import load_scenario
    from vehicle_sim.asterix import AsterixEncoder
    from vehicle_sim.scenario import load_sim_scenario
    from vehicle_sim.world import World

    from ..evaluation import TrackingScore

    sim_sc = load_sim_scenario(scenario_path)
    sc = load_scenario(scenario_path)
    if sc.radar is None:
        raise ValueError(f"{scenario_path}: not a radar scenario ([sensor] kind = \"radar\")")
    world = World(sim_sc, seed=seed)
    bounds = sc.mission.area.bounds_m

    def oracle(t):
        alive = world.target_alive
        ids = tuple(int(j) for j in np.flatnonzero(alive))
        return (ids, world.target_xy[alive].copy(), world.target_velocity[alive].copy(),
                world.agent_xy.copy(), world.agent_heading.copy(), world.agent_alive.copy())

    planner_brain = Brain(sc, rng=np.random.default_rng([seed, 1]), grid=world.grid, truth_oracle=oracle)

    def apply(orders):
        for o in orders:
            if world.agent_alive[o.agent]:
                world.set_mission(o.agent, o.waypoints[1:])

    apply(planner_brain.start(0.0))
    names = ["polar"] + [f"ENU, sigma {s:g} m" for s in sigmas]
    pairs = {"polar": TrackerPair(sc.tracker_agents, sc.tracker_targets, bounds=bounds,
                                  rng=np.random.default_rng([seed, 2]))}
    for s, name in zip(sigmas, names[1:]):
        pairs[name] = TrackerPair(dataclasses.replace(sc.tracker_agents, sigma_meas_m=s),
                                  dataclasses.replace(sc.tracker_targets, sigma_meas_m=s), bounds=bounds,
                                  rng=np.random.default_rng([seed, 2]))
    scores = {n: (TrackingScore(), TrackingScore()) for n in names}
    step_s = {n: [] for n in names}
    encoder = AsterixEncoder(sim_sc.sensor.radar)
    adapter = AsterixFeedAdapter(sc.radar, sc.mission.area.origin)
    adapter_s = decode_s = 0.0
    n_ticks = int(math.floor(duration_s / TELEMETRY_PERIOD_S + 1e-9))
    for tick in range(1, n_ticks + 1):
        world.run_until(tick * TELEMETRY_PERIOD_S)
        for s, snap in zip(world.drain_scans(), world.drain_truth()):
            grams = encoder.encode_scan(s)
            t0 = time.perf_counter()
            for g in grams:
                decode_datagram(g)
            decode_s += time.perf_counter() - t0
            t0 = time.perf_counter()
            got = [fs.scan for g in grams for fs in adapter.accept(g)]
            adapter_s += time.perf_counter() - t0
            truth_agents = {a["id"]: np.array([a["x"], a["y"]]) for a in snap["agents"] if a["alive"]}
            truth_targets = {g["id"]: np.array([g["x"], g["y"]]) for g in snap["targets"] if g["alive"]}
            known = np.array(list(truth_agents.values())).reshape(-1, 2)
            for scan in got:
                apply(planner_brain.on_scan(ScanInput(scan.t, scan.seq, np.zeros((0, 2)))))
                for name in names:
                    t0 = time.perf_counter()
                    agents, targets = pairs[name].step(scan.t, scan.detections, agent_positions=known,
                                                       polar=scan.polar if name == "polar" else None)
                    step_s[name].append(time.perf_counter() - t0)
                    sa, st = scores[name]
                    sa.update(scan.t, {e.label: e.position for e in agents}, truth_agents)
                    st.update(scan.t, {e.label: e.position for e in targets}, truth_targets)
    out = {"seed": seed, "plots": adapter.plots, "adapter_s": adapter_s, "decode_s": decode_s,
           "scans": adapter.accepted, "rejected": dict(adapter.rejected), "trackers": {}}
    for name in names:
        sa, st = scores[name]
        out["trackers"][name] = {"targets": st.summary(), "agents": sa.summary(),
                                 "ms_per_scan": 1e3 * statistics.median(step_s[name]) if step_s[name] else None}
    return out


def main(argv: list[str] | None = None) -> int:
    """Run the radar benchmark and print the table. Returns the exit code."""
    parser = argparse.ArgumentParser(prog="swarm-gcs bench radar", description=__doc__.split("\n\n")[0])
    parser.add_argument("--scenario", type=Path, default=DEFAULT_SCENARIO)
    parser.add_argument("--seeds", type=int, default=3)
    parser.add_argument("--duration", type=float, default=300.0, help="mission seconds per seed (default 300)")
    parser.add_argument("--sigmas", type=float, nargs="+", default=[10.0, 25.0, 40.0],
                        help="fixed ENU noise of the converted-plot baselines (m)")
    args = parser.parse_args(argv)
    if args.seeds < 1 or not args.duration > 0:
        parser.error("--seeds must be >= 1 and --duration > 0")
    runs = [run_case(args.scenario, seed=s, duration_s=args.duration, sigmas=tuple(args.sigmas))
            for s in range(1, args.seeds + 1)]
    names = list(runs[0]["trackers"])
    header = (f"{'tracker':<20} {'seeds':>5} {'target OSPA m':>13} {'target OSPA2 m':>14} {'|card err|':>10} "
              f"{'agent OSPA m':>12} {'ms/scan':>8}")
    print(f"{args.scenario.name}, {args.duration:g} s per seed, radar plots through CAT034/CAT048")
    print(header)
    print("-" * len(header))
    for name in names:
        rows = [r["trackers"][name] for r in runs]

        def mean(key, part="targets", rows=rows):
            return statistics.fmean(r[part][key] for r in rows)

        print(f"{name:<20} {len(rows):>5} {mean('ospa_mean_m'):>13.1f} {mean('ospa2_mean_m'):>14.1f} "
              f"{mean('cardinality_error_mean'):>10.2f} {mean('ospa_mean_m', 'agents'):>12.1f} "
              f"{statistics.median(r['ms_per_scan'] for r in rows):>8.1f}")
    plots = sum(r["plots"] for r in runs)
    print(f"ASTERIX adapter: {plots} plots in {sum(r['scans'] for r in runs)} scans, "
          f"{plots / sum(r['adapter_s'] for r in runs):,.0f} plots/s (decode, grouping, geometry); "
          f"decoder alone {plots / sum(r['decode_s'] for r in runs):,.0f} plots/s; "
          f"refused: {sum(sum(r['rejected'].values()) for r in runs)}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
