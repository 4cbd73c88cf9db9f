"""Asking a vehicle for the telemetry the ground station needs, at the rates it needs.

A real autopilot sends what it is configured to: ArduPilot what its ``SRn_*`` parameters say
for the port (often nothing but HEARTBEAT on a fresh board), PX4 what its MAVLink mode says.
So the ground station asks. For each message it sends ``MAV_CMD_SET_MESSAGE_INTERVAL``
(checked by ``COMMAND_ACK``, re-sent after ``ack_s`` at most ``max_retries`` times). Where a
vehicle refuses it (``UNSUPPORTED``, ``DENIED``, ``FAILED``; older autopilots) or never
answers, it falls back to the older ``REQUEST_DATA_STREAM`` for the stream group that
carries the message (ArduPilot's grouping), sent twice since nothing acknowledges it.
Whether the messages then arrive is checked by the caller from the hub's per-message ages
(:meth:`gcs.mavlink.MavlinkHub.message_ages`).
"""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass, field
from types import MappingProxyType

from ._pymavlink import mavlink
from .results import CommandTimeouts, mav_result_name
from .transaction import Transaction, VehicleIO, log

__all__ = ["STREAM_OF", "RequestTelemetry", "TelemetryRequestResult"]

#: Message -> the REQUEST_DATA_STREAM group that carries it (ArduPilot's grouping).
STREAM_OF = {
    "GLOBAL_POSITION_INT": mavlink.MAV_DATA_STREAM_POSITION,
    "LOCAL_POSITION_NED": mavlink.MAV_DATA_STREAM_POSITION,
    "ATTITUDE": mavlink.MAV_DATA_STREAM_EXTRA1,
    "VFR_HUD": mavlink.MAV_DATA_STREAM_EXTRA2,
    "SYS_STATUS": mavlink.MAV_DATA_STREAM_EXTENDED_STATUS,
    "MISSION_CURRENT": mavlink.MAV_DATA_STREAM_EXTENDED_STATUS,
    "GPS_RAW_INT": mavlink.MAV_DATA_STREAM_EXTENDED_STATUS,
    "BATTERY_STATUS": mavlink.MAV_DATA_STREAM_EXTRA3,
}
#: REQUEST_DATA_STREAM is not acknowledged: sent this many times, this far apart (s).
STREAM_REPEATS, STREAM_GAP_S = 2, 0.1
FINAL = (mavlink.MAV_RESULT_UNSUPPORTED, mavlink.MAV_RESULT_DENIED, mavlink.MAV_RESULT_FAILED)


@dataclass(frozen=True)
class TelemetryRequestResult:
    """What a vehicle said to each request.

    Parameters
    ----------
    ok : bool
        Every message was accepted by SET_MESSAGE_INTERVAL or asked for by stream.
    results : Mapping[str, str]
        Message -> ``MAV_RESULT_ACCEPTED``, or the refusal followed by ``-> stream N``
        (the REQUEST_DATA_STREAM group sent instead), or ``TIMEOUT -> stream N``.
    streams : tuple of int
        REQUEST_DATA_STREAM groups sent.
    duration_s : float
    error : str or None
    sysid : int
    """

    ok: bool
    results: Mapping[str, str] = field(default_factory=lambda: MappingProxyType({}))
    streams: tuple[int, ...] = ()
    duration_s: float = 0.0
    error: str | None = None
    sysid: int = 0


class RequestTelemetry(Transaction):
    """Set each message's interval, falling back to data streams; resolves to a
    :class:`TelemetryRequestResult`.

    Parameters
    ----------
    sysid : int
    rates_hz : Mapping[str, float]
        Message name -> wanted rate (Hz, > 0).
    timeouts : CommandTimeouts
    """

    lane = "command"

    def __init__(self, sysid: int, rates_hz: Mapping[str, float], *,
                 timeouts: CommandTimeouts = CommandTimeouts()) -> None:
        super().__init__(sysid)
        self.todo: list[tuple[str, int, float]] = []
        for name, hz in rates_hz.items():
            msg_id = getattr(mavlink, f"MAVLINK_MSG_ID_{name}", None)
            if msg_id is None:
                raise ValueError(f"no MAVLink message {name!r}")
            if not hz > 0:
                raise ValueError(f"{name}: rate must be > 0 Hz")
            self.todo.append((name, int(msg_id), float(hz)))
        self.t = timeouts
        self.results: dict[str, str] = {}
        self.k = 0
        self.tries = 0
        self.t0 = 0.0
        self._streams: list[tuple[int, float]] = []
        self._stream_sends = 0

    def abandon(self, result: str, error: str) -> None:
        self.resolve(TelemetryRequestResult(ok=False, error=f"{result}: {error}", sysid=self.sysid))

    def start(self, io: VehicleIO, now: float) -> None:
        self.t0 = now
        self._next(io, now)

    def _send_interval(self, io: VehicleIO, now: float) -> None:
        _, msg_id, hz = self.todo[self.k]
        io.send(mavlink.MAVLink_command_long_message(io.sysid, io.compid, mavlink.MAV_CMD_SET_MESSAGE_INTERVAL,
                                                     min(self.tries, 255), float(msg_id), 1e6 / hz, 0, 0, 0, 0, 0))
        self.deadline = now + self.t.ack_s

    def _next(self, io: VehicleIO, now: float) -> None:
        """The next message, or the data streams for the refused ones, or the end."""
        if self.k < len(self.todo):
            self.tries = 0
            self._send_interval(io, now)
            return
        if self._streams and self._stream_sends < STREAM_REPEATS:
            for stream, hz in self._streams:
                io.send(mavlink.MAVLink_request_data_stream_message(io.sysid, io.compid, stream,
                                                                    max(1, round(hz)), 1))
            self._stream_sends += 1
            self.deadline = now + STREAM_GAP_S
            return
        ok = all(r == "MAV_RESULT_ACCEPTED" or "-> stream" in r for r in self.results.values())
        log.info("vehicle %d: telemetry requested: %s", self.sysid,
                 ", ".join(f"{k} {v}" for k, v in self.results.items()))
        self.resolve(TelemetryRequestResult(ok=ok, results=MappingProxyType(dict(self.results)),
                                            streams=tuple(s for s, _ in self._streams), duration_s=now - self.t0,
                                            sysid=self.sysid))

    def _fallback(self, why: str) -> None:
        name, _, hz = self.todo[self.k]
        stream = STREAM_OF.get(name)
        if stream is None:
            self.results[name] = why
            return
        known = {s: r for s, r in self._streams}
        known[stream] = max(known.get(stream, 0.0), hz)
        self._streams = sorted(known.items())
        self.results[name] = f"{why} -> stream {stream}"

    def on_message(self, io: VehicleIO, msg, now: float) -> None:
        if self.k >= len(self.todo) or msg.get_type() != "COMMAND_ACK" \
                or int(msg.command) != mavlink.MAV_CMD_SET_MESSAGE_INTERVAL:
            return
        r = int(msg.result)
        name = self.todo[self.k][0]
        if r == mavlink.MAV_RESULT_ACCEPTED:
            self.results[name] = "MAV_RESULT_ACCEPTED"
        elif r in FINAL:
            self._fallback(mav_result_name(r))
        else:
            return   # IN_PROGRESS / TEMPORARILY_REJECTED: wait for the timer
        self.k += 1
        self._next(io, now)

    def on_timer(self, io: VehicleIO, now: float) -> None:
        if now < self.deadline:
            return
        if self.k < len(self.todo):
            if self.tries < self.t.max_retries:
                self.tries += 1
                self._send_interval(io, now)
                return
            self._fallback("TIMEOUT")
            self.k += 1
        self._next(io, now)
