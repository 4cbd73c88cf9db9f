"""``swarm-gcs sweep``: every cell validated by the schemas before anything runs; the tables,
figures and report of a small sweep; resuming it runs nothing again; the intervals."""

import copy
import csv
import json
import tomllib

import pytest

from gcs.scenario import parse_scenario
from lab.cli import main
from lab.sweep import apply_override, median_interval, parse_set, wilson
from lab.tomlout import dumps
from planner.schema import ScenarioError
from vehicle_sim.scenario import parse_sim_scenario


@pytest.fixture
def scenario(write_scenario):
    return write_scenario(agents=((100.0, 300.0), (100.0, 900.0)),
                          targets=((1800.0, 400.0, -3.0, 0.0), (1750.0, 850.0, 0.0, -2.0)), duration=20.0)


def _schema_message(path, key, value):
    """What the schemas themselves say of the scenario with ``key`` set to ``value``."""
    doc = tomllib.loads(path.read_text())
    try:
        apply_override(doc, key, value)
        parse_scenario(copy.deepcopy(doc))
        parse_sim_scenario(copy.deepcopy(doc))
    except ScenarioError as exc:
        return str(exc)
    raise AssertionError(f"{key}={value!r} is valid")


@pytest.mark.parametrize("option, key, bad", [
    ("sensor.clutter_rate=5,-1", "sensor.clutter_rate", -1),           # the simulator's schema
    ("tracker.targets.p_detect=0.9,1.5", "tracker.targets.p_detect", 1.5),   # the ground station's
    ("planner.replan_period_s=2,abc", "planner.replan_period_s", "abc"),
    ("planner.spare_agents=closest,nearest", "planner.spare_agents", "nearest"),
    ("sensor.clutter_rat=5", "sensor.clutter_rat", 5),                  # a key no schema knows
    ("agents[5].speed=20", "agents[5].speed", 20),
])
def test_a_bad_key_or_value_fails_the_sweep_before_any_run(scenario, tmp_path, capsys, monkeypatch, option, key,
                                                           bad):
    import lab.pool

    def no_run(*a, **k):
        raise AssertionError("a run started")

    monkeypatch.setattr(lab.pool, "run_seed_task", no_run)
    expected = _schema_message(scenario, key, bad)
    out = tmp_path / "sweep"
    rc = main(["sweep", str(scenario), "--set", "run.duration_s=10,20", "--set", option, "--seeds", "2",
               "--workers", "1", "--out", str(out)])
    err = capsys.readouterr().err
    assert rc == 2
    assert f"scenario error: {expected} (sweep cell run.duration_s=10, {key}=" in err, err
    assert not out.exists()


def test_malformed_sets_are_usage_errors(scenario, tmp_path, capsys):
    for sets in (["=3"], ["sensor.clutter_rate"], ["sensor..x=1"], ["sensor.clutter_rate=5", "sensor.clutter_rate=6"]):
        args = [a for s in sets for a in ("--set", s)]
        assert main(["sweep", str(scenario), *args, "--out", str(tmp_path / "x")]) == 2
        assert capsys.readouterr().err.startswith("swarm-gcs: ")
    assert not (tmp_path / "x").exists()


def test_parse_set_reads_toml_values_and_words():
    assert parse_set("sensor.clutter_rate=5,10.5,2e1") == ("sensor.clutter_rate", [5, 10.5, 20.0])
    assert parse_set("planner.spare_agents=closest, loiter") == ("planner.spare_agents", ["closest", "loiter"])
    assert parse_set('x.y=true,"a,b",[1, 2]') == ("x.y", [True, "a,b", [1, 2]])


def test_a_small_sweep_writes_tables_figures_and_report_and_resumes(scenario, tmp_path, capsys):
    out = tmp_path / "sweep"
    args = ["sweep", str(scenario), "--set", "sensor.clutter_rate=2,8", "--set", "planner.spare_agents=closest,loiter",
            "--seeds", "2", "--workers", "1", "--out", str(out)]
    assert main(args) == 0
    stdout = capsys.readouterr().out
    assert stdout.count("[") >= 8 and "[8/8, 0 failed" in stdout    # a plain line per run
    cells = sorted((out / "cells").iterdir())
    assert [c.name for c in cells] == ["cell-000", "cell-001", "cell-002", "cell-003"]
    # Each cell's scenario is the original with its values, as the schemas read it.
    doc = tomllib.loads((cells[2] / "scenario.toml").read_text())
    assert doc["sensor"]["clutter_rate"] == 8 and doc["planner"]["spare_agents"] == "closest"
    assert json.loads((cells[2] / "cell.json").read_text())["values"] == {"sensor.clutter_rate": 8,
                                                                          "planner.spare_agents": "closest"}
    results = list(csv.DictReader((out / "results.csv").open()))
    assert len(results) == 8
    assert [(r["cell"], r["seed"]) for r in results] == [(str(c), str(s)) for c in range(4) for s in (3, 4)]
    for col in ("sensor.clutter_rate", "planner.spare_agents", "seed", "completed", "t_complete_s",
                "targets.ospa_mean_m", "agents.ospa_mean_m", "obstacle_entries_transit", "min_separation_3d_m",
                "replans", "wall_s"):
        assert col in results[0], col
    per_seed = json.loads((cells[2] / "seeds" / "seed-0004.json").read_text())["metrics"]
    row = next(r for r in results if r["cell"] == "2" and r["seed"] == "4")
    assert float(row["targets.ospa_mean_m"]) == pytest.approx(per_seed["targets"]["ospa_mean_m"])
    summary = list(csv.DictReader((out / "summary.csv").open()))
    assert len(summary) == 4
    for s in summary:
        assert s["n_runs"] == "2" and s["n_failed"] == "0"
        lo, rate, hi = float(s["completion_rate_lo"]), float(s["completion_rate"]), float(s["completion_rate_hi"])
        assert 0.0 <= lo <= rate <= hi <= 1.0
        assert float(s["targets.ospa_mean_m_lo"]) <= float(s["targets.ospa_mean_m_mean"]) \
            <= float(s["targets.ospa_mean_m_hi"])
    figures = sorted(p.name for p in (out / "figures").iterdir())
    assert len(figures) == 6 * 2 and "completion_rate-vs-sensor.clutter_rate.png" in figures
    assert all((out / "figures" / f).stat().st_size > 5000 for f in figures)
    report = (out / "report.md").read_text()
    assert all(f"(figures/{f})" in report for f in figures)
    assert "| 2 | 8 | closest | 2 (0) |" in report

    # Resumed: nothing runs again, the same tables.
    before = (out / "results.csv").read_text()
    mtimes = {p: p.stat().st_mtime_ns for p in out.glob("cells/*/seeds/seed-*.json")}
    assert main(args + ["--resume"]) == 0
    stdout = capsys.readouterr().out
    assert "[" not in stdout.split("sweep:")[0]
    assert (out / "results.csv").read_text() == before
    assert {p: p.stat().st_mtime_ns for p in mtimes} == mtimes


def test_intervals():
    # Wilson 95 %: 0/10 -> (0, 0.278), 5/10 -> (0.237, 0.763), 10/10 -> (0.722, 1).
    assert wilson(0, 10) == (0.0, pytest.approx(0.2775, abs=1e-4))
    assert wilson(5, 10) == (pytest.approx(0.2366, abs=1e-4), pytest.approx(0.7634, abs=1e-4))
    assert wilson(10, 10) == (pytest.approx(0.7225, abs=1e-4), 1.0)
    assert wilson(0, 0) == (None, None)
    # The median's order statistics: none below 6 values; x(1)..x(6) for 6 (96.9 %);
    # x(2)..x(9) for 10 (97.9 %); x(6)..x(15) for 20 (95.9 %).
    assert median_interval(range(5)) == (None, None)
    assert median_interval(range(1, 7)) == (1.0, 6.0)
    assert median_interval(range(1, 11)) == (2.0, 9.0)
    assert median_interval(range(1, 21)) == (6.0, 15.0)


def test_scenario_documents_survive_the_toml_writer():
    from pathlib import Path

    for path in sorted((Path(__file__).parents[2] / "scenarios").glob("*.toml")):
        doc = tomllib.loads(path.read_text())
        assert tomllib.loads(dumps(doc)) == doc, path.name
