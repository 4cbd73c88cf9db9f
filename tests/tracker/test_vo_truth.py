"""Vo's benchmark truth is the one his reference code (gen_truth.m) generates.

gen_truth.m: for each target, ``for k = tbirth:min(tdeath, K)``, the state is propagated
(noiseless CV, T = 1 s) and then recorded, so a target is first seen one step from its
birth site and is still present at its death scan. The positions below are worked out by
hand from the start states, not by the code under test.
"""

import numpy as np
import pytest

from tracker.scenarios import VO_TRUTHS, vo_benchmark_truth

# 1-based birth and death scans of gen_truth.m (K = 100; 101 = K + 1 means alive to the end).
TBIRTH = [1, 1, 1, 20, 20, 20, 40, 40, 60, 60, 80, 80]
TDEATH = [70, 101, 70, 101, 101, 101, 101, 101, 101, 101, 101, 101]
K = 100


def test_reference_is_the_default_and_both_truths_are_named():
    assert VO_TRUTHS == ("reference", "recorded-at-birth")
    np.testing.assert_array_equal(vo_benchmark_truth().states, vo_benchmark_truth("reference").states)
    with pytest.raises(ValueError):
        vo_benchmark_truth("gen_truth")


@pytest.mark.parametrize(
    "target, first_scan, first, last_scan, last",
    [
        # Target 1: (0, 0) at (0, -10) m/s, born 1, dies 70: seen at scan 1 one step from its
        # site, and at scan 70 after 70 steps.
        (1, 1, [0.0, 0.0, -10.0, -10.0], 70, [0.0, 0.0, -700.0, -10.0]),
        # Target 2: (400, -600) at (-10, 5) m/s, born 1, alive to the end: 100 steps at scan 100.
        (2, 1, [390.0, -10.0, -595.0, 5.0], 100, [-600.0, -10.0, -100.0, 5.0]),
        # Target 3: (-800, -200) at (20, -5) m/s, born 1, dies 70.
        (3, 1, [-780.0, 20.0, -205.0, -5.0], 70, [600.0, 20.0, -550.0, -5.0]),
        # Target 12: (-200, 800) at (15, -5) m/s, born 80: one step at scan 80, 21 at scan 100.
        (12, 80, [-185.0, 15.0, 795.0, -5.0], 100, [115.0, 15.0, 695.0, -5.0]),
    ],
)
def test_reference_first_and_last_recorded_states(target, first_scan, first, last_scan, last):
    truth = vo_benchmark_truth("reference")
    present = truth.present[:, target - 1]
    scans = np.flatnonzero(present) + 1  # 1-based
    assert (scans[0], scans[-1]) == (first_scan, last_scan)
    assert np.all(np.diff(scans) == 1)
    np.testing.assert_allclose(truth.states[first_scan - 1, target - 1], first)
    np.testing.assert_allclose(truth.states[last_scan - 1, target - 1], last)
    # Scan k is at t = k seconds.
    assert truth.times[first_scan - 1] == float(first_scan)


def test_reference_cardinality():
    truth = vo_benchmark_truth("reference")
    assert truth.states.shape == (K, 12, 4)
    card = truth.cardinality
    assert int(card.sum()) == sum(min(d, K) - b + 1 for b, d in zip(TBIRTH, TDEATH)) == 729
    # 1-based scans: 3 from 1, 6 from 20, 8 from 40, 10 from 60, 8 from 71 (both present at
    # 70), 10 from 80 to 100.
    expected = np.repeat([3, 6, 8, 10, 8, 10], [19, 20, 20, 11, 9, 21])
    np.testing.assert_array_equal(card, expected)


def test_recorded_at_birth_differs_only_as_stated():
    ref = vo_benchmark_truth("reference")
    old = vo_benchmark_truth("recorded-at-birth")
    # Start state recorded at the birth scan itself, and absent from the death scan.
    np.testing.assert_allclose(old.states[0, 1], [400.0, -10.0, -600.0, 5.0])
    assert not old.present[69, 0] and old.present[68, 0] and ref.present[69, 0]
    assert int(old.cardinality.sum()) == 727
    # Wherever both hold a target, the reference is one step (T = 1 s) further along.
    both = ref.present & old.present
    step = old.states.copy()
    step[..., 0] += step[..., 1]
    step[..., 2] += step[..., 3]
    np.testing.assert_allclose(ref.states[both], step[both])
    # The reference's only extra target-scans: targets 1 and 3 at their death scan 70.
    extra = np.zeros((K, 12), dtype=bool)
    extra[69, [0, 2]] = True
    np.testing.assert_array_equal(ref.present & ~old.present, extra)
    assert not np.any(old.present & ~ref.present)


def test_bench_reports_the_truths_side_by_side_with_the_peer(capsys):
    pytest.importorskip("stonesoup")
    from lab.bench import tracker as bench

    assert bench.main(["--vo-only", "--truth", "reference", "--seeds", "1"]) == 0
    out = capsys.readouterr().out
    cases = {line.split()[0] for line in out.splitlines() if line.startswith("vo/")}
    assert cases == {"vo/reference"} and "50-targets" not in out
    lines = out.splitlines()
    head = next(i for i, line in enumerate(lines) if line.startswith("truth "))
    row = lines[head + 1].split()
    assert row[0] == "reference" and row[1] == "1"
    glmb_ospa, _, glmb_card, glmb_ms, phd_ospa, phd_card, phd_ms = (float(v) for v in row[2:9])
    assert 8.0 < glmb_ospa < 14.0 and glmb_card < 0.4 and 8.0 < phd_ospa < 30.0 and phd_card < 2.0
    # The ratio printed is the peer's median time over ours (rounded figures: 10 % slack).
    assert float(row[9].rstrip("x")) == pytest.approx(phd_ms / glmb_ms, rel=0.1)
    assert "issue 17 targets, reference truth, 1 seeds" in out


def test_bench_runs_both_truths_by_default():
    from lab.bench import tracker as bench

    assert tuple(bench.VO_CASES.values()) == VO_TRUTHS
    assert set(bench.VO_CASES) == {"vo/reference", "vo/recorded-at-birth"}
