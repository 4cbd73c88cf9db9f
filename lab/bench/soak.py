"""Soak: a long simulated mission with recurring faults, memory and loss figures.

Runs ``swarm-gcs demo scenarios/soak-30min.toml --keep-going`` as a child process (the
ground station and, under it, the simulator: real processes, real MAVLink and feed on
loopback) and reads its run folder afterwards:

- memory of the ground station process from its ``health`` events (resident set every
  10 s of wall time): the peak, and the growth from the first quarter of the run (after a
  warm-up) to the last quarter, as medians (target: flat within 10 %);
- scans: every scan the simulator sent, against those the ground station accepted and
  refused; a well-formed scan missing from the ground station's record counts as dropped
  (target: none);
- faults seen (link losses, reconciliations), uploads and their retries, the exit status
  (a crash is a non-zero exit or a run folder without its ``end`` record).
"""

from __future__ import annotations

import argparse
import json
import math
import os
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path

from lab.progress import Progress

__all__ = ["analyse", "main", "soak"]

ROOT = Path(__file__).resolve().parents[2]
SCENARIO = ROOT / "scenarios" / "soak-30min.toml"


def _jsonl(path: Path) -> list[dict]:
    out = []
    if not path.exists():
        return out
    for raw in path.read_bytes().splitlines():
        try:
            out.append(json.loads(raw))
        except ValueError:
            pass
    return out


def soak(*, duration_s: float, speedup: float, out: Path, scenario: Path = SCENARIO) -> dict:
    """Run one soak; the figures as a dict (see the module docstring)."""
    cmd = [sys.executable, "-m", "lab.cli", "demo", str(scenario), "--speedup", str(speedup), "--duration",
           str(duration_s), "--keep-going", "--out", str(out)]
    t0 = time.monotonic()
    deadline = t0 + duration_s / speedup + 300.0
    progress = Progress(int(math.ceil(duration_s / PROGRESS_STEP_S)), unit="sim min")
    shown = 0
    with tempfile.TemporaryFile("w+") as err:
        proc = subprocess.Popen(cmd, stdout=subprocess.DEVNULL, stderr=err, text=True, cwd=ROOT,
                                env=dict(os.environ, MAVLINK20="1"))
        try:
            while proc.poll() is None:
                if time.monotonic() > deadline:
                    proc.kill()
                    proc.wait(timeout=30)
                    break
                time.sleep(2.0)
                # The run's mission clock (its clock events, one a second): a line per
                # simulated minute flown.
                t = _mission_clock(out / "events.jsonl")
                while t is not None and shown < progress.total and t >= (shown + 1) * PROGRESS_STEP_S:
                    shown += 1
                    progress.item(f"soak: {shown * PROGRESS_STEP_S:.0f} s of {duration_s:.0f} s simulated")
        finally:
            if proc.poll() is None:
                proc.kill()
                proc.wait(timeout=30)
            t = _mission_clock(out / "events.jsonl")
            while t is not None and shown < progress.total and t >= (shown + 1) * PROGRESS_STEP_S - 1.0:
                shown += 1                              # the last minute, flown as the run ended
                progress.item(f"soak: {shown * PROGRESS_STEP_S:.0f} s of {duration_s:.0f} s simulated")
            progress.close()
        err.seek(0)
        stderr = err.read()
    return analyse(out, exit_code=proc.returncode, stderr=stderr, wall_s=time.monotonic() - t0)


#: Simulated seconds per progress step of the soak.
PROGRESS_STEP_S = 60.0


def _mission_clock(events: Path) -> float | None:
    """The latest mission time (s) of a live run's ``clock`` events, from the file's tail."""
    try:
        with open(events, "rb") as f:
            f.seek(0, os.SEEK_END)
            f.seek(max(0, f.tell() - 16384))
            tail = f.read().splitlines()
    except OSError:
        return None
    for raw in reversed(tail):
        if b'"clock"' in raw:
            try:
                return float(json.loads(raw)["t"])
            except (ValueError, KeyError, TypeError):
                continue
    return None


def analyse(out: Path, *, exit_code: int, stderr: str, wall_s: float) -> dict:
    """The soak figures of a finished run folder ``out`` (the demo's, with ``sim/`` in it)."""
    wall = wall_s
    events = _jsonl(out / "events.jsonl")
    health = [e for e in events if e["kind"] == "health" and e.get("rss_mb") is not None]
    end = next((e for e in reversed(events) if e["kind"] == "end"), None)
    rss = [e["rss_mb"] for e in health]
    q = max(1, len(rss) // 4)
    # Warm-up: imports, numba kernels and the first plans allocate in the first minute.
    warm = max(1, len(rss) // 10)
    first = statistics.median(rss[warm:warm + q]) if len(rss) > warm else None
    last = statistics.median(rss[-q:]) if rss else None
    sim_feed = (out / "sim" / "feed.jsonl").read_bytes().splitlines() if (out / "sim" / "feed.jsonl").exists() else []
    gcs_feed = set((out / "feed.jsonl").read_bytes().splitlines()) if (out / "feed.jsonl").exists() else set()
    t_end = end.get("feed_time_s") if end else None
    # Scans the simulator sent while the ground station was running (the simulator runs
    # on a little after the ground station stops).
    sent = [x for x in sim_feed if t_end is None or json.loads(x).get("t", 0.0) <= t_end]
    dropped = sum(1 for x in sent if x not in gcs_feed)
    uploads = [e for e in events if e["kind"] == "upload"]
    vehicle = [e for e in events if e["kind"] == "vehicle"]
    return {
        "sim_s": t_end, "wall_s": round(wall, 1), "exit": exit_code,
        "crashed": exit_code != 0 or end is None or "Traceback" in stderr,
        "rss_peak_mb": max((e.get("peak_rss_mb") or 0.0 for e in health), default=None),
        "rss_first_mb": first, "rss_last_mb": last,
        "rss_growth_pct": None if not first or last is None else round(100.0 * (last - first) / first, 1),
        "health_samples": len(rss),
        "scans_sent": len(sent), "scans_accepted": end.get("scans_accepted") if end else None,
        "scans_rejected": end.get("scans_rejected") if end else None, "scans_dropped": dropped,
        "uploads": len(uploads), "uploads_failed": sum(1 for u in uploads if not u.get("ok")),
        "upload_retries": sum(int(u.get("retries") or 0) for u in uploads),
        "link_lost": sum(1 for e in vehicle if e.get("event") == "LinkLost"),
        "reconciled": sum(1 for e in events if e["kind"] == "reconcile"),
        "replans": end.get("replans") if end else None,
        "completed": end.get("completed") if end else None,
        "stderr_tail": stderr[-1500:] if exit_code else "",
    }


def _table(r: dict) -> str:
    growth = "n/a" if r["rss_growth_pct"] is None else f"{r['rss_growth_pct']:+.1f} %"
    flat = r["rss_growth_pct"] is not None and abs(r["rss_growth_pct"]) <= 10.0
    rows = [
        ("simulated / wall time", f"{r['sim_s']} s / {r['wall_s']} s", ""),
        ("crashes (exit code)", f"{'yes' if r['crashed'] else 'none'} ({r['exit']})", "none"),
        ("peak RSS", f"{r['rss_peak_mb']} MB", ""),
        ("RSS first -> last quarter", f"{r['rss_first_mb']} -> {r['rss_last_mb']} MB ({growth}, "
                                      f"{r['health_samples']} samples)", "flat within 10 %: " + ("met" if flat else "NOT met")),
        ("scans sent / accepted", f"{r['scans_sent']} / {r['scans_accepted']} (refused {r['scans_rejected']})", ""),
        ("well-formed scans dropped", f"{r['scans_dropped']}", "none: " + ("met" if r["scans_dropped"] == 0 else "NOT met")),
        ("link losses detected / reconciled", f"{r['link_lost']} / {r['reconciled']}", ""),
        ("uploads (failed, retries)", f"{r['uploads']} ({r['uploads_failed']}, {r['upload_retries']})", ""),
        ("replans", f"{r['replans']}", ""),
    ]
    w = max(len(a) for a, _, _ in rows)
    v = max(len(b) for _, b, _ in rows)
    return "\n".join(f" {a:<{w}}  {b:<{v}}  {c}".rstrip() for a, b, c in rows)


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(prog="swarm-gcs bench soak", description=__doc__.splitlines()[0])
    p.add_argument("--duration", type=float, default=1800.0, help="simulated seconds (default 1800)")
    p.add_argument("--speedup", type=float, default=10.0, help="simulated seconds per wall second (default 10)")
    p.add_argument("--out", type=Path, help="run folder (default: a temporary folder, removed)")
    p.add_argument("--quick", action="store_true", help="300 simulated seconds (a smoke run)")
    args = p.parse_args(argv)
    duration = 300.0 if args.quick else args.duration
    with tempfile.TemporaryDirectory(prefix="soak-") as tmp:
        out = args.out or Path(tmp) / "run"
        r = soak(duration_s=duration, speedup=args.speedup, out=out)
    print(f"soak: {SCENARIO.name}, {duration:g} s simulated at speedup {args.speedup:g}")
    print(_table(r))
    if r["stderr_tail"]:
        print(r["stderr_tail"], file=sys.stderr)
    return 1 if r["crashed"] else 0


if __name__ == "__main__":
    sys.exit(main())
