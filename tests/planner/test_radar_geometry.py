"""planner.radar: the radar's keys of [sensor] and the plot <-> mission-frame geometry."""

import math

import numpy as np
import pytest

from planner.geodesy import LocalFrame
from planner.radar import RadarConfig, RadarGeometry, parse_radar
from planner.schema import ScenarioError, Table

FRAME = LocalFrame(33.2140, -87.5440, 0.0)


def _radar_at(x, y, alt=30.0, **kw):
    lat, lon, _ = FRAME.enu_to_geodetic(x, y, 0.0)
    return RadarConfig(float(lat), float(lon), alt, **kw)


def test_parse_radar_reads_its_keys_and_names_bad_ones():
    t = Table({"kind": "radar", "position": {"lat": 33.1, "lon": -87.6, "alt": 40.0}, "rotation_period_s": 4.0,
               "sigma_range_m": 15.0, "sigma_azimuth_deg": 0.2, "sac": 7, "sic": 21, "sectors": 16}, "sensor")
    r = parse_radar(t)
    assert (r.lat, r.lon, r.alt, r.rotation_period_s, r.sac, r.sic, r.sectors) == (33.1, -87.6, 40.0, 4.0, 7, 21, 16)
    assert r.source == "asterix:7/21"
    assert r.sigma_azimuth_rad == pytest.approx(math.radians(0.2))
    with pytest.raises(ScenarioError, match=r"^sensor.position: is required"):
        parse_radar(Table({"kind": "radar"}, "sensor"))
    with pytest.raises(ScenarioError, match=r"^sensor.position.lat: must be <= 90"):
        parse_radar(Table({"position": {"lat": 91.0, "lon": 0.0}}, "sensor"))
    with pytest.raises(ScenarioError, match=r"^sensor.position.height: unknown key"):
        parse_radar(Table({"position": {"lat": 1.0, "lon": 0.0, "height": 3.0}}, "sensor"))
    with pytest.raises(ScenarioError, match=r"^sensor.sic: must be <= 255"):
        parse_radar(Table({"position": {"lat": 1.0, "lon": 0.0}, "sic": 256}, "sensor"))
    with pytest.raises(ScenarioError, match=r"^sensor.sigma_azimuth_deg: must be > 0"):
        parse_radar(Table({"position": {"lat": 1.0, "lon": 0.0}, "sigma_azimuth_deg": 0.0}, "sensor"))


def test_radar_at_the_origin_measures_flat_geometry_near_by():
    g = RadarGeometry(RadarConfig(FRAME.lat0, FRAME.lon0, 0.0), FRAME)
    np.testing.assert_allclose(g.xy, [0.0, 0.0], atol=1e-6)
    rho, th = g.to_plots(np.array([[0.0, 1000.0, 0.0], [1000.0, 0.0, 100.0], [0.0, -1000.0, 0.0], [-1000.0, 0, 0]]))
    assert np.all((th >= 0.0) & (th < 360.0))
    np.testing.assert_allclose((th - [0.0, 90.0, 180.0, 270.0] + 180.0) % 360.0 - 180.0, 0.0, atol=1e-3)
    # Within a km the tangent planes coincide to centimetres: slant = hypot(ground, height).
    np.testing.assert_allclose(rho, [1000.0, math.hypot(1000.0, 100.0), 1000.0, 1000.0], atol=0.2)


def test_plots_round_trip_to_the_millimetre_far_from_the_radar():
    g = RadarGeometry(_radar_at(-6000.0, -8000.0, alt=35.0), FRAME)
    rng = np.random.default_rng(0)
    xyz = np.column_stack([rng.uniform(0, 3000, 50), rng.uniform(0, 2000, 50), rng.choice([0.0, 120.0], 50)])
    rho, th = g.to_plots(xyz)
    back = g.to_mission(rho, th, xyz[:, 2])
    np.testing.assert_allclose(back, xyz[:, :2], atol=1e-3)
    assert g.to_mission(np.zeros(0), np.zeros(0), 0.0).shape == (0, 2)


def test_curvature_and_meridian_convergence_are_in_the_geometry():
    # 20 km east of the origin: the radar's north is turned west of the mission frame's
    # north by the meridian convergence (dlon sin(lat), about 0.12 deg: the mission's north
    # is at that azimuth for the radar), and a target on the
    # mission plane is below the radar's horizon by the curvature (about 31 m at 20 km).
    g = RadarGeometry(_radar_at(20000.0, 0.0, alt=0.0), FRAME)
    assert g.z == pytest.approx(-20000.0**2 / (2 * 6.371e6), rel=0.02)
    rho, th = g.to_plots(np.array([[20000.0, 5000.0, 0.0]]))
    dlon = math.radians(g.radar.lon - FRAME.lon0)
    convergence = math.degrees(dlon * math.sin(math.radians(FRAME.lat0)))
    assert th[0] == pytest.approx(convergence, abs=0.005)
    # A plot of the same slant range taken at the wrong altitude lands elsewhere in range only.
    hi = g.to_mission(rho, th, 500.0)
    lo = g.to_mission(rho, th, 0.0)
    assert lo[0] == pytest.approx([20000.0, 5000.0], abs=1e-3)
    assert np.hypot(*(hi[0] - g.xy)) < np.hypot(*(lo[0] - g.xy)) - 20.0


def test_mission_polar_is_about_the_radar_in_the_mission_frame():
    g = RadarGeometry(_radar_at(-6000.0, -8000.0), FRAME)
    xy = np.array([[1500.0, 1000.0], [-6000.0, 0.0]])
    rng, az = g.mission_polar(xy)
    d = xy - g.xy
    np.testing.assert_allclose(rng, np.hypot(d[:, 0], d[:, 1]))
    np.testing.assert_allclose(g.xy + np.column_stack([rng * np.sin(az), rng * np.cos(az)]), xy, atol=1e-9)


def test_sectors_must_be_a_power_of_two():
    with pytest.raises(ScenarioError, match=r"^sensor.sectors: must be a power of two"):
        parse_radar(Table({"position": {"lat": 1.0, "lon": 0.0}, "sectors": 12}, "sensor"))
    with pytest.raises(ValueError, match="power of two"):
        RadarConfig(0.0, 0.0, sectors=6)
    assert parse_radar(Table({"position": {"lat": 1.0, "lon": 0.0}, "sectors": 32}, "sensor")).sectors == 32
