"""Gibbs sampling of the joint prediction-update associations (Vo, Vo, Hoang, IEEE TSP 2017).

For one prior hypothesis the association variables are ``gamma_i`` for every row ``i``
(a surviving track or a birth term) with values

* ``-1``: the track does not exist at this scan (died, or was not born),
* ``0``: it exists and is missed,
* ``j >= 1``: it exists and generated measurement ``j - 1`` (0-based),

and positive values are used at most once. The stationary distribution is
``pi(gamma) ∝ prod_i eta_i(gamma_i)``; the systematic-scan Gibbs sampler draws each
``gamma_i`` from its conditional given the others, which only requires masking the
measurements the other rows hold (Algorithm 1 of the paper).

That update alone mixes badly where two rows compete for measurements (two tracks close
together): passing a measurement from one row to the other needs an intermediate state
in which its holder is missed or absent, of negligible probability, so the chain keeps
the assignment it starts from and the posterior of which track is which comes out as 0
or 1. After each systematic scan, therefore, every pair of rows whose gates share a
measurement gets an exchange move: a Metropolis proposal to swap the two values. The
pairs come from the gates, not the state, and a swap is its own reverse, so the move is
symmetric and leaves ``pi`` invariant.

Each chain starts from a greedy solution (rows in turn take their best free option),
climbed to a local optimum (each competing pair's best joint option, each row's best
option) because the greedy order favours the first rows; this is the first sample, so
that a hypothesis with a budget of one sample still yields its best child rather than the
all-missed one or a row-order artefact. The distinct samples are the retained children.

The inner loop is compiled with numba; uniforms come from the caller's
:class:`numpy.random.Generator`, so results are reproducible for a seed.
"""

from __future__ import annotations

import numba as nb
import numpy as np

__all__ = ["GibbsProblem", "sample", "sample_dense"]

_jit = nb.njit(cache=True, nogil=True)
# The kernel's small helpers are inlined: a call between compiled functions passes each
# array with reference counting, which cost more than the helpers' work.
_inline = nb.njit(cache=True, nogil=True, inline="always")


@_inline
def _free_options(log_dead, log_miss, gate_ptr, gate_meas, gate_val, owner, row, opt_c, opt_v):
    """A row's options given the measurements others hold, into ``opt_c`` (gamma) and ``opt_v`` (log eta).

    Returns their number: absent, missed, then every gated measurement no other row holds.
    """
    opt_c[0] = -1
    opt_v[0] = log_dead[row]
    opt_c[1] = 0
    opt_v[1] = log_miss[row]
    n = 2
    for k in range(gate_ptr[row], gate_ptr[row + 1]):
        if owner[gate_meas[k]] < 0:
            opt_c[n] = gate_meas[k] + 1
            opt_v[n] = gate_val[k]
            n += 1
    return n


@_inline
def _pair_best(log_dead, log_miss, gate_ptr, gate_meas, gate_val, owner, cur, val, i, j, ri, rj, scratch_c, scratch_v):
    """Give rows ``i`` and ``j`` (table rows ``ri``, ``rj``) their best joint option given the others.

    Only a strictly better option replaces the current one (no cycling on ties).
    ``scratch_c`` (int) and ``scratch_v`` (float), shape (2, W), are work space, ``W`` at
    least 2 + the longest gate list. Returns whether the values changed.
    """
    ci0 = cur[i]
    cj0 = cur[j]
    if ci0 > 0:
        owner[ci0 - 1] = -1
    if cj0 > 0:
        owner[cj0 - 1] = -1
    oc_i = scratch_c[0]
    oc_j = scratch_c[1]
    ov_i = scratch_v[0]
    ov_j = scratch_v[1]
    ni = _free_options(log_dead, log_miss, gate_ptr, gate_meas, gate_val, owner, ri, oc_i, ov_i)
    nj = _free_options(log_dead, log_miss, gate_ptr, gate_meas, gate_val, owner, rj, oc_j, ov_j)
    mx = val[i] + val[j]  # the current values are among the options
    bi = -1
    bj = -1
    for a in range(ni):
        for b in range(nj):
            if not (oc_i[a] > 0 and oc_i[a] == oc_j[b]) and ov_i[a] + ov_j[b] > mx:
                mx = ov_i[a] + ov_j[b]
                bi = a
                bj = b
    if bi >= 0:
        cur[i] = oc_i[bi]
        val[i] = ov_i[bi]
        cur[j] = oc_j[bj]
        val[j] = ov_j[bj]
    if cur[i] > 0:
        owner[cur[i] - 1] = i
    if cur[j] > 0:
        owner[cur[j] - 1] = j
    return bi >= 0


@_jit
def _exchange_pairs(gate_ptr, gate_meas, n_meas, hyp_ptr, hyp_rows, fill, pair_ptr, pair_a, pair_b):
    """Per hypothesis, its pairs of rows ``(i, j)``, ``i < j`` (local indices), whose gates share a measurement.

    Only such rows compete for a measurement, so these are the exchange moves' pairs (and
    the start's pair climb). The list depends on the gates alone, not on the chain's state,
    which keeps each exchange proposal symmetric. With ``fill`` False the pairs are only
    counted (into ``pair_ptr[h + 1]``); with ``fill`` True they are written from
    ``pair_ptr[h]`` on.
    """
    n_hyp = hyp_ptr.shape[0] - 1
    # Per measurement, a list (newest first) of the hypothesis's rows that gate it so far:
    # head[m] -> entry, entry_row / entry_next; valid while head_of[m] == h.
    head = np.full(max(n_meas, 1), -1, np.int64)
    head_of = np.full(max(n_meas, 1), -1, np.int64)
    width = 0  # the most gate entries of any hypothesis
    for h in range(n_hyp):
        w = 0
        for e in range(hyp_ptr[h], hyp_ptr[h + 1]):
            row = hyp_rows[e]
            w += gate_ptr[row + 1] - gate_ptr[row]
        width = max(width, w)
    entry_row = np.empty(max(width, 1), np.int64)
    entry_next = np.empty(max(width, 1), np.int64)
    longest = 1
    for h in range(n_hyp):
        longest = max(longest, hyp_ptr[h + 1] - hyp_ptr[h])
    mark = np.full(longest, -1, np.int64)  # mark[i] == j: pair (i, j) already listed
    for h in range(n_hyp):
        r0 = hyp_ptr[h]
        n = hyp_ptr[h + 1] - r0
        count = 0
        used = 0
        for j in range(n):
            row = hyp_rows[r0 + j]
            for k in range(gate_ptr[row], gate_ptr[row + 1]):
                m = gate_meas[k]
                if head_of[m] != h:
                    head_of[m] = h
                    head[m] = -1
                e = head[m]
                while e >= 0:  # the earlier rows gating m: pairs (i, j), each once per j
                    i = entry_row[e]
                    if mark[i] != j:
                        mark[i] = j
                        if fill:
                            pair_a[pair_ptr[h] + count] = i
                            pair_b[pair_ptr[h] + count] = j
                        count += 1
                    e = entry_next[e]
                entry_row[used] = j
                entry_next[used] = head[m]
                head[m] = used
                used += 1
        if not fill:
            pair_ptr[h + 1] = count
        for j in range(n):
            mark[j] = -1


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
    pair_ptr,
    pair_a,
    pair_b,
    uniforms,
    uni_ptr,
    out_ptr,
    samp_ptr,
    assign,
    cost,
):
    n_hyp = budgets.shape[0]
    owner = np.full(max(n_meas, 1), -1, np.int64)
    width = 2
    for r in range(gate_ptr.shape[0] - 1):
        width = max(width, 2 + gate_ptr[r + 1] - gate_ptr[r])
    scratch_c = np.empty((2, width), np.int64)
    scratch_v = np.empty((2, width), np.float64)
    for h in range(n_hyp):
        r0 = hyp_ptr[h]
        n = hyp_ptr[h + 1] - r0
        p0 = pair_ptr[h]
        p1 = pair_ptr[h + 1]
        # Greedy start: each row in turn takes its best option among those still free.
        cur = np.empty(n, np.int64)
        val = np.empty(n, np.float64)  # log eta of each row's current value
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
            val[i] = best
            if choice > 0:
                owner[choice - 1] = i
        # The greedy pass favours the rows that come first: where two rows compete for a
        # measurement the first takes it even when the other explains it far better. Climb
        # to a local optimum: each competing pair's best joint option, then each row's best
        # option given the others, until neither changes anything. Every change raises the
        # weight; the pass count is bounded for safety.
        rows_best = True  # every row holds its best option given the others (so after greedy)
        for _ in range(n + 2):
            changed = False
            for p in range(p0, p1):
                i = pair_a[p]
                j = pair_b[p]
                ri = hyp_rows[r0 + i]
                rj = hyp_rows[r0 + j]
                # While both rows hold their best option given the others, only if one would
                # rather have the measurement the other holds can a joint change raise the
                # weight (a row can only gain what the other one blocks). The test is written
                # out: through a helper it cost several times the search itself.
                ci = cur[i]
                cj = cur[j]
                wants = False
                if ci > 0:
                    for k in range(gate_ptr[rj], gate_ptr[rj + 1]):
                        if gate_meas[k] == ci - 1:
                            wants = gate_val[k] > val[j]
                            break
                if not wants and cj > 0:
                    for k in range(gate_ptr[ri], gate_ptr[ri + 1]):
                        if gate_meas[k] == cj - 1:
                            wants = gate_val[k] > val[i]
                            break
                if wants and _pair_best(log_dead, log_miss, gate_ptr, gate_meas, gate_val, owner, cur, val,
                                        i, j, ri, rj, scratch_c, scratch_v):
                    changed = True
            if not changed and rows_best:
                break
            rows_best = True
            for i in range(n):
                row = hyp_rows[r0 + i]
                c = cur[i]
                best = val[i]
                choice = c
                if log_dead[row] > best:
                    best = log_dead[row]
                    choice = -1
                if log_miss[row] > best:
                    best = log_miss[row]
                    choice = 0
                for k in range(gate_ptr[row], gate_ptr[row + 1]):
                    if owner[gate_meas[k]] < 0 and gate_val[k] > best:
                        best = gate_val[k]
                        choice = gate_meas[k] + 1
                if choice != c:
                    if c > 0:
                        owner[c - 1] = -1
                    if choice > 0:
                        owner[choice - 1] = i
                    cur[i] = choice
                    val[i] = best
                    rows_best = False  # a freed measurement may now suit an earlier row
        u = uni_ptr[h]
        base = out_ptr[h]
        for s in range(budgets[h]):
            if s > 0:
                # Systematic scan: each row from its conditional given the others.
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
                    value = ld
                    if target >= acc:
                        acc += e_miss
                        choice = 0
                        value = lm
                        if target >= acc:
                            for k in range(gate_ptr[row], gate_ptr[row + 1]):
                                if owner[gate_meas[k]] < 0:
                                    acc += np.exp(gate_val[k] - mx)
                                    choice = gate_meas[k] + 1
                                    value = gate_val[k]
                                    if target < acc:
                                        break
                    cur[i] = choice
                    val[i] = value
                    if choice > 0:
                        owner[choice - 1] = i
                # Then exchange moves: a single-row update cannot pass a measurement from one
                # row to another (the holder would first have to let it go, to a miss of tiny
                # probability), so two tracks close together would keep whichever assignment
                # the chain started from. For each pair of rows sharing a gated measurement,
                # propose to swap their values; the swap is its own reverse and the pairs do
                # not depend on the state, so accepting with probability
                # min(1, pi(swapped) / pi(current)) (Metropolis) leaves pi invariant.
                for p in range(p0, p1):
                    i = pair_a[p]
                    j = pair_b[p]
                    threshold = uniforms[u]
                    u += 1
                    ci = cur[i]
                    cj = cur[j]
                    if ci == cj:
                        continue
                    # log eta of each row for the other's value (-inf outside its gate).
                    ri = hyp_rows[r0 + i]
                    rj = hyp_rows[r0 + j]
                    vi = log_dead[ri] if cj == -1 else log_miss[ri]
                    if cj > 0:
                        vi = -np.inf
                        for k in range(gate_ptr[ri], gate_ptr[ri + 1]):
                            if gate_meas[k] == cj - 1:
                                vi = gate_val[k]
                                break
                    vj = log_dead[rj] if ci == -1 else log_miss[rj]
                    if ci > 0:
                        vj = -np.inf
                        for k in range(gate_ptr[rj], gate_ptr[rj + 1]):
                            if gate_meas[k] == ci - 1:
                                vj = gate_val[k]
                                break
                    delta = vi + vj - val[i] - val[j]
                    if delta >= 0.0 or threshold < np.exp(delta):
                        cur[i] = cj
                        cur[j] = ci
                        val[i] = vi
                        val[j] = vj
                        if cj > 0:
                            owner[cj - 1] = i
                        if ci > 0:
                            owner[ci - 1] = j
            total = 0.0
            off = base + s * n
            for i in range(n):
                assign[off + i] = cur[i]
                total += val[i]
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
    # One compiled kernel on purpose (about 200 lines): the sweep, the exchange moves and
    # the bookkeeping share a dozen working arrays in a loop that runs for every sample of
    # every hypothesis; split into jitted helpers, each would take most of them.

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


def _pairs(problem: GibbsProblem, hyp_ptr: np.ndarray, hyp_rows: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """The exchange pairs of every hypothesis (see :func:`_exchange_pairs`), CSR by hypothesis."""
    pair_ptr = np.zeros(hyp_ptr.shape[0], dtype=np.int64)
    empty = np.zeros(0, dtype=np.int64)
    _exchange_pairs(problem.gate_ptr, problem.gate_meas, problem.n_meas, hyp_ptr, hyp_rows, False, pair_ptr, empty, empty)
    pair_ptr = np.cumsum(pair_ptr)
    pair_a = np.empty(int(pair_ptr[-1]), dtype=np.int64)
    pair_b = np.empty(int(pair_ptr[-1]), dtype=np.int64)
    _exchange_pairs(problem.gate_ptr, problem.gate_meas, problem.n_meas, hyp_ptr, hyp_rows, True, pair_ptr, pair_a, pair_b)
    return pair_ptr, pair_a, pair_b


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
    pair_ptr, pair_a, pair_b = _pairs(problem, hyp_ptr, hyp_rows)
    # One uniform per row and one per exchange proposal, for every sweep after the start.
    n_uni = (budgets - 1) * (sizes + np.diff(pair_ptr))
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
        pair_ptr,
        pair_a,
        pair_b,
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
