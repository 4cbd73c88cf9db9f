"""What an aircraft's own parameters say about how it flies, under each firmware's names.

The planner needs five quantities of every aircraft: the distance at which it counts a
waypoint reached, its loiter radius (and direction), its cruise speed, its bank limit
(hence its turn radius), and the L1 navigation tuning that shapes its turns. ArduPlane and
PX4 keep them under different names and units; older ArduPlane releases under others
again. :func:`flight_params` reads whichever the vehicle reported.

========================  ==================================  =========================
quantity                  ArduPlane (4.5; older)              PX4
========================  ==================================  =========================
waypoint radius (m)       ``WP_RADIUS``                       ``NAV_ACC_RAD``
loiter radius (m)         ``WP_LOITER_RAD`` (< 0: anticlock)  ``NAV_LOITER_RAD``
cruise speed (m/s)        ``AIRSPEED_CRUISE``; ``TRIM_ARSPD_CM``  ``FW_AIRSPD_TRIM``
bank limit (deg)          ``ROLL_LIMIT_DEG``; ``LIM_ROLL_CD``  ``FW_R_LIM``
RTL altitude (m)          ``RTL_ALTITUDE``; ``ALT_HOLD_RTL``  ``RTL_RETURN_ALT``
L1 period (s), damping    ``NAVL1_PERIOD``, ``NAVL1_DAMPING``  ``FW_L1_PERIOD``, ``FW_L1_DAMPING``
========================  ==================================  =========================

A value that no aircraft could fly with (a speed <= 0, a bank outside 5-80 degrees, a
negative radius) is not used, and said in ``problems``.
"""

from __future__ import annotations

import math
from collections.abc import Mapping
from dataclasses import dataclass, field, fields
from types import MappingProxyType

from ._pymavlink import mavlink

__all__ = ["FlightParams", "PARAMETER_NAMES", "firmware_of", "flight_params"]

#: quantity -> ((name, scale to SI), ...) in order of preference, per firmware.
PARAMETER_NAMES = {
    "ardupilot": {
        "wp_radius_m": (("WP_RADIUS", 1.0),),
        "loiter_radius_m": (("WP_LOITER_RAD", 1.0),),
        "cruise_speed_mps": (("AIRSPEED_CRUISE", 1.0), ("TRIM_ARSPD_CM", 0.01)),
        "bank_limit_deg": (("ROLL_LIMIT_DEG", 1.0), ("LIM_ROLL_CD", 0.01)),
        "rtl_alt_m": (("RTL_ALTITUDE", 1.0), ("ALT_HOLD_RTL", 0.01)),
        "l1_period_s": (("NAVL1_PERIOD", 1.0),),
        "l1_damping": (("NAVL1_DAMPING", 1.0),),
    },
    "px4": {
        "wp_radius_m": (("NAV_ACC_RAD", 1.0),),
        "loiter_radius_m": (("NAV_LOITER_RAD", 1.0),),
        "cruise_speed_mps": (("FW_AIRSPD_TRIM", 1.0),),
        "bank_limit_deg": (("FW_R_LIM", 1.0),),
        "rtl_alt_m": (("RTL_RETURN_ALT", 1.0),),
        "l1_period_s": (("FW_L1_PERIOD", 1.0),),
        "l1_damping": (("FW_L1_DAMPING", 1.0),),
    },
}

#: quantity -> (lowest, highest) value an aircraft can fly with.
_PLAUSIBLE = {
    "wp_radius_m": (1.0, 32767.0),
    "loiter_radius_m": (1.0, 32767.0),
    "cruise_speed_mps": (1.0, 200.0),
    "bank_limit_deg": (5.0, 80.0),
    "rtl_alt_m": (0.0, 10000.0),
    "l1_period_s": (1.0, 60.0),
    "l1_damping": (0.1, 1.5),
}


@dataclass(frozen=True)
class FlightParams:
    """One aircraft's flight quantities from its parameters (None: not reported).

    Parameters
    ----------
    firmware : str
        ``ardupilot`` or ``px4`` (the names it was read with).
    wp_radius_m, loiter_radius_m : float or None
        Waypoint acceptance radius; loiter radius (positive).
    loiter_direction : int or None
        +1 clockwise, -1 anticlockwise (ArduPlane's negative ``WP_LOITER_RAD``).
    cruise_speed_mps, bank_limit_deg, rtl_alt_m, l1_period_s, l1_damping : float or None
    sources : Mapping[str, str]
        Quantity -> the parameter it came from.
    problems : tuple of str
        Values reported but not used, with the reason.
    """

    firmware: str
    wp_radius_m: float | None = None
    loiter_radius_m: float | None = None
    loiter_direction: int | None = None
    cruise_speed_mps: float | None = None
    bank_limit_deg: float | None = None
    rtl_alt_m: float | None = None
    l1_period_s: float | None = None
    l1_damping: float | None = None
    sources: Mapping[str, str] = field(default_factory=lambda: MappingProxyType({}))
    problems: tuple[str, ...] = ()

    def __post_init__(self) -> None:
        if self.firmware not in PARAMETER_NAMES:
            raise ValueError(f"firmware must be one of {sorted(PARAMETER_NAMES)}")

    def to_dict(self) -> dict:
        """A JSON-ready table (:meth:`from_dict` reads it back)."""
        out = {f.name: getattr(self, f.name) for f in fields(self)}
        out["sources"] = dict(self.sources)
        out["problems"] = list(self.problems)
        return out

    @classmethod
    def from_dict(cls, table: Mapping) -> "FlightParams":
        known = {f.name for f in fields(cls)}
        unknown = set(table) - known
        if unknown:
            raise ValueError(f"unknown flight parameter fields {sorted(unknown)}")
        kw = dict(table)
        kw["sources"] = MappingProxyType(dict(kw.get("sources") or {}))
        kw["problems"] = tuple(kw.get("problems") or ())
        return cls(**kw)

    def turn_radius_m(self, speed_mps: float | None = None) -> float | None:
        """Radius (m) of a level turn at the bank limit and ``speed_mps`` (default the cruise
        speed): ``V^2 / (g tan(bank))``; None when either is unknown."""
        v = self.cruise_speed_mps if speed_mps is None else speed_mps
        if v is None or self.bank_limit_deg is None:
            return None
        return float(v * v / (9.80665 * math.tan(math.radians(self.bank_limit_deg))))


def firmware_of(autopilot: int) -> str:
    """``px4`` for ``MAV_AUTOPILOT_PX4``, else ``ardupilot`` (the names this station knows)."""
    return "px4" if int(autopilot) == mavlink.MAV_AUTOPILOT_PX4 else "ardupilot"


def flight_params(values: Mapping[str, float], autopilot: int) -> FlightParams:
    """Read the flight quantities from a vehicle's parameters.

    Parameters
    ----------
    values : Mapping[str, float]
        Parameter name -> value, as fetched.
    autopilot : int
        The vehicle's HEARTBEAT ``autopilot`` (``MAV_AUTOPILOT``).
    """
    firmware = firmware_of(autopilot)
    got: dict[str, float] = {}
    sources: dict[str, str] = {}
    problems: list[str] = []
    for quantity, names in PARAMETER_NAMES[firmware].items():
        for name, scale in names:
            if name not in values:
                continue
            raw = float(values[name])
            value = raw * scale
            if quantity == "loiter_radius_m":
                value = abs(value)
            if quantity == "rtl_alt_m" and raw < 0:
                break   # -1: RTL keeps the altitude it has; no fixed altitude to know
            lo, hi = _PLAUSIBLE[quantity]
            if not (math.isfinite(value) and lo <= value <= hi):
                problems.append(f"{name} = {raw:g}: not used (outside {lo:g}..{hi:g} {_unit(quantity)})")
                break
            got[quantity] = value
            sources[quantity] = name
            if quantity == "loiter_radius_m":
                got["loiter_direction"] = -1 if raw < 0 else 1
            break
    return FlightParams(firmware=firmware, sources=MappingProxyType(sources), problems=tuple(problems), **got)


def _unit(quantity: str) -> str:
    return quantity.rsplit("_", 1)[-1].replace("mps", "m/s")
