"""The live report with the simulator's truth: found in the run folder, read robustly,
aligned to the scans, scored as an offline run is (``gcs.runfolder.truth``,
``gcs.report.write_live_report``)."""

import json
import time
from pathlib import Path

import numpy as np
import pytest

from gcs.report import write_live_report
from gcs.runfolder import RunRecord, find_truth, read_truth, run_truth
from gcs.runfolder.jsonl import read_jsonl
from gcs.runfolder.truth import align_truth, read_obstacle_entries, score_tracks
from gcs.scenario import load_scenario
from planner.grid import build_occupancy

ROOT = Path(__file__).parents[2]

AGENTS = ((100.0, 300.0), (100.0, 900.0))
TARGETS = ((1800.0, 400.0), (1750.0, 850.0))

#: What gcs.live.run's _Station.metrics() gives the report (the keys it reads).
LIVE_METRICS = {
    "ended_by": "duration", "completed": False, "t_complete_s": None, "feed_time_s": 9.0, "wall_s": 1.0,
    "vehicles_heard": [1, 2], "warnings": [], "scans_accepted": 10, "scans_rejected": {}, "replans": 0,
    "uploads": 2, "uploads_failed": 0, "upload_retries": 0, "upload_s_max": 0.1, "target_switches": 0,
    "target_switches_per_agent_min": 0.0, "uploads_per_vehicle_min": 6.0, "lost_agents": [],
    "offline_agents": [], "reconciliations": [], "fences": {}, "released": {}, "ground_start": {},
    "assignment": {"1": 0, "2": 1}, "captured": {},
}


def truth_line(t, agents=AGENTS, targets=TARGETS, *, dx=0.0, agent_alive=(True, True), target_alive=(True, True)):
    """A simulator truth line (vehicle_sim.world.World.truth_record's format); targets
    shifted east by ``dx``."""
    return {"t": t,
            "agents": [{"id": i, "sysid": i + 1, "x": x, "y": y, "alt": 100.0, "heading_deg": 90.0, "vx": 25.0,
                        "vy": 0.0, "bank_deg": 0.0, "alive": a, "mode": "route", "wp_seq": 1}
                       for i, ((x, y), a) in enumerate(zip(agents, agent_alive))],
            "targets": [{"id": j, "x": x + dx, "y": y, "vx": 0.0, "vy": 0.0, "alive": a}
                        for j, ((x, y), a) in enumerate(zip(targets, target_alive))]}


def track(t, agents, targets):
    """A track line (gcs.runfolder.track_line's format) from (label, x, y) triples."""
    def rows(items):
        return [{"label": list(lab), "x": x, "y": y, "vx": 0.0, "vy": 0.0, "r": 0.99} for lab, x, y in items]
    return {"t": t, "agents": rows(agents), "targets": rows(targets)}


def write_truth(folder: Path, lines, *, tail: str = "") -> Path:
    path = folder / "sim" / "truth.jsonl"
    path.parent.mkdir(parents=True, exist_ok=True)
    path.write_text("".join(json.dumps(x, separators=(",", ":")) + "\n" for x in lines) + tail)
    return path


def record(write_scenario, estimates) -> RunRecord:
    sc = load_scenario(write_scenario(agents=AGENTS, targets=((x, y, 0.0, 0.0) for x, y in TARGETS)))
    scans = [(e["t"], np.array([[500.0, 500.0], [600.0, 700.0]]), np.ones(2, dtype=bool)) for e in estimates]
    return RunRecord(scenario=sc, grid=build_occupancy(sc.mission), metrics=dict(LIVE_METRICS), scans=scans,
                     estimates=estimates)


def exact_agents():
    return [((0, 0), *AGENTS[0]), ((0, 1), *AGENTS[1])]


def test_tracking_figures_equal_the_hand_computed_ospa(write_scenario, tmp_path):
    out = tmp_path / "run"
    write_truth(out, [truth_line(float(k)) for k in range(10)])
    # Agents: v1 exact, v2 30 m north of the truth: OSPA (0 + 30) / 2 = 15 m (c = 100, p = 1).
    # Targets: T0 30 m east of the truth, T1 missed: (30 + 100) / 2 = 65 m, one too few.
    (ax, ay), (bx, by) = AGENTS
    (tx, ty), _ = TARGETS
    estimates = [track(float(k), [((0, 0), ax, ay), ((0, 1), bx, by + 30.0)], [((0, 2), tx + 30.0, ty)])
                 for k in range(10)]
    report = write_live_report(record(write_scenario, estimates), out)
    live = json.loads((out / "metrics.json").read_text())["live"]
    assert live["agents"]["ospa_mean_m"] == pytest.approx(15.0)
    assert live["agents"]["ospa2_mean_m"] == pytest.approx(15.0)      # the same tracks over every window
    assert live["agents"]["cardinality_error_mean"] == 0.0
    assert live["targets"]["ospa_mean_m"] == pytest.approx(65.0)
    assert live["targets"]["ospa2_mean_m"] == pytest.approx(65.0)
    assert live["targets"]["cardinality_error_mean"] == 1.0
    assert live["truth"] == {"file": "sim/truth.jsonl", "lines": 10, "step_s": 1.0, "scans": 10, "scans_scored": 10}
    # Everything the live report said before is still there, unchanged.
    assert {k: live[k] for k in LIVE_METRICS} == LIVE_METRICS
    for name in ("truth.png", "ospa.png", "estimates.png"):
        assert (out / name).stat().st_size > 10_000, name
    text = report.read_text()
    assert "| agents tracker: OSPA / OSPA(2) / card. error | 15.00 m / 15.00 m / 0.00 |" in text
    assert "| targets tracker: OSPA / OSPA(2) / card. error | 65.00 m / 65.00 m / 1.00 |" in text
    assert "| scored against the simulator's truth | sim/truth.jsonl: 10 of 10 scans (truth every 1.00 s) |" in text
    assert text.index("![truth](truth.png)") < text.index("![estimates](estimates.png)") < text.index("![ospa](ospa.png)")


def test_one_target_30_m_off_at_every_scan_is_ospa_30(tmp_path):
    write_truth(tmp_path, [truth_line(float(k), targets=TARGETS[:1]) for k in range(5)])
    estimates = [track(float(k), exact_agents(), [((1, 0), TARGETS[0][0], TARGETS[0][1] - 30.0)]) for k in range(5)]
    rt = run_truth(tmp_path, estimates)
    assert rt.agents["ospa_mean_m"] == 0.0
    assert rt.targets["ospa_mean_m"] == pytest.approx(30.0) and rt.targets["ospa2_mean_m"] == pytest.approx(30.0)
    assert rt.ospa_series["targets"] == pytest.approx([30.0] * 5)
    assert rt.ospa_series["targets_card"] == [[1] * 5, [1] * 5]


def test_dead_objects_are_not_truth(tmp_path):
    # v2 killed, T1 not born: the truth is one agent and one target, as offline.
    write_truth(tmp_path, [truth_line(float(k), agent_alive=(True, False), target_alive=(True, False))
                           for k in range(4)])
    estimates = [track(float(k), exact_agents(), [((1, 0), *TARGETS[0])]) for k in range(4)]
    rt = run_truth(tmp_path, estimates)
    assert rt.agents["ospa_mean_m"] == pytest.approx(50.0)            # (0 + 100) / 2: one agent too many
    assert rt.targets["ospa_mean_m"] == 0.0
    assert rt.ospa_series["agents_card"] == [[2] * 4, [1] * 4]
    assert [list(e["agent_alive"]) for e in rt.truth] == [[True, False]] * 4


def test_without_truth_the_report_is_as_before(write_scenario, tmp_path):
    out = tmp_path / "run"
    estimates = [track(float(k), exact_agents(), []) for k in range(3)]
    report = write_live_report(record(write_scenario, estimates), out)
    assert find_truth(out) is None and run_truth(out, estimates) is None
    assert sorted(p.name for p in out.iterdir()) == ["estimates.png", "metrics.json", "report.md"]
    assert json.loads((out / "metrics.json").read_text()) == {"live": LIVE_METRICS}
    assert report.read_text() == "\n".join([
        "# Live run report", "", "| metric | value |", "|---|---|",
        "| ended by | duration |",
        "| mission complete (ground station's estimate) | False |",
        "| feed time at the end / at completion | 9.00 s / - |",
        "| wall time | 1.00 s |",
        "| scans accepted / refused by reason | 10 / none |",
        "| replans | 0 |",
        "| uploads (failed) / retries / slowest | 2 (0) / 0 / 0.10 s |",
        "| target switches / missions ordered per vehicle per minute | 0.00 / 6.00 |",
        "| assignment (sysid: target) | {'1': 0, '2': 1} |",
        "| reached (sysid: feed time) | {} |",
        "| agents lost | [] |", "",
        "![estimates](estimates.png)", ""])


def test_truth_is_found_at_the_top_or_in_the_simulators_folder(tmp_path):
    assert find_truth(tmp_path) is None
    (tmp_path / "sim").mkdir()
    (tmp_path / "sim" / "truth.jsonl").write_text("")
    assert find_truth(tmp_path) == tmp_path / "sim" / "truth.jsonl"
    (tmp_path / "truth.jsonl").write_text("")          # an offline run's folder
    assert find_truth(tmp_path) == tmp_path / "truth.jsonl"


def test_a_partial_last_line_and_broken_lines_are_ignored(tmp_path):
    full = json.dumps(truth_line(3.0), separators=(",", ":"))
    bad = [json.dumps({"t": 1.5, "agents": [{"id": 0, "x": "a", "y": 1.0, "alive": True}], "targets": []}),
           json.dumps({"t": float("nan"), "agents": [], "targets": []}), "[1, 2]", "not json"]
    path = write_truth(tmp_path, [truth_line(0.0), truth_line(1.0), truth_line(2.0)],
                       tail="\n".join(bad) + "\n" + full[:len(full) // 2])
    assert [x["t"] for x in read_truth(path)] == [0.0, 1.0, 2.0]
    # The scan at t = 3 has no truth of its own (its line was cut): it is not scored against
    # the line before (a step's flight off).
    estimates = [track(float(k), exact_agents(), [((0, 0), *TARGETS[0]), ((0, 1), *TARGETS[1])]) for k in range(4)]
    rt = run_truth(tmp_path, estimates)
    assert (rt.truth_lines, rt.scans, rt.scans_scored) == (3, 4, 3)
    assert rt.ospa_series["t"] == [0.0, 1.0, 2.0] and rt.agents["ospa_mean_m"] == 0.0


def test_a_second_simulator_run_in_the_same_file_keeps_only_the_last(tmp_path):
    path = write_truth(tmp_path, [truth_line(float(k), dx=1000.0) for k in range(5)]
                       + [truth_line(float(k)) for k in range(3)] + [truth_line(2.0, dx=5.0)])
    lines = read_truth(path)
    assert [x["t"] for x in lines] == [0.0, 1.0, 2.0]
    assert lines[-1]["targets"][0]["x"] == TARGETS[0][0] + 5.0      # of two lines at one time, the last


def test_alignment_takes_the_truth_line_at_or_before_each_scan_within_a_step():
    truth_t = [0.0, 1.0, 2.0, 3.0]
    scans = [-0.5, 0.0, 0.4, 0.999, 1.0, 2.9999995, 3.5, 3.9, 4.0, 4.2]
    assert align_truth(truth_t, scans) == [None, 0, 0, 0, 1, 3, 3, 3, None, None]
    assert align_truth([5.0], [4.9, 5.0, 5.1]) == [None, 0, None]
    assert align_truth([], [1.0]) == [None]


def test_each_scan_is_scored_against_its_own_truth_line(tmp_path):
    # Targets move 10 m east per truth line; scans come half a step after their truth line,
    # estimated where the truth was at that line: OSPA 0 only with the line at or before
    # (the nearest line after is 10 m off). The truth runs past the last scan and starts
    # after the first one (both ends of a run whose simulator is still writing).
    write_truth(tmp_path, [truth_line(float(k), dx=10.0 * k) for k in range(2, 12)])
    estimates = [track(k + 0.5, exact_agents(), [((0, 0), TARGETS[0][0] + 10.0 * k, TARGETS[0][1]),
                                                 ((0, 1), TARGETS[1][0] + 10.0 * k, TARGETS[1][1])])
                 for k in range(8)]
    rt = run_truth(tmp_path, estimates)
    assert rt.ospa_series["t"] == [2.5, 3.5, 4.5, 5.5, 6.5, 7.5]
    assert rt.ospa_series["targets"] == [0.0] * 6 and rt.ospa_series["agents"] == [0.0] * 6
    assert [e["targets"][0, 0] for e in rt.truth] == [TARGETS[0][0] + 10.0 * k for k in range(2, 8)]


def test_transit_obstacle_entries_come_from_the_simulators_safety_json(tmp_path):
    write_truth(tmp_path, [truth_line(0.0)])
    entries = [{"agent": 0, "row": 3, "col": 4, "on_station": False, "t_enter_s": 1.0},
               {"agent": 1, "row": 5, "col": 6, "on_station": True, "t_enter_s": 2.0},
               {"agent": 1, "row": "x", "col": 6, "on_station": True}]
    (tmp_path / "sim" / "safety.json").write_text(json.dumps({"obstacle_entries": entries}))
    rt = run_truth(tmp_path, [track(0.0, exact_agents(), [])])
    assert list(rt.obstacle_entries) == entries[:2]
    (tmp_path / "sim" / "safety.json").write_text('{"obstacle_entr')        # written as the report reads it
    assert read_obstacle_entries(tmp_path / "sim" / "safety.json") == []


def test_live_scoring_is_the_offline_runners(tmp_path):
    """The same run scored both ways: the offline runner's own figures, and the live
    report's from the run folder's truth.jsonl and track lines (rounded to the mm)."""
    from lab.offline import run_offline, write_run_folder

    scenario = ROOT / "scenarios" / "paper-horizontal.toml"
    run = run_offline(scenario, duration_s=20.0)
    write_run_folder(run, tmp_path, scenario)
    rt = run_truth(tmp_path, run.estimates)
    assert rt.name == "truth.jsonl" and rt.scans_scored == rt.scans == len(run.truth) > 15
    for key in ("agents", "targets"):
        for k, v in run.metrics[key].items():
            assert getattr(rt, key)[k] == pytest.approx(v, abs=1e-2), (key, k)
    series = run.metrics["ospa_series"]
    assert rt.ospa_series["t"] == series["t"]
    for key in ("agents_card", "targets_card"):
        assert rt.ospa_series[key] == series[key]
    for key in ("agents", "targets", "agents_ospa2", "targets_ospa2"):
        assert rt.ospa_series[key] == pytest.approx(series[key], abs=1e-2), key
    for mine, theirs in zip(rt.truth, run.truth):
        for k in ("agents", "agent_alive", "targets", "target_alive"):
            assert np.array_equal(mine[k], theirs[k]), k


@pytest.mark.slow
def test_a_demo_reports_its_tracking_against_the_simulators_truth(tmp_path):
    """A real demo (simulator child, loopback): truth.png, ospa.png and the OSPA rows; the
    agents' OSPA far below the cut-off, as only truth and tracks aligned give."""
    from lab.demo import run_demo

    out = tmp_path / "run"
    t0 = time.perf_counter()
    run_demo(ROOT / "scenarios" / "paper-horizontal.toml", speedup=10, out=out, out_stream=None, duration_s=40.0)
    assert time.perf_counter() - t0 < 60.0
    live = json.loads((out / "metrics.json").read_text())["live"]
    for name in ("truth.png", "ospa.png", "estimates.png", "plans.png"):
        assert (out / name).stat().st_size > 10_000, name
    text = (out / "report.md").read_text()
    assert "| agents tracker: OSPA / OSPA(2) / card. error |" in text
    assert "| targets tracker: OSPA / OSPA(2) / card. error |" in text
    truth = live["truth"]
    assert truth["file"] == "sim/truth.jsonl" and truth["step_s"] == 1.0
    # The simulator is still running (and buffering its truth) when the report is written:
    # its last few scans may not be scored, the rest are.
    assert truth["scans"] == live["scans_accepted"] > 30
    assert truth["scans_scored"] >= truth["scans"] - 12
    # Alignment, judged against the same run's tracks: the agents fly 25 m/s, so truth a scan
    # off in either direction scores them far worse (26-30 m against 14 m aligned on this
    # scenario's 40 s on an idle machine). The absolute figure depends on how many scans a
    # loaded machine lets the trackers keep up with (22 m once in a loaded suite run); the
    # margin over truth shifted by one scan does not.
    estimates = read_jsonl(out / "tracks.jsonl")
    lines = read_truth(out / "sim" / "truth.jsonl")
    aligned, _, _ = score_tracks(lines, estimates)
    assert aligned.summary()["ospa_mean_m"] == pytest.approx(live["agents"]["ospa_mean_m"], abs=1e-6)
    for shift in (-1.0, 1.0):
        shifted = [dict(x, t=x["t"] + shift) for x in lines]
        off, _, _ = score_tracks(shifted, estimates)
        assert off.summary()["ospa_mean_m"] > live["agents"]["ospa_mean_m"] + 4.0, (shift, off.summary())
    assert live["agents"]["ospa_mean_m"] < 30.0, live["agents"]
    assert live["targets"]["ospa_mean_m"] < 30.0, live["targets"]
    assert live["agents"]["cardinality_error_mean"] < 1.0
