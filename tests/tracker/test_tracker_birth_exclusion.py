"""Birth terms (configured, adaptive per Reuter et al.) and two-filter detection exclusion."""

import numpy as np
import pytest

from tracker import BirthComponent, GLMBConfig, GLMBFilter, TrackEstimate, unexplained_by_estimates, unexplained_mask
from tracker.birth import AdaptiveBirth, BirthTerms, configured_births


def test_configured_births_means_and_covariances():
    terms = configured_births((BirthComponent(1.0, 2.0, vx=3.0, vy=4.0, sigma_pos_m=5.0, sigma_vel=2.0, r=0.1),))
    np.testing.assert_array_equal(terms.means, [[1.0, 3.0, 2.0, 4.0]])
    np.testing.assert_array_equal(terms.covs[0], np.diag([25.0, 4.0, 25.0, 4.0]))
    assert terms.r.tolist() == [0.1] and len(configured_births(())) == 0
    with pytest.raises(ValueError):
        BirthTerms(np.zeros((1, 4)), np.eye(4)[None], np.array([1.0]))


def test_adaptive_birth_existence_formula():
    ab = AdaptiveBirth(rate=0.5, r_max=0.3, min_r=1e-3, sigma_pos_m=10.0, sigma_vel=7.0, max_births=10)
    z = np.array([[0.0, 0.0], [10.0, 5.0], [50.0, -5.0]])
    r_u = np.array([0.9, 0.0, 0.5])
    terms = ab.propose(z, r_u)
    free = 1.0 - r_u
    expected = np.minimum(0.3, 0.5 * free / free.sum())  # 0.5 * [0.1, 1, 0.5] / 1.6
    np.testing.assert_allclose(terms.r, expected)
    np.testing.assert_array_equal(terms.means[:, [0, 2]], z)
    np.testing.assert_array_equal(terms.means[:, [1, 3]], 0.0)
    np.testing.assert_array_equal(terms.covs[1], np.diag([100.0, 49.0, 100.0, 49.0]))
    # Fully explained detections spawn nothing; the cap keeps the most probable.
    assert len(ab.propose(z, np.ones(3))) == 0
    capped = AdaptiveBirth(rate=0.5, r_max=0.3, min_r=1e-3, sigma_pos_m=10.0, sigma_vel=7.0, max_births=1).propose(z, r_u)
    np.testing.assert_array_equal(capped.means[:, [0, 2]], z[[1]])


def test_unexplained_mask_hand_cases():
    z = np.array([[0.0, 0.0], [5.0, 5.0], [100.0, 0.0], [200.0, 0.0]])
    agents = np.array([[3.0, 3.0], [195.0, 0.0]])
    keep = unexplained_mask(z, agents, sigma_meas_m=10.0)
    assert keep.tolist() == [False, False, True, False]
    # A wide agent covariance explains more.
    keep_wide = unexplained_mask(z, agents[:1], sigma_meas_m=10.0, covariances=np.diag([2500.0, 2500.0])[None])
    assert keep_wide.tolist() == [False, False, False, True]
    assert unexplained_mask(z, np.zeros((0, 2)), sigma_meas_m=10.0).all()
    assert unexplained_mask(np.zeros((0, 2)), agents, sigma_meas_m=10.0).shape == (0,)
    # One-to-one: each agent explains only its best gated detection; a target next to an agent stays.
    keep_11 = unexplained_mask(z, agents, sigma_meas_m=10.0, one_to_one=True)
    assert keep_11.tolist() == [True, False, True, False]
    est = [TrackEstimate((0, 0), [3.0, 0.0, 3.0, 0.0], np.eye(4), 1.0)]
    assert unexplained_by_estimates(z, est, sigma_meas_m=10.0).tolist() == [False, False, True, True]


def test_exclusion_stops_an_agent_from_spawning_a_target():
    """An agent flies through a target birth site: without exclusion the target filter confirms it."""
    cfg = GLMBConfig(p_detect=0.95, clutter_rate=5.0, births=(BirthComponent(0.0, 0.0, sigma_pos_m=30.0),))
    rng = np.random.default_rng(0)
    plain = GLMBFilter(cfg, bounds=(-1000, -1000, 1000, 1000), rng=np.random.default_rng(1))
    gated = GLMBFilter(cfg, bounds=(-1000, -1000, 1000, 1000), rng=np.random.default_rng(1))
    n_plain = n_gated = 0
    for k in range(20):
        agent = np.array([-100.0 + 10.0 * k, 0.0])
        z = np.concatenate([agent[None] + rng.normal(0, 10, (1, 2)), rng.uniform(-1000, 1000, (rng.poisson(5), 2))])
        n_plain += len(plain.step(float(k), z))
        keep = unexplained_mask(z, agent[None], sigma_meas_m=10.0)
        n_gated += len(gated.step(float(k), z[keep]))
    assert n_plain >= 8
    assert n_gated == 0
