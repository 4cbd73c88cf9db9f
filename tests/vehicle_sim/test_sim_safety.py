"""The simulator's safety record on hand-built flights: obstacle entries with their time,
duration, depth and on-station flag, and the 3D separation between agents."""

from __future__ import annotations

import numpy as np
import pytest

from planner.grid import OccupancyGrid
from vehicle_sim.safety import SafetyMonitor

DT = 0.1


def _block_grid() -> OccupancyGrid:
    """10 x 10 cells of 10 m; a 3 x 3 block in rows 4-6, cols 4-6 (x, y in 40..70 m)."""
    blocked = np.zeros((10, 10), dtype=bool)
    blocked[4:7, 4:7] = True
    return OccupancyGrid.from_array(blocked, cell_m=10.0)


def _fly_east(monitor: SafetyMonitor, *, y: float, targets: np.ndarray, steps: int = 90) -> None:
    """One agent from x = 5 m east at 10 m/s along ``y``."""
    for k in range(1, steps + 1):
        t = k * DT
        xy = np.array([[5.0 + 10.0 * t, y]])
        monitor.update(t, xy, np.array([True]), targets, np.ones(len(targets), dtype=bool))


def test_an_entry_across_the_block_has_its_time_duration_and_depth():
    m = SafetyMonitor(_block_grid(), 1, 1, arrival_radius_m=5.0, start_xy=np.array([[5.0, 55.0]]))
    far = np.array([[5000.0, 5000.0]])
    _fly_east(m, y=55.0, targets=far)
    (e,) = m.entries
    # x reaches 40 m (the block's west edge) at t = 3.5 s and 70 m at t = 6.5 s; the first
    # sample inside is the first at x >= 40.
    assert e.agent == 0 and (e.row, e.col) == (5, 4)
    assert e.t == pytest.approx(3.5, abs=DT + 1e-9) and e.duration_s == pytest.approx(3.0, abs=DT + 1e-9)
    # The centre cell (5, 5) is 2 cells from free space: (2 - 0.5) * 10 m.
    assert e.depth_m == pytest.approx(15.0) and e.ended and not e.on_station
    s = m.summary()
    assert s["obstacle_entries_transit"] == 1 and s["obstacle_entries_station"] == 0
    assert s["obstacle_time_transit_s"] == pytest.approx(3.0, abs=DT + 1e-9)
    assert s["obstacle_depth_transit_max_m"] == pytest.approx(15.0)


def test_grazing_the_edge_row_is_shallow_and_near_a_target_is_on_station():
    m = SafetyMonitor(_block_grid(), 1, 1, arrival_radius_m=5.0, start_xy=np.array([[5.0, 45.0]]))
    target = np.array([[55.0, 100.0]])   # 55 m north of the path: within 150 m when entering
    _fly_east(m, y=45.0, targets=target)
    (e,) = m.entries
    assert e.row == 4 and e.depth_m == pytest.approx(5.0) and e.on_station
    assert m.summary()["obstacle_entries_station"] == 1


def test_an_entry_still_open_at_the_end_is_reported_as_such():
    m = SafetyMonitor(_block_grid(), 1, 0, arrival_radius_m=5.0, start_xy=np.array([[5.0, 55.0]]))
    _fly_east(m, y=55.0, targets=np.zeros((0, 2)), steps=50)   # ends at x = 55 m, inside
    (e,) = m.entries
    assert not e.ended and e.duration_s == pytest.approx(5.0 - 3.5, abs=DT + 1e-9)


def test_separation_is_three_dimensional_and_time_below_the_minimum_is_counted():
    grid = OccupancyGrid.from_array(np.zeros((10, 100), dtype=bool), cell_m=10.0)
    # Agents 0 and 1: 40 m apart across, 30 m apart in altitude: 50 m, exactly the minimum
    # (not below it). Agent 2 closes on agent 0 at one altitude: 60 m down to 20 m.
    alt = np.array([100.0, 130.0, 100.0])
    m = SafetyMonitor(grid, 3, 0, arrival_radius_m=5.0, start_xy=np.zeros((3, 2)), agent_alt=alt,
                      min_separation_m=50.0, separation_period_s=DT)
    for k in range(1, 41):   # 4 s; agent 2 closes at 10 m/s from 60 m behind
        t = k * DT
        x = 100.0 + 25.0 * t
        xy = np.array([[x, 20.0], [x, 60.0], [x - 60.0 + 10.0 * t, 20.0]])
        m.update(t, xy, np.ones(3, dtype=bool), np.zeros((0, 2)), np.zeros(0, dtype=bool))
    sep = m.summary()["separation"]
    assert sep["min_3d_m"] == pytest.approx(20.0) and sep["pair"] == [0, 2] and sep["t_min_s"] == pytest.approx(4.0)
    # Below 50 m from t = 1.0 s on (the gap 60 - 10 t < 50 for t > 1): samples 1.1 .. 4.0 s.
    assert sep["time_below_s"] == pytest.approx(3.0, abs=DT + 1e-9)


def test_a_large_swarm_uses_nearest_neighbours_with_the_same_answer():
    rng = np.random.default_rng(11)
    n = 300
    xy = rng.uniform(0, 5000, (n, 2))
    alt = rng.uniform(100, 200, n)
    grid = OccupancyGrid.from_array(np.zeros((10, 10), dtype=bool), cell_m=500.0)
    m = SafetyMonitor(grid, n, 0, arrival_radius_m=5.0, start_xy=xy, agent_alt=alt)
    m.update(0.0, xy, np.ones(n, dtype=bool), np.zeros((0, 2)), np.zeros(0, dtype=bool))
    p = np.column_stack([xy, alt])
    d = np.sqrt(((p[:, None] - p[None]) ** 2).sum(-1))
    np.fill_diagonal(d, np.inf)
    assert m.min_sep_m == pytest.approx(d.min())
    assert sorted(m.min_sep_pair) == sorted(np.unravel_index(np.argmin(d), d.shape))
