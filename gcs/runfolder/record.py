"""What the report of a run reads: one typed record, built by the live and the offline runs."""

from __future__ import annotations

from dataclasses import dataclass

__all__ = ["RunRecord"]


@dataclass(frozen=True, eq=False)
class RunRecord:
    """A finished run, as the report sees it.

    Parameters
    ----------
    scenario : gcs.scenario.Scenario
    grid : planner.grid.OccupancyGrid
        The grid the brain planned on.
    metrics : dict
        JSON-ready metrics (``metrics.json``); an offline run's include ``ospa_series``.
    orders : tuple of gcs.brain.MissionOrder
        Every order issued, in order.
    scans : tuple of (float, ndarray of shape (K, 2), ndarray of shape (K,) of bool)
        Per scan: time (s), detections (ENU m), and which are clutter (all True in a live
        run: a feed does not say).
    estimates : tuple of dict
        Per scan: the track line (:func:`gcs.runfolder.track_line`).
    truth : tuple of dict
        Per scan, offline only: ``t``, ``agents`` (N, 2), ``agent_alive`` (N,),
        ``targets`` (M, 2), ``target_alive`` (M,).
    obstacle_entries : tuple of dict
        Offline only: the simulator's obstacle entries (``agent``, ``row``, ``col``,
        ``on_station``, ...; ``vehicle_sim.safety.ObstacleEntry``).
    """

    scenario: object
    grid: object
    metrics: dict
    orders: tuple = ()
    scans: tuple = ()
    estimates: tuple = ()
    truth: tuple = ()
    obstacle_entries: tuple = ()

    def __post_init__(self) -> None:
        if not isinstance(self.metrics, dict):
            raise TypeError("metrics must be a dict")
        for name in ("orders", "scans", "estimates", "truth", "obstacle_entries"):
            object.__setattr__(self, name, tuple(getattr(self, name)))
