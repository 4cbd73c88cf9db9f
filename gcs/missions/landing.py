"""A landing mission: the approach, a ``DO_LAND_START`` marker, the final, ``NAV_LAND``.

What ``[run] on_complete = "land"`` uploads to each vehicle (:mod:`gcs.live.landing` chooses
the points). Layout, with ArduPilot's home item as :func:`gcs.missions.build_mission` has it:

* seq 0 (ArduPilot only): home, ``MAV_CMD_NAV_WAYPOINT`` in ``MAV_FRAME_GLOBAL`` at the
  landing site and the origin's altitude (the autopilot keeps its own home);
* ``MAV_CMD_NAV_WAYPOINT`` items of the approach, at the flight altitude, the acceptance
  distance in param2;
* ``MAV_CMD_DO_LAND_START`` at the alignment point: the landing sequence starts here
  (ArduPlane's marker, which its ``DO_LAND_START`` command and autoland RTL jump to);
* the alignment point and the final approach point, waypoints at the flight altitude on the
  landing line, so the aircraft turns onto the final before it descends;
* ``MAV_CMD_NAV_LAND`` at the landing site, altitude 0 above home: ArduPlane and PX4 both
  glide from the previous waypoint's altitude to it, flare, and disarm after touchdown.

PX4 missions have no home item: the first approach waypoint is item 0.
"""

from __future__ import annotations

import numpy as np

from planner.geodesy import LocalFrame

from .items import MAV_CMD_NAV_WAYPOINT, MAV_FRAME_GLOBAL, MAV_FRAME_GLOBAL_RELATIVE_ALT, MissionItem

__all__ = ["MAV_CMD_DO_LAND_START", "MAV_CMD_NAV_LAND", "build_landing_mission"]

# Numbers from the MAVLink common dialect (stable across versions).
MAV_CMD_NAV_LAND = 21
MAV_CMD_DO_LAND_START = 189


def build_landing_mission(frame: LocalFrame, approach_xy, land_xy, *, alt_m: float, acceptance_m: float,
                          home_item: bool = True) -> tuple[MissionItem, ...]:
    """Mission items that fly ``approach_xy`` and land at ``land_xy``.

    Parameters
    ----------
    frame : LocalFrame
        The mission's ENU origin.
    approach_xy : array_like of shape (K, 2)
        Waypoints to fly (ENU m), K >= 2, not including where the vehicle is: the path to
        the alignment point, then the alignment point and the final approach point (the
        last two, on the landing line).
    land_xy : array_like of shape (2,)
        The landing site (ENU m).
    alt_m : float, keyword-only
        Flight altitude above home (m, > 0): every approach waypoint's.
    acceptance_m : float, keyword-only
        Each waypoint's param2 (m, in [0, 255]; 0 leaves the autopilot's own).
    home_item : bool
        False for PX4 (no home item; the first waypoint is item 0 and current).

    Returns
    -------
    tuple of MissionItem
        ``[home,] approach..., DO_LAND_START, alignment, final, NAV_LAND``.
    """
    wps = np.asarray(approach_xy, dtype=float).reshape(-1, 2)
    site = np.asarray(land_xy, dtype=float).reshape(2)
    if len(wps) < 2:
        raise ValueError("a landing approach needs at least the alignment and final approach points")
    if not alt_m > 0:
        raise ValueError("alt_m must be > 0")
    if not 0 <= acceptance_m <= 255:
        raise ValueError("acceptance_m must be in [0, 255] m")
    latlon = frame.xy_to_latlon(np.vstack([wps, site[None, :]]))
    items: list[MissionItem] = []
    if home_item:
        items.append(MissionItem(0, MAV_FRAME_GLOBAL, MAV_CMD_NAV_WAYPOINT, 0.0, 0.0, 0.0, 0.0,
                                 float(latlon[-1, 0]), float(latlon[-1, 1]), float(frame.alt0), current=1))

    def add(command: int, k: int, *, param2: float = 0.0, alt: float = float(alt_m)) -> None:
        # As build_mission: home is marked current (QGC WPL), else the first item flown.
        current = int(not home_item and not items)
        items.append(MissionItem(len(items), MAV_FRAME_GLOBAL_RELATIVE_ALT, command, 0.0, param2, 0.0, 0.0,
                                 float(latlon[k, 0]), float(latlon[k, 1]), alt, current=current))

    for k in range(len(wps)):
        if k == len(wps) - 2:
            add(MAV_CMD_DO_LAND_START, k)   # at the alignment point: the landing sequence begins
        add(MAV_CMD_NAV_WAYPOINT, k, param2=float(acceptance_m))
    add(MAV_CMD_NAV_LAND, len(wps), alt=0.0)
    return tuple(items)
