"""Track Vo's linear-Gaussian benchmark with the GLMB filter and save a figure.

Usage (with the project installed, e.g. ``make install`` or ``pip install -e .``)::

    python examples/track_benchmark.py [--seed 0] [--out track_benchmark.png] [--adaptive-birth]

The figure has three panels: x and y against time (detections in grey, truth as black
lines, estimates as dots coloured by track label), and OSPA (c = 100 m, p = 1) with the
estimated and true cardinality.
"""

from __future__ import annotations

import argparse
import time

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402

from tracker import GLMBFilter, ospa  # noqa: E402
from tracker.scenarios import VO_BOUNDS, simulate_scans, vo_benchmark_config, vo_benchmark_truth  # noqa: E402


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument("--out", default="track_benchmark.png")
    parser.add_argument("--adaptive-birth", action="store_true", help="measurement-driven births instead of the four sites")
    args = parser.parse_args(argv)

    truth = vo_benchmark_truth()
    rng = np.random.default_rng(args.seed)
    cfg = vo_benchmark_config(births=(), adaptive_birth=True) if args.adaptive_birth else vo_benchmark_config()
    scans = simulate_scans(truth, p_detect=0.98, sigma_m=10.0, clutter_rate=30.0, bounds=VO_BOUNDS, rng=rng)
    f = GLMBFilter(cfg, bounds=VO_BOUNDS, rng=np.random.default_rng(args.seed + 1))

    estimates, dists, times = [], [], []
    for k, (t, z) in enumerate(zip(truth.times, scans)):
        t0 = time.perf_counter()
        est = f.step(float(t), z)
        times.append(time.perf_counter() - t0)
        estimates.append(est)
        x = np.array([e.position for e in est]).reshape(-1, 2)
        dists.append(ospa(x, truth.positions(k), c=100.0, p=1.0))

    labels = sorted({e.label for est in estimates for e in est})
    colours = {lab: plt.cm.tab20(i % 20) for i, lab in enumerate(labels)}
    fig, axes = plt.subplots(3, 1, figsize=(9, 10), sharex=True)
    for dim, ax, name in ((0, axes[0], "x (m)"), (1, axes[1], "y (m)")):
        for t, z in zip(truth.times, scans):
            ax.plot(np.full(z.shape[0], t), z[:, dim], ".", color="0.75", ms=2)
        for n in range(truth.states.shape[1]):
            ax.plot(truth.times, truth.states[:, n, 2 * dim], "k-", lw=1)
        for t, est in zip(truth.times, estimates):
            for e in est:
                ax.plot(t, e.mean[2 * dim], "o", color=colours[e.label], ms=3)
        ax.set_ylabel(name)
        ax.set_ylim(-1000, 1000)
    axes[2].plot(truth.times, dists, "b-", label="OSPA (c=100, p=1), m")
    ax2 = axes[2].twinx()
    ax2.step(truth.times, truth.cardinality, "k-", where="mid", label="true cardinality")
    ax2.step(truth.times, [len(e) for e in estimates], "r--", where="mid", label="estimated cardinality")
    ax2.set_ylabel("cardinality")
    axes[2].set_ylabel("OSPA (m)")
    axes[2].set_xlabel("time (s)")
    axes[2].legend(loc="upper left")
    ax2.legend(loc="upper right")
    fig.suptitle(
        f"GLMB on Vo's benchmark, seed {args.seed}: mean OSPA {np.mean(dists):.1f} m, "
        f"{len(labels)} labels, median {1e3 * np.median(times):.1f} ms/scan"
    )
    fig.tight_layout()
    fig.savefig(args.out, dpi=120)
    print(f"mean OSPA {np.mean(dists):.2f} m, labels {len(labels)}, median {np.median(times) * 1e3:.2f} ms/scan; figure: {args.out}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
