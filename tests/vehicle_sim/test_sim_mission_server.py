"""The mission server and vehicle logic without sockets: a fake clock, decoded replies."""

from __future__ import annotations

import math

import numpy as np
import pytest
from pymavlink.dialects.v20 import ardupilotmega as ml

from vehicle_sim.mav.mission_server import ITEM_TIMEOUT_S, MAX_RETRIES
from vehicle_sim.mav.vehicle import Vehicle
from vehicle_sim.scenario import load_sim_scenario
from vehicle_sim.world import World


class Clock:
    def __init__(self):
        self.t = 0.0

    def __call__(self):
        return self.t


class Peer:
    """Encodes messages as a GCS (sysid, compid) would and decodes what the vehicle sends."""

    def __init__(self, sysid=255, compid=190):
        self.enc = ml.MAVLink(None, srcSystem=sysid, srcComponent=compid)
        self.dec = ml.MAVLink(None)

    def msg(self, name, *args):
        m = getattr(self.enc, name + "_encode")(*args)
        buf = m.pack(self.enc)
        return self.dec.parse_buffer(buf)[0]


@pytest.fixture
def world(write_scenario):
    return World(load_sim_scenario(write_scenario()))


def make_vehicle(world, clock):
    out = []
    dec = ml.MAVLink(None)

    def send(data):
        out.extend(dec.parse_buffer(data) or [])

    v = Vehicle(0, world, send, frame=world.scenario.mission.area.origin, clock=clock)
    return v, out


def last(out, name="MISSION_ACK"):
    return [m for m in out if m.get_type() == name][-1]


def item(peer, frame, seq, lat, lon, *, cmd=16, fr=6, p1=0.0, p2=0.0, p3=0.0, mission_type=0):
    return peer.msg("mission_item_int", 1, 1, seq, fr, cmd, 0, 1, p1, p2, p3, 0.0,
                    int(round(lat * 1e7)), int(round(lon * 1e7)), 100.0, mission_type)


def upload(v, out, peer, frame, pts, **kw):
    v.handle(peer.msg("mission_count", 1, 1, len(pts) + 1, 0))
    for seq, (x, y) in enumerate([(100.0, 400.0)] + list(pts)):
        req = [m for m in out if m.get_type() == "MISSION_REQUEST_INT"][-1]
        assert req.seq == seq
        lat, lon, _ = frame.enu_to_geodetic(x, y, 0.0)
        v.handle(item(peer, frame, seq, lat, lon, **kw))
    return last(out)


def test_timeout_rerequests_then_cancels_keeping_old_list(world):
    clock = Clock()
    v, out = make_vehicle(world, clock)
    peer = Peer()
    frame = world.scenario.mission.area.origin
    assert upload(v, out, peer, frame, [(600.0, 400.0)]).type == ml.MAV_MISSION_ACCEPTED
    out.clear()
    v.handle(peer.msg("mission_count", 1, 1, 3, 0))
    assert [m.seq for m in out if m.get_type() == "MISSION_REQUEST_INT"] == [0]
    for k in range(MAX_RETRIES):
        clock.t += ITEM_TIMEOUT_S * 0.9
        v.missions.poll()
        assert len([m for m in out if m.get_type() == "MISSION_REQUEST_INT"]) == k + 1  # not yet
        clock.t += ITEM_TIMEOUT_S * 0.2
        v.missions.poll()
        assert len([m for m in out if m.get_type() == "MISSION_REQUEST_INT"]) == k + 2
    clock.t += ITEM_TIMEOUT_S * 1.1
    v.missions.poll()
    assert out[-1].get_type() == "MISSION_ACK" and out[-1].type == ml.MAV_MISSION_OPERATION_CANCELLED
    assert out[-1].target_system == 255 and out[-1].target_component == 190
    assert v.missions.upload is None and v.missions.count() == 2  # old mission intact


def test_lost_ack_resent_item_is_reacked_and_stray_item_is_error(world):
    clock = Clock()
    v, out = make_vehicle(world, clock)
    peer = Peer()
    frame = world.scenario.mission.area.origin
    assert upload(v, out, peer, frame, [(600.0, 400.0)]).type == ml.MAV_MISSION_ACCEPTED
    lat, lon, _ = frame.enu_to_geodetic(600.0, 400.0, 0.0)
    v.handle(item(peer, frame, 1, lat, lon))
    assert last(out).type == ml.MAV_MISSION_ACCEPTED
    v.handle(Peer(200, 1).msg("mission_item_int", 1, 1, 0, 6, 16, 0, 1, 0, 0, 0, 0, 1, 1, 1.0, 0))
    assert last(out).type == ml.MAV_MISSION_ERROR and last(out).target_system == 200


def test_clear_denied_during_other_upload_and_zero_count_clears(world):
    clock = Clock()
    v, out = make_vehicle(world, clock)
    a, b = Peer(255, 190), Peer(254, 190)
    frame = world.scenario.mission.area.origin
    assert upload(v, out, a, frame, [(600.0, 400.0), (900.0, 400.0)]).type == ml.MAV_MISSION_ACCEPTED
    v.handle(a.msg("mission_count", 1, 1, 2, 0))
    v.handle(b.msg("mission_clear_all", 1, 1, 0))
    assert last(out).type == ml.MAV_MISSION_DENIED and out[-1].target_system == 254
    assert v.missions.upload is not None and v.missions.count() == 3
    v.handle(a.msg("mission_count", 1, 1, 0, 0))
    assert last(out).type == ml.MAV_MISSION_ACCEPTED and v.missions.count() == 1  # home only


def test_unsupported_command_in_mission_and_bad_position(world):
    clock = Clock()
    v, out = make_vehicle(world, clock)
    peer = Peer()
    frame = world.scenario.mission.area.origin
    v.handle(peer.msg("mission_count", 1, 1, 2, 0))
    v.handle(item(peer, frame, 0, 33.2, -87.5))
    # a plane's autopilot flies NAV_LAND, not a VTOL landing
    v.handle(item(peer, frame, 1, 33.2, -87.5, cmd=ml.MAV_CMD_NAV_VTOL_LAND))
    assert last(out).type == ml.MAV_MISSION_UNSUPPORTED
    v.handle(peer.msg("mission_count", 1, 1, 2, 0))
    v.handle(item(peer, frame, 0, 33.2, -87.5))
    v.handle(item(peer, frame, 1, 95.0, -87.5))
    assert last(out).type == ml.MAV_MISSION_INVALID_PARAM5_X
    # fence items go to the fence list, not the mission; a polygon of one vertex is refused
    v.handle(peer.msg("mission_count", 1, 1, 1, 1))
    v.handle(item(peer, frame, 0, 33.21, -87.54, cmd=ml.MAV_CMD_NAV_FENCE_POLYGON_VERTEX_INCLUSION, mission_type=1))
    assert last(out).type == ml.MAV_MISSION_INVALID_PARAM1 and v.missions.count(1) == 0
    v.handle(peer.msg("mission_count", 1, 1, 3, 1))
    for seq, (lat, lon) in enumerate([(33.21, -87.54), (33.22, -87.54), (33.22, -87.53)]):
        v.handle(item(peer, frame, seq, lat, lon, cmd=ml.MAV_CMD_NAV_FENCE_POLYGON_VERTEX_INCLUSION, p1=3.0,
                      mission_type=1))
    assert last(out).type == ml.MAV_MISSION_ACCEPTED and last(out).mission_type == 1
    assert v.missions.count(1) == 3 and v.missions.count(0) == 1


def test_item_params_drive_guidance_and_modes(world):
    clock = Clock()
    v, out = make_vehicle(world, clock)
    peer = Peer()
    frame = world.scenario.mission.area.origin
    lat, lon, _ = frame.enu_to_geodetic(600.0, 400.0, 0.0)
    lat2, lon2, _ = frame.enu_to_geodetic(900.0, 900.0, 0.0)
    v.handle(peer.msg("mission_count", 1, 1, 4, 0))
    v.handle(item(peer, frame, 0, lat, lon))
    v.handle(item(peer, frame, 1, lat, lon, p2=20.0))
    v.handle(peer.msg("mission_item_int", 1, 1, 2, 2, ml.MAV_CMD_DO_CHANGE_SPEED, 0, 1, 0, 20, -1, 0, 0, 0, 0.0, 0))
    v.handle(item(peer, frame, 3, lat2, lon2, cmd=ml.MAV_CMD_NAV_LOITER_UNLIM, p3=-150.0))
    assert last(out).type == ml.MAV_MISSION_ACCEPTED
    nav = world.navigator
    # in AUTO with nothing running: starts at item 1 with its acceptance radius
    assert v.current == 1 and nav.accept[0] == 20.0
    np.testing.assert_allclose(nav.point[0], [600.0, 400.0], atol=0.01)
    route = nav.routes[0]
    assert [p.seq for p in route] == [1, 3]  # the DO item is not a nav point
    assert route[1].loiter and route[1].loiter_radius_m == 150.0 and route[1].direction == -1
    # reaching item 1 reports it and moves current to the next nav item (3)
    world.run_until(30.0)
    v.on_reached(1)
    assert [m.seq for m in out if m.get_type() == "MISSION_ITEM_REACHED"] == [1]
    assert out[-1].get_type() == "MISSION_CURRENT" and out[-1].seq == 3
    # RTL: flies to the launch point and circles it
    v.handle(peer.msg("command_long", 1, 1, ml.MAV_CMD_DO_SET_MODE, 0, 1, 11, 0, 0, 0, 0, 0))
    assert out[-1].get_type() == "COMMAND_ACK" and out[-1].result == ml.MAV_RESULT_ACCEPTED
    world.run_until(200.0)
    assert math.dist(world.agent_xy[0], world.start_xy[0]) < 90.0
    # LOITER where it is, MANUAL keeps the heading
    v.handle(peer.msg("command_long", 1, 1, ml.MAV_CMD_DO_SET_MODE, 0, 1, 0, 0, 0, 0, 0, 0))
    h = float(world.agent_heading[0])
    world.run_until(215.0)
    assert abs(float(world.agent_heading[0]) - h) < 0.02
    # legacy SET_MODE
    v.handle(peer.msg("set_mode", 1, 1, 12))
    assert v.mode == 12


def test_junk_and_foreign_target_are_ignored(world):
    clock = Clock()
    v, out = make_vehicle(world, clock)
    peer = Peer()
    v.handle(peer.msg("command_long", 7, 1, ml.MAV_CMD_COMPONENT_ARM_DISARM, 0, 1, 0, 0, 0, 0, 0, 0))
    v.handle(peer.msg("command_long", 1, 50, ml.MAV_CMD_COMPONENT_ARM_DISARM, 0, 1, 0, 0, 0, 0, 0, 0))
    assert out == []
    v.handle(peer.msg("command_long", 0, 0, ml.MAV_CMD_COMPONENT_ARM_DISARM, 0, 1, 0, 0, 0, 0, 0, 0))
    assert out[-1].result == ml.MAV_RESULT_ACCEPTED
    errors = v.errors
    v.handle(object())  # not a message at all
    assert v.errors == errors + 1


def test_mission_current_total_and_state(world):
    clock = Clock()
    v, out = make_vehicle(world, clock)
    peer = Peer()
    frame = world.scenario.mission.area.origin
    v.send_mission_current()
    m = last(out, "MISSION_CURRENT")
    assert (m.seq, m.total, m.mission_state, m.mission_mode) == (0, 65535, ml.MISSION_STATE_NO_MISSION, 1)
    upload(v, out, peer, frame, [(600.0, 400.0), (700.0, 400.0)])
    m = last(out, "MISSION_CURRENT")
    assert (m.seq, m.total, m.mission_state) == (1, 2, ml.MISSION_STATE_ACTIVE)
    events = world.run_until(60.0)
    for e in events:
        v.on_reached(e.seq)
    assert [e.seq for e in events] == [1, 2]
    m = last(out, "MISSION_CURRENT")
    assert (m.seq, m.total, m.mission_state) == (2, 2, ml.MISSION_STATE_COMPLETE)
