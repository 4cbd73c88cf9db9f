"""JSON lines as a run folder keeps them: appended, flushed per line, and read back after a
kill, which can leave at most one partial last line."""

from __future__ import annotations

import json
from pathlib import Path

__all__ = ["read_jsonl", "trim_partial_line"]


def trim_partial_line(path: Path) -> int:
    """Cut a partial last line (a write killed half-way) off ``path``; bytes removed.

    Appending after a partial line would glue two records into one broken line.
    """
    path = Path(path)
    if not path.exists():
        return 0
    data = path.read_bytes()
    if not data or data.endswith(b"\n"):
        return 0
    keep = data.rfind(b"\n") + 1
    with open(path, "r+b") as f:
        f.truncate(keep)
    return len(data) - keep


def read_jsonl(path: Path) -> list[dict]:
    """The complete JSON object lines of a file (a partial or broken line is skipped)."""
    out = []
    for raw in Path(path).read_bytes().splitlines():
        try:
            obj = json.loads(raw)
        except (ValueError, RecursionError):
            continue
        if isinstance(obj, dict):
            out.append(obj)
    return out
