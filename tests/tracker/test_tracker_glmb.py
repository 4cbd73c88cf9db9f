"""The GLMB filter: exact reference values, scenarios (births, deaths, misses, crossings), robustness."""

import dataclasses
import itertools
import math

import numpy as np
import pytest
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


def _scan(rng, positions, *, sigma, clutter, p_detect=1.0):
    pos = np.asarray(positions, dtype=float).reshape(-1, 2)
    hit = rng.random(pos.shape[0]) < p_detect
    det = pos[hit] + sigma * rng.standard_normal((int(hit.sum()), 2))
    clut = rng.uniform(-1000, 1000, size=(rng.poisson(clutter), 2))
    z = np.concatenate([det, clut])
    return z[rng.permutation(z.shape[0])]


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
    # A large sample budget, so that even low-weight hypotheses get both of their children.
    cfg = dict(p_survival=0.99, p_detect=0.9, clutter_rate=1e-3, births=(BirthComponent(0.0, 0.0, r=0.03),),
               gibbs_samples=20_000)
    f = _filter(2, **cfg)
    rng = np.random.default_rng(3)
    truth = _cv_truth([0, 3, 0, 2], 8)
    for k in range(8):
        f.step(float(k), truth[k, [0, 2]][None] + rng.normal(0, 5, size=(1, 2)))
    r0 = f.existence_probabilities()[(0, 0)]
    assert r0 > 0.99
    f.step(8.0, np.zeros((0, 2)))
    r1 = f.existence_probabilities()[(0, 0)]
    expected = r0 * 0.99 * 0.1 / (1 - r0 * 0.99 * 0.9)
    # Equal up to the Gibbs truncation of negligible hypotheses.
    assert r1 == pytest.approx(expected, abs=1e-4)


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


def test_births_deaths_and_missed_detections():
    sites = (BirthComponent(-500.0, 0.0, sigma_pos_m=10.0, r=0.03), BirthComponent(500.0, 0.0, sigma_pos_m=10.0, r=0.03))
    f = _filter(6, p_detect=0.95, clutter_rate=5.0, births=sites)
    rng = np.random.default_rng(7)
    a = _cv_truth([-500, 8, 0, 4], 40)
    b = _cv_truth([500, -6, 0, 5], 40)
    miss_a = {12, 20, 21}  # a single miss, then two consecutive misses
    seen = []
    for k in range(40):
        pos = []
        if k not in miss_a:
            pos.append(a[k, [0, 2]])
        if 10 <= k < 25:  # b is born at scan 10 and dies after scan 24
            pos.append(b[k - 10, [0, 2]])
        z = _scan(rng, pos, sigma=8.0, clutter=5.0)
        est = f.step(float(k), z)
        seen.append({e.label: e for e in est})
    label_a = next(iter(seen[3]))
    assert label_a[0] == 0
    # b is found within 2 scans of its birth, with a label of its birth scan and second site.
    label_b = next(lab for lab in seen[12] if lab != label_a)
    assert label_b[0] in (10, 11) and label_b[1] == 1
    # A single miss does not lose the track.
    assert label_a in seen[12]
    # After two consecutive misses the same label comes back with the next detections.
    assert label_a in seen[24] and label_a in seen[39]
    # b is gone within 3 scans of its death, and nothing else was ever confirmed.
    assert all(label_b not in s for s in seen[28:])
    for k in list(range(3, 10)) + list(range(28, 40)):
        assert set(seen[k]) == {label_a}, (k, seen[k].keys())
    for k in range(12, 25):
        assert set(seen[k]) >= {label_b} and len(seen[k]) <= 2
    assert {lab for s in seen for lab in s} == {label_a, label_b}


def test_crossing_targets_keep_their_labels():
    sites = (BirthComponent(-300.0, -150.0, sigma_pos_m=10.0, r=0.03), BirthComponent(-300.0, 150.0, sigma_pos_m=10.0, r=0.03))
    f = _filter(8, p_detect=0.98, sigma_meas_m=5.0, clutter_rate=10.0, births=sites)
    rng = np.random.default_rng(9)
    a = _cv_truth([-300, 10, -150, 5], 60)
    b = _cv_truth([-300, 10, 150, -5], 60)  # the two cross at scan 30 at (0, 0)
    owner = {}
    for k in range(60):
        est = f.step(float(k), _scan(rng, [a[k, [0, 2]], b[k, [0, 2]]], sigma=5.0, clutter=10.0, p_detect=0.98))
        if k < 3:
            continue
        assert len(est) == 2, (k, est)
        for e in est:
            da = np.hypot(*(e.position - a[k, [0, 2]]))
            db = np.hypot(*(e.position - b[k, [0, 2]]))
            who = "a" if da < db else "b"
            if abs(k - 30) > 3:  # away from the crossing point the nearest truth is unambiguous
                assert min(da, db) < 25.0
                assert owner.setdefault(e.label, who) == who, (k, e.label)
    assert sorted(owner.values()) == ["a", "b"]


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
    assert np.mean(d) < 13.0
    assert np.mean(card) < 0.25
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
    # Even five hypotheses track the benchmark's first 30 scans.
    assert np.mean(d) < 16.0
