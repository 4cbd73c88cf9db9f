"""Where the flight prediction of a fitted mission starts: the heading carried forward to the
scan's time, and the circling aircraft left on a clear circle rather than sent into a wall."""

import math
from dataclasses import replace

import numpy as np
import pytest

from gcs.brain import Brain, BrainConfig, ScanInput, VehicleState
from gcs.scenario import load_scenario

STREET_TOML = """
[area]
origin = {{ lat = 33.2140, lon = -87.5440, alt = 0.0 }}
bounds_m = [0.0, 0.0, 2000.0, 1050.0]
cell_m = 25.0

[obstacles]
random_density = 0.0
# An east-west street y = 450..600 (150 m, two turn radii).
rects_m = [[0.0, 0.0, 2000.0, 450.0], [0.0, 600.0, 2000.0, 1050.0]]

[[agents]]
x = 100.0
y = 525.0
heading_deg = 90.0
speed = 25.0
alt = 100.0

[[targets]]
x = 1500.0
y = 525.0

[sensor]
clutter_rate = 0.0

[planner]
path_model = "{model}"
acceptance_radius_m = 50.0
replan_period_s = 5.0
"""

RATE = 0.3                      # rad/s, clockwise: the aircraft turns right


def street_brain(tmp_path, model: str, *, fence: str = "area") -> Brain:
    path = tmp_path / f"street-{model}-{fence}.toml"
    path.write_text(STREET_TOML.format(model=model) + f'\n[run]\nfence = "{fence}"\n')
    return Brain(load_scenario(path), rng=np.random.default_rng(0), config=BrainConfig())


def headings_planned_from(brain: Brain) -> list[tuple[float, float]]:
    """Fly telemetry of a turning aircraft at 4 Hz and scans at 1 Hz (the target drives west
    at 20 m/s, so a check plans again once it moved 50 m); return ``(heading reported last, heading the
    planner was given)`` of each plan after the start."""
    seen = []
    paths = brain.planner.paths

    def spy(*args, headings=None, **kw):
        seen.append(float(headings[0]))
        return paths(*args, headings=headings, **kw)

    brain.start(0.0)
    brain.planner.paths = spy
    out, last = [], None
    for k in range(1, 49):                       # bounded: 12 s of telemetry ticks
        t = 0.25 * k
        if k % 4 == 0:
            target = [1500.0 - 20.0 * t, 525.0]
            agent = [100.0 + 25.0 * t, 525.0]
            n = len(seen)
            brain.on_scan(ScanInput(t, k // 4, np.array([agent, target])))
            out += [(last, h) for h in seen[n:]]
        # Telemetry after the tick's scan (the offline runner's order; live, latency).
        last = math.pi / 2 + RATE * t
        brain.on_vehicle_state(VehicleState(0, t, 100.0 + 25.0 * t, 525.0, last))
    return out


def test_a_fitted_mission_is_predicted_from_the_heading_carried_to_the_scan(tmp_path):
    planned = headings_planned_from(street_brain(tmp_path, "fitted"))
    assert planned, "the moving target must plan the agent again"
    for reported, given in planned:
        # The report is one telemetry period (0.25 s) older than the scan: carried forward
        # at the turn rate the two last reports give.
        assert math.remainder(given - reported - RATE * 0.25, 2.0 * math.pi) == pytest.approx(0.0, abs=1e-9)


def test_the_grid_model_plans_from_the_reported_heading(tmp_path):
    # The paper's path model does not predict the flight: its plans are unchanged.
    planned = headings_planned_from(street_brain(tmp_path, "grid"))
    assert planned
    assert all(math.remainder(given - reported, 2.0 * math.pi) == pytest.approx(0.0, abs=1e-12)
               for reported, given in planned)


def test_a_heading_is_not_carried_past_the_freshness_limit(tmp_path):
    brain = street_brain(tmp_path, "fitted")
    brain._turn_rate[0] = RATE
    fresh = brain.config.telemetry_fresh_s
    state = (np.array([500.0, 525.0]), 1.0, 10.0)
    assert brain._heading_now(0, state, 10.0 + fresh) == pytest.approx(1.0 + RATE * fresh)
    assert brain._heading_now(0, state, 10.0 + fresh + 0.5) == 1.0      # stale: as reported
    assert brain._heading_now(0, state, 9.0) == 1.0                     # a report from the future


def test_a_circling_aircraft_is_not_sent_into_a_wall_from_a_circle_that_is_not(tmp_path):
    # On its loiter's circle, chasing a target it has not reached: a new mission predicted
    # into a building is not sent when the circle it flies was not predicted into one; a
    # mission predicted only near a building is sent, and so is any mission to an aircraft
    # off its circle, or one whose own circle was predicted into a building.
    brain = street_brain(tmp_path, "fitted")
    (order,) = brain.start(0.0)
    circle = (np.array([800.0, 525.0]), 64.0, 1)
    # (position, heading, speed): on the circle heading west (clockwise), off it heading east.
    on, off = (np.array([800.0, 525.0 + 66.0]), -math.pi / 2, 25.0), (np.array([600.0, 525.0]), math.pi / 2, 25.0)
    into = replace(order, flyable=False, not_flyable="leg 0: its predicted entry and circle enter blocked cell (23, 56)")
    near = replace(order, flyable=True, loiter_note="its predicted entry and circle come within 10 m of a blocked cell")
    entering_loiter = replace(order, flyable=True, loiter_note="its predicted entry and circle enter blocked cell (2, 3)")
    aim = circle[0] + [30.0, 0.0]                                   # the circle passes over it
    brain._flown_clear[0], brain._flown_into[0] = False, False      # flown: near a cell, not into one
    assert 0 not in brain.captured
    assert brain._keeps_clear_flight(0, into, on, circle, 0.0, aim)
    assert brain._keeps_clear_flight(0, entering_loiter, on, circle, 0.0, aim)
    assert not brain._keeps_clear_flight(0, near, on, circle, 0.0, aim)
    assert not brain._keeps_clear_flight(0, into, off, circle, 0.0, aim)
    assert not brain._keeps_clear_flight(0, into, on, None, 0.0, aim)
    brain._flown_into[0] = True                                     # what it flies enters one too
    assert not brain._keeps_clear_flight(0, into, on, circle, 0.0, aim)
    # On station over its target, wherever it is: a flown mission predicted clear is kept
    # against one predicted near a cell too; one predicted near, against one predicted into.
    brain.captured[0] = 0.0
    brain._flown_clear[0], brain._flown_into[0] = True, False
    assert brain._keeps_clear_flight(0, near, off, circle, 0.0, aim)
    brain._flown_clear[0] = False
    assert not brain._keeps_clear_flight(0, near, off, circle, 0.0, aim)
    assert brain._keeps_clear_flight(0, into, off, circle, 0.0, aim)


@pytest.mark.parametrize("fence", ["area", "area+obstacles"])
def test_a_circle_its_target_has_left_is_kept_for_stale_circle_s_only(tmp_path, fence):
    # The circle kept against a new mission predicted near a cell is kept while it still
    # passes over the aim (within its 64 m radius and half the 50 m acceptance radius of its
    # centre), and for stale_circle_s (5 s, one replan period) after it first no longer did;
    # against one predicted into a cell, for stale_into_s (20 s). Held on it without a bound
    # after its target drove on, an aircraft circled there for minutes (paper-horizontal
    # seed 7: 160-400 s without a mission, done at 628 s); released after 5 s from missions
    # predicted into cells too, two street-grid seeds of 20 entered a building. Where the
    # obstacles are fenced a mission predicted *into* a cell is still not sent (a breach
    # sends the aircraft home); one predicted only near a cell is.
    brain = street_brain(tmp_path, "fitted", fence=fence)
    (order,) = brain.start(0.0)
    stale, stale_into = brain.config.stale_circle_s, brain.config.stale_into_s
    assert (stale, stale_into) == (5.0, 20.0)
    circle = (np.array([800.0, 525.0]), 64.0, 1)
    on = (np.array([800.0, 525.0 + 66.0]), -math.pi / 2, 25.0)
    served, gone = circle[0] + [80.0, 0.0], circle[0] + [200.0, 0.0]
    into = replace(order, flyable=False, not_flyable="leg 0: its predicted entry and circle enter blocked cell (23, 56)")
    near = replace(order, flyable=True, loiter_note="its predicted entry and circle come within 10 m of a blocked cell")
    fenced = fence == "area+obstacles"
    # On station over its target (the ground station counted it reached), flying a clear circle.
    brain.captured[0] = 0.0
    brain._flown_clear[0], brain._flown_into[0] = True, False
    for t in (0.0, 100.0):
        for new in (into, near):
            assert brain._keeps_clear_flight(0, new, on, circle, t, served)
    # The target left the circle at 105 s: kept against both until 110 s, against the
    # mission into a cell until 125 s.
    for new in (into, near):
        assert brain._keeps_clear_flight(0, new, on, circle, 105.0, gone)
        assert brain._keeps_clear_flight(0, new, on, circle, 105.0 + stale - 1.0, gone)
    assert not brain._keeps_clear_flight(0, near, on, circle, 105.0 + stale, gone)
    assert brain._keeps_clear_flight(0, into, on, circle, 105.0 + stale_into - 1.0, gone)
    assert brain._keeps_clear_flight(0, into, on, circle, 105.0 + stale_into, gone) is fenced
    # Over the circle again: the count starts afresh when it next leaves.
    assert brain._keeps_clear_flight(0, near, on, circle, 200.0, served)
    assert brain._keeps_clear_flight(0, near, on, circle, 201.0, gone)
    # Chasing, on the circle of the loiter it was sent: the same.
    del brain.captured[0]
    brain._flown_clear[0] = False
    brain._stale_since.clear()
    assert brain._keeps_clear_flight(0, into, on, circle, 300.0, served)
    assert brain._keeps_clear_flight(0, into, on, circle, 301.0, gone)
    assert brain._keeps_clear_flight(0, into, on, circle, 301.0 + stale, gone)
    assert brain._keeps_clear_flight(0, into, on, circle, 301.0 + stale_into, gone) is fenced
    # With both 0 a circle that misses its aim is not kept at all (unfenced).
    brain.config = replace(brain.config, stale_circle_s=0.0, stale_into_s=0.0)
    brain._stale_since.clear()
    assert brain._keeps_clear_flight(0, into, on, circle, 400.0, gone) is fenced


@pytest.mark.parametrize("fence", ["area+obstacles", "area"])
def test_with_fenced_obstacles_a_circling_aircraft_keeps_its_circle_against_one_at_the_fallback_margin(tmp_path, fence):
    # On its loiter's circle, chasing a target it has not reached: where the obstacles are
    # fenced (a breach sends the aircraft home), a new loiter predicted clear only by the
    # fallback margin (5 m) is not sent while the flown circle is not predicted into a cell;
    # one with the first margin (10 m) is, and so is any when the flown circle enters one or
    # no longer passes over the aim (more than its 64 m radius and half the 50 m acceptance
    # radius from its centre). Unfenced, the 5 m loiter is sent (an entry there is counted,
    # not a lost aircraft).
    brain = street_brain(tmp_path, "fitted", fence=fence)
    (order,) = brain.start(0.0)
    circle = (np.array([800.0, 525.0]), 64.0, 1)
    on = (np.array([800.0, 525.0 + 66.0]), -math.pi / 2, 25.0)
    aim, gone = circle[0] + [80.0, 0.0], circle[0] + [90.0, 0.0]
    tight = replace(order, flyable=True, loiter_note="", loiter_clearance_m=5.0)
    none_kept = replace(tight, loiter_note="its predicted entry and circle come within 5 m of a blocked cell",
                        loiter_clearance_m=0.0)
    roomy = replace(tight, loiter_clearance_m=10.0)
    brain._flown_clear[0], brain._flown_into[0] = True, False
    assert 0 not in brain.captured
    fenced = fence == "area+obstacles"
    assert brain._keeps_clear_flight(0, tight, on, circle, 0.0, aim) is fenced
    assert brain._keeps_clear_flight(0, none_kept, on, circle, 0.0, aim) is fenced
    assert not brain._keeps_clear_flight(0, tight, on, circle, 0.0, gone)
    assert not brain._keeps_clear_flight(0, roomy, on, circle, 0.0, aim)
    assert not brain._keeps_clear_flight(0, replace(tight, loiter_clearance_m=None), on, circle, 0.0, aim)
    brain._flown_into[0] = True
    assert not brain._keeps_clear_flight(0, tight, on, circle, 0.0, aim)


def test_an_aircraft_on_its_way_is_kept_off_a_mission_predicted_into_a_wall_soon(tmp_path):
    # In transit down the street (25 m south of its middle, heading east), flying a mission
    # east along it to a circle over its target: a new mission back west is predicted into a
    # wall within seconds (no turn of 64 m fits from there), so it is not sent while the
    # flown one, predicted from the same state, stays clear. It is sent when the flown one
    # enters a wall too, or was predicted to pass its target off, or its circle no longer
    # passes over the aim; when the planner did not predict the new one into a cell; when
    # its entry is further ahead than imminent_entry_s; and with the option at 0.
    brain = street_brain(tmp_path, "fitted")
    (order,) = brain.start(0.0)
    state = (np.array([600.0, 500.0]), math.pi / 2, 25.0)
    circle, aim = (np.array([1500.0, 525.0]), 64.0, 1), np.array([1480.0, 525.0])
    east = replace(order, waypoints=np.array([[100.0, 525.0], [1500.0, 525.0]]), acceptance_m=None,
                   loiter_radius_m=64.0, loiter_direction=1, loiter_note="")
    back = replace(east, waypoints=np.array([[600.0, 500.0], [300.0, 500.0]]), flyable=False,
                   not_flyable="leg 0: the predicted L1 track enters blocked cell (17, 20)")
    brain._flown_orders[0] = east
    assert 0 not in brain.captured
    # Turning back left on 64 m from 25 m south of the middle meets the north wall after
    # 124 degrees of turn (5.6 s at 25 m/s, and the roll-in): within the half turn's 8 s.
    assert 5.0 < brain._entry_within_s(0, back.waypoints, None, back, state, 20.0) < math.pi * 64.0 / 25.0
    assert brain._entry_within_s(0, [state[0], east.waypoints[1]], None, east, state, None) is None
    assert brain._keeps_clear_flight(0, back, state, circle, 0.0, aim)
    assert not brain._keeps_clear_flight(0, replace(back, flyable=True, not_flyable=""), state, circle, 0.0, aim)
    # The aim beyond the flown circle: more than its 64 m radius and half the 50 m acceptance
    # radius from its centre.
    assert brain._keeps_clear_flight(0, back, state, circle, 0.0, circle[0] + [0.0, 88.0])
    assert not brain._keeps_clear_flight(0, back, state, circle, 0.0, circle[0] + [0.0, 90.0])
    assert not brain._keeps_clear_flight(0, back, state, None, 0.0, aim)
    # Out of the area (x = 2000) 56 s ahead: not imminent.
    far = replace(back, waypoints=np.array([[600.0, 500.0], [2100.0, 500.0]]))
    assert brain._entry_within_s(0, far.waypoints, None, far, state, 60.0) > 20.0
    assert not brain._keeps_clear_flight(0, far, state, circle, 0.0, aim)
    brain._flown_orders[0] = replace(east, loiter_note="its predicted track passes its target 40 m off")
    assert not brain._keeps_clear_flight(0, back, state, circle, 0.0, aim)
    brain._flown_orders[0] = back
    assert not brain._keeps_clear_flight(0, back, state, circle, 0.0, aim)
    brain = Brain(brain.scenario, rng=np.random.default_rng(0), config=BrainConfig(imminent_entry_s=0.0))
    brain.start(0.0)
    brain._flown_orders[0] = east
    assert not brain._keeps_clear_flight(0, back, state, circle, 0.0, aim)
    with pytest.raises(ValueError, match="imminent_entry_s"):
        BrainConfig(imminent_entry_s=-1.0)
