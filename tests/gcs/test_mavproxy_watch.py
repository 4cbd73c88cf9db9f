"""A second, independent GCS (MAVProxy, headless) watching the same vehicle sees the mission
our hub uploaded, and the fence our ground station set up and enabled: MAVProxy is the
vehicle's router (its master link) and forwards to us."""

import os
import socket
import subprocess
import sys
import threading
import time
from pathlib import Path

import numpy as np
import pytest
from pymavlink import mavwp

from gcs.mavlink import MavlinkHub
from gcs.plan_preview import initial_plan, missions_of
from gcs.scenario import load_scenario

MAVPROXY = Path(sys.executable).with_name("mavproxy.py")


def _free_udp() -> int:
    s = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    s.bind(("127.0.0.1", 0))
    port = s.getsockname()[1]
    s.close()
    return port


def _end(proc):
    if proc.poll() is None:
        proc.terminate()
        try:
            proc.wait(timeout=5)
        except subprocess.TimeoutExpired:
            proc.kill()
            proc.wait(timeout=5)


def test_mavproxy_sees_the_mission_our_hub_uploaded(write_scenario, tmp_path):
    if not MAVPROXY.exists():
        # make install puts MAVProxy beside the interpreter; without it this would only time out.
        pytest.fail(f"{MAVPROXY} is missing: pip install --no-deps MAVProxy pyserial (make install does)")
    path = write_scenario(agents=((100.0, 300.0),), targets=((1800.0, 700.0, 0.0, 0.0),), duration=600.0)
    items = missions_of(initial_plan(load_scenario(path)))[0]
    master, ours = _free_udp(), _free_udp()
    env = dict(os.environ, HOME=str(tmp_path), MAVLINK20="1")
    sim = subprocess.Popen([sys.executable, "-m", "vehicle_sim.cli", str(path), "--port-base", str(master),
                            "--out", str(tmp_path / "sim")], stdout=subprocess.DEVNULL, stderr=subprocess.PIPE)
    mp = None
    hub = MavlinkHub([f"udpin:127.0.0.1:{ours}"])
    lines: list[str] = []
    try:
        mp = subprocess.Popen([sys.executable, str(MAVPROXY), f"--master=udpin:127.0.0.1:{master}",
                               f"--out=udpout:127.0.0.1:{ours}", f"--state-basedir={tmp_path / 'mp'}",
                               "--default-modules=wp"],
                              stdin=subprocess.PIPE, stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True,
                              env=env, cwd=tmp_path)
        threading.Thread(target=lambda: [lines.append(x) for x in iter(mp.stdout.readline, "")], daemon=True).start()

        def wait_for(text, timeout):
            deadline = time.monotonic() + timeout
            while time.monotonic() < deadline:
                if any(text in x for x in list(lines)):
                    return True
                if mp.poll() is not None:
                    pytest.fail(f"mavproxy.py exited with {mp.returncode} before {text!r}:\n" + "".join(lines))
                time.sleep(0.1)
            return False

        assert wait_for("Detected vehicle 1:1", 30.0), "".join(lines)
        hub.start()
        assert 1 in hub.wait_for_vehicles([1], timeout_s=15.0), "our hub never heard the vehicle through MAVProxy"
        result = hub.upload_mission(1, list(items), set_current=1, verify=True).result(timeout=30.0)
        assert result.ok and result.verified, result
        saved = tmp_path / "seen.waypoints"
        mp.stdin.write(f"wp save {saved}\n")
        mp.stdin.flush()
        assert wait_for(f"Saved {len(items)} waypoints", 20.0), "".join(lines)
        mp.stdin.write("exit\n")
        mp.stdin.flush()
    finally:
        hub.close()
        if mp is not None:
            _end(mp)
        _end(sim)
    loader = mavwp.MAVWPLoader()
    assert loader.load(str(saved)) == len(items)
    seen = [loader.wp(i) for i in range(len(items))]
    # Waypoints and the loiter as we planned them (home is the vehicle's own, ArduPilot-style).
    for it, wp in zip(items[1:], seen[1:]):
        assert wp.command == it.command
        np.testing.assert_allclose([wp.x, wp.y], [it.lat, it.lon], atol=2e-7)
        assert wp.z == it.alt and wp.param2 == it.param2 and wp.param3 == it.param3


def test_mavproxy_reads_back_the_fence_our_ground_station_set_up(write_scenario, tmp_path):
    """The fence set up by the ground station (area and obstacles, checked and enabled) as
    MAVProxy's own fence module downloads it, and FENCE_ENABLE as its parameter module reads it."""
    from gcs.live.fence_setup import set_up_fence
    from gcs.missions.fence import build_fence
    from planner.fence import plan_fence
    from planner.grid import build_occupancy

    if not MAVPROXY.exists():
        pytest.fail(f"{MAVPROXY} is missing: pip install --no-deps MAVProxy pyserial (make install does)")
    path = write_scenario(agents=((100.0, 300.0),), targets=((1800.0, 700.0, 0.0, 0.0),), duration=600.0,
                          density=0.05)
    scenario = load_scenario(path)
    grid = build_occupancy(scenario.mission)
    frame = scenario.mission.area.origin
    expected = build_fence(frame, plan_fence(grid, margin_m=250.0))
    master, ours = _free_udp(), _free_udp()
    env = dict(os.environ, HOME=str(tmp_path), MAVLINK20="1")
    sim = subprocess.Popen([sys.executable, "-m", "vehicle_sim.cli", str(path), "--port-base", str(master),
                            "--out", str(tmp_path / "sim")], stdout=subprocess.DEVNULL, stderr=subprocess.PIPE)
    mp = None
    hub = MavlinkHub([f"udpin:127.0.0.1:{ours}"])
    lines: list[str] = []
    try:
        mp = subprocess.Popen([sys.executable, str(MAVPROXY), f"--master=udpin:127.0.0.1:{master}",
                               f"--out=udpout:127.0.0.1:{ours}", f"--state-basedir={tmp_path / 'mp'}",
                               "--default-modules=fence,param"],
                              stdin=subprocess.PIPE, stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True,
                              env=env, cwd=tmp_path)
        threading.Thread(target=lambda: [lines.append(x) for x in iter(mp.stdout.readline, "")], daemon=True).start()

        def wait_for(text, timeout, after=0):
            deadline = time.monotonic() + timeout
            while time.monotonic() < deadline:
                if any(text in x for x in list(lines)[after:]):
                    return True
                if mp.poll() is not None:
                    pytest.fail(f"mavproxy.py exited with {mp.returncode} before {text!r}:\n" + "".join(lines))
                time.sleep(0.1)
            return False

        assert wait_for("Detected vehicle 1:1", 30.0), "".join(lines)
        hub.start()
        assert 1 in hub.wait_for_vehicles([1], timeout_s=15.0), "our hub never heard the vehicle through MAVProxy"
        assert hub.fetch_parameters(1).result(timeout=30.0).result == "OK"
        out = set_up_fence(hub, 1, frame, grid, obstacles=True, margin_m=250.0, flight_alt_m=100.0)
        assert out.result == "ENABLED" and out.kept > 0 and out.vertices == len(expected), out
        n = len(lines)
        mp.stdin.write("fence list\n")
        mp.stdin.flush()
        assert wait_for(f"Saved {len(expected)} fence items", 20.0, after=n), "".join(lines[n:])
        n = len(lines)
        mp.stdin.write("param fetch FENCE_ENABLE\n")
        mp.stdin.flush()
        assert wait_for("FENCE_ENABLE = 1", 10.0, after=n), "".join(lines[n:])
        mp.stdin.write("exit\n")
        mp.stdin.flush()
    finally:
        hub.close()
        if mp is not None:
            _end(mp)
        _end(sim)
    saved = tmp_path / "mp" / "fence-items.txt"
    loader = mavwp.MAVWPLoader()
    assert loader.load(str(saved)) == len(expected)
    for it in expected:
        wp = loader.wp(it.seq)
        assert (wp.command, wp.param1) == (it.command, it.param1)
        np.testing.assert_allclose([wp.x, wp.y], [it.lat, it.lon], atol=2e-7)
