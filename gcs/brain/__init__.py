"""The ground station's decisions, free of I/O: two GLMB trackers, identities, the
replan trigger and the STAT planner, stepped on feed time (see :class:`Brain`)."""

from .brain import Brain
from .config import BrainConfig
from .records import MissionOrder, ObstacleReport, ReplanRecord, ScanInput, VehicleState

__all__ = ["Brain", "BrainConfig", "MissionOrder", "ObstacleReport", "ReplanRecord", "ScanInput", "VehicleState"]
