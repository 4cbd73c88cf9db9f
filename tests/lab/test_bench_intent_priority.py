"""lab/bench/intent_priority.py's definitions (no flights), and the offline metrics of found targets."""

from pathlib import Path

import pytest

from gcs.brain.records import ReplanRecord
from gcs.scenario import parse_scenario
from lab.bench.intent_priority import _configs, important_first, scenario_with_priorities, summarise_row
from lab.offline import _found_metrics
from planner.schema import load_toml

BASE = load_toml(Path(__file__).parents[2] / "scenarios" / "paper-horizontal.toml")


@pytest.mark.parametrize("capture,important,expected", [
    ([10.0, 20.0, 30.0, None, 15.0], (0, 4), True),      # 10 and 15 before 20 and 30; 3 never captured
    ([10.0, 20.0, 30.0, None, 25.0], (0, 4), False),     # 25 after 20
    ([10.0, 20.0, 30.0, None, 20.0], (0, 4), False),     # a tie is not before
    ([10.0, 20.0, 30.0, None, 15.0], (0, 3), False),     # an important target never captured
    ([None, None, 5.0, 6.0, None], (2, 3), True),        # nobody else captured
])
def test_reached_first(capture, important, expected):
    assert important_first(capture, important) is expected


def test_scenario_with_priorities_sets_the_keys_and_validates():
    doc = scenario_with_priorities(BASE, objective="weighted-time", important=(1, 3), ratio=3.0)
    sc = parse_scenario(doc)
    assert [t.priority for t in sc.mission.targets] == [1.0, 3.0, 1.0, 3.0, 1.0]
    assert sc.planner.objective == "weighted-time"
    assert "priority" not in BASE["targets"][1] and "objective" not in BASE["planner"]    # the input is untouched
    with pytest.raises(ValueError, match="important target 7"):
        scenario_with_priorities(BASE, objective="time", important=(0, 7), ratio=3.0)


def test_the_strict_configuration_sets_its_keys_and_validates():
    doc = scenario_with_priorities(BASE, objective="weighted-time", important=(0, 4), ratio=3.0,
                                   priority_order="strict", hold={"priority_hold_m": 300.0})
    sc = parse_scenario(doc)
    assert (sc.planner.priority_order, sc.planner.priority_hold_m) == ("strict", 300.0)
    assert "priority_order" not in BASE["planner"]
    plain = parse_scenario(scenario_with_priorities(BASE, objective="weighted-time", important=(0, 4), ratio=3.0))
    assert plain.planner.priority_order == "parallel"


def test_configurations_flown():
    assert _configs([(0, 4), (1, 3)], ("parallel", "strict")) == [
        ("off", "time", (0, 4), None),
        ("on-0-4", "weighted-time", (0, 4), "parallel"), ("strict-0-4", "weighted-time", (0, 4), "strict"),
        ("on-1-3", "weighted-time", (1, 3), "parallel"), ("strict-1-3", "weighted-time", (1, 3), "strict")]
    assert _configs([(0, 4)], ("strict",), baseline=False) == [("strict-0-4", "weighted-time", (0, 4), "strict")]
    with pytest.raises(ValueError, match="'serial'"):
        _configs([(0, 4)], ("serial",))


def test_summarise_row():
    runs = [{"seed": 1, "capture_t_s": [10.0, 20.0, 12.0], "completed": True, "t_complete_s": 20.0},
            {"seed": 2, "capture_t_s": [10.0, 8.0, None], "completed": False, "t_complete_s": None},
            {"seed": 3, "capture_t_s": [30.0, 20.0, 25.0], "completed": True, "t_complete_s": 30.0}]
    row = summarise_row(runs, (0, 2))
    assert row["seeds"] == 3 and row["important_first_share"] == pytest.approx(1 / 3)
    assert row["important_reached_share"] == pytest.approx(2 / 3)
    assert row["important_reached_median_s"] == pytest.approx((12.0 + 30.0) / 2)
    assert row["completion_rate"] == pytest.approx(2 / 3) and row["t_complete_median_s"] == 25.0


def test_found_metrics_count_false_targets_that_got_an_agent():
    found = {7: {"id": 7, "t_confirmed_s": 12.0, "x": 1.0, "y": 2.0, "true_target": 2},
             5: {"id": 5, "t_confirmed_s": 30.0, "x": 3.0, "y": 4.0, "true_target": -1},
             9: {"id": 9, "t_confirmed_s": 40.0, "x": 5.0, "y": 6.0, "true_target": -1}}
    replans = [ReplanRecord(t=0.0, plan_index=0, reasons=("initial plan",), assignments=((0, 0), (1, 1)),
                            kept_previous=False, compute_s=0.0),
               ReplanRecord(t=35.0, plan_index=1, reasons=("target 5 appeared",), assignments=((0, 0), (1, 5)),
                            kept_previous=False, compute_s=0.0)]
    m = _found_metrics(found, replans)
    assert [r["id"] for r in m["found_targets"]] == [5, 7, 9]
    assert [r["assigned"] for r in m["found_targets"]] == [True, False, False]
    assert m["found_targets_count"] == 3 and m["found_false_assigned"] == 1
