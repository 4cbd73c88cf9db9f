"""``[[targets]] known = false``: the simulator flies and senses the target, the ground
station's view of the scenario leaves it out (schema, the brain's first plan, its target
ids and births, the plan preview)."""

import copy
from pathlib import Path

import numpy as np
import pytest

from gcs.brain import Brain
from gcs.plan_preview import initial_plan
from gcs.scenario import parse_scenario
from planner.mission import TargetSpec
from planner.schema import ScenarioError, load_toml
from vehicle_sim.scenario import parse_sim_scenario
from vehicle_sim.world import World

BASE = load_toml(Path(__file__).parents[2] / "scenarios" / "paper-horizontal.toml")


def with_targets(*extra: dict, keep=(0, 1, 2, 3)) -> dict:
    """paper-horizontal with its targets ``keep`` and then ``extra`` ones."""
    doc = copy.deepcopy(BASE)
    doc["targets"] = [doc["targets"][j] for j in keep] + [dict(t) for t in extra]
    return doc


#: Born with the mission, so that a ground station that saw it would plan to it at once.
UNKNOWN_AT_START = {"x": 2800.0, "y": 1800.0, "vx": -10.0, "vy": 0.0, "known": False}


def test_known_defaults_to_true_and_false_is_read_by_both_programs():
    sim = parse_sim_scenario(with_targets(UNKNOWN_AT_START))
    assert [t.known for t in sim.mission.targets] == [True, True, True, True, False]
    assert all(t.known for t in parse_scenario(copy.deepcopy(BASE)).mission.targets)
    assert TargetSpec(x=0.0, y=0.0).known is True


@pytest.mark.parametrize("value", ["no", 0, 1.0])
def test_known_of_another_type_is_refused_naming_the_key(value):
    doc = with_targets({**UNKNOWN_AT_START, "known": value})
    for parse in (parse_scenario, parse_sim_scenario):
        with pytest.raises(ScenarioError, match=r"targets\[4\]\.known.*must be true or false"):
            parse(copy.deepcopy(doc))
    with pytest.raises(ValueError, match="known must be a boolean"):
        TargetSpec(x=0.0, y=0.0, known=1)


def test_unknown_targets_come_after_the_known_ones_and_one_is_known():
    # A known target after an unknown one would change the known one's id between the two views.
    doc = with_targets(UNKNOWN_AT_START, {"x": 2800.0, "y": 1400.0}, keep=(0, 1))
    with pytest.raises(ScenarioError, match=r"targets\[3\]\.known.*before every unknown one.*targets\[2\]"):
        parse_scenario(doc)
    with pytest.raises(ScenarioError, match=r"^targets: at least one \[\[targets\]\] table must be known"):
        parse_sim_scenario(with_targets(UNKNOWN_AT_START, keep=()))


def test_the_ground_station_sees_the_scenario_as_if_the_unknown_target_were_not_listed():
    with_unknown = parse_scenario(with_targets(UNKNOWN_AT_START))
    without = parse_scenario(with_targets())
    assert with_unknown.mission == without.mission
    assert len(with_unknown.mission.targets) == 4
    assert with_unknown.tracker_targets.births == without.tracker_targets.births
    assert len(with_unknown.tracker_targets.births) == 4
    # The document kept for the run folder is the whole file (the simulator's truth is in it).
    assert len(with_unknown.source["targets"]) == 5


def test_the_brain_and_the_plan_preview_never_get_the_unknown_target():
    with_unknown = parse_scenario(with_targets(UNKNOWN_AT_START))
    without = parse_scenario(with_targets())
    # Four agents and four known targets; a fifth live at t = 0 would change the first plan
    # (one more target than agents) if the brain were given it.
    plans = []
    for sc in (with_unknown, without):
        brain = Brain(sc, rng=np.random.default_rng(0))
        orders = brain.start(0.0)
        ids, xy, _ = brain.live_targets(0.0)
        plans.append(([(o.agent, o.target_id, o.waypoints.round(3).tolist()) for o in orders], ids, xy,
                      brain.targets.n_listed, brain.priorities(range(5)).tolist()))
    assert plans[0][:2] == plans[1][:2]
    np.testing.assert_array_equal(plans[0][2], plans[1][2])
    assert plans[0][1] == (0, 1, 2, 3) and plans[0][3] == 4 and plans[0][3:] == plans[1][3:]
    preview = [initial_plan(sc, workers=1) for sc in (with_unknown, without)]
    assert [(a.agent, a.target) for a in preview[0].plan.assignments] == \
        [(a.agent, a.target) for a in preview[1].plan.assignments]
    np.testing.assert_array_equal(preview[0].target_xy, preview[1].target_xy)


def test_the_simulator_flies_and_senses_the_unknown_target():
    late = {**UNKNOWN_AT_START, "t_birth": 10.0}
    world = World(parse_sim_scenario(with_targets(late)), seed=3)
    assert world.n_targets == 5
    world.run_until(9.0)
    assert not world.target_alive[4]
    world.drain_feed(), world.drain_truth()
    world.run_until(30.0)
    assert world.target_alive[4]
    scans = [s for s in world.drain_feed() if hasattr(s, "detections")]
    truth = world.drain_truth()
    assert len(scans) == len(truth) >= 19
    seen = 0
    for scan, snap in zip(scans, truth):
        g = next(g for g in snap["targets"] if g["id"] == 4)
        if scan.t < 10.0:
            assert not g["alive"]
            continue
        assert g["alive"]
        # The truth names it by its place in the file; it moves west at 10 m/s from its start.
        assert g["x"] == pytest.approx(2800.0 - 10.0 * (scan.t - 10.0), abs=1.0)
        seen += bool(np.min(np.hypot(*(scan.detections - [g["x"], g["y"]]).T)) < 40.0)
    assert seen >= 15          # p_detect 0.95 over 20 scans
