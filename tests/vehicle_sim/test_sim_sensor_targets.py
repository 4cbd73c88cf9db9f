"""Seeded statistics of the sensor, the feed format, and the targets' motion."""

from __future__ import annotations

import json
import math
import socket

import numpy as np
import pytest

from feedwire import MAX_DATAGRAM
from planner.mission import TargetSpec
from vehicle_sim.feed import FeedWriter, encode_sim_scan
from vehicle_sim.scenario import SensorConfig
from vehicle_sim.sensor import Scan, scan
from vehicle_sim.targets import TargetSet

BOUNDS = (0.0, 0.0, 3000.0, 2000.0)


def test_detection_rate_noise_and_clutter_statistics():
    rng = np.random.default_rng(42)
    cfg = SensorConfig(p_detect=0.8, sigma_m=7.0, clutter_rate=12.0)
    objs = np.array([[500.0, 500.0], [1500.0, 1000.0], [2500.0, 1500.0]])
    n_scans = 4000
    hits = 0
    clutter_counts = []
    errs = []
    for k in range(n_scans):
        s = scan(objs, cfg, BOUNDS, rng=rng, seq=k, t=float(k))
        real = s.source >= 0
        hits += int(real.sum())
        clutter_counts.append(int((~real).sum()))
        errs.append(s.detections[real] - objs[s.source[real]])
        c = s.detections[~real]
        assert np.all((c >= [0, 0]) & (c <= [3000, 2000]))
    trials = 3 * n_scans
    p_hat = hits / trials
    # binomial: 5 standard errors
    assert abs(p_hat - 0.8) < 5 * math.sqrt(0.8 * 0.2 / trials)
    cc = np.array(clutter_counts)
    # Poisson mean and variance both 12
    assert abs(cc.mean() - 12.0) < 5 * math.sqrt(12.0 / n_scans)
    assert cc.var() == pytest.approx(12.0, rel=0.1)
    e = np.concatenate(errs)
    assert e.std(axis=0) == pytest.approx([7.0, 7.0], rel=0.05)
    assert np.abs(e.mean(axis=0)).max() < 5 * 7.0 / math.sqrt(len(e))


def test_clutter_is_uniform_over_bounds():
    rng = np.random.default_rng(5)
    cfg = SensorConfig(p_detect=0.0, clutter_rate=50.0)
    pts = np.concatenate([scan(np.zeros((0, 2)), cfg, BOUNDS, rng=rng).detections for _ in range(400)])
    assert pts[:, 0].mean() == pytest.approx(1500.0, rel=0.02)
    assert pts[:, 1].mean() == pytest.approx(1000.0, rel=0.02)
    # uniform variance (b - a)^2 / 12
    assert pts[:, 0].var() == pytest.approx(3000.0 ** 2 / 12, rel=0.05)


def test_scan_is_deterministic_for_a_seed():
    cfg = SensorConfig()
    objs = np.array([[1.0, 2.0], [300.0, 400.0]])
    a = scan(objs, cfg, BOUNDS, rng=np.random.default_rng(9))
    b = scan(objs, cfg, BOUNDS, rng=np.random.default_rng(9))
    np.testing.assert_array_equal(a.detections, b.detections)


def test_feed_v1_datagram_over_udp(tmp_path):
    rx = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    rx.bind(("127.0.0.1", 0))
    rx.settimeout(2.0)
    port = rx.getsockname()[1]
    w = FeedWriter(sensor="central-1", udp=("127.0.0.1", port), jsonl=tmp_path / "feed.jsonl")
    try:
        s = Scan(seq=17, t=17.0, detections=np.array([[512.3, -88.1], [1204.9, 330.0]]), source=np.array([0, -1]))
        w.write(s)
        data, _ = rx.recvfrom(70000)
    finally:
        w.close()
        rx.close()
    obj = json.loads(data)
    assert obj == {"type": "scan", "v": 1, "sensor": "central-1", "seq": 17, "t": 17.0,
                   "frame": "enu", "detections": [[512.3, -88.1], [1204.9, 330.0]]}
    lines = (tmp_path / "feed.jsonl").read_text().splitlines()
    assert [json.loads(x) for x in lines] == [obj]


def test_oversize_scan_is_cut_to_the_limit():
    big = Scan(seq=0, t=0.0, detections=np.full((5000, 2), 123456.789), source=np.full(5000, -1))
    data, kept = encode_sim_scan(big, sensor="s")
    assert len(data) <= MAX_DATAGRAM
    n = len(json.loads(data)["detections"])
    assert kept == n
    assert 2000 < n < 5000


def test_targets_constant_velocity_birth_death_and_reflection():
    specs = [TargetSpec(2800.0, 500.0, vx=-6.0), TargetSpec(100.0, 100.0, t_birth=10.0, t_death=20.0),
             TargetSpec(2990.0, 1000.0, vx=5.0, vy=1.0)]
    ts = TargetSet(specs, BOUNDS, rng=np.random.default_rng(0))
    t = 0.0
    for _ in range(1000):  # 10 s
        ts.step(t, 0.01)
        t += 0.01
    assert ts.xy[0] == pytest.approx([2740.0, 500.0])
    # third: reaches x = 3000 after 2 s, reflected: x = 3000 - 5*8 = 2960
    assert ts.xy[2] == pytest.approx([2960.0, 1010.0])
    assert ts.vel[2] == pytest.approx([-5.0, 1.0])
    assert ts.alive(9.99).tolist() == [True, False, True]
    assert ts.alive(10.0).tolist() == [True, True, True]
    assert ts.alive(20.0).tolist() == [True, False, True]


def test_random_start_and_velocity_are_gaussian_and_seeded():
    specs = [TargetSpec(1500.0, 1000.0, vx=1.0, vy=-2.0, sigma_pos_m=40.0, sigma_vel=3.0)] * 3000
    ts = TargetSet(specs, BOUNDS, rng=np.random.default_rng(11))
    assert ts.xy.mean(axis=0) == pytest.approx([1500.0, 1000.0], abs=5 * 40 / math.sqrt(3000))
    assert ts.xy.std(axis=0) == pytest.approx([40.0, 40.0], rel=0.06)
    assert ts.vel.mean(axis=0) == pytest.approx([1.0, -2.0], abs=5 * 3 / math.sqrt(3000))
    assert ts.vel.std(axis=0) == pytest.approx([3.0, 3.0], rel=0.06)
    again = TargetSet(specs, BOUNDS, rng=np.random.default_rng(11))
    np.testing.assert_array_equal(ts.xy, again.xy)
    # no sigma: exactly the nominal values whatever the generator
    fixed = TargetSet([TargetSpec(5.0, 6.0, vx=1.0)], BOUNDS, rng=np.random.default_rng(99))
    assert fixed.xy.tolist() == [[5.0, 6.0]] and fixed.vel.tolist() == [[1.0, 0.0]]
