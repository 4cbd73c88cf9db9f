"""Landing on a ``MAV_CMD_NAV_LAND`` mission item: glide slope, flare, touchdown, roll-out, disarm.

No MAVLink here: :class:`LandingState` is owned by :class:`vehicle_sim.world.World`, next to
:class:`vehicle_sim.ground.GroundState`, whose mirror it is. The MAVLink layer turns a
NAV_LAND item into a route point with ``land=True``; when the navigator makes that point
active the world starts a landing from the leg's start (the previous item, or where the
aircraft was) and the altitude commanded there. A landing goes through four phases, as
ArduPlane flies one (its ``AP_Landing`` slope landing, modelled kinematically):

``APPROACH``
    The navigator flies the leg to the land point (its lateral guidance, unchanged); the
    altitude follows the glide slope (:func:`glide_altitude`): a straight line from the
    leg's start at ``h0`` down to ``LAND_FLARE_ALT`` at the *flare distance* before the land
    point (:func:`flare_distance`, at most half the leg, as ArduPlane caps it), so that the
    flare ends on the land point. The sink rate is allowed up to 1.5 times the slope's,
    so an aircraft that starts above the line joins it.
``FLARE``
    From ``LAND_FLARE_ALT`` (or the flare distance, whichever comes first) the heading is
    held along the leg and the height decays as ``h e^(-t/LAND_FLARE_SEC)`` until its sink
    rate is :data:`TOUCHDOWN_SINK_MPS` (ArduPlane's ``TECS_LAND_SINK`` default), then sinks
    at that rate to the ground (altitude 0: flat ground at the origin).
``ROLLOUT``
    On the ground, along the leg, decelerating at :data:`ROLLOUT_DECEL_MPS2` to a stop,
    when the aircraft is parked (:meth:`vehicle_sim.ground.GroundState.touch_down`).
``LANDED``
    Parked, still armed, until ``LAND_DISARMDELAY`` s after touchdown (0: never; a delay
    shorter than the roll-out disarms at the stop), when it disarms and the landing is over: the aircraft is parked as after a ground start, and
    may take off again.

The forward speed stays the cruise speed until touchdown (the model has no longitudinal
dynamics). Each phase change is a :class:`LandingEvent`. With no aircraft landing the state
does nothing, so flight without a NAV_LAND item is what it was.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

__all__ = [
    "APPROACH",
    "FLARE",
    "LANDED",
    "LANDING_KINDS",
    "LANDING_PHASES",
    "LandingEvent",
    "LandingState",
    "NOT_LANDING",
    "ROLLOUT",
    "ROLLOUT_DECEL_MPS2",
    "TOUCHDOWN_SINK_MPS",
    "flare_distance",
    "glide_altitude",
]

NOT_LANDING, APPROACH, FLARE, ROLLOUT, LANDED = 0, 1, 2, 3, 4
LANDING_PHASES = {NOT_LANDING: "none", APPROACH: "approach", FLARE: "flare", ROLLOUT: "rollout", LANDED: "landed"}
#: What a :class:`LandingEvent` says happened.
LANDING_KINDS = ("flare", "touchdown", "stopped", "disarm")
#: Sink rate (m/s) the flare ends at and touches down with: ArduPlane's ``TECS_LAND_SINK`` default.
TOUCHDOWN_SINK_MPS = 0.25
#: Deceleration (m/s^2) on the ground after touchdown: a small aircraft rolling out without
#: brakes (about 12 s and 150 m from 25 m/s).
ROLLOUT_DECEL_MPS2 = 2.0
#: Below this along-leg distance (m) a leg has no direction: the landing holds the heading.
_MIN_LEG_M = 1.0


def flare_distance(speed_mps: float, flare_alt_m: float, flare_s: float,
                   sink_mps: float = TOUCHDOWN_SINK_MPS) -> float:
    """Ground distance (m) a flare from ``flare_alt_m`` (m) takes at ``speed_mps`` (m/s).

    The height decays with time constant ``flare_s`` (s) until its sink rate is ``sink_mps``
    (m/s), then sinks at that rate: ``t = flare_s ln(h / (sink flare_s)) + flare_s`` when
    ``h > sink flare_s``, else ``h / sink``.
    """
    if not (speed_mps >= 0 and flare_alt_m >= 0 and flare_s >= 0 and sink_mps > 0):
        raise ValueError("speed, flare height and flare time must be >= 0, the sink rate > 0")
    knee = sink_mps * flare_s
    if flare_alt_m > knee > 0:
        t = flare_s * math.log(flare_alt_m / knee) + knee / sink_mps
    else:
        t = flare_alt_m / sink_mps
    return speed_mps * t


def glide_altitude(d_m, *, leg_m: float, h0_m: float, flare_alt_m: float, flare_m: float):
    """The glide slope's altitude (m above home) at along-leg distance ``d_m`` (m) before the
    land point: ``h_f + (h0 - h_f) (d - L_f) / (D - L_f)``, clipped to ``[h_f, h0]``.

    Parameters
    ----------
    d_m : float or ndarray
        Distance still to go to the land point along the leg (m).
    leg_m : float
        The leg's length ``D`` (m), from its start to the land point.
    h0_m : float
        Altitude at the leg's start (m above home).
    flare_alt_m : float
        ``LAND_FLARE_ALT`` ``h_f`` (m): the line reaches it at the flare distance.
    flare_m : float
        Flare distance ``L_f`` (m), < ``leg_m``.
    """
    if h0_m <= flare_alt_m or leg_m - flare_m <= 0:
        return np.minimum(h0_m, flare_alt_m) + 0.0 * np.asarray(d_m, dtype=float)
    frac = (np.asarray(d_m, dtype=float) - flare_m) / (leg_m - flare_m)
    return flare_alt_m + (h0_m - flare_alt_m) * np.clip(frac, 0.0, 1.0)


@dataclass(frozen=True)
class LandingEvent:
    """Aircraft ``agent``'s landing reached a new phase at simulated time ``t`` (s).

    Parameters
    ----------
    agent : int
    t : float
        Simulated time (s).
    kind : {"flare", "touchdown", "stopped", "disarm"}
    seq : int
        The NAV_LAND item's sequence number.
    x, y : float
        Position then (ENU m).
    alt_m : float
        Altitude then (m above home).
    """

    agent: int
    t: float
    kind: str
    seq: int
    x: float
    y: float
    alt_m: float

    def __post_init__(self) -> None:
        if self.kind not in LANDING_KINDS:
            raise ValueError(f"kind must be one of {LANDING_KINDS}")
        if self.agent < 0 or not self.t >= 0:
            raise ValueError("agent and t must be >= 0")
        if not (math.isfinite(self.x) and math.isfinite(self.y) and math.isfinite(self.alt_m)):
            raise ValueError("the position must be finite")


class LandingState:
    """The landings of N aircraft (module docstring).

    Parameters
    ----------
    n : int
        Number of aircraft.

    Attributes
    ----------
    phase : ndarray of int8 (N,)
        :data:`NOT_LANDING`, :data:`APPROACH`, :data:`FLARE`, :data:`ROLLOUT` or :data:`LANDED`.
    landing : ndarray of bool (N,)
        ``phase != NOT_LANDING``: the navigator does not reach the land point of these.
    active : list of int
        The aircraft landing, in index order: the only ones stepped here.
    """

    def __init__(self, n: int) -> None:
        self.phase = np.zeros(n, dtype=np.int8)
        self.landing = np.zeros(n, dtype=bool)
        self.active: list[int] = []
        self.land_xy = np.zeros((n, 2))
        self.unit = np.zeros((n, 2))       # along the leg, toward the land point
        self.bearing = np.zeros(n)         # the leg's heading (rad, cw from north)
        self.leg_m = np.zeros(n)
        self.h0 = np.zeros(n)
        self.flare_alt = np.zeros(n)
        self.flare_s = np.zeros(n)
        self.flare_m = np.zeros(n)
        self.disarm_delay = np.zeros(n)
        self.seq = np.full(n, -1, dtype=np.int64)
        self.t_touchdown = np.full(n, np.nan)

    @property
    def n(self) -> int:
        return self.phase.shape[0]

    def start(self, i: int, *, from_xy, land_xy, h0_m: float, speed_mps: float, heading: float, seq: int,
              flare_alt_m: float, flare_s: float, disarm_delay_s: float) -> None:
        """Start the approach of aircraft ``i`` to ``land_xy`` (ENU m) on the leg from
        ``from_xy`` (ENU m) at ``h0_m`` (m above home), for NAV_LAND item ``seq``; its
        ``LAND_FLARE_ALT`` (m), ``LAND_FLARE_SEC`` (s) and ``LAND_DISARMDELAY`` (s, 0: never),
        read now. ``heading`` (rad) is the one held when the leg has no direction."""
        if not (math.isfinite(h0_m) and speed_mps > 0 and flare_alt_m >= 0 and flare_s >= 0 and disarm_delay_s >= 0):
            raise ValueError("a landing needs a finite h0, a speed > 0 and flare values >= 0")
        a, b = np.asarray(from_xy, dtype=float), np.asarray(land_xy, dtype=float)
        leg = b - a
        dist = float(math.hypot(leg[0], leg[1]))
        if dist >= _MIN_LEG_M:
            self.unit[i] = leg / dist
            self.bearing[i] = math.atan2(leg[0], leg[1])
        else:
            self.unit[i] = (math.sin(heading), math.cos(heading))
            self.bearing[i] = heading
        self.land_xy[i] = b
        self.leg_m[i] = dist
        self.h0[i] = max(float(h0_m), 0.0)
        self.flare_alt[i] = float(flare_alt_m)
        self.flare_s[i] = float(flare_s)
        # ArduPlane does not let the flare start before half way along the final leg.
        self.flare_m[i] = min(flare_distance(speed_mps, flare_alt_m, flare_s), 0.5 * dist)
        self.disarm_delay[i] = float(disarm_delay_s)
        self.seq[i] = int(seq)
        self.t_touchdown[i] = np.nan
        self._set(i, APPROACH)

    def cancel(self, i: int, fleet) -> None:
        """Aircraft ``i`` left its approach (a mode change, another route): it flies on at its
        usual climb and sink rate. Nothing is done once it is in the flare or on the ground
        (ArduPlane commits to a landing in the flare)."""
        if int(self.phase[i]) == APPROACH:
            fleet.climb_rate[i] = fleet.climb_rate_mps
            self._set(i, NOT_LANDING)

    def to_go(self, i: int, xy) -> float:
        """Distance (m) aircraft ``i`` at ``xy`` (ENU m) still has to its land point along the leg."""
        d = self.land_xy[i] - np.asarray(xy, dtype=float)
        return float(d[0] * self.unit[i, 0] + d[1] * self.unit[i, 1])

    def target_altitude(self, i: int, xy) -> float:
        """The glide slope's altitude (m above home) for aircraft ``i`` at ``xy`` (ENU m)."""
        return float(glide_altitude(self.to_go(i, xy), leg_m=float(self.leg_m[i]), h0_m=float(self.h0[i]),
                                    flare_alt_m=float(self.flare_alt[i]), flare_m=float(self.flare_m[i])))

    # -- stepping (World._advance) -------------------------------------------------------
    def before_step(self, fleet, psi_des: np.ndarray, dt: float) -> None:
        """The altitude command, sink-rate limit, heading and speed of the landing aircraft
        for the next step (``psi_des`` is changed in place)."""
        for i in self.active:
            if not fleet.alive[i]:
                continue
            ph = int(self.phase[i])
            if ph == APPROACH:
                self._approach_step(i, fleet, dt)
                continue
            psi_des[i] = self.bearing[i]
            if ph == FLARE:
                h = float(fleet.alt[i])
                tau = float(self.flare_s[i])
                fast = tau > 0 and h > TOUCHDOWN_SINK_MPS * tau
                fleet.alt_cmd[i] = h * math.exp(-dt / tau) if fast else max(0.0, h - TOUCHDOWN_SINK_MPS * dt)
                fleet.climb_rate[i] = math.inf
            elif ph == ROLLOUT:
                fleet.speed[i] = max(0.0, float(fleet.speed[i]) - ROLLOUT_DECEL_MPS2 * dt)
                fleet.alt_cmd[i] = 0.0

    def _approach_step(self, i: int, fleet, dt: float) -> None:
        # Aim at where the aircraft will be at the end of the step, so it rides the line.
        nxt = fleet.xy[i] + dt * float(fleet.speed[i]) * np.array([math.sin(fleet.heading[i]),
                                                                    math.cos(fleet.heading[i])])
        fleet.alt_cmd[i] = self.target_altitude(i, nxt)
        run = float(self.leg_m[i] - self.flare_m[i])
        slope = (self.h0[i] - self.flare_alt[i]) / run if run > 0 else 0.0
        fleet.climb_rate[i] = max(fleet.climb_rate_mps, 1.5 * float(fleet.speed[i]) * max(slope, 0.0))

    def after_step(self, fleet, t: float) -> list[LandingEvent]:
        """Phase changes at simulated time ``t`` (s), in aircraft order."""
        out: list[LandingEvent] = []
        for i in list(self.active):
            if not fleet.alive[i]:
                continue
            ph = int(self.phase[i])
            alt = float(fleet.alt[i])
            if ph == APPROACH and (alt <= self.flare_alt[i] + 1e-9 or self.to_go(i, fleet.xy[i]) <= self.flare_m[i]):
                self._set(i, FLARE)
                out.append(self._event(i, t, "flare", fleet))
            elif ph == FLARE and alt <= 1e-9:
                fleet.alt[i] = 0.0
                fleet.alt_cmd[i] = 0.0
                fleet.climb_rate[i] = fleet.climb_rate_mps
                self.t_touchdown[i] = t
                self._set(i, ROLLOUT)
                out.append(self._event(i, t, "touchdown", fleet))
            elif ph == ROLLOUT and fleet.speed[i] <= 0.0:
                self._set(i, LANDED)
                out.append(self._event(i, t, "stopped", fleet))
            # Disarmed once stopped and LAND_DISARMDELAY after touchdown (a short delay waits for the stop).
            if int(self.phase[i]) == LANDED and self.disarm_delay[i] > 0 \
                    and t + 1e-9 >= self.t_touchdown[i] + self.disarm_delay[i]:
                out.append(self._event(i, t, "disarm", fleet))
        return out

    def finish(self, i: int) -> None:
        """Aircraft ``i``'s landing is over (it disarmed, or takes off again)."""
        self._set(i, NOT_LANDING)

    # -- internals -----------------------------------------------------------------------
    def _set(self, i: int, phase: int) -> None:
        self.phase[i] = phase
        self.landing[i] = phase != NOT_LANDING
        self.active = [int(k) for k in np.flatnonzero(self.landing)]

    def _event(self, i: int, t: float, kind: str, fleet) -> LandingEvent:
        return LandingEvent(agent=i, t=t, kind=kind, seq=int(self.seq[i]), x=float(fleet.xy[i, 0]),
                            y=float(fleet.xy[i, 1]), alt_m=float(fleet.alt[i]))
