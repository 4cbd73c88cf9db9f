"""The L1 flight model (planner/flight_model.py): closed forms, the simulator's flight, and fitted paths.

The model is a point mass turning at the L1 demand through a lag; the simulator flies the
same law through the paper's LQR heading loop. Tests: a straight leg and a steady turn in
closed form, ArduPlane's switching rule, the model against the simulated aircraft on the
same mission, and waypoints fitted so that the simulated flight stays out of blocked
cells, on a hand-made corner and, as a property, on random maps of the paper's density.
"""

from __future__ import annotations

import math

import numpy as np
import pytest
from hypothesis import HealthCheck, assume, given, settings
from hypothesis import strategies as st

from planner.flight_model import (
    FIT_MARGIN_M,
    FlownTrack,
    L1Model,
    closest_approach,
    entries,
    fit_waypoints,
    fly_l1,
    resample,
    sight_keep,
)
from planner.grid import OccupancyGrid, build_occupancy
from planner.mission import G0, PlannerConfig, turn_radius_m
from planner.stat import StatPlanner
from planner.waypoints import path_to_waypoints
from vehicle_sim.scenario import parse_sim_scenario
from vehicle_sim.world import World

U, BANK = 25.0, 45.0
STATION_M = 150.0                    # the safety record's on-station radius (vehicle_sim/safety.py)
R = turn_radius_m(U, BANK)           # 63.7 m


def _fly(wps, heading, **kw):
    return fly_l1(np.asarray(wps, float), speed=U, bank_limit_deg=BANK, start_heading=heading, **kw)


# -- closed forms ------------------------------------------------------------------------
def test_a_straight_leg_is_flown_on_the_line_at_the_speed():
    track = _fly([(0.0, 0.0), (0.0, 1000.0)], 0.0, goal_radius_m=10.0)
    np.testing.assert_allclose(track.xy[:, 0], 0.0, atol=1e-9)
    # Ends within one step of the goal radius: 990 m at 25 m/s.
    assert len(track.xy) * track.dt_s == pytest.approx(990.0 / U, abs=2 * track.dt_s)
    np.testing.assert_allclose(np.hypot(*np.diff(track.xy, axis=0).T), U * track.dt_s)


def test_a_reversal_turns_at_the_bank_limit_radius_and_no_tighter():
    # A waypoint straight behind: the demand saturates, the steady turn is R = u^2 / (g tan 45).
    track = _fly([(0.0, 0.0), (0.0, -2000.0)], 0.0, model=L1Model(roll_lag_s=0.0, dt_s=0.05), max_time_s=20.0)
    d = np.diff(track.xy, axis=0)
    heading = np.unwrap(np.arctan2(d[:, 0], d[:, 1]))
    rate = np.abs(np.diff(heading)) / track.dt_s
    assert rate.max() == pytest.approx(G0 * math.tan(math.radians(BANK)) / U, rel=1e-3)
    assert U / rate.max() == pytest.approx(R, rel=1e-3)


def test_a_turning_aircraft_rolls_out_through_the_lag():
    # Circling right at the bank limit when a straight mission arrives: the heading goes on
    # turning right while the rate decays (time constant 1 s: at most tau * rate0 = 22.5
    # degrees more), and the aircraft is carried right of the one that was not turning.
    rate0 = U / R
    lag = L1Model(roll_lag_s=1.0, dt_s=0.01)
    track = _fly([(0.0, 0.0), (0.0, 5000.0)], 0.0, model=lag, start_turn_rate=rate0, max_time_s=3.0)
    d = np.diff(track.xy, axis=0)
    heading = np.degrees(np.arctan2(d[:, 0], d[:, 1]))
    assert np.all(np.diff(heading[:50]) > 0)                 # still turning right for 0.5 s
    assert 10.0 < heading.max() < math.degrees(rate0 * 1.0) + 0.5
    still = _fly([(0.0, 0.0), (0.0, 5000.0)], 0.0, model=lag, max_time_s=3.0)
    assert track.xy[-1, 0] > still.xy[-1, 0] + 5.0


@pytest.mark.parametrize("turn_deg,expect_m", [(90.0, 90.0), (120.0, 90.0), (60.0, 60.0), (30.0, 30.0)])
def test_a_waypoint_switches_at_the_turn_distance_or_at_its_own_acceptance(turn_deg, expect_m):
    # ArduPlane: min(WP_RADIUS 90, L1 101 m) * turn / 90 deg, replaced by param2 when given.
    a = math.radians(turn_deg)
    wps = [(0.0, 0.0), (0.0, 600.0), (600.0 * math.sin(a), 600.0 + 600.0 * math.cos(a))]
    model = L1Model(dt_s=0.01)
    for acc, want in ((0.0, expect_m), (20.0, 20.0), (130.0, 130.0)):
        track = _fly(wps, 0.0, model=model, acceptance_m=[0.0, acc, 0.0])
        k = int(np.argmax(track.active == 2))
        assert math.dist(track.xy[k], wps[1]) == pytest.approx(want, abs=U * model.dt_s + 0.01), (acc, want)


def test_bad_input_is_refused():
    with pytest.raises(ValueError):
        _fly([(0.0, 0.0)], 0.0)
    with pytest.raises(ValueError):
        fly_l1([(0.0, 0.0), (1.0, 1.0)], speed=0.0, bank_limit_deg=45.0, start_heading=0.0)
    with pytest.raises(ValueError):
        L1Model(period_s=0.0)
    grid = build_occupancy(parse_sim_scenario(_corner()).mission)
    with pytest.raises(ValueError):
        fit_waypoints(grid, [(0.0, 0.0), (1.0, 1.0)], [1], speed=U, bank_limit_deg=BANK, start_heading=0.0,
                      goal_free_m=50.0)


# -- the model against the simulated aircraft --------------------------------------------
def _corner(guidance: str = "l1") -> dict:
    # An L-shaped street 150 m wide (tests/lab/test_flown_corner.py's).
    return {
        "area": {"origin": {"lat": 33.2, "lon": -87.5}, "bounds_m": [0.0, 0.0, 1000.0, 1000.0], "cell_m": 25.0},
        "obstacles": {"rects_m": [[0.0, 0.0, 1000.0, 50.0], [0.0, 200.0, 750.0, 1000.0], [900.0, 50.0, 1000.0, 1000.0],
                                  [0.0, 50.0, 50.0, 200.0], [750.0, 950.0, 900.0, 1000.0]]},
        "agents": [{"x": 100.0, "y": 125.0, "heading_deg": 90.0}],
        "targets": [{"x": 825.0, "y": 875.0}],
        "sensor": {"clutter_rate": 0.0},
        "sim": {"guidance": guidance},
    }


def _sim_flight(data: dict, waypoints, acceptance=None, seconds: float = 90.0) -> np.ndarray:
    """The simulator's aircraft (LQR heading loop, L1 guidance) on the mission, every 0.25 s."""
    world = World(parse_sim_scenario(data), seed=1)
    world.set_mission(0, np.asarray(waypoints)[1:], acceptance_m=None if acceptance is None else acceptance[1:])
    out = [world.fleet.xy[0].copy()]
    for k in range(int(seconds * 4)):          # bounded: 4 samples per simulated second
        world.run_until((k + 1) * 0.25)
        out.append(world.fleet.xy[0].copy())
    return np.array(out)


def _distance_to(track, points) -> np.ndarray:
    """Distance from each of ``points`` (K, 2) to the polyline ``track`` (sampled densely)."""
    return np.min(np.hypot(*(points[:, None, :] - track[None, :, :]).transpose(2, 0, 1)), axis=1)


def test_the_model_flies_where_the_simulated_aircraft_flies():
    # A route with turns of 90, 135 and 60 degrees; compared until the last leg's end, where
    # both join the loiter after the last point (the simulator's 80 m WP_LOITER_RAD) from
    # three radii out, as ArduPlane does.
    wps = np.array([(100.0, 125.0), (700.0, 125.0), (700.0, 600.0), (350.0, 250.0), (350.0, 900.0)])
    model = fly_l1(wps, speed=U, bank_limit_deg=BANK, start_heading=math.pi / 2, model=L1Model(dt_s=0.05),
                   loiter_radius_m=80.0, loiter_time_s=10.0)
    sim = _sim_flight({**_corner(), "obstacles": {}}, wps, seconds=len(model.xy) * 0.05)
    dense = resample(model.xy, 1.0)
    dev = _distance_to(dense, sim[: int(len(model.xy) * 0.05 / 0.25)])
    # Measured: 3.5 m at most (the lag stands in for the LQR loop); the fit keeps 10 m off.
    assert dev.max() < 5.0 < FIT_MARGIN_M, dev.max()


# -- fitted waypoints ---------------------------------------------------------------------
def _corner_plan(model: str):
    sc = parse_sim_scenario(_corner())
    grid = build_occupancy(sc.mission)
    planner = StatPlanner(grid, PlannerConfig(path_model=model), workers=1)
    (plan,) = planner.plan(np.array([[100.0, 125.0]]), np.array([[825.0, 875.0]]), headings=[math.pi / 2],
                           turn_radius_m=[R], speeds=[U]).assignments
    return grid, plan


def _transit_hits(grid, xy, goal, free_m=150.0) -> int:
    """Samples inside blocked cells farther than ``free_m`` from the goal."""
    far = np.hypot(*(xy - goal).T) > free_m
    rc = grid.geometry.world_to_cell(xy[far])
    return int(grid.blocked[rc[:, 0], rc[:, 1]].sum())


def test_the_grid_corner_is_predicted_into_the_block_and_the_fitted_mission_is_flown_clear():
    grid, grid_plan = _corner_plan("grid")
    goal = np.array([825.0, 875.0])
    predicted = _fly(grid_plan.waypoints, math.pi / 2, acceptance_m=np.zeros(len(grid_plan.waypoints)))
    assert entries(grid, predicted, goal_xy=goal, goal_free_m=50.0).any()
    assert _transit_hits(grid, _sim_flight(_corner(), grid_plan.waypoints, np.zeros(len(grid_plan.waypoints))),
                         goal) > 0
    _, plan = _corner_plan("fitted")
    assert plan.source.startswith("fitted") and plan.flyable is True
    assert plan.flyability.cautions == ()          # clear with the margin: nothing to caution
    assert plan.acceptance_m.shape == (len(plan.waypoints),) and np.all(plan.acceptance_m <= 255)
    assert _transit_hits(grid, _sim_flight(_corner(), plan.waypoints, plan.acceptance_m), goal) == 0


def test_a_fit_that_cannot_clear_reports_the_leg_and_cell():
    # A wall right across the street ahead, closer than the turn radius: no chain point helps.
    data = _corner()
    data["obstacles"]["rects_m"].append([200.0, 50.0, 225.0, 200.0])
    grid = build_occupancy(parse_sim_scenario(data).mission)
    chain = np.array([(100.0, 125.0), (180.0, 125.0)])
    fit = fit_waypoints(grid, np.vstack([chain, [(300.0, 125.0)]]), [0, 2], speed=U, bank_limit_deg=BANK,
                        start_heading=math.pi / 2, goal_free_m=10.0)
    # The wall's cell at x = 200..225 m (col 8); the margin is crossed 10 m before it.
    assert not fit.clear and fit.entry_cell == (5, 8) and fit.entry_leg == 0
    assert fit.first_entry_s == pytest.approx((190.0 - 100.0) / U, abs=0.25) and fit.margin_m == FIT_MARGIN_M


def _random_map(seed: int, heading_deg: float) -> tuple[dict, np.ndarray, np.ndarray]:
    """A 2 x 1.5 km map of the paper's density (0.25 on 50 m cells), with the start and the
    goal at the free cells of its second and second-last columns nearest the middle row."""
    data = {
        "area": {"origin": {"lat": 33.2, "lon": -87.5}, "bounds_m": [0.0, 0.0, 2000.0, 1500.0], "cell_m": 50.0},
        "obstacles": {"random_density": 0.25, "seed": seed},
        "agents": [{"x": 75.0, "y": 725.0, "heading_deg": heading_deg}],
        "targets": [{"x": 1925.0, "y": 775.0}],
        "sensor": {"clutter_rate": 0.0},
        "sim": {"guidance": "l1"},
    }
    grid = build_occupancy(parse_sim_scenario(data).mission)
    ends = []
    for col in (1, grid.geometry.n_cols - 2):
        free = np.flatnonzero(~grid.blocked[:, col])
        row = int(free[np.argmin(np.abs(free - grid.geometry.n_rows // 2))])
        ends.append(grid.geometry.cell_to_world(np.array([[row, col]]))[0])
    data["agents"][0].update(x=float(ends[0][0]), y=float(ends[0][1]))
    data["targets"][0].update(x=float(ends[1][0]), y=float(ends[1][1]))
    return data, ends[0], ends[1]


# About one map in five has a mission the fit clears with its margin: the rest are filtered
# (a run in which none is cleared fails as unsatisfiable).
@settings(max_examples=10, deadline=None, suppress_health_check=[HealthCheck.too_slow, HealthCheck.filter_too_much])
@given(seed=st.integers(0, 10_000), heading_deg=st.floats(60.0, 120.0))
def test_a_mission_fitted_clear_is_flown_clear_on_random_maps(seed, heading_deg):
    """Property: on a random map of the paper's density, when the fit says the mission is
    clear with its margin, the simulated aircraft (LQR loop, L1 guidance) flies it without
    entering a blocked cell in transit (every 0.25 s sample farther than the safety record's
    150 m from the goal checked, up to its closest approach)."""
    data, start, goal = _random_map(seed, heading_deg)
    grid = build_occupancy(parse_sim_scenario(data).mission)
    rc = grid.geometry.world_to_cell(np.array([start, goal]))
    path = StatPlanner(grid, PlannerConfig(), workers=1).fields.path(rc[0], rc[1])
    # Maps that join no path, or whose mission no fit clears, are not what is tested
    # (hypothesis fails the test if it has to discard too many of them).
    assume(path.reachable)
    chain = path_to_waypoints(grid, path.cells, start_xy=start, end_xy=goal, prune=False)
    # As the planner fits it: passing within 25 m of the goal (half the acceptance radius).
    fit = fit_waypoints(grid, chain, sight_keep(grid, chain), speed=U, bank_limit_deg=BANK,
                        start_heading=math.radians(heading_deg), goal_free_m=50.0, arrive_m=25.0)
    assume(fit.clear)
    flown = _sim_flight(data, fit.waypoints, fit.acceptance_m, seconds=len(fit.track.xy) * fit.track.dt_s + 5.0)
    # Up to its closest approach to the goal, after which it circles there; in transit as
    # the simulator's safety record counts it: farther than 150 m from the target (the
    # approach's last turns, inside that, are flown less exactly than the model's).
    d = np.hypot(*(flown - goal).T)
    assert d.min() < 100.0, "the simulated aircraft did not reach the goal"
    assert _transit_hits(grid, flown[: int(np.argmin(d)) + 1], goal, free_m=STATION_M) == 0


# -- the fall-back without the margin, polished -------------------------------------------
def _paper_random_start() -> dict:
    """The bundled paper-random map with its agent 0 alone, flying to a target standing still."""
    import tomllib
    from pathlib import Path

    doc = tomllib.loads((Path(__file__).resolve().parents[2] / "scenarios" / "paper-random.toml").read_text())
    return {"area": doc["area"], "obstacles": doc["obstacles"], "agents": doc["agents"][:1],
            "targets": [{"x": 2700.0, "y": 200.0}], "sensor": {"clutter_rate": 0.0}, "sim": {"guidance": "l1"}}


def test_the_fit_without_the_margin_is_polished_off_the_cell_edges():
    # paper-random's agent 0 starts (100, 400) heading east on the corner of blocked cell
    # (7, 1), with (8, 3) above its line 50 m ahead and (7, 5) below it 150 m ahead: no fit
    # keeps the 10 m margin through that S-bend, and the fit without a margin flew along the
    # southern edge of (8, 3) (predicted 3 m off it; the simulated aircraft on it, 0.75 s
    # inside). Polished (two chain points inserted on its first leg), the fall-back is flown clear.
    data = _paper_random_start()
    grid = build_occupancy(parse_sim_scenario(data).mission)
    goal = np.array([2700.0, 200.0])
    planner = StatPlanner(grid, PlannerConfig(path_model="fitted"), workers=1)
    (plan,) = planner.plan(np.array([[100.0, 400.0]]), goal[None, :], headings=[math.pi / 2], turn_radius_m=[R],
                           speeds=[U]).assignments
    assert plan.source.startswith("fitted") and plan.flyable is True
    flown = _sim_flight(data, plan.waypoints, plan.acceptance_m, seconds=15.0)
    assert _transit_hits(grid, flown, goal) == 0
    # Flyable, but only inside the model's margin: the plan says so, with the leg and the
    # cell it passes nearest (one of the S-bend's two), and how near.
    (caution,) = plan.flyability.cautions
    assert caution.cell in ((8, 3), (7, 5)) and grid.blocked[caution.cell]
    assert f"from blocked cell {caution.cell}" in caution.reason and "10 m margin" in caution.reason
    d, cell, i = closest_approach(grid, plan_track(plan), goal_xy=goal, goal_free_m=50.0, margin_m=FIT_MARGIN_M)
    assert cell == caution.cell and 0.0 < d < FIT_MARGIN_M and caution.leg == int(plan_track(plan).active[i]) - 1
    assert planner.plan(np.array([[100.0, 400.0]]), goal[None, :], headings=[math.pi / 2], turn_radius_m=[R],
                        speeds=[U]).to_json()["assignments"][0]["caution"] == plan.flyability.caution_summary()


def plan_track(plan):
    """The predicted flight of a fitted plan (as the fit predicted it)."""
    return fly_l1(plan.waypoints, speed=U, bank_limit_deg=BANK, start_heading=math.pi / 2,
                  acceptance_m=plan.acceptance_m, goal_radius_m=25.0)


def test_the_closest_approach_to_a_blocked_cell_in_closed_form():
    # One blocked cell, x 50-100 m, y 50-100 m; a track along y = 44 m from x = 0 to 140 m.
    grid = OccupancyGrid.from_array(np.array([[0, 0, 0], [0, 1, 0], [0, 0, 0]], bool), cell_m=50.0)
    x = np.arange(0.0, 141.0, 1.0)
    line = FlownTrack(np.column_stack([x, np.full_like(x, 44.0)]), np.ones(len(x), int), 0.04)
    d, cell, i = closest_approach(grid, line, goal_xy=(1e4, 1e4), goal_free_m=1.0, margin_m=10.0)
    assert cell == (1, 1) and d == pytest.approx(6.0) and 50.0 <= x[i] <= 100.0
    # Past the corner the distance is the Euclidean one to the corner: at (104, 47), 5 m.
    corner = FlownTrack(np.array([[140.0, 47.0], [104.0, 47.0], [104.0, 30.0]]), np.ones(3, int), 1.0)
    d, cell, i = closest_approach(grid, corner, goal_xy=(1e4, 1e4), goal_free_m=1.0, margin_m=10.0)
    assert (d, cell, i) == (pytest.approx(5.0), (1, 1), 1)
    # Farther than the margin everywhere, or inside the goal's circle: nothing.
    assert closest_approach(grid, line, goal_xy=(1e4, 1e4), goal_free_m=1.0, margin_m=5.0) is None
    assert closest_approach(grid, line, goal_xy=(75.0, 44.0), goal_free_m=80.0, margin_m=10.0) is None


def test_polishing_keeps_a_fit_clear_and_brings_fewer_samples_near_the_cells():
    data = _paper_random_start()
    grid = build_occupancy(parse_sim_scenario(data).mission)
    goal = np.array([2700.0, 200.0])
    rc = grid.geometry.world_to_cell(np.array([[100.0, 400.0], goal]))
    path = StatPlanner(grid, PlannerConfig(), workers=1).fields.path(rc[0], rc[1])
    chain = path_to_waypoints(grid, path.cells, start_xy=(100.0, 400.0), end_xy=goal, prune=False)
    kw = dict(speed=U, bank_limit_deg=BANK, start_heading=math.pi / 2, goal_free_m=50.0, arrive_m=25.0)
    keep = sight_keep(grid, chain)
    assert not fit_waypoints(grid, chain, keep, **kw).clear             # not with the margin
    plain = fit_waypoints(grid, chain, keep, margin_m=0.0, **kw)
    polished = fit_waypoints(grid, chain, keep, margin_m=0.0, polish_margin_m=FIT_MARGIN_M, **kw)
    assert plain.clear and polished.clear

    def near(fit):
        return sum(int(entries(grid, fit.track, goal_xy=goal, goal_free_m=50.0, margin_m=m).sum())
                   for m in (2.5, 5.0, 7.5, 10.0))

    assert near(polished) < near(plain)
    np.testing.assert_array_equal(polished.waypoints, polished.waypoints.round())   # chain points: cell centres
