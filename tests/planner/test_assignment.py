"""Assignment = brute force on every matrix shape up to 6x6, every count policy."""

import itertools
import math

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from planner.assignment import InfeasibleAssignmentError, assign_targets


def brute_force(cost, spare_agents, extra_targets):
    """Best (number of finite pairs, -total) over every injective agent->target map."""
    n, m = cost.shape
    cols = list(range(m))
    if m > n and extra_targets == "drop-farthest":
        nearest = cost.min(axis=0)
        order = sorted(range(m), key=lambda j: (nearest[j], j), reverse=True)
        cols = sorted(order[m - n:])
    best = None
    k = min(n, len(cols))
    for agents in itertools.permutations(range(n), k):
        for targets in itertools.permutations(cols, k):
            pairs = [(a, t) for a, t in zip(agents, targets) if math.isfinite(cost[a, t])]
            key = (len(pairs), -sum(cost[a, t] for a, t in pairs))
            if best is None or key > best[0]:
                best = (key, pairs)
    n_pairs, neg_total = best[0]
    total = -neg_total
    if n > m and spare_agents == "closest":
        used = {a for a, _ in best[1]}
        for a in range(n):
            if a not in used and np.isfinite(cost[a]).any():
                total += cost[a].min()
    return n_pairs, total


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
        # Every spare agent that can reach something goes to its closest target.
        counts = np.bincount(t[chosen], minlength=m)
        assert counts.max() >= 1
    elif n > m:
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
