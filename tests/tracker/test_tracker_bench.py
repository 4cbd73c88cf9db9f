"""The tracker benchmark command runs and prints a table with measured rows."""

import re

from lab.bench import tracker as bench

# Upper bounds of each row's mean OSPA (m) and mean |cardinality error| for one seed of the
# quick run. Measured per seed with --quick (seeds 0-9 of the Vo cases, 0-5 of 50-targets):
#   vo/reference, ours:      OSPA 10.7-12.3 (mean 11.6, sd 0.5), |card err| 0.09-0.22
#   vo/reference, adaptive:  OSPA 10.9-12.1 (mean 11.7, sd 0.4), |card err| 0.11-0.20
#   vo/recorded-at-birth, ours:      OSPA 10.2-11.7 (mean 10.9, sd 0.4), |card err| 0.07-0.18
#   vo/recorded-at-birth, adaptive:  OSPA 10.3-11.9 (mean 11.2, sd 0.5), |card err| 0.09-0.20
#   50-targets, ours:        OSPA 10.5-13.8, |card err| 0.33-2.1 (a clutter-sustained false
#                            track or a lost one lasts tens of scans of the 30 scored; seed 0
#                            is the worst)
#   50-targets, adaptive:    OSPA 10.3-11.4, |card err| 0.30-0.80
# The bounds sit about 2-3 m and a few spreads above the worst seed: the run is seeded, so
# they leave room for changes of the filter's random stream, not for a filter that tracks worse.
BOUNDS = {
    # Vo's reference truth (gen_truth.m) is harder than the earlier one: every target is
    # first seen one step from its birth site (tests/tracker/test_vo_truth.py, docs/tracker.md).
    ("vo/reference", "GLMB (ours)"): (14.0, 0.4),
    ("vo/reference", "GLMB + adaptive birth"): (14.0, 0.4),
    ("vo/recorded-at-birth", "GLMB (ours)"): (13.0, 0.35),
    ("vo/recorded-at-birth", "GLMB + adaptive birth"): (13.5, 0.4),
    ("50-targets", "GLMB (ours)"): (16.0, 3.0),
    ("50-targets", "GLMB + adaptive birth"): (13.5, 1.2),
}


def test_bench_quick_without_peer_prints_table(capsys):
    assert bench.main(["--quick", "--no-peer", "--seeds", "1"]) == 0
    out = capsys.readouterr().out
    rows = [line for line in out.splitlines() if line.startswith(("vo/", "50-targets"))]
    assert len(rows) == 6  # three cases (two Vo truths, 50 targets) x (configured births, adaptive birth)
    seen = set()
    for line in rows:
        case = line.split()[0]
        name = next(n for c, n in BOUNDS if c == case and n in line)
        seen.add((case, name))
        med, mx, ospa_m, card = (float(v) for v in line.split()[-4:])
        # Seconds per scan: measured medians 0.014-0.09 and maxima up to 0.27 on this shared
        # 2-core machine; ten times that is a slowdown, not load.
        assert med < 0.5 and mx < 5.0, line
        # The floor is the Kalman filter's own error (about 9 m per track here, docs/tracker.md):
        # a mean OSPA below 8 m means the scoring is broken, not that tracking improved.
        ospa_max, card_max = BOUNDS[(case, name)]
        assert 8.0 < ospa_m < ospa_max, line
        assert card < card_max, line
    assert seen == set(BOUNDS)
    assert re.search(r"OSPA: c = 100 m, p = 1", out)
