"""Danger zones measured in flight (issue 20): danger flown with and without avoiding them.

A scenario with a ``[[danger]]`` zone across the direct route (default: the bundled
``scenarios/danger-corridor.toml``, the paper's Figure 3-4 map with a zone across the middle
agents' routes) is flown offline (:func:`lab.offline.run_offline`: the simulated world and
the ground station's brain in lockstep, planning on the trackers' estimates) over the seeds,
twice: ``danger on`` (the scenario's ``[planner] danger_weight``, 1 in the bundled file) and
``danger off`` (``danger_weight = 0``: the same zones, measured but not planned around,
which plans exactly as a scenario without zones). Per row: the median danger flown per
mission (the metres flown inside the zones while active, times each zone's
``cost_per_m``, summed over agents; and the metres inside), the median time to complete
over the seeds that completed, and the completion rate. The issue's target: danger flown
drops at least 5-fold for missions at most 15 % longer.

:func:`run_intent_danger` returns the JSON-ready result; :func:`format_table` prints it.
Runs are independent processes (``workers``, default 2), 10-20 s of CPU each.
"""

from __future__ import annotations

import concurrent.futures
import multiprocessing
import statistics
import tempfile
import time
import traceback
from dataclasses import dataclass
from pathlib import Path

__all__ = ["DEFAULT_SCENARIO", "format_table", "run_intent_danger", "summarise"]

ROOT = Path(__file__).resolve().parents[2]
DEFAULT_SCENARIO = ROOT / "scenarios" / "danger-corridor.toml"
#: The issue's targets: danger flown drops at least this many-fold ...
TARGET_DROP = 5.0
#: ... for missions at most this much longer (median time to complete, on over off).
TARGET_LONGER = 0.15


@dataclass(frozen=True)
class _Job:
    mode: str            # "on" or "off"
    scenario_path: Path
    seed: int
    duration_s: float | None


def _variant(src: Path, folder: Path, weight: float | None) -> Path:
    """``src`` with ``[planner] danger_weight`` set (None: as it is), written to ``folder``
    and validated as both programs read it."""
    from gcs.scenario import load_scenario
    from planner.schema import load_toml
    from vehicle_sim.scenario import load_sim_scenario

    from .safety import toml_dumps

    doc = load_toml(src)
    if not doc.get("danger"):
        raise ValueError(f"{src} has no [[danger]] zone to measure")
    if weight is not None:
        doc.setdefault("planner", {})["danger_weight"] = float(weight)
    folder.mkdir(parents=True, exist_ok=True)
    path = folder / "scenario.toml"
    path.write_text(toml_dumps(doc))
    load_scenario(path)
    load_sim_scenario(path)
    return path


def _run(job: _Job) -> dict:
    """One offline run (in a worker process): the figures this benchmark reads."""
    t0 = time.perf_counter()
    try:
        from ..offline import run_offline

        m = run_offline(job.scenario_path, seed=job.seed, duration_s=job.duration_s, keep_history=False).metrics
        d = m["danger"]
        return {"mode": job.mode, "seed": job.seed, "completed": bool(m["completed"]),
                "t_complete_s": m["t_complete_s"], "danger_cost_m": d["cost_total_m"],
                "danger_inside_m": d["inside_total_m"], "danger_cost_per_agent_m": d["cost_m"],
                "obstacle_entries_transit": m["obstacle_entries_transit"],
                "path_flown_m": m["path_flown_m"], "wall_s": round(time.perf_counter() - t0, 1)}
    except Exception:   # one failed run is reported, the others still count
        return {"mode": job.mode, "seed": job.seed, "error": traceback.format_exc(limit=8),
                "wall_s": round(time.perf_counter() - t0, 1)}


def _median(values):
    vals = [v for v in values if v is not None]
    return float(statistics.median(vals)) if vals else None


def _row(runs: list[dict]) -> dict:
    good = [r for r in runs if "error" not in r]
    done = [r for r in good if r["completed"]]
    return {
        "seeds": sorted(r["seed"] for r in good),
        "failed_seeds": sorted(r["seed"] for r in runs if "error" in r),
        "danger_cost_median_m": _median(r["danger_cost_m"] for r in good),
        "danger_cost_mean_m": statistics.fmean(r["danger_cost_m"] for r in good) if good else None,
        "danger_inside_median_m": _median(r["danger_inside_m"] for r in good),
        "seeds_with_danger": sum(1 for r in good if r["danger_cost_m"] > 0),
        "t_complete_median_s": _median(r["t_complete_s"] for r in done),
        "completion_rate": len(done) / len(good) if good else None,
        "transit_entries_median": _median(r["obstacle_entries_transit"] for r in good),
    }


def run_intent_danger(*, scenario: Path | str = DEFAULT_SCENARIO, seeds=range(1, 21), workers: int = 2,
                      duration_s: float | None = None, out: Path | None = None, progress=None) -> dict:
    """Fly ``scenario`` with danger on and off over ``seeds``; the table as a JSON-ready dict.

    Parameters
    ----------
    scenario : path
        A scenario with at least one ``[[danger]]`` zone.
    seeds : iterable of int
    workers : int
        Runs at once (separate processes; 1: one after another in this process).
    duration_s : float, optional
        Overrides ``[run] duration_s``.
    out : Path, optional
        Folder for the two variants' scenario files (a temporary one by default).
    progress : callable, optional
        ``progress(k, n, result)`` after each run.

    Returns
    -------
    dict
        ``rows`` (``on``, ``off``: medians and rates), ``runs`` (per seed), ``drop`` (danger
        off over on, of the medians), ``longer`` (median time on over off, less 1), and
        ``meets_target``.
    """
    src = Path(scenario)
    seeds = [int(s) for s in seeds]
    with tempfile.TemporaryDirectory(prefix="bench-intent-danger-") as tmp:
        folder = Path(out) if out is not None else Path(tmp)
        paths = {"on": _variant(src, folder / "danger-on", None), "off": _variant(src, folder / "danger-off", 0.0)}
        jobs = [_Job(mode, paths[mode], s, duration_s) for s in seeds for mode in ("on", "off")]
        results = []
        if workers <= 1:
            for k, job in enumerate(jobs, 1):
                results.append(_run(job))
                if progress:
                    progress(k, len(jobs), results[-1])
        else:
            # Fresh interpreters rather than forks (the parent may hold numba's threads).
            ctx = multiprocessing.get_context("spawn")
            with concurrent.futures.ProcessPoolExecutor(max_workers=workers, mp_context=ctx) as pool:
                futures = [pool.submit(_run, job) for job in jobs]
                for k, fut in enumerate(concurrent.futures.as_completed(futures), 1):
                    results.append(fut.result())
                    if progress:
                        progress(k, len(jobs), results[-1])
    return summarise(results, scenario=src, seeds=seeds)


def _ratio(a, b):
    if a is None or b is None:
        return None
    return a / b if b > 0 else (float("inf") if a > 0 else None)


def summarise(results: list[dict], *, scenario, seeds) -> dict:
    """The result of :func:`run_intent_danger` from its per-run results (``runs``)."""
    results = sorted(results, key=lambda r: (r["seed"], r["mode"]))
    rows = {mode: _row([r for r in results if r["mode"] == mode]) for mode in ("on", "off")}
    on, off = rows["on"], rows["off"]
    drop = _ratio(off["danger_cost_median_m"], on["danger_cost_median_m"])
    drop_mean = _ratio(off["danger_cost_mean_m"], on["danger_cost_mean_m"])
    longer = None
    if on["t_complete_median_s"] is not None and off["t_complete_median_s"]:
        longer = on["t_complete_median_s"] / off["t_complete_median_s"] - 1.0
    # Seed by seed (both completed): time on over time off.
    by = {(r["seed"], r["mode"]): r for r in results if "error" not in r}
    paired = [by[s, "on"]["t_complete_s"] / by[s, "off"]["t_complete_s"] for s in seeds
              if (s, "on") in by and (s, "off") in by and by[s, "on"]["completed"] and by[s, "off"]["completed"]]
    meets = drop is not None and longer is not None and drop >= TARGET_DROP and longer <= TARGET_LONGER
    return {"scenario": str(scenario), "seeds": list(seeds), "rows": rows, "runs": results, "drop": drop,
            "drop_of_means": drop_mean, "longer": longer, "paired_time_ratio_median": _median(paired),
            "paired_time_ratio_max": max(paired) if paired else None,
            "target": {"drop_at_least": TARGET_DROP, "longer_at_most": TARGET_LONGER}, "meets_target": meets}


def format_table(result: dict) -> str:
    """The result as a small text table."""
    def f(v, fmt):
        return "-" if v is None else format(v, fmt)

    n = len(result["seeds"])
    lines = [f"danger zones, {Path(result['scenario']).name}, seeds {result['seeds'][0]}-{result['seeds'][-1]}",
             "planner     danger flown m: median (mean)  m inside  seeds with any  t done s  complete  transit entries"]
    for mode, label in (("on", "danger on"), ("off", "danger off")):
        r = result["rows"][mode]
        lines.append(f"{label:<11} {f(r['danger_cost_median_m'], '19.0f')} ({f(r['danger_cost_mean_m'], '6.0f')})"
                     f"  {f(r['danger_inside_median_m'], '8.0f')}  {r['seeds_with_danger']:>10d}/{n:<2d}"
                     f"  {f(r['t_complete_median_s'], '8.1f')}  {f(r['completion_rate'], '8.0%')}"
                     f"  {f(r['transit_entries_median'], '15.1f')}")
    drop, longer = result["drop"], result["longer"]
    lines.append(f"danger flown drops {f(drop, '.1f')}-fold (of the means {f(result['drop_of_means'], '.0f')}-fold) "
                 f"for missions {f(None if longer is None else 100 * longer, '+.1f')} % longer "
                 f"(seed by seed: median x{f(result['paired_time_ratio_median'], '.3f')}, "
                 f"largest x{f(result['paired_time_ratio_max'], '.3f')}); "
                 f"target >= {TARGET_DROP:g}-fold, <= {100 * TARGET_LONGER:g} %: "
                 f"{'met' if result['meets_target'] else 'not met'}")
    return "\n".join(lines)
