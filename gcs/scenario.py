"""The ground station's view of a scenario file (schema v1, ``docs/scenario.md``).

The whole file is validated before anything runs, so nothing is half-applied:

* the mission definition, ``[planner]`` and ``[run]`` by :mod:`planner.mission`; the
  ``[[targets]]`` with ``known = false`` are the simulator's alone, and the mission the
  ground station gets leaves them out;
* ``[tracker.agents]`` and ``[tracker.targets]`` here, into :mod:`tracker.config` types;
* ``[sensor]``, ``[faults]`` and ``[sim]`` belong to the simulator; the ground station
  never acts on them (a real sensor, real faults and a real autopilot's guidance are not
  configured by a file) and only checks that they are tables. ``swarm-sim`` validates
  their values. The one exception is a radar (``[sensor] kind = "radar"``): its site,
  noise and data source are what the ground station needs to place ASTERIX plots, so it
  reads those keys (:mod:`planner.radar`).

Any problem raises :class:`planner.schema.ScenarioError` naming the dotted key; the
command line turns it into one message and exit code 2.
"""

from __future__ import annotations

from dataclasses import dataclass, replace
from pathlib import Path
from typing import Any

from planner.mission import Mission, PlannerConfig, RunConfig, parse_mission, parse_planner_config, parse_run_config
from planner.radar import RadarConfig, parse_radar
from planner.schema import SECTIONS, ScenarioError, Table, load_toml
from tracker.config import MOTION_MODELS, BirthComponent, GLMBConfig

__all__ = ["Scenario", "load_scenario", "parse_scenario"]


@dataclass(frozen=True)
class Scenario:
    """Everything the ground station reads from a scenario file.

    Parameters
    ----------
    mission : Mission
        The mission as the ground station knows it: without the ``[[targets]]`` that have
        ``known = false`` (the simulator's alone).
    planner : PlannerConfig
    run : RunConfig
    tracker_agents, tracker_targets : GLMBConfig
        The two GLMB filters' settings. Births default to the agents' launch points and
        to the targets' nominal start positions.
    source : dict
        The parsed document, kept to write the resolved scenario into a run folder.
    radar : RadarConfig, optional
        The radar of ``[sensor] kind = "radar"`` (None for any other sensor).
    targets_partitioned : bool
        ``[tracker.targets] partitioned``: the target filter is the partitioned GLMB
        (:class:`tracker.partitioned.PartitionedGLMBFilter`, one GLMB per cluster of
        interacting targets; for hundreds of targets) instead of one joint GLMB.
    """

    mission: Mission
    planner: PlannerConfig
    run: RunConfig
    tracker_agents: GLMBConfig
    tracker_targets: GLMBConfig
    source: dict
    radar: RadarConfig | None = None
    targets_partitioned: bool = False


def load_scenario(path: str | Path) -> Scenario:
    """Read and validate a scenario file; raises :class:`ScenarioError` on any problem."""
    return parse_scenario(load_toml(path))


def parse_scenario(doc: dict[str, Any]) -> Scenario:
    """Validate a parsed scenario document (see :func:`load_scenario`)."""
    root = Table(doc, "")
    for name in doc:
        if name not in SECTIONS:
            raise ScenarioError(name, f"unknown section (schema v1 has: {', '.join(SECTIONS)})")
    mission = _ground_view(parse_mission(root))
    planner = parse_planner_config(root)
    run = parse_run_config(root)
    tracker = root.table("tracker")
    agents_births = tuple(BirthComponent(x=a.x, y=a.y) for a in mission.agents)
    targets_births = tuple(BirthComponent(x=t.x, y=t.y) for t in mission.targets)
    tracker_agents = _parse_glmb(tracker.table("agents"), default_births=agents_births)
    targets_table = tracker.table("targets")
    partitioned = targets_table.boolean("partitioned", False)
    tracker_targets = _parse_glmb(targets_table, default_births=targets_births)
    if partitioned and tracker_targets.motion == "imm":
        raise ScenarioError(targets_table.key("partitioned"), 'the partitioned filter takes motion "cv" or "ct", not "imm"')
    tracker.done()
    # [sensor], [faults] and [sim]: checked to be tables; their values are the simulator's
    # to validate, except a radar's site and noise, which place its plots.
    sensor = root.table("sensor")
    radar = parse_radar(sensor) if sensor.string("kind", "position") == "radar" else None
    root.table("faults")
    root.table("sim")
    root.done()
    return Scenario(mission, planner, run, tracker_agents, tracker_targets, doc, radar, targets_partitioned=partitioned)


def _ground_view(mission: Mission) -> Mission:
    """The mission as the ground station is told it: ``[[targets]]`` with ``known = false``
    left out, as if the file had not listed them.

    This is the one place the ground station's view of the targets is made: the brain, its
    target registry, the trackers' default births, the plan preview and the report all read
    ``Scenario.mission``. The simulator reads the file itself and flies every target. The
    schema lists the unknown targets last, so the known ones keep their ids.
    """
    if all(t.known for t in mission.targets):
        return mission
    return replace(mission, targets=tuple(t for t in mission.targets if t.known))


def _parse_glmb(t: Table, *, default_births: tuple[BirthComponent, ...]) -> GLMBConfig:
    d = GLMBConfig()
    if t.has("births"):
        births = tuple(_parse_birth(b) for b in t.tables("births"))
    else:
        births = default_births
    kwargs = dict(
        p_survival=t.number("p_survival", d.p_survival, gt=0.0, lt=1.0),
        p_detect=t.number("p_detect", d.p_detect, gt=0.0, lt=1.0),
        sigma_accel=t.number("sigma_accel", d.sigma_accel, gt=0.0),
        sigma_meas_m=t.number("sigma_meas_m", d.sigma_meas_m, gt=0.0),
        clutter_rate=t.number("clutter_rate", d.clutter_rate, gt=0.0),
        max_hypotheses=t.integer("max_hypotheses", d.max_hypotheses, min=1, max=1_000_000),
        adaptive_birth=t.boolean("adaptive_birth", d.adaptive_birth),
        adaptive_birth_rate=t.number("adaptive_birth_rate", d.adaptive_birth_rate, gt=0.0),
        adaptive_birth_sigma_vel=t.number("adaptive_birth_sigma_vel", d.adaptive_birth_sigma_vel, gt=0.0),
        gibbs_samples=t.integer("gibbs_samples", d.gibbs_samples, min=1, max=1_000_000),
        gate_probability=t.number("gate_probability", d.gate_probability, gt=0.0, lt=1.0),
        motion=t.string("motion", d.motion, choices=MOTION_MODELS),
        sigma_turn_rate=t.number("sigma_turn_rate", d.sigma_turn_rate, gt=0.0),
        birth_sigma_turn_rate=t.number("birth_sigma_turn_rate", d.birth_sigma_turn_rate, gt=0.0),
        births=births,
    )
    if t.has("imm_transition"):
        rows = t.list_of_number_lists("imm_transition", length=2)
        if len(rows) != 2:
            raise ScenarioError(t.key("imm_transition"), f"must have 2 rows of 2 numbers, got {len(rows)} rows")
        kwargs["imm_transition"] = tuple(tuple(float(v) for v in row) for row in rows)
    if t.has("imm_birth_probabilities"):
        kwargs["imm_birth_probabilities"] = t.number_list("imm_birth_probabilities", length=2)
    t.done()
    try:
        return GLMBConfig(**kwargs)
    except ValueError as exc:  # a cross-field rule of the tracker's own validation
        raise ScenarioError(t.path, str(exc).rstrip(".")) from None


def _parse_birth(t: Table) -> BirthComponent:
    b = BirthComponent(
        x=t.number("x"),
        y=t.number("y"),
        vx=t.number("vx", 0.0),
        vy=t.number("vy", 0.0),
        sigma_pos_m=t.number("sigma_pos_m", 50.0, gt=0.0),
        sigma_vel=t.number("sigma_vel", 10.0, gt=0.0),
        r=t.number("r", 0.03, gt=0.0, lt=1.0),
    )
    t.done()
    return b

