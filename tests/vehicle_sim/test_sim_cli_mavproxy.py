"""The ``swarm-sim`` process end to end: exit codes, signals, feed and truth files, and
MAVProxy (headless, commands on stdin) loading a QGC WPL 110 file and reading it back, and
fetching and setting the simulated vehicle's parameters."""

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
from sim_mavpeer import SimThread, free_port_base

from vehicle_sim.params import PARAMS
from vehicle_sim.scenario import load_sim_scenario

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


class _MavProxy:
    """``mavproxy.py`` on ``udpin:127.0.0.1:port``, headless: commands on stdin, every output
    line collected by a reader thread. ``close()`` exits it (killed if it will not)."""

    def __init__(self, port: int, tmp_path: Path, *, modules: str) -> None:
        env = dict(os.environ, HOME=str(tmp_path), MAVLINK20="1")
        self.lines: list[str] = []
        self.proc = subprocess.Popen([sys.executable, str(MAVPROXY), f"--master=udpin:127.0.0.1:{port}",
                                      f"--state-basedir={tmp_path / 'mpstate'}", f"--default-modules={modules}"],
                                     stdin=subprocess.PIPE, stdout=subprocess.PIPE, stderr=subprocess.STDOUT,
                                     text=True, env=env, cwd=tmp_path)
        self._reader = threading.Thread(target=self._read, daemon=True)
        self._reader.start()

    def _read(self) -> None:
        for line in iter(self.proc.stdout.readline, ""):
            self.lines.append(line)

    @property
    def log(self) -> str:
        return "".join(self.lines)

    def say(self, cmd: str) -> None:
        self.proc.stdin.write(cmd + "\n")
        self.proc.stdin.flush()

    def wait_for(self, text: str, timeout: float, *, after: int = 0) -> bool:
        """Whether a line from line ``after`` on contains ``text`` within ``timeout`` s."""
        deadline = time.monotonic() + timeout
        while time.monotonic() < deadline:
            if any(text in line for line in self.lines[after:]):
                return True
            if self.proc.poll() is not None:
                # MAVProxy exited (a broken install, a bad option): say so now, with its
                # output, rather than after the timeout.
                self._reader.join(timeout=2)
                pytest.fail(f"mavproxy.py exited with code {self.proc.returncode} before printing {text!r}:\n"
                            + self.log, pytrace=False)
            time.sleep(0.1)
        return False

    def close(self) -> None:
        if self.proc.poll() is None:
            try:
                self.say("exit")
                self.proc.wait(timeout=10)
            except (OSError, subprocess.TimeoutExpired):
                pass
        _end(self.proc)
        self._reader.join(timeout=5)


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
    sim = subprocess.Popen(SIM + [str(path), "--port-base", str(base), "--out", str(tmp_path / "run")],
                           stdout=subprocess.DEVNULL, stderr=subprocess.PIPE)
    mp = None
    try:
        mp = _MavProxy(base, tmp_path, modules="wp,mode")
        # MAVProxy reads commands from stdin; send them once it has seen the vehicle.
        assert mp.wait_for("Detected vehicle 1:1", 30.0), mp.log
        mp.say(f"wp load {wp_in}")
        assert mp.wait_for("Got MISSION_ACK: TYPE_MISSION: ACCEPTED", 20.0), mp.log
        mp.say(f"wp save {wp_out}")
        assert mp.wait_for("Saved 4 waypoints", 20.0), mp.log
    finally:
        if mp is not None:
            mp.close()
        _end(sim)
    assert "Got MISSION_ACK: TYPE_MISSION: ACCEPTED" in mp.log, mp.log
    assert wp_out.read_text() == WPL


@pytest.mark.slow
def test_mavproxy_fetches_shows_and_sets_the_simulated_parameters(write_scenario, tmp_path):
    """MAVProxy's own parameter module against the simulator (in a thread, so its store can
    be looked at): the list arrives whole, ``param show`` has the vehicle's own value (a
    ``[[sim.vehicle_params]]`` override), and ``param set`` changes it in the vehicle."""
    _require_mavproxy()
    sc = load_sim_scenario(write_scenario("[[sim.vehicle_params]]\nagent = 0\nWP_RADIUS = 60\n"))
    base = free_port_base(2)
    mp = None
    with SimThread(sc, speedup=1.0, port_base=base) as sim:
        try:
            mp = _MavProxy(base, tmp_path, modules="param")
            assert mp.wait_for("Detected vehicle 1:1", 30.0), mp.log
            n = len(mp.lines)
            mp.say("param fetch")
            assert mp.wait_for(f"Received {len(PARAMS)} parameters", 20.0, after=n), mp.log
            n = len(mp.lines)
            mp.say("param show WP_RADIUS")
            assert mp.wait_for("WP_RADIUS        60.0", 10.0, after=n), mp.log
            mp.say("param set WP_RADIUS 75")
            deadline = time.monotonic() + 10.0
            while sim.world.params[0].get("WP_RADIUS") != 75.0 and time.monotonic() < deadline:
                time.sleep(0.05)
            assert sim.world.params[0].get("WP_RADIUS") == 75.0, mp.log
            assert sim.world.navigator.wp_radius[0] == 75.0
            # and the vehicle says so when asked again
            n = len(mp.lines)
            mp.say("param fetch WP_RADIUS")
            assert mp.wait_for("WP_RADIUS = 75.0", 10.0, after=n), mp.log
            assert sim.rt.vehicles[0].params.unknown == 0 and sim.rt.vehicles[0].errors == 0
        finally:
            if mp is not None:
                mp.close()


def test_unwritable_run_folder_exits_1(write_scenario, tmp_path):
    blocker = tmp_path / "file"
    blocker.write_text("not a folder")
    r = subprocess.run(SIM + [str(write_scenario()), "--out", str(blocker / "run"), "--no-telemetry",
                              "--duration", "1"], capture_output=True, text=True, timeout=60)
    assert r.returncode == 1 and r.stderr.startswith("swarm-sim: ")
