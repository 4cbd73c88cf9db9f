"""Scenario validation: every error names its key; bundled scenarios load."""

import copy
from pathlib import Path

import pytest

from gcs.scenario import load_scenario, parse_scenario
from planner.schema import ScenarioError, load_toml

SCENARIOS = sorted((Path(__file__).parents[2] / "scenarios").glob("*.toml"))
BASE = load_toml(Path(__file__).parents[2] / "scenarios" / "paper-horizontal.toml")


def test_bundled_scenarios_exist_and_load():
    names = {p.stem for p in SCENARIOS}
    assert {"paper-horizontal", "paper-diagonal", "paper-random", "paper-fast",
            "paper-fig1-one-agent", "paper-fig2-four-agents"} <= names
    for p in SCENARIOS:
        sc = load_scenario(p)
        if p.stem.startswith("streets"):
            # Street maps use cells small enough for whole-cell streets (docs/scenario.md).
            assert sc.mission.area.cell_m <= 25.0
        else:
            expected = (200, 200) if p.stem.startswith("scale") else (40, 60)
            assert sc.mission.area.grid.shape == expected
        assert sc.planner.move_threshold_m == 50.0


def test_values_arrive_typed():
    sc = parse_scenario(copy.deepcopy(BASE))
    assert len(sc.mission.agents) == 4 and len(sc.mission.targets) == 5
    assert sc.mission.agents[0].heading_deg == 90.0
    assert sc.mission.targets[0].vx == -10.0
    assert sc.mission.obstacles.random_density == 0.25
    # Default births of the target filter: the targets' nominal positions.
    assert [(b.x, b.y) for b in sc.tracker_targets.births] == [(t.x, t.y) for t in sc.mission.targets]
    assert [(b.x, b.y) for b in sc.tracker_agents.births] == [(a.x, a.y) for a in sc.mission.agents]


def _mutate(path, value):
    doc = copy.deepcopy(BASE)
    node = doc
    for p in path[:-1]:
        node = node[p]
    if value is _DELETE:
        del node[path[-1]]
    else:
        node[path[-1]] = value
    return doc


_DELETE = object()

CASES = [
    (("area", "cell_m"), -5.0, "area.cell_m", "must be > 0"),
    (("area", "cell_m"), "fifty", "area.cell_m", "must be a number"),
    (("area", "cell_m"), 0.1, "area.cell_m", "cells per side"),
    (("area", "bounds_m"), [0.0, 0.0, 3000.0], "area.bounds_m", "must have 4 numbers"),
    (("area", "bounds_m"), [10.0, 0.0, 5.0, 100.0], "area.bounds_m", "xmin"),
    (("area", "origin", "lat"), 95.0, "area.origin.lat", "<= 90"),
    (("area", "origin", "height"), 3.0, "area.origin.height", "unknown key"),
    (("area", "cell_m"), _DELETE, "area.cell_m", "is required"),
    (("obstacles", "random_density"), 1.0, "obstacles.random_density", "< 1"),
    (("obstacles", "random_density"), True, "obstacles.random_density", "must be a number"),
    (("obstacles", "cells"), [[100, 3]], "obstacles.cells[0]", "outside"),
    (("obstacles", "rects_m"), [[10.0, 10.0, 5.0, 20.0]], "obstacles.rects_m[0]", "xmin < xmax"),
    (("obstacles", "seed"), 1.5, "obstacles.seed", "must be an integer"),
    (("agents", 1, "speed"), 0.0, "agents[1].speed", "must be > 0"),
    (("agents", 2, "x"), 5000.0, "agents[2].x", "outside"),
    (("agents", 0, "colour"), "red", "agents[0].colour", "unknown key"),
    (("targets", 3, "t_death"), -1.0, "targets[3].t_death", "must be > 0"),
    (("targets", 0, "vx"), float("nan"), "targets[0].vx", "finite"),
    (("planner", "spare_agents"), "nearest", "planner.spare_agents", "must be one of"),
    (("planner", "replan_period_s"), 0, "planner.replan_period_s", "must be > 0"),
    (("planner", "replan_every"), 3, "planner.replan_every", "unknown key"),
    (("tracker", "targets", "p_detect"), 1.5, "tracker.targets.p_detect", "< 1"),
    (("tracker", "targets", "births"), [{"x": 1.0}], "tracker.targets.births[0].y", "is required"),
    (("tracker", "radar"), {}, "tracker.radar", "unknown key"),
    (("run", "seed"), -1, "run.seed", ">= 0"),
    (("weather",), {"wind": 3}, "weather", "unknown section"),
    (("sensor",), 3, "sensor", "must be a table"),
]


@pytest.mark.parametrize("path,value,key,fragment", CASES, ids=[c[2] for c in CASES])
def test_bad_values_name_their_key(path, value, key, fragment):
    with pytest.raises(ScenarioError) as info:
        parse_scenario(_mutate(path, value))
    assert info.value.key == key
    assert fragment in str(info.value)
    assert str(info.value).startswith(key)


def test_targets_need_t_birth_before_t_death():
    doc = _mutate(("targets", 0, "t_birth"), 50.0)
    doc["targets"][0]["t_death"] = 20.0
    with pytest.raises(ScenarioError, match=r"targets\[0\].t_death: must be > t_birth"):
        parse_scenario(doc)


def test_missing_agents_and_targets():
    with pytest.raises(ScenarioError, match="^agents: is required"):
        parse_scenario(_mutate(("agents",), _DELETE))
    with pytest.raises(ScenarioError, match="at least one"):
        parse_scenario(_mutate(("targets",), []))


def test_unreadable_and_malformed_files(tmp_path):
    with pytest.raises(ScenarioError, match="cannot read"):
        load_scenario(tmp_path / "nope.toml")
    bad = tmp_path / "bad.toml"
    bad.write_text("[area\ncell_m = 3\n")
    with pytest.raises(ScenarioError, match="invalid TOML"):
        load_scenario(bad)
    binary = tmp_path / "bin.toml"
    binary.write_bytes(b"\xff\xfe\x00")
    with pytest.raises(ScenarioError, match="not UTF-8"):
        load_scenario(binary)
