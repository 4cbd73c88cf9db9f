"""A live run reads each vehicle's parameters and plans it with them (real processes on
loopback): an aircraft whose own cruise speed, bank limit and loiter radius differ from the
scenario is told apart, said so, and sent missions that leave the waypoint radius to it.
Each vehicle is also given the area and obstacles as its fence, checked and enabled."""

import os
import subprocess
import sys
from pathlib import Path

import pytest

from gcs.mavlink import mavutil
from gcs.runfolder import read_jsonl
from lab.ports import free_port_base, free_udp_port

ROOT = Path(__file__).parents[2]
ENV = dict(os.environ, MAVLINK20="1")

OWN = """
[[sim.vehicle_params]]
agent = 1
AIRSPEED_CRUISE = 20.0
ROLL_LIMIT_DEG = 35.0
WP_LOITER_RAD = 150
FENCE_ACTION = 0
[[sim.vehicle_params]]
agent = 0
FENCE_ACTION = 0
"""


def _download(port: int, sysid: int, mission_type: int = 0):
    """The vehicle's mission (or fence), read with pymavlink's own mission protocol calls."""
    peer = mavutil.mavlink_connection(f"udpin:127.0.0.1:{port}", source_system=250)
    try:
        hb = peer.wait_heartbeat(timeout=10)
        assert hb is not None and peer.target_system == sysid
        for _ in range(5):
            peer.mav.mission_request_list_send(sysid, 1, mission_type)
            count = peer.recv_match(type="MISSION_COUNT", blocking=True, timeout=2.0)
            if count is not None:
                break
        assert count is not None
        items = []
        for seq in range(count.count):
            for _ in range(5):
                peer.mav.mission_request_int_send(sysid, 1, seq, mission_type)
                it = peer.recv_match(type="MISSION_ITEM_INT", blocking=True, timeout=1.0)
                if it is not None and it.seq == seq:
                    items.append(it)
                    break
        peer.mav.mission_ack_send(sysid, 1, 0, mission_type)
        return items
    finally:
        peer.close()


@pytest.mark.slow
def test_a_vehicle_with_its_own_parameters_is_planned_with_them(write_scenario, tmp_path):
    path = write_scenario(agents=((100.0, 300.0), (100.0, 900.0)),
                          targets=((1800.0, 350.0, 0.0, 0.0), (1800.0, 950.0, 0.0, 0.0)),
                          duration=500.0, run_extra='fence = "area+obstacles"')
    # The obstacles fenced (random cells the flown tracks may cut): breaches reported only.
    path.write_text(path.read_text() + OWN)
    base, feed_port = free_port_base(2), free_udp_port()
    out = tmp_path / "run"
    sim = subprocess.Popen([sys.executable, "-m", "vehicle_sim.cli", str(path), "--speedup", "4", "--port-base",
                            str(base), "--feed", f"127.0.0.1:{feed_port}", "--out", str(tmp_path / "sim"),
                            "--duration", "500"], stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL, env=ENV)
    try:
        run = subprocess.run([sys.executable, "-m", "lab.cli", "run", str(path), "--connect",
                              f"udpin:127.0.0.1:{base}", "--connect", f"udpin:127.0.0.1:{base + 10}",
                              "--feed-listen", f"127.0.0.1:{feed_port}", "--out", str(out), "--discover", "20",
                              "--wall-timeout", "12"], capture_output=True, text=True, timeout=90, cwd=ROOT, env=ENV)
        assert "vehicle 2: parameters" in run.stdout, run.stdout[-2000:]
        assert "AIRSPEED_CRUISE 20 m/s (the scenario's speed is 25 m/s)" in run.stdout
        events = read_jsonl(out / "events.jsonl")
        fetched = {e["sysid"]: e for e in events if e["kind"] == "parameters"}
        assert set(fetched) == {1, 2} and all(e["result"] == "OK" and e["missing"] == 0 for e in fetched.values())
        assert fetched[1]["differences"] == []
        notes = " | ".join(fetched[2]["differences"])
        assert "ROLL_LIMIT_DEG 35 deg" in notes and "WP_LOITER_RAD 150 m" in notes and len(fetched[2]["differences"]) == 3
        assert fetched[2]["flight"]["cruise_speed_mps"] == 20.0
        # The journal holds them, so a resumed run plans the same way.
        start = read_jsonl(out / "brain.jsonl")[0]
        assert start["k"] == "start" and start["aircraft"]["1"]["bank_limit_deg"] == 35.0
        missions = [e for e in events if e["kind"] == "mission"]
        assert {e["sysid"] for e in missions} >= {1, 2}
        assert all(e["loiter_radius_m"] >= 150.0 for e in missions if e["sysid"] == 2)
        assert all(e["loiter_radius_m"] < 150.0 for e in missions if e["sysid"] == 1)
        # On board: waypoints with param2 = 0 (the vehicle's own WP_RADIUS), the loiter at its radius.
        items = _download(base + 10, 2)
        assert items[-1].command == mavutil.mavlink.MAV_CMD_NAV_LOITER_UNLIM and abs(items[-1].param3) >= 150.0
        wps = [it for it in items[1:] if it.command == mavutil.mavlink.MAV_CMD_NAV_WAYPOINT]
        assert wps and all(it.param2 == 0.0 for it in wps)
        # Each vehicle's fence: the area and the obstacles, read back by another client.
        fences = {e["sysid"]: e for e in events if e["kind"] == "fence"}
        assert set(fences) == {1, 2} and all(e["result"] == "ENABLED" for e in fences.values()), fences
        fence = _download(base + 10, 2, mission_type=1)
        assert len(fence) == fences[2]["vertices"] and fence[0].command == 5001 and fence[0].param1 == 4
        excl = [it for it in fence if it.command == 5002]
        assert len(excl) == 4 * fences[2]["kept"] and fences[2]["kept"] > 0
        assert "fence enabled" in run.stdout
    finally:
        sim.terminate()
        sim.wait(timeout=10)
