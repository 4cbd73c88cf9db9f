"""The radar's range-bearing model (tracker.range_bearing): Jacobian, wrapping, consistency.

References: the linear position model on near-linear geometry (where the two must agree),
an importance-sampling posterior and Monte-Carlo NEES on far-range geometry.
"""

import math

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from scipy.stats import chi2

from tracker import BirthComponent, GLMBConfig, GLMBFilter, kalman
from tracker.birth import AdaptiveBirth
from tracker.models import ConstantVelocity, PositionMeasurement
from tracker.range_bearing import RangeBearingMeasurement, wrap_angle


def _model(**kw):
    args = dict(sensor_x=-3000.0, sensor_y=-4000.0, sigma_range_m=10.0, sigma_azimuth_rad=math.radians(0.15))
    args.update(kw)
    return RangeBearingMeasurement(**args)


def test_validation_names_the_field():
    with pytest.raises(ValueError, match="sigma_range_m"):
        _model(sigma_range_m=0.0)
    with pytest.raises(ValueError, match="sigma_azimuth_rad"):
        _model(sigma_azimuth_rad=float("nan"))
    with pytest.raises(ValueError, match="sensor_x"):
        _model(sensor_x=float("inf"))


def test_predicted_plot_is_range_and_clockwise_azimuth():
    m = _model(sensor_x=100.0, sensor_y=200.0)
    means = np.array([[100.0, 0, 1200.0, 0], [1100.0, 0, 200.0, 0], [100.0, 0, -800.0, 0], [-900.0, 0, 200.0, 0]])
    z, _ = m.predict_measurement(means)
    np.testing.assert_allclose(z[:, 0], 1000.0)
    # North, east, south, west: 0, 90, 180, -90 degrees (clockwise from north).
    np.testing.assert_allclose(np.degrees(z[:, 1]), [0.0, 90.0, 180.0, -90.0], atol=1e-12)


@settings(max_examples=60, deadline=None)
@given(x=st.floats(-20000, 20000), y=st.floats(-20000, 20000))
def test_jacobian_matches_finite_differences(x, y):
    m = _model()
    if math.hypot(x - m.sensor_x, y - m.sensor_y) < 50.0:
        return
    mean = np.array([[x, 3.0, y, -2.0]])
    _, h = m.predict_measurement(mean)
    eps = 1e-3
    num = np.zeros((2, 4))
    for k in range(4):
        d = np.zeros(4)
        d[k] = eps
        zp, _ = m.predict_measurement(mean + d)
        zm, _ = m.predict_measurement(mean - d)
        num[:, k] = m.residual(zp, zm)[0] / (2 * eps)
    np.testing.assert_allclose(h[0], num, rtol=1e-5, atol=1e-9)


def test_residual_wraps_the_azimuth_across_north():
    m = _model()
    z = np.array([[1000.0, math.radians(359.0)]])
    z_hat = np.array([[990.0, math.radians(1.0)]])
    np.testing.assert_allclose(m.residual(z, z_hat), [[10.0, math.radians(-2.0)]], atol=1e-12)
    np.testing.assert_allclose(m.residual(z_hat, z), [[-10.0, math.radians(2.0)]], atol=1e-12)
    assert np.all(np.abs(wrap_angle(np.linspace(-20, 20, 101))) <= math.pi)


def test_cartesian_round_trip_and_covariance_axes():
    m = _model()
    xy = np.array([[500.0, 700.0], [2500.0, -100.0]])
    np.testing.assert_allclose(m.to_cartesian(m.from_cartesian(xy)), xy, atol=1e-9)
    cov = m.position_covariance(xy)
    for k in range(2):
        los = (xy[k] - [m.sensor_x, m.sensor_y])
        rho = np.linalg.norm(los)
        u = los / rho
        v = np.array([-u[1], u[0]])
        assert u @ cov[k] @ u == pytest.approx(m.sigma_range_m**2, rel=1e-9)
        assert v @ cov[k] @ v == pytest.approx((rho * m.sigma_azimuth_rad) ** 2, rel=1e-9)
        assert u @ cov[k] @ v == pytest.approx(0.0, abs=1e-6)
    xy_b, cov_b = m.birth_positions(m.from_cartesian(xy))
    np.testing.assert_allclose(xy_b, xy, atol=1e-9)
    np.testing.assert_allclose(cov_b, cov, rtol=1e-9)
    np.testing.assert_allclose(m.log_clutter_jacobian(m.from_cartesian(xy)), np.log(np.hypot(*(xy - [-3000, -4000]).T)))


def _linear_update(mean, cov, z_xy, r_xy):
    h = PositionMeasurement(1.0).matrix
    s = h @ cov @ h.T + r_xy
    k = cov @ h.T @ np.linalg.inv(s)
    return mean + k @ (z_xy - h @ mean), (np.eye(4) - k @ h) @ cov


def test_near_linear_geometry_agrees_with_the_linear_position_update():
    # Far from the radar with a tight prior, the polar map is linear over the prior: the EKF
    # update in polar coordinates equals the linear update of the converted plot with the
    # plot's converted covariance.
    m = _model(sensor_x=0.0, sensor_y=0.0, sigma_range_m=15.0, sigma_azimuth_rad=15.0 / 8000.0)
    mean = np.array([5000.0, 4.0, 6000.0, -3.0])
    cov = np.diag([20.0, 2.0, 20.0, 2.0]) ** 2
    z = m.from_cartesian(np.array([[5012.0, 5991.0]]))
    inn = kalman.innovate(m, mean[None], cov[None])
    post = kalman.updated_means(m, mean[None], inn, z, np.array([0]), np.array([0]))[0]
    z_xy = m.to_cartesian(z)[0]
    ref_mean, ref_cov = _linear_update(mean, cov, z_xy, m.position_covariance(z_xy[None])[0])
    np.testing.assert_allclose(post, ref_mean, atol=0.05)
    # Linearised at the prior mean vs at the plot: equal to 1e-4 of the variances.
    np.testing.assert_allclose(inn.cov_post[0], ref_cov, rtol=1e-3, atol=1e-4 * ref_cov.max())


def test_glmb_with_polar_plots_matches_the_linear_model_on_near_linear_geometry():
    # The same scans, once as plots with the polar model, once converted to ENU with the
    # equivalent isotropic covariance (sigma_range = rho * sigma_azimuth at the target's
    # range): same tracks, same existence, same estimates to a small fraction of the noise.
    # This also checks the clutter Jacobian: without it the polar likelihood ratios would be
    # off by the range (~8000) and the existence probabilities with them.
    sigma = 10.0
    m = _model(sensor_x=0.0, sensor_y=0.0, sigma_range_m=sigma, sigma_azimuth_rad=sigma / 8000.0)
    births = (BirthComponent(4800.0, 6400.0, vx=5.0, vy=0.0, sigma_pos_m=30.0, sigma_vel=3.0, r=0.1),)
    cfg = GLMBConfig(p_detect=0.9, clutter_rate=3.0, sigma_meas_m=sigma, sigma_accel=0.5, births=births,
                     gibbs_samples=200)
    bounds = (4000.0, 5600.0, 5600.0, 7200.0)
    polar = GLMBFilter(cfg, bounds=bounds, rng=np.random.default_rng(5))
    cart = GLMBFilter(cfg, bounds=bounds, rng=np.random.default_rng(5))
    rng = np.random.default_rng(11)
    pos = np.array([4800.0, 6400.0])
    for k in range(12):
        true_z = m.from_cartesian(pos[None])[0]
        z = true_z + rng.normal(0.0, [m.sigma_range_m, m.sigma_azimuth_rad])
        clutter = rng.uniform(bounds[:2], bounds[2:], size=(2, 2))
        plots = np.vstack([z[None], m.from_cartesian(clutter)])
        est_p = polar.step(float(k), plots, measurement=m)
        est_c = cart.step(float(k), m.to_cartesian(plots))
        assert [e.label for e in est_p] == [e.label for e in est_c]
        for a, b in zip(est_p, est_c):
            assert abs(a.existence - b.existence) < 0.02, (k, a.existence, b.existence)
            assert np.hypot(*(a.position - b.position)) < 0.5, (k, a.position, b.position)
        pos = pos + [5.0, 0.0]
    assert [e.label for e in est_p] == [(0, 0)]


def _importance_posterior(prior_mean, prior_cov, z, m, *, n, rng):
    """Reference posterior mean and covariance of one update by importance sampling (prior as proposal)."""
    x = rng.multivariate_normal(prior_mean, prior_cov, size=n)
    z_hat, _ = m.predict_measurement(x)
    nu = m.residual(np.broadcast_to(z, z_hat.shape), z_hat)
    r_inv = np.linalg.inv(m.noise_covariance())
    logw = -0.5 * np.einsum("ni,ij,nj->n", nu, r_inv, nu)
    w = np.exp(logw - logw.max())
    w /= w.sum()
    mean = w @ x
    d = x - mean
    return mean, (d * w[:, None]).T @ d


def test_far_range_update_matches_an_importance_sampling_reference():
    # 25 km out, 0.3 deg azimuth noise: the plot is a 130 m x 10 m ellipse across the line
    # of sight, and the prior (60 m) is wider than it in range, narrower across.
    m = _model(sensor_x=0.0, sensor_y=0.0, sigma_range_m=10.0, sigma_azimuth_rad=math.radians(0.3))
    prior_mean = np.array([15000.0, 20.0, 20000.0, -5.0])
    prior_cov = np.diag([60.0, 5.0, 60.0, 5.0]) ** 2
    rng = np.random.default_rng(3)
    z = m.from_cartesian(np.array([[15040.0, 19950.0]]))[0]
    inn = kalman.innovate(m, prior_mean[None], prior_cov[None])
    ekf_mean = kalman.updated_means(m, prior_mean[None], inn, z[None], np.array([0]), np.array([0]))[0]
    ref_mean, ref_cov = _importance_posterior(prior_mean, prior_cov, z, m, n=400_000, rng=rng)
    sd = np.sqrt(np.diag(ref_cov))
    assert np.all(np.abs(ekf_mean - ref_mean) < 0.05 * sd), (ekf_mean - ref_mean) / sd
    np.testing.assert_allclose(np.sqrt(np.diag(inn.cov_post[0])), sd, rtol=0.05)


def _nees_run(m, *, steps, runs, rng, converted_sigma=None):
    """Mean NEES per step over Monte-Carlo runs of a single-target EKF (or converted-plot KF)."""
    cv = ConstantVelocity(0.05)
    lin = PositionMeasurement(converted_sigma) if converted_sigma is not None else None
    x0 = np.array([12000.0, -15.0, 18000.0, 10.0])
    p0 = np.diag([50.0, 5.0, 50.0, 5.0]) ** 2
    nees = np.zeros((runs, steps))
    for r in range(runs):
        truth = x0.copy()
        mean = rng.multivariate_normal(x0, p0)
        cov = p0.copy()
        for k in range(steps):
            if k:
                truth = cv.transition(1.0) @ truth + rng.multivariate_normal(np.zeros(4), cv.noise(1.0))
                mean, cov = kalman.predict(cv, mean[None], cov[None], 1.0)
                mean, cov = mean[0], cov[0]
            z = m.from_cartesian(truth[[0, 2]][None])[0] + rng.normal(0.0, [m.sigma_range_m, m.sigma_azimuth_rad])
            model, meas = (m, z) if lin is None else (lin, m.to_cartesian(z[None])[0])
            inn = kalman.innovate(model, mean[None], cov[None])
            mean = kalman.updated_means(model, mean[None], inn, meas[None], np.array([0]), np.array([0]))[0]
            cov = inn.cov_post[0]
            e = truth - mean
            nees[r, k] = e @ np.linalg.solve(cov, e)
    return nees.mean(axis=0)


def test_far_range_ekf_is_consistent_nees_within_its_95_percent_bounds():
    m = _model(sensor_x=0.0, sensor_y=0.0, sigma_range_m=10.0, sigma_azimuth_rad=math.radians(0.25))
    runs, steps = 200, 20
    mean_nees = _nees_run(m, steps=steps, runs=runs, rng=np.random.default_rng(42))
    lo, hi = chi2.ppf([0.025, 0.975], 4 * runs) / runs
    inside = (mean_nees > lo) & (mean_nees < hi)
    # 95 % bounds per step: allow the one or two steps in twenty a consistent filter leaves out.
    assert inside.sum() >= steps - 2, (mean_nees, lo, hi)
    assert lo < mean_nees.mean() < hi
    # Converting the same plots to ENU with a fixed isotropic covariance of the range noise
    # is not consistent (the 94 m cross-range spread is ignored): far out of the bounds.
    bad = _nees_run(m, steps=steps, runs=60, rng=np.random.default_rng(42), converted_sigma=10.0)
    assert bad[5:].mean() > 3 * hi


def test_adaptive_birth_takes_the_plot_covariance():
    m = _model(sensor_x=0.0, sensor_y=0.0)
    plots = m.from_cartesian(np.array([[6000.0, 8000.0], [100.0, 9000.0]]))
    xy, cov = m.birth_positions(plots)
    ab = AdaptiveBirth(rate=0.5, r_max=0.2, min_r=1e-4, sigma_pos_m=10.0, sigma_vel=7.0, max_births=10)
    terms = ab.propose(xy, np.array([0.0, 0.0]), covariances=cov)
    np.testing.assert_allclose(terms.means[:, [0, 2]], xy, atol=1e-9)
    np.testing.assert_allclose(terms.covs[:, [0, 2]][:, :, [0, 2]], cov, rtol=1e-12)
    np.testing.assert_allclose(terms.covs[:, 1, 1], 49.0)
    plain = ab.propose(xy, np.array([0.0, 0.0]))
    np.testing.assert_allclose(plain.covs[:, 0, 0], 100.0)


def test_glmb_adaptive_birth_from_plots_tracks_a_target_across_north():
    # No configured births: the track is born from plots (adaptive birth, converted with the
    # plot covariance) and followed while it crosses the radar's north (azimuth 359 -> 1 deg).
    m = _model(sensor_x=0.0, sensor_y=0.0, sigma_range_m=8.0, sigma_azimuth_rad=math.radians(0.1))
    cfg = GLMBConfig(p_detect=0.95, clutter_rate=2.0, sigma_meas_m=8.0, sigma_accel=0.5, adaptive_birth=True,
                     adaptive_birth_rate=0.5, adaptive_birth_r_max=0.3, adaptive_birth_sigma_vel=15.0,
                     gibbs_samples=300)
    bounds = (-1500.0, 8000.0, 1500.0, 11000.0)
    f = GLMBFilter(cfg, bounds=bounds, rng=np.random.default_rng(0))
    rng = np.random.default_rng(1)
    pos, vel = np.array([-300.0, 9500.0]), np.array([12.0, 0.0])
    errors, labels = [], set()
    for k in range(50):
        z = m.from_cartesian(pos[None])[0] + rng.normal(0.0, [m.sigma_range_m, m.sigma_azimuth_rad])
        clutter = m.from_cartesian(rng.uniform(bounds[:2], bounds[2:], size=(rng.poisson(2.0), 2)))
        plots = np.vstack([z[None], clutter])
        plots[:, 1] %= 2 * math.pi   # radar azimuths in [0, 360): 359 deg, not -1 deg
        est = f.step(float(k), plots, measurement=m)
        if k >= 8:
            near = [e for e in est if np.hypot(*(e.position - pos)) < 60.0]
            assert len(near) == 1, (k, est)
            labels.add(near[0].label)
            errors.append(np.hypot(*(near[0].position - pos)))
        pos = pos + vel
    assert len(labels) == 1   # one track, kept across azimuth 0
    assert np.mean(errors) < 15.0
