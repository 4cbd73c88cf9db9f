"""Faults survived by the live ground station: real ``swarm-sim`` child, real MAVLink on loopback."""

import json
import os
import subprocess
import sys
from pathlib import Path

import pytest

ROOT = Path(__file__).parents[2]
#: Long loopback runs (real processes and sockets): `pytest -m "not slow"` leaves them out.
pytestmark = pytest.mark.slow


def run_demo(path, out, *, speedup, extra=(), timeout=240):
    proc = subprocess.run([sys.executable, "-m", "lab.cli", "demo", str(path), "--speedup", str(speedup),
                           "--out", str(out), *extra], capture_output=True, text=True, timeout=timeout, cwd=ROOT,
                          env=dict(os.environ, MAVLINK20="1"))
    assert proc.returncode == 0, proc.stdout[-3000:] + proc.stderr[-3000:]
    events = [json.loads(x) for x in (out / "events.jsonl").read_text().splitlines()]
    return proc, events, json.loads((out / "metrics.json").read_text())["live"]


def test_link_outage_is_detected_reconciled_by_download_and_causes_no_upload_storm(write_scenario, tmp_path):
    # Vehicle 1's link is down from t = 15 s to t = 45 s of mission time (both directions;
    # it keeps flying its mission, and the sensor keeps seeing it). At speedup 4 the hub's
    # 3.5 s wall-clock timeout is 14 s of mission time: lost near t = 29 s, back at 45 s,
    # inside the brain's 20 s grace, so its target stays with it.
    agents = ((100.0, 300.0), (100.0, 900.0))
    targets = ((1800.0, 400.0, 0.0, 0.0), (1750.0, 850.0, 0.0, 0.0))
    faults = '[faults]\nevents = [ { t = 15.0, kind = "link_loss", t_end = 45.0, agent = 0 } ]\n\n'
    path = write_scenario(agents=agents, targets=targets, faults=faults, duration=400.0)
    out = tmp_path / "run"
    proc, events, end = run_demo(path, out, speedup=4, extra=("--verify",))
    assert end["completed"], proc.stdout[-2000:]
    vehicle = [e for e in events if e["kind"] == "vehicle" and e.get("sysid") == 1]
    kinds = [e["event"] for e in vehicle if e["event"] in ("LinkLost", "LinkRestored")]
    assert kinds == ["LinkLost", "LinkRestored"], kinds
    checks = [e for e in events if e["kind"] == "reconcile"]
    assert len(checks) == 1 and checks[0]["sysid"] == 1
    assert checks[0]["intact"] is True, checks[0]
    assert checks[0]["items"] >= 2 and checks[0]["current_seq"] is not None
    # Nothing was sent to vehicle 1 between the outage and the end of the reconciliation.
    order = [e["kind"] for e in events]
    lost_at = next(i for i, e in enumerate(events) if e["kind"] == "vehicle" and e["event"] == "LinkLost")
    checked_at = order.index("reconcile")
    assert not [e for e in events[lost_at:checked_at] if e["kind"] in ("mission", "upload") and e.get("sysid") == 1]
    assert end["offline_agents"] == [] and end["lost_agents"] == []
    uploads = [e for e in events if e["kind"] == "upload"]
    assert uploads and all(u["ok"] and u["verified"] for u in uploads)
    assert "link lost; it keeps its mission" in proc.stdout and "mission intact" in proc.stdout
    health = [e for e in events if e["kind"] == "health"]
    assert health and all(e["rss_mb"] > 20.0 and e["threads"] >= 2 for e in health)
    assert end["end_peak_rss_mb"] >= max(e["rss_mb"] for e in health)
    # The journal reproduces the live trackers exactly, link changes included.
    assert_track_reproduces(out, tmp_path / "replayed.jsonl")


def assert_track_reproduces(out, dest):
    proc = subprocess.run([sys.executable, "-m", "lab.cli", "track", str(out / "feed.jsonl"), "--scenario",
                           str(out / "scenario.toml"), "--journal", str(out / "brain.jsonl"), "--out", str(dest)],
                          capture_output=True, text=True, timeout=240, cwd=ROOT, env=dict(os.environ, MAVLINK20="1"))
    assert proc.returncode == 0, proc.stderr[-2000:]
    live = (out / "tracks.jsonl").read_text().splitlines()
    replayed = dest.read_text().splitlines()
    assert len(live) > 20 and replayed == live
