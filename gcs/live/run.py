"""``swarm-gcs run``: fly a mission with whatever MAVLink vehicles answer.

The loop reads the feed (UDP or a recorded ``.jsonl``), steps the brain on every accepted
scan, turns its orders into missions and uploads them through the MAVLink hub
(:mod:`gcs.mavlink`), feeds the vehicles' telemetry back to the brain, and records the run
folder (:mod:`gcs.runfolder`). It ends when the brain says the mission is complete, after
``duration_s`` of feed time, after ``wall_timeout_s`` (discovery included), or on Ctrl-C,
always writing the report.

:func:`run_live` only wires the parts, each in its own module: the feed clock
(:mod:`.clock`), the upload scheduler (:mod:`.uploads`), starting a vehicle
(:mod:`.commands`), resume (:mod:`.resume`), the status line and health (:mod:`.status`).
Network timeouts are wall-clock, in the hub; the brain runs on feed time.
"""

from __future__ import annotations

import sys
import time
from concurrent.futures import Future, ThreadPoolExecutor
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from planner.mission import agent_altitudes

from ..brain import Brain, MissionOrder, VehicleState
from ..feeds import FeedObstacle, FeedValidator, make_adapter
from ..mavlink import mavlink
from ..mavlink.events import LinkLost, LinkRestored, StatusText, VehicleDiscovered
from ..missions import Reconciler, build_mission, waypoint_param2
from ..report import write_failed_report, write_live_report
from ..runfolder import (
    JOURNAL_NAME,
    JournalWriter,
    RunRecord,
    RunRecorder,
    mission_event,
    order_churn,
    read_history,
    replan_event,
    track_line,
)
from ..scenario import Scenario
from .clock import FeedClock
from .commands import flies_mission, start_mission
from .control import ControlWatch
from .fence_setup import FenceOutcome, set_up_fence
from .ground_start import GroundStart
from .landing import LANDING_WAIT_S, LandingWatch, land_vehicles, landing_mission
from .options import LiveOptions
from .resume import rebuild_brain
from .status import process_health, status_line
from .telemetry_watch import TelemetryWatch
from .uploads import UploadOutcome, UploadScheduler
from .vehicle_params import ParameterFetches, describe_fetch
from .view_link import StationView

__all__ = ["LiveRun", "record_failed_start", "run_live"]

#: How often (wall s) telemetry is handed to the brain and hub events are handled.
TELEMETRY_PERIOD_S = 0.25
#: How long (wall s) uploads still in flight at the end may finish, so the record says how.
DRAIN_S = 3.0
#: Longest wait (wall s) after discovery for the vehicles' parameters before the first plan
#: (a fetch is bounded by its own retries; this bounds a slow radio link).
PARAMS_WAIT_S = 10.0
#: Longest wait (wall s) for the vehicles' fences before the first plan.
FENCE_WAIT_S = 60.0
#: Wall seconds the end's mode changes may take, all vehicles together.
END_ACTION_S = 5.0
#: The mode each end choice switches the vehicles to (None: nothing is sent); ``land`` sends
#: a landing mission instead (:mod:`.landing`).
END_MODES = {"leave": None, "loiter": "LOITER", "rtl": "RTL"}
#: How the start line says each choice.
END_WORDS = {"leave": "vehicles left in their missions", "loiter": "vehicles switched to LOITER",
             "rtl": "vehicles switched to RTL", "land": "vehicles landed at their launch points"}


@dataclass
class LiveRun:
    """What a live run did (for the caller and the tests).

    Attributes
    ----------
    orders : list of MissionOrder
        Orders actually uploaded.
    uploads : list of dict
        Finished uploads (``sysid``, ``ok``, ``result``, ...).
    reconciliations : list of gcs.missions.reconcile.Check
    completed : bool
        The brain judged the mission complete.
    t_complete : float or None
        Feed time of completion.
    ended_by : str
        ``mission complete``, ``duration``, ``feed ended``, ``wall timeout`` or ``interrupted``.
    heard : list of int
        Sysids heard at any time during the run.
    metrics : dict
        The run's ``metrics.json`` (``live``).
    record : RunRecord or None
        What the report was written from.
    """

    orders: list = field(default_factory=list)
    uploads: list = field(default_factory=list)
    reconciliations: list = field(default_factory=list)
    completed: bool = False
    t_complete: float | None = None
    ended_by: str = ""
    heard: list = field(default_factory=list)
    metrics: dict = field(default_factory=dict)
    record: RunRecord | None = None


def run_live(scenario: Scenario, scenario_path: Path, feed, hub, options: LiveOptions, *,
             out_stream=sys.stdout, clock=time.monotonic, stop=None) -> LiveRun:
    """Fly the scenario's mission with the vehicles on ``hub``, the scans from ``feed``.

    Parameters
    ----------
    scenario : Scenario
    scenario_path : Path
        Copied into the run folder.
    feed : gcs.feeds.UdpFeed or gcs.feeds.JsonlReplay
        Anything with ``poll(timeout) -> list[bytes]`` and ``close()``.
    hub : gcs.mavlink.MavlinkHub
        Started by the caller; closed by the caller.
    options : LiveOptions
    out_stream : file, optional
        Where the status lines go (None: nowhere).
    clock : callable
        Wall clock (``time.monotonic``).
    stop : threading.Event, optional
        Set it to end the run as interrupted (the command line sets it on Ctrl-C): checked
        in every loop, so unlike an exception it cannot be lost in a finaliser.

    Returns
    -------
    LiveRun
    """
    station = _Station(scenario, Path(scenario_path), feed, hub, options, out_stream=out_stream, clock=clock,
                       stop=stop)
    try:
        if station.discover():
            station.first_plan()
            station.fly()
    except KeyboardInterrupt:
        station.run.ended_by = "interrupted"
    finally:
        station.finish()
    return station.run


def record_failed_start(scenario_path: Path, out: Path, *, ended_by: str, error: str) -> Path:
    """The run folder of a run that could not start: the scenario, an ``end`` event with
    the reason, ``metrics.json`` and ``report.md``; returns the folder."""
    out = Path(out)
    rec = RunRecorder(out)
    try:
        (out / "scenario.toml").write_text(Path(scenario_path).read_text())
        rec.event("end", ended_by=ended_by, error=error)
    finally:
        rec.close()
    write_failed_report(out, ended_by=ended_by, error=error)
    return out


class _Station:
    """The state of one live run, and one method per thing it does.

    It holds the brain, the recorder and journal, the upload scheduler and the
    reconciler; :func:`run_live` calls :meth:`discover`, :meth:`first_plan`, :meth:`fly`
    and :meth:`finish` in that order.
    """

    def __init__(self, scenario: Scenario, scenario_path: Path, feed, hub, options: LiveOptions, *,
                 out_stream, clock, stop=None) -> None:
        self.scenario, self.feed, self.hub, self.options, self.clock = scenario, feed, hub, options, clock
        self._stop = stop
        self.out = Path(options.out)
        self.frame = scenario.mission.area.origin
        self.n = len(scenario.mission.agents)
        self.run = LiveRun()
        self.wall0 = clock()
        self._out_stream = out_stream
        validator = FeedValidator(frame=self.frame, key=options.feed_key)
        self.adapter = make_adapter(scenario, feed_format=options.feed_format, validator=validator,
                                    asterix=options.asterix)
        # Before the recorder opens (and appends to) anything: rebuild from what is on disk.
        self.replay = rebuild_brain(scenario, self.out, self.adapter) if options.resume else None
        self.rec = RunRecorder(self.out)
        if self.replay is None:
            (self.out / "scenario.toml").write_text(scenario_path.read_text())
            self.brain = Brain(scenario, rng=np.random.default_rng(scenario.run.seed), config=options.brain)
            self.journal = JournalWriter(self.out / JOURNAL_NAME)
        else:
            self.brain = self.replay.brain
            self.journal = JournalWriter(self.out / JOURNAL_NAME, first_line=self.replay.feed_lines)
            self.rec.event("resume", scans=self.replay.scans, feed_lines=self.replay.feed_lines,
                           feed_time_s=self.brain.t, assignment=self._assignment())
        self.fclock = FeedClock()
        self.duration = scenario.run.duration_s if options.duration_s is None else options.duration_s
        self.reconciler = Reconciler(hub.download_mission, lambda s: getattr(hub.vehicle(s), "mission_seq", None))
        self.uploads = UploadScheduler(
            lambda sysid, items: hub.upload_mission(sysid, items, set_current=self.first_seq(sysid),
                                                    verify=options.verify),
            self.items_of, busy=lambda sysid: sysid in self.reconciler or self.ground.holding(sysid),
            on_sent=self._sent)
        self.altitudes = agent_altitudes(scenario.mission, scenario.planner)
        self.params = ParameterFetches(hub)
        self.telemetry_watch = TelemetryWatch(hub)
        self.control = ControlWatch()
        self.ground = GroundStart(options.ground, arm=options.start_vehicles)
        self.released: dict[int, str] = {}   # sysid -> why it left its mission (while it is away)
        # Fence set-up blocks on several exchanges per vehicle: off the main loop.
        self._fence_pool = ThreadPoolExecutor(max_workers=8, thread_name_prefix="gcs-fence") \
            if options.fence and scenario.run.fence != "none" else None
        self._fence_jobs: dict[int, Future] = {}
        self.fences: dict[int, FenceOutcome] = {}
        self._aircraft_before_start: dict = {}   # agent -> FlightParams applied before the first plan
        self._takeoff_before_start: dict = {}    # agent -> takeoff run (m) of those on the ground then
        self._obstacles_before_start: list = []  # the operator's obstacles before the first plan
        self.wp_radius_known: set[int] = set()   # agents whose vehicle reported its waypoint radius
        self.started: set[int] = set()
        self.heard_ever: set[int] = set()
        self.heard_at_start: set[int] | None = None   # None while discovering
        self.replans_written = len(self.brain.replans)   # a resumed brain's are in the events already
        self.view: StationView | None = None
        self._scenario_name = scenario_path.stem
        self.landing: dict | None = None   # each vehicle's landing (on_complete = "land"), once sent

    # -- small helpers --------------------------------------------------------------------
    def say(self, text: str) -> None:
        if self._out_stream is not None:
            print(text, file=self._out_stream, flush=True)

    def stopped(self) -> bool:
        """Whether the run was asked to stop (then it ends as interrupted)."""
        if self._stop is not None and self._stop.is_set():
            self.run.ended_by = "interrupted"
            return True
        return False

    def wall_left(self) -> float:
        """Wall seconds until ``wall_timeout_s`` (inf without one)."""
        if self.options.wall_timeout_s is None:
            return float("inf")
        return self.options.wall_timeout_s - (self.clock() - self.wall0)

    def items_of(self, order: MissionOrder) -> tuple:
        pc = self.scenario.planner
        param2 = waypoint_param2(len(order.waypoints), order_acceptance_m=order.acceptance_m,
                                 waypoint_radius_m=pc.waypoint_radius_m, acceptance_radius_m=pc.acceptance_radius_m,
                                 vehicle_radius_known=order.agent in self.wp_radius_known)
        takeoff = self.ground.config.takeoff_pitch_deg if self.ground.on_ground(order.agent + 1) else None
        return build_mission(self.frame, order.waypoints, alt_m=float(self.altitudes[order.agent]),
                             acceptance_radius_m=pc.acceptance_radius_m, loiter_radius_m=order.loiter_radius_m,
                             waypoint_acceptance_m=param2, takeoff_pitch_deg=takeoff,
                             home_item=self.first_seq(order.agent + 1) == 1,
                             loiter_direction=order.loiter_direction)

    def first_seq(self, sysid: int) -> int:
        """The first item a vehicle flies: 1 after ArduPilot's home item; 0 on PX4, which
        flies item 0 as a waypoint (its missions have no home item)."""
        v = self.hub.vehicle(sysid)
        return 0 if v is not None and v.autopilot == mavlink.MAV_AUTOPILOT_PX4 else 1

    def _assignment(self) -> dict:
        return {str(a + 1): tid for a, tid in sorted(self.brain.assignment.items())}

    def _sent(self, order: MissionOrder, items: tuple) -> None:
        self.run.orders.append(order)
        self.rec.record(mission_event(order, items=len(items)))

    def _heard(self) -> set[int]:
        heard = {s for s, v in self.hub.vehicles().items() if 1 <= s <= self.n and v.link_ok}
        self.heard_ever |= heard
        return heard

    def link(self, agent: int, *, ok: bool, mission_intact: bool = True) -> None:
        self.brain.on_link(agent, ok=ok, mission_intact=mission_intact)
        self.journal.link(agent, ok=ok, t=self.brain.t, mission_intact=mission_intact)

    def record_replans(self) -> None:
        """Replans go to events.jsonl as they happen (a killed run keeps them)."""
        for r in self.brain.replans[self.replans_written:]:
            self.rec.record(replan_event(r))
        self.replans_written = len(self.brain.replans)

    # -- phases ---------------------------------------------------------------------------
    def start_view(self) -> None:
        """Serve the operator view (``--view``): its URL, with the token, is said to the
        operator only; the run folder records where it was served, never the token."""
        if self.options.view is None:
            return
        try:
            self.view = StationView(self, self.options.view, name=self._scenario_name,
                                    truth_path=self.options.view_truth)
        except (OSError, TimeoutError) as exc:     # the port is taken, the address not ours: fly on without it
            host, port = self.options.view
            self.rec.event("view", host=host, port=port, error=f"{type(exc).__name__}: {exc}")
            self.say(f"warning: view: cannot serve on {host}:{port} ({exc}); the run goes on without the view")
            return
        if self.replay is not None:
            for agent, order in self.replay.last_orders.items():
                self.view.on_uploaded(agent + 1, order, len(self.items_of(order)))
        self.rec.event("view", host=self.view.server.host, port=self.view.server.port)
        self.say(f"view: {self.view.url}  (operator commands need this URL's token; keep it private)")

    def discover(self) -> bool:
        """Wait until every scenario vehicle answered, ``discover_s`` passed, or the wall
        timeout; False when the wall timeout ended the run already."""
        self.start_view()
        # Said first, so an operator knows before anything flies what an early stop will do.
        done = "vehicles left circling their targets" if self.scenario.run.on_complete == "loiter" else \
            END_WORDS[self.scenario.run.on_complete]
        self.say(f"at the end: {done} when the mission is complete "
                 f"([run] on_complete); {END_WORDS[self.options.on_exit]} if the run stops before (--on-exit)")
        deadline = self.clock() + min(self.options.discover_s, max(self.wall_left(), 0.0))
        while self.clock() < deadline and len(self._heard()) < self.n and not self.stopped():
            for e in self.hub.events():
                self.on_hub_event(e)
            if self.view is not None:
                self.view.tick(self.clock())
            time.sleep(0.1)
        heard = self._heard()
        self.say(f"vehicles heard: {sorted(heard)} of {list(range(1, self.n + 1))}")
        self.rec.event("discovery", heard=sorted(heard), expected=self.n)
        if not heard:
            self.say("no vehicle answered: check --connect (and that the vehicles send HEARTBEAT)")
        for e in self.hub.events():
            self.on_hub_event(e)
        # The first plan uses each aircraft's own speed, turn radius and loiter radius.
        wait_end = self.clock() + min(PARAMS_WAIT_S, max(self.wall_left(), 0.0))
        while self.params.in_flight() and self.clock() < wait_end and not self.stopped():
            time.sleep(0.05)
        self.take_params()
        for sysid in sorted(heard):
            self.fence_request(sysid)
        wait_end = self.clock() + min(FENCE_WAIT_S, max(self.wall_left(), 0.0))
        while any(not f.done() for f in self._fence_jobs.values()) and self.clock() < wait_end \
                and not self.stopped():
            time.sleep(0.05)
        self.take_fences()
        if self.replay is None:
            for sysid in sorted(heard):
                self.ground_check(sysid)
        self.heard_at_start = set(heard)
        if self.stopped():
            return False
        if self.wall_left() <= 0:
            self.run.ended_by = "wall timeout"
            return False
        return True

    def first_plan(self) -> None:
        """The initial plan to the vehicles heard; after a resume, a reconciliation of each."""
        heard = self.heard_at_start
        if self.replay is None:
            self.journal.start(0.0, self.options.brain, aircraft=self._aircraft_before_start,
                               takeoff={a: m for a, m in self._takeoff_before_start.items()},
                               obstacles=self._obstacles_before_start)
            initial = self.brain.start(0.0)
        else:
            # Resumed: nothing is sent before each vehicle's mission has been downloaded and
            # compared with the last one planned for it (a leg already flown is not flown again).
            initial = []
            for agent, order in self.replay.last_orders.items():
                self.uploads.acknowledged[agent + 1] = self.items_of(order)
            for sysid in sorted(heard):
                v = self.hub.vehicle(sysid)
                if v is not None and v.armed:
                    self.started.add(sysid)
                self.reconciler.start(sysid, self.uploads.acknowledged.get(sysid))
        for agent in range(self.n):
            if agent + 1 not in heard:
                self.link(agent, ok=False)   # not heard: offline until it is (then reconciled)
        self.record_replans()
        for o in initial:
            if o.agent + 1 in heard:
                self.uploads.submit(o)

    def fly(self) -> None:
        """The main loop, until one of the ends of the run."""
        next_tel = next_status = next_health = self.clock()
        while True:
            now = self.clock()
            if self.stopped():
                return
            if self.wall_left() <= 0:
                self.run.ended_by = "wall timeout"
                return
            self.read_feed()
            now = self.clock()
            if now >= next_tel:
                next_tel = now + TELEMETRY_PERIOD_S
                self.telemetry()
                for e in self.hub.events():
                    self.on_hub_event(e)
                self.take_params()
                self.take_fences()
                self.watch_telemetry()
                self.watch_control()
                self.watch_ground()
                self.reconcile()
            self.reap()
            if self.view is not None:
                self.view.tick(now)
            if self.options.status_period_s and now >= next_status:
                next_status = now + self.options.status_period_s
                if self.brain.t is not None:   # feed time against wall time, for replays of this run
                    self.rec.event("clock", t=round(self.fclock.now(now), 3), rate=round(self.fclock.rate, 3))
                self.say(status_line(self.brain, self.hub.vehicles(), self.adapter.status(), rate=self.fclock.rate,
                                     n=self.n, uploads=len(self.run.uploads), in_flight=self.uploads.in_flight(),
                                     notes={s: self.ground.status(s) for s in self.ground.vehicles}))
            if self.options.health_period_s and now >= next_health:
                next_health = now + self.options.health_period_s
                self.rec.event("health", **process_health(), t=self.brain.t, scans=self.adapter.accepted,
                               rejected=sum(self.adapter.rejected.values()), uploads=len(self.run.uploads),
                               in_flight=self.uploads.in_flight(), pending=len(self.uploads.pending))
            if self.ended():
                return

    def ended(self) -> bool:
        """Whether the run ends now (and why, in ``run.ended_by``)."""
        brain, run = self.brain, self.run
        if brain.mission_complete and not run.completed:
            run.completed, run.t_complete = True, brain.t
            if self.options.stop_on_complete:
                run.ended_by = "mission complete"
                return True
            self.rec.event("mission-complete", t=brain.t)
            self.say(f"mission complete at t={brain.t:.1f}s; flying on (--keep-going)")
        if brain.t is not None and brain.t >= self.duration:
            run.ended_by = "duration"
            return True
        if getattr(self.feed, "finished", False) and not self.uploads.in_flight():
            run.ended_by = "feed ended"
            return True
        return False

    # -- the feed -------------------------------------------------------------------------
    def read_feed(self) -> None:
        """Every datagram that arrived: refusals counted, scans stepped."""
        datagrams = self.feed.poll(0.05)
        for data in datagrams:
            n_was = sum(self.adapter.rejected.values())
            got = self.adapter.accept(data)
            n_bad = sum(self.adapter.rejected.values())
            # Every refusal is counted; the first ones, then one in a hundred, are logged.
            if n_bad > n_was and (n_bad <= 5 or n_bad // 100 > n_was // 100):
                self.rec.event("feed-rejected", reason=self.adapter.last_error, count=n_bad)
                self.say(f"feed: refused a datagram ({self.adapter.last_error}); {n_bad} refused so far")
            for fs in got:
                if isinstance(fs, FeedObstacle):
                    self.on_obstacle(fs.obstacle, record=fs.record)
                    continue
                self.fclock.on_scan(fs.scan.t, self.clock())
                self.step_scan(fs.scan, fs.record)
        if not datagrams and getattr(self.feed, "finished", False):
            # A recording ended: the scan being assembled (ASTERIX time windows) is complete.
            for fs in self.adapter.flush():
                self.step_scan(fs.scan, fs.record)

    def on_obstacle(self, report, *, record: bytes | None = None) -> dict:
        """An obstacle appeared (the feed's ``obstacle`` message, or the operator's): the
        brain blocks its cells and replans who crosses it; recorded, said, and shown.
        Returns the brain's answer with sysids (``cells``, ``touched``, ``inside``)."""
        if record is not None:
            self.rec.scan(record)           # in feed.jsonl where it arrived; the journal skips the line
            self.journal.skip_line()
        out = self.brain.add_obstacle(report)
        if self.journal_started:
            self.journal.obstacle(report)
        else:                               # before the first plan: journalled after its start
            self._obstacles_before_start.append(report)
        out = {"cells": out["cells"], "touched": [a + 1 for a in out["touched"]],
               "inside": [a + 1 for a in out["inside"]]}
        self.rec.event("obstacle", source=report.source, name=report.name, rect=[float(v) for v in report.rect_m],
                       feed_t=report.t, **out)
        self.say(f"obstacle ({report.source}{' ' + report.name if report.name else ''}): {out['cells']} cells blocked"
                 + (f"; replanning {', '.join(f'v{s}' for s in out['touched'])}" if out["touched"] else "")
                 + (f"; inside it now: {', '.join(f'v{s}' for s in out['inside'])}" if out["inside"] else ""))
        if self.view is not None and out["cells"]:
            self.view.obstacles_changed()
        return out

    def step_scan(self, scan, record: bytes) -> None:
        self.rec.scan(record)
        orders = self.brain.on_scan(scan)
        if self.view is not None:
            self.view.on_scan(scan)
        self.journal.scan()
        # The history stays on disk (feed.jsonl, tracks.jsonl), not in memory: a long run's
        # memory stays flat. The report reads it back at the end.
        self.rec.track(track_line(scan.t, self.brain.agent_estimates, self.brain.target_estimates,
                                  target_ids=self.brain.target_ids_by_label()))
        for o in orders:
            self.uploads.submit(o)
        self.record_replans()

    # -- the vehicles ---------------------------------------------------------------------
    def telemetry(self) -> None:
        """Each vehicle's last position, on feed time, to the brain (and the journal)."""
        for sysid, v in self.hub.vehicles().items():
            if 1 <= sysid <= self.n and v.link_ok and v.lat is not None:
                self.heard_ever.add(sysid)
                xy = self.frame.latlon_to_xy(np.array([v.lat, v.lon]))
                # Stamped when the vehicle was last heard (position reports are its most
                # frequent message), mapped onto feed time.
                state = VehicleState(sysid - 1, self.fclock.now(v.last_heard), float(xy[0]), float(xy[1]),
                                     float(np.radians(v.heading_deg or 0.0)))
                self.brain.on_vehicle_state(state)
                self.journal.telemetry(state)

    def on_hub_event(self, e) -> None:
        """Record a hub event; link changes go to the brain (after a reconciliation when
        the link comes back: the vehicle's mission is downloaded before anything is sent)."""
        self.rec.event("vehicle", event=type(e).__name__, **_fields(e))
        sysid = getattr(e, "sysid", None)
        if sysid is None or not 1 <= sysid <= self.n:
            return
        if isinstance(e, StatusText):
            self.control.on_text(sysid, e.text, e.severity, time.monotonic())
        if isinstance(e, VehicleDiscovered | LinkRestored):
            self.params.request(sysid)      # at discovery, and after a reboot or an outage
            self.telemetry_watch.request(sysid, self.clock())
            if self.heard_at_start is not None:
                self.fence_request(sysid)   # a reboot may have lost it; a late vehicle has none
                if isinstance(e, VehicleDiscovered) and sysid not in self.heard_at_start and self.replay is None:
                    self.ground_check(sysid)
        if isinstance(e, LinkLost):
            self.link(sysid - 1, ok=False)
            self.reconciler.cancel(sysid)
            if self.uploads.drop_pending(sysid):
                self.rec.event("order-dropped", sysid=sysid, why="link lost")
            self.say(f"vehicle {sysid}: link lost; it keeps its mission, no uploads until it is back")
        elif isinstance(e, LinkRestored) or (isinstance(e, VehicleDiscovered) and self.heard_at_start is not None
                                             and sysid not in self.heard_at_start):
            self.reconciler.start(sysid, self.uploads.acknowledged.get(sysid))
            self.say(f"vehicle {sysid}: link {'back' if isinstance(e, LinkRestored) else 'up'}; "
                     "downloading its mission before deciding")

    def take_params(self) -> None:
        """Finished parameter fetches: each vehicle planned with its own values from now on."""
        for sysid, fetch in self.params.done():
            v = self.hub.vehicle(sysid)
            fp, head = describe_fetch(fetch, 0 if v is None else v.autopilot)
            notes = [] if fp is None else self.brain.set_flight_params(sysid - 1, fp)
            self.rec.event("parameters", sysid=sysid, result=fetch.result, count=fetch.count,
                           received=len(fetch.values), missing=len(fetch.missing), duration_s=round(fetch.duration_s, 3),
                           requests=fetch.requests, error=fetch.error, rejected=list(fetch.rejected[:10]),
                           flight=None if fp is None else fp.to_dict(), differences=notes)
            if fp is not None and fp.wp_radius_m is not None:
                self.wp_radius_known.add(sysid - 1)
            if fp is not None:
                if self.journal_started:
                    self.journal.aircraft(sysid - 1, fp)
                else:
                    self._aircraft_before_start[sysid - 1] = fp
            self.say(f"vehicle {sysid}: {head}" + ("; planned with its own " + "; ".join(notes) if notes else ""))

    def fence_request(self, sysid: int) -> None:
        """Set up vehicle ``sysid``'s fence in the background (none while one is being set up)."""
        if self._fence_pool is None:
            return
        f = self._fence_jobs.get(sysid)
        if f is not None and not f.done():
            return
        rc = self.scenario.run
        self._fence_jobs[sysid] = self._fence_pool.submit(
            set_up_fence, self.hub, sysid, self.frame, self.brain.grid, obstacles=rc.fence == "area+obstacles",
            margin_m=rc.fence_margin_m, flight_alt_m=float(self.altitudes[sysid - 1]))

    def take_fences(self) -> None:
        """Finished fence set-ups, said and recorded; a vehicle without a fence still flies."""
        for sysid, f in list(self._fence_jobs.items()):
            if not f.done():
                continue
            del self._fence_jobs[sysid]
            try:
                out = f.result()
            except Exception as exc:  # noqa: BLE001 - one vehicle's fence never stops the run
                out = FenceOutcome(sysid, "FAILED", f"{type(exc).__name__}: {exc}")
            self.fences[sysid] = out
            self.rec.event("fence", sysid=sysid, result=out.result, detail=out.detail, kept=out.kept,
                           left_out=out.left_out, cells_left_out=out.cells_left_out, vertices=out.vertices,
                           uploads=out.uploads)
            self.say(f"vehicle {sysid}: fence {out.result.lower()}: {out.detail}")

    def ground_check(self, sysid: int) -> None:
        """A vehicle heard disarmed is on the ground: planned to take off (:mod:`.ground_start`)."""
        v = self.hub.vehicle(sysid)
        if v is None or v.armed or sysid in self.ground.vehicles:
            return
        agent = sysid - 1
        run_m = self.ground.add(sysid, float(self.altitudes[agent]), time.monotonic(),
                                takeoff_seq=self.first_seq(sysid))
        self.brain.set_takeoff(agent, run_m)
        if self.journal_started:
            self.journal.takeoff(agent, run_m)
        else:
            self._takeoff_before_start[agent] = run_m
        ready, why = self.ground.readiness(v)
        self.rec.event("ground", sysid=sysid, state="found", why=why, takeoff_run_m=round(run_m, 1))
        self.say(f"vehicle {sysid}: on the ground (disarmed); takes off to {self.altitudes[agent]:.0f} m "
                 f"({run_m:.0f} m run) once ready" + ("" if ready else f"; not ready: {why}"))

    def watch_ground(self) -> None:
        """Vehicles on the ground: armed and started once ready, released when airborne,
        given up after the ready timeout."""
        if not self.ground.vehicles:
            return
        for action, sysid, text in self.ground.update(self.hub.vehicles(), time.monotonic()):
            agent = sysid - 1
            if action == "state":
                state = self.ground.vehicles[sysid].state
                self.rec.event("ground", sysid=sysid, state=state, why=text)
                if state != "given-up":          # said with its consequence below
                    self.say(f"vehicle {sysid}: {text}")
            elif action == "arm":
                steps = start_mission(self.hub, sysid)
                for step in steps:
                    self.rec.event("command", sysid=sysid, **step)
                ok = all(st["ok"] for st in steps[:2])      # armed, and in AUTO
                bad = "; ".join(f"{st['command']} {st['result']}" for st in steps if not st["ok"])
                v = self.hub.vehicle(sysid)
                if not ok and v is not None and v.last_text:
                    bad += f" ({v.last_text})"
                self.ground.arm_result(sysid, ok, bad, time.monotonic())
                if ok:
                    self.started.add(sysid)
            elif action == "airborne":
                self.brain.set_takeoff(agent, None)
                self.journal.takeoff(agent, None)
                self.rec.event("ground", sysid=sysid, state="airborne", why="")
                self.uploads.release(sysid)      # a newer mission held during the takeoff goes now
            elif action == "give-up":
                self.brain.on_control(agent, commandable=False, why=text)
                self.journal.control(agent, commandable=False, t=self.brain.t, why=text)
                self.released[sysid] = text
                if self.uploads.drop_pending(sysid):
                    self.rec.event("order-dropped", sysid=sysid, why="not ready")
                self.rec.event("control", sysid=sysid, commandable=False, mode="", armed=False, why=text,
                               feed_t=self.brain.t)
                self.say(f"vehicle {sysid}: given up: {text}; its target goes to another agent")

    def watch_control(self) -> None:
        """Vehicles that left their mission by themselves, or came back to it: the brain
        releases or takes them back; nothing is sent to a released one (:mod:`.control`)."""
        skip = {s for s in range(1, self.n + 1) if s - 1 in self.brain.offline or s in self.reconciler}
        for c in self.control.update(self.hub.vehicles(), time.monotonic(), skip=skip):
            agent = c.sysid - 1
            self.brain.on_control(agent, commandable=c.commandable, why=c.why)
            self.journal.control(agent, commandable=c.commandable, t=self.brain.t, why=c.why)
            self.rec.event("control", sysid=c.sysid, commandable=c.commandable, mode=c.mode, armed=c.armed,
                           why=c.why, feed_t=self.brain.t)
            if c.commandable:
                self.released.pop(c.sysid, None)
                self.say(f"vehicle {c.sysid}: {c.why}; planned again at the next check")
            else:
                self.released[c.sysid] = c.why
                if self.uploads.drop_pending(c.sysid):
                    self.rec.event("order-dropped", sysid=c.sysid, why="left its mission")
                self.say(f"vehicle {c.sysid}: {c.why}; released: its target goes to another agent, "
                         "nothing is sent to it until it is back in its mission")

    def watch_telemetry(self) -> None:
        """Telemetry requests answered, and messages gone stale or back, said and recorded."""
        for sysid, r in self.telemetry_watch.done():
            if isinstance(r, str):
                self.rec.event("telemetry-request", sysid=sysid, ok=False, error=r)
                self.say(f"vehicle {sysid}: telemetry request failed: {r}")
                continue
            self.rec.event("telemetry-request", sysid=sysid, ok=r.ok, results=dict(r.results), streams=list(r.streams),
                           error=r.error)
            odd = {k: v for k, v in r.results.items() if v != "MAV_RESULT_ACCEPTED"}
            if odd or not r.ok:
                self.say(f"vehicle {sysid}: telemetry asked for; "
                         + (", ".join(f"{k} {v}" for k, v in odd.items()) or (r.error or "not answered")))
        now = self.clock()
        for sysid, v in self.hub.vehicles().items():
            if not 1 <= sysid <= self.n:
                continue
            for name, change, age in self.telemetry_watch.check(sysid, now, link_ok=v.link_ok):
                self.rec.event(f"telemetry-{change}", sysid=sysid, message=name, age_s=round(age, 2))
                hz = self.telemetry_watch.rates_hz[name]
                self.say(f"vehicle {sysid}: no {name} for {age:.1f} s (asked for {hz:g} Hz)" if change == "stale"
                         else f"vehicle {sysid}: {name} back")

    @property
    def journal_started(self) -> bool:
        """Whether the journal's start record is written (a resumed run's is)."""
        return self.replay is not None or self.brain.t is not None

    def reconcile(self) -> None:
        """Finished mission checks: the brain learns whether each mission is intact."""
        for check in self.reconciler.done():
            self.rec.event("reconcile", sysid=check.sysid, intact=check.intact, detail=check.detail,
                           items=len(check.onboard), current_seq=check.current_seq)
            self.run.reconciliations.append(check)
            self.say(f"vehicle {check.sysid}: mission {'intact' if check.intact else 'differs'}"
                     f" (current item {check.current_seq}){': ' + check.detail if check.detail else ''}")
            self.link(check.sysid - 1, ok=True, mission_intact=check.intact)
            v = self.hub.vehicle(check.sysid)
            if not check.intact and not (v is not None and v.armed and flies_mission(v.mode)):
                self.started.discard(check.sysid)   # e.g. rebooted: arm, AUTO and start after the next upload
                self.control.forget(check.sysid)
            self.uploads.release(check.sysid)

    def reap(self) -> None:
        """Finished uploads: recorded, failures told to the brain, first ones started."""
        for outcome in self.uploads.reap():
            self.on_upload(outcome)
            self.uploads.release(outcome.sysid)

    def on_upload(self, outcome: UploadOutcome) -> None:
        sysid, info = outcome.sysid, outcome.info
        self.run.uploads.append({"sysid": sysid, **info})
        self.rec.event("upload", sysid=sysid, **info)
        if not outcome.ok:
            self.say(f"upload to vehicle {sysid} failed: {info.get('result')} {info.get('error') or ''}".rstrip())
            if sysid not in self.uploads.pending and sysid - 1 not in self.brain.offline:
                # Nothing newer is waiting: the brain plans this vehicle again at its next check.
                self.brain.on_upload_failed(sysid - 1, str(info.get("result")))
                self.journal.upload_failed(sysid - 1, str(info.get("result")))
            return
        if self.view is not None:
            self.view.on_uploaded(sysid, outcome.order, len(outcome.items))
        if self.ground.on_ground(sysid):
            self.ground.uploaded(sysid)     # armed and started once it is ready (watch_ground)
        elif self.options.start_vehicles and sysid not in self.started:
            self.started.add(sysid)
            for step in start_mission(self.hub, sysid):
                self.rec.event("command", sysid=sysid, **step)

    # -- the end --------------------------------------------------------------------------
    def finish(self) -> None:
        """Let uploads in flight end, tell the vehicles how the run ended, write the
        metrics, the end event and the report."""
        end = self.clock() + DRAIN_S
        while self.uploads.in_flight() and self.clock() < end:
            self.reap()
            time.sleep(0.05)
        self.end_action()
        if self._fence_pool is not None:
            self._fence_pool.shutdown(wait=False, cancel_futures=True)
            self.take_fences()
        self.record_replans()
        self.run.heard = sorted(self.heard_ever)
        self.run.metrics = self.metrics()
        self.rec.event("end", **self.run.metrics)
        self.rec.close()
        self.journal.close()
        scans, estimates = read_history(self.out, self.frame)
        self.run.record = RunRecord(scenario=self.scenario, grid=self.brain.grid, metrics=self.run.metrics,
                                    orders=self.run.orders, scans=scans, estimates=estimates)
        write_live_report(self.run.record, self.out)
        for w in self.run.metrics["warnings"]:
            self.say(f"warning: {w}")
        self.say(f"run ended ({self.run.ended_by}); report: {self.out / 'report.md'}")
        if self.view is not None:
            self.view.publish()     # the last state, then the page is told the server is gone
            self.view.close()

    def end_action(self) -> None:
        """Switch every vehicle heard to the mode the run's end asks for: ``[run]
        on_complete`` after a complete mission, ``--on-exit`` after any other end; nothing
        for ``loiter`` on completion (each circles its target) or ``leave``; ``land`` on
        completion lands each at its launch point (:meth:`land`)."""
        complete = self.run.ended_by == "mission complete"
        choice = self.scenario.run.on_complete if complete else self.options.on_exit
        mode = None if complete and choice in ("loiter", "land") else END_MODES[choice]
        # A vehicle that left its mission (its pilot, a failsafe) is never overridden.
        sysids = sorted(s for s in self.heard_ever if s not in self.released)
        if not sysids or not self.hub.running or (mode is None and not (complete and choice == "land")):
            return
        why = f"[run] on_complete = {choice}" if complete else f"--on-exit {choice}"
        if self.released:
            why += f"; left alone: {', '.join(f'v{s}' for s in sorted(self.released))} (off their mission)"
        if mode is None:
            self.land(sysids, why)
            return
        futures = {s: self.hub.set_mode(s, mode) for s in sysids}
        results = {}
        deadline = self.clock() + END_ACTION_S
        for s, f in futures.items():
            try:
                r = f.result(timeout=max(deadline - self.clock(), 0.0))
                results[s] = "ok" if r.ok else (r.error or r.result)
            except Exception as exc:   # noqa: BLE001 - a timeout or a closed link: reported, not raised
                results[s] = f"no answer ({type(exc).__name__})"
        self.rec.event("end_action", mode=mode, why=why, results={str(s): v for s, v in results.items()})
        done = [f"v{s}" for s, v in results.items() if v == "ok"]
        failed = [f"v{s}: {v}" for s, v in results.items() if v != "ok"]
        self.say(f"end ({why}): {mode} accepted by {', '.join(done) or 'none'}"
                 + (f"; not by {'; '.join(failed)}" if failed else ""))

    def land(self, sysids: list[int], why: str) -> None:
        """``[run] on_complete = "land"``: a landing mission to each vehicle, AUTO and mission
        start (each checked), then each followed until it is heard disarmed on the ground or
        the wait ends (:mod:`.landing`); recorded, said, and kept for ``metrics.json``."""
        watch = LandingWatch(self.frame, self.clock())
        plans, approaches, pc = {}, {}, self.scenario.planner
        for s in sysids:
            agent = self.scenario.mission.agents[s - 1]
            site = (float(agent.x), float(agent.y))     # the landing site: its launch point
            v = self.hub.vehicle(s)
            if v is None or v.lat is None:
                watch.add(s, site, result="failed", detail="no position heard")
                continue
            got, why_not = landing_mission(
                self.frame, self.brain.planner, self.brain.grid, here_xy=self.frame.latlon_to_xy(np.array([v.lat, v.lon])),
                site_xy=site, alt_m=float(self.altitudes[s - 1]), heading_deg=float(np.degrees(agent.heading_rad)),
                bounds=self.scenario.mission.area.bounds_m, home_item=self.first_seq(s) == 1,
                acceptance_m=0.0 if s - 1 in self.wp_radius_known else min(float(pc.acceptance_radius_m), 255.0))
            if got is None:
                watch.add(s, site, result="no approach", detail=why_not)
                continue
            plans[s], approaches[s] = got
            watch.add(s, site)
        results = land_vehicles(self.hub, sorted(plans), plans, first_seq=self.first_seq, verify=self.options.verify,
                                clock=self.clock)
        for s, r in results.items():
            if r != "ok":
                watch.vehicles[s].result, watch.vehicles[s].detail = "failed", r
        said = {str(s): results.get(s) or watch.vehicles[s].detail for s in sysids}
        self.rec.event("end_action", mode="LAND", why=why, results=said,
                       approaches={str(s): {"bearing_deg": round(a.bearing_deg, 1), "final_m": round(a.final_m, 1),
                                            "items": len(plans[s])} for s, a in approaches.items()})
        done = [f"v{s}" for s, r in results.items() if r == "ok"]
        failed = [f"v{s}: {r}" for s, r in said.items() if r != "ok"]
        self.say(f"end ({why}): landing missions flown by {', '.join(done) or 'none'}"
                 + (f"; not by {'; '.join(failed)}" if failed else ""))
        self.watch_landings(watch)

    def watch_landings(self, watch: LandingWatch) -> None:
        """Follow the landings until every vehicle is disarmed on the ground, the wait
        (:data:`.landing.LANDING_WAIT_S`, at most what ``--wall-timeout`` leaves) ends, or the
        run is asked to stop; each touchdown and disarm said and recorded."""
        deadline = self.clock() + min(LANDING_WAIT_S, max(self.wall_left(), 0.0))
        why = "timed out"
        while watch.pending() and self.clock() < deadline:
            if self._stop is not None and self._stop.is_set():
                why = "interrupted"
                break
            for e in self.hub.events():
                self.rec.event("vehicle", event=type(e).__name__, **_fields(e))
            for s, result, text in watch.update(self.hub.vehicles(), self.clock()):
                self.rec.event("landing", sysid=s, result=result, text=text)
                self.say(f"vehicle {s}: {text} ({self.clock() - watch.t0:.1f} s after its landing was sent)")
            time.sleep(0.1)
        watch.finish(why)
        self.landing = watch.summary()
        self.rec.event("landing", result="end", vehicles=self.landing)
        self.say("landing: " + ", ".join(f"v{s} {v['result']}" for s, v in self.landing.items()))

    def metrics(self) -> dict:
        """The run's ``metrics.json`` (``live``)."""
        run, brain, uploads = self.run, self.brain, self.run.uploads
        warnings = []
        if not run.heard:
            warnings.append("no vehicle answered: nothing was flown (the assignment is the plan only)")
        if not self.adapter.accepted:
            warnings.append("no scan was accepted from the feed: the trackers saw nothing")
        return {
            "ended_by": run.ended_by,
            "completed": run.completed,
            "t_complete_s": run.t_complete,
            "feed_time_s": brain.t,
            "wall_s": round(self.clock() - self.wall0, 3),
            "vehicles_heard": run.heard,
            "warnings": warnings,
            **{f"end_{k}": v for k, v in process_health().items()},
            **self.adapter.status(),   # scans_accepted, scans_rejected (and the ASTERIX counters)
            "replans": max(0, len(brain.replans) - 1),
            "uploads": len(uploads),
            "uploads_failed": sum(1 for u in uploads if not u["ok"]),
            "upload_retries": sum(int(u.get("retries") or 0) for u in uploads),
            "upload_s_max": max((u.get("duration_s") or 0.0 for u in uploads), default=0.0),
            **{k: v for k, v in order_churn(run.orders, n_vehicles=self.n, duration_s=brain.t or 0.0).items()
               if k.endswith("_min") or k == "target_switches"},
            "lost_agents": sorted(int(i) for i in brain.lost),
            "offline_agents": sorted(int(i) for i in brain.offline),
            "reconciliations": [{"sysid": c.sysid, "intact": c.intact, "current_seq": c.current_seq}
                                for c in run.reconciliations],
            "fences": {str(s): o.result for s, o in sorted(self.fences.items())},
            "released": {str(s): why for s, why in sorted(self.released.items())},
            "ground_start": self.ground.summary(),
            "assignment": self._assignment(),
            "captured": {str(a + 1): round(t, 2) for a, t in sorted(brain.captured.items())},
            "found_targets": found_targets(brain),
            **({"landing": self.landing} if self.landing is not None else {}),
        }


def found_targets(brain) -> list[dict]:
    """The targets the scenario did not list that ``brain`` confirmed: ``id``,
    ``t_confirmed_s`` (feed time), the estimate ``x``, ``y`` (ENU m) then, and ``assigned``
    (whether any plan gave it an agent)."""
    assigned = {tid for rec in brain.replans for _, tid in rec.assignments}
    return [{"id": int(tid), "t_confirmed_s": round(float(t), 3), "x": round(float(xy[0]), 1),
             "y": round(float(xy[1]), 1), "assigned": int(tid) in assigned}
            for tid, t, xy in brain.found_targets()]


def _fields(e) -> dict:
    return {k: getattr(e, k) for k in getattr(e, "__dataclass_fields__", {})}
