"""A simulated vehicle presented as PX4 instead of ArduPlane (``[[sim.agents]] autopilot = "px4"``).

The aircraft, its guidance and its parameter store are the same as an ArduPlane-presented
one's; only what it says on MAVLink differs. This module holds everything PX4-specific so
that :mod:`vehicle_sim.mav.vehicle` only asks "which encoding?".

Identity
    HEARTBEAT ``autopilot`` ``MAV_AUTOPILOT_PX4`` (12), ``custom_mode`` in PX4's
    ``px4_custom_mode`` union: main mode in bits 16-23, sub mode in bits 24-31
    (:func:`custom_mode`). AUTOPILOT_VERSION says PX4 1.14.0 and
    ``MAV_PROTOCOL_CAPABILITY_PARAM_ENCODE_BYTEWISE``.
Modes
    The simulator's modes under PX4's names: AUTO is ``AUTO.MISSION``, LOITER and CIRCLE
    ``AUTO.LOITER``, RTL ``AUTO.RTL``, MANUAL ``MANUAL``, FBWA (a pilot's mode switch only)
    ``POSCTL``. ``MAV_CMD_DO_SET_MODE`` / ``SET_MODE`` take PX4's encoding (param1 base mode
    with the custom flag, param2 main mode, param3 sub mode) for MANUAL, AUTO.MISSION,
    AUTO.LOITER and AUTO.RTL (:func:`mode_from`); anything else is ``MAV_RESULT_DENIED``.
Parameters (:data:`PX4_PARAMS`, :class:`Px4ParamServer`)
    PX4's names for the same quantities, a **name mapping onto the ArduPlane store** (one
    store per aircraft, kept by the world): each PX4 parameter reads and writes one
    ArduPlane parameter, directly, through a table of values (an enumeration such as
    ``GF_ACTION``) or as a fraction of ``BATT_CAPACITY`` (``BAT_LOW_THR``). A ``PARAM_SET``
    is applied exactly as the ArduPlane one is. ``INT32`` values travel bytewise (the
    integer's four bytes in the float field, PX4's encoding), ``REAL32`` as floats.
Fence
    PX4 has no fence-enable switch: the fence is on while ``GF_ACTION`` is not 0 and a
    FENCE list is on board (:func:`sync_fence` keeps the store's ``FENCE_ENABLE`` so);
    ``MAV_CMD_DO_FENCE_ENABLE`` is ``MAV_RESULT_UNSUPPORTED``.
Missions
    No home item: item 0 is stored as sent and flown first (:data:`FIRST_SEQ`), so
    ``MISSION_CURRENT`` and ``MISSION_ITEM_REACHED`` count from 0 and ``MISSION_CURRENT.total``
    is the number of items.
"""

from __future__ import annotations

import math
import re
import struct
from collections.abc import Callable
from dataclasses import dataclass

from pymavlink.dialects.v20 import ardupilotmega as mavlink

from .. import params as _params
from ..modes import AUTO, CIRCLE, FBWA, LOITER, MANUAL, RTL
from .param_server import ParamServer

__all__ = ["CAPABILITY_BYTEWISE", "FIRST_SEQ", "FLIGHT_SW_VERSION", "PX4_NAMES", "PX4_PARAMS", "Px4Param",
           "Px4ParamServer", "custom_mode", "fence_wanted", "mode_from", "mode_from_custom", "px4_text",
           "sync_fence"]

#: PX4's ``px4_custom_mode`` main modes and AUTO sub modes (``px4_custom_mode.h``).
MAIN_MANUAL, MAIN_POSCTL, MAIN_AUTO = 1, 3, 4
SUB_TAKEOFF, SUB_LOITER, SUB_MISSION, SUB_RTL = 2, 3, 4, 5
#: The first mission item flown: PX4 keeps no home item in its mission.
FIRST_SEQ = 0
#: Reported as PX4 1.14.0 (release, type 255), as PX4 packs its version.
FLIGHT_SW_VERSION = (1 << 24) | (14 << 16) | (0 << 8) | 255
CAPABILITY_BYTEWISE = mavlink.MAV_PROTOCOL_CAPABILITY_PARAM_ENCODE_BYTEWISE

#: The simulator's mode (ArduPlane number) -> PX4 (main, sub). FBWA holds the heading, as
#: POSCTL does with the sticks centred; CIRCLE circles where it is, as AUTO.LOITER.
_TO_PX4 = {MANUAL: (MAIN_MANUAL, 0), FBWA: (MAIN_POSCTL, 0), AUTO: (MAIN_AUTO, SUB_MISSION),
           LOITER: (MAIN_AUTO, SUB_LOITER), CIRCLE: (MAIN_AUTO, SUB_LOITER), RTL: (MAIN_AUTO, SUB_RTL)}
#: PX4 (main, sub) a ground station may ask for -> the simulator's mode.
_FROM_PX4 = {(MAIN_AUTO, SUB_MISSION): AUTO, (MAIN_AUTO, SUB_LOITER): LOITER, (MAIN_AUTO, SUB_RTL): RTL}


def custom_mode(mode: int) -> int:
    """HEARTBEAT ``custom_mode`` of the simulator's ``mode`` in PX4's encoding."""
    main, sub = _TO_PX4[mode]
    return (main << 16) | (sub << 24)


def mode_from(main: float, sub: float) -> int | None:
    """The simulator's mode for PX4's ``main``/``sub`` mode (``MAV_CMD_DO_SET_MODE`` param2,
    param3), or None for a mode it does not fly. MANUAL ignores the sub mode (PX4 has none)."""
    if not (math.isfinite(main) and math.isfinite(sub)):
        return None
    main_i, sub_i = int(main), int(sub)
    if main_i == MAIN_MANUAL:
        return MANUAL
    return _FROM_PX4.get((main_i, sub_i))


def mode_from_custom(value: int) -> int | None:
    """:func:`mode_from` of a ``SET_MODE`` ``custom_mode`` (the union packed in 32 bits)."""
    return mode_from((int(value) >> 16) & 0xFF, (int(value) >> 24) & 0xFF)


# -- parameters ------------------------------------------------------------------------------
INT32, REAL32 = mavlink.MAV_PARAM_TYPE_INT32, mavlink.MAV_PARAM_TYPE_REAL32
_NAME_CHARS = frozenset("ABCDEFGHIJKLMNOPQRSTUVWXYZ0123456789_")


@dataclass(frozen=True)
class Px4Param:
    """One PX4 parameter, a view of one ArduPlane parameter of the store.

    Parameters
    ----------
    name : str
        PX4's name (at most 16 characters of ``A-Z``, ``0-9``, ``_``).
    param_type : int
        ``MAV_PARAM_TYPE_INT32`` or ``MAV_PARAM_TYPE_REAL32`` (PX4 has no other).
    store_name : str
        The ArduPlane parameter (:data:`vehicle_sim.params.NAMES`) that holds the value.
    min, max : float, optional
        PX4's accepted range; None: the store's range of ``store_name`` decides.
    values : tuple of (int, int)
        ``(PX4 value, ArduPlane value)`` pairs of an enumeration (``INT32`` only); a PX4
        value not in it is refused; an ArduPlane value not in it (an ArduPlane-name
        override at launch) is reported as it is.
    fraction_of : str
        The value is ``store_name / fraction_of`` (a share of the battery capacity); ``""``:
        the value itself.
    meaning : str
        One line, for the documentation.
    """

    name: str
    param_type: int
    store_name: str
    min: float | None = None
    max: float | None = None
    values: tuple[tuple[int, int], ...] = ()
    fraction_of: str = ""
    meaning: str = ""

    def __post_init__(self) -> None:
        if not 0 < len(self.name) <= 16 or not set(self.name) <= _NAME_CHARS:
            raise ValueError(f"PX4 parameter name {self.name!r} must be 1-16 characters of A-Z, 0-9, _")
        if self.param_type not in (INT32, REAL32):
            raise ValueError(f"{self.name}: param_type must be INT32 or REAL32")
        for ap in (self.store_name, self.fraction_of):
            if ap and ap not in _params.NAMES:
                raise ValueError(f"{self.name}: {ap!r} is not a parameter of the store")
        if (self.min is None) != (self.max is None):
            raise ValueError(f"{self.name}: give both min and max, or neither")
        if self.min is not None and not (math.isfinite(self.min) and math.isfinite(self.max) and self.min <= self.max):
            raise ValueError(f"{self.name}: needs finite min <= max")
        if self.values:
            if self.param_type != INT32 or self.fraction_of:
                raise ValueError(f"{self.name}: a value table needs an INT32 parameter of its own")
            px4, ap = zip(*self.values)
            if len(set(px4)) != len(px4) or len(set(ap)) != len(ap):
                raise ValueError(f"{self.name}: the value table must map one to one")
            s = _params.spec(self.store_name)
            if any(_params.check_value(s, v)[0] is None for v in ap):
                raise ValueError(f"{self.name}: a table value is outside {self.store_name}'s range")
        if self.fraction_of and self.min is None:
            raise ValueError(f"{self.name}: a fraction needs its own range")

    def value(self, store) -> float:
        """The PX4 value of this parameter in ``store`` (a :class:`~vehicle_sim.params.ParameterStore`)."""
        v = store.get(self.store_name)
        if self.values:
            back = {ap: px4 for px4, ap in self.values}
            return float(back.get(int(v), v))
        if self.fraction_of:
            whole = store.get(self.fraction_of)
            return v / whole if whole > 0 else 0.0
        return v

    def to_store(self, value: float, store) -> tuple[float | None, str]:
        """The ArduPlane value a PX4 ``value`` is stored as, or None and why not (PX4's name)."""
        if not math.isfinite(value):
            return None, f"{self.name}: {value} is not a finite number"
        if self.param_type == INT32 and value != int(value):
            return None, f"{self.name} {value:g} is not a whole number"
        # An integer in full: a C-cast value read bytewise is a large one, and should be seen so.
        shown = str(int(value)) if self.param_type == INT32 else f"{value:g}"
        if self.min is not None and not self.min <= value <= self.max:
            return None, f"{self.name} {shown} out of range [{self.min:g}, {self.max:g}]"
        if self.values:
            table = dict(self.values)
            if int(value) not in table:
                return None, f"{self.name} {shown} not one of {', '.join(str(p) for p, _ in self.values)}"
            return float(table[int(value)]), ""
        if self.fraction_of:
            whole = store.get(self.fraction_of)
            if whole <= 0 and value != 0:
                return None, f"{self.name}: battery capacity unknown"
            return value * whole, ""
        return value, ""

    def wire(self, value: float) -> float:
        """The ``param_value`` float for ``value``: an ``INT32``'s bytes unchanged (PX4's
        bytewise encoding), a ``REAL32`` as single precision."""
        if self.param_type == INT32:
            return struct.unpack("<f", struct.pack("<i", int(value)))[0]
        return _params.wire_value(value)

    def unwire(self, raw: float) -> float:
        """The value a ``PARAM_SET``'s ``param_value`` means (bytewise for ``INT32``)."""
        if self.param_type == INT32:
            return float(struct.unpack("<i", struct.pack("<f", float(raw)))[0])
        return float(raw)


def _p(name, ptype, store, meaning, lo=None, hi=None, **kw) -> Px4Param:
    return Px4Param(name, ptype, store, None if lo is None else float(lo), None if hi is None else float(hi),
                    meaning=meaning, **kw)


#: The parameters a PX4-presented vehicle serves, sorted by name (that order is the
#: ``param_index``). Ranges not given are the store's (the simulated physics' limits).
PX4_PARAMS: tuple[Px4Param, ...] = tuple(sorted((
    _p("BAT_CRIT_THR", REAL32, "BATT_CRT_MAH", "critical battery level, share of BATT_CAPACITY remaining; 0 off",
       0, 0.5, fraction_of="BATT_CAPACITY"),
    _p("BAT_LOW_THR", REAL32, "BATT_LOW_MAH", "low battery level, share of BATT_CAPACITY remaining; 0 off",
       0, 0.5, fraction_of="BATT_CAPACITY"),
    # PX4 acts at the critical level (the low one only warns, BATT_FS_LOW_ACT 0 by default):
    # 0 warning, 2 land (flown as RTL), 3 return; ArduPlane's 2 is its land too.
    _p("COM_LOW_BAT_ACT", INT32, "BATT_FS_CRT_ACT", "battery failsafe action at the critical level",
       values=((0, 0), (2, 2), (3, 1))),
    _p("COM_DISARM_LAND", REAL32, "LAND_DISARMDELAY", "auto-disarm delay after a landing (stored whole), 0 off",
       0, 127),
    _p("FW_AIRSPD_MAX", REAL32, "AIRSPEED_MAX", "largest airspeed (stored whole, as AIRSPEED_MAX)"),
    _p("FW_AIRSPD_MIN", REAL32, "AIRSPEED_MIN", "smallest airspeed (stored whole, as AIRSPEED_MIN)"),
    _p("FW_AIRSPD_TRIM", REAL32, "AIRSPEED_CRUISE", "cruise airspeed: the forward speed"),
    _p("FW_LND_FLALT", REAL32, "LAND_FLARE_ALT", "landing flare altitude above the ground"),
    _p("FW_L1_DAMPING", REAL32, "NAVL1_DAMPING", "L1 damping (L1 guidance)"),
    _p("FW_L1_PERIOD", REAL32, "NAVL1_PERIOD", "L1 period (L1 guidance)"),
    _p("FW_R_LIM", REAL32, "ROLL_LIMIT_DEG", "bank limit"),
    # 0 none keeps the fence off (FENCE_ACTION's spare 3 remembers it); 1 warning is
    # ArduPlane's report-only, 3 return its RTL; hold, terminate and land are flown as RTL.
    _p("GF_ACTION", INT32, "FENCE_ACTION", "geofence breach action; not 0 with a fence on board: the fence is on",
       values=((0, 3), (1, 0), (2, 2), (3, 1), (4, 4), (5, 5))),
    _p("MAV_SYS_ID", INT32, "SYSID_THISMAV", "this vehicle's system id (stored)", 1, 255),
    _p("MIS_TAKEOFF_ALT", REAL32, "TKOFF_ALT", "takeoff altitude of a NAV_TAKEOFF without one (stored whole)"),
    _p("NAV_ACC_RAD", REAL32, "WP_RADIUS", "waypoint acceptance radius (stored whole, as WP_RADIUS)"),
    _p("NAV_LOITER_RAD", REAL32, "WP_LOITER_RAD", "loiter radius (stored whole, as WP_LOITER_RAD)"),
    _p("RTL_RETURN_ALT", REAL32, "RTL_ALTITUDE", "RTL altitude above home; <= 0 keeps the current one"),
), key=lambda p: p.name))
_BY_NAME = {p.name: p for p in PX4_PARAMS}
_INDEX = {p.name: k for k, p in enumerate(PX4_PARAMS)}
_BY_STORE = {p.store_name: p for p in PX4_PARAMS}
#: Every PX4 name, in index order.
PX4_NAMES: tuple[str, ...] = tuple(_BY_NAME)


class Px4ParamServer(ParamServer):
    """The parameter protocol of a PX4-presented vehicle: :data:`PX4_PARAMS` over the
    ArduPlane store, PX4's bytewise encoding of ``INT32`` values (module docstring).

    Differs from :class:`~vehicle_sim.mav.param_server.ParamServer` in the names, the
    encoding, and the echo of a ``PARAM_SET``, which carries the parameter's own index
    (PX4's). ``on_change(store_name)`` is called after an accepted set (the vehicle keeps
    the fence switch in step with ``GF_ACTION``).
    """

    def __init__(self, index: int, world, mav, send: Callable, *,
                 on_change: Callable[[str], None] | None = None) -> None:
        super().__init__(index, world, mav, send)
        self._on_change = on_change

    @property
    def count(self) -> int:
        return len(PX4_PARAMS)

    def _read(self, param_index: int, name: str) -> None:
        if param_index == -1:
            if name not in _INDEX:
                self.unknown += 1
                return
            param_index = _INDEX[name]
        elif not 0 <= param_index < self.count:
            self.unknown += 1
            return
        self._send_value(param_index, param_index)

    def _set(self, name: str, value) -> None:
        p = _BY_NAME.get(name)
        if p is None:
            self.unknown += 1
            return
        got, why = p.to_store(p.unwire(value), self.store)
        if got is not None:
            res = self.world.set_parameter(self.index, p.store_name, got)
            if res.accepted and self._on_change is not None:
                self._on_change(p.store_name)
            why = "" if res.accepted else res.reason.replace(p.store_name, p.name, 1)
        if why:
            self.refused += 1
            self._send(self.mav.statustext_encode(mavlink.MAV_SEVERITY_WARNING, why[:50].encode("ascii", "replace")))
        k = _INDEX[name]
        self._send_value(k, k)

    def _send_value(self, k: int, param_index: int) -> None:
        p = PX4_PARAMS[k]
        self._send(self.mav.param_value_encode(p.name.encode("ascii"), p.wire(p.value(self.store)), p.param_type,
                                               self.count, param_index))


# -- fence ------------------------------------------------------------------------------------
def fence_wanted(store, has_fence: bool) -> bool:
    """PX4's rule: the fence is on while ``GF_ACTION`` is not 0 and a FENCE list is on board."""
    return has_fence and _BY_NAME["GF_ACTION"].value(store) != 0


def sync_fence(world, index: int, has_fence: bool) -> None:
    """Set aircraft ``index``'s ``FENCE_ENABLE`` to :func:`fence_wanted` (only when it changes,
    so a breach being flown is not reset by an unrelated set)."""
    want = 1.0 if fence_wanted(world.params[index], has_fence) else 0.0
    if world.params[index].get("FENCE_ENABLE") != want:
        world.set_parameter(index, "FENCE_ENABLE", want)


_NOTE = re.compile(r"^([A-Z0-9_]+) (-?\d+) not simulated")


def px4_text(text: str, store) -> str:
    """A STATUSTEXT of the autopilot under PX4's names: the ``"FENCE_ACTION 2 not simulated:
    RTL"`` note of an action parameter becomes ``"GF_ACTION 2 not simulated: RTL"``."""
    m = _NOTE.match(text)
    p = _BY_STORE.get(m.group(1)) if m else None
    if p is None:
        return text
    return f"{p.name} {p.value(store):g}{text[m.end(2):]}"
