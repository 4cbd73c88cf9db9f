"""Missions fitted to the autopilot's L1 flight (``[planner] path_model = "fitted"``) on
their way to the vehicle: per-waypoint acceptance distances in the order, the event log
and each item's param2, and the turn rate the prediction starts from."""

import math

import numpy as np
import pytest

from gcs.brain import Brain, BrainConfig, VehicleState
from gcs.missions import build_mission
from gcs.runfolder import mission_event
from gcs.scenario import load_scenario
from planner.geodesy import LocalFrame
from vehicle_sim.scenario import load_sim_scenario
from vehicle_sim.world import World


def fitted_brain(write_scenario):
    path = write_scenario(agents=((300.0, 300.0), (300.0, 900.0)),
                          targets=((1700.0, 300.0, 0.0, 0.0), (1700.0, 900.0, 0.0, 0.0)), density=0.15,
                          clutter=1.0)
    path.write_text(path.read_text().replace("[planner]", '[planner]\npath_model = "fitted"', 1))
    return path, Brain(load_scenario(path), rng=np.random.default_rng(0), config=BrainConfig())


def test_fitted_orders_carry_one_acceptance_per_waypoint_into_the_log_and_the_items(write_scenario):
    _, brain = fitted_brain(write_scenario)
    orders = brain.start(0.0)
    assert len(orders) == 2
    frame = LocalFrame(33.214, -87.544, 0.0)
    for o in orders:
        assert o.acceptance_m is not None and o.acceptance_m.shape == (len(o.waypoints),)
        assert np.all((o.acceptance_m >= 0) & (o.acceptance_m <= 255))
        assert o.flyable is not None
        event = mission_event(o)
        assert event["acceptance_m"] == [round(float(a), 1) for a in o.acceptance_m]
        items = build_mission(frame, o.waypoints, alt_m=100.0, acceptance_radius_m=50.0,
                              waypoint_acceptance_m=o.acceptance_m)
        # Items 1 .. W-2 are the waypoints, each with its own param2; the last is the loiter.
        assert [it.param2 for it in items[1:-1]] == [float(a) for a in o.acceptance_m[1:-1]]


def test_build_mission_refuses_acceptances_that_do_not_fit_the_waypoints():
    frame = LocalFrame(33.214, -87.544, 0.0)
    wps = [[0.0, 0.0], [300.0, 0.0], [600.0, 0.0]]
    with pytest.raises(ValueError, match="3 values"):
        build_mission(frame, wps, alt_m=100.0, acceptance_radius_m=50.0, waypoint_acceptance_m=[0.0, 10.0])
    with pytest.raises(ValueError, match="0, 255"):
        build_mission(frame, wps, alt_m=100.0, acceptance_radius_m=50.0, waypoint_acceptance_m=[0.0, 300.0, 0.0])
    plain = build_mission(frame, wps, alt_m=100.0, acceptance_radius_m=50.0)
    assert plain[1].param2 == 50.0


def test_the_turn_rate_comes_from_successive_headings(write_scenario):
    _, brain = fitted_brain(write_scenario)
    brain.start(0.0)
    assert brain.turn_rate(0) == 0.0
    # Circling right at 0.39 rad/s (25 m/s on a 63.7 m circle), reported every 0.25 s,
    # across the +-pi wrap of the heading.
    for k in range(5):
        brain.on_vehicle_state(VehicleState(0, 1.0 + 0.25 * k, 300.0, 300.0,
                                            math.remainder(3.0 + 0.39 * 0.25 * k, 2 * math.pi)))
    assert brain.turn_rate(0) == pytest.approx(0.39)
    # Reports more than 2 s apart say nothing about the rate.
    brain.on_vehicle_state(VehicleState(0, 10.0, 300.0, 300.0, 0.0))
    assert brain.turn_rate(0) == 0.0


def test_the_simulator_switches_on_a_given_acceptance_and_else_on_its_turn_distance(write_scenario):
    # MAVLink param2 > 0 replaces ArduPlane's turn distance; 0 leaves it (vehicle_sim/navigator.py).
    path, _ = fitted_brain(write_scenario)
    world = World(load_sim_scenario(path), seed=1)
    world.set_mission(0, [[600.0, 300.0], [900.0, 600.0], [1200.0, 600.0]], acceptance_m=[0.0, 30.0, 0.0])
    route = world.navigator.routes[0]
    assert [p.acceptance_given for p in route] == [False, True, False]
    assert route[1].acceptance_m == 30.0 and route[0].acceptance_m == world.acceptance_m


def test_the_plan_preview_fits_too_and_exports_each_waypoints_acceptance(write_scenario, tmp_path):
    from gcs.plan_preview import export_missions, initial_plan

    path, _ = fitted_brain(write_scenario)
    ip = initial_plan(load_scenario(path), workers=1)
    doc = ip.plan.to_json()
    for a, entry in zip(ip.plan.assignments, doc["assignments"]):
        assert a.source.startswith("fitted") and entry["source"] == a.source
        assert entry["acceptance_m"] == [round(float(v), 1) for v in a.acceptance_m]
    files = export_missions(ip, tmp_path)
    for a, f in zip(ip.plan.assignments, files):
        # QGC WPL 110: a header line, then seq, current, frame, command, param1..4, x, y, z, autocontinue.
        rows = [line.split("\t") for line in f.read_text().splitlines()[1:]]
        assert [float(r[5]) for r in rows[1:-1]] == [float(v) for v in a.acceptance_m[1:-1]]


def test_a_fitted_plan_needs_the_speeds(write_scenario):
    from planner.grid import build_occupancy
    from planner.stat import StatPlanner

    path, _ = fitted_brain(write_scenario)
    sc = load_scenario(path)
    planner = StatPlanner(build_occupancy(sc.mission), sc.planner, workers=1)
    with pytest.raises(ValueError, match="speeds"):
        planner.plan(np.array([[300.0, 300.0]]), np.array([[1700.0, 300.0]]), headings=[0.0], turn_radius_m=[60.0])
