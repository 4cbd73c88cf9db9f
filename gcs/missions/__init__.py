"""Missions as the ground station sends them: items in degrees, QGC WPL files, and the
check of a vehicle's mission against the one planned for it after a link comes back."""

from .items import MissionItem, build_mission, waypoint_param2
from .reconcile import Reconciler
from .wpl import write_wpl

__all__ = ["MissionItem", "Reconciler", "build_mission", "waypoint_param2", "write_wpl"]
