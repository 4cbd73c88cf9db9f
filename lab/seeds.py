"""``swarm-gcs offline``: one scenario over consecutive seeds, a summary and a report.

The first seed is flown in this process with its history: its run folder (``feed.jsonl``,
``truth.jsonl``, ``events.jsonl``, the figures) is the one the report shows, as with one
seed. The other seeds run on a backend of :mod:`lab.pool` (``--workers K`` local processes,
default one per core, or ``--scheduler ADDRESS`` for Dask) while it flies, metrics only.
Each seed's result is written as it finishes, ``OUT/seeds/seed-0007.json``
(:mod:`lab.store`); ``--resume`` runs only the seeds without one, and the summary and the
report cover every seed either way. A seed that failed twice is recorded as failed, counted
in the summary, and makes the exit code 1.
"""

from __future__ import annotations

import hashlib
import pickle
import sys
import threading
from pathlib import Path

from gcs.report import write_report
from gcs.scenario import load_scenario

from .offline import run_offline, summarise_runs, write_run_folder
from .pool import SeedTask, SerialBackend, make_backend
from .progress import Progress
from .store import JobMismatch, SeedStore, write_atomic

__all__ = ["run_offline_command", "seed_line", "unknown_targets_line"]


def seed_line(seed: int, rec: dict) -> str:
    """The printed line of one seed's result (see :func:`lab.pool.run_seed_task`)."""
    if rec.get("status") != "ok":
        return f"seed {seed}: FAILED ({rec.get('error')})"
    m = rec["metrics"]
    done = f"completed in {m['t_complete_s']:.0f} s" if m["completed"] else "NOT completed"
    line = (f"seed {seed}: {done}, {m['replans']} replans, target OSPA {m['targets']['ospa_mean_m']:.1f} m, "
            f"brain {m['brain_s_per_scan_median'] * 1e3:.1f} ms/scan, RTF {m['real_time_factor']}")
    tm = rec.get("truth_metrics")
    if tm is not None:
        line += f"; truth-planned: {format(tm['t_complete_s'], '.0f') + ' s' if tm['completed'] else 'NOT completed'}"
    return line


def _metrics(run) -> dict:
    return {key: v for key, v in run.metrics.items() if key != "ospa_series"}


def run_offline_command(scenario_path: Path, *, seeds: int, first_seed: int | None, brain_config, duration_s,
                        truth_planning: bool, out: Path, workers: int | None = 1, scheduler: str | None = None,
                        resume: bool = False) -> int:
    """Run the seeds, print one line per seed and the summary, write the run folder of the
    first seed with the report over all; returns the exit code (0; 1 when a seed failed;
    2 when ``resume`` finds another job's results in ``out``)."""
    scenario_path, out = Path(scenario_path), Path(out)
    scenario = load_scenario(scenario_path)
    text = scenario_path.read_text()
    first = scenario.run.seed if first_seed is None else first_seed
    seed_list = [first + k for k in range(seeds)]
    store = SeedStore(out / "seeds")
    job = {"scenario_sha256": hashlib.sha256(text.encode()).hexdigest(), "duration_s": duration_s,
           "truth_planning": truth_planning, "brain_config": repr(brain_config)}
    done = {s: r for s, r in store.ok().items() if s in seed_list} if resume else {}
    record_path = store.dir / f"seed-{first:04d}.record.pickle"
    shown = _load_record(record_path) if first in done else None
    todo = [s for s in seed_list if s not in done and s != first]
    tasks = [SeedTask(key=f"seed-{s:04d}", scenario_text=text, seed=s, brain_config=brain_config,
                      duration_s=duration_s, truth_planning=truth_planning, local_numba_cache=bool(scheduler)
                      and scheduler != "local")
             for s in todo]
    # The backend's requirements (the cluster extra) first, the job's folder after.
    backend = make_backend(workers=workers, scheduler=scheduler, n_tasks=len(tasks))
    if not resume:
        store.clear()
    try:
        store.check_job(job, resume=resume)
    except JobMismatch as exc:
        print(f"swarm-gcs: {exc}", file=sys.stderr)
        return 2
    if resume and done:
        print(f"resuming: {len(done)} of {len(seed_list)} seeds done, {len(seed_list) - len(done)} to run",
              file=sys.stderr)
    first_needed = shown is None
    if isinstance(backend, SerialBackend):
        print(f"{len(tasks) + first_needed} seeds to run, one after another in this process", file=sys.stderr)
    else:
        print(f"{len(tasks) + first_needed} seeds to run: {len(tasks)} on {backend.name}"
              + (", the first (with its run folder) in this process beside them" if first_needed else ""),
              file=sys.stderr)
    lock = threading.Lock()
    with Progress(len(seed_list), done=len(done)) as progress:
        def on_result(rec: dict) -> None:
            with lock:
                store.write(rec)
                progress.item(seed_line(rec["seed"], rec), failed=rec["status"] != "ok")

        def fly_first() -> None:
            nonlocal shown
            r = run_offline(scenario_path, seed=first, brain_config=brain_config, duration_s=duration_s,
                            keep_history=True)
            rec = {"key": f"seed-{first:04d}", "seed": first, "status": "ok", "metrics": _metrics(r), "attempts": 1}
            if truth_planning:
                rec["truth_metrics"] = _metrics(run_offline(scenario_path, seed=first, brain_config=brain_config,
                                                            duration_s=duration_s, truth_planning=True,
                                                            keep_history=False))
            write_run_folder(r, out, scenario_path)
            shown = r.record()
            write_atomic(record_path, pickle.dumps(shown, protocol=pickle.HIGHEST_PROTOCOL))
            on_result(rec)

        with backend:
            _run(backend, tasks, on_result, fly_first if first_needed else None)
    return _finish(store, seed_list, shown, out, scenario_path, truth_planning)


def _run(backend, tasks, on_result, fly_first) -> None:
    """``fly_first`` in this thread while the backend runs ``tasks`` in another (one after
    the other when the backend is this process)."""
    if isinstance(backend, SerialBackend) or not tasks:
        if fly_first is not None:
            fly_first()
        backend.run(tasks, on_result)
        return
    errors: list[BaseException] = []

    def consume() -> None:
        try:
            backend.run(tasks, on_result)
        except BaseException as exc:   # noqa: BLE001 - raised again in the caller's thread
            errors.append(exc)

    worker = threading.Thread(target=consume, name="seeds", daemon=True)
    worker.start()
    try:
        if fly_first is not None:
            fly_first()
        while worker.is_alive():
            worker.join(0.2)
    except BaseException:
        backend.cancel()
        worker.join(30.0)
        raise
    if errors:
        raise errors[0]


def _load_record(path: Path):
    try:
        return pickle.loads(path.read_bytes())
    except (OSError, pickle.UnpicklingError, EOFError, AttributeError):
        return None


def _finish(store: SeedStore, seed_list, shown, out: Path, scenario_path: Path, truth_planning: bool) -> int:
    recs = store.read_all()
    ok = [recs[s] for s in seed_list if s in recs and recs[s].get("status") == "ok"]
    failed = [{"seed": s, "error": recs[s].get("error")} for s in seed_list
              if s in recs and recs[s].get("status") != "ok"]
    missing = [s for s in seed_list if s not in recs]
    runs = [r["metrics"] for r in ok]
    summary = {"runs": runs, "summary": summarise_runs(runs)}
    if failed:
        summary["failed"] = failed
    if truth_planning:
        truth_runs = [r["truth_metrics"] for r in ok]
        summary["truth_runs"] = truth_runs
        summary["truth_summary"] = summarise_runs(truth_runs)
        ratios = [a["t_complete_s"] / b["t_complete_s"] for a, b in zip(runs, truth_runs)
                  if a["completed"] and b["completed"] and b["t_complete_s"]]
        summary["price_of_uncertainty"] = float(sum(ratios) / len(ratios)) if ratios else None
    report = write_report(shown, out, seeds_summary=summary, title=f"Offline run: {scenario_path.stem}")
    s = summary["summary"]
    rate = "n/a" if s["completion_rate"] is None else f"{s['completion_rate']:.0%}"
    line = f"completion {rate} over {s['n_runs']} seeds; median time to complete {s['t_complete_s']['median']} s"
    if failed:
        line += f"; {len(failed)} failed (seeds {', '.join(str(f['seed']) for f in failed)})"
    if missing:
        line += f"; {len(missing)} not run"
    print(line)
    unknown = unknown_targets_line(s)
    if unknown:
        print(unknown)
    if truth_planning:
        print(f"truth-planned completion {summary['truth_summary']['completion_rate']:.0%}; "
              f"price of uncertainty {summary['price_of_uncertainty']}")
    print(f"report: {report}")
    return 1 if failed or missing else 0


def unknown_targets_line(summary: dict) -> str | None:
    """The summary's line on targets the scenario did not list (``[[targets]] known =
    false``): how many, the shares found and found and reached, and the false targets the
    ground station assigned per mission; None when the runs had none.

    Parameters
    ----------
    summary : dict
        :func:`lab.offline.summarise_runs`' result.
    """
    n = summary.get("unknown_targets")
    if not n:
        return None
    false = summary.get("found_false_assigned", {}).get("mean")
    line = (f"targets not in the scenario: {n} over {summary['n_runs']} seeds; found "
            f"{summary['unknown_found_share']:.0%}, found and reached {summary['unknown_found_reached_share']:.0%}")
    if false is not None:
        line += f"; false targets assigned {false:.2f} per mission"
    return line

