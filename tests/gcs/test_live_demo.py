"""The live ground station end to end: ``swarm-gcs demo`` (simulator child + run) on loopback."""

import json
import os
import subprocess
import sys
from pathlib import Path

ROOT = Path(__file__).parents[2]


def test_demo_completes_with_verified_uploads_and_a_complete_run_folder(write_scenario, tmp_path):
    path = write_scenario(agents=((100.0, 300.0), (100.0, 900.0)),
                          targets=((1800.0, 400.0, -3.0, 0.0), (1750.0, 850.0, 0.0, -2.0)), duration=300.0)
    out = tmp_path / "run"
    proc = subprocess.run([sys.executable, "-m", "gcs.cli", "demo", str(path), "--speedup", "20", "--verify",
                           "--out", str(out)], capture_output=True, text=True, timeout=240, cwd=ROOT,
                          env=dict(os.environ, MAVLINK20="1"))
    assert proc.returncode == 0, proc.stdout[-2000:] + proc.stderr[-2000:]
    assert "vehicles heard: [1, 2] of [1, 2]" in proc.stdout
    assert "mission complete" in proc.stdout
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
