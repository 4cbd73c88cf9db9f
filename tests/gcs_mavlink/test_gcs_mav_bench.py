"""The mission benchmark runs end to end (swarm-sim child process), small: the upload table
and, in the same run, the parameter fetch table."""

from __future__ import annotations

import re

from lab.bench import mission as bench


def test_mission_benchmark_smoke(capsys):
    rc = bench.main(["--vehicles", "3", "--items", "6", "--loss", "0", "0.1"])
    out = capsys.readouterr().out
    assert rc == 0, out
    upload_text, _, param_text = out.partition("parameter fetch")
    assert param_text, out
    uploads = [line for line in upload_text.splitlines() if re.match(r"\s+\d+%", line)]
    params = [line for line in param_text.splitlines() if re.match(r"\s+\d+%", line)]
    assert len(uploads) == 2 and len(params) == 2, out
    for row in uploads:
        fields = row.split()
        assert fields[1] == "3/3"  # every mission verified by download
        assert 0.0 < float(fields[2]) < 60.0
    assert uploads[0].split()[-1] == "yes"  # 0 % loss, 3 vehicles: under the 2 s target
    for row in params:
        fields = row.split()
        assert fields[1] == "3/3" and int(fields[2]) >= 30   # every vehicle's whole list
        assert 0.0 < float(fields[3]) < 60.0
    assert params[0].split()[-1] == "yes"   # 0 % loss: under the 2 s target
