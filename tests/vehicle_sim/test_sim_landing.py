"""Landing on a NAV_LAND mission item (vehicle_sim.landing): the glide slope against its closed
form, the flare, touchdown on the land point, roll-out, the disarm after LAND_DISARMDELAY, what
the vehicle says on MAVLink (ArduPlane and PX4), DO_LAND_START, and flight without a landing
left bit-identical."""

from __future__ import annotations

import math

import numpy as np
import pytest
from pymavlink.dialects.v20 import ardupilotmega as ml

from vehicle_sim import landing as L
from vehicle_sim.mav.vehicle import Vehicle
from vehicle_sim.navigator import NavPoint
from vehicle_sim.scenario import load_sim_scenario
from vehicle_sim.world import BASE_DT, World

V0 = 25.0   # agent 0's speed in conftest.BASE (m/s)
L1 = "[sim]\nguidance = \"l1\"\n"
PX4_0 = '[[sim.agents]]\nagent = 0\nautopilot = "px4"\n'


def _world(write_scenario, extra: str = "") -> World:
    return World(load_sim_scenario(write_scenario(extra)))


def _fly(w: World, t_end: float, *, until=None):
    """Step to ``t_end`` (s), returning (t, x, y, alt, phase) each step and the reached events."""
    rows, reached = [], []
    while w.t < t_end - 1e-9:
        reached.extend(w.step())
        rows.append((w.t, w.fleet.xy[0, 0], w.fleet.xy[0, 1], w.fleet.alt[0], int(w.landing.phase[0])))
        if until is not None and until(w):
            break
    return np.array(rows), reached


def test_flare_distance_closed_form():
    # h e^(-t/tau) until its sink is 0.25 m/s (at 0.5 m, tau ln 6), then 2 s at 0.25 m/s
    assert L.flare_distance(25.0, 3.0, 2.0) == pytest.approx(25.0 * (2.0 * math.log(6.0) + 2.0))
    assert L.flare_distance(20.0, 0.4, 2.0) == pytest.approx(20.0 * 0.4 / 0.25)   # below the knee: linear
    assert L.flare_distance(20.0, 3.0, 0.0) == pytest.approx(20.0 * 12.0)
    with pytest.raises(ValueError):
        L.flare_distance(20.0, -1.0, 2.0)
    assert float(L.glide_altitude(1000.0, leg_m=2000.0, h0_m=120.0, flare_alt_m=3.0, flare_m=100.0)) == \
        pytest.approx(3.0 + 117.0 * 900.0 / 1900.0)


@pytest.mark.parametrize("extra", ["", L1], ids=["pursuit", "l1"])
def test_the_glide_slope_flare_touchdown_and_disarm_follow_their_closed_forms(write_scenario, extra):
    w = _world(write_scenario, extra)
    land_xy = (2600.0, 400.0)
    w.set_route(0, (NavPoint(600.0, 400.0, seq=1, alt_m=120.0), NavPoint(*land_xy, seq=2, land=True)))
    rows, reached = _fly(w, 140.0, until=lambda w: w.t > 30 and w.landing.phase[0] == L.NOT_LANDING)
    t, x, alt, phase = rows[:, 0], rows[:, 1], rows[:, 3], rows[:, 4]
    # The leg starts at the previous item (600, 400) at its 120 m; the flare distance is the closed form's.
    fl = L.flare_distance(V0, 3.0, 2.0)
    assert w.landing.leg_m[0] == pytest.approx(2000.0) and w.landing.flare_m[0] == pytest.approx(fl)
    app = (phase == L.APPROACH) & (x > 700.0)      # on the line after the first few seconds
    closed = 3.0 + 117.0 * ((land_xy[0] - x[app]) - fl) / (2000.0 - fl)
    assert np.max(np.abs(alt[app] - closed)) < 0.05
    # The flare starts at LAND_FLARE_ALT, the flare distance before the land point, and decays.
    k = int(np.argmax(phase == L.FLARE))
    assert alt[k] == pytest.approx(3.0, abs=0.05) and land_xy[0] - x[k] == pytest.approx(fl, abs=1.0)
    # Touchdown on the land point (its item reached then), the roll-out, the disarm 20 s after.
    (rec,) = w.safety_summary()["landings"]
    assert rec["error_m"] < 2.0 and not rec["blocked"] and rec["seq"] == 2
    assert [(e.seq, e.t) for e in reached][-1] == (2, rec["t_touchdown_s"])
    t_td = rec["t_touchdown_s"]
    assert rec["t_stopped_s"] == pytest.approx(t_td + V0 / L.ROLLOUT_DECEL_MPS2, abs=0.02)
    assert rec["stop_x"] - rec["x"] == pytest.approx(V0 ** 2 / (2 * L.ROLLOUT_DECEL_MPS2), abs=0.5)
    assert rec["t_disarmed_s"] == pytest.approx(t_td + 20.0, abs=BASE_DT)
    assert np.all(alt[t >= t_td] == 0.0) and not w.ground.armed[0] and w.ground.parked(0)
    assert w.fleet.parked[0] and w.landed_state(0) == "on_ground"


def test_land_parameters_are_read_when_the_landing_starts(write_scenario):
    w = _world(write_scenario)
    for name, value in (("LAND_FLARE_ALT", 6.0), ("LAND_DISARMDELAY", 3), ("LAND_FLARE_SEC", 1.0)):
        assert w.set_parameter(0, name, value).accepted
    assert not w.set_parameter(0, "LAND_DISARMDELAY", 500).accepted
    w.set_route(0, (NavPoint(600.0, 400.0, seq=1, alt_m=120.0), NavPoint(2600.0, 400.0, seq=2, land=True)))
    rows, _ = _fly(w, 140.0, until=lambda w: w.t > 30 and w.landing.phase[0] == L.NOT_LANDING)
    k = int(np.argmax(rows[:, 4] == L.FLARE))
    assert rows[k, 3] == pytest.approx(6.0, abs=0.05)
    (rec,) = w.safety_summary()["landings"]
    # A delay shorter than the roll-out disarms at the stop.
    assert rec["error_m"] < 2.0 and rec["t_disarmed_s"] == pytest.approx(rec["t_stopped_s"], abs=BASE_DT)


def test_leaving_the_approach_goes_around_and_a_landing_leaves_the_other_aircraft_bit_identical(write_scenario):
    ref, w = _world(write_scenario), _world(write_scenario)
    for x in (ref, w):
        x.set_mission(1, [(1500.0, 1600.0), (2500.0, 1200.0)], alt_m=130.0)
    w.set_route(0, (NavPoint(600.0, 400.0, seq=1, alt_m=120.0), NavPoint(2600.0, 400.0, seq=2, land=True)))
    a, b = [], []
    for _ in range(140 * 4):
        ref.step(0.25)
        w.step(0.25)
        a.append(ref.fleet.lat[1].tobytes() + ref.fleet.xy[1].tobytes() + ref.fleet.alt[1].tobytes())
        b.append(w.fleet.lat[1].tobytes() + w.fleet.xy[1].tobytes() + w.fleet.alt[1].tobytes())
    assert a == b and w.safety_summary()["landings"] and "landings" not in ref.safety_summary()
    # A mode change on the approach ends it: the aircraft climbs back to the altitude it had.
    g = _world(write_scenario)
    g.set_route(0, (NavPoint(600.0, 400.0, seq=1, alt_m=120.0), NavPoint(2600.0, 400.0, seq=2, land=True)))
    g.run_until(60.0)
    low = float(g.fleet.alt[0])
    assert g.landing.phase[0] == L.APPROACH and low < 100.0
    g.fly_mode(0, "LOITER")
    assert g.landing.phase[0] == L.NOT_LANDING
    g.run_until(60.0 + (120.0 - low) / 5.0 + 1.0)
    assert g.fleet.alt[0] == pytest.approx(120.0) and g.landing.phase[0] == L.NOT_LANDING


# -- the MAVLink vehicle, in process ---------------------------------------------------------------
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


def _upload(v, peer, frame, items, *, home: bool):
    """Upload ``(command, (x, y) or None, z)`` items (after a home item when ``home``)."""
    rows = ([(ml.MAV_CMD_NAV_WAYPOINT, (100.0, 400.0), 0.0)] if home else []) + list(items)
    v.handle(peer.msg("mission_count", 1, 1, len(rows), 0))
    for seq, (cmd, xy, z) in enumerate(rows):
        lat, lon = (0.0, 0.0) if xy is None else frame.enu_to_geodetic(xy[0], xy[1], 0.0)[:2]
        fr = ml.MAV_FRAME_MISSION if xy is None else ml.MAV_FRAME_GLOBAL_RELATIVE_ALT_INT
        v.handle(peer.msg("mission_item_int", 1, 1, seq, fr, cmd, 0, 1, 0.0, 0.0, 0.0, 0.0, int(round(lat * 1e7)),
                          int(round(lon * 1e7)), z, 0))


def _cmd(v, peer, out, cmd, *p):
    p = list(p) + [0.0] * (7 - len(p))
    v.handle(peer.msg("command_long", 1, 1, cmd, 0, *p))
    return [m for m in out if m.get_type() == "COMMAND_ACK"][-1].result


def _run(w, v, out, t_end):
    """Fly to ``t_end``, handing reached items to the vehicle; positions sent each second."""
    while w.t < t_end - 1e-9:
        for e in w.step(0.25):
            v.on_reached(e.seq, takeoff=e.takeoff)
        if abs(w.t - round(w.t)) < 1e-9:
            v.send_position(0.0, 0.0, w.agent_velocity[0])
            v.send_vfr_hud()
            v.send_heartbeat()


LAND_MISSION = [(ml.MAV_CMD_NAV_WAYPOINT, (2500.0, 1500.0), 120.0),   # flown first, then skipped
                (ml.MAV_CMD_DO_LAND_START, None, 0.0),
                (ml.MAV_CMD_NAV_WAYPOINT, (600.0, 400.0), 120.0),
                (ml.MAV_CMD_NAV_LAND, (2600.0, 400.0), 0.0)]


@pytest.mark.parametrize("autopilot", ["ardupilot", "px4"])
def test_a_vehicle_flies_its_land_item_from_a_do_land_start_and_says_so(write_scenario, autopilot):
    px4 = autopilot == "px4"
    w = _world(write_scenario, PX4_0 if px4 else "")
    v, out = _vehicle(w)
    peer = _Peer()
    frame = w.scenario.mission.area.origin
    _upload(v, peer, frame, LAND_MISSION, home=not px4)
    first = v.first_seq
    assert v.missions.count() == len(LAND_MISSION) + (0 if px4 else 1)
    # The DO_LAND_START command jumps to the marker (the items after it are flown), in AUTO.
    out.clear()
    assert _cmd(v, peer, out, ml.MAV_CMD_DO_LAND_START) == ml.MAV_RESULT_ACCEPTED
    assert v.current == first + 1 and w.navigator.current_seq(0) == first + 2
    _run(w, v, out, 140.0)
    texts = [m.text for m in out if m.get_type() == "STATUSTEXT"]
    assert texts == (["Landing detected", "Disarmed by landing"] if px4 else
                     ["Flare 3.0m", "Landed", "Throttle disarmed"])
    states = [m.landed_state for m in out if m.get_type() == "EXTENDED_SYS_STATE"]
    assert states == [ml.MAV_LANDED_STATE_LANDING, ml.MAV_LANDED_STATE_ON_GROUND, ml.MAV_LANDED_STATE_ON_GROUND]
    assert [m.seq for m in out if m.get_type() == "MISSION_ITEM_REACHED"] == [first + 2, first + 3]
    # Disarmed, STANDBY; the reported altitude followed the descent down to the ground.
    hb = [m for m in out if m.get_type() == "HEARTBEAT"][-1]
    assert not hb.base_mode & ml.MAV_MODE_FLAG_SAFETY_ARMED and hb.system_status == ml.MAV_STATE_STANDBY
    rel = np.array([m.relative_alt for m in out if m.get_type() == "GLOBAL_POSITION_INT"]) / 1000.0
    assert rel.max() == pytest.approx(120.0, abs=0.5) and rel[-1] == 0.0 and np.all(np.diff(rel[rel < 110]) <= 0)
    hud = [m for m in out if m.get_type() == "VFR_HUD"]
    assert hud[-1].throttle == 0 and hud[-1].groundspeed == 0.0 and min(h.climb for h in hud) < -1.0
    (rec,) = w.safety_summary()["landings"]
    assert rec["error_m"] < 2.0 and rec["t_disarmed_s"] == pytest.approx(rec["t_touchdown_s"] + 20.0, abs=BASE_DT)
    assert not v.armed and v.mode == 10
    # Asked for, EXTENDED_SYS_STATE answers after its ACK.
    out.clear()
    assert _cmd(v, peer, out, ml.MAV_CMD_REQUEST_MESSAGE, ml.MAVLINK_MSG_ID_EXTENDED_SYS_STATE) == \
        ml.MAV_RESULT_ACCEPTED
    assert [m.landed_state for m in out if m.get_type() == "EXTENDED_SYS_STATE"] == [ml.MAV_LANDED_STATE_ON_GROUND]


def test_setting_the_current_item_to_the_marker_flies_the_landing_and_no_marker_fails(write_scenario):
    w = _world(write_scenario)
    v, out = _vehicle(w)
    peer = _Peer()
    frame = w.scenario.mission.area.origin
    _upload(v, peer, frame, LAND_MISSION, home=True)
    assert _cmd(v, peer, out, ml.MAV_CMD_DO_SET_MISSION_CURRENT, 2) == ml.MAV_RESULT_ACCEPTED
    assert w.navigator.current_seq(0) == 3
    _run(w, v, out, 100.0)
    assert w.landing.phase[0] >= L.FLARE
    # A mission without a marker: the command fails and nothing changes.
    w2 = _world(write_scenario)
    v2, out2 = _vehicle(w2)
    _upload(v2, peer, frame, [LAND_MISSION[0], LAND_MISSION[3]], home=True)
    assert _cmd(v2, peer, out2, ml.MAV_CMD_DO_LAND_START) == ml.MAV_RESULT_FAILED
