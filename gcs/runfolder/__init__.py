"""The run folder: its files, their formats, and the one writer and readers of each.

A run folder (``runs/<UTC time>/``, or ``--out DIR``) holds:

========================  ==============================================================
``scenario.toml``         the scenario flown (copied)
``feed.jsonl``            every accepted scan, one line each (feed v1, ``polar-scan``)
``tracks.jsonl``          both trackers' estimates after each scan (:mod:`.tracks`)
``events.jsonl``          decisions and what happened (:mod:`.events`)
``brain.jsonl``           the brain's input journal, live runs (:mod:`.journal`)
``metrics.json``          the run's figures; ``report.md`` and figures (:mod:`gcs.report`)
``*.tlog``                MAVLink telemetry per vehicle, live runs (:mod:`gcs.mavlink.tlog`)
``truth.jsonl``           the simulator's truth, offline runs
========================  ==============================================================
"""

from .churn import order_churn
from .events import mission_event, replan_event
from .history import read_history
from .journal import JOURNAL_NAME, JournalError, JournalWriter, Replay, replay_journal
from .jsonl import read_jsonl, trim_partial_line
from .record import RunRecord
from .recorder import RunRecorder
from .tracks import track_line
from .truth import RunTruth, find_truth, read_truth, run_truth

__all__ = [
    "JOURNAL_NAME",
    "JournalError",
    "JournalWriter",
    "Replay",
    "RunRecord",
    "RunRecorder",
    "RunTruth",
    "find_truth",
    "mission_event",
    "order_churn",
    "read_history",
    "read_jsonl",
    "read_truth",
    "replan_event",
    "replay_journal",
    "run_truth",
    "track_line",
    "trim_partial_line",
]
