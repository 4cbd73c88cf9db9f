"""``swarm-gcs bench intent``: the mission initiator's intent in flight (issue: the paper's
future work), each side by side with it off.

* **Priorities** (:mod:`lab.bench.intent_priority`): five targets, two of them three times
  as important, ``[planner] objective = "weighted-time"`` with ``priority_order =
  "parallel"`` (the default) and ``"strict"`` (the agents of the other targets hold short
  of them until the important ones are reached), against ``"time"``; the share of seeds on
  which both important targets were reached before every other target, the share on which
  both were reached at all, completion and the median time to complete. Targets: reached
  first on at least 90 % of seeds, completion at least 95 %.
* **Danger** (:mod:`lab.bench.intent_danger`): ``scenarios/danger-corridor.toml``, a
  ``[[danger]]`` zone across the direct routes, ``danger_weight`` 1 against 0 (the same
  zones measured, not avoided); danger flown per mission, completion and time.
  Target: danger flown at least 5-fold less for missions at most 15 % longer.
* **Unknown targets** (:mod:`lab.bench.intent_unknown`): ``paper-horizontal`` with three
  targets listed and a fourth born at 35 s that the scenario does not give the ground
  station (``[[targets]] known = false``), against the same target listed; the share of
  seeds on which it was found and reached, the times to find and reach it, completion and
  the false targets assigned per mission at the paper's clutter (20 per scan). Targets:
  found and reached on at least 95 % of seeds, false targets assigned at most once per 10
  missions.

All fly the offline runner (the simulated world and the ground station's brain in
lockstep, planning on the trackers' estimates), one process per run.
"""

from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path

from lab.progress import Progress

from .intent_danger import DEFAULT_SCENARIO as DANGER_SCENARIO
from .intent_danger import format_table as danger_table
from .intent_danger import run_intent_danger
from .intent_priority import DEFAULT_IMPORTANT, run_intent_priority
from .intent_priority import format_table as priority_table
from .intent_unknown import format_table as unknown_table
from .intent_unknown import run_intent_unknown
from .safety import parse_seeds

__all__ = ["main"]


def _rates(text: str) -> tuple[float, ...]:
    """``--unknown-clutter``: a comma list of clutter rates per scan, each in (0, 1000] (the
    filters need a positive one)."""
    try:
        rates = tuple(float(r) for r in text.split(","))
    except ValueError:
        raise argparse.ArgumentTypeError(f"not a comma list of numbers: {text!r}") from None
    if not all(0.0 < r <= 1000.0 for r in rates):
        raise argparse.ArgumentTypeError(f"clutter rates must be in (0, 1000], got {text!r}")
    return rates


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(prog="swarm-gcs bench intent", description=__doc__.splitlines()[0])
    p.add_argument("--seeds", default="1-20", metavar="A-B", help="seeds: N, A-B or a comma list (default 1-20)")
    p.add_argument("--quick", action="store_true", help="seeds 1-3 only (a smoke test)")
    p.add_argument("--only", choices=("priority", "danger", "unknown"), help="one part only")
    p.add_argument("--priority-scenario", default="paper-horizontal",
                   help="bundled name or file for the priorities (default paper-horizontal)")
    p.add_argument("--danger-scenario", type=Path, default=DANGER_SCENARIO,
                   help="a scenario with [[danger]] zones (default scenarios/danger-corridor.toml)")
    p.add_argument("--unknown-scenario", default="paper-horizontal",
                   help="bundled name or file for the unknown targets (default paper-horizontal)")
    p.add_argument("--unknown-clutter", type=_rates, default=(20.0,), metavar="R[,R...]",
                   help="sensor clutter rates for the unknown targets, one pair of rows each (default 20, the paper's)")
    p.add_argument("--workers", type=int, default=2, help="runs at once, one process each (default 2)")
    p.add_argument("--duration", type=float, help="override [run] duration_s")
    p.add_argument("--json", type=Path, metavar="PATH", help="also write the results as JSON to PATH")
    args = p.parse_args(argv)
    seeds = (1, 2, 3) if args.quick else parse_seeds(args.seeds)

    def say(text: str) -> None:
        print(text, file=sys.stderr, flush=True)

    out: dict = {}
    if args.only in (None, "priority"):
        out["priority"] = run_intent_priority(scenario=args.priority_scenario, seeds=seeds,
                                              important_sets=DEFAULT_IMPORTANT, workers=args.workers,
                                              duration_s=args.duration, progress=say)
        print(priority_table(out["priority"]))
    if args.only in (None, "danger"):
        if "priority" in out:
            print()
        bar = Progress(2 * len(seeds), unit="run", stream=sys.stderr)

        def danger_line(k: int, n: int, res: dict) -> None:
            if "error" in res:
                line = f"danger {res['mode']} seed {res['seed']}: FAILED ({res['error'].strip().splitlines()[-1]})"
            else:
                done = f"done {res['t_complete_s']:.0f} s" if res["completed"] else "not complete"
                line = f"danger {res['mode']} seed {res['seed']}: danger flown {res['danger_cost_m']:.0f} m, {done}"
            bar.item(line, failed="error" in res)

        out["danger"] = run_intent_danger(scenario=args.danger_scenario, seeds=seeds, workers=args.workers,
                                          duration_s=args.duration, progress=danger_line)
        bar.close()
        print(danger_table(out["danger"]))
    if args.only in (None, "unknown"):
        if out:
            print()
        out["unknown"] = run_intent_unknown(scenario=args.unknown_scenario, seeds=seeds,
                                            clutter_rates=args.unknown_clutter,
                                            workers=args.workers, duration_s=args.duration, progress=say)
        print(unknown_table(out["unknown"]))
    if args.json:
        args.json.write_text(json.dumps(out, indent=1, default=str))
    return 0


if __name__ == "__main__":  # pragma: no cover
    sys.exit(main())
