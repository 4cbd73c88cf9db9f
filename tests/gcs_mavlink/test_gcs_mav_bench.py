"""The mission benchmark runs end to end (swarm-sim child process), small."""

from __future__ import annotations

import re

from lab.bench import mission as bench


def test_mission_benchmark_smoke(capsys):
    rc = bench.main(["--vehicles", "3", "--items", "6", "--loss", "0", "0.1"])
    out = capsys.readouterr().out
    assert rc == 0, out
    rows = [line for line in out.splitlines() if re.match(r"\s+\d+%", line)]
    assert len(rows) == 2, out
    for row in rows:
        fields = row.split()
        assert fields[1] == "3/3"  # every mission verified by download
        assert 0.0 < float(fields[2]) < 60.0
    assert rows[0].split()[-1] == "yes"  # 0 % loss, 3 vehicles: under the 2 s target
