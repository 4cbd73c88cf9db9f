"""Targets found during the mission, in the report and the live metrics (issue: unknown targets)."""

from types import SimpleNamespace

import numpy as np

from gcs.live.run import found_targets
from gcs.report import _found_section
from lab.offline import summarise_runs


def test_the_report_lists_each_found_target_with_its_truth_and_whether_it_was_served():
    rows = [{"id": 5, "t_confirmed_s": 41.25, "x": 1210.4, "y": 88.0, "true_target": 2, "assigned": True},
            {"id": 6, "t_confirmed_s": 60.0, "x": 10.0, "y": 1990.6, "true_target": -1, "assigned": True},
            {"id": 7, "t_confirmed_s": 75.5, "x": 300.0, "y": 300.0, "true_target": -1, "assigned": False}]
    text = "\n".join(_found_section(rows))
    assert "## Targets found during the mission" in text
    assert "3 targets the scenario did not list were confirmed" in text
    assert "1 with no true target behind it got an agent" in text
    assert "| 5 | 41.25 s | 1210, 88 | 2 | yes |" in text
    assert "| 6 |" in text and "none (clutter) | yes |" in text
    assert "| 7 |" in text and "none (clutter) | no |" in text
    assert _found_section([]) == []


def test_a_live_report_without_truth_says_what_it_knows():
    text = "\n".join(_found_section([{"id": 3, "t_confirmed_s": 12.0, "x": 5.0, "y": 6.0, "assigned": False}]))
    assert "1 target the scenario did not list was confirmed by the target tracker." in text
    assert "| 3 | 12.00 s | 5, 6 | - | no |" in text
    assert "clutter" not in text


def test_live_metrics_name_the_found_targets_and_the_ones_a_plan_served():
    brain = SimpleNamespace(
        replans=[SimpleNamespace(assignments=((0, 0), (1, 1))), SimpleNamespace(assignments=((0, 0), (1, 4)))],
        found_targets=lambda: [(4, 20.5, np.array([100.04, 200.06])), (6, 33.0, np.array([5.0, 7.0]))])
    assert found_targets(brain) == [
        {"id": 4, "t_confirmed_s": 20.5, "x": 100.0, "y": 200.1, "assigned": True},
        {"id": 6, "t_confirmed_s": 33.0, "x": 5.0, "y": 7.0, "assigned": False}]


def test_the_summary_over_seeds_counts_found_and_false_assigned_targets_where_recorded():
    base = {"completed": True, "t_complete_s": 100.0, "replans": 3, "obstacle_entries": 0,
            "obstacle_entries_transit": 0, "obstacle_entries_station": 0, "min_separation_3d_m": 60.0,
            "time_below_separation_s": 0.0, "target_switches_per_agent_min": 0.1, "uploads_per_vehicle_min": 0.5,
            "path_flown_m": [1000.0], "targets": {"ospa_mean_m": 10.0, "ospa2_mean_m": 10.0,
                                                  "cardinality_error_mean": 0.1},
            "agents": {"ospa_mean_m": 10.0, "ospa2_mean_m": 10.0, "cardinality_error_mean": 0.1},
            "brain_s_per_scan_median": 0.01, "real_time_factor": 50.0}
    runs = [{**base, "found_targets_count": 2, "found_false_assigned": 1},
            {**base, "found_targets_count": 0, "found_false_assigned": 0},
            dict(base)]                                   # an older per-seed file: not counted
    s = summarise_runs(runs)
    assert s["found_targets"]["n"] == 2 and s["found_targets"]["mean"] == 1.0
    assert s["found_false_assigned"]["n"] == 2 and s["found_false_assigned"]["mean"] == 0.5
