"""What a simulated vehicle says about a landing (:mod:`vehicle_sim.landing`) on MAVLink.

The world hands each :class:`~vehicle_sim.landing.LandingEvent` to the aircraft's vehicle
(:meth:`vehicle_sim.mav.vehicle.Vehicle.on_landing_event`), which sends the texts below,
an ``EXTENDED_SYS_STATE`` with the new landed state, and at the disarm a HEARTBEAT with the
armed bit cleared (system status STANDBY). The texts follow the autopilots' own wording
as far as this project knows it; it was not checked against either firmware:

========== ============================== ===========================
event      ArduPlane                      PX4
========== ============================== ===========================
flare      ``Flare 3.0m`` (the height)    (none)
touchdown  ``Landed``                     ``Landing detected``
disarm     ``Throttle disarmed``          ``Disarmed by landing``
========== ============================== ===========================
"""

from __future__ import annotations

from pymavlink.dialects.v20 import ardupilotmega as mavlink

__all__ = ["LANDED_STATES", "landing_texts"]

#: ``World.landed_state`` -> ``MAV_LANDED_STATE``.
LANDED_STATES = {"on_ground": mavlink.MAV_LANDED_STATE_ON_GROUND, "in_air": mavlink.MAV_LANDED_STATE_IN_AIR,
                 "takeoff": mavlink.MAV_LANDED_STATE_TAKEOFF, "landing": mavlink.MAV_LANDED_STATE_LANDING}

_INFO = mavlink.MAV_SEVERITY_INFO
_ARDUPLANE = {"touchdown": "Landed", "disarm": "Throttle disarmed"}
_PX4 = {"touchdown": "Landing detected", "disarm": "Disarmed by landing"}


def landing_texts(kind: str, *, px4: bool, flare_alt_m: float) -> tuple[tuple[int, str], ...]:
    """``(MAV_SEVERITY, text)`` a vehicle sends for a landing event of ``kind``
    (:data:`vehicle_sim.landing.LANDING_KINDS`); ``flare_alt_m`` (m) is its height at the flare."""
    if kind == "flare":
        return () if px4 else ((_INFO, f"Flare {flare_alt_m:.1f}m"),)
    text = (_PX4 if px4 else _ARDUPLANE).get(kind)
    return () if text is None else ((_INFO, text),)
