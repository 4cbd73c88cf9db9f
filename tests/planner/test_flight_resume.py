"""The flight model's shared first part and its compiled track checks.

A fit's repairs and a loiter's candidate ends change a mission only after one of its
waypoints; the flight up to that waypoint is predicted once (:func:`fly_prefix`) and every
candidate goes on from it. These tests hold that shortcut to the flight from the start,
sample for sample, and hold the compiled checks to the array code they replaced, written
out plainly here.
"""

from __future__ import annotations

import math

import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from planner import _forward_search as fk
from planner import _track_check as checks
from planner.flight_model import FlownTrack, L1Model, entries, fly_l1, fly_prefix
from planner.grid import OccupancyGrid, random_obstacles
from planner.loiter import _Circles, _judge

FLIGHT = dict(speed=25.0, bank_limit_deg=40.0, start_heading=0.3, start_turn_rate=0.05)


def _mission(rng: np.random.Generator, n: int) -> tuple[np.ndarray, np.ndarray]:
    wps = np.cumsum(rng.uniform(-400.0, 400.0, size=(n, 2)), axis=0)
    acc = np.where(rng.random(n) < 0.4, np.round(rng.uniform(1.0, 120.0, n)), 0.0)
    acc[0] = 0.0
    return wps, acc


@settings(max_examples=60, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(seed=st.integers(0, 2**31 - 1), n=st.integers(4, 9), loiter=st.booleans())
def test_a_mission_flown_on_from_a_shared_prefix_is_the_mission_flown_from_the_start(seed, n, loiter):
    rng = np.random.default_rng(seed)
    wps, acc = _mission(rng, n)
    upto = int(rng.integers(2, n))
    # Another mission with the same first upto + 1 waypoints and upto acceptance distances.
    tail_wps, tail_acc = _mission(rng, int(rng.integers(1, 5)))
    other = np.vstack([wps[:upto + 1], wps[upto] + tail_wps - tail_wps[0] + rng.uniform(-300, 300, 2)])
    other_acc = np.concatenate([acc[:upto], rng.uniform(0.0, 90.0, len(other) - upto)])
    kw = dict(FLIGHT, loiter_radius_m=90.0, loiter_direction=-1, loiter_time_s=60.0) if loiter else dict(FLIGHT)
    prefix = fly_prefix(wps, upto=upto, acceptance_m=acc, **FLIGHT)
    for mission, m_acc in ((wps, acc), (other, other_acc)):
        plain = fly_l1(mission, acceptance_m=m_acc, **kw)
        resumed = fly_l1(mission, acceptance_m=m_acc, prefix=prefix, **kw)
        np.testing.assert_array_equal(resumed.xy, plain.xy)
        np.testing.assert_array_equal(resumed.active, plain.active)
    if prefix.reached:
        # The prefix ends on the step that switched to its last waypoint (the sample still
        # names the one before); its state flies toward the last one.
        assert prefix.state[-1] == upto and np.all(prefix.active < upto) and prefix.active[-1] == upto - 1


def test_a_flight_whose_time_ends_inside_the_prefix_is_cut_where_the_plain_one_is():
    wps = np.array([[0.0, 0.0], [0.0, 2000.0], [2000.0, 2000.0], [2000.0, 0.0], [0.0, 0.0]])
    prefix = fly_prefix(wps, upto=3, **FLIGHT)
    assert prefix.reached
    for max_time_s in (10.0, 60.0, 200.0):
        plain = fly_l1(wps, max_time_s=max_time_s, **FLIGHT)
        resumed = fly_l1(wps, max_time_s=max_time_s, prefix=prefix, **FLIGHT)
        np.testing.assert_array_equal(resumed.xy, plain.xy)
        assert len(plain.xy) == int(math.ceil(max_time_s / 0.25)) + 1


def test_a_prefix_flown_on_other_waypoints_or_conditions_is_refused():
    wps = np.array([[0.0, 0.0], [500.0, 0.0], [500.0, 500.0], [0.0, 900.0]])
    prefix = fly_prefix(wps, upto=2, **FLIGHT)
    moved = wps.copy()
    moved[1, 1] += 1.0
    with pytest.raises(ValueError, match="flight prefix"):
        fly_l1(moved, prefix=prefix, **FLIGHT)
    with pytest.raises(ValueError, match="flight prefix"):
        fly_l1(wps, acceptance_m=[0.0, 30.0, 0.0, 0.0], prefix=prefix, **FLIGHT)
    with pytest.raises(ValueError, match="flight prefix"):
        fly_l1(wps, prefix=prefix, **{**FLIGHT, "speed": 20.0})
    with pytest.raises(ValueError, match="flight prefix"):
        fly_l1(wps, prefix=prefix, model=L1Model(wp_radius_m=50.0), **FLIGHT)
    # What only a later leg reads may differ: the last waypoint and its acceptance.
    fly_l1(np.vstack([wps[:3], [[-300.0, 200.0]]]), acceptance_m=[0.0, 0.0, 45.0, 0.0], prefix=prefix, **FLIGHT)
    with pytest.raises(ValueError, match="upto"):
        fly_prefix(wps, upto=1, **FLIGHT)


def _grid(seed: int) -> OccupancyGrid:
    return OccupancyGrid.from_array(random_obstacles((30, 40), 0.2, np.random.default_rng(seed)), cell_m=50.0)


def _wandering_track(rng: np.random.Generator, grid: OccupancyGrid, k: int = 400) -> FlownTrack:
    """A track over (and a little beyond) the grid, with its active waypoints increasing."""
    x0, x1, y0, y1 = grid.geometry.extent
    start = rng.uniform([x0, y0], [x1, y1])
    xy = start + np.cumsum(rng.normal(0.0, 12.0, size=(k, 2)), axis=0)
    active = np.sort(rng.integers(1, 6, size=k))
    return FlownTrack(xy, active, 0.25)


@pytest.mark.parametrize("seed", range(6))
def test_transit_entries_equal_the_array_code_they_replaced(seed):
    rng = np.random.default_rng(seed)
    grid = _grid(seed)
    geom = grid.geometry
    for margin in (0.0, 5.0, 10.0):
        track = _wandering_track(rng, grid)
        goal = track.xy[int(rng.integers(len(track.xy)))]
        xy = track.xy
        ok_r, ok_c = (int(v) for v in geom.world_to_cell(xy[0]))
        uv = np.ascontiguousarray(geom.to_grid_units(xy))
        want = fk.points_hit(grid.cells_u8, uv, 0.0, ok_r, ok_c)
        if margin > 0:
            away = np.hypot(*(xy - xy[0]).T) > 2.0 * margin
            want |= away & fk.points_hit(grid.cells_u8, uv, margin / geom.cell_m, ok_r, ok_c)
        want &= np.hypot(*(xy - goal).T) > 120.0
        got = entries(grid, track, goal_xy=goal, goal_free_m=120.0, margin_m=margin)
        np.testing.assert_array_equal(got, want)
        assert want.any() and not want.all()      # the case is not trivial


@pytest.mark.parametrize("seed", range(6))
def test_the_loiter_judge_counts_what_the_array_code_counted(seed):
    rng = np.random.default_rng(100 + seed)
    grid = _grid(seed)
    geom = grid.geometry
    for margin, reach in ((10.0, 40.0), (5.0, None), (0.0, 15.0)):
        track = _wandering_track(rng, grid)
        aim = track.xy[int(rng.integers(len(track.xy)))] + rng.normal(0.0, 20.0, 2)
        n_wp = int(rng.integers(3, 7))
        xy = track.xy
        part = track.active >= n_wp - 2
        uv = np.ascontiguousarray(geom.to_grid_units(xy))
        ok_r, ok_c = int(math.floor(uv[0, 1])), int(math.floor(uv[0, 0]))
        inside = fk.points_hit(grid.cells_u8, uv, 0.0, ok_r, ok_c) & part
        away = np.hypot(*(xy - xy[0]).T) > 2.0 * margin
        near = fk.points_hit(grid.cells_u8, uv, margin / geom.cell_m, ok_r, ok_c) & part & away
        dist = np.hypot(*(xy - aim).T)
        reached = reach is None or float(np.min(dist)) <= reach
        t_reach = 0.0 if reach is None else (float(np.argmax(dist <= reach)) * 0.25 if reached else math.inf)
        hits, n_near, got_reached, note, got_t = _judge(grid, track, n_wp, aim, reach, margin)
        assert (hits, n_near, got_reached, got_t) == (int(inside.sum()), int(near.sum()), reached, t_reach)
        if inside.any():
            i = int(np.argmax(inside))
            if geom.contains(xy[i][None, :])[0]:
                assert f"blocked cell {tuple(int(v) for v in geom.world_to_cell(xy[i]))}" in note
            else:
                assert "outside of the area" in note


@pytest.mark.parametrize("seed", range(4))
def test_circles_clear_is_no_sample_hit(seed):
    grid = _grid(seed)
    rng = np.random.default_rng(seed)
    x0, x1, y0, y1 = grid.geometry.extent
    aim = rng.uniform([x0 + 200, y0 + 200], [x1 - 200, y1 - 200])
    circles = _Circles(grid, aim, [96.0, 80.0], 25.0, [], 50.0, 0.4)
    assert len(circles) > 20
    for clearance in (0.0, 8.0, 20.0):
        want = ~circles.hits(clearance).any(axis=1)
        np.testing.assert_array_equal(circles.clear(clearance), want)
    assert checks.rows_clear(grid.cells_u8, np.zeros((0, 2)), 0, 72, 0.1).shape == (0,)
