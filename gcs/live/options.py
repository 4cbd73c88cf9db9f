"""Options of a live run (``swarm-gcs run``, and the demo that wraps it)."""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from pathlib import Path
from typing import TYPE_CHECKING

from ..brain import BrainConfig
from ..feeds import FEED_FORMATS
from .ground_start import GroundStartConfig

if TYPE_CHECKING:
    from ..feeds.asterix import AsterixOptions

__all__ = ["ON_EXIT", "LiveOptions"]

#: What the vehicles are told when a run stops before its mission is complete.
ON_EXIT = ("leave", "loiter", "rtl")


@dataclass(frozen=True)
class LiveOptions:
    """Options of a live run.

    Parameters
    ----------
    connect : tuple of str
        MAVLink connection strings, one per link.
    out : Path
        Run folder.
    duration_s : float, optional
        Stop after this much feed time (default: the scenario's ``[run] duration_s``).
    wall_timeout_s : float, optional
        Stop after this much wall time whatever happens, discovery included (tests, demos).
    discover_s : float
        Wait at most this long (wall) for every scenario vehicle to be heard before the
        initial plan is uploaded to those that were.
    verify : bool
        Verify every upload by downloading it back.
    start_vehicles : bool
        Arm, switch to AUTO and start the mission on every vehicle after the first upload.
    feed_key : bytes, optional
        Shared feed key: scans without a valid ``mac`` are refused (:mod:`feedwire.mac`).
    resume : bool
        Continue the run recorded in ``out`` (a ground station killed mid-mission): the
        brain is rebuilt from the run's journal and feed, every vehicle's mission is
        downloaded and compared with the last one planned for it before anything is
        sent, and vehicles already armed are not started again.
    stop_on_complete : bool
        End the run when the mission is complete (off: fly on until ``duration_s``, for
        long missions and soak tests).
    health_period_s : float
        Period (wall s) of the ``health`` events: memory, threads, counters.
    status_period_s : float
        Status line period (wall s); 0 for none.
    feed_format : {"json", "asterix"}
        What the feed carries: feed v1 JSON (and recorded ``polar-scan`` lines), or a
        radar's ASTERIX CAT034/CAT048 (the scenario's ``[sensor] kind = "radar"``).
    asterix : gcs.feeds.AsterixOptions, optional
        How ASTERIX plots are grouped and decoded (default options).
    on_exit : {"leave", "loiter", "rtl"}
        When the run stops before the mission is complete (interrupted, wall timeout,
        duration, feed ended): ``"leave"`` sends nothing (each vehicle flies on with its
        mission), ``"loiter"`` and ``"rtl"`` switch every vehicle heard to that mode.
    fence : bool
        Give each vehicle the area and the obstacles as its own geofence before the first
        mission (:mod:`gcs.live.fence_setup`); off with ``--no-fence``.
    ground : GroundStartConfig
        How vehicles found on the ground are started (:mod:`gcs.live.ground_start`;
        ``--ready-timeout``).
    view : (str, int), optional
        Serve the operator view there (``--view HOST:PORT``; port 0: a free one).
    view_truth : Path, optional
        The simulator's ``truth.jsonl`` (a demo): the view shows it as a layer.
    """

    connect: tuple[str, ...]
    out: Path
    duration_s: float | None = None
    wall_timeout_s: float | None = None
    discover_s: float = 15.0
    verify: bool = False
    start_vehicles: bool = True
    status_period_s: float = 1.0
    brain: BrainConfig = field(default_factory=BrainConfig)
    feed_key: bytes | None = field(default=None, repr=False)
    resume: bool = False
    stop_on_complete: bool = True
    health_period_s: float = 10.0
    feed_format: str = "json"
    asterix: AsterixOptions | None = None
    on_exit: str = "leave"
    fence: bool = True
    ground: GroundStartConfig = GroundStartConfig()
    view: tuple[str, int] | None = None
    view_truth: Path | None = None

    def __post_init__(self) -> None:
        object.__setattr__(self, "connect", tuple(self.connect))
        object.__setattr__(self, "out", Path(self.out))
        for name in ("duration_s", "wall_timeout_s"):
            v = getattr(self, name)
            if v is not None and not (math.isfinite(v) and v > 0):
                raise ValueError(f"{name} must be a positive number of seconds, got {v!r}")
        for name in ("discover_s", "status_period_s", "health_period_s"):
            v = getattr(self, name)
            if not (math.isfinite(v) and v >= 0):
                raise ValueError(f"{name} must be >= 0 s, got {v!r}")
        if self.feed_format not in FEED_FORMATS:
            raise ValueError(f"feed_format must be one of {FEED_FORMATS}, got {self.feed_format!r}")
        if self.view is not None:
            host, port = self.view
            if not (isinstance(host, str) and host and isinstance(port, int) and 0 <= port <= 65535):
                raise ValueError(f"view must be (host, port 0-65535), got {self.view!r}")
            object.__setattr__(self, "view", (host, port))
        if self.on_exit not in ON_EXIT:
            raise ValueError(f"on_exit must be one of {ON_EXIT}, got {self.on_exit!r}")
