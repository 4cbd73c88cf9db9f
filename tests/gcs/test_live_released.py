"""Vehicles that leave their mission by themselves in a live run (real processes on loopback):
one's pilot switches it to FBWA and later back to AUTO, another's battery runs low and its
failsafe flies it home. Each is released at once, its target goes to a spare agent within
one replan period, the ground station sends it nothing while it is away (the end's RTL
included), and the one put back in AUTO is planned again."""

import os
import subprocess
import sys
from pathlib import Path

import pytest

from gcs.runfolder import read_jsonl
from lab.ports import free_port_base, free_udp_port

ROOT = Path(__file__).parents[2]
ENV = dict(os.environ, MAVLINK20="1")

#: Pilot of agent 0: FBWA at 30 s, AUTO again at 65 s (simulated). Agent 1's battery:
#: 2130 of 3300 mAh used, low below 1000 mAh left: at 15 A, 40.8 s after launch. Both
#: well after the ground station has started every vehicle (a failsafe before it is
#: started is overridden by the start's AUTO, as a start after a failsafe would be).
FAULTS = """[faults]
events = [ { t = 30.0, kind = "mode_change", agent = 0, mode = "FBWA" },
           { t = 65.0, kind = "mode_change", agent = 0, mode = "AUTO" } ]

"""
BATTERY = """
[[sim.agents]]
agent = 1
battery_used_mah = 2130.0

[[sim.vehicle_params]]
agent = 1
BATT_LOW_MAH = 1000.0
BATT_FS_LOW_ACT = 1
"""


@pytest.mark.slow
def test_released_vehicles_lose_their_targets_to_spares_and_get_nothing(write_scenario, tmp_path):
    path = write_scenario(agents=((100.0, 300.0), (100.0, 900.0), (100.0, 500.0), (100.0, 700.0)),
                          targets=((1500.0, 300.0, 0.0, 0.0), (1500.0, 900.0, 0.0, 0.0)), duration=500.0,
                          density=0.0, spare="loiter", faults=FAULTS)
    path.write_text(path.read_text() + BATTERY)
    base, feed_port = free_port_base(4), free_udp_port()
    out = tmp_path / "run"
    sim = subprocess.Popen([sys.executable, "-m", "vehicle_sim.cli", str(path), "--speedup", "4", "--port-base",
                            str(base), "--feed", f"127.0.0.1:{feed_port}", "--out", str(tmp_path / "sim"),
                            "--duration", "500"], stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL, env=ENV)
    try:
        connect = [a for i in range(4) for a in ("--connect", f"udpin:127.0.0.1:{base + 10 * i}")]
        run = subprocess.run([sys.executable, "-m", "lab.cli", "run", str(path), *connect, "--feed-listen",
                              f"127.0.0.1:{feed_port}", "--out", str(out), "--discover", "20", "--wall-timeout", "30",
                              "--keep-going", "--on-exit", "rtl"], capture_output=True, text=True, timeout=120,
                             cwd=ROOT, env=ENV)
        said = run.stdout
        events = read_jsonl(out / "events.jsonl")
        control = [e for e in events if e["kind"] == "control"]
        by = {(e["sysid"], e["commandable"]): e for e in control}
        assert (1, False) in by and (2, False) in by, (control, said[-3000:])
        assert by[(1, False)]["mode"] == "FBWA" and "no warning" in by[(1, False)]["why"]
        assert by[(2, False)]["mode"] == "RTL" and "Battery 1 is low" in by[(2, False)]["why"]
        assert "vehicle 2: left its mission for RTL after" in said
        # Vehicle 1 is back in AUTO at 60 s and planned again.
        assert (1, True) in by and by[(1, True)]["feed_t"] > by[(1, False)]["feed_t"]
        period = 5.0
        missions = [e for e in events if e["kind"] == "mission"]
        for sysid, target in ((1, 0), (2, 1)):
            t_off = by[(sysid, False)]["feed_t"]
            # Its target went to a spare (vehicles 3 and 4) within one replan period.
            took = [e for e in missions if e["sysid"] in (3, 4) and e["target"] == target and e["t"] >= t_off]
            assert took and took[0]["t"] <= t_off + period + 1.0, (sysid, t_off, [(e["sysid"], e["target"], e["t"])
                                                                                   for e in missions])
        # Nothing was sent to a vehicle while it was released: no mission, no command, and
        # the end's RTL not to vehicle 2, which never came back.
        t1_off, t1_on = by[(1, False)]["feed_t"], by[(1, True)]["feed_t"]
        assert not [e for e in missions if e["sysid"] == 1 and t1_off <= e["t"] <= t1_on]
        assert not [e for e in missions if e["sysid"] == 2 and e["t"] >= by[(2, False)]["feed_t"]]
        # Back, it is planned again at the next check: a free agent (both targets are taken,
        # and spare agents loiter: the plan gives it none).
        back = [e for e in events if e["kind"] == "replan" and e["t"] >= t1_on
                and any("agent 0: back on its mission" in r for r in e["reasons"])]
        assert back and back[0]["t"] <= t1_on + period + 1.0
        (end,) = [e for e in events if e["kind"] == "end_action"]
        assert "2" not in end["results"] and "left alone: v2" in end["why"]
        metrics = events[-1]
        assert metrics["released"] == {"2": by[(2, False)]["why"]}
    finally:
        sim.terminate()
        sim.wait(timeout=10)
