"""The simulator's view of a scenario file: mission, run, ``[sensor]``, ``[faults]``, ``[sim]``.

The planner package validates ``[area]``, ``[obstacles]``, ``[[agents]]``,
``[[targets]]`` and ``[run]``; this module validates the three sections the simulator
owns (``[sensor]``, ``[faults]`` and ``[sim]``, see :data:`planner.schema.SECTIONS`) and
only checks that the sections the ground station owns (``[planner]``, ``[tracker]``) are
tables. Three of the planner's keys are read too: ``acceptance_radius_m`` (the default
acceptance radius of mission items that carry none), ``min_separation_m`` (what the
safety record measures against) and ``altitude_layers_m`` (each aircraft is launched at
its layer's altitude).

Agents are named by their **0-based index** in ``[[agents]]`` (sysid = index + 1), as in
the rest of the scenario schema.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from pathlib import Path

from planner.mission import Area, Mission, PlannerConfig, RunConfig, parse_mission, parse_run_config
from planner.radar import RadarConfig, parse_radar
from planner.schema import SECTIONS, ScenarioError, Table, load_toml

from . import params as _params
from .battery import CRUISE_CURRENT_A
from .guidance import GUIDANCE_MODES
from .modes import MODES

__all__ = [
    "AUTOPILOTS",
    "AgentSim",
    "FaultConfig",
    "KillEvent",
    "LinkLossWindow",
    "ModeChangeEvent",
    "ObstacleEvent",
    "RebootEvent",
    "SENSOR_KINDS",
    "SensorConfig",
    "SimConfig",
    "SimScenario",
    "TELEMETRY_MODES",
    "VehicleParams",
    "load_sim_scenario",
    "parse_faults",
    "parse_sensor",
    "parse_sim",
    "parse_sim_scenario",
]


#: ``[sensor] kind`` values.
SENSOR_KINDS = ("position", "radar")


@dataclass(frozen=True)
class SensorConfig:
    """The third-party ("central command") sensor, section ``[sensor]``.

    Parameters
    ----------
    rate_hz : float
        Scans per second of simulated time (default 1).
    p_detect : float
        Probability that each live agent and target is detected in a scan (default 0.95).
    sigma_m : float
        Standard deviation of the position noise per axis (m, default 10).
    clutter_rate : float
        Mean number of false detections per scan, Poisson, uniform over ``bounds_m``
        (default 20).
    name : str
        The ``sensor`` field of every feed scan (default ``"central-1"``).
    kind : {"position", "radar"}
        ``position``: noisy ENU positions (the paper's sensor); ``radar``: a rotating
        radar measuring slant range and azimuth from its site (``radar``), one scan per
        rotation (``rate_hz`` is ``1 / rotation_period_s``; ``sigma_m`` is not used).
    radar : RadarConfig, optional
        The radar, when ``kind = "radar"``.
    """

    rate_hz: float = 1.0
    p_detect: float = 0.95
    sigma_m: float = 10.0
    clutter_rate: float = 20.0
    name: str = "central-1"
    kind: str = "position"
    radar: RadarConfig | None = None

    def __post_init__(self) -> None:
        if self.kind not in SENSOR_KINDS:
            raise ValueError(f"kind must be one of {SENSOR_KINDS}")
        if (self.kind == "radar") != (self.radar is not None):
            raise ValueError("a radar sensor needs its radar, and only a radar sensor has one")
        if not 0.0 < self.rate_hz <= 100.0:
            raise ValueError("rate_hz must be in (0, 100]")
        if not 0.0 <= self.p_detect <= 1.0:
            raise ValueError("p_detect must be in [0, 1]")
        if not self.sigma_m >= 0.0:
            raise ValueError("sigma_m must be >= 0")
        if not 0.0 <= self.clutter_rate <= 1000.0:
            raise ValueError("clutter_rate must be in [0, 1000]")
        if not self.name:
            raise ValueError("name must not be empty")


@dataclass(frozen=True)
class KillEvent:
    """At simulated time ``t`` agent ``agent`` (0-based) dies: it stops flying, stops
    answering on MAVLink and vanishes from the sensor."""

    t: float
    agent: int

    def __post_init__(self) -> None:
        if not self.t >= 0.0:
            raise ValueError("t must be >= 0")
        if self.agent < 0:
            raise ValueError("agent must be >= 0")


@dataclass(frozen=True)
class LinkLossWindow:
    """During ``t <= time < t_end`` the MAVLink link of ``agent`` (or of every agent when
    ``agent`` is None) drops every packet, both directions. The aircraft keeps flying."""

    t: float
    t_end: float
    agent: int | None = None

    def __post_init__(self) -> None:
        if not 0.0 <= self.t < self.t_end:
            raise ValueError("link loss window needs 0 <= t < t_end")
        if self.agent is not None and self.agent < 0:
            raise ValueError("agent must be >= 0")

    def covers(self, agent: int, time: float) -> bool:
        """Whether this window cuts ``agent``'s link at simulated ``time`` (s)."""
        return (self.agent is None or self.agent == agent) and self.t <= time < self.t_end


@dataclass(frozen=True)
class RebootEvent:
    """At simulated time ``t`` the autopilot of agent ``agent`` (0-based) restarts in flight:
    for ``down_s`` seconds it sends and answers nothing and the aircraft holds its heading
    and speed; then it comes back with fresh MAVLink state (see ``docs/vehicle_sim.md``)."""

    t: float
    agent: int
    down_s: float = 10.0

    def __post_init__(self) -> None:
        if not self.t >= 0.0:
            raise ValueError("t must be >= 0")
        if self.agent < 0:
            raise ValueError("agent must be >= 0")
        if not 0.0 < self.down_s <= 3600.0:
            raise ValueError("down_s must be in (0, 3600]")

    def down(self, agent: int, time: float) -> bool:
        """Whether ``agent``'s autopilot is off at simulated ``time`` (s)."""
        return agent == self.agent and self.t <= time < self.t + self.down_s


@dataclass(frozen=True)
class ModeChangeEvent:
    """At simulated time ``t`` the pilot of agent ``agent`` (0-based) moves the mode switch on
    the transmitter: the vehicle switches to ``mode`` (a :data:`vehicle_sim.modes.MODES`
    name) by itself, as ArduPlane does on an RC mode change."""

    t: float
    agent: int
    mode: str

    def __post_init__(self) -> None:
        if not self.t >= 0.0:
            raise ValueError("t must be >= 0")
        if self.agent < 0:
            raise ValueError("agent must be >= 0")
        if self.mode not in MODES:
            raise ValueError(f"mode must be one of {', '.join(MODES)}")


#: Longest ``id`` of an obstacle event (characters): with a ``.k`` suffix, within the feed's 64.
OBSTACLE_ID_MAX = 56


@dataclass(frozen=True)
class ObstacleEvent:
    """At simulated time ``t`` an obstacle appears (a pop-up obstacle): the world's blocked
    grid gains its cells and the sensor reports it on the feed (``docs/vehicle_sim.md``).

    Exactly one of ``rect`` and ``cells`` is given.

    Parameters
    ----------
    t : float
    id : str
        Its name on the feed (1-56 characters: a ``cells`` event sent as several
        rectangles names them ``<id>.1``, ``<id>.2``, ..., within the feed's 64).
    rect : (x0, y0, x1, y1), optional
        ENU metres, ``x0 < x1``, ``y0 < y1``: every grid cell it overlaps with positive area
        is blocked (as ``[obstacles] rects_m``).
    cells : tuple of (row, col), optional
        The grid cells blocked, at least one.
    """

    t: float
    id: str
    rect: tuple[float, float, float, float] | None = None
    cells: tuple[tuple[int, int], ...] | None = None

    def __post_init__(self) -> None:
        if not self.t >= 0.0:
            raise ValueError("t must be >= 0")
        if not 0 < len(self.id) <= OBSTACLE_ID_MAX:
            raise ValueError(f"id must be 1-{OBSTACLE_ID_MAX} characters")
        if (self.rect is None) == (self.cells is None):
            raise ValueError("give exactly one of rect and cells")
        if self.rect is not None and not (self.rect[0] < self.rect[2] and self.rect[1] < self.rect[3]):
            raise ValueError("rect must be (x0, y0, x1, y1) with x0 < x1 and y0 < y1")
        if self.cells is not None and not self.cells:
            raise ValueError("cells must not be empty")


@dataclass(frozen=True)
class FaultConfig:
    """Section ``[faults]``.

    Parameters
    ----------
    kills : tuple of KillEvent
    link_loss : tuple of LinkLossWindow
    packet_loss : float
        Probability in ``[0, 1)`` that any one MAVLink packet (either direction) is
        dropped; drawn from the run's seeded generator.
    reboots : tuple of RebootEvent
    mode_changes : tuple of ModeChangeEvent
        The pilots' mode switches.
    obstacles : tuple of ObstacleEvent
        Pop-up obstacles, in the order of the file.
    """

    kills: tuple[KillEvent, ...] = ()
    link_loss: tuple[LinkLossWindow, ...] = ()
    packet_loss: float = 0.0
    reboots: tuple[RebootEvent, ...] = ()
    mode_changes: tuple[ModeChangeEvent, ...] = ()
    obstacles: tuple[ObstacleEvent, ...] = ()

    def __post_init__(self) -> None:
        if not 0.0 <= self.packet_loss < 1.0:
            raise ValueError("packet_loss must be in [0, 1)")

    def link_down(self, agent: int, time: float) -> bool:
        """Whether a link-loss window covers ``agent`` at simulated ``time``."""
        return any(w.covers(agent, time) for w in self.link_loss)

    def autopilot_down(self, agent: int, time: float) -> bool:
        """Whether ``agent``'s autopilot is rebooting at simulated ``time``."""
        return any(r.down(agent, time) for r in self.reboots)


#: ``[sim] l1_period_s`` range (s): ArduPlane's ``NAVL1_PERIOD`` range.
L1_PERIOD_RANGE_S = (1.0, 60.0)
#: ``[sim] l1_damping`` range: ArduPlane's ``NAVL1_DAMPING`` range.
L1_DAMPING_RANGE = (0.6, 1.0)
#: Largest ``[sim] wp_radius_m`` (m), as ``[planner] acceptance_radius_m``'s.
WP_RADIUS_MAX_M = 10000.0


@dataclass(frozen=True)
class VehicleParams:
    """One agent's own parameter values at launch, a ``[[sim.vehicle_params]]`` table.

    Sim-only: they let an aircraft's parameters differ from what the mission file says
    (its ``[[agents]]`` speed and bank limit, the ``[sim]`` guidance values), as a real
    aircraft's may.

    Parameters
    ----------
    agent : int
        0-based agent index.
    values : tuple of (name, value)
        :data:`vehicle_sim.params.PARAMS` names with values each parameter accepts (an
        integer parameter's a whole number), sorted by name.
    """

    agent: int
    values: tuple[tuple[str, float], ...] = ()

    def __post_init__(self) -> None:
        if self.agent < 0:
            raise ValueError("agent must be >= 0")
        names = [n for n, _ in self.values]
        if names != sorted(set(names)):
            raise ValueError("values must be sorted by name, each name once")
        for name, value in self.values:
            if name not in _params.NAMES:
                raise ValueError(f"{name!r} is not a parameter")
            spec = _params.spec(name)
            got, why = _params.check_value(spec, value)
            if got is None or got != value:
                raise ValueError(why or f"{name} must be a whole number ({spec.type_name})")


#: ``[[sim.agents]] gps_fix_s`` meaning "never": the aircraft never passes its prearm checks.
GPS_NEVER = -1.0
#: Largest ``gps_fix_s`` (s).
GPS_FIX_MAX_S = 3600.0
#: ``[sim] telemetry`` values: ``"streaming"`` sends every stream at its default rate from
#: the start (the default); ``"on-request"`` only HEARTBEAT until the ground station asks.
TELEMETRY_MODES = ("streaming", "on-request")
#: Largest ``battery_used_mah`` (mAh), as ``BATT_CAPACITY``'s range.
BATTERY_MAH_MAX = 1e6
#: Largest ``fence_capacity`` (items): the mission server's own capacity of every list.
FENCE_CAPACITY_MAX = 724
#: Largest ``[sim] battery_current_a`` (A).
BATTERY_CURRENT_MAX_A = 1000.0
#: ``[[sim.agents]] autopilot`` values: the firmware a vehicle presents itself as on
#: MAVLink (:mod:`vehicle_sim.mav.px4`); the aircraft flies the same either way.
AUTOPILOTS = ("ardupilot", "px4")


@dataclass(frozen=True)
class AgentSim:
    """One agent's simulator-only settings, a ``[[sim.agents]]`` table.

    Parameters
    ----------
    agent : int
        0-based agent index.
    on_ground : bool
        Start parked at the launch point, disarmed, altitude 0 above home, speed 0, heading
        kept, waiting for an arm and an AUTO takeoff (:mod:`vehicle_sim.ground`). False
        (the default): airborne, armed, in AUTO, at its altitude layer, as every agent
        without a table.
    gps_fix_s : float
        Simulated time (s, in [0, 3600]) of the first 3D fix of an aircraft on the ground;
        until then it fails its prearm checks. :data:`GPS_NEVER` (-1): never (a vehicle that
        never gets ready). Only with ``on_ground``.
    battery_used_mah : float
        Charge already used from its battery at launch (mAh, in [0, 10^6]; default 0, a full
        pack), so a test of the low-battery failsafe needs no long flight
        (:mod:`vehicle_sim.battery`).
    fence_capacity : int, optional
        FENCE items its autopilot can store (``MISSION_COUNT`` over it: ``NO_SPACE``); None
        (the default): ``[sim] fence_capacity``.
    autopilot : {"ardupilot", "px4"}
        The firmware its MAVLink vehicle presents itself as: ArduPlane 4.5 (the default) or
        PX4 (HEARTBEAT, modes, parameter names and encoding, missions without a home item;
        :mod:`vehicle_sim.mav.px4`).
    """

    agent: int
    on_ground: bool = False
    gps_fix_s: float = 5.0
    battery_used_mah: float = 0.0
    fence_capacity: int | None = None
    autopilot: str = "ardupilot"

    def __post_init__(self) -> None:
        if self.agent < 0:
            raise ValueError("agent must be >= 0")
        if not 0.0 <= self.battery_used_mah <= BATTERY_MAH_MAX:
            raise ValueError(f"battery_used_mah must be in [0, {BATTERY_MAH_MAX:g}]")
        if self.fence_capacity is not None and not 0 <= self.fence_capacity <= FENCE_CAPACITY_MAX:
            raise ValueError(f"fence_capacity must be in [0, {FENCE_CAPACITY_MAX}]")
        if not (self.gps_fix_s == GPS_NEVER or 0.0 <= self.gps_fix_s <= GPS_FIX_MAX_S):
            raise ValueError(f"gps_fix_s must be in [0, {GPS_FIX_MAX_S:g}] or {GPS_NEVER:g} (never)")
        if self.autopilot not in AUTOPILOTS:
            raise ValueError(f"autopilot must be one of {AUTOPILOTS}")

    @property
    def px4(self) -> bool:
        """Whether the vehicle presents itself as PX4."""
        return self.autopilot == "px4"

    @property
    def fix_at_s(self) -> float:
        """The fix time (s) as :class:`vehicle_sim.ground.GroundState` takes it (``inf``: never)."""
        return float("inf") if self.gps_fix_s == GPS_NEVER else float(self.gps_fix_s)


@dataclass(frozen=True)
class SimConfig:
    """How the simulated autopilots steer along their missions, section ``[sim]``.

    Parameters
    ----------
    guidance : {"pursuit", "l1"}
        ``"pursuit"`` (default, the paper's): the heading command is the bearing to the
        active waypoint, which is reached inside its acceptance radius. ``"l1"``:
        ArduPlane's L1 controller follows the line from the previous point to the active
        one with a lateral acceleration capped by the agent's bank limit
        (:attr:`planner.mission.AgentSpec.bank_limit_deg`), and switches waypoints with
        turn anticipation and ArduPlane's passed-point test (see ``docs/vehicle_sim.md``).
        Loiter circles are flown the same way in both modes.
    l1_period_s : float
        L1 period (s), ArduPlane's ``NAVL1_PERIOD`` (default 17, its default; range
        [1, 60]). Used only with ``guidance = "l1"``.
    l1_damping : float
        L1 damping ratio, ArduPlane's ``NAVL1_DAMPING`` (default 0.75, its default; range
        [0.6, 1]). Used only with ``guidance = "l1"``.
    wp_radius_m : float
        Radius the turn distance is taken from (m), ArduPlane's ``WP_RADIUS`` (default 90,
        its default; >= 0, 0 turns turn anticipation off): a waypoint is reached within
        ``min(wp_radius_m, L1) * min(turn angle, 90 deg) / 90 deg`` of it, unless the
        mission item gives its own acceptance distance (param2 > 0), which replaces it (as
        ArduPlane's ``verify_nav_wp``). Used only with ``guidance = "l1"``.
        The aircraft fly it as their ``WP_RADIUS`` parameter, a whole number of metres.
    vehicle_params : tuple of VehicleParams
        Agents' own parameter values at launch (``[[sim.vehicle_params]]``), at most one
        table per agent; the agent indices are checked against the mission by
        :class:`SimScenario`.
    agents : tuple of AgentSim
        Agents' simulator settings (``[[sim.agents]]``: a ground start), at most one table
        per agent, checked against the mission by :class:`SimScenario`; agents without
        one start airborne.
    telemetry : {"streaming", "on-request"}
        What every vehicle sends unasked: ``"streaming"`` (default) every stream at its
        default rate; ``"on-request"`` only HEARTBEAT (1 Hz) and answers until the ground
        station asks (``MAV_CMD_SET_MESSAGE_INTERVAL``, ``REQUEST_DATA_STREAM``).
    fence_capacity : int
        FENCE items each vehicle can store (default 724, as every list; an ``[[sim.agents]]``
        table may give one its own): a real autopilot's fence store is small (ArduPilot's
        is about 84 items on a Pixhawk), and a ``MISSION_COUNT`` over it is answered
        ``MAV_MISSION_NO_SPACE``.
    battery_current_a : float
        Current every aircraft draws while flying (A, in [0, 1000], default
        :data:`vehicle_sim.battery.CRUISE_CURRENT_A`, 15).
    """

    guidance: str = "pursuit"
    l1_period_s: float = 17.0
    l1_damping: float = 0.75
    wp_radius_m: float = 90.0
    vehicle_params: tuple[VehicleParams, ...] = ()
    agents: tuple[AgentSim, ...] = ()
    telemetry: str = "streaming"
    fence_capacity: int = FENCE_CAPACITY_MAX
    battery_current_a: float = CRUISE_CURRENT_A

    def __post_init__(self) -> None:
        if not 0 <= self.fence_capacity <= FENCE_CAPACITY_MAX:
            raise ValueError(f"fence_capacity must be in [0, {FENCE_CAPACITY_MAX}]")
        if not 0.0 <= self.battery_current_a <= BATTERY_CURRENT_MAX_A:
            raise ValueError(f"battery_current_a must be in [0, {BATTERY_CURRENT_MAX_A:g}]")
        if self.guidance not in GUIDANCE_MODES:
            raise ValueError(f"guidance must be one of {GUIDANCE_MODES}")
        lo, hi = L1_PERIOD_RANGE_S
        if not lo <= self.l1_period_s <= hi:
            raise ValueError(f"l1_period_s must be in [{lo:g}, {hi:g}]")
        lo, hi = L1_DAMPING_RANGE
        if not lo <= self.l1_damping <= hi:
            raise ValueError(f"l1_damping must be in [{lo:g}, {hi:g}]")
        if not 0.0 <= self.wp_radius_m <= WP_RADIUS_MAX_M:
            raise ValueError(f"wp_radius_m must be in [0, {WP_RADIUS_MAX_M:g}]")
        agents = [v.agent for v in self.vehicle_params]
        if len(agents) != len(set(agents)):
            raise ValueError("vehicle_params has two tables for one agent")
        agents = [a.agent for a in self.agents]
        if len(agents) != len(set(agents)):
            raise ValueError("agents has two tables for one agent")
        if self.telemetry not in TELEMETRY_MODES:
            raise ValueError(f"telemetry must be one of {TELEMETRY_MODES}")

    @property
    def l1(self) -> bool:
        """Whether the L1 guidance is used."""
        return self.guidance == "l1"

    def agent(self, i: int) -> AgentSim:
        """Agent ``i``'s ``[[sim.agents]]`` settings (the defaults when it has no table)."""
        return next((a for a in self.agents if a.agent == i), AgentSim(agent=i))

    def fence_capacity_of(self, i: int) -> int:
        """FENCE items agent ``i``'s autopilot can store (its own, else ``fence_capacity``)."""
        own = self.agent(i).fence_capacity
        return self.fence_capacity if own is None else own


@dataclass(frozen=True)
class SimScenario:
    """Everything the simulator needs from a scenario file.

    Attributes
    ----------
    mission : Mission
    run : RunConfig
    sensor : SensorConfig
    faults : FaultConfig
    planner : PlannerConfig
        Only ``acceptance_radius_m`` (default acceptance radius of mission items),
        ``min_separation_m`` (the safety record's separation minimum) and
        ``altitude_layers_m`` (launch altitudes, :func:`planner.mission.agent_altitudes`)
        are used.
    sim : SimConfig
        Waypoint guidance (section ``[sim]``).
    raw : dict
        The parsed TOML document (written back as the run folder's ``scenario.toml``).
    """

    mission: Mission
    run: RunConfig = field(default_factory=RunConfig)
    sensor: SensorConfig = field(default_factory=SensorConfig)
    faults: FaultConfig = field(default_factory=FaultConfig)
    planner: PlannerConfig = field(default_factory=PlannerConfig)
    sim: SimConfig = field(default_factory=SimConfig)
    raw: dict = field(default_factory=dict, compare=False, repr=False)

    def __post_init__(self) -> None:
        n = len(self.mission.agents)
        for k in self.faults.kills:
            if k.agent >= n:
                raise ValueError(f"kill event names agent {k.agent}, the scenario has {n}")
        for w in self.faults.link_loss:
            if w.agent is not None and w.agent >= n:
                raise ValueError(f"link loss names agent {w.agent}, the scenario has {n}")
        for r in self.faults.reboots:
            if r.agent >= n:
                raise ValueError(f"reboot event names agent {r.agent}, the scenario has {n}")
        for m in self.faults.mode_changes:
            if m.agent >= n:
                raise ValueError(f"mode_change event names agent {m.agent}, the scenario has {n}")
        for v in self.sim.vehicle_params:
            if v.agent >= n:
                raise ValueError(f"vehicle_params names agent {v.agent}, the scenario has {n}")
        for a in self.sim.agents:
            if a.agent >= n:
                raise ValueError(f"sim.agents names agent {a.agent}, the scenario has {n}")


FAULT_KINDS = ("kill", "link_loss", "reboot", "mode_change", "obstacle")


def parse_sensor(root: Table) -> SensorConfig:
    """Validate ``[sensor]`` (all keys optional, defaults as :class:`SensorConfig`).

    ``kind = "radar"`` takes the radar's keys (:func:`planner.radar.parse_radar`) instead
    of ``rate_hz`` and ``sigma_m``.
    """
    t = root.table("sensor")
    d = SensorConfig()
    kind = t.string("kind", d.kind, choices=SENSOR_KINDS)
    if kind == "radar":
        for key, instead in (("rate_hz", "rotation_period_s"), ("sigma_m", "sigma_range_m and sigma_azimuth_deg")):
            if t.has(key):
                raise ScenarioError(t.key(key), f"a radar sensor takes {instead} instead")
        radar = parse_radar(t)
        name = t.string("name", d.name)
        if not name:   # before SensorConfig, whose own check would raise a bare ValueError
            raise ScenarioError(t.key("name"), "must not be empty")
        cfg = SensorConfig(rate_hz=1.0 / radar.rotation_period_s,
                           p_detect=t.number("p_detect", d.p_detect, min=0.0, max=1.0),
                           clutter_rate=t.number("clutter_rate", d.clutter_rate, min=0.0, max=1000.0),
                           name=name, kind=kind, radar=radar)
        t.done()
        return cfg
    name = t.string("name", d.name)
    if not name:
        raise ScenarioError(t.key("name"), "must not be empty")
    cfg = SensorConfig(
        rate_hz=t.number("rate_hz", d.rate_hz, gt=0.0, max=100.0),
        p_detect=t.number("p_detect", d.p_detect, min=0.0, max=1.0),
        sigma_m=t.number("sigma_m", d.sigma_m, min=0.0, max=10000.0),
        clutter_rate=t.number("clutter_rate", d.clutter_rate, min=0.0, max=1000.0),
        name=name,
    )
    t.done()
    return cfg


def parse_faults(root: Table, *, n_agents: int, area: Area | None = None) -> FaultConfig:
    """Validate ``[faults]``.

    ``events`` is an array of tables, each with ``t`` (s) and ``kind``:

    - ``kind = "kill"``: ``agent`` (0-based index, required);
    - ``kind = "link_loss"``: ``t_end`` (s, > t) and optional ``agent`` (all agents
      when absent);
    - ``kind = "reboot"``: ``agent`` (required) and optional ``down_s`` (s, in (0, 3600],
      default 10);
    - ``kind = "mode_change"``: ``agent`` (required) and ``mode`` (required, one of
      :data:`vehicle_sim.modes.MODES`' names): the pilot's mode switch;
    - ``kind = "obstacle"``: exactly one of ``rect`` (``[x0, y0, x1, y1]`` ENU m inside the
      area's ``bounds_m``, ``x0 < x1``, ``y0 < y1``) and ``cells`` (``[[row, col], ...]``,
      at least one, inside the grid), and optional ``id`` (1-56 characters, unique; default
      ``o1``, ``o2``, ... in the order of the obstacle events): a pop-up obstacle. Needs
      ``area`` (the mission's).

    ``packet_loss`` (probability per packet, default 0) applies to every link.
    """
    t = root.table("faults")
    kills: list[KillEvent] = []
    windows: list[LinkLossWindow] = []
    reboots: list[RebootEvent] = []
    modes: list[ModeChangeEvent] = []
    obstacles: list[ObstacleEvent] = []
    ids: dict[str, str] = {}
    for ev in t.tables("events"):
        kind = ev.string("kind", choices=FAULT_KINDS)
        start = ev.number("t", min=0.0)
        if kind == "kill":
            agent = ev.integer("agent", min=0, max=n_agents - 1)
            kills.append(KillEvent(t=start, agent=agent))
        elif kind == "reboot":
            agent = ev.integer("agent", min=0, max=n_agents - 1)
            down = ev.number("down_s", RebootEvent.down_s, gt=0.0, max=3600.0)
            reboots.append(RebootEvent(t=start, agent=agent, down_s=down))
        elif kind == "mode_change":
            agent = ev.integer("agent", min=0, max=n_agents - 1)
            modes.append(ModeChangeEvent(t=start, agent=agent, mode=ev.string("mode", choices=tuple(MODES))))
        elif kind == "obstacle":
            ob = _parse_obstacle_event(ev, start, area, default_id=f"o{len(obstacles) + 1}")
            if ob.id in ids:
                raise ScenarioError(ev.key("id"), f"obstacle id {ob.id!r} is already {ids[ob.id]}'s "
                                                  "(obstacle events without an id are named o1, o2, ...)")
            ids[ob.id] = ev.path
            obstacles.append(ob)
        else:
            t_end = ev.number("t_end")
            if not t_end > start:
                raise ScenarioError(ev.key("t_end"), f"must be > t ({start:g}), got {t_end:g}")
            agent = ev.integer("agent", min=0, max=n_agents - 1) if ev.has("agent") else None
            windows.append(LinkLossWindow(t=start, t_end=t_end, agent=agent))
        ev.done()
    cfg = FaultConfig(kills=tuple(kills), link_loss=tuple(windows),
                      packet_loss=t.number("packet_loss", 0.0, min=0.0, lt=1.0), reboots=tuple(reboots),
                      mode_changes=tuple(modes), obstacles=tuple(obstacles))
    t.done()
    return cfg


def _parse_obstacle_event(ev: Table, start: float, area: Area | None, *, default_id: str) -> ObstacleEvent:
    """One ``kind = "obstacle"`` event (``rect`` or ``cells``, ``id``), checked against ``area``."""
    if area is None:
        raise ScenarioError(ev.key("kind"), "an obstacle event needs the mission's area to be checked against")
    if ev.has("rect") == ev.has("cells"):
        raise ScenarioError(ev.key("rect"), "an obstacle event takes exactly one of rect and cells"
                                            + (", not both" if ev.has("rect") else ""))
    name = ev.string("id", default_id)
    if not 0 < len(name) <= OBSTACLE_ID_MAX:
        raise ScenarioError(ev.key("id"), f"must be 1-{OBSTACLE_ID_MAX} characters, got {len(name)}")
    if ev.has("rect"):
        x0, y0, x1, y1 = ev.number_list("rect", length=4)
        if not (x0 < x1 and y0 < y1):
            raise ScenarioError(ev.key("rect"), f"must be [x0, y0, x1, y1] with x0 < x1 and y0 < y1, "
                                                f"got [{x0:g}, {y0:g}, {x1:g}, {y1:g}]")
        bx0, by0, bx1, by1 = area.bounds_m
        if not (bx0 <= x0 and x1 <= bx1 and by0 <= y0 and y1 <= by1):
            raise ScenarioError(ev.key("rect"), f"[{x0:g}, {y0:g}, {x1:g}, {y1:g}] is not inside the area "
                                                f"(bounds_m [{bx0:g}, {by0:g}, {bx1:g}, {by1:g}])")
        return ObstacleEvent(t=start, id=name, rect=(x0, y0, x1, y1))
    cells = ev.list_of_number_lists("cells", length=2, integer=True)
    if not cells:
        raise ScenarioError(ev.key("cells"), "must list at least one [row, col]")
    rows, cols = area.grid.shape
    for i, (r, c) in enumerate(cells):
        if not (0 <= r < rows and 0 <= c < cols):
            raise ScenarioError(f"{ev.key('cells')}[{i}]", f"cell [{r}, {c}] is outside the {rows}x{cols} grid")
    return ObstacleEvent(t=start, id=name, cells=tuple(sorted(set(cells))))


def parse_sim(root: Table, *, n_agents: int | None = None) -> SimConfig:
    """Validate ``[sim]`` (all keys optional, defaults as :class:`SimConfig`).

    ``[[sim.vehicle_params]]`` tables each take ``agent`` (0-based index, required, in
    ``[0, n_agents - 1]`` when ``n_agents`` is given) and parameter names of
    :data:`vehicle_sim.params.PARAMS` with values in their ranges (integer parameters:
    whole numbers); one table per agent.

    ``[[sim.agents]]`` tables each take ``agent`` (as above), ``on_ground`` (boolean,
    default false) and ``gps_fix_s`` (s in [0, 3600], or -1 for never; default 5; only with
    ``on_ground = true``), ``battery_used_mah`` (mAh in [0, 10^6], default 0) and
    ``fence_capacity`` (items in [0, 724], default ``[sim] fence_capacity``) and
    ``autopilot`` (``"ardupilot"``, the default, or ``"px4"``); one table per
    agent. ``telemetry`` is ``"streaming"`` (default) or ``"on-request"``;
    ``fence_capacity`` (default 724) and ``battery_current_a`` (A, default 15) apply to every
    vehicle.
    """
    t = root.table("sim")
    d = SimConfig()
    cfg = SimConfig(
        guidance=t.string("guidance", d.guidance, choices=GUIDANCE_MODES),
        l1_period_s=t.number("l1_period_s", d.l1_period_s, min=L1_PERIOD_RANGE_S[0], max=L1_PERIOD_RANGE_S[1]),
        l1_damping=t.number("l1_damping", d.l1_damping, min=L1_DAMPING_RANGE[0], max=L1_DAMPING_RANGE[1]),
        wp_radius_m=t.number("wp_radius_m", d.wp_radius_m, min=0.0, max=WP_RADIUS_MAX_M),
        vehicle_params=_parse_vehicle_params(t, n_agents),
        agents=_parse_agents(t, n_agents),
        telemetry=t.string("telemetry", d.telemetry, choices=TELEMETRY_MODES),
        fence_capacity=t.integer("fence_capacity", d.fence_capacity, min=0, max=FENCE_CAPACITY_MAX),
        battery_current_a=t.number("battery_current_a", d.battery_current_a, min=0.0, max=BATTERY_CURRENT_MAX_A),
    )
    t.done()
    return cfg


def _parse_agents(t: Table, n_agents: int | None) -> tuple[AgentSim, ...]:
    out: list[AgentSim] = []
    first: dict[int, str] = {}
    hi = None if n_agents is None else n_agents - 1
    for at in t.tables("agents"):
        agent = at.integer("agent", min=0, max=hi)
        if agent in first:
            raise ScenarioError(at.key("agent"), f"agent {agent} already has its table ({first[agent]})")
        first[agent] = at.path
        on_ground = at.boolean("on_ground", AgentSim.on_ground)
        fix = AgentSim.gps_fix_s
        if at.has("gps_fix_s"):
            if not on_ground:
                # An airborne start has its fix already: a fix time there would be ignored.
                raise ScenarioError(at.key("gps_fix_s"), "only with on_ground = true")
            fix = at.number("gps_fix_s", min=GPS_NEVER, max=GPS_FIX_MAX_S)
            if fix != GPS_NEVER and fix < 0:
                raise ScenarioError(at.key("gps_fix_s"),
                                    f"must be in [0, {GPS_FIX_MAX_S:g}] or -1 (never), got {fix:g}")
        used = at.number("battery_used_mah", AgentSim.battery_used_mah, min=0.0, max=BATTERY_MAH_MAX)
        capacity = at.integer("fence_capacity", min=0, max=FENCE_CAPACITY_MAX) if at.has("fence_capacity") else None
        autopilot = at.string("autopilot", AgentSim.autopilot, choices=AUTOPILOTS)
        at.done()
        out.append(AgentSim(agent=agent, on_ground=on_ground, gps_fix_s=fix, battery_used_mah=used,
                            fence_capacity=capacity, autopilot=autopilot))
    return tuple(out)


def _parse_vehicle_params(t: Table, n_agents: int | None) -> tuple[VehicleParams, ...]:
    out: list[VehicleParams] = []
    first: dict[int, str] = {}
    hi = None if n_agents is None else n_agents - 1
    for vt in t.tables("vehicle_params"):
        agent = vt.integer("agent", min=0, max=hi)
        if agent in first:
            raise ScenarioError(vt.key("agent"), f"agent {agent} already has its table ({first[agent]})")
        first[agent] = vt.path
        values = []
        for spec in _params.PARAMS:  # sorted by name, so the first bad key is the same every time
            if not vt.has(spec.name):
                continue
            value = vt.number(spec.name)
            got, _ = _params.check_value(spec, value)
            if got is None:
                raise ScenarioError(vt.key(spec.name), f"must be in {spec.range_text()}, got {value:g}")
            if got != value:
                raise ScenarioError(vt.key(spec.name), f"must be a whole number ({spec.type_name}), got {value:g}")
            values.append((spec.name, got))
        try:
            vt.done()
        except ScenarioError as exc:  # a key that is neither agent nor a parameter
            raise ScenarioError(exc.key, 'unknown parameter (see docs/vehicle_sim.md, "Parameters")') from None
        out.append(VehicleParams(agent=agent, values=tuple(values)))
    return tuple(out)


def parse_sim_scenario(data: dict) -> SimScenario:
    """Validate a parsed scenario document for the simulator.

    Raises
    ------
    ScenarioError
        Naming the first offending key; unknown top-level sections are errors.
    """
    root = Table(data, "")
    for name in data:
        if name not in SECTIONS:
            raise ScenarioError(name, f"unknown section (known: {', '.join(sorted(SECTIONS))})")
    mission = parse_mission(root)
    run = parse_run_config(root)
    sensor = parse_sensor(root)
    faults = parse_faults(root, n_agents=len(mission.agents), area=mission.area)
    sim = parse_sim(root, n_agents=len(mission.agents))
    # [planner] belongs to the ground station, which validates it (and may add keys the
    # simulator knows nothing of); only its acceptance radius, the default of mission
    # items that carry none, the separation minimum its safety record measures against
    # and the altitude layers the aircraft are launched at are read here.
    pt = root.table("planner")
    d = PlannerConfig()
    planner_cfg = PlannerConfig(
        acceptance_radius_m=pt.number("acceptance_radius_m", d.acceptance_radius_m, gt=0.0, max=10000.0),
        min_separation_m=pt.number("min_separation_m", d.min_separation_m, gt=0.0, max=10000.0),
        altitude_layers_m=pt.number("altitude_layers_m", d.altitude_layers_m, min=0.0, max=1000.0))
    tracker = root.table("tracker")  # the GCS validates its contents
    del tracker
    root.done()
    return SimScenario(mission=mission, run=run, sensor=sensor, faults=faults,
                       planner=planner_cfg, sim=sim, raw=data)


def load_sim_scenario(path: str | Path) -> SimScenario:
    """Read and validate a scenario TOML file (see :func:`parse_sim_scenario`)."""
    return parse_sim_scenario(load_toml(path))
