"""Per-message telemetry schedules in simulated time, as an ArduPilot vehicle keeps them.

A :class:`TelemetrySchedule` holds, per message id a vehicle can stream, its interval in
whole world steps (0: off) and the step it is next due. Its defaults are the simulator's
stream rates (``DEFAULT_INTERVALS_S`` of :mod:`vehicle_sim.mav.vehicle`). In
``"streaming"`` mode (the default) every message starts at its default; in
``"on-request"`` mode only the ones in ``always_on`` (HEARTBEAT) do, every other one
starts off until a ground station asks for it:

``MAV_CMD_SET_MESSAGE_INTERVAL`` (:meth:`TelemetrySchedule.set_interval`)
    One message: ``-1`` off, ``0`` its default rate, else the interval (µs of simulated
    time). Ids the vehicle does not send are refused (the caller answers UNSUPPORTED).
``REQUEST_DATA_STREAM`` (:meth:`TelemetrySchedule.request_data_stream`)
    ArduPilot's legacy stream groups (:data:`STREAM_GROUPS`): every message of the group
    at ``req_message_rate`` Hz, or off with ``start_stop = 0`` or a rate of 0, as
    ArduPilot's ``handle_request_data_stream`` does. ``MAV_DATA_STREAM_ALL`` sets every
    group. No reply.

The latest request for a message wins, whichever kind it was. A message (re)started is due
at once (the next telemetry instant), then every interval from then on with a fixed phase.
"""

from __future__ import annotations

import math
from collections.abc import Iterable, Mapping

from pymavlink.dialects.v20 import ardupilotmega as mavlink

from ..scenario import TELEMETRY_MODES

__all__ = ["ON_REQUEST", "STREAMING", "STREAM_GROUPS", "TELEMETRY_MODES", "TelemetrySchedule"]

#: ``[sim] telemetry`` values (:data:`vehicle_sim.scenario.TELEMETRY_MODES`).
STREAMING, ON_REQUEST = TELEMETRY_MODES

#: ArduPilot's ``REQUEST_DATA_STREAM`` groups (``GCS_MAVLINK`` stream tables, ArduPlane
#: 4.5), restricted to messages a simulated vehicle may send; a schedule uses the ones it
#: has defaults for. HEARTBEAT and HOME_POSITION are in no group (ArduPilot sends the
#: first always and the second on request).
STREAM_GROUPS: dict[int, tuple[int, ...]] = {
    mavlink.MAV_DATA_STREAM_RAW_SENSORS: (mavlink.MAVLINK_MSG_ID_RAW_IMU, mavlink.MAVLINK_MSG_ID_SCALED_PRESSURE),
    mavlink.MAV_DATA_STREAM_EXTENDED_STATUS: (mavlink.MAVLINK_MSG_ID_SYS_STATUS, mavlink.MAVLINK_MSG_ID_POWER_STATUS,
                                              mavlink.MAVLINK_MSG_ID_MISSION_CURRENT,
                                              mavlink.MAVLINK_MSG_ID_GPS_RAW_INT,
                                              mavlink.MAVLINK_MSG_ID_NAV_CONTROLLER_OUTPUT,
                                              mavlink.MAVLINK_MSG_ID_FENCE_STATUS),
    mavlink.MAV_DATA_STREAM_RC_CHANNELS: (mavlink.MAVLINK_MSG_ID_SERVO_OUTPUT_RAW, mavlink.MAVLINK_MSG_ID_RC_CHANNELS),
    mavlink.MAV_DATA_STREAM_POSITION: (mavlink.MAVLINK_MSG_ID_GLOBAL_POSITION_INT,
                                       mavlink.MAVLINK_MSG_ID_LOCAL_POSITION_NED),
    mavlink.MAV_DATA_STREAM_EXTRA1: (mavlink.MAVLINK_MSG_ID_ATTITUDE,),
    mavlink.MAV_DATA_STREAM_EXTRA2: (mavlink.MAVLINK_MSG_ID_VFR_HUD,),
    mavlink.MAV_DATA_STREAM_EXTRA3: (mavlink.MAVLINK_MSG_ID_SYSTEM_TIME, mavlink.MAVLINK_MSG_ID_WIND,
                                     mavlink.MAVLINK_MSG_ID_BATTERY_STATUS, mavlink.MAVLINK_MSG_ID_EKF_STATUS_REPORT,
                                     mavlink.MAVLINK_MSG_ID_VIBRATION),
}

#: Never due (a step number no run reaches).
_NEVER = 1 << 62
#: ``next_due`` of a message (re)started by a request: due at once, its phase from then.
_NOW = -(1 << 62)


class TelemetrySchedule:
    """One vehicle's stream intervals (module docstring).

    Parameters
    ----------
    defaults : mapping message id -> float
        Each streamable message's default interval (s of simulated time, > 0), in the order
        messages due at the same step are sent.
    step_s : float
        The world step (s): intervals are kept in whole steps (at least one).
    mode : {"streaming", "on-request"}
        What is on before any request.
    always_on : iterable of int
        Messages on at their default in either mode (HEARTBEAT).

    Attributes
    ----------
    interval_steps : dict message id -> int
        Interval in world steps; 0: off.
    next_due : dict message id -> int
        The step each is next due.
    changed : bool
        A request changed the schedule since the caller last cleared it (the runtime then
        looks again at when the next message is due).
    """

    def __init__(self, defaults: Mapping[int, float], *, step_s: float, mode: str = STREAMING,
                 always_on: Iterable[int] = ()) -> None:
        if mode not in TELEMETRY_MODES:
            raise ValueError(f"mode must be one of {TELEMETRY_MODES}")
        if not step_s > 0:
            raise ValueError("step_s must be > 0")
        if not all(math.isfinite(v) and v > 0 for v in defaults.values()):
            raise ValueError("default intervals must be > 0")
        self.step_s = float(step_s)
        self.mode = mode
        self.defaults = dict(defaults)
        on = set(always_on)
        self.interval_steps = {k: (self._steps(v) if mode == STREAMING or k in on else 0)
                               for k, v in self.defaults.items()}
        self.next_due = {k: 0 for k in self.defaults}
        self.changed = False

    def _steps(self, interval_s: float) -> int:
        return max(1, int(round(interval_s / self.step_s)))

    def __contains__(self, msgid) -> bool:
        return msgid in self.interval_steps

    # -- requests ------------------------------------------------------------------------
    def set_default(self, msgid: int, interval_s: float) -> None:
        """Change ``msgid``'s default interval (s, > 0); a message streaming at its default
        (every message in ``"streaming"`` mode before any request) follows it."""
        if not (math.isfinite(interval_s) and interval_s > 0):
            raise ValueError("interval_s must be > 0")
        on = self.interval_steps[msgid] != 0
        self.defaults[msgid] = float(interval_s)
        if on:
            self.interval_steps[msgid] = self._steps(interval_s)
            self.next_due[msgid] = 0
            self.changed = True

    def set_interval(self, msgid: int, interval_us: float) -> bool:
        """SET_MESSAGE_INTERVAL: ``-1`` (any negative) off, ``0`` the default, ``> 0`` µs.
        False (nothing changed) for a message this vehicle does not send or a non-finite
        interval."""
        if msgid not in self.interval_steps or not math.isfinite(interval_us):
            return False
        if interval_us < 0:
            self.interval_steps[msgid] = 0
        elif interval_us == 0:
            self.interval_steps[msgid] = self._steps(self.defaults[msgid])
        else:
            self.interval_steps[msgid] = self._steps(interval_us * 1e-6)
        self.next_due[msgid] = _NOW
        self.changed = True
        return True

    def request_data_stream(self, stream_id: int, rate_hz: float, start: bool) -> list[int]:
        """REQUEST_DATA_STREAM: every message of group ``stream_id`` (``MAV_DATA_STREAM_ALL``:
        of every group) this vehicle sends, at ``rate_hz`` (Hz of simulated time); off when
        ``start`` is False or the rate is 0. Returns the message ids set (none for an unknown
        group)."""
        if stream_id == mavlink.MAV_DATA_STREAM_ALL:
            ids = [m for group in STREAM_GROUPS.values() for m in group]
        else:
            ids = list(STREAM_GROUPS.get(stream_id, ()))
        ids = [m for m in ids if m in self.interval_steps]
        rate = float(rate_hz) if start and math.isfinite(rate_hz) else 0.0
        for m in ids:
            self.interval_steps[m] = self._steps(1.0 / rate) if rate > 0 else 0
            self.next_due[m] = _NOW
        if ids:
            self.changed = True
        return ids

    def interval_us(self, msgid: int) -> int | None:
        """MESSAGE_INTERVAL's ``interval_us`` for ``msgid``: the interval, ``-1`` when off,
        None for a message this vehicle does not send."""
        if msgid not in self.interval_steps:
            return None
        steps = self.interval_steps[msgid]
        return int(round(steps * self.step_s * 1e6)) if steps else -1

    # -- sending -------------------------------------------------------------------------
    def due(self, step: int) -> list[int]:
        """Message ids due at world step ``step``, in ``defaults`` order (and their next times)."""
        out = []
        for msgid, n in self.interval_steps.items():
            if n and step >= self.next_due[msgid]:
                out.append(msgid)
                # Keep a fixed phase (no drift) unless we fell more than a period behind.
                nxt = self.next_due[msgid] + n
                self.next_due[msgid] = nxt if nxt > step else step + n
        return out

    def next_due_step(self) -> int:
        """The earliest step at which a message is due (a large number when none is on)."""
        return min((self.next_due[k] for k, n in self.interval_steps.items() if n), default=_NEVER)
