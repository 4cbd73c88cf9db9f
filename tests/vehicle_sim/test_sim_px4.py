"""A simulated vehicle presented as PX4 (``[[sim.agents]] autopilot = "px4"``): its HEARTBEAT
and modes in PX4's encoding, its parameters under PX4's names with PX4's bytewise integer
encoding, missions without a home item, and a world with one ArduPlane and one PX4 vehicle.

The loopback tests use pymavlink as the ground station on 127.0.0.1, wait a bounded time
for every message and end their simulator; the in-process ones are deterministic.
"""

from __future__ import annotations

import math
import struct
import time

import numpy as np
import pytest
from pymavlink.dialects.v20 import ardupilotmega as ml
from sim_mavpeer import (
    SimThread,
    command,
    download,
    free_port_base,
    gcs,
    make_loader,
    mavlink,
    mavutil,
    upload,
    wait_msg,
    wait_vehicle,
)

from planner.schema import ScenarioError
from vehicle_sim import navigator as N
from vehicle_sim.mav import px4
from vehicle_sim.mav.vehicle import Vehicle
from vehicle_sim.scenario import load_sim_scenario
from vehicle_sim.world import World

PX4_AGENT_1 = """
[[sim.agents]]
agent = 1
autopilot = "px4"
"""
MIXED = """
[[sim.agents]]
agent = 0
autopilot = "ardupilot"
[[sim.agents]]
agent = 1
autopilot = "px4"
"""
PX4_ID = 2   # agent 1


def _bytewise_int(raw: float) -> int:
    """An INT32 PARAM_VALUE as PX4 means it: the float field's four bytes are the integer."""
    return struct.unpack("<i", struct.pack("<f", raw))[0]


def _bytewise_float(value: int) -> float:
    return struct.unpack("<f", struct.pack("<i", value))[0]


def _mode_cmd(conn, sysid: int, name: str):
    """MAV_CMD_DO_SET_MODE with PX4's encoding of ``name`` (pymavlink's px4_map)."""
    base, main, sub = mavutil.px4_map[name]
    return command(conn, sysid, mavlink.MAV_CMD_DO_SET_MODE, base, main, sub)


def _mode_seen(conn, sysid: int, name: str, timeout: float = 5.0):
    return wait_msg(conn, "HEARTBEAT", sysid=sysid, timeout=timeout,
                    cond=lambda m: m.type == mavlink.MAV_TYPE_FIXED_WING and mavutil.mode_string_v10(m) == name)


def _px4_items(frame, xys, *, alt: float = 100.0, loiter_last: bool = True):
    """A PX4 mission: NAV_WAYPOINTs at ENU ``xys`` from item 0 (no home item), the last a loiter."""
    out = []
    for seq, (x, y) in enumerate(xys):
        lat, lon, _ = frame.enu_to_geodetic(x, y, 0.0)
        cmd = mavlink.MAV_CMD_NAV_LOITER_UNLIM if loiter_last and seq == len(xys) - 1 else mavlink.MAV_CMD_NAV_WAYPOINT
        out.append((seq, cmd, int(round(float(lat) * 1e7)), int(round(float(lon) * 1e7)), alt))
    return out


def _upload_px4(conn, sysid: int, items, *, mission_type: int = 0, timeout: float = 10.0):
    """Upload (seq, command, x, y, z) items as a PX4 ground station does; the final MISSION_ACK."""
    conn.mav.mission_count_send(sysid, 1, len(items), mission_type)
    deadline = time.monotonic() + timeout
    while time.monotonic() < deadline:
        m = wait_msg(conn, ["MISSION_REQUEST_INT", "MISSION_ACK"], sysid=sysid, timeout=deadline - time.monotonic())
        if m is None or m.get_type() == "MISSION_ACK":
            return m
        seq, cmd, x, y, z = items[m.seq]
        conn.mav.mission_item_int_send(sysid, 1, seq, mavlink.MAV_FRAME_GLOBAL_RELATIVE_ALT_INT, cmd, 0, 1,
                                       0.0, 0.0, 0.0, 0.0, x, y, z, mission_type)
    return None


def _reached(conn, sysid: int, n: int, *, timeout: float = 30.0):
    """The first ``n`` MISSION_ITEM_REACHED seqs and the MISSION_CURRENT seqs seen meanwhile."""
    reached, currents = [], []
    deadline = time.monotonic() + timeout
    while len(reached) < n and time.monotonic() < deadline:
        m = wait_msg(conn, ["MISSION_ITEM_REACHED", "MISSION_CURRENT"], sysid=sysid, timeout=1.0)
        if m is None:
            continue
        (reached if m.get_type() == "MISSION_ITEM_REACHED" else currents).append(m.seq)
    return reached, currents


def _params(conn, sysid: int, *, timeout: float = 10.0) -> dict:
    """PARAM_REQUEST_LIST: name -> PARAM_VALUE (bounded; retried once)."""
    got, count = {}, None
    for _ in range(2):
        conn.mav.param_request_list_send(sysid, 1)
        deadline = time.monotonic() + timeout / 2
        while time.monotonic() < deadline and (count is None or len(got) < count):
            m = wait_msg(conn, "PARAM_VALUE", sysid=sysid, timeout=1.0)
            if m is not None:
                count = m.param_count
                got[m.param_id] = m
        if count is not None and len(got) == count:
            break
    return got


def _set(conn, sysid: int, name: str, raw: float, ptype: int):
    # Sent again when no echo comes, as a ground station's parameter client does: while the
    # test sleeps, the simulator's telemetry at speedup can fill this socket's buffer and the
    # echo be dropped (seen once in a loaded suite run).
    for _ in range(3):                       # bounded
        conn.mav.param_set_send(sysid, 1, name.encode("ascii"), raw, ptype)
        m = wait_msg(conn, "PARAM_VALUE", sysid=sysid, timeout=3.0, cond=lambda m: m.param_id == name)
        if m is not None:
            return m
    return None


def _circle_radius(xy: np.ndarray) -> float:
    """Radius (m) of the least-squares circle through points ``xy`` (K, 2)."""
    a = np.column_stack([2.0 * xy[:, 0], 2.0 * xy[:, 1], np.ones(len(xy))])
    cx, cy, c = np.linalg.lstsq(a, (xy * xy).sum(axis=1), rcond=None)[0]
    return float(math.sqrt(c + cx * cx + cy * cy))


def _track(world, i: int, wall_s: float) -> np.ndarray:
    """Aircraft ``i``'s positions sampled every 20 ms of wall time for ``wall_s``."""
    pts = []
    end = time.monotonic() + wall_s
    while time.monotonic() < end:
        pts.append(world.fleet.xy[i].copy())
        time.sleep(0.02)
    return np.array(pts)


# -- scenario and tables (no sockets) -----------------------------------------------------------
def test_the_autopilot_key_is_checked(write_scenario):
    sc = load_sim_scenario(write_scenario(PX4_AGENT_1))
    assert [sc.sim.agent(i).autopilot for i in (0, 1)] == ["ardupilot", "px4"]
    with pytest.raises(ScenarioError) as exc:
        load_sim_scenario(write_scenario(PX4_AGENT_1.replace('"px4"', '"px5"')))
    assert "sim.agents[0].autopilot" in str(exc.value)


def test_px4_table_maps_onto_the_arduplane_store():
    names = [p.name for p in px4.PX4_PARAMS]
    assert names == sorted(names) and px4.PX4_NAMES == tuple(names)
    need = {"NAV_ACC_RAD": "WP_RADIUS", "NAV_LOITER_RAD": "WP_LOITER_RAD", "FW_AIRSPD_TRIM": "AIRSPEED_CRUISE",
            "FW_R_LIM": "ROLL_LIMIT_DEG", "RTL_RETURN_ALT": "RTL_ALTITUDE", "GF_ACTION": "FENCE_ACTION",
            "BAT_LOW_THR": "BATT_LOW_MAH", "COM_LOW_BAT_ACT": "BATT_FS_CRT_ACT", "MAV_SYS_ID": "SYSID_THISMAV"}
    by = {p.name: p for p in px4.PX4_PARAMS}
    assert {n: by[n].store_name for n in need} == need
    assert {p.name for p in px4.PX4_PARAMS if p.param_type == ml.MAV_PARAM_TYPE_INT32} == {
        "GF_ACTION", "COM_LOW_BAT_ACT", "MAV_SYS_ID"}
    # PX4's custom_mode union, as pymavlink reads it
    for mode, name in ((10, "MISSION"), (12, "LOITER"), (11, "RTL"), (0, "MANUAL"), (1, "LOITER"), (5, "POSCTL")):
        assert mavutil.interpret_px4_mode(0, px4.custom_mode(mode)) == name
    assert px4.custom_mode(10) == (4 << 16) | (4 << 24)


# -- in process: parameter sets and the fence rule -------------------------------------------------
class _Peer:
    """Encodes messages as a GCS would and decodes them back (handed to the vehicle directly)."""

    def __init__(self):
        self.enc = ml.MAVLink(None, srcSystem=255, srcComponent=190)
        self.dec = ml.MAVLink(None)

    def msg(self, name, *args):
        m = getattr(self.enc, name + "_encode")(*args)
        return self.dec.parse_buffer(m.pack(self.enc))[0]


def _vehicle(world, index):
    out = []
    dec = ml.MAVLink(None)
    v = Vehicle(index, world, lambda data: out.extend(dec.parse_buffer(data) or []),
                frame=world.scenario.mission.area.origin, clock=lambda: 0.0)
    return v, out


def test_px4_sets_act_as_the_arduplane_ones_and_the_fence_follows_gf_action(write_scenario):
    world = World(load_sim_scenario(write_scenario(PX4_AGENT_1)))
    v, out = _vehicle(world, 1)
    peer, store = _Peer(), world.params[1]
    i32, f32 = ml.MAV_PARAM_TYPE_INT32, ml.MAV_PARAM_TYPE_REAL32

    def set_(name, raw, ptype):
        out.clear()
        v.handle(peer.msg("param_set", 2, 1, name.encode(), raw, ptype))
        return [m for m in out if m.get_type() == "PARAM_VALUE"][-1], [m.text for m in out
                                                                      if m.get_type() == "STATUSTEXT"]

    # INT32 bytewise: GF_ACTION 1 (warning) is ArduPlane's report-only, 3 (return) its RTL.
    echo, texts = set_("GF_ACTION", _bytewise_float(1), i32)
    assert _bytewise_int(echo.param_value) == 1 and texts == [] and store.get("FENCE_ACTION") == 0
    assert echo.param_index == px4.PX4_NAMES.index("GF_ACTION")
    # A C-cast 1.0 means 0x3f800000 bytewise: refused, the value kept and said.
    echo, texts = set_("GF_ACTION", 1.0, i32)
    assert _bytewise_int(echo.param_value) == 1 and texts and texts[0].startswith("GF_ACTION 1065353216")
    echo, texts = set_("COM_LOW_BAT_ACT", _bytewise_float(3), i32)
    assert _bytewise_int(echo.param_value) == 3 and store.get("BATT_FS_CRT_ACT") == 1
    assert set_("COM_LOW_BAT_ACT", _bytewise_float(1), i32)[1] == ["COM_LOW_BAT_ACT 1 not one of 0, 2, 3"]
    # A fraction of the capacity (3300 mAh); floats as floats, the store's range under PX4's name.
    echo, _ = set_("BAT_LOW_THR", 0.2, f32)
    assert store.get("BATT_LOW_MAH") == pytest.approx(660.0) and echo.param_value == pytest.approx(0.2)
    assert set_("FW_R_LIM", 90.0, f32)[1] == ["FW_R_LIM 90 out of range [5, 80]"]
    set_("FW_AIRSPD_TRIM", 18.0, f32)
    assert world.fleet.speed[1] == 18.0
    # The fence: off without a fence on board, on once one is uploaded (GF_ACTION 1 != 0), off at GF_ACTION 0.
    assert not world.autopilot.fence_enabled(1)
    origin = world.scenario.mission.area.origin
    corners = [(0.0, 0.0), (3000.0, 0.0), (3000.0, 2000.0), (0.0, 2000.0)]
    v.handle(peer.msg("mission_count", 2, 1, len(corners), 1))
    for seq, (x, y) in enumerate(corners):
        lat, lon, _ = origin.enu_to_geodetic(x, y, 0.0)
        v.handle(peer.msg("mission_item_int", 2, 1, seq, mavlink.MAV_FRAME_GLOBAL, 5001, 0, 1, 4.0, 0, 0, 0,
                          int(round(float(lat) * 1e7)), int(round(float(lon) * 1e7)), 0.0, 1))
    assert len(v.missions.items(1)) == 4 and world.autopilot.fence_enabled(1)
    set_("GF_ACTION", _bytewise_float(0), i32)
    assert not world.autopilot.fence_enabled(1) and store.get("FENCE_ACTION") == 3
    set_("GF_ACTION", _bytewise_float(3), i32)
    assert world.autopilot.fence_enabled(1)
    out.clear()
    v.handle(peer.msg("command_long", 2, 1, mavlink.MAV_CMD_DO_FENCE_ENABLE, 0, 0, 0, 0, 0, 0, 0, 0))
    assert [m.result for m in out if m.get_type() == "COMMAND_ACK"] == [mavlink.MAV_RESULT_UNSUPPORTED]
    assert world.autopilot.fence_enabled(1)


# -- over UDP ------------------------------------------------------------------------------------
def test_heartbeat_and_modes_in_px4_encoding_and_the_aircraft_flies_them(write_scenario):
    sc = load_sim_scenario(write_scenario(PX4_AGENT_1))
    base = free_port_base(2)
    g = gcs(base + 10)
    frame = sc.mission.area.origin
    try:
        with SimThread(sc, speedup=20.0, port_base=base) as sim:
            hb = wait_vehicle(g, PX4_ID)
            assert hb.autopilot == mavlink.MAV_AUTOPILOT_PX4 and hb.type == mavlink.MAV_TYPE_FIXED_WING
            assert hb.base_mode & mavlink.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED
            assert hb.base_mode & mavlink.MAV_MODE_FLAG_SAFETY_ARMED
            assert mavutil.mode_string_v10(hb) == "MISSION" and hb.custom_mode == (4 << 16) | (4 << 24)
            nav, w = sim.world.navigator, sim.world
            # LOITER: circles where it is.
            assert _mode_cmd(g, PX4_ID, "LOITER").result == mavlink.MAV_RESULT_ACCEPTED
            assert _mode_seen(g, PX4_ID, "LOITER") is not None and nav.mode[1] == N.LOITER
            # RTL: flies to its launch point and circles it.
            assert _mode_cmd(g, PX4_ID, "RTL").result == mavlink.MAV_RESULT_ACCEPTED
            assert _mode_seen(g, PX4_ID, "RTL") is not None
            route = nav.routes[1]
            assert len(route) == 1 and route[0].loiter and route[0].seq == -1
            assert (route[0].x, route[0].y) == pytest.approx(tuple(w.start_xy[1]))
            # MISSION: flies the uploaded mission (item 0 first).
            items = _px4_items(frame, [(900.0, 1600.0), (1300.0, 1200.0), (1700.0, 1200.0)])
            assert _upload_px4(g, PX4_ID, items).type == mavlink.MAV_MISSION_ACCEPTED
            assert _mode_cmd(g, PX4_ID, "MISSION").result == mavlink.MAV_RESULT_ACCEPTED
            assert _mode_seen(g, PX4_ID, "MISSION") is not None
            assert nav.mode[1] == N.ROUTE and nav.current_seq(1) == 0
            # MANUAL: holds its heading.
            assert _mode_cmd(g, PX4_ID, "MANUAL").result == mavlink.MAV_RESULT_ACCEPTED
            assert _mode_seen(g, PX4_ID, "MANUAL") is not None and nav.mode[1] == N.HOLD
            # Modes it does not fly, and ArduPlane's encoding: DENIED, the mode kept.
            for name in ("POSCTL", "ALTCTL", "TAKEOFF", "OFFBOARD"):
                assert _mode_cmd(g, PX4_ID, name).result == mavlink.MAV_RESULT_DENIED, name
            ack = command(g, PX4_ID, mavlink.MAV_CMD_DO_SET_MODE, mavlink.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED, 12)
            assert ack.result == mavlink.MAV_RESULT_DENIED and nav.mode[1] == N.HOLD
            # Legacy SET_MODE with the union in custom_mode.
            g.mav.set_mode_send(PX4_ID, mavlink.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED, (4 << 16) | (3 << 24))
            assert _mode_seen(g, PX4_ID, "LOITER") is not None and nav.mode[1] == N.LOITER
            # AUTOPILOT_VERSION: PX4, bytewise parameters.
            assert command(g, PX4_ID, mavlink.MAV_CMD_REQUEST_MESSAGE,
                           mavlink.MAVLINK_MSG_ID_AUTOPILOT_VERSION).result == mavlink.MAV_RESULT_ACCEPTED
            av = wait_msg(g, "AUTOPILOT_VERSION", sysid=PX4_ID)
            assert av.capabilities & mavlink.MAV_PROTOCOL_CAPABILITY_PARAM_ENCODE_BYTEWISE
            assert av.flight_sw_version >> 24 == 1
    finally:
        g.close()


def test_parameters_under_px4_names_bytewise_and_nav_loiter_rad_is_flown(write_scenario):
    sc = load_sim_scenario(write_scenario(PX4_AGENT_1))
    base = free_port_base(2)
    g = gcs(base + 10)
    try:
        with SimThread(sc, speedup=40.0, port_base=base) as sim:
            wait_vehicle(g, PX4_ID)
            got = _params(g, PX4_ID)
            assert set(got) == set(px4.PX4_NAMES)
            assert {m.param_count for m in got.values()} == {len(px4.PX4_PARAMS)}
            assert sorted(m.param_index for m in got.values()) == list(range(len(px4.PX4_PARAMS)))
            i32 = ml.MAV_PARAM_TYPE_INT32
            assert got["MAV_SYS_ID"].param_type == i32 and _bytewise_int(got["MAV_SYS_ID"].param_value) == PX4_ID
            assert got["MAV_SYS_ID"].param_value != float(PX4_ID)   # not a C cast
            assert _bytewise_int(got["GF_ACTION"].param_value) == 3        # ArduPlane's FENCE_ACTION 1: return
            assert _bytewise_int(got["COM_LOW_BAT_ACT"].param_value) == 0
            assert got["FW_AIRSPD_TRIM"].param_type == ml.MAV_PARAM_TYPE_REAL32
            assert got["FW_AIRSPD_TRIM"].param_value == 20.0 and got["NAV_ACC_RAD"].param_value == 90.0
            assert got["NAV_LOITER_RAD"].param_value == 80.0 and got["RTL_RETURN_ALT"].param_value == -1.0
            assert got["FW_R_LIM"].param_value == 45.0 and got["BAT_LOW_THR"].param_value == 0.0
            # By name, one value, the real index.
            g.mav.param_request_read_send(PX4_ID, 1, b"GF_ACTION", -1)
            m = wait_msg(g, "PARAM_VALUE", sysid=PX4_ID, cond=lambda m: m.param_id == "GF_ACTION")
            assert m.param_index == px4.PX4_NAMES.index("GF_ACTION")
            # A bytewise INT32 set, echoed bytewise.
            echo = _set(g, PX4_ID, "GF_ACTION", _bytewise_float(1), i32)
            assert _bytewise_int(echo.param_value) == 1 and sim.world.params[1].get("FENCE_ACTION") == 0
            # NAV_LOITER_RAD changes the circle flown.
            assert _mode_cmd(g, PX4_ID, "LOITER").result == mavlink.MAV_RESULT_ACCEPTED
            time.sleep(1.5)                      # 60 s of simulated time to settle on the circle
            r80 = _circle_radius(_track(sim.world, 1, 2.0))
            echo = _set(g, PX4_ID, "NAV_LOITER_RAD", 150.0, ml.MAV_PARAM_TYPE_REAL32)
            assert echo.param_value == 150.0 and sim.world.params[1].get("WP_LOITER_RAD") == 150.0
            time.sleep(2.0)
            r150 = _circle_radius(_track(sim.world, 1, 2.5))
            assert r80 == pytest.approx(80.0, abs=8.0) and r150 == pytest.approx(150.0, abs=10.0)
            # The ArduPlane agent beside it still serves ArduPlane's names.
            g0 = gcs(base)
            try:
                wait_vehicle(g0, 1)
                assert "WP_LOITER_RAD" in _params(g0, 1)
            finally:
                g0.close()
    finally:
        g.close()


def test_a_mission_without_home_item_flies_item_0_first(write_scenario):
    sc = load_sim_scenario(write_scenario(PX4_AGENT_1))
    base = free_port_base(2)
    g = gcs(base + 10)
    frame = sc.mission.area.origin
    try:
        with SimThread(sc, speedup=40.0, port_base=base):
            wait_vehicle(g, PX4_ID)
            assert download(g, PX4_ID) == []      # no home item on PX4: an empty list is empty
            m = wait_msg(g, "MISSION_CURRENT", sysid=PX4_ID)
            assert m.total == 65535 and m.mission_state == mavlink.MISSION_STATE_NO_MISSION
            pts = [(700.0, 1600.0), (1000.0, 1300.0), (1300.0, 1300.0)]
            items = _px4_items(frame, pts)
            assert _upload_px4(g, PX4_ID, items).type == mavlink.MAV_MISSION_ACCEPTED
            back = download(g, PX4_ID)
            assert [(it.seq, it.command, it.x, it.y) for it in back] == [(s, c, x, y) for s, c, x, y, _ in items]
            assert command(g, PX4_ID, mavlink.MAV_CMD_MISSION_START, 0, 0).result == mavlink.MAV_RESULT_ACCEPTED
            reached, currents = _reached(g, PX4_ID, 3)
            assert reached == [0, 1, 2]
            assert currents and currents[0] == 0 and sorted(currents) == currents
            m = wait_msg(g, "MISSION_CURRENT", sysid=PX4_ID)
            assert (m.seq, m.total) == (2, 3)
    finally:
        g.close()


def test_mixed_world_arduplane_and_px4_both_fly_their_missions(write_scenario):
    sc = load_sim_scenario(write_scenario(MIXED))
    base = free_port_base(2)
    g0, g1 = gcs(base), gcs(base + 10)
    frame = sc.mission.area.origin
    try:
        with SimThread(sc, speedup=40.0, port_base=base):
            hb0, hb1 = wait_vehicle(g0, 1), wait_vehicle(g1, PX4_ID)
            assert (hb0.autopilot, hb1.autopilot) == (mavlink.MAV_AUTOPILOT_ARDUPILOTMEGA, mavlink.MAV_AUTOPILOT_PX4)
            assert (mavutil.mode_string_v10(hb0), mavutil.mode_string_v10(hb1)) == ("AUTO", "MISSION")
            # ArduPlane: home then three items; PX4: three items from 0.
            loader = make_loader(frame, [(600.0, 400.0), (900.0, 700.0), (1200.0, 700.0)], home_xy=(100.0, 400.0))
            assert upload(g0, 1, loader)[0].type == mavlink.MAV_MISSION_ACCEPTED
            items = _px4_items(frame, [(600.0, 1600.0), (900.0, 1300.0), (1200.0, 1300.0)])
            assert _upload_px4(g1, PX4_ID, items).type == mavlink.MAV_MISSION_ACCEPTED
            # Each started in its own encoding.
            ack0 = command(g0, 1, mavlink.MAV_CMD_DO_SET_MODE, mavlink.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED, 10)
            assert ack0.result == mavlink.MAV_RESULT_ACCEPTED
            assert _mode_cmd(g1, PX4_ID, "MISSION").result == mavlink.MAV_RESULT_ACCEPTED
            for g, s in ((g0, 1), (g1, PX4_ID)):
                assert command(g, s, mavlink.MAV_CMD_MISSION_START, 0, 0).result == mavlink.MAV_RESULT_ACCEPTED
            # Both read at once: a socket left unread meanwhile would overflow at this speed-up.
            reached = {1: [], PX4_ID: []}
            deadline = time.monotonic() + 40.0
            while min(len(r) for r in reached.values()) < 3 and time.monotonic() < deadline:
                for g, s in ((g0, 1), (g1, PX4_ID)):
                    m = wait_msg(g, "MISSION_ITEM_REACHED", sysid=s, timeout=0.05)
                    if m is not None:
                        reached[s].append(m.seq)
            assert reached == {1: [1, 2, 3], PX4_ID: [0, 1, 2]}
            assert len(download(g0, 1)) == 4 and len(download(g1, PX4_ID)) == 3
    finally:
        g0.close()
        g1.close()
