"""The live ground station end to end: ``swarm-gcs demo`` (simulator child + run) on loopback."""

import json
import os
import subprocess
import sys
from pathlib import Path

import pytest

ROOT = Path(__file__).parents[2]
#: Long loopback runs (real processes and sockets): `pytest -m "not slow"` leaves them out.
pytestmark = pytest.mark.slow


def test_demo_completes_with_verified_uploads_and_a_complete_run_folder(write_scenario, tmp_path):
    path = write_scenario(agents=((100.0, 300.0), (100.0, 900.0)),
                          targets=((1800.0, 400.0, -3.0, 0.0), (1750.0, 850.0, 0.0, -2.0)), duration=300.0)
    out = tmp_path / "run"
    # Speedup 10: at 20 this 2-core machine's ground station runs behind the feed (x16-x20)
    # and vehicle 2 was replanned from stale positions until the end, in one run of three.
    proc = subprocess.run([sys.executable, "-m", "lab.cli", "demo", str(path), "--speedup", "10", "--verify",
                           "--out", str(out)], capture_output=True, text=True, timeout=240, cwd=ROOT,
                          env=dict(os.environ, MAVLINK20="1"))
    assert proc.returncode == 0, proc.stdout[-2000:] + proc.stderr[-2000:]
    assert "vehicles heard: [1, 2] of [1, 2]" in proc.stdout
    assert "mission complete" in proc.stdout
    # The plan is made before the simulator starts (an operator plans before launch), so the
    # kernels are loaded before any aircraft is in the air.
    lines = proc.stdout.splitlines()
    planned = next(i for i, x in enumerate(lines) if x.startswith("demo: planned 2 of 2 vehicles before launch"))
    launched = next(i for i, x in enumerate(lines) if x.startswith("demo: ") and "vehicles on udp" in x)
    assert planned < launched
    metrics = json.loads((out / "metrics.json").read_text())["live"]
    assert metrics["completed"] and metrics["ended_by"] == "mission complete"
    assert metrics["scans_accepted"] > 30 and metrics["scans_rejected"] == {}
    events = [json.loads(x) for x in (out / "events.jsonl").read_text().splitlines()]
    uploads = [e for e in events if e["kind"] == "upload"]
    assert uploads and all(u["ok"] and u["verified"] for u in uploads), uploads
    commands = [e for e in events if e["kind"] == "command"]
    assert {(c["sysid"], c["command"]) for c in commands if c["ok"]} >= {
        (s, c) for s in (1, 2) for c in ("arm", "mode AUTO", "mission start")}
    missions = [e for e in events if e["kind"] == "mission"]
    assert {m["sysid"] for m in missions} == {1, 2}
    # What the ground station recorded is what the simulator's sensor sent.
    feed = (out / "feed.jsonl").read_text().splitlines()
    assert len(feed) == metrics["scans_accepted"]
    sim_feed = (out / "sim" / "feed.jsonl").read_text().splitlines()
    assert feed == sim_feed[:len(feed)]
    for name in ("report.md", "estimates.png", "plans.png", "scenario.toml"):
        assert (out / name).stat().st_size > 0, name
    tlogs = sorted(out.glob("*.tlog"))
    assert len(tlogs) == 2
    from gcs.mavlink import mavutil

    for tlog in tlogs:
        conn = mavutil.mavlink_connection(str(tlog))
        types = set()
        for _ in range(20000):
            msg = conn.recv_match()
            if msg is None:
                break
            types.add(msg.get_type())
        conn.close()
        assert {"HEARTBEAT", "GLOBAL_POSITION_INT", "MISSION_ITEM_INT", "MISSION_ACK"} <= types, types


def test_live_vehicle_killed_is_detected_and_its_target_reassigned(write_scenario, tmp_path):
    # Three vehicles, two targets (one spare). Vehicle sysid 1 is killed at t = 20 s: it stops
    # answering and vanishes from the sensor. The hub reports the link lost, the brain declares
    # the agent lost and sends another vehicle to its target; the mission completes without it.
    agents = ((100.0, 250.0), (100.0, 600.0), (100.0, 950.0))
    targets = ((1800.0, 300.0, 0.0, 0.0), (1800.0, 900.0, 0.0, 0.0))
    faults = '[faults]\nevents = [ { t = 20.0, kind = "kill", agent = 0 } ]\n\n'
    path = write_scenario(agents=agents, targets=targets, faults=faults, duration=400.0)
    out = tmp_path / "run"
    # Speedup 5: the hub's link-loss timeout (3.5 s of wall time, QGroundControl's figure) is
    # then 17.5 s of mission time, well before the mission ends.
    proc = subprocess.run([sys.executable, "-m", "lab.cli", "demo", str(path), "--speedup", "5", "--out", str(out)],
                          capture_output=True, text=True, timeout=240, cwd=ROOT, env=dict(os.environ, MAVLINK20="1"))
    assert proc.returncode == 0, proc.stdout[-2000:] + proc.stderr[-2000:]
    events = [json.loads(x) for x in (out / "events.jsonl").read_text().splitlines()]
    first = {m["sysid"]: m["target"] for m in events if m["kind"] == "mission" and m["plan"] == 0}
    assert first[1] in (0, 1)
    lost = [e for e in events if e["kind"] == "vehicle" and e["event"] == "LinkLost"]
    assert [e["sysid"] for e in lost] == [1]
    takeover = [m for m in events if m["kind"] == "mission" and m["t"] > 20.0 and m["target"] == first[1]
                and m["sysid"] != 1]
    assert takeover, "the killed vehicle's target was not reassigned"
    assert "agent 0 lost" in takeover[0]["reason"]
    assert takeover[0]["t"] <= 20.0 + 10.0 + 5.0 + 1.0
    end = json.loads((out / "metrics.json").read_text())["live"]
    assert end["lost_agents"] == [0] and end["completed"]
