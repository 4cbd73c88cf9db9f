"""``[run] on_complete = "land"``: after a complete mission each vehicle is sent a landing
mission to its launch point, flies it, touches down and disarms; an ArduPlane-presented and a
PX4-presented simulated vehicle, real processes on loopback."""

import json
import os
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pytest

from gcs.mavlink import mavutil
from gcs.runfolder import read_jsonl
from lab.ports import free_port_base, free_udp_port
from planner.geodesy import LocalFrame

ROOT = Path(__file__).parents[2]
ENV = dict(os.environ, MAVLINK20="1")
#: Agent 1 presents itself as PX4 (its missions have no home item).
PX4_1 = '\n[[sim.agents]]\nagent = 1\nautopilot = "px4"\n'
SITES = ((100.0, 300.0), (100.0, 900.0))


def _heard_on_the_ground(base: int, sysids, frame: LocalFrame, timeout_s: float = 10.0) -> dict:
    """Each vehicle as heard after the ground station is gone: armed bit and ENU position."""
    peers = [mavutil.mavlink_connection(f"udpin:127.0.0.1:{base + 10 * (s - 1)}", source_system=250) for s in sysids]
    got: dict = {}
    try:
        deadline = time.monotonic() + timeout_s
        while time.monotonic() < deadline and len(got) < 2 * len(sysids):
            for p in peers:
                m = p.recv_match(type=["HEARTBEAT", "GLOBAL_POSITION_INT"], blocking=True, timeout=0.2)
                if m is None or m.get_srcSystem() not in sysids:
                    continue
                if m.get_type() == "HEARTBEAT":
                    got[(m.get_srcSystem(), "armed")] = bool(m.base_mode & 128)
                else:
                    xy = frame.latlon_to_xy(np.array([m.lat * 1e-7, m.lon * 1e-7]))
                    got[(m.get_srcSystem(), "pos")] = (float(xy[0]), float(xy[1]), m.relative_alt / 1000.0)
    finally:
        for p in peers:
            p.close()
    return got


@pytest.mark.slow
def test_a_complete_mission_with_on_complete_land_lands_its_vehicles_at_their_launch_points(write_scenario, tmp_path):
    path = write_scenario(agents=SITES, targets=((700.0, 350.0, 0.0, 0.0), (700.0, 950.0, 0.0, 0.0)), density=0.0,
                          duration=400.0, extra=PX4_1)
    path.write_text(path.read_text().replace("[run]\n", '[run]\non_complete = "land"\n', 1))
    base, feed_port = free_port_base(2), free_udp_port()
    out, sim_out = tmp_path / "run", tmp_path / "sim"
    sim = subprocess.Popen([sys.executable, "-m", "vehicle_sim.cli", str(path), "--speedup", "8", "--port-base",
                            str(base), "--feed", f"127.0.0.1:{feed_port}", "--out", str(sim_out),
                            "--duration", "400"], stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL, env=ENV)
    try:
        t0 = time.monotonic()
        run = subprocess.run([sys.executable, "-m", "lab.cli", "run", str(path), "--connect",
                              f"udpin:127.0.0.1:{base}", "--connect", f"udpin:127.0.0.1:{base + 10}",
                              "--feed-listen", f"127.0.0.1:{feed_port}", "--out", str(out), "--discover", "20",
                              "--wall-timeout", "100"], capture_output=True, text=True, timeout=150, cwd=ROOT, env=ENV)
        wall = time.monotonic() - t0
        assert "vehicles landed at their launch points when the mission is complete" in run.stdout, run.stdout
        events = read_jsonl(out / "events.jsonl")
        assert [e for e in events if e["kind"] == "end"][0]["ended_by"] == "mission complete"
        (end,) = [e for e in events if e["kind"] == "end_action"]
        assert end["mode"] == "LAND" and end["why"] == "[run] on_complete = land"
        assert end["results"] == {"1": "ok", "2": "ok"}, run.stdout
        landing = json.loads((out / "metrics.json").read_text())["live"]["landing"]
        assert {s: v["result"] for s, v in landing.items()} == {"1": "disarmed", "2": "disarmed"}, run.stdout
        for s, v in landing.items():
            assert v["site"] == list(SITES[int(s) - 1])
            # first heard at 1 m or lower in the flare (85 m before the site at 25 m/s, closed form);
            # stopped after the 156 m roll-out
            assert 40.0 < v["touchdown_error_m"] < 120.0 and 100.0 < v["stop_error_m"] < 250.0
            assert v["disarmed_s"] > v["touchdown_s"]
        assert "landing: v1 disarmed, v2 disarmed" in run.stdout
        assert "landing (sysid: result)" in (out / "report.md").read_text()
        # Heard after the ground station is gone: disarmed, on the ground, near the launch point.
        frame = LocalFrame(33.2140, -87.5440, 0.0)
        heard = _heard_on_the_ground(base, (1, 2), frame)
        for s in (1, 2):
            assert heard[(s, "armed")] is False
            x, y, alt = heard[(s, "pos")]
            assert alt == 0.0 and np.hypot(x - SITES[s - 1][0], y - SITES[s - 1][1]) < 250.0
        print(f"landing figures: {landing}; ground station wall {wall:.1f} s")
    finally:
        sim.terminate()
        sim.wait(timeout=10)
    # The simulator's record: each touched down on its land point, outside any blocked cell.
    safety = json.loads((sim_out / "safety.json").read_text())
    touchdowns = {r["agent"]: r for r in safety["landings"]}
    assert set(touchdowns) == {0, 1}
    for a, r in touchdowns.items():
        assert r["error_m"] < 5.0 and not r["blocked"] and r["t_disarmed_s"] is not None
        assert (r["land_x"], r["land_y"]) == pytest.approx(SITES[a], abs=0.05)
    print(f"simulator touchdowns: {touchdowns}")
