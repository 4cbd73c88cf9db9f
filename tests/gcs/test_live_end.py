"""How a live run ends: ``--on-exit`` switches the vehicles when the run stops before the
mission is complete, ``[run] on_complete`` when it is (real processes on loopback)."""

import json
import os
import subprocess
import sys
import time
from pathlib import Path

import pytest

from gcs.mavlink import mavutil
from gcs.runfolder import read_jsonl
from gcs.scenario import parse_scenario
from lab.ports import free_port_base, free_udp_port
from planner.schema import ScenarioError, load_toml

ROOT = Path(__file__).parents[2]
ENV = dict(os.environ, MAVLINK20="1")
#: ArduPlane's custom mode number of RTL.
RTL = 11


@pytest.mark.slow
def test_a_run_stopped_early_with_on_exit_rtl_switches_its_vehicles_to_rtl(write_scenario, tmp_path):
    path = write_scenario(agents=((100.0, 300.0),), targets=((1800.0, 350.0, 0.0, 0.0),), duration=500.0)
    base, feed_port = free_port_base(1), free_udp_port()
    out = tmp_path / "run"
    sim = subprocess.Popen([sys.executable, "-m", "vehicle_sim.cli", str(path), "--speedup", "4", "--port-base",
                            str(base), "--feed", f"127.0.0.1:{feed_port}", "--out", str(tmp_path / "sim"),
                            "--duration", "500"], stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL, env=ENV)
    peer = None
    try:
        run = subprocess.run([sys.executable, "-m", "lab.cli", "run", str(path), "--connect",
                              f"udpin:127.0.0.1:{base}", "--feed-listen", f"127.0.0.1:{feed_port}", "--out",
                              str(out), "--discover", "20", "--wall-timeout", "15", "--on-exit", "rtl"],
                             capture_output=True, text=True, timeout=90, cwd=ROOT, env=ENV)
        assert "if the run stops before (--on-exit)" in run.stdout and "switched to RTL" in run.stdout
        events = read_jsonl(out / "events.jsonl")
        (end,) = [e for e in events if e["kind"] == "end_action"]
        assert end["mode"] == "RTL" and end["why"] == "--on-exit rtl" and end["results"] == {"1": "ok"}
        assert [e for e in events if e["kind"] == "end"][0]["ended_by"] == "wall timeout"
        assert "RTL accepted by v1" in run.stdout
        # The vehicle itself, heard after the ground station is gone, flies RTL.
        peer = mavutil.mavlink_connection(f"udpin:127.0.0.1:{base}", source_system=250)
        deadline, mode = time.monotonic() + 10.0, None
        while time.monotonic() < deadline and mode != RTL:
            m = peer.recv_match(type="HEARTBEAT", blocking=True, timeout=1.0)
            if m is not None and m.get_srcSystem() == 1:
                mode = m.custom_mode
        assert mode == RTL
    finally:
        if peer is not None:
            peer.close()
        sim.terminate()
        sim.wait(timeout=10)


def test_on_complete_is_checked_with_the_key_named_and_land_is_accepted(write_scenario):
    path = write_scenario(agents=((100.0, 300.0),), targets=((1800.0, 350.0, 0.0, 0.0),))
    data = load_toml(path)
    data["run"]["on_complete"] = "rtl"
    assert parse_scenario(data).run.on_complete == "rtl"
    data["run"]["on_complete"] = "land"
    assert parse_scenario(data).run.on_complete == "land"
    data["run"]["on_complete"] = "crash"
    with pytest.raises(ScenarioError, match="on_complete"):
        parse_scenario(data)
    assert json.dumps(parse_scenario({**data, "run": {"duration_s": 10.0}}).run.on_complete) == '"loiter"'


@pytest.mark.slow
def test_a_complete_mission_with_on_complete_rtl_sends_its_vehicles_home(write_scenario, tmp_path):
    path = write_scenario(agents=((100.0, 300.0),), targets=((700.0, 350.0, 0.0, 0.0),), density=0.0,
                          duration=300.0)
    path.write_text(path.read_text().replace("[run]\n", '[run]\non_complete = "rtl"\n', 1))
    base, feed_port = free_port_base(1), free_udp_port()
    out = tmp_path / "run"
    sim = subprocess.Popen([sys.executable, "-m", "vehicle_sim.cli", str(path), "--speedup", "8", "--port-base",
                            str(base), "--feed", f"127.0.0.1:{feed_port}", "--out", str(tmp_path / "sim"),
                            "--duration", "300"], stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL, env=ENV)
    try:
        run = subprocess.run([sys.executable, "-m", "lab.cli", "run", str(path), "--connect",
                              f"udpin:127.0.0.1:{base}", "--feed-listen", f"127.0.0.1:{feed_port}", "--out",
                              str(out), "--discover", "20", "--wall-timeout", "60"],
                             capture_output=True, text=True, timeout=120, cwd=ROOT, env=ENV)
        assert "vehicles switched to RTL when the mission is complete" in run.stdout
        events = read_jsonl(out / "events.jsonl")
        assert [e for e in events if e["kind"] == "end"][0]["ended_by"] == "mission complete"
        (end,) = [e for e in events if e["kind"] == "end_action"]
        assert end == {**end, "mode": "RTL", "why": "[run] on_complete = rtl", "results": {"1": "ok"}}
    finally:
        sim.terminate()
        sim.wait(timeout=10)
