"""A live run with one vehicle presented as PX4 beside an ArduPlane one (real processes on
loopback): both are started and sent missions; the PX4 one's parameters are read under
PX4's names (bytewise integers), its missions carry no home item, and its fence is uploaded
and checked but not enabled (the ground station has no PX4 fence switch)."""

import math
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

PX4 = """
[[sim.agents]]
agent = 1
autopilot = "px4"
[[sim.vehicle_params]]
agent = 1
WP_LOITER_RAD = 150
FENCE_ACTION = 0
[[sim.vehicle_params]]
agent = 0
FENCE_ACTION = 0
"""


def _download(port: int, sysid: int, mission_type: int = 0):
    """The vehicle's mission and its HOME_POSITION, read with pymavlink (bounded waits)."""
    peer = mavutil.mavlink_connection(f"udpin:127.0.0.1:{port}", source_system=250)
    try:
        hb = peer.wait_heartbeat(timeout=10)
        assert hb is not None and peer.target_system == sysid
        home = peer.recv_match(type="HOME_POSITION", blocking=True, timeout=10.0)
        count = None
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
        return items, home
    finally:
        peer.close()


@pytest.mark.slow
def test_a_px4_vehicle_beside_an_arduplane_one_is_started_read_and_planned(write_scenario, tmp_path):
    path = write_scenario(agents=((100.0, 300.0), (100.0, 900.0)),
                          targets=((1800.0, 350.0, 0.0, 0.0), (1800.0, 950.0, 0.0, 0.0)),
                          duration=500.0, run_extra='fence = "area+obstacles"')
    # Breaches reported only (FENCE_ACTION 0, on PX4 GF_ACTION 1, warning): obstacles the tracks may cut.
    path.write_text(path.read_text() + PX4)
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
        events = read_jsonl(out / "events.jsonl")
        # Both started: arm, AUTO (PX4: MISSION by main/sub mode) and mission start accepted.
        commands = [e for e in events if e["kind"] == "command"]
        assert {e["sysid"] for e in commands} == {1, 2}, run.stdout[-2000:]
        assert all(e["ok"] for e in commands), commands
        assert {e["command"] for e in commands if e["sysid"] == 2} == {"arm", "mode AUTO", "mission start"}
        missions = [e for e in events if e["kind"] == "mission"]
        assert {e["sysid"] for e in missions} >= {1, 2}
        # Parameters: sysid 2 read under PX4's names.
        fetched = {e["sysid"]: e for e in events if e["kind"] == "parameters"}
        assert set(fetched) == {1, 2} and all(e["result"] == "OK" and e["missing"] == 0 for e in fetched.values())
        px4 = fetched[2]["flight"]
        assert px4["firmware"] == "px4" and fetched[1]["flight"]["firmware"] == "ardupilot"
        assert px4["sources"]["wp_radius_m"] == "NAV_ACC_RAD" and px4["sources"]["loiter_radius_m"] == "NAV_LOITER_RAD"
        assert px4["sources"]["cruise_speed_mps"] == "FW_AIRSPD_TRIM" and px4["sources"]["bank_limit_deg"] == "FW_R_LIM"
        assert px4["loiter_radius_m"] == 150.0 and px4["wp_radius_m"] == 90.0 and px4["cruise_speed_mps"] == 25.0
        assert all(e["loiter_radius_m"] >= 150.0 for e in missions if e["sysid"] == 2)
        # On board the PX4 vehicle: no home item, item 0 is the first point it flies.
        items, home = _download(base + 10, 2)
        assert items and home is not None
        first = items[0]
        assert first.command in (mavutil.mavlink.MAV_CMD_NAV_WAYPOINT, mavutil.mavlink.MAV_CMD_NAV_LOITER_UNLIM)
        assert first.frame != mavutil.mavlink.MAV_FRAME_GLOBAL    # not ArduPilot's absolute home item
        dlat_m = (first.x - home.latitude) * 1e-7 * 111_320.0
        dlon_m = (first.y - home.longitude) * 1e-7 * 111_320.0 * math.cos(math.radians(home.latitude * 1e-7))
        assert math.hypot(dlat_m, dlon_m) > 20.0
        # The ArduPlane one keeps its home item.
        items0, home0 = _download(base, 1)
        assert items0[0].x == home0.latitude and items0[0].y == home0.longitude
        # Fences: ArduPlane enabled, PX4 uploaded and checked only.
        fences = {e["sysid"]: e["result"] for e in events if e["kind"] == "fence"}
        assert fences == {1: "ENABLED", 2: "UPLOADED"}, fences
    finally:
        sim.terminate()
        sim.wait(timeout=10)
