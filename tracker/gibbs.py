"""Gibbs sampling of the joint prediction-update associations (Vo, Vo, Hoang, IEEE TSP 2017).

For one prior hypothesis the association variables are ``gamma_i`` for every row ``i``
(a surviving track or a birth term) with values

* ``-1``: the track does not exist at this scan (died, or was not born),
* ``0``: it exists and is missed,
* ``j >= 1``: it exists and generated measurement ``j - 1`` (0-based),

and positive values are used at most once. The stationary distribution is
``pi(gamma) ∝ prod_i eta_i(gamma_i)``; the systematic-scan Gibbs sampler draws each
``gamma_i`` from its conditional given the others, which only requires masking the
measurements the other rows hold (Algorithm 1 of the paper). Each chain starts from a
greedy solution (rows in turn take their best free option), which is its first sample, so
that a hypothesis with a budget of one sample still yields a good child rather than the
all-missed one; the distinct samples are the retained children.

The inner loop is compiled with numba; uniforms come from the caller's
:class:`numpy.random.Generator`, so results are reproducible for a seed.
"""

from __future__ import annotations

import numba as nb
import numpy as np

__all__ = ["GibbsProblem", "sample", "sample_dense"]

_jit = nb.njit(cache=True, nogil=True)


@_jit
def _gibbs_kernel(
    log_dead,
    log_miss,
    gate_ptr,
    gate_meas,
    gate_val,
    hyp_ptr,
    hyp_rows,
    budgets,
    n_meas,
    uniforms,
    uni_ptr,
    out_ptr,
    samp_ptr,
    assign,
    cost,
):
    n_hyp = budgets.shape[0]
    owner = np.full(max(n_meas, 1), -1, np.int64)
    for h in range(n_hyp):
        r0 = hyp_ptr[h]
        n = hyp_ptr[h + 1] - r0
        # Greedy start: each row in turn takes its best option among those still free.
        cur = np.empty(n, np.int64)
        for i in range(n):
            row = hyp_rows[r0 + i]
            best = log_dead[row]
            choice = -1
            if log_miss[row] > best:
                best = log_miss[row]
                choice = 0
            for k in range(gate_ptr[row], gate_ptr[row + 1]):
                if owner[gate_meas[k]] < 0 and gate_val[k] > best:
                    best = gate_val[k]
                    choice = gate_meas[k] + 1
            cur[i] = choice
            if choice > 0:
                owner[choice - 1] = i
        u = uni_ptr[h]
        base = out_ptr[h]
        for s in range(budgets[h]):
            if s > 0:
                for i in range(n):
                    row = hyp_rows[r0 + i]
                    c = cur[i]
                    if c > 0:
                        owner[c - 1] = -1
                    ld = log_dead[row]
                    lm = log_miss[row]
                    mx = ld if ld > lm else lm
                    for k in range(gate_ptr[row], gate_ptr[row + 1]):
                        if owner[gate_meas[k]] < 0 and gate_val[k] > mx:
                            mx = gate_val[k]
                    e_dead = np.exp(ld - mx)
                    e_miss = np.exp(lm - mx)
                    tot = e_dead + e_miss
                    for k in range(gate_ptr[row], gate_ptr[row + 1]):
                        if owner[gate_meas[k]] < 0:
                            tot += np.exp(gate_val[k] - mx)
                    target = uniforms[u] * tot
                    u += 1
                    acc = e_dead
                    choice = -1
                    if target >= acc:
                        acc += e_miss
                        choice = 0
                        if target >= acc:
                            for k in range(gate_ptr[row], gate_ptr[row + 1]):
                                if owner[gate_meas[k]] < 0:
                                    acc += np.exp(gate_val[k] - mx)
                                    choice = gate_meas[k] + 1
                                    if target < acc:
                                        break
                    cur[i] = choice
                    if choice > 0:
                        owner[choice - 1] = i
            total = 0.0
            off = base + s * n
            for i in range(n):
                row = hyp_rows[r0 + i]
                c = cur[i]
                assign[off + i] = c
                if c == -1:
                    total += log_dead[row]
                elif c == 0:
                    total += log_miss[row]
                else:
                    for k in range(gate_ptr[row], gate_ptr[row + 1]):
                        if gate_meas[k] == c - 1:
                            total += gate_val[k]
                            break
            cost[samp_ptr[h] + s] = total
        for i in range(n):
            if cur[i] > 0:
                owner[cur[i] - 1] = -1


class GibbsProblem:
    """The association costs of one scan, shared by every prior hypothesis.

    Parameters
    ----------
    log_dead : ndarray, shape (R,)
        ``log eta_i(-1)`` per row (track or birth term).
    log_miss : ndarray, shape (R,)
        ``log eta_i(0)`` per row.
    gate_ptr : ndarray of int, shape (R + 1,)
        CSR pointers: row ``i``'s gated measurements are entries ``gate_ptr[i]:gate_ptr[i+1]``.
    gate_meas : ndarray of int, shape (P,)
        0-based measurement index of each gated pair.
    gate_val : ndarray, shape (P,)
        ``log eta_i(j)`` of each gated pair.
    n_meas : int
        Number of measurements ``M`` of the scan.
    """

    __slots__ = ("log_dead", "log_miss", "gate_ptr", "gate_meas", "gate_val", "n_meas")

    def __init__(self, log_dead, log_miss, gate_ptr, gate_meas, gate_val, n_meas: int) -> None:
        self.log_dead = np.ascontiguousarray(log_dead, dtype=np.float64)
        self.log_miss = np.ascontiguousarray(log_miss, dtype=np.float64)
        self.gate_ptr = np.ascontiguousarray(gate_ptr, dtype=np.int64)
        self.gate_meas = np.ascontiguousarray(gate_meas, dtype=np.int64)
        self.gate_val = np.ascontiguousarray(gate_val, dtype=np.float64)
        self.n_meas = int(n_meas)
        n_rows = self.log_dead.shape[0]
        if self.log_miss.shape != (n_rows,) or self.gate_ptr.shape != (n_rows + 1,):
            raise ValueError("log_dead, log_miss and gate_ptr disagree on the number of rows")
        if self.gate_meas.shape != self.gate_val.shape or self.gate_ptr[-1] != self.gate_meas.shape[0]:
            raise ValueError("gate_meas / gate_val do not match gate_ptr")

    @classmethod
    def from_dense(cls, log_eta: np.ndarray) -> "GibbsProblem":
        """Build from a dense cost table.

        Parameters
        ----------
        log_eta : ndarray, shape (R, M + 2)
            Column 0 is ``log eta(-1)``, column 1 ``log eta(0)``, column ``j + 2`` the
            measurement ``j``; ``-inf`` marks a pair outside the gate.
        """
        log_eta = np.asarray(log_eta, dtype=float)
        meas = log_eta[:, 2:]
        rows, cols = np.nonzero(np.isfinite(meas))
        ptr = np.zeros(log_eta.shape[0] + 1, dtype=np.int64)
        np.cumsum(np.bincount(rows, minlength=log_eta.shape[0]), out=ptr[1:])
        return cls(log_eta[:, 0], log_eta[:, 1], ptr, cols, meas[rows, cols], meas.shape[1])


def sample(
    problem: GibbsProblem,
    hyp_ptr: np.ndarray,
    hyp_rows: np.ndarray,
    budgets: np.ndarray,
    *,
    rng: np.random.Generator,
) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """Run one Gibbs chain per prior hypothesis.

    Parameters
    ----------
    problem : GibbsProblem
    hyp_ptr : ndarray of int, shape (H + 1,)
        CSR pointers into ``hyp_rows``.
    hyp_rows : ndarray of int, shape (E,)
        For each hypothesis, the rows of ``problem`` it holds, in increasing order.
    budgets : ndarray of int, shape (H,)
        Samples per hypothesis (>= 1); the first is the chain's starting point.
    rng : numpy.random.Generator

    Returns
    -------
    assign : ndarray of int, shape (sum_h budgets[h] * n_h,)
        Sample ``s`` of hypothesis ``h`` occupies ``n_h`` consecutive entries, in the
        order of that hypothesis's rows; values as in the module docstring.
    sample_hyp : ndarray of int, shape (S,)
        Prior hypothesis of each sample.
    sample_ptr : ndarray of int, shape (S + 1,)
        Offsets of each sample in ``assign``.
    cost : ndarray, shape (S,)
        ``sum_i log eta_i(gamma_i)`` of each sample.
    """
    hyp_ptr = np.ascontiguousarray(hyp_ptr, dtype=np.int64)
    hyp_rows = np.ascontiguousarray(hyp_rows, dtype=np.int64)
    budgets = np.ascontiguousarray(budgets, dtype=np.int64)
    if np.any(budgets < 1):
        raise ValueError("every budget must be >= 1")
    sizes = np.diff(hyp_ptr)
    n_uni = (budgets - 1) * sizes
    uni_ptr = np.zeros(budgets.shape[0] + 1, dtype=np.int64)
    np.cumsum(n_uni, out=uni_ptr[1:])
    out_ptr = np.zeros(budgets.shape[0] + 1, dtype=np.int64)
    np.cumsum(budgets * sizes, out=out_ptr[1:])
    samp_ptr = np.zeros(budgets.shape[0] + 1, dtype=np.int64)
    np.cumsum(budgets, out=samp_ptr[1:])
    uniforms = rng.random(int(uni_ptr[-1]))
    assign = np.empty(int(out_ptr[-1]), dtype=np.int64)
    cost = np.empty(int(samp_ptr[-1]), dtype=np.float64)
    _gibbs_kernel(
        problem.log_dead,
        problem.log_miss,
        problem.gate_ptr,
        problem.gate_meas,
        problem.gate_val,
        hyp_ptr,
        hyp_rows,
        budgets,
        problem.n_meas,
        uniforms,
        uni_ptr,
        out_ptr,
        samp_ptr,
        assign,
        cost,
    )
    sample_hyp = np.repeat(np.arange(budgets.shape[0]), budgets)
    sample_sizes = sizes[sample_hyp]
    sample_ptr = np.zeros(sample_hyp.shape[0] + 1, dtype=np.int64)
    np.cumsum(sample_sizes, out=sample_ptr[1:])
    return assign, sample_hyp, sample_ptr, cost


def sample_dense(log_eta: np.ndarray, n_samples: int, *, rng: np.random.Generator) -> tuple[np.ndarray, np.ndarray]:
    """Gibbs samples of the associations of a single hypothesis from a dense cost table.

    Parameters
    ----------
    log_eta : ndarray, shape (R, M + 2)
        See :meth:`GibbsProblem.from_dense`.
    n_samples : int
        Chain length including the starting point.
    rng : numpy.random.Generator

    Returns
    -------
    samples : ndarray of int, shape (n_samples, R)
        Values ``-1`` (absent), ``0`` (missed) or ``j + 1`` (measurement ``j``).
    cost : ndarray, shape (n_samples,)
        Log-weights ``sum_i log eta_i(gamma_i)``.
    """
    problem = GibbsProblem.from_dense(log_eta)
    n_rows = problem.log_dead.shape[0]
    assign, _, _, cost = sample(
        problem,
        np.array([0, n_rows]),
        np.arange(n_rows),
        np.array([int(n_samples)]),
        rng=rng,
    )
    return assign.reshape(int(n_samples), n_rows), cost
