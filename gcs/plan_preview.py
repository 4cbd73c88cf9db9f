"""``swarm-gcs plan``: the initial plan of a scenario, without flying.

Builds the obstacle grid, solves STAT from the agents' launch points to the targets'
nominal positions, and offers the three outputs of the command: a JSON object
(``plan --json``, docs/run.md), one QGC WPL 110 file per agent (``--export``), and a
figure in the style of the paper's Figures 1-2 (``--plot``).
"""

from __future__ import annotations

from dataclasses import dataclass, replace
from pathlib import Path

import numpy as np

from planner.grid import OccupancyGrid, build_occupancy
from planner.mission import agent_altitudes
from planner.stat import Plan, StatPlanner

from .missions.items import MissionItem, build_mission, waypoint_param2
from .missions.wpl import write_wpl
from .scenario import Scenario

__all__ = ["InitialPlan", "export_missions", "initial_plan", "missions_of", "plot_plan"]


@dataclass(frozen=True, eq=False)
class InitialPlan:
    """A scenario's grid and its initial plan."""

    scenario: Scenario
    grid: OccupancyGrid
    plan: Plan

    @property
    def agent_xy(self) -> np.ndarray:
        return np.array([[a.x, a.y] for a in self.scenario.mission.agents], dtype=float)

    @property
    def target_xy(self) -> np.ndarray:
        return np.array([[t.x, t.y] for t in self.scenario.mission.targets], dtype=float)


def initial_plan(scenario: Scenario, *, workers: int | None = None) -> InitialPlan:
    """Plan from the launch points to the nominal positions of the targets present at the
    start (``t_birth <= 0 < t_death``), as the ground station's first plan does; targets
    born later are listed as unassigned. Target indices are the scenario's."""
    grid = build_occupancy(scenario.mission)
    planner = StatPlanner(grid, scenario.planner, workers=workers, danger=scenario.mission.danger)
    targets = scenario.mission.targets
    agent_xy = np.array([[a.x, a.y] for a in scenario.mission.agents], dtype=float)
    present = [k for k, t in enumerate(targets) if t.t_birth <= 0.0 < t.t_death]
    target_xy = np.array([[targets[k].x, targets[k].y] for k in present], dtype=float).reshape(-1, 2)
    # From the launch headings, at each aircraft's turn radius: the first missions are
    # the flyable ones the station will send, with the same per-agent flyability report.
    plan = planner.plan(agent_xy, target_xy, headings=[a.heading_rad for a in scenario.mission.agents],
                        turn_radius_m=[a.turn_radius_m for a in scenario.mission.agents],
                        speeds=[a.speed for a in scenario.mission.agents])
    if len(present) == len(targets):
        return InitialPlan(scenario, grid, plan)
    cost = np.full((len(agent_xy), len(targets)), np.inf)
    cost[:, present] = plan.cost
    later = [k for k in range(len(targets)) if k not in present]
    plan = replace(plan, assignments=tuple(replace(ap, target=present[ap.target]) for ap in plan.assignments),
                   unassigned_targets=tuple(sorted([present[k] for k in plan.unassigned_targets] + later)),
                   cost=cost)
    return InitialPlan(scenario, grid, plan)


def missions_of(ip: InitialPlan) -> dict[int, tuple[MissionItem, ...]]:
    """Mission items per assigned agent index."""
    mission = ip.scenario.mission
    altitudes = agent_altitudes(mission, ip.scenario.planner)
    out = {}
    for ap in ip.plan.assignments:
        pc = ip.scenario.planner
        # No vehicle is asked here: its own waypoint radius is unknown.
        param2 = waypoint_param2(len(ap.waypoints), order_acceptance_m=ap.acceptance_m,
                                 waypoint_radius_m=pc.waypoint_radius_m, acceptance_radius_m=pc.acceptance_radius_m,
                                 vehicle_radius_known=False)
        out[ap.agent] = build_mission(mission.area.origin, ap.waypoints, alt_m=float(altitudes[ap.agent]),
                                      acceptance_radius_m=pc.acceptance_radius_m, waypoint_acceptance_m=param2)
    return out


def export_missions(ip: InitialPlan, out_dir: str | Path) -> list[Path]:
    """Write ``agent<sysid>.waypoints`` (QGC WPL 110) per assigned agent; returns the paths.

    Files are named by MAVLink sysid (agent index + 1), the id a user sees in MAVProxy.
    """
    out_dir = Path(out_dir)
    return [write_wpl(out_dir / f"agent{a + 1}.waypoints", items) for a, items in missions_of(ip).items()]


def plot_plan(ip: InitialPlan, path: str | Path, *, title: str | None = None) -> Path:
    """Save the plan figure: obstacles, starts (o), targets (x), paths and waypoints."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    geom = ip.grid.geometry
    fig, ax = plt.subplots(figsize=(9, 9 * geom.n_rows / max(geom.n_cols, 1) * 0.9 + 1.0))
    ax.imshow(ip.grid.blocked, origin="lower", extent=geom.extent, cmap="Greys", vmin=0, vmax=1.6,
              interpolation="nearest")
    from .report import vehicle_colour

    for ap in ip.plan.assignments:
        color = vehicle_colour(ap.agent)
        cells_xy = geom.cell_to_world(ap.path.cells)
        ax.plot(cells_xy[:, 0], cells_xy[:, 1], ":", color=color, lw=1.0, alpha=0.7)
        ax.plot(ap.waypoints[:, 0], ap.waypoints[:, 1], "-", color=color, lw=2.0,
                label=f"v{ap.agent + 1} -> T{ap.target} ({ap.path_m:.0f} m)")
        ax.plot(ap.waypoints[1:-1, 0], ap.waypoints[1:-1, 1], ".", color=color, ms=6)
    a_xy, t_xy = ip.agent_xy, ip.target_xy
    ax.plot(a_xy[:, 0], a_xy[:, 1], "o", mfc="none", mec="red", ms=10, mew=2, label="agent start")
    ax.plot(t_xy[:, 0], t_xy[:, 1], "x", color="red", ms=10, mew=2, label="target")
    for j, (x, y) in enumerate(t_xy):
        ax.annotate(str(j), (x, y), textcoords="offset points", xytext=(6, 6), color="red")
    x0, x1, y0, y1 = geom.extent
    ax.set_xlim(x0, x1)
    ax.set_ylim(y0, y1)
    ax.set_xlabel("east (m)")
    ax.set_ylabel("north (m)")
    ax.set_aspect("equal")
    ax.set_title(title or "STAT plan: A* paths and Hungarian assignment")
    ax.legend(loc="upper center", bbox_to_anchor=(0.5, -0.08), ncol=2, fontsize=8)
    fig.tight_layout()
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(path, dpi=110)
    plt.close(fig)
    return path
