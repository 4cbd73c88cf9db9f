"""The networked simulator: the lockstep World plus MAVLink vehicles, feed and clock.

:class:`SimRuntime` owns the sockets. Each loop iteration it reads every link, steps the
world until simulated time catches up with ``speedup * wall time`` (at most
:data:`MAX_CATCHUP_STEPS` per iteration, so a slow machine runs slower than asked rather
than freezing the links), sends the telemetry that is due (rates in *simulated* time,
HEARTBEAT also at least once per wall second) and the next values of any parameter list
being sent (at most :data:`vehicle_sim.mav.param_server.PARAMS_PER_STEP` per step, the
world stepped one step at a time while a list is pending), hands reached items to their
vehicles, and writes the scans and obstacle reports (feed) and truth.

Telemetry: each vehicle's :class:`~vehicle_sim.mav.telemetry.TelemetrySchedule` says what
is due (``[sim] telemetry``: every stream from the start, or only HEARTBEAT until a ground
station asks); a request that changes it is looked at after the link is read, so a stream
asked for starts at the next step. The ``PreArm:`` texts of aircraft parked on the ground
go out on the same instants (:meth:`vehicle_sim.mav.vehicle.Vehicle.pump_prearm`).

Link modes
    default: vehicle ``i`` has its own socket sending to ``127.0.0.1:port_base + 10 i``;
    ``single_port``: every vehicle shares one socket sending to one ``HOST:PORT`` and
    incoming messages are routed by ``target_system`` (0 = all), as mavlink-router and
    Skybrush do for swarms.

Faults: killed agents send and answer nothing; link-loss windows drop every datagram of
the agent's link, both directions; ``packet_loss`` drops each datagram with that
probability, drawn from the world's seeded ``rng_links``; a rebooting autopilot sends and
answers nothing until it is back, then starts with fresh MAVLink state (``Vehicle.reboot``).
"""

from __future__ import annotations

import json
import math
import selectors
import time
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np
from pymavlink.dialects.v20 import ardupilotmega as mavlink

from .asterix import AsterixEncoder, AsterixWriter
from .feed import FeedWriter
from .mav.link import UdpLink
from .mav.signing import LinkSigner, SigningState
from .mav.vehicle import Vehicle
from .sensor import ObstacleMessage
from .world import BASE_DT, World

__all__ = ["RuntimeOptions", "SimRuntime"]

MAX_CATCHUP_STEPS = 200
_PARSER_RESET_LEN = mavlink.HEADER_LEN_V1 + 2
HEARTBEAT = mavlink.MAVLINK_MSG_ID_HEARTBEAT
GLOBAL_POSITION_INT = mavlink.MAVLINK_MSG_ID_GLOBAL_POSITION_INT
ATTITUDE = mavlink.MAVLINK_MSG_ID_ATTITUDE
SYS_STATUS = mavlink.MAVLINK_MSG_ID_SYS_STATUS
MISSION_CURRENT = mavlink.MAVLINK_MSG_ID_MISSION_CURRENT
HOME_POSITION = mavlink.MAVLINK_MSG_ID_HOME_POSITION
GPS_RAW_INT = mavlink.MAVLINK_MSG_ID_GPS_RAW_INT
VFR_HUD = mavlink.MAVLINK_MSG_ID_VFR_HUD
BATTERY_STATUS = mavlink.MAVLINK_MSG_ID_BATTERY_STATUS
FENCE_STATUS = mavlink.MAVLINK_MSG_ID_FENCE_STATUS


@dataclass(frozen=True)
class RuntimeOptions:
    """Options of the networked simulator (all keyword-only in the CLI).

    Parameters
    ----------
    speedup : float
        Simulated seconds per wall second; ``math.inf`` runs as fast as the CPU allows.
    port_base : int
        Vehicle ``i`` sends to ``127.0.0.1:port_base + 10 i``.
    single_port : (host, port), optional
        All vehicles on one destination, routed by sysid.
    feed : (host, port), optional
        Feed v1 datagrams go there.
    out_dir : path, optional
        Run folder for ``feed.jsonl``, ``truth.jsonl``, ``safety.json``.
    telemetry : bool
        Send MAVLink at all (off: world + feed only, for benchmarks).
    position_hz : float
        GLOBAL_POSITION_INT and ATTITUDE rate (simulated Hz), >= 4 by default.
    signing_key : bytes, optional
        32-byte MAVLink 2 signing key: vehicles sign and accept only signed messages
        (:mod:`vehicle_sim.mav.signing`). Not in ``repr``.
    signing_state : path, optional
        The signing timestamp state file (None: in memory only).
    feed_key : bytes, optional
        Shared feed key: every scan carries an HMAC-SHA256 ``mac`` member. Not in ``repr``.
    feed_format : {"json", "asterix"}
        What goes to ``feed``: feed v1 JSON, or the radar's ASTERIX CAT034/CAT048
        (:mod:`vehicle_sim.asterix`; needs ``[sensor] kind = "radar"``). ``feed.jsonl`` is
        written in both cases; ``asterix`` adds ``feed.ast`` (raw datablocks).
    feed_interface : str, optional
        IPv4 address of the interface multicast feed datagrams leave by.
    asterix_tod_s : float
        The radar's time of day (s, UTC) at simulated time 0.
    """

    speedup: float = 1.0
    port_base: int = 14550
    single_port: tuple[str, int] | None = None
    feed: tuple[str, int] | None = None
    out_dir: str | Path | None = None
    telemetry: bool = True
    position_hz: float = 4.0
    signing_key: bytes | None = field(default=None, repr=False)
    signing_state: str | Path | None = None
    feed_key: bytes | None = field(default=None, repr=False)
    feed_format: str = "json"
    feed_interface: str | None = None
    asterix_tod_s: float = 0.0

    def __post_init__(self) -> None:
        if self.feed_format not in ("json", "asterix"):
            raise ValueError("feed_format must be 'json' or 'asterix'")
        if self.signing_key is not None and len(self.signing_key) != 32:
            raise ValueError("signing_key must be 32 bytes")
        if not self.speedup > 0:
            raise ValueError("speedup must be > 0")
        if not 1 <= self.port_base <= 65535:
            raise ValueError("port_base must be a UDP port")
        if not self.position_hz > 0:
            raise ValueError("position_hz must be > 0")


class _Parser:
    """A pymavlink decoder reset before each datagram (see :mod:`vehicle_sim.mav.link`)."""

    def __init__(self) -> None:
        self.mav = mavlink.MAVLink(None)
        self.mav.robust_parsing = True
        self.bad = 0

    def parse(self, data: bytes) -> list:
        m = self.mav
        m.buf = bytearray()
        m.buf_index = 0
        m.expected_length = _PARSER_RESET_LEN
        m.have_prefix_error = False
        try:
            msgs = m.parse_buffer(data) or []
        except Exception:  # noqa: BLE001 - malformed input from the network
            self.bad += 1
            return []
        return msgs


class SimRuntime:
    """World + vehicles + sockets, run in real (scaled) time.

    Parameters
    ----------
    world : World
    options : RuntimeOptions
    clock : callable() -> float
        Wall clock (s), ``time.monotonic`` by default.
    """

    def __init__(self, world: World, options: RuntimeOptions, *, clock=time.monotonic) -> None:
        self.world = world
        self.opt = options
        self._clock = clock
        self.faults = world.scenario.faults
        self.frame = world.scenario.mission.area.origin
        n = world.n_agents
        self.links: list[UdpLink] = []
        self.vehicles: list[Vehicle] = []
        self.dropped = np.zeros(n, dtype=np.int64)
        self.sent = np.zeros(n, dtype=np.int64)
        self._parsers: list[_Parser] = []
        self.signing_state = None
        if options.telemetry and options.signing_key is not None:
            self.signing_state = SigningState(options.signing_state)
            self.signing_state.check_writable()
        if options.telemetry:
            if options.single_port is not None:
                link = UdpLink(options.single_port, clock=clock)
                self.links.append(link)
                self._parsers.append(_Parser())
                self._link_of = [0] * n
            else:
                for i in range(n):
                    self.links.append(UdpLink(("127.0.0.1", options.port_base + 10 * i), clock=clock))
                    self._parsers.append(_Parser())
                self._link_of = list(range(n))
            for i in range(n):
                signer = None if self.signing_state is None else LinkSigner(
                    options.signing_key, self.signing_state, channel=f"vehicle {i + 1}", link_id=0)
                self.vehicles.append(Vehicle(i, world, self._sender(i), frame=self.frame, clock=clock,
                                             signer=signer))
        self._sel = selectors.DefaultSelector()
        for k, link in enumerate(self.links):
            self._sel.register(link.sock, selectors.EVENT_READ, k)
        out = Path(options.out_dir) if options.out_dir is not None else None
        self.out_dir = out
        if out is not None:
            out.mkdir(parents=True, exist_ok=True)
        self.asterix = None
        if options.feed_format == "asterix":
            if world.scenario.sensor.radar is None:
                raise ValueError('the ASTERIX feed needs a radar: [sensor] kind = "radar"')
            self.asterix = AsterixWriter(AsterixEncoder(world.scenario.sensor.radar, tod_start_s=options.asterix_tod_s),
                                         udp=options.feed, interface=options.feed_interface,
                                         raw_path=(out / "feed.ast") if out is not None else None)
        self.feed = FeedWriter(sensor=world.scenario.sensor.name, udp=options.feed if self.asterix is None else None,
                               jsonl=(out / "feed.jsonl") if out is not None else None, key=options.feed_key)
        self._truth = open(out / "truth.jsonl", "a", encoding="utf-8") if out is not None else None
        if options.position_hz != 4.0:
            # The default rate of the position messages: streamed at it, or (telemetry on
            # request) what an interval of 0 asks for.
            for v in self.vehicles:
                for msgid in (GLOBAL_POSITION_INT, ATTITUDE):
                    v.telemetry.set_default(msgid, 1.0 / options.position_hz)
        self._next_due = 0
        self._last_wall_hb = -math.inf
        self._stop = False
        self._wall0 = None
        self._sim0 = 0.0

    # -- faults --------------------------------------------------------------------------
    def _lost(self, i: int) -> bool:
        """Whether one datagram of agent ``i``'s link is lost now."""
        w = self.world
        if not w.fleet.alive[i]:
            return True
        if self.faults.link_loss and self.faults.link_down(i, w.t):
            return True
        if self.faults.reboots and self.faults.autopilot_down(i, w.t):
            return True
        if self.faults.packet_loss > 0 and w.rng_links.random() < self.faults.packet_loss:
            return True
        return False

    def _sender(self, i: int):
        link_index = self._link_of[i]

        def send(data: bytes) -> None:
            if self._lost(i):
                self.dropped[i] += 1
                return
            self.sent[i] += 1
            self.links[link_index].send(data)
        return send

    # -- receive -------------------------------------------------------------------------
    def poll_links(self, timeout: float = 0.0) -> int:
        """Read and dispatch every pending datagram; returns how many were read."""
        if not self.links:
            if timeout > 0:
                time.sleep(timeout)
            return 0
        n = 0
        for key, _ in self._sel.select(timeout):
            k = key.data
            for data in self.links[k].receive():
                n += 1
                msgs = self._parsers[k].parse(data)
                if not msgs:
                    continue
                if self.opt.single_port is None:
                    targets = [k]
                else:
                    targets = None
                for msg in msgs:
                    if targets is None:
                        ts = getattr(msg, "target_system", 0) or 0
                        dest = range(len(self.vehicles)) if ts == 0 else ([ts - 1] if ts <= len(self.vehicles) else [])
                    else:
                        dest = targets
                    for i in dest:
                        if self._lost(i):
                            self.dropped[i] += 1
                            continue
                        self.vehicles[i].handle(msg)
        for v in self.vehicles:
            if v.missions.upload is not None and self.world.fleet.alive[v.index]:
                v.missions.poll()
            if v.params.pending:
                # A list was asked for: its first values go out after the next step, not
                # at the next stream instant.
                self._next_due = min(self._next_due, self.world.n_steps + 1)
            if v.telemetry.changed:
                # A stream asked for starts at the next step, not at the next instant due.
                v.telemetry.changed = False
                self._next_due = min(self._next_due, v.next_due_step())
        if self.signing_state is not None:
            self.signing_state.maybe_save()
        return n

    # -- telemetry -----------------------------------------------------------------------
    def send_telemetry(self, *, force_heartbeat: bool = False) -> None:
        """Send every stream that is due at the current step (simulated-time rates,
        :data:`vehicle_sim.mav.vehicle.DEFAULT_INTERVALS_S`, per vehicle), plus a
        HEARTBEAT from every vehicle at least once per wall second."""
        if not self.vehicles:
            return
        w = self.world
        steps = w.n_steps
        now = self._clock()
        wall_hb = force_heartbeat or now - self._last_wall_hb >= 1.0
        if wall_hb:
            self._last_wall_hb = now
        if steps < self._next_due and not wall_hb:
            return
        latlon = None
        for v in self.vehicles:
            due = v.due(steps) if steps >= self._next_due else []
            if wall_hb and HEARTBEAT not in due:
                v.send_heartbeat()
            for msgid in due:
                if msgid == GLOBAL_POSITION_INT or msgid == GPS_RAW_INT:
                    if latlon is None:
                        xy = w.fleet.xy
                        lat, lon, _ = self.frame.enu_to_geodetic(xy[:, 0], xy[:, 1], 0.0)
                        # MAVLink vx is north, vy east: the vehicle swaps; dead ones report 0.
                        latlon = (np.atleast_1d(lat), np.atleast_1d(lon), w.agent_velocity)
                    send = v.send_position if msgid == GLOBAL_POSITION_INT else v.send_gps_raw
                    send(float(latlon[0][v.index]), float(latlon[1][v.index]), latlon[2][v.index])
                elif msgid == VFR_HUD:
                    v.send_vfr_hud()
                elif msgid == HEARTBEAT:
                    v.send_heartbeat()
                elif msgid == ATTITUDE:
                    v.send_attitude()
                elif msgid == SYS_STATUS:
                    tot = self.sent[v.index] + self.dropped[v.index]
                    v.send_sys_status(drop_rate_pct=100.0 * self.dropped[v.index] / tot if tot else 0.0)
                elif msgid == MISSION_CURRENT:
                    v.send_mission_current()
                elif msgid == HOME_POSITION:
                    v.send_home_position()
                elif msgid == BATTERY_STATUS:
                    v.send_battery_status()    # nothing without a battery monitor
                elif msgid == FENCE_STATUS:
                    v.send_fence_status()      # nothing while the fence is off
            if v.params.pending:
                v.params.pump(steps)
            v.pump_prearm(steps)
        if steps >= self._next_due:
            self._next_due = min(v.next_due_step() for v in self.vehicles)

    # -- outputs -------------------------------------------------------------------------
    def _emit(self) -> None:
        w = self.world
        for i in w.drain_booted():
            if self.vehicles:
                self.vehicles[i].reboot()
        for ev in w.drain_reached():
            if self.vehicles:
                self.vehicles[ev.agent].on_reached(ev.seq, takeoff=ev.takeoff)
        for s in w.drain_feed():
            if isinstance(s, ObstacleMessage):
                self.feed.write_obstacle(s)     # feed v1 only: ASTERIX carries no obstacles
                continue
            self.feed.write(s)
            if self.asterix is not None:
                self.asterix.write(s)
        wrote = False
        for rec in w.drain_truth():
            if self._truth is not None:
                self._truth.write(json.dumps(rec, separators=(",", ":")) + "\n")
                wrote = True
        if wrote:
            # Whole lines on disk as they happen: a ground station's view and report read
            # the truth while the simulator runs (one truth line per scan: a flush a second).
            self._truth.flush()

    # -- main loop -----------------------------------------------------------------------
    def stop(self) -> None:
        """Ask :meth:`run` to return after the current iteration (signal-safe)."""
        self._stop = True

    def run(self, duration_s: float, *, wall_limit_s: float | None = None) -> float:
        """Run until simulated ``duration_s``, :meth:`stop`, or ``wall_limit_s`` of wall time.

        Returns
        -------
        float
            Wall seconds spent.
        """
        w = self.world
        wall0 = self._clock()
        sim0 = w.t
        chunk = 5 if math.isinf(self.opt.speedup) else 1
        self._emit()
        self.send_telemetry(force_heartbeat=True)
        while not self._stop and w.t < duration_s - 1e-9:
            now = self._clock()
            if wall_limit_s is not None and now - wall0 >= wall_limit_s:
                break
            if math.isinf(self.opt.speedup):
                todo = chunk
            else:
                target = sim0 + (now - wall0) * self.opt.speedup
                todo = min(MAX_CATCHUP_STEPS, int(math.floor((target - w.t) / BASE_DT + 1e-9)))
            todo = min(todo, int(round((duration_s - w.t) / BASE_DT)))
            if todo <= 0:
                wait = (w.t + BASE_DT - sim0) / self.opt.speedup - (now - wall0)
                self.poll_links(timeout=min(max(wait, 0.0), 0.05))
                continue
            while todo > 0:
                # Step up to the next telemetry instant so every stream goes out on time.
                k = min(todo, max(1, self._next_due - w.n_steps)) if self.vehicles else todo
                w.step(k * BASE_DT)
                todo -= k
                self._emit()
                self.send_telemetry()
            self.poll_links(0.0)
        self._emit()
        return self._clock() - wall0

    def write_summary(self) -> None:
        """``safety.json`` in the run folder (when there is one)."""
        if self.out_dir is None:
            return
        summary = self.world.safety_summary()
        summary["links"] = {"sent": self.sent.tolist(), "dropped": self.dropped.tolist()}
        if self.signing_state is not None:
            summary["signing"] = {"rejected": [v.signing_rejects for v in self.vehicles]}
        summary["feed"] = {"sent": self.feed.sent, "send_errors": self.feed.send_errors,
                           "truncated": self.feed.truncated, "obstacles": self.feed.obstacles}
        if self.asterix is not None:
            summary["feed"]["asterix"] = {"datagrams": self.asterix.sent, "send_errors": self.asterix.send_errors,
                                          "plots_out_of_range": self.asterix.dropped_plots}
        (self.out_dir / "safety.json").write_text(json.dumps(summary, indent=1))

    def close(self) -> None:
        if self.signing_state is not None:
            self.signing_state.close()
        self._sel.close()
        for link in self.links:
            link.close()
        self.feed.close()
        if self.asterix is not None:
            self.asterix.close()
        if self._truth is not None:
            self._truth.close()
            self._truth = None
