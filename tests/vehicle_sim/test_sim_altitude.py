"""Altitude: one layer per agent in the plan, the simulated aircraft climbing to what its
mission commands (a rate-limited first order), and the separation the layers buy."""

from __future__ import annotations

import copy
from pathlib import Path

import numpy as np
import pytest

from gcs.plan_preview import initial_plan, missions_of
from gcs.scenario import parse_scenario
from planner.mission import agent_altitudes
from planner.schema import ScenarioError, load_toml
from vehicle_sim.aircraft import Fleet
from vehicle_sim.lqr import HeadingLoop
from vehicle_sim.scenario import parse_sim_scenario
from vehicle_sim.world import World

ROOT = Path(__file__).parents[2]
BASE = load_toml(ROOT / "scenarios" / "paper-horizontal.toml")


def _with_planner(**keys) -> dict:
    doc = copy.deepcopy(BASE)
    doc.setdefault("planner", {}).update(keys)
    return doc


def test_each_agent_gets_its_own_layer_and_the_missions_fly_at_it():
    sc = parse_scenario(_with_planner(altitude_layers_m=60.0))
    base = np.array([a.alt for a in sc.mission.agents])
    np.testing.assert_allclose(agent_altitudes(sc.mission, sc.planner), base + 60.0 * np.arange(len(base)))
    missions = missions_of(initial_plan(sc))
    for agent, items in missions.items():
        assert {it.alt for it in items[1:]} == {base[agent] + 60.0 * agent}, agent
    # Off by default (the paper): everyone at its own [[agents]] alt.
    plain = parse_scenario(copy.deepcopy(BASE))
    np.testing.assert_allclose(agent_altitudes(plain.mission, plain.planner), base)
    with pytest.raises(ScenarioError, match="planner.altitude_layers_m"):
        parse_scenario(_with_planner(altitude_layers_m=-5.0))


def test_the_aircraft_climbs_at_its_rate_then_holds_the_commanded_altitude():
    loop = HeadingLoop(0.01, "paper")
    f = Fleet(np.zeros((2, 2)), [0.0, 0.0], [25.0, 25.0], [120.0, 120.0], loop=loop, climb_rate_mps=5.0)
    f.alt_cmd = np.array([180.0, 100.0])
    for _ in range(500):   # 5 s
        f.step(f.heading.copy())
    # 5 m/s for 5 s up (25 m, not yet there); down 20 m and held.
    np.testing.assert_allclose(f.alt, [145.0, 100.0], atol=1e-9)
    for _ in range(1000):
        f.step(f.heading.copy())
    np.testing.assert_allclose(f.alt, [180.0, 100.0], atol=1e-9)


def test_a_mission_altitude_reaches_the_world_and_its_separation_record():
    world = World(parse_sim_scenario(copy.deepcopy(BASE)), seed=3)
    start = world.fleet.alt.copy()
    world.set_mission(1, [[900.0, 800.0], [1500.0, 800.0]], alt_m=start[1] + 60.0)
    world.run_until(20.0)
    assert world.fleet.alt[1] == pytest.approx(start[1] + 60.0) and world.fleet.alt[0] == start[0]
    # 60 m above agent 0's altitude now: the 3D record uses the live altitudes.
    assert world.safety._alt[1] == pytest.approx(start[1] + 60.0)


def test_a_vehicle_flies_the_altitude_of_its_uploaded_mission(write_scenario):
    """Over MAVLink: a relative-altitude mission at 180 m; GLOBAL_POSITION_INT follows the
    climb at the aircraft's rate and settles there."""
    from sim_mavpeer import SimThread, free_port_base, gcs, make_loader, mavlink, upload, wait_msg, wait_vehicle

    from vehicle_sim.scenario import load_sim_scenario

    scenario = load_sim_scenario(write_scenario())
    base = free_port_base(2)
    g = gcs(base)
    frame = scenario.mission.area.origin
    try:
        with SimThread(scenario, speedup=20.0, port_base=base) as sim:
            wait_vehicle(g, 1)
            loader = make_loader(frame, [(2000.0, 400.0), (2500.0, 400.0)], home_xy=(100.0, 400.0), alt=180.0)
            ack, _ = upload(g, 1, loader)
            assert ack.type == mavlink.MAV_MISSION_ACCEPTED
            seen = []
            for _ in range(400):   # bounded: at most 400 reports (100 s of simulated time)
                gp = wait_msg(g, "GLOBAL_POSITION_INT", sysid=1, timeout=5.0)
                seen.append((gp.time_boot_ms / 1000.0, gp.relative_alt / 1000.0))
                if gp.relative_alt >= 180000:
                    break
            t, alt = np.array(seen).T
            assert alt[-1] == pytest.approx(180.0, abs=0.01)
            climbing = (alt > 121.0) & (alt < 179.0)
            rate = np.diff(alt[climbing]) / np.diff(t[climbing])
            assert np.allclose(rate, 5.0, atol=0.05)   # the fleet's climb rate, 5 m/s
            assert sim.world.fleet.alt[1] == pytest.approx(130.0)   # vehicle 2 was not told anything
    finally:
        g.close()
