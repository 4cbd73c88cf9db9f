"""``swarm-gcs offline`` writes a complete run folder; ``swarm-gcs track`` replays its feed."""

import json
import os
import subprocess
import sys
from pathlib import Path

ROOT = Path(__file__).parents[2]


def run_cli(*args, timeout=300):
    return subprocess.run([sys.executable, "-m", "lab.cli", *map(str, args)], capture_output=True, text=True,
                          timeout=timeout, cwd=ROOT, env=dict(os.environ, MAVLINK20="1"))


def test_offline_run_folder_and_track_replay(write_scenario, tmp_path):
    path = write_scenario(agents=((100.0, 300.0), (100.0, 900.0)),
                          targets=((1800.0, 400.0, -3.0, 0.0), (1750.0, 850.0, 0.0, -2.0)))
    out = tmp_path / "run"
    proc = run_cli("offline", path, "--seeds", "2", "--truth-planning", "--out", out)
    assert proc.returncode == 0, proc.stderr
    assert "completion 100% over 2 seeds" in proc.stdout
    for name in ("scenario.toml", "feed.jsonl", "truth.jsonl", "events.jsonl", "metrics.json", "report.md",
                 "truth.png", "estimates.png", "ospa.png", "plans.png"):
        assert (out / name).stat().st_size > 0, name
    metrics = json.loads((out / "metrics.json").read_text())
    seeds = metrics["seeds"]
    assert [r["seed"] for r in seeds["runs"]] == [3, 4]
    assert seeds["summary"]["completion_rate"] == 1.0
    # Tracker-driven over truth-planned time to complete, per seed, on this scenario (seeds
    # 1-20): 0.997-1.409, mean 1.10; here the mean of seeds 3 and 4 (1.30 and 1.01). Below
    # 0.95 truth planning would be doing worse than the trackers (it cannot, by more than a
    # lucky capture); above 1.45 (the two worst seeds of 20 average 1.36) tracking or
    # planning on estimates got slower.
    assert 0.95 <= seeds["price_of_uncertainty"] <= 1.45
    report = (out / "report.md").read_text()
    assert "Price of uncertainty" in report and "![truth](truth.png)" in report
    events = [json.loads(line) for line in (out / "events.jsonl").read_text().splitlines()]
    kinds = {e["kind"] for e in events}
    assert {"mission", "estimates", "replan"} <= kinds
    feed_lines = (out / "feed.jsonl").read_text().splitlines()
    assert len(feed_lines) == sum(e["kind"] == "estimates" for e in events)

    # Replay the recorded feed, with two broken lines slipped in: they are refused and counted.
    feed = tmp_path / "feed.jsonl"
    feed.write_text("\n".join(feed_lines[:30] + ["{broken", feed_lines[10]] + feed_lines[30:60]) + "\n")
    tracks = tmp_path / "tracks.jsonl"
    proc = run_cli("track", feed, "--scenario", path, "--out", tracks)
    assert proc.returncode == 0, proc.stderr
    assert "60 scans tracked (json recording); rejected: json 1, seq-order 1" in proc.stderr
    lines = [json.loads(x) for x in tracks.read_text().splitlines()]
    assert len(lines) == 60
    assert [ln["t"] for ln in lines] == [json.loads(x)["t"] for x in feed_lines[:60]]
    last = lines[-1]
    assert len(last["targets"]) == 2
    for e in last["targets"] + last["agents"]:
        assert set(e) >= {"label", "x", "y", "vx", "vy"} and len(e["label"]) == 2
    # Labels persist: the targets' labels at the end were already there 20 scans before.
    early = {tuple(e["label"]) for e in lines[-20]["targets"]}
    assert {tuple(e["label"]) for e in last["targets"]} <= early


def test_offline_bad_scenario_exits_2(tmp_path):
    bad = tmp_path / "bad.toml"
    bad.write_text("[area]\nbounds_m = [0, 0, 10, 10]\n")
    proc = run_cli("offline", bad)
    assert proc.returncode == 2 and "area.origin: is required" in proc.stderr
