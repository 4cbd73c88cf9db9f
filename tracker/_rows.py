"""Grouping of equal integer rows, compiled with numba; private to :mod:`tracker.glmb`.

``numpy.unique(..., axis=0)`` sorts the rows lexicographically, which was the largest single
cost of a GLMB scan. Here rows are grouped with an open-addressing hash table (FNV-1a on the
row's integers); a hash match is confirmed by comparing the rows, so the grouping is exact.
"""

from __future__ import annotations

import numba as nb
import numpy as np

__all__ = ["group_rows"]

_FNV_OFFSET = np.uint64(14695981039346656037)
_FNV_PRIME = np.uint64(1099511628211)


@nb.njit(cache=True, nogil=True)
def _group_rows_kernel(keys, offset, prime):
    n_rows, width = keys.shape
    cap = 1
    while cap < 2 * n_rows:
        cap *= 2
    mask = np.uint64(cap - 1)
    table = np.full(cap, -1, np.int64)  # representative row of each occupied slot
    group_of_slot = np.empty(cap, np.int64)
    group = np.empty(n_rows, np.int64)
    first = np.empty(n_rows, np.int64)
    n_groups = 0
    for s in range(n_rows):
        h = offset
        for w in range(width):
            h = (h ^ np.uint64(keys[s, w])) * prime
        slot = np.int64(h & mask)
        while True:
            r = table[slot]
            if r == -1:
                table[slot] = s
                group_of_slot[slot] = n_groups
                group[s] = n_groups
                first[n_groups] = s
                n_groups += 1
                break
            same = True
            for w in range(width):
                if keys[r, w] != keys[s, w]:
                    same = False
                    break
            if same:
                group[s] = group_of_slot[slot]
                break
            slot = (slot + 1) & (cap - 1)
    return group, first[:n_groups]


def group_rows(keys: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Group equal rows of a non-negative integer matrix.

    Parameters
    ----------
    keys : ndarray of int64, shape (S, W)

    Returns
    -------
    group : ndarray of int, shape (S,)
        Group of each row, numbered in order of first appearance.
    first : ndarray of int, shape (G,)
        The first row of each group.
    """
    keys = np.ascontiguousarray(keys, dtype=np.int64)
    if keys.shape[0] == 0:
        return np.zeros(0, dtype=np.int64), np.zeros(0, dtype=np.int64)
    return _group_rows_kernel(keys, _FNV_OFFSET, _FNV_PRIME)
