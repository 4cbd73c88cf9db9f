"""Ground start and AUTO takeoff: readiness (GPS fix), arming and the takeoff climb.

No MAVLink here: :class:`GroundState` is owned by :class:`vehicle_sim.world.World` (it is
physics and sensor state, so it outlives an autopilot reboot) and the MAVLink layer
(:mod:`vehicle_sim.mav.vehicle`) asks it whether the aircraft may arm and tells it to take
off. An aircraft configured ``on_ground`` (``[[sim.agents]]``, :class:`vehicle_sim.scenario.AgentSim`)
goes through four phases:

``PARKED``
    At its launch point, altitude 0 (above home), speed 0, heading kept, frozen (a
    disarmed aircraft does not move; an armed one waits for an AUTO takeoff). Its GPS has
    no fix until ``gps_fix_s`` of simulated time (never with ``gps_fix_s = -1``): until then
    arming is refused with ArduPilot's prearm reason (:data:`GPS_PREARM_REASON`).
``ROLL``
    Armed, AUTO, current item ``NAV_TAKEOFF``: the ground roll, straight along the held
    heading, accelerating at :data:`TAKEOFF_ACCEL_MPS2` up to the cruise speed ``V`` (the
    aircraft's ``AIRSPEED_CRUISE`` within ``AIRSPEED_MIN``/``MAX``), ``V^2 / (2 a)`` metres.
``CLIMB``
    At ``V`` it rotates and climbs straight at ``V sin(pitch)`` (the item's param1 when > 0,
    else :data:`DEFAULT_TAKEOFF_PITCH_DEG`; the forward speed stays ``V``, as the model has
    no longitudinal dynamics) until it is at the item's altitude: the item is reached.
``AIRBORNE``
    Flying as every aircraft that starts in the air: guidance, the altitude model at its
    usual climb rate, parameter changes applied.

Aircraft that start in the air are ``AIRBORNE`` from the start, armed, with a 3D fix: the
state then does nothing, so flight with no aircraft on the ground is what it was.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

__all__ = [
    "AIRBORNE",
    "CLIMB",
    "DEFAULT_GPS_FIX_S",
    "DEFAULT_TAKEOFF_PITCH_DEG",
    "GPS_PREARM_REASON",
    "GpsReport",
    "GroundState",
    "MAX_TAKEOFF_PITCH_DEG",
    "PARKED",
    "PHASE_NAMES",
    "PREARM_PERIOD_S",
    "ROLL",
    "TAKEOFF_ACCEL_MPS2",
    "TakeoffDone",
    "gps_report",
]

PARKED, ROLL, CLIMB, AIRBORNE = 0, 1, 2, 3
PHASE_NAMES = {PARKED: "parked", ROLL: "roll", CLIMB: "climb", AIRBORNE: "airborne"}

#: Seconds of simulated time an aircraft on the ground waits for its first 3D fix, unless
#: its ``[[sim.agents]]`` table gives ``gps_fix_s`` (a cold start takes longer; 5 s keeps
#: tests short).
DEFAULT_GPS_FIX_S = 5.0
#: Ground-roll acceleration (m/s^2): a small aircraft at full throttle, about 8 s to 25 m/s.
TAKEOFF_ACCEL_MPS2 = 3.0
#: Climb pitch (deg) when the NAV_TAKEOFF item's param1 (minimum pitch) is 0: ArduPlane's
#: ``TECS_PITCH_MAX`` default, the pitch its takeoff climbs at.
DEFAULT_TAKEOFF_PITCH_DEG = 15.0
#: Largest climb pitch flown (deg); a larger param1 is flown at this.
MAX_TAKEOFF_PITCH_DEG = 45.0
#: Period (s, simulated) of the ``PreArm:`` STATUSTEXT while the aircraft cannot arm
#: (ArduPilot repeats its prearm failures every 30 s).
PREARM_PERIOD_S = 30.0
#: The prearm failure of an aircraft without a 3D fix (ArduPilot's text, less "PreArm: ").
GPS_PREARM_REASON = "GPS 1: Bad fix"

#: ``GPS_FIX_TYPE`` values used (MAVLink's common enum).
_NO_FIX, _FIX_3D = 1, 3
#: ``eph``/``epv`` when unknown (MAVLink: UINT16_MAX).
_UNKNOWN_DOP = 65535


@dataclass(frozen=True)
class GpsReport:
    """What ``GPS_RAW_INT`` says about the fix.

    Parameters
    ----------
    fix_type : int
        ``GPS_FIX_TYPE``: 1 (no fix) or 3 (3D).
    satellites : int
        Satellites visible, 0..255.
    eph_cm, epv_cm : int
        Horizontal and vertical dilution of precision x 100 (65535: unknown).
    """

    fix_type: int
    satellites: int
    eph_cm: int
    epv_cm: int

    def __post_init__(self) -> None:
        if self.fix_type not in (_NO_FIX, _FIX_3D):
            raise ValueError("fix_type must be 1 (no fix) or 3 (3D)")
        if not 0 <= self.satellites <= 255:
            raise ValueError("satellites must be in [0, 255]")
        if not (0 <= self.eph_cm <= _UNKNOWN_DOP and 0 <= self.epv_cm <= _UNKNOWN_DOP):
            raise ValueError("eph_cm and epv_cm must be in [0, 65535]")

    @property
    def fixed(self) -> bool:
        """A 3D fix (what arming needs)."""
        return self.fix_type == _FIX_3D


def gps_report(t: float, fix_at: float) -> GpsReport:
    """The GPS at simulated time ``t`` (s) of a receiver that gets its fix at ``fix_at`` (s;
    ``-inf``: fixed before the start, ``inf``: never).

    Before the fix the satellites rise toward 5 (never 6: too few for a 3D fix) and the
    dilution is unknown; from the fix they rise from 6 by one every 2 s to 12 and the HDOP
    falls from 2.0 by 0.1 a second to 0.8 (ArduPilot arms below 2.5).
    """
    if t < fix_at:
        span = fix_at if math.isfinite(fix_at) and fix_at > 0 else 10.0
        return GpsReport(_NO_FIX, int(min(5, 6.0 * max(t, 0.0) / span)), _UNKNOWN_DOP, _UNKNOWN_DOP)
    since = t - fix_at
    sats = 12 if not math.isfinite(since) else int(min(12, 6 + since // 2.0))
    hdop = 80 if not math.isfinite(since) else int(max(80, 200 - 10 * math.floor(since)))
    return GpsReport(_FIX_3D, sats, hdop, int(1.5 * hdop))


@dataclass(frozen=True)
class TakeoffDone:
    """Aircraft ``agent`` reached its takeoff altitude at simulated time ``t`` (s), completing
    mission item ``seq`` (-1: a takeoff not from a mission)."""

    agent: int
    seq: int
    t: float


class GroundState:
    """Ground start and takeoff of N aircraft (module docstring).

    Parameters
    ----------
    on_ground : array_like of bool (N,)
        Aircraft that start parked (the others start airborne).
    fix_at_s : array_like (N,)
        Simulated time (s) of each parked aircraft's first 3D fix; ``inf``: never. Ignored
        for aircraft that start airborne (fixed from the start).
    cruise_mps : array_like (N,)
        Cruise speeds (m/s, > 0): what the ground roll accelerates to.
    accel_mps2 : float
        Ground-roll acceleration (m/s^2), > 0.

    Attributes
    ----------
    phase : ndarray of int8 (N,)
        :data:`PARKED`, :data:`ROLL`, :data:`CLIMB` or :data:`AIRBORNE`.
    airborne : ndarray of bool (N,)
        ``phase == AIRBORNE`` (guidance may reach waypoints).
    armed : ndarray of bool (N,)
        Armed as far as the ground logic knows (aircraft that start airborne: True).
    t_armed, t_roll, t_takeoff_alt : ndarray (N,)
        First arming, start of the ground roll and arrival at the takeoff altitude (s;
        NaN: not yet; aircraft that start airborne: armed at 0).
    """

    def __init__(self, on_ground, fix_at_s, cruise_mps, *, accel_mps2: float = TAKEOFF_ACCEL_MPS2) -> None:
        self.on_ground = np.array(on_ground, dtype=bool).reshape(-1)
        n = self.on_ground.shape[0]
        self.fix_at = np.where(self.on_ground, np.asarray(fix_at_s, dtype=float).reshape(n), -np.inf)
        self.cruise = np.array(cruise_mps, dtype=float).reshape(n)
        if np.any(np.isnan(self.fix_at)) or np.any(self.fix_at[self.on_ground] < 0):
            raise ValueError("fix_at_s must be >= 0 or inf")
        if not np.all(self.cruise > 0):
            raise ValueError("cruise_mps must be > 0")
        if not accel_mps2 > 0:
            raise ValueError("accel_mps2 must be > 0")
        self.accel = float(accel_mps2)
        self.phase = np.where(self.on_ground, PARKED, AIRBORNE).astype(np.int8)
        self.airborne = ~self.on_ground
        self.armed = ~self.on_ground
        self.t_armed = np.where(self.on_ground, np.nan, 0.0)
        self.t_roll = np.full(n, np.nan)
        self.t_takeoff_alt = np.full(n, np.nan)
        self.target_alt = np.zeros(n)
        self.pitch = np.zeros(n)
        self.heading = np.zeros(n)
        self.seq = np.full(n, -1, dtype=np.int64)
        #: Aircraft in ROLL or CLIMB, in index order: the only ones stepped here.
        self.moving: list[int] = []
        self.all_airborne = bool(self.airborne.all())

    @property
    def n(self) -> int:
        return self.phase.shape[0]

    # -- queries -------------------------------------------------------------------------
    def parked(self, i: int) -> bool:
        """Aircraft ``i`` is parked (on the ground, not rolling)."""
        return int(self.phase[i]) == PARKED

    def flying(self, i: int) -> bool:
        """Aircraft ``i`` has left the ground (CLIMB or AIRBORNE)."""
        return int(self.phase[i]) >= CLIMB

    def ready(self, i: int, t: float) -> bool:
        """Aircraft ``i`` passes its prearm checks at simulated time ``t`` (s)."""
        return self.prearm_failure(i, t) is None

    def prearm_failure(self, i: int, t: float) -> str | None:
        """Why aircraft ``i`` may not arm at ``t`` (ArduPilot's text less ``"PreArm: "``), or None."""
        return None if t >= self.fix_at[i] else GPS_PREARM_REASON

    def gps(self, i: int, t: float) -> GpsReport:
        """Aircraft ``i``'s GPS at simulated time ``t`` (:func:`gps_report`)."""
        return gps_report(t, float(self.fix_at[i]))

    def t_ready(self, i: int, t: float) -> float | None:
        """When aircraft ``i`` became ready (s), if it is by simulated time ``t``; aircraft that
        start airborne were at 0."""
        fix = float(self.fix_at[i])
        if not self.on_ground[i]:
            return 0.0
        return fix if fix <= t else None

    # -- commands ------------------------------------------------------------------------
    def arm(self, i: int, t: float) -> str | None:
        """Arm aircraft ``i`` at ``t`` (s): None if armed, else the prearm failure."""
        why = self.prearm_failure(i, t)
        if why is not None:
            return why
        self.armed[i] = True
        if np.isnan(self.t_armed[i]):
            self.t_armed[i] = t
        return None

    def disarm(self, i: int, fleet) -> bool:
        """Disarm aircraft ``i`` if it is on the ground (PARKED or ROLL: a roll stops where it
        is, at once); False once it has left the ground (the caller decides, as in flight)."""
        ph = int(self.phase[i])
        if ph >= CLIMB:
            return False
        self.armed[i] = False
        if ph == ROLL:
            self._park(i, fleet)
        return True

    def start_takeoff(self, i: int, fleet, t: float, *, alt_m: float, pitch_deg: float, seq: int = -1) -> bool:
        """Start the takeoff of parked, armed aircraft ``i``: roll along its heading, then climb
        at ``pitch_deg`` (deg, in (0, :data:`MAX_TAKEOFF_PITCH_DEG`], larger values are
        capped) to ``alt_m`` (m above home, > 0). Returns False (nothing done) when it is not
        parked and armed."""
        if not (math.isfinite(alt_m) and alt_m > 0):
            raise ValueError("alt_m must be > 0")
        if not (math.isfinite(pitch_deg) and pitch_deg > 0):
            raise ValueError("pitch_deg must be > 0")
        if int(self.phase[i]) != PARKED or not self.armed[i]:
            return False
        self.phase[i] = ROLL
        self.target_alt[i] = float(alt_m)
        self.pitch[i] = math.radians(min(float(pitch_deg), MAX_TAKEOFF_PITCH_DEG))
        self.heading[i] = float(fleet.heading[i])
        self.seq[i] = int(seq)
        self.t_roll[i] = t
        fleet.parked[i] = False
        fleet.speed[i] = 0.0
        self.moving = sorted(set(self.moving) | {i})
        return True

    def touch_down(self, i: int) -> None:
        """Aircraft ``i`` touched down at the end of a landing (:mod:`vehicle_sim.landing`): on
        the ground from now on, armed as it was; the landing rolls it out and parks it, and it
        may arm (if it disarmed) and take off again as after a ground start."""
        self.phase[i] = PARKED
        self.airborne[i] = False
        self.all_airborne = False

    def on_reboot(self, i: int) -> None:
        """The autopilot of aircraft ``i`` is back from a restart: on the ground it boots
        disarmed (a takeoff under way goes on: the world keeps flying it)."""
        if int(self.phase[i]) == PARKED:
            self.armed[i] = False

    # -- stepping (World._advance) -------------------------------------------------------
    def before_step(self, fleet, psi_des: np.ndarray, dt: float) -> None:
        """Set the speed, heading command and altitude command of the rolling and climbing
        aircraft for the next step (``psi_des`` is changed in place)."""
        for i in self.moving:
            if not fleet.alive[i]:
                continue
            psi_des[i] = self.heading[i]
            if self.phase[i] == ROLL:
                u = min(self.cruise[i], float(fleet.speed[i]) + self.accel * dt)
                fleet.speed[i] = u
                fleet.alt_cmd[i] = fleet.alt[i]
                if u >= self.cruise[i]:
                    self.phase[i] = CLIMB   # rotate: the climb starts with this step
            if self.phase[i] == CLIMB:
                fleet.alt_cmd[i] = self.target_alt[i]
                fleet.climb_rate[i] = float(fleet.speed[i]) * math.sin(self.pitch[i])

    def after_step(self, fleet, t: float) -> list[TakeoffDone]:
        """Finish the climbs that reached their altitude at simulated time ``t`` (s)."""
        done: list[TakeoffDone] = []
        for i in self.moving:
            if self.phase[i] == CLIMB and fleet.alive[i] and fleet.alt[i] >= self.target_alt[i] - 1e-9:
                self.phase[i] = AIRBORNE
                self.airborne[i] = True
                self.t_takeoff_alt[i] = t
                fleet.climb_rate[i] = fleet.climb_rate_mps
                done.append(TakeoffDone(agent=i, seq=int(self.seq[i]), t=t))
        if done:
            self.moving = [i for i in self.moving if self.phase[i] != AIRBORNE]
            self.all_airborne = bool(self.airborne.all())
        return done

    def set_cruise(self, i: int, speed_mps: float) -> None:
        """The cruise speed (m/s, > 0) a ground roll of aircraft ``i`` accelerates to."""
        self.cruise[i] = float(speed_mps)

    def _park(self, i: int, fleet) -> None:
        self.phase[i] = PARKED
        fleet.parked[i] = True
        fleet.speed[i] = 0.0
        fleet.alt_cmd[i] = fleet.alt[i]
        self.moving = [k for k in self.moving if k != i]

    # -- record --------------------------------------------------------------------------
    def summary(self, t: float) -> list[dict]:
        """Per aircraft, JSON-ready: ``agent``, ``on_ground`` (started there), ``phase`` now,
        and the times (s, simulated; None: not yet or never) it became ready (``t_ready_s``,
        its 3D fix), was first armed (``t_armed_s``), started its ground roll
        (``t_takeoff_s``) and reached its takeoff altitude (``t_takeoff_alt_s``). An aircraft
        that starts airborne was ready and armed at 0 and has no takeoff times."""
        def num(v):
            return None if not np.isfinite(v) else round(float(v), 3)

        return [{"agent": i, "on_ground": bool(self.on_ground[i]), "phase": PHASE_NAMES[int(self.phase[i])],
                 "t_ready_s": self.t_ready(i, t), "t_armed_s": num(self.t_armed[i]),
                 "t_takeoff_s": num(self.t_roll[i]), "t_takeoff_alt_s": num(self.t_takeoff_alt[i])}
                for i in range(self.n)]
