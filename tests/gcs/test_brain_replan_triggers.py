"""The brain's replan trigger, end to end: a target that appears, one that vanishes, and one
that drifts slowly each fire a replan with the right reason at the right time.

`planner.replan.replan_decision` is tested alone elsewhere; these tests drive
`gcs.brain.Brain` with scans and telemetry (the trackers, the target registry, the check
period and the plan basis all take part), and the last one goes through the offline runner.
"""

import math
import re

import numpy as np
import pytest

from gcs.brain import Brain, BrainConfig, ScanInput, VehicleState
from gcs.scenario import load_scenario
from lab.offline import run_offline

AGENTS = np.array([[300.0, 300.0], [300.0, 900.0]])
TARGETS = ((1700.0, 300.0, 0.0, 0.0), (1700.0, 900.0, 0.0, 0.0))
EAST = math.pi / 2


def make_brain(write_scenario, seed, *, extra="", edit=lambda text: text):
    path = write_scenario(agents=[tuple(a) for a in AGENTS], targets=TARGETS, density=0.0, clutter=1.0, extra=extra)
    path.write_text(edit(path.read_text()))
    sc = load_scenario(path)
    return Brain(sc, rng=np.random.default_rng([seed, 1]), config=BrainConfig()), sc


def fly(brain, rng, times, targets_at, *, sigma_m=10.0, clutter=1.0):
    """Scans at the given times: the two (still) agents, the targets ``targets_at(t)`` returns,
    Gaussian noise and Poisson clutter; telemetry of both agents before each scan."""
    for t in times:
        t = float(t)
        for i, xy in enumerate(AGENTS):
            brain.on_vehicle_state(VehicleState(i, t, float(xy[0]), float(xy[1]), EAST))
        det = np.vstack([AGENTS, np.asarray(targets_at(t), float).reshape(-1, 2)])
        det = det + rng.normal(0.0, sigma_m, det.shape)
        junk = rng.uniform([0.0, 0.0], [2000.0, 1200.0], (rng.poisson(clutter), 2))
        brain.on_scan(ScanInput(t, int(t), np.vstack([det, junk])))


def replans_citing(brain, pattern):
    return [r for r in brain.replans if any(re.fullmatch(pattern, why) for why in r.reasons)]


@pytest.mark.parametrize("seed", [0, 1])
def test_a_mission_target_born_later_triggers_a_replan_once_confirmed(write_scenario, seed):
    # Target 2 is in the scenario but only appears at t = 20 s: the initial plan does not
    # count it, and it counts once its track has lasted confirm_scans scans.
    t_birth = 20.0
    brain, sc = make_brain(write_scenario, seed, extra=f"[[targets]]\nx = 1000.0\ny = 600.0\nt_birth = {t_birth}\n")
    assert brain.start(0.0) and brain.replans[0].reasons == ("initial plan",)
    rng = np.random.default_rng(seed)
    still = [t[:2] for t in TARGETS]
    fly(brain, rng, range(1, 41), lambda t: still + ([[1000.0, 600.0]] if t >= t_birth else []))
    hits = replans_citing(brain, r"target 2 appeared")
    assert hits, [(r.t, r.reasons) for r in brain.replans]
    cfg, period = BrainConfig(), sc.planner.replan_period_s
    # Earliest: its third scan (t_birth + confirm_scans - 1); latest: a scan late for the
    # track to form, then the next check.
    assert t_birth + cfg.confirm_scans - 1 <= hits[0].t <= t_birth + cfg.confirm_scans + period
    assert not any("appeared" in why for r in brain.replans if r.t < t_birth for why in r.reasons)
    # Halfway between the agents it is worth an agent (762 m against 1400 m to the others):
    # the replan sends one there.
    assert 2 in dict(hits[0].assignments).values()


@pytest.mark.parametrize("seed", [0, 1, 2])
def test_an_unknown_target_found_by_adaptive_births_triggers_a_replan(write_scenario, seed):
    # Not in the scenario at all: only measurement-driven births can pick it up, and the
    # registry gives it a fresh id (2 or above; clutter-born tracks that never confirmed may
    # have used some ids first).
    brain, sc = make_brain(write_scenario, seed, edit=lambda text: text.replace(
        "[tracker.targets]\n", "[tracker.targets]\nadaptive_birth = true\n"))
    brain.start(0.0)
    rng = np.random.default_rng(seed)
    still = [t[:2] for t in TARGETS]
    t_appear, where = 20.0, np.array([1000.0, 600.0])
    fly(brain, rng, range(1, 36), lambda t: still + ([where] if t >= t_appear else []))
    hits = replans_citing(brain, r"target ([2-9]|\d\d+) appeared")
    assert hits, [(r.t, r.reasons) for r in brain.replans]
    assert all(r.t >= t_appear for r in replans_citing(brain, r"target \d+ appeared"))
    # An adaptive birth takes one scan more than a prior one (born from the measurement).
    cfg, period = BrainConfig(), sc.planner.replan_period_s
    assert t_appear + cfg.confirm_scans - 1 <= hits[0].t <= t_appear + cfg.confirm_scans + 1 + period
    new_id = int(re.search(r"target (\d+) appeared", " ".join(hits[0].reasons)).group(1))
    ids, xy, _ = brain.live_targets(hits[0].t)
    assert np.hypot(*(xy[ids.index(new_id)] - where)) < 40.0
    assert new_id in dict(hits[0].assignments).values()     # and it is worth an agent


@pytest.mark.parametrize("seed", [0, 1, 2])
def test_a_target_that_vanishes_triggers_a_replan_and_its_agent_is_retasked(write_scenario, seed):
    brain, sc = make_brain(write_scenario, seed)
    orders = brain.start(0.0)
    assert {o.agent: o.target_id for o in orders} == {0: 0, 1: 1}
    rng = np.random.default_rng(seed)
    t_stop = 30.0           # target 1 is not in the scans from here on
    fly(brain, rng, range(1, 51), lambda t: [TARGETS[0][:2]] + ([TARGETS[1][:2]] if t < t_stop else []))
    hits = replans_citing(brain, r"target 1 vanished")
    assert hits, [(r.t, r.reasons) for r in brain.replans]
    cfg, period = BrainConfig(), sc.planner.replan_period_s
    # Earliest: drop_scans scans without a track, the first at t_stop. Latest: the GLMB
    # keeps a missed track a scan or two while its existence decays (p_D = 0.95), then
    # drop_scans, then a check; one more period covers a coasting track picking up clutter.
    assert t_stop + cfg.drop_scans - 1 <= hits[0].t <= t_stop + cfg.drop_scans + 2 * period
    assert not replans_citing(brain, r"target \d+ vanished")[0].t < t_stop
    assert 1 not in dict(hits[0].assignments).values()
    # Agent 1 lost its target: it is sent to the one left (spares go to the closest target).
    retask = [o for o in brain.orders if o.agent == 1 and o.t == hits[0].t]
    assert retask and retask[0].target_id == 0 and "target 1 vanished" in retask[0].reason


def test_slow_drift_triggers_a_replan_once_its_total_passes_the_threshold(write_scenario):
    # Target 0 drifts west at 4 m/s from t = 20 s: 20 m per 5 s check, far below the 70 m
    # threshold (a non-default [planner] key, so the scenario's value must be the one used).
    # Target 1 circles fast enough (18 m/s, 89 m per check) to cause a replan at every
    # check; its agent alone gets a new mission each time. Target 0's basis stays where
    # the last plan for its agent left it (the nominal start), so its drift accumulates:
    # it crosses 70 m at t* = 20 + 70 / 4 = 37.5 s, the first check after that is 40 s. Then
    # its basis moves to its position at 40 s and the next crossing is 40 + 17.5 = 57.5 s.
    # If the basis were reset at every replan, target 0 would never trigger (20 m a check).
    v, t_start, radius, omega = 4.0, 20.0, 150.0, 0.12
    brain, sc = make_brain(write_scenario, 0, edit=lambda text: text.replace(
        "[planner]\n", "[planner]\nmove_threshold_m = 70.0\n"))
    threshold, period = sc.planner.move_threshold_m, sc.planner.replan_period_s
    assert (threshold, period) == (70.0, 5.0)
    assert v * period < threshold and radius * omega * period > threshold
    brain.start(0.0)

    def targets_at(t):
        x0 = TARGETS[0][0] - v * max(0.0, t - t_start)
        c = np.array(TARGETS[1][:2]) - [radius, 0.0]
        return [[x0, 300.0], c + radius * np.array([math.cos(omega * t), math.sin(omega * t)])]

    # A 2 m sensor (the filter still assumes 10 m): the estimates are then within a few
    # metres of the truth, well inside the 20 m a check moves, so the crossing check is the
    # one computed above and not a neighbour. The test is of the trigger, not the tracker.
    fly(brain, np.random.default_rng(7), range(1, 66), targets_at, sigma_m=2.0, clutter=0.5)
    others = [r.t for r in replans_citing(brain, r"target 1 moved \d+ m")]
    assert len(others) >= 10, "target 1 should replan at (almost) every check"
    hits = replans_citing(brain, r"target 0 moved \d+ m")
    assert len(hits) >= 2, [(r.t, r.reasons) for r in brain.replans]
    t_cross = t_start + threshold / v
    assert t_cross <= hits[0].t <= t_cross + period
    assert any(r < hits[0].t for r in others), "replans in between must not reset target 0's basis"
    t_cross2 = hits[0].t + threshold / v
    assert t_cross2 <= hits[1].t <= t_cross2 + period
    for r in hits:
        moved = float(re.search(r"target 0 moved (\d+) m", " ".join(r.reasons)).group(1))
        assert threshold <= moved < threshold + v * period + 10.0
    # Agent 0 was sent a mission at the first of those replans and at no other replan; at a
    # later one only if its aim point moved at least the threshold (docs/brain.md: the
    # velocity estimate that placed the first aim overshot, so the second moves it less).
    sent = [o.t for o in brain.orders if o.agent == 0 and o.plan_index > 0]
    assert sent[:1] == [hits[0].t] and set(sent) <= {r.t for r in hits}, (sent, [r.t for r in hits])


def test_offline_run_replans_for_a_target_born_later_and_one_that_dies(write_scenario):
    # Target 0 is still; target 1 appears at t = 20 s halfway to the agents; target 2 (agent
    # 1's at the start) dies at t = 30 s. Both events come long before the agents (25 m/s,
    # 1.7 km away) can reach anything, so the run cannot end before them.
    t_birth, t_death = 20.0, 30.0
    extra = (f"[[targets]]\nx = 1100.0\ny = 900.0\nt_birth = {t_birth}\n\n"
             f"[[targets]]\nx = 1800.0\ny = 900.0\nt_death = {t_death}\n\n")
    path = write_scenario(agents=((100.0, 300.0), (100.0, 900.0)), targets=((1800.0, 300.0, 0.0, 0.0),), extra=extra)
    run = run_offline(path, seed=2, keep_history=False)
    first = {o.agent: o.target_id for o in run.orders if o.plan_index == 0}
    assert first == {0: 0, 1: 2}, "the initial plan counts the targets present at t = 0"
    replans = [e for e in run.events if e["kind"] == "replan"]
    reasons = [(e["t"], why) for e in replans for why in e["reasons"]]
    cfg = BrainConfig()
    period = load_scenario(path).planner.replan_period_s
    appeared = [t for t, why in reasons if why == "target 1 appeared"]
    vanished = [t for t, why in reasons if why == "target 2 vanished"]
    assert appeared and t_birth + cfg.confirm_scans - 1 <= appeared[0] <= t_birth + cfg.confirm_scans + 1 + period
    assert vanished and t_death + cfg.drop_scans - 1 <= vanished[0] <= t_death + cfg.drop_scans + 2 * period
    # Nobody is sent to the dead target after that replan, and the mission completes on
    # the two that are left.
    assert all(o.target_id != 2 for o in run.orders if o.t >= vanished[0])
    assert any(o.target_id == 1 for o in run.orders if o.t >= appeared[0])
    assert run.metrics["completed"], run.metrics
