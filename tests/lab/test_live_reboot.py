"""An autopilot that reboots in flight, survived by the live ground station: real
``swarm-sim`` child, real MAVLink on loopback."""

import json
import os
import subprocess
import sys
from pathlib import Path

import pytest

ROOT = Path(__file__).parents[2]
#: Long loopback runs (real processes and sockets): `pytest -m "not slow"` leaves them out.
pytestmark = pytest.mark.slow


def test_rebooted_vehicle_is_found_without_its_mission_planned_again_uploaded_and_restarted(write_scenario, tmp_path):
    # Agent 0's autopilot restarts at t = 20 s of mission time and is silent for 30 s; it
    # comes back with its mission cleared (home only), in LOITER. At speedup 4 the hub's
    # 3.5 s wall-clock link timeout is 14 s of mission time: lost near t = 34 s, back at 50 s.
    agents = ((100.0, 300.0), (100.0, 900.0))
    targets = ((1800.0, 400.0, 0.0, 0.0), (1750.0, 850.0, 0.0, 0.0))
    faults = '[faults]\nevents = [ { t = 20.0, kind = "reboot", agent = 0, down_s = 30.0 } ]\n\n'
    path = write_scenario(agents=agents, targets=targets, faults=faults, duration=400.0)
    out = tmp_path / "run"
    proc = subprocess.run([sys.executable, "-m", "lab.cli", "demo", str(path), "--speedup", "4", "--out", str(out),
                           "--verify"], capture_output=True, text=True, timeout=240, cwd=ROOT,
                          env=dict(os.environ, MAVLINK20="1"))
    assert proc.returncode == 0, proc.stdout[-3000:] + proc.stderr[-3000:]
    events = [json.loads(x) for x in (out / "events.jsonl").read_text().splitlines()]
    end = json.loads((out / "metrics.json").read_text())["live"]
    assert end["completed"], proc.stdout[-3000:]

    def index(pred, start=0):
        return next(i for i in range(start, len(events)) if pred(events[i]))

    def vehicle_event(name):
        return lambda e: e["kind"] == "vehicle" and e.get("event") == name and e.get("sysid") == 1

    link = [e["event"] for e in events if e["kind"] == "vehicle" and e.get("sysid") == 1
            and e["event"] in ("LinkLost", "LinkRestored")]
    assert link == ["LinkLost", "LinkRestored"], link
    lost = index(vehicle_event("LinkLost"))
    back = index(vehicle_event("LinkRestored"), lost)
    # Before the reboot: a mission, its upload and the start-up commands.
    first_upload = index(lambda e: e["kind"] == "upload" and e["sysid"] == 1)
    assert first_upload < lost and events[first_upload]["ok"]
    # Back: the mission is downloaded and found changed (home only) ...
    checks = [e for e in events if e["kind"] == "reconcile"]
    assert [c["sysid"] for c in checks] == [1] and checks[0]["intact"] is False, checks
    assert checks[0]["items"] == 1 and checks[0]["current_seq"] in (0, None), checks[0]
    checked = index(lambda e: e["kind"] == "reconcile", back)
    # ... nothing was sent to it between the loss and that check ...
    assert not [e for e in events[lost:checked] if e["kind"] in ("mission", "upload", "command")
                and e.get("sysid") == 1]
    # ... then the brain planned it again: a mission, a verified upload, AUTO and mission start.
    planned = index(lambda e: e["kind"] == "mission" and e["sysid"] == 1, checked)
    uploaded = index(lambda e: e["kind"] == "upload" and e["sysid"] == 1, planned)
    assert events[uploaded]["ok"] and events[uploaded]["verified"], events[uploaded]
    after = [e for e in events[uploaded:] if e["kind"] == "command" and e["sysid"] == 1]
    assert [c["command"] for c in after[:3]] == ["arm", "mode AUTO", "mission start"], after
    assert all(c["ok"] for c in after[:3]), after
    # It flies the new mission from its first item and reaches its target after the restart.
    reached = [e["seq"] for e in events[uploaded:] if e["kind"] == "vehicle" and e.get("event") == "ItemReached"
               and e.get("sysid") == 1]
    # MISSION_START after AUTO restarts at item 1: an aircraft already inside item 1's
    # acceptance radius reports it twice (milliseconds apart); the order is what matters.
    flown = [q for k, q in enumerate(reached) if k == 0 or q != reached[k - 1]]
    assert flown[:2] == [1, 2] and flown == sorted(flown), reached
    assert end["captured"]["1"] > events[planned]["t"] > 50.0
    assert "mission differs" in proc.stdout
    assert end["offline_agents"] == [] and end["lost_agents"] == []
