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

The sampler is compiled with numba: :func:`_gibbs_kernel` drives, per hypothesis, the
stages above (greedy start, climb, then per sample a systematic scan and the exchange
moves), each a helper inlined into it. Uniforms come from the caller's
:class:`numpy.random.Generator`, so results are reproducible for a seed.
"""

from __future__ import annotations

import numba as nb
import numpy as np

__all__ = ["GibbsProblem", "sample", "sample_dense"]

_jit = nb.njit(cache=True, nogil=True)
# The kernel's stages and small helpers are inlined (numba IR inlining): a call between
# compiled functions passes each array with reference counting, which cost more than the
# helpers' work. Inlined, an array argument is still a new reference, taken on entry and
# dropped where the helper last uses it, and LLVM's refcount pruning removes the pair only
# if that last use is one point (after the helper's loops, not in a branch, a ``break`` or
# an early return path). So the helpers read array elements into scalars before branching
# and return indices (``_gate_index``) for the caller to read; a first split that ignored
# this made the sampler 15-55 % slower (two atomic operations per array per call).
_inline = nb.njit(cache=True, nogil=True, inline="always")


@_inline
def _gate_index(gate_ptr, gate_meas, row, m):
    """Position in ``gate_meas`` of measurement ``m`` (0-based) in row ``row``'s gate, or -1."""
    k = gate_ptr[row]
    end = gate_ptr[row + 1]
    while k < end and gate_meas[k] != m:
        k += 1
    return k if k < end else -1


@_inline
def _best_free(log_dead, log_miss, gate_ptr, gate_meas, gate_val, owner, row, choice, best):
    """Row ``row``'s best option given the measurements others hold (``owner``), as ``(gamma, log eta)``.

    ``(choice, best)`` is the incumbent; only a strictly better option replaces it, tried in
    the order absent, missed, gated measurements (ties keep the earlier one). Reads only.
    """
    ld = log_dead[row]
    lm = log_miss[row]
    if ld > best:
        best = ld
        choice = -1
    if lm > best:
        best = lm
        choice = 0
    for k in range(gate_ptr[row], gate_ptr[row + 1]):
        if owner[gate_meas[k]] < 0 and gate_val[k] > best:
            best = gate_val[k]
            choice = gate_meas[k] + 1
    return choice, best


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
    # The best pair's values are kept as found and written back unconditionally (see _inline).
    ci = ci0
    cj = cj0
    vi = val[i]
    vj = val[j]
    mx = vi + vj  # the current values are among the options
    changed = False
    for a in range(ni):
        for b in range(nj):
            if not (oc_i[a] > 0 and oc_i[a] == oc_j[b]) and ov_i[a] + ov_j[b] > mx:
                mx = ov_i[a] + ov_j[b]
                ci = oc_i[a]
                vi = ov_i[a]
                cj = oc_j[b]
                vj = ov_j[b]
                changed = True
    cur[i] = ci
    val[i] = vi
    cur[j] = cj
    val[j] = vj
    for r in (i, j):  # a loop, not two ifs: owner's last use is then one point (see _inline)
        if cur[r] > 0:
            owner[cur[r] - 1] = r
    return changed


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


# The stages of one chain. Every one works in place on the chain's state: ``cur`` (each
# row's gamma) and ``val`` (its log eta), local to the hypothesis, and ``owner`` (per
# measurement, the local row holding it, or -1), shared by all hypotheses and left all -1
# between them. ``rows`` are the hypothesis's rows of the problem (a view of ``hyp_rows``),
# ``pair_a`` / ``pair_b`` its exchange pairs (views). All are inlined into the kernel.


@_inline
def _greedy_start(log_dead, log_miss, gate_ptr, gate_meas, gate_val, owner, rows, cur, val):
    """Each row in turn takes its best option among those still free; writes ``cur``, ``val``, ``owner``."""
    for i in range(rows.shape[0]):
        row = rows[i]
        choice, best = _best_free(log_dead, log_miss, gate_ptr, gate_meas, gate_val, owner, row, -1, log_dead[row])
        cur[i] = choice
        val[i] = best
        if choice > 0:
            owner[choice - 1] = i


@_inline
def _climb_pairs(log_dead, log_miss, gate_ptr, gate_meas, gate_val, owner, rows, pair_a, pair_b, cur, val,
                 scratch_c, scratch_v):
    """One pass giving each competing pair its best joint option; updates ``cur``, ``val``, ``owner``.

    A pair is searched only if one row would rather have the other's measurement, which
    misses nothing while every row holds its best option given the others (see
    :func:`_climb`). Returns whether anything changed.
    """
    changed = False
    for p in range(pair_a.shape[0]):
        i = pair_a[p]
        j = pair_b[p]
        ri = rows[i]
        rj = rows[j]
        # While both rows hold their best option given the others, only if one would rather
        # have the measurement the other holds can a joint change raise the weight (a row
        # can only gain what the other one blocks); the cheap test spares the joint search.
        # It is written out: in a helper its conditional reads would defeat refcount pruning.
        ci = cur[i]
        cj = cur[j]
        k = _gate_index(gate_ptr, gate_meas, rj, ci - 1) if ci > 0 else -1
        wants = k >= 0 and gate_val[k] > val[j]
        if not wants and cj > 0:
            k = _gate_index(gate_ptr, gate_meas, ri, cj - 1)
            wants = k >= 0 and gate_val[k] > val[i]
        if wants and _pair_best(log_dead, log_miss, gate_ptr, gate_meas, gate_val, owner, cur, val,
                                i, j, ri, rj, scratch_c, scratch_v):
            changed = True
    return changed


@_inline
def _climb_rows(log_dead, log_miss, gate_ptr, gate_meas, gate_val, owner, rows, cur, val):
    """One pass giving each row its best option given the others; updates ``cur``, ``val``, ``owner``.

    Returns whether no row changed (then every row holds its best option).
    """
    rows_best = True
    for i in range(rows.shape[0]):
        c = cur[i]
        choice, best = _best_free(log_dead, log_miss, gate_ptr, gate_meas, gate_val, owner, rows[i], c, val[i])
        if choice != c:
            if c > 0:
                owner[c - 1] = -1
            if choice > 0:
                owner[choice - 1] = i
            cur[i] = choice
            val[i] = best
            rows_best = False  # a freed measurement may now suit an earlier row
    return rows_best


@_inline
def _climb(log_dead, log_miss, gate_ptr, gate_meas, gate_val, owner, rows, pair_a, pair_b, cur, val,
           scratch_c, scratch_v):
    """Climb from the greedy start to a local optimum; updates ``cur``, ``val``, ``owner``.

    The greedy pass favours the rows that come first: where two rows compete for a
    measurement the first takes it even when the other explains it far better. So: each
    competing pair's best joint option, then each row's best option given the others, until
    neither changes anything. Every change raises the weight; the pass count is bounded for
    safety.
    """
    rows_best = True  # every row holds its best option given the others (so after greedy)
    for _ in range(rows.shape[0] + 2):
        changed = _climb_pairs(log_dead, log_miss, gate_ptr, gate_meas, gate_val, owner, rows, pair_a, pair_b,
                               cur, val, scratch_c, scratch_v)
        if not changed and rows_best:
            break
        rows_best = _climb_rows(log_dead, log_miss, gate_ptr, gate_meas, gate_val, owner, rows, cur, val)


@_inline
def _draw_row(log_dead, log_miss, gate_ptr, gate_meas, gate_val, owner, row, uniform):
    """A draw of row ``row``'s value from its conditional given the measurements others hold.

    ``owner`` must not hold the row's own measurement; ``uniform`` in [0, 1) is inverted
    through the cumulative weights (absent, missed, free gated measurements in gate order).
    Reads only; returns ``(gamma, log eta)``.
    """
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
    target = uniform * tot
    acc = e_dead
    choice = -1
    value = ld
    if target >= acc:
        acc += e_miss
        choice = 0
        value = lm
    k = gate_ptr[row]
    end = gate_ptr[row + 1]
    while target >= acc and k < end:  # not a for with break: see _inline
        if owner[gate_meas[k]] < 0:
            acc += np.exp(gate_val[k] - mx)
            choice = gate_meas[k] + 1
            value = gate_val[k]
        k += 1
    return choice, value


@_inline
def _systematic_scan(log_dead, log_miss, gate_ptr, gate_meas, gate_val, owner, rows, cur, val, uniforms, u):
    """Each row in turn from its conditional given the others; updates ``cur``, ``val``, ``owner``.

    Uses ``uniforms[u:u + n]`` (one per row); returns the next unused index.
    """
    for i in range(rows.shape[0]):
        c = cur[i]
        if c > 0:
            owner[c - 1] = -1
        choice, value = _draw_row(log_dead, log_miss, gate_ptr, gate_meas, gate_val, owner, rows[i], uniforms[u])
        u += 1
        cur[i] = choice
        val[i] = value
        if choice > 0:
            owner[choice - 1] = i
    return u


@_inline
def _exchange_moves(log_dead, log_miss, gate_ptr, gate_meas, gate_val, owner, rows, pair_a, pair_b, cur, val,
                    uniforms, u):
    """A Metropolis swap proposal per exchange pair; updates ``cur``, ``val``, ``owner``.

    Uses ``uniforms[u:u + len(pair_a)]`` (one per pair, drawn or not); returns the next
    unused index.
    """
    # A single-row update cannot pass a measurement from one row to another (the holder
    # would first have to let it go, to a miss of tiny probability), so two tracks close
    # together would keep whichever assignment the chain started from. For each pair of rows
    # sharing a gated measurement, propose to swap their values; the swap is its own reverse
    # and the pairs do not depend on the state, so accepting with probability
    # min(1, pi(swapped) / pi(current)) (Metropolis) leaves pi invariant.
    for p in range(pair_a.shape[0]):
        i = pair_a[p]
        j = pair_b[p]
        threshold = uniforms[u]
        u += 1
        ci = cur[i]
        cj = cur[j]
        if ci == cj:
            continue
        # log eta of each row for the other's value (-inf outside its gate).
        ri = rows[i]
        rj = rows[j]
        vi = log_dead[ri] if cj == -1 else log_miss[ri]
        if cj > 0:
            k = _gate_index(gate_ptr, gate_meas, ri, cj - 1)
            vi = gate_val[k] if k >= 0 else -np.inf
        vj = log_dead[rj] if ci == -1 else log_miss[rj]
        if ci > 0:
            k = _gate_index(gate_ptr, gate_meas, rj, ci - 1)
            vj = gate_val[k] if k >= 0 else -np.inf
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
    return u


@_inline
def _write_sample(cur, val, assign, off, cost, s):
    """The state as a sample: ``cur`` into ``assign[off:off + n]``, its log-weight into ``cost[s]``."""
    total = 0.0
    for i in range(cur.shape[0]):
        assign[off + i] = cur[i]
        total += val[i]
    cost[s] = total


@_inline
def _release(owner, cur):
    """Free the measurements the chain holds, so ``owner`` is all -1 again for the next chain."""
    for i in range(cur.shape[0]):
        if cur[i] > 0:
            owner[cur[i] - 1] = -1


@_jit
def _gibbs_kernel(log_dead, log_miss, gate_ptr, gate_meas, gate_val, hyp_ptr, hyp_rows, budgets, n_meas,
                  pair_ptr, pair_a, pair_b, uniforms, uni_ptr, out_ptr, samp_ptr, assign, cost):
    """One chain per hypothesis ``h``: ``budgets[h]`` samples into ``assign`` / ``cost`` (see :func:`sample`).

    Hypothesis ``h`` uses ``uniforms[uni_ptr[h]:uni_ptr[h + 1]]`` and writes
    ``assign[out_ptr[h]:out_ptr[h + 1]]`` and ``cost[samp_ptr[h]:samp_ptr[h + 1]]``.
    """
    owner = np.full(max(n_meas, 1), -1, np.int64)
    width = 2  # the most options of any row: absent, missed and its gate
    for r in range(gate_ptr.shape[0] - 1):
        width = max(width, 2 + gate_ptr[r + 1] - gate_ptr[r])
    scratch_c = np.empty((2, width), np.int64)
    scratch_v = np.empty((2, width), np.float64)
    for h in range(budgets.shape[0]):
        rows = hyp_rows[hyp_ptr[h]:hyp_ptr[h + 1]]
        pa = pair_a[pair_ptr[h]:pair_ptr[h + 1]]
        pb = pair_b[pair_ptr[h]:pair_ptr[h + 1]]
        n = rows.shape[0]
        cur = np.empty(n, np.int64)
        val = np.empty(n, np.float64)
        _greedy_start(log_dead, log_miss, gate_ptr, gate_meas, gate_val, owner, rows, cur, val)
        _climb(log_dead, log_miss, gate_ptr, gate_meas, gate_val, owner, rows, pa, pb, cur, val, scratch_c, scratch_v)
        u = uni_ptr[h]
        for s in range(budgets[h]):
            if s > 0:  # the start itself is the first sample
                u = _systematic_scan(log_dead, log_miss, gate_ptr, gate_meas, gate_val, owner, rows, cur, val,
                                     uniforms, u)
                u = _exchange_moves(log_dead, log_miss, gate_ptr, gate_meas, gate_val, owner, rows, pa, pb, cur, val,
                                    uniforms, u)
            _write_sample(cur, val, assign, out_ptr[h] + s * n, cost, samp_ptr[h] + s)
        _release(owner, cur)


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
    # The sampler's stages share a dozen working arrays in a loop that runs for every sample
    # of every hypothesis, so they are helpers inlined into one compiled kernel (see
    # ``_inline``), not separately compiled functions, which would refcount them per call.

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
