"""TCP links reconnect with back-off while the rest of the hub works; serial links over a
pseudo-terminal pair with a fake vehicle on the other end; link URL forms."""

from __future__ import annotations

import logging
import os
import select
import socket
import threading
import time

import pytest

from gcs.mavlink import LinkLost, LinkRestored, MavlinkHub
from gcs.mavlink.links import parse_url
from gcs.mavlink.wire import to_wire
from gcs.missions import MissionItem, build_mission
from planner.geodesy import LocalFrame

from gcsmav_fakes import FakeVehicle, m
from gcsmav_helpers import free_port_base, wait_until


FRAME = LocalFrame(33.2140, -87.5440, 0.0)


def _items(n: int) -> list[MissionItem]:
    pts = [[100.0 + 200.0 * k, 400.0 + 50.0 * (k % 2)] for k in range(n)]
    return build_mission(FRAME, pts, alt_m=100.0, acceptance_radius_m=50.0)


def test_url_forms():
    assert parse_url("serial:/dev/ttyUSB0:921600") == ("serial", "/dev/ttyUSB0", 921600)
    assert parse_url("serial:/dev/ttyACM0") == ("serial", "/dev/ttyACM0", 57600)
    assert parse_url("/dev/ttyUSB1") == ("serial", "/dev/ttyUSB1", 57600)
    assert parse_url("/dev/ttyUSB1,115200") == ("serial", "/dev/ttyUSB1", 115200)
    assert parse_url("COM3,57600") == ("serial", "COM3", 57600)
    assert parse_url("tcp:127.0.0.1:5760") == ("tcp", "127.0.0.1", 5760)
    for bad in ("serial:", "/dev/ttyUSB0,fast", "serial:/dev/x:10", "bogus:1:2"):
        with pytest.raises(ValueError):
            parse_url(bad)


class TcpVehicle:
    """A vehicle serving MAVLink on TCP (as ArduPilot SITL's 5760); start/stop at will."""

    def __init__(self, port: int, sysid: int = 12) -> None:
        self.port, self.sysid = port, sysid
        self.commands = 0
        self._stop = threading.Event()
        self.srv = None
        self.thread = None

    def start(self) -> "TcpVehicle":
        self.srv = socket.socket(socket.AF_INET, socket.SOCK_STREAM)
        self.srv.setsockopt(socket.SOL_SOCKET, socket.SO_REUSEADDR, 1)
        self.srv.bind(("127.0.0.1", self.port))
        self.srv.listen(1)
        self.srv.settimeout(0.1)
        self._stop.clear()
        self.thread = threading.Thread(target=self._serve, daemon=True)
        self.thread.start()
        return self

    def stop(self) -> None:
        self._stop.set()
        self.thread.join(timeout=5.0)
        self.srv.close()
        assert not self.thread.is_alive()

    def _serve(self) -> None:
        enc = m.MAVLink(None, self.sysid, 1)
        dec = m.MAVLink(None)
        dec.robust_parsing = True
        t_end = time.monotonic() + 60.0
        conn = None
        while conn is None and not self._stop.is_set() and time.monotonic() < t_end:
            try:
                conn, _ = self.srv.accept()
            except socket.timeout:
                continue
        if conn is None:
            return
        conn.settimeout(0.05)
        next_hb = 0.0
        try:
            while not self._stop.is_set() and time.monotonic() < t_end:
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
                    if msg.get_type() == "COMMAND_LONG":
                        self.commands += 1
                        conn.sendall(m.MAVLink_command_ack_message(msg.command, 0, 0, 0, 255, 190).pack(enc))
        finally:
            conn.close()


def test_tcp_link_reconnects_with_back_off_while_the_hub_keeps_working(caplog):
    caplog.set_level(logging.INFO, logger="gcs.mavlink")
    probe = socket.socket(socket.AF_INET, socket.SOCK_STREAM)
    probe.bind(("127.0.0.1", 0))
    tport = probe.getsockname()[1]
    probe.close()
    uport = free_port_base(1)
    url = f"tcp:127.0.0.1:{tport}"
    tcpv = TcpVehicle(tport).start()
    with FakeVehicle(uport, sysid=7) as fake, \
            MavlinkHub([url, f"udpin:127.0.0.1:{uport}"], link_timeout_s=1.0) as hub:
        try:
            assert sorted(hub.wait_for_vehicles([7, 12], timeout_s=5.0)) == [7, 12]
            assert hub.arm(12).result(timeout=5.0).ok
            # The vehicle goes away: connection closed, then every attempt refused.
            tcpv.stop()
            t_down = time.monotonic()
            assert wait_until(lambda: not hub.link_stats()[url].open, timeout_s=3.0)
            # The other link works meanwhile: a whole mission upload.
            r = hub.upload_mission(7, _items(5)).result(timeout=10.0)
            assert r.ok and len(fake.stored) == 5
            assert not hub.arm(12).result(timeout=10.0).ok  # dropped while down: times out
            assert wait_until(lambda: any(isinstance(e, LinkLost) and e.sysid == 12 for e in hub.events()),
                              timeout_s=3.0)
            # Back-off 0.5, 1, 2, 4 s: over ~6 s at most 4 attempts, at least 2.
            time.sleep(max(0.0, 6.0 - (time.monotonic() - t_down)))
            fails = hub.link_stats()[url].connect_failures
            assert 2 <= fails <= 4, fails
            delays = [r.getMessage() for r in caplog.records if "reconnecting in" in r.getMessage()]
            assert delays[0].endswith("reconnecting in 0.5 s") and delays[1].endswith("reconnecting in 1.0 s")
            assert any("connection closed by the peer" in d for d in delays)
            assert any("Connection refused" in d for d in delays)
            # It comes back: the next attempt connects, the vehicle is restored.
            tcpv.start()
            assert wait_until(lambda: hub.link_stats()[url].open, timeout_s=12.0)
            assert wait_until(lambda: any(isinstance(e, LinkRestored) and e.sysid == 12 for e in hub.events()),
                              timeout_s=3.0)
            c = hub.arm(12).result(timeout=5.0)
            assert c.ok, c
            st = hub.link_stats()[url]
            assert st.reconnects == 1 and hub.errors == 0 and hub.running
        finally:
            tcpv.stop()


class PtyVehicle(FakeVehicle):
    """The fake vehicle on the master side of a pseudo-terminal (a serial cable)."""

    def __init__(self, master_fd: int, **kw) -> None:
        super().__init__(0, **kw)
        self.sock.close()
        self.fd = master_fd

    def send(self, msg) -> None:
        buf = msg.pack(self.mav)
        self.mav.seq = (self.mav.seq + 1) % 256
        try:
            os.write(self.fd, buf)
        except OSError:
            pass

    def stop(self) -> None:
        self._stop.set()
        self.thread.join(timeout=5.0)
        assert not self.thread.is_alive()

    def _loop(self) -> None:
        next_hb = 0.0
        deadline = time.monotonic() + 60.0
        while not self._stop.is_set() and time.monotonic() < deadline:
            now = time.monotonic()
            if self.heartbeats and now >= next_hb:
                next_hb = now + self.hb_period_s
                self.heartbeat()
            r, _, _ = select.select([self.fd], [], [], 0.01)
            if not r:
                continue
            try:
                data = os.read(self.fd, 4096)
            except OSError:
                continue
            for msg in self.parser.parse_buffer(data) or []:
                if msg.get_type() == "BAD_DATA":
                    continue
                with self._lock:
                    self.received.append((time.monotonic(), msg))
                self.handle(msg)


@pytest.mark.parametrize("form", ["serial:{dev}:115200", "{dev},115200"])
def test_serial_link_over_a_pseudo_terminal(form, caplog):
    master, slave = os.openpty()
    dev = os.ttyname(slave)
    url = form.format(dev=dev)
    fake = PtyVehicle(master, sysid=21)
    try:
        with fake, MavlinkHub([url]) as hub:
            assert 21 in hub.wait_for_vehicles([21], timeout_s=5.0)
            assert hub.vehicle(21).link == url
            r = hub.upload_mission(21, _items(8), verify=True).result(timeout=15.0)
            assert r.ok and r.verified and [x.seq for x in fake.stored] == list(range(8))
            assert [(x.x, x.y) for x in fake.stored] == [(w.x, w.y) for w in map(to_wire, _items(8))]
            assert hub.arm(21).result(timeout=5.0).ok
            st = hub.link_stats()[url]
            assert st.rx_bad == 0 and st.tx_packets > 8 and st.open
            # A second program cannot open the same device (exclusive), and says which.
            with pytest.raises(OSError, match=dev):
                MavlinkHub([f"serial:{dev}:57600"]).start()
            assert hub.running and hub.errors == 0
    finally:
        os.close(master)
        os.close(slave)
