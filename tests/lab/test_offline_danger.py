"""Danger flown in the offline metrics and the report (scenarios/danger-corridor.toml)."""

from pathlib import Path

from gcs.report import write_report
from lab.offline import run_offline

ROOT = Path(__file__).parents[2]


def test_danger_flown_is_in_the_metrics_and_the_report(tmp_path):
    run = run_offline(ROOT / "scenarios" / "danger-corridor.toml", seed=2, duration_s=40.0)
    d = run.metrics["danger"]
    n = len(run.metrics["path_flown_m"])
    assert d["zones"] == ["corridor"] and d["cost_per_m"] == [2.0]
    assert len(d["inside_m"]) == n and all(len(row) == 1 for row in d["inside_m"]) and len(d["cost_m"]) == n
    assert abs(d["cost_total_m"] - 2.0 * sum(row[0] for row in d["inside_m"])) < 0.5
    assert abs(d["cost_total_m"] - sum(d["cost_m"])) < 0.5
    assert all(0.0 <= row[0] <= flown for row, flown in zip(d["inside_m"], run.metrics["path_flown_m"]))
    report = write_report(run.record(), tmp_path)
    text = report.read_text()
    assert "danger flown per agent" in text
    assert (tmp_path / "truth.png").is_file() and (tmp_path / "plans.png").is_file()


def test_no_zones_no_danger_entry():
    run = run_offline(ROOT / "scenarios" / "paper-horizontal.toml", seed=2, duration_s=5.0, keep_history=False)
    assert "danger" not in run.metrics
