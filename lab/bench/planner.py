"""Planner benchmark: cost matrix + assignment + waypoints, against per-pair A* (pyastar2d).

The paper's geometry: agents on the left edge, targets on the right edge, random
obstacles at density 0.25. For each grid size and swarm size the table gives

* ``ours 1t`` / ``ours 2t``: :meth:`planner.stat.StatPlanner.plan` from an empty cache
  (cost fields, Hungarian assignment, paths and line-of-sight waypoints), one thread and
  one per CPU, median of ``--repeat`` runs;
* ``pyastar2d``: the per-pair approach the paper uses, with the fastest per-pair A* on
  PyPI (C++): one search per agent-target pair, then the same Hungarian assignment;
  timed once (it is the slow side). Note it is not the same metric: pyastar2d charges a
  diagonal move like a straight one and cuts corners, so its paths are not ours; only the
  time is compared;
* ``ratio``: pyastar2d time over ours (2 threads), same run, same machine;
* ``replan``: a second ``plan`` after one target moved by one cell (the fields of the
  other targets are reused), median of ``--repeat`` runs.

Targets (issue 2): 50x50 on 400x400 within 0.4 s and at least 10x faster than per-pair
pyastar2d; a replan after one target moved within 30 ms.
"""

from __future__ import annotations

import argparse
import os
import statistics
import time

import numpy as np

from planner.assignment import assign_targets
from planner.grid import OccupancyGrid
from planner.stat import StatPlanner


def _case(side: int, n: int, rng: np.random.Generator):
    blocked = rng.random((side, side)) < 0.25
    rows_a = rng.choice(side, n, replace=False)
    rows_t = rng.choice(side, n, replace=False)
    agents = np.stack([rows_a, np.zeros(n, dtype=int)], axis=1)
    targets = np.stack([rows_t, np.full(n, side - 1)], axis=1)
    # Start and goal cells free, so the per-pair peer (which cannot end on an obstacle) does the same work.
    blocked[agents[:, 0], agents[:, 1]] = False
    blocked[targets[:, 0], targets[:, 1]] = False
    return OccupancyGrid.from_array(blocked, cell_m=10.0), agents, targets


def _ours(grid, agent_xy, target_xy, workers, repeat):
    times = []
    for _ in range(repeat):
        planner = StatPlanner(grid, workers=workers)
        t0 = time.perf_counter()
        plan = planner.plan(agent_xy, target_xy)
        times.append(time.perf_counter() - t0)
    return statistics.median(times), plan


def _replan(grid, agent_xy, target_xy, workers, repeat):
    geom = grid.geometry
    times = []
    computed = 0
    for i in range(repeat):
        planner = StatPlanner(grid, workers=workers)
        planner.plan(agent_xy, target_xy)
        moved = target_xy.copy()
        j = i % len(moved)
        moved[j, 0] -= geom.cell_m * (1 + i)  # one target 1..repeat cells west: a cell no target holds
        before = planner.fields.fields_computed
        t0 = time.perf_counter()
        planner.plan(agent_xy, moved)
        times.append(time.perf_counter() - t0)
        computed = planner.fields.fields_computed - before
    return statistics.median(times), computed


def _pyastar2d(grid, agents, targets):
    import pyastar2d

    weights = np.where(grid.blocked, np.inf, 1.0).astype(np.float32)
    t0 = time.perf_counter()
    cost = np.full((len(agents), len(targets)), np.inf)
    for i, a in enumerate(agents):
        for j, t in enumerate(targets):
            p = pyastar2d.astar_path(weights, tuple(int(v) for v in a), tuple(int(v) for v in t), allow_diagonal=True)
            if p is not None:
                cost[i, j] = float(np.sum(np.hypot(*np.diff(p, axis=0).T)))
    if np.isfinite(cost).any():
        assign_targets(cost)
    return time.perf_counter() - t0


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(prog="swarm-gcs bench planner", description=__doc__.splitlines()[0])
    ap.add_argument("--sides", type=int, nargs="+", default=[100, 200, 400], help="grid sides (cells)")
    ap.add_argument("--counts", type=int, nargs="+", default=[5, 20, 50], help="agents = targets per case")
    ap.add_argument("--repeat", type=int, default=3, help="runs per timing of ours (median)")
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--no-peer", action="store_true", help="skip pyastar2d (if it is not installed)")
    args = ap.parse_args(argv)

    rng = np.random.default_rng(args.seed)
    # Compile the kernels before timing anything.
    warm, a, t = _case(20, 2, rng)
    StatPlanner(warm).plan(warm.geometry.cell_to_world(a), warm.geometry.cell_to_world(t))

    cpus = os.cpu_count() or 1
    print(f"planner benchmark: density 0.25, agents on the left edge, targets on the right; {cpus} CPUs; "
          f"median of {args.repeat} (ours), one run (pyastar2d)")
    header = (f"{'grid':>9} {'n x n':>7} {'ours 1t s':>10} {'ours {0}t s'.format(cpus):>10} "
              f"{'pyastar2d s':>12} {'ratio':>7} {'replan ms':>10} {'fields':>7} {'wps/agent':>10}")
    print(header)
    print("-" * len(header))
    for side in args.sides:
        for n in args.counts:
            grid, agents, targets = _case(side, n, rng)
            geom = grid.geometry
            agent_xy, target_xy = geom.cell_to_world(agents), geom.cell_to_world(targets)
            t1, _ = _ours(grid, agent_xy, target_xy, 1, args.repeat)
            tn, plan = _ours(grid, agent_xy, target_xy, cpus, args.repeat)
            t_re, computed = _replan(grid, agent_xy, target_xy, cpus, args.repeat)
            wps = statistics.mean(len(p.waypoints) for p in plan.assignments) if plan.assignments else 0.0
            if args.no_peer:
                peer, ratio = "-", "-"
            else:
                tp = _pyastar2d(grid, agents, targets)
                peer, ratio = f"{tp:.3f}", f"{tp / tn:.1f}x"
            print(f"{side:>4}x{side:<4} {n:>3}x{n:<3} {t1:>10.3f} {tn:>10.3f} {peer:>12} {ratio:>7} "
                  f"{t_re * 1e3:>10.1f} {computed:>7d} {wps:>10.1f}", flush=True)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
