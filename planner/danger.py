"""Danger zones (scenario ``[[danger]]``): areas that may be crossed, at a price.

A zone is a rectangle or polygon in ENU metres, or a list of cells, with a ``cost_per_m``
and an optional time window (:class:`planner.mission.DangerZone`). On the grid a zone is
the set of cells it overlaps with positive area (:func:`planner.grid.rect_cells`,
:func:`planner.grid.polygon_cells`). The planner charges each cell's length flown inside
it ``1 + danger_weight * c`` where ``c`` is the sum of ``cost_per_m`` of the zones over the
cell that are active at plan time (:class:`DangerMap`); the searches' move costs are in
:mod:`planner._grid_search` ("danger zones"). Zones are never obstacles: a path crosses
one where going round costs more, or where nothing else reaches the target.

:class:`DangerMeter` measures what was flown: the metres each agent's track spent inside
each zone while it was active, and their sum weighted by ``cost_per_m`` (the offline
runner's metrics).
"""

from __future__ import annotations

import numpy as np

from . import _grid_search as k
from .frames import GridGeometry
from .grid import polygon_cells, rect_cells
from .mission import DangerZone

__all__ = ["DangerMap", "DangerMeter", "polyline_danger", "zone_mask"]


def zone_mask(geom: GridGeometry, zone: DangerZone) -> np.ndarray:
    """The cells of ``zone``, a boolean mask of shape ``geom.shape``."""
    mask = np.zeros(geom.shape, dtype=bool)
    if zone.rect is not None:
        rows, cols = rect_cells(geom, zone.rect)
        mask[rows, cols] = True
    elif zone.polygon is not None:
        mask = polygon_cells(geom, zone.polygon)
    else:
        rc = np.asarray(zone.cells, dtype=np.int64).reshape(-1, 2)
        ok = (rc[:, 0] >= 0) & (rc[:, 0] < geom.n_rows) & (rc[:, 1] >= 0) & (rc[:, 1] < geom.n_cols)
        mask[rc[ok, 0], rc[ok, 1]] = True
    return mask


class DangerMap:
    """The zones of a mission on one grid geometry, and the penalty they give at a time.

    Parameters
    ----------
    geometry : GridGeometry
    zones : sequence of DangerZone
    """

    def __init__(self, geometry: GridGeometry, zones) -> None:
        self.geometry = geometry
        self.zones = tuple(zones)
        self.masks = tuple(zone_mask(geometry, z) for z in self.zones)

    def active(self, t: float) -> tuple[int, ...]:
        """Indices of the zones active at mission time ``t`` (s)."""
        return tuple(i for i, z in enumerate(self.zones) if z.active(t))

    def penalty(self, active, weight: float) -> np.ndarray | None:
        """Per-cell extra cost per unit length: ``weight`` x the summed ``cost_per_m`` of the
        ``active`` zones over each cell (C-contiguous float64); None when that is zero
        everywhere (no zone active, or ``weight`` 0), so the plain searches run."""
        if not weight > 0 or not active:
            return None
        out = np.zeros(self.geometry.shape)
        for i in active:
            out[self.masks[i]] += self.zones[i].cost_per_m
        if not out.any():
            return None
        return np.ascontiguousarray(out * float(weight))


def polyline_danger(geom: GridGeometry, penalty: np.ndarray, xy) -> float:
    """Integral of ``penalty`` along a polyline (ENU m, shape (K, 2)), in metres x penalty
    (:func:`planner._grid_search.segment_danger` per leg)."""
    uv = geom.to_grid_units(np.asarray(xy, dtype=float).reshape(-1, 2))
    total = 0.0
    for (u0, v0), (u1, v1) in zip(uv[:-1], uv[1:]):
        total += k.segment_danger(penalty, float(u0), float(v0), float(u1), float(v1))
    return total * geom.cell_m


class DangerMeter:
    """Metres flown inside each zone, per agent, while the zone is active.

    Parameters
    ----------
    geometry : GridGeometry
    zones : sequence of DangerZone
    n_agents : int
    """

    def __init__(self, geometry: GridGeometry, zones, n_agents: int) -> None:
        self.map = DangerMap(geometry, zones)
        self._masks = [np.ascontiguousarray(m, dtype=np.float64) for m in self.map.masks]
        self.inside_m = np.zeros((int(n_agents), len(self.map.zones)))

    def add(self, t: float, xy0, xy1, alive) -> None:
        """Each live agent flew straight from ``xy0`` to ``xy1`` (shape (N, 2)), ending at ``t``."""
        geom = self.map.geometry
        uv0 = geom.to_grid_units(np.asarray(xy0, dtype=float))
        uv1 = geom.to_grid_units(np.asarray(xy1, dtype=float))
        for z in self.map.active(t):
            mask = self._masks[z]
            for i in np.flatnonzero(np.asarray(alive, dtype=bool)):
                d = k.segment_danger(mask, float(uv0[i, 0]), float(uv0[i, 1]), float(uv1[i, 0]), float(uv1[i, 1]))
                self.inside_m[i, z] += d * geom.cell_m

    def metrics(self) -> dict:
        """The ``danger`` entry of the offline metrics.

        ``zones`` (ids), ``cost_per_m`` (per zone), ``inside_m`` (per agent, per zone: metres
        flown inside while active), ``cost_m`` (per agent: those metres times each zone's
        ``cost_per_m``, summed), ``inside_total_m`` and ``cost_total_m`` (over agents).
        """
        costs = np.array([z.cost_per_m for z in self.map.zones], dtype=float)
        per_agent = self.inside_m @ costs if len(costs) else np.zeros(len(self.inside_m))
        return {
            "zones": [z.id for z in self.map.zones],
            "cost_per_m": [float(c) for c in costs],
            "inside_m": [[round(float(v), 1) for v in row] for row in self.inside_m],
            "cost_m": [round(float(v), 1) for v in per_agent],
            "inside_total_m": round(float(self.inside_m.sum()), 1),
            "cost_total_m": round(float(per_agent.sum()), 1),
        }
