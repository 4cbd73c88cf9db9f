"""Gibbs sampler of the joint associations against brute-force enumeration."""

import itertools

import numpy as np
import pytest

from tracker.gibbs import GibbsProblem, sample, sample_dense


def _enumerate(log_eta):
    """Exact association distribution: every valid gamma and its probability."""
    n_rows, n_cols = log_eta.shape
    n_meas = n_cols - 2
    out = {}
    for g in itertools.product(range(-1, n_meas + 1), repeat=n_rows):
        pos = [v for v in g if v > 0]
        if len(pos) != len(set(pos)):
            continue
        lw = sum(log_eta[i, v + 1] for i, v in enumerate(g))
        if np.isfinite(lw):
            out[g] = lw
    keys = list(out)
    lw = np.array([out[k] for k in keys])
    p = np.exp(lw - lw.max())
    return dict(zip(keys, p / p.sum()))


def _problem(seed, n_rows, n_meas, gate_out=()):
    rng = np.random.default_rng(seed)
    log_eta = np.log(rng.uniform(0.05, 1.0, size=(n_rows, n_meas + 2))) + rng.normal(0, 1.5, size=(n_rows, n_meas + 2))
    for i, j in gate_out:
        log_eta[i, j + 2] = -np.inf
    return log_eta


@pytest.mark.parametrize("seed,n_rows,n_meas,gate_out", [(1, 3, 2, [(0, 1)]), (2, 2, 3, []), (5, 4, 2, [(1, 0), (2, 1)])])
def test_gibbs_stationary_distribution_matches_enumeration(seed, n_rows, n_meas, gate_out):
    log_eta = _problem(seed, n_rows, n_meas, gate_out)
    exact = _enumerate(log_eta)
    samples, cost = sample_dense(log_eta, 60001, rng=np.random.default_rng(seed + 100))
    samples = samples[1:]
    counts = {}
    for row in map(tuple, samples):
        counts[row] = counts.get(row, 0) + 1
    # Every sample is valid (no measurement used twice, nothing outside the gate).
    assert set(counts) <= set(exact)
    tv = 0.5 * sum(abs(exact[g] - counts.get(g, 0) / samples.shape[0]) for g in exact)
    assert tv < 0.02, tv
    # The chain visits every assignment of non-negligible probability.
    assert all(g in counts for g, p in exact.items() if p > 1e-3)
    # Reported costs are the log-products of the chosen eta.
    for s, c in zip(samples[:50], cost[1:51]):
        assert c == pytest.approx(sum(log_eta[i, v + 1] for i, v in enumerate(s)))


def test_gibbs_is_reproducible_and_rng_driven():
    log_eta = _problem(3, 4, 3)
    a, _ = sample_dense(log_eta, 200, rng=np.random.default_rng(7))
    b, _ = sample_dense(log_eta, 200, rng=np.random.default_rng(7))
    c, _ = sample_dense(log_eta, 200, rng=np.random.default_rng(8))
    np.testing.assert_array_equal(a, b)
    assert not np.array_equal(a, c)


def test_gibbs_starts_from_a_local_optimum_of_the_greedy_solution():
    with np.errstate(divide="ignore"):  # eta = 0: measurement 1 outside row 0's gate
        log_eta = np.log(np.array([
            [0.9, 0.1, 5.0, 0.0],   # greedy: takes measurement 0
            [0.2, 0.8, 9.0, 3.0],   # would prefer 0 but it is held: takes 1 (3 > 0.8)
            [0.5, 0.3, 2.0, 2.0],   # both held: absent (0.5 > 0.3); weight 5 * 3 * 0.5 = 7.5
        ]))
    # Row order made the greedy choice: the climb by pairs (rows 1 and 2: 0.8 * 2 > 3 * 0.5,
    # then rows 0 and 1: 0.9 * 9 > 5 * 0.8) ends at the best assignment, weight 16.2.
    samples, cost = sample_dense(log_eta, 1, rng=np.random.default_rng(0))
    np.testing.assert_array_equal(samples[0], [-1, 1, 2])
    assert cost[0] == pytest.approx(np.log(0.9 * 9.0 * 2.0))
    exact = _enumerate(log_eta)
    assert max(exact, key=exact.get) == (-1, 1, 2)


def test_gibbs_exchanges_measurements_between_rows():
    # Two tracks close together: each row strongly prefers a measurement, missing or dying
    # is a million times less likely. A single-row update can only pass a measurement from
    # one row to the other through such a miss, so without exchange moves the chain stays
    # in the assignment it starts from (frequency of the other: 0 instead of 0.3).
    log_eta = np.log(np.array([
        [1e-6, 1e-6, 1000.0, 600.0],
        [1e-6, 1e-6, 700.0, 1000.0],
    ]))
    exact = _enumerate(log_eta)
    samples, _ = sample_dense(log_eta, 20001, rng=np.random.default_rng(4))
    freq = np.mean([tuple(s) == (2, 1) for s in samples[1:]])
    assert exact[(2, 1)] == pytest.approx(0.42 / 1.42, abs=1e-6)
    # Binomial standard error below 0.004 for 20,000 (correlated) samples; 0.02 is a margin.
    assert freq == pytest.approx(exact[(2, 1)], abs=0.02)


def test_several_hypotheses_use_only_their_rows():
    log_eta = _problem(9, 5, 3)
    problem = GibbsProblem.from_dense(log_eta)
    hyp_ptr = np.array([0, 2, 2, 5])  # rows {0, 3}, {}, {1, 2, 4}
    hyp_rows = np.array([0, 3, 1, 2, 4])
    budgets = np.array([20000, 3, 20000])
    assign, sample_hyp, sample_ptr, cost = sample(problem, hyp_ptr, hyp_rows, budgets, rng=np.random.default_rng(1))
    assert sample_hyp.tolist().count(1) == 3
    np.testing.assert_array_equal(np.diff(sample_ptr), np.array([2, 0, 3])[sample_hyp])
    # The chain of hypothesis 2 follows the enumeration of its own sub-problem.
    sub = log_eta[[1, 2, 4]]
    exact = _enumerate(sub)
    rows = [tuple(assign[sample_ptr[s]: sample_ptr[s + 1]]) for s in np.flatnonzero(sample_hyp == 2)[1:]]
    counts = {}
    for r in rows:
        counts[r] = counts.get(r, 0) + 1
    tv = 0.5 * sum(abs(p - counts.get(g, 0) / len(rows)) for g, p in exact.items())
    assert tv < 0.03
    # The empty hypothesis has the empty sample with cost 0.
    assert np.all(cost[sample_hyp == 1] == 0.0)
