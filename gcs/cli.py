"""``swarm-gcs``: the ground station's command line.

Exit codes: 0 success, 2 bad usage or bad scenario (the message names the key), 1 any
other failure.
"""

from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path

from planner.assignment import InfeasibleAssignmentError
from planner.schema import ScenarioError

EXIT_OK, EXIT_FAIL, EXIT_USAGE = 0, 1, 2
#: Default UDP port of the feed; below the vehicles' 14550 + 10 i so the two never meet.
DEFAULT_FEED_PORT = 14500
BUNDLED = Path(__file__).resolve().parents[1] / "scenarios"


def _parser() -> argparse.ArgumentParser:
    p = argparse.ArgumentParser(prog="swarm-gcs", description="Ground station for fixed-wing swarms.")
    sub = p.add_subparsers(dest="command", required=True, metavar="COMMAND")

    plan = sub.add_parser("plan", help="plan preview without flying")
    plan.add_argument("scenario", type=Path, help="scenario file (TOML, schema v1)")
    plan.add_argument("--json", action="store_true", help="print the plan as one JSON object")
    plan.add_argument("--export", type=Path, metavar="DIR",
                      help="write one QGC WPL 110 mission file per agent into DIR")
    plan.add_argument("--plot", type=Path, metavar="FILE.png", help="save a figure of the plan")

    off = sub.add_parser("offline", help="lockstep evaluation in one process, no sockets; metrics over seeds")
    off.add_argument("scenario", type=Path)
    off.add_argument("--seeds", type=int, default=1, metavar="N", help="seeds run.seed .. run.seed + N - 1")
    off.add_argument("--seed", type=int, default=None, help="first seed (default: the scenario's [run] seed)")
    off.add_argument("--out", type=Path, metavar="DIR", help="run folder (default runs/<UTC time>)")
    off.add_argument("--truth-planning", action="store_true",
                     help="also plan on true positions and report the price of uncertainty")
    off.add_argument("--no-intercept", action="store_true", help="plan to targets' current positions (the paper)")
    off.add_argument("--position-source", choices=("both", "tracker", "telemetry"), default="both",
                     help="where agent positions come from (default both)")
    off.add_argument("--duration", type=float, default=None, help="override [run] duration_s")

    track = sub.add_parser("track", help="run both trackers over a recorded feed")
    track.add_argument("feed", type=Path,
                       help="a recorded feed: feed.jsonl (feed v1 and polar-scan lines), or raw ASTERIX datablocks")
    track.add_argument("--scenario", type=Path, required=True)
    track.add_argument("--out", type=Path, metavar="TRACKS.jsonl", help="default: stdout")
    track.add_argument("--journal", type=Path, metavar="brain.jsonl",
                       help="a live run's brain journal: replay the run's brain and reproduce its tracks.jsonl exactly")

    run = sub.add_parser("run", help="fly the mission with whatever MAVLink vehicles answer (simulated or real)")
    run.add_argument("scenario", type=Path)
    run.add_argument("--connect", action="append", metavar="URL",
                     help="MAVLink connection (repeatable), as pymavlink takes them: udpin:HOST:PORT, "
                          "udpout:HOST:PORT, tcp:HOST:PORT; default udpin:127.0.0.1:14550+10i per vehicle")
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
    run.add_argument("--wall-timeout", type=float, help="stop after this much wall time (s)")
    run.add_argument("--verify", action="store_true", help="verify every mission upload by downloading it")
    run.add_argument("--no-start", action="store_true", help="upload missions but do not arm / AUTO / start")
    run.add_argument("--discover", type=float, default=15.0, help="seconds to wait for the vehicles (default 15)")
    run.add_argument("--position-source", choices=("both", "tracker", "telemetry"), default="both")
    run.add_argument("--keep-going", action="store_true",
                     help="do not stop when the mission is complete; fly on until --duration")
    run.add_argument("--resume", action="store_true",
                     help="continue the run recorded in --out DIR (after the ground station was killed): rebuild "
                          "the brain from its journal, download every mission before sending anything")
    _signing_options(run)
    _feed_key_option(run)

    demo = sub.add_parser("demo", help="swarm-sim + swarm-gcs run on loopback, live status, then the report")
    demo.add_argument("scenario", type=Path, nargs="?", default=None,
                      help="default: the bundled paper-horizontal scenario")
    demo.add_argument("--speedup", type=float, default=5.0, help="simulated seconds per wall second (default 5)")
    demo.add_argument("--out", type=Path, metavar="DIR")
    demo.add_argument("--duration", type=float, help="feed seconds (default [run] duration_s)")
    demo.add_argument("--verify", action="store_true", help="verify every upload by downloading it back")
    demo.add_argument("--keep-going", action="store_true",
                      help="do not stop when the mission is complete; fly on until --duration")
    demo.add_argument("--feed-format", choices=("json", "asterix"), default=None,
                      help="the simulator's feed (default: asterix for a radar scenario, else json)")
    demo.add_argument("--feed-multicast", metavar="GROUP",
                      help="send the feed to this multicast group on the loopback interface (e.g. 239.255.48.1)")
    _signing_options(demo)
    _feed_key_option(demo)

    bench = sub.add_parser("bench", help="benchmark tables, peers side by side")
    bench.add_argument("which", nargs="?", default="all",
                       choices=("all", "planner", "tracker", "sim", "mission", "soak", "radar"))
    bench.add_argument("rest", nargs=argparse.REMAINDER, help="options passed to the benchmark")
    return p


def _asterix_options(p: argparse.ArgumentParser) -> None:
    p.add_argument("--scan-grouping", choices=("auto", "north-marker", "window"), default="auto",
                   help="ASTERIX plots into scans: by CAT034 north markers, by time windows, or auto (windows until "
                        "the first north marker)")
    p.add_argument("--scan-window", type=float, metavar="S",
                   help="window of --scan-grouping window (default: the radar's rotation_period_s)")
    p.add_argument("--cat048-edition", default=None, metavar="X.Y", help="pinned CAT048 edition (default 1.32)")
    p.add_argument("--cat034-edition", default=None, metavar="X.Y", help="pinned CAT034 edition (default 1.29)")


def _asterix(args):
    """AsterixOptions from the command line (ValueError on a bad value)."""
    from .feeds import AsterixOptions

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
    from .mavlink import load_key

    return None if args.feed_key is None else load_key(args.feed_key)


def _signing(args):
    """``SigningConfig`` from the options, or None; raises SigningKeyError (exit 2)."""
    from .mavlink import SigningConfig, load_key

    if args.signing_key is None:
        if args.signing_state is not None:
            raise ValueError("--signing-state needs --signing-key")
        return None
    state = args.signing_state or args.signing_key.with_name(args.signing_key.name + ".gcs-state.json")
    return SigningConfig(load_key(args.signing_key), state_path=state)


def _cmd_plan(args) -> int:
    from .plan_preview import export_missions, initial_plan, plot_plan
    from .scenario import load_scenario

    scenario = load_scenario(args.scenario)
    ip = initial_plan(scenario)
    if args.json:
        print(json.dumps(ip.plan.to_json()))
    else:
        print(f"{args.scenario}: {len(scenario.mission.agents)} agents, {len(scenario.mission.targets)} targets, "
              f"grid {ip.grid.shape[0]}x{ip.grid.shape[1]} cells of {ip.grid.geometry.cell_m:g} m, "
              f"{int(ip.grid.blocked.sum())} blocked")
        for ap in ip.plan.assignments:
            print(f"  agent {ap.agent} (sysid {ap.agent + 1}) -> target {ap.target}: "
                  f"{ap.path_m:8.1f} m, {len(ap.waypoints)} waypoints")
        if ip.plan.unassigned_targets:
            print(f"  unassigned targets: {list(ip.plan.unassigned_targets)}")
        if ip.plan.idle_agents:
            print(f"  idle agents: {list(ip.plan.idle_agents)}")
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
    from .brain import BrainConfig
    from .offline import run_offline, summarise_runs, write_run_folder
    from .report import write_report
    from .scenario import load_scenario

    scenario = load_scenario(args.scenario)
    if args.seeds < 1:
        print("swarm-gcs: --seeds must be >= 1", file=sys.stderr)
        return EXIT_USAGE
    first = scenario.run.seed if args.seed is None else args.seed
    cfg = BrainConfig(intercept=not args.no_intercept, position_source=args.position_source)
    out = _run_dir(args.out)
    runs, truth_runs = [], []
    shown = None
    for k in range(args.seeds):
        seed = first + k
        r = run_offline(args.scenario, seed=seed, brain_config=cfg, duration_s=args.duration, keep_history=k == 0)
        if k == 0:
            shown = r
        m = {key: v for key, v in r.metrics.items() if key != "ospa_series"}
        runs.append(m)
        line = (f"seed {seed}: {'completed in ' + format(m['t_complete_s'], '.0f') + ' s' if m['completed'] else 'NOT completed'}, "
                f"{m['replans']} replans, target OSPA {m['targets']['ospa_mean_m']:.1f} m, "
                f"brain {m['brain_s_per_scan_median'] * 1e3:.1f} ms/scan, RTF {m['real_time_factor']}")
        if args.truth_planning:
            tr = run_offline(args.scenario, seed=seed, brain_config=cfg, duration_s=args.duration,
                             truth_planning=True, keep_history=False)
            tm = {key: v for key, v in tr.metrics.items() if key != "ospa_series"}
            truth_runs.append(tm)
            line += f"; truth-planned: {format(tm['t_complete_s'], '.0f') + ' s' if tm['completed'] else 'NOT completed'}"
        print(line, flush=True)
    seeds = {"runs": runs, "summary": summarise_runs(runs)}
    if truth_runs:
        seeds["truth_runs"] = truth_runs
        seeds["truth_summary"] = summarise_runs(truth_runs)
        ratios = [a["t_complete_s"] / b["t_complete_s"] for a, b in zip(runs, truth_runs)
                  if a["completed"] and b["completed"] and b["t_complete_s"]]
        seeds["price_of_uncertainty"] = float(sum(ratios) / len(ratios)) if ratios else None
    write_run_folder(shown, out, args.scenario)
    report = write_report(shown, out, seeds_summary=seeds, title=f"Offline run: {args.scenario.stem}")
    s = seeds["summary"]
    print(f"completion {s['completion_rate']:.0%} over {s['n_runs']} seeds; "
          f"median time to complete {s['t_complete_s']['median']} s")
    if truth_runs:
        print(f"truth-planned completion {seeds['truth_summary']['completion_rate']:.0%}; "
              f"price of uncertainty {seeds['price_of_uncertainty']}")
    print(f"report: {report}")
    return EXIT_OK


def _cmd_track(args) -> int:
    import numpy as np

    from .brain.trackers import TrackerPair
    from .feed import FeedValidator
    from .offline import estimates_line
    from .scenario import load_scenario

    scenario = load_scenario(args.scenario)
    try:
        lines = args.feed.read_text(encoding="utf-8", errors="replace").splitlines()
    except OSError as exc:
        print(f"swarm-gcs: cannot read {args.feed}: {exc.strerror or exc}", file=sys.stderr)
        return EXIT_USAGE
    if args.journal is not None:
        return _track_journal(args, scenario, lines)
    from .feeds import make_adapter, recorded_chunks

    # feed.jsonl (feed v1 and polar-scan lines) or a raw ASTERIX recording (e.g. feed.ast).
    kind, chunks = recorded_chunks(args.feed.read_bytes())
    try:
        adapter = make_adapter(scenario, feed_format=kind, validator=FeedValidator(frame=scenario.mission.area.origin))
    except ValueError as exc:
        print(f"swarm-gcs: {args.feed}: {exc}", file=sys.stderr)
        return EXIT_USAGE
    pair = TrackerPair(scenario.tracker_agents, scenario.tracker_targets, bounds=scenario.mission.area.bounds_m,
                       rng=np.random.default_rng(scenario.run.seed))
    out = open(args.out, "w", encoding="utf-8") if args.out else sys.stdout
    try:
        for chunk in chunks + [None]:
            for fs in (adapter.accept(chunk) if chunk is not None else adapter.flush()):
                scan = fs.scan
                agents, targets = pair.step(scan.t, scan.detections, polar=scan.polar)
                out.write(json.dumps(estimates_line(scan.t, agents, targets)) + "\n")
    finally:
        if out is not sys.stdout:
            out.close()
    rejected = ", ".join(f"{k} {v}" for k, v in sorted(adapter.rejected.items())) or "none"
    print(f"{adapter.accepted} scans tracked; rejected: {rejected}", file=sys.stderr)
    return EXIT_OK


def _host_port(text: str) -> tuple[str, int]:
    host, sep, port = text.rpartition(":")
    if not sep or not host or not port.isdigit() or not 1 <= int(port) <= 65535:
        raise ValueError(f"expected HOST:PORT, got {text!r}")
    return host, int(port)


def _track_journal(args, scenario, lines) -> int:
    """``track --journal``: the live run's brain replayed, its tracker output per scan."""
    import numpy as np

    from .feed import FeedValidator
    from .journal import JournalError, read_jsonl, replay_journal
    from .offline import estimates_line

    from .feeds import JsonFeedAdapter

    # feed v1 and polar-scan lines alike, with the order rule of the live run.
    reader = JsonFeedAdapter(FeedValidator(frame=scenario.mission.area.origin))

    def decode(line):
        got = reader.accept(line)
        return got[0].scan if got else None

    try:
        # Bytes, split as the live run wrote them (str.splitlines would also split on U+2028).
        feed_lines = args.feed.read_bytes().splitlines()
        rep = replay_journal(scenario, read_jsonl(args.journal), feed_lines, decode=decode,
                             rng_factory=lambda: np.random.default_rng(scenario.run.seed), keep_estimates=True)
    except (JournalError, OSError) as exc:
        print(f"swarm-gcs: journal: {exc}", file=sys.stderr)
        return EXIT_USAGE
    out = open(args.out, "w", encoding="utf-8") if args.out else sys.stdout
    try:
        for t, agents, targets in rep.estimates:
            out.write(json.dumps(estimates_line(t, agents, targets)) + "\n")
    finally:
        if out is not sys.stdout:
            out.close()
    print(f"{rep.scans} scans replayed from the journal", file=sys.stderr)
    return EXIT_OK


def _cmd_run(args) -> int:
    from .brain import BrainConfig
    from .feed_sources import JsonlReplay, UdpFeed
    from .journal import JournalError
    from .live import LiveOptions, run_live
    from .mavlink import MavlinkHub
    from .scenario import load_scenario

    try:
        signing = _signing(args)
        feed_key = _feed_key(args)
    except ValueError as exc:  # SigningKeyError too; never shows the key
        print(f"swarm-gcs: {exc}", file=sys.stderr)
        return EXIT_USAGE
    if args.resume and args.out is None:
        print("swarm-gcs: --resume needs --out DIR (the run folder to continue)", file=sys.stderr)
        return EXIT_USAGE
    scenario = load_scenario(args.scenario)
    n = len(scenario.mission.agents)
    urls = args.connect or [f"udpin:127.0.0.1:{14550 + 10 * i}" for i in range(n)]
    try:
        if not args.replay_speedup > 0:
            raise ValueError("--replay-speedup must be > 0")
        asterix = _asterix(args)
        if args.feed_format == "asterix":
            if scenario.radar is None:
                raise ValueError('--feed-format asterix needs the radar\'s site: [sensor] kind = "radar" in the scenario')
            if args.feed_replay:
                raise ValueError("--feed-replay reads feed.jsonl recordings (polar-scan lines included): "
                                 "leave --feed-format at json")
        feed = (JsonlReplay(args.feed_replay, speedup=args.replay_speedup) if args.feed_replay
                else UdpFeed(*_host_port(args.feed_listen), multicast_group=args.feed_multicast))
    except (ValueError, OSError) as exc:
        print(f"swarm-gcs: feed: {exc}", file=sys.stderr)
        return EXIT_USAGE
    out = _run_dir(args.out)
    opts = LiveOptions(connect=tuple(urls), out=out, duration_s=args.duration, wall_timeout_s=args.wall_timeout,
                       discover_s=args.discover, verify=args.verify, start_vehicles=not args.no_start,
                       brain=BrainConfig(position_source=args.position_source), feed_key=feed_key,
                       resume=args.resume, stop_on_complete=not args.keep_going, feed_format=args.feed_format,
                       asterix=asterix)
    try:
        hub = MavlinkHub(urls, tlog_dir=out, signing=signing)
    except ValueError as exc:  # a malformed --connect URL
        feed.close()
        print(f"swarm-gcs: --connect: {exc}", file=sys.stderr)
        return EXIT_USAGE
    except OSError as exc:
        feed.close()
        print(f"swarm-gcs: cannot open MAVLink links: {exc}", file=sys.stderr)
        return EXIT_FAIL
    try:
        try:
            hub.start()
        except ValueError as exc:  # SigningStateError
            print(f"swarm-gcs: {exc}", file=sys.stderr)
            return EXIT_USAGE
        try:
            run = run_live(scenario, args.scenario, feed, hub, opts)
        except JournalError as exc:
            print(f"swarm-gcs: {exc}", file=sys.stderr)
            return EXIT_USAGE
    finally:
        hub.close()
        feed.close()
    return EXIT_OK if run.ended_by != "interrupted" else 130


def _cmd_demo(args) -> int:
    from .demo import run_demo

    try:
        signing = _signing(args)
        feed_key = _feed_key(args)
    except ValueError as exc:
        print(f"swarm-gcs: {exc}", file=sys.stderr)
        return EXIT_USAGE
    scenario = args.scenario or BUNDLED / "paper-horizontal.toml"
    return run_demo(scenario, speedup=args.speedup, out=_run_dir(args.out), duration_s=args.duration,
                    verify=args.verify, signing=signing, signing_key_path=args.signing_key,
                    feed_key=feed_key, feed_key_path=args.feed_key, keep_going=args.keep_going,
                    feed_format=args.feed_format, multicast_group=args.feed_multicast)


def _cmd_bench(args) -> int:
    import importlib

    names = ("planner", "tracker", "sim", "mission") if args.which == "all" else (args.which,)
    rc = EXIT_OK
    for name in names:
        module = importlib.import_module(f"gcs.bench.{name}")
        rc = max(rc, module.main(list(args.rest)))
    return rc


def main(argv: list[str] | None = None) -> int:
    args = _parser().parse_args(argv)
    handlers = {"plan": _cmd_plan, "offline": _cmd_offline, "track": _cmd_track, "run": _cmd_run,
                "demo": _cmd_demo, "bench": _cmd_bench}
    try:
        return handlers[args.command](args)
    except ScenarioError as exc:
        print(f"swarm-gcs: scenario error: {exc}", file=sys.stderr)
        return EXIT_USAGE
    except InfeasibleAssignmentError as exc:
        print(f"swarm-gcs: no feasible plan: {exc}", file=sys.stderr)
        return EXIT_FAIL
    except KeyboardInterrupt:
        return 130


if __name__ == "__main__":
    sys.exit(main())
