"""The offline run's safety figures: obstacle entries split in transit and on station, 3D
separation checked against an independent computation from the recorded truth, churn."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from gcs.report import write_report
from lab.offline import run_offline

ROOT = Path(__file__).parents[2]


@pytest.mark.parametrize("seed", [3, 8])
def test_safety_figures_are_consistent_with_the_truth(seed, tmp_path):
    run = run_offline(ROOT / "scenarios" / "paper-horizontal.toml", seed=seed)
    m = run.metrics
    assert m["obstacle_entries"] == m["obstacle_entries_transit"] + m["obstacle_entries_station"]
    assert len(run.obstacle_entries) == m["obstacle_entries"]
    for e in run.obstacle_entries:
        assert run.grid.blocked[e["row"], e["col"]] and e["duration_s"] >= 0 and e["depth_m"] >= 0
    # Separation, independently: pairwise 3D distances of the recorded truth at each scan.
    alt = np.array([a.alt for a in run.scenario.mission.agents])
    closest = np.inf
    for snap in run.truth:
        live = np.flatnonzero(snap["agent_alive"])
        p = np.column_stack([snap["agents"][live], alt[live]])
        d = np.sqrt(((p[:, None] - p[None]) ** 2).sum(-1))
        np.fill_diagonal(d, np.inf)
        closest = min(closest, d.min())
    # The monitor samples every 0.1 s, the truth once a scan (1 s): it can only see closer,
    # and by at most what two 25 m/s aircraft close in half a scan period.
    assert closest - 25.0 <= m["min_separation_3d_m"] <= closest + 1e-6
    assert m["time_below_separation_s"] == 0.0 or m["min_separation_3d_m"] < m["min_separation_m"]
    assert m["uploads_per_vehicle_min"] > 0 and m["target_switches_per_agent_min"] >= 0
    report = write_report(run.record(), tmp_path).read_text()
    assert "in transit / on station" in report and "closest two agents (3D)" in report
    assert (tmp_path / "truth.png").stat().st_size > 0
