"""``swarm-gcs run``: fly a mission with whatever MAVLink vehicles answer.

The loop reads the feed (UDP or a recorded ``.jsonl``), steps the brain on every accepted
scan, turns its orders into missions and uploads them through the MAVLink hub
(:mod:`gcs.mavlink`), feeds the vehicles' telemetry back to the brain, and records the run
folder. It ends when the brain says the mission is complete, after ``duration_s`` of feed
time, after ``wall_timeout_s``, or on Ctrl-C, always closing the links and writing the
report.

Clocks: the brain runs on feed time. Telemetry arrives on the wall clock, so its time is
mapped onto the feed's: the last scan's ``t`` plus the wall time since it arrived, scaled
by the feed's measured rate (a simulator at ``--speedup 5`` runs five feed seconds per
wall second). Network timeouts are wall-clock, in the hub.
"""

from __future__ import annotations

import json
import math
import sys
import time
from collections import deque
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from .brain import Brain, BrainConfig, MissionOrder, VehicleState
from .feed import FeedValidator
from .feeds import AsterixOptions, FeedAdapter, JsonFeedAdapter, make_adapter
from .journal import JOURNAL_NAME, JournalError, JournalWriter, read_jsonl, replay_journal, trim_partial_line
from .mavlink.events import LinkLost, LinkRestored, VehicleDiscovered
from .reconcile import Reconciler
from .mission_items import build_mission
from .scenario import Scenario

__all__ = ["LiveOptions", "LiveRun", "run_live"]


@dataclass(frozen=True)
class LiveOptions:
    """Options of a live run.

    Parameters
    ----------
    connect : tuple of str
        MAVLink connection strings, one per link.
    out : Path
        Run folder.
    duration_s : float, optional
        Stop after this much feed time (default: the scenario's ``[run] duration_s``).
    wall_timeout_s : float, optional
        Stop after this much wall time whatever happens (tests, demos).
    discover_s : float
        Wait at most this long (wall) for every scenario vehicle to be heard before the
        initial plan is uploaded to those that were.
    verify : bool
        Verify every upload by downloading it back.
    start_vehicles : bool
        Arm, switch to AUTO and start the mission on every vehicle after the first upload.
    feed_key : bytes, optional
        Shared feed key: scans without a valid ``mac`` are refused (``gcs.feed_auth``).
    resume : bool
        Continue the run recorded in ``out`` (a ground station killed mid-mission): the
        brain is rebuilt from the run's journal and feed, every vehicle's mission is
        downloaded and compared with the last one planned for it before anything is
        sent, and vehicles already armed are not started again.
    stop_on_complete : bool
        End the run when the mission is complete (off: fly on until ``duration_s``, for
        long missions and soak tests).
    health_period_s : float
        Period (wall s) of the ``health`` events: memory, threads, counters.
    status_period_s : float
        Status line period (wall s); 0 for none.
    feed_format : {"json", "asterix"}
        What the feed carries: feed v1 JSON (and recorded ``polar-scan`` lines), or a
        radar's ASTERIX CAT034/CAT048 (the scenario's ``[sensor] kind = "radar"``).
    asterix : gcs.feeds.AsterixOptions, optional
        How ASTERIX plots are grouped and decoded (default options).
    """

    connect: tuple[str, ...]
    out: Path
    duration_s: float | None = None
    wall_timeout_s: float | None = None
    discover_s: float = 15.0
    verify: bool = False
    start_vehicles: bool = True
    status_period_s: float = 1.0
    brain: BrainConfig = field(default_factory=BrainConfig)
    feed_key: bytes | None = field(default=None, repr=False)
    resume: bool = False
    stop_on_complete: bool = True
    health_period_s: float = 10.0
    feed_format: str = "json"
    asterix: AsterixOptions | None = None


class FeedClock:
    """Feed time now, from the last scan and the feed's measured rate (feed s per wall s)."""

    def __init__(self) -> None:
        self._hist: deque[tuple[float, float]] = deque(maxlen=10)

    def on_scan(self, t: float, wall: float) -> None:
        self._hist.append((t, wall))

    @property
    def rate(self) -> float:
        if len(self._hist) < 2:
            return 1.0
        (t0, w0), (t1, w1) = self._hist[0], self._hist[-1]
        if w1 - w0 <= 1e-6 or t1 <= t0:
            return 1.0
        return float(min(max((t1 - t0) / (w1 - w0), 0.05), 1000.0))

    def now(self, wall: float) -> float:
        """Feed time at wall-clock instant ``wall`` (before or after the last scan)."""
        if not self._hist:
            return 0.0
        t, w = self._hist[-1]
        # Extrapolate at most two wall seconds past the last scan: a stalled feed must not
        # make telemetry look newer than anything the trackers have seen.
        return t + min(wall - w, 2.0) * self.rate


@dataclass
class LiveRun:
    """What a live run did (for the report and the tests)."""

    scans: list = field(default_factory=list)
    estimates: list = field(default_factory=list)
    orders: list = field(default_factory=list)
    uploads: list = field(default_factory=list)
    events: list = field(default_factory=list)
    reconciliations: list = field(default_factory=list)
    completed: bool = False
    t_complete: float | None = None
    ended_by: str = ""
    metrics: dict = field(default_factory=dict)


class _Recorder:
    """Appends to ``events.jsonl``, ``feed.jsonl`` and ``tracks.jsonl`` as the run goes,
    flushed per line, so a crash loses nothing (a partial last line left by a kill is cut
    off before appending)."""

    def __init__(self, out: Path) -> None:
        out.mkdir(parents=True, exist_ok=True)
        for name in ("events.jsonl", "feed.jsonl", "tracks.jsonl"):
            trim_partial_line(out / name)
        self.events = open(out / "events.jsonl", "a", encoding="utf-8")
        self.feed = open(out / "feed.jsonl", "ab")
        self.tracks = open(out / "tracks.jsonl", "a", encoding="utf-8")

    def event(self, kind: str, **fields) -> dict:
        e = {"kind": kind, "wall": round(time.time(), 3), **fields}
        self.events.write(json.dumps(e, default=_jsonable) + "\n")
        self.events.flush()
        return e

    def scan(self, data: bytes) -> None:
        data = data.strip() if isinstance(data, bytes) else data.strip().encode("utf-8", errors="surrogatepass")
        # JSON whitespace between tokens may include newlines; one scan must stay one line.
        self.feed.write(data.replace(b"\r", b" ").replace(b"\n", b" ") + b"\n")
        self.feed.flush()

    def track(self, line: dict) -> None:
        self.tracks.write(json.dumps(line) + "\n")
        self.tracks.flush()

    def close(self) -> None:
        self.events.close()
        self.feed.close()
        self.tracks.close()


def _jsonable(v):
    if isinstance(v, np.ndarray):
        return v.tolist()
    if isinstance(v, (np.floating, np.integer)):
        return v.item()
    return str(v)


def run_live(scenario: Scenario, scenario_path: Path, feed, hub, options: LiveOptions, *,
             out_stream=sys.stdout, clock=time.monotonic) -> LiveRun:
    """Fly the scenario's mission with the vehicles on ``hub``, the scans from ``feed``.

    Parameters
    ----------
    scenario : Scenario
    scenario_path : Path
        Copied into the run folder.
    feed : UdpFeed or JsonlReplay
        Anything with ``poll(timeout) -> list[bytes]`` and ``close()``.
    hub : gcs.mavlink.MavlinkHub
        Started by the caller; closed by the caller.
    options : LiveOptions

    Returns
    -------
    LiveRun
    """
    out = Path(options.out)
    mission = scenario.mission
    frame = mission.area.origin
    n = len(mission.agents)
    run = LiveRun()
    validator = FeedValidator(frame=frame, key=options.feed_key)
    adapter = make_adapter(scenario, feed_format=options.feed_format, validator=validator, asterix=options.asterix)
    replay = None
    if options.resume:
        # Before the recorder opens (and appends to) anything: rebuild from what is on disk.
        replay = _rebuild(scenario, out, adapter)
    rec = _Recorder(out)
    if replay is None:
        (out / "scenario.toml").write_text(Path(scenario_path).read_text())
        brain = Brain(scenario, rng=np.random.default_rng(scenario.run.seed), config=options.brain)
        journal = JournalWriter(out / JOURNAL_NAME)
    else:
        brain = replay.brain
        journal = JournalWriter(out / JOURNAL_NAME, first_line=replay.feed_lines)

        rec.event("resume", scans=replay.scans, feed_lines=replay.feed_lines, feed_time_s=brain.t,
                  assignment={str(a + 1): tid for a, tid in sorted(brain.assignment.items())})
    fclock = FeedClock()
    duration = scenario.run.duration_s if options.duration_s is None else options.duration_s
    wall0 = clock()
    in_flight: dict[int, object] = {}       # sysid -> Future of the upload in progress
    in_flight_items: dict[int, tuple] = {}  # sysid -> the items of that upload
    sent: dict[int, tuple] = {}             # sysid -> the last mission the vehicle acknowledged
    reconciler = Reconciler(hub.download_mission, lambda s: getattr(hub.vehicle(s), "mission_seq", None))
    pending: dict[int, MissionOrder] = {}   # sysid -> newest order waiting for that upload
    started: set[int] = set()
    say = (lambda text: print(text, file=out_stream, flush=True)) if out_stream is not None else (lambda text: None)

    def items_of(order: MissionOrder) -> tuple:
        return build_mission(frame, order.waypoints, alt_m=mission.agents[order.agent].alt,
                             acceptance_radius_m=scenario.planner.acceptance_radius_m)

    def link(agent: int, *, ok: bool, mission_intact: bool = True) -> None:
        brain.on_link(agent, ok=ok, mission_intact=mission_intact)
        journal.link(agent, ok=ok, t=brain.t, mission_intact=mission_intact)

    def step_scan(scan, data) -> list:
        rec.scan(data)
        orders = brain.on_scan(scan)
        journal.scan()
        # The history stays on disk (feed.jsonl, tracks.jsonl), not in memory: a long run's
        # memory stays flat. The report reads it back at the end.
        rec.track(_estimates_line(scan.t, brain))
        return orders

    def submit(order: MissionOrder) -> None:
        sysid = order.agent + 1
        if sysid in in_flight or sysid in reconciler:
            pending[sysid] = order   # never stack uploads: the newest order waits for the link
            return
        items = items_of(order)
        fut = hub.upload_mission(sysid, list(items), set_current=1, verify=options.verify)
        in_flight[sysid] = fut
        in_flight_items[sysid] = items
        run.orders.append(order)
        rec.event("mission", t=round(order.t, 3), sysid=sysid, target=order.target_id, plan=order.plan_index,
                  reason=order.reason, items=len(items),
                  waypoints=[[round(float(x), 2), round(float(y), 2)] for x, y in order.waypoints])

    def reap(now_wall: float) -> None:
        for sysid, fut in list(in_flight.items()):
            if not fut.done():
                continue
            del in_flight[sysid]
            items = in_flight_items.pop(sysid, None)
            try:
                res = fut.result()
                info = {"ok": bool(res.ok), "result": res.result, "duration_s": round(res.duration_s, 3),
                        "retries": res.retries, "verified": res.verified, "error": res.error}
                if res.ok:
                    sent[sysid] = items
            except Exception as exc:  # one vehicle's failure never stops the run
                info = {"ok": False, "result": "EXCEPTION", "error": f"{type(exc).__name__}: {exc}"}
            run.uploads.append({"sysid": sysid, **info})
            rec.event("upload", sysid=sysid, **info)
            if not info["ok"]:
                say(f"upload to vehicle {sysid} failed: {info.get('result')} {info.get('error') or ''}".rstrip())
                if sysid not in pending and sysid - 1 not in brain.offline:
                    # Nothing newer is waiting: the brain plans this vehicle again at its next check.
                    brain.on_upload_failed(sysid - 1, str(info.get("result")))
                    journal.upload_failed(sysid - 1, str(info.get("result")))
            if info["ok"] and options.start_vehicles and sysid not in started:
                started.add(sysid)
                for name, call in (("arm", hub.arm), ("mode AUTO", lambda s: hub.set_mode(s, "AUTO")),
                                   ("mission start", hub.mission_start)):
                    try:
                        r = call(sysid).result(timeout=10.0)
                        rec.event("command", sysid=sysid, command=name, ok=bool(getattr(r, "ok", True)),
                                  result=str(getattr(r, "result", "")))
                    except Exception as exc:
                        rec.event("command", sysid=sysid, command=name, ok=False, result=f"{type(exc).__name__}: {exc}")
            if sysid in pending and sysid not in reconciler:
                submit(pending.pop(sysid))

    def on_event(e) -> None:
        """Record a hub event; link changes go to the brain (after a reconciliation when
        the link comes back: the vehicle's mission is downloaded before anything is sent)."""
        rec.event("vehicle", event=type(e).__name__, **_fields(e))
        sysid = getattr(e, "sysid", None)
        if sysid is None or not 1 <= sysid <= n:
            return
        if isinstance(e, LinkLost):
            link(sysid - 1, ok=False)
            reconciler.cancel(sysid)
            if pending.pop(sysid, None) is not None:
                rec.event("order-dropped", sysid=sysid, why="link lost")
            say(f"vehicle {sysid}: link lost; it keeps its mission, no uploads until it is back")
        elif isinstance(e, LinkRestored) or (isinstance(e, VehicleDiscovered) and heard_at_start is not None
                                             and sysid not in heard_at_start):
            reconciler.start(sysid, sent.get(sysid))
            say(f"vehicle {sysid}: link {'back' if isinstance(e, LinkRestored) else 'up'}; "
                "downloading its mission before deciding")

    def reconcile() -> None:
        for check in reconciler.done():
            rec.event("reconcile", sysid=check.sysid, intact=check.intact, detail=check.detail,
                      items=len(check.onboard), current_seq=check.current_seq)
            run.reconciliations.append(check)
            say(f"vehicle {check.sysid}: mission {'intact' if check.intact else 'differs'}"
                f" (current item {check.current_seq}){': ' + check.detail if check.detail else ''}")
            link(check.sysid - 1, ok=True, mission_intact=check.intact)
            v = hub.vehicle(check.sysid)
            if not check.intact and not (v is not None and v.armed and _flies_mission(v.mode)):
                started.discard(check.sysid)   # e.g. rebooted: arm, AUTO and start after the next upload
            if check.sysid in pending and check.sysid not in in_flight:
                submit(pending.pop(check.sysid))

    heard_at_start: set[int] | None = None   # None while discovering
    replans_written = [len(brain.replans)]   # a resumed brain's replans are in the events already

    def record_replans() -> None:
        """Replans go to events.jsonl as they happen (a killed run keeps them)."""
        for r in brain.replans[replans_written[0]:]:
            rec.event("replan", t=round(r.t, 3), plan=r.plan_index, reasons=list(r.reasons),
                      assignments=[[a, tid] for a, tid in r.assignments], kept=r.kept_previous,
                      compute_ms=round(r.compute_s * 1e3, 2))
        replans_written[0] = len(brain.replans)
    try:
        # Discovery: wait until every scenario vehicle answered, or the deadline.
        deadline = clock() + options.discover_s
        while clock() < deadline and len(_heard(hub, n)) < n:
            for e in hub.events():
                on_event(e)
            time.sleep(0.1)
        heard = _heard(hub, n)
        say(f"vehicles heard: {sorted(heard)} of {list(range(1, n + 1))}")
        rec.event("discovery", heard=sorted(heard), expected=n)
        for e in hub.events():
            on_event(e)
        heard_at_start = set(heard)
        if replay is None:
            journal.start(0.0, options.brain)
            initial = brain.start(0.0)
        else:
            # Resumed: nothing is sent before each vehicle's mission has been downloaded and
            # compared with the last one planned for it (a leg already flown is not flown again).
            initial = []
            for agent, order in replay.last_orders.items():
                sent[agent + 1] = items_of(order)
            for sysid in sorted(heard):
                v = hub.vehicle(sysid)
                if v is not None and v.armed:
                    started.add(sysid)
                reconciler.start(sysid, sent.get(sysid))
        for agent in range(n):
            if agent + 1 not in heard:
                link(agent, ok=False)   # not heard: offline until it is (then reconciled)
        record_replans()
        for o in initial:
            if o.agent + 1 in heard:
                submit(o)
        next_tel = next_status = next_health = clock()
        while True:
            now = clock()
            if options.wall_timeout_s is not None and now - wall0 > options.wall_timeout_s:
                run.ended_by = "wall timeout"
                break
            datagrams = feed.poll(0.05)
            for data in datagrams:
                n_was = sum(adapter.rejected.values())
                got = adapter.accept(data)
                n_bad = sum(adapter.rejected.values())
                # Every refusal is counted; the first ones, then one in a hundred, are logged.
                if n_bad > n_was and (n_bad <= 5 or n_bad // 100 > n_was // 100):
                    rec.event("feed-rejected", reason=adapter.last_error, count=n_bad)
                    say(f"feed: refused a datagram ({adapter.last_error}); {n_bad} refused so far")
                for fs in got:
                    fclock.on_scan(fs.scan.t, clock())
                    for o in step_scan(fs.scan, fs.record):
                        submit(o)
                    record_replans()
            if not datagrams and getattr(feed, "finished", False):
                # A recording ended: the scan being assembled (ASTERIX time windows) is complete.
                for fs in adapter.flush():
                    for o in step_scan(fs.scan, fs.record):
                        submit(o)
                    record_replans()
            now = clock()
            if now >= next_tel:
                next_tel = now + 0.25
                for sysid, v in hub.vehicles().items():
                    if 1 <= sysid <= n and v.link_ok and v.lat is not None:
                        xy = frame.latlon_to_xy(np.array([v.lat, v.lon]))
                        # Stamped when the vehicle was last heard (position reports are its most
                        # frequent message), mapped onto feed time.
                        state = VehicleState(sysid - 1, fclock.now(v.last_heard), float(xy[0]), float(xy[1]),
                                             math.radians(v.heading_deg or 0.0))
                        brain.on_vehicle_state(state)
                        journal.telemetry(state)
                for e in hub.events():
                    on_event(e)
                reconcile()
            reap(now)
            if options.status_period_s and now >= next_status:
                next_status = now + options.status_period_s
                say(_status_line(brain, hub, adapter, fclock, n, len(run.uploads), len(in_flight)))
            if options.health_period_s and now >= next_health:
                next_health = now + options.health_period_s
                rec.event("health", **_health(), t=brain.t, scans=adapter.accepted,
                          rejected=sum(adapter.rejected.values()), uploads=len(run.uploads),
                          in_flight=len(in_flight), pending=len(pending))
            if brain.mission_complete and not run.completed:
                run.completed = True
                run.t_complete = brain.t
                if options.stop_on_complete:
                    run.ended_by = "mission complete"
                    break
                rec.event("mission-complete", t=brain.t)
                say(f"mission complete at t={brain.t:.1f}s; flying on (--keep-going)")
            if brain.t is not None and brain.t >= duration:
                run.ended_by = "duration"
                break
            if getattr(feed, "finished", False) and not in_flight:
                run.ended_by = "feed ended"
                break
    except KeyboardInterrupt:
        run.ended_by = "interrupted"
    finally:
        # Let uploads in flight finish briefly so the record says how they ended.
        end = clock() + 3.0
        while in_flight and clock() < end:
            reap(clock())
            time.sleep(0.05)
        record_replans()
        run.metrics = {
            "ended_by": run.ended_by,
            "completed": run.completed,
            "t_complete_s": run.t_complete,
            "feed_time_s": brain.t,
            "wall_s": round(clock() - wall0, 3),
            **{f"end_{k}": v for k, v in _health().items()},
            **adapter.status(),   # scans_accepted, scans_rejected (and the ASTERIX counters)
            "replans": max(0, len(brain.replans) - 1),
            "uploads": len(run.uploads),
            "uploads_failed": sum(1 for u in run.uploads if not u["ok"]),
            "upload_retries": sum(int(u.get("retries") or 0) for u in run.uploads),
            "upload_s_max": max((u.get("duration_s") or 0.0 for u in run.uploads), default=0.0),
            "lost_agents": sorted(int(i) for i in brain.lost),
            "offline_agents": sorted(int(i) for i in brain.offline),
            "reconciliations": [{"sysid": c.sysid, "intact": c.intact, "current_seq": c.current_seq}
                                for c in run.reconciliations],
            "assignment": {str(a + 1): tid for a, tid in sorted(brain.assignment.items())},
            "captured": {str(a + 1): round(t, 2) for a, t in sorted(brain.captured.items())},
        }
        rec.event("end", **run.metrics)
        rec.close()
        journal.close()
        from .report import write_live_report

        run.scans, run.estimates = _history(out, frame)
        write_live_report(run, brain, scenario, out)
        say(f"run ended ({run.ended_by}); report: {out / 'report.md'}")
    return run


def _history(out: Path, frame) -> tuple[list, list]:
    """The run's scans ``(t, detections, all-True mask)`` and tracker lines, from its files
    (both processes of a resumed run)."""
    from .feed import FeedRejected, decode_scan
    from .feeds import decode_polar_record

    scans, estimates = [], []
    for raw in (out / "feed.jsonl").read_bytes().splitlines() if (out / "feed.jsonl").exists() else []:
        try:
            sc = decode_polar_record(raw)[1] if b'"polar-scan"' in raw else decode_scan(raw, frame=frame).scan
        except FeedRejected:
            continue
        scans.append((sc.t, sc.detections, np.ones(len(sc.detections), dtype=bool)))
    if (out / "tracks.jsonl").exists():
        estimates = read_jsonl(out / "tracks.jsonl")
    return scans, estimates


def _health() -> dict:
    """This process's memory (MB: resident now, peak) and thread count."""
    import resource
    import threading

    rss = None
    try:
        with open("/proc/self/statm") as f:
            rss = int(f.read().split()[1]) * resource.getpagesize() / 2**20
    except (OSError, ValueError, IndexError):
        pass
    peak = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024.0   # KiB on Linux
    return {"rss_mb": None if rss is None else round(rss, 2), "peak_rss_mb": round(peak, 2),
            "threads": threading.active_count()}


def _flies_mission(mode: str | None) -> bool:
    """ArduPilot's ``AUTO`` or PX4's ``MISSION``."""
    return bool(mode) and mode.upper() in ("AUTO", "MISSION")


def _rebuild(scenario, out: Path, adapter: FeedAdapter):
    """The brain of the run recorded in ``out``, rebuilt from its journal and feed.

    The recorded scans go through a JSON adapter (feed v1 and ``polar-scan`` lines): the
    live one itself for a JSON feed, so its order state (last ``seq`` per sensor) refuses
    anything the killed process already accepted; an ASTERIX adapter carries on the
    recorded numbering and clock (:meth:`gcs.feeds.AsterixFeedAdapter.continue_after`).

    Raises
    ------
    JournalError
        No journal in ``out``, or one that does not fit the feed.
    """
    path = out / JOURNAL_NAME
    if not path.exists():
        raise JournalError(f"--resume: no {JOURNAL_NAME} in {out}")
    trim_partial_line(out / "feed.jsonl")
    feed_path = out / "feed.jsonl"
    lines = [x for x in feed_path.read_bytes().splitlines()] if feed_path.exists() else []
    seed = scenario.run.seed
    reader = adapter if isinstance(adapter, JsonFeedAdapter) else JsonFeedAdapter(FeedValidator(
        frame=scenario.mission.area.origin))
    rebuilt = replay_journal(scenario, read_jsonl(path), lines, decode=lambda line: _first_scan(reader, line),
                             rng_factory=lambda: np.random.default_rng(seed))
    last = next((x for x in reversed(lines) if b'"polar-scan"' in x), None)
    if last is not None and hasattr(adapter, "continue_after"):
        adapter.continue_after(last)
    return rebuilt


def _first_scan(adapter: FeedAdapter, line: bytes):
    got = adapter.accept(line)
    return got[0].scan if got else None


def _heard(hub, n: int) -> set[int]:
    return {s for s, v in hub.vehicles().items() if 1 <= s <= n and v.link_ok}


def _fields(e) -> dict:
    return {k: getattr(e, k) for k in getattr(e, "__dataclass_fields__", {})}


def _estimates_line(t, brain) -> dict:
    from .offline import estimates_line

    return estimates_line(t, brain.agent_estimates, brain.target_estimates)


def _status_line(brain, hub, validator, fclock, n, uploads, in_flight) -> str:
    parts = [f"t={brain.t if brain.t is not None else 0.0:7.1f}s x{fclock.rate:4.1f}"]
    vs = hub.vehicles()
    ids, txy, _ = brain.live_targets() if brain.targets is not None else ((), np.zeros((0, 2)), None)
    where = dict(zip(ids, txy))
    for sysid in range(1, n + 1):
        v = vs.get(sysid)
        if v is None:
            parts.append(f"v{sysid}:--")
            continue
        tid = brain.assignment.get(sysid - 1)
        dist = ""
        if tid in where and v.lat is not None:
            xy = brain.scenario.mission.area.origin.latlon_to_xy(np.array([v.lat, v.lon]))
            dist = f" {np.hypot(*(xy - where[tid])):.0f}m"
        mark = "*" if (sysid - 1) in brain.captured else ""
        link = "" if v.link_ok else " LOST"
        parts.append(f"v{sysid}:{v.mode or '?'}->T{tid if tid is not None else '-'}{dist}{mark}{link}")
    parts.append(f"| tracks A{len(brain.agent_estimates)} T{len(brain.target_estimates)}")
    parts.append(f"| scans {validator.accepted} (bad {sum(validator.rejected.values())})")
    parts.append(f"| uploads {uploads} (+{in_flight})")
    return " ".join(parts)
