"""Safety benchmark: flown missions' obstacle entries, separation and completion, planners side by side.

Each scenario (default: ``paper-horizontal``, ``paper-random``, ``streets-grid``,
``streets-campus``) is flown offline (:func:`lab.offline.run_offline`, the simulated world
and the ground station's brain in lockstep) over the seeds, once per configuration:

* ``today``: ``[planner] path_model = "grid"`` (the paper's pruned A* cell path),
  ``[sim] guidance = "pursuit"``, the scenario's own ``altitude_layers_m`` (0 in the
  paper's files);
* ``grid/l1``: the same grid paths flown with ``guidance = "l1"`` and
  ``altitude_layers_m = 60``, which separates the guidance's share from the planner's;
* ``flyable/pursuit``: ``path_model = "flyable"``, ``guidance = "pursuit"``,
  ``altitude_layers_m = 60``;
* ``flyable/l1``: ``path_model = "flyable"``, ``guidance = "l1"``,
  ``altitude_layers_m = 60``;
* ``fitted/l1``: ``path_model = "fitted"`` (the grid path's waypoints and acceptance
  distances fitted to the L1 flight model), ``guidance = "l1"``, ``altitude_layers_m = 60``;
* ``fitted/pursuit``: the fitted missions flown by the paper's pursuit guidance (is a plan
  fitted to ArduPlane safe for the other guidance too?), ``altitude_layers_m = 60``.

A configuration is applied by editing the parsed TOML of the scenario and writing it as a
new file in the benchmark's folder (``OUT/<scenario>/<config>/scenario.toml``); the bundled
files are never touched. ``[sim] guidance`` is written only when the schema has a ``[sim]``
section (:data:`planner.schema.SECTIONS`); without one every row flies the simulator's
built-in guidance and the table says so.

Each run leaves ``OUT/<scenario>/<config>/seed-<n>/``: ``metrics.json`` and ``report.md``
as ``swarm-gcs offline`` writes them, and ``events.jsonl`` with the ``mission`` and
``replan`` events only. Per scenario and configuration the table gives, from the
simulator's safety truth in the runs' ``metrics.json`` and the missions sent: obstacle-cell
entries in transit per mission (median and max over seeds), the share of seeds with none,
entries on station (median), the closest two agents came in 3D over all seeds and the
number of seeds below ``[planner] min_separation_m``, the share of targets reached
(median), seeds completed and the median time to complete, target switches and uploads per
vehicle per minute (medians), and the legs of the missions sent that the planner reported
not flyable (:attr:`gcs.brain.MissionOrder.flyable`; median and max per run, ``-`` when
the planner reports nothing of the kind). A "mission" in the table is one run of one seed.

Runs are independent processes (``--workers``, default 2); 10-20 s of CPU each, so the
default 4 scenarios x 3 configurations x 20 seeds take about half an hour on two free cores.
"""

from __future__ import annotations

import argparse
import concurrent.futures
import copy
import json
import math
import multiprocessing
import re
import statistics
import sys
import tempfile
import time
import tomllib
import traceback
from dataclasses import dataclass
from pathlib import Path

from lab.progress import Progress

__all__ = ["CONFIGS", "DEFAULT_SCENARIOS", "Config", "Job", "main", "parse_seeds", "resolve_scenarios",
           "run_bench", "scenario_variant", "summarise_cell", "toml_dumps"]

ROOT = Path(__file__).resolve().parents[2]
BUNDLED = ROOT / "scenarios"
DEFAULT_SCENARIOS = ("paper-horizontal", "paper-random", "streets-grid", "streets-campus")
#: Vertical spacing of the flyable configurations' altitude layers (m).
LAYERS_M = 60.0
QUICK_SEEDS = 3


@dataclass(frozen=True)
class Config:
    """One row of the table per scenario: what the scenario file is changed to.

    Attributes
    ----------
    name : str
        The row's label (``today``, ``flyable/pursuit``, ``flyable/l1``).
    path_model : {"grid", "fitted", "flyable"}
        ``[planner] path_model``.
    guidance : {"pursuit", "l1"}
        ``[sim] guidance`` (written only when the schema has ``[sim]``).
    altitude_layers_m : float or None
        ``[planner] altitude_layers_m``; None keeps the scenario's own.
    """

    name: str
    path_model: str
    guidance: str
    altitude_layers_m: float | None

    @property
    def slug(self) -> str:
        """The configuration as a folder name."""
        return self.name.replace("/", "-")


CONFIGS = (
    Config("today", "grid", "pursuit", None),
    Config("grid/l1", "grid", "l1", LAYERS_M),
    Config("flyable/pursuit", "flyable", "pursuit", LAYERS_M),
    Config("flyable/l1", "flyable", "l1", LAYERS_M),
    Config("fitted/l1", "fitted", "l1", LAYERS_M),
    Config("fitted/pursuit", "fitted", "pursuit", LAYERS_M),
)


@dataclass(frozen=True)
class Job:
    """One offline run, as a worker process gets it (picklable)."""

    scenario: str
    config: str
    scenario_path: Path
    seed: int
    run_dir: Path
    duration_s: float | None


# -- seeds and scenarios ------------------------------------------------------------------
def parse_seeds(text: str) -> tuple[int, ...]:
    """Seeds from ``"1-20"``, ``"3"``, ``"1,4,9"`` or ``"1-3,7"``; ValueError when malformed.

    Returns
    -------
    tuple of int
        In the order given, duplicates removed.
    """
    seeds: list[int] = []
    for part in text.replace(" ", "").split(","):
        m = re.fullmatch(r"(\d+)(?:-(\d+))?", part)
        if not m:
            raise ValueError(f"expected seeds as N, A-B or a comma list of those, got {text!r}")
        lo, hi = int(m.group(1)), int(m.group(2) or m.group(1))
        if hi < lo:
            raise ValueError(f"empty seed range {part!r}")
        seeds.extend(s for s in range(lo, hi + 1) if s not in seeds)
    return tuple(seeds)


def bundled_names() -> list[str]:
    """Stems of the scenarios in ``scenarios/``."""
    return sorted(p.stem for p in BUNDLED.glob("*.toml"))


def resolve_scenarios(names) -> list[tuple[str, Path]]:
    """``(name, path)`` per scenario given as a bundled name (``streets-grid``, with or
    without ``.toml``) or a path to a file; ValueError naming the bad one otherwise."""
    out: list[tuple[str, Path]] = []
    for raw in names:
        for name in filter(None, (n.strip() for n in raw.split(","))):
            path = Path(name)
            bundled = BUNDLED / (name if name.endswith(".toml") else f"{name}.toml")
            if path.is_file():
                out.append((path.stem, path))
            elif "/" not in name and bundled.is_file():
                out.append((bundled.stem, bundled))
            else:
                raise ValueError(f"unknown scenario {name!r}: not a file, and not one of the bundled scenarios "
                                 f"({', '.join(bundled_names())})")
    stems = [s for s, _ in out]
    if len(set(stems)) != len(stems):
        # Runs are filed under the scenario's name: two files of one name would overwrite each other.
        raise ValueError(f"two scenarios with one name: {', '.join(sorted({s for s in stems if stems.count(s) > 1}))}")
    return out


def select_configs(names) -> tuple[Config, ...]:
    """The configurations named (all by default); ValueError on an unknown one."""
    if not names:
        return CONFIGS
    known = {c.name: c for c in CONFIGS}
    bad = [n for n in names if n not in known]
    if bad:
        raise ValueError(f"unknown configuration {bad[0]!r} (known: {', '.join(known)})")
    return tuple(known[n] for n in dict.fromkeys(names))


# -- scenario variants --------------------------------------------------------------------
def guidance_supported() -> bool:
    """Whether this schema has the ``[sim]`` section (and so ``[sim] guidance``)."""
    from planner.schema import SECTIONS

    return "sim" in SECTIONS


def scenario_variant(doc: dict, config: Config, *, with_guidance: bool) -> dict:
    """A copy of the parsed scenario ``doc`` with ``config``'s keys set.

    Parameters
    ----------
    doc : dict
        The scenario as :func:`tomllib.load` gives it; not modified.
    config : Config
    with_guidance : bool
        Write ``[sim] guidance``; False while the schema has no ``[sim]`` section (a
        scenario with one would be refused as an unknown section).
    """
    out = copy.deepcopy(doc)
    planner = out.setdefault("planner", {})
    planner["path_model"] = config.path_model
    if config.altitude_layers_m is not None:
        planner["altitude_layers_m"] = float(config.altitude_layers_m)
    if with_guidance:
        out.setdefault("sim", {})["guidance"] = config.guidance
    return out


_BARE_KEY = re.compile(r"[A-Za-z0-9_-]+")


def _toml_key(k: str) -> str:
    return k if _BARE_KEY.fullmatch(k) else json.dumps(k)


def _toml_value(v) -> str:
    if isinstance(v, bool):         # before int: bool is an int
        return "true" if v else "false"
    if isinstance(v, int):
        return str(v)
    if isinstance(v, float):
        if math.isnan(v):
            return "nan"
        if math.isinf(v):
            return "inf" if v > 0 else "-inf"
        return repr(v)
    if isinstance(v, str):
        return json.dumps(v)        # JSON's escapes are a subset of TOML basic strings'
    if isinstance(v, list):
        return "[" + ", ".join(_toml_value(x) for x in v) + "]"
    if isinstance(v, dict):
        return "{ " + ", ".join(f"{_toml_key(k)} = {_toml_value(x)}" for k, x in v.items()) + " }"
    raise TypeError(f"cannot write {type(v).__name__} as TOML")


def _is_table_array(v) -> bool:
    return isinstance(v, list) and bool(v) and all(isinstance(x, dict) for x in v)


def _emit_table(table: dict, path: tuple[str, ...], lines: list[str]) -> None:
    # Plain keys first: once a [sub] header is written, later keys would land in the subtable.
    for k, v in table.items():
        if not isinstance(v, dict) and not _is_table_array(v):
            lines.append(f"{_toml_key(k)} = {_toml_value(v)}")
    for k, v in table.items():
        name = ".".join(_toml_key(p) for p in path + (k,))
        if isinstance(v, dict):
            lines += ["", f"[{name}]"]
            _emit_table(v, path + (k,), lines)
        elif _is_table_array(v):
            for item in v:
                lines += ["", f"[[{name}]]"]
                _emit_table(item, path + (k,), lines)


def validated_scenario_text(doc: dict) -> str:
    """A parsed scenario as TOML text (:func:`toml_dumps`), checked as both programs read it
    (the ground station's and the simulator's parsers), so a benchmark's variant of a
    bundled file fails before its runs, naming the key."""
    import tempfile

    from gcs.scenario import load_scenario
    from vehicle_sim.scenario import load_sim_scenario

    text = toml_dumps(doc)
    with tempfile.TemporaryDirectory(prefix="bench-scenario-") as tmp:
        path = Path(tmp) / "scenario.toml"
        path.write_text(text)
        load_scenario(path)
        load_sim_scenario(path)
    return text


def toml_dumps(doc: dict) -> str:
    """A parsed scenario back as TOML text (the standard library reads TOML, never writes it).

    Raises
    ------
    ValueError
        If the text does not parse back to ``doc`` (checked, so a value this small
        writer cannot express never changes a run silently).
    """
    lines: list[str] = ["# Written by swarm-gcs bench safety: a bundled scenario with one configuration's keys."]
    _emit_table(doc, (), lines)
    text = "\n".join(lines) + "\n"
    if tomllib.loads(text) != doc:
        raise ValueError("the scenario does not survive a TOML round trip")
    return text


def write_variant(src: Path, config: Config, folder: Path, *, with_guidance: bool) -> Path:
    """Write ``src`` with ``config`` applied to ``folder/scenario.toml`` and validate it as
    both programs read it; raises :class:`planner.schema.ScenarioError` on a bad file."""
    from gcs.scenario import load_scenario
    from planner.schema import ScenarioError, load_toml
    from vehicle_sim.scenario import load_sim_scenario

    doc = scenario_variant(load_toml(src), config, with_guidance=with_guidance)
    folder.mkdir(parents=True, exist_ok=True)
    path = folder / "scenario.toml"
    path.write_text(toml_dumps(doc))
    try:
        load_scenario(path)
        load_sim_scenario(path)
    except ScenarioError as exc:   # name the user's file, not the temporary variant
        raise ScenarioError(exc.key, f"{exc.reason} (in {src} as configuration {config.name})") from None
    return path


# -- one run (in a worker process) --------------------------------------------------------
_LEG = re.compile(r"(?:^|; )leg \d+: ")
_MORE = re.compile(r"; and (\d+) more$")


def _legs_in(summary: str) -> int:
    """Legs named in a not-flyable summary (:meth:`planner.flyable.Flyability.summary`:
    the first three legs, then ``"; and N more"``); at least one, as the order was not flyable."""
    more = _MORE.search(summary)
    return max(1, len(_LEG.findall(summary)) + (int(more.group(1)) if more else 0))


def _not_flyable(orders) -> dict | None:
    """Mission orders, and their legs, that the planner reported not flyable in one run;
    None when no order carries the planner's verdict (a planner that does not check)."""
    checked = [o for o in orders if getattr(o, "flyable", None) is not None]
    if not checked:
        return None
    bad = [o for o in checked if o.flyable is False]
    return {"orders": len(bad), "legs": sum(_legs_in(getattr(o, "not_flyable", "") or "") for o in bad),
            "orders_checked": len(checked)}


def _field(e, name: str):
    return e.get(name) if isinstance(e, dict) else getattr(e, name)


def named_entries(entries, events) -> dict:
    """Transit obstacle entries by what the planner said of the mission in force (the
    agent's last ``mission`` event at or before the entry).

    Returns
    -------
    dict
        ``not_flyable`` (the mission was reported not flyable), ``caution`` (reported
        flyable only within the flight model's margin, or its loiter noted), ``clear``
        (reported flyable and clear: nothing named it) and ``before`` (no mission yet).
    """
    missions: dict[int, list] = {}
    for e in events:
        if e.get("kind") == "mission":
            missions.setdefault(int(e["sysid"]) - 1, []).append(e)
    out = {"not_flyable": 0, "caution": 0, "clear": 0, "before": 0}
    for entry in entries:
        if _field(entry, "on_station"):
            continue
        t, agent = float(_field(entry, "t")), int(_field(entry, "agent"))
        flown = [m for m in missions.get(agent, ()) if m["t"] <= t]
        if not flown:
            out["before"] += 1
        elif flown[-1].get("flyable") is False:
            out["not_flyable"] += 1
        elif flown[-1].get("caution") or flown[-1].get("loiter_note"):
            out["caution"] += 1
        else:
            out["clear"] += 1
    return out


def run_job(job: Job) -> dict:
    """Fly one job and write its ``metrics.json`` (the offline runner's format); returns
    the metrics (less the OSPA series) and the not-flyable count, or the error."""
    t0 = time.perf_counter()
    try:
        from gcs.report import write_report

        from ..offline import run_offline

        run = run_offline(job.scenario_path, seed=job.seed, duration_s=job.duration_s, keep_history=False)
        write_report(run.record(), job.run_dir, title=f"bench safety: {job.scenario}, {job.config}, seed {job.seed}")
        # The decisions only: the per-scan estimate lines would make hundreds of MB over a sweep.
        with open(job.run_dir / "events.jsonl", "w") as f:
            f.writelines(json.dumps(e) + "\n" for e in run.events if e.get("kind") in ("mission", "replan"))
        metrics = {k: v for k, v in run.metrics.items() if k != "ospa_series"}
        return {"metrics": metrics, "not_flyable": _not_flyable(run.orders),
                "named": named_entries(run.obstacle_entries, run.events), "wall_s": time.perf_counter() - t0}
    except Exception:   # one failed run is reported in its row, the others still count
        return {"error": traceback.format_exc(limit=8), "wall_s": time.perf_counter() - t0}


# -- rows ---------------------------------------------------------------------------------
def _median(values) -> float | None:
    vals = [v for v in values if v is not None]
    return float(statistics.median(vals)) if vals else None


def _reached_share(m: dict) -> float:
    caps = m["capture_t_s"]
    return sum(1 for c in caps if c is not None) / len(caps) if caps else 0.0


def summarise_cell(metrics: list[dict], not_flyable: list[dict | None], named: list[dict] | None = None) -> dict:
    """One table cell group from the per-seed metrics of one scenario and configuration.

    Parameters
    ----------
    metrics : list of dict
        The ``run`` objects of the seeds' ``metrics.json``, failed runs left out.
    not_flyable : list of dict or None
        Per seed, the orders and legs reported not flyable (:func:`_not_flyable`; None:
        the planner reported nothing).
    named : list of dict, optional
        Per seed, the transit entries by what the planner said (:func:`named_entries`).
    """
    transit = [m["obstacle_entries_transit"] for m in metrics]
    seps = [m["min_separation_3d_m"] for m in metrics if m["min_separation_3d_m"] is not None]
    below = [m for m in metrics if m["min_separation_3d_m"] is not None
             and m["min_separation_3d_m"] < m["min_separation_m"]]
    done = [m for m in metrics if m["completed"]]
    legs = [n["legs"] for n in not_flyable if n is not None]
    return {
        "transit_entries_median": _median(transit),
        "transit_entries_max": max(transit) if transit else None,
        "zero_transit_share": sum(1 for t in transit if t == 0) / len(transit) if transit else None,
        "station_entries_median": _median(m["obstacle_entries_station"] for m in metrics),
        "min_separation_3d_m": min(seps) if seps else None,
        "seeds_below_separation": len(below),
        "min_separation_m": metrics[0]["min_separation_m"] if metrics else None,
        "targets_reached_median": _median(_reached_share(m) for m in metrics),
        "completed_seeds": len(done),
        "t_complete_median_s": _median(m["t_complete_s"] for m in done),
        "switches_per_vehicle_min_median": _median(m["target_switches_per_agent_min"] for m in metrics),
        "uploads_per_vehicle_min_median": _median(m["uploads_per_vehicle_min"] for m in metrics),
        "legs_not_flyable_median": _median(legs),
        "legs_not_flyable_max": max(legs) if legs else None,
        "legs_not_flyable_total": sum(legs) if legs else None,
        "orders_not_flyable_total": sum(n["orders"] for n in not_flyable if n is not None) if legs else None,
        # Entries on missions the planner called flyable and clear: the ones it did not name.
        "transit_unnamed_total": sum(n["clear"] + n["before"] for n in named) if named else None,
        "transit_caution_total": sum(n["caution"] for n in named) if named else None,
        "transit_entries_total": sum(transit),
    }


def _run_line(job: Job, res: dict) -> str:
    """One run in a progress line."""
    if "error" in res:
        return f"{job.scenario} {job.config} seed {job.seed}: FAILED ({res['error'].strip().splitlines()[-1]})"
    m = res["metrics"]
    done = f"done {m['t_complete_s']:.0f} s" if m["completed"] else "not complete"
    reached = sum(1 for c in m["capture_t_s"] if c is not None)
    return (f"{job.scenario} {job.config} seed {job.seed}: {m['obstacle_entries_transit']} transit entries, "
            f"{reached}/{len(m['capture_t_s'])} targets, {done} (wall {res['wall_s']:.0f} s)")


def _execute(jobs: list[Job], *, workers: int, progress) -> dict[Job, dict]:
    """Run the jobs, ``workers`` at a time; ``progress(k, n, job, result)`` after each."""
    results: dict[Job, dict] = {}
    if workers == 1:    # in this process: tracebacks and debuggers work as usual
        for k, job in enumerate(jobs, 1):
            results[job] = run_job(job)
            progress(k, len(jobs), job, results[job])
        return results
    # Fresh interpreters rather than forks: the parent may hold threads (numba, a test
    # runner) that a fork would copy in an undefined state.
    ctx = multiprocessing.get_context("spawn")
    with concurrent.futures.ProcessPoolExecutor(max_workers=workers, mp_context=ctx) as pool:
        futures = {pool.submit(run_job, job): job for job in jobs}
        try:
            for k, fut in enumerate(concurrent.futures.as_completed(futures), 1):
                job = futures[fut]
                results[job] = fut.result()
                progress(k, len(jobs), job, results[job])
        except BaseException:
            pool.shutdown(wait=False, cancel_futures=True)
            raise
    return results


def _row(name: str, src: Path, cfg: Config, jobs: list[Job], results: dict[Job, dict], *, variant: Path, out: Path,
         with_guidance: bool) -> dict:
    """The JSON row of one scenario and configuration, from its jobs' results."""
    from planner.schema import load_toml

    good = [j for j in jobs if "error" not in results[j]]
    planner = load_toml(variant).get("planner", {})
    return {
        "scenario": name, "scenario_file": str(src), "config": cfg.name, "path_model": cfg.path_model,
        "guidance": cfg.guidance if with_guidance else None,
        "altitude_layers_m": float(planner.get("altitude_layers_m", 0.0)),
        "seeds": [j.seed for j in good], "failed_seeds": [j.seed for j in jobs if "error" in results[j]],
        **summarise_cell([results[j]["metrics"] for j in good], [results[j]["not_flyable"] for j in good],
                         [results[j]["named"] for j in good if "named" in results[j]]),
        "runs": [{"seed": j.seed, "folder": str(j.run_dir.relative_to(out)), "not_flyable": results[j]["not_flyable"],
                  "named": results[j].get("named")}
                 for j in good],
        "errors": {str(j.seed): results[j]["error"] for j in jobs if "error" in results[j]},
    }


def run_bench(*, scenarios: list[tuple[str, Path]], configs: tuple[Config, ...], seeds: tuple[int, ...],
              out: Path, workers: int = 2, duration_s: float | None = None, progress=None) -> dict:
    """Fly every scenario x configuration x seed and return the table as a JSON-ready dict.

    Parameters
    ----------
    scenarios : list of (name, path)
    configs : tuple of Config
    seeds : tuple of int
    out : Path
        Folder of the variants' scenario files and the runs' ``metrics.json``.
    workers : int
        Runs at once (separate processes; 1: one after another in this process).
    duration_s : float, optional
        Overrides ``[run] duration_s``.
    progress : callable, optional
        ``progress(k, n, job, result)`` after each run.

    Returns
    -------
    dict
        ``rows`` (one per scenario and configuration, with its per-seed figures and the
        run folders relative to ``out``) and ``notes``.
    """
    with_guidance = guidance_supported()
    jobs, variants = [], {}
    for name, src in scenarios:
        for cfg in configs:
            folder = out / name / cfg.slug
            variants[name, cfg.name] = path = write_variant(src, cfg, folder, with_guidance=with_guidance)
            jobs += [Job(name, cfg.name, path, s, folder / f"seed-{s}", duration_s) for s in seeds]
    results = _execute(jobs, workers=workers, progress=progress or (lambda *a: None))
    rows = [_row(name, src, cfg, [j for j in jobs if j.scenario == name and j.config == cfg.name], results,
                 variant=variants[name, cfg.name], out=out, with_guidance=with_guidance)
            for name, src in scenarios for cfg in configs]
    notes = []
    if not with_guidance:
        notes.append("[sim] guidance is not in this schema yet: every row flies the simulator's built-in guidance, "
                     "so flyable/l1 is flyable/pursuit")
    if all(r["legs_not_flyable_median"] is None for r in rows):
        notes.append("no run reported not-flyable legs (the planner does not report them yet): column '-'")
    return {"benchmark": "safety", "seeds": list(seeds), "duration_s": duration_s, "rows": rows, "notes": notes}


# -- the table ----------------------------------------------------------------------------
def _f(v, spec: str = ".0f", unit: str = "") -> str:
    return "-" if v is None else f"{v:{spec}}{unit}"


COLUMNS = (  # header, width, cell
    ("scenario", -16, lambda r: r["scenario"]),
    ("config", -15, lambda r: r["config"]),
    ("seeds", 5, lambda r: str(len(r["seeds"])) + (f"+{len(r['failed_seeds'])}!" if r["failed_seeds"] else "")),
    ("transit med/max", 15, lambda r: f"{_f(r['transit_entries_median'], 'g')}/{_f(r['transit_entries_max'], 'g')}"),
    ("0 transit", 9, lambda r: _f(r["zero_transit_share"], ".0%")),
    ("station med", 11, lambda r: _f(r["station_entries_median"], "g")),
    ("min sep m", 9, lambda r: _f(r["min_separation_3d_m"], ".1f")),
    ("below sep", 9, lambda r: str(r["seeds_below_separation"])),
    ("reached", 7, lambda r: _f(r["targets_reached_median"], ".0%")),
    ("complete", 8, lambda r: f"{r['completed_seeds']}/{len(r['seeds'])}"),
    ("t done s", 8, lambda r: _f(r["t_complete_median_s"], ".1f")),
    ("switch/min", 10, lambda r: _f(r["switches_per_vehicle_min_median"], ".3f")),
    ("upload/min", 10, lambda r: _f(r["uploads_per_vehicle_min_median"], ".3f")),
    ("unflyable med/max", 17,
     lambda r: f"{_f(r['legs_not_flyable_median'], 'g')}/{_f(r['legs_not_flyable_max'], 'd')}"),
    ("unnamed/all", 11, lambda r: f"{_f(r.get('transit_unnamed_total'), 'd')}/{r.get('transit_entries_total', 0)}"),
)


def _cells(values, widths) -> str:
    return " ".join(f"{v:<{-w}}" if w < 0 else f"{v:>{w}}" for v, w in zip(values, widths)).rstrip()


def format_table(table: dict) -> str:
    """The table as text: one line per scenario and configuration, a rule between scenarios."""
    widths = [w for _, w, _ in COLUMNS]
    header = _cells([h for h, _, _ in COLUMNS], widths)
    lines = [header, "-" * len(header)]
    last = None
    for r in table["rows"]:
        if last is not None and r["scenario"] != last:
            lines.append("")
        last = r["scenario"]
        lines.append(_cells([cell(r) for _, _, cell in COLUMNS], widths))
    lines += ["-" * len(header),
              "seeds: runs finished (+k!: k failed, see stderr); transit / station: obstacle-cell entries per mission, "
              "in transit / within 150 m of a live target; 0 transit: seeds with none;",
              "min sep: closest two live agents in 3D over all seeds; below sep: seeds closer than "
              "[planner] min_separation_m; reached: targets captured (median share);",
              "complete: seeds completed, t done their median time; switch/min, upload/min: target switches and "
              "uploads per vehicle per minute (medians);",
              "unflyable: legs of the missions sent that the planner reported not flyable at the turn radius, "
              "per run;",
              "unnamed/all: transit entries over all seeds made on a mission the planner reported flyable with no "
              "caution, of all transit entries."]
    lines += [f"note: {n}" for n in table["notes"]]
    return "\n".join(lines)


# -- command line -------------------------------------------------------------------------
def _parser() -> argparse.ArgumentParser:
    p = argparse.ArgumentParser(prog="swarm-gcs bench safety", description=__doc__.split("\n\n")[0],
                                epilog="configurations: " + "; ".join(
                                    f"{c.name} = path_model {c.path_model}, guidance {c.guidance}, altitude_layers_m "
                                    f"{'scenario' if c.altitude_layers_m is None else f'{c.altitude_layers_m:g}'}"
                                    for c in CONFIGS))
    p.add_argument("--seeds", default="1-20", metavar="A-B",
                   help="seeds: N, A-B or a comma list (default 1-20)")
    p.add_argument("--scenarios", nargs="+", default=list(DEFAULT_SCENARIOS), metavar="NAME",
                   help="bundled scenario names or scenario files (default: " + " ".join(DEFAULT_SCENARIOS) + ")")
    p.add_argument("--configs", nargs="+", metavar="NAME", help="rows to run (default: all; " +
                   ", ".join(c.name for c in CONFIGS) + ")")
    p.add_argument("--quick", action="store_true", help=f"the first {QUICK_SEEDS} seeds only (a smoke test)")
    p.add_argument("--workers", type=int, default=2, help="runs at once, one process each (default 2; 1: in process)")
    p.add_argument("--duration", type=float, metavar="S", help="override [run] duration_s")
    p.add_argument("--out", type=Path, metavar="DIR",
                   help="keep the scenario variants and each run's metrics.json in DIR (default: a temporary "
                        "folder, removed)")
    p.add_argument("--json", type=Path, metavar="PATH", help="also write the table as JSON to PATH")
    return p


def _progress_printer(total: int):
    """A ``progress(k, n, job, result)`` for :func:`run_bench`: a bar with the ETA on a
    terminal, else a line per run (:class:`lab.progress.Progress`), on stderr."""
    bar = Progress(total, unit="run", stream=sys.stderr)

    def progress(k: int, n: int, job: Job, res: dict) -> None:
        bar.item(_run_line(job, res), failed="error" in res)
        if k == n:
            bar.close()

    return progress


def _report_failures(rows: list[dict]) -> int:
    """Print each distinct error once on stderr, with the runs it stopped; returns how many runs failed."""
    by_error: dict[str, list[str]] = {}
    for r in rows:
        for seed, err in r["errors"].items():
            by_error.setdefault(err, []).append(f"{r['scenario']} {r['config']} seed {seed}")
    for err, runs in by_error.items():
        print(f"{len(runs)} run(s) failed ({', '.join(runs)}):\n{err}", file=sys.stderr)
    return sum(len(runs) for runs in by_error.values())


def main(argv: list[str] | None = None) -> int:
    """Run the benchmark and print the table; returns 0, or 1 if a run failed."""
    from planner.schema import ScenarioError

    p = _parser()
    args = p.parse_args(argv)
    try:
        seeds = parse_seeds(args.seeds)
        scenarios = resolve_scenarios(args.scenarios)
        configs = select_configs(args.configs)
    except ValueError as exc:
        p.error(str(exc))
    if args.workers < 1:
        p.error("--workers must be >= 1")
    if args.duration is not None and not args.duration > 0:
        p.error("--duration must be > 0")
    seeds = seeds[:QUICK_SEEDS] if args.quick else seeds
    n = len(scenarios) * len(configs) * len(seeds)
    print(f"bench safety: {len(scenarios)} scenarios x {len(configs)} configurations x {len(seeds)} seeds "
          f"= {n} offline runs, {args.workers} at a time", file=sys.stderr, flush=True)
    with tempfile.TemporaryDirectory(prefix="bench-safety-") as tmp:
        out = args.out or Path(tmp)
        try:
            table = run_bench(scenarios=scenarios, configs=configs, seeds=seeds, out=out, workers=args.workers,
                              duration_s=args.duration,
                              progress=_progress_printer(len(scenarios) * len(configs) * len(seeds)))
        except ScenarioError as exc:
            print(f"swarm-gcs bench safety: scenario error: {exc}", file=sys.stderr)
            return 2
        except KeyboardInterrupt:
            print("swarm-gcs bench safety: interrupted", file=sys.stderr)
            return 130
    table["out"] = None if args.out is None else str(args.out)
    print(f"safety of flown missions: seeds {args.seeds if not args.quick else ','.join(map(str, seeds))}, "
          f"offline runs (simulated world + ground station brain)")
    print(format_table(table))
    if args.json:
        args.json.parent.mkdir(parents=True, exist_ok=True)
        args.json.write_text(json.dumps(table, indent=1))
        print(f"wrote {args.json}", file=sys.stderr)
    failed = _report_failures(table["rows"])
    return 1 if failed else 0


if __name__ == "__main__":  # pragma: no cover
    sys.exit(main())
