"""Exact grouping of equal rows (the hypothesis merge of the GLMB)."""

import numpy as np
from hypothesis import given, settings
from hypothesis import strategies as st
from hypothesis.extra.numpy import arrays

from tracker._rows import group_rows


@settings(max_examples=60, deadline=None)
@given(arrays(np.int64, st.tuples(st.integers(1, 80), st.integers(1, 5)), elements=st.integers(0, 3)))
def test_group_rows_is_the_partition_of_unique(keys):
    group, first = group_rows(keys)
    _, inverse = np.unique(keys, axis=0, return_inverse=True)
    inverse = inverse.reshape(-1)
    # Same partition: rows share a group exactly when they are equal.
    same_ours = group[:, None] == group[None, :]
    same_ref = inverse[:, None] == inverse[None, :]
    np.testing.assert_array_equal(same_ours, same_ref)
    # Groups are numbered by first appearance, and `first` is that row.
    assert np.all(np.diff(first) > 0) and first[0] == 0
    np.testing.assert_array_equal(group[first], np.arange(first.shape[0]))
    np.testing.assert_array_equal(keys[first][group], keys)


def test_group_rows_large_values_and_empty():
    big = np.iinfo(np.int64).max
    keys = np.array([[big, 1], [1, big], [big, 1], [0, 0]])
    group, first = group_rows(keys)
    assert group.tolist() == [0, 1, 0, 2] and first.tolist() == [0, 1, 3]
    g, f = group_rows(np.zeros((0, 3), dtype=np.int64))
    assert g.shape == (0,) and f.shape == (0,)
