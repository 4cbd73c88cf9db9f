"""The live ground station on a radar's ASTERIX stream: ``swarm-gcs demo`` with a radar
scenario over multicast on loopback, the run folder, and its replay by ``swarm-gcs track``."""

import json
import os
import subprocess
import sys
from pathlib import Path

import pytest
from cli_each import cli_each
from radar_scenarios import radar_scenario_text

ROOT = Path(__file__).parents[2]
#: Long loopback runs (real processes and sockets): `pytest -m "not slow"` leaves them out.
pytestmark = pytest.mark.slow
ENV = dict(os.environ, MAVLINK20="1")


def _cli(*args, timeout=240):
    return subprocess.run([sys.executable, "-m", "lab.cli", *map(str, args)], capture_output=True, text=True,
                          timeout=timeout, cwd=ROOT, env=ENV)


def test_demo_on_a_radar_over_multicast_completes_and_replays_exactly(tmp_path):
    path = tmp_path / "radar.toml"
    path.write_text(radar_scenario_text(agents=((100.0, 300.0), (100.0, 900.0)),
                                        targets=((1800.0, 400.0, -3.0, 0.0), (1750.0, 850.0, 0.0, -2.0)),
                                        duration=300.0))
    out = tmp_path / "run"
    # Speedup 10, not 20: at 20 the ground station fell behind the radar feed on this 2-core
    # machine (status line x13-x17) and the mission did not complete in its 300 s, with the
    # previous release's code as well; at 10 it completes with the figures below.
    proc = _cli("demo", path, "--speedup", "10", "--out", out, "--feed-multicast", "239.255.48.35")
    assert proc.returncode == 0, proc.stdout[-2000:] + proc.stderr[-2000:]
    assert "asterix feed on 239.255.48.35" in proc.stdout and "mission complete" in proc.stdout
    # The status line counts what docs/asterix.md promises: datagrams, plots, north markers.
    status = [x for x in proc.stdout.splitlines() if x.startswith("t=")]
    assert status and all(" dg " in x and " plots " in x and " nm " in x for x in status)
    m = json.loads((out / "metrics.json").read_text())["live"]
    assert m["completed"] and m["scans_rejected"] == {}
    ast = m["asterix"]
    assert ast["grouping"] == "north-marker" and ast["north_markers"] == m["scans_accepted"] > 30
    assert ast["ignored"] == {} and ast["rotation_period_s"] == 1.0
    # Every accepted scan is recorded as a polar-scan line of the radar, in order.
    lines = [json.loads(x) for x in (out / "feed.jsonl").read_text().splitlines()]
    assert len(lines) == m["scans_accepted"]
    assert {x["type"] for x in lines} == {"polar-scan"} and {x["sensor"] for x in lines} == {"asterix:12/34"}
    assert [x["seq"] for x in lines] == list(range(len(lines)))
    assert sum(len(x["plots"]) for x in lines) == ast["plots"]
    for name in ("report.md", "estimates.png", "plans.png"):
        assert (out / name).stat().st_size > 0, name
    # The recorded feed and the brain's journal give back the live run's tracks byte for byte.
    rep = _cli("track", out / "feed.jsonl", "--scenario", path, "--journal", out / "brain.jsonl",
               "--out", tmp_path / "tracks.jsonl")
    assert rep.returncode == 0, rep.stderr
    assert (tmp_path / "tracks.jsonl").read_bytes() == (out / "tracks.jsonl").read_bytes()
    # The simulator's raw recording tracks too: every scan it sent, the live run's among them.
    raw = _cli("track", out / "sim" / "feed.ast", "--scenario", path, "--out", tmp_path / "raw.jsonl")
    assert raw.returncode == 0, raw.stderr
    n_raw = len((tmp_path / "raw.jsonl").read_text().splitlines())
    assert n_raw >= m["scans_accepted"] and "rejected: none" in raw.stderr


def test_run_refuses_asterix_options_it_cannot_honour(tmp_path):
    plain = ROOT / "scenarios" / "paper-horizontal.toml"
    radar = ROOT / "scenarios" / "radar-horizontal.toml"
    (rc1, err1), (rc2, err2), (rc3, err3), (rc4, err4) = cli_each(
        ("run", plain, "--feed-format", "asterix", "--out", tmp_path / "a"),
        ("run", radar, "--feed-format", "asterix", "--cat048-edition", "1.15", "--out", tmp_path / "b"),
        ("run", radar, "--feed-format", "asterix", "--feed-multicast", "10.0.0.1", "--out", tmp_path / "c"),
        ("track", radar, "--scenario", plain), env=ENV)
    assert rc1 == 2 and 'kind = "radar"' in err1
    assert rc2 == 2 and "edition '1.15' is not supported" in err2
    assert rc3 == 2 and "not a multicast group" in err3
    assert rc4 == 2 and "no [sensor]" in err4
