"""A scriptable fake vehicle: a raw pymavlink endpoint on loopback driven by the tests."""

from __future__ import annotations

import select
import socket
import threading
import time

import gcs.mavlink  # noqa: F401  (MAVLINK20 first)
from pymavlink.dialects.v10 import ardupilotmega as mav10
from pymavlink.dialects.v20 import ardupilotmega as mav20

m = mav20


class FakeVehicle:
    """A vehicle that sends HEARTBEATs to the hub's port and answers per its script.

    Parameters
    ----------
    port : int
        The hub's ``udpin`` port on 127.0.0.1.
    sysid, compid : int
    version : int
        1: encodes MAVLink 1 only (and cannot read the hub's MAVLink 2 replies).
    count_replies : list of str
        Answer to the k-th MISSION_COUNT: ``"deny"``, ``"no_space"``, ``"silent"``,
        ``"serve"``; ``"serve"`` once the list is used up.
    order : list of int, optional
        Item request order of a served upload (repeats allowed); default 0..n-1.
    item_acks : dict seq -> MAV_MISSION_RESULT
        Answer that item with this ACK and end the upload.
    legacy_requests : bool
        Request items with MISSION_REQUEST instead of MISSION_REQUEST_INT.
    foreign_ack : bool
        Right after MISSION_COUNT, send a MISSION_ACK(ACCEPTED) addressed to GCS 254.
    drop_requests : set of int, or dict seq -> times
        Download: ignore the first MISSION_REQUEST_INT (or that many) for these seqs.
    command_script : dict command -> list of (result or None)
        Answers to successive COMMAND_LONGs of that command (None: no answer); ACCEPTED after.
    mav_type, autopilot : int
        HEARTBEAT fields.
    signing_key : bytes, optional
        Sign everything sent with pymavlink's own signing (not ``mavsign``, so a signed hub
        is checked against a second implementation), link id ``link_id``, timestamps from
        the wall clock. What it receives is decoded without checking.
    """

    def __init__(self, port: int, *, sysid: int = 7, compid: int = 1, version: int = 2, hb_period_s: float = 0.2,
                 count_replies=(), order=None, item_acks=None, legacy_requests: bool = False,
                 foreign_ack: bool = False, drop_requests=(), command_script=None,
                 mav_type: int = m.MAV_TYPE_FIXED_WING, autopilot: int = m.MAV_AUTOPILOT_ARDUPILOTMEGA,
                 listen: bool = False, signing_key: bytes | None = None, link_id: int = 0) -> None:
        # listen: bind ``port`` ourselves and answer whoever writes to it (a udpout GCS).
        self.listen = listen
        self.dest = None if listen else ("127.0.0.1", port)
        self.sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        self.sock.bind(("127.0.0.1", port if listen else 0))
        self.sock.setblocking(False)
        mod = mav10 if version == 1 else mav20
        self.mod = mod
        self.mav = mod.MAVLink(None, srcSystem=sysid, srcComponent=compid)
        if signing_key is not None:
            self.mav.signing.secret_key = signing_key
            self.mav.signing.sign_outgoing = True
            self.mav.signing.link_id = link_id
            # 10 us ticks since 2015-01-01 UTC; pymavlink adds one per packet
            self.mav.signing.timestamp = int((time.time() - 1420070400) * 100_000)
        self.parser = mav20.MAVLink(None)
        self.parser.robust_parsing = True
        self.sysid, self.compid, self.version = sysid, compid, version
        self.hb_period_s = hb_period_s
        self.count_replies = list(count_replies)
        self.order = None if order is None else list(order)
        self.item_acks = dict(item_acks or {})
        self.legacy_requests = legacy_requests
        self.foreign_ack = foreign_ack
        self.drop_requests = dict(drop_requests) if isinstance(drop_requests, dict) else \
            {k: 1 for k in drop_requests}
        self.command_script = {k: list(v) for k, v in (command_script or {}).items()}
        self.mav_type, self.autopilot = mav_type, autopilot
        self.received: list[tuple[float, object]] = []
        self.stored: list = []          # the mission a served upload stored (MISSION_ITEM_INT messages)
        self.served_items: list = []    # every item received, in arrival order
        self._upload = None
        self._lock = threading.Lock()
        self._tx_lock = threading.Lock()  # the loop thread and the test both send
        self.sent = 0  # packets packed and sent (or attempted)
        self._stop = threading.Event()
        self.heartbeats = True
        self.thread = threading.Thread(target=self._loop, daemon=True)

    # -- life cycle ----------------------------------------------------------------------
    def __enter__(self) -> "FakeVehicle":
        self.thread.start()
        return self

    def stop(self) -> None:
        self._stop.set()
        self.thread.join(timeout=5.0)
        self.sock.close()
        assert not self.thread.is_alive()

    def __exit__(self, *exc) -> None:
        self.stop()

    # -- I/O -----------------------------------------------------------------------------
    def send(self, msg) -> bytes:
        """Pack and send ``msg``; returns the bytes sent (to replay them)."""
        # Packed and sent under one lock: sent out of order, signed packets would arrive
        # with an older timestamp than the one before and be refused as replays.
        with self._tx_lock:
            buf = bytes(msg.pack(self.mav))
            self.mav.seq = (self.mav.seq + 1) % 256
            self.sent += 1
            if self.dest is None:
                return buf
            try:
                self.sock.sendto(buf, self.dest)
            except OSError:
                pass
        return buf

    def send_raw(self, data: bytes) -> None:
        self.sock.sendto(data, self.dest)

    def heartbeat(self) -> None:
        self.send(self.mod.MAVLink_heartbeat_message(self.mav_type, self.autopilot,
                                                     m.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED, 10, m.MAV_STATE_ACTIVE, 3))

    def of_type(self, *types: str) -> list[tuple[float, object]]:
        with self._lock:
            return [(t, x) for t, x in self.received if x.get_type() in types]

    def _loop(self) -> None:
        next_hb = 0.0
        deadline = time.monotonic() + 120.0  # bounded even if a test forgets to stop it
        while not self._stop.is_set() and time.monotonic() < deadline:
            now = time.monotonic()
            if self.heartbeats and now >= next_hb:
                next_hb = now + self.hb_period_s
                self.heartbeat()
            r, _, _ = select.select([self.sock], [], [], 0.01)
            if not r:
                continue
            while True:
                try:
                    data, addr = self.sock.recvfrom(65535)
                except (BlockingIOError, OSError):
                    break
                if self.listen:
                    self.dest = addr
                for msg in self.parser.parse_buffer(data) or []:
                    if msg.get_type() == "BAD_DATA":
                        continue
                    with self._lock:
                        self.received.append((time.monotonic(), msg))
                    self.handle(msg)

    # -- behaviour -----------------------------------------------------------------------
    def _ack(self, code: int, mission_type: int = 0, target=(255, 190)) -> None:
        self.send(m.MAVLink_mission_ack_message(target[0], target[1], code, mission_type))

    def _request(self, seq: int) -> None:
        if self.legacy_requests:
            self.send(m.MAVLink_mission_request_message(255, 190, seq, 0))
        else:
            self.send(m.MAVLink_mission_request_int_message(255, 190, seq, 0))

    def handle(self, msg) -> None:
        t = msg.get_type()
        if getattr(msg, "target_system", self.sysid) not in (0, self.sysid):
            return
        if t == "MISSION_COUNT":
            action = self.count_replies.pop(0) if self.count_replies else "serve"
            if action == "deny":
                self._ack(m.MAV_MISSION_DENIED)
            elif action == "no_space":
                self._ack(m.MAV_MISSION_NO_SPACE)
            elif action == "serve":
                if self.foreign_ack:
                    self._ack(m.MAV_MISSION_ACCEPTED, target=(254, 190))
                order = self.order if self.order is not None else list(range(msg.count))
                self._upload = {"n": msg.count, "order": list(order), "items": {}}
                if msg.count == 0:
                    self._ack(m.MAV_MISSION_ACCEPTED)
                    self._upload = None
                    return
                self._request(self._upload["order"].pop(0))
        elif t in ("MISSION_ITEM_INT", "MISSION_ITEM"):
            self.served_items.append(msg)
            up = self._upload
            if up is None:
                self._ack(m.MAV_MISSION_ERROR)
                return
            if msg.seq in self.item_acks:
                self._ack(self.item_acks[msg.seq])
                self._upload = None
                return
            up["items"][msg.seq] = msg
            if up["order"]:
                self._request(up["order"].pop(0))
            else:
                self.stored = [up["items"][k] for k in sorted(up["items"])]
                self._upload = None
                self._ack(m.MAV_MISSION_ACCEPTED)
        elif t == "MISSION_REQUEST_LIST":
            self.send(m.MAVLink_mission_count_message(255, 190, len(self.stored), 0))
        elif t == "MISSION_REQUEST_INT":
            if self.drop_requests.get(msg.seq, 0) > 0:
                self.drop_requests[msg.seq] -= 1
                return
            if not 0 <= msg.seq < len(self.stored):
                self._ack(m.MAV_MISSION_INVALID_SEQUENCE)
                return
            it = self.stored[msg.seq]
            self.send(m.MAVLink_mission_item_int_message(255, 190, it.seq, it.frame, it.command, it.current,
                                                         it.autocontinue, it.param1, it.param2, it.param3,
                                                         it.param4, it.x, it.y, it.z, 0))
        elif t == "COMMAND_LONG":
            script = self.command_script.get(msg.command)
            result = script.pop(0) if script else m.MAV_RESULT_ACCEPTED
            if result is not None:
                self.send(m.MAVLink_command_ack_message(msg.command, result, 0, 0, msg.get_srcSystem(),
                                                        msg.get_srcComponent()))
