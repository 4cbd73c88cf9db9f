"""``swarm-gcs bench large``: the command runs both filters on the same scans and prints
their rows and the ratio (a short run; the figures are the partitioned filter's tests and
the benchmark's own full run)."""

import re

import numpy as np
import pytest

from lab.bench import large
from lab.cli import main


def test_bench_large_prints_both_filters_side_by_side(capsys):
    assert main(["bench", "large", "--sizes", "15", "--scans", "45"]) == 0
    out = capsys.readouterr().out
    rows = {m.group(1): m for m in re.finditer(r"^\s+15\s+\d+\s+(joint|partitioned)\s+([\d.]+)\s+([\d.]+)\s+([\d.]+)"
                                               r"\s+([\d.]+)(.*)$", out, re.MULTILINE)}
    assert set(rows) == {"joint", "partitioned"}
    for m in rows.values():
        assert float(m.group(4)) < 30.0                  # OSPA of 15 well-separated targets, m
    assert re.search(r"\d+\.\d\dx\s*$", rows["partitioned"].group(6))


def test_the_case_keeps_the_target_density_and_scales_the_clutter():
    truth, cfg, scans, bounds = large.case(200, 3, clutter_per_target=0.3, n_scans=45)
    assert bounds == pytest.approx((-2000.0, -2000.0, 2000.0, 2000.0))   # 200 on 4 x 4 km as 50 on 2 x 2
    assert cfg.clutter_rate == pytest.approx(60.0) and cfg.adaptive_birth
    assert truth.cardinality[-1] == 200 and len(scans) == 45
    # About P_D * 200 + 60 detections per scan once all are present.
    assert np.mean([len(z) for z in scans[40:]]) == pytest.approx(0.98 * 200 + 60, rel=0.1)


def test_bench_large_refuses_bad_options(capsys):
    with pytest.raises(SystemExit) as exc:
        main(["bench", "large", "--scans", "10"])
    assert exc.value.code == 2
    assert "--scans >= 45" in capsys.readouterr().err
