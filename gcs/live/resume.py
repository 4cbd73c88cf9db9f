"""``swarm-gcs run --resume``: the brain of a killed ground station, rebuilt from its run folder."""

from __future__ import annotations

from pathlib import Path

import numpy as np

from ..feeds import FeedAdapter, FeedScan, FeedValidator, JsonFeedAdapter
from ..runfolder import JOURNAL_NAME, JournalError, Replay, read_jsonl, replay_journal, trim_partial_line

__all__ = ["rebuild_brain"]


def rebuild_brain(scenario, out: Path, adapter: FeedAdapter) -> Replay:
    """The brain of the run recorded in ``out``, rebuilt from its journal and feed.

    The recorded scans go through a JSON adapter (feed v1 and ``polar-scan`` lines): the
    live one itself for a JSON feed, so its order state (last ``seq`` per sensor) refuses
    anything the killed process already accepted; an ASTERIX adapter carries on the
    recorded numbering and clock (:meth:`gcs.feeds.AsterixFeedAdapter.continue_after`).

    Parameters
    ----------
    scenario : gcs.scenario.Scenario
    out : Path
        The run folder.
    adapter : FeedAdapter
        The live run's adapter.

    Raises
    ------
    JournalError
        No journal in ``out``, or one that does not fit the feed.
    """
    out = Path(out)
    path = out / JOURNAL_NAME
    if not path.exists():
        raise JournalError(f"--resume: no {JOURNAL_NAME} in {out}")
    feed_path = out / "feed.jsonl"
    trim_partial_line(feed_path)
    lines = feed_path.read_bytes().splitlines() if feed_path.exists() else []
    seed = scenario.run.seed
    reader = adapter if isinstance(adapter, JsonFeedAdapter) else JsonFeedAdapter(FeedValidator(
        frame=scenario.mission.area.origin))

    def first_scan(line: bytes):
        got = reader.accept(line)
        # An obstacle line went through the validator (its seq counts) but is not a scan:
        # the journal's own obstacle record gives it to the brain.
        return next((fs.scan for fs in got if isinstance(fs, FeedScan)), None)

    rebuilt = replay_journal(scenario, read_jsonl(path), lines, decode=first_scan,
                             rng_factory=lambda: np.random.default_rng(seed))
    last = next((x for x in reversed(lines) if b'"polar-scan"' in x), None)
    if last is not None and hasattr(adapter, "continue_after"):
        adapter.continue_after(last)
    return rebuilt
