"""A* on hand-computed grids."""

import math

import numpy as np
import pytest

from planner.astar import astar
from planner.grid import OccupancyGrid

S2 = math.sqrt(2.0)


def grid(rows, cell_m=1.0):
    """Grid from strings, row 0 first (the southern row); '#' blocked."""
    return OccupancyGrid.from_array(np.array([[ch == "#" for ch in r] for r in rows]), cell_m=cell_m)


def test_open_grid_diagonal():
    p = astar(grid(["....."] * 5), (0, 0), (4, 4))
    assert (p.n_straight, p.n_diagonal) == (0, 4)
    assert p.length_m == pytest.approx(4 * S2)
    np.testing.assert_array_equal(p.cells, [[i, i] for i in range(5)])


def test_knight_move_and_cell_size():
    p = astar(grid(["....."] * 3, cell_m=50.0), (0, 0), (1, 4))
    assert (p.n_straight, p.n_diagonal) == (3, 1)
    assert p.length_m == pytest.approx(50.0 * (3 + S2))


def test_no_corner_cutting():
    # From (0,0) to (1,1) the diagonal passes between (0,1) and (1,0); one is blocked.
    g = grid([".#",
              ".."])
    p = astar(g, (0, 0), (1, 1))
    assert (p.n_straight, p.n_diagonal) == (2, 0)
    np.testing.assert_array_equal(p.cells, [[0, 0], [1, 0], [1, 1]])


def test_wall_with_gap_detour():
    g = grid(["..#..",
              "..#..",
              ".....",
              "..#..",
              "..#.."])
    p = astar(g, (0, 0), (0, 4))
    # The only way through column 2 is the gap (2, 2), entered and left by straight moves:
    # diagonals into it would cut the corners of (1, 2) or (3, 2). Reaching (2, 1) from
    # (0, 0) takes one diagonal and one straight move; so does (2, 3) -> (0, 4).
    assert (p.n_straight, p.n_diagonal) == (4, 2)
    assert p.length_m == pytest.approx(4 + 2 * S2)
    assert [2, 2] in p.cells.tolist()


def test_goal_on_obstacle_is_reachable_but_never_crossed():
    g = grid(["...#.",
              "....."])
    p = astar(g, (0, 0), (0, 3))
    assert p.reachable and tuple(p.cells[-1]) == (0, 3)
    assert (p.n_straight, p.n_diagonal) == (3, 0)
    # Beyond the blocked cell, the path must go around it, not through.
    p2 = astar(g, (0, 0), (0, 4))
    assert not any(tuple(c) == (0, 3) for c in p2.cells)
    # Around it along row 1; the corner rule forbids every diagonal that touches (0, 3):
    # (0,0)-(0,1), (0,1)/(1,2) diagonal, (1,3), (1,4), then up: 4 straight + 1 diagonal.
    assert (p2.n_straight, p2.n_diagonal) == (4, 1)


def test_unreachable_is_infinite():
    g = grid(["..#..",
              "..#..",
              "..#.."])
    p = astar(g, (0, 0), (2, 4))
    assert not p.reachable and p.length_m == math.inf and p.cells.shape == (0, 2)


def test_blocked_start_is_left():
    g = grid(["#..",
              "..."])
    p = astar(g, (0, 0), (0, 2))
    assert (p.n_straight, p.n_diagonal) == (2, 0)


def test_start_equals_goal():
    p = astar(grid(["..."]), (0, 1), (0, 1))
    assert p.length_m == 0.0 and len(p.cells) == 1


def test_out_of_grid_is_an_error():
    with pytest.raises(ValueError, match="outside"):
        astar(grid(["..."]), (0, 0), (3, 0))
