"""``swarm-gcs bench intent``: the mission initiator's intent in flight (issue: the paper's
future work), each side by side with it off.

* **Priorities** (:mod:`lab.bench.intent_priority`): five targets, two of them three times
  as important, ``[planner] objective = "weighted-time"`` against ``"time"``; the share of
  seeds on which both important targets were reached before every other target, the share
  on which both were reached at all, completion and the median time to complete.
  Targets: reached first on at least 90 % of seeds, completion at least 95 %.
* **Danger** (:mod:`lab.bench.intent_danger`): ``scenarios/danger-corridor.toml``, a
  ``[[danger]]`` zone across the direct routes, ``danger_weight`` 1 against 0 (the same
  zones measured, not avoided); danger flown per mission, completion and time.
  Target: danger flown at least 5-fold less for missions at most 15 % longer.

Both fly the offline runner (the simulated world and the ground station's brain in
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
from .safety import parse_seeds

__all__ = ["main"]


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(prog="swarm-gcs bench intent", description=__doc__.splitlines()[0])
    p.add_argument("--seeds", default="1-20", metavar="A-B", help="seeds: N, A-B or a comma list (default 1-20)")
    p.add_argument("--quick", action="store_true", help="seeds 1-3 only (a smoke test)")
    p.add_argument("--only", choices=("priority", "danger"), help="one half only")
    p.add_argument("--priority-scenario", default="paper-horizontal",
                   help="bundled name or file for the priorities (default paper-horizontal)")
    p.add_argument("--danger-scenario", type=Path, default=DANGER_SCENARIO,
                   help="a scenario with [[danger]] zones (default scenarios/danger-corridor.toml)")
    p.add_argument("--workers", type=int, default=2, help="runs at once, one process each (default 2)")
    p.add_argument("--duration", type=float, help="override [run] duration_s")
    p.add_argument("--json", type=Path, metavar="PATH", help="also write both results as JSON to PATH")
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
    if args.json:
        args.json.write_text(json.dumps(out, indent=1, default=str))
    return 0


if __name__ == "__main__":  # pragma: no cover
    sys.exit(main())
