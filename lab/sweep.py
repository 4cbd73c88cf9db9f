"""``swarm-gcs sweep``: offline runs over the cross product of scenario values, seeds in each.

``--set KEY=V1,V2,...`` (repeatable) names a scenario key by its dotted name, as the
scenario schema and its error messages do (``sensor.clutter_rate``,
``planner.replan_period_s``, ``agents[0].speed``), and the values to try; each value is
read as a TOML value (``5``, ``2.5``, ``true``, ``"text"``), and a word that is none of
those as a string (``closest``). Every cell of the cross product is the scenario's parsed
document with its values set, validated by the ground station's and the simulator's
schemas (:func:`gcs.scenario.parse_scenario`, :func:`vehicle_sim.scenario.parse_sim_scenario`)
before anything runs: a bad key or value fails the whole sweep with the schema's message.

Into ``OUT``:

- ``cells/cell-003/scenario.toml`` (the cell's scenario: ``swarm-gcs offline`` flies it
  again) and ``cells/cell-003/seeds/seed-0007.json`` (:mod:`lab.store`, written as each
  run finishes; ``--resume`` runs only the missing ones);
- ``results.csv``: one row per run, the swept keys, the seed and every scalar metric;
- ``summary.csv``: one row per cell: completion rate with its 95 % Wilson interval, the
  median time to complete with its 95 % order-statistic interval, means with 95 % bootstrap
  intervals of the target and agent OSPA, transit obstacle entries and the closest 3D
  separation (and its minimum over the runs);
- ``figures/METRIC-vs-KEY.png``: each of those against each swept key, with intervals, one
  line per combination of the other keys;
- ``report.md`` tying them together.
"""

from __future__ import annotations

import copy
import csv
import hashlib
import itertools
import json
import math
import re
import statistics
import sys
import threading
import tomllib
from dataclasses import dataclass
from pathlib import Path

from planner.schema import ScenarioError, load_toml

from .pool import SeedTask, make_backend
from .progress import Progress
from .seeds import seed_line
from .store import JobMismatch, SeedStore
from .tomlout import dumps

__all__ = ["Cell", "apply_override", "build_cells", "parse_set", "run_sweep", "summarise_cell", "wilson"]

_SEGMENT = re.compile(r"^([A-Za-z0-9_-]+)(?:\[(\d+)\])?$")

#: The summary's metrics: (column stem, what it is, unit), in the report's order.
FIGURE_METRICS = (
    ("completion_rate", "completion rate (95 % Wilson interval)", ""),
    ("t_complete_s", "median time to complete (95 % order-statistic interval)", "s"),
    ("targets.ospa_mean_m", "mean target OSPA (95 % bootstrap interval)", "m"),
    ("agents.ospa_mean_m", "mean agent OSPA (95 % bootstrap interval)", "m"),
    ("obstacle_entries_transit", "mean obstacle cell entries in transit (95 % bootstrap interval)", ""),
    ("min_separation_3d_m", "mean closest 3D separation of two agents (95 % bootstrap interval)", "m"),
)
_MEANS = ("targets.ospa_mean_m", "agents.ospa_mean_m", "obstacle_entries_transit", "min_separation_3d_m")


# -- the cells ---------------------------------------------------------------------------

def _split_values(text: str) -> list[str]:
    """Split on commas outside quotes and brackets."""
    out, cur, depth, quote = [], [], 0, None
    for ch in text:
        if quote:
            cur.append(ch)
            if ch == quote:
                quote = None
        elif ch in "\"'":
            quote = ch
            cur.append(ch)
        elif ch in "[{":
            depth += 1
            cur.append(ch)
        elif ch in "]}":
            depth -= 1
            cur.append(ch)
        elif ch == "," and depth == 0:
            out.append("".join(cur))
            cur = []
        else:
            cur.append(ch)
    out.append("".join(cur))
    return [v.strip() for v in out]


def _value(text: str):
    try:
        return tomllib.loads(f"v = {text}")["v"]
    except tomllib.TOMLDecodeError:
        return text


def parse_set(text: str) -> tuple[str, list]:
    """``KEY=V1,V2,...`` -> (key, values); ValueError for a malformed one."""
    key, sep, values = text.partition("=")
    key = key.strip()
    if not sep or not key:
        raise ValueError(f"--set {text!r}: expected KEY=V1,V2,... (e.g. sensor.clutter_rate=5,10,20)")
    vals = [_value(v) for v in _split_values(values)]
    if any(v == "" for v in vals):
        raise ValueError(f"--set {text!r}: an empty value")
    for seg in key.split("."):
        if not _SEGMENT.match(seg):
            raise ValueError(f"--set {text!r}: {seg!r} is not a key (dotted names, e.g. planner.replan_period_s "
                             f"or agents[0].speed)")
    return key, vals


def apply_override(doc: dict, key: str, value) -> None:
    """Set the dotted ``key`` of ``doc`` to ``value`` (tables created as needed; the
    schema says afterwards whether the key exists). ScenarioError when the path crosses
    something that is not a table or an array element that does not exist."""
    node, path = doc, []
    segments = key.split(".")
    for i, seg in enumerate(segments):
        name, index = _SEGMENT.match(seg).groups()
        path.append(name)
        last = i == len(segments) - 1
        where = ".".join(path)
        if index is not None:
            arr = node.get(name)
            if not isinstance(arr, list) or not int(index) < len(arr) or not isinstance(arr[int(index)], dict):
                n = len(arr) if isinstance(arr, list) else 0
                raise ScenarioError(f"{where}[{index}]", f"no such element in the scenario ({n} there)")
            path[-1] = f"{name}[{index}]"
            if last:
                raise ScenarioError(f"{where}[{index}]", "is a table: set one of its keys")
            node = arr[int(index)]
            continue
        if last:
            node[name] = value
            return
        nxt = node.setdefault(name, {})
        if not isinstance(nxt, dict):
            raise ScenarioError(where, "is not a table")
        node = nxt


@dataclass(frozen=True)
class Cell:
    index: int
    values: tuple            # ((key, value), ...) in the order of the --set options
    scenario_text: str

    @property
    def name(self) -> str:
        return f"cell-{self.index:03d}"

    @property
    def label(self) -> str:
        return ", ".join(f"{k}={_show(v)}" for k, v in self.values)


def _show(v) -> str:
    return json.dumps(v) if isinstance(v, str) and ("," in v or not v) else str(v).lower() if isinstance(v, bool) \
        else str(v)


def build_cells(scenario_path: Path, sets: list[tuple[str, list]]) -> list[Cell]:
    """Every cell, each validated by both schemas (ScenarioError: the schema's message and
    the cell's values)."""
    from gcs.scenario import parse_scenario
    from vehicle_sim.scenario import parse_sim_scenario

    base = load_toml(scenario_path)
    parse_scenario(copy.deepcopy(base))
    parse_sim_scenario(copy.deepcopy(base))
    keys = [k for k, _ in sets]
    cells = []
    for index, combo in enumerate(itertools.product(*(vals for _, vals in sets))):
        values = tuple(zip(keys, combo))
        doc = copy.deepcopy(base)
        try:
            for k, v in values:
                apply_override(doc, k, v)
            parse_scenario(copy.deepcopy(doc))
            parse_sim_scenario(copy.deepcopy(doc))
        except ScenarioError as exc:
            where = ", ".join(f"{k}={_show(v)}" for k, v in values)
            raise ScenarioError(exc.key, f"{exc.reason} (sweep cell {where})") from None
        cells.append(Cell(index, values, dumps(doc)))
    return cells


# -- statistics --------------------------------------------------------------------------

Z95 = 1.959963984540054


def wilson(k: int, n: int, z: float = Z95) -> tuple[float | None, float | None]:
    """Wilson score interval of a proportion k / n (None, None for n = 0)."""
    if n == 0:
        return None, None
    p = k / n
    denom = 1.0 + z * z / n
    centre = (p + z * z / (2 * n)) / denom
    half = z * math.sqrt(p * (1 - p) / n + z * z / (4 * n * n)) / denom
    return (0.0 if k == 0 else max(0.0, centre - half)), (1.0 if k == n else min(1.0, centre + half))


def median_interval(values, level: float = 0.95) -> tuple[float | None, float | None]:
    """Distribution-free interval of the median from order statistics: (x_(j), x_(n+1-j))
    with the largest j whose coverage 1 - 2 P(B <= j - 1), B ~ Bin(n, 1/2), is at least
    ``level``; (None, None) when even (min, max) covers less (n < 6 at 95 %)."""
    from scipy.stats import binom

    x = sorted(values)
    n = len(x)
    j = 0
    while j + 1 <= n // 2 and 2 * binom.cdf(j, n, 0.5) <= 1 - level:
        j += 1
    if j == 0:
        return None, None
    return float(x[j - 1]), float(x[n - j])


def bootstrap_mean(values, *, n_boot: int = 2000, level: float = 0.95, seed: int = 0):
    """Mean and its percentile-bootstrap interval (seeded: the same table every time)."""
    import numpy as np

    a = np.asarray([v for v in values if v is not None and math.isfinite(v)], dtype=float)
    if len(a) == 0:
        return None, None, None
    if len(a) == 1:
        return float(a[0]), float(a[0]), float(a[0])
    rng = np.random.default_rng(seed)
    means = a[rng.integers(0, len(a), (n_boot, len(a)))].mean(axis=1)
    lo, hi = np.quantile(means, [(1 - level) / 2, (1 + level) / 2])
    return float(a.mean()), float(lo), float(hi)


def _get(m: dict, dotted: str):
    for part in dotted.split("."):
        if not isinstance(m, dict):
            return None
        m = m.get(part)
    return m


def summarise_cell(recs: list[dict]) -> dict:
    """The summary row of one cell's run records (ok and failed)."""
    ok = [r["metrics"] for r in recs if r.get("status") == "ok"]
    n = len(ok)
    done = [m for m in ok if m["completed"]]
    row = {"n_runs": n, "n_failed": len(recs) - n, "completed": len(done),
           "completion_rate": len(done) / n if n else None}
    row["completion_rate_lo"], row["completion_rate_hi"] = wilson(len(done), n)
    t = [m["t_complete_s"] for m in done]
    row["t_complete_s_median"] = float(statistics.median(t)) if t else None
    row["t_complete_s_lo"], row["t_complete_s_hi"] = median_interval(t) if t else (None, None)
    for name in _MEANS:
        row[f"{name}_mean"], row[f"{name}_lo"], row[f"{name}_hi"] = bootstrap_mean([_get(m, name) for m in ok])
    seps = [m["min_separation_3d_m"] for m in ok if m.get("min_separation_3d_m") is not None]
    row["min_separation_3d_m_min"] = min(seps) if seps else None
    return row


def _flatten(m: dict, prefix: str = "") -> dict:
    """Scalar metrics, nested tables as dotted names; arrays left out."""
    out = {}
    for k, v in m.items():
        name = f"{prefix}{k}"
        if isinstance(v, dict):
            out.update(_flatten(v, name + "."))
        elif v is None or isinstance(v, (bool, int, float, str)):
            out[name] = v
    return out


# -- the command -------------------------------------------------------------------------

def run_sweep(scenario_path: Path, *, sets: list[str], seeds: int, first_seed: int | None, duration_s,
              out: Path, workers: int | None = None, scheduler: str | None = None, resume: bool = False,
              brain_config=None) -> int:
    """Validate every cell, run what is not done, write the tables, figures and report;
    returns the exit code (0; 1 when a run failed; 2 for a usage error)."""
    scenario_path, out = Path(scenario_path), Path(out)
    try:
        parsed = [parse_set(s) for s in sets]
    except ValueError as exc:
        print(f"swarm-gcs: {exc}", file=sys.stderr)
        return 2
    keys = [k for k, _ in parsed]
    if len(set(keys)) != len(keys):
        print(f"swarm-gcs: a key set twice: {', '.join(sorted({k for k in keys if keys.count(k) > 1}))}",
              file=sys.stderr)
        return 2
    cells = build_cells(scenario_path, parsed)    # ScenarioError before anything runs
    from gcs.scenario import load_scenario

    first = load_scenario(scenario_path).run.seed if first_seed is None else first_seed
    seed_list = [first + k for k in range(seeds)]
    job = {"scenario_sha256": hashlib.sha256(scenario_path.read_bytes()).hexdigest(),
           "sets": [[k, v] for k, v in parsed], "duration_s": duration_s, "brain_config": repr(brain_config)}
    jobs = SeedStore(out)
    stores = {c.name: SeedStore(out / "cells" / c.name / "seeds") for c in cells}
    done = {c.name: {s: r for s, r in stores[c.name].ok().items() if s in seed_list} if resume else {}
            for c in cells}
    tasks = [SeedTask(key=f"{c.name}/seed-{s:04d}", scenario_text=c.scenario_text, seed=s, brain_config=brain_config,
                      duration_s=duration_s, local_numba_cache=bool(scheduler) and scheduler != "local")
             for s in seed_list for c in cells if s not in done[c.name]]
    backend = make_backend(workers=workers, scheduler=scheduler, n_tasks=len(tasks))   # the extra, first
    if not resume:
        for st in stores.values():
            st.clear()
    try:
        jobs.check_job(job, resume=resume)
    except JobMismatch as exc:
        print(f"swarm-gcs: {exc}", file=sys.stderr)
        return 2
    for c in cells:
        folder = out / "cells" / c.name
        folder.mkdir(parents=True, exist_ok=True)
        (folder / "scenario.toml").write_text(c.scenario_text)
        (folder / "cell.json").write_text(json.dumps({"cell": c.index, "values": dict(c.values)}, indent=1))
    n_done = sum(len(d) for d in done.values())
    total = len(cells) * len(seed_list)
    by_name = {c.name: c for c in cells}
    print(f"sweep: {len(cells)} cells x {len(seed_list)} seeds = {total} runs"
          + (f", {n_done} done before" if n_done else "") + (f"; {len(tasks)} on {backend.name}" if tasks else ""),
          file=sys.stderr)
    lock = threading.Lock()
    with Progress(total, done=n_done, unit="run") as progress:
        def on_result(rec: dict) -> None:
            name = rec["key"].split("/")[0]
            with lock:
                stores[name].write(rec)
                progress.item(f"{name} ({by_name[name].label}) {seed_line(rec['seed'], rec)}",
                              failed=rec["status"] != "ok")

        with backend:
            backend.run(tasks, on_result)
    return _write_outputs(out, scenario_path, cells, stores, seed_list, keys)


def _write_outputs(out: Path, scenario_path: Path, cells, stores, seed_list, keys) -> int:
    rows, summary = [], []
    failed_runs = []
    for c in cells:
        recs = stores[c.name].read_all()
        cell_recs = [recs[s] for s in seed_list if s in recs]
        for s in seed_list:
            r = recs.get(s)
            if r is None:
                continue
            row = {"cell": c.index, **dict(c.values), "seed": s, "status": r["status"], "error": r.get("error")}
            if r["status"] == "ok":
                row.update(_flatten(r["metrics"]))
            else:
                failed_runs.append((c, s, r.get("error")))
            rows.append(row)
        summary.append({"cell": c.index, **dict(c.values), **summarise_cell(cell_recs)})
    _csv(out / "results.csv", rows)
    _csv(out / "summary.csv", summary)
    figures = _figures(out / "figures", summary, keys, cells)
    report = _report(out, scenario_path, cells, summary, keys, seed_list, figures, failed_runs)
    n_ok = sum(r["status"] == "ok" for r in rows)
    missing = len(cells) * len(seed_list) - len(rows)
    print(f"sweep: {n_ok} runs done, {len(failed_runs)} failed" + (f", {missing} not run" if missing else "")
          + f" over {len(cells)} cells")
    for row in summary:
        label = ", ".join(f"{k}={_show(row[k])}" for k in keys)
        rate = "n/a" if row["completion_rate"] is None else f"{row['completion_rate']:.0%}"
        print(f"  {label}: completion {rate} of {row['n_runs']}, median time to complete "
              f"{_fmt(row['t_complete_s_median'])} s")
    print(f"report: {report}")
    return 1 if failed_runs or missing else 0


def _csv(path: Path, rows: list[dict]) -> None:
    columns: list[str] = []
    for r in rows:
        for k in r:
            if k not in columns:
                columns.append(k)
    with open(path, "w", newline="") as f:
        w = csv.DictWriter(f, fieldnames=columns)
        w.writeheader()
        for r in rows:
            w.writerow({k: ("" if r.get(k) is None else r.get(k)) for k in columns})


def _fmt(v, digits: int = 1) -> str:
    if v is None:
        return "n/a"
    if isinstance(v, float):
        return f"{v:.{digits}f}"
    return str(v)


def _interval(row: dict, stem: str, centre: str, digits: int = 1, scale: float = 1.0) -> str:
    c, lo, hi = row.get(centre), row.get(f"{stem}_lo"), row.get(f"{stem}_hi")
    if c is None:
        return "n/a"
    text = f"{c * scale:.{digits}f}"
    if lo is not None and hi is not None:
        text += f" ({lo * scale:.{digits}f}-{hi * scale:.{digits}f})"
    return text


def _figure_file(stem: str, key: str) -> str:
    return re.sub(r"[^A-Za-z0-9_.=-]+", "_", f"{stem}-vs-{key}") + ".png"


def _centre(stem: str) -> str:
    return {"completion_rate": "completion_rate", "t_complete_s": "t_complete_s_median"}.get(stem, f"{stem}_mean")


def _figures(folder: Path, summary: list[dict], keys: list[str], cells) -> list[tuple[str, str, str]]:
    """One PNG per metric and swept key; returns (metric, key, file relative to OUT)."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    folder.mkdir(parents=True, exist_ok=True)
    out = []
    for stem, what, unit in FIGURE_METRICS:
        centre = _centre(stem)
        for key in keys:
            others = [k for k in keys if k != key]
            xs = list(dict.fromkeys(row[key] for row in summary))
            numeric = all(isinstance(x, (int, float)) and not isinstance(x, bool) for x in xs)
            pos = {x: (float(x) if numeric else i) for i, x in enumerate(xs)}
            fig, ax = plt.subplots(figsize=(6.4, 4.0))
            groups, labelled = {}, False
            for row in summary:
                groups.setdefault(tuple(row[k] for k in others), []).append(row)
            for n, (g, rows) in enumerate(groups.items()):
                rows = sorted(rows, key=lambda r: pos[r[key]])
                pts = [(pos[r[key]], r[centre], r.get(f"{stem}_lo"), r.get(f"{stem}_hi")) for r in rows
                       if r[centre] is not None]
                if not pts:
                    continue
                shift = (n - (len(groups) - 1) / 2) * (0.04 * (max(pos.values()) - min(pos.values()) or 1.0)
                                                       if len(groups) > 1 else 0.0)
                x = [p[0] + shift for p in pts]
                y = [p[1] for p in pts]
                lo = [max(0.0, p[1] - p[2]) if p[2] is not None else 0.0 for p in pts]
                hi = [max(0.0, p[3] - p[1]) if p[3] is not None else 0.0 for p in pts]
                label = ", ".join(f"{k}={_show(v)}" for k, v in zip(others, g)) or None
                ax.errorbar(x, y, yerr=[lo, hi], marker="o", capsize=4, label=label)
                labelled = labelled or label is not None
            ax.set_xlabel(key)
            ax.set_ylabel(f"{stem}" + (f" ({unit})" if unit else ""))
            ax.set_title(what, fontsize=10)
            if not numeric:
                ax.set_xticks(list(pos.values()), [_show(x) for x in xs])
            elif len(xs) <= 8:
                ax.set_xticks([float(x) for x in xs])
            if stem == "completion_rate":
                ax.set_ylim(-0.05, 1.05)
            if labelled:
                ax.legend(fontsize=8)
            if not ax.has_data():
                ax.text(0.5, 0.5, "no values (e.g. no run completed)", ha="center", va="center",
                        transform=ax.transAxes)
            ax.grid(alpha=0.3)
            fig.tight_layout()
            name = _figure_file(stem, key)
            fig.savefig(folder / name, dpi=100)
            plt.close(fig)
            out.append((stem, key, f"figures/{name}"))
    return out


def _report(out: Path, scenario_path: Path, cells, summary, keys, seed_list, figures, failed_runs) -> Path:
    n_runs = sum(r["n_runs"] for r in summary)
    lines = [f"# Sweep: {scenario_path.stem}", "",
             f"Scenario `{scenario_path}`; seeds {seed_list[0]}-{seed_list[-1]} ({len(seed_list)}) in each of "
             f"{len(cells)} cells, the cross product of:", ""]
    for k in keys:
        vals = list(dict.fromkeys(dict(c.values)[k] for c in cells))
        lines.append(f"- `{k}` = {', '.join(_show(v) for v in vals)}")
    lines += ["", f"{n_runs} runs done, {len(failed_runs)} failed. One row per run in `results.csv` (the swept "
                  "keys, the seed and every scalar metric of `swarm-gcs offline`); one row per cell in "
                  "`summary.csv`. Each cell's scenario is `cells/cell-NNN/scenario.toml` "
                  f"(`swarm-gcs offline cells/cell-NNN/scenario.toml --seed {seed_list[0]} --seeds {len(seed_list)}` "
                  "flies it again), its runs' metrics `cells/cell-NNN/seeds/`.", "",
              "## Summary", "",
              "Completion: completed runs over runs done, 95 % Wilson interval. Time to complete: median over the "
              "completed runs, 95 % distribution-free interval from order statistics (n/a below 6 completed runs). "
              "OSPA (c = 100 m, p = 1, mean over the run), transit obstacle entries and closest 3D separation: "
              "mean over runs, 95 % percentile-bootstrap interval (2000 resamples, seeded).", ""]
    head = ["cell", *[f"`{k}`" for k in keys], "runs (failed)", "completion", "median time to complete (s)",
            "target OSPA (m)", "agent OSPA (m)", "transit obstacle entries", "closest 3D separation: mean (min) (m)"]
    lines += ["| " + " | ".join(head) + " |", "|" + "---|" * len(head)]
    for row in summary:
        sep = _interval(row, "min_separation_3d_m", "min_separation_3d_m_mean")
        if row.get("min_separation_3d_m_min") is not None:
            sep += f" ({row['min_separation_3d_m_min']:.1f})"
        rate = _interval(row, "completion_rate", "completion_rate", 0, 100)
        comp = "n/a" if row["completion_rate"] is None else f"{row['completed']}/{row['n_runs']} = {rate} %"
        cells_ = [str(row["cell"]), *[_show(row[k]) for k in keys], f"{row['n_runs']} ({row['n_failed']})", comp,
                  _interval(row, "t_complete_s", "t_complete_s_median"),
                  _interval(row, "targets.ospa_mean_m", "targets.ospa_mean_m_mean"),
                  _interval(row, "agents.ospa_mean_m", "agents.ospa_mean_m_mean"),
                  _interval(row, "obstacle_entries_transit", "obstacle_entries_transit_mean", 2), sep]
        lines.append("| " + " | ".join(cells_) + " |")
    lines += ["", "## Figures", ""]
    for stem, what, _ in FIGURE_METRICS:
        lines += [f"### {what[0].upper() + what[1:]}", ""]
        for s, key, file in figures:
            if s == stem:
                lines += [f"![{stem} against {key}]({file})", ""]
    if failed_runs:
        lines += ["## Failed runs", "", "| cell | seed | error |", "|---|---|---|"]
        for c, s, err in failed_runs:
            lines.append(f"| {c.index} ({c.label}) | {s} | {str(err).replace('|', '/')} |")
        lines.append("")
    path = out / "report.md"
    path.write_text("\n".join(lines))
    return path
