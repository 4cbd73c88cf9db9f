"""Test helpers: free loopback ports, a simulator in a thread, a pymavlink GCS peer."""

from __future__ import annotations

import os
import threading
import time

os.environ["MAVLINK20"] = "1"  # before pymavlink.mavutil is first imported

from pymavlink import mavutil, mavwp  # noqa: E402

from lab.ports import free_port_base, udp_port_is_free  # noqa: E402, F401 - re-exported to the tests
from vehicle_sim.runtime import RuntimeOptions, SimRuntime  # noqa: E402
from vehicle_sim.world import World  # noqa: E402

mavlink = mavutil.mavlink


port_is_free = udp_port_is_free


class SimThread:
    """A :class:`SimRuntime` running in a daemon thread; ``stop()`` joins it."""

    def __init__(self, scenario, *, speedup: float = 1.0, duration: float = 1e6, **opts) -> None:
        self.world = World(scenario)
        self.rt = SimRuntime(self.world, RuntimeOptions(speedup=speedup, **opts))
        self._duration = duration
        self.error: BaseException | None = None
        self.thread = threading.Thread(target=self._run, daemon=True)

    def _run(self) -> None:
        try:
            self.rt.run(self._duration, wall_limit_s=120.0)
        except BaseException as exc:  # surfaced by stop()
            self.error = exc

    def __enter__(self):
        self.thread.start()
        return self

    def stop(self) -> None:
        self.rt.stop()
        self.thread.join(timeout=10.0)
        self.rt.close()
        assert not self.thread.is_alive()
        if self.error is not None:
            raise self.error

    def __exit__(self, *exc) -> None:
        self.stop()


def gcs(port: int, *, sysid: int = 255, compid: int = 190):
    """A pymavlink GCS bound to ``127.0.0.1:port`` (udpin)."""
    return mavutil.mavlink_connection(f"udpin:127.0.0.1:{port}", source_system=sysid, source_component=compid,
                                      dialect="ardupilotmega")


def wait_msg(conn, types, *, sysid: int | None = None, timeout: float = 5.0, cond=None):
    """Next message of ``types`` from ``sysid`` (bounded in time), else None."""
    deadline = time.monotonic() + timeout
    types = [types] if isinstance(types, str) else list(types)
    while time.monotonic() < deadline:
        m = conn.recv_match(type=types, blocking=True, timeout=max(0.01, min(0.2, deadline - time.monotonic())))
        if m is None:
            continue
        if sysid is not None and m.get_srcSystem() != sysid:
            continue
        ts = getattr(m, "target_system", None)
        if ts is not None and m.get_type() != "MISSION_ITEM_REACHED" and ts not in (0, conn.source_system):
            continue  # addressed to another GCS on the same vehicle
        if cond is not None and not cond(m):
            continue
        return m
    return None


def wait_vehicle(conn, sysid: int, timeout: float = 5.0):
    hb = wait_msg(conn, "HEARTBEAT", sysid=sysid, timeout=timeout,
                  cond=lambda m: m.type == mavlink.MAV_TYPE_FIXED_WING)
    assert hb is not None, f"no heartbeat from vehicle {sysid}"
    return hb


def upload(conn, sysid: int, loader: mavwp.MAVWPLoader, *, mission_type: int = 0, timeout: float = 10.0,
           skip_first_request: bool = False):
    """Upload ``loader``'s items as a GCS does; returns (final ACK, requested seqs)."""
    conn.mav.mission_count_send(sysid, 1, loader.count(), mission_type)
    requested = []
    skipped = False
    deadline = time.monotonic() + timeout
    while time.monotonic() < deadline:
        m = wait_msg(conn, ["MISSION_REQUEST_INT", "MISSION_REQUEST", "MISSION_ACK"], sysid=sysid,
                     timeout=deadline - time.monotonic())
        if m is None:
            break
        if m.get_type() == "MISSION_ACK":
            return m, requested
        requested.append(m.seq)
        if skip_first_request and not skipped:
            skipped = True  # pretend the item got lost: the vehicle must ask again
            continue
        wp = loader.wp(m.seq)
        conn.mav.mission_item_int_send(sysid, 1, m.seq, wp.frame, wp.command, wp.current, wp.autocontinue,
                                       wp.param1, wp.param2, wp.param3, wp.param4,
                                       int(round(wp.x * 1e7)), int(round(wp.y * 1e7)), wp.z, mission_type)
    return None, requested


def download(conn, sysid: int, *, mission_type: int = 0, timeout: float = 10.0) -> list:
    conn.mav.mission_request_list_send(sysid, 1, mission_type)
    cnt = wait_msg(conn, "MISSION_COUNT", sysid=sysid, timeout=timeout)
    assert cnt is not None, "no MISSION_COUNT"
    items = []
    for seq in range(cnt.count):
        conn.mav.mission_request_int_send(sysid, 1, seq, mission_type)
        it = wait_msg(conn, "MISSION_ITEM_INT", sysid=sysid, timeout=timeout, cond=lambda m, s=seq: m.seq == s)
        assert it is not None, f"no item {seq}"
        items.append(it)
    conn.mav.mission_ack_send(sysid, 1, 0, mission_type)
    return items


def command(conn, sysid: int, cmd: int, *params, timeout: float = 5.0):
    p = list(params) + [0.0] * (7 - len(params))
    conn.mav.command_long_send(sysid, 1, cmd, 0, *p)
    return wait_msg(conn, "COMMAND_ACK", sysid=sysid, timeout=timeout, cond=lambda m: m.command == cmd)


def make_loader(frame, xys, *, sysid: int = 1, alt: float = 100.0, home_xy=(0.0, 0.0), loiter_last: bool = True):
    """A MAVWPLoader: home then NAV_WAYPOINTs at ENU ``xys`` (the last NAV_LOITER_UNLIM)."""
    loader = mavwp.MAVWPLoader(target_system=sysid, target_component=1)
    pts = [home_xy] + list(xys)
    for seq, (x, y) in enumerate(pts):
        lat, lon, _ = frame.enu_to_geodetic(x, y, 0.0)
        cmd = mavlink.MAV_CMD_NAV_WAYPOINT
        if loiter_last and seq == len(pts) - 1 and seq > 0:
            cmd = mavlink.MAV_CMD_NAV_LOITER_UNLIM
        fr = mavlink.MAV_FRAME_GLOBAL if seq == 0 else mavlink.MAV_FRAME_GLOBAL_RELATIVE_ALT_INT
        loader.add(mavlink.MAVLink_mission_item_message(sysid, 1, seq, fr, cmd, 0, 1, 0.0, 0.0, 0.0, 0.0,
                                                        float(lat), float(lon), 0.0 if seq == 0 else alt))
    return loader
