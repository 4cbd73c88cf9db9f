"""The simulator's truth in a run folder, read back for the report.

An offline run writes ``truth.jsonl`` at the top of its folder; in a demo the simulator
child writes its own folder, ``sim/``, with ``sim/truth.jsonl`` (and ``sim/safety.json``
once it stops). One line per scan, taken at the scan instant (docs/vehicle_sim.md)::

    {"t": 17.0,
     "agents":  [{"id": 0, "sysid": 1, "x": 512.3, "y": -88.1, "alive": true, ...}],
     "targets": [{"id": 0, "x": 1204.9, "y": 330.0, "vx": -10.0, "vy": 0.0, "alive": true}]}

Each track line of the run (``tracks.jsonl``) is scored against the truth line nearest at
or before its scan time, less than one truth step before it, with the offline runner's scorer
(:class:`tracker.metrics.TrackingScore`: OSPA with c = 100 m, p = 1; OSPA(2) over 10
scans; cardinalities), so a demo's figures mean what an offline run's do. A scan with no
truth line that close is not scored: a simulator still running when the report is written
has not written the truth of the run's last few scans yet; truth lines after the last scan
are not used.
"""

from __future__ import annotations

import json
import math
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from tracker.metrics import TrackingScore

from .jsonl import read_jsonl

__all__ = ["TRUTH_FILES", "RunTruth", "align_truth", "find_truth", "read_obstacle_entries", "read_truth",
           "run_truth", "score_tracks", "truth_entry", "truth_step"]

#: Where a run folder may hold the simulator's truth, in the order looked for.
TRUTH_FILES = ("truth.jsonl", "sim/truth.jsonl")

#: Slack on time comparisons (s): track and truth times are both rounded to the microsecond.
_EPS_S = 1e-6


def find_truth(out: Path) -> Path | None:
    """The truth file of run folder ``out`` (``truth.jsonl``, else ``sim/truth.jsonl``);
    None when it has neither."""
    for name in TRUTH_FILES:
        path = Path(out) / name
        if path.is_file():
            return path
    return None


def _number(v) -> bool:
    return isinstance(v, (int, float)) and not isinstance(v, bool) and math.isfinite(v)


def _objects(items) -> bool:
    return isinstance(items, list) and all(
        isinstance(o, dict) and _number(o.get("x")) and _number(o.get("y")) and isinstance(o.get("alive"), bool)
        for o in items)


def read_truth(path: Path) -> list[dict]:
    """The usable lines of a truth file, in time order.

    Lines that are not complete JSON objects (the partial last line of a simulator killed
    or still writing) or lack a finite ``t`` or well-formed ``agents`` and ``targets``
    (each with finite ``x``, ``y`` and a boolean ``alive``) are skipped. When the time goes
    back (a second simulator run appended to the same file) only the last run's lines are
    kept; of lines with the same time, the last.
    """
    lines = [rec for rec in read_jsonl(path)
             if _number(rec.get("t")) and _objects(rec.get("agents")) and _objects(rec.get("targets"))]
    start = 0
    for k in range(1, len(lines)):
        if lines[k]["t"] < lines[k - 1]["t"]:
            start = k
    lines = lines[start:]
    return [rec for k, rec in enumerate(lines) if k + 1 == len(lines) or lines[k + 1]["t"] != rec["t"]]


def _index(o: dict, k: int) -> int:
    """Agent index of a truth agent: sysid - 1 (the live run's numbering), else its id,
    else its place in the line."""
    for key, offset in (("sysid", 1), ("id", 0)):
        v = o.get(key)
        if isinstance(v, int) and not isinstance(v, bool) and v - offset >= 0:
            return v - offset
    return k


def truth_entry(line: dict, *, n_agents: int | None = None, n_targets: int | None = None) -> dict:
    """One truth line as the report's figures read it (a ``RunRecord.truth`` entry).

    Returns ``{"t", "agents" (N, 2), "agent_alive" (N,), "targets" (M, 2),
    "target_alive" (M,)}``: agent ``i`` is sysid ``i + 1``, target ``j`` the ``j``-th of
    the line. ``n_agents``/``n_targets`` pad the arrays (NaN, not alive) to a common size.
    """
    agents = {_index(a, k): a for k, a in enumerate(line["agents"])}
    n = max(max(agents, default=-1) + 1, n_agents or 0)
    m = max(len(line["targets"]), n_targets or 0)
    axy, aalive = np.full((n, 2), np.nan), np.zeros(n, dtype=bool)
    for i, a in agents.items():
        axy[i] = a["x"], a["y"]
        aalive[i] = a["alive"]
    txy, talive = np.full((m, 2), np.nan), np.zeros(m, dtype=bool)
    for j, g in enumerate(line["targets"]):
        txy[j] = g["x"], g["y"]
        talive[j] = g["alive"]
    return {"t": float(line["t"]), "agents": axy, "agent_alive": aalive, "targets": txy, "target_alive": talive}


def truth_step(times) -> float | None:
    """The truth's step (s): the median interval between its lines (None with fewer than two)."""
    d = np.diff(np.asarray(times, dtype=float))
    d = d[d > 0]
    return float(np.median(d)) if len(d) else None


def align_truth(truth_t, scan_t, *, step: float | None = None) -> list[int | None]:
    """For each scan time, the index of the truth line nearest at or before it and less
    than ``step`` before it (default :func:`truth_step` of ``truth_t``; a single line
    matches its own time only); None where there is none.

    A line a whole step before a scan is the previous scan's truth (the scan's own line is
    missing, e.g. not yet written by a simulator still running): it is not used, since the
    aircraft have moved a step's flight since.

    Parameters
    ----------
    truth_t : sequence of float
        Truth times, increasing.
    scan_t : sequence of float
    step : float, optional
    """
    T = np.asarray(truth_t, dtype=float)
    if step is None:
        step = truth_step(T) or 0.0
    out: list[int | None] = []
    for s in scan_t:
        k = int(np.searchsorted(T, float(s) + _EPS_S, side="right")) - 1
        out.append(k if k >= 0 and (float(s) - T[k] <= _EPS_S or float(s) - T[k] < step - _EPS_S) else None)
    return out


def _estimates(items) -> dict | None:
    """A track line's estimates as TrackingScore takes them (label -> position), or None
    when malformed."""
    if not isinstance(items, list):
        return None
    est = {}
    for e in items:
        if not (isinstance(e, dict) and _number(e.get("x")) and _number(e.get("y"))):
            return None
        label = e.get("label")
        if not (isinstance(label, list) and all(isinstance(v, int) and not isinstance(v, bool) for v in label)):
            return None
        est[tuple(label)] = np.array([float(e["x"]), float(e["y"])])
    return est


def _alive(objects) -> dict:
    """True id -> position of the objects alive (what the offline runner scores against)."""
    return {o.get("id", k): np.array([float(o["x"]), float(o["y"])]) for k, o in enumerate(objects) if o["alive"]}


def score_tracks(truth: list[dict], estimates) -> tuple[TrackingScore, TrackingScore, list[int]]:
    """Score both trackers' track lines against truth lines.

    Parameters
    ----------
    truth : list of dict
        Truth lines (:func:`read_truth`), in time order.
    estimates : sequence of dict
        Track lines (:func:`gcs.runfolder.track_line`), in scan order; malformed ones are
        skipped.

    Returns
    -------
    agents, targets : TrackingScore
        One update per scored scan, exactly as the offline runner makes them.
    matched : list of int
        Per scored scan, the index into ``truth`` of the line it was scored against.
    """
    lines = [(float(e["t"]), a, g) for e in estimates if isinstance(e, dict) and _number(e.get("t"))
             for a, g in [(_estimates(e.get("agents")), _estimates(e.get("targets")))]
             if a is not None and g is not None]
    idx = align_truth([x["t"] for x in truth], [t for t, _, _ in lines])
    sa, st = TrackingScore(), TrackingScore()
    matched = []
    for (t, agents, targets), k in zip(lines, idx):
        if k is None:
            continue
        sa.update(t, agents, _alive(truth[k]["agents"]))
        st.update(t, targets, _alive(truth[k]["targets"]))
        matched.append(k)
    return sa, st, matched


def read_obstacle_entries(path: Path) -> list[dict]:
    """The obstacle entries of a simulator's ``safety.json`` (``agent``, ``row``, ``col``,
    ``on_station``, ...); empty when the file is missing, unreadable or has none."""
    try:
        summary = json.loads(Path(path).read_text())
    except (OSError, ValueError, RecursionError):
        return []
    entries = summary.get("obstacle_entries") if isinstance(summary, dict) else None
    if not isinstance(entries, list):
        return []
    return [e for e in entries if isinstance(e, dict) and isinstance(e.get("on_station"), bool)
            and all(isinstance(e.get(k), int) and not isinstance(e.get(k), bool) for k in ("row", "col"))]


@dataclass(frozen=True, eq=False)
class RunTruth:
    """A run's tracks scored against the simulator's truth in its folder.

    Attributes
    ----------
    path : Path
        The truth file.
    name : str
        Its name within the run folder (``sim/truth.jsonl``).
    truth : tuple of dict
        Per scored scan, the truth line it was scored against (:func:`truth_entry`).
    ospa_series : dict
        As an offline run's ``metrics["ospa_series"]``: ``t``, ``agents``, ``targets``,
        ``agents_ospa2``, ``targets_ospa2``, ``agents_card`` and ``targets_card``
        (estimated, true).
    agents, targets : dict
        ``ospa_mean_m``, ``ospa2_mean_m``, ``cardinality_error_mean`` (an offline run's
        ``metrics["agents"]`` and ``metrics["targets"]``); None values when no scan was scored.
    scans, scans_scored : int
        Track lines, and those scored (a truth line less than one step before).
    truth_lines : int
        Usable lines in the truth file.
    step_s : float or None
        The truth's step.
    obstacle_entries : tuple of dict
        From ``safety.json`` beside the truth file, when there is one.
    """

    path: Path
    name: str
    truth: tuple
    ospa_series: dict
    agents: dict
    targets: dict
    scans: int
    scans_scored: int
    truth_lines: int
    step_s: float | None
    obstacle_entries: tuple

    def metrics(self) -> dict:
        """What ``metrics.json`` holds of it (``live.agents``, ``live.targets``, ``live.truth``)."""
        return {"agents": dict(self.agents), "targets": dict(self.targets),
                "truth": {"file": self.name, "lines": self.truth_lines, "step_s": self.step_s,
                          "scans": self.scans, "scans_scored": self.scans_scored}}


def run_truth(out: Path, estimates) -> RunTruth | None:
    """The run's track lines scored against the truth in run folder ``out``; None when the
    folder holds no truth file.

    Parameters
    ----------
    out : Path
        The run folder.
    estimates : sequence of dict
        The run's track lines (``RunRecord.estimates``).
    """
    out = Path(out)
    path = find_truth(out)
    if path is None:
        return None
    truth = read_truth(path)
    estimates = list(estimates)
    sa, st, matched = score_tracks(truth, estimates)
    n = max((max((_index(a, k) for k, a in enumerate(x["agents"])), default=-1) + 1 for x in truth), default=0)
    m = max((len(x["targets"]) for x in truth), default=0)
    return RunTruth(
        path=path, name=path.relative_to(out).as_posix(),
        truth=tuple(truth_entry(truth[k], n_agents=n, n_targets=m) for k in matched),
        ospa_series={"t": sa.t, "agents": sa.ospa, "targets": st.ospa,
                     "agents_ospa2": sa.ospa2, "targets_ospa2": st.ospa2,
                     "agents_card": [sa.n_est, sa.n_true], "targets_card": [st.n_est, st.n_true]},
        agents=sa.summary(), targets=st.summary(), scans=len(estimates), scans_scored=len(matched),
        truth_lines=len(truth), step_s=truth_step([x["t"] for x in truth]),
        obstacle_entries=tuple(read_obstacle_entries(path.parent / "safety.json")))
