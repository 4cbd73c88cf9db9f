"""Obstacles as fence rectangles: an exact, disjoint cover of the blocked cells, largest first,
cut to a fence's capacity from the smallest end."""

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from hypothesis.extra.numpy import arrays

from planner.fence import CellBlock, obstacle_blocks, plan_fence
from planner.frames import GridGeometry
from planner.grid import OccupancyGrid


def _grid(blocked, cell=50.0):
    blocked = np.asarray(blocked, dtype=bool)
    return OccupancyGrid(GridGeometry(0.0, 0.0, cell, *blocked.shape), blocked)


def _cover(blocks, shape):
    count = np.zeros(shape, dtype=int)
    for b in blocks:
        count[b.row0:b.row1 + 1, b.col0:b.col1 + 1] += 1
    return count


def test_a_building_is_one_rectangle_and_an_l_shape_two():
    b = np.zeros((8, 10), dtype=bool)
    b[1:4, 2:7] = True            # a 3 x 5 building
    b[5:8, 6] = True              # an L: a column of 3 ...
    b[7, 7:9] = True              # ... and a foot of 2
    blocks = obstacle_blocks(_grid(b))
    assert blocks[0] == CellBlock(1, 2, 3, 6)            # largest first
    assert len(blocks) == 3 and sorted(x.n_cells for x in blocks) == [2, 3, 15]
    assert np.array_equal(_cover(blocks, b.shape), b.astype(int))


def test_walls_along_either_axis_are_one_rectangle_each():
    b = np.zeros((6, 7), dtype=bool)
    b[1:5, [1, 3, 5]] = True
    assert len(obstacle_blocks(_grid(b))) == 3
    assert len(obstacle_blocks(_grid(b.T))) == 3


@settings(max_examples=150, deadline=None)
@given(arrays(bool, st.tuples(st.integers(1, 14), st.integers(1, 14))))
def test_blocks_cover_every_blocked_cell_exactly_once(blocked):
    blocks = obstacle_blocks(_grid(blocked))
    assert np.array_equal(_cover(blocks, blocked.shape), blocked.astype(int))
    sizes = [x.n_cells for x in blocks]
    assert sizes == sorted(sizes, reverse=True)
    assert len(blocks) <= int(blocked.sum())


def test_the_fence_keeps_the_largest_blocks_that_fit():
    b = np.zeros((10, 10), dtype=bool)
    b[0:4, 0:4] = True      # 16 cells
    b[6:9, 6:9] = True      # 9
    b[0, 8] = True          # 1
    g = _grid(b, cell=20.0)
    full = plan_fence(g)
    assert full.n_vertices == 4 + 3 * 4 and full.left_out == ()
    np.testing.assert_array_equal(full.inclusion, [[0, 0], [200, 0], [200, 200], [0, 200]])
    np.testing.assert_array_equal(full.exclusions[0], [[0, 0], [80, 0], [80, 80], [0, 80]])
    cut = plan_fence(g, max_vertices=4 + 2 * 4 + 3)
    assert [x.n_cells for x in cut.kept] == [16, 9] and [x.n_cells for x in cut.left_out] == [1]
    assert cut.cells_left_out == 1 and "left out: 1 rectangles (1 cells" in cut.summary()
    assert plan_fence(g, max_vertices=4).exclusions == ()
    with pytest.raises(ValueError, match="at least"):
        plan_fence(g, max_vertices=3)


def test_block_corners_are_the_cells_edges():
    geo = GridGeometry(100.0, -50.0, 25.0, 4, 6)
    np.testing.assert_array_equal(geo.block_corners(1, 2, 2, 4), [[150, -25], [225, -25], [225, 25], [150, 25]])
    with pytest.raises(ValueError):
        geo.block_corners(0, 0, 4, 0)
