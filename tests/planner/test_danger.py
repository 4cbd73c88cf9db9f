"""Danger zones: closed-form detours, the weighted field against scipy's Dijkstra, pruning that
adds no danger, the schema's refusals, and plans without zones unchanged bit for bit."""

import copy
import math
from pathlib import Path

import numpy as np
import pytest
from scipy.sparse import coo_matrix
from scipy.sparse.csgraph import dijkstra

from gcs.scenario import load_scenario, parse_scenario
from planner import _grid_search as k
from planner.astar import astar
from planner.cost_field import CostFieldCache, distance_field
from planner.danger import DangerMap, DangerMeter, polyline_danger, zone_mask
from planner.grid import OccupancyGrid, polygon_cells, rect_cells
from planner.mission import DangerZone, PlannerConfig
from planner.schema import ScenarioError
from planner.stat import StatPlanner
from planner.waypoints import path_to_waypoints

ROOT = Path(__file__).parents[2]
MOVES = [(-1, -1), (-1, 0), (-1, 1), (0, -1), (0, 1), (1, -1), (1, 0), (1, 1)]
SQRT2 = math.sqrt(2.0)


def move_cost(diag, pu, pv):
    """The planner's move cost, written out: length x (1 + mean of the two cells' penalties)."""
    return (SQRT2 if diag else 1.0) * (1.0 + 0.5 * (pu + pv))


def reference_costs(blocked, penalty, start, goal=None):
    """Least costs from ``start`` by scipy's Dijkstra on an explicit directed graph of the
    movement rules (a path is never in a blocked cell, except where it starts and ends)."""
    rows, cols = blocked.shape
    idx = lambda r, c: r * cols + c  # noqa: E731
    src, dst, w = [], [], []
    for r in range(rows):
        for c in range(cols):
            if blocked[r, c] and (r, c) != tuple(start):
                continue
            for dr, dc in MOVES:
                rr, cc = r + dr, c + dc
                if not (0 <= rr < rows and 0 <= cc < cols):
                    continue
                if blocked[rr, cc] and (goal is None or (rr, cc) != tuple(goal)):
                    continue
                if dr and dc and (blocked[rr, c] or blocked[r, cc]):
                    continue
                src.append(idx(r, c))
                dst.append(idx(rr, cc))
                w.append(move_cost(bool(dr and dc), penalty[r, c], penalty[rr, cc]))
    n = rows * cols
    g = coo_matrix((w, (src, dst)), shape=(n, n)).tocsr()
    return dijkstra(g, directed=True, indices=idx(*start)).reshape(rows, cols)


def corridor(zone_rows=range(1, 4)):
    """5 x 11 cells of 10 m, no obstacles; a zone in column 5 over ``zone_rows``."""
    grid = OccupancyGrid.from_array(np.zeros((5, 11), dtype=bool), cell_m=10.0)
    cells = tuple((r, 5) for r in zone_rows)
    return grid, cells


# -- closed forms ---------------------------------------------------------------------------
AROUND = 6 + 4 * SQRT2      # (2, 0) -> (4, 5) -> (2, 10): 2 diagonals and 3 straights each way
THRESHOLD = AROUND - 10     # through costs 10 + p: it pays to go round when p > 4 sqrt(2) - 4


@pytest.mark.parametrize("cost_per_m, weight", [(1.0, 1.0), (1.6, 1.0), (1.7, 1.0), (2.0, 1.0), (1.0, 2.0),
                                                (0.5, 3.0), (10.0, 0.1)])
def test_corridor_goes_round_when_cheaper(cost_per_m, weight):
    grid, cells = corridor()
    zone = DangerZone(id="z", cost_per_m=cost_per_m, cells=cells)
    planner = StatPlanner(grid, PlannerConfig(danger_weight=weight), danger=(zone,))
    p = weight * cost_per_m
    agent, target = grid.geometry.cell_to_world(np.array([[2, 0], [2, 10]]))
    cost = planner.cost_matrix([agent], [target])[0, 0]
    (plan,) = planner.paths([agent], [target], [(0, 0)])
    path = plan.path
    through = any(tuple(c) in cells for c in path.cells)
    if p < THRESHOLD:
        assert cost == pytest.approx((10 + p) * 10.0, rel=1e-12)
        assert through and path.length_m == pytest.approx(100.0, rel=1e-15)
        assert (path.n_straight, path.n_diagonal) == (10, 0)
    else:
        assert cost == pytest.approx(AROUND * 10.0, rel=1e-12)
        assert not through and path.length_m == pytest.approx(AROUND * 10.0, rel=1e-15)
        assert (path.n_straight, path.n_diagonal) == (6, 4)
    assert path.cost_m == pytest.approx(cost, rel=1e-12)
    # A* with the same penalty finds the same cost.
    a = astar(grid, (2, 0), (2, 10), penalty=planner.penalty)
    assert a.cost_m == pytest.approx(cost, rel=1e-12) and a.length_m == pytest.approx(path.length_m, rel=1e-12)
    # The mission flies no more danger than the cell chain.
    chain = path_to_waypoints(grid, path.cells, start_xy=agent, end_xy=target, prune=False)
    assert polyline_danger(grid.geometry, planner.penalty, plan.waypoints) <= \
        polyline_danger(grid.geometry, planner.penalty, chain) + 1e-9


def test_zone_across_the_whole_way_is_crossed():
    """Not an obstacle: nothing else reaches, so the path goes through, at its cost."""
    grid, cells = corridor(range(5))
    zone = DangerZone(id="wall", cost_per_m=100.0, cells=cells)
    planner = StatPlanner(grid, danger=(zone,))
    agent, target = grid.geometry.cell_to_world(np.array([[2, 0], [2, 10]]))
    plan = planner.plan([agent], [target])
    assert plan.cost[0, 0] == pytest.approx((10 + 100.0) * 10.0, rel=1e-12)
    assert len(plan.assignments) == 1 and plan.assignments[0].path.length_m == pytest.approx(100.0)
    # A blocked wall with one gap, the gap in the zone: through the gap.
    blocked = np.zeros((5, 11), dtype=bool)
    blocked[:, 5] = True
    blocked[4, 5] = False
    walled = OccupancyGrid.from_array(blocked, cell_m=10.0)
    gap = StatPlanner(walled, danger=(DangerZone(id="gap", cost_per_m=50.0, cells=((4, 5),)),))
    plan = gap.plan([agent], [target])
    assert (4, 5) in {tuple(c) for c in plan.assignments[0].path.cells}
    assert np.isfinite(plan.cost[0, 0])


def test_assignment_sees_the_danger():
    """One agent between two targets at equal distance: it takes the one with no zone on the way."""
    grid = OccupancyGrid.from_array(np.zeros((11, 11), dtype=bool), cell_m=10.0)
    zone = DangerZone(id="west", cost_per_m=1.0, cells=tuple((r, 2) for r in range(11)))
    agent, west, east = grid.geometry.cell_to_world(np.array([[5, 5], [5, 0], [5, 10]]))
    assert StatPlanner(grid).cost_matrix([agent], [west, east]).tolist() == [[50.0, 50.0]]
    plan = StatPlanner(grid, danger=(zone,)).plan([agent], [west, east])
    assert plan.cost[0].tolist() == pytest.approx([60.0, 50.0], rel=1e-12)
    assert [(a.agent, a.target) for a in plan.assignments] == [(0, 1)]


def test_time_window_counts_at_plan_time():
    grid, cells = corridor()
    zone = DangerZone(id="later", cost_per_m=3.0, cells=cells, t_start=10.0, t_end=20.0)
    planner = StatPlanner(grid, danger=(zone,))
    agent, target = grid.geometry.cell_to_world(np.array([[2, 0], [2, 10]]))
    costs = {}
    for t in (0.0, 9.99, 10.0, 19.99, 20.0, 50.0):
        planner.set_time(t)
        costs[t] = planner.cost_matrix([agent], [target])[0, 0]
    assert costs[0.0] == costs[9.99] == costs[20.0] == costs[50.0] == 100.0
    assert costs[10.0] == costs[19.99] == pytest.approx(AROUND * 10.0, rel=1e-12)


# -- the weighted field against an independent Dijkstra -----------------------------------
def random_case(seed):
    rng = np.random.default_rng(seed)
    rows, cols = int(rng.integers(2, 16)), int(rng.integers(2, 16))
    blocked = rng.random((rows, cols)) < rng.uniform(0.0, 0.4)
    penalty = np.where(rng.random((rows, cols)) < rng.uniform(0.1, 0.8), rng.uniform(0.0, 4.0, (rows, cols)), 0.0)
    return rng, OccupancyGrid.from_array(blocked, cell_m=float(rng.choice([1.0, 7.5, 50.0]))), penalty


@pytest.mark.parametrize("seed", range(12))
def test_weighted_field_equals_scipy_dijkstra(seed):
    rng, grid, penalty = random_case(seed)
    rows, cols = grid.shape
    src = (int(rng.integers(rows)), int(rng.integers(cols)))       # may be blocked (a target on one)
    f = distance_field(grid, src, penalty=penalty)
    ref = reference_costs(grid.blocked, penalty, src)
    reached = np.isfinite(ref)
    assert np.array_equal(np.isfinite(f.cost), reached)
    np.testing.assert_allclose(f.cost[reached], ref[reached], rtol=1e-12, atol=0)
    assert np.array_equal(f.n_straight >= 0, reached)
    # Every cell's path, read off the links, costs what the field says and has its move counts.
    for r, c in np.argwhere(reached):
        cells = k.weighted_path(grid.cells_u8, penalty, f.n_straight, f.n_diagonal, f.cost, f.next_cell,
                                int(r), int(c), *src)
        assert tuple(cells[0]) == (r, c) and tuple(cells[-1]) == src
        steps = np.abs(np.diff(cells, axis=0))
        assert steps.max(initial=0) <= 1
        diag = (steps.sum(axis=1) == 2)
        assert (int((~diag).sum()), int(diag.sum())) == (f.n_straight[r, c], f.n_diagonal[r, c])
        total = sum(move_cost(bool(d), penalty[tuple(a)], penalty[tuple(b)]) for d, a, b in
                    zip(diag, cells[:-1], cells[1:]))
        assert total == pytest.approx(f.cost[r, c], rel=1e-12)


@pytest.mark.parametrize("seed", range(12))
def test_cost_matrix_and_astar_equal_scipy_with_blocked_ends(seed):
    """Agents and targets anywhere (blocked cells too), early exit: the matrix, the paths and A*
    all give the reference's least costs."""
    rng, grid, penalty = random_case(100 + seed)
    rows, cols = grid.shape
    cell = lambda n: np.stack([rng.integers(0, rows, n), rng.integers(0, cols, n)], axis=1)  # noqa: E731
    agents, targets = cell(int(rng.integers(1, 5))), cell(int(rng.integers(1, 5)))
    cache = CostFieldCache(grid, workers=1, penalty=penalty)
    matrix = cache.cost_matrix(agents, targets)
    for i, a in enumerate(agents):
        for j, t in enumerate(targets):
            ref = reference_costs(grid.blocked, penalty, tuple(a), tuple(t))[tuple(t)] * grid.geometry.cell_m
            if not np.isfinite(ref):
                assert matrix[i, j] == np.inf
                continue
            assert matrix[i, j] == pytest.approx(ref, rel=1e-12)
            path = cache.path(a, t)
            assert path.cost_m == pytest.approx(ref, rel=1e-12)
            assert tuple(path.cells[0]) == tuple(a) and tuple(path.cells[-1]) == tuple(t)
            assert astar(grid, a, t, penalty=penalty).cost_m == pytest.approx(ref, rel=1e-12)


@pytest.mark.parametrize("seed", range(6))
def test_zero_penalty_gives_the_lengths(seed):
    rng, grid, _ = random_case(200 + seed)
    rows, cols = grid.shape
    agents = np.stack([rng.integers(0, rows, 3), rng.integers(0, cols, 3)], axis=1)
    targets = np.stack([rng.integers(0, rows, 3), rng.integers(0, cols, 3)], axis=1)
    plain = CostFieldCache(grid, workers=1).cost_matrix(agents, targets)
    zero = CostFieldCache(grid, workers=1, penalty=np.zeros(grid.shape)).cost_matrix(agents, targets)
    np.testing.assert_allclose(zero, plain, rtol=1e-12)
    assert np.array_equal(np.isinf(zero), np.isinf(plain))


# -- waypoints ------------------------------------------------------------------------------
def test_pruning_does_not_cut_the_zone_corner():
    """The chain goes round the zone's corner; plain pruning would cut across it."""
    grid = OccupancyGrid.from_array(np.zeros((8, 12), dtype=bool), cell_m=10.0)
    zone = DangerZone(id="z", cost_per_m=5.0, rect=(40.0, 30.0, 80.0, 80.0))   # cols 4-7, rows 3-7
    planner = StatPlanner(grid, danger=(zone,))
    agent, target = grid.geometry.cell_to_world(np.array([[6, 0], [6, 11]]))
    (plan,) = planner.paths([agent], [target], [(0, 0)])
    assert not any(zone_mask(grid.geometry, zone)[tuple(c)] for c in plan.path.cells)
    plain = path_to_waypoints(grid, plan.path.cells, start_xy=agent, end_xy=target)
    pen = planner.penalty
    assert polyline_danger(grid.geometry, pen, plain) > 0          # what the plain pruning would fly
    assert polyline_danger(grid.geometry, pen, plan.waypoints) == 0.0
    assert len(plan.waypoints) <= len(plan.path.cells)


@pytest.mark.parametrize("seed", range(10))
def test_pruned_waypoints_fly_no_more_danger_than_the_chain(seed):
    rng, grid, penalty = random_case(300 + seed)
    rows, cols = grid.shape
    free = np.argwhere(~grid.blocked)
    if len(free) < 2:
        return
    a, t = free[rng.choice(len(free), 2, replace=False)]
    path = CostFieldCache(grid, workers=1, penalty=penalty).path(a, t)
    if not path.reachable:
        return
    geom = grid.geometry
    # Exact ends anywhere in their cells, as the planner gets them.
    start = geom.cell_to_world(a) + rng.uniform(-0.49, 0.49, 2) * geom.cell_m
    end = geom.cell_to_world(t) + rng.uniform(-0.49, 0.49, 2) * geom.cell_m
    chain = path_to_waypoints(grid, path.cells, start_xy=start, end_xy=end, prune=False)
    pruned = path_to_waypoints(grid, path.cells, start_xy=start, end_xy=end, penalty=penalty)
    scale = 1.0 + polyline_danger(geom, penalty, chain)
    assert polyline_danger(geom, penalty, pruned) <= polyline_danger(geom, penalty, chain) + 1e-9 * scale
    assert np.allclose(pruned[0], chain[0]) and np.allclose(pruned[-1], chain[-1])


def test_segment_danger_closed_forms():
    pen = np.zeros((4, 6))
    pen[1:3, 2:4] = 2.0        # a 2 x 2 block of cells, penalty 2
    assert k.segment_danger(pen, 0.5, 1.5, 5.5, 1.5) == pytest.approx(2.0 * 2.0)       # straight through
    assert k.segment_danger(pen, 1.0, 0.0, 5.0, 4.0) == pytest.approx(2.0 * 2 * SQRT2)  # cells (1, 2), (2, 3)
    assert k.segment_danger(pen, 0.0, 0.0, 4.0, 4.0) == pytest.approx(2.0 * SQRT2)      # only (2, 2)
    assert k.segment_danger(pen, 0.5, 3.5, 5.5, 3.5) == 0.0                            # above it
    # Along its edge: counted with the larger of the two cells (conservative).
    assert k.segment_danger(pen, 0.0, 3.0, 6.0, 3.0) == pytest.approx(2.0 * 2.0)
    assert k.segment_danger(pen, 2.5, 0.0, 2.5, 0.0) == 0.0


# -- zones on the grid ----------------------------------------------------------------------
@pytest.mark.parametrize("seed", range(5))
def test_polygon_of_a_rectangle_is_the_rectangle(seed):
    rng = np.random.default_rng(seed)
    grid = OccupancyGrid.from_array(np.zeros((20, 30), dtype=bool), cell_m=25.0)
    geom = grid.geometry
    for _ in range(20):
        # Half the corners on cell lines, to test the edge rule.
        x = np.sort(rng.choice([rng.uniform(0, 750), 25.0 * rng.integers(0, 31)], 2))
        y = np.sort(rng.choice([rng.uniform(0, 500), 25.0 * rng.integers(0, 21)], 2))
        if not (x[0] < x[1] and y[0] < y[1]):
            continue
        rect = (x[0], y[0], x[1], y[1])
        want = np.zeros(geom.shape, dtype=bool)
        rows, cols = rect_cells(geom, rect)
        want[rows, cols] = True
        poly = [(x[0], y[0]), (x[1], y[0]), (x[1], y[1]), (x[0], y[1])]
        assert np.array_equal(polygon_cells(geom, poly), want)
        assert np.array_equal(polygon_cells(geom, poly[::-1]), want)


def test_triangle_cells_by_hand():
    grid = OccupancyGrid.from_array(np.zeros((4, 4), dtype=bool), cell_m=1.0)
    # The triangle (0,0), (4,0), (0,4): the cells below the anti-diagonal; the diagonal
    # only touches the corners of the cells above it.
    mask = polygon_cells(grid.geometry, [(0, 0), (4, 0), (0, 4)])
    want = np.array([[r + c <= 3 for c in range(4)] for r in range(4)])
    assert np.array_equal(mask, want)


def test_danger_meter_and_penalty():
    grid = OccupancyGrid.from_array(np.zeros((10, 10), dtype=bool), cell_m=10.0)
    zones = (DangerZone(id="a", cost_per_m=2.0, rect=(30.0, 0.0, 50.0, 100.0)),
             DangerZone(id="b", cost_per_m=0.5, rect=(40.0, 0.0, 60.0, 100.0), t_start=100.0, t_end=200.0))
    dmap = DangerMap(grid.geometry, zones)
    assert dmap.penalty(dmap.active(0.0), 0.0) is None
    assert dmap.penalty((), 1.0) is None
    pen = dmap.penalty(dmap.active(150.0), 2.0)
    assert pen[0, 3] == 4.0 and pen[0, 4] == 5.0 and pen[0, 5] == 1.0 and pen[0, 6] == 0.0
    meter = DangerMeter(grid.geometry, zones, 2)
    xy0, xy1 = np.array([[5.0, 55.0], [5.0, 5.0]]), np.array([[95.0, 55.0], [5.0, 95.0]])
    meter.add(50.0, xy0, xy1, np.array([True, True]))      # only "a" is active
    meter.add(150.0, xy0, xy1, np.array([True, False]))    # both; agent 1 is dead
    m = meter.metrics()
    assert m["zones"] == ["a", "b"]
    assert m["inside_m"] == [[40.0, 20.0], [0.0, 0.0]]
    assert m["cost_m"] == [90.0, 0.0] and m["cost_total_m"] == 90.0 and m["inside_total_m"] == 60.0


# -- no zones: nothing changes --------------------------------------------------------------
@pytest.mark.parametrize("seed", range(4))
def test_no_active_zone_is_bit_identical(seed):
    rng = np.random.default_rng(seed)
    blocked = rng.random((40, 60)) < 0.25
    grid = OccupancyGrid.from_array(blocked, cell_m=50.0)
    geom = grid.geometry
    free = np.argwhere(~blocked)
    agents = geom.cell_to_world(free[rng.choice(len(free), 4, replace=False)])
    targets = geom.cell_to_world(free[rng.choice(len(free), 5, replace=False)])
    zone = DangerZone(id="z", cost_per_m=2.0, rect=(900.0, 500.0, 1500.0, 1500.0), t_start=100.0)
    kw = dict(headings=np.zeros(4), turn_radius_m=np.full(4, 64.0), speeds=np.full(4, 25.0))
    for path_model in ("grid", "fitted"):
        cfg = PlannerConfig(path_model=path_model)
        ref = StatPlanner(grid, cfg, workers=1).plan(agents, targets, **kw)
        for planner in (StatPlanner(grid, cfg, workers=1, danger=(zone,)),            # not active at 0
                        StatPlanner(grid, PlannerConfig(path_model=path_model, danger_weight=0.0), workers=1,
                                    danger=(zone,))):
            if planner.config.danger_weight == 0.0:
                planner.set_time(150.0)
            assert planner.penalty is None
            plan = planner.plan(agents, targets, **kw)
            assert np.array_equal(plan.cost, ref.cost)
            assert [(a.agent, a.target) for a in plan.assignments] == [(a.agent, a.target) for a in ref.assignments]
            for a, b in zip(plan.assignments, ref.assignments):
                assert np.array_equal(a.waypoints, b.waypoints) and np.array_equal(a.path.cells, b.path.cells)
                assert a.path.length_m == b.path.length_m and a.path.cost_m is None
                assert (a.acceptance_m is None) == (b.acceptance_m is None)
                if a.acceptance_m is not None:
                    assert np.array_equal(a.acceptance_m, b.acceptance_m)


def test_fitted_paths_with_a_zone():
    """The fitted path model fits the least-cost chain: it plans, and its waypoints are chain points."""
    sc = load_scenario(ROOT / "scenarios" / "danger-corridor.toml")
    from planner.grid import build_occupancy

    grid = build_occupancy(sc.mission)
    mission = sc.mission
    planner = StatPlanner(grid, PlannerConfig(path_model="fitted"), workers=1, danger=mission.danger)
    agents = np.array([[a.x, a.y] for a in mission.agents])
    targets = np.array([[t.x, t.y] for t in mission.targets])
    plan = planner.plan(agents, targets, headings=[a.heading_rad for a in mission.agents],
                        turn_radius_m=[a.turn_radius_m for a in mission.agents],
                        speeds=[a.speed for a in mission.agents])
    assert len(plan.assignments) == 4
    for ap in plan.assignments:
        assert ap.source == "fitted" and ap.acceptance_m is not None
        chain = path_to_waypoints(grid, ap.path.cells, start_xy=agents[ap.agent], end_xy=targets[ap.target],
                                  prune=False)
        assert all(np.isclose(chain, w).all(axis=1).any() for w in ap.waypoints)


def test_bundled_corridor_plans_round_the_zone():
    """scenarios/danger-corridor.toml: with the zone the middle agents' first missions keep out of it
    (at a few per cent more length); with danger_weight 0 they cross it."""
    from gcs.plan_preview import initial_plan

    sc = load_scenario(ROOT / "scenarios" / "danger-corridor.toml")
    off = parse_scenario({**copy.deepcopy(sc.source), "planner": {**sc.source["planner"], "danger_weight": 0.0}})
    geom = sc.mission.area.grid
    mask = np.ascontiguousarray(zone_mask(geom, sc.mission.danger[0]), dtype=float)
    on_plan, off_plan = initial_plan(sc, workers=1).plan, initial_plan(off, workers=1).plan
    inside_on = sum(polyline_danger(geom, mask, a.waypoints) for a in on_plan.assignments)
    inside_off = sum(polyline_danger(geom, mask, a.waypoints) for a in off_plan.assignments)
    assert inside_off > 800.0 and inside_on <= 0.2 * inside_off
    length = lambda p: sum(np.hypot(*np.diff(a.waypoints, axis=0).T).sum() for a in p.assignments)  # noqa: E731
    assert length(on_plan) <= 1.15 * length(off_plan)


# -- the schema -----------------------------------------------------------------------------
BASE = {"area": {"origin": {"lat": 33.0, "lon": -87.0}, "bounds_m": [0.0, 0.0, 1000.0, 500.0], "cell_m": 50.0},
        "agents": [{"x": 100.0, "y": 100.0}], "targets": [{"x": 900.0, "y": 400.0}]}


def with_danger(*zones, planner=None):
    doc = copy.deepcopy(BASE)
    doc["danger"] = [dict(z) for z in zones]
    if planner is not None:
        doc["planner"] = planner
    return doc


def test_zones_arrive_typed():
    sc = parse_scenario(with_danger({"rect": [100.0, 0.0, 300.0, 500.0], "cost_per_m": 2},
                                    {"polygon": [[0, 0], [1000, 0], [500, 500]], "cost_per_m": 0.5,
                                     "t_start": 10, "t_end": 60, "id": "radar"},
                                    {"cells": [[0, 0], [9, 19]], "cost_per_m": 1.0}))
    a, b, c = sc.mission.danger
    assert (a.id, a.rect, a.cost_per_m, a.t_start, a.t_end) == ("d1", (100.0, 0.0, 300.0, 500.0), 2.0, 0.0, 1e9)
    assert (b.id, b.polygon, b.t_start, b.t_end) == ("radar", ((0.0, 0.0), (1000.0, 0.0), (500.0, 500.0)), 10.0, 60.0)
    assert (c.id, c.cells) == ("d3", ((0, 0), (9, 19)))
    assert sc.planner.danger_weight == 1.0
    assert parse_scenario(copy.deepcopy(BASE)).mission.danger == ()
    # The simulator reads the same file.
    from vehicle_sim.scenario import parse_sim_scenario

    assert len(parse_sim_scenario(with_danger({"cells": [[1, 1]], "cost_per_m": 1.0})).mission.danger) == 1


@pytest.mark.parametrize("zone, key", [
    ({"rect": [100.0, 0.0, 300.0, 500.0]}, "danger[0].cost_per_m"),
    ({"rect": [100.0, 0.0, 300.0, 500.0], "cost_per_m": 0.0}, "danger[0].cost_per_m"),
    ({"rect": [100.0, 0.0, 300.0, 500.0], "cost_per_m": -1.0}, "danger[0].cost_per_m"),
    ({"rect": [100.0, 0.0, 300.0, 500.0], "cost_per_m": float("nan")}, "danger[0].cost_per_m"),
    ({"rect": [100.0, 0.0, 300.0, 500.0], "cost_per_m": float("inf")}, "danger[0].cost_per_m"),
    ({"rect": [100.0, 0.0, 300.0, 500.0], "cost_per_m": "high"}, "danger[0].cost_per_m"),
    ({"rect": [100.0, 0.0, 1300.0, 500.0], "cost_per_m": 1.0}, "danger[0].rect"),
    ({"rect": [-10.0, 0.0, 300.0, 500.0], "cost_per_m": 1.0}, "danger[0].rect"),
    ({"rect": [300.0, 0.0, 100.0, 500.0], "cost_per_m": 1.0}, "danger[0].rect"),
    ({"rect": [100.0, 0.0, 300.0], "cost_per_m": 1.0}, "danger[0].rect"),
    ({"rect": [100.0, 0.0, float("nan"), 500.0], "cost_per_m": 1.0}, "danger[0].rect[2]"),
    ({"polygon": [[0, 0], [100, 0]], "cost_per_m": 1.0}, "danger[0].polygon"),
    ({"polygon": [[0, 0], [100, 0], [100, 900]], "cost_per_m": 1.0}, "danger[0].polygon[2]"),
    ({"polygon": [[0, 0], [100, 0], [200, 0]], "cost_per_m": 1.0}, "danger[0].polygon"),
    ({"cells": [[10, 0]], "cost_per_m": 1.0}, "danger[0].cells[0]"),
    ({"cells": [], "cost_per_m": 1.0}, "danger[0].cells"),
    ({"cells": [[1.5, 0]], "cost_per_m": 1.0}, "danger[0].cells[0][0]"),
    ({"cost_per_m": 1.0}, "danger[0]"),
    ({"rect": [100.0, 0.0, 300.0, 500.0], "cells": [[1, 1]], "cost_per_m": 1.0}, "danger[0]"),
    ({"cells": [[1, 1]], "cost_per_m": 1.0, "t_start": 50.0, "t_end": 50.0}, "danger[0].t_end"),
    ({"cells": [[1, 1]], "cost_per_m": 1.0, "t_start": -1.0}, "danger[0].t_start"),
    ({"cells": [[1, 1]], "cost_per_m": 1.0, "costs_per_m": 2.0}, "danger[0].costs_per_m"),
    ({"cells": [[1, 1]], "cost_per_m": 1.0, "id": ""}, "danger[0].id"),
])
def test_bad_zones_are_refused_by_key(zone, key):
    with pytest.raises(ScenarioError) as err:
        parse_scenario(with_danger(zone))
    assert err.value.key == key, str(err.value)


def test_bad_weight_and_duplicate_ids_are_refused():
    with pytest.raises(ScenarioError) as err:
        parse_scenario(with_danger({"cells": [[1, 1]], "cost_per_m": 1.0}, planner={"danger_weight": -0.5}))
    assert err.value.key == "planner.danger_weight"
    with pytest.raises(ScenarioError) as err:
        parse_scenario(with_danger({"cells": [[1, 1]], "cost_per_m": 1.0},
                                   {"cells": [[2, 2]], "cost_per_m": 1.0, "id": "d1"}))
    assert err.value.key == "danger[1].id"
    with pytest.raises(ScenarioError) as err:
        doc = copy.deepcopy(BASE)
        doc["danger"] = {"cells": [[1, 1]], "cost_per_m": 1.0}      # [danger], not [[danger]]
        parse_scenario(doc)
    assert err.value.key == "danger"
