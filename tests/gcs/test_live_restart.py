"""The ground station killed (SIGKILL) mid-mission and restarted with ``--resume``.

Real processes on loopback: ``swarm-sim`` keeps flying while the ground station is dead;
the new ground station rebuilds its brain from the run folder, downloads every vehicle's
mission before sending anything, and finishes the mission without re-flying legs.
"""

import json
import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest

from gcs.runfolder import read_jsonl
from lab.ports import free_port_base, free_udp_port

ROOT = Path(__file__).parents[2]
#: Long loopback runs (real processes and sockets): `pytest -m "not slow"` leaves them out.
pytestmark = pytest.mark.slow
ENV = dict(os.environ, MAVLINK20="1")


#: The run folder's line logs, each appended to by both processes.
RUN_LOGS = ("events.jsonl", "feed.jsonl", "tracks.jsonl", "brain.jsonl")
#: What a write cut by SIGKILL leaves.
CUT_LINE = b'{"kind": "upload", "sysid": 1, "ok": tr'


def _strict_jsonl(path):
    """Every line of ``path`` as JSON; a broken line fails the test (no skipping)."""
    raw = path.read_bytes()
    assert raw.endswith(b"\n"), f"{path.name} ends in a partial line"
    return [json.loads(line) for line in raw.splitlines()]


def _lines(path):
    return path.read_bytes().splitlines() if path.exists() else []


def _mission_current(tlog):
    """``(wall time s, seq)`` of every MISSION_CURRENT in a tlog."""
    from gcs.mavlink import mavutil

    conn = mavutil.mavlink_connection(str(tlog))
    out = []
    try:
        for _ in range(200000):
            msg = conn.recv_match(type="MISSION_CURRENT")
            if msg is None:
                break
            out.append((msg._timestamp, int(msg.seq)))
    finally:
        conn.close()
    return out


def test_killed_ground_station_resumes_from_its_run_folder(write_scenario, tmp_path):
    agents = ((100.0, 300.0), (100.0, 900.0))
    targets = ((1800.0, 350.0, 0.0, 0.0), (1800.0, 900.0, 0.0, 0.0))
    path = write_scenario(agents=agents, targets=targets, duration=500.0)
    base, feed_port = free_port_base(2), free_udp_port()
    out = tmp_path / "run"
    run_cmd = [sys.executable, "-m", "lab.cli", "run", str(path), "--connect", f"udpin:127.0.0.1:{base}",
               "--connect", f"udpin:127.0.0.1:{base + 10}", "--feed-listen", f"127.0.0.1:{feed_port}",
               "--out", str(out), "--verify", "--discover", "20", "--wall-timeout", "150"]
    sim = subprocess.Popen([sys.executable, "-m", "vehicle_sim.cli", str(path), "--speedup", "4", "--port-base",
                            str(base), "--feed", f"127.0.0.1:{feed_port}", "--out", str(tmp_path / "sim"),
                            "--duration", "500"], stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL, env=ENV)
    first = second = None
    try:
        first = subprocess.Popen(run_cmd, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL, cwd=ROOT, env=ENV)
        deadline = time.monotonic() + 90.0
        while time.monotonic() < deadline:
            events = read_jsonl(out / "events.jsonl") if (out / "events.jsonl").exists() else []
            ok = {e["sysid"] for e in events if e["kind"] == "upload" and e["ok"]}
            if ok == {1, 2} and len(_lines(out / "feed.jsonl")) >= 40:
                break
            time.sleep(0.2)
        else:
            raise AssertionError("the first ground station did not get going")
        first.send_signal(signal.SIGKILL)
        first.wait(timeout=10)
        killed_at = time.time()

        # A run killed at any moment leaves a readable run folder.
        for name in RUN_LOGS:
            raw = _lines(out / name)
            assert len(raw) >= 2, name
            for line in raw[:-1]:
                json.loads(line)          # every complete line parses; only the last may be cut
            # Whether or not the kill cut a write, leave a cut one: the resumed run must trim
            # it before appending, or two records would be glued into one broken line.
            with open(out / name, "ab") as f:
                if (out / name).read_bytes().endswith(b"\n"):
                    f.write(CUT_LINE)
        journal_before = read_jsonl(out / "brain.jsonl")
        scans_before = sum(1 for r in journal_before if r["k"] == "scan")
        seq_before = {s: _mission_current(out / f"vehicle_{s:03d}.tlog") for s in (1, 2)}
        assert all(seq_before[s] for s in (1, 2))

        time.sleep(2.0)   # the vehicles fly on without a ground station
        second = subprocess.run(run_cmd + ["--resume"], capture_output=True, text=True, timeout=200, cwd=ROOT,
                                env=ENV)
    finally:
        for p in (first, sim):
            if p is not None and p.poll() is None:
                p.kill()
                p.wait(timeout=10)
    assert second.returncode == 0, second.stdout[-3000:] + second.stderr[-3000:]
    # The cut lines were trimmed: every line of every log parses, and none is the cut one.
    for name in RUN_LOGS:
        assert CUT_LINE not in (out / name).read_bytes(), name
        _strict_jsonl(out / name)
    events = _strict_jsonl(out / "events.jsonl")
    k = next(i for i, e in enumerate(events) if e["kind"] == "resume")
    resumed = events[k:]
    assert events[k]["scans"] == scans_before
    checks = [e for e in resumed if e["kind"] == "reconcile"]
    assert sorted(c["sysid"] for c in checks) == [1, 2]
    assert all(c["intact"] for c in checks), checks
    # Nothing was sent to a vehicle before its mission was downloaded, and no vehicle was
    # armed or started again.
    for c in checks:
        at = resumed.index(c)
        assert not [e for e in resumed[:at] if e["kind"] in ("mission", "upload") and e.get("sysid") == c["sysid"]]
    assert not [e for e in resumed if e["kind"] == "command"]
    end = json.loads((out / "metrics.json").read_text())["live"]
    assert end["completed"] and end["ended_by"] == "mission complete"
    # No leg flown again: until a vehicle's first new mission after the resume (which
    # starts at item 1 by design), its current item never went back.
    for s in (1, 2):
        new = [e["wall"] for e in resumed if e["kind"] == "mission" and e["sysid"] == s]
        until = min(new) if new else float("inf")
        before = [q for t, q in seq_before[s] if t <= killed_at]
        after = [q for t, q in _mission_current(out / f"vehicle_{s:03d}.tlog") if killed_at < t < until]
        assert after and min(after) >= before[-1], (s, before[-3:], after[:3])
    # The journal spans both processes: it reproduces the trackers of the whole run.
    proc = subprocess.run([sys.executable, "-m", "lab.cli", "track", str(out / "feed.jsonl"), "--scenario",
                           str(out / "scenario.toml"), "--journal", str(out / "brain.jsonl"), "--out",
                           str(tmp_path / "replayed.jsonl")], capture_output=True, text=True, timeout=240, cwd=ROOT,
                          env=ENV)
    assert proc.returncode == 0, proc.stderr[-2000:]
    live = (out / "tracks.jsonl").read_text().splitlines()
    assert (tmp_path / "replayed.jsonl").read_text().splitlines() == live
