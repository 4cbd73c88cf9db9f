"""The offline runner on a radar scenario: the brain gets the radar's plots as polar plots."""

import numpy as np
from radar_scenarios import radar_scenario_text

from gcs.scenario import load_scenario
from lab.offline import _scan_input, run_offline
from planner.radar import RadarGeometry
from vehicle_sim.scenario import load_sim_scenario
from vehicle_sim.world import World


def test_radar_scans_reach_the_brain_as_polar_plots(tmp_path):
    path = tmp_path / "radar.toml"
    path.write_text(radar_scenario_text(agents=((100.0, 300.0),), targets=((1800.0, 400.0, -3.0, 0.0),)))
    sc = load_scenario(path)
    geo = RadarGeometry(sc.radar, sc.mission.area.origin)
    world = World(load_sim_scenario(path), seed=1)
    world.run_until(3.0)
    for s in world.drain_scans():
        scan = _scan_input(s, geo)
        assert scan.polar is not None and len(scan.polar) == len(s.detections)
        np.testing.assert_allclose(scan.detections, s.detections, atol=1e-6)
        np.testing.assert_allclose(scan.polar.sensor_xy, geo.xy)
        assert scan.polar.sigma_range_m == 10.0
        assert _scan_input(s, None).polar is None
    run = run_offline(path, seed=2, duration_s=200.0, keep_history=False)
    assert run.metrics["completed"]
    assert run.metrics["targets"]["ospa_mean_m"] < 40.0
