"""Commands (``COMMAND_LONG`` checked by ``COMMAND_ACK``): arm, mode change, mission start.

Each command is sent, then re-sent with ``confirmation`` + 1 when no ``COMMAND_ACK`` for
it arrives within ``ack_s`` (at most ``max_retries`` times), as the MAVLink command
protocol says. ``MAV_RESULT_IN_PROGRESS`` extends the wait (up to ``in_progress_s``);
``TEMPORARILY_REJECTED`` is retried after a back-off; ``DENIED``, ``UNSUPPORTED``,
``FAILED`` and ``CANCELLED`` are final and reported by name.

Mode names are the autopilot's own: ArduPilot's per vehicle type (ArduPlane:
``AUTO`` = 10, ``RTL`` = 11, ``LOITER`` = 12, ...), from pymavlink's tables; PX4's
main/sub modes (``MISSION``, ``LOITER``, ``RTL``, ...; ``AUTO`` is taken as ``MISSION``).
"""

from __future__ import annotations

import math

from ._pymavlink import mavlink, mavutil
from .results import CommandResult, CommandTimeouts, command_name, mav_result_name
from .transaction import Transaction, VehicleIO, log

__all__ = ["Command", "mode_command", "mode_names"]


def mode_names(autopilot: int, mav_type: int) -> dict[str, tuple[float, float, float]]:
    """Mode name -> ``MAV_CMD_DO_SET_MODE`` params 1-3 for a vehicle of that kind."""
    flag = float(mavlink.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED)
    if autopilot == mavlink.MAV_AUTOPILOT_PX4:
        out = {}
        for name, (base, main, sub) in mavutil.px4_map.items():
            out[name] = (float(base | mavlink.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED), float(main), float(sub))
        if "MISSION" in out:
            out.setdefault("AUTO", out["MISSION"])
        return out
    table = mavutil.mode_mapping_byname(mav_type) or {}
    return {name: (flag, float(num), 0.0) for name, num in table.items()}


def mode_command(autopilot: int, mav_type: int, name: str) -> tuple[float, float, float] | None:
    """Params of ``MAV_CMD_DO_SET_MODE`` for mode ``name`` (case-insensitive), or None."""
    return mode_names(autopilot, mav_type).get(name.upper())


class Command(Transaction):
    """One ``COMMAND_LONG``; resolves to a :class:`CommandResult`."""

    lane = "command"

    def __init__(self, sysid: int, command: int, params=(), *, timeouts: CommandTimeouts = CommandTimeouts(),
                 label: str | None = None) -> None:
        super().__init__(sysid)
        p = [float(x) for x in params]
        if len(p) > 7:
            raise ValueError("COMMAND_LONG has 7 params")
        self.command = int(command)
        self.params = p + [0.0] * (7 - len(p))
        self.t = timeouts
        self.name = label or command_name(command)
        self.retries = 0
        self.confirmation = 0
        self.t0 = 0.0
        self.in_progress_until = -math.inf
        self._backoff = False

    def abandon(self, result: str, error: str) -> None:
        self.resolve(CommandResult(ok=False, command=self.name, result=result, duration_s=0.0, retries=0,
                                   error=error, sysid=self.sysid))

    def _send(self, io: VehicleIO, now: float) -> None:
        io.send(mavlink.MAVLink_command_long_message(io.sysid, io.compid, self.command, self.confirmation,
                                                     *self.params))
        self.deadline = now + self.t.ack_s

    def _done(self, ok: bool, result: str, now: float, error: str | None = None) -> None:
        if ok:
            log.info("vehicle %d: %s accepted (%.2f s, %d retries)", self.sysid, self.name, now - self.t0,
                     self.retries)
        else:
            log.error("vehicle %d: %s failed: %s%s", self.sysid, self.name, result, f" ({error})" if error else "")
        self.resolve(CommandResult(ok=ok, command=self.name, result=result, duration_s=now - self.t0,
                                   retries=self.retries, error=error, sysid=self.sysid))

    def start(self, io: VehicleIO, now: float) -> None:
        self.t0 = now
        self._send(io, now)

    def on_message(self, io: VehicleIO, msg, now: float) -> None:
        if msg.get_type() != "COMMAND_ACK" or int(msg.command) != self.command or self._backoff:
            return
        r = int(msg.result)
        name = mav_result_name(r)
        if r == mavlink.MAV_RESULT_ACCEPTED:
            self._done(True, name, now)
        elif r == mavlink.MAV_RESULT_IN_PROGRESS:
            if self.in_progress_until == -math.inf:
                self.in_progress_until = now + self.t.in_progress_s
            self.deadline = self.in_progress_until
        elif r == mavlink.MAV_RESULT_TEMPORARILY_REJECTED:
            if self.retries >= self.t.max_retries:
                self._done(False, name, now, f"still rejected after {self.retries} retries")
                return
            self.retries += 1
            self._backoff = True
            self.deadline = now + self.t.backoff_s * 2 ** (self.retries - 1)
            log.warning("vehicle %d: %s temporarily rejected; retry %d/%d", self.sysid, self.name, self.retries,
                        self.t.max_retries)
        else:
            self._done(False, name, now)

    def on_timer(self, io: VehicleIO, now: float) -> None:
        if now < self.deadline:
            return
        if self._backoff:
            self._backoff = False
            self.confirmation = min(255, self.confirmation + 1)
            self._send(io, now)
            return
        if self.in_progress_until != -math.inf:
            self._done(False, "TIMEOUT", now, f"no final COMMAND_ACK {self.t.in_progress_s:g} s after IN_PROGRESS")
            return
        if self.retries >= self.t.max_retries:
            self._done(False, "TIMEOUT", now, f"no COMMAND_ACK after {self.retries + 1} sends")
            return
        self.retries += 1
        self.confirmation = min(255, self.confirmation + 1)
        log.warning("vehicle %d: no COMMAND_ACK for %s; retry %d/%d", self.sysid, self.name, self.retries,
                    self.t.max_retries)
        self._send(io, now)
