"""The simulated benchmark scenarios are the ones the docs describe."""

import numpy as np

from tracker.scenarios import VO_BOUNDS, many_targets_truth, simulate_scans, vo_benchmark_config, vo_benchmark_truth


def test_vo_benchmark_truth():
    # The "recorded-at-birth" variant (start state recorded at the birth scan, gone at the
    # death scan); the default, Vo's reference truth, is pinned in test_vo_truth.py.
    truth = vo_benchmark_truth("recorded-at-birth")
    assert truth.states.shape == (100, 12, 4)
    np.testing.assert_array_equal(truth.times, np.arange(1.0, 101.0))
    card = truth.cardinality
    # Births at scans 1, 20, 40, 60, 80 (1-based), two deaths after scan 69.
    assert [card[k] for k in (0, 18, 19, 38, 39, 58, 59, 68, 69, 78, 79, 99)] == [3, 3, 6, 6, 8, 8, 10, 10, 8, 8, 10, 10]
    assert card.max() == 10
    # Noiseless constant velocity: target 2 (index 1) starts at (400, -600) with (-10, 5) m/s.
    np.testing.assert_allclose(truth.states[10, 1], [400.0 - 100.0, -10.0, -600.0 + 50.0, 5.0])
    cfg = vo_benchmark_config()
    assert (cfg.p_detect, cfg.p_survival, cfg.clutter_rate, cfg.sigma_accel, cfg.sigma_meas_m) == (0.98, 0.99, 30.0, 5.0, 10.0)
    assert [(b.x, b.y, b.r, b.sigma_pos_m) for b in cfg.births] == [
        (0.0, 0.0, 0.03, 10.0), (400.0, -600.0, 0.03, 10.0), (-800.0, -200.0, 0.03, 10.0), (-200.0, 800.0, 0.03, 10.0)]


def test_many_targets_truth_has_50_inside_the_region():
    truth, births = many_targets_truth(50, rng=np.random.default_rng(0))
    assert len(births) == 10
    assert truth.cardinality[40:].tolist() == [50] * 60 and truth.cardinality[:10].tolist() == [10] * 10
    pos = truth.states[..., [0, 2]][truth.present]
    assert np.all(np.abs(pos) <= 1000.0)


def test_simulated_scans_statistics():
    truth = vo_benchmark_truth()
    scans = simulate_scans(truth, p_detect=0.98, sigma_m=10.0, clutter_rate=30.0, bounds=VO_BOUNDS, rng=np.random.default_rng(5))
    n = np.array([s.shape[0] for s in scans])
    expected = 30.0 + 0.98 * truth.cardinality
    assert abs(n.mean() - expected.mean()) < 1.5
    assert all(s.shape[1] == 2 and np.all(np.isfinite(s)) for s in scans)
