"""Cost fields: equal to per-pair A* exactly, and to an independent graph Dijkstra."""

import math

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from scipy.sparse import coo_matrix
from scipy.sparse.csgraph import dijkstra

from planner.astar import astar
from planner.cost_field import CostFieldCache, distance_field
from planner.grid import OccupancyGrid

MOVES = [(-1, -1), (-1, 0), (-1, 1), (0, -1), (0, 1), (1, -1), (1, 0), (1, 1)]


def reference_length(blocked, start, goal):
    """Dijkstra on an explicit directed graph built from the movement rules (scipy)."""
    rows, cols = blocked.shape
    idx = lambda r, c: r * cols + c  # noqa: E731
    src, dst, w = [], [], []
    for r in range(rows):
        for c in range(cols):
            if blocked[r, c] and (r, c) != tuple(start):
                continue  # a path is never in a blocked cell, except where it starts
            for dr, dc in MOVES:
                rr, cc = r + dr, c + dc
                if not (0 <= rr < rows and 0 <= cc < cols):
                    continue
                if blocked[rr, cc] and (rr, cc) != tuple(goal):
                    continue
                if dr and dc and (blocked[rr, c] or blocked[r, cc]):
                    continue
                src.append(idx(r, c))
                dst.append(idx(rr, cc))
                w.append(math.sqrt(2.0) if dr and dc else 1.0)
    n = rows * cols
    g = coo_matrix((w, (src, dst)), shape=(n, n)).tocsr()
    d = dijkstra(g, directed=True, indices=idx(*start))
    return d[idx(*goal)]


@st.composite
def grids_with_points(draw):
    rows = draw(st.integers(2, 18))
    cols = draw(st.integers(2, 18))
    density = draw(st.floats(0.0, 0.45))
    seed = draw(st.integers(0, 2**32 - 1))
    rng = np.random.default_rng(seed)
    blocked = rng.random((rows, cols)) < density
    n_a = draw(st.integers(1, 4))
    n_t = draw(st.integers(1, 4))
    cells = lambda n: np.stack([rng.integers(0, rows, n), rng.integers(0, cols, n)], axis=1)  # noqa: E731
    return blocked, cells(n_a), cells(n_t)


@settings(max_examples=150, deadline=None)
@given(grids_with_points())
def test_cost_matrix_equals_astar_and_graph_dijkstra(case):
    blocked, agents, targets = case
    grid = OccupancyGrid.from_array(blocked, cell_m=10.0)
    cost = CostFieldCache(grid, workers=1).cost_matrix(agents, targets)
    for i, a in enumerate(agents):
        for j, t in enumerate(targets):
            p = astar(grid, a, t)
            # Bit-identical, not merely close: both keep exact move counts.
            assert cost[i, j] == p.length_m
            ref = reference_length(blocked, a, t) * 10.0
            if math.isinf(ref):
                assert math.isinf(cost[i, j])
            else:
                assert cost[i, j] == pytest.approx(ref, rel=1e-12)
                # A* returned a legal path of the length it claims.
                steps = np.diff(p.cells, axis=0)
                assert np.all(np.abs(steps).max(axis=1) == 1)
                diag = int(np.sum(np.all(steps != 0, axis=1)))
                assert (len(steps) - diag, diag) == (p.n_straight, p.n_diagonal)


@settings(max_examples=80, deadline=None)
@given(grids_with_points())
def test_paths_read_off_fields_are_shortest_and_legal(case):
    blocked, agents, targets = case
    grid = OccupancyGrid.from_array(blocked)
    cache = CostFieldCache(grid, workers=1)
    cost = cache.cost_matrix(agents, targets)
    for i, a in enumerate(agents):
        for j, t in enumerate(targets):
            p = cache.path(a, t)
            assert p.length_m == cost[i, j]
            if not p.reachable:
                continue
            assert tuple(p.cells[0]) == tuple(a) and tuple(p.cells[-1]) == tuple(t)
            inner = p.cells[1:-1]
            assert not blocked[inner[:, 0], inner[:, 1]].any()
            for (r, c), (rr, cc) in zip(p.cells[:-1], p.cells[1:]):
                if r != rr and c != cc:
                    assert not blocked[rr, c] and not blocked[r, cc], "corner cut"


def test_fields_are_reused_for_targets_that_did_not_move():
    rng = np.random.default_rng(4)
    blocked = rng.random((60, 60)) < 0.2
    grid = OccupancyGrid.from_array(blocked)
    agents = np.array([[5, 0], [30, 0], [55, 0]])
    blocked[agents[:, 0], agents[:, 1]] = False
    grid = OccupancyGrid.from_array(blocked)
    targets = np.array([[10, 59], [30, 59], [50, 59]])
    cache = CostFieldCache(grid, workers=1)
    first = cache.cost_matrix(agents, targets)
    assert cache.fields_computed == 3
    moved = targets.copy()
    moved[1] = [31, 58]
    second = cache.cost_matrix(agents, moved)
    assert cache.fields_computed == 4 and cache.fields_reused == 2
    np.testing.assert_array_equal(second[:, [0, 2]], first[:, [0, 2]])
    fresh = CostFieldCache(grid, workers=1).cost_matrix(agents, moved)
    np.testing.assert_array_equal(second, fresh)
    assert len(cache) == 3  # the field of the old cell was dropped


def test_early_exit_field_is_regrown_for_an_agent_beyond_it():
    grid = OccupancyGrid.from_array(np.zeros((50, 50), dtype=bool))
    cache = CostFieldCache(grid, workers=1)
    near = cache.cost_matrix([[25, 27]], [[25, 25]])
    assert near[0, 0] == 2.0
    f = distance_field(grid, (25, 25), goals=[[25, 27]])
    assert not f.complete and f.n_straight[0, 0] == -1  # early exit left far cells unsettled
    far = cache.cost_matrix([[0, 0]], [[25, 25]])
    assert far[0, 0] == pytest.approx(25 * math.sqrt(2.0))


def test_threaded_fields_equal_serial():
    rng = np.random.default_rng(8)
    blocked = rng.random((80, 80)) < 0.25
    grid = OccupancyGrid.from_array(blocked)
    agents = np.stack([rng.integers(0, 80, 10), np.zeros(10, int)], axis=1)
    targets = np.stack([rng.integers(0, 80, 10), np.full(10, 79)], axis=1)
    a = CostFieldCache(grid, workers=1).cost_matrix(agents, targets)
    b = CostFieldCache(grid, workers=2).cost_matrix(agents, targets)
    np.testing.assert_array_equal(a, b)
