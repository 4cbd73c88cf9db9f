"""Flyable paths: the flight-track model against closed forms, the forward search against
independent checks (every sample outside every blocked cell, turns no tighter than the
radius, the start heading kept), and the planner's per-agent report."""

import math

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from planner.cost_field import CostFieldCache
from planner.flyable import check_flyable, fillet_track, forward_path
from planner.grid import OccupancyGrid
from planner.mission import AgentSpec, PlannerConfig, turn_radius_m
from planner.stat import StatPlanner, _heuristic_cells, flyable_length_bound
from planner.waypoints import path_to_waypoints

R = 63.7


def inside_blocked(grid, pts):
    """Independent of the kernels: is each point inside (or on) a blocked closed square?"""
    g = grid.geometry
    u = (pts[:, 0] - g.xmin) / g.cell_m
    v = (pts[:, 1] - g.ymin) / g.cell_m
    hit = np.zeros(len(pts), dtype=bool)
    for r, c in zip(*np.nonzero(grid.blocked)):
        hit |= (u >= c) & (u <= c + 1) & (v >= r) & (v <= r + 1)
    return hit


def l_corridor():
    """A street 150 m wide going east, then north (25 m cells): one 90-degree corner."""
    b = np.ones((40, 40), dtype=bool)
    b[2:8, 2:36] = False
    b[2:38, 30:36] = False
    return OccupancyGrid.from_array(b, cell_m=25.0)


def heuristic(grid, start, goal):
    geo = grid.geometry
    (field,) = CostFieldCache(grid, workers=1).fields_for(geo.world_to_cell(np.array([goal])),
                                                          geo.world_to_cell(np.array([start])))
    return _heuristic_cells(field)


# -- the flight-track model ------------------------------------------------------------------
def test_turn_radius_closed_form():
    # R = u^2 / (g tan(phi)): 25 m/s at 45 degrees is 63.73 m; at 30 degrees sqrt(3) times that.
    assert turn_radius_m(25.0, 45.0) == pytest.approx(625.0 / 9.80665)
    assert turn_radius_m(25.0, 30.0) == pytest.approx(625.0 / 9.80665 * math.sqrt(3.0))
    assert AgentSpec(0.0, 0.0, speed=20.0, bank_limit_deg=45.0).turn_radius_m == pytest.approx(400.0 / 9.80665)
    with pytest.raises(ValueError, match="bank_limit_deg"):
        AgentSpec(0.0, 0.0, bank_limit_deg=85.0)


@pytest.mark.parametrize("turn_deg", [30.0, 90.0, 135.0])
def test_fillet_of_a_corner_matches_the_closed_form(turn_deg):
    # Legs along +x then turned left by turn_deg at the origin; the fillet of radius R is
    # tangent at R tan(d/2) on each leg and passes R (sec(d/2) - 1) from the vertex.
    d = math.radians(turn_deg)
    wps = np.array([[-1000.0, 0.0], [0.0, 0.0], [1000.0 * math.cos(d), 1000.0 * math.sin(d)]])
    pts, leg, tight = fillet_track(wps, turn_radius_m=R, spacing_m=0.5)
    assert tight == ()
    dist_vertex = np.hypot(pts[:, 0], pts[:, 1]).min()
    assert dist_vertex == pytest.approx(R * (1.0 / math.cos(d / 2.0) - 1.0), abs=0.3)
    on_first = pts[(leg == 0)]
    assert on_first[-1, 0] == pytest.approx(-R * math.tan(d / 2.0), abs=0.6)
    # Curvature of the arc samples (three-point circles) is 1/R.
    arc = pts[leg == 1][:20]
    a, b, c = arc[0], arc[10], arc[19]
    area2 = abs((b[0] - a[0]) * (c[1] - a[1]) - (b[1] - a[1]) * (c[0] - a[0]))
    circum = np.linalg.norm(b - a) * np.linalg.norm(c - b) * np.linalg.norm(c - a) / (2.0 * area2)
    assert circum == pytest.approx(R, rel=1e-3)


def test_a_turn_that_does_not_fit_its_legs_is_reported():
    wps = np.array([[0.0, 0.0], [100.0, 0.0], [100.0, 30.0], [0.0, 30.0]])   # two 90-degree turns 30 m apart
    _, _, tight = fillet_track(wps, turn_radius_m=R)
    assert [leg for leg, _ in tight] == [2]
    assert "needs 64 m of leg" in tight[0][1]


def test_the_start_heading_adds_the_initial_turn():
    # Heading north, waypoint due east 500 m: a quarter circle of radius R, then straight.
    wps = np.array([[0.0, 0.0], [500.0, 0.0]])
    pts, _, tight = fillet_track(wps, turn_radius_m=R, start_heading=0.0, spacing_m=1.0)
    assert tight == ()
    # The right turn about (R, 0) passes heading east at (R, R) with the waypoint still to
    # its right, so it peaks at y = R; the straight leg that follows is tangent to the
    # circle, at R from its centre.
    assert pts[:, 1].max() == pytest.approx(R, rel=0.01)
    straight = pts[-5:]
    d = straight[-1] - straight[0]
    rel = np.array([R, 0.0]) - straight[0]
    assert abs(d[0] * rel[1] - d[1] * rel[0]) / np.linalg.norm(d) == pytest.approx(R, rel=0.01)
    # A waypoint inside the turning circle cannot be flown to.
    _, _, tight = fillet_track(np.array([[0.0, 0.0], [R, 5.0]]), turn_radius_m=R, start_heading=0.0)
    assert tight and "inside the 64 m turning circle" in tight[0][1]


# -- the forward search on a hand-made corner ----------------------------------------------
def test_grid_path_cuts_the_corner_the_forward_path_does_not():
    grid = l_corridor()
    start, goal = np.array([85.0, 125.0]), np.array([825.0, 875.0])
    geo = grid.geometry
    path = CostFieldCache(grid, workers=1).path(geo.world_to_cell(start), geo.world_to_cell(goal))
    grid_wps = path_to_waypoints(grid, path.cells, start_xy=start, end_xy=goal)
    today = check_flyable(grid, grid_wps, turn_radius_m=R, start_heading=math.pi / 2, goal_free_m=50.0)
    assert not today.flyable and today.issues[0].cell is not None
    found = forward_path(grid, start, math.pi / 2, goal, turn_radius_m=R, goal_radius_m=50.0,
                         heuristic=heuristic(grid, start, goal))
    assert found is not None
    assert check_flyable(grid, found.waypoints, turn_radius_m=R, start_heading=math.pi / 2, goal_free_m=50.0).flyable
    assert not inside_blocked(grid, found.track).any()
    # The flown model of the new waypoints, checked independently of the kernel.
    pts, _, _ = fillet_track(found.waypoints, turn_radius_m=R, start_heading=math.pi / 2)
    assert not inside_blocked(grid, pts).any()
    # Few waypoints: one turn, so start, one vertex, goal (plus at most a split).
    assert len(found.waypoints) <= 4


def test_forward_path_keeps_the_start_heading_and_turns_no_tighter_than_its_radius():
    grid = l_corridor()
    start, goal = np.array([300.0, 125.0]), np.array([825.0, 875.0])
    # Heading west, away from the goal: the street is 150 m wide, a U-turn needs 2R = 127 m.
    found = forward_path(grid, start, -math.pi / 2, goal, turn_radius_m=R, goal_radius_m=50.0,
                         heuristic=heuristic(grid, start, goal), plan_radius_factor=1.0)
    assert found is not None
    first = found.track[1] - found.track[0]
    # The first chord of an arc leaves at half its turn: spacing / R at most.
    chord = np.hypot(*first)
    assert math.atan2(first[0], first[1]) == pytest.approx(-math.pi / 2, abs=chord / R)
    tr = found.track
    a, b, c = tr[:-2], tr[1:-1], tr[2:]
    cross = np.abs((b[:, 0] - a[:, 0]) * (c[:, 1] - a[:, 1]) - (b[:, 1] - a[:, 1]) * (c[:, 0] - a[:, 0]))
    sides = np.linalg.norm(b - a, axis=1) * np.linalg.norm(c - b, axis=1) * np.linalg.norm(c - a, axis=1)
    curving = cross > 1e-6
    assert np.all(sides[curving] / (2.0 * cross[curving]) >= R * (1 - 1e-3))
    assert not inside_blocked(grid, tr).any()


def test_no_path_when_the_street_is_narrower_than_a_u_turn():
    b = np.ones((10, 60), dtype=bool)
    b[4:7, 1:59] = False          # a dead-straight street 75 m wide, heading the wrong way
    grid = OccupancyGrid.from_array(b, cell_m=25.0)
    start, goal = np.array([1000.0, 137.5]), np.array([100.0, 137.5])
    assert forward_path(grid, start, math.pi / 2, goal, turn_radius_m=R, goal_radius_m=50.0,
                        heuristic=heuristic(grid, start, goal), plan_radius_factor=1.0) is None


# -- property: random maps -------------------------------------------------------------------
@settings(max_examples=25, deadline=None)
@given(seed=st.integers(0, 10_000), density=st.floats(0.02, 0.15), heading=st.floats(-math.pi, math.pi))
def test_every_forward_path_on_a_random_map_is_flown_clear(seed, density, heading):
    rng = np.random.default_rng(seed)
    blocked = rng.random((24, 32)) < density
    blocked[2, 2] = blocked[21, 29] = False
    grid = OccupancyGrid.from_array(blocked, cell_m=40.0)
    geo = grid.geometry
    start, goal = geo.cell_to_world(np.array([2, 2])), geo.cell_to_world(np.array([21, 29]))
    cache = CostFieldCache(grid, workers=1)
    cost = cache.cost_matrix(geo.world_to_cell(start[None]), geo.world_to_cell(goal[None]))[0, 0]
    # With the search's arcs 1.2 R wide, the fillets at R lie at most 0.2 R (sqrt(2) - 1)
    # = 5.3 m nearer each vertex than the searched arcs: a 10 m clearance covers that.
    found = forward_path(grid, start, heading, goal, turn_radius_m=R, goal_radius_m=40.0,
                         heuristic=heuristic(grid, start, goal), plan_radius_factor=1.2, clearance_m=10.0)
    if found is None:
        return
    free = np.hypot(*(found.track - goal).T) > 40.0
    start_cell = np.all(geo.world_to_cell(found.track) == geo.world_to_cell(start), axis=1)
    assert not inside_blocked(grid, found.track[free & ~start_cell]).any()
    pts, _, _ = fillet_track(found.waypoints, turn_radius_m=R, start_heading=heading)
    near_goal = np.hypot(*(pts - goal).T) <= 40.0
    in_start = np.all(geo.world_to_cell(pts) == geo.world_to_cell(start), axis=1)
    assert not inside_blocked(grid, pts[~near_goal & ~in_start]).any()
    # The grid cost bounds the flyable length from below (planner.stat docstring).
    assert found.length_m >= flyable_length_bound(cost, 40.0)
    assert found.length_m >= np.hypot(*(goal - start)) - 40.0


# -- the planner's report ---------------------------------------------------------------------
def test_the_planner_reports_per_agent_flyability():
    grid = l_corridor()
    agents = np.array([[85.0, 125.0], [85.0, 150.0]])
    targets = np.array([[825.0, 875.0], [700.0, 125.0]])
    kw = dict(headings=np.array([math.pi / 2, math.pi / 2]), turn_radius_m=np.array([R, R]))
    flyable = StatPlanner(grid, PlannerConfig(path_model="flyable"), workers=1).plan(agents, targets, **kw)
    paper = StatPlanner(grid, PlannerConfig(path_model="grid"), workers=1).plan(agents, targets, **kw)
    by_target = {a.target: a for a in flyable.assignments}
    assert by_target[0].source == "forward" and by_target[0].flyable
    assert {a.target: a.flyable for a in paper.assignments}[0] is False
    js = paper.to_json()["assignments"]
    corner = next(a for a in js if a["target"] == 0)
    assert corner["flyable"] is False and "enters blocked cell" in corner["not_flyable"]
    # Without headings there is nothing to check: the paper's planner, unchanged.
    plain = StatPlanner(grid, PlannerConfig(path_model="flyable"), workers=1).plan(agents, targets)
    assert all(a.flyable is None and a.source == "grid" for a in plain.assignments)
    assert np.array_equal(plain.cost, flyable.cost)
