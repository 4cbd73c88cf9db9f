"""The jump-Markov (IMM) track densities: against filterpy's IMMEstimator for one target,
the compiled interaction against a plain one, and the multi-target filter on turning targets."""

import numpy as np
import pytest
from filterpy.kalman import ExtendedKalmanFilter, IMMEstimator, KalmanFilter

from tracker import BirthComponent, GLMBConfig, GLMBFilter, imm, ospa
from tracker._motion import imm_mix
from tracker.glmb import motion_model
from tracker.models import CoordinatedTurn, PositionMeasurement, ZeroTurnConstantVelocity, ct_jacobian, ct_transition
from tracker.range_bearing import RangeBearingMeasurement
from tracker.scenarios import MANOEUVRE_BOUNDS, simulate_scans, turning_pair_truth


class _CoordinatedTurnEKF(ExtendedKalmanFilter):
    """filterpy's EKF with the CT transition (the plain reference) and a linear position measurement."""

    def __init__(self, model: CoordinatedTurn, sigma_meas: float):
        super().__init__(dim_x=5, dim_z=2)
        self.model = model
        self.dt = 1.0
        self.H = PositionMeasurement(sigma_meas).matrix_for(5)
        self.R = np.eye(2) * sigma_meas**2

    def predict(self, u=0):
        self.F = ct_jacobian(self.x, self.dt)
        self.Q = self.model.noise(self.dt)
        self.x = ct_transition(self.x, self.dt)
        self.P = self.F @ self.P @ self.F.T + self.Q
        self.x_prior, self.P_prior = self.x.copy(), self.P.copy()

    def update(self, z):
        super().update(z, HJacobian=lambda x: self.H, Hx=lambda x: self.H @ x)


def _reference_imm(mean, cov, *, sigma_accel, sigma_turn, sigma_meas, transition, mu0):
    zt = ZeroTurnConstantVelocity(sigma_accel)
    cv = KalmanFilter(dim_x=5, dim_z=2)
    cv.H = PositionMeasurement(sigma_meas).matrix_for(5)
    cv.R = np.eye(2) * sigma_meas**2
    ct = _CoordinatedTurnEKF(CoordinatedTurn(sigma_accel, sigma_turn), sigma_meas)
    for f in (cv, ct):
        f.x = np.array(mean, dtype=float)
        f.P = np.array(cov, dtype=float)
    ref = IMMEstimator([cv, ct], mu=np.array(mu0, dtype=float), M=np.array(transition, dtype=float))
    ref.cbar = np.array(mu0, dtype=float)  # a newborn track is updated before any prediction

    def set_dt(dt):
        cv.F, cv.Q = zt.transition(dt), zt.noise(dt)
        ct.dt = dt

    return ref, set_dt


def _target(times, rng, *, sigma_meas):
    """Straight, then a left turn at 0.12 rad/s, then a right turn at 0.05 rad/s."""
    s = np.array([-300.0, 18.0, 100.0, 6.0, 0.0])
    states = [s.copy()]
    for k in range(1, len(times)):
        s[4] = 0.0 if k < 8 else (0.12 if k < 25 else -0.05)
        s = ct_transition(s, times[k] - times[k - 1])
        states.append(s.copy())
    states = np.array(states)
    return states, states[:, [0, 2]] + rng.normal(0, sigma_meas, (len(times), 2))


def test_one_track_is_filterpys_imm_step_for_step():
    rng = np.random.default_rng(4)
    times = np.cumsum(np.r_[0.0, rng.uniform(0.5, 2.0, 39)])
    sigma_meas = 8.0
    _, z = _target(times, rng, sigma_meas=sigma_meas)
    transition = np.array([[0.85, 0.15], [0.05, 0.95]])
    mu0 = np.array([0.7, 0.3])
    jm = imm.JumpMarkovMotion((ZeroTurnConstantVelocity(1.5), CoordinatedTurn(1.5, 0.04)), transition, mu0)
    pm = PositionMeasurement(sigma_meas)
    mean0 = np.array([z[0, 0], 0.0, z[0, 1], 0.0, 0.0])
    cov0 = np.diag([30.0**2, 25.0**2, 30.0**2, 25.0**2, 0.1**2])
    ref, set_dt = _reference_imm(mean0, cov0, sigma_accel=1.5, sigma_turn=0.04, sigma_meas=sigma_meas,
                                 transition=transition, mu0=mu0)
    means, covs, probs = jm.birth_mixture(mean0[None], cov0[None])
    for k, t in enumerate(times):
        if k:
            dt = t - times[k - 1]
            means, covs, probs = jm.predict(means, covs, probs, dt)
            set_dt(dt)
            ref.predict()
            for j, f in enumerate(ref.filters):
                np.testing.assert_allclose(means[0, j], f.x, rtol=1e-10, atol=1e-8)
                np.testing.assert_allclose(covs[0, j], f.P, rtol=1e-10, atol=1e-8)
            np.testing.assert_allclose(probs[0], ref.cbar, rtol=1e-12, atol=1e-14)
        mi = imm.mixture_innovate(pm, means, covs, probs)
        _, loglik, mode_ll = imm.mixture_pair_statistics(pm, mi, z[k][None])
        cbar = ref.cbar.copy()  # the update recomputes it for the next scan
        ref.update(z[k])
        np.testing.assert_allclose(loglik[0, 0], np.log(np.dot(cbar, ref.likelihood)), rtol=1e-11)
        means, covs, probs = imm.mixture_posteriors(pm, means, mi, mode_ll, z[k][None], np.array([0]), np.array([0]))
        for j, f in enumerate(ref.filters):
            np.testing.assert_allclose(means[0, j], f.x, rtol=1e-10, atol=1e-8)
            np.testing.assert_allclose(covs[0, j], f.P, rtol=1e-10, atol=1e-8)
        np.testing.assert_allclose(probs[0], ref.mu, rtol=1e-10, atol=1e-13)
        mean, cov = imm.combine(means, covs, probs)
        np.testing.assert_allclose(mean[0], ref.x, rtol=1e-10, atol=1e-8)
        np.testing.assert_allclose(cov[0], ref.P, rtol=1e-10, atol=1e-8)


def test_a_lone_target_in_the_glmb_filter_is_filterpys_imm():
    rng = np.random.default_rng(8)
    times = np.arange(40.0)
    sigma_meas = 10.0
    states, z = _target(times, rng, sigma_meas=sigma_meas)
    cfg = GLMBConfig(p_detect=0.99, clutter_rate=1e-3, sigma_accel=2.0, sigma_meas_m=sigma_meas, motion="imm",
                     sigma_turn_rate=0.05, birth_sigma_turn_rate=0.1,
                     imm_transition=((0.9, 0.1), (0.2, 0.8)), imm_birth_probabilities=(0.6, 0.4),
                     births=(BirthComponent(-300.0, 100.0, sigma_pos_m=20.0, sigma_vel=25.0, r=0.2),))
    f = GLMBFilter(cfg, bounds=MANOEUVRE_BOUNDS, rng=np.random.default_rng(0))
    birth = cfg.births[0]
    cov0 = np.zeros((5, 5))
    cov0[:4, :4] = birth.covariance()
    cov0[4, 4] = 0.1**2
    ref, set_dt = _reference_imm(np.append(birth.mean(), 0.0), cov0, sigma_accel=2.0, sigma_turn=0.05,
                                 sigma_meas=sigma_meas, transition=cfg.imm_transition, mu0=cfg.imm_birth_probabilities)
    for k, t in enumerate(times):
        if k:
            set_dt(1.0)
            ref.predict()
        ref.update(z[k])
        est = f.step(float(t), z[k][None])
        assert [e.label for e in est] == [(0, 0)]
        e = est[0]
        assert e.mean.shape == (5,) and e.cov.shape == (5, 5)
        np.testing.assert_allclose(e.mean, ref.x, rtol=1e-9, atol=1e-7)
        np.testing.assert_allclose(e.cov, ref.P, rtol=1e-9, atol=1e-7)
        np.testing.assert_allclose(e.model_probabilities, ref.mu, rtol=1e-9, atol=1e-12)
        assert e.turn_rate == pytest.approx(ref.x[4], abs=1e-9)
    hyp = f.hypotheses()
    assert hyp[0][1][0].model_probabilities.shape == (2,)


def _plain_mix(means, covs, probs, transition):
    t_count, m, n = means.shape
    out_m = np.zeros_like(means)
    out_c = np.zeros_like(covs)
    cbar = probs @ transition
    for t in range(t_count):
        for j in range(m):
            if cbar[t, j] == 0:
                out_m[t, j], out_c[t, j] = means[t, j], covs[t, j]
                continue
            w = transition[:, j] * probs[t] / cbar[t, j]
            out_m[t, j] = w @ means[t]
            for i in range(m):
                d = means[t, i] - out_m[t, j]
                out_c[t, j] += w[i] * (covs[t, i] + np.outer(d, d))
    return out_m, out_c, cbar


def test_the_compiled_interaction_equals_a_plain_one():
    rng = np.random.default_rng(1)
    for m, n in ((2, 5), (3, 5), (3, 4)):
        means = rng.normal(0, 10, (30, m, n))
        a = rng.normal(0, 1, (30, m, n, n))
        covs = a @ np.swapaxes(a, -1, -2)
        probs = rng.dirichlet(np.ones(m), 30)
        probs[0] = 0.0
        probs[0, 0] = 1.0
        transition = rng.dirichlet(np.ones(m), m)
        if m == 3:
            transition[:, 2] = 0.0  # a mode nothing switches into: cbar = 0
            transition /= transition.sum(axis=1, keepdims=True)
        got = imm_mix(means, covs, probs, transition)
        want = _plain_mix(means, covs, probs, transition)
        for g, w in zip(got, want):
            np.testing.assert_allclose(g, w, rtol=1e-12, atol=1e-12)


def test_jump_markov_motion_validation_and_zero_dt():
    zt, ct = ZeroTurnConstantVelocity(1.0), CoordinatedTurn(1.0, 0.1)
    good = dict(models=(zt, ct), transition=[[0.9, 0.1], [0.1, 0.9]], birth_probabilities=[0.5, 0.5])
    jm = imm.JumpMarkovMotion(**good)
    assert jm.num_models == 2 and jm.ndim_state == 5
    for change in (dict(models=(zt,)), dict(transition=[[0.9, 0.2], [0.1, 0.9]]), dict(transition=np.eye(3)),
                   dict(birth_probabilities=[0.5, 0.6]), dict(birth_probabilities=[1.0])):
        with pytest.raises(ValueError):
            imm.JumpMarkovMotion(**{**good, **change})
    m, c, p = jm.birth_mixture(np.ones((3, 5)), np.broadcast_to(np.eye(5), (3, 5, 5)))
    m2, c2, p2 = jm.predict(m, c, p, 0.0)
    np.testing.assert_array_equal(m2, m)
    np.testing.assert_array_equal(c2, c)
    np.testing.assert_array_equal(p2, p)
    m3, c3, p3 = jm.predict(m[:0], c[:0], p[:0], 1.0)
    assert m3.shape == (0, 2, 5) and p3.shape == (0, 2)
    assert isinstance(motion_model(GLMBConfig(motion="imm")), imm.JumpMarkovMotion)


def test_the_imm_filter_runs_with_adaptive_birth_clutter_and_equal_timestamps():
    rng = np.random.default_rng(3)
    truth, births = turning_pair_truth(n_scans=25)
    scans = simulate_scans(truth, p_detect=0.9, sigma_m=10.0, clutter_rate=20.0, bounds=MANOEUVRE_BOUNDS, rng=rng)
    cfg = GLMBConfig(p_detect=0.9, clutter_rate=20.0, motion="imm", adaptive_birth=True, births=births)
    f = GLMBFilter(cfg, bounds=MANOEUVRE_BOUNDS, rng=np.random.default_rng(0))
    for t, z in zip(truth.times, scans):
        est = f.step(float(t), z)
        est_again = f.step(float(t), np.zeros((0, 2)))  # dt = 0: nothing switches
        for e in est + est_again:
            assert e.mean.shape == (5,) and e.model_probabilities.shape == (2,)
            assert e.model_probabilities.sum() == pytest.approx(1.0)
    assert f._mix_means.shape[1:] == (2, 5) and np.allclose(f._probs.sum(axis=1), 1.0)


# Measured before the thresholds below were set (turning_pair_truth: 80 scans, P_D 0.95,
# lambda 20 on MANOEUVRE_BOUNDS, sigma_meas 10 m, sigma_accel 1 m/s^2 for all three, the default
# sigma_turn_rate 0.02 rad/s^2), mean OSPA (c = 100 m, p = 1) per seed:
#   seeds 0-5:     cv 12.13 12.50 12.25 12.56 11.37 12.45 (mean 12.21)
#                  ct  8.04  8.85 10.25  8.02  8.23  8.50 (8.65)   imm 8.16 8.87 9.78 8.39 8.25 8.57 (8.67)
#   seeds 100-105: cv 13.01, ct 8.84, imm 8.98 (means); every seed: ct and imm at least 2.4 m below cv.
# The asserted margin (2 m on the mean, each seed better) holds on both sets.
_PAIR_SEEDS = range(6)


def _pair_ospa(motion, seed):
    rng = np.random.default_rng(seed)
    truth, births = turning_pair_truth()
    scans = simulate_scans(truth, p_detect=0.95, sigma_m=10.0, clutter_rate=20.0, bounds=MANOEUVRE_BOUNDS, rng=rng)
    cfg = GLMBConfig(p_detect=0.95, clutter_rate=20.0, sigma_accel=1.0, sigma_meas_m=10.0, motion=motion, births=births)
    f = GLMBFilter(cfg, bounds=MANOEUVRE_BOUNDS, rng=np.random.default_rng(10_000 + seed))
    d = []
    for k, (t, z) in enumerate(zip(truth.times, scans)):
        est = f.step(float(t), z)
        d.append(ospa(np.array([e.position for e in est]).reshape(-1, 2), truth.positions(k), c=100.0, p=1.0))
    return float(np.mean(d))


def test_on_a_turning_target_ct_and_imm_beat_constant_velocity():
    scores = {m: np.array([_pair_ospa(m, s) for s in _PAIR_SEEDS]) for m in ("cv", "ct", "imm")}
    mean = {m: float(np.mean(v)) for m, v in scores.items()}
    for m in ("ct", "imm"):
        assert mean[m] < mean["cv"] - 2.0, mean
        assert np.all(scores[m] < scores["cv"]), scores


def test_the_imm_and_ct_filters_take_a_radars_range_bearing_plots():
    radar = RangeBearingMeasurement(0.0, -1500.0, 10.0, 0.004)
    truth, births = turning_pair_truth(n_scans=40)
    rng = np.random.default_rng(6)
    for motion in ("ct", "imm"):
        cfg = GLMBConfig(p_detect=0.95, clutter_rate=5.0, sigma_accel=1.0, motion=motion, births=births,
                         adaptive_birth=True)
        f = GLMBFilter(cfg, bounds=MANOEUVRE_BOUNDS, rng=np.random.default_rng(0))
        errors = []
        for k, t in enumerate(truth.times):
            plots = radar.from_cartesian(truth.positions(k)) + rng.normal(0, [10.0, 0.004], (2, 2))
            est = f.step(float(t), plots, measurement=radar)
            if k >= 10:
                assert len(est) == 2, (motion, k, est)
                d = [min(np.hypot(*(e.position - p)) for e in est) for p in truth.positions(k)]
                errors.extend(d)
        assert np.mean(errors) < 15.0, (motion, np.mean(errors))
