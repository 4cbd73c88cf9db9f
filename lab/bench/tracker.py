"""Tracker benchmark: our delta-GLMB against Stone Soup's GM-PHD on the same scans.

Cases
-----
* ``vo-benchmark``: the linear-Gaussian scenario of Vo's reference code (T = 1 s,
  sigma_a = 5 m/s^2, P_S = 0.99, P_D = 0.98, sigma_meas = 10 m, lambda = 30 uniform on
  [-1000, 1000]^2, four LMB birth terms r = 0.03 with std 10 at (0, 0), (400, -600),
  (-800, -200), (-200, 800); 12 targets born and dying over 100 scans, up to 10 present).
* ``50-targets``: 50 targets born in five waves at ten sites (std 10, r = 0.03), all alive
  from scan 40 on, lambda = 60; statistics over the scans where all 50 are present.

Our filter runs twice: with the configured birth terms only (``GLMB (ours)``, the
standard benchmark set-up) and with the measurement-driven birth of Reuter et al. added
(``GLMB + adaptive birth``), which re-acquires a target whose track was lost (with
configured births only, a lost target is found again only if it passes a birth site).

For each case and seed both filters get the same detections. Columns: median and max
wall-clock seconds per scan, mean OSPA (c = 100 m, p = 1) on positions, mean absolute
cardinality error. The peer is Stone Soup's GM-PHD (``stonesoup``: the Python library a
user would pick), configured with the same motion and measurement models, births, P_S,
P_D and clutter density, Mahalanobis gating at the same probability, Vo's GM-PHD pruning
(1e-5), merging (U = 4) and 100-component cap, and Vo's extraction (round(w) copies of
each component with w > 0.5). Stone Soup's detections are built before the clock starts;
our numba kernels are loaded by a warm-up run before it starts.

The seed authors' own GLMB (``carbs``) cannot be installed here; its figures, measured
by the issue's author on the same scenario, are printed as a reference line only.
"""

from __future__ import annotations

import argparse
import dataclasses
import datetime as _dt
import statistics
import sys
import time

import numpy as np

from tracker import GLMBFilter, ospa
from tracker.scenarios import VO_BOUNDS, many_targets_truth, simulate_scans, vo_benchmark_config, vo_benchmark_truth

C_OSPA = 100.0
P_OSPA = 1.0


def _score(est_positions, truth, k):
    x = np.asarray(est_positions, dtype=float).reshape(-1, 2)
    return ospa(x, truth.positions(k), c=C_OSPA, p=P_OSPA), abs(x.shape[0] - int(truth.cardinality[k]))


def _warm_up():
    """Load (or compile) the numba kernels once, outside the timed region."""
    f = GLMBFilter(vo_benchmark_config(), bounds=VO_BOUNDS, rng=np.random.default_rng(0))
    f.step(0.0, np.array([[0.0, 0.0], [400.0, -600.0]]))
    f.step(1.0, np.array([[1.0, 0.0]]))


def _run_glmb(cfg, truth, scans, seed, bounds):
    f = GLMBFilter(cfg, bounds=bounds, rng=np.random.default_rng(10_000 + seed))
    times, dists, cards = [], [], []
    for k, (t, z) in enumerate(zip(truth.times, scans)):
        t0 = time.perf_counter()
        est = f.step(float(t), z)
        times.append(time.perf_counter() - t0)
        d, c = _score([e.position for e in est], truth, k)
        dists.append(d)
        cards.append(c)
    return np.array(times), np.array(dists), np.array(cards)


class _StoneSoupPHD:
    """Stone Soup GM-PHD set up like our filter (imported lazily: it is an optional peer)."""

    def __init__(self, cfg, bounds):
        from scipy.stats import chi2
        from stonesoup.base import Property
        from stonesoup.hypothesiser.distance import DistanceHypothesiser
        from stonesoup.hypothesiser.gaussianmixture import GaussianMixtureHypothesiser
        from stonesoup.measures import Mahalanobis
        from stonesoup.mixturereducer.gaussianmixture import GaussianMixtureReducer
        from stonesoup.models.base import TimeVariantModel
        from stonesoup.models.measurement.linear import LinearGaussian
        from stonesoup.models.transition.linear import LinearGaussianTransitionModel
        from stonesoup.predictor.kalman import KalmanPredictor
        from stonesoup.types.array import CovarianceMatrix, StateVector
        from stonesoup.types.state import TaggedWeightedGaussianState
        from stonesoup.updater.kalman import KalmanUpdater
        from stonesoup.updater.pointprocess import PHDUpdater

        class DiscreteWhiteNoiseCV(LinearGaussianTransitionModel, TimeVariantModel):
            """Our CV model: Q = sigma^2 G G^T, G = blkdiag([dt^2/2, dt])."""

            sigma: float = Property(doc="acceleration std, m/s^2")

            @property
            def ndim_state(self):
                return 4

            def matrix(self, time_interval, **kwargs):
                dt = time_interval.total_seconds()
                f = np.array([[1.0, dt], [0.0, 1.0]])
                return np.block([[f, np.zeros((2, 2))], [np.zeros((2, 2)), f]])

            def covar(self, time_interval, **kwargs):
                dt = time_interval.total_seconds()
                g = np.array([[dt * dt / 2.0], [dt]])
                b = self.sigma**2 * (g @ g.T)
                return CovarianceMatrix(np.block([[b, np.zeros((2, 2))], [np.zeros((2, 2)), b]]))

        self._TaggedWeightedGaussianState = TaggedWeightedGaussianState
        self._StateVector = StateVector
        self._CovarianceMatrix = CovarianceMatrix
        self.measurement_model = LinearGaussian(ndim_state=4, mapping=(0, 2), noise_covar=np.eye(2) * cfg.sigma_meas_m**2)
        transition = DiscreteWhiteNoiseCV(sigma=cfg.sigma_accel)
        predictor = KalmanPredictor(transition)
        kupdater = KalmanUpdater(self.measurement_model)
        gate = float(np.sqrt(chi2.ppf(cfg.gate_probability, 2)))
        base = DistanceHypothesiser(predictor, kupdater, Mahalanobis(), missed_distance=gate)
        self.hypothesiser = GaussianMixtureHypothesiser(base, order_by_detection=True)
        area = (bounds[2] - bounds[0]) * (bounds[3] - bounds[1])
        self.updater = PHDUpdater(
            kupdater,
            clutter_spatial_density=cfg.clutter_rate / area,
            prob_detection=cfg.p_detect,
            prob_survival=cfg.p_survival,
        )
        self.reducer = GaussianMixtureReducer(prune_threshold=1e-5, pruning=True, merge_threshold=4.0, merging=True,
                                              max_number_components=100)
        self.births = [(b.mean(), b.covariance(), b.r) for b in cfg.births]
        self.components = []

    def detections(self, z, t):
        from stonesoup.types.detection import Detection

        stamp = _dt.datetime(2020, 1, 1) + _dt.timedelta(seconds=float(t))
        return stamp, {Detection(self._StateVector(p), timestamp=stamp, measurement_model=self.measurement_model) for p in z}

    def step(self, stamp, detections):
        comps = list(self.components)
        for mean, cov, r in self.births:
            comps.append(self._TaggedWeightedGaussianState(
                self._StateVector(mean), self._CovarianceMatrix(cov), weight=r, tag="birth", timestamp=stamp))
        hyps = self.hypothesiser.hypothesise(comps, detections, timestamp=stamp, order_by_detection=True)
        updated = self.updater.update(hyps)
        self.components = list(self.reducer.reduce(updated))
        out = []
        for c in self.components:
            w = float(c.weight)
            if w > 0.5:
                out.extend([np.asarray(c.state_vector, dtype=float).ravel()[[0, 2]]] * int(round(w)))
        return out


def _run_phd(cfg, truth, scans, bounds):
    phd = _StoneSoupPHD(cfg, bounds)
    prepared = [phd.detections(z, t) for t, z in zip(truth.times, scans)]
    times, dists, cards = [], [], []
    for k, (stamp, dets) in enumerate(prepared):
        t0 = time.perf_counter()
        est = phd.step(stamp, dets)
        times.append(time.perf_counter() - t0)
        d, c = _score(est, truth, k)
        dists.append(d)
        cards.append(c)
    return np.array(times), np.array(dists), np.array(cards)


def _case_data(case, seed, quick):
    rng = np.random.default_rng(seed)
    if case == "vo-benchmark":
        truth = vo_benchmark_truth()
        cfg = vo_benchmark_config()
        clutter = 30.0
        mask = np.ones(truth.times.shape[0], dtype=bool)
    else:
        truth, births = many_targets_truth(50, rng=rng, n_scans=70 if quick else 100)
        cfg = vo_benchmark_config(clutter_rate=60.0, births=births)
        clutter = 60.0
        mask = truth.cardinality == 50
    scans = simulate_scans(truth, p_detect=cfg.p_detect, sigma_m=cfg.sigma_meas_m, clutter_rate=clutter,
                           bounds=VO_BOUNDS, rng=rng)
    return truth, cfg, scans, mask


def _summarise(rows):
    times = np.concatenate([r[0] for r in rows])
    return (
        float(np.median(times)),
        float(np.max(times)),
        float(statistics.fmean(float(np.mean(r[1])) for r in rows)),
        float(statistics.fmean(float(np.mean(r[2])) for r in rows)),
    )


def main(argv: list[str] | None = None) -> int:
    """Run the tracker benchmark and print the table. Returns the exit code."""
    parser = argparse.ArgumentParser(prog="swarm-gcs bench tracker", description=__doc__.split("\n\n")[0])
    parser.add_argument("--seeds", type=int, default=None, help="seeds per case (default 10; 3 with --quick)")
    parser.add_argument("--scale-seeds", type=int, default=None, help="seeds of the 50-target case (default: min(seeds, 3))")
    parser.add_argument("--quick", action="store_true", help="3 seeds, one 50-target seed of 70 scans")
    parser.add_argument("--no-peer", action="store_true", help="skip Stone Soup")
    args = parser.parse_args(argv)
    if args.seeds is not None and args.seeds < 1:
        parser.error("--seeds must be >= 1")
    seeds = args.seeds if args.seeds is not None else (3 if args.quick else 10)
    scale_seeds = 1 if args.quick else (args.scale_seeds if args.scale_seeds is not None else min(seeds, 3))
    peer = not args.no_peer
    if peer:
        try:
            import stonesoup  # noqa: F401
        except ImportError:
            print("stonesoup is not installed (pip install '.[bench]'); running without the peer", file=sys.stderr)
            peer = False

    _warm_up()
    header = f"{'case':<14} {'filter':<24} {'seeds':>5} {'median s/scan':>14} {'max s/scan':>11} {'OSPA m':>7} {'|card err|':>10}"
    print(header)
    print("-" * len(header))
    for case, n_seeds in (("vo-benchmark", seeds), ("50-targets", scale_seeds)):
        ours, adaptive, theirs = [], [], []
        for seed in range(n_seeds):
            truth, cfg, scans, mask = _case_data(case, seed, args.quick)
            t, d, c = _run_glmb(cfg, truth, scans, seed, VO_BOUNDS)
            ours.append((t[mask], d[mask], c[mask]))
            cfg_ad = dataclasses.replace(cfg, adaptive_birth=True)
            t, d, c = _run_glmb(cfg_ad, truth, scans, seed, VO_BOUNDS)
            adaptive.append((t[mask], d[mask], c[mask]))
            if peer:
                t, d, c = _run_phd(cfg, truth, scans, VO_BOUNDS)
                theirs.append((t[mask], d[mask], c[mask]))
        for name, rows in (("GLMB (ours)", ours), ("GLMB + adaptive birth", adaptive), ("GM-PHD (Stone Soup)", theirs)):
            if rows:
                med, mx, o, ce = _summarise(rows)
                print(f"{case:<14} {name:<24} {n_seeds:>5} {med:>14.4f} {mx:>11.4f} {o:>7.2f} {ce:>10.3f}")
        if peer and ours and theirs:
            ratio = _summarise(theirs)[0] / _summarise(ours)[0]
            print(f"{case:<14} {'GM-PHD / GLMB time':<24} {'':>5} {ratio:>13.1f}x")
    print("-" * len(header))
    print("reference, measured by the issue's author on vo-benchmark (not run here): carbs 1.0.4 joint GLMB"
          " median 1.45 s/scan, OSPA 11.5 m, |card err| 0.14")
    print("OSPA: c = 100 m, p = 1, positions. 50-targets rows: scans with all 50 targets present (lambda = 60).")
    return 0


if __name__ == "__main__":  # pragma: no cover
    raise SystemExit(main())
