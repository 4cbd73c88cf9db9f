"""OSPA and OSPA(2): hand-computed values, conventions and metric axioms."""

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from tracker.estimate import TrackEstimate
from tracker.metrics import ospa, ospa2, ospa_components, track_distance_matrix, tracks_from_estimates


def test_ospa_hand_computed_p1_and_p2():
    X = np.array([[0.0, 0.0]])
    Y = np.array([[3.0, 4.0], [10.0, 0.0]])
    # Best assignment (0,0)->(3,4), distance 5; one unassigned point costs c = 10.
    r1 = ospa_components(X, Y, c=10.0, p=1)
    assert r1.distance == pytest.approx((5 + 10) / 2)
    assert r1.localisation == pytest.approx(2.5) and r1.cardinality == pytest.approx(5.0)
    r2 = ospa_components(X, Y, c=10.0, p=2)
    assert r2.distance == pytest.approx(np.sqrt((25 + 100) / 2))
    assert r2.localisation == pytest.approx(np.sqrt(25 / 2))
    assert r2.cardinality == pytest.approx(np.sqrt(100 / 2))
    # For p != 1 the parts combine in the p-th power, not by addition.
    assert r2.distance**2 == pytest.approx(r2.localisation**2 + r2.cardinality**2)
    assert r2.distance < r2.localisation + r2.cardinality - 1.0


def test_ospa_cutoff_and_assignment():
    X = np.array([[0.0, 0.0], [100.0, 0.0]])
    Y = np.array([[101.0, 0.0], [0.0, 2.0]])
    assert ospa(X, Y, c=50.0, p=1) == pytest.approx(1.5)
    # Far apart points saturate at c.
    assert ospa(np.array([[0.0, 0.0]]), np.array([[1000.0, 0.0]]), c=20.0, p=3) == pytest.approx(20.0)


def test_ospa_empty_conventions():
    e = np.zeros((0, 2))
    assert ospa(e, e, c=7.0) == 0.0
    assert ospa(e, np.array([[1.0, 1.0]]), c=7.0, p=2) == 7.0
    assert ospa(np.array([[1.0, 1.0], [2.0, 2.0]]), e, c=7.0) == 7.0


def test_ospa_rejects_bad_parameters():
    with pytest.raises(ValueError):
        ospa(np.zeros((1, 2)), np.zeros((1, 2)), c=0.0)
    with pytest.raises(ValueError):
        ospa(np.zeros((1, 2)), np.zeros((1, 2)), c=1.0, p=0.5)


point_sets = st.lists(st.tuples(st.floats(-50, 50), st.floats(-50, 50)), min_size=0, max_size=5).map(
    lambda pts: np.array(pts, dtype=float).reshape(-1, 2)
)


@settings(max_examples=150, deadline=None)
@given(point_sets, point_sets, point_sets, st.sampled_from([1.0, 2.0, 3.5]), st.sampled_from([5.0, 30.0]))
def test_ospa_metric_axioms(X, Y, Z, p, c):
    dxy = ospa(X, Y, c=c, p=p)
    assert ospa(X, X, c=c, p=p) == pytest.approx(0.0, abs=1e-9)
    assert dxy == pytest.approx(ospa(Y, X, c=c, p=p), abs=1e-9)
    assert 0.0 <= dxy <= c + 1e-9
    assert ospa(X, Z, c=c, p=p) <= dxy + ospa(Y, Z, c=c, p=p) + 1e-7


def _track(k, values):
    t = np.full((k, 2), np.nan)
    for i, v in values.items():
        t[i] = v
    return t


def test_ospa2_hand_computed():
    K = 4
    x = _track(K, {0: (0, 0), 1: (0, 0), 2: (0, 0)})
    y = _track(K, {1: (3, 4), 2: (0, 1), 3: (0, 0)})
    # Union of existence = 4 scans: c (only x), 5, 1, c (only y) -> (10 + 5 + 1 + 10) / 4 with c = 10.
    base = track_distance_matrix(x[None], y[None], c=10.0)
    assert base[0, 0] == pytest.approx(26 / 4)
    # With an extra estimated track (false track) the cardinality part is c.
    z = _track(K, {0: (500, 500)})
    r = ospa2(x[None], np.stack([y, z]), c=10.0, p=2)
    assert r.distance == pytest.approx(np.sqrt(((26 / 4) ** 2 + 10**2) / 2))
    assert ospa2(np.zeros((0, K, 2)), np.zeros((0, K, 2)), c=10.0).distance == 0.0
    assert ospa2(np.zeros((0, K, 2)), y[None], c=10.0).distance == 10.0


tracks_strategy = st.lists(
    st.lists(st.one_of(st.none(), st.tuples(st.floats(-20, 20), st.floats(-20, 20))), min_size=3, max_size=3),
    min_size=0,
    max_size=3,
).map(lambda ts: np.array([[(np.nan, np.nan) if v is None else v for v in t] for t in ts], dtype=float).reshape(-1, 3, 2))


@settings(max_examples=100, deadline=None)
@given(tracks_strategy, tracks_strategy, tracks_strategy, st.sampled_from([1.0, 2.0]))
def test_ospa2_metric_axioms(X, Y, Z, p):
    c = 15.0
    d = lambda a, b: ospa2(a, b, c=c, p=p).distance  # noqa: E731
    assert d(X, X) == pytest.approx(0.0, abs=1e-9)
    assert d(X, Y) == pytest.approx(d(Y, X), abs=1e-9)
    assert 0.0 <= d(X, Y) <= c + 1e-9
    assert d(X, Z) <= d(X, Y) + d(Y, Z) + 1e-7


def test_tracks_from_estimates():
    est = lambda lab, x: TrackEstimate(lab, [x, 0, 2 * x, 0], np.eye(4), 0.9)  # noqa: E731
    labels, tracks = tracks_from_estimates([[est((0, 0), 1.0)], [est((0, 0), 2.0), est((1, 0), 5.0)], []])
    assert labels == [(0, 0), (1, 0)]
    np.testing.assert_array_equal(tracks[0, :2], [[1, 2], [2, 4]])
    assert np.all(np.isnan(tracks[0, 2])) and np.all(np.isnan(tracks[1, [0, 2]]))
    np.testing.assert_array_equal(tracks[1, 1], [5, 10])


# -- identity switches (CLEAR MOT correspondence) ---------------------------------------
def _switches(scans, c=100.0):
    from tracker.metrics import TrackingScore

    score = TrackingScore(c=c)
    for k, (est, truth) in enumerate(scans):
        score.update(float(k), {lab: np.array(v, float) for lab, v in est.items()},
                     {i: np.array(v, float) for i, v in truth.items()})
    return score.summary()["identity_switches"]


def test_steady_labels_make_no_identity_switch():
    scans = [({"a": (t, 5.0), "b": (500.0 + t, -5.0)}, {1: (t, 0.0), 2: (500.0 + t, 0.0)}) for t in range(5)]
    assert _switches(scans) == 0


def test_two_tracks_that_trade_objects_are_two_switches():
    before = ({"a": (0.0, 0.0), "b": (500.0, 0.0)}, {1: (0.0, 0.0), 2: (500.0, 0.0)})
    traded = ({"a": (500.0, 0.0), "b": (0.0, 0.0)}, {1: (0.0, 0.0), 2: (500.0, 0.0)})
    assert _switches([before, before, traded, traded]) == 2


def test_a_track_lost_and_born_again_under_a_new_label_is_one_switch_and_a_gap_alone_is_none():
    truth = {1: (0.0, 0.0)}
    assert _switches([({"a": (0.0, 0.0)}, truth), ({}, truth), ({}, truth), ({"c": (3.0, 0.0)}, truth)]) == 1
    assert _switches([({"a": (0.0, 0.0)}, truth), ({}, truth), ({"a": (3.0, 0.0)}, truth)]) == 0


def test_a_valid_correspondence_is_kept_though_another_track_is_nearer():
    # Two objects 30 m apart; at scan 2 the tracks drift so that the least-distance match
    # would swap them, but each is still within c of its own object: CLEAR MOT keeps them.
    truth = {1: (0.0, 0.0), 2: (30.0, 0.0)}
    steady = ({"a": (0.0, 0.0), "b": (30.0, 0.0)}, truth)
    drifted = ({"a": (28.0, 0.0), "b": (2.0, 0.0)}, truth)
    assert _switches([steady, drifted, steady]) == 0
    # Beyond the cut-off the old pairing is no longer valid.
    assert _switches([steady, drifted, steady], c=20.0) == 4
