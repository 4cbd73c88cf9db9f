"""Tracker benchmark: our delta-GLMB against Stone Soup's GM-PHD on the same scans.

Cases
-----
* ``vo/reference`` and ``vo/recorded-at-birth``: the linear-Gaussian scenario of Vo's
  reference code (T = 1 s, sigma_a = 5 m/s^2, P_S = 0.99, P_D = 0.98, sigma_meas = 10 m,
  lambda = 30 uniform on [-1000, 1000]^2, four LMB birth terms r = 0.03 with std 10 at
  (0, 0), (400, -600), (-800, -200), (-200, 800); 12 targets born and dying over 100 scans,
  up to 10 present), on two truths (``tracker.scenarios.vo_benchmark_truth``): the
  reference code's own (``gen_truth.m``: each target first seen one step from its birth
  site, present at its death scan) and this project's earlier one (start state recorded at
  the birth scan, gone at the death scan). ``--truth`` picks one.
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

After the table, the Vo cases' configured-birth GLMB and GM-PHD rows are printed side by
side (mean OSPA, its spread over seeds, mean |cardinality error|, median ms per scan, the
time ratio) with the targets of issue 17 for the reference truth.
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
from tracker.scenarios import (
    VO_BOUNDS,
    VO_TRUTHS,
    many_targets_truth,
    simulate_scans,
    vo_benchmark_config,
    vo_benchmark_truth,
)

C_OSPA = 100.0
P_OSPA = 1.0

#: Case names of the Vo benchmark, one per truth of :data:`tracker.scenarios.VO_TRUTHS`.
VO_CASES = {f"vo/{t}": t for t in VO_TRUTHS}
SCALE_CASE = "50-targets"

#: Issue 17's targets for our filter on the reference truth: mean OSPA (m), mean
#: |cardinality error|, and a median time per scan no larger than the GM-PHD peer's.
TARGET_OSPA = 11.2
TARGET_CARD = 0.13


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


def _case_data(case, seed, quick, overrides=None):
    rng = np.random.default_rng(seed)
    if case in VO_CASES:
        truth = vo_benchmark_truth(VO_CASES[case])
        cfg = vo_benchmark_config(**(overrides or {}))
        clutter = 30.0
        mask = np.ones(truth.times.shape[0], dtype=bool)
    else:
        truth, births = many_targets_truth(50, rng=rng, n_scans=70 if quick else 100)
        cfg = vo_benchmark_config(clutter_rate=60.0, births=births, **(overrides or {}))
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


def _side_by_side(results, peer):
    """The Vo cases' GLMB (configured births) and GM-PHD figures on one line per truth."""
    vo = [(case, r) for case, r in results.items() if case in VO_CASES]
    if not vo:
        return
    print()
    print("Vo benchmark, GLMB (ours, configured births) and GM-PHD (Stone Soup) on the same scans:")
    head = (f"{'truth':<18} {'seeds':>5} {'GLMB OSPA':>9} {'(sd)':>6} {'|card|':>6} {'ms/scan':>7}"
            f" {'PHD OSPA':>8} {'|card|':>6} {'ms/scan':>7} {'PHD/GLMB time':>13}")
    print(head)
    for case, (ours, theirs) in vo:
        med, _, o, ce = _summarise(ours)
        sd = statistics.stdev(float(np.mean(r[1])) for r in ours) if len(ours) > 1 else 0.0
        line = f"{VO_CASES[case]:<18} {len(ours):>5} {o:>9.2f} {sd:>6.2f} {ce:>6.3f} {1e3 * med:>7.2f}"
        if peer and theirs:
            pmed, _, po, pce = _summarise(theirs)
            line += f" {po:>8.2f} {pce:>6.3f} {1e3 * pmed:>7.2f} {pmed / med:>12.1f}x"
        print(line)
    for case, (ours, theirs) in vo:
        if VO_CASES[case] != "reference":
            continue
        med, _, o, ce = _summarise(ours)
        checks = [f"OSPA {o:.2f} <= {TARGET_OSPA}: {'met' if o <= TARGET_OSPA else 'not met'}",
                  f"|card| {ce:.3f} <= {TARGET_CARD}: {'met' if ce <= TARGET_CARD else 'not met'}"]
        if peer and theirs:
            pmed = _summarise(theirs)[0]
            checks.append(f"median time <= GM-PHD's: {'met' if med <= pmed else 'not met'}")
        print(f"issue 17 targets, reference truth, {len(ours)} seeds: " + "; ".join(checks))


def main(argv: list[str] | None = None) -> int:
    """Run the tracker benchmark and print the table. Returns the exit code."""
    parser = argparse.ArgumentParser(prog="swarm-gcs bench tracker", description=__doc__.split("\n\n")[0])
    parser.add_argument("--seeds", type=int, default=None, help="seeds per case (default 10; 3 with --quick)")
    parser.add_argument("--scale-seeds", type=int, default=None, help="seeds of the 50-target case (default: min(seeds, 3))")
    parser.add_argument("--quick", action="store_true", help="3 seeds, one 50-target seed of 70 scans")
    parser.add_argument("--no-peer", action="store_true", help="skip Stone Soup")
    parser.add_argument("--truth", choices=VO_TRUTHS + ("both",), default="both",
                        help="truth of the Vo benchmark: Vo's reference code's (reference), this project's earlier "
                             "one (recorded-at-birth), or both as separate cases (default)")
    parser.add_argument("--vo-only", action="store_true", help="skip the 50-target case")
    parser.add_argument("--gibbs-samples", type=int, default=None,
                        help="override the filter's Gibbs budget per scan (not the model; default the config's 1000)")
    parser.add_argument("--max-hypotheses", type=int, default=None,
                        help="override the hypothesis cap (not the model; default the config's 1000)")
    parser.add_argument("--gate-probability", type=float, default=None,
                        help="override the chi-square gate mass of both filters (not the model; default the config's "
                             "0.9999, Vo's reference code uses 0.9999999)")
    args = parser.parse_args(argv)
    if args.seeds is not None and args.seeds < 1:
        parser.error("--seeds must be >= 1")
    seeds = args.seeds if args.seeds is not None else (3 if args.quick else 10)
    scale_seeds = 1 if args.quick else (args.scale_seeds if args.scale_seeds is not None else min(seeds, 3))
    knobs = (("gibbs_samples", args.gibbs_samples), ("max_hypotheses", args.max_hypotheses),
             ("gate_probability", args.gate_probability))
    overrides = {k: v for k, v in knobs if v is not None}
    peer = not args.no_peer
    if peer:
        try:
            import stonesoup  # noqa: F401
        except ImportError:
            print("stonesoup is not installed (pip install '.[bench]'); running without the peer", file=sys.stderr)
            peer = False

    truths = VO_TRUTHS if args.truth == "both" else (args.truth,)
    cases = [(f"vo/{t}", seeds) for t in truths]
    if not args.vo_only:
        cases.append((SCALE_CASE, scale_seeds))
    _warm_up()
    header = f"{'case':<20} {'filter':<24} {'seeds':>5} {'median s/scan':>14} {'max s/scan':>11} {'OSPA m':>7} {'|card err|':>10}"
    print(header)
    print("-" * len(header))
    results = {}
    for case, n_seeds in cases:
        ours, adaptive, theirs = [], [], []
        for seed in range(n_seeds):
            truth, cfg, scans, mask = _case_data(case, seed, args.quick, overrides)
            t, d, c = _run_glmb(cfg, truth, scans, seed, VO_BOUNDS)
            ours.append((t[mask], d[mask], c[mask]))
            cfg_ad = dataclasses.replace(cfg, adaptive_birth=True)
            t, d, c = _run_glmb(cfg_ad, truth, scans, seed, VO_BOUNDS)
            adaptive.append((t[mask], d[mask], c[mask]))
            if peer:
                t, d, c = _run_phd(cfg, truth, scans, VO_BOUNDS)
                theirs.append((t[mask], d[mask], c[mask]))
        results[case] = (ours, theirs)
        for name, rows in (("GLMB (ours)", ours), ("GLMB + adaptive birth", adaptive), ("GM-PHD (Stone Soup)", theirs)):
            if rows:
                med, mx, o, ce = _summarise(rows)
                print(f"{case:<20} {name:<24} {n_seeds:>5} {med:>14.4f} {mx:>11.4f} {o:>7.2f} {ce:>10.3f}")
        if peer and ours and theirs:
            ratio = _summarise(theirs)[0] / _summarise(ours)[0]
            print(f"{case:<20} {'GM-PHD / GLMB time':<24} {'':>5} {ratio:>13.1f}x")
    print("-" * len(header))
    print("reference, measured by the issue's author on vo/reference, one seed (not run here): carbs 1.0.4 joint GLMB"
          " median 1.45 s/scan, OSPA 11.45 m, |card err| 0.14")
    scale_note = " 50-targets rows: scans with all 50 targets present (lambda = 60)." if not args.vo_only else ""
    print("OSPA: c = 100 m, p = 1, positions." + scale_note)
    if overrides:
        print("filter knobs overridden (not the model): " + ", ".join(f"{k} = {v}" for k, v in overrides.items()))
    _side_by_side(results, peer)
    return 0


if __name__ == "__main__":  # pragma: no cover
    raise SystemExit(main())
