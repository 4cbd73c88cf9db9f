"""``swarm-gcs track``: both trackers over a recorded feed, one track line per scan."""

from __future__ import annotations

import json
import sys
from pathlib import Path

import numpy as np

from gcs.brain.trackers import TrackerPair
from gcs.feeds import FeedScan, FeedValidator, JsonFeedAdapter, make_adapter, recorded_chunks
from gcs.runfolder import JournalError, read_jsonl, replay_journal, track_line
from gcs.scenario import load_scenario

__all__ = ["track_recording"]


def track_recording(scenario_path: Path, data: bytes, *, feed_name: str, feed_format: str = "auto",
                    journal: Path | None = None, out: Path | None = None) -> int:
    """Track a recording; writes track lines to ``out`` (stdout by default), a summary to
    stderr; returns the exit code (0, or 2 for a recording or journal that cannot be read).

    Parameters
    ----------
    scenario_path : Path
    data : bytes
        The recording: JSON lines (feed v1, ``polar-scan``) or raw ASTERIX datablocks.
    feed_name : str
        For messages.
    feed_format : {"auto", "json", "asterix"}
    journal : Path, optional
        A live run's ``brain.jsonl``: replay its brain (the exact ``tracks.jsonl``).
    """
    scenario = load_scenario(scenario_path)
    if journal is not None:
        return _track_journal(scenario, data, journal, out)
    kind, chunks = recorded_chunks(data, kind=feed_format)
    try:
        adapter = make_adapter(scenario, feed_format=kind, validator=FeedValidator(frame=scenario.mission.area.origin))
    except ValueError as exc:
        print(f"swarm-gcs: {feed_name}: {exc}", file=sys.stderr)
        return 2
    pair = TrackerPair(scenario.tracker_agents, scenario.tracker_targets, bounds=scenario.mission.area.bounds_m,
                       rng=np.random.default_rng(scenario.run.seed), partitioned_targets=scenario.targets_partitioned)
    with _output(out) as f:
        for chunk in chunks + [None]:
            for fs in (adapter.accept(chunk) if chunk is not None else adapter.flush()):
                if not isinstance(fs, FeedScan):
                    continue        # an obstacle report: tracking needs the scans only
                scan = fs.scan
                agents, targets = pair.step(scan.t, scan.detections, polar=scan.polar)
                f.write(json.dumps(track_line(scan.t, agents, targets)) + "\n")
    rejected = ", ".join(f"{k} {v}" for k, v in sorted(adapter.rejected.items())) or "none"
    print(f"{adapter.accepted} scans tracked ({kind} recording); rejected: {rejected}", file=sys.stderr)
    return 0


def _track_journal(scenario, data: bytes, journal: Path, out: Path | None) -> int:
    """``track --journal``: the live run's brain replayed, its tracker output per scan."""
    # feed v1 and polar-scan lines alike, with the order rule of the live run.
    reader = JsonFeedAdapter(FeedValidator(frame=scenario.mission.area.origin))

    def decode(line):
        # An obstacle line goes through the validator (its order state) but is no scan.
        got = reader.accept(line)
        return got[0].scan if got and isinstance(got[0], FeedScan) else None

    try:
        # Bytes, split as the live run wrote them (str.splitlines would also split on U+2028).
        rep = replay_journal(scenario, read_jsonl(journal), data.splitlines(), decode=decode,
                             rng_factory=lambda: np.random.default_rng(scenario.run.seed), keep_estimates=True)
    except (JournalError, OSError) as exc:
        print(f"swarm-gcs: journal: {exc}", file=sys.stderr)
        return 2
    with _output(out) as f:
        for t, agents, targets, ids in rep.estimates:
            f.write(json.dumps(track_line(t, agents, targets, target_ids=ids)) + "\n")
    print(f"{rep.scans} scans replayed from the journal", file=sys.stderr)
    return 0


class _output:
    """``out`` opened for writing, or stdout (left open)."""

    def __init__(self, path: Path | None) -> None:
        self._path = path
        self._f = None

    def __enter__(self):
        self._f = open(self._path, "w", encoding="utf-8") if self._path else sys.stdout
        return self._f

    def __exit__(self, *exc) -> None:
        if self._f is not sys.stdout:
            self._f.close()
