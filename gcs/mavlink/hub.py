"""The ground station's MAVLink hub: links, vehicles, heartbeats, missions, commands.

Threads
    One background I/O thread (``start()``) owns every socket and every protocol state
    machine: it reads all links with a selector, sends the 1 Hz GCS HEARTBEAT, detects
    link loss, and runs the mission and command transactions
    (:mod:`gcs.mavlink.mission_client`, :mod:`gcs.mavlink.commands`) and the parameter
    transactions (:mod:`gcs.mavlink.param_client`) of all vehicles at once. Public methods are thread-safe: they queue a transaction and return a
    ``concurrent.futures.Future``, or read a snapshot under a lock.
Vehicles
    A vehicle is a sysid whose flight controller sends HEARTBEAT (other GCSs, gimbals,
    cameras, companion computers are ignored). Its messages are taken from that
    component only; messages addressed (``target_system``/``target_component``) to
    another system or component are not acted on.
Parameters
    Every ``PARAM_VALUE`` a vehicle sends (in a fetch, an answer to another ground station,
    a change it announces) updates that vehicle's parameter cache (``parameters(sysid)``);
    one that cannot be decoded is counted in ``param_rejects`` and dropped.
Routing
    Replies go to the link and address each sysid was last heard from, so one server port
    shared by many vehicles works (see :mod:`gcs.mavlink.links`).
Faults
    Link lost after ``link_timeout_s`` without HEARTBEAT (QGroundControl's 3.5 s),
    restored on the next one; one sysid heard from two endpoints at once is reported as a
    duplicate; a peer still speaking MAVLink 1 after ``mavlink1_grace_s`` is reported
    (PX4 starts in MAVLink 1 and switches when it hears MAVLink 2, hence the grace).
    Bad packets are counted per link; an exception while handling one message is counted
    and logged, never fatal.
"""

from __future__ import annotations

import collections
import dataclasses
import logging
import math
import queue
import selectors
import socket
import threading
import time
from collections.abc import Iterable
from concurrent.futures import Future
from pathlib import Path

from ._pymavlink import mavlink
from .commands import Command, mode_command, mode_names
from .events import DuplicateSysid, ItemReached, LinkLost, LinkRestored, Mavlink1Peer, StatusText, VehicleDiscovered
from .links import Link, LinkStats, open_link, parse_url
from .mission_client import ClearMission, DownloadMission, SetCurrent, UploadMission
from .param_client import FetchParameters, ParamSetResult, ParamTimeouts, ReadParameter, SetParameter, parse_param_value
from .param_values import ParamValue, ParamValueError, bytewise_for
from .results import CommandResult, CommandTimeouts, MissionTimeouts
from .signing import LinkSigner, SigningConfig, SigningState
from .telemetry_request import RequestTelemetry
from .tlog import TlogRecorder
from .transaction import Transaction
from .vehicles import STATE_MESSAGES, VehicleRecord, VehicleSnapshot, is_autopilot_heartbeat

__all__ = ["MavlinkHub"]

log = logging.getLogger("gcs.mavlink")

#: Transaction lanes of a vehicle: one operation of each kind at a time.
LANES = ("mission", "command", "param")
#: Longest sleep of the I/O loop: bounds the lateness of every timer.
MAX_SLEEP_S = 0.05
TLOG_FLUSH_S = 1.0


class _VehicleIO:
    """What a transaction may do with its vehicle (I/O thread only)."""

    __slots__ = ("_hub", "sysid", "compid", "autopilot")

    def __init__(self, hub: "MavlinkHub", v: VehicleRecord) -> None:
        self._hub = hub
        self.sysid = v.sysid
        self.compid = v.compid
        self.autopilot = v.autopilot

    def send(self, msg) -> None:
        self._hub._send_to(self.sysid, msg)


class MavlinkHub:
    """All MAVLink links of the ground station.

    Parameters
    ----------
    urls : list of str
        Link URLs as pymavlink takes them: ``udpin:127.0.0.1:14550``,
        ``udpout:HOST:PORT``, ``tcp:HOST:PORT``.
    source_system, source_component : int, keyword-only
        The GCS's ids (255 / 190, never component 0 which means broadcast).
    tlog_dir : path, optional
        Write one ``.tlog`` per vehicle there.
    link_timeout_s : float
        Link lost after this long without HEARTBEAT.
    heartbeat_period_s : float
        GCS HEARTBEAT period.
    mission_timeouts : MissionTimeouts
    command_timeouts : CommandTimeouts
    param_timeouts : ParamTimeouts
    mavlink1_grace_s : float
        How long a vehicle may speak MAVLink 1 before it is reported.
    origin : planner.geodesy.LocalFrame, optional
        Mission origin: snapshots then carry ``x_m``/``y_m`` in its ENU frame (pymap3d).
    signing : SigningConfig, optional
        MAVLink 2 signing: everything sent is signed (link ``k`` of ``urls`` has link id
        ``k``), and only packets signed with the key and newer than the last one of their
        stream are accepted; the others are counted per link (``link_stats()``:
        ``rx_unsigned``, ``rx_bad_signature``, ``rx_replayed``). Timestamps are kept in
        ``signing.state_path`` (:mod:`gcs.mavlink.signing`).
    """

    def __init__(self, urls: list[str], *, source_system: int = 255, source_component: int = 190,
                 tlog_dir: Path | None = None, link_timeout_s: float = 3.5, heartbeat_period_s: float = 1.0,
                 mission_timeouts: MissionTimeouts = MissionTimeouts(),
                 command_timeouts: CommandTimeouts = CommandTimeouts(),
                 param_timeouts: ParamTimeouts = ParamTimeouts(), mavlink1_grace_s: float = 2.5,
                 origin=None, signing: SigningConfig | None = None) -> None:
        urls = list(urls)
        if not urls:
            raise ValueError("at least one link URL is needed")
        for u in urls:
            parse_url(u)
        if len(set(urls)) != len(urls):
            raise ValueError("a link URL is given twice")
        if not (1 <= source_system <= 255 and 1 <= source_component <= 255):
            raise ValueError("source_system and source_component must be 1..255 (0 means broadcast)")
        if not (link_timeout_s > 0 and heartbeat_period_s > 0 and mavlink1_grace_s >= 0):
            raise ValueError("link_timeout_s and heartbeat_period_s must be > 0")
        self.urls = urls
        self.source_system = int(source_system)
        self.source_component = int(source_component)
        self.tlog_dir = None if tlog_dir is None else Path(tlog_dir)
        self.link_timeout_s = float(link_timeout_s)
        self.heartbeat_period_s = float(heartbeat_period_s)
        self.mission_timeouts = mission_timeouts
        self.command_timeouts = command_timeouts
        self.param_timeouts = param_timeouts
        self.mavlink1_grace_s = float(mavlink1_grace_s)
        self.origin = origin
        if signing is not None and not isinstance(signing, SigningConfig):
            raise TypeError("signing must be a SigningConfig")
        self.signing = signing
        self._signing_state: SigningState | None = None

        self._lock = threading.Lock()
        self._changed = threading.Condition(self._lock)
        self._vehicles: dict[int, VehicleRecord] = {}
        self._events: collections.deque = collections.deque()
        self._inbox: queue.SimpleQueue = queue.SimpleQueue()
        self._lanes: dict[tuple[int, str], collections.deque[Transaction]] = {}
        self._links: list[Link] = []
        self._fd_of: dict[int, tuple[int, int]] = {}
        self._sel: selectors.BaseSelector | None = None
        self._wake_r: socket.socket | None = None
        self._wake_w: socket.socket | None = None
        self._thread: threading.Thread | None = None
        self._stop = threading.Event()
        self._closed = False
        self._started = False
        self._tlog: TlogRecorder | None = None
        self._other_gcs: set[int] = set()
        self.errors = 0
        self.foreign_messages = 0
        #: PARAM_VALUE messages dropped as undecodable (bad name, type or value).
        self.param_rejects = 0

    # -- life cycle ----------------------------------------------------------------------
    def start(self) -> "MavlinkHub":
        """Open every link and start the I/O thread (raises if a link cannot be opened)."""
        if self._closed:
            raise RuntimeError("the hub was closed; make a new one")
        if self._started:
            return self
        try:
            if self.signing is not None:
                self._signing_state = SigningState(self.signing.state_path)
                self._signing_state.check_writable()
            for k, u in enumerate(self.urls):
                signer = None
                if self._signing_state is not None:
                    signer = LinkSigner(self.signing.key, self._signing_state, channel=u, link_id=k % 256)
                self._links.append(open_link(u, source_system=self.source_system,
                                             source_component=self.source_component, signer=signer))
            self._sel = selectors.DefaultSelector()
            self._wake_r, self._wake_w = socket.socketpair()
            self._wake_r.setblocking(False)
            self._wake_w.setblocking(False)
            self._sel.register(self._wake_r, selectors.EVENT_READ, None)
            for link in self._links:
                self._sync_fd(link)
            if self.tlog_dir is not None:
                self._tlog = TlogRecorder(self.tlog_dir)
        except BaseException:
            self._release()
            raise
        self._started = True
        self._thread = threading.Thread(target=self._run, name="gcs-mavlink-io", daemon=True)
        self._thread.start()
        log.info("MAVLink hub up as %d/%d on %s", self.source_system, self.source_component, ", ".join(self.urls))
        return self

    def close(self) -> None:
        """Stop the I/O thread, fail what is pending, close sockets and tlogs (idempotent)."""
        if self._closed:
            return
        self._closed = True
        self._stop.set()
        self._wake()
        if self._thread is not None and self._thread is not threading.current_thread():
            # (close() from a future's callback runs in the I/O thread: it just stops the loop)
            self._thread.join(timeout=5.0)
            if self._thread.is_alive():
                log.error("MAVLink I/O thread did not stop within 5 s")
        for lane in self._lanes.values():
            for tx in lane:
                tx.abandon("CLOSED", "hub closed")
        self._lanes.clear()
        while True:
            try:
                self._inbox.get_nowait().abandon("CLOSED", "hub closed")
            except queue.Empty:
                break
        self._release()

    def _release(self) -> None:
        for link in self._links:
            try:
                link.close()
            except OSError:
                pass
        if self._sel is not None:
            self._sel.close()
        for s in (self._wake_r, self._wake_w):
            if s is not None:
                s.close()
        if self._tlog is not None:
            self._tlog.close()
        if self._signing_state is not None:
            self._signing_state.close()

    def __enter__(self) -> "MavlinkHub":
        return self.start()

    def __exit__(self, *exc) -> None:
        self.close()

    @property
    def running(self) -> bool:
        return self._started and not self._closed and self._thread is not None and self._thread.is_alive()

    # -- queries -------------------------------------------------------------------------
    def vehicles(self) -> dict[int, VehicleSnapshot]:
        """Every vehicle heard so far, by sysid."""
        with self._lock:
            snaps = {s: v.snapshot() for s, v in sorted(self._vehicles.items())}
        return self._with_enu(snaps)

    def vehicle(self, sysid: int) -> VehicleSnapshot | None:
        with self._lock:
            v = self._vehicles.get(int(sysid))
            snap = None if v is None else v.snapshot()
        return None if snap is None else self._with_enu({snap.sysid: snap})[snap.sysid]

    def _with_enu(self, snaps: dict[int, VehicleSnapshot]) -> dict[int, VehicleSnapshot]:
        if self.origin is None:
            return snaps
        have = [s for s, v in snaps.items() if v.lat is not None]
        if not have:
            return snaps
        import numpy as np
        xy = np.atleast_2d(self.origin.latlon_to_xy(np.array([[snaps[s].lat, snaps[s].lon] for s in have])))
        for k, s in enumerate(have):
            snaps[s] = dataclasses.replace(snaps[s], x_m=float(xy[k, 0]), y_m=float(xy[k, 1]))
        return snaps

    def events(self) -> list:
        """Queued events, oldest first (drains the queue)."""
        out = []
        while True:
            try:
                out.append(self._events.popleft())
            except IndexError:
                return out

    def wait_for_vehicles(self, sysids: Iterable[int] | int, *, timeout_s: float) -> dict[int, VehicleSnapshot]:
        """Block until the given sysids (or that many vehicles) are heard, at most ``timeout_s``.

        Returns the vehicles heard (check the result: it may be short after a timeout).
        """
        deadline = time.monotonic() + float(timeout_s)
        if not isinstance(sysids, int):
            sysids = [int(s) for s in sysids]
        with self._changed:
            while True:
                if isinstance(sysids, int):
                    done = len(self._vehicles) >= sysids
                else:
                    done = all(s in self._vehicles for s in sysids)
                left = deadline - time.monotonic()
                if done or left <= 0:
                    return {s: v.snapshot() for s, v in sorted(self._vehicles.items())}
                self._changed.wait(min(left, 0.2))

    def link_stats(self) -> dict[str, LinkStats]:
        """Counters per link URL (datagrams, messages, bad packets, sends)."""
        return {link.url: link.stats() for link in self._links}

    @property
    def signing_rejects(self) -> dict[str, int]:
        """Packets refused by the signature check on all links, by reason (``unsigned``,
        ``bad_signature``, ``replayed``); all zero without signing."""
        out = {"unsigned": 0, "bad_signature": 0, "replayed": 0}
        for link in self._links:
            for k, v in link.rx_refused.items():
                out[k] += v
        return out

    @property
    def bad_packets(self) -> int:
        """Packets dropped as unparseable (bad CRC, prefix, length, unknown id) on all links."""
        return sum(link.rx_bad for link in self._links)

    def tlog_path(self, sysid: int) -> Path | None:
        """Where vehicle ``sysid``'s tlog is written (None without ``tlog_dir``)."""
        return None if self._tlog is None else self._tlog.path(sysid)

    # -- missions ------------------------------------------------------------------------
    def upload_mission(self, sysid: int, items, *, set_current: int | None = None, verify: bool = False,
                       mission_type: int = 0) -> Future:
        """Upload ``items`` (``gcs.missions.MissionItem``, home at seq 0).

        Returns
        -------
        Future[TransferResult]
        """
        return self._submit(UploadMission(sysid, items, set_current=set_current, verify=verify,
                                          mission_type=mission_type, timeouts=self.mission_timeouts))

    def download_mission(self, sysid: int, *, mission_type: int = 0) -> Future:
        """Future[list[MissionItem]]; raises :class:`MissionTransferError` on failure."""
        return self._submit(DownloadMission(sysid, mission_type=mission_type, timeouts=self.mission_timeouts))

    def clear_mission(self, sysid: int, *, mission_type: int = 0) -> Future:
        """Future[TransferResult] of ``MISSION_CLEAR_ALL``."""
        return self._submit(ClearMission(sysid, mission_type=mission_type, timeouts=self.mission_timeouts))

    def set_current(self, sysid: int, seq: int) -> Future:
        """Future[CommandResult] of ``MISSION_SET_CURRENT``, confirmed by ``MISSION_CURRENT``."""
        return self._submit(SetCurrent(sysid, seq, timeouts=self.mission_timeouts))

    # -- parameters ----------------------------------------------------------------------
    def fetch_parameters(self, sysid: int) -> Future:
        """Future[ParamFetch]: every parameter of the vehicle (:class:`FetchParameters`)."""
        return self._submit(FetchParameters(sysid, timeouts=self.param_timeouts))

    def read_parameter(self, sysid: int, name: str) -> Future:
        """Future[ParamSetResult] of one ``PARAM_REQUEST_READ`` by name."""
        return self._submit(ReadParameter(sysid, name, timeouts=self.param_timeouts))

    def set_parameter(self, sysid: int, name: str, value: float, *, param_type: int | None = None) -> Future:
        """Future[ParamSetResult] of one ``PARAM_SET``.

        ``param_type`` defaults to the type the vehicle reported for ``name`` (fetch or read
        it first); without either the set is not sent (``UNKNOWN_TYPE``).
        """
        if param_type is None:
            known = self.parameters(sysid).get(name)
            if known is None:
                return self._done(ParamSetResult(ok=False, name=name, result="UNKNOWN_TYPE", requested=float(value),
                                                 error=f"vehicle {sysid}: {name} not fetched yet; its type is "
                                                       "unknown (fetch or read it, or pass param_type)",
                                                 sysid=int(sysid)))
            param_type = known.param_type
        return self._submit(SetParameter(sysid, name, value, param_type, timeouts=self.param_timeouts))

    # -- telemetry -----------------------------------------------------------------------
    def request_telemetry(self, sysid: int, rates_hz) -> Future:
        """Future[TelemetryRequestResult]: ask the vehicle for each message at its rate
        (``MAV_CMD_SET_MESSAGE_INTERVAL``, else ``REQUEST_DATA_STREAM``;
        :mod:`gcs.mavlink.telemetry_request`)."""
        return self._submit(RequestTelemetry(sysid, rates_hz, timeouts=self.command_timeouts))

    def message_ages(self, sysid: int) -> dict[str, float]:
        """Seconds since the vehicle's autopilot last sent each message type (by name)."""
        now = time.monotonic()
        with self._lock:
            v = self._vehicles.get(int(sysid))
            return {} if v is None else {k: now - t for k, t in v.rx_last.items()}

    def parameters(self, sysid: int) -> dict[str, ParamValue]:
        """The vehicle's parameters as last reported, by name (empty before any arrived)."""
        with self._lock:
            v = self._vehicles.get(int(sysid))
            return {} if v is None else dict(v.params)

    # -- commands ------------------------------------------------------------------------
    def command_long(self, sysid: int, command: int, params=(), *, label: str | None = None) -> Future:
        """Future[CommandResult] of any ``COMMAND_LONG``."""
        return self._submit(Command(sysid, command, params, timeouts=self.command_timeouts, label=label))

    def arm(self, sysid: int) -> Future:
        """Future[CommandResult] of ``MAV_CMD_COMPONENT_ARM_DISARM(1)``."""
        return self.command_long(sysid, mavlink.MAV_CMD_COMPONENT_ARM_DISARM, (1.0,))

    def set_mode(self, sysid: int, mode: str) -> Future:
        """Future[CommandResult] of ``MAV_CMD_DO_SET_MODE`` for the autopilot's mode ``mode``."""
        with self._lock:
            v = self._vehicles.get(int(sysid))
            kind = None if v is None else (v.autopilot, v.mav_type)
        label = f"MAV_CMD_DO_SET_MODE {mode.upper()}"
        if kind is None:
            return self._done(CommandResult(ok=False, command=label, result="NOT_CONNECTED", duration_s=0.0,
                                            retries=0, error=f"vehicle {sysid} not heard", sysid=int(sysid)))
        params = mode_command(kind[0], kind[1], mode)
        if params is None:
            known = ", ".join(sorted(mode_names(*kind)))
            return self._done(CommandResult(ok=False, command=label, result="UNKNOWN_MODE", duration_s=0.0,
                                            retries=0, error=f"no mode {mode!r} on this vehicle; known: {known}",
                                            sysid=int(sysid)))
        return self.command_long(sysid, mavlink.MAV_CMD_DO_SET_MODE, params, label=label)

    def mission_start(self, sysid: int, *, first: int = 0, last: int = 0) -> Future:
        """Future[CommandResult] of ``MAV_CMD_MISSION_START`` (0, 0: the whole mission)."""
        return self.command_long(sysid, mavlink.MAV_CMD_MISSION_START, (float(first), float(last)))

    # -- submission ----------------------------------------------------------------------
    @staticmethod
    def _done(value) -> Future:
        f: Future = Future()
        f.set_result(value)
        return f

    def _submit(self, tx: Transaction) -> Future:
        if not self.running:
            tx.abandon("CLOSED", "hub is not running (start() it, or it was closed)")
            return tx.future
        self._inbox.put(tx)
        self._wake()
        return tx.future

    def _wake(self) -> None:
        w = self._wake_w
        if w is None:
            return
        try:
            w.send(b"\0")
        except OSError:
            pass  # buffer full: the loop is awake anyway

    # -- I/O thread ----------------------------------------------------------------------
    def _run(self) -> None:
        next_hb = time.monotonic()
        next_flush = next_hb + TLOG_FLUSH_S
        while not self._stop.is_set():
            try:
                now = time.monotonic()
                if now >= next_hb:
                    next_hb = max(next_hb + self.heartbeat_period_s, now)
                    self._send_heartbeats()
                wake = min(next_hb, self._next_deadline())
                ready = self._sel.select(max(0.0, min(MAX_SLEEP_S, wake - now)))
                now = time.monotonic()
                for key, _ in ready:
                    if key.data is None:
                        try:
                            while self._wake_r.recv(4096):
                                pass
                        except (BlockingIOError, InterruptedError):
                            pass
                        continue
                    self._read(key.data, now)
                self._take_inbox(now)
                self._timers(now)
                for link in self._links:
                    link.tick(now)
                    self._sync_fd(link)
                if self._signing_state is not None:
                    self._signing_state.maybe_save()
                if self._tlog is not None and now >= next_flush:
                    next_flush = now + TLOG_FLUSH_S
                    self._tlog.flush()
            except Exception:  # noqa: BLE001 - the loop must survive anything one iteration does
                self.errors += 1
                log.exception("MAVLink I/O loop error (continuing)")
                time.sleep(0.01)
        if self._tlog is not None:
            self._tlog.flush()

    def _read(self, link: Link, now: float) -> None:
        try:
            pairs = link.receive()
        except Exception:  # noqa: BLE001
            self.errors += 1
            log.exception("%s: read error", link.url)
            return
        for msg, peer in pairs:
            try:
                self._on_message(link, peer, msg, now)
            except Exception:  # noqa: BLE001 - one bad message must not stop the hub
                self.errors += 1
                log.exception("%s: error handling %s", link.url, msg.get_type())
        self._sync_fd(link)

    def _sync_fd(self, link: Link) -> None:
        """Keep the selector registration in step with the link's socket (a TCP link
        drops its socket when the connection closes and gets a new one on reconnection)."""
        # (fd, generation): a new socket may reuse the old one's descriptor number.
        want = (link.fileno(), link.socket_generation) if link.is_open else None
        have = self._fd_of.get(id(link))
        if want == have:
            return
        if have is not None:
            try:
                self._sel.unregister(have[0])
            except (KeyError, ValueError, OSError):
                pass
            del self._fd_of[id(link)]
        if want is not None and want[0] >= 0:
            self._sel.register(want[0], selectors.EVENT_READ, link)
            self._fd_of[id(link)] = want

    def _send_heartbeats(self) -> None:
        msg = mavlink.MAVLink_heartbeat_message(mavlink.MAV_TYPE_GCS, mavlink.MAV_AUTOPILOT_INVALID, 0, 0,
                                                mavlink.MAV_STATE_ACTIVE, 3)
        for link in self._links:
            if not link.is_open:
                continue
            buf = link.pack(msg)
            reached = link.broadcast(buf)
            if self._tlog is not None:
                reached_set = set(reached)
                for v in list(self._vehicles.values()):
                    if v.link is link and v.peer in reached_set:
                        self._tlog.write(v.sysid, buf)

    def _send_to(self, sysid: int, msg) -> None:
        v = self._vehicles.get(sysid)
        if v is None:
            return
        buf = v.link.pack(msg)
        v.link.send(buf, v.peer)
        if self._tlog is not None:
            self._tlog.write(sysid, buf)

    def _on_message(self, link: Link, peer, msg, now: float) -> None:
        src, comp = msg.get_srcSystem(), msg.get_srcComponent()
        if src == self.source_system and comp == self.source_component:
            return  # our own packet echoed by a router
        t = msg.get_type()
        v = self._vehicles.get(src)
        if t == "HEARTBEAT":
            if msg.type == mavlink.MAV_TYPE_GCS:
                if src not in self._other_gcs:
                    self._other_gcs.add(src)
                    log.info("another ground station (sysid %d) heard on %s; ignored", src, link.describe(peer))
                return
            if not is_autopilot_heartbeat(msg):
                return
            if v is None:
                v = self._discover(link, peer, msg, now)
            elif comp != v.compid:
                return
            self._heartbeat(v, link, peer, msg, now)
        if v is None:
            return
        if self._tlog is not None:
            self._tlog.write(src, msg.get_msgbuf())  # every component of the vehicle
        if comp != v.compid:
            return
        if t != "HEARTBEAT":
            # Route replies to where this sysid was last heard from.
            v.link, v.peer = link, peer
        v.last_heard = now
        v.rx_last[t] = now
        if t in STATE_MESSAGES:
            with self._lock:
                v.update(msg)
        if t == "MISSION_ITEM_REACHED":
            self._events.append(ItemReached(src, int(msg.seq)))
        elif t == "STATUSTEXT":
            text = msg.text if isinstance(msg.text, str) else bytes(msg.text).decode("utf-8", "replace")
            self._events.append(StatusText(src, text.rstrip("\0"), int(msg.severity)))
        elif t == "PARAM_VALUE":
            self._cache_param(v, msg)
        ts = getattr(msg, "target_system", None)
        if ts is not None and ts not in (0, self.source_system):
            self.foreign_messages += 1
            return
        tc = getattr(msg, "target_component", None)
        if tc is not None and ts not in (None, 0) and tc not in (0, self.source_component):
            self.foreign_messages += 1
            return
        for lane in LANES:
            q = self._lanes.get((src, lane))
            if q:
                tx = q[0]
                try:
                    tx.on_message(_VehicleIO(self, v), msg, now)
                except Exception as exc:  # noqa: BLE001
                    log.exception("vehicle %d: %s failed", src, type(tx).__name__)
                    tx.reject(exc)
                if tx.finished:
                    self._next_in_lane(src, lane, now)

    def _cache_param(self, v: VehicleRecord, msg) -> None:
        try:
            pv = parse_param_value(msg, bytewise=bytewise_for(v.autopilot))
        except ParamValueError:
            self.param_rejects += 1   # the fetch in progress, if any, reports why
            return
        with self._lock:
            v.params[pv.name] = pv

    def _discover(self, link: Link, peer, msg, now: float) -> VehicleRecord:
        src = msg.get_srcSystem()
        v = VehicleRecord(sysid=src, compid=msg.get_srcComponent(), link=link, peer=peer, first_heard=now,
                         last_heard=now, last_heartbeat=now)
        with self._changed:
            self._vehicles[src] = v
            v.update(msg)
            self._changed.notify_all()
        self._events.append(VehicleDiscovered(src, link.url))
        log.info("vehicle %d discovered on %s (component %d, %s)", src, link.describe(peer), v.compid, v.mode)
        return v

    def _heartbeat(self, v: VehicleRecord, link: Link, peer, msg, now: float) -> None:
        name = link.describe(peer)
        v.endpoints[name] = now
        for k in [k for k, seen in v.endpoints.items() if now - seen > self.link_timeout_s]:
            del v.endpoints[k]
        if len(v.endpoints) > 1:
            if not v.duplicate_reported:
                v.duplicate_reported = True
                names = tuple(sorted(v.endpoints))
                self._events.append(DuplicateSysid(v.sysid, names))
                log.warning("duplicate sysid %d: heard from %s at once (give each vehicle its own SYSID_THISMAV)",
                            v.sysid, " and ".join(names))
        else:
            v.duplicate_reported = False
        v.link, v.peer = link, peer
        v.last_heartbeat = now
        version = 1 if msg.get_msgbuf()[0] == 0xFE else 2
        with self._lock:
            v.mavlink_version = version
            if version == 2 and v.v1_reported:
                v.v1_reported = False
                log.info("vehicle %d now speaks MAVLink 2", v.sysid)
            if not v.link_ok:
                v.link_ok = True
                self._events.append(LinkRestored(v.sysid))
                log.warning("vehicle %d: link restored", v.sysid)

    def _take_inbox(self, now: float) -> None:
        while True:
            try:
                tx = self._inbox.get_nowait()
            except queue.Empty:
                return
            v = self._vehicles.get(tx.sysid)
            if v is None:
                tx.abandon("NOT_CONNECTED", f"vehicle {tx.sysid} not heard (no HEARTBEAT yet)")
                continue
            if v.v1_reported:
                tx.abandon("MAVLINK1_PEER", f"vehicle {tx.sysid} speaks only MAVLink 1; MAVLink 2 is required")
                continue
            q = self._lanes.setdefault((tx.sysid, tx.lane), collections.deque())
            q.append(tx)
            if len(q) == 1:
                self._start(tx, now)
                if tx.finished:
                    self._next_in_lane(tx.sysid, tx.lane, now)

    def _start(self, tx: Transaction, now: float) -> None:
        v = self._vehicles[tx.sysid]
        try:
            tx.start(_VehicleIO(self, v), now)
        except Exception as exc:  # noqa: BLE001
            log.exception("vehicle %d: %s could not start", tx.sysid, type(tx).__name__)
            tx.reject(exc)

    def _next_in_lane(self, sysid: int, lane: str, now: float) -> None:
        q = self._lanes.get((sysid, lane))
        while q and q[0].finished:
            q.popleft()
            if q:
                self._start(q[0], now)

    def _next_deadline(self) -> float:
        best = math.inf
        for q in self._lanes.values():
            if q:
                best = min(best, q[0].next_deadline())
        return best

    def _timers(self, now: float) -> None:
        for (sysid, lane), q in list(self._lanes.items()):
            if not q or now < q[0].next_deadline():
                continue
            tx = q[0]
            v = self._vehicles[sysid]
            try:
                tx.on_timer(_VehicleIO(self, v), now)
            except Exception as exc:  # noqa: BLE001
                log.exception("vehicle %d: %s failed", sysid, type(tx).__name__)
                tx.reject(exc)
            if tx.finished:
                self._next_in_lane(sysid, lane, now)
        for v in list(self._vehicles.values()):
            if v.link_ok and now - v.last_heartbeat > self.link_timeout_s:
                with self._lock:
                    v.link_ok = False
                silent = now - v.last_heartbeat
                self._events.append(LinkLost(v.sysid, silent_s=silent))
                log.warning("vehicle %d: link lost (no HEARTBEAT for %.1f s)", v.sysid, silent)
            if v.mavlink_version == 1 and not v.v1_reported and now - v.first_heard >= self.mavlink1_grace_s:
                v.v1_reported = True
                self._events.append(Mavlink1Peer(v.link.url, v.sysid))
                log.error("vehicle %d on %s speaks only MAVLink 1; this ground station needs MAVLink 2 "
                          "(ArduPilot: SERIALn_PROTOCOL = 2; PX4: MAV_PROTO_VER = 2)", v.sysid,
                          v.link.describe(v.peer))
