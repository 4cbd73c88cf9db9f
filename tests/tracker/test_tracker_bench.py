"""The tracker benchmark command runs and prints a table with measured rows."""

import re

from lab.bench import tracker as bench


def test_bench_quick_without_peer_prints_table(capsys):
    assert bench.main(["--quick", "--no-peer", "--seeds", "1"]) == 0
    out = capsys.readouterr().out
    rows = [line for line in out.splitlines() if line.startswith(("vo-benchmark", "50-targets"))]
    assert len(rows) == 4  # two cases x (configured births, adaptive birth)
    for line in rows:
        med, mx, ospa_m, card = (float(v) for v in line.split()[-4:])
        assert 0 < med <= mx
        assert 0 <= ospa_m <= 100.0 and 0 <= card
    vo = [line for line in rows if line.startswith("vo-benchmark") and "GLMB (ours)" in line][0]
    # The standard benchmark is tracked well even on one short run.
    assert float(vo.split()[-2]) < 14.0
    assert re.search(r"OSPA: c = 100 m, p = 1", out)
