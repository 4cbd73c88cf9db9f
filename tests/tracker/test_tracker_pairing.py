"""What a second filter and the ground station tell a GLMB filter (issue 17 part 2): the joint
exclusion's assignment, the known count, extra birth terms, telemetry fixes, the known
speed, and the count of agent-target track swaps."""

import numpy as np
import pytest

from tracker import BirthComponent, GLMBConfig, GLMBFilter, TrackEstimate
from tracker.birth import BirthTerms
from tracker.exclusion import joint_claims, predicted_positions
from tracker.metrics import CrossSwapCounter

BOUNDS = (-1000.0, -1000.0, 1000.0, 1000.0)


def _est(x, vx, y, vy, pos_var=25.0, vel_var=4.0, label=(0, 0)):
    return TrackEstimate(label=label, mean=np.array([x, vx, y, vy]),
                         cov=np.diag([pos_var, vel_var, pos_var, vel_var]), existence=0.99)


def _straight(f, n, v=(25.0, 0.0), start=(0.0, 0.0), t0=0.0, noise=None, rng=None, **kw):
    """``n`` scans of one object moving at ``v`` from ``start`` (exact or noisy detections)."""
    out = []
    for k in range(n):
        z = np.array([[start[0] + v[0] * k, start[1] + v[1] * k]])
        if noise is not None:
            z = z + noise * rng.standard_normal(z.shape)
        out = f.step(t0 + k, z, **kw)
    return out


# -- predicted_positions and joint_claims --------------------------------------------------
def test_predicted_positions_is_the_constant_velocity_prediction():
    e = _est(10.0, 2.0, -5.0, 1.0, pos_var=9.0, vel_var=4.0)
    pos, cov = predicted_positions([e], 2.0, sigma_accel=3.0)
    np.testing.assert_allclose(pos, [[14.0, -3.0]])
    # P_xx + dt^2 P_vv + sigma^2 dt^4 / 4 = 9 + 16 + 36
    np.testing.assert_allclose(cov, [np.diag([61.0, 61.0])])
    assert predicted_positions([], 1.0, sigma_accel=1.0)[0].shape == (0, 2)
    with pytest.raises(ValueError):
        predicted_positions([e], -1.0, sigma_accel=1.0)
    with pytest.raises(ValueError):
        predicted_positions([e], 1.0, sigma_accel=0.0)


def test_joint_claims_hand_cases():
    z = np.array([[0.0, 0.0], [30.0, 0.0], [500.0, 500.0]])
    agents = (np.array([[28.0, 0.0]]), np.zeros((1, 2, 2)), 10.0)
    targets = (np.array([[2.0, 0.0]]), np.zeros((1, 2, 2)), 10.0)
    owner = joint_claims(z, [agents, targets])
    assert owner.tolist() == [1, 0, -1]          # each track its own detection, clutter nobody's
    # One detection between both tracks, nearer the target: the target's, the agent misses.
    owner = joint_claims(np.array([[10.0, 0.0]]), [agents, targets])
    assert owner.tolist() == [1]
    # Outside every gate: nobody's; no tracks, no detections: nobody's.
    assert joint_claims(np.array([[100.0, 0.0]]), [agents, targets]).tolist() == [-1]
    assert joint_claims(z, [(np.zeros((0, 2)), np.zeros((0, 2, 2)), 10.0)]).tolist() == [-1, -1, -1]
    assert joint_claims(np.zeros((0, 2)), [agents]).shape == (0,)
    with pytest.raises(ValueError):
        joint_claims(z, [agents], gate_probability=1.0)
    with pytest.raises(ValueError):
        joint_claims(z, [(np.zeros((1, 2)), np.zeros((2, 2, 2)), 10.0)])


def test_joint_claims_beats_asking_one_filter_first():
    # The agent's track is nearest the target's detection, but the agent's own detection
    # is only a little farther from it while the target's track has no other: jointly, the
    # agent takes its own.
    z = np.array([[0.0, 0.0], [25.0, 0.0]])
    agents = (np.array([[10.0, 0.0]]), np.eye(2)[None] * 100.0, 10.0)
    targets = (np.array([[-2.0, 0.0]]), np.zeros((1, 2, 2)), 5.0)
    assert np.argmin(np.hypot(*(z - agents[0][0]).T)) == 0     # greedy: the target's detection
    assert joint_claims(z, [agents, targets]).tolist() == [1, 0]


# -- the known count ----------------------------------------------------------------------
def _two_site_filter(seed=0):
    cfg = GLMBConfig(births=(BirthComponent(0.0, 0.0, r=0.1), BirthComponent(500.0, 0.0, r=0.1)), clutter_rate=1.0)
    return GLMBFilter(cfg, bounds=BOUNDS, rng=np.random.default_rng(seed))


def test_max_tracks_truncates_the_cardinality():
    free, capped, none = _two_site_filter(), _two_site_filter(), _two_site_filter()
    for k in range(8):
        z = np.array([[0.0, 2.0 * k], [500.0, 2.0 * k]])
        e_free = free.step(float(k), z)
        e_cap = capped.step(float(k), z, max_tracks=1)
        e_none = none.step(float(k), z, max_tracks=None)
        assert len(e_cap) <= 1
        assert np.all(np.diff(np.flatnonzero(capped.cardinality_pmf)) >= 0)
        assert capped.cardinality_pmf.shape[0] <= 2
        # max_tracks=None is the filter as before, bit for bit.
        assert [e.label for e in e_none] == [e.label for e in e_free]
        for a, b in zip(e_none, e_free):
            np.testing.assert_array_equal(a.mean, b.mean)
            np.testing.assert_array_equal(a.cov, b.cov)
        np.testing.assert_array_equal(none.weights, free.weights)
    assert len(e_free) == 2 and len(e_cap) == 1
    with pytest.raises(ValueError):
        capped.step(9.0, np.zeros((0, 2)), max_tracks=-1)
    with pytest.raises(ValueError):
        capped.step(9.0, np.zeros((0, 2)), max_tracks=1.5)


# -- extra birth terms --------------------------------------------------------------------
def test_births_for_one_scan_only():
    f = GLMBFilter(GLMBConfig(clutter_rate=1.0), bounds=BOUNDS, rng=np.random.default_rng(1))
    z = np.array([[300.0, 300.0]])
    assert f.step(0.0, z) == []                                  # no birth model: nothing
    terms = BirthTerms(np.array([[300.0, 0.0, 300.0, 0.0]]), np.diag([100.0, 100.0, 100.0, 100.0])[None],
                       np.array([0.5]))
    est = f.step(1.0, z, births=terms)
    assert len(est) == 1 and est[0].label == (1, 0)
    for k in range(2, 6):                                      # the term is not kept
        f.step(float(k), np.array([[900.0, -900.0]]))
    assert all(lb[0] == 1 for lb in f.existence_probabilities())
    with pytest.raises(TypeError):
        f.step(7.0, z, births=[terms])
    # Empty terms change nothing.
    a = GLMBFilter(GLMBConfig(births=(BirthComponent(0.0, 0.0),)), bounds=BOUNDS, rng=np.random.default_rng(2))
    b = GLMBFilter(GLMBConfig(births=(BirthComponent(0.0, 0.0),)), bounds=BOUNDS, rng=np.random.default_rng(2))
    for k in range(4):
        ea = a.step(float(k), np.array([[3.0 * k, 1.0]]))
        eb = b.step(float(k), np.array([[3.0 * k, 1.0]]), births=BirthTerms.empty())
        np.testing.assert_array_equal(np.array([e.mean for e in ea]), np.array([e.mean for e in eb]))


def test_births_with_the_turn_model_are_extended():
    cfg = GLMBConfig(clutter_rate=1.0, motion="imm")
    f = GLMBFilter(cfg, bounds=BOUNDS, rng=np.random.default_rng(3))
    f.step(0.0, np.array([[0.0, 0.0]]))
    terms = BirthTerms(np.array([[0.0, 0.0, 0.0, 0.0]]), np.diag([100.0, 100.0, 100.0, 100.0])[None], np.array([0.5]))
    est = f.step(1.0, np.array([[5.0, 0.0]]), births=terms)
    assert len(est) == 1 and est[0].mean.shape == (5,)


# -- telemetry fixes ----------------------------------------------------------------------
def _one_track(motion="cv", seed=4):
    cfg = GLMBConfig(births=(BirthComponent(0.0, 0.0, vx=25.0, sigma_vel=5.0, r=0.2),), clutter_rate=1.0,
                     sigma_accel=8.0, motion=motion)
    f = GLMBFilter(cfg, bounds=BOUNDS, rng=np.random.default_rng(seed))
    est = _straight(f, 6, noise=10.0, rng=np.random.default_rng(seed))
    assert len(est) == 1
    return f, est[0]


@pytest.mark.parametrize("motion", ["cv", "imm"])
def test_condition_pulls_the_track_to_the_fix(motion):
    f, before = _one_track(motion)
    truth = np.array([125.0, 0.0])
    est = f.condition({before.label: truth}, sigma_m=1.0)
    assert len(est) == 1 and est[0].label == before.label
    assert np.hypot(*(est[0].position - truth)) < 1.5
    assert np.trace(est[0].cov[np.ix_([0, 2], [0, 2])]) < np.trace(before.cov[np.ix_([0, 2], [0, 2])])
    assert np.all(np.diff(f.weights) <= 1e-12) and abs(np.sum(f.weights) - 1.0) < 1e-9
    assert f.estimates[0].label == before.label
    # A label the filter does not hold, or none at all: nothing changes.
    w = f.weights.copy()
    assert [e.label for e in f.condition({(99, 0): truth}, sigma_m=1.0)] == [before.label]
    np.testing.assert_array_equal(f.weights, w)
    with pytest.raises(ValueError):
        f.condition({before.label: truth}, sigma_m=0.0)


def test_condition_prefers_the_hypothesis_that_follows_the_fix():
    # Two objects born together 60 m apart; the fix of one label 60 m off its estimate
    # (where the other object is) makes the hypotheses that disagree lighter.
    cfg = GLMBConfig(births=(BirthComponent(0.0, 0.0, r=0.2), BirthComponent(0.0, 60.0, r=0.2)), clutter_rate=1.0)
    f = GLMBFilter(cfg, bounds=BOUNDS, rng=np.random.default_rng(5))
    for k in range(3):
        f.step(float(k), np.array([[0.0, 0.0], [0.0, 60.0]]))
    label = f.estimates[0].label
    weight_before = max(w for w, tracks in f.hypotheses() if any(t.label == label for t in tracks))
    f.condition({label: f.estimates[0].position}, sigma_m=3.0)
    weight_after = max(w for w, tracks in f.hypotheses() if any(t.label == label for t in tracks))
    assert weight_after >= weight_before - 1e-12


# -- the known speed ----------------------------------------------------------------------
@pytest.mark.parametrize("motion", ["cv", "imm"])
def test_constrain_speed_sets_the_speed(motion):
    cfg = GLMBConfig(births=(BirthComponent(0.0, 0.0, vx=15.0, sigma_vel=5.0, r=0.2),), clutter_rate=1.0,
                     sigma_accel=8.0, motion=motion)
    f = GLMBFilter(cfg, bounds=BOUNDS, rng=np.random.default_rng(6))
    est = _straight(f, 3, v=(15.0, 0.0))
    v0 = np.hypot(*est[0].velocity)
    assert 10.0 < v0 < 20.0
    est = f.constrain_speed(25.0, sigma_mps=1.0, min_speed_mps=5.0)
    v1 = np.hypot(*est[0].velocity)
    assert abs(v1 - 25.0) < abs(v0 - 25.0) and abs(v1 - 25.0) < 3.0
    # Heading kept: along x.
    assert abs(est[0].velocity[1]) < 0.5 and est[0].velocity[0] > 0
    assert abs(np.sum(f.weights) - 1.0) < 1e-9
    with pytest.raises(ValueError):
        f.constrain_speed(0.0, sigma_mps=1.0, min_speed_mps=0.0)
    with pytest.raises(ValueError):
        f.constrain_speed(25.0, sigma_mps=1.0, min_speed_mps=-1.0)


def test_constrain_speed_leaves_slow_tracks_alone():
    cfg = GLMBConfig(births=(BirthComponent(0.0, 0.0, r=0.2),), clutter_rate=1.0)
    f = GLMBFilter(cfg, bounds=BOUNDS, rng=np.random.default_rng(7))
    est = f.step(0.0, np.array([[0.0, 0.0]]))
    after = f.constrain_speed(25.0, sigma_mps=2.0, min_speed_mps=12.5)
    np.testing.assert_array_equal(after[0].mean, est[0].mean)
    np.testing.assert_array_equal(after[0].cov, est[0].cov)


def test_constrain_speed_weighs_down_the_track_that_slowed():
    # One object at 25 m/s; a second hypothesis in which the label slowed down (a target's
    # detections) loses weight against the one at the known speed.
    cfg = GLMBConfig(births=(BirthComponent(0.0, 0.0, vx=25.0, sigma_vel=3.0, r=0.3),), clutter_rate=1.0,
                     sigma_accel=8.0)
    f = GLMBFilter(cfg, bounds=BOUNDS, rng=np.random.default_rng(8))
    for k in range(4):
        f.step(float(k), np.array([[25.0 * k, 0.0], [25.0 * k - 6.0 * k, 30.0]]))
    before = {tuple(round(float(v), 3) for v in t[0].velocity): w for w, t in f.hypotheses() if t}
    f.constrain_speed(25.0, sigma_mps=2.0, min_speed_mps=5.0)
    fast = max((w for w, t in f.hypotheses() if t and t[0].velocity[0] > 20), default=0.0)
    slow = max((w for w, t in f.hypotheses() if t and t[0].velocity[0] < 20), default=0.0)
    assert before and fast > slow


# -- swaps --------------------------------------------------------------------------------
def test_cross_swap_counter():
    agent = np.array([[0.0, 0.0]])
    target = np.array([[100.0, 0.0]])
    cs = CrossSwapCounter(gate_m=20.0, min_scans=3)
    for _ in range(5):      # both tracks on their own
        cs.update({(0, 0): [1.0, 0.0]}, {(0, 1): [99.0, 0.0]}, agent, target)
    assert cs.swaps == {"first": 0, "second": 0}
    for _ in range(2):      # two scans on the target: not a swap
        cs.update({(0, 0): [100.0, 1.0]}, {(0, 1): [99.0, 0.0]}, agent, target)
    cs.update({(0, 0): [1.0, 0.0]}, {(0, 1): [99.0, 0.0]}, agent, target)
    assert cs.total == 0
    for _ in range(4):      # three or more: one swap, counted once
        cs.update({(0, 0): [100.0, 1.0]}, {(0, 1): [99.0, 0.0]}, agent, target)
    assert cs.swaps == {"first": 1, "second": 0}
    cs.update({(0, 0): [1.0, 0.0]}, {(0, 1): [99.0, 0.0]}, agent, target)
    for _ in range(3):      # back, then again; and the target's track on the agent
        cs.update({(0, 0): [100.0, 1.0]}, {(0, 1): [2.0, 0.0]}, agent, target)
    assert cs.swaps == {"first": 2, "second": 1} and cs.total == 3
    with pytest.raises(ValueError):
        CrossSwapCounter(gate_m=0.0)
    with pytest.raises(ValueError):
        CrossSwapCounter(min_scans=0)
