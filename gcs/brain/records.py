"""What goes into the brain and what comes out: small frozen records, ENU metres, seconds.

Inputs: :class:`ScanInput` (with :class:`PolarPlots` for a radar), :class:`VehicleState`
(telemetry). Outputs: :class:`MissionOrder`, :class:`ReplanRecord`.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

__all__ = ["MissionOrder", "PolarPlots", "ReplanRecord", "ScanInput", "VehicleState"]


@dataclass(frozen=True, eq=False)
class PolarPlots:
    """A radar's plots as it measured them, for the trackers' range-bearing model.

    Parameters
    ----------
    sensor_xy : ndarray of shape (2,)
        The radar in the mission's ENU frame (m).
    range_m : ndarray of shape (K,)
        Ground range of each plot from the radar (m, in the mission plane).
    azimuth_rad : ndarray of shape (K,)
        Azimuth of each plot from the radar, clockwise from the mission frame's north (rad).
    sigma_range_m, sigma_azimuth_rad : float
        The radar's noise standard deviations (m, rad).
    """

    sensor_xy: np.ndarray
    range_m: np.ndarray
    azimuth_rad: np.ndarray
    sigma_range_m: float
    sigma_azimuth_rad: float

    def __post_init__(self) -> None:
        xy = np.asarray(self.sensor_xy, dtype=float).reshape(2)
        rng = np.asarray(self.range_m, dtype=float).reshape(-1)
        az = np.asarray(self.azimuth_rad, dtype=float).reshape(-1)
        if rng.shape != az.shape:
            raise ValueError("range_m and azimuth_rad must have the same length")
        if not (np.all(np.isfinite(xy)) and np.all(np.isfinite(rng)) and np.all(np.isfinite(az))):
            raise ValueError("polar plots must be finite")
        if np.any(rng < 0):
            raise ValueError("ranges must be >= 0")
        for name in ("sigma_range_m", "sigma_azimuth_rad"):
            v = float(getattr(self, name))
            if not (math.isfinite(v) and v > 0):
                raise ValueError(f"{name} must be finite and > 0")
            object.__setattr__(self, name, v)
        for name, v in (("sensor_xy", xy), ("range_m", rng), ("azimuth_rad", az)):
            v.setflags(write=False)
            object.__setattr__(self, name, v)

    def __len__(self) -> int:
        return int(self.range_m.shape[0])

    @property
    def measurements(self) -> np.ndarray:
        """``[range_m, azimuth_rad]`` rows, shape (K, 2)."""
        return np.stack([self.range_m, self.azimuth_rad], axis=1)

    def cartesian(self) -> np.ndarray:
        """The plots in the mission's ENU frame, shape (K, 2) (m)."""
        return np.stack([self.sensor_xy[0] + self.range_m * np.sin(self.azimuth_rad),
                         self.sensor_xy[1] + self.range_m * np.cos(self.azimuth_rad)], axis=1)


@dataclass(frozen=True, eq=False)
class ObstacleReport:
    """An obstacle that appeared during the mission (issue: pop-up obstacles), in the
    mission's ENU frame: a no-fly rectangle from the feed or the operator.

    Parameters
    ----------
    t : float
        When it was reported (s, feed time).
    rect_m : ndarray of shape (4,)
        ``[x0, y0, x1, y1]`` ENU metres, ``x0 < x1`` and ``y0 < y1``; every grid cell it
        overlaps becomes blocked.
    source : str
        ``"feed"`` or ``"operator"``.
    name : str
        The reporter's id for it (``id`` of a feed message, the operator command's id).
    """

    t: float
    rect_m: np.ndarray
    source: str = "feed"
    name: str = ""

    def __post_init__(self) -> None:
        r = np.array(self.rect_m, dtype=float).reshape(-1)
        if r.shape != (4,) or not np.all(np.isfinite(r)) or not (r[0] < r[2] and r[1] < r[3]):
            raise ValueError(f"rect_m must be [x0, y0, x1, y1] with x0 < x1 and y0 < y1, got {self.rect_m!r}")
        if not math.isfinite(self.t):
            raise ValueError("t must be finite")
        if self.source not in ("feed", "operator"):
            raise ValueError(f"source must be 'feed' or 'operator', got {self.source!r}")
        r.setflags(write=False)
        object.__setattr__(self, "rect_m", r)


@dataclass(frozen=True, eq=False)
class ScanInput:
    """One accepted sensor scan, already in the mission's ENU frame.

    Parameters
    ----------
    t : float
        Scan time (s), the sensor's clock.
    seq : int
    detections : ndarray of shape (K, 2)
        ENU metres.
    polar : PolarPlots, optional
        The same detections as a radar measured them (row for row); the trackers then
        fuse them with the range-bearing model instead of as positions.
    """

    t: float
    seq: int
    detections: np.ndarray
    polar: PolarPlots | None = None

    def __post_init__(self) -> None:
        det = np.asarray(self.detections, dtype=float).reshape(-1, 2)
        if not np.all(np.isfinite(det)) or not math.isfinite(self.t):
            raise ValueError("scan time and detections must be finite")
        if self.polar is not None and len(self.polar) != det.shape[0]:
            raise ValueError("polar plots and detections must have the same length")
        det.setflags(write=False)
        object.__setattr__(self, "detections", det)


@dataclass(frozen=True)
class VehicleState:
    """Telemetry of one vehicle (``GLOBAL_POSITION_INT`` converted to ENU).

    Parameters
    ----------
    agent : int
        Agent index (MAVLink sysid - 1).
    t : float
        Time of the report on the feed's clock (s).
    x, y : float
        ENU position (m).
    heading : float
        Radians clockwise from north.
    """

    agent: int
    t: float
    x: float
    y: float
    heading: float


@dataclass(frozen=True, eq=False)
class MissionOrder:
    """A mission the brain wants a vehicle to fly.

    Parameters
    ----------
    agent : int
    t : float
        Feed time of the decision (s).
    waypoints : ndarray of shape (W, 2)
        ENU metres; ``waypoints[0]`` is the vehicle's estimated position (mission item 0,
        home), ``waypoints[1]`` a lead point ahead of it on its heading, the last one the
        aim point (the target, or where it will be met), to be loitered over.
    target_id : int
        The brain's stable id of the target.
    reason : str
        Why this order was issued (the log line).
    plan_index : int
        Which plan this order belongs to (0: the initial plan).
    flyable : bool or None
        Whether the planner found the waypoints flyable at the vehicle's turn radius from
        its heading (:func:`planner.flyable.check_flyable`); None when not checked.
    not_flyable : str
        Why not (the legs and the cells they enter), when ``flyable`` is False.
    caution : str
        When ``flyable`` is True: the legs whose predicted track, or the loiter's entry and
        circle, keep out of the blocked cells by less than the flight model's margin (the
        aircraft may graze the cell named); ``""`` when none does.
    loiter_radius_m : float or None
        Radius of the loiter over the target (m); None: the mission's default. The
        loiter's centre is ``waypoints[-1]``, which may sit beside the aim point to keep
        the circle off blocked cells (:func:`planner.loiter.plan_loiter`).
    loiter_note : str
        Why the loiter is not clear (blocked cells under it, its predicted entry into
        them, or another loiter too close at this altitude), when it is not.
    loiter_direction : int
        +1 clockwise (MAVLink ``NAV_LOITER_UNLIM`` param3 positive), -1 counter-clockwise
        (param3 negative).
    loiter_clearance_m : float or None
        The margin (m) the loiter's predicted entry and circle keep from blocked cells
        (:attr:`planner.loiter.LoiterPlan.clearance_m`); None when not predicted.
    acceptance_m : ndarray of shape (W,) or None
        Per-waypoint acceptance distances (m; MAVLink ``param2``, 0: the autopilot's own
        turn distance) fitted to the L1 flight model (``path_model = "fitted"``); None:
        the scenario's ``acceptance_radius_m`` on every waypoint.
    """

    agent: int
    t: float
    waypoints: np.ndarray
    target_id: int
    reason: str
    plan_index: int
    flyable: bool | None = None
    not_flyable: str = ""
    caution: str = ""
    loiter_radius_m: float | None = None
    loiter_note: str = ""
    acceptance_m: np.ndarray | None = None
    loiter_direction: int = 1
    loiter_clearance_m: float | None = None


@dataclass(frozen=True)
class ReplanRecord:
    """One replan, for the event log and the report."""

    t: float
    plan_index: int
    reasons: tuple[str, ...]
    assignments: tuple[tuple[int, int], ...]   # (agent, target id)
    kept_previous: bool
    compute_s: float
