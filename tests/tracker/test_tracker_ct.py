"""The coordinated-turn model: closed forms, its omega -> 0 limit, the EKF Jacobian, the
compiled prediction against the plain reference, and the filter on a five-entry state."""

import math

import numpy as np
import pytest

from tracker import BirthComponent, GLMBConfig, GLMBFilter, TrackEstimate
from tracker._motion import SERIES_BELOW
from tracker.birth import BirthTerms
from tracker.models import (
    ConstantVelocity,
    CoordinatedTurn,
    PositionMeasurement,
    ZeroTurnConstantVelocity,
    ct_jacobian,
    ct_transition,
)
from tracker.range_bearing import RangeBearingMeasurement


def _random_spd(rng, n, scale):
    a = rng.standard_normal((n, n)) * scale
    return a @ a.T + np.diag(np.full(n, 1e-3))


@pytest.mark.parametrize("omega", [0.1, -0.1, 0.37, -1.3, 0.02])
@pytest.mark.parametrize("steps", [1, 7, 64])
def test_a_full_circle_returns_to_its_start(omega, steps):
    start = np.array([120.0, 18.0, -40.0, -7.0, omega])
    dt = 2.0 * math.pi / abs(omega) / steps
    s = start.copy()
    for _ in range(steps):
        s = ct_transition(s, dt)
    np.testing.assert_allclose(s, start, rtol=0, atol=1e-9 * (1 + 19.3 / abs(omega)))
    # The compiled EKF prediction of the mean is the same transition.
    m = start[None].copy()
    p = np.eye(5)[None]
    ct = CoordinatedTurn(1.0, 0.01)
    for _ in range(steps):
        m, p = ct.predict(m, p, dt)
    np.testing.assert_allclose(m[0], start, rtol=0, atol=1e-9 * (1 + 19.3 / abs(omega)))


def test_a_quarter_turn_ends_at_the_closed_form_point():
    v, w = 20.0, 0.1
    r = v / w
    s = ct_transition([0.0, v, 0.0, 0.0, w], (math.pi / 2) / w)  # east, turning left
    np.testing.assert_allclose(s, [r, 0.0, r, v, w], atol=1e-9)
    s = ct_transition([0.0, v, 0.0, 0.0, -w], (math.pi / 2) / w)  # turning right
    np.testing.assert_allclose(s, [r, 0.0, -r, -v, -w], atol=1e-9)
    # Constant speed along the arc at every intermediate time.
    for t in np.linspace(0.0, 50.0, 11):
        s = ct_transition([3.0, 12.0, -4.0, 5.0, 0.2], t)
        assert math.hypot(s[1], s[3]) == pytest.approx(13.0, rel=1e-12)


@pytest.mark.parametrize("dt", [0.0, 0.25, 1.0, 3.7])
def test_zero_turn_rate_is_the_constant_velocity_step(dt):
    cv = ConstantVelocity(2.5)
    ct = CoordinatedTurn(2.5, 0.05)
    x4 = np.array([100.0, 12.0, -50.0, -3.0])
    s = ct_transition(np.append(x4, 0.0), dt)
    np.testing.assert_allclose(s[:4], cv.transition(dt) @ x4, rtol=1e-15, atol=0)
    # The Jacobian's kinematic block is F of CV; Q's block is CV's Q.
    np.testing.assert_allclose(ct_jacobian(np.append(x4, 0.0), dt)[:4, :4], cv.transition(dt), rtol=0, atol=1e-15)
    np.testing.assert_array_equal(ct.noise(dt)[:4, :4], cv.noise(dt))
    assert ct.noise(dt)[4, 4] == pytest.approx((0.05 * dt) ** 2)
    # Predicting densities with no turn-rate uncertainty gives the CV prediction.
    rng = np.random.default_rng(3)
    p4 = np.stack([_random_spd(rng, 4, 5.0) for _ in range(6)])
    m4 = rng.normal(0, 50, (6, 4))
    p5 = np.zeros((6, 5, 5))
    p5[:, :4, :4] = p4
    m5 = np.concatenate([m4, np.zeros((6, 1))], axis=1)
    pm, pp = ct.predict(m5, p5, dt)
    cm, cp = cv.predict(m4, p4, dt)
    np.testing.assert_allclose(pm[:, :4], cm, rtol=1e-13, atol=1e-11)
    np.testing.assert_allclose(pp[:, :4, :4], cp, rtol=1e-12, atol=1e-10)


def test_the_small_turn_rate_series_joins_the_closed_form_continuously():
    x = np.array([10.0, 20.0, -5.0, 4.0, 0.0])
    dt = 2.0
    for w_edge in (SERIES_BELOW / dt, -SERIES_BELOW / dt):
        below = x.copy()
        below[4] = w_edge * (1 - 1e-9)
        above = x.copy()
        above[4] = w_edge * (1 + 1e-9)
        # Across the switch the step changes by its derivative times the change of omega, and no
        # more than the closed form's cancellation error there (about 1e-12 of b = (1 - cos) / omega).
        step = ct_jacobian(below, dt) @ (above - below)
        np.testing.assert_allclose(ct_transition(above, dt) - ct_transition(below, dt), step, rtol=0, atol=1e-11)
        np.testing.assert_allclose(ct_jacobian(below, dt), ct_jacobian(above, dt), rtol=0, atol=1e-9)
    # omega -> 0 tends to the omega = 0 values, with no division by zero at 0 itself.
    tiny = x.copy()
    tiny[4] = 1e-300
    np.testing.assert_allclose(ct_transition(tiny, dt), ct_transition(x, dt), rtol=0, atol=1e-12)
    assert np.all(np.isfinite(ct_jacobian(x, dt)))


@pytest.mark.parametrize("omega", [0.0, 1e-7, -3e-4, 0.004, 0.1, -0.25, 1.1])
@pytest.mark.parametrize("dt", [0.5, 1.0, 4.0])
def test_the_jacobian_matches_central_differences(omega, dt):
    x = np.array([150.0, 17.0, -80.0, -9.0, omega])
    jac = ct_jacobian(x, dt)
    num = np.empty((5, 5))
    for j in range(5):
        h = 1e-6 if j == 4 else 1e-4
        e = np.zeros(5)
        e[j] = h
        num[:, j] = (ct_transition(x + e, dt) - ct_transition(x - e, dt)) / (2 * h)
    np.testing.assert_allclose(jac, num, rtol=1e-6, atol=1e-5 * dt * dt)


def test_the_compiled_prediction_equals_the_plain_reference():
    rng = np.random.default_rng(7)
    n = 40
    means = np.column_stack([rng.normal(0, 500, n), rng.normal(0, 20, n), rng.normal(0, 500, n), rng.normal(0, 20, n),
                             np.concatenate([rng.normal(0, 0.2, n - 4), [0.0, 1e-5, -1e-3, SERIES_BELOW]])])
    covs = np.stack([_random_spd(rng, 5, s) for s in rng.uniform(0.01, 10.0, n)])
    ct = CoordinatedTurn(3.0, 0.07)
    for dt in (0.0, 0.3, 1.0, 2.5):
        pm, pp = ct.predict(means, covs, dt)
        q = ct.noise(dt)
        for t in range(n):
            f = ct_jacobian(means[t], dt)
            np.testing.assert_allclose(pm[t], ct_transition(means[t], dt), rtol=1e-14, atol=1e-11)
            np.testing.assert_allclose(pp[t], f @ covs[t] @ f.T + q, rtol=1e-12, atol=1e-12)
    with pytest.raises(ValueError):
        ct.predict(means[:, :4], covs[:, :4, :4], 1.0)
    with pytest.raises(ValueError):
        ct.predict(means, covs, -1.0)


def test_model_validation():
    for bad in (0.0, -1.0, float("nan"), float("inf")):
        with pytest.raises(ValueError):
            CoordinatedTurn(bad, 0.1)
        with pytest.raises(ValueError):
            CoordinatedTurn(1.0, bad)
        with pytest.raises(ValueError):
            ZeroTurnConstantVelocity(bad)


def test_the_zero_turn_constant_velocity_model_is_cv_with_the_turn_rate_reset():
    rng = np.random.default_rng(2)
    m5 = rng.normal(0, 10, (5, 5))
    p5 = np.stack([_random_spd(rng, 5, 2.0) for _ in range(5)])
    zt, cv = ZeroTurnConstantVelocity(1.5), ConstantVelocity(1.5)
    pm, pp = zt.predict(m5, p5, 2.0)
    cm, cp = cv.predict(m5[:, :4], p5[:, :4, :4], 2.0)
    np.testing.assert_allclose(pm[:, :4], cm, rtol=1e-14, atol=1e-12)
    np.testing.assert_allclose(pp[:, :4, :4], cp, rtol=1e-14, atol=1e-12)
    assert np.all(pm[:, 4] == 0) and np.all(pp[:, 4, :] == 0) and np.all(pp[:, :, 4] == 0)


def test_measurement_models_take_a_state_with_more_entries():
    means5 = np.array([[100.0, 1.0, 200.0, 2.0, 0.1], [-30.0, 0.0, 40.0, 5.0, -0.2]])
    for model in (PositionMeasurement(10.0), RangeBearingMeasurement(5.0, -7.0, 10.0, 0.01)):
        z5, h5 = model.predict_measurement(means5)
        z4, h4 = model.predict_measurement(means5[:, :4])
        assert h5.shape == (2, 2, 5)
        np.testing.assert_array_equal(z5, z4)
        np.testing.assert_array_equal(h5[:, :, :4], h4)
        assert np.all(h5[:, :, 4] == 0)


def test_birth_terms_extend_with_a_zero_mean_turn_rate():
    b = BirthTerms(np.array([[1.0, 2.0, 3.0, 4.0]]), np.diag([1.0, 2.0, 3.0, 4.0])[None], np.array([0.1]))
    e = b.extended(5, [0.1])
    np.testing.assert_array_equal(e.means, [[1.0, 2.0, 3.0, 4.0, 0.0]])
    np.testing.assert_allclose(e.covs[0], np.diag([1.0, 2.0, 3.0, 4.0, 0.01]))
    assert b.extended(4, []) is b
    assert BirthTerms.empty().extended(5, [0.1]).means.shape == (0, 5)
    with pytest.raises(ValueError):
        b.extended(6, [0.1])
    with pytest.raises(ValueError):
        b.extended(5, [0.0])


def test_track_estimates_keep_the_extra_entries():
    e = TrackEstimate((0, 1), np.arange(5.0), np.eye(5), 0.9, model_probabilities=np.array([0.3, 0.7]))
    assert e.turn_rate == 4.0
    np.testing.assert_array_equal(e.position, [0.0, 2.0])
    np.testing.assert_array_equal(e.velocity, [1.0, 3.0])
    assert TrackEstimate((0, 1), np.arange(4.0), np.eye(4), 0.9).turn_rate is None
    with pytest.raises(ValueError):
        TrackEstimate((0, 1), np.arange(3.0), np.eye(3), 0.9)
    with pytest.raises(ValueError):
        TrackEstimate((0, 1), np.arange(5.0), np.eye(4), 0.9)


def test_config_motion_fields_are_validated():
    assert GLMBConfig().motion == "cv"
    cfg = GLMBConfig(motion="imm", imm_transition=[[0.8, 0.2], [0.3, 0.7]], imm_birth_probabilities=[1.0, 0.0])
    assert cfg.imm_transition == ((0.8, 0.2), (0.3, 0.7)) and cfg.imm_birth_probabilities == (1.0, 0.0)
    bad = [dict(motion="ca"), dict(motion=None), dict(sigma_turn_rate=0.0), dict(birth_sigma_turn_rate=-1.0),
           dict(imm_transition=((0.9, 0.2), (0.1, 0.9))), dict(imm_transition=((1.1, -0.1), (0.1, 0.9))),
           dict(imm_transition=((1.0,), (0.0, 1.0))), dict(imm_transition=((0.5, 0.5),)),
           dict(imm_birth_probabilities=(0.5, 0.6)), dict(imm_birth_probabilities=(1.0,)),
           dict(imm_transition="ab")]
    for kwargs in bad:
        with pytest.raises(ValueError):
            GLMBConfig(**kwargs)


def _turning_target(n_scans, omega, rng, *, speed=20.0, turn_from=5):
    state = np.array([0.0, speed, 0.0, 0.0, 0.0])
    states = []
    for k in range(n_scans):
        if k > 0:
            state[4] = omega if k > turn_from else 0.0
            state = ct_transition(state, 1.0)
        states.append(state.copy())
    states = np.array(states)
    z = states[:, [0, 2]] + rng.normal(0, 5.0, (n_scans, 2))
    return states, z


def test_the_ct_filter_estimates_the_turn_rate_of_a_turning_target():
    rng = np.random.default_rng(11)
    states, z = _turning_target(60, 0.1, rng)
    cfg = GLMBConfig(p_detect=0.98, clutter_rate=1.0, sigma_accel=0.5, sigma_meas_m=5.0, motion="ct",
                     sigma_turn_rate=0.01, births=(BirthComponent(0.0, 0.0, sigma_pos_m=10.0, sigma_vel=25.0, r=0.1),))
    f = GLMBFilter(cfg, bounds=(-2000.0, -2000.0, 2000.0, 2000.0), rng=np.random.default_rng(0))
    assert f.motion == CoordinatedTurn(0.5, 0.01)
    for k in range(60):
        est = f.step(float(k), z[k][None])
        assert all(e.mean.shape == (5,) and e.cov.shape == (5, 5) and e.model_probabilities is None for e in est)
        if k >= 25:
            assert [e.label for e in est] == [(0, 0)]
            assert est[0].turn_rate == pytest.approx(0.1, abs=0.03)
            assert np.hypot(*(est[0].position - states[k, [0, 2]])) < 10.0
    hyp = f.hypotheses()
    assert hyp[0][1][0].mean.shape == (5,)


def test_a_cv_filter_passed_a_cv_model_explicitly_is_the_default_filter_bit_for_bit():
    rng = np.random.default_rng(5)
    _, z = _turning_target(20, 0.1, rng)
    cfg = GLMBConfig(p_detect=0.9, clutter_rate=5.0, adaptive_birth=True,
                     births=(BirthComponent(0.0, 0.0, sigma_pos_m=10.0, sigma_vel=25.0),))
    bounds = (-1000.0, -1000.0, 1000.0, 1000.0)
    a = GLMBFilter(cfg, bounds=bounds, rng=np.random.default_rng(1))
    b = GLMBFilter(cfg, bounds=bounds, rng=np.random.default_rng(1), motion=ConstantVelocity(cfg.sigma_accel))
    clutter = np.random.default_rng(9)
    for k in range(20):
        scan = np.concatenate([z[k][None], clutter.uniform(-1000, 1000, (4, 2))])
        ea, eb = a.step(float(k), scan), b.step(float(k), scan)
        assert [e.label for e in ea] == [e.label for e in eb]
        for x, y in zip(ea, eb):
            assert x.mean.shape == (4,)
            np.testing.assert_array_equal(x.mean, y.mean)
            np.testing.assert_array_equal(x.cov, y.cov)
        np.testing.assert_array_equal(a.weights, b.weights)
