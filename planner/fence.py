"""Obstacles as a geofence: blocked cells merged into few rectangles, largest first.

An autopilot's fence holds exclusion polygons, and little of them (ArduPlane keeps its
fence in a small part of its storage: tens to a few hundred vertices). A map of blocked
cells becomes rectangles of cells here: each rectangle is a convex four-vertex polygon,
which every autopilot's fence accepts (no self-intersection, no holes to get wrong), and
together they cover the blocked cells exactly, without overlap. Sorted largest first, a
fence that cannot hold them all keeps the ones that matter most.

The decomposition is greedy: from each uncovered blocked cell, in scan order, a run as long
as it goes, then grown across as far as the whole run stays blocked and uncovered. It is
done along rows and along columns, and the one with fewer rectangles kept. Not the fewest
possible (that problem is NP-hard for rectangles with holes), but a street map's buildings
come out as one rectangle each, and a paper map's scattered cells as little more than one
per cluster.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from .grid import OccupancyGrid

__all__ = ["CellBlock", "FencePlan", "obstacle_blocks", "plan_fence"]


@dataclass(frozen=True)
class CellBlock:
    """Cells ``row0..row1`` x ``col0..col1`` (inclusive), all blocked."""

    row0: int
    col0: int
    row1: int
    col1: int

    def __post_init__(self) -> None:
        if not (0 <= self.row0 <= self.row1 and 0 <= self.col0 <= self.col1):
            raise ValueError("a block needs 0 <= row0 <= row1 and 0 <= col0 <= col1")

    @property
    def n_cells(self) -> int:
        return (self.row1 - self.row0 + 1) * (self.col1 - self.col0 + 1)


def _greedy(blocked: np.ndarray) -> list[CellBlock]:
    """Rectangles along rows: a run to the east, grown north (``blocked`` (R, C) bool)."""
    n_rows, n_cols = blocked.shape
    free = blocked.copy()          # blocked and not yet covered
    out = []
    for r in range(n_rows):
        c = 0
        while c < n_cols:
            if not free[r, c]:
                c += 1
                continue
            c1 = c
            while c1 + 1 < n_cols and free[r, c1 + 1]:
                c1 += 1
            r1 = r
            while r1 + 1 < n_rows and free[r1 + 1, c:c1 + 1].all():
                r1 += 1
            free[r:r1 + 1, c:c1 + 1] = False
            out.append(CellBlock(r, c, r1, c1))
            c = c1 + 1
    return out


def obstacle_blocks(grid: OccupancyGrid) -> tuple[CellBlock, ...]:
    """The blocked cells as rectangles covering them exactly, largest first.

    Returns
    -------
    tuple of CellBlock
        Disjoint; their union is every blocked cell. Ties in size are in scan order.
    """
    blocked = np.asarray(grid.blocked, dtype=bool)
    by_rows = _greedy(blocked)
    by_cols = [CellBlock(b.col0, b.row0, b.col1, b.row1) for b in _greedy(blocked.T)]
    best = by_cols if len(by_cols) < len(by_rows) else by_rows
    return tuple(sorted(best, key=lambda b: -b.n_cells))


@dataclass(frozen=True)
class FencePlan:
    """A fence for one vehicle: the area to stay in, the obstacles to stay out of.

    Parameters
    ----------
    inclusion : ndarray of shape (4, 2)
        The area's corners (ENU m), anticlockwise from the south-west, grown by ``margin_m``.
    exclusions : tuple of ndarray of shape (4, 2)
        One rectangle per kept block, largest first.
    kept : tuple of CellBlock
    left_out : tuple of CellBlock
        Blocks that did not fit, largest first.
    """

    inclusion: np.ndarray
    exclusions: tuple[np.ndarray, ...]
    kept: tuple[CellBlock, ...]
    left_out: tuple[CellBlock, ...]
    margin_m: float = 0.0
    obstacles: bool = True

    @property
    def n_vertices(self) -> int:
        return len(self.inclusion) + 4 * len(self.exclusions)

    @property
    def cells_left_out(self) -> int:
        return sum(b.n_cells for b in self.left_out)

    def summary(self) -> str:
        """One line: what the fence holds and what it leaves out."""
        kept_cells = sum(b.n_cells for b in self.kept)
        area = "area inclusion polygon" + (f" (grown by {self.margin_m:g} m)" if self.margin_m else "")
        if not self.obstacles:
            return f"{area}, obstacles not fenced ({self.n_vertices} vertices)"
        text = (f"{area} + {len(self.kept)} exclusion rectangles ({kept_cells} blocked cells, "
                f"{self.n_vertices} vertices)")
        if self.left_out:
            text += (f"; left out: {len(self.left_out)} rectangles ({self.cells_left_out} cells, the smallest, "
                     "which the fence cannot hold)")
        return text


def plan_fence(grid: OccupancyGrid, *, max_vertices: int | None = None, obstacles: bool = True,
               margin_m: float = 0.0) -> FencePlan:
    """The area as an inclusion polygon and the obstacles as exclusion rectangles.

    Parameters
    ----------
    grid : OccupancyGrid
    max_vertices : int, optional
        Fence capacity in vertices (the inclusion polygon's 4 included); the largest
        blocks that fit are kept. None: all.
    obstacles : bool, keyword-only
        False: the area only (no exclusions).
    margin_m : float, keyword-only
        The inclusion polygon is the area grown by this on every side (m, >= 0): room for
        a loiter over a target at the edge and the turns back in.

    Raises
    ------
    ValueError
        ``max_vertices`` below the 4 of the inclusion polygon.
    """
    if max_vertices is not None and max_vertices < 4:
        raise ValueError("a fence needs at least the 4 vertices of the area")
    if not 0 <= margin_m < 1e5:
        raise ValueError("margin_m must be in [0, 1e5) m")
    g = grid.geometry
    grow = np.array([[-1.0, -1.0], [1.0, -1.0], [1.0, 1.0], [-1.0, 1.0]]) * float(margin_m)
    inclusion = g.block_corners(0, 0, g.n_rows - 1, g.n_cols - 1) + grow
    blocks = obstacle_blocks(grid) if obstacles else ()
    n = len(blocks) if max_vertices is None else min(len(blocks), (max_vertices - 4) // 4)
    kept, left = blocks[:n], blocks[n:]
    return FencePlan(inclusion=inclusion, exclusions=tuple(g.block_corners(b.row0, b.col0, b.row1, b.col1)
                                                           for b in kept), kept=kept, left_out=left,
                     margin_m=float(margin_m), obstacles=bool(obstacles))
