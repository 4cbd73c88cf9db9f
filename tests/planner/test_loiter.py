"""Loiter circles: clear of the cells where possible, reported where not, and never two
aircraft on one circle at one altitude."""

import math

import numpy as np
import pytest

from planner.grid import OccupancyGrid
from planner.loiter import circles_separated, plan_loiter

R = 80.0


def open_map(blocked_box=None):
    b = np.zeros((60, 60), dtype=bool)      # 25 m cells, 1500 m square
    if blocked_box is not None:
        r0, r1, c0, c1 = blocked_box
        b[r0:r1, c0:c1] = True
    return OccupancyGrid.from_array(b, cell_m=25.0)


def circle_points(plan, n=720):
    a = np.linspace(0, 2 * math.pi, n, endpoint=False)
    return np.column_stack([plan.centre[0] + plan.radius_m * np.sin(a), plan.centre[1] + plan.radius_m * np.cos(a)])


def over_blocked(grid, pts):
    g = grid.geometry
    rc = np.floor((pts[:, ::-1] - [g.ymin, g.xmin]) / g.cell_m).astype(int)
    return grid.blocked[rc[:, 0], rc[:, 1]]


def test_open_space_circles_the_target_at_the_smallest_radius():
    p = plan_loiter(open_map(), (750.0, 750.0), min_radius_m=R)
    assert p.clear and p.radius_m == R and np.allclose(p.centre, [750.0, 750.0])


def test_a_block_beside_the_target_moves_the_circle_away_from_it():
    # Block from x = 800 m eastward: the target at x = 750 is 50 m from it, inside R.
    grid = open_map((0, 60, 32, 60))
    target = np.array([750.0, 750.0])
    p = plan_loiter(grid, target, min_radius_m=R)
    assert p.clear
    assert p.centre[0] < target[0]                        # moved west, away from the block
    assert np.hypot(*(p.centre - target)) < p.radius_m     # the target is still inside the circle
    assert not over_blocked(grid, circle_points(p)).any()  # checked independently


def test_a_target_deep_inside_a_block_is_reported_not_hidden():
    grid = open_map((10, 50, 10, 50))                       # a 1 km block, target in its middle
    p = plan_loiter(grid, (750.0, 750.0), min_radius_m=R)
    assert not p.clear and p.blocked_fraction == pytest.approx(1.0)
    assert "100 % of it over blocked cells" in p.summary()


def test_two_aircraft_on_one_target_at_one_altitude_get_separated_circles():
    grid = open_map()
    first = plan_loiter(grid, (750.0, 750.0), min_radius_m=R)
    taken = [(first.centre, first.radius_m, first.direction)]
    second = plan_loiter(grid, (750.0, 750.0), min_radius_m=R, taken=taken, separation_m=50.0)
    assert second.clear
    assert circles_separated(first.centre, first.radius_m, 1, second.centre, second.radius_m, 1, 50.0)
    # The two tracks never come closer than the separation (concentric: radius gap).
    d = np.min(np.hypot(*(circle_points(first)[:, None, :] - circle_points(second)[None, :, :]).T))
    assert d >= 50.0 - 1e-6


def test_circles_separated_closed_forms():
    assert circles_separated((0, 0), 80, 1, (300, 0), 80, -1, 50)        # 300 >= 80 + 80 + 50
    assert not circles_separated((0, 0), 80, 1, (200, 0), 80, 1, 50)     # 200 < 210
    assert circles_separated((0, 0), 80, 1, (0, 0), 130, 1, 50)          # concentric, 50 apart
    assert circles_separated((0, 0), 80, 1, (0, 0), 130, -1, 50)         # any phase: gap 50
    assert not circles_separated((0, 0), 80, 1, (0, 0), 100, 1, 50)      # too close a gap


def test_the_centre_stays_within_max_offset():
    grid = open_map((0, 60, 32, 60))
    target = np.array([750.0, 750.0])
    p = plan_loiter(grid, target, min_radius_m=R, max_offset_m=20.0)
    assert np.hypot(*(p.centre - target)) <= 20.0 + 1e-9


def _all_candidates_brute_force(grid, target, *, min_radius_m, taken, separation_m):
    """plan_loiter's search written plainly, every candidate tested against every circle."""
    from planner.loiter import N_DIRECTIONS, OFFSET_STEPS, RADIUS_STEPS, _blocked_fraction

    radii = [min_radius_m * s for s in RADIUS_STEPS]
    radii += [r + separation_m for c, r, d in taken if math.hypot(c[0] - target[0], c[1] - target[1]) < 1e-6]
    best = None
    for offset in OFFSET_STEPS:
        for m in range(1 if offset == 0.0 else N_DIRECTIONS):
            ang = 2 * math.pi * m / (1 if offset == 0.0 else N_DIRECTIONS)
            for radius in sorted(radii):
                centre = target + offset * radius * np.array([math.sin(ang), math.cos(ang)])
                sep = all(circles_separated(centre, radius, 1, c, r, d, separation_m) for c, r, d in taken)
                key = (not sep, _blocked_fraction(grid, centre, radius), offset, radius)
                if best is None or key < best[0]:
                    best = (key, centre, radius, sep)
                if sep and key[1] == 0.0 and offset == 0.0:
                    return best[1:]
    return best[1:]


def test_a_swarm_of_taken_circles_gives_the_loiter_of_the_plain_search():
    # Many circles already taken around the target, some just inside and some just outside
    # the distance at which they can touch a candidate (plan_loiter tests only those near the
    # target): the same circle as testing every candidate against every taken circle.
    rng = np.random.default_rng(11)
    grid = open_map((20, 28, 34, 40))                  # a block beside the target: offsets tried too
    target = np.array([750.0, 750.0])
    for _ in range(60):                                  # bounded
        n = int(rng.integers(1, 40))
        # Most between 250 and 500 m, where a wide circle reaches a candidate circle from
        # beyond the candidates' own reach; a few concentric with the target.
        dist = rng.uniform(250.0, 500.0, n)
        dist[rng.random(n) < 0.1] = 0.0
        ang = rng.uniform(0.0, 2 * math.pi, n)
        taken = [(target + d * np.array([math.sin(a), math.cos(a)]), float(rng.uniform(100.0, 300.0)), 1)
                 for d, a in zip(dist, ang)]
        plan = plan_loiter(grid, target, min_radius_m=80.0, taken=taken, separation_m=50.0)
        centre, radius, sep = _all_candidates_brute_force(grid, target, min_radius_m=80.0, taken=taken,
                                                         separation_m=50.0)
        np.testing.assert_array_equal(plan.centre, centre)
        assert plan.radius_m == radius and plan.separated is sep
