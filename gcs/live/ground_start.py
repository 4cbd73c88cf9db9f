"""Aircraft that start on the ground: wait until each is ready, then arm and take off.

A vehicle heard disarmed when the run starts is on the ground. Its missions begin with a
``MAV_CMD_NAV_TAKEOFF`` item to its flight altitude (:func:`gcs.missions.build_mission`),
and the brain plans it from the end of its takeoff run (:meth:`gcs.brain.Brain.set_takeoff`).
Its first mission is uploaded at once; it is armed, switched to ``AUTO`` and started only
once it is ready:

- a 3D GPS fix (``GPS_RAW_INT.fix_type >= 3``), and
- its pre-arm checks passing, where it reports them (ArduPilot's ``SYS_STATUS`` bit
  ``MAV_SYS_STATUS_PREARM_CHECK``: present, and healthy once they pass).

Until then the status line shows why (its last ``PreArm:`` text, or the fix). An arm that is
refused anyway (the autopilot checks more than it reports) is tried again every
:attr:`GroundStartConfig.arm_retry_s`. A vehicle not armed within
:attr:`GroundStartConfig.ready_timeout_s` of being found on the ground is given up: its
target goes to another agent and nothing more is sent to it (the operator sees why).

While it takes off no newer mission is uploaded to it (a replaced mission would drop the
takeoff item); it is airborne once its mission has gone past the takeoff item or it is
within :attr:`GroundStartConfig.airborne_margin_m` of its altitude.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

from ..mavlink import mavlink

__all__ = ["GroundStart", "GroundStartConfig", "GroundVehicle", "takeoff_run_m"]

#: ``SYS_STATUS`` sensor bit of ArduPilot's pre-arm checks (health set once they pass).
PREARM_BIT = getattr(mavlink, "MAV_SYS_STATUS_PREARM_CHECK", 0x10000000)


@dataclass(frozen=True)
class GroundStartConfig:
    """How vehicles on the ground are started.

    Parameters
    ----------
    ready_timeout_s : float
        Wall seconds from being found on the ground to being armed; past it the vehicle is
        given up.
    arm_retry_s : float
        Wall seconds between arm attempts of a vehicle that looks ready but refused.
    takeoff_pitch_deg : float
        Minimum climb pitch of the takeoff item (param1; ArduPlane climbs at least at it).
    airborne_margin_m : float
        Within this of its flight altitude, the aircraft counts as airborne.
    """

    ready_timeout_s: float = 120.0
    arm_retry_s: float = 3.0
    takeoff_pitch_deg: float = 15.0
    airborne_margin_m: float = 10.0

    def __post_init__(self) -> None:
        if not (self.ready_timeout_s > 0 and self.arm_retry_s > 0):
            raise ValueError("ready_timeout_s and arm_retry_s must be > 0")
        if not 0 < self.takeoff_pitch_deg <= 45:
            raise ValueError("takeoff_pitch_deg must be in (0, 45]")
        if not self.airborne_margin_m > 0:
            raise ValueError("airborne_margin_m must be > 0")


def takeoff_run_m(alt_m: float, pitch_deg: float) -> float:
    """Ground distance (m) of a straight climb to ``alt_m`` at ``pitch_deg``."""
    return float(alt_m) / math.tan(math.radians(pitch_deg))


@dataclass
class GroundVehicle:
    """One vehicle found on the ground, and how far it has come (wall times)."""

    sysid: int
    alt_m: float
    found: float
    takeoff_seq: int = 1
    state: str = "waiting"        # waiting, ready, arming, taking-off, airborne, given-up
    why: str = ""
    uploaded: bool = False
    next_arm: float = 0.0
    arm_attempts: int = 0
    t_ready: float | None = None
    t_armed: float | None = None
    t_airborne: float | None = None
    log: list = field(default_factory=list)


class GroundStart:
    """The vehicles on the ground and what to do with each next (module docstring).

    Pure bookkeeping: :meth:`update` reads the hub's snapshots and returns what to do; the
    live run does it (arming is a blocking exchange).
    """

    def __init__(self, config: GroundStartConfig | None = None, *, arm: bool = True) -> None:
        self.config = config if config is not None else GroundStartConfig()
        self.arm = bool(arm)      # False (--no-start): its pilot arms it
        self.vehicles: dict[int, GroundVehicle] = {}

    def add(self, sysid: int, alt_m: float, now: float, *, takeoff_seq: int = 1) -> float:
        """``sysid`` is on the ground and will fly at ``alt_m``; returns its takeoff run (m).

        ``takeoff_seq``: its missions' takeoff item (1 after ArduPilot's home item, 0 on PX4).
        """
        self.vehicles[sysid] = GroundVehicle(sysid, float(alt_m), now, takeoff_seq=int(takeoff_seq))
        return takeoff_run_m(alt_m, self.config.takeoff_pitch_deg)

    def on_ground(self, sysid: int) -> bool:
        """Whether ``sysid``'s missions still begin with a takeoff."""
        g = self.vehicles.get(sysid)
        return g is not None and g.state not in ("airborne", "given-up") and g.t_armed is None

    def holding(self, sysid: int) -> bool:
        """Whether uploads to ``sysid`` wait (it is taking off, or was given up)."""
        g = self.vehicles.get(sysid)
        return g is not None and g.state in ("arming", "taking-off", "given-up")

    def uploaded(self, sysid: int) -> None:
        """Its first mission (with the takeoff) is on board."""
        if sysid in self.vehicles:
            self.vehicles[sysid].uploaded = True

    def arm_result(self, sysid: int, ok: bool, detail: str, now: float) -> None:
        """What the start (arm, AUTO, mission start) came to."""
        g = self.vehicles[sysid]
        if ok:
            g.state, g.t_armed, g.why = "taking-off", now, "taking off"
        else:
            g.state, g.next_arm, g.why = "waiting", now + self.config.arm_retry_s, f"arming refused: {detail}"

    def readiness(self, v) -> tuple[bool, str]:
        """Whether snapshot ``v`` looks ready to arm, and why not."""
        if v.gps_fix is None or v.gps_fix < 3:
            why = "no GPS fix" if v.gps_fix is None else f"GPS fix type {v.gps_fix} (3D needed)"
        elif v.sensor_ok(PREARM_BIT) is False:
            why = "pre-arm checks failing"
        else:
            return True, ""
        if v.last_text.startswith("PreArm"):
            why += f": {v.last_text}"
        return False, why

    def update(self, vehicles: dict, now: float) -> list[tuple[str, int, str]]:
        """What to do now: ``("arm", sysid, "")``, ``("airborne", sysid, "")`` or
        ``("give-up", sysid, why)``, and ``("state", sysid, text)`` for each change of state.
        """
        out = []
        for sysid, g in self.vehicles.items():
            v = vehicles.get(sysid)
            if v is None or g.state in ("airborne", "given-up"):
                continue
            before = (g.state, g.why)
            if g.state == "taking-off":
                seq_past = v.mission_seq is not None and v.mission_seq > g.takeoff_seq
                high = v.alt_rel_m is not None and v.alt_rel_m >= g.alt_m - self.config.airborne_margin_m
                if seq_past or high:
                    g.state, g.t_airborne, g.why = "airborne", now, ""
                    out.append(("airborne", sysid, ""))
            elif g.state in ("waiting", "ready"):
                if v.armed and g.uploaded:
                    g.state, g.t_armed = "taking-off", now   # armed by its pilot: it goes
                elif now - g.found > self.config.ready_timeout_s:
                    g.state = "given-up"
                    g.why = f"not armed {self.config.ready_timeout_s:.0f} s after it was found on the ground" + \
                            (f" ({g.why})" if g.why else "")
                    out.append(("give-up", sysid, g.why))
                else:
                    ready, why = self.readiness(v)
                    if ready and g.t_ready is None:
                        g.t_ready = now
                    if ready:
                        g.state = "ready"
                        if g.uploaded and self.arm and now >= g.next_arm:
                            g.state, g.why = "arming", "arming"
                            g.arm_attempts += 1
                            out.append(("arm", sysid, ""))
                        elif not g.why.startswith("arming refused"):
                            g.why = ("ready, waiting for its mission" if not g.uploaded else
                                     "ready" if self.arm else "ready, for its pilot to arm")
                    else:
                        g.state, g.why = "waiting", why
            if (g.state, g.why) != before:
                g.log.append((now, g.state, g.why))
                out.append(("state", sysid, f"{g.state}" + (f": {g.why}" if g.why and g.why != g.state else "")))
        return out

    def status(self, sysid: int) -> str | None:
        """Short words for the status line while ``sysid`` is not airborne (None: nothing to say)."""
        g = self.vehicles.get(sysid)
        if g is None or g.state == "airborne":
            return None
        return g.state.upper() + (f" {g.why}" if g.why and g.why != g.state else "")

    def summary(self) -> dict:
        """Per vehicle (by sysid, as text): state, and seconds from found to ready, armed, airborne."""
        def since(g, t):
            return None if t is None else round(t - g.found, 2)
        return {str(s): {"state": g.state, "why": g.why, "ready_s": since(g, g.t_ready),
                         "armed_s": since(g, g.t_armed), "airborne_s": since(g, g.t_airborne),
                         "arm_attempts": g.arm_attempts}
                for s, g in sorted(self.vehicles.items())}
