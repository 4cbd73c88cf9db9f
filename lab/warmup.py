"""``python -m lab.warmup``: compile every numba kernel ahead of the first run.

``make install`` and ``make test`` run it. The grid searches (:mod:`planner.warmup`) and
the tracker's sampler (:mod:`tracker.warmup`) are compiled once and cached on disk, so the
first plan and the first scan of a newcomer's first run load machine code instead of
compiling for seconds while the aircraft fly (each package warms its own kernels; the lab
composes them, as neither may import the other).
"""

from __future__ import annotations

import sys

from planner import warmup as planner_warmup
from tracker import warmup as tracker_warmup

__all__ = ["main"]


def main() -> int:
    s_plan = planner_warmup.warm_up()
    s_track = tracker_warmup.warm_up()
    n = sum(planner_warmup.compiled_kernels().values()) + sum(tracker_warmup.compiled_kernels().values())
    print(f"kernels ready: planner {s_plan:.1f} s, tracker {s_track:.1f} s ({n} signatures)", file=sys.stderr)
    return 0


if __name__ == "__main__":
    sys.exit(main())
