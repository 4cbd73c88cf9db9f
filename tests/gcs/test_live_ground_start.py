"""A live run whose aircraft start on the ground (real processes on loopback): the one that
gets its GPS fix is armed once ready and takes off with its mission's takeoff item; the one
that never gets ready is given up after the ready timeout and its target goes to the
airborne spare."""

import os
import subprocess
import sys
from pathlib import Path

import pytest

from gcs.runfolder import read_jsonl
from lab.ports import free_port_base, free_udp_port

ROOT = Path(__file__).parents[2]
ENV = dict(os.environ, MAVLINK20="1")

GROUND = """
[[sim.agents]]
agent = 0
on_ground = true
gps_fix_s = 4.0

[[sim.agents]]
agent = 1
on_ground = true
gps_fix_s = -1
"""


@pytest.mark.slow
def test_aircraft_on_the_ground_are_started_when_ready_and_given_up_when_never(write_scenario, tmp_path):
    path = write_scenario(agents=((100.0, 300.0), (100.0, 900.0), (100.0, 1100.0)),
                          targets=((1800.0, 300.0, 0.0, 0.0), (1800.0, 900.0, 0.0, 0.0)), duration=500.0,
                          density=0.0, spare="loiter")
    path.write_text(path.read_text() + GROUND)
    base, feed_port = free_port_base(3), free_udp_port()
    out = tmp_path / "run"
    sim = subprocess.Popen([sys.executable, "-m", "vehicle_sim.cli", str(path), "--speedup", "4", "--port-base",
                            str(base), "--feed", f"127.0.0.1:{feed_port}", "--out", str(tmp_path / "sim"),
                            "--duration", "500"], stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL, env=ENV)
    try:
        connect = [a for i in range(3) for a in ("--connect", f"udpin:127.0.0.1:{base + 10 * i}")]
        run = subprocess.run([sys.executable, "-m", "lab.cli", "run", str(path), *connect, "--feed-listen",
                              f"127.0.0.1:{feed_port}", "--out", str(out), "--discover", "20", "--wall-timeout", "22",
                              "--ready-timeout", "8"], capture_output=True, text=True, timeout=90, cwd=ROOT, env=ENV)
        said = run.stdout
        assert "vehicle 1: on the ground (disarmed); takes off to 100 m (373 m run)" in said, said[-3000:]
        assert "vehicle 2: on the ground" in said
        events = read_jsonl(out / "events.jsonl")
        # Vehicle 1: its first mission began with the takeoff; armed once ready, then airborne.
        first = [e for e in events if e["kind"] == "upload" and e["sysid"] == 1][0]
        assert first["ok"], first
        states = [e["state"] for e in events if e["kind"] == "ground" and e["sysid"] == 1]
        assert states[0] == "found" and "taking-off" in states and states[-1] == "airborne", states
        # Once airborne it is planned again from where it is (its takeoff run was an estimate).
        assert any(e["sysid"] == 1 and "airborne" in e["reason"] for e in events if e["kind"] == "mission"), \
            [e.get("reason") for e in events if e["kind"] == "mission"]
        metrics = read_jsonl(out / "events.jsonl")[-1]
        g1 = metrics["ground_start"]["1"]
        assert g1["state"] == "airborne" and g1["ready_s"] <= g1["armed_s"] <= g1["airborne_s"]
        # Readiness waited for the fix: 4 simulated seconds at speedup 4, about 1 s.
        assert g1["ready_s"] >= 0.5
        arm = [e for e in events if e["kind"] == "command" and e["sysid"] == 1 and e["command"] == "arm"]
        assert arm and arm[-1]["ok"]
        # Vehicle 2 never got a fix: given up with the autopilot's reason, sent nothing more.
        g2 = metrics["ground_start"]["2"]
        assert g2["state"] == "given-up" and g2["armed_s"] is None
        assert "not armed 8 s after it was found on the ground" in g2["why"] and "GPS" in g2["why"]
        assert "vehicle 2: given up" in said
        assert metrics["released"].keys() == {"2"}
        assert not [e for e in events if e["kind"] == "command" and e["sysid"] == 2 and e["command"] == "arm" and
                    e["ok"]]
        # Its target went to the airborne spare, vehicle 3.
        missions = [e for e in events if e["kind"] == "mission"]
        assert any(e["sysid"] == 3 and e["target"] == 1 for e in missions), [(e["sysid"], e["target"]) for e in
                                                                            missions]
    finally:
        sim.terminate()
        sim.wait(timeout=10)
