"""Target priorities (objective "weighted-time"): hand cases, brute force, properties, refusals."""

import copy
import itertools
import math
from pathlib import Path

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from gcs.scenario import parse_scenario
from planner.assignment import assign_targets, objective_cost, unserved_charge
from planner.mission import PlannerConfig, TargetSpec
from planner.schema import ScenarioError, load_toml

BASE = load_toml(Path(__file__).parents[2] / "scenarios" / "paper-horizontal.toml")
POLICIES = [(s, e) for s in ("closest", "loiter") for e in ("optimal", "drop-farthest")]


def weighted(cost, priority, **kw):
    return assign_targets(cost, objective="weighted-time", priority=priority, **kw)


# -- hand-computed cases ------------------------------------------------------------------
def test_the_important_target_gets_the_agent_that_reaches_it_soonest():
    # Agent 0 reaches both targets in 100 s; agent 1 target 0 in 120 s, target 1 in 130 s.
    cost = np.array([[100.0, 100.0], [120.0, 130.0]])
    # "time": 100 + 120 = 220 < 100 + 130 = 230: agent 0 takes target 1.
    assert assign_targets(cost).target_of_agent.tolist() == [1, 0]
    # Target 0 of priority 3: 3*100 + 130 = 430 < 100 + 3*120 = 460: agent 0 takes target 0.
    r = weighted(cost, [3.0, 1.0])
    assert r.target_of_agent.tolist() == [0, 1]
    assert r.total_cost == 230.0        # the unweighted cost of the pairs chosen


def test_with_more_targets_than_agents_the_important_one_is_served():
    cost = np.array([[100.0, 300.0]])
    assert assign_targets(cost).target_of_agent.tolist() == [0]
    # H = 2 * 300 + 1 = 601. Serving 0: 1*100 + 3*601 = 1903; serving 1: 3*300 + 1*601 = 1501.
    assert unserved_charge(cost) == 601.0
    r = weighted(cost, [1.0, 3.0])
    assert r.target_of_agent.tolist() == [1] and r.unassigned_targets == (0,)
    # Priorities closer than 2:1 trade against time: 100 + 1.2*601 = 821.2 < 1.2*300 + 601 = 961.
    assert weighted(cost, [1.0, 1.2]).target_of_agent.tolist() == [0]


def test_spare_agents_go_to_the_important_target():
    # Agents 0 and 1 sit on targets 0 and 1; agent 2 is the spare, closer to target 0.
    cost = np.array([[100.0, 400.0], [400.0, 100.0], [150.0, 300.0]])
    assert assign_targets(cost).target_of_agent.tolist() == [0, 1, 0]
    # H = 801. The spare: target 0 is 1*(150 - 801) = -651, target 1 is 3*(300 - 801) = -1503.
    assert weighted(cost, [1.0, 3.0]).target_of_agent.tolist() == [0, 1, 1]
    assert weighted(cost, [1.0, 3.0], spare_agents="loiter").target_of_agent.tolist() == [0, 1, -1]
    # Equal priorities: the paper's closest target.
    assert weighted(cost, [2.0, 2.0]).target_of_agent.tolist() == [0, 1, 0]


def test_drop_farthest_drops_the_least_valuable_targets():
    cost = np.array([[100.0, 200.0, 300.0]])
    assert assign_targets(cost, extra_targets="drop-farthest").target_of_agent.tolist() == [0]
    # H = 601; column minima of w (T - H): -501, -401, 3 * -301 = -903: keep target 2.
    r = weighted(cost, [1.0, 1.0, 3.0], extra_targets="drop-farthest")
    assert r.target_of_agent.tolist() == [2] and r.unassigned_targets == (0, 1)


def test_objective_cost_values_and_refusals():
    cost = np.array([[10.0, np.inf], [20.0, 30.0]])
    w = objective_cost(cost, objective="weighted-time", priority=[1.0, 2.0])
    np.testing.assert_array_equal(w, [[10.0 - 61.0, np.inf], [20.0 - 61.0, 2.0 * (30.0 - 61.0)]])
    assert np.array_equal(objective_cost(cost), cost)
    assert np.array_equal(objective_cost(cost, objective="weighted-time", priority=[4.0, 4.0]), cost)
    with pytest.raises(ValueError, match="objective"):
        objective_cost(cost, objective="fastest")
    for bad in ([1.0], [1.0, 0.0], [1.0, -2.0], [1.0, math.nan], [1.0, math.inf]):
        with pytest.raises(ValueError, match="priority"):
            weighted(cost, bad)
    with pytest.raises(ValueError, match="unserved_cost"):
        weighted(cost, [1.0, 2.0], unserved_cost=25.0)


# -- brute force --------------------------------------------------------------------------
def _matchings(cost, agents, targets):
    """Every injective partial map from ``agents`` to ``targets`` over finite pairs."""
    if not agents:
        yield []
        return
    a, rest = agents[0], agents[1:]
    yield from _matchings(cost, rest, targets)
    for t in targets:
        if math.isfinite(cost[a, t]):
            for tail in _matchings(cost, rest, [u for u in targets if u != t]):
                yield [(a, t)] + tail


def _kept(work, n_keep):
    """The documented drop rule by subsets: every dropped target has a larger column minimum
    of the objective's cost than every kept one (ties: the larger index dropped)."""
    m = work.shape[1]
    low = [min(work[:, j]) for j in range(m)]
    valid = [k for k in itertools.combinations(range(m), n_keep)
             if all(low[d] > low[j] or (low[d] == low[j] and d > j) for d in set(range(m)) - set(k) for j in k)]
    assert len(valid) == 1
    return list(valid[0])


def brute_force(cost, w, spare, extra):
    """The documented two stages by exhaustive search: among the one-to-one assignments with
    the most finite pairs, the least sum of w_j (T_ij - H); then each spare agent that can
    reach a target adds its least w_j (T_ij - H). Returns (pairs, objective value)."""
    n, m = cost.shape
    h = unserved_charge(cost)
    work = np.where(np.isfinite(cost), w[None, :] * (np.where(np.isfinite(cost), cost, 0) - h), np.inf)
    targets = _kept(work, n) if m > n and extra == "drop-farthest" else list(range(m))
    best = min(_matchings(cost, list(range(n)), targets), key=lambda ps: (-len(ps), sum(work[a, t] for a, t in ps)))
    value = sum(work[a, t] for a, t in best)
    if n > m and spare == "closest":
        matched = {a for a, _ in best}
        value += sum(min(work[a]) for a in range(n) if a not in matched and np.isfinite(cost[a]).any())
    return best, value


@st.composite
def problems(draw, *, equal=False):
    n = draw(st.integers(1, 5))
    m = draw(st.integers(1, 5))
    rng = np.random.default_rng(draw(st.integers(0, 2**32 - 1)))
    cost = rng.uniform(10.0, 1000.0, (n, m))
    cost[rng.random((n, m)) < draw(st.sampled_from([0.0, 0.2, 0.5]))] = np.inf
    if not np.isfinite(cost).any():
        cost[rng.integers(n), rng.integers(m)] = 42.0
    if equal:
        w = np.full(m, draw(st.sampled_from([1.0, 0.25, 3.0, 7.5])))
    else:
        w = rng.choice([0.5, 1.0, 1.5, 3.0, 10.0], size=m)
    return cost, w


@settings(max_examples=150, deadline=None)
@given(problems(), st.sampled_from(POLICIES))
def test_weighted_matches_brute_force(problem, policy):
    cost, w = problem
    spare, extra = policy
    r = weighted(cost, w, spare_agents=spare, extra_targets=extra)
    best, value = brute_force(cost, w, spare, extra)
    t = r.target_of_agent
    chosen = np.flatnonzero(t >= 0)
    assert np.all(np.isfinite(cost[chosen, t[chosen]]))
    assert len(set(t[chosen].tolist())) == len(best)
    work = objective_cost(cost, objective="weighted-time", priority=w)
    if (w == w[0]).all():
        # Equal priorities: the cost itself (the "time" objective) and its own brute force.
        h = unserved_charge(cost)
        work = np.where(np.isfinite(cost), w[0] * (cost - h), np.inf)
    assert float(work[chosen, t[chosen]].sum()) == pytest.approx(value, rel=1e-9, abs=1e-6)
    n, m = cost.shape
    if not (n > m and spare == "closest"):
        assert len(chosen) == len(best)       # nobody but the one-to-one pairs has a target


@settings(max_examples=150, deadline=None)
@given(problems())
def test_served_targets_minimise_the_objective_in_its_own_form(problem):
    """sum over served of w T + H * sum over unserved of w, over every assignment of the
    most finite pairs: the per-pair form the code solves is that, less a constant."""
    cost, w = problem
    n, m = cost.shape
    h = unserved_charge(cost)
    r = weighted(cost, w, spare_agents="loiter")

    def own(pairs):
        served = {t for _, t in pairs}
        return sum(w[t] * cost[a, t] for a, t in pairs) + h * sum(w[j] for j in range(m) if j not in served)

    matchings = list(_matchings(cost, list(range(n)), list(range(m))))
    most = max(len(p) for p in matchings)
    best = min(own(p) for p in matchings if len(p) == most)
    assert own(r.pairs()) == pytest.approx(best, rel=1e-9)


@settings(max_examples=200, deadline=None)
@given(problems(equal=True), st.sampled_from(POLICIES))
def test_equal_priorities_are_the_time_objective_exactly(problem, policy):
    cost, w = problem
    spare, extra = policy
    a = assign_targets(cost, spare_agents=spare, extra_targets=extra)
    b = weighted(cost, w, spare_agents=spare, extra_targets=extra)
    assert a.target_of_agent.tolist() == b.target_of_agent.tolist()
    assert a.unassigned_targets == b.unassigned_targets and a.total_cost == b.total_cost


@settings(max_examples=200, deadline=None)
@given(problems())
def test_a_target_of_more_than_twice_the_priority_is_never_left_for_a_lesser_one(problem):
    """No agent serves a target while it could serve an unserved one of more than twice its
    priority (the swap would lower the objective, whatever the times)."""
    cost, w = problem
    for spare in ("closest", "loiter"):
        t = weighted(cost, w, spare_agents=spare).target_of_agent
        served = set(t[t >= 0].tolist())
        for agent, j in enumerate(t):
            if j < 0:
                continue
            for u in set(range(cost.shape[1])) - served:
                assert not (np.isfinite(cost[agent, u]) and w[u] > 2.0 * w[j]), (agent, j, u)


@settings(max_examples=100, deadline=None)
@given(problems(), st.integers(0, 2**16))
def test_objective_does_not_depend_on_the_priorities_scale_or_the_target_order(problem, seed):
    cost, w = problem
    n, m = cost.shape
    base = weighted(cost, w)
    h = unserved_charge(cost)
    work = objective_cost(cost, objective="weighted-time", priority=w)
    value = float(work[base.target_of_agent >= 0, base.target_of_agent[base.target_of_agent >= 0]].sum())
    # Scaled priorities: the same objective up to the factor.
    scaled = weighted(cost, 4.0 * w).target_of_agent
    s_value = float(work[scaled >= 0, scaled[scaled >= 0]].sum())
    assert s_value == pytest.approx(value, rel=1e-9, abs=1e-6)
    # Targets in another order: the same objective value.
    perm = np.random.default_rng(seed).permutation(m)
    other = weighted(cost[:, perm], w[perm], unserved_cost=h).target_of_agent
    o_value = float(sum(work[a, perm[j]] for a, j in enumerate(other) if j >= 0))
    assert o_value == pytest.approx(value, rel=1e-9, abs=1e-6)


# -- the scenario keys --------------------------------------------------------------------
def _doc(**changes):
    doc = copy.deepcopy(BASE)
    for path, value in changes.items():
        node = doc
        keys = path.split("__")
        for k in keys[:-1]:
            node = node[int(k)] if k.isdigit() else node[k]
        node[keys[-1]] = value
    return doc


def test_priority_keys_arrive_typed_with_defaults():
    sc = parse_scenario(copy.deepcopy(BASE))
    assert [t.priority for t in sc.mission.targets] == [1.0] * 5
    assert sc.planner.objective == "time" and sc.planner.unknown_target_priority == 1.0
    sc = parse_scenario(_doc(targets__1__priority=3, planner__objective="weighted-time",
                             planner__unknown_target_priority=2.5))
    assert [t.priority for t in sc.mission.targets] == [1.0, 3.0, 1.0, 1.0, 1.0]
    assert sc.planner.objective == "weighted-time" and sc.planner.unknown_target_priority == 2.5


@pytest.mark.parametrize("path,value,key,message", [
    ("targets__1__priority", 0.0, "targets[1].priority", "must be > 0"),
    ("targets__1__priority", -2, "targets[1].priority", "must be > 0"),
    ("targets__3__priority", math.nan, "targets[3].priority", "must be finite"),
    ("targets__3__priority", math.inf, "targets[3].priority", "must be finite"),
    ("targets__0__priority", "high", "targets[0].priority", "must be a number"),
    ("targets__0__priority", 2e6, "targets[0].priority", "must be <= 1e+06"),
    ("planner__objective", "fastest", "planner.objective", "must be one of 'time', 'weighted-time'"),
    ("planner__objective", 1, "planner.objective", "must be a string"),
    ("planner__unknown_target_priority", 0.0, "planner.unknown_target_priority", "must be > 0"),
    ("planner__unknown_target_priority", -1.0, "planner.unknown_target_priority", "must be > 0"),
    ("planner__unknown_target_priority", math.nan, "planner.unknown_target_priority", "must be finite"),
])
def test_bad_priority_keys_are_refused_by_name(path, value, key, message):
    with pytest.raises(ScenarioError) as exc:
        parse_scenario(_doc(**{path: value}))
    assert exc.value.key == key and message in str(exc.value), str(exc.value)


def test_dataclasses_refuse_bad_values_too():
    with pytest.raises(ValueError, match="priority"):
        TargetSpec(x=0.0, y=0.0, priority=0.0)
    with pytest.raises(ValueError, match="priority"):
        TargetSpec(x=0.0, y=0.0, priority=math.nan)
    with pytest.raises(ValueError, match="objective"):
        PlannerConfig(objective="fastest")
    with pytest.raises(ValueError, match="unknown_target_priority"):
        PlannerConfig(unknown_target_priority=-1.0)
