"""Plans become MAVLink missions: home, waypoints, and a loiter over the target.

The same item list is written to QGC WPL files (:mod:`gcs.missions.wpl`) and uploaded over the
mission protocol, so what a user previews is what a vehicle flies.

Layout (ArduPilot's convention, which PX4 accepts too):

* seq 0: home, ``MAV_CMD_NAV_WAYPOINT`` in ``MAV_FRAME_GLOBAL`` at the agent's start
  position and the origin's altitude (ArduPilot overwrites it with its own home);
* seq 1, for an aircraft on the ground only: ``MAV_CMD_NAV_TAKEOFF`` to the flight
  altitude, the minimum pitch in param1 (ArduPlane holds its heading and climbs to it, then
  goes on to the next item);
* then ``MAV_CMD_NAV_WAYPOINT`` in ``MAV_FRAME_GLOBAL_RELATIVE_ALT``, the acceptance
  radius in param2;
* last: ``MAV_CMD_NAV_LOITER_UNLIM`` at the target (a fixed-wing cannot stop), the loiter
  radius in param3 (positive: clockwise, negative: counter-clockwise, as ArduPlane and PX4
  read it).

The plan's first waypoint is the agent's own position and is not repeated as an item.
"""

from __future__ import annotations

from dataclasses import dataclass, replace

import numpy as np

from planner.geodesy import LocalFrame

__all__ = ["MAV_CMD_NAV_LOITER_UNLIM", "MAV_CMD_NAV_TAKEOFF", "MAV_CMD_NAV_WAYPOINT", "MAV_FRAME_GLOBAL",
           "MAV_FRAME_GLOBAL_RELATIVE_ALT", "MissionItem", "build_mission", "waypoint_param2"]

# Numbers from the MAVLink common dialect (stable across versions).
MAV_CMD_NAV_WAYPOINT = 16
MAV_CMD_NAV_LOITER_UNLIM = 17
MAV_CMD_NAV_TAKEOFF = 22
MAV_FRAME_GLOBAL = 0
MAV_FRAME_GLOBAL_RELATIVE_ALT = 3
MAV_FRAME_GLOBAL_RELATIVE_ALT_INT = 6


@dataclass(frozen=True)
class MissionItem:
    """One mission item, in the units of ``MISSION_ITEM`` (degrees, metres).

    Parameters
    ----------
    seq : int
    frame : int
        ``MAV_FRAME_*``.
    command : int
        ``MAV_CMD_*``.
    param1, param2, param3, param4 : float
    lat, lon : float
        Degrees (WGS84).
    alt : float
        Metres, in the item's frame.
    current : int
        1 on the item the vehicle should fly first (QGC WPL marks home).
    autocontinue : int
    """

    seq: int
    frame: int
    command: int
    param1: float
    param2: float
    param3: float
    param4: float
    lat: float
    lon: float
    alt: float
    current: int = 0
    autocontinue: int = 1

    def __post_init__(self) -> None:
        if self.seq < 0:
            raise ValueError("seq must be >= 0")
        if not (-90.0 <= self.lat <= 90.0 and -180.0 <= self.lon <= 180.0):
            raise ValueError(f"item {self.seq}: lat/lon out of range ({self.lat}, {self.lon})")

    @property
    def lat_e7(self) -> int:
        """Latitude in degE7, as ``MISSION_ITEM_INT.x`` carries it."""
        return int(round(self.lat * 1e7))

    @property
    def lon_e7(self) -> int:
        return int(round(self.lon * 1e7))


def waypoint_param2(n_waypoints: int, *, order_acceptance_m=None, waypoint_radius_m: float | None,
                    acceptance_radius_m: float, vehicle_radius_known: bool) -> np.ndarray:
    """Each waypoint's param2 (m), the one rule for live missions, previews and offline runs.

    Parameters
    ----------
    n_waypoints : int
        W, the plan's waypoints (home and loiter included).
    order_acceptance_m : array_like of shape (W,), optional
        The plan's own (a path fitted to the flight model carries them): used as given.
    waypoint_radius_m : float or None, keyword-only
        ``[planner] waypoint_radius_m``: a scenario's override, or None for the vehicle's own.
    acceptance_radius_m : float, keyword-only
        ``[planner] acceptance_radius_m``, for a vehicle whose own radius is not known.
    vehicle_radius_known : bool, keyword-only
        Whether the vehicle's parameters were read: then 0, which tells the autopilot to use
        its own ``WP_RADIUS`` (ArduPlane: its turn distance) or ``NAV_ACC_RAD`` (PX4).

    Returns
    -------
    ndarray of shape (W,)
    """
    if order_acceptance_m is not None:
        return np.asarray(order_acceptance_m, dtype=float).reshape(-1)
    if waypoint_radius_m is not None:
        value = float(waypoint_radius_m)
    else:
        value = 0.0 if vehicle_radius_known else float(acceptance_radius_m)
    return np.full(int(n_waypoints), value)


def build_mission(frame: LocalFrame, waypoints_xy, *, alt_m: float, acceptance_radius_m: float,
                  loiter_radius_m: float | None = None, waypoint_acceptance_m=None,
                  takeoff_pitch_deg: float | None = None, home_item: bool = True,
                  loiter_direction: int = 1) -> tuple[MissionItem, ...]:
    """Mission items for one agent's plan.

    Parameters
    ----------
    frame : LocalFrame
        The mission's ENU origin.
    waypoints_xy : array_like of shape (W, 2)
        The plan's waypoints in ENU metres, from the agent's position (becomes home) to
        the target (becomes the loiter), W >= 2.
    alt_m : float, keyword-only
        Flight altitude above home (m).
    acceptance_radius_m : float, keyword-only
        Written into each waypoint's param2.
    loiter_radius_m : float, optional
        Loiter radius at the target; defaults to ``acceptance_radius_m``.
    waypoint_acceptance_m : array_like of shape (W,), optional
        Per-waypoint param2 instead of ``acceptance_radius_m`` (m, 0 to 255; 0 leaves the
        autopilot's own: ArduPlane's turn distance). Entries 0 and W - 1 are unused.
    takeoff_pitch_deg : float, optional
        For an aircraft on the ground: a ``MAV_CMD_NAV_TAKEOFF`` item to ``alt_m`` follows
        home, with this minimum climb pitch (deg, in (0, 45]).
    home_item : bool
        False for an autopilot that flies item 0 as a waypoint (PX4): no home item, the
        list starts with the takeoff or the first waypoint at seq 0.
    loiter_direction : int
        +1 clockwise (param3 positive), -1 counter-clockwise (param3 negative).

    Returns
    -------
    tuple of MissionItem
        ``W`` items: home, ``W - 2`` waypoints, the loiter (``W + 1`` with the takeoff).
    """
    wps = np.asarray(waypoints_xy, dtype=float).reshape(-1, 2)
    if len(wps) < 2:
        raise ValueError("a mission needs at least the start and the target")
    if not acceptance_radius_m > 0:
        raise ValueError("acceptance_radius_m must be > 0")
    loiter = acceptance_radius_m if loiter_radius_m is None else loiter_radius_m
    per_wp = np.full(len(wps), float(acceptance_radius_m))
    if waypoint_acceptance_m is not None:
        per_wp = np.asarray(waypoint_acceptance_m, dtype=float).reshape(-1)
        if per_wp.shape != (len(wps),) or not np.all((per_wp >= 0) & (per_wp <= 255)):
            raise ValueError(f"waypoint_acceptance_m needs {len(wps)} values in [0, 255] m")
    if loiter_direction not in (1, -1):
        raise ValueError("loiter_direction must be +1 or -1")
    if takeoff_pitch_deg is not None and not 0 < takeoff_pitch_deg <= 45:
        raise ValueError("takeoff_pitch_deg must be in (0, 45]")
    latlon = frame.xy_to_latlon(wps)
    items = [MissionItem(0, MAV_FRAME_GLOBAL, MAV_CMD_NAV_WAYPOINT, 0.0, 0.0, 0.0, 0.0,
                         float(latlon[0, 0]), float(latlon[0, 1]), float(frame.alt0), current=1)] if home_item else []
    if takeoff_pitch_deg is not None:
        # Where it is: ArduPlane takes off along its heading and ignores the position.
        items.append(MissionItem(len(items), MAV_FRAME_GLOBAL_RELATIVE_ALT, MAV_CMD_NAV_TAKEOFF,
                                 float(takeoff_pitch_deg), 0.0, 0.0, 0.0, float(latlon[0, 0]), float(latlon[0, 1]),
                                 float(alt_m), current=0 if home_item else 1))
    off = len(items) - 1
    for i in range(1, len(wps) - 1):
        items.append(MissionItem(i + off, MAV_FRAME_GLOBAL_RELATIVE_ALT, MAV_CMD_NAV_WAYPOINT,
                                 0.0, float(per_wp[i]), 0.0, 0.0,
                                 float(latlon[i, 0]), float(latlon[i, 1]), float(alt_m)))
    items.append(MissionItem(len(wps) - 1 + off, MAV_FRAME_GLOBAL_RELATIVE_ALT, MAV_CMD_NAV_LOITER_UNLIM,
                             0.0, 0.0, float(loiter_direction) * float(loiter), 0.0,
                             float(latlon[-1, 0]), float(latlon[-1, 1]), float(alt_m)))
    if not home_item and takeoff_pitch_deg is None:
        items[0] = replace(items[0], current=1)
    return tuple(items)
