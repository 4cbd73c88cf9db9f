"""The occupancy grid the planner searches.

Obstacles come from three sources, in this order: random cells at a density drawn from a
seeded ``numpy.random.Generator`` (the paper: each cell is an obstacle when a uniform draw
is below 0.25), rectangles in ENU metres, and explicit ``(row, col)`` cells. Agent start
cells are then cleared, so every agent can leave its launch point. Target cells are not
cleared: the paper lets targets overfly obstacles, and the searches treat a target's cell
as enterable even when it is blocked (see :mod:`planner.astar`).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from .frames import GridGeometry
from .mission import Mission

__all__ = ["OccupancyGrid", "build_occupancy", "polygon_cells", "random_obstacles", "rect_cells", "with_blocked_rect"]


@dataclass(frozen=True, eq=False)
class OccupancyGrid:
    """Blocked cells over a :class:`~planner.frames.GridGeometry`.

    Parameters
    ----------
    geometry : GridGeometry
        Where the grid sits in ENU.
    blocked : ndarray of bool, shape (n_rows, n_cols)
        True where a cell is an obstacle. Stored read-only.
    """

    geometry: GridGeometry
    blocked: np.ndarray

    def __post_init__(self) -> None:
        # Own a private copy: freezing the caller's array in place would surprise them.
        blocked = np.array(self.blocked, dtype=bool, order="C", copy=True)
        if blocked.shape != self.geometry.shape:
            raise ValueError(f"blocked has shape {blocked.shape}, geometry says {self.geometry.shape}")
        blocked.setflags(write=False)
        object.__setattr__(self, "blocked", blocked)
        as_u8 = blocked.view(np.uint8)
        object.__setattr__(self, "_u8", as_u8)

    @property
    def shape(self) -> tuple[int, int]:
        return self.geometry.shape

    @property
    def cells_u8(self) -> np.ndarray:
        """The blocked mask as C-contiguous ``uint8`` (the kernels' input)."""
        return self._u8  # type: ignore[attr-defined]

    def is_blocked(self, rc) -> np.ndarray:
        rc = np.asarray(rc)
        return self.blocked[rc[..., 0], rc[..., 1]]

    @classmethod
    def from_array(cls, blocked, *, cell_m: float = 1.0, xmin: float = 0.0, ymin: float = 0.0) -> OccupancyGrid:
        """A grid straight from a boolean array (tests, benchmarks, hand-drawn maps)."""
        blocked = np.asarray(blocked, dtype=bool)
        if blocked.ndim != 2:
            raise ValueError("blocked must be 2-D (rows, cols)")
        geom = GridGeometry(float(xmin), float(ymin), float(cell_m), blocked.shape[0], blocked.shape[1])
        return cls(geom, blocked)


def random_obstacles(shape: tuple[int, int], density: float, rng: np.random.Generator) -> np.ndarray:
    """Each cell blocked independently with probability ``density``.

    Returns
    -------
    ndarray of bool, shape ``shape``
    """
    if not 0.0 <= density < 1.0:
        raise ValueError(f"density must be in [0, 1), got {density!r}")
    return rng.random(shape) < density


def _rect_cells(geom: GridGeometry, rect) -> tuple[slice, slice]:
    """Row and column slices of the cells that overlap ``rect`` with positive area."""
    xmin, ymin, xmax, ymax = rect
    c0 = int(np.floor((xmin - geom.xmin) / geom.cell_m))
    c1 = int(np.ceil((xmax - geom.xmin) / geom.cell_m))
    r0 = int(np.floor((ymin - geom.ymin) / geom.cell_m))
    r1 = int(np.ceil((ymax - geom.ymin) / geom.cell_m))
    c0, c1 = max(c0, 0), min(c1, geom.n_cols)
    r0, r1 = max(r0, 0), min(r1, geom.n_rows)
    return slice(r0, max(r0, r1)), slice(c0, max(c0, c1))


def rect_cells(geom: GridGeometry, rect) -> tuple[slice, slice]:
    """Row and column slices of the cells a rectangle ``(xmin, ymin, xmax, ymax)`` (ENU m)
    overlaps with positive area, clipped to the grid (empty slices when it misses it)."""
    return _rect_cells(geom, rect)


def polygon_cells(geom: GridGeometry, vertices) -> np.ndarray:
    """Mask of the cells a polygon (ENU m, even-odd rule) overlaps with positive area.

    A cell overlaps the polygon's inside with positive area exactly when its centre is
    inside or an edge of the polygon passes through the cell's open interior (a piece of
    an edge inside the cell has inside on one side of it). A rectangle given as a polygon
    gives the cells of :func:`rect_cells`.

    Parameters
    ----------
    geom : GridGeometry
    vertices : array_like of shape (K, 2), K >= 3

    Returns
    -------
    ndarray of bool, shape ``geom.shape``
    """
    poly = np.asarray(vertices, dtype=float).reshape(-1, 2)
    mask = np.zeros(geom.shape, dtype=bool)
    rows, cols = _rect_cells(geom, (*poly.min(axis=0), *poly.max(axis=0)))
    r = np.arange(rows.start, rows.stop)
    c = np.arange(cols.start, cols.stop)
    if not (len(r) and len(c)):
        return mask
    cc, rr = np.meshgrid(c, r)
    x0 = geom.xmin + cc * geom.cell_m
    y0 = geom.ymin + rr * geom.cell_m
    x1, y1 = x0 + geom.cell_m, y0 + geom.cell_m
    cx, cy = x0 + 0.5 * geom.cell_m, y0 + 0.5 * geom.cell_m
    inside = np.zeros(cc.shape, dtype=bool)
    crossed = np.zeros(cc.shape, dtype=bool)
    for (ax, ay), (bx, by) in zip(poly, np.roll(poly, -1, axis=0)):
        # Even-odd: a ray from the centre towards +x crosses this edge.
        if ay != by:
            straddles = (ay > cy) != (by > cy)
            x_at = ax + (cy - ay) * (bx - ax) / (by - ay)
            inside ^= straddles & (cx < x_at)
        # Liang-Barsky clip of the edge to the closed cell; the clipped piece's midpoint
        # strictly inside means the edge passes through the open interior.
        dx, dy = bx - ax, by - ay
        t0 = np.zeros(cc.shape)
        t1 = np.ones(cc.shape)
        hit = np.ones(cc.shape, dtype=bool)
        for p, q in ((-dx, ax - x0), (dx, x1 - ax), (-dy, ay - y0), (dy, y1 - ay)):
            if p == 0:
                hit &= q >= 0
            elif p < 0:
                t0 = np.maximum(t0, q / p)
            else:
                t1 = np.minimum(t1, q / p)
        hit &= t0 <= t1
        tm = 0.5 * (t0 + t1)
        mx, my = ax + tm * dx, ay + tm * dy
        crossed |= hit & (mx > x0) & (mx < x1) & (my > y0) & (my < y1)
    mask[rows, cols] = inside | crossed
    return mask


def with_blocked_rect(grid: OccupancyGrid, rect) -> tuple[OccupancyGrid, np.ndarray]:
    """``grid`` with every cell ``rect`` (ENU m) overlaps blocked: a new grid, and the
    ``(row, col)`` of the cells that were free and are blocked now, shape (K, 2)."""
    rows, cols = _rect_cells(grid.geometry, rect)
    blocked = np.array(grid.blocked, copy=True)
    region = np.zeros_like(blocked)
    region[rows, cols] = True
    new = region & ~blocked
    blocked |= region
    return OccupancyGrid(grid.geometry, blocked), np.argwhere(new)


def build_occupancy(mission: Mission, *, rng: np.random.Generator | None = None) -> OccupancyGrid:
    """Build the mission's occupancy grid.

    Parameters
    ----------
    mission : Mission
        Area, obstacles and agents.
    rng : numpy.random.Generator, optional
        Source of the random obstacles; defaults to ``default_rng(mission.obstacles.seed)``
        so the same scenario always gives the same map, in the simulator and the GCS alike.

    Returns
    -------
    OccupancyGrid
    """
    geom = mission.area.grid
    obs = mission.obstacles
    if rng is None:
        rng = np.random.default_rng(obs.seed)
    blocked = np.zeros(geom.shape, dtype=bool)
    if obs.random_density > 0:
        blocked |= random_obstacles(geom.shape, obs.random_density, rng)
    for rect in obs.rects_m:
        rows, cols = _rect_cells(geom, rect)
        blocked[rows, cols] = True
    for r, c in obs.cells:
        blocked[r, c] = True
    starts = np.array([[a.x, a.y] for a in mission.agents], dtype=float)
    rc = geom.world_to_cell(starts)
    blocked[rc[:, 0], rc[:, 1]] = False
    return OccupancyGrid(geom, blocked)
