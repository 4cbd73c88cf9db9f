"""The geofence: point-in-polygon against hand-computed cases, the FENCE list parsed into
zones, breaches in the lockstep world and in process, and over UDP loopback (a pymavlink GCS
uploads a fence, enables it and watches the aircraft breach it, report it and return).

Deterministic where no socket is involved; the loopback tests bind 127.0.0.1, wait a
bounded time for every message and end their simulator.
"""

from __future__ import annotations

import time

import numpy as np
import pytest
from pymavlink import mavwp
from pymavlink.dialects.v20 import ardupilotmega as ml
from sim_mavpeer import SimThread, command, free_port_base, gcs, make_loader, mavlink, upload, wait_msg, wait_vehicle

from planner.schema import ScenarioError
from vehicle_sim.fence import (
    BREACH_BOUNDARY,
    BREACH_MAXALT,
    BREACH_NONE,
    FenceError,
    FenceZones,
    parse_fence_items,
    points_in_polygon,
)
from vehicle_sim.mav.mission_server import StoredItem
from vehicle_sim.mav.vehicle import Vehicle
from vehicle_sim.navigator import LOITER, ROUTE
from vehicle_sim.scenario import load_sim_scenario
from vehicle_sim.world import World

#: A concave "U" (3 x 3 with a 1 x 2 notch from the top between x = 1 and 2).
U = [(0, 0), (3, 0), (3, 3), (2, 3), (2, 1), (1, 1), (1, 3), (0, 3)]
#: The zone on agent 0's way east from (100, 400) (x 700..900, y 300..500).
ZONE_0 = [(700.0, 300.0), (900.0, 300.0), (900.0, 500.0), (700.0, 500.0)]
#: The same on agent 1's way east from (100, 1600).
ZONE_1 = [(700.0, 1500.0), (900.0, 1500.0), (900.0, 1700.0), (700.0, 1700.0)]
SEV_CRITICAL = ml.MAV_SEVERITY_CRITICAL


# -- geometry ------------------------------------------------------------------------------
def _winding(p, poly) -> int:
    """Winding number of ``poly`` around ``p`` (an independent check, points off the edges)."""
    w = 0
    for (ax, ay), (bx, by) in zip(poly, poly[1:] + poly[:1]):
        cross = (bx - ax) * (p[1] - ay) - (p[0] - ax) * (by - ay)
        if ay <= p[1] < by and cross > 0:
            w += 1
        elif by <= p[1] < ay and cross < 0:
            w -= 1
    return w


def test_point_in_a_concave_polygon_by_hand():
    cases = {
        (0.5, 2.0): True,    # left arm
        (1.5, 2.0): False,   # in the notch
        (2.5, 2.0): True,    # right arm
        (1.5, 0.5): True,    # the base under the notch
        (0.5, 1.0): True,    # a ray along y = 1 runs along the notch's bottom edge: counted once
        (-1.0, 1.0): False,  # the same ray from outside: 4 crossings
        (4.0, 1.0): False,
        (1.5, 3.0): False,   # the notch's open top is not an edge
        (1.5, 3.5): False,
        (1.5, -0.001): False,
    }
    pts = np.array(list(cases))
    want = np.array(list(cases.values()))
    assert points_in_polygon(pts, U).tolist() == want.tolist()
    # either orientation
    assert points_in_polygon(pts, U[::-1]).tolist() == want.tolist()


def test_the_boundary_belongs_to_the_zone():
    on_edges = [(1.5, 1.0), (1.0, 2.0), (2.0, 2.5), (3.0, 1.5), (2.5, 3.0), (0.0, 0.0), (3.0, 3.0), (1.0, 3.0),
                (1.5, 0.0), (0.0, 1.7)]
    assert points_in_polygon(on_edges, U).all()
    assert points_in_polygon(on_edges, U[::-1]).all()
    # within the tolerance (1e-6 m) on, beyond it by the parity rule
    assert points_in_polygon([(3.0 + 5e-7, 1.5), (3.0 + 1e-3, 1.5), (1.5, 1.0 + 1e-3)], U).tolist() == \
        [True, False, False]
    # exclusion and inclusion zones see a boundary point the same way: inside the zone
    assert FenceZones(exclusion=(U,)).breached([(1.5, 1.0)]).tolist() == [True]
    assert FenceZones(inclusion=(U,)).breached([(1.5, 1.0)]).tolist() == [False]


def test_random_points_agree_with_a_winding_number():
    rng = np.random.default_rng(7)
    poly = [(0.0, 0.0), (10.0, 0.0), (10.0, 10.0), (6.0, 4.0), (4.0, 8.0), (1.0, 3.0), (-2.0, 9.0)]
    pts = rng.uniform(-3.0, 12.0, size=(2000, 2))
    got = points_in_polygon(pts, poly)
    want = np.array([_winding(tuple(p), poly) != 0 for p in pts])
    assert (got == want).all() and 0.2 < want.mean() < 0.8


def test_breach_rules_inclusion_intersection_exclusion_and_circles():
    a = [(0, 0), (10, 0), (10, 10), (0, 10)]
    b = [(5, 0), (15, 0), (15, 10), (5, 10)]
    hole = [(6, 6), (8, 6), (8, 8), (6, 8)]
    z = FenceZones(inclusion=(a, b), exclusion=(hole,))
    # ArduPilot: inside every inclusion zone (their intersection), outside every exclusion
    assert z.breached([(7, 2), (2, 2), (12, 2), (7, 7), (20, 20)]).tolist() == [False, True, True, True, True]
    c = FenceZones(inclusion_circles=np.array([[0.0, 0.0, 100.0]]), exclusion_circles=np.array([[50.0, 0.0, 10.0]]))
    assert c.breached([(0, 0), (0, 100), (0, 100.01), (45, 0), (-60, 0)]).tolist() == \
        [False, False, True, True, False]
    assert FenceZones().empty and not FenceZones().breached([(0, 0)]).any()
    with pytest.raises(ValueError):
        FenceZones(inclusion=([(0, 0), (1, 1)],))
    with pytest.raises(ValueError):
        FenceZones(exclusion_circles=np.array([[0.0, 0.0, 0.0]]))


def _item(seq, cmd, p1, lat, lon) -> StoredItem:
    return StoredItem(seq=seq, frame=ml.MAV_FRAME_GLOBAL, command=cmd, current=0, autocontinue=1, param1=p1,
                      param2=0.0, param3=0.0, param4=0.0, x=int(round(lat * 1e7)), y=int(round(lon * 1e7)), z=0.0,
                      mission_type=1)


def test_a_fence_list_is_parsed_into_zones_once_and_malformed_ones_are_refused(write_scenario):
    frame = load_sim_scenario(write_scenario()).mission.area.origin

    def ll(x, y):
        lat, lon, _ = frame.enu_to_geodetic(x, y, 0.0)
        return float(lat), float(lon)

    inc, exc = ml.MAV_CMD_NAV_FENCE_POLYGON_VERTEX_INCLUSION, ml.MAV_CMD_NAV_FENCE_POLYGON_VERTEX_EXCLUSION
    square = [(0.0, 0.0), (1000.0, 0.0), (1000.0, 1000.0), (0.0, 1000.0)]
    items = [_item(k, inc, 4, *ll(x, y)) for k, (x, y) in enumerate(square)]
    items += [_item(4 + k, exc, 3, *ll(x, y)) for k, (x, y) in enumerate([(400, 400), (600, 400), (500, 600)])]
    items += [_item(7, ml.MAV_CMD_NAV_FENCE_CIRCLE_EXCLUSION, 50.0, *ll(200.0, 800.0)),
              _item(8, ml.MAV_CMD_NAV_FENCE_RETURN_POINT, 0.0, *ll(100.0, 100.0))]
    z = parse_fence_items(items, frame.latlon_to_xy)
    assert len(z.inclusion) == 1 and len(z.exclusion) == 1 and z.exclusion_circles.shape == (1, 3)
    np.testing.assert_allclose(z.inclusion[0], square, atol=0.02)   # degE7 is about a centimetre
    assert z.exclusion_circles[0, 2] == 50.0
    assert z.breached([(100, 100), (500, 450), (200, 790), (1100, 500)]).tolist() == [False, True, True, True]
    bad = [
        [_item(k, inc, 4, *ll(x, y)) for k, (x, y) in enumerate(square[:3])],                  # cut short
        [_item(0, inc, 2, *ll(0, 0)), _item(1, inc, 2, *ll(1, 1))],                           # < 3 vertices
        [_item(k, inc, 4 if k else 3, *ll(x, y)) for k, (x, y) in enumerate(square)],         # counts differ
        [_item(0, ml.MAV_CMD_NAV_FENCE_CIRCLE_INCLUSION, -5.0, *ll(0, 0))],                   # radius
        [_item(0, ml.MAV_CMD_NAV_WAYPOINT, 0.0, *ll(0, 0))],                                  # not a fence item
    ]
    for b in bad:
        with pytest.raises(FenceError):
            parse_fence_items(b, frame.latlon_to_xy)


# -- in process: a vehicle and its world, no sockets -----------------------------------------
class Peer:
    """Encodes messages as a GCS (sysid 255, compid 190) would and decodes them back."""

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


def _of(out, kind):
    return [m for m in out if m.get_type() == kind]


def _upload_fence(v, out, peer, frame, polygons, *, sysid=1):
    """Upload polygons ``[(command, [(x, y), ...]), ...]`` in process; returns the MISSION_ACK."""
    items = [(cmd, len(poly), x, y) for cmd, poly in polygons for x, y in poly]
    v.handle(peer.msg("mission_count", sysid, 1, len(items), 1))
    for seq, (cmd, n, x, y) in enumerate(items):
        lat, lon, _ = frame.enu_to_geodetic(x, y, 0.0)
        v.handle(peer.msg("mission_item_int", sysid, 1, seq, ml.MAV_FRAME_GLOBAL, cmd, 0, 1, float(n), 0.0, 0.0, 0.0,
                          int(round(lat * 1e7)), int(round(lon * 1e7)), 0.0, 1))
    return _of(out, "MISSION_ACK")[-1]


def _set(v, peer, name, value, sysid=1):
    v.handle(peer.msg("param_set", sysid, 1, name.encode(), float(value), ml.MAV_PARAM_TYPE_REAL32))


@pytest.fixture
def scenario(write_scenario):
    return load_sim_scenario(write_scenario())


def test_breach_in_process_statustext_fence_status_sys_status_and_rtl(scenario):
    w = World(scenario, sensor=False)
    v, out = _vehicle(w)
    peer = Peer()
    frame = scenario.mission.area.origin
    ack = _upload_fence(v, out, peer, frame, [(ml.MAV_CMD_NAV_FENCE_POLYGON_VERTEX_EXCLUSION, ZONE_0)])
    assert ack.type == ml.MAV_MISSION_ACCEPTED and len(w.autopilot.fence.zones[0].exclusion) == 1
    w.set_mission(0, [[2500.0, 400.0]])    # straight east from (100, 400) at 25 m/s
    w.run_until(5.0)
    v.send_sys_status()
    s = _of(out, "SYS_STATUS")[-1]
    geo = ml.MAV_SYS_STATUS_GEOFENCE
    assert s.onboard_control_sensors_present & geo and not s.onboard_control_sensors_enabled & geo
    assert s.onboard_control_sensors_health & geo
    v.send_fence_status()
    assert _of(out, "FENCE_STATUS") == []                    # nothing while the fence is off
    _set(v, peer, "FENCE_ENABLE", 1)
    v.send_sys_status()
    assert _of(out, "SYS_STATUS")[-1].onboard_control_sensors_enabled & geo
    out.clear()
    w.run_until(23.95)
    assert _of(out, "STATUSTEXT") == [] and v.mode == 10
    w.run_until(24.05)                                          # x = 700 at t = 24 s, a 10 Hz check
    (text,) = _of(out, "STATUSTEXT")
    assert (text.severity, text.text) == (SEV_CRITICAL, "Fence breached: polygon")
    (fs,) = _of(out, "FENCE_STATUS")                            # at once, as ArduPilot
    assert (fs.breach_status, fs.breach_count, fs.breach_type, fs.breach_time) == (1, 1, BREACH_BOUNDARY, 24000)
    assert fs.breach_mitigation == ml.FENCE_MITIGATE_UNKNOWN
    assert v.mode == 11 and _of(out, "HEARTBEAT")[-1].custom_mode == 11
    v.send_sys_status()
    assert not _of(out, "SYS_STATUS")[-1].onboard_control_sensors_health & geo   # breached
    # it turns for home and leaves the zone: the breach clears, RTL stays (ArduPlane's)
    d = [float(np.hypot(*(w.agent_xy[0] - w.start_xy[0])))]
    for t in range(30, 51, 5):
        w.run_until(float(t))
        d.append(float(np.hypot(*(w.agent_xy[0] - w.start_xy[0]))))
    assert all(b < a for a, b in zip(d[1:], d[2:])) and d[-1] < d[0] - 400.0
    assert v.mode == 11 and w.autopilot.fence.breaches[0] == 0
    v.send_fence_status()
    fs = _of(out, "FENCE_STATUS")[-1]
    assert (fs.breach_status, fs.breach_count, fs.breach_type, fs.breach_time) == (0, 1, BREACH_NONE, 24000)
    s = w.safety_summary()
    assert s["fence_breaches"] == [1, 0] and s["fence_first_breach_s"] == [24.0, None]
    assert s["autopilot_events"] == [{"agent": 0, "t": 24.0, "kind": "fence", "mode": "RTL",
                                      "text": "Fence breached: polygon"}]


def test_other_actions_fly_rtl_and_say_so_once_altitude_and_circle_fences(scenario):
    w = World(scenario, sensor=False)
    v, out = _vehicle(w)
    peer = Peer()
    _set(v, peer, "FENCE_ACTION", 3)
    _set(v, peer, "FENCE_TYPE", 1 | 2)             # max altitude and the circle around home
    _set(v, peer, "FENCE_ALT_MAX", 110)             # agent 0 flies at 120 m
    _set(v, peer, "FENCE_RADIUS", 300)
    out.clear()
    _set(v, peer, "FENCE_ENABLE", 1)
    w.run_until(0.1)
    texts = [(m.severity, m.text) for m in _of(out, "STATUSTEXT")]
    assert texts == [(SEV_CRITICAL, "Fence breached: max altitude"),
                     (ml.MAV_SEVERITY_WARNING, "FENCE_ACTION 3 not simulated: RTL")]
    assert _of(out, "FENCE_STATUS")[-1].breach_type == BREACH_MAXALT and v.mode == 11
    # clear it by raising the ceiling; go AUTO again and fly out of the 300 m circle
    _set(v, peer, "FENCE_ALT_MAX", 500)
    v.handle(peer.msg("command_long", 1, 1, ml.MAV_CMD_DO_SET_MODE, 0, 1, 10, 0, 0, 0, 0, 0))
    w.set_mission(0, [[2500.0, 400.0]])
    out.clear()
    w.run_until(20.0)                              # 300 m from (100, 400) at t = 12 s
    texts = [m.text for m in _of(out, "STATUSTEXT")]
    assert texts == ["Fence breached: circle"]     # the note is said once only
    fs = _of(out, "FENCE_STATUS")[-1]
    assert (fs.breach_count, fs.breach_type) == (2, BREACH_BOUNDARY) and v.mode == 11
    assert 12.0 <= fs.breach_time / 1000.0 <= 12.2
    # off: no breach any more (the count stays), FENCE_STATUS no longer sent
    _set(v, peer, "FENCE_ENABLE", 0)
    assert w.autopilot.fence.breaches[0] == 0 and w.autopilot.fence.count[0] == 2
    out.clear()
    v.send_fence_status()
    assert _of(out, "FENCE_STATUS") == []


def test_do_fence_enable_malformed_fence_and_no_space(write_scenario):
    sc = load_sim_scenario(write_scenario("[sim]\nfence_capacity = 6\n[[sim.agents]]\nagent = 1\nfence_capacity = 4\n"))
    w = World(sc, sensor=False)
    assert w.fence_capacity == [6, 4]
    v, out = _vehicle(w)
    v2, out2 = _vehicle(w, 1)
    peer = Peer()
    frame = sc.mission.area.origin
    ex = ml.MAV_CMD_NAV_FENCE_POLYGON_VERTEX_EXCLUSION
    v.handle(peer.msg("command_long", 1, 1, ml.MAV_CMD_DO_FENCE_ENABLE, 0, 1, 0, 0, 0, 0, 0, 0))
    assert _of(out, "COMMAND_ACK")[-1].result == ml.MAV_RESULT_ACCEPTED and w.params[0].get("FENCE_ENABLE") == 1
    assert w.autopilot.fence_enabled(0)
    v.handle(peer.msg("command_long", 1, 1, ml.MAV_CMD_DO_FENCE_ENABLE, 0, 7, 0, 0, 0, 0, 0, 0))
    assert _of(out, "COMMAND_ACK")[-1].result == ml.MAV_RESULT_FAILED and w.autopilot.fence_enabled(0)
    assert _upload_fence(v, out, peer, frame, [(ex, ZONE_0)]).type == ml.MAV_MISSION_ACCEPTED
    # a list over the capacity: NO_SPACE at once, nothing requested, the old fence kept
    v.handle(peer.msg("mission_count", 1, 1, 7, 1))
    assert _of(out, "MISSION_ACK")[-1].type == ml.MAV_MISSION_NO_SPACE and v.missions.count(1) == 4
    n = len(_of(out2, "MISSION_REQUEST_INT"))
    v2.handle(peer.msg("mission_count", 2, 1, 5, 1))
    assert _of(out2, "MISSION_ACK")[-1].type == ml.MAV_MISSION_NO_SPACE and len(_of(out2, "MISSION_REQUEST_INT")) == n
    # an equal fence on another aircraft is the same object (one array check for both)
    assert _upload_fence(v2, out2, peer, frame, [(ex, ZONE_0)], sysid=2).type == ml.MAV_MISSION_ACCEPTED
    zones = w.autopilot.fence.zones[0]
    assert len(zones.exclusion) == 1 and w.autopilot.fence.zones[1] is zones
    # a polygon whose vertices disagree on their count: refused, the old fence kept
    ack = _upload_fence(v, out, peer, frame, [(ex, ZONE_0[:2]), (ex, ZONE_0[2:])])
    assert ack.type == ml.MAV_MISSION_INVALID_PARAM1 and v.missions.count(1) == 4
    assert "fence item 0" in _of(out, "STATUSTEXT")[-1].text and w.autopilot.fence.zones[0] is zones
    # the mission list keeps its own capacity (724)
    v2.handle(peer.msg("mission_count", 2, 1, 5, 0))
    assert _of(out2, "MISSION_REQUEST_INT")[-1].seq == 0 and _of(out2, "MISSION_REQUEST_INT")[-1].mission_type == 0
    # clearing the list removes the zones
    v.handle(peer.msg("mission_clear_all", 1, 1, 1))
    assert w.autopilot.fence.zones[0].empty and w.autopilot.fence.zones[1] is zones


def test_the_world_alone_flies_the_fence_action_and_a_reboot_forgets_the_fence(write_scenario):
    sc = load_sim_scenario(write_scenario('[faults]\nevents = [ { t = 40.0, kind = "reboot", agent = 0, down_s = 2 } ]\n'))
    w = World(sc, sensor=False)                     # no MAVLink: the offline runner's world
    w.set_fence(0, FenceZones(exclusion=(ZONE_0,)))
    w.set_parameter(0, "FENCE_ENABLE", 1)
    w.set_mission(0, [[2500.0, 400.0]])
    w.run_until(24.0)
    assert w.navigator.mode[0] == ROUTE and w.navigator.routes[0][0].seq == -1      # RTL's point
    assert tuple(w.navigator.point[0]) == tuple(w.start_xy[0])
    assert w.safety_summary()["fence_breaches"] == [1, 0]
    w.run_until(45.0)
    assert w.autopilot.fence.zones[0].empty and w.autopilot.fence.count[0] == 0 and w.navigator.mode[0] == LOITER


def test_flight_without_a_fence_enabled_is_unchanged(scenario):
    """The fence uploaded but not enabled: not a single step differs from no fence at all."""
    a, b = World(scenario, sensor=False), World(scenario, sensor=False)
    b.set_fence(0, FenceZones(exclusion=(ZONE_0,)))
    for w in (a, b):
        w.set_mission(0, [[2500.0, 400.0]])
        w.run_until(60.0)
    np.testing.assert_array_equal(a.agent_xy, b.agent_xy)
    assert b.safety_summary()["fence_breaches"] == [0, 0] and b.safety_summary()["autopilot_events"] == []


# -- over UDP loopback ---------------------------------------------------------------------
def _fence_loader(frame, polygons, *, sysid: int):
    """A MAVWPLoader of fence polygons ``[(command, [(x, y), ...]), ...]`` (ENU m)."""
    loader = mavwp.MAVWPLoader(target_system=sysid, target_component=1)
    seq = 0
    for cmd, poly in polygons:
        for x, y in poly:
            lat, lon, _ = frame.enu_to_geodetic(x, y, 0.0)
            loader.add(mavlink.MAVLink_mission_item_message(sysid, 1, seq, mavlink.MAV_FRAME_GLOBAL, cmd, 0, 1,
                                                            float(len(poly)), 0.0, 0.0, 0.0, float(lat), float(lon),
                                                            0.0))
            seq += 1
    return loader


def _xy(frame, gp):
    return frame.latlon_to_xy(np.array([gp.lat * 1e-7, gp.lon * 1e-7]))


def _param(g, sysid, name, value):
    g.mav.param_set_send(sysid, 1, name.encode(), float(value), mavlink.MAV_PARAM_TYPE_REAL32)
    m = wait_msg(g, "PARAM_VALUE", sysid=sysid, cond=lambda m: m.param_id == name)
    assert m is not None and m.param_value == value


def _drain(g):
    """Read and drop everything waiting on ``g``'s socket (bounded)."""
    for _ in range(100000):
        if g.recv_match(blocking=False) is None:
            return


def _mission_east(g, frame, sysid, y):
    ack, _ = upload(g, sysid, make_loader(frame, [(1500.0, y), (2500.0, y)], sysid=sysid, home_xy=(100.0, y)))
    assert ack is not None and ack.type == mavlink.MAV_MISSION_ACCEPTED


class Watch:
    """What both vehicles send, read as it comes (a socket left unread fills its buffer and
    drops what follows, a text among it): per sysid, ``(t, value)`` lists with ``t`` the
    vehicle's simulated time (s) of the last position heard (texts carry no time)."""

    def __init__(self, conns, frame):
        self.conns, self.frame = conns, frame
        self.t = {}
        self.texts, self.fence, self.modes, self.xy = ({} for _ in range(4))

    def _take(self, m):
        s = m.get_srcSystem()
        kind = m.get_type()
        if kind == "GLOBAL_POSITION_INT":
            self.t[s] = m.time_boot_ms / 1000.0
            self.xy.setdefault(s, []).append((self.t[s], _xy(self.frame, m)))
        elif kind == "HEARTBEAT" and m.type == mavlink.MAV_TYPE_FIXED_WING:
            self.modes.setdefault(s, []).append((self.t.get(s, 0.0), m.custom_mode))
        elif kind == "STATUSTEXT":
            self.texts.setdefault(s, []).append((self.t.get(s, 0.0), m.severity, m.text))
        elif kind == "FENCE_STATUS":
            self.fence.setdefault(s, []).append((self.t.get(s, 0.0), m))

    def until(self, done, *, timeout: float) -> bool:
        """Read until ``done(self)`` (checked every few ms) or ``timeout`` wall seconds."""
        deadline = time.monotonic() + timeout
        while time.monotonic() < deadline:
            for g in self.conns:
                for _ in range(500):
                    m = g.recv_match(blocking=False)
                    if m is None:
                        break
                    self._take(m)
            if done(self):
                return True
            time.sleep(0.005)
        return False

    def fence_texts(self, sysid):
        return [(sev, text) for _, sev, text in self.texts.get(sysid, []) if "Fence" in text]

    def breach_t(self, sysid):
        """When the first breach began (s): FENCE_STATUS's breach_time."""
        hit = [m for _, m in self.fence.get(sysid, []) if m.breach_count > 0]
        return hit[0].breach_time / 1000.0 if hit else None

    def x_max(self, sysid):
        return max((p[0] for _, p in self.xy.get(sysid, [])), default=-1e9)


def test_breach_over_udp_rtl_returns_home_and_report_only_keeps_flying(scenario):
    base = free_port_base(2)
    g0, g1 = gcs(base), gcs(base + 10)
    frame = scenario.mission.area.origin
    ex = mavlink.MAV_CMD_NAV_FENCE_POLYGON_VERTEX_EXCLUSION
    try:
        with SimThread(scenario, speedup=20.0, port_base=base) as sim:
            wait_vehicle(g0, 1)
            wait_vehicle(g1, 2)
            for g, sysid, zone in ((g0, 1, ZONE_0), (g1, 2, ZONE_1)):
                ack, _ = upload(g, sysid, _fence_loader(frame, [(ex, zone)], sysid=sysid), mission_type=1)
                assert ack is not None and ack.type == mavlink.MAV_MISSION_ACCEPTED and ack.mission_type == 1
            _param(g1, 2, "FENCE_ACTION", 0)
            _param(g0, 1, "FENCE_ENABLE", 1)
            _param(g1, 2, "FENCE_ENABLE", 1)
            _mission_east(g0, frame, 1, 400.0)
            _mission_east(g1, frame, 2, 1600.0)
            w = Watch((g0, g1), frame)

            def done(w):
                tb = w.breach_t(1)
                return tb is not None and w.t.get(1, 0.0) > tb + 26.0 and w.x_max(2) > 1000.0

            assert w.until(done, timeout=20.0), (w.texts, w.breach_t(1), w.t, w.x_max(2))
            # vehicle 1: the breach reported (text, FENCE_STATUS), RTL, and home gets closer
            assert w.fence_texts(1) == [(SEV_CRITICAL, "Fence breached: polygon")]
            tb = w.breach_t(1)
            first = next(m for _, m in w.fence[1] if m.breach_status)
            assert (first.breach_count, first.breach_type) == (1, BREACH_BOUNDARY)
            assert [m for t, m in w.modes[1] if t > tb + 0.5] and all(m == 11 for t, m in w.modes[1] if t > tb + 0.5)
            dists = [float(np.hypot(*(p - [100.0, 400.0]))) for t, p in w.xy[1] if tb + 6.0 <= t <= tb + 24.0]
            assert len(dists) > 50 and dists[-1] < dists[0] - 350.0
            assert all(b < a + 1.0 for a, b in zip(dists, dists[1:]))
            # vehicle 2 (FENCE_ACTION 0): reported, still AUTO, and through the zone
            assert w.fence_texts(2) == [(SEV_CRITICAL, "Fence breached: polygon")]
            reported = [m for _, m in w.fence[2] if m.breach_count == 1]
            assert reported and reported[0].breach_mitigation == mavlink.FENCE_MITIGATE_NONE
            assert {m for _, m in w.modes[2]} == {10}
            summary = sim.world.safety_summary()
            assert summary["fence_breaches"] == [1, 1]
            assert [e["mode"] for e in summary["autopilot_events"]] == ["RTL", None]
    finally:
        g0.close()
        g1.close()


def test_disabled_fence_and_a_clear_mission_never_breach_over_udp(scenario):
    base = free_port_base(2)
    g0, g1 = gcs(base), gcs(base + 10)
    frame = scenario.mission.area.origin
    ex = mavlink.MAV_CMD_NAV_FENCE_POLYGON_VERTEX_EXCLUSION
    try:
        with SimThread(scenario, speedup=20.0, port_base=base) as sim:
            wait_vehicle(g0, 1)
            wait_vehicle(g1, 2)
            # vehicle 1: the zone on its way, the fence not enabled; vehicle 2: enabled, the
            # zone far from its way
            for g, sysid in ((g0, 1), (g1, 2)):
                ack, _ = upload(g, sysid, _fence_loader(frame, [(ex, ZONE_0)], sysid=sysid), mission_type=1)
                assert ack is not None and ack.type == mavlink.MAV_MISSION_ACCEPTED
            _param(g1, 2, "FENCE_ENABLE", 1)
            _mission_east(g0, frame, 1, 400.0)
            _mission_east(g1, frame, 2, 1600.0)
            w = Watch((g0, g1), frame)
            assert w.until(lambda w: w.x_max(1) > 1100.0 and w.x_max(2) > 1100.0, timeout=15.0)
            assert 1 not in w.fence                                       # off: FENCE_STATUS not sent
            assert w.fence[2] and all((m.breach_status, m.breach_count) == (0, 0) for _, m in w.fence[2])
            for sysid in (1, 2):
                assert {m for _, m in w.modes[sysid]} == {10} and w.fence_texts(sysid) == []
            assert sim.world.safety_summary()["fence_breaches"] == [0, 0]
    finally:
        g0.close()
        g1.close()


def test_inclusion_polygon_left_breaches_over_udp_enabled_by_command_and_no_space(write_scenario):
    sc = load_sim_scenario(write_scenario("[[sim.agents]]\nagent = 1\nfence_capacity = 4\n"))
    base = free_port_base(2)
    g0, g1 = gcs(base), gcs(base + 10)
    frame = sc.mission.area.origin
    inc = mavlink.MAV_CMD_NAV_FENCE_POLYGON_VERTEX_INCLUSION
    area = [(0.0, 0.0), (1000.0, 0.0), (1000.0, 2000.0), (0.0, 2000.0)]
    try:
        with SimThread(sc, speedup=20.0, port_base=base):
            wait_vehicle(g0, 1)
            wait_vehicle(g1, 2)
            ack, _ = upload(g0, 1, _fence_loader(frame, [(inc, area)], sysid=1), mission_type=1)
            assert ack is not None and ack.type == mavlink.MAV_MISSION_ACCEPTED
            ack = command(g0, 1, mavlink.MAV_CMD_DO_FENCE_ENABLE, 1)
            assert ack is not None and ack.result == mavlink.MAV_RESULT_ACCEPTED
            g0.mav.param_request_read_send(1, 1, b"FENCE_ENABLE", -1)
            assert wait_msg(g0, "PARAM_VALUE", sysid=1).param_value == 1.0
            ss = wait_msg(g0, "SYS_STATUS", sysid=1)
            geo = mavlink.MAV_SYS_STATUS_GEOFENCE
            assert ss.onboard_control_sensors_enabled & geo and ss.onboard_control_sensors_health & geo
            _mission_east(g0, frame, 1, 400.0)
            text = wait_msg(g0, "STATUSTEXT", sysid=1, timeout=10.0, cond=lambda m: "Fence" in m.text)
            assert text is not None and text.text == "Fence breached: polygon"
            gp = wait_msg(g0, "GLOBAL_POSITION_INT", sysid=1)
            assert gp is not None and 995.0 < _xy(frame, gp)[0] < 1060.0      # just out, at x = 1000
            assert wait_msg(g0, "HEARTBEAT", sysid=1, cond=lambda m: m.custom_mode == 11) is not None
            # vehicle 2 stores 4 fence items: a fifth is NO_SPACE, four fit (its socket, unread
            # so far, is emptied first: a full one would drop the answer)
            _drain(g1)
            ack, requested = upload(g1, 2, _fence_loader(frame, [(inc, area + [(500.0, 2100.0)])], sysid=2),
                                    mission_type=1)
            assert ack is not None and ack.type == mavlink.MAV_MISSION_NO_SPACE and requested == []
            ack, _ = upload(g1, 2, _fence_loader(frame, [(inc, area)], sysid=2), mission_type=1)
            assert ack is not None and ack.type == mavlink.MAV_MISSION_ACCEPTED
            # off by command: FENCE_STATUS stops
            _drain(g0)
            assert command(g0, 1, mavlink.MAV_CMD_DO_FENCE_ENABLE, 0).result == mavlink.MAV_RESULT_ACCEPTED
            time.sleep(0.2)
            _drain(g0)
            assert wait_msg(g0, "FENCE_STATUS", sysid=1, timeout=1.5) is None
    finally:
        g0.close()
        g1.close()


def test_fence_capacity_keys_are_checked(write_scenario):
    sc = load_sim_scenario(write_scenario())
    assert sc.sim.fence_capacity == 724 and World(sc, sensor=False).fence_capacity == [724, 724]
    sc = load_sim_scenario(write_scenario("[sim]\nfence_capacity = 84\n[[sim.agents]]\nagent = 0\nfence_capacity = 0\n"))
    assert [sc.sim.fence_capacity_of(i) for i in (0, 1)] == [0, 84]
    bad = {
        "[sim]\nfence_capacity = 725\n": "sim.fence_capacity",
        "[sim]\nfence_capacity = 10.5\n": "sim.fence_capacity",
        "[[sim.agents]]\nagent = 1\nfence_capacity = -1\n": "sim.agents[0].fence_capacity",
    }
    for text, key in bad.items():
        with pytest.raises(ScenarioError) as exc:
            load_sim_scenario(write_scenario(text, name="bad.toml"))
        assert exc.value.key == key, (text, str(exc.value))
