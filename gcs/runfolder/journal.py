"""The brain's input journal: everything a live run fed its brain, in order.

The brain is deterministic given its inputs (scans, vehicle telemetry, link changes) and
its seed, so a journal of those inputs rebuilds it exactly: the trackers' hypotheses, the
target ids, the assignment, the captures. Two users:

- ``swarm-gcs track FEED.jsonl --scenario S --journal brain.jsonl`` reproduces the live
  run's tracker output line for line (without the journal, the agent positions that
  explained detections in the live run are unknown, and the target filter's input differs);
- ``swarm-gcs run --resume`` rebuilds the brain of a killed ground station before it talks
  to the vehicles again.

One JSON object per line (``brain.jsonl`` in the run folder), flushed as written:

``{"k": "start", "t0": 0.0, "config": {...}, "aircraft": {"0": {...}}, "takeoff": {"1": 373.2}}``
    :class:`gcs.brain.BrainConfig` of the run, as a table; the flight parameters each
    vehicle reported before the first plan (``Brain.set_flight_params``, by agent index);
    the aircraft on the ground then (``Brain.set_takeoff``); ``obstacles`` (when any), the
    operator's obstacles given before the first plan (as the ``obstacle`` record below).
``{"k": "aircraft", "a": 0, "p": {...}}``
    ``Brain.set_flight_params`` later in the run (a vehicle's parameters fetched again,
    e.g. after its link came back).
``{"k": "scan", "line": 17}``
    The brain stepped on line 17 (0-based) of the run's ``feed.jsonl``: the scans stay in
    one place, the feed record.
``{"k": "tel", "a": 0, "t": 12.25, "x": 1.0, "y": 2.0, "h": 1.57}``
    ``Brain.on_vehicle_state`` (agent index, feed time, ENU m, heading rad).
``{"k": "link", "a": 0, "ok": false, "t": 30.0, "intact": true}``
    ``Brain.on_link``.
``{"k": "failed", "a": 0, "why": "TIMEOUT"}``
    ``Brain.on_upload_failed``.
``{"k": "control", "a": 0, "ok": false, "t": 41.5, "why": "RTL: Fence breached"}``
    ``Brain.on_control`` (``ok``: commandable).
``{"k": "takeoff", "a": 0, "m": 373.2}``
    ``Brain.set_takeoff`` (``m`` null: airborne).
``{"k": "obstacle", "t": 30.0, "rect": [900.0, 500.0, 1000.0, 700.0], "src": "feed", "name": "o1"}``
    ``Brain.add_obstacle`` (an obstacle that appeared: the feed's or the operator's).

Floats are written with ``repr`` precision (``json`` does), so they read back bit for bit.
A run killed mid-write leaves at most one partial last line, which readers skip.
"""

from __future__ import annotations

import dataclasses
import json
from collections.abc import Callable, Iterable
from dataclasses import dataclass
from pathlib import Path

from ..brain import Brain, BrainConfig, MissionOrder, ObstacleReport, ScanInput, VehicleState
from ..mavlink.flight_params import FlightParams
from .jsonl import trim_partial_line

__all__ = ["JOURNAL_NAME", "JournalError", "JournalWriter", "Replay", "replay_journal"]

JOURNAL_NAME = "brain.jsonl"


class JournalError(ValueError):
    """A journal that does not fit its feed or its scenario."""


class JournalWriter:
    """Appends the brain's inputs to ``brain.jsonl`` (flushed per line).

    Parameters
    ----------
    path : Path
    first_line : int
        Index in ``feed.jsonl`` of the next scan line (non-zero when resuming).
    """

    def __init__(self, path: Path, *, first_line: int = 0) -> None:
        trim_partial_line(path)
        self._f = open(path, "a", encoding="utf-8")
        self.next_line = int(first_line)

    def _write(self, obj: dict) -> None:
        self._f.write(json.dumps(obj, separators=(",", ":")) + "\n")
        self._f.flush()

    def start(self, t0: float, config: BrainConfig, aircraft: dict | None = None,
              takeoff: dict | None = None, obstacles=()) -> None:
        """``aircraft``: agent -> FlightParams applied before the first plan; ``takeoff``:
        agent -> takeoff run (m) of the aircraft on the ground at the first plan;
        ``obstacles``: the ObstacleReports given to the brain before it (the operator's)."""
        rec = {"k": "start", "t0": float(t0), "config": dataclasses.asdict(config),
               "aircraft": {str(a): p.to_dict() for a, p in sorted((aircraft or {}).items())},
               "takeoff": {str(a): float(m) for a, m in sorted((takeoff or {}).items())}}
        if obstacles:
            rec["obstacles"] = [_obstacle_record(o) for o in obstacles]
        self._write(rec)

    def aircraft(self, agent: int, params) -> None:
        self._write({"k": "aircraft", "a": int(agent), "p": params.to_dict()})

    def scan(self) -> None:
        """The brain stepped on the feed line just recorded."""
        self._write({"k": "scan", "line": self.next_line})
        self.next_line += 1

    def skip_line(self) -> None:
        """A feed line was recorded that the brain did not step on."""
        self.next_line += 1

    def telemetry(self, s: VehicleState) -> None:
        self._write({"k": "tel", "a": int(s.agent), "t": float(s.t), "x": float(s.x), "y": float(s.y),
                     "h": float(s.heading)})

    def link(self, agent: int, *, ok: bool, t: float | None, mission_intact: bool = True) -> None:
        self._write({"k": "link", "a": int(agent), "ok": bool(ok), "t": None if t is None else float(t),
                     "intact": bool(mission_intact)})

    def upload_failed(self, agent: int, why: str) -> None:
        self._write({"k": "failed", "a": int(agent), "why": str(why)})

    def takeoff(self, agent: int, distance_m: float | None) -> None:
        self._write({"k": "takeoff", "a": int(agent), "m": None if distance_m is None else float(distance_m)})

    def control(self, agent: int, *, commandable: bool, t: float | None, why: str) -> None:
        self._write({"k": "control", "a": int(agent), "ok": bool(commandable), "t": None if t is None else float(t),
                     "why": str(why)})

    def obstacle(self, report) -> None:
        """``Brain.add_obstacle(report)`` (a :class:`gcs.brain.ObstacleReport`)."""
        self._write({"k": "obstacle", **_obstacle_record(report)})

    def close(self) -> None:
        self._f.close()


def _obstacle_record(report) -> dict:
    return {"t": float(report.t), "rect": [float(v) for v in report.rect_m], "src": report.source,
            "name": report.name}


def _obstacle(rec: dict) -> ObstacleReport:
    return ObstacleReport(float(rec["t"]), rec["rect"], source=str(rec.get("src", "feed")),
                          name=str(rec.get("name", "")))


@dataclass
class Replay:
    """A brain rebuilt from a journal.

    Attributes
    ----------
    brain : Brain
    config : BrainConfig
        The configuration the journal was written with.
    scans : int
        Scans stepped.
    last_orders : dict of int to MissionOrder
        The newest order per agent (what the ground station last meant each vehicle to fly).
    estimates : list of (float, list, list, dict)
        ``(t, agent estimates, target estimates, target id by track label)`` after each
        scan (with ``keep_estimates``; empty otherwise).
    feed_lines : int
        Complete lines in the feed (the next one recorded gets this index).
    """

    brain: Brain
    config: BrainConfig
    scans: int
    last_orders: dict[int, MissionOrder]
    estimates: list
    feed_lines: int


def _config(table: dict) -> BrainConfig:
    known = {f.name for f in dataclasses.fields(BrainConfig)}
    unknown = set(table) - known
    if unknown:
        raise JournalError(f"journal start: unknown brain settings {sorted(unknown)}")
    return BrainConfig(**table)


def _aircraft(table: dict) -> FlightParams:
    try:
        return FlightParams.from_dict(table)
    except (TypeError, ValueError) as exc:
        raise JournalError(f"journal aircraft record: {exc}") from None


def replay_journal(scenario, journal: Iterable[dict], feed_lines: list[bytes], *,
                   decode: Callable[[bytes], ScanInput | None], rng_factory,
                   brain_factory: Callable[..., Brain] = Brain, keep_estimates: bool = False) -> Replay:
    """Feed a new brain the journal's inputs, in order.

    Parameters
    ----------
    scenario : Scenario
    journal : iterable of dict
        The journal's lines (:func:`gcs.runfolder.read_jsonl`).
    feed_lines : list of bytes
        The run's ``feed.jsonl`` lines (complete lines only).
    decode : callable
        ``decode(line) -> ScanInput | None``: the same validation the live run applied
        (a fresh ``FeedValidator.accept``); it also rebuilds the validator's order state.
    rng_factory : callable
        ``rng_factory() -> numpy.random.Generator``, seeded as the live run's was.
    keep_estimates : bool, keyword-only
        Keep every scan's estimates in :attr:`Replay.estimates` (``track --journal``); a
        resume needs only the final brain.

    Raises
    ------
    JournalError
        No start record, a scan line missing from the feed, or a line the validator refuses.
    """
    brain = None
    config = None
    last: dict[int, MissionOrder] = {}
    estimates = []
    n = 0
    decoded_upto = -1
    for rec in journal:
        k = rec.get("k")
        if k == "start":
            if brain is not None:
                raise JournalError("journal has two start records")
            config = _config(rec.get("config") or {})
            brain = brain_factory(scenario, rng=rng_factory(), config=config)
            for a, table in (rec.get("aircraft") or {}).items():
                brain.set_flight_params(int(a), _aircraft(table))
            for a, m in (rec.get("takeoff") or {}).items():
                brain.set_takeoff(int(a), float(m))
            for o in rec.get("obstacles") or ():
                brain.add_obstacle(_obstacle(o))
            for o in brain.start(float(rec.get("t0", 0.0))):
                last[o.agent] = o
            continue
        if brain is None:
            raise JournalError(f"journal record {rec!r} before the start record")
        if k == "scan":
            i = int(rec["line"])
            if not decoded_upto < i < len(feed_lines):
                raise JournalError(f"journal scan line {i} is not after {decoded_upto} within the feed's "
                                   f"{len(feed_lines)} lines")
            # Lines the live brain did not step on still went through its validator.
            for j in range(decoded_upto + 1, i):
                decode(feed_lines[j])
            decoded_upto = i
            scan = decode(feed_lines[i])
            if scan is None:
                raise JournalError(f"feed line {i} was stepped on live but is refused now")
            for o in brain.on_scan(scan):
                last[o.agent] = o
            if keep_estimates:
                estimates.append((scan.t, list(brain.agent_estimates), list(brain.target_estimates),
                                  brain.target_ids_by_label()))
            n += 1
        elif k == "tel":
            brain.on_vehicle_state(VehicleState(int(rec["a"]), float(rec["t"]), float(rec["x"]), float(rec["y"]),
                                                float(rec["h"])))
        elif k == "link":
            brain.on_link(int(rec["a"]), ok=bool(rec["ok"]), t=rec.get("t"), mission_intact=bool(rec.get("intact", True)))
        elif k == "failed":
            brain.on_upload_failed(int(rec["a"]), str(rec.get("why", "")))
        elif k == "takeoff":
            brain.set_takeoff(int(rec["a"]), None if rec.get("m") is None else float(rec["m"]))
        elif k == "control":
            brain.on_control(int(rec["a"]), commandable=bool(rec["ok"]), t=rec.get("t"), why=str(rec.get("why", "")))
        elif k == "aircraft":
            brain.set_flight_params(int(rec["a"]), _aircraft(rec.get("p") or {}))
        elif k == "obstacle":
            brain.add_obstacle(_obstacle(rec))
    if brain is None:
        raise JournalError("journal has no start record")
    for j in range(decoded_upto + 1, len(feed_lines)):
        decode(feed_lines[j])
    return Replay(brain=brain, config=config, scans=n, last_orders=last, estimates=estimates,
                  feed_lines=len(feed_lines))
