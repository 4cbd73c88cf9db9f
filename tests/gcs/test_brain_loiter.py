"""The loiters the brain orders: each agent's circle over its target, wide enough for its
turn radius, and never the same circle as another agent's at the same altitude."""

import math

import numpy as np
import pytest

from gcs.brain import Brain, BrainConfig
from gcs.brain.brain import LOITER_RADIUS_FACTOR
from gcs.missions.items import MAV_CMD_NAV_LOITER_UNLIM, build_mission
from gcs.runfolder.events import mission_event
from gcs.scenario import load_scenario
from planner.loiter import circles_separated


def brain_with(write_scenario, *, layers: float):
    # Three agents, one target: the spares go to their closest target (the paper's rule).
    path = write_scenario(agents=((300.0, 300.0), (300.0, 600.0), (300.0, 900.0)),
                          targets=((1700.0, 600.0, 0.0, 0.0),), density=0.0, clutter=1.0)
    text = path.read_text().replace("[planner]", f"[planner]\naltitude_layers_m = {layers}", 1)
    if "[planner]" not in text:
        text += f"\n[planner]\naltitude_layers_m = {layers}\n"
    path.write_text(text)
    return Brain(load_scenario(path), rng=np.random.default_rng(0), config=BrainConfig())


def test_agents_on_one_target_at_one_altitude_circle_apart(write_scenario):
    brain = brain_with(write_scenario, layers=0.0)
    orders = brain.start(0.0)
    assert len(orders) == 3 and {o.target_id for o in orders} == {0}
    sep = brain.scenario.planner.min_separation_m
    circles = [(o.waypoints[-1], o.loiter_radius_m) for o in orders]
    for i in range(3):
        for j in range(i + 1, 3):
            (c1, r1), (c2, r2) = circles[i], circles[j]
            assert circles_separated(c1, r1, 1, c2, r2, 1, sep), (circles[i], circles[j])
    smallest = LOITER_RADIUS_FACTOR * load_scenario_radius(brain)
    assert min(r for _, r in circles) >= smallest - 1e-9


def test_with_altitude_layers_every_agent_keeps_the_smallest_circle(write_scenario):
    brain = brain_with(write_scenario, layers=60.0)
    orders = brain.start(0.0)
    radii = {round(o.loiter_radius_m, 6) for o in orders}
    assert radii == {round(LOITER_RADIUS_FACTOR * load_scenario_radius(brain), 6)}
    assert all(o.loiter_note == "" for o in orders)


def load_scenario_radius(brain):
    return max(brain.scenario.mission.agents[0].turn_radius_m,
               brain.scenario.planner.acceptance_radius_m / LOITER_RADIUS_FACTOR)


# -- loiters joined from outside (ArduPlane's): path_model "fitted" ------------------------
STREET_TOML = """
[area]
origin = {{ lat = 33.2140, lon = -87.5440, alt = 0.0 }}
bounds_m = [0.0, 0.0, 2000.0, 1050.0]
cell_m = 25.0

[obstacles]
random_density = 0.0
# An east-west street y = 450..600 (150 m, two turn radii) crossed by x = 1200..1350.
rects_m = [[0.0, 0.0, 1200.0, 450.0], [1350.0, 0.0, 2000.0, 450.0],
           [0.0, 600.0, 1200.0, 1050.0], [1350.0, 600.0, 2000.0, 1050.0]]

[[agents]]
x = {ax}
y = {ay}
heading_deg = 90.0
speed = 25.0
alt = 100.0

[[targets]]
x = 800.0
y = 525.0

[sensor]
clutter_rate = 0.0

[planner]
path_model = "fitted"
acceptance_radius_m = 50.0
"""


def street_brain(tmp_path, *, agent=(100.0, 525.0), heading=math.pi / 2, oracle=False):
    path = tmp_path / "street.toml"
    path.write_text(STREET_TOML.format(ax=agent[0], ay=agent[1]))
    sc = load_scenario(path)
    truth = None
    if oracle:
        def truth(t):
            return ((0,), np.array([[800.0, 525.0]]), np.zeros((1, 2)), np.array([agent]), np.array([heading]),
                    np.array([True]))
    return Brain(sc, rng=np.random.default_rng(0), config=BrainConfig(), truth_oracle=truth)


def test_fitted_missions_end_in_a_loiter_that_fits_the_street_and_passes_over_the_target(tmp_path):
    brain = street_brain(tmp_path)
    assert brain.loiter_entry == "capture"
    (order,) = brain.start(0.0)
    centre, r = order.waypoints[-1], order.loiter_radius_m
    assert order.loiter_note == "", order.loiter_note
    R = brain.scenario.mission.agents[0].turn_radius_m
    # Narrower than the street leaves (75 m to each wall), never below the turn radius; the
    # old fixed 1.25 turn radii (80 m) does not fit.
    assert R - 1e-6 <= r < 75.0 < LOITER_RADIUS_FACTOR * R
    assert 450.0 + r < centre[1] + 1e-6 and centre[1] + r < 600.0
    # The circle passes within half the acceptance radius of the target (ArduPlane never
    # flies over a loiter's centre), and the aim the brain watches is the target.
    assert abs(np.hypot(*(centre - [800.0, 525.0])) - r) <= 25.0 + 1e-6
    assert np.allclose(brain._aims[0], [800.0, 525.0])
    assert order.acceptance_m is None or len(order.acceptance_m) == len(order.waypoints)


def test_an_agent_circling_anticlockwise_beside_its_target_goes_straight_into_an_anticlockwise_loiter(tmp_path):
    # Circling anticlockwise (left) in the street 60 m short of the target: the loiter it is
    # sent keeps that direction (a clockwise one means reversing the turn between the walls)
    # and starts where it is, no path first.
    # (A chase: the agent reached its target, which has moved on; it stays on it.)
    xy, heading = (740.0, 525.0 - 67.0), math.pi / 2          # the circle's south point, heading east
    brain = street_brain(tmp_path, agent=xy, heading=heading, oracle=True)
    brain._turn_rate[0] = -25.0 / 67.0       # what two telemetry reports of the left turn give
    brain.captured[0] = 0.0
    (order,) = brain.start(0.0)
    assert order.loiter_direction == -1 and order.loiter_note == "", order.loiter_note
    assert len(order.waypoints) == 2 and order.acceptance_m is None
    # Sent as MAVLink's negative loiter radius, and written into the mission event.
    frame = brain.scenario.mission.area.origin
    items = build_mission(frame, order.waypoints, alt_m=100.0, acceptance_radius_m=50.0,
                          loiter_radius_m=order.loiter_radius_m, loiter_direction=order.loiter_direction)
    assert items[-1].command == MAV_CMD_NAV_LOITER_UNLIM
    assert items[-1].param3 == pytest.approx(-order.loiter_radius_m)
    assert mission_event(order)["loiter_direction"] == -1


def test_the_paper_aircraft_keeps_its_centred_clockwise_loiters(tmp_path):
    # loiter_entry "centre" (the paper's pursuit aircraft, the default off "fitted"): as before.
    path = tmp_path / "street.toml"
    path.write_text(STREET_TOML.format(ax=100.0, ay=525.0).replace('path_model = "fitted"', 'path_model = "grid"'))
    brain = Brain(load_scenario(path), rng=np.random.default_rng(0), config=BrainConfig())
    assert brain.loiter_entry == "centre"
    (order,) = brain.start(0.0)
    assert order.loiter_direction == 1 and "loiter_direction" not in mission_event(order)
    assert order.loiter_radius_m == pytest.approx(LOITER_RADIUS_FACTOR * brain.scenario.mission.agents[0].turn_radius_m)
