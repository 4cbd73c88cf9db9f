"""Simulator -> ground station over loopback UDP in ASTERIX (unicast and multicast): every
scan the simulated radar describes in its JSON record arrives as the same scan of plots."""

import json
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pytest
from radar_scenarios import radar_scenario_text
from scipy.optimize import linear_sum_assignment

from gcs.feeds import AsterixFeedAdapter, UdpFeed
from gcs.feeds.asterix_codec import decode_datagram
from gcs.scenario import load_scenario
from lab.ports import free_udp_port

ROOT = Path(__file__).parents[2]

def _run(tmp_path, *, dest, listen, group=None, interface=None):
    path = tmp_path / "radar.toml"
    path.write_text(radar_scenario_text(agents=((100.0, 300.0),), targets=((1800.0, 400.0, -3.0, 0.0),)))
    sc = load_scenario(path)
    feed = UdpFeed(listen[0], listen[1], multicast_group=group)
    adapter = AsterixFeedAdapter(sc.radar, sc.mission.area.origin)
    out = tmp_path / "sim"
    cmd = [sys.executable, "-m", "vehicle_sim.cli", str(path), "--no-telemetry", "--speedup", "25", "--duration", "15",
           "--feed-format", "asterix", "--feed", f"{dest[0]}:{dest[1]}", "--out", str(out), "--asterix-tod", "86390"]
    if interface:
        cmd += ["--feed-interface", interface]
    child = subprocess.Popen(cmd, cwd=ROOT, stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True)
    scans, grams = [], []
    try:
        deadline = time.monotonic() + 60.0
        quiet_since = None
        while time.monotonic() < deadline:
            got = feed.poll(0.05)
            for g in got:
                grams.append(g)
                scans.extend(adapter.accept(g))
            if child.poll() is not None:
                if got:
                    quiet_since = None
                elif quiet_since is None:
                    quiet_since = time.monotonic()
                elif time.monotonic() - quiet_since > 0.5:
                    break
        scans.extend(adapter.flush())
    finally:
        if child.poll() is None:
            child.kill()
        log = child.communicate(timeout=10)[0]
        feed.close()
    assert child.returncode == 0, log
    return out, scans, grams, adapter


def _check(out, scans, grams, adapter):
    truth = [json.loads(x) for x in (out / "feed.jsonl").read_text().splitlines()]
    assert len(truth) == 16 and len(scans) == len(truth)
    assert not adapter.rejected and adapter.ignored == {}
    for s, ref in zip(scans, truth):
        assert s.scan.seq == ref["seq"]
        # Time of day in 1/128 s, across midnight (86390 + 15 s), back on the simulator's clock.
        assert s.scan.t == pytest.approx(ref["t"], abs=1 / 128)
        want = np.array(ref["detections"]).reshape(-1, 2)
        got = s.scan.detections
        assert got.shape == want.shape
        if len(want):
            d = np.hypot(*(want[:, None, :] - got[None, :, :]).transpose(2, 0, 1))
            r, c = linear_sum_assignment(d)
            # RHO is in 1/256 NM (7.2 m): 3.6 m at most, plus THETA's 0.003 deg at 12 km.
            assert d[r, c].max() < 4.5, d[r, c].max()
        assert s.scan.polar is not None and len(s.scan.polar) == len(want)
    # What went over the wire is what the simulator wrote to its raw file.
    assert b"".join(grams) == (out / "feed.ast").read_bytes()
    assert not decode_datagram((out / "feed.ast").read_bytes()).rejected


def test_asterix_round_trip_over_loopback_unicast(tmp_path):
    port = free_udp_port()
    _check(*_run(tmp_path, dest=("127.0.0.1", port), listen=("127.0.0.1", port)))


def test_asterix_round_trip_over_loopback_multicast(tmp_path):
    # A 239/8 (administratively scoped) group joined on the loopback interface: nothing
    # leaves the machine (TTL 1, loopback interface).
    port = free_udp_port()
    group = "239.255.48.34"
    _check(*_run(tmp_path, dest=(group, port), listen=("127.0.0.1", port), group=group, interface="127.0.0.1"))


def test_udp_feed_refuses_a_non_multicast_group():
    with pytest.raises(ValueError, match="not a multicast group"):
        UdpFeed("127.0.0.1", free_udp_port(), multicast_group="10.1.2.3")
    with pytest.raises(ValueError, match="not an IPv4 address"):
        UdpFeed("127.0.0.1", free_udp_port(), multicast_group="radar.example")
