"""The brain's decisions, driven directly with synthetic scans and telemetry."""

import math

import numpy as np
import pytest

from gcs.brain import Brain, BrainConfig, ScanInput, VehicleState
from gcs.brain.identity import TargetRegistry
from gcs.brain.intercept import intercept_points
from gcs.scenario import load_scenario


def make_brain(write_scenario, **cfg):
    path = write_scenario(agents=((300.0, 300.0), (300.0, 900.0)),
                          targets=((1700.0, 300.0, 0.0, 0.0), (1700.0, 900.0, 0.0, 0.0)), density=0.0, clutter=1.0)
    sc = load_scenario(path)
    return Brain(sc, rng=np.random.default_rng(0), config=BrainConfig(**cfg))


def feed(brain, t, agents_xy, agents_heading, targets_xy):
    for i, (xy, h) in enumerate(zip(agents_xy, agents_heading)):
        brain.on_vehicle_state(VehicleState(i, t, float(xy[0]), float(xy[1]), float(h)))
    det = np.vstack([agents_xy, targets_xy])
    return brain.on_scan(ScanInput(t, int(t), det))


def test_initial_plan_goes_to_the_nominal_targets(write_scenario):
    brain = make_brain(write_scenario)
    orders = brain.start(0.0)
    assert {o.agent: o.target_id for o in orders} == {0: 0, 1: 1}
    for o in orders:
        assert o.plan_index == 0 and o.reason == "initial plan"
        np.testing.assert_allclose(o.waypoints[-1], [1700.0, [300.0, 900.0][o.agent]])


def test_replan_starts_ahead_of_the_aircraft_even_when_the_target_is_behind(write_scenario):
    brain = make_brain(write_scenario, lead_time_s=3.0, intercept=False)
    brain.start(0.0)
    heading = np.array([math.pi / 2, math.pi / 2])         # both flying east
    orders = []
    for k in range(21):
        t = float(k)
        agents = np.array([[1300.0 + 25.0 * t, 300.0], [300.0, 900.0]])
        # Target 0 comes west at 10 m/s and passes agent 0 at t = 11.4 s; target 1 is still.
        targets = np.array([[1700.0 - 10.0 * t, 300.0], [1700.0, 900.0]])
        orders += feed(brain, t, agents, heading, targets)
    moved = [o for o in orders if o.target_id == 0 and o.t > 11.5]
    assert moved, "no replan after target 0 passed agent 0"
    o = moved[0]
    assert "target 0 moved" in o.reason
    np.testing.assert_allclose(o.waypoints[0], [1300.0 + 25.0 * o.t, 300.0], atol=1e-6)
    lead = o.waypoints[1] - o.waypoints[0]
    # The first leg is 3 s of flight straight ahead (east), not back towards the target.
    np.testing.assert_allclose(lead, [75.0, 0.0], atol=1e-6)
    assert o.waypoints[-1][0] < o.waypoints[0][0] - 100.0   # the target is behind
    # Agent 1's target did not move: it got no new mission.
    assert all(o.agent == 0 for o in orders)


@pytest.mark.parametrize("margin,expected", [(0.3, {0: 0, 1: 1}), (0.0, {0: 1, 1: 0})])
def test_assignment_is_kept_unless_clearly_better(write_scenario, margin, expected):
    # No absolute gain (reassign_gain_s, default 10 s): the relative margin alone decides.
    brain = make_brain(write_scenario, switch_margin=margin, reassign_gain_s=0.0, intercept=False)
    brain.start(0.0)
    pos = np.array([[300.0, 300.0], [300.0, 900.0]])
    heading = np.array([math.pi / 2, math.pi / 2])
    # The targets cross (8 m/s north and south); after t = 37.5 s swapping agents is a few
    # per cent shorter (0.65 s, turns counted): worth it with no margin, not with a 30 % margin.
    for k in range(46):
        t = float(k)
        targets = np.array([[1700.0, 300.0 + 8.0 * t], [1700.0, 900.0 - 8.0 * t]])
        feed(brain, t, pos, heading, targets)
    assert brain.assignment == expected
    if margin > 0:
        assert any(r.kept_previous for r in brain.replans[1:])


def test_lost_agent_is_declared_after_the_timeout(write_scenario):
    brain = make_brain(write_scenario, agent_timeout_s=4.0)
    brain.start(0.0)
    pos = np.array([[300.0, 300.0], [300.0, 900.0]])
    heading = np.zeros(2)
    targets = np.array([[1700.0, 300.0], [1700.0, 900.0]])
    for k in range(3):
        feed(brain, float(k), pos, heading, targets)
    # Agent 1 falls silent: no telemetry, no detection.
    for k in range(3, 12):
        brain.on_vehicle_state(VehicleState(0, float(k), 300.0, 300.0, 0.0))
        brain.on_scan(ScanInput(float(k), k, np.vstack([pos[:1], targets])))
    assert brain.lost == {1}
    assert 1 not in brain.assignment and brain.replans[-1].reasons[-1] == "agent 1 lost"


def test_intercept_matches_the_closed_form():
    # Target at (d, 0) moving (0, v); agent at the origin with speed u: |p + vT| = uT gives
    # T = d / sqrt(u^2 - v^2), aim (d, vT).
    d, v, u = 1000.0, 10.0, 25.0
    aim, length = intercept_points([[0.0, 0.0]], [u], [[d, 0.0]], [[0.0, v]], np.array([[d]]),
                                   bounds=(-5000.0, -5000.0, 5000.0, 5000.0), iterations=60)
    T = d / math.sqrt(u * u - v * v)
    np.testing.assert_allclose(aim[0, 0], [d, v * T], rtol=1e-9)
    assert length[0, 0] == pytest.approx(u * T, rel=1e-9)


def test_intercept_of_a_faster_target_stops_at_the_area_edge_and_detours_count():
    aim, length = intercept_points([[0.0, 0.0]], [25.0], [[500.0, 0.0]], [[40.0, 0.0]], np.array([[500.0]]),
                                   bounds=(0.0, 0.0, 2000.0, 2000.0), iterations=40)
    np.testing.assert_allclose(aim[0, 0], [2000.0, 0.0])
    # A detour factor of 1.5 on the grid path scales the length to the aim point.
    _, l15 = intercept_points([[0.0, 0.0]], [25.0], [[500.0, 0.0]], [[0.0, 0.0]], np.array([[750.0]]),
                              bounds=(0.0, 0.0, 2000.0, 2000.0))
    assert l15[0, 0] == pytest.approx(750.0)
    _, inf = intercept_points([[0.0, 0.0]], [25.0], [[500.0, 0.0]], [[0.0, 0.0]], np.array([[np.inf]]),
                              bounds=(0.0, 0.0, 2000.0, 2000.0))
    assert math.isinf(inf[0, 0])


def test_target_registry_keeps_ids_over_track_rebirths_and_confirms_new_ones():
    reg = TargetRegistry([[0.0, 0.0], [1000.0, 0.0]], np.zeros((2, 2)), [0.0, 0.0], t0=0.0, gate_m=200.0,
                         confirm_scans=3, drop_scans=3, bounds=(-5000.0, -5000.0, 5000.0, 5000.0))
    reg.update(1.0, [(0, 0), (0, 1)], [[10.0, 0.0], [1000.0, 10.0]], [[10.0, 0.0], [0.0, 0.0]])
    assert reg.live(1.0)[0] == (0, 1)
    # Track (0, 0) dies; a new track born near where target 0 should be takes its id.
    reg.update(2.0, [(0, 1)], [[1000.0, 10.0]], [[0.0, 0.0]])
    reg.update(3.0, [(3, 0), (0, 1)], [[35.0, 0.0], [1000.0, 10.0]], [[10.0, 0.0], [0.0, 0.0]])
    assert reg.label_of(0) == (3, 0)
    # A clutter-born track far from everything is a new id, counted only once confirmed.
    reg.update(4.0, [(3, 0), (0, 1), (4, 0)], [[45.0, 0.0], [1000.0, 10.0], [-3000.0, 3000.0]], np.zeros((3, 2)))
    assert reg.live(4.0)[0] == (0, 1)
    for t in (5.0, 6.0):
        reg.update(t, [(3, 0), (0, 1), (4, 0)], [[45.0, 0.0], [1000.0, 10.0], [-3000.0, 3000.0]], np.zeros((3, 2)))
    assert reg.live(6.0)[0] == (0, 1, 2)
    # Gone after drop_scans missing scans.
    for t in (7.0, 8.0, 9.0):
        reg.update(t, [(3, 0), (4, 0)], [[45.0, 0.0], [-3000.0, 3000.0]], np.zeros((2, 2)))
    assert reg.live(9.0)[0] == (0, 2)


def test_intercept_prediction_stops_at_the_horizon():
    # A target running away at 20 m/s from an agent 1 km behind at 25 m/s: met after 200 s
    # without a horizon; with 30 s the aim is the target's position 30 s ahead.
    args = ([[0.0, 0.0]], [25.0], [[1000.0, 0.0]], [[20.0, 0.0]], np.array([[1000.0]]))
    bounds = (-1e5, -1e5, 1e5, 1e5)
    aim, _ = intercept_points(*args, bounds=bounds, iterations=400)
    np.testing.assert_allclose(aim[0, 0], [5000.0, 0.0], rtol=1e-6)
    aim30, length30 = intercept_points(*args, bounds=bounds, iterations=50, horizon_s=30.0)
    np.testing.assert_allclose(aim30[0, 0], [1600.0, 0.0])
    assert length30[0, 0] == pytest.approx(1600.0)


def test_agent_at_its_aim_point_without_its_target_is_replanned(write_scenario):
    brain = make_brain(write_scenario, intercept=True)
    brain.start(0.0)
    heading = np.array([math.pi / 2, math.pi / 2])
    agents = np.array([[300.0, 300.0], [300.0, 900.0]])
    orders = []
    # Target 0 runs west at 12 m/s for 20 s, then stops: intercepts aimed on that velocity
    # end short of where it stopped... or past it; either way not on it.
    for k in range(21):
        t = float(k)
        targets = np.array([[1700.0 - 12.0 * t, 300.0], [1700.0, 900.0]])
        orders += feed(brain, t, agents, heading, targets)
    aimed = [o for o in orders if o.agent == 0]
    assert aimed, "no intercept order for agent 0"
    aim = aimed[-1].waypoints[-1]
    stopped = np.array([[1700.0 - 12.0 * 20, 300.0], [1700.0, 900.0]])
    assert np.hypot(*(aim - stopped[0])) > 100.0
    later = []
    for k in range(21, 32):
        t = float(k)
        agents = np.array([aim, [300.0, 900.0]])       # agent 0 is at its aim point
        later += feed(brain, t, agents, heading, stopped)
    redo = [o for o in later if o.agent == 0]
    assert redo and "at its aim point" in redo[0].reason, [o.reason for o in later]
    np.testing.assert_allclose(redo[0].waypoints[-1], stopped[0], atol=40.0)
