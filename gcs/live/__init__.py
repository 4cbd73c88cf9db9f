"""The live ground station: ``swarm-gcs run`` against whatever MAVLink vehicles answer.

:func:`run_live` wires the parts, each testable alone: :class:`FeedClock` (feed time for
telemetry), :class:`UploadScheduler` (one upload in flight per vehicle, the newest order
waiting), :func:`start_mission` (arm, AUTO, start), :func:`rebuild_brain` (resume),
:func:`status_line` and :func:`process_health`.
"""

from .clock import FeedClock
from .commands import flies_mission, start_mission
from .options import LiveOptions
from .resume import rebuild_brain
from .run import LiveRun, record_failed_start, run_live
from .status import STATUS_LEGEND, process_health, status_line
from .uploads import UploadOutcome, UploadScheduler

__all__ = [
    "STATUS_LEGEND",
    "FeedClock",
    "LiveOptions",
    "LiveRun",
    "UploadOutcome",
    "UploadScheduler",
    "flies_mission",
    "process_health",
    "rebuild_brain",
    "record_failed_start",
    "run_live",
    "start_mission",
    "status_line",
]
