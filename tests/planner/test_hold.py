"""planner/hold.py: the point short of a target on a path, and a hold loiter clear of cells."""

import math

import numpy as np
import pytest

from planner.grid import OccupancyGrid
from planner.hold import HOLD_STEPS, hold_point, point_short_of

PATH = np.array([[0.0, 0.0], [300.0, 0.0], [300.0, 400.0]])   # 700 m: 300 east, then 400 north


@pytest.mark.parametrize("short,expected", [
    (0.0, (300.0, 400.0)),
    (100.0, (300.0, 300.0)),
    (400.0, (300.0, 0.0)),         # the corner
    (550.0, (150.0, 0.0)),
    (700.0, (0.0, 0.0)),
    (800.0, (-100.0, 0.0)),        # beyond the start, back along the first leg
])
def test_point_short_of(short, expected):
    np.testing.assert_allclose(point_short_of(PATH, short), expected, atol=1e-9)


def test_point_short_of_degenerate_paths():
    np.testing.assert_allclose(point_short_of([[5.0, 6.0]], 100.0), [5.0, 6.0])
    np.testing.assert_allclose(point_short_of([[0.0, 0.0], [0.0, 0.0], [0.0, 100.0]], 150.0), [0.0, -50.0])
    with pytest.raises(ValueError):
        point_short_of(PATH, -1.0)


def _grid(blocked_rc=()):
    mask = np.zeros((40, 40), dtype=bool)
    for r, c in blocked_rc:
        mask[r, c] = True
    return OccupancyGrid.from_array(mask, cell_m=50.0)


def _circle_clear(grid, centre, radius):
    a = np.linspace(0.0, 2.0 * math.pi, 720, endpoint=False)
    pts = np.column_stack([centre[0] + radius * np.sin(a), centre[1] + radius * np.cos(a)])
    return not grid.is_blocked(grid.geometry.world_to_cell(pts)).any()


def test_open_space_holds_on_the_path_at_the_distance():
    grid = _grid()
    path = np.array([[100.0, 1000.0], [1900.0, 1000.0]])
    point, loiter = hold_point(grid, path, short_m=400.0, radius_m=80.0, step_m=50.0, bounds=(0, 0, 2000, 2000))
    np.testing.assert_allclose(point, [1500.0, 1000.0])
    assert loiter.clear and loiter.radius_m == 80.0


def test_a_block_at_the_distance_moves_the_hold_back_clear_of_it():
    # Cells x 1400-1600 (cols 28-31), y 900-1100 (rows 18-21) around where the hold would be.
    grid = _grid([(r, c) for r in range(18, 22) for c in range(28, 32)])
    path = np.array([[100.0, 1000.0], [1300.0, 1000.0], [1300.0, 1250.0], [1700.0, 1250.0], [1900.0, 1000.0]])
    point, loiter = hold_point(grid, path, short_m=400.0, radius_m=80.0, step_m=50.0, bounds=(0, 0, 2000, 2000))
    assert loiter.clear and _circle_clear(grid, loiter.centre, loiter.radius_m)
    np.testing.assert_allclose(point, loiter.centre)
    assert not grid.is_blocked(grid.geometry.world_to_cell(point))


def test_no_clear_hold_is_the_least_blocked_and_says_so():
    grid = _grid([(r, c) for r in range(40) for c in range(40) if (r + c) % 3 == 0])
    path = np.array([[100.0, 1000.0], [1900.0, 1000.0]])
    point, loiter = hold_point(grid, path, short_m=400.0, radius_m=80.0, step_m=50.0, bounds=(0, 0, 2000, 2000))
    assert not loiter.clear and loiter.blocked_fraction > 0
    # Within the points tried: at most HOLD_STEPS - 1 steps back, and the circle's centre offset.
    assert 1900.0 - 400.0 - (HOLD_STEPS - 1) * 50.0 - 0.6 * 160.0 <= point[0] <= 1500.0 + 0.6 * 160.0


def test_a_hold_beyond_the_area_is_brought_inside():
    grid = _grid()
    path = np.array([[100.0, 1000.0], [300.0, 1000.0]])
    point, _ = hold_point(grid, path, short_m=400.0, radius_m=80.0, step_m=50.0, bounds=(0, 0, 2000, 2000))
    assert 0.0 <= point[0] <= 2000.0 and 0.0 <= point[1] <= 2000.0


def test_a_loiter_moved_off_its_point_stays_inside_the_area():
    # Blocked cells east of a hold point at the area's west edge: a circle moved off it would
    # be centred outside the area, which nothing can be planned to.
    grid = _grid([(r, c) for r in range(15, 25) for c in range(2, 4)])
    path = np.array([[1.0, 1000.0], [401.0, 1000.0]])
    point, loiter = hold_point(grid, path, short_m=400.0, radius_m=80.0, step_m=50.0, bounds=(0, 0, 2000, 2000))
    assert 0.0 < point[0] < 2000.0 and 0.0 < point[1] < 2000.0
    np.testing.assert_allclose(point, loiter.centre)


def test_refusals():
    with pytest.raises(ValueError):
        hold_point(_grid(), PATH, short_m=0.0, radius_m=80.0, step_m=50.0, bounds=(0, 0, 2000, 2000))
