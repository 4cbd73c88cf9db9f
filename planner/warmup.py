"""Compile the grid and forward-search kernels ahead of the first plan (``python -m lab.warmup`` runs this).

The kernels (:mod:`planner._grid_search`, :mod:`planner._forward_search`,
:mod:`planner._flight_kernel`, :mod:`planner._track_check`) are compiled by numba on first use and cached on
disk (``cache=True``: beside the module, or under ``NUMBA_CACHE_DIR``). A cold cache costs
several seconds on the first plan, which an operator would see as aircraft circling while
the ground station compiles. ``make install`` runs it once (through :mod:`lab.warmup`), so
the first plan of the first run loads machine code instead; the demo also plans before it
launches the simulator.

Every kernel is reached through the public functions with the argument types of real use,
so what is cached is what a mission calls.
"""

from __future__ import annotations

import sys
import time

import numpy as np

from . import _flight_kernel as flight_kernels
from . import _forward_search as forward_kernels
from . import _grid_search as kernels
from . import _track_check as track_kernels
from .astar import astar
from .danger import DangerMeter
from .flyable import forward_path, proximity_map
from .grid import OccupancyGrid
from .loiter import Approach, plan_station
from .mission import DangerZone, PlannerConfig
from .stat import StatPlanner
from .waypoints import segment_clear

__all__ = ["compiled_kernels", "warm_up"]


def compiled_kernels() -> dict[str, int]:
    """For each public kernel (``module.name``): how many signatures this process holds
    compiled or loaded."""
    out = {}
    for module in (kernels, forward_kernels, flight_kernels, track_kernels):
        for name in dir(module):
            f = getattr(module, name)
            if hasattr(f, "signatures") and not name.startswith("_"):
                out[f"{module.__name__}.{name}"] = len(f.signatures)
    return out


def warm_up() -> float:
    """Run every grid kernel once on a small grid; returns the wall seconds it took."""
    t0 = time.perf_counter()
    blocked = np.zeros((12, 16), dtype=bool)
    blocked[3:9, 7] = True   # a wall to go around, so paths bend and pruning has work
    grid = OccupancyGrid.from_array(blocked, cell_m=10.0)
    geo = grid.geometry
    agents = geo.cell_to_world(np.array([[1, 1], [10, 2]]))
    targets = geo.cell_to_world(np.array([[5, 14], [1, 12]]))
    StatPlanner(grid).plan(agents, targets)
    # With headings and turn radii: the flyability check, and the forward search (reached
    # directly: the planner runs it only where a grid path fails the check).
    StatPlanner(grid).plan(agents, targets, headings=np.zeros(2), turn_radius_m=np.full(2, 15.0))
    # The paths fitted to the L1 flight model (its kernel and the clearance test).
    StatPlanner(grid, PlannerConfig(path_model="fitted")).plan(agents, targets, headings=np.zeros(2),
                                                               turn_radius_m=np.full(2, 15.0), speeds=np.full(2, 10.0))
    # A loiter joined from outside (its predicted entries, the flight resumed from a shared
    # first part, the circles' clearance checks).
    wps = np.vstack([agents[0], geo.cell_to_world(np.array([[1, 5], [10, 5], [10, 12]])), targets[0]])
    plan_station(grid, [Approach(wps, speed=10.0, bank_limit_deg=30.0, heading=0.0)], turn_radius_m=15.0,
                 radius_m=20.0, reach_m=10.0)
    forward_path(grid, agents[0], 0.0, targets[0], turn_radius_m=15.0, goal_radius_m=10.0,
                 proximity=proximity_map(grid, 15.0), proximity_cost=0.5)
    astar(grid, (1, 1), (5, 14))
    segment_clear(grid, agents[0], targets[0])
    # Danger zones: the least-cost searches, the pruning that adds no danger, the metering.
    zone = (DangerZone(id="warm", cost_per_m=2.0, rect=(90.0, 0.0, 130.0, 120.0)),)
    danger = StatPlanner(grid, danger=zone)
    danger.plan(agents, targets)
    inside = geo.cell_to_world(np.array([[4, 7]]))       # a blocked cell: left by its best move
    danger.cost_matrix(inside, targets)
    StatPlanner(grid, PlannerConfig(path_model="fitted"), danger=zone).plan(
        agents, targets, headings=np.zeros(2), turn_radius_m=np.full(2, 15.0), speeds=np.full(2, 10.0))
    astar(grid, (1, 1), (5, 14), penalty=danger.penalty)
    DangerMeter(geo, zone, 1).add(0.0, agents[:1], targets[:1], np.ones(1, dtype=bool))
    return time.perf_counter() - t0


def main() -> int:
    s = warm_up()
    print(f"grid kernels ready ({s:.1f} s; {sum(compiled_kernels().values())} signatures)", file=sys.stderr)
    return 0


if __name__ == "__main__":
    sys.exit(main())
