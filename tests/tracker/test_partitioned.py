"""The partitioned GLMB: its cluster operations exactly, and the filter against the joint one."""

from __future__ import annotations

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from tracker import BirthComponent, GLMBConfig, GLMBFilter, ospa
from tracker.partition import interaction_groups, marginalise, product, segment_logsumexp
from tracker.partitioned import PartitionConfig, PartitionedGLMBFilter
from tracker.scenarios import many_targets_truth, simulate_scans, vo_benchmark_config

BOUNDS = (-5000.0, -5000.0, 5000.0, 5000.0)


def _as_sets(log_w, ptr, idx):
    return {tuple(int(v) for v in idx[ptr[h]:ptr[h + 1]]): float(np.exp(log_w[h])) for h in range(len(log_w))}


# -- cluster operations ----------------------------------------------------------------------
def test_marginalise_hand_example():
    # One cluster: {0, 1} 0.5, {0} 0.3, {} 0.2; component 0 in part 0, component 1 in part 1.
    log_w = np.log([0.5, 0.3, 0.2])
    ptr = np.array([0, 2, 3, 3])
    idx = np.array([0, 1, 0])
    m_part, m_log_w, m_ptr, m_idx = marginalise(log_w, np.zeros(3, dtype=np.int64), ptr, idx,
                                                 comp_part=np.array([0, 1]), part_cluster=np.array([0, 0]))
    got = {(int(m_part[h]), tuple(m_idx[m_ptr[h]:m_ptr[h + 1]])): float(np.exp(m_log_w[h])) for h in range(len(m_part))}
    assert got == pytest.approx({(0, (0,)): 0.8, (0, ()): 0.2, (1, (1,)): 0.5, (1, ()): 0.5})


def test_product_hand_example_and_cap():
    a = (np.log([0.6, 0.4]), np.array([0, 1, 1]), np.array([3]))          # {3} 0.6, {} 0.4
    b = (np.log([0.7, 0.3]), np.array([0, 2, 3]), np.array([0, 5, 1]))    # {0, 5} 0.7, {1} 0.3
    log_w, ptr, idx = product([a, b], cap=10)
    assert _as_sets(log_w, ptr, idx) == pytest.approx({(0, 3, 5): 0.42, (1, 3): 0.18, (0, 5): 0.28, (1,): 0.12})
    assert np.all(np.diff(log_w) <= 0)
    log_w, ptr, idx = product([a, b], cap=2)                               # the two heaviest, renormalised
    assert _as_sets(log_w, ptr, idx) == pytest.approx({(0, 3, 5): 0.42 / 0.70, (0, 5): 0.28 / 0.70})
    with pytest.raises(ValueError, match="cap"):
        product([a], cap=0)


def _random_glmb(draw, first_comp: int):
    """A small random GLMB over components first_comp .. first_comp + 3, distinct sets."""
    sets = draw(st.lists(st.frozensets(st.integers(first_comp, first_comp + 3)), min_size=1, max_size=5, unique=True))
    w = np.array(draw(st.lists(st.floats(0.05, 1.0), min_size=len(sets), max_size=len(sets))))
    w = w / w.sum()
    ptr = np.zeros(len(sets) + 1, dtype=np.int64)
    np.cumsum([len(s) for s in sets], out=ptr[1:])
    idx = np.array([c for s in sets for c in sorted(s)], dtype=np.int64)
    return np.log(w), ptr, idx


@st.composite
def _two_glmbs(draw):
    return _random_glmb(draw, 0), _random_glmb(draw, 4)


@settings(max_examples=60, deadline=None)
@given(_two_glmbs())
def test_marginals_of_a_product_are_its_factors(pair):
    """Independent clusters multiplied and marginalised back: each factor again, exactly."""
    a, b = pair
    log_w, ptr, idx = product([a, b], cap=10_000)
    assert np.exp(log_w).sum() == pytest.approx(1.0)
    comp_part = np.array([0] * 4 + [1] * 4)
    m_part, m_log_w, m_ptr, m_idx = marginalise(log_w, np.zeros(len(log_w), dtype=np.int64), ptr, idx, comp_part,
                                                 part_cluster=np.array([0, 0]))
    for part, factor in ((0, a), (1, b)):
        mine = np.flatnonzero(m_part == part)
        got = {tuple(int(v) for v in m_idx[m_ptr[h]:m_ptr[h + 1]]): float(np.exp(m_log_w[h])) for h in mine}
        assert got == pytest.approx(_as_sets(*factor), abs=1e-12)


@settings(max_examples=60, deadline=None)
@given(_two_glmbs(), st.integers(1, 12))
def test_capped_product_keeps_the_heaviest_combinations(pair, cap):
    """Against the brute-force product: the ``cap`` heaviest combinations (ties aside)."""
    a, b = pair
    log_w, ptr, idx = product([a, b], cap=cap)
    full = product([a, b], cap=10_000)
    ranked = np.sort(full[0])[::-1]
    n = min(cap, ranked.shape[0])
    kept = ranked[:n]
    np.testing.assert_allclose(np.sort(log_w)[::-1] + np.log(np.exp(kept).sum()), kept, atol=1e-9)
    assert set(_as_sets(log_w, ptr, idx)) <= set(_as_sets(*full))


def test_segment_logsumexp():
    v = np.array([0.0, np.log(3.0), -np.inf, 2.0])
    out = segment_logsumexp(v, np.array([0, 0, 1, 2]), 4)
    assert out[0] == pytest.approx(np.log(4.0))
    assert out[1] == -np.inf and out[3] == -np.inf
    assert out[2] == pytest.approx(2.0)


def test_interaction_groups_link_nodes_through_shared_detections():
    # Rows 0, 1 belong to node 0, row 2 to node 1, row 3 to node 2, row 4 to node 3 (a birth).
    node_of_row = np.array([0, 0, 1, 2, 3])
    # Detection 7 gated by rows 1 and 2 (nodes 0 and 1); detection 8 by row 3 only; node 3 none.
    group = interaction_groups(node_of_row, np.array([1, 2, 3]), np.array([7, 7, 8]), n_nodes=5)
    assert group[0] == group[1]
    assert len({group[0], group[2], group[3], group[4]}) == 4
    assert np.array_equal(interaction_groups(node_of_row, np.zeros(0, int), np.zeros(0, int), 3), [0, 1, 2])
    # Links of their own (gates that overlap), with or without detections.
    group = interaction_groups(node_of_row, np.zeros(0, int), np.zeros(0, int), 3, links=np.array([[0, 2]]))
    assert group[0] == group[2] != group[1]


# -- the filter ------------------------------------------------------------------------------
def _separated_scans(rng, n_scans=30, clutter=5.0):
    starts = np.array([[-3000, 20, -3000, 3], [3000, -14, 3000, 12], [3000, 0, -3000, 25], [-3000, 10, 3000, -10]], float)
    scans = []
    for k in range(n_scans):
        pos = starts[:, [0, 2]] + k * starts[:, [1, 3]]
        hit = rng.random(len(starts)) < 0.95
        noise = rng.uniform(-5000, 5000, (rng.poisson(clutter), 2))
        scans.append(np.concatenate([pos[hit] + 10 * rng.standard_normal((int(hit.sum()), 2)), noise]))
    return starts, scans


@pytest.mark.parametrize("seed", [1, 2, 3, 4])
def test_objects_that_never_interact_are_tracked_as_by_the_joint_filter(seed):
    """Four targets kilometres apart: every scan the same tracks, the same means (each
    cluster's update is the joint one's), existence within the joint sampler's truncation."""
    _, scans = _separated_scans(np.random.default_rng(seed))
    cfg = GLMBConfig(adaptive_birth=True, clutter_rate=5.0)
    joint = GLMBFilter(cfg, bounds=BOUNDS, rng=np.random.default_rng(5))
    part = PartitionedGLMBFilter(cfg, bounds=BOUNDS, rng=np.random.default_rng(5))
    all_four = 0
    for k, z in enumerate(scans):
        ej = sorted(joint.step(float(k), z), key=lambda e: tuple(e.mean))
        ep = sorted(part.step(float(k), z), key=lambda e: tuple(e.mean))
        assert len(ej) == len(ep)
        for a, b in zip(ej, ep):
            np.testing.assert_allclose(b.mean, a.mean, atol=1e-6)
            np.testing.assert_allclose(b.cov, a.cov, atol=1e-6)
            assert abs(a.existence - b.existence) < 0.05
        all_four += len(ep) == 4
    assert all_four >= 25                              # the four are tracked (a missed scan may drop one)
    assert part.num_clusters >= 4                      # one per target at least, never one joint cluster


def test_configured_births_give_the_joint_filter_labels():
    starts = np.array([[-3000, 20, -3000, 3], [3000, -14, 3000, 12], [3000, 0, -3000, 25]], float)
    births = tuple(BirthComponent(float(s[0]), float(s[2]), sigma_pos_m=20.0, sigma_vel=30.0, r=0.05) for s in starts)
    cfg = GLMBConfig(births=births, clutter_rate=1.0)
    rng = np.random.default_rng(7)
    joint = GLMBFilter(cfg, bounds=BOUNDS, rng=np.random.default_rng(1))
    part = PartitionedGLMBFilter(cfg, bounds=BOUNDS, rng=np.random.default_rng(1))
    for k in range(15):
        pos = starts[:, [0, 2]] + k * starts[:, [1, 3]]
        z = pos + 10 * rng.standard_normal(pos.shape)
        lj = [e.label for e in joint.step(float(k), z)]
        lp = [e.label for e in part.step(float(k), z)]
        assert lj == lp
    assert lp == [(0, 0), (0, 1), (0, 2)]


@pytest.mark.parametrize("seed", [1, 2, 3])
def test_crossing_targets_merge_split_and_keep_their_labels(seed):
    """Two targets crossing at right angles share a cluster while their detections are
    contested and part afterwards; each keeps its label and its target. (With the default
    5 m/s^2 of process noise, which track is which stays genuinely uncertain after the
    crossing, and the two rightly stay one cluster.)"""
    rng = np.random.default_rng(seed)
    cfg = GLMBConfig(adaptive_birth=True, clutter_rate=2.0, sigma_accel=1.0)
    f = PartitionedGLMBFilter(cfg, bounds=(-1000.0, -1000.0, 1000.0, 1000.0), rng=np.random.default_rng(seed))
    together, labels_at = {}, {}
    for k in range(60):
        truth = np.array([[-300.0 + 10.0 * k, 0.0], [0.0, -300.0 + 10.0 * k]])
        z = np.concatenate([truth + 10.0 * rng.standard_normal((2, 2)), rng.uniform(-1000, 1000, (rng.poisson(2.0), 2))])
        est = f.step(float(k), z)
        if len(est) < 2:
            continue
        pos = np.array([e.position for e in est])
        nearest = [int(np.argmin(np.hypot(*(pos - truth[i]).T))) for i in range(2)]
        if all(np.hypot(*(pos[j] - truth[i])) < 40.0 for i, j in enumerate(nearest)):
            labels_at[k] = (est[nearest[0]].label, est[nearest[1]].label)
            together[k] = any(labels_at[k][0] in c and labels_at[k][1] in c for c in f.cluster_labels())
    assert all(k in labels_at for k in range(10, 60)), "a target lost near the crossing"
    assert labels_at[15] == labels_at[55]              # no swap, no new label through the crossing
    assert labels_at[15][0] != labels_at[15][1]
    assert any(together[k] for k in range(27, 34))    # one cluster while they contest detections
    assert not any(together[k] for k in range(55, 60))    # apart again


@pytest.mark.parametrize("seed", [1, 2, 3])
def test_a_cluster_stays_one_while_its_gates_overlap(seed):
    """Two targets flying abreast 40 m apart: their gates overlap all along, and the cluster
    is not split on a scan where one of them is missed (no detection in common then)."""
    rng = np.random.default_rng(seed)
    f = PartitionedGLMBFilter(GLMBConfig(adaptive_birth=True, clutter_rate=1.0, sigma_accel=1.0),
                              bounds=(-1000.0, -1000.0, 1000.0, 1000.0), rng=np.random.default_rng(seed))
    missed_one = together = 0
    for k in range(40):
        truth = np.array([[-400.0 + 10.0 * k, 0.0], [-400.0 + 10.0 * k, 40.0]])
        hit = rng.random(2) < 0.8
        f.step(float(k), truth[hit] + 5.0 * rng.standard_normal((int(hit.sum()), 2)))
        if k >= 10:
            labels = [e.label for e in f.estimates]
            one = any(set(labels) <= set(c) for c in f.cluster_labels())
            together += one
            missed_one += (not hit.all()) and one
    assert together == 30 and missed_one > 0


@pytest.mark.parametrize("seed", [1, 2, 3, 4])
def test_many_targets_a_budget_per_cluster_keeps_them(seed):
    """100 targets (born in waves, converging) and a budget of 100 hypotheses and samples:
    as one joint budget it truncates targets away; per cluster it keeps them."""
    n = 100
    half = 1000.0 * np.sqrt(n / 50)
    bounds = (-half, -half, half, half)
    rng = np.random.default_rng(seed)
    truth, births = many_targets_truth(n, rng=rng, n_sites=n // 5, n_scans=70, bounds=bounds)
    cfg = vo_benchmark_config(clutter_rate=3.0 * n / 5, births=births, adaptive_birth=True, max_hypotheses=10,
                              gibbs_samples=10)
    scans = simulate_scans(truth, p_detect=cfg.p_detect, sigma_m=cfg.sigma_meas_m, clutter_rate=cfg.clutter_rate,
                           bounds=bounds, rng=rng)
    scores = {}
    for name, f in (("joint", GLMBFilter(cfg, bounds=bounds, rng=np.random.default_rng(seed))),
                    ("partitioned", PartitionedGLMBFilter(cfg, bounds=bounds, rng=np.random.default_rng(seed)))):
        d, card = [], []
        for k, (t, z) in enumerate(zip(truth.times, scans)):
            est = f.step(float(t), z)
            if k >= 40:
                y = np.array([e.position for e in est]).reshape(-1, 2)
                d.append(ospa(truth.positions(k), y, c=100.0))
                card.append(abs(len(y) - truth.positions(k).shape[0]))
        scores[name] = (float(np.mean(d)), float(np.mean(card)))
    assert scores["partitioned"][1] <= 0.02 * n                    # at most 2 % of the targets missing
    assert scores["partitioned"][1] <= scores["joint"][1]
    assert scores["partitioned"][0] < scores["joint"][0]


def test_refusals():
    cfg = GLMBConfig()
    with pytest.raises(ValueError, match="imm"):
        PartitionedGLMBFilter(GLMBConfig(motion="imm"), bounds=BOUNDS, rng=np.random.default_rng(0))
    with pytest.raises(TypeError, match="Generator"):
        PartitionedGLMBFilter(cfg, bounds=BOUNDS, rng=0)
    with pytest.raises(ValueError, match="samples_per_row"):
        PartitionConfig(samples_per_row=0)
    with pytest.raises(ValueError, match="min_cluster_existence"):
        PartitionConfig(min_cluster_existence=1.0)
    f = PartitionedGLMBFilter(cfg, bounds=BOUNDS, rng=np.random.default_rng(0))
    with pytest.raises(ValueError, match="shape"):
        f.step(0.0, np.zeros((3, 3)))
    with pytest.raises(ValueError, match="finite"):
        f.step(0.0, np.array([[np.nan, 0.0]]))
    f.step(1.0, np.zeros((0, 2)))
    with pytest.raises(ValueError, match="earlier"):
        f.step(0.5, np.zeros((0, 2)))
    assert f.estimates == [] and f.num_clusters == 0 and f.cardinality_mean == 0.0
