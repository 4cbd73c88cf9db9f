"""A fence plan as MAVLink fence items (``mission_type`` FENCE), and their comparison.

ArduPlane 4.x and PX4 take a polygon fence as one item per vertex:
``MAV_CMD_NAV_FENCE_POLYGON_VERTEX_INCLUSION`` (5001) or ``..._EXCLUSION`` (5002), the
polygon's vertex count in param1, the vertex in lat/lon; a fence list has no home item,
numbering starts at 0. A fence is compared with what a vehicle returns by what it means
(command, vertex count, position), not by frame or altitude, which autopilots rewrite.
"""

from __future__ import annotations

import numpy as np

from planner.fence import FencePlan
from planner.geodesy import LocalFrame

from .items import MAV_FRAME_GLOBAL, MissionItem

__all__ = ["FENCE_EXCLUSION", "FENCE_INCLUSION", "MISSION_TYPE_FENCE", "build_fence", "fence_differs"]

MISSION_TYPE_FENCE = 1
FENCE_INCLUSION = 5001
FENCE_EXCLUSION = 5002


def build_fence(frame: LocalFrame, plan: FencePlan) -> tuple[MissionItem, ...]:
    """Fence items: the inclusion polygon first, then each exclusion rectangle.

    Parameters
    ----------
    frame : LocalFrame
        The mission's ENU origin.
    plan : planner.fence.FencePlan

    Returns
    -------
    tuple of MissionItem
        ``plan.n_vertices`` items, seq 0..n-1.
    """
    items: list[MissionItem] = []
    for command, poly in [(FENCE_INCLUSION, plan.inclusion)] + [(FENCE_EXCLUSION, p) for p in plan.exclusions]:
        poly = np.asarray(poly, dtype=float).reshape(-1, 2)
        latlon = np.atleast_2d(frame.xy_to_latlon(poly))
        for k in range(len(poly)):
            items.append(MissionItem(len(items), MAV_FRAME_GLOBAL, command, float(len(poly)), 0.0, 0.0, 0.0,
                                     float(latlon[k, 0]), float(latlon[k, 1]), 0.0))
    return tuple(items)


def fence_differs(sent, got) -> str | None:
    """None when the vehicle's fence (``got``, MissionItems) is the one sent, else what differs."""
    if len(sent) != len(got):
        return f"vehicle has {len(got)} fence items, {len(sent)} were sent"
    for a, b in zip(sent, got):
        if (a.command, int(a.param1), a.lat_e7, a.lon_e7) != (b.command, int(round(b.param1)), b.lat_e7, b.lon_e7):
            return (f"fence item {a.seq} differs: sent {a.command} of {int(a.param1)} at ({a.lat_e7}, {a.lon_e7}), "
                    f"vehicle has {b.command} of {b.param1:g} at ({b.lat_e7}, {b.lon_e7})")
    return None
