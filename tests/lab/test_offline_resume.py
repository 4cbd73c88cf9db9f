"""``swarm-gcs offline --workers 2`` killed in the middle, then ``--resume``: the seeds done
before the kill are kept as they were (not run again), the others are run, and the summary
and the report cover every seed."""

import json
import os
import signal
import subprocess
import sys
import time
from pathlib import Path

ROOT = Path(__file__).parents[2]
SEEDS = 6


def _cli(*args):
    return [sys.executable, "-m", "lab.cli", *map(str, args)]


def _kill_group(proc):
    try:
        os.killpg(proc.pid, signal.SIGKILL)
    except ProcessLookupError:
        pass
    proc.wait(timeout=30)


def test_killed_offline_run_resumes_without_redoing_finished_seeds(write_scenario, tmp_path):
    path = write_scenario(agents=((100.0, 300.0), (100.0, 900.0)),
                          targets=((1800.0, 400.0, -3.0, 0.0), (1750.0, 850.0, 0.0, -2.0)), duration=20.0)
    out = tmp_path / "run"
    args = ("offline", path, "--seeds", SEEDS, "--workers", 2, "--out", out)
    # Its own process group: the kill takes the worker processes with it.
    proc = subprocess.Popen(_cli(*args), cwd=ROOT, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True,
                            start_new_session=True)
    try:
        deadline = time.monotonic() + 120
        while not list((out / "seeds").glob("seed-*.json")):
            assert proc.poll() is None, proc.communicate()
            assert time.monotonic() < deadline, "no seed finished in 2 minutes"
            time.sleep(0.05)
    finally:
        _kill_group(proc)
    done = {p.name: (p.stat().st_mtime_ns, p.read_text()) for p in (out / "seeds").glob("seed-*.json")}
    assert 1 <= len(done) < SEEDS, sorted(done)

    proc = subprocess.run(_cli(*args, "--resume"), cwd=ROOT, capture_output=True, text=True, timeout=300)
    assert proc.returncode == 0, proc.stderr
    assert f"resuming: {len(done)} of {SEEDS} seeds done, {SEEDS - len(done)} to run" in proc.stderr
    # One line per seed run now, none for those done before.
    lines = [ln for ln in proc.stdout.splitlines() if ln.startswith("seed ")]
    assert len(lines) == SEEDS - len(done), proc.stdout
    for name, (mtime, text) in done.items():
        p = out / "seeds" / name
        assert (p.stat().st_mtime_ns, p.read_text()) == (mtime, text), name
        assert f"seed {int(name[5:9])}:" not in proc.stdout
    assert f"over {SEEDS} seeds" in proc.stdout
    seeds = json.loads((out / "metrics.json").read_text())["seeds"]
    assert [r["seed"] for r in seeds["runs"]] == list(range(3, 3 + SEEDS))
    assert seeds["summary"]["n_runs"] == SEEDS
    for name in ("report.md", "feed.jsonl", "truth.jsonl", "events.jsonl", "truth.png"):
        assert (out / name).stat().st_size > 0, name
    assert f"{SEEDS} runs" in (out / "report.md").read_text()

    # Another job's options into the same folder: refused, nothing run.
    proc = subprocess.run(_cli(*args, "--resume", "--duration", "20"), cwd=ROOT, capture_output=True, text=True,
                          timeout=120)
    assert proc.returncode == 2 and "another duration_s" in proc.stderr
