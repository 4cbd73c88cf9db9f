"""The ``swarm-sim`` process end to end: exit codes, signals, feed and truth files, and
MAVProxy (headless, commands on stdin) loading a QGC WPL 110 file and reading it back."""

from __future__ import annotations

import json
import os
import signal
import socket
import subprocess
import sys
import threading
import time
from pathlib import Path

import numpy as np
import pytest

from sim_mavpeer import free_port_base

SIM = [sys.executable, "-m", "vehicle_sim.cli"]
MAVPROXY = Path(sys.executable).with_name("mavproxy.py")


def _require_mavproxy() -> None:
    """Fail at once, saying what to install, when MAVProxy is not in this environment
    (instead of waiting 30 s for a vehicle it never sees). Not a skip: the test is part of
    the suite, and ``make install`` installs MAVProxy."""
    if not MAVPROXY.is_file():
        pytest.fail(f"MAVProxy is not installed in this environment ({MAVPROXY} is missing); install it with "
                    f"`{sys.executable} -m pip install --no-deps MAVProxy pyserial` (as `make install` does)",
                    pytrace=False)


def _end(proc: subprocess.Popen) -> None:
    if proc.poll() is None:
        proc.terminate()
        try:
            proc.wait(timeout=5)
        except subprocess.TimeoutExpired:
            proc.kill()
            proc.wait(timeout=5)


def test_bad_scenario_exits_2_naming_the_key(write_scenario):
    path = write_scenario("[sensor]\np_detect = 2.0\n")
    r = subprocess.run(SIM + [str(path)], capture_output=True, text=True, timeout=60)
    assert r.returncode == 2
    assert r.stderr.strip().splitlines() == ["swarm-sim: sensor.p_detect: must be <= 1, got 2"]
    r = subprocess.run(SIM + [str(path), "--speedup", "fast"], capture_output=True, text=True, timeout=60)
    assert r.returncode == 2 and "--speedup" in r.stderr


def test_run_writes_feed_and_truth_and_stops_on_sigterm(write_scenario, tmp_path):
    path = write_scenario("[sensor]\nrate_hz = 2.0\nclutter_rate = 0.0\np_detect = 1.0\nsigma_m = 0.0\n")
    base = free_port_base(2)
    rx = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    rx.bind(("127.0.0.1", 0))
    rx.settimeout(0.5)
    out = tmp_path / "run"
    proc = subprocess.Popen(SIM + [str(path), "--speedup", "10", "--port-base", str(base), "--out", str(out),
                                   "--feed", f"127.0.0.1:{rx.getsockname()[1]}", "--seed", "5"],
                            stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    try:
        scans = []
        deadline = time.monotonic() + 30
        while len(scans) < 6 and time.monotonic() < deadline:
            try:
                scans.append(json.loads(rx.recv(70000)))
            except socket.timeout:
                continue
        proc.send_signal(signal.SIGTERM)
        _out, err = proc.communicate(timeout=20)
        assert proc.returncode == 0, err
    finally:
        _end(proc)
        rx.close()
    assert len(scans) == 6
    assert [s["seq"] for s in scans] == list(range(scans[0]["seq"], scans[0]["seq"] + 6))
    assert all(s["type"] == "scan" and s["v"] == 1 and s["frame"] == "enu" for s in scans)
    assert [s["t"] for s in scans][1] - scans[0]["t"] == pytest.approx(0.5)
    # no clutter, no misses, no noise: exactly the 2 agents and the 1 target
    assert all(len(s["detections"]) == 3 for s in scans)
    truth = [json.loads(x) for x in (out / "truth.jsonl").read_text().splitlines()]
    feed = [json.loads(x) for x in (out / "feed.jsonl").read_text().splitlines()]
    assert len(truth) == len(feed) >= 6
    for tr, sc in zip(truth, feed):
        assert tr["t"] == sc["t"]
        true_pts = sorted([(a["x"], a["y"]) for a in tr["agents"]] + [(g["x"], g["y"]) for g in tr["targets"]])
        got = np.array(sorted(map(tuple, sc["detections"])))
        np.testing.assert_allclose(got, np.array(true_pts), atol=1e-3)
    assert (out / "scenario.toml").read_text() == path.read_text()
    assert json.loads((out / "safety.json").read_text())["arrival_radius_m"] == 50.0


WPL = """QGC WPL 110
0\t1\t0\t16\t0.000000\t0.000000\t0.000000\t0.000000\t33.217600\t-87.542900\t0.000000\t1
1\t0\t3\t16\t0.000000\t0.000000\t0.000000\t0.000000\t33.217600\t-87.537600\t100.000000\t1
2\t0\t3\t16\t0.000000\t30.000000\t0.000000\t0.000000\t33.222100\t-87.534400\t110.000000\t1
3\t0\t3\t17\t0.000000\t0.000000\t80.000000\t0.000000\t33.222100\t-87.528000\t100.000000\t1
"""


def test_mavproxy_loads_qgc_wpl_and_reads_back_identical_list(write_scenario, tmp_path):
    _require_mavproxy()
    path = write_scenario()
    base = free_port_base(2)
    wp_in = tmp_path / "in.txt"
    wp_out = tmp_path / "out.txt"
    wp_in.write_text(WPL)
    env = dict(os.environ, HOME=str(tmp_path), MAVLINK20="1")
    sim = subprocess.Popen(SIM + [str(path), "--port-base", str(base), "--out", str(tmp_path / "run")],
                           stdout=subprocess.DEVNULL, stderr=subprocess.PIPE)
    mp = None
    try:
        mp = subprocess.Popen([sys.executable, str(MAVPROXY), f"--master=udpin:127.0.0.1:{base}",
                               f"--state-basedir={tmp_path / 'mpstate'}", "--default-modules=wp,mode"],
                              stdin=subprocess.PIPE, stdout=subprocess.PIPE, stderr=subprocess.STDOUT,
                              text=True, env=env, cwd=tmp_path)

        lines: list[str] = []

        def read_output() -> None:
            for line in iter(mp.stdout.readline, ""):
                lines.append(line)

        reader = threading.Thread(target=read_output, daemon=True)
        reader.start()

        def say(cmd: str) -> None:
            mp.stdin.write(cmd + "\n")
            mp.stdin.flush()

        def wait_for(text: str, timeout: float) -> bool:
            deadline = time.monotonic() + timeout
            while time.monotonic() < deadline:
                if any(text in line for line in list(lines)):
                    return True
                if mp.poll() is not None:
                    # MAVProxy exited (a broken install, a bad option): say so now, with its
                    # output, rather than after the timeout.
                    reader.join(timeout=2)
                    pytest.fail(f"mavproxy.py exited with code {mp.returncode} before printing {text!r}:\n"
                                + "".join(lines), pytrace=False)
                time.sleep(0.1)
            return False

        # MAVProxy reads commands from stdin; send them once it has seen the vehicle.
        assert wait_for("Detected vehicle 1:1", 30.0), "".join(lines)
        say(f"wp load {wp_in}")
        assert wait_for("Got MISSION_ACK: TYPE_MISSION: ACCEPTED", 20.0), "".join(lines)
        say(f"wp save {wp_out}")
        assert wait_for("Saved 4 waypoints", 20.0), "".join(lines)
        say("exit")
        try:
            mp.wait(timeout=10)
        except subprocess.TimeoutExpired:
            mp.kill()
            mp.wait(timeout=5)
        reader.join(timeout=5)
        log = "".join(lines)
    finally:
        if mp is not None:
            _end(mp)
        _end(sim)
    assert "Got MISSION_ACK: TYPE_MISSION: ACCEPTED" in log, log
    assert wp_out.read_text() == WPL


def test_unwritable_run_folder_exits_1(write_scenario, tmp_path):
    blocker = tmp_path / "file"
    blocker.write_text("not a folder")
    r = subprocess.run(SIM + [str(write_scenario()), "--out", str(blocker / "run"), "--no-telemetry",
                              "--duration", "1"], capture_output=True, text=True, timeout=60)
    assert r.returncode == 1 and r.stderr.startswith("swarm-sim: ")
