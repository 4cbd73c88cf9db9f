"""Unknown targets in flight: is a target the scenario did not list found and reached? (issue 20, part 4)

The mission: a bundled paper scenario (default ``paper-horizontal``: four agents coming
east, targets coming west at 10 m/s) with its targets ``listed`` (default 0, 1, 2: the
southern three) given to the ground station, and the ``extra`` ones (default 4: the
northern one) born mid-mission at their start point (``t_birth``, default 35 s), flown by
the simulator and seen by its sensor. Target 3 is left out so one agent is spare when the
extra target appears: with as many targets as agents every agent already has one, and a
found target could only be reached by taking an agent off a listed target. Two rows per
clutter rate:

* ``listed``: the extra targets in the file with their ``t_birth`` (the ground station is
  told of them and waits for a track to confirm each), the reference;
* ``unknown``: the same with ``known = false``: the ground station sees only the listed
  targets and can only find the extra ones on the feed (its target registry confirms a
  new track after 3 scans in a row; it is then a mission target, of ``[planner]
  unknown_target_priority``).

Both rows set ``[tracker.targets] adaptive_birth = true``: the target filter's configured
births are at the listed targets' start points, and a target born anywhere else is never
tracked without measurement-driven births. ``clutter_rate`` sets ``[sensor]`` and both
``[tracker.*]`` clutter rates (default 20, the paper's and the bundled files' value).

Per row: the share of seeds on which every extra target was **found** (a found target stood
for it when confirmed: the offline judge's truth matching, as the run's ``found_targets``
names it; unknown rows only) and **reached** (unknown rows: an agent sent to a found target
standing for it came within ``acceptance_radius_m`` of it, :class:`lab.evaluation.
UnknownTargetJudge`; listed rows: the judge's capture of it), the median time from its
birth to being found and to being reached, the completion rate and median time to complete
(completion counts the listed targets only, so it means the same in both rows) and the
false targets assigned per mission (found targets with no true target within the judge's
gate that any plan gave an agent, ``found_false_assigned``). The issue's targets: found and
reached on at least 95 % of seeds, false targets assigned at most once per 10 missions at
clutter 20.

:func:`run_intent_unknown` returns the rows; :func:`format_table` prints them. The bundled
files are never touched: each configuration is the parsed file changed in memory, written
to a temporary file and validated as both programs read it.
"""

from __future__ import annotations

import copy
import statistics
from pathlib import Path

__all__ = ["DEFAULT_EXTRA", "DEFAULT_LISTED", "DEFAULT_T_BIRTH", "TARGET_FALSE_PER_MISSION", "TARGET_FOUND_REACHED",
           "format_table", "run_intent_unknown", "scenario_with_unknown", "summarise_row"]

ROOT = Path(__file__).resolve().parents[2]
BUNDLED = ROOT / "scenarios"
#: The bundled scenario's targets given to the ground station (its first three) ...
DEFAULT_LISTED = (0, 1, 2)
#: ... and those born mid-mission (its fifth, the northern one) ...
DEFAULT_EXTRA = (4,)
#: ... at this time (s).
DEFAULT_T_BIRTH = 35.0
#: The issue's targets: found and reached on at least this share of seeds ...
TARGET_FOUND_REACHED = 0.95
#: ... and at most this many false targets assigned per mission, at the paper's clutter.
TARGET_FALSE_PER_MISSION = 0.1
PAPER_CLUTTER = 20.0
MODES = ("listed", "unknown")


def scenario_with_unknown(doc: dict, *, known: bool, listed=DEFAULT_LISTED, extra=DEFAULT_EXTRA,
                          t_birth: float = DEFAULT_T_BIRTH, clutter_rate: float | None = None) -> dict:
    """A copy of the parsed scenario ``doc`` for this benchmark.

    Parameters
    ----------
    doc : dict
        A parsed scenario (``planner.schema.load_toml``).
    known : bool, keyword-only
        The extra targets' ``known``.
    listed, extra : sequence of int, keyword-only
        Indices into ``doc``'s ``[[targets]]``: the targets kept as they are, then the extra
        ones, born at ``t_birth`` (the others are left out). The extra ones come last, as the
        schema wants unknown targets.
    t_birth : float, keyword-only
    clutter_rate : float, optional, keyword-only
        ``[sensor]``, ``[tracker.agents]`` and ``[tracker.targets]`` clutter rates (as they
        are when None).

    Returns
    -------
    dict
        With ``[tracker.targets] adaptive_birth = true`` (see the module's docstring).
    """
    out = copy.deepcopy(doc)
    targets = out.get("targets", [])
    chosen = [int(j) for j in (*listed, *extra)]
    bad = [j for j in chosen if not 0 <= j < len(targets)]
    if bad:
        raise ValueError(f"target {bad[0]} is not in the scenario (0..{len(targets) - 1})")
    if len(set(chosen)) != len(chosen):
        raise ValueError("a target is both listed and extra, or given twice")
    if not listed or not extra:
        raise ValueError("needs at least one listed and one extra target")
    born = [{**targets[j], "t_birth": float(t_birth), "known": bool(known)} for j in extra]
    out["targets"] = [targets[j] for j in listed] + born
    tracker = out.setdefault("tracker", {})
    tracker.setdefault("targets", {})["adaptive_birth"] = True
    if clutter_rate is not None:
        out.setdefault("sensor", {})["clutter_rate"] = float(clutter_rate)
        for part in ("agents", "targets"):
            tracker.setdefault(part, {})["clutter_rate"] = float(clutter_rate)
    return out


def _median(values):
    vals = [v for v in values if v is not None]
    return float(statistics.median(vals)) if vals else None


def _extra_figures(m: dict, mode: str, extra_ids, t_birth: float) -> list[dict]:
    """Per extra target of one run: found (unknown rows), reached, times from its birth."""
    if mode == "unknown":
        return [{"found": u["found"], "reached": u["found_reached"],
                 "found_s": None if u["t_found_s"] is None else u["t_found_s"] - u["t_birth_s"],
                 "reached_s": None if not u["found_reached"] else u["t_reached_s"] - u["t_birth_s"]}
                for u in m["unknown_targets"]]
    return [{"found": None, "reached": m["capture_t_s"][j] is not None, "found_s": None,
             "reached_s": None if m["capture_t_s"][j] is None else m["capture_t_s"][j] - t_birth}
            for j in extra_ids]


def summarise_row(metrics: list[dict], mode: str, extra_ids, t_birth: float) -> dict:
    """The row's figures from the per-seed metrics (failed seeds left out).

    ``extra_ids`` are the extra targets' true ids (their positions in the flown file),
    born at ``t_birth``.
    """
    n = len(metrics)
    per = [_extra_figures(m, mode, extra_ids, t_birth) for m in metrics]
    done = [m for m in metrics if m["completed"]]
    false = [m["found_false_assigned"] for m in metrics]

    def share(key):
        if not n or (key == "found" and mode != "unknown"):
            return None
        return sum(all(x[key] for x in p) for p in per) / n

    return {
        "seeds": n,
        "found_share": share("found"),
        "reached_share": share("reached"),
        "found_median_s": _median(x["found_s"] for p in per for x in p),
        "reached_median_s": _median(x["reached_s"] for p in per for x in p),
        "completion_rate": len(done) / n if n else None,
        "t_complete_median_s": _median(m["t_complete_s"] for m in done),
        "false_assigned_per_mission": sum(false) / n if n else None,
        "seeds_with_false_assigned": sum(1 for f in false if f),
        "found_targets_per_mission": sum(m["found_targets_count"] for m in metrics) / n if n else None,
        "per_seed": [{"seed": m["seed"], "extra": p, "completed": m["completed"], "t_complete_s": m["t_complete_s"],
                      "found_false_assigned": m["found_false_assigned"], "sim_time_s": m["sim_time_s"]}
                     for m, p in zip(metrics, per)],
    }


def _validated_text(doc: dict) -> str:
    from .safety import validated_scenario_text

    return validated_scenario_text(doc)


def run_intent_unknown(*, scenario: str | Path = "paper-horizontal", seeds=tuple(range(1, 21)),
                       listed=DEFAULT_LISTED, extra=DEFAULT_EXTRA, t_birth: float = DEFAULT_T_BIRTH,
                       clutter_rates=(PAPER_CLUTTER,), modes=MODES, workers: int = 1,
                       duration_s: float | None = None, progress=None) -> dict:
    """Fly the seeds with the extra targets listed and unknown, and return the rows.

    Parameters
    ----------
    scenario : str or Path, keyword-only
        A bundled scenario's name (``paper-horizontal``, ``paper-random``) or a file.
    seeds : sequence of int, keyword-only
    listed, extra, t_birth : keyword-only
        See :func:`scenario_with_unknown`.
    clutter_rates : sequence of float, keyword-only
        One pair of rows per rate.
    modes : sequence of str, keyword-only
        The rows flown per rate: ``"listed"``, ``"unknown"`` or both (default).
    workers : int, keyword-only
        Runs at once: 1 in this process, more in spawned processes (:mod:`lab.pool`).
    duration_s : float, optional, keyword-only
        Overrides ``[run] duration_s``. A run with unknown targets goes on after completion
        until each is reached or gone (:func:`lab.offline.run_offline`).
    progress : callable, optional, keyword-only
        ``progress(text)`` after each run.

    Returns
    -------
    dict
        ``rows``: per row ``mode`` (``"listed"``, ``"unknown"``), ``clutter_rate``, the
        figures of :func:`summarise_row` and ``failed_seeds``; plus ``scenario``, ``seeds``,
        ``listed``, ``extra``, ``t_birth``, ``targets`` and ``meets_target``.
    """
    from planner.schema import load_toml

    from ..pool import SeedTask, make_backend

    path = Path(scenario)
    if not path.is_file():
        path = BUNDLED / (str(scenario) if str(scenario).endswith(".toml") else f"{scenario}.toml")
    bad = [m for m in modes if m not in MODES]
    if bad or not modes:
        raise ValueError(f"modes must be some of {MODES}, got {list(modes)}")
    doc = load_toml(path)
    configs = [(f"{mode}/clutter-{rate:g}", mode, float(rate)) for rate in clutter_rates for mode in MODES
               if mode in modes]
    texts = {key: _validated_text(scenario_with_unknown(doc, known=mode == "listed", listed=listed, extra=extra,
                                                        t_birth=t_birth, clutter_rate=rate))
             for key, mode, rate in configs}
    # The extra targets' ids in the flown file (after the listed ones), as the truth names them.
    extra_ids = tuple(range(len(listed), len(listed) + len(extra)))
    seeds = [int(s) for s in seeds]
    tasks = [SeedTask(key=f"{key}/seed-{s:04d}", scenario_text=texts[key], seed=s, duration_s=duration_s)
             for key, _, _ in configs for s in seeds]
    results: dict[str, dict] = {}

    def on_result(rec: dict) -> None:
        results[rec["key"]] = rec
        if progress is None:
            return
        if rec["status"] != "ok":
            progress(f"[{len(results)}/{len(tasks)}] {rec['key']}: FAILED {rec.get('error')}")
            return
        m = rec["metrics"]
        mode = rec["key"].split("/")[0]
        extra_figs = _extra_figures(m, mode, extra_ids, t_birth)
        what = ", ".join(("not reached" if x["reached_s"] is None else f"reached +{x['reached_s']:.0f} s")
                         + ("" if x["found"] is None else (" (found)" if x["found"] else " (not found)"))
                         for x in extra_figs)
        done = f"done {m['t_complete_s']:.0f} s" if m["completed"] else "not complete"
        progress(f"[{len(results)}/{len(tasks)}] {rec['key']}: extra target {what}; {done}; "
                 f"false assigned {m['found_false_assigned']}")

    with make_backend(workers=workers, n_tasks=len(tasks)) as backend:
        backend.run(tasks, on_result)

    rows = []
    for key, mode, rate in configs:
        keys = [f"{key}/seed-{s:04d}" for s in seeds]
        ok = [results[k]["metrics"] for k in keys if results.get(k, {}).get("status") == "ok"]
        failed = [s for s, k in zip(seeds, keys) if results.get(k, {}).get("status") != "ok"]
        rows.append({"mode": mode, "clutter_rate": rate, "failed_seeds": failed,
                     **summarise_row(ok, mode, extra_ids, t_birth)})
    return {"benchmark": "intent-unknown", "scenario": path.stem, "seeds": seeds, "listed": list(listed),
            "extra": list(extra), "t_birth": float(t_birth), "duration_s": duration_s, "rows": rows,
            "targets": {"found_reached_at_least": TARGET_FOUND_REACHED,
                        "false_per_mission_at_most": TARGET_FALSE_PER_MISSION, "at_clutter": PAPER_CLUTTER},
            "meets_target": _meets(rows)}


def _meets(rows: list[dict]) -> dict:
    """Per target, whether the unknown rows meet it (None: no row to judge it on)."""
    unknown = [r for r in rows if r["mode"] == "unknown" and r["seeds"]]
    paper = [r for r in unknown if r["clutter_rate"] == PAPER_CLUTTER]
    return {"found_reached": all(r["reached_share"] >= TARGET_FOUND_REACHED for r in unknown) if unknown else None,
            "false_assigned": (all(r["false_assigned_per_mission"] <= TARGET_FALSE_PER_MISSION for r in paper)
                               if paper else None)}


def _pct(v) -> str:
    return "-" if v is None else f"{100 * v:.0f} %"


def _s(v) -> str:
    return "-" if v is None else f"{v:.1f}"


def format_table(result: dict) -> str:
    """The rows as a text table."""
    head = (f"{'extra target':<12} {'clutter':>7} {'seeds':>5} {'found':>6} {'reached':>8} {'t find s':>9} "
            f"{'t reach s':>10} {'complete':>9} {'t done s':>9} {'false/mission':>14}")
    lines = [f"unknown targets, {result['scenario']}: targets {','.join(map(str, result['listed']))} listed, "
             f"{','.join(map(str, result['extra']))} born at {result['t_birth']:g} s; seeds "
             f"{result['seeds'][0]}-{result['seeds'][-1]}", head, "-" * len(head)]
    for r in result["rows"]:
        seeds = str(r["seeds"]) + (f"+{len(r['failed_seeds'])}!" if r["failed_seeds"] else "")
        false = "-" if r["false_assigned_per_mission"] is None else (
            f"{r['false_assigned_per_mission']:.2f} ({r['seeds_with_false_assigned']})")
        lines.append(f"{r['mode']:<12} {r['clutter_rate']:>7g} {seeds:>5} {_pct(r['found_share']):>6} "
                     f"{_pct(r['reached_share']):>8} {_s(r['found_median_s']):>9} {_s(r['reached_median_s']):>10} "
                     f"{_pct(r['completion_rate']):>9} {_s(r['t_complete_median_s']):>9} {false:>14}")
    meets = result["meets_target"]

    def verdict(v):
        return "-" if v is None else ("met" if v else "not met")

    lines += ["-" * len(head),
              "found: seeds on which a target the brain found stood for each extra target when confirmed; reached: an "
              "agent sent to it got within",
              "acceptance_radius_m (listed: the judge's capture); t find, t reach: median seconds from its birth; "
              "complete: completion over the listed",
              "targets; false/mission: found targets with no true target that got an agent, per mission (seeds with "
              "any).",
              f"targets: found and reached >= {100 * TARGET_FOUND_REACHED:g} % of seeds: "
              f"{verdict(meets['found_reached'])}; false targets assigned <= {TARGET_FALSE_PER_MISSION:g} per mission "
              f"at clutter {PAPER_CLUTTER:g}: {verdict(meets['false_assigned'])}"]
    return "\n".join(lines)
