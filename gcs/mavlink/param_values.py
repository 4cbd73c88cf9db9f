"""Parameter values on the wire: names, types, and the two encodings of ``param_value``.

``PARAM_VALUE.param_value`` and ``PARAM_SET.param_value`` are a 32-bit float whatever the
parameter's type. ArduPilot sends an integer parameter as the float of the integer
("C cast"); PX4 puts the integer's four bytes into the float unchanged ("bytewise",
``MAV_PROTOCOL_CAPABILITY_PARAM_ENCODE_BYTEWISE``), as do MAVSDK and the parameter
protocol's own definition. Which one a vehicle uses follows from its HEARTBEAT autopilot
field (:func:`bytewise_for`): C cast for ArduPilot, bytewise for every other.

Types that a 32-bit float cannot carry (``INT64``, ``UINT64``, ``REAL64``) and numbers that
are not a ``MAV_PARAM_TYPE`` are refused with a :class:`ParamValueError` that says which.
"""

from __future__ import annotations

import math
import struct
from dataclasses import dataclass

from ._pymavlink import mavlink

__all__ = ["INTEGER_TYPES", "ParamValue", "ParamValueError", "bytewise_for", "decode_value", "encode_value",
           "param_name", "type_name"]

#: Integer MAV_PARAM_TYPEs that fit in 32 bits -> (struct format, min, max).
INTEGER_TYPES = {
    mavlink.MAV_PARAM_TYPE_UINT8: ("<B", 0, 0xFF),
    mavlink.MAV_PARAM_TYPE_INT8: ("<b", -0x80, 0x7F),
    mavlink.MAV_PARAM_TYPE_UINT16: ("<H", 0, 0xFFFF),
    mavlink.MAV_PARAM_TYPE_INT16: ("<h", -0x8000, 0x7FFF),
    mavlink.MAV_PARAM_TYPE_UINT32: ("<I", 0, 0xFFFFFFFF),
    mavlink.MAV_PARAM_TYPE_INT32: ("<i", -0x80000000, 0x7FFFFFFF),
}
REAL32 = mavlink.MAV_PARAM_TYPE_REAL32
#: Valid MAV_PARAM_TYPEs that a 32-bit field cannot carry.
WIDE_TYPES = (mavlink.MAV_PARAM_TYPE_INT64, mavlink.MAV_PARAM_TYPE_UINT64, mavlink.MAV_PARAM_TYPE_REAL64)


class ParamValueError(ValueError):
    """A PARAM_VALUE the ground station cannot use (name, type or value)."""


@dataclass(frozen=True)
class ParamValue:
    """One parameter as the vehicle reported it.

    Parameters
    ----------
    name : str
        Up to 16 characters.
    value : float
        Decoded value (an integer parameter's value is integral).
    param_type : int
        ``MAV_PARAM_TYPE``.
    index : int or None
        Index in the vehicle's list; None when it was sent outside a list (``65535``).
    """

    name: str
    value: float
    param_type: int
    index: int | None = None


def type_name(param_type: int) -> str:
    """``MAV_PARAM_TYPE`` name, e.g. ``MAV_PARAM_TYPE_INT16``."""
    entry = mavlink.enums.get("MAV_PARAM_TYPE", {}).get(int(param_type))
    return entry.name if entry is not None else f"MAV_PARAM_TYPE({int(param_type)})"


def bytewise_for(autopilot: int) -> bool:
    """Whether a vehicle of this ``MAV_AUTOPILOT`` encodes integers bytewise: every one but
    ArduPilot (PX4; MAVSDK's parameter server, whose HEARTBEAT says ``GENERIC``)."""
    return int(autopilot) != mavlink.MAV_AUTOPILOT_ARDUPILOTMEGA


def param_name(raw) -> str:
    """The ``param_id`` field as text: up to 16 characters, NUL-padded when shorter."""
    if isinstance(raw, bytes | bytearray):
        raw = bytes(raw).split(b"\0", 1)[0]
        try:
            name = raw.decode("ascii")
        except UnicodeDecodeError:
            raise ParamValueError(f"parameter name {raw!r} is not ASCII") from None
    else:
        # pymavlink decodes char arrays itself, replacing bytes that are not text.
        name = str(raw).split("\0", 1)[0]
        if not name.isascii():
            raise ParamValueError(f"parameter name {name!r} is not ASCII")
    if not name or len(name) > 16 or not name.isprintable():
        raise ParamValueError(f"parameter name {name!r} is empty, longer than 16 characters or not printable")
    return name


def decode_value(raw: float, param_type: int, *, bytewise: bool) -> float:
    """The value a PARAM_VALUE means.

    Raises
    ------
    ParamValueError
        A type that is not a 32-bit ``MAV_PARAM_TYPE``; a C-cast integer that is not an
        integer of its type's range; a float that is not finite.
    """
    param_type = int(param_type)
    raw = float(raw)
    if param_type == REAL32:
        if not math.isfinite(raw):
            raise ParamValueError(f"value {raw} is not finite")
        return raw
    if param_type in WIDE_TYPES:
        raise ParamValueError(f"{type_name(param_type)} cannot be carried in PARAM_VALUE's 32-bit field")
    spec = INTEGER_TYPES.get(param_type)
    if spec is None:
        raise ParamValueError(f"param_type {param_type} is not a MAV_PARAM_TYPE")
    fmt, lo, hi = spec
    if bytewise:
        packed = struct.pack("<f", raw)
        size = struct.calcsize(fmt)
        return float(struct.unpack(fmt, packed[:size])[0])
    if not (math.isfinite(raw) and raw == round(raw) and lo <= raw <= hi):
        raise ParamValueError(f"value {raw!r} is not a {type_name(param_type)}")
    return float(raw)


def encode_value(value: float, param_type: int, *, bytewise: bool) -> float:
    """The ``param_value`` float to send for ``value`` (PARAM_SET).

    Raises
    ------
    ParamValueError
        A value that is not finite, or not an integer within an integer type's range.
    """
    param_type = int(param_type)
    value = float(value)
    if not math.isfinite(value):
        raise ParamValueError(f"value {value} is not finite")
    if param_type == REAL32:
        return value
    spec = INTEGER_TYPES.get(param_type)
    if spec is None:
        raise ParamValueError(f"cannot send a {type_name(param_type)} parameter")
    fmt, lo, hi = spec
    if value != round(value) or not lo <= value <= hi:
        raise ParamValueError(f"{value!r} is not a {type_name(param_type)} (integers {lo}..{hi})")
    if not bytewise:
        return value
    packed = struct.pack(fmt, int(value)).ljust(4, b"\0")
    return float(struct.unpack("<f", packed)[0])
