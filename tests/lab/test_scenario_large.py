"""``swarm-gcs scenario large``: scenario files for large swarms that both programs read, laid
out as documented, the same for the same arguments."""

import math
import tomllib

import numpy as np
import pytest

from gcs.scenario import parse_scenario
from lab.cli import EXIT_OK, EXIT_USAGE, main
from lab.scenario_large import LAUNCH_SPACING_M, LargeSwarmSpec, large_swarm_document, large_swarm_toml
from planner.grid import build_occupancy
from vehicle_sim.scenario import parse_sim_scenario


def test_a_large_swarm_file_is_laid_out_as_documented():
    spec = LargeSwarmSpec(agents=600, targets=400, area_km=45.0, seed=3)
    doc = tomllib.loads(large_swarm_toml(spec))
    assert doc == large_swarm_document(spec)
    sc, sim = parse_scenario(doc), parse_sim_scenario(doc)
    assert len(sc.mission.agents) == 600 and len(sim.mission.targets) == 400
    # 45 km at most 400 cells a side: 125 m cells (a multiple of 25 m), 360 cells.
    assert sc.mission.area.cell_m == 125.0
    side = 45_000.0
    agents = np.array([[a.x, a.y] for a in sc.mission.agents])
    targets = np.array([[t.x, t.y] for t in sc.mission.targets])
    # Launch columns on the western edge, 150 m apart in a column: never closer than that.
    assert agents[:, 0].max() < 0.1 * side and np.all(agents[:, 1] > 0) and np.all(agents[:, 1] < side)
    d = np.hypot(*(agents[:, None, :] - agents[None, :, :]).transpose(2, 0, 1))
    assert d[np.triu_indices(600, 1)].min() >= LAUNCH_SPACING_M - 1e-6
    # Targets over the eastern half, inside the area, at most 4 m/s.
    assert targets[:, 0].min() >= side / 2 and targets.max() <= side and targets.min() >= 0
    speeds = np.array([math.hypot(t.vx, t.vy) for t in sc.mission.targets])
    assert speeds.max() <= 4.0 + 0.01 and speeds.std() > 0.5
    # Clutter scaled with the area (0.15 per km2: 303.75 per scan), told to both trackers.
    assert doc["sensor"]["clutter_rate"] == pytest.approx(303.75)
    assert sc.tracker_agents.clutter_rate == sc.tracker_targets.clutter_rate == pytest.approx(303.75)
    # 400 targets: the partitioned target filter; a small swarm keeps the joint one.
    assert sc.targets_partitioned
    assert not parse_scenario(large_swarm_document(LargeSwarmSpec(agents=5, targets=20, area_km=5.0))).targets_partitioned
    # Obstacles at the density asked for, the launch cells free.
    grid = build_occupancy(sc.mission)
    assert grid.blocked.mean() == pytest.approx(0.1, abs=0.01)
    rc = grid.geometry.world_to_cell(agents)
    assert not grid.blocked[rc[:, 0], rc[:, 1]].any()


def test_the_same_arguments_give_the_same_file_and_another_seed_another():
    a = large_swarm_toml(LargeSwarmSpec(agents=20, targets=30, area_km=8.0, seed=5))
    assert a == large_swarm_toml(LargeSwarmSpec(agents=20, targets=30, area_km=8.0, seed=5))
    assert a != large_swarm_toml(LargeSwarmSpec(agents=20, targets=30, area_km=8.0, seed=6))


@pytest.mark.parametrize(("kw", "word"), [
    ({"agents": 0}, "agents"), ({"targets": 1.5}, "targets"), ({"area_km": 0.0}, "area_km"),
    ({"area_km": float("nan")}, "area_km"), ({"obstacle_density": 0.6}, "obstacle_density"),
    ({"clutter_per_km2": -1.0}, "clutter_per_km2"), ({"cell_m": 0.0}, "cell_m"),
    ({"agents": 5000, "area_km": 5.0}, "launch columns"),
])
def test_bad_arguments_are_refused_by_name(kw, word):
    args = {"agents": 10, "targets": 10, "area_km": 10.0} | kw
    with pytest.raises(ValueError, match=word):
        LargeSwarmSpec(**args)


def test_the_command_writes_a_file_the_offline_runner_flies(tmp_path, capsys):
    out = tmp_path / "large.toml"
    assert main(["scenario", "large", "--agents", "300", "--targets", "10", "--area", "30", "--out", str(out)]) == EXIT_OK
    err = capsys.readouterr().err
    assert "300 agents" in err and "254" in err          # more vehicles than one MAVLink network holds
    assert "More than 254 agents" in out.read_text()
    assert main(["scenario", "large", "--agents", "-1", "--targets", "1", "--area", "3"]) == EXIT_USAGE
    assert "agents" in capsys.readouterr().err
    small = tmp_path / "small.toml"
    assert main(["scenario", "large", "--agents", "6", "--targets", "6", "--area", "4", "--out", str(small)]) == EXIT_OK
    from lab.offline import run_offline

    m = run_offline(small, seed=1, duration_s=30.0, keep_history=False).metrics
    # Every aircraft was sent a mission and flew it (25 m/s for 30 s), and the targets were tracked.
    assert m["replans"] >= 1 and min(m["path_flown_m"]) > 0.9 * 25.0 * 30.0
    assert m["targets"]["ospa_mean_m"] < 50.0
