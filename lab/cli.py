"""``swarm-gcs``: the command line, and the composition root of the whole project.

Each command imports only what it needs, when it runs: ``swarm-gcs run`` against real
autopilots loads the ground station (:mod:`gcs`) and never the simulator.
"""

from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path

from planner.assignment import InfeasibleAssignmentError
from planner.schema import ScenarioError

__all__ = ["EXIT_FAIL", "EXIT_INTERRUPTED", "EXIT_LINK", "EXIT_NO_VEHICLE", "EXIT_OK", "EXIT_USAGE", "main"]

EXIT_OK = 0
EXIT_FAIL = 1
EXIT_USAGE = 2
#: ``run``: no vehicle answered during the whole run (nothing was flown).
EXIT_NO_VEHICLE = 3
#: ``run``: a MAVLink link could not be opened (the message names its URL).
EXIT_LINK = 4
#: Ctrl-C (SIGINT), as shells report 128 + 2.
EXIT_INTERRUPTED = 130

#: Default UDP port of the feed; below the vehicles' 14550 + 10 i so the two never meet.
DEFAULT_FEED_PORT = 14500
BUNDLED = Path(__file__).resolve().parents[1] / "scenarios"

EPILOG = """\
exit codes: 0 success; 1 failure (e.g. no feasible plan, mission not complete in a demo);
2 bad usage, scenario or key file (the message names the key); 3 run: no vehicle answered;
4 run: a MAVLink link could not be opened (the message names the URL); 130 interrupted.

numbering: vehicles are named by MAVLink sysid (v1, v2, ...: the scenario's agent i has
sysid i + 1), targets by their id (T0, T1, ...: the scenario's targets in order, then
targets found during the mission). The run status line reads
  t=<feed time>s x<feed s per wall s> v<sysid>:<mode>->T<id> <distance>m[*][ LOST] ...
  | tracks A<agent tracks> T<target tracks> | scans <accepted> (bad <refused>) | uploads <done> (+<in flight>)
where * marks a vehicle over its target, LOST a lost link and v<sysid>:-- a vehicle never heard.
"""


def _version() -> str:
    from importlib.metadata import PackageNotFoundError, version

    try:
        return version("swarm-gcs")
    except PackageNotFoundError:   # a source tree that was never installed
        return "unknown"


def _parser() -> argparse.ArgumentParser:
    p = argparse.ArgumentParser(prog="swarm-gcs", description="Ground station for fixed-wing swarms.",
                                epilog=EPILOG, formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("--version", action="version", version=f"%(prog)s {_version()}")
    sub = p.add_subparsers(dest="command", required=True, metavar="COMMAND")
    for add in (_plan_parser, _offline_parser, _sweep_parser, _track_parser, _run_parser, _demo_parser, _view_parser,
                _bench_parser, _scenario_parser):
        add(sub)
    return p


def _scenario_arg(p: argparse.ArgumentParser, **kw) -> None:
    p.add_argument("scenario", type=Path, help="scenario file (TOML, schema v1; docs/scenario.md)", **kw)


def _plan_parser(sub) -> None:
    plan = sub.add_parser("plan", help="plan preview without flying", epilog=EPILOG,
                          formatter_class=argparse.RawDescriptionHelpFormatter)
    _scenario_arg(plan)
    plan.add_argument("--json", action="store_true", help="print the plan as one JSON object")
    plan.add_argument("--export", type=Path, metavar="DIR",
                      help="write one QGC WPL 110 mission file per vehicle into DIR (agent<sysid>.waypoints)")
    plan.add_argument("--plot", type=Path, metavar="FILE.png", help="save a figure of the plan")


def _offline_parser(sub) -> None:
    off = sub.add_parser("offline", help="lockstep evaluation in one process, no sockets; metrics over seeds")
    _scenario_arg(off)
    off.add_argument("--seeds", type=int, default=1, metavar="N", help="seeds run.seed .. run.seed + N - 1")
    off.add_argument("--seed", type=int, default=None, help="first seed (default: the scenario's [run] seed)")
    off.add_argument("--out", type=Path, metavar="DIR", help="run folder (default runs/<UTC time>)")
    off.add_argument("--truth-planning", action="store_true",
                     help="also plan on true positions and report the price of uncertainty")
    off.add_argument("--no-intercept", action="store_true", help="plan to targets' current positions (the paper)")
    _position_source(off)
    off.add_argument("--duration", type=float, default=None, help="override [run] duration_s")
    _parallel_options(off)


def _sweep_parser(sub) -> None:
    sweep = sub.add_parser("sweep", help="offline runs over the cross product of scenario values, seeds in each; "
                                         "tables, figures and a report (docs/evaluation.md)")
    _scenario_arg(sweep)
    sweep.add_argument("--set", dest="sets", action="append", required=True, metavar="KEY=V1,V2,...",
                       help="a scenario key by its dotted name and the values to try (repeatable; the cells are "
                            "the cross product), e.g. sensor.clutter_rate=5,10,20 planner.replan_period_s=2,5")
    sweep.add_argument("--seeds", type=int, default=10, metavar="N", help="seeds per cell (default 10)")
    sweep.add_argument("--seed", type=int, default=None, help="first seed (default: the scenario's [run] seed)")
    sweep.add_argument("--duration", type=float, default=None, help="override [run] duration_s")
    sweep.add_argument("--out", type=Path, metavar="DIR", help="output folder (default runs/<UTC time>)")
    _parallel_options(sweep)


def _parallel_options(p: argparse.ArgumentParser) -> None:
    """Where the seeds run, and resuming a killed job (docs/evaluation.md)."""
    p.add_argument("--workers", type=int, default=None, metavar="K",
                   help="seeds in K local processes (default: one per core; 1: one after another in this process)")
    p.add_argument("--scheduler", default=None, metavar="ADDRESS",
                   help="seeds on a Dask cluster: its scheduler's address (tcp://HOST:PORT), or local for a "
                        "LocalCluster of 2 processes here (needs the cluster extra: pip install '.[cluster]')")
    p.add_argument("--resume", action="store_true",
                   help="keep the per-seed results already in --out DIR (OUT/seeds/) and run only the others")


def _track_parser(sub) -> None:
    track = sub.add_parser("track", help="run both trackers over a recorded feed")
    track.add_argument("feed", type=Path,
                       help="a recorded feed: feed.jsonl (feed v1 and polar-scan lines), or raw ASTERIX datablocks")
    track.add_argument("--scenario", type=Path, required=True,
                       help="the scenario the feed was recorded in (mission frame, tracker models, radar site)")
    track.add_argument("--feed-format", choices=("auto", "json", "asterix"), default="auto",
                       help="what the recording holds (default auto: JSON lines if any of its lines is a JSON "
                            "object, else raw ASTERIX)")
    track.add_argument("--out", type=Path, metavar="TRACKS.jsonl", help="default: stdout")
    track.add_argument("--journal", type=Path, metavar="brain.jsonl",
                       help="a live run's brain journal: replay the run's brain and reproduce its tracks.jsonl exactly")


def _position_source(p: argparse.ArgumentParser) -> None:
    p.add_argument("--position-source", choices=("both", "tracker", "telemetry"), default="both",
                   help="where the brain takes agent positions from: telemetry, the sensor's agent tracks alone "
                        "(tracker), or telemetry with the tracks as fallback when it is stale (both, default)")


def _run_parser(sub) -> None:
    run = sub.add_parser("run", help="fly the mission with whatever MAVLink vehicles answer (simulated or real)",
                         epilog=EPILOG, formatter_class=argparse.RawDescriptionHelpFormatter)
    _scenario_arg(run)
    run.add_argument("--connect", action="append", metavar="URL",
                     help="MAVLink connection (repeatable), as pymavlink takes them: udpin:HOST:PORT, "
                          "udpout:HOST:PORT, tcp:HOST:PORT, serial:DEVICE[:BAUD]; default "
                          "udpin:127.0.0.1:14550+10i per vehicle")
    run.add_argument("--feed-listen", default=f"127.0.0.1:{DEFAULT_FEED_PORT}", metavar="HOST:PORT",
                     help=f"UDP address of the feed (default 127.0.0.1:{DEFAULT_FEED_PORT}, loopback only)")
    run.add_argument("--feed-format", choices=("json", "asterix"), default="json",
                     help="feed v1 JSON (default), or a radar's ASTERIX CAT034/CAT048 (needs [sensor] kind = "
                          "\"radar\"; docs/asterix.md)")
    run.add_argument("--feed-multicast", metavar="GROUP",
                     help="join this IPv4 multicast group; the HOST of --feed-listen is the interface to join on")
    _asterix_options(run)
    run.add_argument("--feed-replay", type=Path, metavar="FEED.jsonl", help="replay a recorded feed instead")
    run.add_argument("--replay-speedup", type=float, default=1.0, metavar="K",
                     help="feed seconds per wall second of --feed-replay (default 1; inf: as fast as read)")
    run.add_argument("--out", type=Path, metavar="DIR", help="run folder (default runs/<UTC time>)")
    run.add_argument("--duration", type=float, help="stop after this much feed time (s)")
    run.add_argument("--wall-timeout", type=float, help="stop after this much wall time (s), discovery included")
    run.add_argument("--verify", action="store_true", help="verify every mission upload by downloading it")
    run.add_argument("--no-start", action="store_true", help="upload missions but do not arm / AUTO / start")
    run.add_argument("--discover", type=float, default=15.0, help="seconds to wait for the vehicles (default 15)")
    _position_source(run)
    run.add_argument("--keep-going", action="store_true",
                     help="do not stop when the mission is complete; fly on until --duration")
    run.add_argument("--on-exit", choices=("leave", "loiter", "rtl"), default="leave",
                     help="when the run stops before the mission is complete (Ctrl-C, wall timeout, duration, "
                          "error): leave the vehicles in their missions (default), or switch them to LOITER or RTL")
    run.add_argument("--ready-timeout", type=float, default=120.0, metavar="S",
                     help="a vehicle found on the ground (disarmed) must be ready and armed within S wall seconds, "
                          "else it is given up and its target goes to another (default 120)")
    run.add_argument("--no-fence", action="store_true",
                     help="do not give the vehicles the area and obstacles as their geofence (default: uploaded, "
                          "checked and enabled before the first mission)")
    run.add_argument("--resume", action="store_true",
                     help="continue the run recorded in --out DIR (after the ground station was killed): rebuild "
                          "the brain from its journal, download every mission before sending anything")
    run.add_argument("--view", nargs="?", const="127.0.0.1:0", default=None, metavar="HOST:PORT",
                     help="serve the operator's web view (map, vehicles, tracks, commands) there; without a value "
                          "127.0.0.1 and a free port; the URL, with its token, is printed at start")
    _signing_options(run)
    _feed_key_option(run)


def _view_parser(sub) -> None:
    view = sub.add_parser("view", help="the operator's web view over a finished (or killed) run folder: replay",
                          epilog=EPILOG, formatter_class=argparse.RawDescriptionHelpFormatter)
    view.add_argument("run_dir", type=Path, metavar="RUN_DIR", help="a run folder of run, demo or offline")
    view.add_argument("--view", default="127.0.0.1:0", metavar="HOST:PORT",
                      help="where to serve (default 127.0.0.1 and a free port)")
    view.add_argument("--for", dest="serve_s", type=float, default=None, metavar="S",
                      help="stop serving after S seconds (default: until Ctrl-C)")


def _demo_parser(sub) -> None:
    demo = sub.add_parser("demo", help="swarm-sim + swarm-gcs run on loopback, live status, then the report",
                          epilog=EPILOG, formatter_class=argparse.RawDescriptionHelpFormatter)
    demo.add_argument("scenario", type=Path, nargs="?", default=None,
                      help="scenario file (default: the bundled paper-horizontal scenario)")
    demo.add_argument("--speedup", type=float, default=5.0, help="simulated seconds per wall second (default 5)")
    demo.add_argument("--out", type=Path, metavar="DIR",
                      help="run folder (default runs/<UTC time>); the simulator's own folder is DIR/sim")
    demo.add_argument("--duration", type=float, help="feed seconds (default [run] duration_s)")
    demo.add_argument("--verify", action="store_true", help="verify every upload by downloading it back")
    demo.add_argument("--keep-going", action="store_true",
                      help="do not stop when the mission is complete; fly on until --duration")
    demo.add_argument("--feed-format", choices=("json", "asterix"), default=None,
                      help="the simulator's feed (default: asterix for a radar scenario, else json)")
    demo.add_argument("--feed-multicast", metavar="GROUP",
                      help="send the feed to this multicast group on the loopback interface (e.g. 239.255.48.1)")
    demo.add_argument("--view", default="127.0.0.1:0", metavar="HOST:PORT",
                      help="where to serve the operator's web view (default 127.0.0.1 and a free port)")
    demo.add_argument("--no-view", action="store_true", help="do not serve the web view")
    _signing_options(demo)
    _feed_key_option(demo)


BENCHMARKS = ("planner", "tracker", "sim", "mission", "soak", "radar", "safety", "view", "cluster", "intent", "large")


def _bench_parser(sub) -> None:
    bench = sub.add_parser("bench", help="benchmark tables, peers side by side")
    bench.add_argument("which", nargs="?", default="all", choices=("all",) + BENCHMARKS,
                       help="one benchmark, or all (planner, tracker, sim, mission)")
    bench.add_argument("rest", nargs=argparse.REMAINDER,
                       help="options passed to the benchmark (swarm-gcs bench NAME --help)")


def _scenario_parser(sub) -> None:
    scen = sub.add_parser("scenario", help="write a scenario file (large swarms)")
    kinds = scen.add_subparsers(dest="kind", required=True, metavar="KIND")
    large = kinds.add_parser("large", help="N agents launching from the western edge, M targets spread over the "
                             "eastern half, random obstacles, clutter scaled with the area (lab/scenario_large.py)")
    large.add_argument("--agents", type=int, required=True, help="number of agents")
    large.add_argument("--targets", type=int, required=True, help="number of targets")
    large.add_argument("--area", type=float, required=True, metavar="KM", help="side of the square area, km")
    large.add_argument("--seed", type=int, default=1, help="layout and obstacles (default 1); also [run] seed")
    large.add_argument("--cell-m", type=float, help="grid cell, m (default: a multiple of 25 m, at most "
                       "--max-cells cells a side)")
    large.add_argument("--max-cells", type=int, default=400, help="most grid cells a side (default 400)")
    large.add_argument("--density", type=float, default=0.1, help="obstacle density (default 0.1)")
    large.add_argument("--clutter-per-km2", type=float, default=0.15,
                       help="clutter detections per scan and km2 (default 0.15)")
    large.add_argument("--target-speed", type=float, default=4.0, help="largest target speed, m/s (default 4)")
    large.add_argument("--duration", type=float, default=900.0, help="[run] duration_s (default 900)")
    large.add_argument("--out", type=Path, help="write here (default: standard output)")


def _cmd_scenario(args) -> int:
    from gcs.scenario import parse_scenario
    from lab.scenario_large import MAX_SYSID, LargeSwarmSpec, large_swarm_document, large_swarm_toml
    from vehicle_sim.scenario import parse_sim_scenario

    try:
        spec = LargeSwarmSpec(agents=args.agents, targets=args.targets, area_km=args.area, seed=args.seed,
                              cell_m=args.cell_m, max_cells=args.max_cells, obstacle_density=args.density,
                              clutter_per_km2=args.clutter_per_km2, target_speed_mps=args.target_speed,
                              duration_s=args.duration)
    except ValueError as exc:
        _error(f"scenario large: {exc}")
        return EXIT_USAGE
    # Both programs read the file: checked here as each parses it.
    doc = large_swarm_document(spec)
    parse_scenario(doc)
    parse_sim_scenario(doc)
    command = "swarm-gcs scenario large " + " ".join(sys.argv[3:]) if sys.argv[1:3] == ["scenario", "large"] else ""
    text = large_swarm_toml(spec, command=command)
    if args.out is None:
        sys.stdout.write(text)
    else:
        args.out.write_text(text)
        print(f"wrote {args.out}: {spec.agents} agents, {spec.targets} targets, {spec.area_km:g} km, "
              f"{spec.grid_cell_m:g} m cells", file=sys.stderr)
    if spec.agents > MAX_SYSID:
        print(f"note: {spec.agents} agents: live runs address at most {MAX_SYSID} vehicles on one MAVLink network "
              "today; offline runs take any number", file=sys.stderr)
    return EXIT_OK


def _asterix_options(p: argparse.ArgumentParser) -> None:
    p.add_argument("--scan-grouping", choices=("auto", "north-marker", "window"), default="auto",
                   help="ASTERIX plots into scans: by CAT034 north markers, by time windows, or auto (windows until "
                        "the first north marker)")
    p.add_argument("--scan-window", type=float, metavar="S",
                   help="window of --scan-grouping window (default: the radar's rotation_period_s)")
    p.add_argument("--cat048-edition", default=None, metavar="X.Y", help="pinned CAT048 edition (default 1.32)")
    p.add_argument("--cat034-edition", default=None, metavar="X.Y", help="pinned CAT034 edition (default 1.29)")


def _asterix(args):
    """AsterixOptions from the command line (ValueError on a bad value); None for a JSON feed."""
    if args.feed_format != "asterix":
        return None
    from gcs.feeds import AsterixOptions

    d = AsterixOptions()
    return AsterixOptions(grouping=args.scan_grouping, window_s=args.scan_window,
                          cat048_edition=args.cat048_edition or d.cat048_edition,
                          cat034_edition=args.cat034_edition or d.cat034_edition)


def _signing_options(p: argparse.ArgumentParser) -> None:
    p.add_argument("--signing-key", type=Path, metavar="FILE",
                   help="MAVLink 2 signing key (32 raw bytes or 64 hex digits, mode 0600): sign everything sent, "
                        "refuse unsigned or wrongly signed packets")
    p.add_argument("--signing-state", type=Path, metavar="FILE",
                   help="signing timestamp state (default: FILE.gcs-state.json beside the key)")


def _feed_key_option(p: argparse.ArgumentParser) -> None:
    p.add_argument("--feed-key", type=Path, metavar="FILE",
                   help="shared feed key (same file format as --signing-key): refuse scans without a valid "
                        "HMAC-SHA256 'mac' member")


def _feed_key(args) -> bytes | None:
    """The feed key from ``--feed-key``, or None; raises SigningKeyError (exit 2)."""
    from mavsign import load_key

    return None if args.feed_key is None else load_key(args.feed_key)


def _signing(args):
    """``SigningConfig`` from the options, or None; raises SigningKeyError (exit 2)."""
    from gcs.mavlink import SigningConfig, load_key

    if args.signing_key is None:
        if args.signing_state is not None:
            raise ValueError("--signing-state needs --signing-key")
        return None
    state = args.signing_state or args.signing_key.with_name(args.signing_key.name + ".gcs-state.json")
    return SigningConfig(load_key(args.signing_key), state_path=state)


def _error(text: str) -> None:
    print(f"swarm-gcs: {text}", file=sys.stderr)


def _cmd_plan(args) -> int:
    from gcs.plan_preview import export_missions, initial_plan, plot_plan
    from gcs.scenario import load_scenario

    scenario = load_scenario(args.scenario)
    ip = initial_plan(scenario)
    if args.json:
        print(json.dumps(ip.plan.to_json()))
    else:
        print(f"{args.scenario}: {len(scenario.mission.agents)} vehicles, {len(scenario.mission.targets)} targets, "
              f"grid {ip.grid.shape[0]}x{ip.grid.shape[1]} cells of {ip.grid.geometry.cell_m:g} m, "
              f"{int(ip.grid.blocked.sum())} blocked")
        for ap in ip.plan.assignments:
            caution = ap.flyability.caution_summary() if ap.flyability is not None else ""
            fly = "" if ap.flyable is None else (f"; flyable{f', caution: {caution}' if caution else ''}" if ap.flyable
                                                 else f"; NOT flyable: {ap.flyability.summary()}")
            print(f"  v{ap.agent + 1} -> T{ap.target}: {ap.path_m:8.1f} m, {len(ap.waypoints)} waypoints{fly}")
        if ip.plan.unassigned_targets:
            print(f"  unassigned targets: {', '.join(f'T{k}' for k in ip.plan.unassigned_targets)}")
        if ip.plan.idle_agents:
            print(f"  idle vehicles: {', '.join(f'v{a + 1}' for a in ip.plan.idle_agents)}")
    if args.export:
        for path in export_missions(ip, args.export):
            print(f"wrote {path}", file=sys.stderr)
    if args.plot:
        print(f"wrote {plot_plan(ip, args.plot, title=args.scenario.stem)}", file=sys.stderr)
    return EXIT_OK


def _run_dir(out: Path | None) -> Path:
    if out is not None:
        return out
    from datetime import datetime, timezone

    return Path("runs") / datetime.now(timezone.utc).strftime("%Y%m%dT%H%M%SZ")


def _cmd_offline(args) -> int:
    from gcs.brain import BrainConfig

    from .seeds import run_offline_command

    if args.seeds < 1:
        _error("--seeds must be >= 1")
        return EXIT_USAGE
    usage = _parallel_usage(args)
    if usage:
        _error(usage)
        return EXIT_USAGE
    cfg = BrainConfig(intercept=not args.no_intercept, position_source=args.position_source)
    try:
        return run_offline_command(args.scenario, seeds=args.seeds, first_seed=args.seed, brain_config=cfg,
                                   duration_s=args.duration, truth_planning=args.truth_planning,
                                   out=_run_dir(args.out), workers=args.workers, scheduler=args.scheduler,
                                   resume=args.resume)
    except RuntimeError as exc:   # the cluster extra missing, a scheduler not reached
        _error(str(exc))
        return EXIT_USAGE


def _cmd_sweep(args) -> int:
    from .sweep import run_sweep

    if args.seeds < 1:
        _error("--seeds must be >= 1")
        return EXIT_USAGE
    usage = _parallel_usage(args)
    if usage:
        _error(usage)
        return EXIT_USAGE
    try:
        return run_sweep(args.scenario, sets=args.sets, seeds=args.seeds, first_seed=args.seed,
                         duration_s=args.duration, out=_run_dir(args.out), workers=args.workers,
                         scheduler=args.scheduler, resume=args.resume)
    except RuntimeError as exc:   # the cluster extra missing, a scheduler not reached
        _error(str(exc))
        return EXIT_USAGE


def _parallel_usage(args) -> str | None:
    """What is wrong with --workers / --scheduler / --resume, or None."""
    if args.workers is not None and args.workers < 1:
        return "--workers must be >= 1"
    if args.workers is not None and args.scheduler:
        return "--workers and --scheduler exclude each other"
    if args.resume and args.out is None:
        return "--resume needs --out DIR (the folder of the job to continue)"
    return None


def _cmd_track(args) -> int:
    from .track import track_recording

    try:
        data = args.feed.read_bytes()
    except OSError as exc:
        _error(f"cannot read {args.feed}: {exc.strerror or exc}")
        return EXIT_USAGE
    return track_recording(args.scenario, data, feed_name=str(args.feed), feed_format=args.feed_format,
                           journal=args.journal, out=args.out)


def _host_port(text: str) -> tuple[str, int]:
    host, sep, port = text.rpartition(":")
    if not sep or not host or not port.isdigit() or not 1 <= int(port) <= 65535:
        raise ValueError(f"expected HOST:PORT, got {text!r}")
    return host, int(port)


def _open_feed(args, scenario):
    """The feed source of ``run`` (ValueError or OSError with a message for the user)."""
    from gcs.feeds import JsonlReplay, UdpFeed

    if not args.replay_speedup > 0:
        raise ValueError("--replay-speedup must be > 0")
    if args.feed_format == "asterix":
        if scenario.radar is None:
            raise ValueError('--feed-format asterix needs the radar\'s site: [sensor] kind = "radar" in the scenario')
        if args.feed_replay:
            raise ValueError("--feed-replay reads feed.jsonl recordings (polar-scan lines included): "
                             "leave --feed-format at json")
    if args.feed_replay:
        return JsonlReplay(args.feed_replay, speedup=args.replay_speedup)
    return UdpFeed(*_host_port(args.feed_listen), multicast_group=args.feed_multicast)


def _cmd_run(args) -> int:
    from gcs.brain import BrainConfig
    from gcs.live import LiveOptions, record_failed_start, run_live
    from gcs.live.ground_start import GroundStartConfig
    from gcs.mavlink import MavlinkHub
    from gcs.runfolder import JournalError
    from gcs.scenario import load_scenario

    try:
        signing = _signing(args)
        feed_key = _feed_key(args)
    except ValueError as exc:  # SigningKeyError too; never shows the key
        _error(str(exc))
        return EXIT_USAGE
    if args.resume and args.out is None:
        _error("--resume needs --out DIR (the run folder to continue)")
        return EXIT_USAGE
    scenario = load_scenario(args.scenario)
    n = len(scenario.mission.agents)
    urls = args.connect or [f"udpin:127.0.0.1:{14550 + 10 * i}" for i in range(n)]
    out = _run_dir(args.out)
    try:
        from gcs.view.server import parse_address

        view = None if args.view is None else parse_address(args.view)
        opts = LiveOptions(connect=tuple(urls), out=out, duration_s=args.duration, wall_timeout_s=args.wall_timeout,
                           discover_s=args.discover, verify=args.verify, start_vehicles=not args.no_start,
                           brain=BrainConfig(position_source=args.position_source), feed_key=feed_key,
                           resume=args.resume, stop_on_complete=not args.keep_going, feed_format=args.feed_format,
                           asterix=_asterix(args), on_exit=args.on_exit, fence=not args.no_fence,
                           ground=GroundStartConfig(ready_timeout_s=args.ready_timeout), view=view)
    except ValueError as exc:
        _error(str(exc))
        return EXIT_USAGE
    try:
        feed = _open_feed(args, scenario)
    except (ValueError, OSError) as exc:
        _error(f"feed: {exc}")
        return EXIT_USAGE
    try:
        hub = MavlinkHub(urls, tlog_dir=out, signing=signing)
    except ValueError as exc:  # a malformed --connect URL
        feed.close()
        _error(f"--connect: {exc}")
        return EXIT_USAGE
    try:
        try:
            hub.start()
        except OSError as exc:   # refused, unreachable, no such device: the message names the URL
            _error(f"MAVLink link: {exc}")
            if not args.resume:
                record_failed_start(args.scenario, out, ended_by="link error", error=str(exc))
                print(f"swarm-gcs: run folder {out}", file=sys.stderr)
            return EXIT_LINK
        except ValueError as exc:  # SigningStateError
            _error(str(exc))
            return EXIT_USAGE
        try:
            with _first_ctrl_c_stops() as stop:
                run = run_live(scenario, args.scenario, feed, hub, opts, stop=stop)
        except JournalError as exc:
            _error(str(exc))
            return EXIT_USAGE
    finally:
        hub.close()
        feed.close()
    if run.ended_by == "interrupted":
        return EXIT_INTERRUPTED
    return EXIT_OK if run.heard else EXIT_NO_VEHICLE


class _first_ctrl_c_stops:
    """A ``threading.Event`` the first Ctrl-C sets (the run ends cleanly, as interrupted,
    with its run folder written); a second Ctrl-C raises KeyboardInterrupt as usual."""

    def __enter__(self):
        import signal
        import threading

        self.event = threading.Event()

        def on_sigint(signum, frame):
            if self.event.is_set():
                raise KeyboardInterrupt
            self.event.set()

        self._old = signal.signal(signal.SIGINT, on_sigint)
        return self.event

    def __exit__(self, *exc) -> None:
        import signal

        signal.signal(signal.SIGINT, self._old)


def _cmd_demo(args) -> int:
    from .demo import run_demo

    try:
        signing = _signing(args)
        feed_key = _feed_key(args)
    except ValueError as exc:
        _error(str(exc))
        return EXIT_USAGE
    from gcs.view.server import parse_address

    try:
        view = None if args.no_view else parse_address(args.view)
    except ValueError as exc:
        _error(str(exc))
        return EXIT_USAGE
    scenario = args.scenario or BUNDLED / "paper-horizontal.toml"
    return run_demo(scenario, speedup=args.speedup, out=_run_dir(args.out), duration_s=args.duration,
                    verify=args.verify, signing=signing, signing_key_path=args.signing_key,
                    feed_key=feed_key, feed_key_path=args.feed_key, keep_going=args.keep_going,
                    feed_format=args.feed_format, multicast_group=args.feed_multicast, view=view)


def _cmd_view(args) -> int:
    import time

    from gcs.view.replay import RunReplay
    from gcs.view.server import ViewServer, parse_address

    try:
        host, port = parse_address(args.view)
        replay = RunReplay.open(args.run_dir)
    except ValueError as exc:
        _error(str(exc))
        return EXIT_USAGE
    try:
        server = ViewServer(replay, host=host, port=port).start()
    except OSError as exc:
        _error(f"--view {args.view}: {exc}")
        return EXIT_USAGE
    t0, t1 = replay.span
    print(f"view: {server.url}  (replay of {args.run_dir}, feed time {t0:.1f}-{t1:.1f} s; Ctrl-C ends it)", flush=True)
    end = None if args.serve_s is None else time.monotonic() + args.serve_s
    try:
        while end is None or time.monotonic() < end:
            time.sleep(0.2)
    except KeyboardInterrupt:
        pass
    finally:
        server.close()
    return EXIT_OK


def _cmd_bench(args) -> int:
    import importlib

    names = ("planner", "tracker", "sim", "mission") if args.which == "all" else (args.which,)
    rc = EXIT_OK
    for name in names:
        module = importlib.import_module(f"lab.bench.{name}")
        rc = max(rc, module.main(list(args.rest)))
    return rc


def main(argv: list[str] | None = None) -> int:
    args = _parser().parse_args(argv)
    handlers = {"plan": _cmd_plan, "offline": _cmd_offline, "sweep": _cmd_sweep, "track": _cmd_track, "run": _cmd_run,
                "demo": _cmd_demo, "bench": _cmd_bench, "view": _cmd_view, "scenario": _cmd_scenario}
    try:
        return handlers[args.command](args)
    except ScenarioError as exc:
        _error(f"scenario error: {exc}")
        return EXIT_USAGE
    except InfeasibleAssignmentError as exc:
        _error(f"no feasible plan: {exc}")
        return EXIT_FAIL
    except KeyboardInterrupt:
        return EXIT_INTERRUPTED


if __name__ == "__main__":
    sys.exit(main())
