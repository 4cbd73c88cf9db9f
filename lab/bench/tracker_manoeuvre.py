"""Manoeuvring targets: the GLMB filter with constant velocity, coordinated turn and IMM, side by side.

``python -m lab.bench.tracker_manoeuvre [--seeds N] [--scans K] [--targets N] [--sigma-accel A [A ...]]``

Cases (all in :data:`tracker.scenarios.MANOEUVRE_BOUNDS`, one scan per second, P_D = 0.95,
sigma_meas = 10 m, lambda = 20 clutter detections per scan, a configured birth term at
each target's start, std 10 m and 20 m/s):

* ``pair``: :func:`tracker.scenarios.turning_pair_truth`, one target flying straight and
  one that turns at 0.1 rad/s (a 200 m circle at 20 m/s) from scan 10 on;
* ``manoeuvring``: :func:`tracker.scenarios.manoeuvring_truth`, ``--targets`` targets at
  15-25 m/s alternating straight legs (10-25 s) and turns (10-30 s at 0.05-0.15 rad/s,
  either side), a new truth per seed.

Each seed ``s`` draws the truth (``manoeuvring``) and the detections from
``default_rng(s)``, and the filter's own stream from ``default_rng(10000 + s)``; the
three motion models get the same detections. The filters share every parameter but the
motion model (``sigma_accel``, one table block per value given, default 1 and 3 m/s^2;
``sigma_turn_rate`` 0.02 rad/s^2 and a newborn turn-rate std of 0.1 rad/s for CT and IMM;
IMM switching 0.9/0.1, newborn modes 0.5/0.5): a constant-velocity model needs the larger
acceleration noise to follow turns, the turn models do not.
Columns: mean OSPA (c = 100 m, p = 1, positions; per scan, averaged over scans and
seeds), mean |cardinality error|, median and max milliseconds per scan (wall clock, after
a warm-up that loads the numba kernels).
"""

from __future__ import annotations

import argparse
import statistics
import sys
import time

import numpy as np

from tracker import GLMBConfig, GLMBFilter, ospa
from tracker.scenarios import MANOEUVRE_BOUNDS, manoeuvring_truth, simulate_scans, turning_pair_truth
from tracker.warmup import warm_up

__all__ = ["MOTIONS", "run_case", "main"]

#: The motion models compared, as :attr:`tracker.GLMBConfig.motion` values.
MOTIONS = ("cv", "ct", "imm")
C_OSPA = 100.0
P_DETECT = 0.95
SIGMA_MEAS = 10.0
CLUTTER = 20.0


def run_case(case: str, seed: int, *, motions=MOTIONS, n_scans: int = 100, n_targets: int = 8,
             sigma_accel: float = 1.0) -> dict[str, dict[str, np.ndarray]]:
    """One seed of one case for each motion model.

    Parameters
    ----------
    case : {"pair", "manoeuvring"}
    seed : int
    motions : sequence of str
        :attr:`tracker.GLMBConfig.motion` values.
    n_scans : int
        Scans (``pair`` uses ``min(n_scans, 80)``).
    n_targets : int
        Targets of ``manoeuvring``.
    sigma_accel : float
        The filters' acceleration noise std, m/s^2.

    Returns
    -------
    dict
        Per motion: ``ospa`` (K,) metres, ``card`` (K,) absolute cardinality errors and
        ``seconds`` (K,) wall time per scan.
    """
    rng = np.random.default_rng(seed)
    if case == "pair":
        truth, births = turning_pair_truth(n_scans=min(n_scans, 80))
    elif case == "manoeuvring":
        truth, births = manoeuvring_truth(n_targets, rng=rng, n_scans=n_scans)
    else:
        raise ValueError(f"unknown case {case!r}")
    scans = simulate_scans(truth, p_detect=P_DETECT, sigma_m=SIGMA_MEAS, clutter_rate=CLUTTER,
                           bounds=MANOEUVRE_BOUNDS, rng=rng)
    out = {}
    for motion in motions:
        cfg = GLMBConfig(p_detect=P_DETECT, sigma_accel=sigma_accel, sigma_meas_m=SIGMA_MEAS, clutter_rate=CLUTTER,
                         births=births, motion=motion)
        f = GLMBFilter(cfg, bounds=MANOEUVRE_BOUNDS, rng=np.random.default_rng(10_000 + seed))
        d, c, s = [], [], []
        for k, (t, z) in enumerate(zip(truth.times, scans)):
            t0 = time.perf_counter()
            est = f.step(float(t), z)
            s.append(time.perf_counter() - t0)
            x = np.array([e.position for e in est]).reshape(-1, 2)
            d.append(ospa(x, truth.positions(k), c=C_OSPA, p=1.0))
            c.append(abs(x.shape[0] - int(truth.cardinality[k])))
        out[motion] = {"ospa": np.array(d), "card": np.array(c, dtype=float), "seconds": np.array(s)}
    return out


def main(argv: list[str] | None = None) -> int:
    """Print the table; returns 0."""
    parser = argparse.ArgumentParser(prog="python -m lab.bench.tracker_manoeuvre", description=__doc__.split("\n\n")[0])
    parser.add_argument("--seeds", type=int, default=10, help="seeds per case (default 10)")
    parser.add_argument("--scans", type=int, default=100, help="scans of the manoeuvring case (default 100)")
    parser.add_argument("--targets", type=int, default=8, help="targets of the manoeuvring case (default 8)")
    parser.add_argument("--sigma-accel", type=float, nargs="+", default=[1.0, 3.0],
                        help="filters' acceleration std, m/s^2, one block per value (default 1 3)")
    args = parser.parse_args(argv)
    warm_up()
    print(f"Manoeuvring targets: {args.seeds} seeds, P_D {P_DETECT}, lambda {CLUTTER}, sigma_meas {SIGMA_MEAS} m")
    print()
    print("| case | sigma_accel (m/s^2) | motion | seeds | mean OSPA (m) | sd over seeds | mean abs card. error "
          "| median ms/scan | max ms/scan |")
    print("|---|---|---|---|---|---|---|---|---|")
    for sigma_accel in args.sigma_accel:
        for case in ("pair", "manoeuvring"):
            per_seed = [run_case(case, s, n_scans=args.scans, n_targets=args.targets, sigma_accel=sigma_accel)
                        for s in range(args.seeds)]
            for motion in MOTIONS:
                o = [float(np.mean(r[motion]["ospa"])) for r in per_seed]
                c = [float(np.mean(r[motion]["card"])) for r in per_seed]
                secs = np.concatenate([r[motion]["seconds"] for r in per_seed])
                sd = statistics.stdev(o) if len(o) > 1 else 0.0
                print(f"| {case} | {sigma_accel:g} | {motion} | {len(o)} | {statistics.mean(o):.2f} | {sd:.2f} | "
                      f"{statistics.mean(c):.3f} | {1e3 * float(np.median(secs)):.2f} | {1e3 * float(np.max(secs)):.2f} |")
            sys.stdout.flush()
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
