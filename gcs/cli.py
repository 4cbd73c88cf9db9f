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


def _parser() -> argparse.ArgumentParser:
    p = argparse.ArgumentParser(prog="swarm-gcs", description="Ground station for fixed-wing swarms.")
    sub = p.add_subparsers(dest="command", required=True, metavar="COMMAND")

    plan = sub.add_parser("plan", help="plan preview without flying")
    plan.add_argument("scenario", type=Path, help="scenario file (TOML, schema v1)")
    plan.add_argument("--json", action="store_true", help="print the plan as one JSON object")
    plan.add_argument("--export", type=Path, metavar="DIR",
                      help="write one QGC WPL 110 mission file per agent into DIR")
    plan.add_argument("--plot", type=Path, metavar="FILE.png", help="save a figure of the plan")

    bench = sub.add_parser("bench", help="benchmark tables, peers side by side")
    bench.add_argument("which", nargs="?", default="all", choices=("all", "planner", "tracker", "sim"))
    bench.add_argument("rest", nargs=argparse.REMAINDER, help="options passed to the benchmark")
    return p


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


def _cmd_bench(args) -> int:
    import importlib

    names = ("planner", "tracker", "sim") if args.which == "all" else (args.which,)
    rc = EXIT_OK
    for name in names:
        module = importlib.import_module(f"gcs.bench.{name}")
        rc = max(rc, module.main(list(args.rest)))
    return rc


def main(argv: list[str] | None = None) -> int:
    args = _parser().parse_args(argv)
    handlers = {"plan": _cmd_plan, "bench": _cmd_bench}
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
