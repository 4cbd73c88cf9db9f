"""The mission definition: area, obstacles, agents, targets and the planner's settings.

These are the sections of a scenario file that the human mission initiator writes and
that both the simulator (``vehicle_sim``) and the ground station (``gcs``) read, so they
live here, in the package both may import. Each type is a frozen dataclass validated in
``__post_init__``; :func:`parse_mission` and :func:`parse_planner_config` build them from
parsed TOML and name the offending key on any error.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from .frames import GridGeometry
from .geodesy import LocalFrame
from .schema import ScenarioError, Table

__all__ = [
    "AgentSpec",
    "Area",
    "DangerZone",
    "Mission",
    "Obstacles",
    "PlannerConfig",
    "TargetSpec",
    "RunConfig",
    "agent_altitudes",
    "turn_radius_m",
    "parse_mission",
    "parse_planner_config",
    "parse_run_config",
]

#: Largest grid the planner accepts (cells per side); bigger grids are a typo in cell_m.
MAX_GRID_SIDE = 4096
#: Largest ``[[targets]] priority`` and ``[planner] unknown_target_priority``.
MAX_PRIORITY = 1e6


@dataclass(frozen=True)
class Area:
    """Mission area.

    Parameters
    ----------
    origin : LocalFrame
        WGS84 origin of the local ENU frame.
    bounds_m : tuple of 4 floats
        ``(xmin, ymin, xmax, ymax)`` in ENU metres.
    cell_m : float
        A* grid cell size (m).
    """

    origin: LocalFrame
    bounds_m: tuple[float, float, float, float]
    cell_m: float

    def __post_init__(self) -> None:
        xmin, ymin, xmax, ymax = self.bounds_m
        if not (xmin < xmax and ymin < ymax):
            raise ValueError("bounds_m must satisfy xmin < xmax and ymin < ymax")
        if not self.cell_m > 0:
            raise ValueError("cell_m must be > 0")

    @property
    def grid(self) -> GridGeometry:
        return GridGeometry.from_bounds(self.bounds_m, self.cell_m)

    def contains(self, x: float, y: float) -> bool:
        xmin, ymin, xmax, ymax = self.bounds_m
        return xmin <= x <= xmax and ymin <= y <= ymax


@dataclass(frozen=True)
class Obstacles:
    """Obstacle definition; :func:`planner.grid.build_occupancy` turns it into cells.

    Parameters
    ----------
    random_density : float
        Probability in ``[0, 1)`` that each cell is an obstacle (paper: 0.25).
    seed : int
        Seed of the ``numpy.random.Generator`` that draws the random cells.
    rects_m : tuple of (xmin, ymin, xmax, ymax)
        Rectangles (ENU m); every cell that overlaps one with positive area is blocked.
    cells : tuple of (row, col)
        Individual blocked cells.
    """

    random_density: float = 0.0
    seed: int = 0
    rects_m: tuple[tuple[float, float, float, float], ...] = ()
    cells: tuple[tuple[int, int], ...] = ()

    def __post_init__(self) -> None:
        if not 0.0 <= self.random_density < 1.0:
            raise ValueError("random_density must be in [0, 1)")
        for r in self.rects_m:
            if not (r[0] < r[2] and r[1] < r[3]):
                raise ValueError(f"rectangle {r} must satisfy xmin < xmax and ymin < ymax")


@dataclass(frozen=True)
class DangerZone:
    """A danger zone (scenario ``[[danger]]``): crossable, but each metre flown inside costs.

    Exactly one of ``rect``, ``polygon`` and ``cells`` is given; :mod:`planner.danger`
    turns it into grid cells (a rectangle or polygon: every cell it overlaps with positive
    area, as ``[obstacles] rects_m``).

    Parameters
    ----------
    id : str
        Its name in reports (``d1``, ``d2``, ... by default).
    cost_per_m : float
        Extra cost of each metre flown inside, in metres of path length per metre (> 0):
        with ``[planner] danger_weight = 1`` a metre inside counts as ``1 + cost_per_m``
        metres.
    rect : (xmin, ymin, xmax, ymax), optional
        ENU metres.
    polygon : tuple of (x, y), optional
        ENU metres, at least 3 vertices (even-odd rule).
    cells : tuple of (row, col), optional
    t_start, t_end : float
        The zone counts for ``t_start <= t < t_end`` (s of mission time).
    """

    id: str
    cost_per_m: float
    rect: tuple[float, float, float, float] | None = None
    polygon: tuple[tuple[float, float], ...] | None = None
    cells: tuple[tuple[int, int], ...] | None = None
    t_start: float = 0.0
    t_end: float = 1e9

    def __post_init__(self) -> None:
        if sum(v is not None for v in (self.rect, self.polygon, self.cells)) != 1:
            raise ValueError("a danger zone needs exactly one of rect, polygon and cells")
        if not (math.isfinite(self.cost_per_m) and self.cost_per_m > 0):
            raise ValueError("cost_per_m must be finite and > 0")
        if not self.t_start < self.t_end:
            raise ValueError("t_start must be < t_end")

    def active(self, t: float) -> bool:
        """Whether the zone counts at mission time ``t`` (s)."""
        return self.t_start <= t < self.t_end


@dataclass(frozen=True)
class AgentSpec:
    """One agent (fixed-wing vehicle) at launch; its MAVLink sysid is index + 1.

    Parameters
    ----------
    x, y : float
        Start position (ENU m).
    heading_deg : float
        Start heading, degrees clockwise from north (MAVLink's convention).
    speed : float
        Body forward speed ``u`` (m/s), held by the longitudinal loop.
    alt : float
        Altitude above the origin (m).
    bank_limit_deg : float
        Largest bank angle the autopilot commands (degrees; ArduPlane's ``ROLL_LIMIT_DEG``
        defaults to 45). With the speed it sets the turn radius the planner plans for
        (:attr:`turn_radius_m`).
    """

    x: float
    y: float
    heading_deg: float = 90.0
    speed: float = 25.0
    alt: float = 120.0
    bank_limit_deg: float = 45.0

    def __post_init__(self) -> None:
        if not self.speed > 0:
            raise ValueError("speed must be > 0")
        if not 5.0 <= self.bank_limit_deg <= 80.0:
            raise ValueError("bank_limit_deg must be in [5, 80]")

    @property
    def heading_rad(self) -> float:
        return math.radians(self.heading_deg)

    @property
    def turn_radius_m(self) -> float:
        """Radius (m) of a level coordinated turn at :attr:`speed` and :attr:`bank_limit_deg`."""
        return turn_radius_m(self.speed, self.bank_limit_deg)


#: Standard gravity (m/s^2).
G0 = 9.80665


def turn_radius_m(speed, bank_limit_deg):
    """Radius of a level coordinated turn, ``R = u^2 / (g tan(phi))`` (m).

    Parameters
    ----------
    speed : float or ndarray
        Air speed (m/s; no wind: ground speed).
    bank_limit_deg : float or ndarray
        Bank angle (degrees).
    """
    return np.asarray(speed, dtype=float) ** 2 / (G0 * np.tan(np.radians(bank_limit_deg)))


@dataclass(frozen=True)
class TargetSpec:
    """One target: constant velocity from ``(x, y)`` (static when ``vx = vy = 0``).

    Parameters
    ----------
    x, y : float
        Nominal start position (ENU m), which the mission initiator reports to the GCS.
    vx, vy : float
        Velocity (m/s).
    t_birth, t_death : float
        The target exists for ``t_birth <= t < t_death`` (s of mission time).
    sigma_pos_m, sigma_vel : float
        When > 0, the simulator draws the true start position (and velocity) from a
        Gaussian around the nominal values with these per-axis standard deviations
        (the paper's "random target location/motion" case); the GCS still starts from
        the nominal values and learns the truth from the feed.
    priority : float
        Importance of the target, a positive weight (1 by default). It counts only under
        ``[planner] objective = "weighted-time"`` (:func:`planner.assignment.assign_targets`).
    known : bool
        Whether the mission initiator tells the ground station about the target (True by
        default). The simulator flies and senses every target; the ground station's view
        of the scenario (:func:`gcs.scenario.parse_scenario`) leaves the unknown ones out,
        as if the file had not listed them, so it can only find them on the feed.
    """

    x: float
    y: float
    vx: float = 0.0
    vy: float = 0.0
    t_birth: float = 0.0
    t_death: float = 1e9
    sigma_pos_m: float = 0.0
    sigma_vel: float = 0.0
    priority: float = 1.0
    known: bool = True

    def __post_init__(self) -> None:
        if not isinstance(self.known, bool):
            raise ValueError("known must be a boolean")
        if not self.t_birth < self.t_death:
            raise ValueError("t_birth must be < t_death")
        if self.sigma_pos_m < 0 or self.sigma_vel < 0:
            raise ValueError("sigma_pos_m and sigma_vel must be >= 0")
        if not (math.isfinite(self.priority) and 0 < self.priority <= MAX_PRIORITY):
            raise ValueError(f"priority must be in (0, {MAX_PRIORITY:g}]")


@dataclass(frozen=True)
class Mission:
    """The mission initiator's definition: where, what is in the way, who and what for."""

    area: Area
    obstacles: Obstacles
    agents: tuple[AgentSpec, ...]
    targets: tuple[TargetSpec, ...]
    danger: tuple[DangerZone, ...] = ()

    def __post_init__(self) -> None:
        if not self.agents:
            raise ValueError("a mission needs at least one agent")


@dataclass(frozen=True)
class PlannerConfig:
    """Settings of the STAT planner and its replanning (scenario section ``[planner]``).

    Parameters
    ----------
    replan_period_s : float
        How often the GCS checks whether to replan (paper: 5 s, i.e. 0.2 Hz).
    move_threshold_m : float
        Replan when a target moved at least this far since the last plan (paper: 50 m).
    acceptance_radius_m : float
        Capture radius (m): an agent this close to its target has reached it. Also each
        waypoint's acceptance radius where the vehicle's own is not known.
    waypoint_radius_m : float or None
        The mission waypoints' acceptance radius (MAVLink ``param2``, m, 1 to 255).
        ``None`` (TOML ``"vehicle"``, the default): each vehicle's own (``WP_RADIUS`` on
        ArduPlane, ``NAV_ACC_RAD`` on PX4): ``param2`` is 0 once the ground station has
        read the vehicle's parameters, ``acceptance_radius_m`` before that and offline.
        Paths fitted to the flight model (``path_model = "fitted"``) carry their own.
    spare_agents : {"closest", "loiter"}
        More agents than targets: each spare agent goes to its closest target (paper),
        or loiters where it is.
    extra_targets : {"optimal", "drop-farthest"}
        More targets than agents: solve the rectangular assignment, or first leave out
        the targets farthest from every agent (paper).
    objective : {"time", "weighted-time"}
        What the assignment minimises. ``"time"`` (the default, the paper's): the total
        path length (initial plan) or flight time (replans), every target alike.
        ``"weighted-time"``: each target's time-to-reach weighted by its ``priority``, a
        target left without an agent charged the second wave's bound, and spare agents
        sent where priority times time saved is largest
        (:func:`planner.assignment.objective_cost`, docs/planner.md "Target priorities").
    unknown_target_priority : float
        The priority of a target the sensor finds during the mission that the scenario
        did not list (confirmed by the ground station's target registry), > 0.
    priority_order : {"parallel", "strict"}
        ``"parallel"`` (the default): every agent flies to its target at once.
        ``"strict"`` (needs ``objective = "weighted-time"``): an agent whose target is of
        lower priority than a target not yet reached (served by another agent) holds short
        of its target, on a loiter ``priority_hold_m`` before it on its path, and is
        released once every such target is reached, or when the higher one loses its
        agent or vanishes, or at the latest ``priority_hold_max_s`` after its first hold
        (docs/planner.md "Target priorities").
    priority_hold_m : float
        ``"strict"``: how far short of its target (m of path) a held agent circles, > 0.
    priority_hold_max_s : float
        ``"strict"``: the longest an agent is held (s of feed time from its first hold), > 0.
    prune_waypoints : bool
        Line-of-sight pruning of the A* cell path (few waypoints per mission).
    path_model : {"grid", "fitted", "flyable"}
        ``"grid"`` (the default): the paper's pruned A* cell path. ``"fitted"``: the
        grid path's waypoints and per-waypoint acceptance distances chosen so that
        ArduPlane's L1 controller, as :func:`planner.flight_model.fly_l1` predicts it,
        flies the mission clear of blocked cells (:func:`planner.flight_model.fit_waypoints`);
        its check is that prediction. ``"flyable"``: an
        agent whose grid path fails the flyability check (:func:`planner.flyable.check_flyable`)
        gets a path searched forward from its position and heading with turns no tighter
        than its turn radius (:attr:`AgentSpec.turn_radius_m`) where one is found. Either
        way every path sent is checked and reported per agent. The default is the grid
        path because it flew better in the safety benchmark (docs/planner.md).
    path_clearance_m : float
        The forward search keeps its path this far from blocked cells where it can (m);
        where it cannot, it searches again without (see :data:`planner.stat.SEARCH_LADDER`).
    search_budget : int
        Nodes one forward search may expand before it gives up (and the grid path is
        sent, reported as not flyable).
    min_separation_m : float
        The separation minimum between two aircraft (3D distance, m): the simulator's
        safety record counts the time any two live agents spend closer than this.
    altitude_layers_m : float
        Vertical spacing of one altitude layer per agent (m): agent ``i`` (sysid ``i + 1``)
        flies its missions, loiter included, ``i`` layers above its ``[[agents]] alt``,
        whatever target it is given, so replans and reassignments never bring two agents
        to one altitude. 0 (the default, the paper) flies every agent at its own ``alt``.
        A spacing of at least ``min_separation_m`` keeps any two agents apart.
    danger_weight : float
        How paths trade length against danger (``[[danger]]`` zones, :mod:`planner.danger`):
        a metre flown inside zones of total ``cost_per_m`` c costs ``1 + danger_weight * c``
        metres of path. 1 by default; 0 plans as if there were no zones.
    """

    replan_period_s: float = 5.0
    move_threshold_m: float = 50.0
    acceptance_radius_m: float = 50.0
    waypoint_radius_m: float | None = None
    spare_agents: str = "closest"
    extra_targets: str = "optimal"
    objective: str = "time"
    unknown_target_priority: float = 1.0
    priority_order: str = "parallel"
    priority_hold_m: float = 400.0
    priority_hold_max_s: float = 300.0
    prune_waypoints: bool = True
    path_model: str = "grid"
    path_clearance_m: float = 10.0
    search_budget: int = 20000
    min_separation_m: float = 50.0
    altitude_layers_m: float = 0.0
    danger_weight: float = 1.0

    def __post_init__(self) -> None:
        if self.spare_agents not in SPARE_AGENT_POLICIES:
            raise ValueError(f"spare_agents must be one of {SPARE_AGENT_POLICIES}")
        if self.path_model not in PATH_MODELS:
            raise ValueError(f"path_model must be one of {PATH_MODELS}")
        if self.extra_targets not in EXTRA_TARGET_POLICIES:
            raise ValueError(f"extra_targets must be one of {EXTRA_TARGET_POLICIES}")
        if self.objective not in OBJECTIVES:
            raise ValueError(f"objective must be one of {OBJECTIVES}")
        if not (math.isfinite(self.unknown_target_priority) and 0 < self.unknown_target_priority <= MAX_PRIORITY):
            raise ValueError(f"unknown_target_priority must be in (0, {MAX_PRIORITY:g}]")
        self._check_priority_order()
        if not (self.replan_period_s > 0 and self.move_threshold_m > 0 and self.acceptance_radius_m > 0):
            raise ValueError("replan_period_s, move_threshold_m and acceptance_radius_m must be > 0")
        if self.waypoint_radius_m is not None and not 1.0 <= self.waypoint_radius_m <= 255.0:
            raise ValueError("waypoint_radius_m must be in [1, 255] (MAVLink param2 in metres) or None")
        if not (0 <= self.path_clearance_m <= 1000 and self.search_budget >= 1):
            raise ValueError("path_clearance_m must be in [0, 1000] and search_budget >= 1")
        if not self.min_separation_m > 0:
            raise ValueError("min_separation_m must be > 0")
        if not 0 <= self.altitude_layers_m <= 1000:
            raise ValueError("altitude_layers_m must be in [0, 1000]")
        if not 0 <= self.danger_weight <= 1000:
            raise ValueError("danger_weight must be in [0, 1000]")

    def _check_priority_order(self) -> None:
        if self.priority_order not in PRIORITY_ORDERS:
            raise ValueError(f"priority_order must be one of {PRIORITY_ORDERS}")
        if self.priority_order == "strict" and self.objective != "weighted-time":
            raise ValueError(PRIORITY_ORDER_NEEDS)
        if not (0 < self.priority_hold_m <= MAX_HOLD_M and 0 < self.priority_hold_max_s <= MAX_HOLD_S):
            raise ValueError(f"priority_hold_m must be in (0, {MAX_HOLD_M:g}] and priority_hold_max_s in "
                             f"(0, {MAX_HOLD_S:g}]")


@dataclass(frozen=True)
class RunConfig:
    """Section ``[run]``, shared by the simulator and the ground station.

    Parameters
    ----------
    duration_s : float
        Mission time limit (s of simulated/feed time).
    seed : int
        Seed of the run's random streams (target draws, sensor noise, clutter, faults).
    on_complete : {"loiter", "rtl", "land"}
        What the ground station has the vehicles do when the mission is complete:
        ``"loiter"`` leaves each circling its target (its mission's last item);
        ``"rtl"`` switches every vehicle it heard to RTL; ``"land"`` sends each a landing
        mission to its launch point (``gcs.live.landing``).
    fence : {"area", "area+obstacles", "none"}
        The geofence the ground station gives each vehicle: the area only (the default),
        the area and the obstacles as exclusion zones (for obstacles that are no-fly zones,
        on maps whose free space is flyable), or none.
    fence_margin_m : float
        The fence's area is the mission's grown by this on every side (m): a loiter over a
        target at the edge and a turn back in stay inside it.
    """

    duration_s: float = 900.0
    seed: int = 1
    on_complete: str = "loiter"
    fence: str = "area"
    fence_margin_m: float = 250.0

    def __post_init__(self) -> None:
        if not self.duration_s > 0:
            raise ValueError("duration_s must be > 0")
        if self.seed < 0:
            raise ValueError("seed must be >= 0")
        if self.on_complete not in ON_COMPLETE:
            raise ValueError(f"on_complete must be one of {ON_COMPLETE}")
        if self.fence not in FENCE_CHOICES:
            raise ValueError(f"fence must be one of {FENCE_CHOICES}")
        if not 0 <= self.fence_margin_m <= 10_000:
            raise ValueError("fence_margin_m must be in [0, 10000] m")


def parse_run_config(root: Table) -> RunConfig:
    """Validate the ``[run]`` section (all keys optional)."""
    t = root.table("run")
    defaults = RunConfig()
    cfg = RunConfig(
        duration_s=t.number("duration_s", defaults.duration_s, gt=0.0, max=7 * 86400.0),
        seed=t.integer("seed", defaults.seed, min=0, max=2**63 - 1),
        on_complete=t.string("on_complete", defaults.on_complete, choices=ON_COMPLETE),
        fence=t.string("fence", defaults.fence, choices=FENCE_CHOICES),
        fence_margin_m=t.number("fence_margin_m", defaults.fence_margin_m, min=0.0, max=10_000.0),
    )
    t.done()
    return cfg


SPARE_AGENT_POLICIES = ("closest", "loiter")
EXTRA_TARGET_POLICIES = ("optimal", "drop-farthest")
#: ``[planner] objective``: what the assignment minimises (:mod:`planner.assignment`).
OBJECTIVES = ("time", "weighted-time")
#: ``[planner] priority_order``: whether lower-priority agents wait for the important targets.
PRIORITY_ORDERS = ("parallel", "strict")
#: Under ``"time"`` priorities count for nothing, so there is no order to keep: refused
#: rather than silently ignored.
PRIORITY_ORDER_NEEDS = ('priority_order = "strict" needs objective = "weighted-time" '
                        '(under "time" priorities count for nothing)')
#: Largest ``[planner] priority_hold_m`` (m) and ``priority_hold_max_s`` (s).
MAX_HOLD_M = 10000.0
MAX_HOLD_S = 86400.0
PATH_MODELS = ("fitted", "flyable", "grid")
#: ``[run] on_complete``: what the vehicles do once the mission is complete.
ON_COMPLETE = ("loiter", "rtl", "land")
#: ``[run] fence``: what the ground station fences.
FENCE_CHOICES = ("area", "area+obstacles", "none")


def parse_mission(root: Table) -> Mission:
    """Validate the ``[area]``, ``[obstacles]``, ``[[agents]]``, ``[[targets]]`` and ``[[danger]]`` sections.

    Parameters
    ----------
    root : Table
        The document root. Only the five sections above are read (and marked used).

    Raises
    ------
    ScenarioError
        Naming the first offending key.
    """
    area = _parse_area(root.table("area", required=True))
    obstacles = _parse_obstacles(root.table("obstacles"), area)
    agents = tuple(_parse_agent(t, area) for t in root.tables("agents", required=True))
    if not agents:
        raise ScenarioError("agents", "at least one [[agents]] table is required")
    targets = tuple(_parse_target(t, area) for t in root.tables("targets", required=True))
    if not targets:
        raise ScenarioError("targets", "at least one [[targets]] table is required")
    _check_unknown_targets(targets)
    danger = parse_danger(root, area)
    return Mission(area=area, obstacles=obstacles, agents=agents, targets=targets, danger=danger)


def agent_altitudes(mission: Mission, config: PlannerConfig) -> np.ndarray:
    """The altitude each agent's missions fly at (m above home), shape (N,).

    ``[[agents]] alt`` plus the agent's altitude layer (:attr:`PlannerConfig.altitude_layers_m`).
    """
    base = np.array([a.alt for a in mission.agents], dtype=float)
    return base + np.arange(len(base)) * config.altitude_layers_m


def parse_planner_config(root: Table) -> PlannerConfig:
    """Validate the ``[planner]`` section (all keys optional, defaults as documented)."""
    t = root.table("planner")
    defaults = PlannerConfig()
    cfg = PlannerConfig(
        replan_period_s=t.number("replan_period_s", defaults.replan_period_s, gt=0.0, max=3600.0),
        move_threshold_m=t.number("move_threshold_m", defaults.move_threshold_m, gt=0.0),
        acceptance_radius_m=t.number("acceptance_radius_m", defaults.acceptance_radius_m, gt=0.0, max=10000.0),
        waypoint_radius_m=_waypoint_radius(t),
        spare_agents=t.string("spare_agents", defaults.spare_agents, choices=SPARE_AGENT_POLICIES),
        extra_targets=t.string("extra_targets", defaults.extra_targets, choices=EXTRA_TARGET_POLICIES),
        objective=t.string("objective", defaults.objective, choices=OBJECTIVES),
        unknown_target_priority=t.number("unknown_target_priority", defaults.unknown_target_priority, gt=0.0,
                                         max=MAX_PRIORITY),
        **_priority_order(t, defaults),
        prune_waypoints=t.boolean("prune_waypoints", defaults.prune_waypoints),
        path_model=t.string("path_model", defaults.path_model, choices=PATH_MODELS),
        path_clearance_m=t.number("path_clearance_m", defaults.path_clearance_m, min=0.0, max=1000.0),
        search_budget=t.integer("search_budget", defaults.search_budget, min=1, max=10_000_000),
        min_separation_m=t.number("min_separation_m", defaults.min_separation_m, gt=0.0, max=10000.0),
        altitude_layers_m=t.number("altitude_layers_m", defaults.altitude_layers_m, min=0.0, max=1000.0),
        danger_weight=t.number("danger_weight", defaults.danger_weight, min=0.0, max=1000.0),
    )
    t.done()
    return cfg


def _priority_order(t: Table, defaults: PlannerConfig) -> dict:
    """``priority_order`` and its hold's keys; ``"strict"`` only with ``objective = "weighted-time"``."""
    order = t.string("priority_order", defaults.priority_order, choices=PRIORITY_ORDERS)
    if order == "strict" and t.string("objective", defaults.objective, choices=OBJECTIVES) != "weighted-time":
        raise ScenarioError(t.key("priority_order"), f'"strict" needs {t.key("objective")} = "weighted-time" '
                            '(under "time" priorities count for nothing)')
    return dict(priority_order=order,
                priority_hold_m=t.number("priority_hold_m", defaults.priority_hold_m, gt=0.0, max=MAX_HOLD_M),
                priority_hold_max_s=t.number("priority_hold_max_s", defaults.priority_hold_max_s, gt=0.0,
                                             max=MAX_HOLD_S))


def _waypoint_radius(t: Table) -> float | None:
    """``waypoint_radius_m``: a number of metres, or ``"vehicle"`` (each vehicle's own)."""
    if not t.has("waypoint_radius_m") or isinstance(t.peek("waypoint_radius_m"), str):
        t.string("waypoint_radius_m", "vehicle", choices=("vehicle",))
        return None
    return t.number("waypoint_radius_m", min=1.0, max=255.0)


def _parse_area(t: Table) -> Area:
    o = t.table("origin", required=True)
    origin = LocalFrame(
        lat0=o.number("lat", min=-90.0, max=90.0),
        lon0=o.number("lon", min=-180.0, max=180.0),
        alt0=o.number("alt", 0.0, min=-500.0, max=9000.0),
    )
    o.done()
    bounds = t.number_list("bounds_m", length=4)
    xmin, ymin, xmax, ymax = bounds
    if not xmin < xmax:
        raise ScenarioError(t.key("bounds_m"), f"xmin ({xmin:g}) must be < xmax ({xmax:g})")
    if not ymin < ymax:
        raise ScenarioError(t.key("bounds_m"), f"ymin ({ymin:g}) must be < ymax ({ymax:g})")
    cell = t.number("cell_m", gt=0.0)
    side = max((xmax - xmin) / cell, (ymax - ymin) / cell)
    if side > MAX_GRID_SIDE:
        raise ScenarioError(t.key("cell_m"),
                            f"gives a grid of {side:.0f} cells per side (at most {MAX_GRID_SIDE}); use larger cells")
    t.done()
    return Area(origin=origin, bounds_m=bounds, cell_m=cell)


def _parse_obstacles(t: Table, area: Area) -> Obstacles:
    density = t.number("random_density", 0.0, min=0.0, lt=1.0)
    seed = t.integer("seed", 0, min=0)
    rects = t.list_of_number_lists("rects_m", length=4)
    for i, r in enumerate(rects):
        if not (r[0] < r[2] and r[1] < r[3]):
            raise ScenarioError(f"{t.key('rects_m')}[{i}]", "must be [xmin, ymin, xmax, ymax] with xmin < xmax, ymin < ymax")
    cells = t.list_of_number_lists("cells", length=2, integer=True)
    rows, cols = area.grid.shape
    for i, (r, c) in enumerate(cells):
        if not (0 <= r < rows and 0 <= c < cols):
            raise ScenarioError(f"{t.key('cells')}[{i}]", f"cell [{r}, {c}] is outside the {rows}x{cols} grid")
    t.done()
    return Obstacles(random_density=density, seed=seed, rects_m=rects, cells=cells)


def parse_danger(root: Table, area: Area) -> tuple[DangerZone, ...]:
    """Validate the ``[[danger]]`` zones (optional; docs/scenario.md).

    Each zone has exactly one of ``rect``, ``polygon`` (ENU m, inside ``area.bounds_m``)
    and ``cells`` (inside the grid), a ``cost_per_m`` > 0 and an optional time window.
    """
    zones = []
    xmin, ymin, xmax, ymax = area.bounds_m
    inside = lambda x, y: xmin <= x <= xmax and ymin <= y <= ymax  # noqa: E731
    for i, t in enumerate(root.tables("danger")):
        shapes = [name for name in ("rect", "polygon", "cells") if t.has(name)]
        if len(shapes) != 1:
            got = ", ".join(shapes) if shapes else "none"
            raise ScenarioError(t.path, f"needs exactly one of rect, polygon and cells (got {got})")
        rect = polygon = cells = None
        if shapes[0] == "rect":
            rect = t.number_list("rect", length=4)
            if not (rect[0] < rect[2] and rect[1] < rect[3]):
                raise ScenarioError(t.key("rect"), "must be [xmin, ymin, xmax, ymax] with xmin < xmax, ymin < ymax")
            if not (inside(rect[0], rect[1]) and inside(rect[2], rect[3])):
                raise ScenarioError(t.key("rect"), f"{list(rect)} is outside area.bounds_m {list(area.bounds_m)}")
        elif shapes[0] == "polygon":
            polygon = t.list_of_number_lists("polygon", length=2)
            if len(polygon) < 3:
                raise ScenarioError(t.key("polygon"), f"needs at least 3 vertices, got {len(polygon)}")
            for j, (x, y) in enumerate(polygon):
                if not inside(x, y):
                    raise ScenarioError(f"{t.key('polygon')}[{j}]",
                                        f"({x:g}, {y:g}) is outside area.bounds_m {list(area.bounds_m)}")
            twice_area = sum(x0 * y1 - x1 * y0 for (x0, y0), (x1, y1) in zip(polygon, polygon[1:] + polygon[:1]))
            if not abs(twice_area) > 0:
                raise ScenarioError(t.key("polygon"), "has zero area")
        else:
            cells = t.list_of_number_lists("cells", length=2, integer=True)
            if not cells:
                raise ScenarioError(t.key("cells"), "needs at least one [row, col]")
            rows, cols = area.grid.shape
            for j, (r, c) in enumerate(cells):
                if not (0 <= r < rows and 0 <= c < cols):
                    raise ScenarioError(f"{t.key('cells')}[{j}]", f"cell [{r}, {c}] is outside the {rows}x{cols} grid")
        cost = t.number("cost_per_m", gt=0.0, max=1000.0)
        t_start = t.number("t_start", 0.0, min=0.0)
        t_end = t.number("t_end", 1e9, gt=0.0)
        if not t_start < t_end:
            raise ScenarioError(t.key("t_end"), f"must be > t_start ({t_start:g}), got {t_end:g}")
        name = t.string("id", f"d{i + 1}")
        if not 1 <= len(name) <= 56 or not name.isprintable():
            raise ScenarioError(t.key("id"), f"must be 1-56 printable characters, got {name!r}")
        if any(z.id == name for z in zones):
            raise ScenarioError(t.key("id"), f"{name!r} is already the id of another zone")
        t.done()
        zones.append(DangerZone(id=name, cost_per_m=cost, rect=rect, polygon=polygon, cells=cells,
                                t_start=t_start, t_end=t_end))
    return tuple(zones)


def _parse_position(t: Table, area: Area) -> tuple[float, float]:
    x = t.number("x")
    y = t.number("y")
    if not area.contains(x, y):
        xmin, ymin, xmax, ymax = area.bounds_m
        bad = "x" if not xmin <= x <= xmax else "y"
        raise ScenarioError(t.key(bad), f"({x:g}, {y:g}) is outside area.bounds_m {list(area.bounds_m)}")
    return x, y


def _parse_agent(t: Table, area: Area) -> AgentSpec:
    x, y = _parse_position(t, area)
    spec = AgentSpec(
        x=x,
        y=y,
        heading_deg=t.number("heading_deg", 90.0, min=-360.0, max=360.0),
        speed=t.number("speed", 25.0, gt=0.0, max=150.0),
        alt=t.number("alt", 120.0, min=0.0, max=5000.0),
        bank_limit_deg=t.number("bank_limit_deg", AgentSpec.bank_limit_deg, min=5.0, max=80.0),
    )
    t.done()
    return spec


def _check_unknown_targets(targets: tuple[TargetSpec, ...]) -> None:
    """``known = false`` targets come after every known one, and one target at least is known.

    Target ids are positions in ``[[targets]]``. The ground station numbers the known
    targets only, the simulator every target: with the unknown ones last, both give each
    known target the same id, and the unknown ones the ids after them in the truth.
    """
    if not any(tg.known for tg in targets):
        raise ScenarioError("targets", "at least one [[targets]] table must be known (the ground station plans on "
                                       "them from the start)")
    first = next((j for j, tg in enumerate(targets) if not tg.known), len(targets))
    late = next((j for j in range(first, len(targets)) if targets[j].known), None)
    if late is not None:
        raise ScenarioError(f"targets[{late}].known", f"a known target must come before every unknown one "
                                                      f"(targets[{first}] has known = false)")


def _parse_target(t: Table, area: Area) -> TargetSpec:
    x, y = _parse_position(t, area)
    vx = t.number("vx", 0.0, min=-150.0, max=150.0)
    vy = t.number("vy", 0.0, min=-150.0, max=150.0)
    t_birth = t.number("t_birth", 0.0, min=0.0)
    t_death = t.number("t_death", 1e9, gt=0.0)
    if not t_birth < t_death:
        raise ScenarioError(t.key("t_death"), f"must be > t_birth ({t_birth:g}), got {t_death:g}")
    spec = TargetSpec(
        x=x, y=y, vx=vx, vy=vy, t_birth=t_birth, t_death=t_death,
        sigma_pos_m=t.number("sigma_pos_m", 0.0, min=0.0),
        sigma_vel=t.number("sigma_vel", 0.0, min=0.0),
        priority=t.number("priority", 1.0, gt=0.0, max=MAX_PRIORITY),
        known=t.boolean("known", True),
    )
    t.done()
    return spec
