"""What the brain does with a vehicle whose MAVLink link is lost while the sensor still sees it.

Two agents fly east towards two static targets; agent 0's link drops. It is still tracked
(its detections are in every scan), so it is not lost, but nothing can be uploaded to it.
"""

import math

import numpy as np

from gcs.brain import Brain, BrainConfig, ScanInput, VehicleState
from gcs.scenario import load_scenario


def make_brain(write_scenario, **cfg):
    path = write_scenario(agents=((300.0, 300.0), (300.0, 900.0)),
                          targets=((1700.0, 300.0, 0.0, 0.0), (1700.0, 900.0, 0.0, 0.0)), density=0.0, clutter=1.0)
    return Brain(load_scenario(path), rng=np.random.default_rng(0), config=BrainConfig(**cfg))


def step(brain, t, agents_xy, targets_xy, *, telemetry=(0, 1)):
    for i in telemetry:
        brain.on_vehicle_state(VehicleState(i, t, float(agents_xy[i][0]), float(agents_xy[i][1]), math.pi / 2))
    return brain.on_scan(ScanInput(t, int(t), np.vstack([agents_xy, targets_xy])))


def agents_at(t):
    return np.array([[300.0 + 25.0 * t, 300.0], [300.0 + 25.0 * t, 900.0]])


def test_offline_agent_keeps_its_target_in_the_grace_period_and_gets_no_mission(write_scenario):
    brain = make_brain(write_scenario, link_grace_s=20.0)
    brain.start(0.0)
    targets = np.array([[1700.0, 300.0], [1700.0, 900.0]])
    orders = []
    for k in range(1, 16):
        t = float(k)
        if k == 3:
            brain.on_link(0, ok=False, t=t)
        # Target 0 jumps 200 m north at t = 6: a replan fires, but agent 0 cannot be told.
        tg = targets + ([[0.0, 200.0], [0.0, 0.0]] if k >= 6 else 0.0)
        orders += step(brain, t, agents_at(t), tg, telemetry=(1,) if k >= 3 else (0, 1))
    assert brain.offline == {0: 3.0}
    assert 0 in brain.planning_agents()
    assert brain.assignment[0] == 0, "its target was reassigned within the grace period"
    assert all(o.agent != 0 for o in orders), "a mission was issued to a vehicle without a link"
    assert brain.replans[-1].t >= 10.0 and "target 0 moved" in " ".join(brain.replans[-1].reasons)


def test_agent_offline_past_the_grace_period_gives_up_its_target_and_rejoins(write_scenario):
    brain = make_brain(write_scenario, link_grace_s=8.0)
    brain.start(0.0)
    targets = np.array([[1700.0, 300.0], [1700.0, 900.0]])
    orders = []
    for k in range(1, 21):
        t = float(k)
        if k == 2:
            brain.on_link(0, ok=False, t=t)
        orders += step(brain, t, agents_at(t), targets, telemetry=(1,))
    # Lost at 2 s, grace 8 s: at the first check after 10 s the plan drops it (spare
    # policy "closest" sends agent 1 to its own target; target 0 has no agent left).
    assert 0 not in brain.planning_agents() and 0 not in brain.assignment
    assert any("lost" in r for r in brain.replans[-1].reasons), brain.replans[-1].reasons
    assert all(o.agent != 0 for o in orders)
    # The link comes back with the old mission intact: it rejoins as an agent and gets a
    # mission to the target nobody covers, starting where it is now.
    brain.on_link(0, ok=True, t=20.5, mission_intact=True)
    late = []
    for k in range(21, 31):
        t = float(k)
        late += step(brain, t, agents_at(t), targets)
    mine = [o for o in late if o.agent == 0]
    assert mine and mine[0].target_id == 0
    np.testing.assert_allclose(mine[0].waypoints[0], agents_at(mine[0].t)[0], atol=1e-6)


def test_link_back_within_grace_with_the_mission_intact_sends_nothing(write_scenario):
    brain = make_brain(write_scenario, link_grace_s=20.0)
    brain.start(0.0)
    targets = np.array([[1700.0, 300.0], [1700.0, 900.0]])
    orders = []
    for k in range(1, 31):
        t = float(k)
        if k == 4:
            brain.on_link(0, ok=False, t=t)
        if k == 12:
            brain.on_link(0, ok=True, t=t, mission_intact=True)
        orders += step(brain, t, agents_at(t), targets, telemetry=(1,) if 4 <= k < 12 else (0, 1))
    assert not brain.offline and brain.assignment == {0: 0, 1: 1}
    assert orders == [], "a vehicle that came back with its mission was sent a new one"


def test_link_back_with_a_different_mission_is_replanned_at_the_next_check(write_scenario):
    brain = make_brain(write_scenario, link_grace_s=20.0)
    brain.start(0.0)
    targets = np.array([[1700.0, 300.0], [1700.0, 900.0]])
    orders = []
    for k in range(1, 21):
        t = float(k)
        if k == 4:
            brain.on_link(0, ok=False, t=t)
        if k == 7:
            # e.g. the autopilot rebooted and came back with no mission
            brain.on_link(0, ok=True, t=t, mission_intact=False)
        orders += step(brain, t, agents_at(t), targets, telemetry=(1,) if 4 <= k < 7 else (0, 1))
    redo = [o for o in orders if o.agent == 0]
    assert len(redo) == 1 and redo[0].target_id == 0
    assert redo[0].t == 10.0     # the first replan check (period 5 s) after the link came back
    assert "differs from the plan" in redo[0].reason


def test_failed_upload_is_planned_again_at_the_next_check_only(write_scenario):
    brain = make_brain(write_scenario)
    brain.start(0.0)
    targets = np.array([[1700.0, 300.0], [1700.0, 900.0]])
    orders = []
    for k in range(1, 21):
        t = float(k)
        if k == 6:
            brain.on_upload_failed(1, "TIMEOUT")
        orders += step(brain, t, agents_at(t), targets)
    again = [o for o in orders if o.agent == 1]
    assert len(again) == 1 and again[0].t == 10.0 and again[0].target_id == 1
    assert "did not reach it (TIMEOUT)" in again[0].reason
    assert all(o.agent == 1 for o in orders)
