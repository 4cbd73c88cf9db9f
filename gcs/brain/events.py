"""What goes into the brain and what comes out: small frozen records, ENU metres, seconds."""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

__all__ = ["MissionOrder", "ReplanRecord", "ScanInput", "VehicleState"]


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
    """

    t: float
    seq: int
    detections: np.ndarray

    def __post_init__(self) -> None:
        det = np.asarray(self.detections, dtype=float).reshape(-1, 2)
        if not np.all(np.isfinite(det)) or not math.isfinite(self.t):
            raise ValueError("scan time and detections must be finite")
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
    """

    agent: int
    t: float
    waypoints: np.ndarray
    target_id: int
    reason: str
    plan_index: int


@dataclass(frozen=True)
class ReplanRecord:
    """One replan, for the event log and the report."""

    t: float
    plan_index: int
    reasons: tuple[str, ...]
    assignments: tuple[tuple[int, int], ...]   # (agent, target id)
    kept_previous: bool
    compute_s: float
