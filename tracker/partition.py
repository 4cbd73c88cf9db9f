"""Clusters of a partitioned GLMB: which labels interact, and the density's marginals and products.

A partitioned GLMB (Beard, Vo and Vo, "A solution for large-scale multi-object tracking",
IEEE TSP 68, 2020) approximates one GLMB density by a product of independent GLMBs, one per
cluster of labels. The functions here are the cluster bookkeeping of
:class:`tracker.partitioned.PartitionedGLMBFilter`, on the same compressed-row layout as
:class:`tracker.glmb.GLMBFilter` (a hypothesis is a sorted run of component indices):

* :func:`interaction_groups`: which labels and birth terms must share a cluster at a scan:
  those that gate one detection (connected components of that graph).
* :func:`marginalise`: a GLMB onto subsets of its labels (a hypothesis's components in the
  subset; equal projections add their weights). Exact: a GLMB's marginal on a label subset
  is a GLMB.
* :func:`product`: the GLMB of labels from independent clusters (every combination of
  their hypotheses, weights multiplied), the heaviest ``cap`` kept.

Weights are natural logs, normalised per cluster.
"""

from __future__ import annotations

import numpy as np
from scipy.sparse import coo_matrix
from scipy.sparse.csgraph import connected_components

from ._rows import group_rows

__all__ = ["interaction_groups", "marginalise", "product", "segment_logsumexp", "concatenated_runs"]

_SENTINEL = np.iinfo(np.int64).max


def segment_logsumexp(values: np.ndarray, segment: np.ndarray, n_segments: int) -> np.ndarray:
    """``log sum exp`` of ``values`` (N,) per segment id in ``segment`` (N,); -inf for an empty segment."""
    values = np.asarray(values, dtype=float)
    segment = np.asarray(segment, dtype=np.int64)
    top = np.full(n_segments, -np.inf)
    np.maximum.at(top, segment, values)
    safe = np.where(np.isfinite(top), top, 0.0)
    total = np.bincount(segment, weights=np.exp(values - safe[segment]), minlength=n_segments)
    with np.errstate(divide="ignore"):
        return safe + np.log(total)


def interaction_groups(node_of_row: np.ndarray, pair_rows: np.ndarray, pair_meas: np.ndarray,
                       n_nodes: int, *, links: np.ndarray | None = None) -> np.ndarray:
    """Groups of nodes (labels, birth terms) that must be updated together at a scan.

    Two nodes interact when both gate one detection of the scan: only then does the joint
    update not factor into theirs. The groups are the connected components of that graph.
    (Linking every pair of nodes whose gate discs overlap, birth terms and other clusters'
    labels included, made clusters of 160 of 200 targets through chains of neighbours and
    birth sites, and worse estimates: 200 targets, cardinality error 6.0 against 1.9. The
    filter passes only overlaps within a cluster as ``links``.)

    Parameters
    ----------
    node_of_row : ndarray of int, shape (R,)
        The node (label or birth term) each row (a label's component, or a birth term)
        belongs to, in ``0 .. n_nodes - 1``.
    pair_rows, pair_meas : ndarray of int, shape (P,)
        The gated (row, detection) pairs of the scan.
    n_nodes : int
    links : ndarray of int, shape (L, 2), optional
        Further pairs of nodes that belong together.

    Returns
    -------
    ndarray of int, shape (n_nodes,)
        Group of each node, numbered ``0 .. G - 1``.
    """
    node_of_row = np.asarray(node_of_row, dtype=np.int64)
    links = np.zeros((0, 2), dtype=np.int64) if links is None else np.asarray(links, dtype=np.int64).reshape(-1, 2)
    pair_rows = np.asarray(pair_rows, dtype=np.int64)
    pair_meas = np.asarray(pair_meas, dtype=np.int64)
    if pair_rows.shape[0] == 0 and links.shape[0] == 0:
        return np.arange(n_nodes, dtype=np.int64)
    # Every node gating a detection is linked to the first node gating it.
    order = np.lexsort((pair_rows, pair_meas))
    meas = pair_meas[order]
    nodes = node_of_row[pair_rows[order]]
    starts = np.flatnonzero(np.r_[True, meas[1:] != meas[:-1]]) if meas.shape[0] else np.zeros(0, dtype=np.int64)
    first = np.repeat(nodes[starts], np.diff(np.r_[starts, meas.shape[0]]))
    a = np.concatenate([first, links[:, 0]])
    b = np.concatenate([nodes, links[:, 1]])
    graph = coo_matrix((np.ones(a.shape[0], dtype=np.int8), (a, b)), shape=(n_nodes, n_nodes))
    _, group = connected_components(graph, directed=False)
    return group.astype(np.int64)


def marginalise(log_w: np.ndarray, hyp_cluster: np.ndarray, hyp_ptr: np.ndarray, hyp_idx: np.ndarray,
                comp_part: np.ndarray, part_cluster: np.ndarray):
    """Marginals of clustered GLMBs on parts of their labels.

    Parameters
    ----------
    log_w : ndarray of shape (H,)
        Hypothesis log-weights, normalised per cluster.
    hyp_cluster : ndarray of int, shape (H,)
        Cluster of each hypothesis.
    hyp_ptr, hyp_idx : ndarray of int
        Compressed rows: hypothesis ``h`` holds components ``hyp_idx[hyp_ptr[h]:hyp_ptr[h+1]]``
        (increasing).
    comp_part : ndarray of int, shape (C,)
        The part each component belongs to (all components of a label in one part, all
        parts of a component's label in its hypothesis's cluster).
    part_cluster : ndarray of int, shape (F,)
        The cluster each part divides; non-decreasing (a cluster's parts are consecutive).
        Every cluster with hypotheses must have at least one part.

    Returns
    -------
    m_part : ndarray of int, shape (H',)
        The part of each marginal hypothesis, non-decreasing.
    m_log_w : ndarray of shape (H',)
        Its log-weight, normalised per part (each part's marginal is a GLMB).
    m_ptr, m_idx : ndarray of int
        Its components (indices into the same component table), compressed rows, increasing.
    """
    log_w = np.asarray(log_w, dtype=float)
    hyp_cluster = np.asarray(hyp_cluster, dtype=np.int64)
    comp_part = np.asarray(comp_part, dtype=np.int64)
    part_cluster = np.asarray(part_cluster, dtype=np.int64)
    n_hyp = log_w.shape[0]
    n_clusters = int(hyp_cluster.max()) + 1 if n_hyp else 0
    parts_per_cluster = np.bincount(part_cluster, minlength=n_clusters)
    first_part = np.zeros(n_clusters + 1, dtype=np.int64)
    np.cumsum(parts_per_cluster, out=first_part[1:])
    # One projection per (hypothesis, part of its cluster).
    per_hyp = parts_per_cluster[hyp_cluster]
    proj_ptr = np.zeros(n_hyp + 1, dtype=np.int64)
    np.cumsum(per_hyp, out=proj_ptr[1:])
    n_proj = int(proj_ptr[-1])
    proj_hyp = np.repeat(np.arange(n_hyp), per_hyp)
    proj_part = first_part[hyp_cluster[proj_hyp]] + (np.arange(n_proj) - proj_ptr[proj_hyp])
    sizes = np.diff(hyp_ptr)
    entry_hyp = np.repeat(np.arange(n_hyp), sizes)
    entry_part = comp_part[hyp_idx]
    entry_proj = proj_ptr[entry_hyp] + entry_part - first_part[hyp_cluster[entry_hyp]]
    order = np.argsort(entry_proj, kind="stable")          # keeps each run's components increasing
    e_proj = entry_proj[order]
    e_comp = hyp_idx[order]
    counts = np.bincount(e_proj, minlength=n_proj)
    ptr = np.zeros(n_proj + 1, dtype=np.int64)
    np.cumsum(counts, out=ptr[1:])
    width = int(counts.max()) if n_proj else 0
    keys = np.full((n_proj, width + 1), _SENTINEL, dtype=np.int64)
    keys[:, 0] = proj_part
    keys[e_proj, 1 + np.arange(e_comp.shape[0]) - ptr[e_proj]] = e_comp
    group, first = group_rows(keys)
    n_groups = first.shape[0]
    m_log_w = segment_logsumexp(log_w[proj_hyp], group, n_groups)
    m_part = proj_part[first]
    order = np.argsort(m_part, kind="stable")
    m_part, m_log_w = m_part[order], m_log_w[order]
    first = first[order]
    m_counts = counts[first]
    m_ptr = np.zeros(n_groups + 1, dtype=np.int64)
    np.cumsum(m_counts, out=m_ptr[1:])
    take = np.repeat(ptr[first], m_counts) + (np.arange(int(m_ptr[-1])) - np.repeat(m_ptr[:-1], m_counts))
    return m_part, m_log_w, m_ptr, e_comp[take]


def product(factors, *, cap: int):
    """The GLMB of the union of independent label sets: every combination of hypotheses.

    Parameters
    ----------
    factors : sequence of (log_w, ptr, idx)
        Per factor, its hypotheses' log-weights (ndarray of shape (H_i,), normalised) and
        components in compressed rows (``ptr`` of shape (H_i + 1,), ``idx``).
    cap : int
        At most this many combinations are kept (the heaviest), >= 1.

    Returns
    -------
    log_w : ndarray of shape (H,)
        Normalised log-weights, heaviest first.
    ptr, idx : ndarray of int
        Each combination's components in compressed rows, increasing.
    """
    if cap < 1:
        raise ValueError(f"cap must be >= 1, got {cap!r}")
    log_w = np.zeros(1)
    ptr = np.zeros(2, dtype=np.int64)
    idx = np.zeros(0, dtype=np.int64)
    for f_log_w, f_ptr, f_idx in factors:
        f_log_w = np.asarray(f_log_w, dtype=float)
        f_ptr = np.asarray(f_ptr, dtype=np.int64)
        f_idx = np.asarray(f_idx, dtype=np.int64)
        # Both lists heaviest first: the heaviest ``cap`` sums are among the pairs of ranks
        # (i, j) with (i + 1)(j + 1) <= cap (a pair beyond is outweighed by all of those
        # with both ranks at most its own), some cap log cap of the H_a H_b.
        order_b = np.argsort(-f_log_w, kind="stable")
        n_a, n_b = log_w.shape[0], f_log_w.shape[0]
        reach = np.minimum(n_b, cap // (np.arange(n_a) + 1))
        a = np.repeat(np.arange(n_a), reach)
        b = order_b[np.arange(int(reach.sum())) - np.repeat(np.cumsum(reach) - reach, reach)]
        flat = log_w[a] + f_log_w[b]
        keep = np.argpartition(-flat, cap - 1)[:cap] if flat.shape[0] > cap else np.arange(flat.shape[0])
        keep = keep[np.argsort(-flat[keep], kind="stable")]
        a, b = a[keep], b[keep]
        size_a, size_b = np.diff(ptr)[a], np.diff(f_ptr)[b]
        new_ptr = np.zeros(keep.shape[0] + 1, dtype=np.int64)
        np.cumsum(size_a + size_b, out=new_ptr[1:])
        run = np.concatenate([np.repeat(np.arange(keep.shape[0]), size_a), np.repeat(np.arange(keep.shape[0]), size_b)])
        values = np.concatenate([concatenated_runs(idx, ptr, a, size_a), concatenated_runs(f_idx, f_ptr, b, size_b)])
        order = np.lexsort((values, run))
        log_w, ptr, idx = flat[keep], new_ptr, values[order]
        top = float(np.max(log_w))
        log_w = log_w - (top + np.log(np.sum(np.exp(log_w - top))))
    return log_w, ptr, idx


def concatenated_runs(idx: np.ndarray, ptr: np.ndarray, which: np.ndarray, sizes: np.ndarray) -> np.ndarray:
    """The compressed rows ``which`` of ``(ptr, idx)`` one after another (``sizes`` their lengths)."""
    out_ptr = np.cumsum(sizes) - sizes
    return idx[np.repeat(ptr[which], sizes) + (np.arange(int(sizes.sum())) - np.repeat(out_ptr, sizes))]
