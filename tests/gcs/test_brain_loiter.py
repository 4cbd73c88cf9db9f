"""The loiters the brain orders: each agent's circle over its target, wide enough for its
turn radius, and never the same circle as another agent's at the same altitude."""

import numpy as np

from gcs.brain import Brain, BrainConfig
from gcs.brain.brain import LOITER_RADIUS_FACTOR
from gcs.scenario import load_scenario
from planner.loiter import circles_separated


def brain_with(write_scenario, *, layers: float):
    # Three agents, one target: the spares go to their closest target (the paper's rule).
    path = write_scenario(agents=((300.0, 300.0), (300.0, 600.0), (300.0, 900.0)),
                          targets=((1700.0, 600.0, 0.0, 0.0),), density=0.0, clutter=1.0)
    text = path.read_text().replace("[planner]", f"[planner]\naltitude_layers_m = {layers}", 1)
    if "[planner]" not in text:
        text += f"\n[planner]\naltitude_layers_m = {layers}\n"
    path.write_text(text)
    return Brain(load_scenario(path), rng=np.random.default_rng(0), config=BrainConfig())


def test_agents_on_one_target_at_one_altitude_circle_apart(write_scenario):
    brain = brain_with(write_scenario, layers=0.0)
    orders = brain.start(0.0)
    assert len(orders) == 3 and {o.target_id for o in orders} == {0}
    sep = brain.scenario.planner.min_separation_m
    circles = [(o.waypoints[-1], o.loiter_radius_m) for o in orders]
    for i in range(3):
        for j in range(i + 1, 3):
            (c1, r1), (c2, r2) = circles[i], circles[j]
            assert circles_separated(c1, r1, 1, c2, r2, 1, sep), (circles[i], circles[j])
    smallest = LOITER_RADIUS_FACTOR * load_scenario_radius(brain)
    assert min(r for _, r in circles) >= smallest - 1e-9


def test_with_altitude_layers_every_agent_keeps_the_smallest_circle(write_scenario):
    brain = brain_with(write_scenario, layers=60.0)
    orders = brain.start(0.0)
    radii = {round(o.loiter_radius_m, 6) for o in orders}
    assert radii == {round(LOITER_RADIUS_FACTOR * load_scenario_radius(brain), 6)}
    assert all(o.loiter_note == "" for o in orders)


def load_scenario_radius(brain):
    return max(brain.scenario.mission.agents[0].turn_radius_m,
               brain.scenario.planner.acceptance_radius_m / LOITER_RADIUS_FACTOR)
