"""The run folder's report: figures in the style of the paper and ``report.md``.

* ``truth.png``: true agent and target trajectories, start (o) and end (x) markers,
  obstacles as black dots (the paper's Figures 4, 6, 8, 10);
* ``estimates.png``: both GLMB filters' estimates as black-outlined circles over the
  clutter drawn as transparent grey triangles (Figures 3, 5, 7, 9);
* ``ospa.png``: OSPA, OSPA(2) and cardinality over time for both trackers;
* ``plans.png``: the planned paths of every replan, lighter for older plans.
"""

from __future__ import annotations

import dataclasses
import json
import math
from pathlib import Path

import numpy as np

from .runfolder import RunRecord, run_truth

__all__ = ["vehicle_colour", "write_failed_report", "write_live_report", "write_report"]


def _plt():
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    return plt


def _area_axes(ax, run):
    xmin, ymin, xmax, ymax = run.scenario.mission.area.bounds_m
    ax.set_xlim(xmin, xmax)
    ax.set_ylim(ymin, ymax)
    ax.set_aspect("equal")
    ax.set_xlabel("east (m)")
    ax.set_ylabel("north (m)")


#: Up to this many vehicles each has its own legend entry; a larger swarm gets one entry
#: for all of them (a legend of 1,000 names covers the map), and smaller markers.
LEGEND_VEHICLES_MAX = 12


def _vehicle_label(agent: int, n_agents: int) -> str | None:
    """The legend label of vehicle ``agent`` in a figure of ``n_agents`` vehicles."""
    if n_agents <= LEGEND_VEHICLES_MAX:
        return f"v{agent + 1}"
    return f"{n_agents} vehicles (v1-v{n_agents}, colours repeat every 10)" if agent == 0 else None


def _marker_size(n_agents: int, size: float = 9.0) -> float:
    """Start and end markers shrink with the square root of the count past the legend's limit."""
    return size if n_agents <= LEGEND_VEHICLES_MAX else max(2.0, size * math.sqrt(LEGEND_VEHICLES_MAX / n_agents))


def vehicle_colour(agent: int):
    """The colour of agent ``agent`` (sysid ``agent + 1``) in every figure."""
    import matplotlib

    return matplotlib.colormaps["tab10"](agent % 10)


def _obstacle_cells(ax, run, *, alpha: float = 0.75):
    """Obstacles as filled cells (dots made a 25 % map look empty)."""
    from matplotlib.colors import ListedColormap

    grid = run.grid
    ax.imshow(grid.blocked, origin="lower", extent=grid.geometry.extent, interpolation="nearest",
              cmap=ListedColormap([(1, 1, 1, 0), (0.25, 0.25, 0.25, alpha)]), vmin=0, vmax=1, zorder=0)
    ax.plot([], [], "s", color=(0.25, 0.25, 0.25, alpha), label="obstacle")


def _danger_zones(ax, run, *, alpha: float = 0.22):
    """The scenario's danger zones as translucent cells over the map (one legend entry)."""
    zones = getattr(run.scenario.mission, "danger", ())
    if not zones or run.grid is None:
        return
    from matplotlib.colors import ListedColormap

    from planner.danger import zone_mask

    geom = run.grid.geometry
    colour = (0.85, 0.25, 0.0)
    for zone in zones:
        ax.imshow(zone_mask(geom, zone), origin="lower", extent=geom.extent, interpolation="nearest",
                  cmap=ListedColormap([(1, 1, 1, 0), (*colour, alpha)]), vmin=0, vmax=1, zorder=0.5)
    names = ", ".join(f"{z.id} {z.cost_per_m:g}/m" for z in zones)
    ax.plot([], [], "s", color=(*colour, 0.5), label=f"danger ({names})")


def _truth_figure(run, path: Path):
    plt = _plt()
    fig, ax = plt.subplots(figsize=(9, 6.6))
    _obstacle_cells(ax, run)
    _danger_zones(ax, run)
    A = np.array([t["agents"] for t in run.truth])          # (K, N, 2)
    T = np.array([t["targets"] for t in run.truth])         # (K, M, 2)
    a_alive = np.array([t["agent_alive"] for t in run.truth])
    t_alive = np.array([t["target_alive"] for t in run.truth])
    n, ms = A.shape[1], _marker_size(max(A.shape[1], T.shape[1]))
    lw, mew = (1.4, 2.0) if ms >= 9.0 else (0.7, 1.0)
    for i in range(n):
        k = np.flatnonzero(a_alive[:, i])
        if len(k):
            ax.plot(A[k, i, 0], A[k, i, 1], "-", color=vehicle_colour(i), lw=lw, label=_vehicle_label(i, n))
            ax.plot(A[k[0], i, 0], A[k[0], i, 1], "o", mfc="none", mec="red", ms=ms, mew=mew)
            ax.plot(A[k[-1], i, 0], A[k[-1], i, 1], "x", color="red", ms=ms, mew=mew)
    target_label = f"{T.shape[1]} targets" if T.shape[1] > LEGEND_VEHICLES_MAX else "target"
    for j in range(T.shape[1]):
        k = np.flatnonzero(t_alive[:, j])
        if len(k):
            ax.plot(T[k, j, 0], T[k, j, 1], "--", color="black", lw=lw, label=target_label if j == 0 else None)
            ax.plot(T[k[0], j, 0], T[k[0], j, 1], "o", mfc="none", mec="red", ms=ms, mew=mew)
            ax.plot(T[k[-1], j, 0], T[k[-1], j, 1], "x", color="red", ms=ms, mew=mew)
    transit = [e for e in run.obstacle_entries if not e["on_station"]]
    if transit:
        xy = run.grid.geometry.cell_to_world(np.array([[e["row"], e["col"]] for e in transit]))
        ax.plot(xy[:, 0], xy[:, 1], "v", color="magenta", mec="black", ms=7, lw=0,
                label=f"obstacle entry in transit ({len(transit)})")
    _area_axes(ax, run)
    ax.set_title("Ground truth: agents and targets (o start, x end), obstacles")
    ax.legend(loc="upper right", fontsize=8)
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)


def _estimates_figure(run, path: Path):
    plt = _plt()
    fig, ax = plt.subplots(figsize=(9, 6.6))
    clutter = [det[mask] for _, det, mask in run.scans if len(det)]
    if clutter:
        c = np.concatenate(clutter)
        ax.plot(c[:, 0], c[:, 1], "^", color="grey", alpha=0.12, ms=3, lw=0, label="clutter")
    for key, colour, label in (("agents", "tab:blue", "agent estimates"), ("targets", "tab:orange", "target estimates")):
        pts = np.array([[e["x"], e["y"]] for line in run.estimates for e in line[key]]).reshape(-1, 2)
        if len(pts):
            ax.plot(pts[:, 0], pts[:, 1], "o", mfc=colour, mec="black", mew=0.8, ms=5, lw=0, label=label)
    _area_axes(ax, run)
    ax.set_title("GLMB estimates (agents, targets) over clutter")
    ax.legend(loc="upper right", fontsize=8)
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)


def _ospa_figure(run, path: Path):
    plt = _plt()
    s = run.metrics["ospa_series"]
    t = np.array(s["t"])
    fig, axes = plt.subplots(2, 2, figsize=(11, 6.5), sharex=True)
    for col, key in enumerate(("agents", "targets")):
        ax = axes[0, col]
        ax.plot(t, s[key], label="OSPA", lw=1.2)
        ax.plot(t, s[f"{key}_ospa2"], label="OSPA(2), 10 scans", lw=1.2)
        ax.set_ylim(0, 105)
        ax.set_ylabel("m (c = 100, p = 1)")
        ax.set_title(f"{key} tracker")
        ax.legend(fontsize=8)
        ax = axes[1, col]
        n_est, n_true = s[f"{key}_card"]
        ax.step(t, n_true, where="post", color="black", lw=1.5, label="true")
        ax.step(t, n_est, where="post", color="tab:red", lw=1.0, label="estimated")
        ax.set_ylabel("cardinality")
        ax.set_xlabel("time (s)")
        ax.legend(fontsize=8)
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)


def _plans_figure(run, path: Path):
    plt = _plt()
    fig, ax = plt.subplots(figsize=(9, 6.6))
    _obstacle_cells(ax, run, alpha=0.45)
    _danger_zones(ax, run)
    n_plans = max((o.plan_index for o in run.orders), default=0) + 1
    for o in run.orders:
        age = o.plan_index / max(n_plans - 1, 1)
        ax.plot(o.waypoints[:, 0], o.waypoints[:, 1], "-", color=vehicle_colour(o.agent), lw=0.9,
                alpha=0.25 + 0.75 * age)
    agents = run.scenario.mission.agents
    ms = _marker_size(len(agents))
    for i, a in enumerate(agents):
        ax.plot(a.x, a.y, "o", mfc="none", mec=vehicle_colour(i), ms=ms, mew=2 if ms >= 9.0 else 1,
                label=_vehicle_label(i, len(agents)))
    _area_axes(ax, run)
    ax.set_title(f"Planned paths over {n_plans} plans (darker: later)")
    ax.legend(loc="upper right", fontsize=8)
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)


def _fmt(v, unit=""):
    if v is None:
        return "-"
    if isinstance(v, float):
        return f"{v:.2f}{unit}"
    return f"{v}{unit}"


def write_report(run: RunRecord, out_dir: Path, *, seeds_summary: dict | None = None,
                 title: str = "Mission report") -> Path:
    """Write the figures and ``report.md`` of one offline run into ``out_dir``; returns the
    report's path."""
    out_dir = Path(out_dir)
    out_dir.mkdir(parents=True, exist_ok=True)
    figures = {}
    if run.truth:
        for name, fn in (("truth", _truth_figure), ("estimates", _estimates_figure), ("ospa", _ospa_figure),
                         ("plans", _plans_figure)):
            fn(run, out_dir / f"{name}.png")
            figures[name] = f"{name}.png"
    m = run.metrics
    lines = [f"# {title}", "",
             f"Seed {m['seed']}; planning on {'truth' if m['truth_planning'] else 'tracker estimates'}.", "",
             "| metric | value |", "|---|---|",
             f"| mission completed | {m['completed']} |",
             f"| time to complete | {_fmt(m['t_complete_s'], ' s')} |",
             f"| capture times per target | {', '.join(_fmt(v) for v in m['capture_t_s'])} (s) |",
             f"| path flown per agent | {', '.join(f'{v:.0f}' for v in m['path_flown_m'])} (m) |",
             f"| obstacle cell entries: in transit / on station (within 150 m of a target) | "
             f"{m['obstacle_entries_transit']} / {m['obstacle_entries_station']} |",
             f"| time in obstacles in transit / deepest transit entry | {_fmt(m['obstacle_time_transit_s'], ' s')} / "
             f"{_fmt(m['obstacle_depth_transit_max_m'], ' m')} |",
             f"| closest two agents (3D) / time closer than {_fmt(m['min_separation_m'], ' m')} | "
             f"{_fmt(m['min_separation_3d_m'], ' m')} / {_fmt(m['time_below_separation_s'], ' s')} |",
             f"| target switches / uploads per vehicle per minute | {_fmt(m['target_switches_per_agent_min'])} / "
             f"{_fmt(m['uploads_per_vehicle_min'])} |",
             *([f"| danger flown per agent: m inside ({', '.join(m['danger']['zones'])}) / with cost | "
                f"{'; '.join('/'.join(f'{v:.0f}' for v in row) for row in m['danger']['inside_m'])} m / "
                f"{', '.join(f'{v:.0f}' for v in m['danger']['cost_m'])} m |"] if "danger" in m else []),
             f"| replans | {m['replans']} |",
             f"| agents tracker: OSPA / OSPA(2) / card. error | {_fmt(m['agents']['ospa_mean_m'])} m / "
             f"{_fmt(m['agents']['ospa2_mean_m'])} m / {_fmt(m['agents']['cardinality_error_mean'])} |",
             f"| agents / targets tracker: identity switches (CLEAR MOT) | "
             f"{m['agents'].get('identity_switches', '-')} / {m['targets'].get('identity_switches', '-')} |",
             f"| targets tracker: OSPA / OSPA(2) / card. error | {_fmt(m['targets']['ospa_mean_m'])} m / "
             f"{_fmt(m['targets']['ospa2_mean_m'])} m / {_fmt(m['targets']['cardinality_error_mean'])} |",
             f"| brain compute per scan (median / max) | {m['brain_s_per_scan_median'] * 1e3:.1f} ms / "
             f"{m['brain_s_per_scan_max'] * 1e3:.1f} ms |",
             f"| real-time factor (whole loop / brain only) | {_fmt(m['real_time_factor'])} / {_fmt(m['brain_real_time_factor'])} |",
             f"| agents lost (brain) / killed (truth) | {m['lost_agents']} / {m['killed_agents']} |",
             ""]
    lines += _found_section(m.get("found_targets") or [])
    if seeds_summary:
        s = seeds_summary["summary"]
        lines += ["## Over seeds", "", f"{s['n_runs']} runs, completion rate {s['completion_rate']:.0%}.", "",
                  "| metric | mean | median | 90 % interval |", "|---|---|---|---|"]
        for key in ("t_complete_s", "replans", "obstacle_entries", "obstacle_entries_transit",
                    "obstacle_entries_station", "min_separation_3d_m", "time_below_separation_s",
                    "target_switches_per_agent_min", "uploads_per_vehicle_min", "path_flown_m", "targets_ospa_m",
                    "targets_ospa2_m", "targets_card_error", "targets_identity_switches", "agents_ospa_m",
                    "agents_card_error", "agents_identity_switches", "found_targets", "found_false_assigned",
                    "brain_s_per_scan", "real_time_factor"):
            if key not in s:
                continue
            v = s[key]
            lines.append(f"| {key} | {_fmt(v['mean'])} | {_fmt(v['median'])} | "
                         f"{_fmt(v['p05'])} - {_fmt(v['p95'])} |")
        if "price_of_uncertainty" in seeds_summary:
            lines += ["", f"Price of uncertainty (completion time, tracker-driven / truth-driven, mean over seeds "
                          f"where both completed): {_fmt(seeds_summary['price_of_uncertainty'])}"]
        lines.append("")
    for name, file in figures.items():
        lines += [f"![{name}]({file})", ""]
    report = out_dir / "report.md"
    report.write_text("\n".join(lines))
    metrics = {k: v for k, v in m.items() if k != "ospa_series"}
    payload = {"run": metrics}
    if seeds_summary:
        payload["seeds"] = seeds_summary
    (out_dir / "metrics.json").write_text(json.dumps(payload, indent=1))
    return report


def write_live_report(run: RunRecord, out_dir: Path) -> Path:
    """Report of a live run: what the ground station saw and did, and, when the run folder
    holds the simulator's truth, how well it tracked.

    Writes ``estimates.png`` (all detections as grey triangles: a live feed does not say
    which are clutter), ``plans.png``, ``metrics.json`` and ``report.md``.

    When ``out_dir`` holds the simulator's truth (``sim/truth.jsonl``, as a demo's does, or
    ``truth.jsonl``; :mod:`gcs.runfolder.truth`), each track line is scored against the
    truth line nearest at or before its scan time (less than one truth step before it), exactly
    as an offline run is (OSPA with c = 100 m, p = 1; OSPA(2) over 10 scans; cardinality), and
    the report adds ``truth.png`` (with the transit obstacle entries of the simulator's
    ``safety.json`` when it is there), ``ospa.png``, the offline report's two tracker rows
    (OSPA / OSPA(2) / cardinality error) with the truth file and the scans scored, and
    ``live.agents``, ``live.targets`` (``ospa_mean_m``, ``ospa2_mean_m``,
    ``cardinality_error_mean``) and ``live.truth`` in ``metrics.json``. Without truth the
    report is what it always was.
    """
    out_dir = Path(out_dir)
    out_dir.mkdir(parents=True, exist_ok=True)
    truth = run_truth(out_dir, run.estimates)
    scored = truth is not None and truth.scans_scored > 0
    view = run
    if scored:
        view = dataclasses.replace(run, truth=truth.truth, obstacle_entries=truth.obstacle_entries,
                                   metrics={**run.metrics, "ospa_series": truth.ospa_series})
    figures = []
    if scored:
        _truth_figure(view, out_dir / "truth.png")
        figures.append("truth")
    if run.scans:
        _estimates_figure(view, out_dir / "estimates.png")
        figures.append("estimates")
    if scored:
        _ospa_figure(view, out_dir / "ospa.png")
        figures.append("ospa")
    if run.orders:
        _plans_figure(view, out_dir / "plans.png")
        figures.append("plans")
    m = run.metrics
    lines = ["# Live run report", ""]
    for w in m.get("warnings", ()):
        lines += [f"**Warning: {w}.**", ""]
    lines += [
             "| metric | value |", "|---|---|",
             f"| ended by | {m['ended_by']} |",
             f"| mission complete (ground station's estimate) | {m['completed']} |",
             f"| feed time at the end / at completion | {_fmt(m['feed_time_s'], ' s')} / {_fmt(m['t_complete_s'], ' s')} |",
             f"| wall time | {_fmt(m['wall_s'], ' s')} |",
             f"| scans accepted / refused by reason | {m['scans_accepted']} / {m['scans_rejected'] or 'none'} |",
             f"| replans | {m['replans']} |",
             f"| uploads (failed) / retries / slowest | {m['uploads']} ({m['uploads_failed']}) / {m['upload_retries']} / "
             f"{_fmt(m['upload_s_max'], ' s')} |",
             f"| target switches / missions ordered per vehicle per minute | "
             f"{_fmt(m['target_switches_per_agent_min'])} / {_fmt(m['uploads_per_vehicle_min'])} |",
             f"| assignment (sysid: target) | {m['assignment']} |",
             f"| reached (sysid: feed time) | {m['captured']} |",
             f"| agents lost | {m['lost_agents']} |"]
    if m.get("fences"):
        lines.append(f"| fences (sysid: result) | {m['fences']} |")
    if m.get("released"):
        lines.append(f"| left their mission (sysid: why) | {m['released']} |")
    if m.get("landing"):   # [run] on_complete = "land"
        lines.append(f"| landing (sysid: result) | {({s: v['result'] for s, v in m['landing'].items()})} |")
    if truth is not None:
        lines += _tracking_rows(truth)
    lines.append("")
    lines += _found_section(m.get("found_targets") or [])
    ground = m.get("ground_start") or {}
    if ground:
        lines += ["Aircraft started from the ground (wall seconds from being found):", "",
                  "| sysid | state | ready | armed | airborne | arm attempts | last word |", "|---|---|---|---|---|---|---|"]
        for s, g in ground.items():
            lines.append(f"| {s} | {g['state']} | {_fmt(g['ready_s'], ' s')} | {_fmt(g['armed_s'], ' s')} | "
                         f"{_fmt(g['airborne_s'], ' s')} | {g['arm_attempts']} | {g['why'] or '-'} |")
        lines.append("")
    lines += _landing_section(m.get("landing") or {})
    for name in figures:
        lines += [f"![{name}]({name}.png)", ""]
    report = out_dir / "report.md"
    report.write_text("\n".join(lines))
    live = m if truth is None else {**m, **truth.metrics()}
    (out_dir / "metrics.json").write_text(json.dumps({"live": live}, indent=1))
    return report


def _landing_section(landing: dict) -> list[str]:
    """Report lines for the landings of ``[run] on_complete = "land"``: per vehicle its result,
    the wall seconds from its landing mission to touchdown and to the disarm, and how far from
    its landing site it was heard then."""
    if not landing:
        return []
    lines = ["Landings (wall seconds from the landing mission; distance from the landing site):", "",
             "| sysid | result | site | touchdown | disarmed | at touchdown | stopped | note |",
             "|---|---|---|---|---|---|---|---|"]
    for s, v in landing.items():
        lines.append(f"| {s} | {v['result']} | {v['site']} | {_fmt(v['touchdown_s'], ' s')} | "
                     f"{_fmt(v['disarmed_s'], ' s')} | {_fmt(v['touchdown_error_m'], ' m')} | "
                     f"{_fmt(v['stop_error_m'], ' m')} | {v['detail'] or '-'} |")
    return lines + [""]


def _found_section(found: list[dict]) -> list[str]:
    """Report lines for the targets found during the mission (not in the scenario): one
    row each, with the true target it was when confirmed where the run knows the truth
    (offline), and whether it was given an agent."""
    if not found:
        return []
    truth = any("true_target" in f for f in found)
    false_assigned = sum(1 for f in found if f.get("true_target", 0) < 0 and f["assigned"])
    lines = ["## Targets found during the mission", "",
             f"{len(found)} target{'s' * (len(found) != 1)} the scenario did not list "
             f"{'were' if len(found) != 1 else 'was'} confirmed by the target tracker"
             + (f"; {false_assigned} with no true target behind it got an agent." if truth else "."), "",
             "| id | confirmed at | where (E, N m) | true target | given an agent |",
             "|---|---|---|---|---|"]
    for f in found:
        true = "-" if "true_target" not in f else ("none (clutter)" if f["true_target"] < 0 else f["true_target"])
        lines.append(f"| {f['id']} | {_fmt(f['t_confirmed_s'], ' s')} | {f['x']:.0f}, {f['y']:.0f} | {true} | "
                     f"{'yes' if f['assigned'] else 'no'} |")
    return lines + [""]


def _tracking_rows(truth) -> list[str]:
    """The offline report's tracking rows, scored against the simulator's truth."""
    rows = [f"| scored against the simulator's truth | {truth.name}: {truth.scans_scored} of {truth.scans} scans "
            f"(truth every {_fmt(truth.step_s, ' s')}) |"]
    if not truth.scans_scored:
        return rows
    for key in ("agents", "targets"):
        s = getattr(truth, key)
        rows.append(f"| {key} tracker: OSPA / OSPA(2) / card. error | {_fmt(s['ospa_mean_m'])} m / "
                    f"{_fmt(s['ospa2_mean_m'])} m / {_fmt(s['cardinality_error_mean'])} |")
    return rows


def write_failed_report(out_dir: Path, *, ended_by: str, error: str) -> Path:
    """Report of a run that could not start (e.g. a MAVLink link that would not open)."""
    out_dir = Path(out_dir)
    out_dir.mkdir(parents=True, exist_ok=True)
    report = out_dir / "report.md"
    report.write_text(f"# Live run report\n\nThe run did not start ({ended_by}): {error}\n")
    (out_dir / "metrics.json").write_text(json.dumps({"live": {"ended_by": ended_by, "error": error}}, indent=1))
    return report
