"""The pilot takes over: the ``mode_change`` fault (the mode switch on the transmitter), in
the scenario, in the lockstep world, in process and over UDP loopback; and FBWA.

Deterministic where no socket is involved; the loopback test binds 127.0.0.1, waits a
bounded time and ends its simulator.
"""

from __future__ import annotations

import time

import numpy as np
import pytest
from pymavlink.dialects.v20 import ardupilotmega as ml
from sim_mavpeer import SimThread, command, free_port_base, gcs, mavlink

from planner.schema import ScenarioError
from vehicle_sim.mav.vehicle import Vehicle
from vehicle_sim.modes import FBWA, MODES
from vehicle_sim.navigator import HOLD, LOITER, ROUTE
from vehicle_sim.scenario import ModeChangeEvent, load_sim_scenario
from vehicle_sim.world import World


def _faults(events: str) -> str:
    return f"[faults]\nevents = [ {events} ]\n"


def _vehicle(world, index=0):
    out = []
    dec = ml.MAVLink(None)
    v = Vehicle(index, world, lambda data: out.extend(dec.parse_buffer(data) or []),
                frame=world.scenario.mission.area.origin)
    return v, out


def test_mode_change_events_are_parsed_and_checked_key_by_key(write_scenario):
    sc = load_sim_scenario(write_scenario(_faults('{ t = 30.0, kind = "mode_change", agent = 1, mode = "MANUAL" }, '
                                                  '{ t = 5.0, kind = "mode_change", agent = 0, mode = "FBWA" }')))
    assert sc.faults.mode_changes == (ModeChangeEvent(30.0, 1, "MANUAL"), ModeChangeEvent(5.0, 0, "FBWA"))
    assert MODES["FBWA"] == FBWA == 5
    bad = {
        '{ t = 1.0, kind = "mode_change", agent = 0 }': "faults.events[0].mode",
        '{ t = 1.0, kind = "mode_change", agent = 0, mode = "STABILIZE" }': "faults.events[0].mode",
        '{ t = 1.0, kind = "mode_change", agent = 0, mode = 11 }': "faults.events[0].mode",
        '{ t = 1.0, kind = "mode_change", mode = "RTL" }': "faults.events[0].agent",
        '{ t = 1.0, kind = "mode_change", agent = 2, mode = "RTL" }': "faults.events[0].agent",
        '{ t = -1.0, kind = "mode_change", agent = 0, mode = "RTL" }': "faults.events[0].t",
        '{ t = 1.0, kind = "mode_change", agent = 0, mode = "RTL", down_s = 3 }': "faults.events[0].down_s",
    }
    for text, key in bad.items():
        with pytest.raises(ScenarioError) as exc:
            load_sim_scenario(write_scenario(_faults(text), name="bad.toml"))
        assert exc.value.key == key, (text, str(exc.value))
    with pytest.raises(ValueError):
        ModeChangeEvent(1.0, 0, "ACRO")


def test_the_world_alone_flies_the_pilots_modes(write_scenario):
    sc = load_sim_scenario(write_scenario(_faults(
        '{ t = 10.0, kind = "mode_change", agent = 0, mode = "MANUAL" }, '
        '{ t = 20.0, kind = "mode_change", agent = 0, mode = "LOITER" }, '
        '{ t = 40.0, kind = "mode_change", agent = 0, mode = "AUTO" }, '
        '{ t = 15.0, kind = "mode_change", agent = 1, mode = "RTL" }')))
    w = World(sc, sensor=False)
    w.set_mission(0, [[900.0, 1200.0], [2000.0, 1200.0]])       # north-east, then east
    w.set_mission(1, [[2000.0, 1600.0]])
    w.run_until(9.99)
    route = w.navigator.routes[0]
    assert w.navigator.mode[0] == ROUTE and w.navigator.current_seq(0) == 1
    w.run_until(10.0)
    hdg = float(w.agent_heading[0])
    assert w.navigator.mode[0] == HOLD and float(w.navigator.hold_heading[0]) == hdg
    w.run_until(15.0)
    assert w.navigator.routes[1][0].seq == -1                   # RTL's point: home
    assert tuple(w.navigator.point[1]) == tuple(w.start_xy[1])
    w.run_until(19.99)
    assert float(w.agent_heading[0]) == pytest.approx(hdg, abs=1e-3)   # held
    w.run_until(20.0)
    assert w.navigator.mode[0] == LOITER
    np.testing.assert_allclose(w.navigator.point[0], w.agent_xy[0], atol=3.0)   # circling where it was
    w.run_until(40.0)
    # AUTO resumes the mission at the point it was flying to when the pilot took over
    assert w.navigator.mode[0] == ROUTE and w.navigator.routes[0] is route and w.navigator.current_seq(0) == 1
    events = w.safety_summary()["autopilot_events"]
    assert [(e["agent"], e["t"], e["kind"], e["mode"]) for e in events] == [
        (0, 10.0, "mode_change", "MANUAL"), (1, 15.0, "mode_change", "RTL"), (0, 20.0, "mode_change", "LOITER"),
        (0, 40.0, "mode_change", "AUTO")]
    assert w.safety_summary()["fence_breaches"] == [0, 0]


def test_a_vehicle_switches_by_itself_and_says_so_and_fbwa_flies_as_manual(write_scenario):
    sc = load_sim_scenario(write_scenario(_faults(
        '{ t = 5.0, kind = "mode_change", agent = 0, mode = "FBWA" }, '
        '{ t = 8.0, kind = "mode_change", agent = 0, mode = "FBWA" }, '
        '{ t = 6.0, kind = "mode_change", agent = 1, mode = "RTL" }, '
        '{ t = 7.0, kind = "reboot", agent = 1, down_s = 2.0 }, '
        '{ t = 8.0, kind = "mode_change", agent = 1, mode = "MANUAL" }')))
    w = World(sc, sensor=False)
    v, out = _vehicle(w)
    v2, out2 = _vehicle(w, 1)
    w.run_until(4.99)
    assert v.mode == 10 and not [m for m in out if m.get_type() == "STATUSTEXT"]
    w.run_until(5.0)
    hb = [m for m in out if m.get_type() == "HEARTBEAT"][-1]
    assert hb.custom_mode == FBWA and hb.base_mode & ml.MAV_MODE_FLAG_STABILIZE_ENABLED
    assert not hb.base_mode & ml.MAV_MODE_FLAG_AUTO_ENABLED
    texts = [(m.severity, m.text) for m in out if m.get_type() == "STATUSTEXT"]
    assert texts == [(ml.MAV_SEVERITY_INFO, "Pilot mode switch: FBWA")]   # INFO: not a warning
    assert w.navigator.mode[0] == HOLD
    n = len(out)
    w.run_until(8.0)    # the same mode again: nothing changes, nothing new is flown
    assert v.mode == FBWA and [m.get_type() for m in out[n:] if m.get_type() == "HEARTBEAT"] == []
    # vehicle 2: RTL at 6 s; the switch at 8 s comes while its autopilot reboots: lost
    w.run_until(12.0)
    assert [e["t"] for e in w.safety_summary()["autopilot_events"] if e["agent"] == 1] == [6.0]
    assert v2.mode == 11    # the reboot (9 s) is for the runtime to hand over (drain_booted)
    # FBWA by command, as a GCS would set it
    v.handle(_Peer().msg("command_long", 1, 1, ml.MAV_CMD_DO_SET_MODE, 0, 1, 10, 0, 0, 0, 0, 0))
    assert v.mode == 10
    v.handle(_Peer().msg("command_long", 1, 1, ml.MAV_CMD_DO_SET_MODE, 0, 1, FBWA, 0, 0, 0, 0, 0))
    acks = [m for m in out if m.get_type() == "COMMAND_ACK"]
    assert acks[-1].result == ml.MAV_RESULT_ACCEPTED and v.mode == FBWA and w.navigator.mode[0] == HOLD


class _Peer:
    def __init__(self):
        self.enc = ml.MAVLink(None, srcSystem=255, srcComponent=190)
        self.dec = ml.MAVLink(None)

    def msg(self, name, *args):
        m = getattr(self.enc, name + "_encode")(*args)
        return self.dec.parse_buffer(m.pack(self.enc))[0]


def test_the_pilots_switch_over_udp(write_scenario):
    sc = load_sim_scenario(write_scenario(_faults(
        '{ t = 5.0, kind = "mode_change", agent = 0, mode = "LOITER" }, '
        '{ t = 15.0, kind = "mode_change", agent = 0, mode = "AUTO" }, '
        '{ t = 5.0, kind = "mode_change", agent = 1, mode = "MANUAL" }')))
    base = free_port_base(2)
    g0, g1 = gcs(base), gcs(base + 10)
    heard: dict[int, list] = {1: [], 2: []}     # (simulated time of the last position, mode)
    texts: dict[int, list] = {1: [], 2: []}
    now = {1: 0.0, 2: 0.0}
    try:
        with SimThread(sc, speedup=10.0, port_base=base) as sim:
            deadline = time.monotonic() + 10.0
            while time.monotonic() < deadline and min(now.values()) < 20.0:
                for g in (g0, g1):
                    for _ in range(200):    # both read as they come (an unread socket drops)
                        m = g.recv_match(blocking=False)
                        if m is None:
                            break
                        s = m.get_srcSystem()
                        if m.get_type() == "GLOBAL_POSITION_INT":
                            now[s] = m.time_boot_ms / 1000.0
                        elif m.get_type() == "HEARTBEAT" and m.type == mavlink.MAV_TYPE_FIXED_WING:
                            heard[s].append((now[s], m.custom_mode))
                        elif m.get_type() == "STATUSTEXT":
                            texts[s].append(m.text)
                time.sleep(0.005)
            assert min(now.values()) >= 20.0
            # the position heard before a heartbeat is up to 0.25 s older than it
            assert {m for t, m in heard[1] if t < 4.7} == {10} and {m for t, m in heard[1] if 5.0 <= t < 14.7} == {12}
            assert {m for t, m in heard[1] if t >= 15.0} == {10}
            assert {m for t, m in heard[2] if t < 4.7} == {10} and {m for t, m in heard[2] if t >= 5.0} == {0}
            assert texts == {1: ["Pilot mode switch: LOITER", "Pilot mode switch: AUTO"],
                             2: ["Pilot mode switch: MANUAL"]}
            # the GCS may take it back: AUTO by command
            ack = command(g1, 2, mavlink.MAV_CMD_DO_SET_MODE, mavlink.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED, 10)
            assert ack is not None and ack.result == mavlink.MAV_RESULT_ACCEPTED
            assert sim.rt.vehicles[1].mode == 10
    finally:
        g0.close()
        g1.close()
