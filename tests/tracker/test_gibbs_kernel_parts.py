"""The Gibbs kernel's inlined stages, called on their own (each is also a compiled function)."""

import numpy as np
import pytest

from tracker import gibbs


def _csr(gates):
    """``gate_ptr, gate_meas, gate_val`` from one ``{measurement: log eta}`` dict per row."""
    ptr = np.zeros(len(gates) + 1, dtype=np.int64)
    ptr[1:] = np.cumsum([len(g) for g in gates])
    meas = np.array([m for g in gates for m in g], dtype=np.int64)
    val = np.array([v for g in gates for v in g.values()], dtype=np.float64)
    return ptr, meas, val


def test_gate_index_finds_the_measurement_or_minus_one():
    ptr, meas, _ = _csr([{2: 0.0, 5: 0.0}, {}, {5: 0.0}])
    assert gibbs._gate_index(ptr, meas, 0, 5) == 1
    assert gibbs._gate_index(ptr, meas, 0, 3) == -1
    assert gibbs._gate_index(ptr, meas, 1, 2) == -1
    assert gibbs._gate_index(ptr, meas, 2, 5) == 2


def test_best_free_keeps_the_incumbent_on_ties_and_skips_held_measurements():
    ptr, meas, val = _csr([{0: 3.0, 1: 2.0}])
    log_dead, log_miss = np.array([1.0]), np.array([2.0])
    owner = np.full(2, -1, dtype=np.int64)
    assert gibbs._best_free(log_dead, log_miss, ptr, meas, val, owner, 0, -1, 1.0) == (1, 3.0)
    owner[0] = 4  # measurement 0 held by another row: missed and measurement 1 tie, the earlier wins
    assert gibbs._best_free(log_dead, log_miss, ptr, meas, val, owner, 0, -1, 1.0) == (0, 2.0)
    assert gibbs._best_free(log_dead, log_miss, ptr, meas, val, owner, 0, 2, 2.0) == (2, 2.0)


def test_draw_row_inverts_the_conditional_over_free_options():
    ptr, meas, val = _csr([{0: np.log(2.0), 1: np.log(3.0), 2: np.log(4.0)}])
    log_dead, log_miss = np.array([0.0]), np.array([0.0])
    owner = np.full(3, -1, dtype=np.int64)
    owner[1] = 7  # held by another row: never drawn
    weights = {-1: 1.0, 0: 1.0, 1: 2.0, 3: 4.0}
    grid = (np.arange(8000) + 0.5) / 8000
    draws = [gibbs._draw_row(log_dead, log_miss, ptr, meas, val, owner, 0, u) for u in grid]
    choices = np.array([c for c, _ in draws])
    for c, w in weights.items():
        assert np.mean(choices == c) == pytest.approx(w / 8.0, abs=1e-3)
    for c, v in draws[:: 500]:
        assert v == pytest.approx({-1: 0.0, 0: 0.0, 1: np.log(2.0), 3: np.log(4.0)}[c])


def test_pair_best_hands_the_measurement_to_the_row_that_explains_it_better():
    # Row 0 holds measurement 0, which row 1 explains far better; measurement 1 fits row 0.
    ptr, meas, val = _csr([{0: np.log(5.0), 1: np.log(4.0)}, {0: np.log(9.0)}])
    log_dead, log_miss = np.log([0.5, 0.5]), np.log([0.5, 0.5])
    cur = np.array([1, 0], dtype=np.int64)
    value = np.array([np.log(5.0), np.log(0.5)])
    owner = np.array([0, -1], dtype=np.int64)
    scratch_c = np.empty((2, 4), dtype=np.int64)
    scratch_v = np.empty((2, 4), dtype=np.float64)
    args = (log_dead, log_miss, ptr, meas, val, owner, cur, value, 0, 1, 0, 1, scratch_c, scratch_v)
    assert gibbs._pair_best(*args)
    np.testing.assert_array_equal(cur, [2, 1])
    np.testing.assert_allclose(value, np.log([4.0, 9.0]))
    np.testing.assert_array_equal(owner, [1, 0])
    assert not gibbs._pair_best(*args)  # now at the pair's optimum: nothing changes


def test_exchange_moves_swap_by_metropolis_and_consume_one_uniform_per_pair():
    ptr, meas, val = _csr([{0: 0.0, 1: -1.0}, {0: -1.0, 1: 0.0}])
    log_dead, log_miss = np.array([-5.0, -5.0]), np.array([-3.0, -3.0])
    rows = np.array([0, 1], dtype=np.int64)
    pair_a, pair_b = np.array([0], dtype=np.int64), np.array([1], dtype=np.int64)

    def run(threshold):
        cur = np.array([1, 2], dtype=np.int64)  # the best assignment; the swap costs e^-2
        value = np.array([0.0, 0.0])
        owner = np.array([0, 1], dtype=np.int64)
        uniforms = np.array([0.5, threshold, 0.5])
        u = gibbs._exchange_moves(log_dead, log_miss, ptr, meas, val, owner, rows, pair_a, pair_b, cur, value,
                                  uniforms, 1)
        return u, cur, value, owner

    u, cur, value, owner = run(np.exp(-2.0) * 0.99)
    assert u == 2
    np.testing.assert_array_equal(cur, [2, 1])
    np.testing.assert_array_equal(value, [-1.0, -1.0])
    np.testing.assert_array_equal(owner, [1, 0])
    u, cur, value, owner = run(np.exp(-2.0) * 1.01)
    assert u == 2
    np.testing.assert_array_equal(cur, [1, 2])
    np.testing.assert_array_equal(owner, [0, 1])


def test_write_sample_and_release():
    cur = np.array([-1, 0, 3], dtype=np.int64)
    value = np.array([0.5, 0.25, 2.0])
    assign = np.full(7, 99, dtype=np.int64)
    cost = np.zeros(3)
    gibbs._write_sample(cur, value, assign, 2, cost, 1)
    np.testing.assert_array_equal(assign, [99, 99, -1, 0, 3, 99, 99])
    assert cost[1] == 2.75
    owner = np.array([-1, -1, 2, -1], dtype=np.int64)
    gibbs._release(owner, cur)
    np.testing.assert_array_equal(owner, [-1, -1, -1, -1])
