"""Per-run result files of a long job: one JSON file per seed, written as each finishes.

``DIR/seed-0007.json`` holds what :func:`lab.pool.run_seed_task` returned (``status`` "ok"
with ``metrics``), or a failed run (``status`` "failed" with ``error``). Each file is
written to a temporary name in the same folder and renamed (``os.replace``), so a killed
job leaves whole files only and loses at most the seeds in flight. ``DIR/job.json`` holds
the job's options: a resumed job must have the same.
"""

from __future__ import annotations

import json
import os
import re
from pathlib import Path

__all__ = ["JobMismatch", "SeedStore", "write_atomic"]

_NAME = re.compile(r"^seed-(-?\d+)\.json$")


class JobMismatch(ValueError):
    """``--resume`` into a folder of another job (another scenario or other options)."""


def write_atomic(path: Path, data: bytes | str) -> None:
    """Write ``data`` to ``path`` through a temporary file and a rename."""
    path = Path(path)
    tmp = path.with_name(f".{path.name}.{os.getpid()}.tmp")
    mode = "wb" if isinstance(data, bytes) else "w"
    with open(tmp, mode) as f:
        f.write(data)
        f.flush()
        os.fsync(f.fileno())
    os.replace(tmp, path)


class SeedStore:
    """The result files of one scenario's seeds in ``folder``."""

    def __init__(self, folder: Path) -> None:
        self.dir = Path(folder)

    def path(self, seed: int) -> Path:
        return self.dir / f"seed-{seed:04d}.json"

    def write(self, rec: dict) -> Path:
        self.dir.mkdir(parents=True, exist_ok=True)
        p = self.path(int(rec["seed"]))
        write_atomic(p, json.dumps(rec, indent=1))
        return p

    def read_all(self) -> dict[int, dict]:
        """Every whole result file: seed -> record (a damaged file is skipped: run again)."""
        out = {}
        if not self.dir.is_dir():
            return out
        for p in self.dir.iterdir():
            m = _NAME.match(p.name)
            if not m:
                continue
            try:
                rec = json.loads(p.read_text())
            except (OSError, ValueError):
                continue
            out[int(m.group(1))] = rec
        return out

    def ok(self) -> dict[int, dict]:
        """The seeds done (status "ok")."""
        return {s: r for s, r in self.read_all().items() if r.get("status") == "ok"}

    def clear(self) -> None:
        """Remove the result files and the job file (a fresh job in the same folder)."""
        if not self.dir.is_dir():
            return
        for p in self.dir.iterdir():
            if _NAME.match(p.name) or p.name in ("job.json",) or p.name.endswith(".pickle"):
                p.unlink()

    def check_job(self, job: dict, *, resume: bool) -> None:
        """Record ``job`` (the options); with ``resume``, first require the recorded one to be
        the same (:class:`JobMismatch` names the first difference)."""
        path = self.dir / "job.json"
        if resume and path.exists():
            old = json.loads(path.read_text())
            for key in sorted(set(old) | set(job)):
                if old.get(key) != job.get(key):
                    raise JobMismatch(f"{self.dir} holds a job with another {key} ({old.get(key)!r}, now "
                                      f"{job.get(key)!r}): resume it with the same options, or leave out --resume")
        self.dir.mkdir(parents=True, exist_ok=True)
        write_atomic(path, json.dumps(job, indent=1, sort_keys=True))
