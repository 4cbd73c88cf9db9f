"""The ground station's parameter, mission and fence clients against MAVSDK acting as the vehicle.

Every other loopback test talks to peers written in this project (``gcsmav_fakes``, the
simulator). Here the vehicle side is MAVSDK, a second and independent MAVLink
implementation (C++; the ``mavsdk`` wheel, 4.x, is its native binding and runs the library
in this process through ctypes, so there is no ``mavsdk_server`` process to manage): a
component of type AUTOPILOT with the ParamServer plugin (serves parameters) and the
MissionRawServer plugin (takes mission and fence uploads, answers downloads).

What MAVSDK sends, as seen on the wire (mavsdk 4.1.0):

* HEARTBEAT: by default ``type`` MAV_TYPE_GENERIC and ``autopilot`` MAV_AUTOPILOT_GENERIC.
  The hub takes MAV_TYPE_GENERIC for a non-vehicle (``gcs.mavlink.vehicles``), so the
  vehicle here is configured as MAV_TYPE_FIXED_WING (``mavsdk_configuration_set_mav_type``
  of the C API, which the Python wrapper does not expose); ``autopilot`` stays GENERIC.
* Integer parameters: their four bytes in the float field (the "bytewise" encoding of the
  parameter protocol and PX4), though neither the HEARTBEAT (GENERIC) nor AUTOPILOT_VERSION
  (capabilities = MAVLINK2 only) says so. The hub takes every autopilot but ArduPilot as
  bytewise (``gcs.mavlink.param_values.bytewise_for``). Before it did (PX4 only), a fetch
  rejected MAVSDK's integers and a set of an integer was confirmed while MAVSDK stored
  another number (3 arrived as 1077936128): the two integer tests below caught that.
"""

from __future__ import annotations

import ctypes
import threading
import time
from contextlib import contextmanager

import mavsdk
import numpy as np
from mavsdk import ComponentType, Configuration, Mavsdk
from mavsdk.cmavsdk_loader import _cmavsdk_lib
from mavsdk.plugins.mission_raw_server.mission_raw_server import MissionRawServer, MissionRawServerResult
from mavsdk.plugins.param_server.param_server import ParamServer

from gcs.live.fence_setup import set_up_fence
from gcs.mavlink import MavlinkHub, ParamTimeouts
from gcs.missions.fence import FENCE_EXCLUSION, FENCE_INCLUSION, MISSION_TYPE_FENCE, build_fence, fence_differs
from planner.fence import obstacle_blocks, plan_fence
from planner.frames import GridGeometry
from planner.geodesy import LocalFrame
from planner.grid import OccupancyGrid

from gcsmav_fakes import m
from gcsmav_helpers import ORIGIN, free_port_base, mission, wait_until, wire_keys

SYSID = 7
FRAME = LocalFrame(ORIGIN["lat"], ORIGIN["lon"], 0.0)
FAST = ParamTimeouts(list_s=0.3, quiet_s=0.1, read_s=0.2, batch=4, max_retries=2, list_retries=1)

FLOATS = {"NAV_ACC_RAD": 10.0, "NAV_LOITER_RAD": 80.0, "FW_AIRSPD_TRIM": 15.5, "RTL_RETURN_ALT": 60.0}
INTS = {"MAV_SYS_ID": SYSID, "NAV_DLL_ACT": 2, "SYS_AUTOSTART": 2100}

_set_mav_type = _cmavsdk_lib.mavsdk_configuration_set_mav_type
_set_mav_type.argtypes = [ctypes.c_void_p, ctypes.c_uint8]
_set_mav_type.restype = None


class MavsdkVehicle:
    """MAVSDK as an autopilot (system ``SYSID``, component 1) sending to the hub's port.

    ``plans`` collects what MissionRawServer reports for each upload: (result, items).
    """

    def __init__(self, port: int, *, floats=None, ints=None, mav_type: int | None = m.MAV_TYPE_FIXED_WING) -> None:
        cfg = Configuration.create_with_component_type(ComponentType.AUTOPILOT)
        cfg.system_id = SYSID
        if mav_type is not None:
            _set_mav_type(cfg._handle, mav_type)
        self.mavsdk = Mavsdk(cfg)
        self._lock = threading.Lock()
        self._plans: list = []
        try:
            component = self.mavsdk.server_component()
            self.params = ParamServer(component)
            for name, value in (floats or {}).items():
                self.params.provide_param_float(name, float(value))
            for name, value in (ints or {}).items():
                self.params.provide_param_int(name, int(value))
            self.missions = MissionRawServer(component)
            self.missions.subscribe_incoming_mission(self._incoming)
            result = self.mavsdk.add_any_connection(f"udpout://127.0.0.1:{port}")
            assert result == mavsdk.ConnectionResult.SUCCESS, result
        except BaseException:
            self.close()
            raise

    def _incoming(self, result, plan, _user_data) -> None:
        with self._lock:
            self._plans.append((result, list(plan.mission_items)))

    @property
    def plans(self) -> list:
        with self._lock:
            return list(self._plans)

    def close(self) -> None:
        self.mavsdk.destroy()      # idempotent; stops MAVSDK's threads and closes its socket


@contextmanager
def _peer(*, floats=FLOATS, ints=None, mav_type=m.MAV_TYPE_FIXED_WING, timeouts=FAST, discover=True):
    port = free_port_base(1)
    hub = MavlinkHub([f"udpin:127.0.0.1:{port}"], param_timeouts=timeouts)
    vehicle = None
    try:
        hub.start()
        vehicle = MavsdkVehicle(port, floats=floats, ints=ints, mav_type=mav_type)
        if discover:
            assert SYSID in hub.wait_for_vehicles([SYSID], timeout_s=5.0)
        yield hub, vehicle
    finally:
        hub.close()
        if vehicle is not None:
            vehicle.close()


def _grid():
    b = np.zeros((6, 8), dtype=bool)
    b[1:3, 2:5] = True
    b[4, 6] = True
    return OccupancyGrid(GridGeometry(0.0, 0.0, 50.0, *b.shape), b)


def _wait_plan(vehicle, n: int):
    assert wait_until(lambda: len(vehicle.plans) >= n, timeout_s=3.0), "MissionRawServer reported no upload"
    return vehicle.plans[n - 1]


def test_mavsdk_default_heartbeat_is_not_taken_for_a_vehicle():
    # MAV_TYPE_GENERIC is in NON_VEHICLE_TYPES: MAVSDK's default autopilot stays unseen.
    with _peer(mav_type=None, discover=False) as (hub, _):
        assert wait_until(lambda: hub.link_stats()[hub.urls[0]].rx_messages >= 2, timeout_s=3.0)
        assert hub.wait_for_vehicles([SYSID], timeout_s=1.2) == {}


def test_mavsdk_autopilot_is_discovered_with_what_its_heartbeat_says():
    with _peer() as (hub, _):
        v = hub.vehicle(SYSID)
        assert v.compid == 1 and v.mav_type == m.MAV_TYPE_FIXED_WING and v.mavlink_version == 2
        assert v.autopilot == m.MAV_AUTOPILOT_GENERIC      # not PX4: the hub decodes integers as C casts


def test_float_parameters_are_fetched_read_and_set_on_mavsdk():
    with _peer() as (hub, vehicle):
        r = hub.fetch_parameters(SYSID).result(timeout=10.0)
        assert r.ok and r.result == "OK" and r.count == len(FLOATS) and r.missing == () and r.rejected == ()
        assert r.as_floats() == FLOATS
        assert {p.param_type for p in r.values.values()} == {m.MAV_PARAM_TYPE_REAL32}
        assert sorted(p.index for p in r.values.values()) == list(range(len(FLOATS)))
        assert {n: p.value for n, p in hub.parameters(SYSID).items()} == FLOATS

        read = hub.read_parameter(SYSID, "NAV_LOITER_RAD").result(timeout=5.0)
        assert read.ok and read.result == "READ" and read.value.value == 80.0
        assert read.value.param_type == m.MAV_PARAM_TYPE_REAL32

        s = hub.set_parameter(SYSID, "NAV_ACC_RAD", 12.25).result(timeout=5.0)
        assert s.ok and s.result == "ACCEPTED" and s.value.value == 12.25 and s.retries == 0
        assert vehicle.params.retrieve_param_float("NAV_ACC_RAD") == 12.25
        assert hub.parameters(SYSID)["NAV_ACC_RAD"].value == 12.25
        again = hub.read_parameter(SYSID, "NAV_ACC_RAD").result(timeout=5.0)
        assert again.ok and again.value.value == 12.25
        # A name MAVSDK does not have: no echo, the set times out after its retries.
        none = hub.set_parameter(SYSID, "NO_SUCH_PARAM", 1.0, param_type=m.MAV_PARAM_TYPE_REAL32).result(timeout=5.0)
        assert not none.ok and none.result == "TIMEOUT"


def test_integer_parameters_are_fetched_from_mavsdk():
    with _peer(floats={"NAV_ACC_RAD": 10.0}, ints=INTS) as (hub, _):
        r = hub.fetch_parameters(SYSID).result(timeout=10.0)
        assert r.ok, (r.result, sorted(set(r.rejected)))
        assert r.as_floats() == {"NAV_ACC_RAD": 10.0, **{k: float(v) for k, v in INTS.items()}}


def test_an_integer_set_reaches_mavsdk_as_that_integer():
    with _peer(floats={}, ints={"NAV_DLL_ACT": 2}) as (hub, vehicle):
        r = hub.set_parameter(SYSID, "NAV_DLL_ACT", 3, param_type=m.MAV_PARAM_TYPE_INT32).result(timeout=5.0)
        assert r.ok and r.result == "ACCEPTED" and r.value.value == 3.0
        assert vehicle.params.retrieve_param_int("NAV_DLL_ACT") == 3        # not 1077936128, the C cast's bytes


def test_a_mission_is_uploaded_to_mavsdk_and_downloaded_back():
    items = mission(FRAME, (0.0, 0.0), [(500.0, 0.0), (500.0, 500.0), (1000.0, 800.0)], alt=100.0)
    with _peer(floats={}) as (hub, vehicle):
        r = hub.upload_mission(SYSID, items).result(timeout=10.0)
        assert r.ok and r.result == "MAV_MISSION_ACCEPTED" and r.count == len(items)
        result, got = _wait_plan(vehicle, 1)
        assert result == MissionRawServerResult.SUCCESS and len(got) == len(items)
        assert [g.seq for g in got] == list(range(len(items)))
        assert [g.command for g in got] == [i.command for i in items]
        assert [g.command for g in got] == [m.MAV_CMD_NAV_WAYPOINT] * 3 + [m.MAV_CMD_NAV_LOITER_UNLIM]
        assert [(g.x, g.y) for g in got] == [(i.lat_e7, i.lon_e7) for i in items]
        assert [g.z for g in got] == [i.alt for i in items]
        assert [g.param2 for g in got[1:-1]] == [i.param2 for i in items[1:-1]]
        assert [g.current for g in got] == [1, 0, 0, 0] and {g.mission_type for g in got} == {0}
        # Home keeps its frame; the others travel as the _INT frame of theirs.
        assert got[0].frame == m.MAV_FRAME_GLOBAL
        assert {g.frame for g in got[1:]} == {m.MAV_FRAME_GLOBAL_RELATIVE_ALT_INT}

        back = hub.download_mission(SYSID).result(timeout=10.0)
        assert wire_keys(back) == wire_keys(items)


def test_a_fence_is_uploaded_to_mavsdk_beside_the_mission():
    grid = _grid()
    n = len(obstacle_blocks(grid))
    fence = build_fence(FRAME, plan_fence(grid))
    items = mission(FRAME, (0.0, 0.0), [(100.0, 100.0), (300.0, 200.0)], alt=80.0)
    assert n == 2 and len(fence) == 4 + 4 * n
    with _peer(floats={}) as (hub, vehicle):
        assert hub.upload_mission(SYSID, items).result(timeout=10.0).ok
        r = hub.upload_mission(SYSID, fence, mission_type=MISSION_TYPE_FENCE).result(timeout=10.0)
        assert r.ok and r.result == "MAV_MISSION_ACCEPTED" and r.count == len(fence)
        result, got = _wait_plan(vehicle, 2)
        assert result == MissionRawServerResult.SUCCESS and len(got) == len(fence)
        assert {g.mission_type for g in got} == {MISSION_TYPE_FENCE}
        assert [g.command for g in got] == [FENCE_INCLUSION] * 4 + [FENCE_EXCLUSION] * (4 * n)
        assert {g.param1 for g in got} == {4.0}                  # vertices per polygon
        assert [(g.x, g.y) for g in got] == [(i.lat_e7, i.lon_e7) for i in fence]
        # Vertex 0 keeps MAV_FRAME_GLOBAL as a home would, the others go as GLOBAL_INT: in
        # MISSION_ITEM_INT both mean WGS84 in degE7.
        assert {g.frame for g in got} <= {m.MAV_FRAME_GLOBAL, m.MAV_FRAME_GLOBAL_INT}

        # MAVSDK keeps the two apart: each comes back as sent.
        assert fence_differs(fence, hub.download_mission(SYSID, mission_type=MISSION_TYPE_FENCE).result(10.0)) is None
        assert wire_keys(hub.download_mission(SYSID).result(timeout=10.0)) == wire_keys(items)


def test_set_up_fence_uploads_and_checks_on_mavsdk_but_does_not_enable_it():
    grid = _grid()
    with _peer(floats={}) as (hub, vehicle):
        t0 = time.monotonic()
        out = set_up_fence(hub, SYSID, FRAME, grid, timeout_s=10.0)
        assert time.monotonic() - t0 < 10.0
        n = len(obstacle_blocks(grid))
        assert out.result == "UPLOADED" and out.kept == n and out.left_out == 0 and out.uploads == 1
        assert "not an ArduPilot vehicle" in out.detail
        _, got = _wait_plan(vehicle, 1)
        assert len(got) == out.vertices == 4 + 4 * n
