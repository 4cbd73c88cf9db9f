"""Scenario files for large swarms (``swarm-gcs scenario large``), so nobody writes 1,000
``[[agents]]`` tables by hand.

The layout follows the bundled scale case (``scenarios/scale-50x50.toml``) on a square area
of any size: the agents launch from columns on the western edge heading east, the targets
are spread at random over the eastern half with random headings, random obstacles cover
the area at a given density (the agents' launch cells are kept free by the grid builder),
and the sensor's clutter grows with the area, so a bigger map keeps the same clutter per
square kilometre. Everything random comes from one ``numpy.random.Generator`` seeded by
``seed``: the same arguments give the same file, byte for byte.

The cell size is the smallest multiple of 25 m that keeps the grid within ``max_cells``
cells a side (400 by default: the planner benchmark's largest grid), unless given.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from .tomlout import dumps

__all__ = ["LargeSwarmSpec", "MAX_SYSID", "large_swarm_document", "large_swarm_toml"]

#: The largest MAVLink system id a vehicle can have on one network (255 is the ground
#: station's); live runs with more agents than this cannot address them all today.
MAX_SYSID = 254
#: From this many targets on, the generated scenario's target filter is the partitioned GLMB.
PARTITIONED_FROM_TARGETS = 100
#: Launch points of one column are this far apart (m): three separation minima.
LAUNCH_SPACING_M = 150.0
#: Launch columns are this far apart (m), the first this far from the western edge.
COLUMN_SPACING_M = 200.0
#: Launch columns and the targets keep this share of the side from the area's edges.
EDGE_FRACTION = 0.02


@dataclass(frozen=True)
class LargeSwarmSpec:
    """What :func:`large_swarm_document` makes.

    Parameters
    ----------
    agents : int
        Number of agents, >= 1.
    targets : int
        Number of targets, >= 1.
    area_km : float
        Side of the square area, km, in (0, 500].
    seed : int
        Seeds the layout and the obstacles; also the file's ``[run] seed``.
    cell_m : float, optional
        Grid cell size, m; None: the smallest multiple of 25 m giving at most ``max_cells``
        cells a side.
    max_cells : int
        Most cells a side when ``cell_m`` is None.
    obstacle_density : float
        Share of cells blocked at random, in [0, 0.5].
    clutter_per_km2 : float
        Mean clutter detections per scan and square kilometre, >= 0 (0.15 gives 300 per scan
        on 45 km x 45 km). The trackers are told the same rate.
    target_speed_mps : float
        Targets move at a speed drawn uniformly from [0, target_speed_mps], m/s, >= 0.
    agent_speed_mps : float
        Cruise speed of every agent, m/s, > 0.
    altitude_m : float
        Altitude of every agent, m, > 0.
    duration_s : float
        The run's ``[run] duration_s``, s, > 0.
    """

    agents: int
    targets: int
    area_km: float
    seed: int = 1
    cell_m: float | None = None
    max_cells: int = 400
    obstacle_density: float = 0.1
    clutter_per_km2: float = 0.15
    target_speed_mps: float = 4.0
    agent_speed_mps: float = 25.0
    altitude_m: float = 120.0
    duration_s: float = 900.0

    def __post_init__(self) -> None:
        for name in ("agents", "targets", "seed", "max_cells"):
            v = getattr(self, name)
            if isinstance(v, bool) or not isinstance(v, int):
                raise ValueError(f"{name} must be an integer, got {v!r}")
        if self.agents < 1 or self.targets < 1:
            raise ValueError(f"agents and targets must be >= 1, got {self.agents} and {self.targets}")
        if self.max_cells < 10:
            raise ValueError(f"max_cells must be >= 10, got {self.max_cells}")
        _finite_in("area_km", self.area_km, 0.0, 500.0, open_low=True)
        _finite_in("obstacle_density", self.obstacle_density, 0.0, 0.5)
        _finite_in("clutter_per_km2", self.clutter_per_km2, 0.0, math.inf)
        _finite_in("target_speed_mps", self.target_speed_mps, 0.0, math.inf)
        for name in ("agent_speed_mps", "altitude_m", "duration_s"):
            _finite_in(name, getattr(self, name), 0.0, math.inf, open_low=True)
        if self.cell_m is not None:
            _finite_in("cell_m", self.cell_m, 0.0, self.side_m / 2.0, open_low=True)
        if self.launch_columns * COLUMN_SPACING_M > 0.4 * self.side_m:
            raise ValueError(f"{self.agents} agents need {self.launch_columns} launch columns "
                             f"{COLUMN_SPACING_M:.0f} m apart: more than the western 40 % of a "
                             f"{self.area_km:g} km area")

    @property
    def side_m(self) -> float:
        return 1000.0 * float(self.area_km)

    @property
    def grid_cell_m(self) -> float:
        """The cell size used, m."""
        if self.cell_m is not None:
            return float(self.cell_m)
        return 25.0 * max(1, math.ceil(self.side_m / (25.0 * self.max_cells)))

    @property
    def per_column(self) -> int:
        """Launch points in one column."""
        usable = self.side_m * (1.0 - 2.0 * EDGE_FRACTION)
        return max(1, int(usable // LAUNCH_SPACING_M) + 1)

    @property
    def launch_columns(self) -> int:
        return math.ceil(self.agents / self.per_column)


def _finite_in(name: str, v, lo: float, hi: float, *, open_low: bool = False) -> None:
    ok = isinstance(v, (int, float)) and not isinstance(v, bool) and math.isfinite(v) and v <= hi
    ok = ok and (v > lo if open_low else v >= lo)
    if not ok:
        low = "(" if open_low else "["
        raise ValueError(f"{name} must be finite and in {low}{lo:g}, {hi:g}], got {v!r}")


def large_swarm_document(spec: LargeSwarmSpec) -> dict:
    """The scenario document (as ``tomllib`` would read it) of ``spec``.

    Returns
    -------
    dict
        Sections ``area``, ``obstacles``, ``agents``, ``targets``, ``sensor``, ``tracker``,
        ``planner`` and ``run`` of scenario schema v1 (docs/scenario.md).
    """
    rng = np.random.default_rng(spec.seed)
    side, edge = spec.side_m, EDGE_FRACTION * spec.side_m
    agents = []
    # Each column's launch points centred on the area's middle, LAUNCH_SPACING_M apart.
    for i in range(spec.agents):
        col, row = divmod(i, spec.per_column)
        in_col = min(spec.per_column, spec.agents - col * spec.per_column)
        y = side / 2.0 + (row - (in_col - 1) / 2.0) * LAUNCH_SPACING_M
        x = max(edge, 100.0) + col * COLUMN_SPACING_M
        agents.append({"x": round(x, 1), "y": round(y, 1), "heading_deg": 90.0, "speed": spec.agent_speed_mps,
                       "alt": spec.altitude_m})
    xy = np.column_stack([rng.uniform(side / 2.0, side - edge, spec.targets), rng.uniform(edge, side - edge,
                                                                                            spec.targets)])
    speed = rng.uniform(0.0, spec.target_speed_mps, spec.targets)
    heading = rng.uniform(0.0, 2.0 * math.pi, spec.targets)
    targets = [{"x": round(float(x), 1), "y": round(float(y), 1), "vx": round(float(s * math.sin(h)), 2),
                "vy": round(float(s * math.cos(h)), 2)} for (x, y), s, h in zip(xy, speed, heading)]
    clutter = max(round(spec.clutter_per_km2 * float(spec.area_km) ** 2, 2), 0.01)
    doc = {
        "area": {"origin": {"lat": 33.214, "lon": -87.544, "alt": 0.0}, "bounds_m": [0.0, 0.0, side, side],
                 "cell_m": spec.grid_cell_m},
        "obstacles": {"random_density": float(spec.obstacle_density), "seed": int(rng.integers(1, 2**31 - 1))},
        "agents": agents,
        "targets": targets,
        "sensor": {"rate_hz": 1.0, "p_detect": 0.95, "sigma_m": 10.0, "clutter_rate": clutter},
        "tracker": {"agents": {"sigma_accel": 8.0, "clutter_rate": clutter},
                    "targets": {"sigma_accel": 3.0, "clutter_rate": clutter,
                                # One joint GLMB's hypothesis cap cannot hold hundreds of
                                # targets; a GLMB per cluster of interacting ones can.
                                "partitioned": spec.targets >= PARTITIONED_FROM_TARGETS}},
        "planner": {"replan_period_s": 5.0, "move_threshold_m": 50.0, "acceptance_radius_m": 50.0},
        "run": {"duration_s": float(spec.duration_s), "seed": int(spec.seed)},
    }
    return doc


def large_swarm_toml(spec: LargeSwarmSpec, *, command: str = "") -> str:
    """:func:`large_swarm_document` as TOML text, with a header saying what made it."""
    head = [f"# Large swarm: {spec.agents} agents, {spec.targets} targets on {spec.area_km:g} km x "
            f"{spec.area_km:g} km, {spec.grid_cell_m:g} m cells, obstacle density {spec.obstacle_density:g}, "
            f"clutter {spec.clutter_per_km2:g} per km2 per scan.",
            "# Scenario schema v1 (docs/scenario.md)."]
    if command:
        head.insert(1, f"# Made by: {command}")
    if spec.agents > MAX_SYSID:
        head.append(f"# More than {MAX_SYSID} agents: live runs (swarm-sim, swarm-gcs run) address at most "
                    f"{MAX_SYSID} vehicles on one MAVLink network today; offline runs take any number.")
    return "\n".join(head) + "\n\n" + dumps(large_swarm_document(spec))
