"""Models and batched Kalman code: hand-computed values and equality with filterpy."""

import numpy as np
import pytest
from filterpy.kalman import KalmanFilter
from scipy.stats import multivariate_normal

from tracker import kalman
from tracker.models import ConstantVelocity, PositionMeasurement


def test_cv_matrices_hand_computed():
    cv = ConstantVelocity(sigma_accel=2.0)
    f = cv.transition(3.0)
    np.testing.assert_array_equal(f, [[1, 3, 0, 0], [0, 1, 0, 0], [0, 0, 1, 3], [0, 0, 0, 1]])
    q = cv.noise(3.0)
    # sigma^2 [[dt^4/4, dt^3/2], [dt^3/2, dt^2]] = 4 * [[81/4, 27/2], [27/2, 9]]
    block = np.array([[81.0, 54.0], [54.0, 36.0]])
    np.testing.assert_allclose(q[:2, :2], block)
    np.testing.assert_allclose(q[2:, 2:], block)
    assert np.all(q[:2, 2:] == 0) and np.all(q[2:, :2] == 0)


def test_models_reject_bad_values():
    with pytest.raises(ValueError):
        ConstantVelocity(sigma_accel=0.0)
    with pytest.raises(ValueError):
        PositionMeasurement(sigma_m=-1.0)
    with pytest.raises(ValueError):
        ConstantVelocity(1.0).predict(np.zeros((1, 4)), np.eye(4)[None], -1.0)


def _random_tracks(rng, n):
    means = rng.normal(0.0, 300.0, size=(n, 4))
    a = rng.normal(size=(n, 4, 4))
    covs = a @ np.swapaxes(a, 1, 2) * 50.0 + np.eye(4) * 5.0
    return means, covs


def test_batched_kalman_equals_filterpy():
    rng = np.random.default_rng(11)
    cv = ConstantVelocity(sigma_accel=5.0)
    pm = PositionMeasurement(sigma_m=10.0)
    means, covs = _random_tracks(rng, 7)
    z = rng.normal(0.0, 300.0, size=(7, 2))
    for dt in (0.0, 0.37, 1.0, 4.5):
        pm_means, pm_covs = kalman.predict(cv, means, covs, dt)
        innov = kalman.innovate(pm, pm_means, pm_covs)
        post = kalman.updated_means(pm, pm_means, innov, z, np.arange(7), np.arange(7))
        _, loglik = kalman.pair_statistics(pm, innov, z)
        for t in range(7):
            kf = KalmanFilter(dim_x=4, dim_z=2)
            kf.x = means[t].copy()
            kf.P = covs[t].copy()
            kf.F = cv.transition(dt)
            kf.Q = cv.noise(dt)
            kf.H = pm.matrix
            kf.R = pm.noise_covariance()
            kf.predict()
            np.testing.assert_allclose(pm_means[t], kf.x, rtol=0, atol=1e-9)
            np.testing.assert_allclose(pm_covs[t], kf.P, rtol=1e-12, atol=1e-9)
            kf.update(z[t])
            np.testing.assert_allclose(post[t], kf.x, rtol=0, atol=1e-9)
            np.testing.assert_allclose(innov.cov_post[t], kf.P, rtol=1e-12, atol=1e-9)
            np.testing.assert_allclose(loglik[t, t], kf.log_likelihood, rtol=1e-9)


def test_pair_statistics_match_scipy():
    rng = np.random.default_rng(3)
    pm = PositionMeasurement(sigma_m=7.0)
    means, covs = _random_tracks(rng, 4)
    innov = kalman.innovate(pm, means, covs)
    z = rng.normal(0.0, 300.0, size=(5, 2))
    d2, loglik = kalman.pair_statistics(pm, innov, z)
    for t in range(4):
        s = covs[t][np.ix_([0, 2], [0, 2])] + 49.0 * np.eye(2)
        for j in range(5):
            nu = z[j] - means[t, [0, 2]]
            assert d2[t, j] == pytest.approx(nu @ np.linalg.solve(s, nu), rel=1e-10)
            assert loglik[t, j] == pytest.approx(multivariate_normal(means[t, [0, 2]], s).logpdf(z[j]), rel=1e-10)


def test_empty_batches():
    pm = PositionMeasurement(sigma_m=1.0)
    innov = kalman.innovate(pm, np.zeros((0, 4)), np.zeros((0, 4, 4)))
    d2, ll = kalman.pair_statistics(pm, innov, np.zeros((3, 2)))
    assert d2.shape == (0, 3) and ll.shape == (0, 3)
    m, c = kalman.predict(ConstantVelocity(1.0), np.zeros((0, 4)), np.zeros((0, 4, 4)), 1.0)
    assert m.shape == (0, 4) and c.shape == (0, 4, 4)
