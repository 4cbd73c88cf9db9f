"""Target priorities in flight: are the important targets reached first? (issue 20, part 1)

A paper scenario with five targets (default ``paper-horizontal``: four agents, five targets
coming west) is flown offline (:func:`lab.offline.run_offline`, the simulated world and the
ground station's brain in lockstep) over the seeds, with ``[[targets]] priority`` set to
``ratio`` (3) on the important targets and 1 on the others, once under ``[planner]
objective = "time"`` (priorities off: the objective ignores them, so these are the bundled
file's runs bit for bit) and, per set of important targets, under ``"weighted-time"`` with
each ``[planner] priority_order`` asked for: ``"parallel"`` (every agent flies at once, the
row "weighted-time") and ``"strict"`` (the agents of the other targets hold short of them
until the important ones are reached, the row "strict").
The bundled files are never touched: each configuration is the parsed file with those keys
set, written to a temporary file and validated as both programs read it.

**Reached first**, per seed: every important target has a capture time (the offline
judge's ``capture_t_s``: the first instant an agent assigned to that true target was within
``acceptance_radius_m`` of it), and each is strictly earlier than the capture time of every
other target; a target never captured counts as captured after all of them (with four
agents and five targets one target is never reached: the mission is complete once four
are). A seed whose important targets are captured within the same telemetry tick (0.25 s)
as another target's does not count.

Per row: the share of seeds with the important targets reached first, the share with all of
them reached at all, the median time by which they were (the later of their capture times,
over the seeds where all were reached), the completion rate (the judge's: as many distinct
targets captured by distinct agents as there are agents or targets, whichever is fewer) and
the median time to complete over the completed seeds.

:func:`run_intent_priority` returns the rows; :func:`format_table` prints them. ``python -m
lab.bench.intent_priority`` runs it (not registered as a ``swarm-gcs`` command).
"""

from __future__ import annotations

import argparse
import copy
import json
import statistics
import sys
from pathlib import Path

__all__ = ["DEFAULT_IMPORTANT", "PRIORITY_ORDERS", "important_first", "run_intent_priority", "format_table",
           "scenario_with_priorities", "summarise_row"]

ROOT = Path(__file__).resolve().parents[2]
BUNDLED = ROOT / "scenarios"
#: ``[planner] priority_order`` values flown under "weighted-time" by default.
PRIORITY_ORDERS = ("parallel", "strict")
#: The sets of important targets flown by default: the two outer ones (farthest from the
#: agents, one of which "time" leaves out) and the two inner ones (which "time" serves).
DEFAULT_IMPORTANT = ((0, 4), (1, 3))


def scenario_with_priorities(doc: dict, *, objective: str, important, ratio: float, priority_order=None,
                             hold=None) -> dict:
    """A copy of the parsed scenario ``doc`` with ``[planner] objective`` and the targets'
    ``priority`` (``ratio`` on the indices in ``important``, 1 on the others) set; with
    ``priority_order`` (a string) that key too, and ``hold`` (a dict of ``[planner]`` keys,
    e.g. ``priority_hold_m``) those."""
    out = copy.deepcopy(doc)
    targets = out.get("targets", [])
    bad = [j for j in important if not 0 <= j < len(targets)]
    if bad:
        raise ValueError(f"important target {bad[0]} is not in the scenario (0..{len(targets) - 1})")
    for j, t in enumerate(targets):
        t["priority"] = float(ratio) if j in important else 1.0
    planner = out.setdefault("planner", {})
    planner["objective"] = objective
    if priority_order is not None:
        planner["priority_order"] = priority_order
        planner.update(hold or {})
    return out


def important_first(capture_t, important) -> bool:
    """Whether every target in ``important`` was captured, each strictly before every other
    target (one never captured counts as later than all).

    Parameters
    ----------
    capture_t : sequence of float or None, shape (M,)
        First capture time per true target (s), None for never.
    important : sequence of int
    """
    imp = [capture_t[j] for j in important]
    if any(c is None for c in imp):
        return False
    others = [c for j, c in enumerate(capture_t) if j not in important and c is not None]
    return not others or max(imp) < min(others)


def _median(values):
    vals = [v for v in values if v is not None]
    return float(statistics.median(vals)) if vals else None


def summarise_row(metrics: list[dict], important) -> dict:
    """The row's figures from the per-seed metrics (failed seeds left out)."""
    n = len(metrics)
    reached = [m for m in metrics if all(m["capture_t_s"][j] is not None for j in important)]
    done = [m for m in metrics if m["completed"]]
    return {
        "seeds": n,
        "important_first_share": sum(important_first(m["capture_t_s"], important) for m in metrics) / n if n else None,
        "important_reached_share": len(reached) / n if n else None,
        "important_reached_median_s": _median(max(m["capture_t_s"][j] for j in important) for m in reached),
        "completion_rate": len(done) / n if n else None,
        "t_complete_median_s": _median(m["t_complete_s"] for m in done),
        "per_seed": [{"seed": m["seed"], "capture_t_s": m["capture_t_s"], "completed": m["completed"],
                      "t_complete_s": m["t_complete_s"], "first": important_first(m["capture_t_s"], important)}
                     for m in metrics],
    }


def _validated_text(doc: dict) -> str:
    from .safety import validated_scenario_text

    return validated_scenario_text(doc)


def run_intent_priority(*, scenario: str | Path = "paper-horizontal", seeds=tuple(range(1, 21)),
                        important_sets=DEFAULT_IMPORTANT, ratio: float = 3.0, workers: int = 1,
                        duration_s: float | None = None, progress=None, orders=PRIORITY_ORDERS,
                        hold=None, baseline: bool = True) -> dict:
    """Fly the seeds with priorities off and on, and return the rows.

    Parameters
    ----------
    scenario : str or Path, keyword-only
        A bundled scenario's name (``paper-horizontal``, ``paper-random``) or a file.
    seeds : sequence of int, keyword-only
    important_sets : sequence of sequence of int, keyword-only
        Each set of important targets (scenario indices) gets a ``"weighted-time"`` row and
        is scored on the one ``"time"`` run of each seed.
    ratio : float, keyword-only
        The important targets' priority (the others have 1), > 0.
    workers : int, keyword-only
        Runs at once: 1 in this process, more in spawned processes (:mod:`lab.pool`).
    duration_s : float, optional, keyword-only
        Overrides ``[run] duration_s``.
    progress : callable, optional, keyword-only
        ``progress(text)`` after each run.
    orders : sequence of {"parallel", "strict"}, keyword-only
        The ``[planner] priority_order`` values flown under ``"weighted-time"``, a row each.
    hold : dict, optional, keyword-only
        ``[planner]`` keys for the ``"strict"`` runs (``priority_hold_m``,
        ``priority_hold_max_s``; default: the planner's defaults).
    baseline : bool, keyword-only
        Whether to fly the "priorities off" runs (False: only the ``orders`` rows, e.g. to
        compare hold distances).

    Returns
    -------
    dict
        ``rows``: per row ``config`` (``"priorities off"``, ``"weighted-time"`` or
        ``"strict"``), ``objective``, ``priority_order``, ``important``, ``ratio``, the
        figures of :func:`summarise_row` and ``failed_seeds``; plus ``scenario``, ``seeds``,
        ``ratio``, ``hold``.
    """
    from planner.schema import load_toml

    from ..pool import SeedTask, make_backend

    path = Path(scenario)
    if not path.is_file():
        path = BUNDLED / (str(scenario) if str(scenario).endswith(".toml") else f"{scenario}.toml")
    if not ratio > 0:
        raise ValueError("ratio must be > 0")
    doc = load_toml(path)
    important_sets = [tuple(int(j) for j in s) for s in important_sets]
    configs = _configs(important_sets, orders, baseline=baseline)
    texts = {key: _validated_text(scenario_with_priorities(doc, objective=obj, important=imp, ratio=ratio,
                                                           priority_order=None if o == "parallel" else o,
                                                           hold=hold))
             for key, obj, imp, o in configs}
    seeds = [int(s) for s in seeds]
    tasks = [SeedTask(key=f"{key}/seed-{s:04d}", scenario_text=texts[key], seed=s, duration_s=duration_s)
             for key, _, _, _ in configs for s in seeds]
    results: dict[str, dict] = {}

    def on_result(rec: dict) -> None:
        results[rec["key"]] = rec
        if progress is not None:
            if rec["status"] == "ok":
                m = rec["metrics"]
                done = f"done {m['t_complete_s']:.0f} s" if m["completed"] else "not complete"
                caps = " ".join("-" if c is None else f"{c:.0f}" for c in m["capture_t_s"])
                progress(f"[{len(results)}/{len(tasks)}] {rec['key']}: captures {caps}; {done}")
            else:
                progress(f"[{len(results)}/{len(tasks)}] {rec['key']}: FAILED {rec.get('error')}")

    with make_backend(workers=workers, n_tasks=len(tasks)) as backend:
        backend.run(tasks, on_result)

    rows = _rows(configs, results, seeds, important_sets, ratio)
    return {"benchmark": "intent-priority", "scenario": str(path.stem), "seeds": seeds, "ratio": ratio,
            "duration_s": duration_s, "hold": dict(hold or {}), "rows": rows}


def _configs(important_sets, orders, *, baseline: bool = True) -> list[tuple]:
    """``(key, objective, important, priority_order)`` per configuration flown: one
    ``"time"`` run per seed (it scores every set; left out without ``baseline``), then each
    set under each order."""
    bad = [o for o in orders if o not in PRIORITY_ORDERS]
    if bad:
        raise ValueError(f"priority order {bad[0]!r} is not one of {PRIORITY_ORDERS}")
    configs = [("off", "time", important_sets[0], None)] if baseline else []
    configs += [(f"{'on' if o == 'parallel' else o}-{'-'.join(map(str, s))}", "weighted-time", s, o)
                for s in important_sets for o in orders]
    return configs


def _rows(configs, results: dict, seeds, important_sets, ratio: float) -> list[dict]:
    """The table's rows from the runs' results, by set of important targets, then configuration."""
    rows = []
    for key, objective, imp, order in configs:
        ok = [results[f"{key}/seed-{s:04d}"] for s in seeds
              if results.get(f"{key}/seed-{s:04d}", {}).get("status") == "ok"]
        failed = [s for s in seeds if results.get(f"{key}/seed-{s:04d}", {}).get("status") != "ok"]
        # The "time" runs ignore priorities: one run per seed scores every set of important targets.
        for s in (important_sets if key == "off" else [imp]):
            config = "priorities off" if key == "off" else ("strict" if order == "strict" else "weighted-time")
            rows.append({"config": config, "objective": objective, "priority_order": order or "parallel",
                         "important": list(s), "ratio": ratio, "failed_seeds": failed,
                         **summarise_row([r["metrics"] for r in ok], s)})
    rank = {"priorities off": 0, "weighted-time": 1, "strict": 2}
    rows.sort(key=lambda r: (r["important"] != list(important_sets[0]), r["important"], rank[r["config"]]))
    return rows


def _pct(v) -> str:
    return "-" if v is None else f"{100 * v:.0f} %"


def _s(v) -> str:
    return "-" if v is None else f"{v:.1f}"


def format_table(result: dict) -> str:
    """The rows as a text table."""
    head = (f"{'important':<10} {'config':<15} {'seeds':>5} {'first':>6} {'reached':>8} {'t imp s':>8} "
            f"{'complete':>9} {'t done s':>9}")
    hold = "".join(f", {k} {v:g}" for k, v in sorted(result.get("hold", {}).items()))
    lines = [f"target priorities {result['ratio']:g}:1, {result['scenario']}, seeds "
             f"{result['seeds'][0]}-{result['seeds'][-1]}{hold}", head, "-" * len(head)]
    for r in result["rows"]:
        seeds = str(r["seeds"]) + (f"+{len(r['failed_seeds'])}!" if r["failed_seeds"] else "")
        lines.append(f"{','.join(map(str, r['important'])):<10} {r['config']:<15} {seeds:>5} "
                     f"{_pct(r['important_first_share']):>6} {_pct(r['important_reached_share']):>8} "
                     f"{_s(r['important_reached_median_s']):>8} {_pct(r['completion_rate']):>9} "
                     f"{_s(r['t_complete_median_s']):>9}")
    lines += ["-" * len(head),
              "first: seeds whose important targets were all captured, each before every other target; reached: "
              "all captured at all;",
              "t imp: median time by which they were (later capture); complete: completion rate; t done: median "
              "time to complete."]
    return "\n".join(lines)


def main(argv=None) -> int:
    from .safety import parse_seeds

    p = argparse.ArgumentParser(prog="python -m lab.bench.intent_priority", description=__doc__.split("\n\n")[0])
    p.add_argument("--scenario", default="paper-horizontal")
    p.add_argument("--seeds", default="1-20")
    p.add_argument("--ratio", type=float, default=3.0)
    p.add_argument("--important", nargs="+", default=[",".join(map(str, s)) for s in DEFAULT_IMPORTANT],
                   metavar="I,J", help="sets of important targets (default: 0,4 1,3)")
    p.add_argument("--orders", nargs="+", default=list(PRIORITY_ORDERS), choices=PRIORITY_ORDERS,
                   help="priority_order values flown under weighted-time (default: both)")
    p.add_argument("--hold-m", type=float, help="[planner] priority_hold_m of the strict runs")
    p.add_argument("--hold-max-s", type=float, help="[planner] priority_hold_max_s of the strict runs")
    p.add_argument("--no-baseline", action="store_true", help='leave out the "priorities off" runs')
    p.add_argument("--workers", type=int, default=1)
    p.add_argument("--duration", type=float)
    p.add_argument("--json", type=Path)
    args = p.parse_args(argv)
    sets = [tuple(int(j) for j in s.split(",")) for s in args.important]
    hold = {k: v for k, v in (("priority_hold_m", args.hold_m), ("priority_hold_max_s", args.hold_max_s))
            if v is not None}
    result = run_intent_priority(scenario=args.scenario, seeds=parse_seeds(args.seeds), important_sets=sets,
                                 ratio=args.ratio, workers=args.workers, duration_s=args.duration,
                                 orders=args.orders, hold=hold, baseline=not args.no_baseline,
                                 progress=lambda text: print(text, file=sys.stderr, flush=True))
    print(format_table(result))
    if args.json:
        args.json.write_text(json.dumps(result, indent=1))
    return 0


if __name__ == "__main__":  # pragma: no cover
    sys.exit(main())
