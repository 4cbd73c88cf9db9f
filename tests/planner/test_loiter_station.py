"""Loiters joined from outside (ArduPlane's): circles in 150 m streets, chosen on the predicted
entry, flown clear by the simulated aircraft.

ArduPlane flies toward a NAV_LOITER_UNLIM point as a waypoint until three radii from it, then
joins the circle with its loiter law and never passes over the centre; the simulator's L1
guidance does the same (vehicle_sim/guidance.py), and planner/flight_model.py predicts it.
The street map: an east-west street 150 m wide (two turn radii at 25 m/s and 45 degrees of
bank, R = 63.7 m) crossed by a north-south one, buildings elsewhere. The aircraft comes
along the street from the west; the loiter's circle and its entry must keep out of the
buildings, and the circle must pass over the target (within half the acceptance radius).
"""

from __future__ import annotations

import math

import numpy as np
import pytest
from scipy.spatial import cKDTree

from planner.flight_model import fly_l1
from planner.grid import build_occupancy
from planner.loiter import LOITER_MARGINS_M, Approach, plan_station
from vehicle_sim.scenario import parse_sim_scenario
from vehicle_sim.world import World

U, BANK = 25.0, 45.0
START = (100.0, 525.0)
MID_BLOCK, CROSSING = (800.0, 525.0), (1275.0, 525.0)
REACH = 25.0                       # ARRIVE_FRACTION x the 50 m acceptance radius


def street_scenario(start=START, heading_deg=90.0, target=MID_BLOCK) -> dict:
    # Street y = 450..600 (east-west), crossing street x = 1200..1350 (north-south).
    return {
        "area": {"origin": {"lat": 33.2, "lon": -87.5}, "bounds_m": [0.0, 0.0, 2000.0, 1050.0], "cell_m": 25.0},
        "obstacles": {"rects_m": [[0.0, 0.0, 1200.0, 450.0], [1350.0, 0.0, 2000.0, 450.0],
                                  [0.0, 600.0, 1200.0, 1050.0], [1350.0, 600.0, 2000.0, 1050.0]]},
        "agents": [{"x": start[0], "y": start[1], "heading_deg": heading_deg}],
        "targets": [{"x": target[0], "y": target[1]}],
        "sensor": {"clutter_rate": 0.0},
        "sim": {"guidance": "l1"},
    }


@pytest.fixture(scope="module")
def street():
    sc = parse_sim_scenario(street_scenario())
    return sc, build_occupancy(sc.mission), sc.mission.agents[0].turn_radius_m


def fly_sim(sc_dict, waypoints, radius, direction, seconds, *, setup=None) -> np.ndarray:
    """The simulated aircraft (L1 guidance) on ``waypoints[1:]`` then the loiter; 10 samples a second."""
    world = World(parse_sim_scenario(sc_dict), seed=1)
    if setup is not None:
        setup(world)
    world.set_mission(0, waypoints[1:], loiter_radius_m=radius, loiter_direction=direction)
    t0, track = world.t, []
    for k in range(int(seconds * 10)):          # bounded
        world.run_until(t0 + (k + 1) * 0.1)
        track.append(world.fleet.xy[0].copy())
    return np.array(track)


def blocked_samples(grid, track) -> int:
    inside = grid.geometry.contains(track)
    rc = grid.geometry.world_to_cell(track[inside])
    return int(np.sum(grid.blocked[rc[:, 0], rc[:, 1]]) + np.sum(~inside))


@pytest.mark.parametrize("target", [MID_BLOCK, CROSSING], ids=["mid-block", "crossing"])
def test_a_loiter_in_a_150_m_street_is_chosen_clear_and_flown_clear(street, target):
    sc, grid, R = street
    ap = Approach(np.array([START, target]), speed=U, bank_limit_deg=BANK, heading=math.pi / 2)
    plan = plan_station(grid, [ap], turn_radius_m=R, radius_m=1.25 * R, reach_m=REACH)
    assert plan.clear, plan.summary()
    # The circle fits the street: no wider than the street leaves, never below the turn radius.
    assert R - 1e-6 <= plan.radius_m < 75.0
    # Checked apart from the planner: every point of the circle outside the buildings.
    a = np.linspace(0, 2 * math.pi, 720, endpoint=False)
    circle = plan.centre + plan.radius_m * np.column_stack([np.sin(a), np.cos(a)])
    assert blocked_samples(grid, circle) == 0
    # The simulated aircraft flies the mission, the capture and two laps, out of the buildings,
    # and over the target on the way.
    track = fly_sim(street_scenario(target=target), plan.waypoints, plan.radius_m, plan.direction,
                    seconds=(target[0] - START[0]) / U + 2 * 2 * math.pi * plan.radius_m / U)
    assert blocked_samples(grid, track) == 0
    assert np.min(np.hypot(*(track - np.array(target)).T)) <= REACH + 5.0
    # It ends on the circle.
    d = np.hypot(*(track[-100:] - plan.centre).T)
    assert np.all(np.abs(d - plan.radius_m) < 5.0)


def test_the_centred_80_m_circle_the_brain_used_to_send_does_not_fit_the_street(street):
    _, grid, R = street
    a = np.linspace(0, 2 * math.pi, 720, endpoint=False)
    circle = np.array(MID_BLOCK) + 1.25 * R * np.column_stack([np.sin(a), np.cos(a)])
    assert blocked_samples(grid, circle) > 0


def circling_ccw(world, centre=(700.0, 525.0), radius=67.0):
    """Put the aircraft on an anticlockwise circle in the street, settled."""
    world.navigator.loiter(0, np.array(centre), radius_m=radius, direction=-1)
    world.run_until(world.t + 30.0)


def test_an_aircraft_circling_anticlockwise_keeps_its_direction_onto_the_next_circle(street):
    # A chase: the aircraft circles anticlockwise in the street and its target moved 60 m
    # east. Straight into the new loiter from where it is, only the anticlockwise circle
    # fits: a clockwise one means reversing the turn in a street two turn radii wide.
    sc_dict = street_scenario()
    world = World(parse_sim_scenario(sc_dict), seed=1)
    circling_ccw(world)
    xy, heading = world.fleet.xy[0].copy(), float(world.fleet.heading[0])
    rate = float(world.fleet.lat[0, 2])
    assert rate < 0                                   # turning left
    _, grid, R = street
    aim = np.array([760.0, 525.0])
    ap = Approach(np.vstack([xy, aim]), speed=U, bank_limit_deg=BANK, heading=heading, turn_rate=rate)
    cw = plan_station(grid, [ap], turn_radius_m=R, radius_m=1.25 * R, reach_m=None, directions=(1,))
    ccw = plan_station(grid, [ap], turn_radius_m=R, radius_m=1.25 * R, reach_m=None, directions=(-1,))
    chosen = plan_station(grid, [ap], turn_radius_m=R, radius_m=1.25 * R, reach_m=None)
    assert not cw.clear and "enter" in cw.track_note
    assert ccw.clear and chosen.clear and chosen.direction == -1
    # Flown by the simulator from that state: the anticlockwise transfer stays in the street,
    # the clockwise one (the old fixed direction) does not.
    for plan, clear in ((chosen, True), (cw, False)):
        track = fly_sim(sc_dict, plan.waypoints, plan.radius_m, plan.direction, seconds=40.0, setup=circling_ccw)
        assert (blocked_samples(grid, track) == 0) is clear


def test_the_loiter_prediction_follows_the_simulated_aircraft():
    # Entries from random places and headings, radii from the turn radius to 80 m, both
    # directions: every simulated sample within the first margin of the predicted track
    # (40 such entries, measured: largest 6.7 m, median 4.7 m).
    rng = np.random.default_rng(3)
    centre = np.array([1500.0, 1500.0])
    worst = []
    for _ in range(6):                                # bounded
        dist, bearing, heading = rng.uniform(150, 600), rng.uniform(0, 2 * math.pi), rng.uniform(0, 360)
        start = centre + dist * np.array([math.sin(bearing), math.cos(bearing)])
        r, d = float(rng.choice([64.0, 70.0, 80.0])), int(rng.choice([1, -1]))
        sc = {"area": {"origin": {"lat": 33.2, "lon": -87.5}, "bounds_m": [0.0, 0.0, 3000.0, 3000.0], "cell_m": 25.0},
              "agents": [{"x": start[0], "y": start[1], "heading_deg": heading}], "targets": [{"x": 10.0, "y": 10.0}],
              "sensor": {"clutter_rate": 0.0}, "sim": {"guidance": "l1"}}
        seconds = dist / U + 45.0
        track = fly_sim(sc, np.array([start, centre]), r, d, seconds)
        pred = fly_l1(np.array([start, centre]), speed=U, bank_limit_deg=BANK, start_heading=math.radians(heading),
                      loiter_radius_m=r, loiter_direction=d, loiter_time_s=seconds)
        dense = np.vstack([np.linspace(pred.xy[i], pred.xy[i + 1], 6)[:-1] for i in range(len(pred.xy) - 1)])
        worst.append(float(cKDTree(dense).query(track)[0].max()))
        # The circle flown is the one asked for, in the direction asked for.
        rel = track[-80:] - centre
        assert np.all(np.abs(np.hypot(*rel.T) - r) < 3.0)
        turn = np.sign(np.cross(np.c_[rel[:-1], np.zeros(len(rel) - 1)], np.c_[np.diff(rel, axis=0),
                                                                            np.zeros(len(rel) - 1)])[:, 2])
        assert np.all(turn == -d)                     # clockwise seen from above: negative z
    assert max(worst) < LOITER_MARGINS_M[0]


def test_a_circle_that_cannot_fit_is_reported():
    # A street 100 m wide: less than two turn radii, no circle the aircraft can hold fits.
    sc = street_scenario()
    sc["obstacles"]["rects_m"] = [[0.0, 0.0, 2000.0, 475.0], [0.0, 575.0, 2000.0, 1050.0]]
    sim = parse_sim_scenario(sc)
    grid = build_occupancy(sim.mission)
    R = sim.mission.agents[0].turn_radius_m
    ap = Approach(np.array([START, MID_BLOCK]), speed=U, bank_limit_deg=BANK, heading=math.pi / 2)
    plan = plan_station(grid, [ap], turn_radius_m=R, radius_m=1.25 * R, reach_m=REACH)
    assert not plan.clear and plan.blocked_fraction > 0
    assert "over blocked cells" in plan.summary() and "enter" in plan.summary()
    assert plan.radius_m >= R - 1e-6


def test_first_entry_is_the_first_sample_inside_a_blocked_cell():
    # A wall of cells x = 500..525 across a 25 m grid; a straight track east at 25 m/s from
    # x = 100, one sample every 0.25 s: the first sample at x >= 500 is at t = 16 s.
    from planner.flight_model import FlownTrack
    from planner.grid import OccupancyGrid
    from planner.loiter import first_entry_s

    blocked = np.zeros((8, 40), dtype=bool)
    blocked[:, 20] = True
    grid = OccupancyGrid.from_array(blocked, cell_m=25.0)
    t = np.arange(0.0, 30.0, 0.25)
    east = FlownTrack(np.column_stack([100.0 + 25.0 * t, np.full_like(t, 100.0)]), np.ones(t.size, dtype=np.int64), 0.25)
    assert first_entry_s(grid, east) == 16.0
    # A track that ends short of the wall enters nothing; one that starts over the wall does
    # not count the cell it starts in.
    assert first_entry_s(grid, FlownTrack(east.xy[:60], east.active[:60], 0.25)) is None
    from_wall = FlownTrack(np.column_stack([510.0 + 25.0 * t, np.full_like(t, 100.0)])[:60], east.active[:60], 0.25)
    assert first_entry_s(grid, from_wall) is None
    # Out of the area counts as an entry (the fence's inclusion polygon): the first sample
    # past its edge x = 1000 (the edge itself is inside, as x = 500 is inside the wall).
    back = FlownTrack(np.column_stack([600.0 + 25.0 * t, np.full_like(t, 100.0)]), east.active, 0.25)
    assert first_entry_s(grid, back) == 16.25


@pytest.mark.parametrize("ahead_m, kept", [(-24.0, False), (24.0, False), (39.0, False), (41.0, True), (60.0, True)])
def test_an_aim_about_to_be_passed_is_not_kept_as_a_waypoint(ahead_m, kept):
    # Open ground, straight at an aim ahead (or behind) on the heading. Kept as a waypoint it
    # would be reached 25 m (one second of flight) before it; within that and the 15 m margin
    # of the aircraft, a position a little off at the upload leaves it behind, to be turned
    # back for. Then the loiter is joined only: its circle passes within the reach of the aim.
    from planner.grid import OccupancyGrid
    from planner.loiter import KEEP_AIM_MARGIN_M, OVER_LEAD_S

    assert OVER_LEAD_S * U + KEEP_AIM_MARGIN_M == 40.0
    grid = OccupancyGrid.from_array(np.zeros((80, 80), dtype=bool), cell_m=25.0)
    start, aim = np.array([1000.0, 1000.0]), np.array([1000.0 + ahead_m, 1000.0])
    ap = Approach(np.array([start, aim]), speed=U, bank_limit_deg=BANK, heading=math.pi / 2)
    plan = plan_station(grid, [ap], turn_radius_m=63.7, radius_m=80.0, reach_m=REACH)
    assert plan.clear, plan.summary()
    if kept:
        assert len(plan.waypoints) == 3 and np.array_equal(plan.waypoints[1], aim)
    else:
        assert len(plan.waypoints) == 2
        assert abs(float(np.hypot(*(plan.centre - aim))) - plan.radius_m) <= REACH + 1e-9


@pytest.mark.parametrize(("width_m", "clearance_m"), [(200.0, 10.0), (150.0, 5.0), (100.0, 0.0)])
def test_a_station_reports_the_margin_its_predicted_flight_keeps(width_m, clearance_m):
    # An east-west street of the width (walls on cell edges): 200 m leaves room for the
    # first margin (10 m), 150 m (two turn radii and 22 m) only for the fallback's 5 m after
    # the entry's swing, 100 m for no circle at all.
    sc = street_scenario()
    south, north = 525.0 - width_m / 2, 525.0 + width_m / 2
    sc["obstacles"]["rects_m"] = [[0.0, 0.0, 2000.0, south], [0.0, north, 2000.0, 1050.0]]
    sim = parse_sim_scenario(sc)
    grid = build_occupancy(sim.mission)
    R = sim.mission.agents[0].turn_radius_m
    ap = Approach(np.array([START, MID_BLOCK]), speed=U, bank_limit_deg=BANK, heading=math.pi / 2)
    plan = plan_station(grid, [ap], turn_radius_m=R, radius_m=1.25 * R, reach_m=REACH)
    assert plan.clearance_m == clearance_m
    assert plan.clear is (clearance_m > 0)
    # Checked apart from the planner: the predicted flight keeps that much from the walls,
    # and no more than the next margin up (else that one would have been reported).
    wall_gap = np.minimum(plan.track.xy[:, 1] - south, north - plan.track.xy[:, 1])
    if clearance_m > 0:
        assert wall_gap.min() >= clearance_m
        assert clearance_m == LOITER_MARGINS_M[0] or wall_gap.min() < LOITER_MARGINS_M[0]
    else:
        assert wall_gap.min() < 0
