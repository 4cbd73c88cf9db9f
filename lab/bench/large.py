"""Large-swarm benchmark, the tracker: one joint GLMB against the partitioned GLMB, 50 to 1,000 targets.

The case is the tracker benchmark's scale case grown with the swarm
(``tracker.scenarios.many_targets_truth``): ``n`` targets born in five waves at ``n / 5``
sites on a ring, heading inwards at 8-12 m/s, all present from scan 40 to 100; the square
grows with ``n`` so that the targets' density stays that of the 50-target case (50 on
2 km x 2 km); clutter ``c * n`` per scan, uniform, for each ``c`` of ``--clutter-per-target``:
by default 1.2 (the tracker benchmark's 50-target case, 60 per scan, its density kept:
issue 19's measured table) and 0.3 (300 per scan at 1,000 targets: issue 19's target);
Vo's models (sigma_a 5 m/s^2, sigma 10 m,
P_D 0.98, P_S 0.99), the sites' birth terms (r = 0.03) and measurement-driven births.

Both filters get the same scans and the same configuration (1,000 hypotheses and 1,000
Gibbs samples: for the whole density in the joint filter, per cluster in the partitioned
one). Columns: median ms per scan over all scans and over the last ten (the most
targets), mean OSPA (c = 100 m, p = 1, positions) and mean |cardinality error| over the
scans with all targets present, the partitioned filter's clusters and hypotheses at the
end, and its time as a fraction of the joint one's in the same run. The numba kernels are
compiled by a warm-up before the clock starts.

The live and planning rows of issue 19's table (1,000 vehicles in real time, the first
plan and replans) are not part of this benchmark yet.
"""

from __future__ import annotations

import argparse
import statistics
import time

import numpy as np

from tracker import GLMBFilter, ospa
from tracker.partitioned import PartitionedGLMBFilter
from tracker.scenarios import many_targets_truth, simulate_scans, vo_benchmark_config

SIZES = (50, 200, 500, 1000)
TARGET_MS_1000 = 500.0
TARGET_CARD_FRACTION = 0.01
TARGET_OSPA_GAP_M = 1.0


def case(n: int, seed: int, *, clutter_per_target: float, n_scans: int = 100):
    """``(truth, config, scans, bounds)`` of the ``n``-target case for ``seed``."""
    half = 1000.0 * float(np.sqrt(n / 50.0))
    bounds = (-half, -half, half, half)
    rng = np.random.default_rng(seed)
    truth, births = many_targets_truth(n, rng=rng, n_sites=max(1, n // 5), n_scans=n_scans, bounds=bounds)
    clutter = clutter_per_target * n
    cfg = vo_benchmark_config(clutter_rate=clutter, births=births, adaptive_birth=True)
    scans = simulate_scans(truth, p_detect=cfg.p_detect, sigma_m=cfg.sigma_meas_m, clutter_rate=clutter,
                           bounds=bounds, rng=rng)
    return truth, cfg, scans, bounds


def run(filt, truth, scans, n: int) -> dict:
    """Per-scan times and scores of one filter over a case."""
    times, dists, cards = [], [], []
    for k, (t, z) in enumerate(zip(truth.times, scans)):
        t0 = time.perf_counter()
        est = filt.step(float(t), z)
        times.append(time.perf_counter() - t0)
        if truth.cardinality[k] == n:
            y = np.array([e.position for e in est]).reshape(-1, 2)
            dists.append(ospa(truth.positions(k), y, c=100.0))
            cards.append(abs(y.shape[0] - n))
    return {"ms": 1e3 * float(np.median(times)), "ms_last": 1e3 * float(np.median(times[-10:])),
            "ospa": float(np.mean(dists)), "card": float(np.mean(cards))}


def _warm_up() -> None:
    truth, cfg, scans, bounds = case(10, 0, clutter_per_target=0.3, n_scans=5)
    for cls in (GLMBFilter, PartitionedGLMBFilter):
        f = cls(cfg, bounds=bounds, rng=np.random.default_rng(0))
        for t, z in zip(truth.times, scans):
            f.step(float(t), z)


def main(argv: list[str] | None = None) -> int:
    """Run the benchmark and print the table. Returns the exit code."""
    parser = argparse.ArgumentParser(prog="swarm-gcs bench large", description=__doc__.split("\n\n")[0])
    parser.add_argument("--sizes", type=int, nargs="+", default=list(SIZES), help="numbers of targets (default 50 200 500 1000)")
    parser.add_argument("--seeds", type=int, default=1, help="seeds per size (default 1)")
    parser.add_argument("--scans", type=int, default=100, help="scans per run (default 100; all targets present from 40)")
    parser.add_argument("--clutter-per-target", type=float, nargs="+", default=[1.2, 0.3],
                        help="clutter per scan per target, one table block each (default 1.2 0.3)")
    parser.add_argument("--no-joint", action="store_true", help="run the partitioned filter only")
    args = parser.parse_args(argv)
    if args.seeds < 1 or args.scans < 45 or any(n < 5 for n in args.sizes) or min(args.clutter_per_target) <= 0:
        parser.error("--seeds >= 1, --scans >= 45, sizes >= 5 and --clutter-per-target > 0 are required")
    _warm_up()
    print(f"Targets born in 5 waves, all present from scan 40 of {args.scans}; {args.seeds} seed(s) per size. "
          "OSPA c = 100 m, p = 1.")
    head = (f"{'targets':>7} {'clutter':>7} {'filter':<12} {'ms/scan':>8} {'(last 10)':>9} {'OSPA m':>7}"
            f" {'|card|':>7} {'clusters':>8} {'hyps':>6} {'time/joint':>10}")
    for c in args.clutter_per_target:
        print(f"\nclutter {c:g} per target per scan")
        print(head)
        summary = {}
        for n in args.sizes:
            _size(n, c, args, summary)
        _targets(summary, c)
    return 0


def _size(n: int, c: float, args, summary: dict) -> None:
    """Both filters on ``args.seeds`` seeds of the ``n``-target case; prints their rows."""
    rows = {"joint": [], "partitioned": []}
    shape = []
    for seed in range(1, args.seeds + 1):
        truth, cfg, scans, bounds = case(n, seed, clutter_per_target=c, n_scans=args.scans)
        if not args.no_joint:
            rows["joint"].append(run(GLMBFilter(cfg, bounds=bounds, rng=np.random.default_rng(seed)), truth, scans, n))
        part = PartitionedGLMBFilter(cfg, bounds=bounds, rng=np.random.default_rng(seed))
        rows["partitioned"].append(run(part, truth, scans, n))
        shape.append((part.num_clusters, part.num_hypotheses))
    for name, rs in rows.items():
        if not rs:
            continue
        m = {key: statistics.fmean(r[key] for r in rs) for key in rs[0]}
        summary[(n, name)] = m
        extra = f"{statistics.fmean(s[0] for s in shape):>8.0f} {statistics.fmean(s[1] for s in shape):>6.0f}" \
            if name == "partitioned" else f"{'':>8} {'':>6}"
        ratio = f"{m['ms'] / summary[(n, 'joint')]['ms']:>9.2f}x" if name == "partitioned" and (n, "joint") in summary \
            else ""
        print(f"{n:>7} {c * n:>7.0f} {name:<12} {m['ms']:>8.1f} {m['ms_last']:>9.1f}"
              f" {m['ospa']:>7.2f} {m['card']:>7.2f} {extra} {ratio:>10}", flush=True)


def _targets(summary: dict, clutter_per_target: float) -> None:
    """Issue 19's tracker targets, where the sizes they name were run (the 1,000-target one
    at its clutter, 300 per scan)."""
    lines = []
    part = {n: m for (n, name), m in summary.items() if name == "partitioned"}
    if 1000 in part and abs(clutter_per_target - 0.3) < 1e-9:
        m = part[1000]
        lines.append(f"1,000 targets: {m['ms']:.0f} ms per scan (median; target <= {TARGET_MS_1000:.0f}) "
                     f"{'met' if m['ms'] <= TARGET_MS_1000 else 'not met'}; |card| {m['card']:.2f} "
                     f"(target <= {TARGET_CARD_FRACTION * 1000:.0f}) "
                     f"{'met' if m['card'] <= TARGET_CARD_FRACTION * 1000 else 'not met'}")
    if 500 in part and 50 in part:
        gap = part[500]["ospa"] - part[50]["ospa"]
        lines.append(f"500 targets: OSPA {part[500]['ospa']:.2f} m, {gap:+.2f} m from the 50-target "
                     f"{part[50]['ospa']:.2f} m (target within {TARGET_OSPA_GAP_M:.0f} m) "
                     f"{'met' if abs(gap) <= TARGET_OSPA_GAP_M else 'not met'}")
    for line in lines:
        print("issue 19, " + line)


if __name__ == "__main__":
    raise SystemExit(main())
