"""The simulated autopilot's parameters: ArduPlane 4.5 names and types, one store per aircraft.

No MAVLink here: :data:`PARAMS` is the table (name, ``MAV_PARAM_TYPE``, default, range,
units, meaning) and :class:`ParameterStore` holds one aircraft's values.
:mod:`vehicle_sim.mav.param_server` serves a store over MAVLink; :class:`vehicle_sim.world.World`
owns the stores (they are the autopilot's storage, so they outlive a reboot) and applies a
changed value to its aircraft.

A default is either ArduPlane's (:attr:`ParamSpec.default`) or taken from the scenario
(:attr:`ParamSpec.scenario` says where; :func:`initial_values` computes it), so that an
aircraft with no ``[[sim.vehicle_params]]`` override flies exactly as the scenario's
``[sim]`` and ``[[agents]]`` say.

Values are Python floats. Integer types hold whole numbers (a value is rounded to the
nearest integer, halves away from zero, before it is range-checked); ``REAL32`` values are
kept as given (double precision), so a scenario's default is flown exactly; on the wire
every value is a single-precision float (:func:`wire_value`).
"""

from __future__ import annotations

import math
import numbers
import struct
from collections.abc import Mapping
from dataclasses import dataclass
from typing import NamedTuple

from .guidance import DEFAULT_LOITER_RADIUS_M

__all__ = [
    "INT8",
    "INT16",
    "INT32",
    "NAMES",
    "PARAMS",
    "REAL32",
    "ParamSpec",
    "ParameterStore",
    "SetResult",
    "check_value",
    "effective_airspeed",
    "initial_values",
    "spec",
    "wire_value",
]

#: ``MAV_PARAM_TYPE`` numbers (MAVLink's common enum; kept here so this module needs no
#: MAVLink package: the tests check them against pymavlink's).
INT8, INT16, INT32, REAL32 = 2, 4, 6, 9
_INT_LIMITS = {INT8: (-(1 << 7), (1 << 7) - 1), INT16: (-(1 << 15), (1 << 15) - 1),
               INT32: (-(1 << 31), (1 << 31) - 1)}
_TYPE_NAMES = {INT8: "INT8", INT16: "INT16", INT32: "INT32", REAL32: "REAL32"}
_NAME_CHARS = frozenset("ABCDEFGHIJKLMNOPQRSTUVWXYZ0123456789_")


@dataclass(frozen=True)
class ParamSpec:
    """One parameter.

    Parameters
    ----------
    name : str
        ArduPlane's name: at most 16 characters of ``A-Z``, ``0-9`` and ``_``.
    param_type : int
        ``MAV_PARAM_TYPE``: :data:`INT8`, :data:`INT16`, :data:`INT32` or :data:`REAL32`.
    default : float
        The value without a scenario source (ArduPlane's default, or the simulator's where
        it differs, said in ``meaning``); for a scenario-derived default, the value the
        scenario's own defaults give.
    min, max : float
        Accepted range (inclusive, except ``min`` when ``min_exclusive``).
    units : str
        ArduPilot's unit name (``"m"``, ``"m/s"``, ``"deg"``, ``"s"``, ``"V"``, ``"mAh"``;
        ``""`` for none).
    meaning : str
        One line: what it is, and what the simulator does with it.
    scenario : str
        Where the default comes from when the scenario sets it (e.g. ``"[sim] wp_radius_m"``);
        ``""``: always ``default``.
    min_exclusive : bool
        ``min`` itself is refused (a forward speed must be > 0).
    """

    name: str
    param_type: int
    default: float
    min: float
    max: float
    units: str = ""
    meaning: str = ""
    scenario: str = ""
    min_exclusive: bool = False

    def __post_init__(self) -> None:
        if not 0 < len(self.name) <= 16 or not set(self.name) <= _NAME_CHARS:
            raise ValueError(f"parameter name {self.name!r} must be 1-16 characters of A-Z, 0-9, _")
        if self.param_type not in _TYPE_NAMES:
            raise ValueError(f"{self.name}: param_type must be INT8, INT16, INT32 or REAL32")
        if not (math.isfinite(self.min) and math.isfinite(self.max) and self.min <= self.max):
            raise ValueError(f"{self.name}: needs finite min <= max")
        if self.param_type in _INT_LIMITS:
            lo, hi = _INT_LIMITS[self.param_type]
            if not (lo <= self.min and self.max <= hi and self.min == int(self.min) and self.max == int(self.max)):
                raise ValueError(f"{self.name}: range must be whole numbers inside {self.type_name}")
        if check_value(self, self.default)[0] is None:
            raise ValueError(f"{self.name}: default {self.default:g} is outside its range")

    @property
    def type_name(self) -> str:
        """``"INT8"``, ``"INT16"``, ``"INT32"`` or ``"REAL32"``."""
        return _TYPE_NAMES[self.param_type]

    @property
    def integer(self) -> bool:
        return self.param_type != REAL32

    def range_text(self) -> str:
        """The range as ``[min, max]`` (``(min, max]`` when ``min`` is excluded)."""
        return f"{'(' if self.min_exclusive else '['}{self.min:g}, {self.max:g}]"


def _round_half_away(x: float) -> float:
    return math.copysign(math.floor(abs(x) + 0.5), x) + 0.0  # + 0.0: no -0.0


def check_value(s: ParamSpec, value) -> tuple[float | None, str]:
    """``value`` as ``s`` would store it, or None and why not.

    Returns
    -------
    (float or None, str)
        The value to store (an integer type's rounded to a whole number) and ``""``; or
        None and a one-line reason naming the parameter (not a number, not finite, out of
        range).
    """
    if isinstance(value, bool) or not isinstance(value, numbers.Real):
        return None, f"{s.name}: not a number"
    v = float(value)
    if not math.isfinite(v):
        return None, f"{s.name}: {v} is not a finite number"
    if s.integer:
        v = _round_half_away(v)
    if v > s.max or v < s.min or (s.min_exclusive and v == s.min):
        return None, f"{s.name} {v:g} out of range {s.range_text()}"
    return v, ""


def wire_value(value: float) -> float:
    """What ``PARAM_VALUE`` carries for ``value``: single precision, an integer as the float
    of the integer (ArduPilot's C cast, not PX4's bytewise encoding)."""
    return struct.unpack("<f", struct.pack("<f", float(value)))[0]


def _spec(name, ptype, default, lo, hi, units, meaning, *, scenario="", min_exclusive=False) -> ParamSpec:
    return ParamSpec(name, ptype, float(default), float(lo), float(hi), units, meaning, scenario, min_exclusive)


_I16 = 32767
#: The parameter table, sorted by name (that order is the MAVLink ``param_index``).
#: Ranges are ArduPlane's where it documents one, widened where the scenario allows more
#: (``WP_RADIUS`` 0, speeds up to 150 m/s) and narrowed where the simulated physics needs
#: sane values (``ROLL_LIMIT_DEG`` to ``[[agents]] bank_limit_deg``'s [5, 80]).
PARAMS: tuple[ParamSpec, ...] = tuple(sorted((
    _spec("AIRSPEED_CRUISE", REAL32, 25.0, 0.0, 150.0, "m/s",
          "cruise airspeed: the aircraft's forward speed, kept within [AIRSPEED_MIN, AIRSPEED_MAX]",
          scenario="[[agents]] speed", min_exclusive=True),
    _spec("AIRSPEED_MAX", INT16, 25, 1, 150, "m/s",
          "largest airspeed demanded (caps AIRSPEED_CRUISE); ArduPlane's 22, raised to the agent's speed",
          scenario="max(22, ceil([[agents]] speed))"),
    _spec("AIRSPEED_MIN", INT16, 9, 0, 150, "m/s",
          "smallest airspeed demanded (floors AIRSPEED_CRUISE); ArduPlane's 9, lowered to the agent's speed",
          scenario="min(9, floor([[agents]] speed))"),
    _spec("BATT_CAPACITY", INT32, 3300, 0, 1_000_000, "mAh",
          "battery capacity: the remaining % and the mAh failsafes; the pack flown is the launch value's"),
    _spec("BATT_CRT_MAH", REAL32, 0, 0, 1_000_000, "mAh", "critical failsafe below this remaining capacity, 0 off"),
    _spec("BATT_CRT_VOLT", REAL32, 0, 0, 100, "V", "critical failsafe after 10 s below this voltage, 0 off"),
    _spec("BATT_FS_CRT_ACT", INT8, 0, 0, 6, "", "critical battery failsafe action, 0 none, 1 RTL (others: RTL)"),
    _spec("BATT_FS_LOW_ACT", INT8, 0, 0, 6, "", "low battery failsafe action, 0 none, 1 RTL (others: RTL)"),
    _spec("BATT_LOW_MAH", REAL32, 0, 0, 1_000_000, "mAh", "low failsafe below this remaining capacity, 0 off"),
    _spec("BATT_LOW_VOLT", REAL32, 0, 0, 100, "V", "low failsafe after 10 s below this voltage, 0 off"),
    # 4 (analog voltage and current), ArduPlane SITL's: the battery is reported by default.
    _spec("BATT_MONITOR", INT8, 4, 0, 100, "", "battery monitor: 0 none, 3 voltage only, others voltage and current"),
    _spec("FENCE_ACTION", INT8, 1, 0, 7, "", "fence breach action, 0 report only, 1 RTL (others: RTL)"),
    _spec("FENCE_ALT_MAX", REAL32, 100, 10, 1000, "m", "fence ceiling above home (FENCE_TYPE bit 1)"),
    _spec("FENCE_ENABLE", INT8, 0, 0, 1, "", "fence enabled (also MAV_CMD_DO_FENCE_ENABLE)"),
    _spec("FENCE_MARGIN", REAL32, 2, 1, 10, "m", "distance kept from the fence (stored only: not in a plane's breach test)"),
    _spec("FENCE_RADIUS", REAL32, 300, 30, 10000, "m", "fence circle radius around home (FENCE_TYPE bit 2)"),
    _spec("FENCE_TYPE", INT8, 4, 0, 15, "", "fence types bitmask: 1 max altitude, 2 circle, 4 polygons and circles"),
    _spec("FS_GCS_ENABL", INT8, 0, 0, 3, "", "GCS heartbeat failsafe, 0 off (stored only)"),
    _spec("FS_LONG_ACTN", INT8, 0, 0, 4, "", "long failsafe action, 0 continue, 1 RTL (stored only)"),
    _spec("FS_LONG_TIMEOUT", REAL32, 5, 1, 300, "s", "long failsafe timeout (stored only)"),
    _spec("FS_SHORT_ACTN", INT8, 0, 0, 4, "", "short failsafe action (stored only)"),
    _spec("FS_SHORT_TIMEOUT", REAL32, 1.5, 1, 100, "s", "short failsafe timeout (stored only)"),
    # Landing on a NAV_LAND item (vehicle_sim.landing), ArduPlane 4.5's names and defaults.
    _spec("LAND_DISARMDELAY", INT8, 20, 0, 127, "s",
          "disarm this long after a NAV_LAND touchdown (once stopped); 0 stays armed"),
    _spec("LAND_FLARE_ALT", REAL32, 3, 0, 30, "m", "height above the ground a NAV_LAND landing flares at"),
    _spec("LAND_FLARE_SEC", REAL32, 2, 0, 10, "s",
          "time constant of the flare's height decay (and ArduPlane's time-to-ground flare trigger)"),
    _spec("NAVL1_DAMPING", REAL32, 0.75, 0.6, 1.0, "", "L1 damping ratio (L1 guidance)",
          scenario="[sim] l1_damping"),
    _spec("NAVL1_PERIOD", REAL32, 17, 1, 60, "s", "L1 period (L1 guidance)", scenario="[sim] l1_period_s"),
    _spec("ROLL_LIMIT_DEG", REAL32, 45, 5, 80, "deg",
          "bank limit: caps the L1 lateral acceleration at g tan(limit)", scenario="[[agents]] bank_limit_deg"),
    # -1, not ArduPlane's 100: the aircraft start in the altitude layers the ground station
    # gives them, and a fixed RTL altitude would bring them all to one (a real fleet sets
    # RTL_ALTITUDE per aircraft).
    _spec("RTL_ALTITUDE", REAL32, -1, -1, 5000, "m",
          "altitude above home RTL flies at; <= 0 (ArduPlane: -1) keeps the current altitude"),
    _spec("RTL_RADIUS", INT16, 0, -_I16, _I16, "m",
          "RTL circle radius, negative counter-clockwise; 0 uses WP_LOITER_RAD (read when RTL starts)"),
    _spec("SYSID_MYGCS", INT16, 255, 1, 255, "", "ground station's system id (stored only)"),
    # ArduPlane's range is [1, 255]; wider so that a world of more agents (offline, without
    # MAVLink) still has one value per agent.
    _spec("SYSID_THISMAV", INT16, 1, 1, _I16, "",
          "this vehicle's system id (stored; the simulator keeps sysid = index + 1)", scenario="agent index + 1"),
    _spec("TKOFF_ALT", INT16, 50, 0, 200, "m",
          "takeoff altitude above home of a NAV_TAKEOFF item that gives none (a ground start's AUTO takeoff)"),
    _spec("WP_LOITER_RAD", INT16, DEFAULT_LOITER_RADIUS_M, -_I16, _I16, "m",
          "loiter radius (LOITER, after the last item, RTL, NAV_LOITER_UNLIM without its own); "
          "negative counter-clockwise; the simulator's 80 (ArduPlane's 60)"),
    _spec("WP_MAX_RADIUS", INT16, 0, 0, _I16, "m", "largest waypoint acceptance distance, 0 off (stored only)"),
    _spec("WP_RADIUS", INT16, 90, 0, _I16, "m", "waypoint radius the L1 turn distance is taken from",
          scenario="[sim] wp_radius_m"),
), key=lambda s: s.name))

_BY_NAME = {s.name: s for s in PARAMS}
_INDEX = {s.name: k for k, s in enumerate(PARAMS)}
#: Every parameter name, in index order.
NAMES: tuple[str, ...] = tuple(_BY_NAME)


def spec(name: str) -> ParamSpec:
    """The spec of ``name`` (KeyError when there is none)."""
    return _BY_NAME[name]


def _scenario_defaults(scenario, index: int) -> dict[str, float]:
    """The scenario-derived defaults of agent ``index`` (see each spec's ``scenario``)."""
    agent = scenario.mission.agents[index]
    sim = scenario.sim
    return {
        "AIRSPEED_CRUISE": float(agent.speed),
        "AIRSPEED_MAX": float(max(22, math.ceil(agent.speed))),
        "AIRSPEED_MIN": float(min(9, math.floor(agent.speed))),
        "NAVL1_DAMPING": float(sim.l1_damping),
        "NAVL1_PERIOD": float(sim.l1_period_s),
        "ROLL_LIMIT_DEG": float(agent.bank_limit_deg),
        "SYSID_THISMAV": float(index + 1),
        # INT16: a fractional [sim] wp_radius_m is flown rounded, as the parameter holds it.
        "WP_RADIUS": float(sim.wp_radius_m),
    }


def initial_values(scenario, index: int) -> dict[str, float]:
    """Agent ``index``'s values at launch: defaults, the scenario's, then its
    ``[[sim.vehicle_params]]`` overrides (unchecked here: :class:`ParameterStore` checks).

    Parameters
    ----------
    scenario : vehicle_sim.scenario.SimScenario
    index : int
        0-based agent index.
    """
    values = {s.name: s.default for s in PARAMS}
    values.update(_scenario_defaults(scenario, index))
    for over in scenario.sim.vehicle_params:
        if over.agent == index:
            values.update(dict(over.values))
    return values


def effective_airspeed(values: Mapping[str, float]) -> float:
    """The forward speed flown (m/s): ``AIRSPEED_CRUISE`` within ``[AIRSPEED_MIN,
    AIRSPEED_MAX]``, as ArduPlane limits its airspeed demand (the maximum wins if they cross)."""
    return min(max(values["AIRSPEED_CRUISE"], values["AIRSPEED_MIN"]), values["AIRSPEED_MAX"])


class SetResult(NamedTuple):
    """What :meth:`ParameterStore.set` did: ``accepted``, the value now stored, and why not."""

    accepted: bool
    value: float
    reason: str


class ParameterStore:
    """One aircraft's parameter values, in :data:`PARAMS` order (sorted by name).

    Parameters
    ----------
    values : mapping name -> number, optional
        Values to start from (each checked as :meth:`set` checks; a ValueError names the
        first bad one); parameters not given start at their spec's ``default``.

    Notes
    -----
    **Departs from ArduPilot:** a value outside the spec's range, NaN or infinity is
    *refused* and the old value kept. ArduPilot stores whatever it is sent (it only
    refuses NaN); here the simulated physics needs sane values (a bank limit of 90 degrees
    is an infinite lateral acceleration, a zero speed a stopped aircraft).
    """

    def __init__(self, values: Mapping[str, float] | None = None) -> None:
        self._values = [s.default for s in PARAMS]
        for name, value in (values or {}).items():
            if name not in _INDEX:
                raise ValueError(f"unknown parameter {name!r}")
            got = self.set(name, value)
            if not got.accepted:
                raise ValueError(got.reason)

    @classmethod
    def for_agent(cls, scenario, index: int) -> ParameterStore:
        """The store of agent ``index`` at launch (:func:`initial_values`)."""
        return cls(initial_values(scenario, index))

    @property
    def count(self) -> int:
        """Number of parameters (MAVLink ``param_count``)."""
        return len(PARAMS)

    def __contains__(self, name) -> bool:
        return name in _INDEX

    def index(self, name: str) -> int:
        """``param_index`` of ``name`` (KeyError when unknown)."""
        return _INDEX[name]

    def get(self, name: str) -> float:
        """The stored value of ``name`` (KeyError when unknown)."""
        return self._values[_INDEX[name]]

    def by_index(self, k: int) -> tuple[ParamSpec, float]:
        """The spec and value at ``param_index`` ``k`` (IndexError outside ``0..count-1``)."""
        if not 0 <= k < len(PARAMS):
            raise IndexError(f"parameter index {k} outside 0..{len(PARAMS) - 1}")
        return PARAMS[k], self._values[k]

    def set(self, name: str, value) -> SetResult:
        """Store ``value`` for ``name`` if it is a finite number in range (module docstring).

        Returns
        -------
        SetResult
            ``(accepted, stored_value, reason)``: on refusal the old value and why.

        Raises
        ------
        KeyError
            ``name`` is not a parameter.
        """
        k = _INDEX[name]
        v, why = check_value(PARAMS[k], value)
        if v is None:
            return SetResult(False, self._values[k], why)
        self._values[k] = v
        return SetResult(True, v, "")

    def values(self) -> dict[str, float]:
        """Every name -> stored value, in index order."""
        return {s.name: v for s, v in zip(PARAMS, self._values)}

    def wire_values(self) -> dict[str, float]:
        """Every name -> the value ``PARAM_VALUE`` carries (:func:`wire_value`)."""
        return {s.name: wire_value(v) for s, v in zip(PARAMS, self._values)}
