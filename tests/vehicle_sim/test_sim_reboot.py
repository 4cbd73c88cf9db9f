"""The ``reboot`` fault: scenario keys, the aircraft while the autopilot is off, and the
fresh MAVLink state it comes back with (loopback, a raw pymavlink GCS)."""

from __future__ import annotations

import time

import numpy as np
import pytest

from planner.schema import ScenarioError
from vehicle_sim.navigator import HOLD, LOITER
from vehicle_sim.scenario import RebootEvent, load_sim_scenario
from vehicle_sim.world import World

from sim_mavpeer import SimThread, command, download, free_port_base, gcs, mavlink, make_loader, upload, wait_msg


def _faults(events: str) -> str:
    return f"[faults]\nevents = [ {events} ]\n"


def test_reboot_event_is_parsed_with_its_default_and_checked_key_by_key(write_scenario):
    sc = load_sim_scenario(write_scenario(_faults('{ t = 20.0, kind = "reboot", agent = 1 }, '
                                                  '{ t = 5.0, kind = "reboot", agent = 0, down_s = 2.5 }')))
    assert sc.faults.reboots == (RebootEvent(t=20.0, agent=1, down_s=10.0), RebootEvent(t=5.0, agent=0, down_s=2.5))
    assert [sc.faults.autopilot_down(0, t) for t in (4.99, 5.0, 7.49, 7.5)] == [False, True, True, False]
    assert not sc.faults.autopilot_down(1, 6.0) and sc.faults.autopilot_down(1, 29.99)
    bad = {
        '{ t = 1.0, kind = "reboot" }': "faults.events[0].agent",
        '{ t = 1.0, kind = "reboot", agent = 2 }': "faults.events[0].agent",
        '{ t = 1.0, kind = "reboot", agent = 0, down_s = 0.0 }': "faults.events[0].down_s",
        '{ t = 1.0, kind = "reboot", agent = 0, down_s = "long" }': "faults.events[0].down_s",
        '{ t = 1.0, kind = "reboot", agent = 0, t_end = 4.0 }': "faults.events[0].t_end",
        '{ t = -1.0, kind = "reboot", agent = 0 }': "faults.events[0].t",
        '{ t = 1.0, kind = "restart", agent = 0 }': "faults.events[0].kind",
    }
    for text, key in bad.items():
        with pytest.raises(ScenarioError) as exc:
            load_sim_scenario(write_scenario(_faults(text), name="bad.toml"))
        assert exc.value.key == key, (text, str(exc.value))


def test_while_the_autopilot_is_off_the_aircraft_holds_heading_and_speed_then_circles(write_scenario):
    w = World(load_sim_scenario(write_scenario(_faults('{ t = 2.0, kind = "reboot", agent = 0, down_s = 10.0 }'))))
    w.set_mission(0, [[900.0, 1200.0], [1500.0, 1500.0]])  # a turn to the north-east
    w.run_until(2.0)
    assert w.navigator.mode[0] == HOLD and w.navigator.mode[1] != HOLD
    hdg, speed = float(w.agent_heading[0]), float(w.fleet.speed[0])
    for t in (4.0, 8.0, 11.99):
        w.run_until(t)
        # no guidance: the command stays the heading it had; the heading loop settles on it
        assert w.navigator.mode[0] == HOLD and float(w.navigator.hold_heading[0]) == hdg
        assert float(w.fleet.speed[0]) == speed and w.drain_booted() == []
    assert float(w.agent_heading[0]) == pytest.approx(hdg, abs=0.01)
    w.run_until(12.0)
    assert w.navigator.mode[0] == LOITER and w.drain_booted() == [0] and w.drain_booted() == []
    centre = w.agent_xy[0].copy()
    w.run_until(60.0)
    assert np.hypot(*(w.agent_xy[0] - centre)) < 250.0  # circling near where it came back


def test_rebooted_vehicle_is_silent_then_comes_back_with_fresh_mavlink_state(write_scenario):
    sc = load_sim_scenario(write_scenario(_faults('{ t = 6.0, kind = "reboot", agent = 0, down_s = 8.0 }')))
    frame = sc.mission.area.origin
    base = free_port_base(2)
    g0, g1 = gcs(base), gcs(base + 10)
    try:
        with SimThread(sc, speedup=4.0, port_base=base) as sim:
            assert wait_msg(g0, "HEARTBEAT", sysid=1) is not None
            assert wait_msg(g1, "HEARTBEAT", sysid=2) is not None  # udpin learns the vehicle's address
            ack, _ = upload(g0, 1, make_loader(frame, [(900.0, 400.0), (1600.0, 600.0), (2400.0, 500.0)],
                                               home_xy=(100.0, 400.0)))
            assert ack is not None and ack.type == mavlink.MAV_MISSION_ACCEPTED
            assert command(g0, 1, mavlink.MAV_CMD_MISSION_START).result == mavlink.MAV_RESULT_ACCEPTED
            assert len(download(g0, 1)) == 4
            v = sim.rt.vehicles[0]
            deadline = time.monotonic() + 10.0
            while sim.world.t < 6.3 and time.monotonic() < deadline:
                time.sleep(0.02)
            while g0.recv_match(blocking=False) is not None:
                pass
            # off: nothing sent, nothing answered (vehicle 2 unaffected)
            assert command(g0, 1, mavlink.MAV_CMD_COMPONENT_ARM_DISARM, 1, timeout=0.5) is None
            assert wait_msg(g0, "HEARTBEAT", sysid=1, timeout=0.5) is None
            assert command(g1, 2, mavlink.MAV_CMD_COMPONENT_ARM_DISARM, 1).result == mavlink.MAV_RESULT_ACCEPTED
            assert sim.world.t < 14.0 and v.reboots == 0
            # back: the first packet it sends is its HEARTBEAT with sequence number 0
            hb = wait_msg(g0, "HEARTBEAT", sysid=1, timeout=6.0)
            assert hb is not None and sim.world.t >= 14.0 and v.reboots == 1
            assert hb.get_seq() == 0 and hb.custom_mode == 12  # ArduPlane LOITER
            assert hb.base_mode & mavlink.MAV_MODE_FLAG_SAFETY_ARMED  # still armed (simplification)
            gp = wait_msg(g0, "GLOBAL_POSITION_INT", sysid=1)
            assert gp.time_boot_ms <= 1000.0 * (sim.world.t - 14.0) + 1 and gp.time_boot_ms < 3000
            cur = wait_msg(g0, "MISSION_CURRENT", sysid=1, timeout=3.0)
            assert cur.seq == 0 and cur.total == 65535  # no mission
            items = download(g0, 1)
            assert len(items) == 1 and items[0].seq == 0  # home only
            assert (items[0].x, items[0].y) == (v.missions.items(0)[0].x, v.missions.items(0)[0].y)
            # and it takes a new mission and flies it
            ack, _ = upload(g0, 1, make_loader(frame, [(2000.0, 1500.0), (2600.0, 1700.0)], home_xy=(100.0, 400.0)))
            assert ack.type == mavlink.MAV_MISSION_ACCEPTED
            assert command(g0, 1, mavlink.MAV_CMD_DO_SET_MODE, mavlink.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED,
                           10).result == mavlink.MAV_RESULT_ACCEPTED
            assert wait_msg(g0, "HEARTBEAT", sysid=1, cond=lambda m: m.custom_mode == 10) is not None
            assert v.current == 1 and sim.world.navigator.mode[0] not in (HOLD, LOITER)
    finally:
        g0.close()
        g1.close()
