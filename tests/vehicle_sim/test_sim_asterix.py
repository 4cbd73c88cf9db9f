"""The simulated radar: [sensor] kind = "radar", polar noise and clutter, the ASTERIX feed."""

import json
import math
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from gcs.feeds.asterix_codec import Plot, ServiceMessage, decode_datagram
from planner.radar import RadarGeometry
from planner.schema import ScenarioError
from vehicle_sim.scenario import load_sim_scenario
from vehicle_sim.sensor import radar_scan
from vehicle_sim.world import World

ROOT = Path(__file__).parents[2]

RADAR = """
[sensor]
kind = "radar"
position = { lat = 33.141851, lon = -87.608306, alt = 35.0 }
rotation_period_s = 2.0
sigma_range_m = 12.0
sigma_azimuth_deg = 0.2
sectors = 4
p_detect = 1.0
clutter_rate = 0.0
"""


def test_radar_keys_and_their_errors(write_scenario):
    sc = load_sim_scenario(write_scenario(RADAR))
    assert sc.sensor.kind == "radar" and sc.sensor.rate_hz == pytest.approx(0.5)
    assert sc.sensor.radar.sigma_range_m == 12.0 and sc.sensor.radar.sectors == 4
    with pytest.raises(ScenarioError, match=r"^sensor.rate_hz: a radar sensor takes rotation_period_s instead"):
        load_sim_scenario(write_scenario(RADAR + "rate_hz = 1.0\n"))
    with pytest.raises(ScenarioError, match=r"^sensor.sigma_m: a radar sensor takes sigma_range_m"):
        load_sim_scenario(write_scenario(RADAR + "sigma_m = 1.0\n"))
    with pytest.raises(ScenarioError, match=r"^sensor.sigma_azimuth: unknown key"):
        load_sim_scenario(write_scenario(RADAR + "sigma_azimuth = 1.0\n"))
    with pytest.raises(ScenarioError, match=r"^sensor.kind: must be one of"):
        load_sim_scenario(write_scenario('[sensor]\nkind = "sonar"\n'))
    with pytest.raises(ScenarioError, match=r"^sensor.position: is required"):
        load_sim_scenario(write_scenario('[sensor]\nkind = "radar"\n'))


def test_the_ground_station_reads_the_same_radar(write_scenario):
    from gcs.scenario import load_scenario

    path = write_scenario(RADAR)
    assert load_scenario(path).radar == load_sim_scenario(path).sensor.radar
    assert load_scenario(ROOT / "scenarios" / "paper-horizontal.toml").radar is None
    with pytest.raises(ScenarioError, match=r"^sensor.sic: must be <= 255"):
        load_scenario(write_scenario(RADAR + "sic = 300\n"))


def test_radar_noise_is_polar_with_the_configured_spread(write_scenario):
    sc = load_sim_scenario(write_scenario(RADAR))
    geo = RadarGeometry(sc.sensor.radar, sc.mission.area.origin)
    xyz = np.array([[1500.0, 1000.0, 0.0], [200.0, 1800.0, 120.0]])
    rho0, th0 = geo.to_plots(xyz)
    rng = np.random.default_rng(5)
    res = []
    for k in range(1000):
        s = radar_scan(xyz, sc.sensor, sc.mission.area.bounds_m, geo, rng=rng, seq=k, t=float(k))
        order = np.argsort(s.source)
        res.append(s.plots[order] - np.column_stack([rho0, th0]))
        # The ENU detections are the plots placed at the radar's target altitude.
        np.testing.assert_allclose(s.detections, geo.to_mission(s.plots[:, 0], s.plots[:, 1], 0.0))
    res = np.array(res)
    res[..., 1] = (res[..., 1] + 180.0) % 360.0 - 180.0
    np.testing.assert_allclose(res[..., 0].std(axis=0), 12.0, rtol=0.07)
    np.testing.assert_allclose(res[..., 1].std(axis=0), 0.2, rtol=0.07)
    assert np.all(np.abs(res.mean(axis=0)) < [1.0, 0.02])


def test_clutter_is_uniform_over_the_area_and_poisson(write_scenario):
    sc = load_sim_scenario(write_scenario(RADAR.replace("clutter_rate = 0.0", "clutter_rate = 15.0")))
    geo = RadarGeometry(sc.sensor.radar, sc.mission.area.origin)
    rng = np.random.default_rng(1)
    counts, pts = [], []
    for k in range(400):
        s = radar_scan(np.zeros((0, 3)), sc.sensor, sc.mission.area.bounds_m, geo, rng=rng, seq=k, t=float(k))
        counts.append(len(s.plots))
        pts.append(s.detections)
    assert np.mean(counts) == pytest.approx(15.0, rel=0.05)
    pts = np.concatenate(pts)
    xmin, ymin, xmax, ymax = sc.mission.area.bounds_m
    assert np.all((pts >= [xmin - 1e-6, ymin - 1e-6]) & (pts <= [xmax + 1e-6, ymax + 1e-6]))
    assert np.mean(pts[:, 0]) == pytest.approx((xmin + xmax) / 2, rel=0.03)


def test_world_scans_with_the_radar_once_per_rotation(write_scenario):
    w = World(load_sim_scenario(write_scenario(RADAR)), seed=2)
    w.run_until(6.0)
    scans = w.drain_scans()
    assert [s.t for s in scans] == pytest.approx([0.0, 2.0, 4.0, 6.0])
    assert all(s.plots is not None and len(s.plots) == 3 for s in scans)   # two agents, one target
    # An agent's slant range includes its altitude.
    geo = w.radar
    agent = np.array([[100.0, 400.0, 120.0]])
    rho, _ = geo.to_plots(agent)
    assert rho[0] - np.hypot(*(agent[0, :2] - geo.xy)) > 0.1


def test_swarm_sim_asterix_feed_files(write_scenario, tmp_path):
    path = write_scenario(RADAR)
    out = tmp_path / "sim"
    proc = subprocess.run([sys.executable, "-m", "vehicle_sim.cli", str(path), "--speedup", "inf", "--duration", "10",
                           "--no-telemetry", "--feed-format", "asterix", "--asterix-tod", "86395.0", "--out", str(out)],
                          capture_output=True, text=True, timeout=120, cwd=ROOT)
    assert proc.returncode == 0, proc.stderr
    lines = [json.loads(x) for x in (out / "feed.jsonl").read_text().splitlines()]
    dec = decode_datagram((out / "feed.ast").read_bytes())
    assert not dec.rejected
    north = [m for m in dec.messages if isinstance(m, ServiceMessage) and m.kind == "north"]
    plots = [m for m in dec.messages if isinstance(m, Plot)]
    assert len(north) == len(lines) == 6
    # Time of day across midnight: 86395 + 0, 2, 4, then 1, 3, 5 past midnight.
    assert [m.tod for m in north] == pytest.approx([86395.0, 86397.0, 86399.0, 1.0, 3.0, 5.0])
    assert len(plots) == sum(len(x["detections"]) for x in lines)
    assert all(p.typ == 1 and p.flight_level is None for p in plots)
    safety = json.loads((out / "safety.json").read_text())
    assert safety["feed"]["asterix"]["plots_out_of_range"] == 0
    bad = subprocess.run([sys.executable, "-m", "vehicle_sim.cli", str(ROOT / "scenarios" / "paper-horizontal.toml"),
                          "--no-telemetry", "--feed-format", "asterix"], capture_output=True, text=True, timeout=60,
                         cwd=ROOT)
    assert bad.returncode == 2 and "needs a radar scenario" in bad.stderr
    assert math.isfinite(plots[0].rho_m)
