"""The live run's writer of its run folder: ``events.jsonl``, ``feed.jsonl``, ``tracks.jsonl``."""

from __future__ import annotations

import json
import time
from pathlib import Path

import numpy as np

from .jsonl import trim_partial_line

__all__ = ["RunRecorder"]


class RunRecorder:
    """Appends to ``events.jsonl``, ``feed.jsonl`` and ``tracks.jsonl`` as the run goes,
    flushed per line, so a crash loses nothing; a partial last line left by a kill is cut
    off before appending (a resumed run continues the same files).

    Parameters
    ----------
    out : Path
        The run folder (created when missing).
    wall : callable, optional
        ``wall() -> float``, Unix time stamped on every event (default ``time.time``).
    """

    def __init__(self, out: Path, *, wall=time.time) -> None:
        out = Path(out)
        out.mkdir(parents=True, exist_ok=True)
        for name in ("events.jsonl", "feed.jsonl", "tracks.jsonl"):
            trim_partial_line(out / name)
        self._wall = wall
        self.events = open(out / "events.jsonl", "a", encoding="utf-8")
        self.feed = open(out / "feed.jsonl", "ab")
        self.tracks = open(out / "tracks.jsonl", "a", encoding="utf-8")

    def event(self, kind: str, **fields) -> dict:
        """Write one event (``kind``, ``wall``, then ``fields``); returns it."""
        e = {"kind": kind, "wall": round(self._wall(), 3), **fields}
        self.events.write(json.dumps(e, default=_jsonable) + "\n")
        self.events.flush()
        return e

    def record(self, e: dict) -> dict:
        """Write a prepared event (:mod:`gcs.runfolder.events`), stamped with ``wall``."""
        kind = e["kind"]
        return self.event(kind, **{k: v for k, v in e.items() if k != "kind"})

    def scan(self, data: bytes | str) -> None:
        """One accepted scan's record, as one line."""
        data = data.strip() if isinstance(data, bytes) else data.strip().encode("utf-8", errors="surrogatepass")
        # JSON whitespace between tokens may include newlines; one scan must stay one line.
        self.feed.write(data.replace(b"\r", b" ").replace(b"\n", b" ") + b"\n")
        self.feed.flush()

    def track(self, line: dict) -> None:
        """One track line (:func:`gcs.runfolder.track_line`)."""
        self.tracks.write(json.dumps(line) + "\n")
        self.tracks.flush()

    def close(self) -> None:
        self.events.close()
        self.feed.close()
        self.tracks.close()


def _jsonable(v):
    if isinstance(v, np.ndarray):
        return v.tolist()
    if isinstance(v, (np.floating, np.integer)):
        return v.item()
    return str(v)
