"""The brain's trackers on radar plots (ScanInput.polar): range-bearing model, agent exclusion."""

import math

import numpy as np
import pytest

from gcs.brain.records import PolarPlots, ScanInput
from gcs.brain.trackers import TrackerPair
from tracker import BirthComponent, GLMBConfig


def _polar(xy, sensor=(0.0, -10000.0), sr=10.0, sa=math.radians(0.3)):
    d = np.asarray(xy, float).reshape(-1, 2) - sensor
    return PolarPlots(np.array(sensor), np.hypot(d[:, 0], d[:, 1]), np.arctan2(d[:, 0], d[:, 1]), sr, sa)


def test_polar_plots_validate_and_project():
    p = _polar([[100.0, 200.0], [-50.0, 0.0]])
    np.testing.assert_allclose(p.cartesian(), [[100.0, 200.0], [-50.0, 0.0]], atol=1e-9)
    assert p.measurements.shape == (2, 2) and len(p) == 2
    with pytest.raises(ValueError, match="same length"):
        PolarPlots(np.zeros(2), np.ones(2), np.ones(3), 1.0, 0.1)
    with pytest.raises(ValueError, match="sigma_range_m"):
        PolarPlots(np.zeros(2), np.ones(2), np.ones(2), 0.0, 0.1)
    with pytest.raises(ValueError, match=">= 0"):
        PolarPlots(np.zeros(2), -np.ones(1), np.ones(1), 1.0, 0.1)
    with pytest.raises(ValueError, match="same length"):
        ScanInput(0.0, 0, np.zeros((3, 2)), polar=p)


def _pair(*, agents, targets, seed=0, r=0.2):
    cfg_a = GLMBConfig(p_detect=0.95, clutter_rate=1.0, sigma_meas_m=10.0, sigma_accel=2.0,
                       births=tuple(BirthComponent(x, y, sigma_pos_m=40.0, r=r) for x, y in agents))
    cfg_t = GLMBConfig(p_detect=0.95, clutter_rate=1.0, sigma_meas_m=10.0, sigma_accel=1.0,
                       births=tuple(BirthComponent(x, y, sigma_pos_m=40.0, r=r) for x, y in targets))
    return TrackerPair(cfg_a, cfg_t, bounds=(-1000.0, -1000.0, 1000.0, 1000.0), rng=np.random.default_rng(seed))


def test_agent_plot_across_the_line_of_sight_is_excluded_with_the_plot_covariance():
    # 10 km out with 0.3 deg azimuth noise, an agent's plot lands 45 m across the line of
    # sight from its telemetry: 4.5 sigma for an isotropic 10 m gate, under one sigma (52 m)
    # for the plot covariance. With polar plots the target filter does not see it; a target
    # 200 m away keeps its plot.
    agent = np.array([0.0, 0.0])
    target = np.array([200.0, 0.0])
    plots = np.array([agent + [45.0, 0.0], target + [1.0, 2.0]])
    pair = _pair(agents=[agent], targets=[target, agent])
    scan = ScanInput(0.0, 0, plots, polar=_polar(plots))
    pair.step(scan.t, scan.detections, agent_positions=agent[None], polar=scan.polar)
    assert pair.dropped == 1
    cart = _pair(agents=[agent], targets=[target, agent])
    cart.step(scan.t, scan.detections, agent_positions=agent[None])
    assert cart.dropped == 0


def test_trackers_follow_targets_on_polar_scans():
    rng = np.random.default_rng(2)
    sensor = np.array([0.0, -10000.0])
    truth = np.array([[-300.0, 100.0], [300.0, -200.0]])
    vel = np.array([[4.0, 0.0], [0.0, 3.0]])
    pair = _pair(agents=[[900.0, 900.0]], targets=truth, r=0.03)
    sr, sa = 10.0, math.radians(0.3)
    errors, extra = [], 0
    for k in range(25):
        d = truth - sensor
        rho = np.hypot(d[:, 0], d[:, 1]) + rng.normal(0, sr, 2)
        az = np.arctan2(d[:, 0], d[:, 1]) + rng.normal(0, sa, 2)
        clutter = rng.uniform(-1000, 1000, size=(1, 2)) - sensor
        rho = np.r_[rho, np.hypot(*clutter.T)]
        az = np.r_[az, np.arctan2(clutter[:, 0], clutter[:, 1])]
        polar = PolarPlots(sensor, rho, az, sr, sa)
        scan = ScanInput(float(k), k, polar.cartesian(), polar=polar)
        agents, targets = pair.step(scan.t, scan.detections, polar=scan.polar)
        assert agents == []
        if k >= 5:
            labels = [e.label for e in targets]
            assert labels[:2] == [(0, 0), (0, 1)], (k, labels)
            extra += len(labels) > 2   # a clutter plot next to a birth region, now and then
            errors.append([np.hypot(*(e.position - p)) for e, p in zip(targets[:2], truth)])
        truth = truth + vel
    # The plots spread 52 m across the line of sight (x here) and 10 m along it.
    assert np.mean(errors) < 30.0 and np.max(errors) < 90.0, np.round(errors, 1)
    assert extra <= 2
