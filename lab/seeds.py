"""``swarm-gcs offline``: one scenario over consecutive seeds, a summary and a report."""

from __future__ import annotations

from pathlib import Path

from gcs.report import write_report
from gcs.scenario import load_scenario

from .offline import run_offline, summarise_runs, write_run_folder

__all__ = ["run_offline_command"]


def _seed_line(seed: int, m: dict) -> str:
    done = f"completed in {m['t_complete_s']:.0f} s" if m["completed"] else "NOT completed"
    return (f"seed {seed}: {done}, {m['replans']} replans, target OSPA {m['targets']['ospa_mean_m']:.1f} m, "
            f"brain {m['brain_s_per_scan_median'] * 1e3:.1f} ms/scan, RTF {m['real_time_factor']}")


def run_offline_command(scenario_path: Path, *, seeds: int, first_seed: int | None, brain_config, duration_s,
                        truth_planning: bool, out: Path) -> int:
    """Run the seeds, print one line per seed and the summary, write the run folder of the
    first seed with the report over all; returns the exit code (0)."""
    scenario = load_scenario(scenario_path)
    first = scenario.run.seed if first_seed is None else first_seed
    runs, truth_runs = [], []
    shown = None
    for k in range(seeds):
        seed = first + k
        r = run_offline(scenario_path, seed=seed, brain_config=brain_config, duration_s=duration_s,
                        keep_history=k == 0)
        shown = r if k == 0 else shown
        m = {key: v for key, v in r.metrics.items() if key != "ospa_series"}
        runs.append(m)
        line = _seed_line(seed, m)
        if truth_planning:
            tr = run_offline(scenario_path, seed=seed, brain_config=brain_config, duration_s=duration_s,
                             truth_planning=True, keep_history=False)
            tm = {key: v for key, v in tr.metrics.items() if key != "ospa_series"}
            truth_runs.append(tm)
            line += f"; truth-planned: {format(tm['t_complete_s'], '.0f') + ' s' if tm['completed'] else 'NOT completed'}"
        print(line, flush=True)
    summary = {"runs": runs, "summary": summarise_runs(runs)}
    if truth_runs:
        summary["truth_runs"] = truth_runs
        summary["truth_summary"] = summarise_runs(truth_runs)
        ratios = [a["t_complete_s"] / b["t_complete_s"] for a, b in zip(runs, truth_runs)
                  if a["completed"] and b["completed"] and b["t_complete_s"]]
        summary["price_of_uncertainty"] = float(sum(ratios) / len(ratios)) if ratios else None
    write_run_folder(shown, out, scenario_path)
    report = write_report(shown.record(), out, seeds_summary=summary, title=f"Offline run: {Path(scenario_path).stem}")
    s = summary["summary"]
    print(f"completion {s['completion_rate']:.0%} over {s['n_runs']} seeds; "
          f"median time to complete {s['t_complete_s']['median']} s")
    if truth_runs:
        print(f"truth-planned completion {summary['truth_summary']['completion_rate']:.0%}; "
              f"price of uncertainty {summary['price_of_uncertainty']}")
    print(f"report: {report}")
    return 0
