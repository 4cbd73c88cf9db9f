"""The GLMB filter: exact reference values, scenarios (births, deaths, misses, crossings), robustness."""

import dataclasses
import functools
import itertools
import math

import numpy as np
import pytest
from scipy.special import logsumexp
from scipy.stats import multivariate_normal

from tracker import BirthComponent, GLMBConfig, GLMBFilter, ospa
from tracker.scenarios import VO_BOUNDS, simulate_scans, vo_benchmark_config, vo_benchmark_truth

BOUNDS = (-1000.0, -1000.0, 1000.0, 1000.0)
AREA = 2000.0 * 2000.0


def _filter(seed=0, **kw):
    return GLMBFilter(GLMBConfig(**kw), bounds=BOUNDS, rng=np.random.default_rng(seed))


def _cv_truth(start, n_scans, dt=1.0):
    x = np.array(start, dtype=float)
    out = []
    for _ in range(n_scans):
        out.append(x.copy())
        x = np.array([x[0] + dt * x[1], x[1], x[2] + dt * x[3], x[3]])
    return np.array(out)


def _scan_with_origin(rng, positions, *, sigma, clutter, p_detect=1.0):
    """One simulated scan and the origin of each detection (index into ``positions``, -1 for clutter)."""
    pos = np.asarray(positions, dtype=float).reshape(-1, 2)
    hit = rng.random(pos.shape[0]) < p_detect
    det = pos[hit] + sigma * rng.standard_normal((int(hit.sum()), 2))
    clut = rng.uniform(-1000, 1000, size=(rng.poisson(clutter), 2))
    z = np.concatenate([det, clut])
    origin = np.concatenate([np.flatnonzero(hit), np.full(clut.shape[0], -1)])
    order = rng.permutation(z.shape[0])
    return z[order], origin[order]


def _scan(rng, positions, *, sigma, clutter, p_detect=1.0):
    return _scan_with_origin(rng, positions, sigma=sigma, clutter=clutter, p_detect=p_detect)[0]


#: Seeds of the scenario tests that must hold for any seed: each is its own test case.
SEEDS = range(20)


def _rngs(seed):
    """Independent generators for the filter and for the simulated scans of one seed."""
    f_seq, z_seq = np.random.SeedSequence(seed).spawn(2)
    return np.random.default_rng(f_seq), np.random.default_rng(z_seq)


def _nearest_label(estimates, position, *, within):
    """Label of the estimate nearest ``position``; fails unless one lies within ``within`` metres."""
    best = min(estimates.values(), key=lambda e: np.hypot(*(e.position - position)), default=None)
    assert best is not None and np.hypot(*(best.position - position)) < within, (position, estimates)
    return best.label


def _check_extra_tracks(seen, real_labels, sites, *, max_scans, at_sites=True):
    """Tracks other than ``real_labels`` in ``seen`` are short-lived: clutter born at a birth site.

    A clutter detection close enough to a birth site (within about 26 m for the crossing
    test's parameters, 34 m for the births test's) makes its birth term more likely to
    exist than not after one scan, so it is in that scan's estimate; its existence
    collapses at the next scan unless clutter falls in its (wide, sigma_vel = 10 m/s) gate
    again. The estimate lies between the site and the detection, so within 30 m of the
    site (with ``at_sites``; a dying track sustained by clutter in its gate can flash
    anywhere).
    """
    extra = {}
    for k, est in enumerate(seen):
        for lab, e in est.items():
            if lab not in real_labels:
                extra.setdefault(lab, []).append((k, float(np.min(np.hypot(*(sites - e.position).T)))))
    for lab, hits in extra.items():
        assert not at_sites or hits[0][1] < 30.0, ("an extra track away from the birth sites", lab, hits)
        assert len(hits) <= 2, ("a lasting extra track", lab, hits)
    assert sum(len(h) for h in extra.values()) <= max_scans, extra


# ----------------------------------------------------------------------------- reference values
def test_one_scan_posterior_equals_enumeration():
    births = (BirthComponent(0.0, 0.0, sigma_pos_m=10.0, sigma_vel=5.0, r=0.3),
              BirthComponent(60.0, 0.0, sigma_pos_m=10.0, sigma_vel=5.0, r=0.2))
    # A long chain visits every association of non-negligible probability (the truncation
    # error is the mass of the unvisited ones).
    cfg = dict(p_detect=0.9, sigma_meas_m=10.0, clutter_rate=5.0, births=births, gate_probability=1 - 1e-12,
               gibbs_samples=100_000)
    f = _filter(1, **cfg)
    z = np.array([[5.0, -3.0], [40.0, 6.0], [25.0, 0.0]])
    est = f.step(0.0, z)
    # Exact: every association of the two birth rows, weights prod eta.
    kappa = 5.0 / AREA
    rows = []
    for b in births:
        s = np.diag([10.0**2 + 100.0] * 2)
        q = multivariate_normal([b.x, b.y], s).pdf(z)
        rows.append([1 - b.r, b.r * 0.1] + list(b.r * 0.9 * q / kappa))
    rows = np.array(rows)
    exist = np.zeros(2)
    card = np.zeros(3)
    total = 0.0
    for g in itertools.product(range(-1, 4), repeat=2):
        if g[0] > 0 and g[0] == g[1]:
            continue
        w = rows[0, g[0] + 1] * rows[1, g[1] + 1]
        total += w
        exist += w * (np.array(g) >= 0)
        card[sum(v >= 0 for v in g)] += w
    exist /= total
    card /= total
    r = f.existence_probabilities()
    assert r[(0, 0)] == pytest.approx(exist[0], abs=1e-5)
    assert r[(0, 1)] == pytest.approx(exist[1], abs=1e-5)
    np.testing.assert_allclose(f.cardinality_pmf[:3], card, atol=1e-5)
    # The best hypothesis: both births detected, by the measurement nearest to each.
    assert f.num_hypotheses >= 15
    np.testing.assert_allclose(est[0].position, [2.5, -1.5])
    np.testing.assert_allclose(est[1].position, [50.0, 3.0])
    assert f.weights.sum() == pytest.approx(1.0)
    assert len(est) == int(np.argmax(card))


def test_existence_after_empty_scan_matches_formula():
    # A large sample budget, so that even low-weight hypotheses get all of their children.
    cfg = dict(p_survival=0.99, p_detect=0.9, clutter_rate=1e-3, births=(BirthComponent(0.0, 0.0, r=0.03),),
               gibbs_samples=20_000)
    f = _filter(2, **cfg)
    rng = np.random.default_rng(3)
    truth = _cv_truth([0, 3, 0, 2], 8)
    for k in range(8):
        f.step(float(k), truth[k, [0, 2]][None] + rng.normal(0, 5, size=(1, 2)))
    r0 = f.existence_probabilities()[(0, 0)]
    assert r0 > 0.99
    prior = f.hypotheses()
    f.step(8.0, np.zeros((0, 2)))
    r1 = f.existence_probabilities()[(0, 0)]
    # With no detection every track of a hypothesis is missed (P_S (1 - P_D)) or dies
    # (1 - P_S), so a hypothesis of n tracks keeps the factor (1 - P_S P_D)^n and the label
    # survives in P_S (1 - P_D) / (1 - P_S P_D) of it (the births' factor is common to all).
    # The hypotheses without (0, 0) hold the same target under a later label (handed to a
    # birth term near the site), which is why this is not the single-Bernoulli
    # r0 P_S (1 - P_D) / (1 - r0 P_S P_D): they shrink by the same factor.
    kept, missed = 1 - 0.99 * 0.9, 0.99 * 0.1
    total = sum(w * kept ** len(tracks) for w, tracks in prior)
    with_label = sum(w * kept ** len(tracks) for w, tracks in prior if (0, 0) in {e.label for e in tracks})
    expected = with_label * (missed / kept) / total
    # Equal up to the Gibbs truncation of negligible hypotheses.
    assert r1 == pytest.approx(expected, abs=1e-5)


# ----------------------------------------------------------------------------- scenarios
def test_single_target_keeps_label_and_accuracy():
    f = _filter(4, p_detect=0.95, clutter_rate=10.0, births=(BirthComponent(100.0, -50.0, sigma_pos_m=20.0, r=0.05),))
    rng = np.random.default_rng(5)
    # Fast enough to leave the birth region in a few scans (a slow target lingering in it
    # competes with fresh births for its detections; see docs/tracker.md).
    truth = _cv_truth([100, 12, -50, 8], 40)
    errors, labels, wrong_count, velocities = [], set(), 0, []
    for k in range(40):
        est = f.step(float(k), _scan(rng, truth[k, [0, 2]], sigma=10.0, clutter=10.0, p_detect=0.95))
        if k >= 2:
            wrong_count += len(est) != 1
            best = min(est, key=lambda e: np.hypot(*(e.position - truth[k, [0, 2]])))
            labels.add(best.label)
            errors.append(np.hypot(*(best.position - truth[k, [0, 2]])))
            if k >= 10:
                velocities.append(best.velocity)
    # A short false track from a chance run of clutter near the birth site is allowed.
    assert wrong_count <= 4
    # Single-scan velocities are noisy with sigma_a = 5 m/s^2; their mean is not biased.
    np.testing.assert_allclose(np.mean(velocities, axis=0), [12.0, 8.0], atol=2.0)
    assert labels == {(0, 0)}
    assert np.mean(errors) < 12.0 and np.max(errors) < 40.0


BIRTH_SITES = np.array([[-500.0, 0.0], [500.0, 0.0]])
BIRTH_MISSES_A = {12, 20, 21}  # a single miss of a, then two consecutive misses


@functools.cache
def _births_run(seed):
    """Target a from site 0 (scan 0 on), b from site 1 (scans 10-24); estimates by label per scan."""
    f_rng, z_rng = _rngs(seed)
    cfg = GLMBConfig(p_detect=0.95, clutter_rate=5.0,
                     births=tuple(BirthComponent(x, y, sigma_pos_m=10.0, r=0.03) for x, y in BIRTH_SITES))
    f = GLMBFilter(cfg, bounds=BOUNDS, rng=f_rng)
    a = _cv_truth([-500, 8, 0, 4], 40)[:, [0, 2]]
    b = np.full((40, 2), np.nan)
    b[10:25] = _cv_truth([500, -6, 0, 5], 15)[:, [0, 2]]
    seen = []
    for k in range(40):
        pos = []
        if k not in BIRTH_MISSES_A:
            pos.append(a[k])
        if 10 <= k < 25:
            pos.append(b[k])
        seen.append({e.label: e for e in f.step(float(k), _scan(z_rng, pos, sigma=8.0, clutter=5.0))})
    return a, b, seen


@pytest.mark.parametrize("seed", SEEDS)
def test_births_deaths_and_missed_detections(seed):
    a, b, seen = _births_run(seed)
    # a's label, read once a has left its birth site's spread (until then a clutter
    # detection at the site can take one of its detections for a scan).
    label_a = _nearest_label(seen[6], a[6], within=30.0)
    assert label_a == (0, 0)  # born from its detection at scan 0, at site 0
    # A single miss does not lose the track (existence about 0.83 after it). Two consecutive
    # misses take it to about 0.19, out of the estimate at scan 21 only: the same label is
    # back with the next detection.
    for k in range(6, 40):
        if k != 21:
            assert label_a in seen[k], (k, list(seen[k]))
            if {k - 1, k}.isdisjoint(BIRTH_MISSES_A):
                # Measured at most 27 m over 200 seeds (sigma 8 m, sigma_a = 5 m/s^2).
                assert np.hypot(*(seen[k][label_a].position - a[k])) < 35.0, k
    # b is found within 2 scans of its birth and tracked while it lives (measured error at
    # most 33 m over 200 seeds, from the scans where its velocity is still unknown).
    for k in range(12, 25):
        assert min(np.hypot(*(e.position - b[k])) for e in seen[k].values()) < 40.0, k
        assert len(seen[k]) <= 3, (k, list(seen[k]))  # a, b and at most a clutter birth
    # Before b and after its death (gone within 3 scans: existence about 0.19 after its
    # second miss) the tracks other than a's are flashes: clutter at a birth site before;
    # after, also b's dying track revived for a scan by clutter in its growing gate. About
    # 0.04 and 0.11 clutter births are expected per run in these 4 and 12 scans (measured
    # 0.06 and 0.14 over 200 seeds, at most 1 and 3 in one). The whole test held for 200 of
    # 200 seeds.
    _check_extra_tracks(seen[6:10], {label_a}, BIRTH_SITES, max_scans=3)
    _check_extra_tracks(seen[28:], {label_a}, BIRTH_SITES, max_scans=3, at_sites=False)


def test_births_label_of_the_second_target():
    # b's own label: born at site 1 at scan 10 or 11, held while b lives and gone after its
    # death. Three chance events break it: clutter at site 1 just before b appears gives b
    # the label of a clutter birth (and the filter can hesitate between the two labels for
    # several scans), and clutter in the gate of b's dying track revives it after scan 27.
    # Measured: holds for 194 of 200 seeds; at that rate, 4 or more failures out of 20 have
    # probability 3e-3, so we require at least 17 of 20.
    held = 0
    for seed in SEEDS:
        _, b, seen = _births_run(seed)
        label_b = min(seen[16].values(), key=lambda e: np.hypot(*(e.position - b[16]))).label
        held += (label_b[1] == 1 and label_b[0] in (10, 11) and all(label_b in s for s in seen[12:25])
                 and all(label_b not in s for s in seen[28:]))
    assert held >= 17, held


def _crossing_run(seed, *, sigma_accel, n_scans, on_scan=None, clutter_free_m=0.0):
    """The crossing scenario: two targets from two birth sites meet at (0, 0) at scan 30.

    ``on_scan(k, filter)`` is called after each scan. Clutter within ``clutter_free_m`` of
    a target is removed from the scans. Returns the filter, the birth sites,
    the truths (n_scans, 4) of a and b, the detections of a and b per scan (shape
    (2, n_scans, 2), NaN where undetected) and, per scan, the estimates by label.
    """
    sites = np.array([[-300.0, -150.0], [-300.0, 150.0]])
    f_rng, z_rng = _rngs(seed)
    cfg = GLMBConfig(p_detect=0.98, sigma_meas_m=5.0, clutter_rate=10.0, sigma_accel=sigma_accel,
                     births=tuple(BirthComponent(x, y, sigma_pos_m=10.0, r=0.03) for x, y in sites))
    f = GLMBFilter(cfg, bounds=BOUNDS, rng=f_rng)
    a = _cv_truth([-300, 10, -150, 5], n_scans)
    b = _cv_truth([-300, 10, 150, -5], n_scans)
    z_own = np.full((2, n_scans, 2), np.nan)
    seen = []
    for k in range(n_scans):
        z, origin = _scan_with_origin(z_rng, [a[k, [0, 2]], b[k, [0, 2]]], sigma=5.0, clutter=10.0, p_detect=0.98)
        near = np.minimum(np.hypot(*(z - a[k, [0, 2]]).T), np.hypot(*(z - b[k, [0, 2]]).T)) < clutter_free_m
        z, origin = z[~near | (origin >= 0)], origin[~near | (origin >= 0)]
        for t in (0, 1):
            z_own[t, k] = z[origin == t][0] if np.any(origin == t) else np.nan
        seen.append({e.label: e for e in f.step(float(k), z)})
        if on_scan is not None:
            on_scan(k, f)
    return f, sites, (a, b), z_own, seen


@pytest.mark.parametrize("seed", SEEDS)
def test_crossing_targets_keep_their_labels(seed):
    # A motion model that fits the (constant-velocity) truth: with sigma_a = 1 m/s^2 the
    # exact posterior probability that the labels swap at the crossing (computed as in the
    # next test) is below 1e-4 for every seed here, so a swap is a defect. With the default
    # sigma_a = 5 m/s^2 the same detections leave it at 0.1-0.34: a swap is then expected
    # in some runs, and the next test checks its probability instead.
    n = 45
    _, sites, truths, z_own, seen = _crossing_run(seed, sigma_accel=1.0, n_scans=n)
    # Labels read at scan 10, 20 scans before the crossing: in the first scans a track whose
    # velocity is still wrong (learnt from two detections, then corrected slowly with this
    # tight model) can lose a scan or two to a fresh birth at its site.
    labels = [_nearest_label(seen[10], tr[10, [0, 2]], within=25.0) for tr in truths]
    assert labels[0] != labels[1] and [lab[1] for lab in labels] == [0, 1]
    for k in range(10, n):
        # A track drops out of the estimate only at a scan that missed a target: one miss takes
        # its existence to 0.66, and both targets missed together make 1 the MAP cardinality.
        any_missed = np.isnan(z_own[:, k, 0]).any()
        for lab, tr, other in zip(labels, truths, truths[::-1]):
            if lab not in seen[k]:
                assert any_missed, (k, lab, list(seen[k]))
                continue
            d_own = np.hypot(*(seen[k][lab].position - tr[k, [0, 2]]))
            d_other = np.hypot(*(seen[k][lab].position - other[k, [0, 2]]))
            if abs(k - 30) > 3:  # away from the crossing point the nearest truth is unambiguous
                assert d_own < 25.0 and d_own < d_other, (k, lab, d_own, d_other)
    # About 0.38 clutter births per run over these 35 scans and 2 sites (measured 0.33 per
    # run over 200 seeds, at most 2 in one): more than 3 has a Poisson tail of 6e-4. The
    # whole test held for 200 of 200 seeds.
    _check_extra_tracks(seen[10:], set(labels), sites, max_scans=3)


def _swap_probability(z_a, z_b, priors, *, starts, sigma_accel, sigma_meas, window):
    """Exact probability that the tracks started on targets a and b end on b and a.

    Enumerates every exchange history: at each scan of ``window = (lo, hi)`` the two tracks
    either take their own target's detection or each other's (after ``hi`` they keep the
    last choice), and weighs each history by the product of the two tracks' Kalman
    likelihoods (constant velocity, position measurements). Clutter is left out (the
    test removes it near the targets), and so are a detected target's miss, death or
    rebirth, each at most about 1e-3 times as likely at the crossing test's parameters.

    Parameters
    ----------
    z_a, z_b : ndarray, shape (K, 2)
        Each target's detection per scan, NaN where it was missed.
    priors : two (mean (4,), cov (4, 4))
        Initial densities of the two tracks, at their start scans.
    starts : two int
        Scan of each track's birth (its label's first element); earlier scans are ignored.
    sigma_accel, sigma_meas : float
    window : (int, int)

    Returns
    -------
    float
    """
    lo, hi = window
    bits = np.array(list(itertools.product((False, True), repeat=hi - lo)))
    n_hist, n_scans = bits.shape[0], z_a.shape[0]
    swapped = np.zeros((n_hist, n_scans), dtype=bool)
    swapped[:, lo:hi] = bits
    swapped[:, hi:] = bits[:, -1:]
    F = np.kron(np.eye(2), [[1.0, 1.0], [0.0, 1.0]])
    g = np.array([[0.5], [1.0]])
    Q = np.kron(np.eye(2), sigma_accel**2 * g @ g.T)
    H = np.array([[1.0, 0.0, 0.0, 0.0], [0.0, 0.0, 1.0, 0.0]])
    R = sigma_meas**2 * np.eye(2)
    loglik = np.zeros(n_hist)
    for (mean, cov), start, own, other in ((priors[0], starts[0], z_a, z_b), (priors[1], starts[1], z_b, z_a)):
        x = np.tile(mean, (n_hist, 1))
        P = np.tile(cov, (n_hist, 1, 1))
        for k in range(start, n_scans):
            if k > start:
                x = x @ F.T
                P = F @ P @ F.T + Q
            z = np.where(swapped[:, k, None], other[k], own[k])
            det = ~np.isnan(z[:, 0])
            S = H @ P @ H.T + R
            nu = np.where(det[:, None], z - x @ H.T, 0.0)
            gain = P @ H.T @ np.linalg.inv(S)
            d2 = np.einsum("hi,hi->h", nu, np.linalg.solve(S, nu[..., None])[..., 0])
            loglik += np.where(det, -0.5 * (d2 + np.log(np.linalg.det(2 * np.pi * S))), 0.0)
            x = np.where(det[:, None], x + np.einsum("hij,hj->hi", gain, nu), x)
            P = np.where(det[:, None, None], P - gain @ H @ P, P)
    end_swapped = swapped[:, -1]
    return float(np.exp(logsumexp(loglik[end_swapped]) - logsumexp(loglik)))


@pytest.mark.parametrize("seed", SEEDS)
def test_crossing_label_posterior_equals_enumeration(seed):
    # With the loose default sigma_a = 5 m/s^2 a bounce explains the crossing nearly as well
    # as a pass: the posterior probability that the labels swapped is 0.1-0.34 for these
    # seeds (0.04-0.34 over 100). The filter's own (summed over its hypotheses) must equal
    # the exact one. Before the Gibbs sampler had exchange moves it could not move a
    # measurement from one track to the other, kept only the assignment its chain started
    # from and said 0 or 1: it was off by 0.46 on average over these seeds, by up to 0.91.
    def swap_posterior(k, f):
        # P(a's label is on b | the label exists), read just after scan k.
        p = 0.0
        for w, tracks in f.hypotheses():
            for e in tracks:
                if e.label == labels[0] and np.hypot(*(e.position - b[k, [0, 2]])) < np.hypot(*(e.position - a[k, [0, 2]])):
                    p += w
        return p / f.existence_probabilities()[labels[0]]

    n = 40
    labels, posterior = [], {}

    def on_scan(k, f):
        if k == 10:  # as in the previous test, once the tracks' velocities have settled
            labels.extend(_nearest_label({e.label: e for e in f.estimates}, tr[k, [0, 2]], within=25.0) for tr in (a, b))
        if k >= 34:
            posterior[k] = swap_posterior(k, f)

    a = _cv_truth([-300, 10, -150, 5], n)
    b = _cv_truth([-300, 10, 150, -5], n)
    # The reference leaves clutter out, so these scans have none within 60 m of a target
    # (beyond every gate; elsewhere it is as usual): a clutter detection near the tracks at
    # the crossing (in a few per cent of runs) would otherwise be a third way to associate that
    # the reference does not weigh.
    _, sites, _, z_own, _ = _crossing_run(seed, sigma_accel=5.0, n_scans=n, on_scan=on_scan, clutter_free_m=60.0)
    birth_cov = np.diag([10.0**2, 10.0**2, 10.0**2, 10.0**2])
    priors = tuple((np.array([x, 0.0, y, 0.0]), birth_cov) for x, y in sites)
    # Compared at the last scan where both targets were detected, at it and at the one before:
    # where one was missed the posterior also weighs its track's death, which the reference
    # leaves out. Some scan of 34-39 qualifies unless misses at 3 or more of scans 33-39 cover
    # every pair (probability below 1e-3).
    both = ~np.isnan(z_own[:, :, 0]).any(axis=0)
    k = max(k for k in posterior if both[k] and both[k - 1])
    # Exchanges further than 30 m from the crossing (scans outside 27-33) change the exact
    # value by less than 1e-4 (checked against 24-36 on six seeds).
    p_exact = _swap_probability(z_own[0, : k + 1], z_own[1, : k + 1], priors, starts=[lab[0] for lab in labels],
                                sigma_accel=5.0, sigma_meas=5.0, window=(27, 34))
    # Measured |filter - exact|: at most 0.009 over these seeds, 0.023 over 100 (Gibbs
    # truncation: a hypothesis given one sample keeps only its best child, so the many
    # light swapped hypotheses lose a little more of their children's weight than the heavy
    # ones). 0.04 is far below the 0.1-0.9 errors of a sampler that does not mix.
    assert posterior[k] == pytest.approx(p_exact, abs=0.04), k


def test_vo_benchmark_first_40_scans():
    truth = vo_benchmark_truth()
    scans = simulate_scans(truth, p_detect=0.98, sigma_m=10.0, clutter_rate=30.0, bounds=VO_BOUNDS, rng=np.random.default_rng(0))
    f = GLMBFilter(vo_benchmark_config(), bounds=VO_BOUNDS, rng=np.random.default_rng(1))
    d, card = [], []
    for k in range(40):
        est = f.step(truth.times[k], scans[k])
        x = np.array([e.position for e in est]).reshape(-1, 2)
        d.append(ospa(x, truth.positions(k), c=100.0, p=1))
        card.append(abs(len(est) - truth.cardinality[k]))
    # Vo's reference truth (the default): 12.84 m and 0.15 here; over measurement seeds 0-9,
    # 10.9-14.3 m and 0.10-0.225 (the earlier recorded-at-birth truth: 12.42 m, 0.125 here,
    # 10.0-13.2 m and 0.05-0.175 over those seeds, when the bounds were 13.0 and 0.25).
    assert np.mean(d) < 15.0
    assert np.mean(card) < 0.3
    assert f.num_hypotheses <= 1000


def test_seeded_runs_are_identical():
    truth = vo_benchmark_truth()
    scans = simulate_scans(truth, p_detect=0.98, sigma_m=10.0, clutter_rate=30.0, bounds=VO_BOUNDS, rng=np.random.default_rng(3))
    outs = []
    for _ in range(2):
        f = GLMBFilter(vo_benchmark_config(), bounds=VO_BOUNDS, rng=np.random.default_rng(42))
        outs.append([f.step(truth.times[k], scans[k]) for k in range(25)])
    for e1, e2 in zip(*outs):
        assert [e.label for e in e1] == [e.label for e in e2]
        for x, y in zip(e1, e2):
            np.testing.assert_array_equal(x.mean, y.mean)


# ----------------------------------------------------------------------------- adaptive birth
def test_adaptive_birth_finds_a_target_anywhere():
    f = _filter(10, p_detect=0.95, clutter_rate=20.0, adaptive_birth=True)
    rng = np.random.default_rng(11)
    truth = _cv_truth([300, -4, 350, 6], 30)
    found, wrong_count = [], 0
    for k in range(30):
        pos = truth[k, [0, 2]] if k >= 5 else np.zeros((0, 2))
        est = f.step(float(k), _scan(rng, pos, sigma=10.0, clutter=20.0, p_detect=0.95))
        if k >= 10:
            wrong_count += len(est) != 1
            best = min(est, key=lambda e: np.hypot(*(e.position - truth[k, [0, 2]])))
            assert np.hypot(*(best.position - truth[k, [0, 2]])) < 30.0
            found.append(best.label)
    assert wrong_count <= 3
    # Born from a detection of scan 5 or 6, and the label is held.
    assert len(set(found)) == 1 and found[0][0] in (6, 7)


def test_adaptive_birth_does_not_confirm_clutter():
    f = _filter(12, p_detect=0.95, clutter_rate=30.0, adaptive_birth=True)
    rng = np.random.default_rng(13)
    counts = [len(f.step(float(k), _scan(rng, [], sigma=10.0, clutter=30.0))) for k in range(40)]
    assert np.mean(counts) < 0.2


# ----------------------------------------------------------------------------- robustness
def _assert_sane(f, est):
    assert np.all(np.isfinite(f.weights)) and f.weights.sum() == pytest.approx(1.0)
    assert np.all(np.isfinite(f.cardinality_pmf))
    for e in est:
        assert np.all(np.isfinite(e.mean)) and np.all(np.isfinite(e.cov)) and 0 <= e.existence <= 1
        assert np.all(np.linalg.eigvalsh(e.cov) > 0)


def test_empty_scans_and_no_births():
    f = _filter(0, births=(BirthComponent(0.0, 0.0),))
    for k in range(20):
        est = f.step(float(k), np.zeros((0, 2)))
        _assert_sane(f, est)
        assert est == []
    g = _filter(0)  # no birth model at all
    assert g.step(0.0, np.array([[1.0, 2.0]])) == [] and g.step(1.0, []) == []


def test_clutter_only_scans():
    f = _filter(1, clutter_rate=30.0, births=(BirthComponent(0.0, 0.0, sigma_pos_m=100.0),))
    rng = np.random.default_rng(2)
    counts = []
    for k in range(30):
        est = f.step(float(k), rng.uniform(-1000, 1000, size=(rng.poisson(30), 2)))
        _assert_sane(f, est)
        counts.append(len(est))
    assert np.mean(counts) < 0.2


def test_500_detections_per_scan():
    f = _filter(3, clutter_rate=500.0, births=(BirthComponent(0.0, 0.0, sigma_pos_m=20.0),), adaptive_birth=True)
    rng = np.random.default_rng(4)
    truth = _cv_truth([0, 5, 0, -5], 6)
    for k in range(6):
        z = np.concatenate([truth[k, [0, 2]][None] + rng.normal(0, 10, (1, 2)), rng.uniform(-1000, 1000, (499, 2))])
        est = f.step(float(k), z)
        _assert_sane(f, est)
    assert f.association_probabilities.shape == (500,)


def test_extreme_values_do_not_overflow():
    f = _filter(5, births=(BirthComponent(0.0, 0.0, sigma_pos_m=1.0, sigma_vel=0.1),), sigma_meas_m=0.5)
    est = f.step(0.0, np.array([[0.0, 0.0], [1e7, -1e7], [0.2, 0.1]]))
    _assert_sane(f, est)
    est = f.step(1e4, np.array([[5e5, 5e5]]))  # a very long gap
    _assert_sane(f, est)


def test_step_input_validation():
    f = _filter(0)
    f.step(5.0, np.zeros((0, 2)))
    with pytest.raises(ValueError):
        f.step(4.0, np.zeros((0, 2)))
    with pytest.raises(ValueError):
        f.step(6.0, np.zeros((3, 3)))
    with pytest.raises(ValueError):
        f.step(6.0, np.array([[np.nan, 1.0]]))
    with pytest.raises(ValueError):
        GLMBFilter(GLMBConfig(), bounds=(0, 0, -1, 1), rng=np.random.default_rng(0))
    with pytest.raises(TypeError):
        GLMBFilter(GLMBConfig(), bounds=BOUNDS, rng=np.random.RandomState(0))


def test_config_validation():
    cfg = GLMBConfig(births=[BirthComponent(1.0, 2.0)])
    assert isinstance(cfg.births, tuple)
    with pytest.raises(dataclasses.FrozenInstanceError):
        cfg.p_detect = 0.5
    for bad in (dict(p_detect=1.0), dict(p_survival=0.0), dict(clutter_rate=0.0), dict(max_hypotheses=0),
                dict(sigma_meas_m=math.nan), dict(births=(1, 2)), dict(gate_probability=1.0)):
        with pytest.raises(ValueError):
            GLMBConfig(**bad)
    with pytest.raises(ValueError):
        BirthComponent(0.0, 0.0, r=1.0)
    with pytest.raises(ValueError):
        BirthComponent(0.0, 0.0, sigma_pos_m=0.0)


def test_hypothesis_cap_and_pruning_threshold():
    truth = vo_benchmark_truth()
    scans = simulate_scans(truth, p_detect=0.98, sigma_m=10.0, clutter_rate=30.0, bounds=VO_BOUNDS, rng=np.random.default_rng(8))
    capped = GLMBFilter(vo_benchmark_config(max_hypotheses=5, gibbs_samples=50), bounds=VO_BOUNDS, rng=np.random.default_rng(0))
    pruned = GLMBFilter(vo_benchmark_config(hypothesis_threshold=0.01), bounds=VO_BOUNDS, rng=np.random.default_rng(0))
    d = []
    for k in range(30):
        est = capped.step(truth.times[k], scans[k])
        assert capped.num_hypotheses <= 5
        pruned.step(truth.times[k], scans[k])
        assert pruned.weights.min() >= 0.01 and pruned.weights.sum() == pytest.approx(1.0)
        x = np.array([e.position for e in est]).reshape(-1, 2)
        d.append(ospa(x, truth.positions(k), c=100.0, p=1))
    # Even five hypotheses track the benchmark's first 30 scans. On Vo's reference truth
    # (targets first seen one step from their birth sites, so births are confirmed later)
    # this mean was 16.7 for these scans, 10.7-18.9 (mean 13.5, sd 1.8) over measurement
    # seeds 0-19; 14.6 and 8.9-15.4 on the earlier recorded-at-birth truth, when the bound
    # was 16. No tracks at all would score about 100.
    assert np.mean(d) < 20.0
