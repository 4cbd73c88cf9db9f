"""Assignment = brute force on every matrix shape up to 6x6, every count policy."""

import itertools
import math

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from planner.assignment import InfeasibleAssignmentError, assign_targets


def _kept_targets(cost, n_keep):
    """Targets "drop-farthest" keeps, found by checking every subset of ``n_keep`` targets.

    The documented rule: every dropped target is farther from its nearest agent than every
    kept one (unreachable counts as farthest; at equal distance the larger index goes).
    Exactly one subset satisfies it.
    """
    m = cost.shape[1]
    nearest = [min(cost[:, j]) for j in range(m)]

    def farther(d, j):  # is target d to be dropped before target j?
        return nearest[d] > nearest[j] or (nearest[d] == nearest[j] and d > j)

    valid = [kept for kept in itertools.combinations(range(m), n_keep)
             if all(farther(d, j) for d in set(range(m)) - set(kept) for j in kept)]
    assert len(valid) == 1, valid
    return valid[0]


def _matchings(cost, agents, targets):
    """Every injective partial map from ``agents`` to ``targets`` over finite pairs, as pair lists."""
    if not agents:
        yield []
        return
    a, rest = agents[0], agents[1:]
    yield from _matchings(cost, rest, targets)  # agent a takes nothing
    for t in targets:
        if math.isfinite(cost[a, t]):
            for tail in _matchings(cost, rest, [u for u in targets if u != t]):
                yield [(a, t)] + tail


def brute_force(cost, spare_agents, extra_targets):
    """The documented objective by exhaustive search: (number of finite pairs, total cost).

    Among the allowed targets, the one-to-one assignment with the most finite pairs, then
    the least total; with more agents than targets and ``"closest"``, every agent left
    without a pair that can reach some target adds its cheapest target.
    """
    n, m = cost.shape
    targets = list(range(m))
    if m > n and extra_targets == "drop-farthest":
        targets = list(_kept_targets(cost, n))
    best = max(_matchings(cost, list(range(n)), targets), key=lambda ps: (len(ps), -sum(cost[a, t] for a, t in ps)))
    total = sum(cost[a, t] for a, t in best)
    if n > m and spare_agents == "closest":
        matched = {a for a, _ in best}
        total += sum(min(cost[a]) for a in range(n) if a not in matched and np.isfinite(cost[a]).any())
    return len(best), total


@st.composite
def matrices(draw):
    n = draw(st.integers(1, 6))
    m = draw(st.integers(1, 6))
    seed = draw(st.integers(0, 2**32 - 1))
    p_inf = draw(st.sampled_from([0.0, 0.2, 0.5]))
    rng = np.random.default_rng(seed)
    cost = rng.uniform(10.0, 1000.0, (n, m))
    cost[rng.random((n, m)) < p_inf] = np.inf
    if not np.isfinite(cost).any():
        cost[rng.integers(n), rng.integers(m)] = 42.0
    return cost


POLICIES = [(s, e) for s in ("closest", "loiter") for e in ("optimal", "drop-farthest")]


@settings(max_examples=120, deadline=None)
@given(matrices(), st.sampled_from(POLICIES))
def test_matches_brute_force(cost, policy):
    spare, extra = policy
    result = assign_targets(cost, spare_agents=spare, extra_targets=extra)
    n_pairs, total = brute_force(cost, spare, extra)
    t = result.target_of_agent
    chosen = np.flatnonzero(t >= 0)
    assert np.all(np.isfinite(cost[chosen, t[chosen]])), "an unreachable pair was assigned"
    assert result.total_cost == pytest.approx(total, rel=1e-12, abs=1e-9)
    n, m = cost.shape
    distinct = len(set(t[chosen].tolist()))
    assert distinct == n_pairs  # every target at most once among the Hungarian pairs
    if n > m and spare == "closest":
        # Every agent that can reach something has a target, and of the agents sharing a
        # target all but (at most) its one-to-one partner are spares at their closest target.
        assert set(chosen.tolist()) == set(np.flatnonzero(np.isfinite(cost).any(axis=1)).tolist())
        for j in set(t[chosen].tolist()):
            sharing = chosen[t[chosen] == j]
            assert sum(cost[a, j] > cost[a].min() for a in sharing) <= 1, (j, sharing)
    else:
        # Nobody but the one-to-one pairs has a target.
        assert len(chosen) == n_pairs
    assigned = set(t[chosen].tolist())
    assert result.unassigned_targets == tuple(j for j in range(m) if j not in assigned)


def test_square_hand_case():
    cost = np.array([[4.0, 1.0, 3.0], [2.0, 0.0, 5.0], [3.0, 2.0, 2.0]])
    r = assign_targets(cost)
    assert r.target_of_agent.tolist() == [1, 0, 2] and r.total_cost == 5.0


def test_spare_agents_go_to_their_closest_target_or_loiter():
    cost = np.array([[1.0, 9.0], [9.0, 1.0], [2.0, 3.0]])
    assert assign_targets(cost, spare_agents="closest").target_of_agent.tolist() == [0, 1, 0]
    assert assign_targets(cost, spare_agents="loiter").target_of_agent.tolist() == [0, 1, -1]


def test_drop_farthest_leaves_out_the_far_targets():
    # Target 2 is far from both agents; "optimal" still may use it, "drop-farthest" never.
    cost = np.array([[1.0, 5.0, 50.0], [1.5, 60.0, 55.0]])
    opt = assign_targets(cost, extra_targets="optimal")
    assert opt.target_of_agent.tolist() == [1, 0] and opt.unassigned_targets == (2,)
    cost2 = np.array([[1.0, 50.0, 40.0], [2.0, 60.0, 3.0]])
    assert assign_targets(cost2, extra_targets="optimal").target_of_agent.tolist() == [0, 2]
    drop = assign_targets(np.array([[1.0, 30.0, 40.0], [2.0, 35.0, 1.0]]), extra_targets="drop-farthest")
    # Nearest distances per target: 1, 30, 1 -> target 1 is dropped.
    assert 1 in drop.unassigned_targets and drop.target_of_agent.tolist() == [0, 2]
    # Targets 1 and 2 are both 5 from their nearest agent: the larger index is dropped.
    # (Random costs never tie, so the property-based test cannot see this rule.)
    tie = assign_targets(np.array([[1.0, 5.0, 5.0], [2.0, 8.0, 9.0]]), extra_targets="drop-farthest")
    assert tie.target_of_agent.tolist() == [1, 0] and tie.unassigned_targets == (2,)


def test_unreachable_pairs_are_never_chosen_and_all_unreachable_is_an_error():
    cost = np.array([[np.inf, 3.0], [np.inf, 1.0]])
    r = assign_targets(cost, spare_agents="loiter")
    assert r.target_of_agent.tolist() in ([-1, 1], [1, -1]) and r.target_of_agent.tolist() == [-1, 1]
    assert r.unassigned_targets == (0,)
    with pytest.raises(InfeasibleAssignmentError, match="no agent can reach any target"):
        assign_targets(np.full((2, 2), np.inf))


def test_bad_input():
    with pytest.raises(ValueError, match="non-negative"):
        assign_targets(np.array([[np.nan]]))
    with pytest.raises(ValueError, match="spare_agents"):
        assign_targets(np.ones((2, 1)), spare_agents="nearest")
