"""Protocol pieces without sockets: wire conversion and the upload state machine."""

from __future__ import annotations

import math
import socket
import threading
import time

import pytest

from gcs.mavlink import MavlinkHub, MissionTimeouts, to_wire
from gcs.mavlink._pymavlink import mavlink as m
from gcs.mavlink.mission_client import UploadMission, UploadStep
from gcs.mavlink.wire import from_wire, item_message, items_match
from gcs.missions import MissionItem, build_mission
from planner.geodesy import LocalFrame

from gcsmav_fakes import FakeVehicle
from gcsmav_helpers import free_port_base, wait_until

FRAME = LocalFrame(33.214, -87.544, 0.0)


def _items(n=4):
    return build_mission(FRAME, [[100.0 + 300.0 * k, 200.0 + 10.0 * k] for k in range(n)], alt_m=80.0,
                         acceptance_radius_m=35.0)


class _IO:
    """A VehicleIO that records what a step sends."""

    sysid, compid, autopilot = 3, 1, m.MAV_AUTOPILOT_ARDUPILOTMEGA

    def __init__(self):
        self.sent = []

    def send(self, msg):
        self.sent.append(msg)


def _vehicle(msg_type, **fields):
    cls = {"req": m.MAVLink_mission_request_int_message, "ack": m.MAVLink_mission_ack_message}[msg_type]
    if msg_type == "req":
        return cls(255, 190, fields["seq"], fields.get("mission_type", 0))
    return cls(255, 190, fields["code"], fields.get("mission_type", 0))


def test_wire_frames_units_and_round_trip():
    items = _items(4)
    w = [to_wire(i) for i in items]
    assert [x.frame for x in w] == [m.MAV_FRAME_GLOBAL] + [m.MAV_FRAME_GLOBAL_RELATIVE_ALT_INT] * 3
    assert [x.command for x in w] == [16, 16, 16, 17]
    assert w[1].param2 == 35.0 and w[3].param3 == 35.0 and w[1].z == 80.0
    assert (w[2].x, w[2].y) == (items[2].lat_e7, items[2].lon_e7)
    # through a packed and parsed message and back to MissionItem (frame 3 again)
    enc = m.MAVLink(None, 1, 1)
    dec = m.MAVLink(None)
    for it, x in zip(items, w):
        msg = dec.parse_buffer(item_message(x, 1, 1, 0).pack(enc))[0]
        w2, it2 = from_wire(msg)
        assert w2.key() == x.key()
        assert it2.frame == it.frame and it2.command == it.command
        assert it2.lat == pytest.approx(it.lat, abs=1e-7) and it2.alt == pytest.approx(it.alt)
    assert items_match(w, w, skip_home=False) is None
    moved = [w[0], w[1], to_wire(MissionItem(2, 3, 16, 0, 35, 0, 0, items[2].lat + 1e-6, items[2].lon, 80.0)), w[3]]
    assert "item 2 differs" in items_match(w, moved, skip_home=True)
    assert "3 items" in items_match(w, w[:3], skip_home=True)
    # home differing only: ignored for ArduPilot (it writes its own home)
    home = to_wire(MissionItem(0, 0, 16, 0, 0, 0, 0, 10.0, 10.0, 0.0))
    assert items_match(w, [home] + w[1:], skip_home=True) is None
    assert items_match(w, [home] + w[1:], skip_home=False) is not None
    nan = to_wire(MissionItem(1, 3, 16, math.nan, 0, 0, 0, 1.0, 1.0, 1.0))
    assert nan.key() == to_wire(MissionItem(1, 3, 16, math.nan, 0, 0, 0, 1.0, 1.0, 1.0)).key()


def test_upload_step_ignores_stale_requests_after_a_restart_and_early_accepts():
    t = MissionTimeouts()
    w = [to_wire(i) for i in _items(3)]
    io = _IO()
    s = UploadStep(w, mission_type=0, timeouts=t)
    s.start(io, 0.0)
    # the answer to MISSION_COUNT is immediate on the vehicle: waited for one item timeout first
    assert io.sent[-1].get_type() == "MISSION_COUNT" and io.sent[-1].count == 3 and s.deadline == t.item_s
    s.on_message(io, _vehicle("req", seq=0), 0.1)
    assert io.sent[-1].get_type() == "MISSION_ITEM_INT" and io.sent[-1].seq == 0
    s.on_message(io, _vehicle("ack", code=m.MAV_MISSION_ACCEPTED), 0.15)  # stale: items 1, 2 not sent
    assert not s.finished
    s.on_message(io, _vehicle("req", seq=1, mission_type=2), 0.2)  # another mission type: ignored
    assert len(io.sent) == 2
    # the vehicle goes quiet: after stall_factor * transfer_s, MISSION_COUNT again after the back-off
    s.on_timer(io, 0.1 + t.transfer_s * t.stall_factor)
    assert s.phase == "backoff" and s.retries == 1 and len(io.sent) == 2
    s.on_timer(io, s.deadline)
    assert io.sent[-1].get_type() == "MISSION_COUNT"
    n = len(io.sent)
    s.on_message(io, _vehicle("req", seq=1), s.deadline - 1.0)  # crossed the new COUNT: stale
    assert len(io.sent) == n
    for k, seq in enumerate((0, 1, 2)):
        s.on_message(io, _vehicle("req", seq=seq), 10.0 + k)
    assert [x.seq for x in io.sent[n:]] == [0, 1, 2]
    s.on_message(io, _vehicle("ack", code=m.MAV_MISSION_ACCEPTED), 13.0)
    assert s.finished and s.ok and s.result == "MAV_MISSION_ACCEPTED"


def test_upload_with_lost_final_ack_is_settled_by_the_verify_download():
    t = MissionTimeouts(download_window=1)
    items = _items(2)
    io = _IO()
    tx = UploadMission(3, items, verify=True, timeouts=t)
    tx.start(io, 0.0)
    tx.on_message(io, _vehicle("req", seq=0), 0.01)
    tx.on_message(io, _vehicle("req", seq=1), 0.02)
    # the final ACK never comes: after final_ack_s without a new request, the mission is downloaded
    tx.on_timer(io, 0.02 + t.final_ack_s - 0.01)
    assert io.sent[-1].get_type() == "MISSION_ITEM_INT"
    tx.on_timer(io, 0.02 + t.final_ack_s)
    assert io.sent[-1].get_type() == "MISSION_REQUEST_LIST"
    tx.on_message(io, m.MAVLink_mission_count_message(255, 190, 2, 0), 7.0)
    for seq in (0, 1):
        assert io.sent[-1].get_type() == "MISSION_REQUEST_INT" and io.sent[-1].seq == seq
        tx.on_message(io, item_message(to_wire(items[seq]), 255, 190, 0), 7.1 + seq)
    r = tx.future.result(timeout=0)
    assert r.ok and r.verified is True and r.result == "NO_FINAL_ACK"
    assert io.sent[-1].get_type() == "MISSION_ACK"


def test_udpout_and_tcp_links():
    """udpout: the GCS sends to a vehicle that listens; tcp: a vehicle that serves TCP."""
    port = free_port_base(1)
    with FakeVehicle(port, sysid=11, listen=True) as fake, MavlinkHub([f"udpout:127.0.0.1:{port}"]) as hub:
        assert 11 in hub.wait_for_vehicles([11], timeout_s=3.0)  # after our first heartbeat reached it
        assert hub.upload_mission(11, _items(3)).result(timeout=5.0).ok and len(fake.stored) == 3
        assert hub.vehicle(11).link == f"udpout:127.0.0.1:{port}"

    srv = socket.socket(socket.AF_INET, socket.SOCK_STREAM)
    srv.bind(("127.0.0.1", 0))
    srv.listen(1)
    tport = srv.getsockname()[1]
    got = []
    stop = threading.Event()

    def serve():
        conn, _ = srv.accept()
        conn.settimeout(0.05)
        enc = m.MAVLink(None, 12, 1)
        dec = m.MAVLink(None)
        dec.robust_parsing = True
        t_end = time.monotonic() + 20.0
        next_hb = 0.0
        try:
            while not stop.is_set() and time.monotonic() < t_end:
                if time.monotonic() >= next_hb:
                    next_hb = time.monotonic() + 0.2
                    conn.sendall(m.MAVLink_heartbeat_message(1, 3, 1, 10, 4, 3).pack(enc))
                try:
                    data = conn.recv(4096)
                except socket.timeout:
                    continue
                if not data:
                    break
                for msg in dec.parse_buffer(data) or []:
                    got.append(msg.get_type())
                    if msg.get_type() == "COMMAND_LONG":
                        conn.sendall(m.MAVLink_command_ack_message(msg.command, 0, 0, 0, 255, 190).pack(enc))
        finally:
            conn.close()

    closed = socket.socket(socket.AF_INET, socket.SOCK_STREAM)
    closed.bind(("127.0.0.1", 0))
    refused_port = closed.getsockname()[1]
    closed.close()
    with pytest.raises(OSError, match=f"tcp:127.0.0.1:{refused_port}"):
        MavlinkHub([f"tcp:127.0.0.1:{refused_port}"]).start()

    th = threading.Thread(target=serve, daemon=True)
    th.start()
    try:
        with MavlinkHub([f"tcp:127.0.0.1:{tport}"]) as hub:
            assert 12 in hub.wait_for_vehicles([12], timeout_s=3.0)
            assert hub.arm(12).result(timeout=5.0).ok
            assert wait_until(lambda: "HEARTBEAT" in got, timeout_s=2.0)
    finally:
        stop.set()
        th.join(timeout=5.0)
        srv.close()
    assert not th.is_alive()
