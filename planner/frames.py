"""The project's internal conventions, stated once.

Every package converts at its edges and uses only these inside:

World frame
    Local ENU metres around the mission origin: ``x`` east, ``y`` north, ``z`` up.
    Points are arrays whose last axis is ``(x, y)``.

Grid
    Cells are indexed ``(row, col)``. Row 0 is the southern-most strip of the area
    (``y`` grows with the row), column 0 the western-most (``x`` grows with the column),
    so an image of the grid is drawn with ``origin="lower"``. Cell ``(r, c)`` covers
    ``[xmin + c*cell, xmin + (c+1)*cell) x [ymin + r*cell, ymin + (r+1)*cell)``.
    :class:`GridGeometry` is the only place that converts between the two.

Heading
    Radians clockwise from north (compass heading), the convention of MAVLink
    (``hdg`` in degrees) and of the aircraft's body axes (positive yaw rate ``r`` turns
    right). A vehicle at heading ``psi`` moves along ``(sin psi, cos psi)`` in ENU.
    The paper writes ``psi_des = -atan2(dy, dx)``, an angle clockwise from *east*;
    in this convention the same command is :func:`bearing` ``= atan2(dx, dy)``.
    Heading errors are wrapped to ``(-pi, pi]`` with :func:`wrap_pi` so a vehicle
    turns the short way.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

__all__ = [
    "GridGeometry",
    "bearing",
    "heading_vector",
    "wrap_pi",
]


@dataclass(frozen=True)
class GridGeometry:
    """Placement of a regular grid in the ENU plane.

    Parameters
    ----------
    xmin, ymin : float
        ENU coordinates (m) of the south-west corner of cell ``(0, 0)``.
    cell_m : float
        Side of a square cell (m), > 0.
    n_rows, n_cols : int
        Grid shape, >= 1 each.
    """

    xmin: float
    ymin: float
    cell_m: float
    n_rows: int
    n_cols: int

    def __post_init__(self) -> None:
        if not (math.isfinite(self.xmin) and math.isfinite(self.ymin)):
            raise ValueError("grid origin must be finite")
        if not (math.isfinite(self.cell_m) and self.cell_m > 0):
            raise ValueError(f"cell_m must be a positive number, got {self.cell_m!r}")
        if self.n_rows < 1 or self.n_cols < 1:
            raise ValueError(f"grid shape must be at least 1x1, got {self.shape}")

    @classmethod
    def from_bounds(cls, bounds_m: tuple[float, float, float, float], cell_m: float) -> GridGeometry:
        """Cover ``bounds_m = (xmin, ymin, xmax, ymax)`` with cells of side ``cell_m``.

        The last row and column are whole cells; when the bounds are not a multiple of
        the cell size they reach a little past ``xmax`` / ``ymax``.
        """
        xmin, ymin, xmax, ymax = bounds_m
        n_cols = max(1, math.ceil((xmax - xmin) / cell_m - 1e-9))
        n_rows = max(1, math.ceil((ymax - ymin) / cell_m - 1e-9))
        return cls(float(xmin), float(ymin), float(cell_m), int(n_rows), int(n_cols))

    @property
    def shape(self) -> tuple[int, int]:
        """``(n_rows, n_cols)``."""
        return (self.n_rows, self.n_cols)

    @property
    def extent(self) -> tuple[float, float, float, float]:
        """``(xmin, xmax, ymin, ymax)`` of the covered area, for ``imshow(extent=...)``."""
        return (
            self.xmin,
            self.xmin + self.n_cols * self.cell_m,
            self.ymin,
            self.ymin + self.n_rows * self.cell_m,
        )

    def world_to_cell(self, xy: np.ndarray) -> np.ndarray:
        """Cell containing each point.

        Parameters
        ----------
        xy : array_like of shape (..., 2)
            ENU points (m).

        Returns
        -------
        ndarray of int64, shape (..., 2)
            ``(row, col)`` per point, clipped into the grid, so a point on the far
            boundary (or a hair outside it) maps to the edge cell.
        """
        xy = np.asarray(xy, dtype=float)
        col = np.clip(np.floor((xy[..., 0] - self.xmin) / self.cell_m), 0, self.n_cols - 1)
        row = np.clip(np.floor((xy[..., 1] - self.ymin) / self.cell_m), 0, self.n_rows - 1)
        return np.stack([row, col], axis=-1).astype(np.int64)

    def cell_to_world(self, rc: np.ndarray) -> np.ndarray:
        """Centre of each cell.

        Parameters
        ----------
        rc : array_like of int, shape (..., 2)
            ``(row, col)`` indices.

        Returns
        -------
        ndarray of float64, shape (..., 2)
            ENU ``(x, y)`` of the cell centres (m).
        """
        rc = np.asarray(rc)
        x = self.xmin + (rc[..., 1] + 0.5) * self.cell_m
        y = self.ymin + (rc[..., 0] + 0.5) * self.cell_m
        return np.stack([x, y], axis=-1).astype(float)

    def block_corners(self, row0: int, col0: int, row1: int, col1: int) -> np.ndarray:
        """Corners of the rectangle of cells ``row0..row1`` x ``col0..col1`` (inclusive).

        Returns
        -------
        ndarray of shape (4, 2)
            ENU ``(x, y)`` (m), anticlockwise from the south-west corner.
        """
        if not (0 <= row0 <= row1 < self.n_rows and 0 <= col0 <= col1 < self.n_cols):
            raise ValueError(f"cells {row0}..{row1} x {col0}..{col1} are not inside the grid")
        x0, x1 = self.xmin + col0 * self.cell_m, self.xmin + (col1 + 1) * self.cell_m
        y0, y1 = self.ymin + row0 * self.cell_m, self.ymin + (row1 + 1) * self.cell_m
        return np.array([[x0, y0], [x1, y0], [x1, y1], [x0, y1]], dtype=float)

    def contains(self, xy: np.ndarray) -> np.ndarray:
        """Whether each ENU point lies inside the covered area (boundary included)."""
        xy = np.asarray(xy, dtype=float)
        x0, x1, y0, y1 = self.extent
        return (xy[..., 0] >= x0) & (xy[..., 0] <= x1) & (xy[..., 1] >= y0) & (xy[..., 1] <= y1)

    def to_grid_units(self, xy: np.ndarray) -> np.ndarray:
        """ENU points in continuous grid units ``(u, v) = (col, row)`` coordinates.

        Cell ``(r, c)`` spans ``u in [c, c+1)``, ``v in [r, r+1)``; used by the
        line-of-sight traversal, which works in cell units.
        """
        xy = np.asarray(xy, dtype=float)
        u = (xy[..., 0] - self.xmin) / self.cell_m
        v = (xy[..., 1] - self.ymin) / self.cell_m
        return np.stack([u, v], axis=-1)


def wrap_pi(angle):
    """Wrap angles (rad) to ``(-pi, pi]``.

    Works on scalars and arrays; ``-pi`` maps to ``+pi`` so the result is unique.
    """
    wrapped = np.pi - np.mod(np.pi - np.asarray(angle, dtype=float), 2.0 * np.pi)
    if np.ndim(wrapped) == 0:
        return float(wrapped)
    return wrapped


def bearing(from_xy, to_xy):
    """Heading (rad, clockwise from north) of the line from ``from_xy`` to ``to_xy``.

    Parameters
    ----------
    from_xy, to_xy : array_like of shape (..., 2)
        ENU points (m); broadcast against each other.

    Returns
    -------
    float or ndarray of shape (...)
        In ``(-pi, pi]``; 0 points north, ``pi/2`` east.
    """
    d = np.asarray(to_xy, dtype=float) - np.asarray(from_xy, dtype=float)
    out = np.arctan2(d[..., 0], d[..., 1])
    if np.ndim(out) == 0:
        return float(out)
    return out


def heading_vector(psi):
    """Unit ENU direction ``(sin psi, cos psi)`` of heading ``psi`` (rad, cw from north).

    Returns
    -------
    ndarray of shape (..., 2)
    """
    psi = np.asarray(psi, dtype=float)
    return np.stack([np.sin(psi), np.cos(psi)], axis=-1)
