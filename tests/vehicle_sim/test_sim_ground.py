"""Ground start and AUTO takeoff: the ``[[sim.agents]]`` keys, the parked aircraft, its GPS
fix and prearm checks, arming, the takeoff's roll and climb (closed form), reboots on the
ground, the safety record; in the lockstep world, with an in-process vehicle, and over
real UDP MAVLink (loopback, bounded waits)."""

from __future__ import annotations

import math
import time

import numpy as np
import pytest
from pymavlink.dialects.v20 import ardupilotmega as ml
from sim_mavpeer import SimThread, command, free_port_base, gcs, mavlink, mavwp, upload, wait_msg

from planner.schema import ScenarioError
from vehicle_sim import ground as G
from vehicle_sim.mav.vehicle import NO_TAKEOFF_TEXT, Vehicle
from vehicle_sim.navigator import HOLD, LOITER
from vehicle_sim.scenario import AgentSim, load_sim_scenario
from vehicle_sim.world import BASE_DT, World

GROUND0 = """
[[sim.agents]]
agent = 0
on_ground = true
gps_fix_s = 5.0
"""
V0 = 25.0   # agent 0's speed in conftest.BASE (m/s)


def _world(write_scenario, extra=GROUND0, **kw):
    return World(load_sim_scenario(write_scenario(extra)), **kw)


def _t_takeoff(v: float, alt: float, pitch_deg: float) -> float:
    """Closed form: roll to ``v`` at the takeoff acceleration, then climb at v sin(pitch)."""
    return v / G.TAKEOFF_ACCEL_MPS2 + alt / (v * math.sin(math.radians(pitch_deg)))


# -- scenario keys -------------------------------------------------------------------------
def test_sim_agents_keys_parse_with_defaults_and_errors_name_the_key(write_scenario):
    two = GROUND0 + "[[sim.agents]]\nagent = 1\non_ground = true\ngps_fix_s = -1\n"
    sc = load_sim_scenario(write_scenario(two))
    assert sc.sim.agents == (AgentSim(0, True, 5.0), AgentSim(1, True, -1.0))
    assert sc.sim.agent(1).fix_at_s == math.inf and sc.sim.agent(0).fix_at_s == 5.0
    plain = load_sim_scenario(write_scenario("[[sim.agents]]\nagent = 1\n", name="p.toml"))
    assert plain.sim.agent(1) == AgentSim(1) and not plain.sim.agent(0).on_ground
    assert plain.sim.telemetry == "streaming"
    bad = {
        "[[sim.agents]]\nagent = 2\non_ground = true\n": "sim.agents[0].agent",
        "[[sim.agents]]\non_ground = true\n": "sim.agents[0].agent",
        "[[sim.agents]]\nagent = 0\non_ground = \"yes\"\n": "sim.agents[0].on_ground",
        "[[sim.agents]]\nagent = 0\ngps_fix_s = 3.0\n": "sim.agents[0].gps_fix_s",
        "[[sim.agents]]\nagent = 0\non_ground = true\ngps_fix_s = -0.5\n": "sim.agents[0].gps_fix_s",
        "[[sim.agents]]\nagent = 0\non_ground = true\ngps_fix_s = 4000.0\n": "sim.agents[0].gps_fix_s",
        "[[sim.agents]]\nagent = 0\non_gound = true\n": "sim.agents[0].on_gound",
        "[[sim.agents]]\nagent = 0\n[[sim.agents]]\nagent = 0\n": "sim.agents[1].agent",
        "[sim]\ntelemetry = \"push\"\n": "sim.telemetry",
    }
    for text, key in bad.items():
        with pytest.raises(ScenarioError) as exc:
            load_sim_scenario(write_scenario(text, name="bad.toml"))
        assert exc.value.key == key, (text, str(exc.value))
    with pytest.raises(ValueError):
        AgentSim(0, True, -2.0)


def test_gps_report_rises_to_a_fix_at_its_time():
    before = [G.gps_report(t, 5.0) for t in (0.0, 2.0, 4.99)]
    assert [g.fix_type for g in before] == [1, 1, 1] and not any(g.fixed for g in before)
    assert [g.satellites for g in before] == sorted(g.satellites for g in before) and before[-1].satellites < 6
    assert {g.eph_cm for g in before} == {65535}
    after = [G.gps_report(t, 5.0) for t in (5.0, 9.0, 60.0)]
    assert all(g.fixed for g in after) and [g.satellites for g in after] == [6, 8, 12]
    assert [g.eph_cm for g in after] == [200, 160, 80]
    never = G.gps_report(1e5, math.inf)
    assert not never.fixed and never.satellites == 5
    assert G.gps_report(0.0, -math.inf) == G.GpsReport(3, 12, 80, 120)   # airborne start


# -- lockstep world ------------------------------------------------------------------------
def test_a_parked_aircraft_is_disarmed_frozen_at_its_start_and_refuses_to_arm_until_its_fix(write_scenario):
    w = _world(write_scenario)
    hdg = float(w.agent_heading[0])
    assert w.fleet.alt[0] == 0.0 and w.fleet.alt[1] == 130.0 and w.fleet.speed[0] == 0.0
    assert not w.ground.armed[0] and w.ground.armed[1]
    w.run_until(4.99)
    assert w.agent_xy[0].tolist() == [100.0, 400.0] and float(w.agent_heading[0]) == hdg
    assert w.fleet.alt[0] == 0.0 and w.agent_velocity[0].tolist() == [0.0, 0.0]
    assert w.arm(0) == G.GPS_PREARM_REASON and w.arm(1) is None   # flying: always
    assert not w.takeoff(0, alt_m=50.0, pitch_deg=15.0)           # not armed: nothing
    w.run_until(5.0)
    assert w.arm(0) is None and w.ground.t_armed[0] == 5.0
    w.run_until(30.0)   # armed but no takeoff: still where it was
    assert w.agent_xy[0].tolist() == [100.0, 400.0] and w.fleet.alt[0] == 0.0
    s = w.safety_summary()["ground"]
    assert s[0] == {"agent": 0, "on_ground": True, "phase": "parked", "t_ready_s": 5.0, "t_armed_s": 5.0,
                    "t_takeoff_s": None, "t_takeoff_alt_s": None}
    assert s[1]["on_ground"] is False and s[1]["phase"] == "airborne" and s[1]["t_armed_s"] == 0.0


def test_takeoff_rolls_straight_then_climbs_at_v_sin_pitch_and_reports_its_item(write_scenario):
    w = _world(write_scenario)
    w.run_until(6.0)
    assert w.arm(0) is None
    assert w.takeoff(0, alt_m=80.0, pitch_deg=10.0, seq=1)
    assert not w.takeoff(0, alt_m=80.0, pitch_deg=10.0, seq=1)   # already rolling
    t_rot = 6.0 + V0 / G.TAKEOFF_ACCEL_MPS2
    samples, events = [], []
    for _ in range(3000):   # bounded: 30 s of steps
        events += w.step(BASE_DT)
        samples.append((w.t, float(w.agent_xy[0, 0]), float(w.agent_xy[0, 1]), float(w.fleet.alt[0]),
                        float(w.fleet.speed[0]), float(w.agent_heading[0])))
        if events:
            break
    t, x, y, alt, u, hdg = np.array(samples).T
    roll = t < t_rot - 1e-9
    assert np.all(alt[roll] == 0.0) and np.all(np.diff(u[roll]) > 0) and u[roll].max() < V0
    # The roll covers V^2 / (2 a) (trapezoid integration of a linear ramp: exact to a step).
    assert x[roll][-1] - 100.0 == pytest.approx(V0 ** 2 / (2 * G.TAKEOFF_ACCEL_MPS2), abs=V0 * BASE_DT)
    assert np.all(y == 400.0) and np.all(hdg == hdg[0])   # straight along its heading
    climbing = (alt > 0.5) & (alt < 79.5)
    rate = np.diff(alt[climbing]) / np.diff(t[climbing])
    assert np.allclose(rate, V0 * math.sin(math.radians(10.0)), rtol=1e-6)
    assert np.all(u[~roll] == V0)
    ev = events[-1]
    assert (ev.agent, ev.seq, ev.takeoff) == (0, 1, True)
    assert ev.t == pytest.approx(6.0 + _t_takeoff(V0, 80.0, 10.0), abs=BASE_DT)
    assert w.fleet.alt[0] == 80.0 and w.ground.airborne[0] and w.navigator.mode[0] == HOLD
    w.run_until(ev.t + 10.0)   # straight and level until given a route
    assert w.fleet.alt[0] == 80.0 and float(w.agent_heading[0]) == pytest.approx(hdg[0], abs=1e-9)
    g = w.safety_summary()["ground"][0]
    assert (g["t_ready_s"], g["t_armed_s"], g["t_takeoff_s"]) == (5.0, 6.0, 6.0)
    assert g["t_takeoff_alt_s"] == pytest.approx(ev.t) and g["phase"] == "airborne"
    # Flying now: it follows a route and its altitude model as every aircraft.
    w.set_mission(0, [[1500.0, 900.0]], alt_m=100.0)
    w.run_until(ev.t + 20.0)
    assert w.fleet.alt[0] == pytest.approx(100.0) and w.fleet.climb_rate[0] == w.fleet.climb_rate_mps


def test_a_ground_start_leaves_the_airborne_aircraft_bit_identical(write_scenario):
    def fly(extra):
        w = World(load_sim_scenario(write_scenario(extra, name=f"s{abs(hash(extra))}.toml")))
        w.set_mission(1, [[900.0, 1200.0], [1800.0, 600.0]], alt_m=160.0)
        w.run_until(60.0)
        return w

    plain = fly("")
    same = fly("[[sim.agents]]\nagent = 0\non_ground = false\n")
    for a, b in ((plain.fleet.xy, same.fleet.xy), (plain.fleet.lat, same.fleet.lat),
                 (plain.fleet.alt, same.fleet.alt)):
        assert np.array_equal(a, b)
    grounded = fly(GROUND0)
    assert np.array_equal(grounded.fleet.xy[1], plain.fleet.xy[1])
    assert np.array_equal(grounded.fleet.lat[1], plain.fleet.lat[1])
    assert grounded.fleet.alt[1] == plain.fleet.alt[1]


def test_disarm_on_the_ground_stops_a_roll_and_is_refused_once_climbing(write_scenario):
    w = _world(write_scenario, GROUND0.replace("5.0", "0.0"))
    assert w.arm(0) is None and w.takeoff(0, alt_m=50.0, pitch_deg=15.0)
    w.run_until(3.0)
    assert 0 < w.fleet.speed[0] < V0
    assert w.disarm(0) and w.ground.parked(0) and w.fleet.speed[0] == 0.0
    here = w.agent_xy[0].copy()
    w.run_until(10.0)
    assert np.array_equal(w.agent_xy[0], here) and w.fleet.alt[0] == 0.0
    assert w.arm(0) is None and w.takeoff(0, alt_m=50.0, pitch_deg=15.0)
    w.run_until(10.0 + V0 / G.TAKEOFF_ACCEL_MPS2 + 1.0)
    assert w.fleet.alt[0] > 0 and not w.disarm(0) and w.ground.armed[0]   # in the air: as in flight
    assert not w.disarm(1)


def test_parked_aircraft_are_not_traffic_for_the_separation_record(write_scenario):
    near = write_scenario.base.replace("x = 100.0\ny = 1600.0", "x = 130.0\ny = 400.0")
    two = GROUND0 + "[[sim.agents]]\nagent = 1\non_ground = true\n"
    w = World(load_sim_scenario(write_scenario(two, base=near)))
    w.run_until(20.0)
    sep = w.safety_summary()["separation"]
    assert sep["min_3d_m"] is None and sep["time_below_s"] == 0.0


def test_a_reboot_on_the_ground_comes_back_disarmed_and_one_during_the_climb_completes_it(write_scenario):
    extra = (GROUND0.replace("5.0", "0.0") + "[[sim.agents]]\nagent = 1\non_ground = true\n"
             "[faults]\nevents = [ { t = 2.0, kind = \"reboot\", agent = 0, down_s = 1.0 },"
             " { t = 12.0, kind = \"reboot\", agent = 1, down_s = 2.0 } ]\n")
    w = _world(write_scenario, extra)
    assert w.arm(0) is None
    w.run_until(3.0)
    assert w.drain_booted() == [0] and not w.ground.armed[0] and w.ground.parked(0)
    w.run_until(5.0)
    assert w.arm(1) is None and w.takeoff(1, alt_m=40.0, pitch_deg=15.0, seq=1)
    events = w.run_until(40.0)
    # Speed 20 m/s: rotation at 5 + 20/3 = 11.7 s, the reboot at 12 s during the climb.
    assert [(e.agent, e.seq, e.takeoff) for e in events] == [(1, 1, True)]
    assert events[0].t == pytest.approx(5.0 + _t_takeoff(20.0, 40.0, 15.0), abs=BASE_DT)
    assert w.drain_booted() == [1] and w.ground.armed[1] and w.fleet.alt[1] == pytest.approx(40.0)


# -- in-process vehicle --------------------------------------------------------------------
class _Peer:
    """Encodes messages as a GCS would and decodes them back (what a vehicle receives)."""

    def __init__(self):
        self.enc = ml.MAVLink(None, srcSystem=255, srcComponent=190)
        self.dec = ml.MAVLink(None)

    def msg(self, name, *args):
        m = getattr(self.enc, name + "_encode")(*args)
        return self.dec.parse_buffer(m.pack(self.enc))[0]


def _vehicle(world, index=0):
    out = []
    dec = ml.MAVLink(None)
    v = Vehicle(index, world, lambda data: out.extend(dec.parse_buffer(data) or []),
                frame=world.scenario.mission.area.origin)
    return v, out


def _items(frame, home_xy, items):
    """``MISSION_ITEM_INT`` argument tuples: home, then ``(command, (x, y) or None, z, param1)``."""
    out = []
    for seq, (cmd, xy, z, p1) in enumerate([(mavlink.MAV_CMD_NAV_WAYPOINT, home_xy, 0.0, 0.0)] + list(items)):
        lat, lon = (0.0, 0.0) if xy is None else frame.enu_to_geodetic(xy[0], xy[1], 0.0)[:2]
        fr = mavlink.MAV_FRAME_GLOBAL if seq == 0 else mavlink.MAV_FRAME_GLOBAL_RELATIVE_ALT_INT
        out.append((1, 1, seq, fr, cmd, 0, 1, p1, 0.0, 0.0, 0.0, int(round(lat * 1e7)), int(round(lon * 1e7)), z, 0))
    return out


def _upload(v, peer, items):
    v.handle(peer.msg("mission_count", 1, 1, len(items), 0))
    for it in items:
        v.handle(peer.msg("mission_item_int", *it))


def _cmd(v, peer, out, cmd, *p):
    out.clear()
    p = list(p) + [0.0] * (7 - len(p))
    v.handle(peer.msg("command_long", 1, 1, cmd, 0, *p))
    acks = [m for m in out if m.get_type() == "COMMAND_ACK"]
    assert len(acks) == 1
    return acks[0].result, [m.text for m in out if m.get_type() == "STATUSTEXT"]


def test_vehicle_on_the_ground_arms_only_when_ready_and_takes_off_only_from_a_takeoff_item(write_scenario):
    w = _world(write_scenario)
    v, out = _vehicle(w)
    peer = _Peer()
    frame = w.scenario.mission.area.origin
    assert (v.mode, v.armed) == (0, False)   # MANUAL, disarmed
    arm = mavlink.MAV_CMD_COMPONENT_ARM_DISARM
    assert _cmd(v, peer, out, arm, 1) == (mavlink.MAV_RESULT_FAILED, ["PreArm: GPS 1: Bad fix"])
    assert not v.armed
    assert _cmd(v, peer, out, arm, 0) == (mavlink.MAV_RESULT_ACCEPTED, [])   # disarm on the ground
    w.run_until(5.0)
    # A mission whose first item is a waypoint: armed in AUTO it stays on the ground.
    _upload(v, peer, _items(frame, (100.0, 400.0), [(mavlink.MAV_CMD_NAV_WAYPOINT, (1500.0, 400.0), 80.0, 0.0)]))
    assert v.missions.count() == 2
    auto = (mavlink.MAV_CMD_DO_SET_MODE, mavlink.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED, 10)
    assert _cmd(v, peer, out, *auto) == (mavlink.MAV_RESULT_ACCEPTED, [])   # disarmed: no text
    assert _cmd(v, peer, out, arm, 1) == (mavlink.MAV_RESULT_ACCEPTED, [NO_TAKEOFF_TEXT])
    w.run_until(15.0)
    assert w.ground.parked(0) and w.agent_xy[0].tolist() == [100.0, 400.0] and w.fleet.alt[0] == 0.0
    # A takeoff item without an altitude climbs to TKOFF_ALT, at the default pitch.
    _upload(v, peer, _items(frame, (100.0, 400.0), [(mavlink.MAV_CMD_NAV_TAKEOFF, None, 0.0, 0.0),
                                                     (mavlink.MAV_CMD_NAV_WAYPOINT, (1500.0, 400.0), 80.0, 0.0)]))
    assert w.ground.phase[0] == G.ROLL and v.current == 1
    assert w.ground.target_alt[0] == w.params[0].get("TKOFF_ALT") == 50.0
    assert w.ground.pitch[0] == pytest.approx(math.radians(G.DEFAULT_TAKEOFF_PITCH_DEG))
    out.clear()
    for e in w.run_until(15.0 + _t_takeoff(V0, 50.0, 15.0) + 0.05):
        v.on_reached(e.seq, takeoff=e.takeoff)
    assert [m.seq for m in out if m.get_type() == "MISSION_ITEM_REACHED"] == [1]
    assert v.current == 2 and w.navigator.current_seq(0) == 2
    assert [m.seq for m in out if m.get_type() == "MISSION_CURRENT"] == [2]


def test_a_mode_set_during_the_takeoff_takes_over_at_its_altitude(write_scenario):
    w = _world(write_scenario, GROUND0.replace("5.0", "0.0"))
    v, out = _vehicle(w)
    peer = _Peer()
    frame = w.scenario.mission.area.origin
    _upload(v, peer, _items(frame, (100.0, 400.0), [(mavlink.MAV_CMD_NAV_TAKEOFF, None, 30.0, 20.0),
                                                     (mavlink.MAV_CMD_NAV_WAYPOINT, (1500.0, 400.0), 80.0, 0.0)]))
    mode = mavlink.MAV_CMD_DO_SET_MODE, mavlink.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED
    assert _cmd(v, peer, out, *mode, 10)[0] == mavlink.MAV_RESULT_ACCEPTED
    assert _cmd(v, peer, out, mavlink.MAV_CMD_COMPONENT_ARM_DISARM, 1) == (mavlink.MAV_RESULT_ACCEPTED, [])
    w.run_until(10.0)   # climbing (rotation at 8.3 s)
    assert w.ground.phase[0] == G.CLIMB
    assert _cmd(v, peer, out, *mode, 12)[0] == mavlink.MAV_RESULT_ACCEPTED   # LOITER, mid-climb
    events = w.run_until(20.0)
    assert [(e.seq, e.takeoff) for e in events] == [(1, True)] and w.fleet.alt[0] == pytest.approx(30.0)
    for e in events:
        v.on_reached(e.seq, takeoff=e.takeoff)
    assert v.mode == 12 and w.navigator.mode[0] == LOITER and v.current == 1   # not AUTO: no next item


def test_prearm_text_at_once_then_every_30_s_until_ready_and_again_after_a_reboot_on_the_ground(write_scenario):
    extra = GROUND0.replace("5.0", "70.0") + "[faults]\nevents = [ { t = 40.0, kind = \"reboot\", agent = 0 } ]\n"
    w = _world(write_scenario, extra)
    v, out = _vehicle(w)
    texts = []
    for _ in range(12000):   # bounded: 120 s in steps, pumping as the runtime does
        for i in w.drain_booted():
            assert i == 0
            v.reboot()
        if w.n_steps >= v.next_due_step() and not w.scenario.faults.autopilot_down(0, w.t):
            v.pump_prearm(w.n_steps)
        for m in out:
            if m.get_type() == "STATUSTEXT":
                texts.append((round(w.t, 2), m.severity, m.text))
        out.clear()
        w.step(BASE_DT)
    crit = mavlink.MAV_SEVERITY_CRITICAL
    # 0 and 30 s; the reboot (off 40-50 s) says it again when back, then 30 s later; ready at 70 s.
    assert texts == [(t, crit, "PreArm: GPS 1: Bad fix") for t in (0.0, 30.0, 50.0)]
    v.pump_prearm(w.n_steps + 100_000)   # ready: silent for good
    assert not [m for m in out if m.get_type() == "STATUSTEXT"]
    # An airborne vehicle never says it.
    v1, out1 = _vehicle(w, 1)
    v1.pump_prearm(w.n_steps)
    assert not out1 and v1.armed


# -- over UDP ------------------------------------------------------------------------------
def _takeoff_loader(frame, *, home_xy, alt, pitch_deg, wps):
    loader = mavwp.MAVWPLoader(target_system=1, target_component=1)
    rows = [(mavlink.MAV_CMD_NAV_WAYPOINT, home_xy, 0.0, 0.0), (mavlink.MAV_CMD_NAV_TAKEOFF, None, alt, pitch_deg)]
    rows += [(mavlink.MAV_CMD_NAV_WAYPOINT, xy, alt, 0.0) for xy in wps]
    for seq, (cmd, xy, z, p1) in enumerate(rows):
        lat, lon = (0.0, 0.0) if xy is None else frame.enu_to_geodetic(xy[0], xy[1], 0.0)[:2]
        fr = mavlink.MAV_FRAME_GLOBAL if seq == 0 else mavlink.MAV_FRAME_GLOBAL_RELATIVE_ALT_INT
        loader.add(mavlink.MAVLink_mission_item_message(1, 1, seq, fr, cmd, 0, 1, p1, 0.0, 0.0, 0.0,
                                                        float(lat), float(lon), z))
    return loader


def _command_seeing(conn, sysid, cmd, *params, timeout=5.0):
    """Send a COMMAND_LONG; returns its COMMAND_ACK and the STATUSTEXTs that came first."""
    p = list(params) + [0.0] * (7 - len(params))
    conn.mav.command_long_send(sysid, 1, cmd, 0, *p)
    texts = []
    for _ in range(200):   # bounded in count and time
        m = wait_msg(conn, ["COMMAND_ACK", "STATUSTEXT"], sysid=sysid, timeout=timeout)
        if m is None:
            return None, texts
        if m.get_type() == "STATUSTEXT":
            texts.append((m.severity, m.text))
        elif m.command == cmd:
            return m, texts
    return None, texts


def test_ground_start_over_udp_fix_prearm_arm_and_takeoff_to_the_next_item(write_scenario):
    sc = load_sim_scenario(write_scenario(GROUND0))
    frame = sc.mission.area.origin
    base = free_port_base(2)
    g = gcs(base)
    pitch, alt = 12.0, 60.0
    try:
        with SimThread(sc, speedup=10.0, port_base=base) as sim:
            hb = wait_msg(g, "HEARTBEAT", sysid=1)
            assert hb is not None and not hb.base_mode & mavlink.MAV_MODE_FLAG_SAFETY_ARMED
            assert (hb.custom_mode, hb.system_status) == (0, mavlink.MAV_STATE_STANDBY)
            pre = wait_msg(g, "STATUSTEXT", sysid=1, timeout=3.0)
            assert pre is not None and pre.text == "PreArm: GPS 1: Bad fix"
            assert pre.severity == mavlink.MAV_SEVERITY_CRITICAL and sim.world.t < 2.0   # promptly
            ack, texts = _command_seeing(g, 1, mavlink.MAV_CMD_COMPONENT_ARM_DISARM, 1)
            assert ack.result == mavlink.MAV_RESULT_FAILED and sim.world.t < 5.0
            assert texts == [(mavlink.MAV_SEVERITY_CRITICAL, "PreArm: GPS 1: Bad fix")]
            # GPS: no fix (no position, few satellites) until 5 s, then a 3D fix.
            nofix, fix = [], None
            for _ in range(40):   # bounded: 1 Hz, about 10 s of simulated time at most
                gps = wait_msg(g, "GPS_RAW_INT", sysid=1, timeout=3.0)
                assert gps is not None
                if gps.fix_type == 3:
                    fix = gps
                    break
                nofix.append(gps)
            assert nofix and all(m.fix_type == 1 and m.lat == 0 and m.satellites_visible < 6 and m.eph == 65535
                                 for m in nofix)
            assert max(m.time_usec for m in nofix) < 5_000_000 <= fix.time_usec <= 6_000_000
            assert fix.satellites_visible >= 6 and fix.eph <= 200 and fix.alt == 0
            st = wait_msg(g, "SYS_STATUS", sysid=1)
            both = mavlink.MAV_SYS_STATUS_SENSOR_GPS | mavlink.MAV_SYS_STATUS_PREARM_CHECK
            assert st.onboard_control_sensors_present & both == both
            assert st.onboard_control_sensors_health & both == both
            loader = _takeoff_loader(frame, home_xy=(100.0, 400.0), alt=alt, pitch_deg=pitch,
                                     wps=[(1500.0, 400.0), (2200.0, 900.0)])
            assert upload(g, 1, loader)[0].type == mavlink.MAV_MISSION_ACCEPTED
            ack = command(g, 1, mavlink.MAV_CMD_DO_SET_MODE, mavlink.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED, 10)
            assert ack.result == mavlink.MAV_RESULT_ACCEPTED
            gp = wait_msg(g, "GLOBAL_POSITION_INT", sysid=1)
            assert (gp.relative_alt, gp.vx, gp.vy, gp.vz) == (0, 0, 0, 0)   # AUTO but disarmed: parked
            ack, texts = _command_seeing(g, 1, mavlink.MAV_CMD_COMPONENT_ARM_DISARM, 1)
            assert ack.result == mavlink.MAV_RESULT_ACCEPTED and texts == []
            assert wait_msg(g, "HEARTBEAT", sysid=1,
                            cond=lambda m: m.base_mode & mavlink.MAV_MODE_FLAG_SAFETY_ARMED) is not None
            pos, hud, reached, current = [], [], [], []
            deadline = time.monotonic() + 20.0
            for _ in range(2000):   # bounded in count and time
                if time.monotonic() > deadline or (reached and current):
                    break
                m = wait_msg(g, ["GLOBAL_POSITION_INT", "VFR_HUD", "MISSION_ITEM_REACHED", "MISSION_CURRENT"],
                             sysid=1, timeout=2.0)
                if m is None:
                    continue
                kind = m.get_type()
                if kind == "GLOBAL_POSITION_INT":
                    pos.append((m.time_boot_ms / 1000.0, m.relative_alt / 1000.0, m.alt / 1000.0, m.vz, m.hdg))
                elif kind == "VFR_HUD":
                    hud.append((m.groundspeed, m.airspeed, m.throttle, m.alt, m.climb, m.heading))
                elif kind == "MISSION_ITEM_REACHED":
                    reached.append(m.seq)
                elif reached and m.seq == 2:
                    current.append(m.seq)
            assert reached == [1] and current == [2]
            t, rel, msl, vz, hdg = np.array(pos).T
            v_climb = V0 * math.sin(math.radians(pitch))
            climbing = (rel > 1.0) & (rel < alt - 1.0)
            assert climbing.sum() >= 10
            assert np.allclose(np.diff(rel[climbing]) / np.diff(t[climbing]), v_climb, atol=0.01)
            assert np.allclose(vz[climbing], -100.0 * v_climb, atol=1.0)
            assert np.allclose(msl - rel, frame.alt0, atol=0.002) and np.all(hdg == 9000)
            assert alt - v_climb * 0.26 < rel.max() <= alt + 0.001   # the last report before the item
            gp = wait_msg(g, "GLOBAL_POSITION_INT", sysid=1)
            assert gp.relative_alt == pytest.approx(1000.0 * alt, abs=10)
            gs, air, thr, hud_alt, climb, heading = np.array(hud).T
            rolling = (gs > 1.0) & (gs < V0 - 1.0)
            assert rolling.any() and np.all(thr[rolling] == 100) and np.all(climb[rolling] == 0.0)
            assert np.all(np.abs(air - gs) < 1e-3) and np.all(heading == 90)
            up = climb > 0.1
            assert up.sum() >= 10 and np.allclose(climb[up], v_climb, atol=1e-3) and np.all(thr[up] == 100)
            assert np.all(hud_alt >= frame.alt0 - 1e-3)
            s = sim.world.safety_summary()["ground"][0]
            assert s["t_ready_s"] == 5.0 and s["t_takeoff_s"] == s["t_armed_s"]
            assert s["t_takeoff_alt_s"] - s["t_armed_s"] == pytest.approx(_t_takeoff(V0, alt, pitch), abs=0.02)
            assert sim.world.navigator.current_seq(0) == 2 and sim.rt.vehicles[0].current == 2
    finally:
        g.close()


def test_a_vehicle_that_never_gets_ready_keeps_refusing_and_saying_why(write_scenario):
    sc = load_sim_scenario(write_scenario(GROUND0.replace("5.0", "-1.0")))
    base = free_port_base(2)
    g = gcs(base)
    try:
        with SimThread(sc, speedup=40.0, port_base=base) as sim:
            assert wait_msg(g, "HEARTBEAT", sysid=1) is not None
            texts, refused = [], 0
            deadline = time.monotonic() + 10.0
            for _ in range(5000):   # bounded: until 65 s of simulated time, at most 10 s of wall time
                if sim.world.t > 65.0 or time.monotonic() > deadline:
                    break
                m = wait_msg(g, ["STATUSTEXT", "GPS_RAW_INT", "SYS_STATUS"], sysid=1, timeout=1.0)
                if m is None:
                    continue
                if m.get_type() == "STATUSTEXT":
                    texts.append(m.text)
                elif m.get_type() == "GPS_RAW_INT":
                    assert m.fix_type == 1 and m.satellites_visible < 6
                else:
                    assert not m.onboard_control_sensors_health & mavlink.MAV_SYS_STATUS_PREARM_CHECK
                if refused < 2 and sim.world.t > 20.0 * (refused + 1):
                    ack, said = _command_seeing(g, 1, mavlink.MAV_CMD_COMPONENT_ARM_DISARM, 1)
                    assert ack.result == mavlink.MAV_RESULT_FAILED and said[-1][1] == "PreArm: GPS 1: Bad fix"
                    refused += 1
            assert sim.world.t > 65.0 and refused == 2
            # Periodic ones at 0, 30 and 60 s (the refusals' own were taken by _command_seeing).
            assert texts == ["PreArm: GPS 1: Bad fix"] * 3
            assert sim.world.safety_summary()["ground"][0]["t_ready_s"] is None
            assert sim.world.agent_xy[0].tolist() == [100.0, 400.0] and not sim.rt.vehicles[0].armed
    finally:
        g.close()
