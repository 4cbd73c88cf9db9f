"""The brain under [planner] objective = "weighted-time": spares and found targets by priority."""

import math

import numpy as np
import pytest

from gcs.brain import Brain, ScanInput, VehicleState
from gcs.brain.identity import TargetRegistry
from gcs.scenario import load_scenario

EAST = math.pi / 2


def scenario(write_scenario, *, agents, targets, priorities=None, objective=None, unknown=None, births=False):
    """The shared small scenario (no obstacles) with the priority keys written in."""
    path = write_scenario(agents=agents, targets=[(x, y, 0.0, 0.0) for x, y in targets], density=0.0, clutter=1.0)
    text = path.read_text()
    planner = [f'objective = "{objective}"'] if objective else []
    planner += [f"unknown_target_priority = {unknown}"] if unknown is not None else []
    text = text.replace('spare_agents = "closest"\n', 'spare_agents = "closest"\n' + "".join(p + "\n" for p in planner))
    if priorities is not None:
        blocks = text.split("[[targets]]\n")
        text = blocks[0] + "".join(f"[[targets]]\npriority = {p}\n" + b for p, b in zip(priorities, blocks[1:]))
    if births:
        text = text.replace("[tracker.targets]\n", "[tracker.targets]\nadaptive_birth = true\n")
    path.write_text(text)
    return load_scenario(path)


def fly(brain, seconds, agents_xy, targets_at):
    """Feed telemetry and exact detections each second: agents fly east at 25 m/s from
    ``agents_xy``; ``targets_at(t)`` gives the targets' positions (K, 2)."""
    orders = []
    for k in range(1, seconds + 1):
        t = float(k)
        xy = np.asarray(agents_xy, float) + [25.0 * t, 0.0]
        for i, p in enumerate(xy):
            brain.on_vehicle_state(VehicleState(i, t, float(p[0]), float(p[1]), EAST))
        orders += brain.on_scan(ScanInput(t, k, np.vstack([xy, targets_at(t)])))
    return orders


AGENTS = ((300.0, 300.0), (300.0, 900.0), (300.0, 500.0))   # agent 2 is the spare, nearer target 0
TARGETS = ((1700.0, 300.0), (1700.0, 900.0))


def drifting(t):
    """Both targets drift north at 4 m/s: a replan every 12.5 s or so."""
    return np.array(TARGETS) + [0.0, 4.0 * t]


@pytest.mark.parametrize("seed", [0, 1, 2])
def test_the_spare_agent_goes_to_the_important_target_and_stays(write_scenario, seed):
    sc = scenario(write_scenario, agents=AGENTS, targets=TARGETS, priorities=(1, 3), objective="weighted-time")
    brain = Brain(sc, rng=np.random.default_rng(seed))
    orders = brain.start(0.0)
    assert {o.agent: o.target_id for o in orders} == {0: 0, 1: 1, 2: 1}
    fly(brain, 40, AGENTS, drifting)
    assert len(brain.replans) > 1, "the targets moved 160 m: the brain should have replanned"
    assert brain.assignment == {0: 0, 1: 1, 2: 1}


@pytest.mark.parametrize("seed", [0, 1, 2])
def test_under_time_priorities_change_nothing(write_scenario, seed):
    plain = scenario(write_scenario, agents=AGENTS, targets=TARGETS)
    timed = scenario(write_scenario, agents=AGENTS, targets=TARGETS, priorities=(1, 3), objective="time")
    runs = []
    for sc in (plain, timed):
        brain = Brain(sc, rng=np.random.default_rng(seed))
        orders = brain.start(0.0) + fly(brain, 40, AGENTS, drifting)
        runs.append((brain, orders))
    (a, oa), (b, ob) = runs
    assert a.assignment == b.assignment == {0: 0, 1: 1, 2: 0}     # the spare to its closest target
    assert [(o.agent, o.target_id, o.t) for o in oa] == [(o.agent, o.target_id, o.t) for o in ob]
    for x, y in zip(oa, ob):
        np.testing.assert_array_equal(x.waypoints, y.waypoints)
    assert [r.assignments for r in a.replans] == [r.assignments for r in b.replans]


def test_priorities_of_listed_and_found_targets(write_scenario):
    sc = scenario(write_scenario, agents=AGENTS, targets=TARGETS, priorities=(1, 3), objective="weighted-time",
                  unknown=5)
    brain = Brain(sc, rng=np.random.default_rng(0))
    np.testing.assert_array_equal(brain.priorities([0, 1, 2, 7]), [1.0, 3.0, 5.0, 5.0])
    assert brain.found_targets() == []


def test_the_registry_reports_targets_it_found():
    reg = TargetRegistry([[0.0, 0.0]], np.zeros((1, 2)), [0.0], t0=0.0, gate_m=200.0, confirm_scans=3,
                         drop_scans=5, bounds=(-5000.0, -5000.0, 5000.0, 5000.0))
    for k in range(1, 6):
        # The listed target's track, and from t = 2 one far from it (not listed).
        labels = [(1, 0)] + ([(2, 0)] if k >= 2 else [])
        xy = [[0.0, 0.0]] + ([[2000.0, 100.0 + k]] if k >= 2 else [])
        reg.update(float(k), labels, xy, np.zeros((len(xy), 2)))
        found = reg.found()
        if k < 4:
            assert found == []
    (tid, t_conf, xy), = found
    assert tid == 1 and t_conf == 4.0             # confirmed on its third scan in a row
    np.testing.assert_array_equal(xy, [2000.0, 104.0])


@pytest.mark.parametrize("seed", [0, 1, 2])
@pytest.mark.parametrize("unknown,served", [(3.0, True), (1.0, False)])
def test_a_found_target_is_assigned_by_its_priority(write_scenario, seed, unknown, served):
    """Two agents, two listed targets; a third target, farther, appears unlisted at t = 10.
    Of priority 3 (more than twice theirs) an agent is sent to it; of priority 1 the agents
    keep the nearer listed ones, as under "time"."""
    agents = ((300.0, 300.0), (300.0, 900.0))
    sc = scenario(write_scenario, agents=agents, targets=TARGETS, objective="weighted-time", unknown=unknown,
                  births=True)
    brain = Brain(sc, rng=np.random.default_rng(seed))
    brain.start(0.0)
    hidden = np.array([[1950.0, 1150.0]])   # 354 m from target 1: beyond the id gate

    def targets_at(t):
        return np.vstack([TARGETS, hidden]) if t >= 10.0 else np.array(TARGETS)

    fly(brain, 45, agents, targets_at)
    found = brain.found_targets()
    near = [(tid, t_conf) for tid, t_conf, xy in found if np.hypot(*(xy - hidden[0])) < 50.0]
    assert len(near) == 1 and len(found) == 1, found           # no clutter here: nothing else is found
    (tid, t_conf), = near
    assert tid == 2 and 10.0 < t_conf <= 20.0
    assert (tid in brain.assignment.values()) == served, brain.assignment
    assert set(brain.assignment) == {0, 1}


@pytest.mark.parametrize("seed", [0, 1, 2])
def test_a_found_target_that_vanishes_releases_its_agent_to_a_listed_one(write_scenario, seed):
    """The found target of the test above (priority 3, so an agent is sent to it) is seen
    from t = 10 to t = 24 only, as a clutter track would be: once the registry drops it,
    the agent sent to it is planned onto a listed target, and the plan says why."""
    agents = ((300.0, 300.0), (300.0, 900.0))
    sc = scenario(write_scenario, agents=agents, targets=TARGETS, objective="weighted-time", unknown=3.0,
                  births=True)
    brain = Brain(sc, rng=np.random.default_rng(seed))
    brain.start(0.0)
    hidden = np.array([[1950.0, 1150.0]])

    def targets_at(t):
        return np.vstack([TARGETS, hidden]) if 10.0 <= t < 25.0 else np.array(TARGETS)

    fly(brain, 24, agents, targets_at)
    (tid, _, _), = brain.found_targets()
    sent = [a for a, t in brain.assignment.items() if t == tid]
    assert len(sent) == 1, brain.assignment                   # it was served while it was seen
    orders = []
    for k in range(25, 55):
        t = float(k)
        xy = np.asarray(agents, float) + [25.0 * t, 0.0]
        for i, p in enumerate(xy):
            brain.on_vehicle_state(VehicleState(i, t, float(p[0]), float(p[1]), EAST))
        orders += brain.on_scan(ScanInput(t, k, np.vstack([xy, targets_at(t)])))
    ids, _, _ = brain.live_targets()
    assert tid not in ids                                     # the registry let it go
    assert tid not in brain.assignment.values()
    assert set(brain.assignment) == {0, 1} and set(brain.assignment.values()) <= {0, 1}
    agent = sent[0]
    moved = [o for o in orders if o.agent == agent and o.target_id in (0, 1)]
    assert moved, "the agent sent to the vanished target was never sent a listed one"
    why = [r for r in brain.replans if r.t >= 25.0 and f"target {tid} vanished" in r.reasons]
    assert why, [r.reasons for r in brain.replans if r.t >= 25.0]
    assert dict(why[0].assignments)[agent] in (0, 1)
