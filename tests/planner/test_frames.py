"""The conventions module: grid <-> world, heading convention, geodesy."""

import math

import numpy as np
import pytest

from planner.frames import GridGeometry, bearing, heading_vector, wrap_pi
from planner.geodesy import LocalFrame


def test_grid_from_bounds_and_cell_centres():
    g = GridGeometry.from_bounds((0.0, 0.0, 3000.0, 2000.0), 50.0)
    assert g.shape == (40, 60)  # rows follow y (north), columns follow x (east)
    np.testing.assert_array_equal(g.world_to_cell([[0.0, 0.0], [75.0, 20.0], [2999.0, 1999.0]]),
                                  [[0, 0], [0, 1], [39, 59]])
    np.testing.assert_allclose(g.cell_to_world([[0, 0], [39, 59], [2, 1]]),
                               [[25.0, 25.0], [2975.0, 1975.0], [75.0, 125.0]])
    # The far boundary belongs to the edge cell.
    np.testing.assert_array_equal(g.world_to_cell([3000.0, 2000.0]), [39, 59])


def test_grid_round_trip_and_units():
    g = GridGeometry(-100.0, 200.0, 10.0, 7, 9)
    rc = np.array([[r, c] for r in range(7) for c in range(9)])
    np.testing.assert_array_equal(g.world_to_cell(g.cell_to_world(rc)), rc)
    np.testing.assert_allclose(g.to_grid_units([[-100.0, 200.0], [-85.0, 235.0]]), [[0.0, 0.0], [1.5, 3.5]])


def test_non_multiple_bounds_round_up():
    g = GridGeometry.from_bounds((0.0, 0.0, 105.0, 100.0), 50.0)
    assert g.shape == (2, 3)


def test_wrap_pi_is_half_open():
    assert wrap_pi(-math.pi) == pytest.approx(math.pi)
    assert wrap_pi(math.pi) == pytest.approx(math.pi)
    assert wrap_pi(3 * math.pi / 2) == pytest.approx(-math.pi / 2)
    np.testing.assert_allclose(wrap_pi(np.array([0.0, 2 * math.pi, -3 * math.pi / 2])), [0.0, 0.0, math.pi / 2], atol=1e-12)


def test_heading_is_clockwise_from_north():
    assert bearing([0, 0], [0, 10]) == pytest.approx(0.0)           # north
    assert bearing([0, 0], [10, 0]) == pytest.approx(math.pi / 2)   # east
    assert bearing([0, 0], [-10, 0]) == pytest.approx(-math.pi / 2) # west
    np.testing.assert_allclose(heading_vector(math.pi / 2), [1.0, 0.0], atol=1e-15)
    # The paper's psi_des = -atan2(dy, dx) is measured clockwise from east: ours is that plus pi/2.
    dx, dy = 3.0, -4.0
    assert wrap_pi(-math.atan2(dy, dx) + math.pi / 2) == pytest.approx(bearing([0, 0], [dx, dy]))


def test_geodesy_reference_and_round_trip():
    f = LocalFrame(33.2140, -87.5440, 0.0)
    lat, lon, alt = f.enu_to_geodetic(1000.0, 0.0, 0.0)
    # 1 km east at 33.214 N: WGS84 radius of the parallel N cos(lat) = 5,341,865 m.
    n = 6378137.0 / math.sqrt(1 - 0.00669437999014 * math.sin(math.radians(33.214)) ** 2)
    expected_dlon = math.degrees(1000.0 / (n * math.cos(math.radians(33.214))))
    assert lon - (-87.5440) == pytest.approx(expected_dlon, rel=1e-6)
    assert lat == pytest.approx(33.2140, abs=1e-6)
    xy = np.array([[0.0, 0.0], [2500.0, -1200.0], [-300.0, 1800.0]])
    np.testing.assert_allclose(f.latlon_to_xy(f.xy_to_latlon(xy)), xy, atol=1e-3)


def test_local_frame_validation():
    with pytest.raises(ValueError, match="lat0"):
        LocalFrame(91.0, 0.0)
