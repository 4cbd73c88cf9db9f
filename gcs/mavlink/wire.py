"""Mission items on the wire: :class:`gcs.missions.MissionItem` <-> ``MISSION_ITEM_INT``.

``MissionItem`` carries degrees and the float frames of ``MISSION_ITEM`` (QGC WPL); the
wire carries degE7 integers, so the frame is mapped to its ``_INT`` twin
(``GLOBAL_RELATIVE_ALT`` 3 -> 6, ``GLOBAL`` 0 -> 5, ``GLOBAL_TERRAIN_ALT`` 10 -> 11) and
back on download. Home (seq 0) stays ``MAV_FRAME_GLOBAL`` (0), as ArduPilot sends and
expects it.

Equality after a round trip is exact in wire units (:class:`WireItem`: integers for x/y,
float32 for params and z, as the message packs them), never in float degrees.
"""

from __future__ import annotations

import math
import struct
from dataclasses import dataclass

from ..missions.items import MissionItem
from ._pymavlink import mavlink

__all__ = ["FRAME_FROM_WIRE", "FRAME_TO_WIRE", "WireItem", "from_wire", "item_message", "items_match", "to_wire"]

#: Float frame of MissionItem -> the frame sent in MISSION_ITEM_INT (non-home items).
FRAME_TO_WIRE = {
    mavlink.MAV_FRAME_GLOBAL: mavlink.MAV_FRAME_GLOBAL_INT,
    mavlink.MAV_FRAME_GLOBAL_RELATIVE_ALT: mavlink.MAV_FRAME_GLOBAL_RELATIVE_ALT_INT,
    mavlink.MAV_FRAME_GLOBAL_TERRAIN_ALT: mavlink.MAV_FRAME_GLOBAL_TERRAIN_ALT_INT,
}
#: And back (a download gives the frames MissionItem uses).
FRAME_FROM_WIRE = {v: k for k, v in FRAME_TO_WIRE.items()}

_F32 = struct.Struct("<f")


def _f32(v: float) -> float:
    """The value a float field has after packing (NaN stays NaN)."""
    return _F32.unpack(_F32.pack(float(v)))[0]


@dataclass(frozen=True)
class WireItem:
    """One item as ``MISSION_ITEM_INT`` carries it (x, y in degE7)."""

    seq: int
    frame: int
    command: int
    current: int
    autocontinue: int
    param1: float
    param2: float
    param3: float
    param4: float
    x: int
    y: int
    z: float

    def key(self) -> tuple:
        """Comparable form: float32 values, NaN made comparable, ``current`` left out
        (autopilots rewrite it to mark their own current item)."""
        def c(v):
            v = _f32(v)
            return "nan" if math.isnan(v) else v
        return (self.seq, self.frame, self.command, self.autocontinue, c(self.param1), c(self.param2),
                c(self.param3), c(self.param4), self.x, self.y, c(self.z))


def to_wire(item: MissionItem) -> WireItem:
    """The wire form of one item (home keeps its frame; float frames become ``_INT``)."""
    frame = int(item.frame)
    if item.seq != 0:
        frame = FRAME_TO_WIRE.get(frame, frame)
    return WireItem(seq=int(item.seq), frame=frame, command=int(item.command), current=int(item.current),
                    autocontinue=int(item.autocontinue), param1=float(item.param1), param2=float(item.param2),
                    param3=float(item.param3), param4=float(item.param4), x=item.lat_e7, y=item.lon_e7,
                    z=float(item.alt))


def from_wire(msg) -> tuple[WireItem, MissionItem]:
    """A received ``MISSION_ITEM_INT`` (or legacy float ``MISSION_ITEM``) as both forms."""
    if msg.get_type() == "MISSION_ITEM_INT":
        x, y = int(msg.x), int(msg.y)
    else:
        x = int(round(float(msg.x) * 1e7)) if math.isfinite(float(msg.x)) else 0
        y = int(round(float(msg.y) * 1e7)) if math.isfinite(float(msg.y)) else 0
    w = WireItem(seq=int(msg.seq), frame=int(msg.frame), command=int(msg.command), current=int(msg.current),
                 autocontinue=int(msg.autocontinue), param1=float(msg.param1), param2=float(msg.param2),
                 param3=float(msg.param3), param4=float(msg.param4), x=x, y=y, z=float(msg.z))
    item = MissionItem(seq=w.seq, frame=FRAME_FROM_WIRE.get(w.frame, w.frame), command=w.command,
                       param1=w.param1, param2=w.param2, param3=w.param3, param4=w.param4,
                       lat=max(-90.0, min(90.0, x * 1e-7)), lon=max(-180.0, min(180.0, y * 1e-7)), alt=w.z,
                       current=w.current, autocontinue=w.autocontinue)
    return w, item


def item_message(w: WireItem, target_system: int, target_component: int, mission_type: int):
    """``MISSION_ITEM_INT`` for one wire item, addressed to a vehicle."""
    return mavlink.MAVLink_mission_item_int_message(
        target_system, target_component, w.seq, w.frame, w.command, w.current, w.autocontinue,
        w.param1, w.param2, w.param3, w.param4, w.x, w.y, w.z, mission_type)


def items_match(sent: list[WireItem], got: list[WireItem], *, skip_home: bool) -> str | None:
    """``None`` when ``got`` equals ``sent`` in wire units, else what differs.

    ``skip_home``: ArduPilot replaces item 0 with its own home position, so a verify
    against it compares items 1.. only.
    """
    if len(sent) != len(got):
        return f"vehicle has {len(got)} items, {len(sent)} were uploaded"
    for a, b in zip(sent, got):
        if skip_home and a.seq == 0:
            continue
        if a.key() != b.key():
            return f"item {a.seq} differs: sent {a.key()}, vehicle has {b.key()}"
    return None
