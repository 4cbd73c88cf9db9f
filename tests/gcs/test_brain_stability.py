"""Stable decisions (`gcs.brain.stability` and the brain's use of it): an assignment that does
not flip when its costs move by noise, a real improvement that does switch, the turn cost of
a switch, and missions sent again only when the path changed.

The brain-level tests plan on a truth oracle (as ``--truth-planning`` does) with seeded noise
added to it, so what reaches the decisions is controlled exactly; the trackers still run.
"""

import math
from pathlib import Path

import numpy as np
import pytest

from gcs.brain import Brain, BrainConfig, ScanInput, VehicleState
from gcs.brain.stability import (
    keep_or_switch,
    path_change,
    path_distance_m,
    remaining_path,
    repair_kept,
    switch_cost_s,
    truncate_path,
    turn_time_s,
)
from gcs.scenario import load_scenario
from lab.offline import run_offline
from planner.assignment import assign_targets
from planner.mission import turn_radius_m

ROOT = Path(__file__).resolve().parents[2]
EAST = math.pi / 2
SPEED = 25.0
RADIUS = float(turn_radius_m(SPEED, 45.0))      # 63.7 m: the scenarios' 25 m/s and 45 degree bank


# -- the turn cost --------------------------------------------------------------------------
def test_turn_cost_of_a_hand_worked_case():
    # 25 m/s at 45 degrees of bank: R = u^2 / (g tan 45) = 625 / 9.80665 = 63.73 m. Heading
    # north, an aim due east is a quarter turn: R * pi / 2 / u = 4.004 s; due south a half
    # turn, 8.008 s; straight ahead nothing. Heading 350 degrees, an aim on a bearing of 10
    # degrees is 20 degrees away the short way (not 340): 0.890 s.
    assert RADIUS == pytest.approx(63.732, abs=1e-3)
    aims = np.array([[[1000.0, 0.0], [0.0, -1000.0], [0.0, 1000.0], [1000.0 * math.sin(math.radians(10.0)),
                                                                    1000.0 * math.cos(math.radians(10.0))]]])
    t = turn_time_s([[0.0, 0.0]], [0.0], aims[:, :3], [SPEED], [RADIUS])
    np.testing.assert_allclose(t, [[RADIUS * math.pi / 2 / SPEED, RADIUS * math.pi / SPEED, 0.0]], rtol=1e-12)
    np.testing.assert_allclose(t, [[4.004, 8.008, 0.0]], atol=1e-3)
    t_wrap = turn_time_s([[0.0, 0.0]], [math.radians(350.0)], aims[:, 3:], [SPEED], [RADIUS])
    assert t_wrap[0, 0] == pytest.approx(RADIUS * math.radians(20.0) / SPEED, rel=1e-9)
    assert t_wrap[0, 0] == pytest.approx(0.890, abs=1e-3)


def test_the_turn_is_charged_only_to_agents_that_change_target():
    # Agent 0 keeps target 0 (no turn charged) and would turn 4 s for target 1; agent 1 had
    # no target, so every target is a change for it.
    flight = np.array([[100.0, 120.0], [130.0, 90.0]])
    turn = np.array([[3.0, 4.0], [5.0, 6.0]])
    np.testing.assert_allclose(switch_cost_s(flight, turn, [0, -1]), [[100.0, 124.0], [135.0, 96.0]])
    # Swapping two agents that keep their targets is charged both turns.
    swap = keep_or_switch([1, 0], [0, 1], switch_cost_s(flight, turn, [0, 1]), flight, gain_s=0.0, margin=0.0)
    assert swap.gain_s == pytest.approx((100.0 + 90.0) - (120.0 + 4.0 + 130.0 + 5.0))


# -- the assignment -------------------------------------------------------------------------
def lanes(n, *, range_m=8000.0):
    """n agents in a column at x = 0 flying east, n targets ``range_m`` east in lanes 200 m apart:
    the lanes' assignment is optimal, and swapping neighbours costs well under a second."""
    agents = np.column_stack([np.zeros(n), 200.0 * np.arange(n)])
    targets = np.column_stack([np.full(n, range_m), 200.0 * np.arange(n) + 20.0])
    flight = np.hypot(*(targets[None, :, :] - agents[:, None, :]).transpose(2, 0, 1)) / SPEED
    aim = np.broadcast_to(targets[None], (n, n, 2))
    turn = turn_time_s(agents, np.full(n, EAST), aim, np.full(n, SPEED), np.full(n, RADIUS))
    return flight, turn


@pytest.mark.parametrize("seed", range(8))
def test_a_swarm_assignment_does_not_flip_when_its_costs_move_by_noise(seed):
    # 30 agents 8 km (320 s) from their targets; every pair's flight time moves by up to
    # +-5 s (125 m: grid artefacts, a moved lead point, an intercept point on a noisy
    # velocity). The noise reorders the optimum, but no reordering it can produce is worth
    # the switch, whatever the seed: against the kept (truly optimal) lanes a fresh
    # assignment can gain at most 2 x 5 s per agent it moves (turns only subtract), while the
    # default relative test asks 10 % of a moved agent's 320 s. The seeds are examples.
    n, bound = 30, 5.0
    flight, turn = lanes(n)
    noisy = flight + np.random.default_rng(seed).uniform(-bound, bound, flight.shape)
    previous = np.arange(n)
    cost = switch_cost_s(noisy, turn, previous)
    candidate = assign_targets(cost).target_of_agent
    assert (candidate != previous).sum() >= 2, "the noise should move the optimum, or this tests nothing"
    cfg = BrainConfig()
    kept = repair_kept(previous, cost, spare_agents="closest", extra_targets="optimal")
    choice = keep_or_switch(candidate, kept, cost, noisy, gain_s=cfg.reassign_gain_s, margin=cfg.switch_margin)
    assert not choice.switched and np.array_equal(choice.choice, previous)
    assert choice.gain_s <= 2 * bound * (candidate != previous).sum()
    # The absolute gain alone holds too when the moved agents' noise cannot add up to it.
    alone = keep_or_switch(candidate, kept, cost, noisy, gain_s=cfg.reassign_gain_s, margin=0.0)
    assert alone.switched == (alone.gain_s > cfg.reassign_gain_s)


@pytest.mark.parametrize("seed", range(4))
def test_an_agent_that_lost_its_target_is_given_another_without_reshuffling_the_swarm(seed):
    # The cause of scale-50x50's churn: one agent's target vanished (or fell out of reach),
    # the previous assignment then "covered fewer agents" than a fresh one and the fresh
    # one was taken whole, reshuffling near-equal lanes. Repaired, the kept assignment gives
    # that agent the target nobody has and the others keep theirs.
    n = 20
    flight, turn = lanes(n)
    rng = np.random.default_rng(seed)
    noisy = flight + rng.uniform(-5.0, 5.0, flight.shape)
    previous = np.arange(n)
    lost = int(rng.integers(n))
    previous[lost] = -1                     # its target was replaced by a new one, column `lost`
    cost = switch_cost_s(noisy, turn, previous)
    candidate = assign_targets(cost).target_of_agent
    kept = repair_kept(previous, cost, spare_agents="closest", extra_targets="optimal")
    assert kept[lost] == lost and np.array_equal(np.delete(kept, lost), np.delete(np.arange(n), lost))
    choice = keep_or_switch(candidate, kept, cost, noisy, gain_s=10.0, margin=0.1)
    assert np.array_equal(choice.choice, kept) and not choice.switched


def test_a_real_improvement_larger_than_the_gain_switches():
    flight = np.array([[100.0, 60.0], [60.0, 100.0]])     # swapping saves 80 s of flight
    turn = np.array([[0.0, 3.0], [3.0, 0.0]])              # and costs each agent a 3 s turn
    previous = np.array([0, 1])
    cost = switch_cost_s(flight, turn, previous)
    candidate = assign_targets(cost).target_of_agent
    np.testing.assert_array_equal(candidate, [1, 0])
    choice = keep_or_switch(candidate, previous, cost, flight, gain_s=10.0, margin=0.1)
    assert choice.switched and choice.gain_s == pytest.approx(80.0 - 2 * 3.0)
    np.testing.assert_array_equal(choice.choice, [1, 0])
    # Saving 8 s (2 s after the turns) is not worth it with a 10 s gain, nor 74 s with a 50 %
    # relative margin of the 200 s the two agents have left.
    near = np.array([[100.0, 96.0], [96.0, 100.0]])
    cost = switch_cost_s(near, turn, previous)
    assert not keep_or_switch([1, 0], previous, cost, near, gain_s=10.0, margin=0.1).switched
    assert not keep_or_switch([1, 0], previous, switch_cost_s(flight, turn, previous), flight, gain_s=10.0,
                              margin=0.5).switched
    # More coverage wins whatever it costs; less never does.
    cover = keep_or_switch([1, 0], [0, -1], cost, near, gain_s=1e6, margin=0.9)
    assert cover.switched and math.isinf(cover.gain_s)
    assert not keep_or_switch([1, -1], [0, 1], cost, near, gain_s=0.0, margin=0.0).switched


# -- paths ----------------------------------------------------------------------------------
def test_path_distance_is_the_largest_gap_either_way():
    a = np.array([[0.0, 0.0], [1000.0, 0.0]])
    assert path_distance_m(a, a + [0.0, 30.0]) == pytest.approx(30.0)
    # A path that goes on 200 m further is 200 m from the shorter one (its far end).
    assert path_distance_m(a, np.array([[0.0, 0.0], [1200.0, 0.0]])) == pytest.approx(200.0)
    # A 60 m bump on one side: 60 m, seen from the bumped path only.
    bump = np.array([[0.0, 0.0], [450.0, 0.0], [500.0, 60.0], [550.0, 0.0], [1000.0, 0.0]])
    assert path_distance_m(a, bump) == pytest.approx(60.0, abs=1e-6)


def test_the_flown_path_is_taken_from_the_aircraft_forward():
    flown = np.array([[0.0, 0.0], [1000.0, 0.0], [1000.0, 1000.0]])
    # 400 m along the first leg, 20 m off it: it flies on to the corner, then north.
    np.testing.assert_allclose(remaining_path(flown, [400.0, 20.0]), [[400.0, 20.0], [1000.0, 0.0], [1000.0, 1000.0]])
    np.testing.assert_allclose(remaining_path(flown, [1010.0, 300.0]), [[1010.0, 300.0], [1000.0, 1000.0]])
    np.testing.assert_allclose(truncate_path(flown, 1500.0), [[0.0, 0.0], [1000.0, 0.0], [1000.0, 500.0]])
    # The same mission planned again from further along is the same path.
    again = np.array([[400.0, 20.0], [1000.0, 0.0], [1000.0, 1000.0]])
    change = path_change(again, flown, [400.0, 20.0], window_m=1500.0)
    assert change.distance_m == pytest.approx(0.0, abs=1e-9) and change.aim_shift_m == 0.0
    assert not change.aim_moved(50.0)


def small_world(write_scenario, **cfg):
    """One agent flying east at 25 m/s from (300, 600); where its target is, ``world['target']``,
    set by the test (no motion: the aim is the target)."""
    path = write_scenario(agents=((300.0, 600.0),), targets=((1900.0, 600.0, 0.0, 0.0),), density=0.0, clutter=1.0)
    world = {"target": np.array([1900.0, 600.0])}

    def agent_at(t):
        return np.array([300.0 + SPEED * t, 600.0])

    def oracle(t):
        return ((0,), world["target"][None, :].copy(), np.zeros((1, 2)), agent_at(t)[None, :], np.array([EAST]),
                np.array([True]))

    brain = Brain(load_scenario(path), rng=np.random.default_rng(0), config=BrainConfig(**cfg), truth_oracle=oracle)
    return brain, world, agent_at


def fly(brain, times, agent_xy, targets_xy):
    orders = []
    for t in times:
        t = float(t)
        a = np.atleast_2d(agent_xy(t))
        for i, xy in enumerate(a):
            brain.on_vehicle_state(VehicleState(i, t, float(xy[0]), float(xy[1]), EAST))
        orders += brain.on_scan(ScanInput(t, int(t), np.vstack([a, np.atleast_2d(targets_xy(t))])))
    return orders


def test_a_path_that_moved_less_than_path_change_m_is_not_sent_and_one_that_moved_more_is(write_scenario):
    # A 20 s window (500 m) so the 1.6 km mission's aim is beyond it.
    brain, world, agent_at = small_world(write_scenario, path_window_s=20.0)
    assert len(brain.start(0.0)) == 1
    # At 6 s the target moves 60 m sideways: the trigger fires at the 10 s check (moved
    # >= 50 m), but 1.35 km away that turns the first 500 m of the path by about 60 x
    # 500 / 1350 = 22 m, less than path_change_m: the mission flown is kept.
    world["target"] = np.array([1900.0, 600.0])
    quiet = fly(brain, range(1, 6), agent_at, lambda t: world["target"])
    world["target"] = np.array([1900.0, 660.0])
    quiet += fly(brain, range(6, 15), agent_at, lambda t: world["target"])
    assert any("target 0 moved" in why for r in brain.replans for why in r.reasons)
    assert quiet == [], [o.reason for o in quiet]
    # At 15 s it moves to the north-east, 800 m away: the first 500 m now differ by some
    # 280 m, and turning now saves about 9 s over turning after them.
    world["target"] = np.array([1300.0, 1100.0])
    sent = fly(brain, range(15, 20), agent_at, lambda t: world["target"])
    assert len(sent) == 1 and sent[0].t == 15.0 and sent[0].target_id == 0
    np.testing.assert_allclose(sent[0].waypoints[-1], [1300.0, 1100.0], atol=1e-6)
    # At 20 s it is 360 m away, within the window, and at 25 s it comes 55 m towards the
    # agent: the path changes little (it ends 55 m sooner) but the aim moved more than the
    # move threshold while in the window, so the mission is sent.
    world["target"] = np.array([1150.0, 750.0])
    assert len(fly(brain, range(20, 25), agent_at, lambda t: world["target"])) == 1
    los = world["target"] - agent_at(25.0)
    world["target"] = world["target"] - 55.0 * los / np.hypot(*los)
    close = fly(brain, range(25, 30), agent_at, lambda t: world["target"])
    assert len(close) == 1 and close[0].t == 25.0, [(r.t, r.reasons) for r in brain.replans]


def test_a_kept_target_that_did_not_move_gets_no_mission_and_failed_uploads_still_do(write_scenario):
    brain, world, agent_at = small_world(write_scenario)
    brain.start(0.0)
    assert fly(brain, range(1, 6), agent_at, lambda t: world["target"]) == []
    brain.on_upload_failed(0, "TIMEOUT")
    again = fly(brain, range(6, 11), agent_at, lambda t: world["target"])
    assert len(again) == 1 and "did not reach it (TIMEOUT)" in again[0].reason


# -- a swarm through the brain ---------------------------------------------------------------
@pytest.mark.parametrize("seed", [0, 1, 2])
def test_a_swarm_on_noisy_estimates_keeps_its_targets(write_scenario, seed):
    # Six agents in lanes fly east at targets drifting west at 6 m/s (so the trigger fires
    # about every other check); the planner sees each target 10 m off and its velocity
    # 1 m/s off (an intercept point 30 m off), redrawn at every call.
    n = 6
    agents0 = np.column_stack([np.full(n, 100.0), 100.0 + 200.0 * np.arange(n)])
    targets0 = np.column_stack([np.full(n, 1900.0), 120.0 + 190.0 * np.arange(n)])
    path = write_scenario(agents=[tuple(a) for a in agents0], targets=[(x, y, -6.0, 0.0) for x, y in targets0],
                          density=0.0, clutter=1.0)
    rng = np.random.default_rng(seed)

    def truth(t):
        return agents0 + [SPEED * t, 0.0], targets0 + [-6.0 * t, 0.0]

    def oracle(t):
        a, g = truth(t)
        v = np.tile([-6.0, 0.0], (n, 1))
        return (tuple(range(n)), g + rng.normal(0.0, 10.0, g.shape), v + rng.normal(0.0, 1.0, v.shape), a,
                np.full(n, EAST), np.ones(n, bool))

    brain = Brain(load_scenario(path), rng=np.random.default_rng(seed), config=BrainConfig(), truth_oracle=oracle)
    first = {o.agent: o.target_id for o in brain.start(0.0)}
    assert first == {i: i for i in range(n)}
    orders = fly(brain, range(1, 41), lambda t: truth(t)[0], lambda t: truth(t)[1])
    assert len(brain.replans) >= 4, "the trigger should have fired a few times"
    assert all(o.target_id == o.agent for o in orders), [(o.t, o.agent, o.target_id) for o in orders]
    assert brain.assignment == first


# -- the measurement ------------------------------------------------------------------------
@pytest.mark.slow
def test_scale_50x50_keeps_its_assignment_and_sends_few_missions():
    # 50 agents 9.7 km from 50 targets drifting at 4.5 m/s, 50 clutter detections a scan,
    # 120 s of mission time (seed 1; docs/brain.md has the figures). Before this change:
    # 2.05 target switches per agent per minute (the whole swarm reassigned five times) and
    # 5.5 uploads per vehicle per minute; after: about 0.04 and 0.6, the 50 initial uploads
    # (0.5) included. The bounds are far from both.
    m = run_offline(ROOT / "scenarios" / "scale-50x50.toml", duration_s=120.0, keep_history=False).metrics
    assert m["target_switches_per_agent_min"] <= 0.2, m
    assert m["uploads_per_vehicle_min"] <= 2.0, m
