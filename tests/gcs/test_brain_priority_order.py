"""The brain under [planner] priority_order = "strict": holds short of less important targets."""

import math

import numpy as np
import pytest

from gcs.brain import Brain, ScanInput, VehicleState
from gcs.brain.hold import PriorityHolds
from gcs.scenario import load_scenario, parse_scenario
from planner.mission import PlannerConfig
from planner.schema import ScenarioError, load_toml

EAST = math.pi / 2
AGENTS = ((300.0, 300.0), (300.0, 900.0))
TARGETS = ((1700.0, 300.0), (1700.0, 900.0))     # target 1 (agent 1's) is the important one
HOLD_M = 400.0


def scenario(write_scenario, *, order=None, hold_s=None, objective="weighted-time", obstacles="", density=0.0):
    """Two agents, two still targets of priority 1 and 3, no clutter; ``order`` written as
    ``[planner] priority_order`` (None: the key left out)."""
    path = write_scenario(agents=AGENTS, targets=[(x, y, 0.0, 0.0) for x, y in TARGETS], density=density,
                          clutter=1.0)
    text = path.read_text()
    planner = [f'objective = "{objective}"'] + ([f'priority_order = "{order}"'] if order else [])
    planner += [f"priority_hold_max_s = {hold_s}"] if hold_s is not None else []
    text = text.replace('spare_agents = "closest"\n', 'spare_agents = "closest"\n' + "".join(p + "\n" for p in planner))
    blocks = text.split("[[targets]]\n")
    text = blocks[0] + "".join(f"[[targets]]\npriority = {p}\n" + b for p, b in zip((1, 3), blocks[1:]))
    if obstacles:
        text = text.replace("[obstacles]\n", f"[obstacles]\nrects_m = {obstacles}\n")
    path.write_text(text)
    return load_scenario(path)


def fly(brain, t0, t1, agent_at, targets_at=lambda t: np.array(TARGETS)):
    """Telemetry and exact detections each second from ``t0 + 1`` to ``t1``: ``agent_at(i, t)``
    is agent i's position (it flies east), ``targets_at(t)`` the targets' (K, 2)."""
    orders = []
    for k in range(int(t0) + 1, int(t1) + 1):
        t = float(k)
        xy = np.array([agent_at(i, t) for i in range(len(AGENTS))])
        for i, p in enumerate(xy):
            brain.on_vehicle_state(VehicleState(i, t, float(p[0]), float(p[1]), EAST))
        orders += brain.on_scan(ScanInput(t, k, np.vstack([xy, targets_at(t)])))
    return orders


def said(record, words: str) -> bool:
    """Whether one of a replan record's reasons starts with ``words``."""
    return any(w.startswith(words) for w in record.reasons)


def to_hold_then_wait(hold_x):
    """Agent 0 flies east to ``hold_x`` and stays; agent 1 flies on east to its target."""
    def at(i, t):
        x0, y0 = AGENTS[i]
        x = x0 + 25.0 * t
        return (min(x, hold_x), y0) if i == 0 else (min(x, TARGETS[1][0] - 10.0), y0)
    return at


def test_keys_defaults_and_refusals(write_scenario):
    assert (PlannerConfig().priority_order, PlannerConfig().priority_hold_m, PlannerConfig().priority_hold_max_s) \
        == ("parallel", 400.0, 300.0)
    sc = scenario(write_scenario, order="strict", hold_s=45)
    assert (sc.planner.priority_order, sc.planner.priority_hold_max_s) == ("strict", 45.0)
    doc = load_toml(write_scenario(agents=AGENTS, targets=[(x, y, 0.0, 0.0) for x, y in TARGETS]))

    def parse(**keys):
        d = {**doc, "planner": {**doc["planner"], **keys}}
        return parse_scenario(d).planner

    assert parse(objective="weighted-time", priority_order="strict", priority_hold_m=250).priority_hold_m == 250.0
    with pytest.raises(ScenarioError, match=r'planner\.priority_order: "strict" needs planner\.objective = '
                                            r'"weighted-time"'):
        parse(priority_order="strict")
    with pytest.raises(ScenarioError, match=r"planner\.priority_order: must be one of 'parallel', 'strict'"):
        parse(priority_order="first")
    with pytest.raises(ScenarioError, match=r"planner\.priority_hold_m"):
        parse(priority_hold_m=0)
    with pytest.raises(ScenarioError, match=r"planner\.priority_hold_max_s"):
        parse(priority_hold_max_s=-5)
    with pytest.raises(ValueError, match='needs objective = "weighted-time"'):
        PlannerConfig(priority_order="strict")
    with pytest.raises(ValueError, match="priority_order must be one of"):
        PlannerConfig(priority_order="serial", objective="weighted-time")


@pytest.mark.parametrize("seed", [0, 1, 2])
def test_parallel_is_the_default_bit_for_bit(write_scenario, seed):
    """The key's default is what the brain did before it existed (the same orders, waypoints
    and replans as with the key left out), and under it no agent ever holds."""
    runs = []
    for order in (None, "parallel"):
        brain = Brain(scenario(write_scenario, order=order), rng=np.random.default_rng(seed))
        orders = brain.start(0.0) + fly(brain, 0, 60, to_hold_then_wait(1300.0))
        assert not any(brain.holding(i) for i in range(2))
        runs.append((brain, orders))
    (a, oa), (b, ob) = runs
    assert [(o.agent, o.target_id, o.t, o.reason) for o in oa] == [(o.agent, o.target_id, o.t, o.reason) for o in ob]
    for x, y in zip(oa, ob):
        np.testing.assert_array_equal(x.waypoints, y.waypoints)
    assert [(r.reasons, r.assignments) for r in a.replans] == [(r.reasons, r.assignments) for r in b.replans]


@pytest.mark.parametrize("seed", [0, 1, 2])
def test_the_less_important_agent_holds_until_the_important_target_is_reached(write_scenario, seed):
    brain = Brain(scenario(write_scenario, order="strict"), rng=np.random.default_rng(seed))
    orders = brain.start(0.0)
    first = {o.agent: o for o in orders}
    assert {a: o.target_id for a, o in first.items()} == {0: 0, 1: 1}
    assert brain.holding(0) and not brain.holding(1)
    # Open space: the hold (its loiter's centre) is on the straight path, 400 m short of target 0.
    end = first[0].waypoints[-1]
    np.testing.assert_allclose(end, [TARGETS[0][0] - HOLD_M, TARGETS[0][1]], atol=1.0)
    assert "holding 400 m short of target 0: waits for target 1" in first[0].reason
    assert said(brain.replans[0], "agent 0 holds 400 m short of target 0 (priority 1) until target 1 (priority 3) "
                                  "is reached")
    np.testing.assert_allclose(first[1].waypoints[-1], TARGETS[1], atol=1.0)     # the important one flies on

    orders = fly(brain, 0, 75, to_hold_then_wait(end[0]))
    (t_reached,) = [t for a, t in brain.captured.items() if a == 1]
    assert 0 not in brain.captured and not brain.holding(0)
    released = [o for o in orders if o.agent == 0]
    assert released and all(o.t >= t_reached for o in released), [(o.t, o.reason) for o in released]
    last = released[-1]
    assert last.target_id == 0 and math.hypot(*(last.waypoints[-1] - TARGETS[0])) <= 40.0
    why = [r for r in brain.replans if said(r, "agent 0 released to target 0: target 1 reached")]
    assert why and t_reached <= why[0].t <= t_reached + 5.0, [r.reasons for r in brain.replans]


@pytest.mark.parametrize("seed", [0, 1, 2])
def test_the_hold_is_bounded_when_the_important_target_is_never_reached(write_scenario, seed):
    brain = Brain(scenario(write_scenario, order="strict", hold_s=30), rng=np.random.default_rng(seed))
    brain.start(0.0)
    assert brain.holding(0)

    def never(i, t):     # agent 1 keeps 600 m from its target: it never reaches it
        x0, y0 = AGENTS[i]
        return (min(x0 + 25.0 * t, 1300.0 if i == 0 else 1100.0), y0)

    orders = fly(brain, 0, 70, never)
    assert not brain.holding(0) and 1 not in brain.captured
    why = [r for r in brain.replans if said(r, "agent 0 released to target 0: held 30 s, the bound")]
    assert why and 30.0 <= why[0].t <= 35.0, [r.reasons for r in brain.replans]
    sent = [o for o in orders if o.agent == 0 and o.t >= why[0].t]
    assert sent and math.hypot(*(sent[0].waypoints[-1] - TARGETS[0])) <= 40.0
    assert not any("agent 0 holds" in w for r in brain.replans if r.t > why[0].t for w in r.reasons)


@pytest.mark.parametrize("seed", [0, 1, 2])
def test_a_vanished_important_target_releases_the_others(write_scenario, seed):
    brain = Brain(scenario(write_scenario, order="strict"), rng=np.random.default_rng(seed))
    brain.start(0.0)
    gone = fly(brain, 0, 60, to_hold_then_wait(1300.0), targets_at=lambda t: np.array(TARGETS[:1] if t > 15 else
                                                                                        TARGETS))
    assert not brain.holding(0)
    why = [w for r in brain.replans for w in r.reasons if w.startswith("agent 0 released to target 0")]
    assert why and "target 1 vanished" in why[0], why
    assert [o for o in gone if o.agent == 0 and o.target_id == 0]


def test_the_hold_loiter_keeps_clear_of_obstacles(write_scenario):
    """A block across the straight path where the hold would be: the hold moves back along the
    path to where its loiter circle and centre are clear of blocked cells."""
    sc = scenario(write_scenario, order="strict", obstacles="[[1100.0, 150.0, 1400.0, 500.0]]")
    brain = Brain(sc, rng=np.random.default_rng(0))
    (order,) = [o for o in brain.start(0.0) if o.agent == 0]
    assert brain.holding(0) and order.target_id == 0
    assert order.loiter_note == "", order.loiter_note
    centre, r = order.waypoints[-1], order.loiter_radius_m
    a = np.linspace(0.0, 2.0 * math.pi, 360, endpoint=False)
    circle = np.column_stack([centre[0] + r * np.sin(a), centre[1] + r * np.cos(a)])
    geom = brain.grid.geometry
    assert not brain.grid.is_blocked(geom.world_to_cell(circle)).any()
    assert not brain.grid.is_blocked(geom.world_to_cell(centre))


@pytest.mark.parametrize("seed", [0, 1, 2])
def test_losing_the_important_targets_agent_releases_the_others(write_scenario, seed):
    """Agent 1 (on the important target) goes silent at t = 20, telemetry and detections: once
    it is declared lost, agent 0 is the only one left and stops holding."""
    brain = Brain(scenario(write_scenario, order="strict"), rng=np.random.default_rng(seed))
    brain.start(0.0)
    at = to_hold_then_wait(1300.0)
    fly(brain, 0, 20, at)
    for k in range(21, 61):
        t = float(k)
        x, y = at(0, t)
        brain.on_vehicle_state(VehicleState(0, t, x, y, EAST))
        brain.on_scan(ScanInput(t, k, np.vstack([[x, y], TARGETS])))
    assert 1 in brain.lost and not brain.holding(0)
    # Target 1 (priority 3) has no agent left: the weighted assignment sends agent 0 to it.
    why = [w for r in brain.replans for w in r.reasons if w.startswith("agent 0 ")][1:]
    assert why and why[0] == "agent 0 no longer holds: its new target 1 waits for no other", why
    assert brain.assignment.get(0) == 1


def test_priority_holds_words_and_chain():
    """The hold state on its own: three priorities in a chain, a target left without an
    agent, the bound."""
    prio = {0: 1.0, 1: 3.0, 2: 2.0}.get
    holds = PriorityHolds(hold_m=400.0, max_s=100.0)
    live = {0, 1, 2}
    why = holds.update(0.0, {0: 0, 1: 1, 2: 2}, captured=set(), live_ids=live, priority_of=prio)
    assert {a: h.waits_for for a, h in holds.held.items()} == {0: (1, 2), 2: (1,)}
    assert why[0] == ("agent 0 holds 400 m short of target 0 (priority 1) until targets 1 (priority 3), "
                      "2 (priority 2) are reached (priority_order strict)")
    # Target 1 reached: agent 2 goes, agent 0 waits on for target 2.
    why = holds.update(10.0, {0: 0, 1: 1, 2: 2}, captured={1}, live_ids=live, priority_of=prio)
    assert why == {2: "agent 2 released to target 2: target 1 reached"} and holds.held[0].waits_for == (2,)
    # Agent 2 lost: target 2 has no agent; a reached target stays reached with its agent gone too.
    why = holds.update(20.0, {0: 0}, captured=set(), live_ids=live, priority_of=prio)
    assert why == {0: "agent 0 released to target 0: target 2 left without an agent"} and not holds.held
    # A new, more important target: held again, until the bound from its first hold.
    assert holds.update(30.0, {0: 0, 3: 2}, captured=set(), live_ids=live, priority_of=prio)[0].startswith(
        "agent 0 holds")
    assert not holds.changing(99.0, {0: 0, 3: 2}, captured=set(), live_ids=live, priority_of=prio)
    assert holds.changing(100.0, {0: 0, 3: 2}, captured=set(), live_ids=live, priority_of=prio)
    why = holds.update(100.0, {0: 0, 3: 2}, captured=set(), live_ids=live, priority_of=prio)
    assert why == {0: "agent 0 released to target 0: held 100 s, the bound (priority_hold_max_s 100 s)"}
    assert not holds.update(150.0, {0: 0, 3: 2}, captured=set(), live_ids=live, priority_of=prio)
