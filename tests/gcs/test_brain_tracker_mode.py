"""The sensor-alone mode (`--position-source tracker`, the paper's measurement-only mode):
agents are known from the agent filter only, telemetry is ignored, missions still complete."""

import dataclasses
import math

import numpy as np
import pytest

from gcs.brain import Brain, BrainConfig, ScanInput, VehicleState
from gcs.scenario import load_scenario
from lab.offline import run_offline

TRACKER = BrainConfig(position_source="tracker")

# The offline scenario of tests/lab/test_offline.py.
AGENTS = ((100.0, 300.0), (100.0, 900.0))
TARGETS = ((1800.0, 400.0, -3.0, 0.0), (1750.0, 850.0, 0.0, -2.0))


def lying(state: VehicleState) -> VehicleState:
    """Telemetry 0.5-1.5 km from the truth (mirrored through the area), heading the wrong way."""
    return dataclasses.replace(state, x=1950.0 - state.x, y=1150.0 - state.y, heading=state.heading + math.pi)


def fly_with_telemetry(write_scenario, config, telemetry, seed=0):
    """Two agents fly east at 20 m/s, both targets come towards them at 8 m/s (a replan at
    every check); the scans see everything (10 m noise); ``telemetry(true_state)`` gives
    what each vehicle reports. Returns the brain and, per order after the first plan,
    (order, true agent position)."""
    path = write_scenario(agents=((300.0, 300.0), (300.0, 900.0)),
                          targets=((1700.0, 300.0, 0.0, 0.0), (1700.0, 900.0, 0.0, 0.0)), density=0.0, clutter=1.0)
    brain = Brain(load_scenario(path), rng=np.random.default_rng([seed, 1]), config=config)
    brain.start(0.0)
    rng = np.random.default_rng(seed)
    issued = []
    for k in range(1, 31):
        t = float(k)
        agents = np.array([[300.0 + 20.0 * t, 300.0], [300.0 + 20.0 * t, 900.0]])
        targets = np.array([[1700.0 - 8.0 * t, 300.0], [1700.0 - 8.0 * t, 900.0]])
        for i, xy in enumerate(agents):
            brain.on_vehicle_state(telemetry(VehicleState(i, t, float(xy[0]), float(xy[1]), math.pi / 2)))
        det = np.vstack([agents, targets]) + rng.normal(0.0, 10.0, (4, 2))
        issued += [(o, agents[o.agent]) for o in brain.on_scan(ScanInput(t, k, det))]
    return brain, issued


@pytest.mark.parametrize("seed", [0, 1])
def test_tracker_mode_plans_from_the_agent_tracks_not_from_telemetry(write_scenario, seed):
    brain, issued = fly_with_telemetry(write_scenario, TRACKER, lying, seed)
    assert brain.lost == set(), "agents were declared lost: telemetry got in the way of their tracks"
    assert len(issued) >= 4, [(r.t, r.reasons) for r in brain.replans]
    for o, truth in issued:
        # Mission item 0 is the agent's tracked position (a few metres from the truth with
        # a 10 m sensor); the lying telemetry is over 500 m away.
        assert np.hypot(*(o.waypoints[0] - truth)) < 30.0, (o.t, o.agent, o.waypoints[0], truth)
        # The lead leg (25 m/s for lead_time_s) follows the track's heading: east, within
        # the tens of degrees a velocity estimate from 10 m detections errs by; the reported
        # heading is west, which would make it point the other way.
        lead = o.waypoints[1] - o.waypoints[0]
        assert np.hypot(*lead) == pytest.approx(25.0 * TRACKER.lead_time_s)
        assert lead[0] > 0.5 * 25.0 * TRACKER.lead_time_s, lead
    # The same feed with honest telemetry gives the same decisions: telemetry is not read.
    _, honest_issued = fly_with_telemetry(write_scenario, TRACKER, lambda s: s, seed)
    assert [(o.agent, o.t, o.target_id) for o, _ in issued] == [(o.agent, o.t, o.target_id) for o, _ in honest_issued]
    for (a, _), (b, _) in zip(issued, honest_issued):
        np.testing.assert_array_equal(a.waypoints, b.waypoints)


def test_the_lying_telemetry_would_matter_in_the_telemetry_mode(write_scenario):
    # The counter-check of the test above: the same lies steer a brain that reads telemetry.
    _, issued = fly_with_telemetry(write_scenario, BrainConfig(position_source="telemetry"), lying)
    assert issued
    for o, truth in issued:
        lie = lying(VehicleState(o.agent, o.t, float(truth[0]), float(truth[1]), math.pi / 2))
        np.testing.assert_allclose(o.waypoints[0], [lie.x, lie.y], atol=1e-6)
        assert np.hypot(*(o.waypoints[0] - truth)) > 500.0


@pytest.mark.parametrize("seed", [1, 2, 3])
def test_tracker_mode_completes_the_offline_mission(write_scenario, seed):
    # Measured with position_source="tracker" on this scenario, seeds 1-12: all complete,
    # in 72.8-97.0 s, no agent lost. Bound 130 s: a third over the slowest, well under the
    # 400 s limit, so a mode that loses its agents for a while or flies detours fails.
    run = run_offline(write_scenario(agents=AGENTS, targets=TARGETS), seed=seed, brain_config=TRACKER,
                      keep_history=False)
    m = run.metrics
    assert m["completed"], m
    assert m["t_complete_s"] < 130.0
    assert m["lost_agents"] == []


def test_offline_tracker_mode_is_unchanged_when_telemetry_lies(write_scenario, monkeypatch):
    # The offline runner always delivers the world's (true) telemetry at 4 Hz; in the
    # sensor-alone mode replacing it by lies must change nothing at all.
    path = write_scenario(agents=AGENTS, targets=TARGETS)

    def decisions():
        run = run_offline(path, seed=4, brain_config=TRACKER, duration_s=50.0, keep_history=False)
        return [(o.agent, o.t, o.target_id, o.waypoints.tolist()) for o in run.orders]

    honest = decisions()
    true_on_vehicle_state = Brain.on_vehicle_state
    monkeypatch.setattr(Brain, "on_vehicle_state", lambda self, state: true_on_vehicle_state(self, lying(state)))
    assert decisions() == honest
    assert len(honest) > 2


@pytest.mark.parametrize("seed", [0, 1, 2])
def test_an_agent_lost_from_the_sensor_rejoins_when_its_track_is_found_again(write_scenario, seed):
    # From the sensor alone: agent 1 is not detected for 14 scans (over agent_timeout_s, so
    # lost) and then is again, where it flies on. The agent filter re-acquires it from the
    # unexplained detections; the brain must take it back and plan it in, not keep it lost
    # for the rest of the mission (nothing else, no telemetry, would ever bring it back).
    path = write_scenario(agents=((300.0, 300.0), (300.0, 900.0)),
                          targets=((1700.0, 300.0, 0.0, 0.0), (1700.0, 900.0, 0.0, 0.0)), density=0.0, clutter=1.0)
    brain = Brain(load_scenario(path), rng=np.random.default_rng([seed, 1]), config=TRACKER)
    brain.start(0.0)
    rng = np.random.default_rng(seed)
    gap = range(6, 20)
    lost_during, orders_after = False, []
    for k in range(1, 41):                                    # bounded: 40 scans
        t = float(k)
        agents = np.array([[300.0 + 20.0 * t, 300.0], [300.0 + 20.0 * t, 900.0]])
        targets = np.array([[1700.0 - 8.0 * t, 300.0], [1700.0 - 8.0 * t, 900.0]])
        seen = agents[:1] if k in gap else agents
        det = np.vstack([seen, targets]) + rng.normal(0.0, 10.0, (len(seen) + 2, 2))
        out = brain.on_scan(ScanInput(t, k, det))
        lost_during |= 1 in brain.lost
        if k > gap[-1]:
            orders_after += [o for o in out if o.agent == 1]
    assert lost_during, "the gap must be long enough for the agent to be declared lost"
    assert 1 not in brain.lost
    assert orders_after, [(r.t, r.reasons) for r in brain.replans]
    assert np.hypot(*(orders_after[0].waypoints[0] - [300.0 + 20.0 * orders_after[0].t, 900.0])) < 40.0
