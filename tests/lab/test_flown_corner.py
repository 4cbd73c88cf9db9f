"""Flown tracks at a hand-made corner: the simulated aircraft, not the plan, against the cells.

An L-shaped street 150 m wide (two turn radii at 25 m/s and 45 degrees of bank): east
along y = 50..200, then north along x = 750..900. The paper's grid path puts its corner
waypoint on the inside corner of the block; flown by L1, which starts its turn 90 m
early, it cuts into the block (pursuit, which turns late and swings wide, gets through
this street). The planner's flyability check flags the corner before flight, and the
forward path it sends instead is flown clear with either guidance.
"""

import math

import numpy as np
import pytest

from planner.flyable import check_flyable
from planner.grid import build_occupancy
from planner.mission import PlannerConfig
from planner.stat import StatPlanner
from vehicle_sim.scenario import parse_sim_scenario
from vehicle_sim.world import World

START, GOAL = (100.0, 125.0), (825.0, 875.0)


def corner_scenario(guidance: str) -> dict:
    return {
        "area": {"origin": {"lat": 33.2, "lon": -87.5}, "bounds_m": [0.0, 0.0, 1000.0, 1000.0], "cell_m": 25.0},
        "obstacles": {"rects_m": [[0.0, 0.0, 1000.0, 50.0], [0.0, 200.0, 750.0, 1000.0], [900.0, 50.0, 1000.0, 1000.0],
                                  [0.0, 50.0, 50.0, 200.0], [750.0, 950.0, 900.0, 1000.0]]},
        "agents": [{"x": START[0], "y": START[1], "heading_deg": 90.0}],
        "targets": [{"x": GOAL[0], "y": GOAL[1]}],
        "sensor": {"clutter_rate": 0.0},
        "sim": {"guidance": guidance},
    }


def fly(guidance: str, waypoints: np.ndarray, seconds: float = 80.0) -> np.ndarray:
    world = World(parse_sim_scenario(corner_scenario(guidance)), seed=1)
    world.set_mission(0, waypoints[1:])
    track = []
    for k in range(int(seconds * 10)):       # bounded: 10 samples per simulated second
        world.run_until((k + 1) * 0.1)
        track.append(world.fleet.xy[0].copy())
    return np.array(track)


def entered(grid, track, goal_free_m=150.0):
    """Track samples inside blocked cells in transit: farther than the safety record's
    on-station radius (150 m) from the target, since the 80 m loiter over a target in a
    150 m street touches the walls (an on-station entry, reported apart)."""
    far = np.hypot(*(track - np.array(GOAL)).T) > goal_free_m
    rc = grid.geometry.world_to_cell(track[far])
    return int(np.sum(grid.blocked[rc[:, 0], rc[:, 1]]))


def plans():
    sc = parse_sim_scenario(corner_scenario("l1"))
    grid = build_occupancy(sc.mission)
    kw = dict(headings=np.array([math.pi / 2]), turn_radius_m=np.array([sc.mission.agents[0].turn_radius_m]))
    out = {}
    for model in ("grid", "flyable"):
        planner = StatPlanner(grid, PlannerConfig(path_model=model), workers=1)
        (plan,) = planner.plan(np.array([START]), np.array([GOAL]), **kw).assignments
        out[model] = plan
    return grid, out


def test_the_check_flags_the_grid_corner_and_the_forward_path_passes():
    grid, p = plans()
    assert p["grid"].flyable is False and p["grid"].source == "grid"
    assert p["flyable"].flyable is True and p["flyable"].source == "forward"
    r = p["flyable"].flyability.turn_radius_m
    assert check_flyable(grid, p["flyable"].waypoints, turn_radius_m=r, start_heading=math.pi / 2,
                         goal_free_m=50.0).flyable


def test_grid_corner_is_cut_into_the_block_by_l1():
    grid, p = plans()
    assert entered(grid, fly("l1", p["grid"].waypoints)) > 0


@pytest.mark.parametrize("guidance", ["pursuit", "l1"])
def test_forward_path_is_flown_clear(guidance):
    grid, p = plans()
    track = fly(guidance, p["flyable"].waypoints)
    assert entered(grid, track) == 0
    # It got there: the aircraft ends circling within a loiter radius of the goal.
    assert np.hypot(*(track[-1] - np.array(GOAL))) < 150.0
