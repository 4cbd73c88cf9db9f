"""Occupancy grid construction."""

import numpy as np
import pytest

from planner.geodesy import LocalFrame
from planner.grid import build_occupancy, random_obstacles
from planner.mission import AgentSpec, Area, Mission, Obstacles, TargetSpec


def _mission(**obs):
    area = Area(LocalFrame(33.0, -87.0), (0.0, 0.0, 500.0, 300.0), 50.0)  # 6 rows x 10 cols
    return Mission(area, Obstacles(**obs), (AgentSpec(x=25.0, y=25.0),), (TargetSpec(x=475.0, y=275.0),))


def test_random_density_is_seeded_and_calibrated():
    a = random_obstacles((200, 200), 0.25, np.random.default_rng(3))
    b = random_obstacles((200, 200), 0.25, np.random.default_rng(3))
    np.testing.assert_array_equal(a, b)
    # 40,000 Bernoulli(0.25) cells: std of the mean is 0.0022; 5 sigma bound.
    assert abs(a.mean() - 0.25) < 0.011


def test_rectangles_block_every_overlapping_cell():
    g = build_occupancy(_mission(rects_m=((60.0, 40.0, 140.0, 100.0),)))
    expected = np.zeros((6, 10), dtype=bool)
    expected[0:2, 1:3] = True  # rows y in [0,100), cols x in [50,150)
    np.testing.assert_array_equal(g.blocked, expected)


def test_rectangle_edges_on_cell_boundaries_do_not_spill():
    g = build_occupancy(_mission(rects_m=((50.0, 50.0, 100.0, 100.0),)))
    assert g.blocked.sum() == 1 and g.blocked[1, 1]


def test_explicit_cells_and_free_agent_start():
    g = build_occupancy(_mission(cells=((0, 0), (5, 9), (2, 3))))
    assert not g.blocked[0, 0]          # the agent starts there: kept free
    assert g.blocked[5, 9]              # the target's cell is not cleared (targets overfly obstacles)
    assert g.blocked[2, 3]
    assert g.blocked.sum() == 2


def test_same_scenario_same_map():
    m = _mission(random_density=0.3, seed=9)
    np.testing.assert_array_equal(build_occupancy(m).blocked, build_occupancy(m).blocked)
    assert not np.array_equal(build_occupancy(m).blocked, build_occupancy(_mission(random_density=0.3, seed=10)).blocked)


def test_grid_is_read_only_and_does_not_freeze_the_callers_array():
    from planner.grid import OccupancyGrid

    arr = np.zeros((3, 3), dtype=bool)
    g = OccupancyGrid.from_array(arr)
    arr[0, 0] = True  # the caller's array stays writable and the grid keeps its copy
    assert not g.blocked[0, 0]
    with pytest.raises(ValueError):
        g.blocked[1, 1] = True
