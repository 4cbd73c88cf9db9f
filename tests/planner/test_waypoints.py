"""Waypoints: pruned segments never touch a blocked cell (checked exactly, independently)."""

import numpy as np
from hypothesis import given, settings
from hypothesis import strategies as st

from planner.cost_field import CostFieldCache
from planner.grid import OccupancyGrid
from planner.waypoints import path_to_waypoints, segment_clear


def segment_hits_closed_square(p0, p1, x0, y0, x1, y1):
    """Liang-Barsky clipping of a segment against the closed box [x0,x1]x[y0,y1]."""
    t0, t1 = 0.0, 1.0
    d = (p1[0] - p0[0], p1[1] - p0[1])
    for p, q in ((-d[0], p0[0] - x0), (d[0], x1 - p0[0]), (-d[1], p0[1] - y0), (d[1], y1 - p0[1])):
        if p == 0.0:
            if q < 0.0:
                return False
        else:
            t = q / p
            if p < 0:
                t0 = max(t0, t)
            else:
                t1 = min(t1, t)
            if t0 > t1:
                return False
    return True


def touched_blocked(grid, p0, p1, allowed):
    g = grid.geometry
    out = []
    for r, c in zip(*np.nonzero(grid.blocked)):
        if (r, c) in allowed:
            continue
        x0, y0 = g.xmin + c * g.cell_m, g.ymin + r * g.cell_m
        if segment_hits_closed_square(p0, p1, x0, y0, x0 + g.cell_m, y0 + g.cell_m):
            out.append((r, c))
    return out


@st.composite
def planning_cases(draw):
    rows, cols = draw(st.integers(3, 25)), draw(st.integers(3, 25))
    rng = np.random.default_rng(draw(st.integers(0, 2**32 - 1)))
    blocked = rng.random((rows, cols)) < draw(st.floats(0.0, 0.4))
    a = (int(rng.integers(rows)), int(rng.integers(cols)))
    t = (int(rng.integers(rows)), int(rng.integers(cols)))
    blocked[a] = False
    off_a = rng.uniform(-0.45, 0.45, 2)
    off_t = rng.uniform(-0.45, 0.45, 2)
    return blocked, a, t, off_a, off_t


@settings(max_examples=150, deadline=None)
@given(planning_cases())
def test_pruned_segments_never_touch_blocked_cells(case):
    blocked, a, t, off_a, off_t = case
    grid = OccupancyGrid.from_array(blocked, cell_m=20.0, xmin=-100.0, ymin=50.0)
    g = grid.geometry
    path = CostFieldCache(grid, workers=1).path(a, t)
    if not path.reachable:
        return
    start = g.cell_to_world(np.array(a)) + off_a * g.cell_m
    end = g.cell_to_world(np.array(t)) + off_t * g.cell_m
    wps = path_to_waypoints(grid, path.cells, start_xy=start, end_xy=end)
    np.testing.assert_array_equal(wps[0], start)
    np.testing.assert_array_equal(wps[-1], end)
    allowed = {a, t}
    for p0, p1 in zip(wps[:-1], wps[1:]):
        assert touched_blocked(grid, p0, p1, allowed) == []
    raw = path_to_waypoints(grid, path.cells, start_xy=start, end_xy=end, prune=False)
    assert len(raw) == max(len(path.cells), 2) >= len(wps)
    # Interior waypoints are cell centres of the A* path, in order.
    interior = [tuple(map(tuple, [p])) for p in wps[1:-1]]
    centres = [tuple(map(tuple, [p])) for p in raw[1:-1]]
    pos = [centres.index(p) for p in interior]
    assert pos == sorted(pos)


def test_open_field_prunes_to_a_straight_leg():
    grid = OccupancyGrid.from_array(np.zeros((10, 30), dtype=bool), cell_m=50.0)
    path = CostFieldCache(grid, workers=1).path((2, 0), (8, 29))
    wps = path_to_waypoints(grid, path.cells, start_xy=(25.0, 125.0), end_xy=(1475.0, 425.0))
    np.testing.assert_allclose(wps, [[25.0, 125.0], [1475.0, 425.0]])


def test_segment_clear_counts_corner_and_edge_contact():
    blocked = np.zeros((3, 3), dtype=bool)
    blocked[1, 1] = True
    grid = OccupancyGrid.from_array(blocked)
    assert not segment_clear(grid, (0.5, 0.5), (2.5, 2.5))     # through the blocked cell
    assert not segment_clear(grid, (0.0, 2.0), (2.0, 0.0))     # exactly through two of its corners
    assert not segment_clear(grid, (0.5, 1.0), (2.5, 1.0))     # grazing its bottom edge
    assert segment_clear(grid, (0.5, 0.5), (2.5, 0.5))         # along the free bottom row
    assert segment_clear(grid, (0.5, 0.5), (1.5, 1.5), allow_cells=[(1, 1)])
