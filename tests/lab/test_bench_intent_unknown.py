"""lab/bench/intent_unknown.py: the scenario it flies, its rows, and its table on a tiny run
of ``swarm-gcs bench intent --only unknown``."""

import copy
import json
from pathlib import Path

import pytest

from gcs.scenario import parse_scenario
from lab.bench.intent_unknown import format_table, scenario_with_unknown, summarise_row
from lab.cli import main
from planner.schema import load_toml
from vehicle_sim.scenario import parse_sim_scenario

BASE = load_toml(Path(__file__).parents[2] / "scenarios" / "paper-horizontal.toml")


def test_the_scenario_lists_three_targets_and_gives_the_fourth_to_the_simulator_only():
    untouched = copy.deepcopy(BASE)
    doc = scenario_with_unknown(BASE, known=False)
    assert BASE == untouched
    sim, gcs = parse_sim_scenario(copy.deepcopy(doc)), parse_scenario(copy.deepcopy(doc))
    assert [(t.y, t.t_birth, t.known) for t in sim.mission.targets] == [
        (200.0, 0.0, True), (600.0, 0.0, True), (1000.0, 0.0, True), (1800.0, 35.0, False)]
    assert [t.y for t in gcs.mission.targets] == [200.0, 600.0, 1000.0]
    assert gcs.tracker_targets.adaptive_birth
    listed = parse_scenario(scenario_with_unknown(BASE, known=True))
    assert [(t.y, t.t_birth) for t in listed.mission.targets][-1] == (1800.0, 35.0)
    clutter = scenario_with_unknown(BASE, known=False, clutter_rate=5.0)
    assert parse_sim_scenario(clutter).sensor.clutter_rate == 5.0
    assert parse_scenario(clutter).tracker_targets.clutter_rate == 5.0
    with pytest.raises(ValueError, match="target 7 is not in the scenario"):
        scenario_with_unknown(BASE, known=False, extra=(7,))
    with pytest.raises(ValueError, match="both listed and extra"):
        scenario_with_unknown(BASE, known=False, listed=(0, 4), extra=(4,))


def _run(seed, *, found, reached, false=0):
    u = {"true_target": 3, "t_birth_s": 35.0, "found": found, "t_found_s": 39.0 if found else None,
         "found_id": 3 if found else None, "reached": reached, "t_reached_s": 90.0 if reached else None,
         "agent": 3 if reached else None, "found_reached": found and reached}
    return {"seed": seed, "completed": True, "t_complete_s": 100.0 + seed, "capture_t_s": [1.0, 2.0, 3.0, 90.0],
            "unknown_targets": [u], "found_false_assigned": false, "found_targets_count": 1 + false,
            "sim_time_s": 100.0}


def test_summarise_row():
    runs = [_run(1, found=True, reached=True), _run(2, found=True, reached=False, false=2),
            _run(3, found=False, reached=False)]
    row = summarise_row(runs, "unknown", (3,), 35.0)
    assert row["found_share"] == pytest.approx(2 / 3) and row["reached_share"] == pytest.approx(1 / 3)
    assert row["found_median_s"] == 4.0 and row["reached_median_s"] == 55.0
    assert row["false_assigned_per_mission"] == pytest.approx(2 / 3) and row["seeds_with_false_assigned"] == 1
    assert row["completion_rate"] == 1.0 and row["t_complete_median_s"] == 102.0
    listed = summarise_row(runs, "listed", (3,), 35.0)
    assert listed["found_share"] is None and listed["reached_share"] == 1.0 and listed["reached_median_s"] == 55.0
    result = {"scenario": "s", "listed": [0, 1, 2], "extra": [4], "t_birth": 35.0, "seeds": [1, 2, 3],
              "rows": [{"mode": "unknown", "clutter_rate": 20.0, "failed_seeds": [], **row}],
              "meets_target": {"found_reached": False, "false_assigned": False}}
    table = format_table(result)
    assert "unknown           20     3   67 %     33 %       4.0       55.0" in table
    assert "0.67 (1)" in table and "found and reached >= 95 % of seeds: not met" in table


def test_bench_intent_unknown_prints_its_table_and_writes_the_json(tmp_path, capsys):
    out = tmp_path / "intent.json"
    assert main(["bench", "intent", "--only", "unknown", "--seeds", "1", "--duration", "45", "--workers", "1",
                 "--json", str(out)]) == 0
    printed = capsys.readouterr()
    assert "unknown targets, paper-horizontal: targets 0,1,2 listed, 4 born at 35 s; seeds 1-1" in printed.out
    lines = printed.out.splitlines()
    rows = {ln.split()[0]: ln.split() for ln in lines if ln.startswith(("listed ", "unknown "))}
    assert set(rows) == {"listed", "unknown"}
    # 45 s: found (about 4 s after its birth at 35 s), not yet reached; nothing complete.
    assert rows["unknown"][1:4] == ["20", "1", "100"] and rows["unknown"][5:7] == ["0", "%"]
    assert "[4/4]" not in printed.err and "[2/2] unknown/clutter-20/seed-0001" in printed.err
    result = json.loads(out.read_text())
    assert set(result) == {"unknown"} and result["unknown"]["seeds"] == [1]
    assert [r["mode"] for r in result["unknown"]["rows"]] == ["listed", "unknown"]


@pytest.mark.parametrize("value", ["x", "20,0", "2000"])
def test_bench_intent_refuses_a_bad_clutter_list(value, capsys):
    with pytest.raises(SystemExit) as exc:
        main(["bench", "intent", "--only", "unknown", "--unknown-clutter", value])
    assert exc.value.code == 2 and "--unknown-clutter" in capsys.readouterr().err
