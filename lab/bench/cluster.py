"""Seeds per minute: one process, two local worker processes, a Dask LocalCluster of two.

The same seeds of one scenario (default: 20 seeds of ``scenarios/paper-random.toml``,
metrics only, as ``swarm-gcs offline`` runs every seed but the first) on each of the three
backends of :mod:`lab.pool`, timed from starting the backend (spawning its processes,
loading the kernels in each) to the last result; and whether every seed's metrics, less
the wall-clock fields (:data:`lab.pool.TIMING_FIELDS`), are the same on all three.

Targets: two local workers at least 1.8 times one; Dask within 10 % of the local pool.
The load average before and after is printed: on a shared machine the figures move with
whatever else runs.
"""

from __future__ import annotations

import argparse
import os
import resource
import sys
import time
from pathlib import Path

__all__ = ["main", "measure"]

ROOT = Path(__file__).resolve().parents[2]
SCENARIO = ROOT / "scenarios" / "paper-random.toml"


def _cpu_s() -> float:
    """CPU seconds of this process and of its children that ended (workers, once reaped)."""
    me, kids = resource.getrusage(resource.RUSAGE_SELF), resource.getrusage(resource.RUSAGE_CHILDREN)
    return me.ru_utime + me.ru_stime + kids.ru_utime + kids.ru_stime


def measure(backend, tasks, *, progress=None) -> tuple[float, float, dict[int, dict]]:
    """Wall seconds from entering ``backend`` to its last result, CPU seconds (this process
    and its worker processes, closing included), and the results by seed."""
    results: dict[int, dict] = {}

    def on_result(rec: dict) -> None:
        results[rec["seed"]] = rec
        if progress is not None:
            progress.item(f"{backend.name}: seed {rec['seed']} {rec['status']}", failed=rec["status"] != "ok")

    t0, c0 = time.perf_counter(), _cpu_s()
    with backend:
        backend.run(tasks, on_result)
        wall = time.perf_counter() - t0
    return wall, _cpu_s() - c0, results


def _match(a: dict[int, dict], b: dict[int, dict]) -> bool:
    from lab.pool import comparable

    if set(a) != set(b):
        return False
    for s in a:
        if a[s].get("status") != "ok" or b[s].get("status") != "ok":
            return False
        if comparable(a[s]["metrics"]) != comparable(b[s]["metrics"]):
            return False
    return True


def main(argv: list[str] | None = None) -> int:
    """Print the table; returns 0 (1 when the metrics differ between backends)."""
    from lab.pool import DaskBackend, LocalPool, SeedTask, SerialBackend
    from lab.progress import Progress

    p = argparse.ArgumentParser(prog="swarm-gcs bench cluster", description=__doc__.splitlines()[0])
    p.add_argument("--scenario", type=Path, default=SCENARIO)
    p.add_argument("--seeds", type=int, default=20, help="seeds 1..N (default 20)")
    p.add_argument("--duration", type=float, default=None, help="override [run] duration_s (shorter seeds)")
    p.add_argument("--no-dask", action="store_true", help="leave out the Dask LocalCluster")
    args = p.parse_args(argv)
    text = args.scenario.read_text()
    tasks = [SeedTask(key=f"seed-{s:04d}", scenario_text=text, seed=s, duration_s=args.duration)
             for s in range(1, args.seeds + 1)]
    backends = [("1 process", SerialBackend), ("2 local workers", lambda: LocalPool(2))]
    if not args.no_dask:
        try:
            import distributed  # noqa: F401
        except ImportError:
            print("Dask LocalCluster left out: the cluster extra is not installed (pip install '.[cluster]')")
        else:
            backends.append(("Dask LocalCluster, 2 workers", lambda: DaskBackend("local", local_workers=2)))
    load0 = os.getloadavg()
    print(f"{args.scenario.name}, {args.seeds} seeds, metrics only; {os.cpu_count()} cores; "
          f"load average {load0[0]:.2f} before")
    rows, results = [], []
    for name, make in backends:
        with Progress(len(tasks), stream=sys.stderr) as progress:
            wall, cpu, res = measure(make(), tasks, progress=progress)
        failed = sum(r.get("status") != "ok" for r in res.values())
        rows.append((name, wall, cpu, failed))
        results.append(res)
        print(f"  {name}: {wall:.1f} s", file=sys.stderr, flush=True)
    base = rows[0][1]
    print(f"{'backend':<30} {'wall s':>8} {'seeds/min':>10} {'vs 1':>6} {'CPU s/seed':>11} {'failed':>7} "
          f"{'metrics = 1 process':>20}")
    for (name, wall, cpu, failed), res in zip(rows, results):
        same = _match(results[0], res)
        print(f"{name:<30} {wall:>8.1f} {args.seeds / wall * 60:>10.1f} {base / wall:>5.2f}x {cpu / args.seeds:>11.2f} "
              f"{failed:>7} {'yes' if same else 'NO':>20}")
    load1 = os.getloadavg()
    print(f"load average {load1[0]:.2f} after")
    pool = rows[1][1]
    print(f"target: 2 local workers >= 1.8x one: {'met' if base / pool >= 1.8 else 'NOT met'} ({base / pool:.2f}x)")
    if len(rows) > 2:
        ratio = rows[2][1] / pool
        print(f"target: Dask within 10 % of the local pool: {'met' if ratio <= 1.10 else 'NOT met'} "
              f"({(ratio - 1) * 100:+.0f} % wall)")
    return 0 if all(_match(results[0], r) for r in results[1:]) else 1


if __name__ == "__main__":
    sys.exit(main())
