"""``swarm-sim``: the SITL-style simulated swarm on MAVLink plus the sensor feed.

::

    swarm-sim SCENARIO [--speedup K] [--port-base 14550] [--single-port HOST:PORT]
              [--feed HOST:PORT] [--feed-format json|asterix] [--feed-interface ADDR]
              [--out DIR] [--duration S] [--seed N] [--signing-key FILE [--signing-state FILE]]

Exit codes: 0 finished (duration reached or SIGINT/SIGTERM), 2 bad usage or scenario
(one message naming the key), 1 anything else.
"""

from __future__ import annotations

import argparse
import datetime as _dt
import math
import signal
import sys
from pathlib import Path

from planner.schema import ScenarioError

__all__ = ["main"]


class _UsageError(Exception):
    pass


class _Parser(argparse.ArgumentParser):
    def error(self, message):  # argparse would exit(2) itself; keep control of the code
        raise _UsageError(message)


def _host_port(text: str) -> tuple[str, int]:
    host, sep, port = text.rpartition(":")
    if not sep or not host:
        raise argparse.ArgumentTypeError(f"expected HOST:PORT, got {text!r}")
    try:
        p = int(port)
    except ValueError:
        raise argparse.ArgumentTypeError(f"port must be an integer, got {port!r}") from None
    if not 1 <= p <= 65535:
        raise argparse.ArgumentTypeError(f"port out of range: {p}")
    return host, p


def _positive(text: str) -> float:
    try:
        v = float(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"not a number: {text!r}") from None
    if not v > 0:
        raise argparse.ArgumentTypeError(f"must be > 0, got {text}")
    return v


def _version() -> str:
    from importlib.metadata import PackageNotFoundError, version

    try:
        return version("swarm-gcs")
    except PackageNotFoundError:   # run from a source tree that was never installed
        return "unknown"


def build_parser() -> argparse.ArgumentParser:
    p = _Parser(prog="swarm-sim", description="Simulated fixed-wing swarm: MAVLink 2 vehicles and a sensor feed.")
    p.add_argument("--version", action="version", version=f"%(prog)s {_version()}")
    p.add_argument("scenario", help="scenario TOML file")
    p.add_argument("--speedup", type=_positive, default=1.0,
                   help="simulated seconds per wall second (default 1; 'inf' = as fast as possible)")
    p.add_argument("--port-base", type=int, default=14550,
                   help="vehicle i sends to 127.0.0.1:PORT_BASE+10*i (default 14550)")
    p.add_argument("--single-port", type=_host_port, metavar="HOST:PORT",
                   help="all vehicles on one destination, routed by sysid")
    p.add_argument("--feed", type=_host_port, metavar="HOST:PORT",
                   help="send the feed here (a unicast address or a multicast group)")
    p.add_argument("--feed-format", choices=("json", "asterix"), default="json",
                   help="feed v1 JSON (default), or the radar's ASTERIX CAT034 + CAT048 "
                        "(needs [sensor] kind = \"radar\")")
    p.add_argument("--feed-interface", metavar="ADDR",
                   help="IPv4 address of the interface a multicast feed leaves by (e.g. 127.0.0.1)")
    p.add_argument("--asterix-tod", type=float, metavar="S",
                   help="the radar's UTC time of day (s) at simulated time 0 (default: now)")
    p.add_argument("--out", type=Path, metavar="DIR",
                   help="run folder for feed.jsonl, truth.jsonl, safety.json (default runs/<UTC time>-sim)")
    p.add_argument("--duration", type=_positive, metavar="S", help="simulated seconds (default [run].duration_s)")
    p.add_argument("--seed", type=int, metavar="N", help="overrides [run].seed")
    p.add_argument("--no-telemetry", action="store_true", help="no MAVLink at all (feed only)")
    p.add_argument("--signing-key", type=Path, metavar="FILE",
                   help="MAVLink 2 signing key (32 raw bytes or 64 hex digits, mode 0600): vehicles sign "
                        "everything and refuse unsigned or wrongly signed messages")
    p.add_argument("--feed-key", type=Path, metavar="FILE",
                   help="shared feed key (same file format as --signing-key): every scan carries an "
                        "HMAC-SHA256 'mac' member")
    p.add_argument("--signing-state", type=Path, metavar="FILE",
                   help="signing timestamp state (default: FILE.sim-state.json beside the key)")
    return p


def _keys(args) -> tuple:
    """``(signing key, signing state path, feed key)`` from the options (_UsageError)."""
    from .mav.signing import SigningKeyError, load_key

    key = state_path = feed_key = None
    if args.signing_key is not None:
        try:
            key = load_key(args.signing_key)
        except SigningKeyError as exc:
            raise _UsageError(str(exc)) from None
        state_path = args.signing_state or args.signing_key.with_name(args.signing_key.name + ".sim-state.json")
    elif args.signing_state is not None:
        raise _UsageError("--signing-state needs --signing-key")
    if args.feed_key is not None:
        try:
            feed_key = load_key(args.feed_key)
        except SigningKeyError as exc:
            raise _UsageError(f"feed key: {exc}") from None
    return key, state_path, feed_key


def _checked(args):
    """The scenario and the radar's time of day, after every check of the options (_UsageError)."""
    from .scenario import load_sim_scenario

    if args.seed is not None and args.seed < 0:
        raise _UsageError("--seed must be >= 0")
    if not 1 <= args.port_base <= 65535:
        raise _UsageError("--port-base out of range")
    try:
        scenario = load_sim_scenario(args.scenario)
    except ScenarioError as exc:
        raise _UsageError(str(exc)) from None
    if args.feed_format == "asterix" and scenario.sensor.radar is None:
        raise _UsageError('--feed-format asterix needs a radar scenario ([sensor] kind = "radar")')
    now = _dt.datetime.now(_dt.UTC)
    tod = args.asterix_tod if args.asterix_tod is not None else (
        now.hour * 3600 + now.minute * 60 + now.second + now.microsecond * 1e-6)
    if not 0.0 <= tod < 86400.0:
        raise _UsageError("--asterix-tod must be in [0, 86400)")
    n = len(scenario.mission.agents)
    if args.single_port is None and args.port_base + 10 * (n - 1) > 65535:
        raise _UsageError(f"--port-base {args.port_base} leaves no port for vehicle {n - 1}")
    return scenario, tod


def _mode(args, n: int) -> str:
    """How the vehicles are reached, for the start line."""
    if args.no_telemetry:
        return "no MAVLink telemetry"
    if args.single_port:
        return f"single port {args.single_port[0]}:{args.single_port[1]}"
    return f"ports {args.port_base}..{args.port_base + 10 * (n - 1)}"


def _fly(args, runtime, world, scenario, out: Path) -> None:
    """Run the world until its duration or a signal; SIGINT and SIGTERM stop it cleanly."""
    def _on_signal(signum, frame):
        runtime.stop()

    old = {s: signal.signal(s, _on_signal) for s in (signal.SIGINT, signal.SIGTERM)}
    try:
        duration = args.duration if args.duration is not None else scenario.run.duration_s
        n = len(scenario.mission.agents)
        print(f"swarm-sim: {n} vehicles ({_mode(args, n)}), {len(scenario.mission.targets)} targets, "
              f"{scenario.sim.guidance} guidance, speedup {args.speedup:g}, {duration:g} s, run folder {out}",
              flush=True)
        wall = runtime.run(duration)
        runtime.write_summary()
        rate = world.t / wall if wall > 0 else math.inf
        print(f"swarm-sim: stopped at t={world.t:.2f} s after {wall:.1f} s wall ({rate:.1f}x)", flush=True)
    finally:
        for s, h in old.items():
            signal.signal(s, h)


def main(argv: list[str] | None = None) -> int:
    """Run the simulator; see the module docstring for the exit codes."""
    try:
        args = build_parser().parse_args(argv)
        key, state_path, feed_key = _keys(args)
        scenario, tod = _checked(args)
    except _UsageError as exc:
        print(f"swarm-sim: {exc}", file=sys.stderr)
        return 2
    except SystemExit as exc:  # --help, --version
        return int(exc.code or 0)
    from .mav.signing import SigningStateError
    from .runtime import RuntimeOptions, SimRuntime
    from .world import World

    out = args.out or Path("runs") / _dt.datetime.now(_dt.UTC).strftime("%Y%m%dT%H%M%SZ-sim")
    runtime = None
    try:
        world = World(scenario, seed=args.seed)
        opts = RuntimeOptions(speedup=args.speedup, port_base=args.port_base, single_port=args.single_port,
                              feed=args.feed, out_dir=out, telemetry=not args.no_telemetry,
                              signing_key=key, signing_state=state_path, feed_key=feed_key,
                              feed_format=args.feed_format, feed_interface=args.feed_interface, asterix_tod_s=tod)
        try:
            runtime = SimRuntime(world, opts)
        except SigningStateError as exc:
            print(f"swarm-sim: {exc}", file=sys.stderr)
            return 2
        (Path(out) / "scenario.toml").write_bytes(Path(args.scenario).read_bytes())
        _fly(args, runtime, world, scenario, out)
        return 0
    except OSError as exc:
        print(f"swarm-sim: {exc}", file=sys.stderr)
        return 1
    except Exception as exc:  # noqa: BLE001 - last resort, the exit code says "other"
        print(f"swarm-sim: internal error: {type(exc).__name__}: {exc}", file=sys.stderr)
        return 1
    finally:
        if runtime is not None:
            runtime.close()


if __name__ == "__main__":
    sys.exit(main())
