"""``swarm-gcs plan``: JSON, exported WPL files read back by pymavlink's mavwp, figure, exit codes."""

import json
import os
import subprocess
import sys
from pathlib import Path

import numpy as np

ROOT = Path(__file__).parents[2]
SCENARIOS = sorted((ROOT / "scenarios").glob("*.toml"))


def run_cli(*args, timeout=120):
    env = dict(os.environ, MAVLINK20="1")
    return subprocess.run([sys.executable, "-m", "lab.cli", *map(str, args)], capture_output=True, text=True,
                          timeout=timeout, cwd=ROOT, env=env)


def test_json_output_on_every_bundled_scenario(capsys):
    from gcs.scenario import load_scenario
    from lab.cli import main

    for path in SCENARIOS:
        # In this process: ten interpreters importing the stack cost half a minute.
        rc = main(["plan", str(path), "--json"])
        captured = capsys.readouterr()
        assert rc == 0, captured.err
        out = json.loads(captured.out)
        sc = load_scenario(path)
        agents = [(a.x, a.y) for a in sc.mission.agents]
        targets = [(t.x, t.y) for t in sc.mission.targets]
        seen_targets = set()
        for a in out["assignments"]:
            wps = np.array(a["waypoints"])
            np.testing.assert_allclose(wps[0], agents[a["agent"]], atol=1e-3)
            np.testing.assert_allclose(wps[-1], targets[a["target"]], atol=1e-3)
            polyline = np.sum(np.hypot(*np.diff(wps, axis=0).T))
            if a["source"] == "grid":
                # Pruning can only shorten the grid path it was pulled from; its ends are the
                # exact positions, each within half a cell diagonal of its cell's centre.
                assert polyline <= a["path_m"] + np.sqrt(2.0) * sc.mission.area.cell_m + 1e-6
            else:
                # Forward path: the vertices where each turn's tangents meet lie outside
                # its arcs, at most 4/pi longer than them (a 90-degree piece: 2R for pi R/2).
                assert a["path_m"] - 1e-6 <= polyline <= a["path_m"] * 4 / np.pi + 1e-6
            assert a["flyable"] in (True, False)
            seen_targets.add(a["target"])
        # Every agent has a target; with 4 agents and 5 targets exactly one is unassigned.
        assert sorted(a["agent"] for a in out["assignments"]) == list(range(len(agents)))
        assert set(out["unassigned_targets"]) == set(range(len(targets))) - seen_targets
        assert len(out["unassigned_targets"]) == max(0, len(targets) - len(agents))
        assert out["idle_agents"] == []


def test_export_is_read_back_by_mavwp_and_matches_the_plan(tmp_path):
    from pymavlink import mavwp

    from gcs.scenario import load_scenario

    scenario = ROOT / "scenarios" / "paper-fig2-four-agents.toml"
    proc = run_cli("plan", scenario, "--json", "--export", tmp_path / "wp", "--plot", tmp_path / "plan.png")
    assert proc.returncode == 0, proc.stderr
    plan = json.loads(proc.stdout)
    frame = load_scenario(scenario).mission.area.origin
    png = (tmp_path / "plan.png").read_bytes()
    assert png[:8] == b"\x89PNG\r\n\x1a\n" and len(png) > 20_000
    for a in plan["assignments"]:
        loader = mavwp.MAVWPLoader()
        n = loader.load(str(tmp_path / "wp" / f"agent{a['agent'] + 1}.waypoints"))
        wps = np.array(a["waypoints"])
        assert n == len(wps)  # home + interior waypoints + loiter
        items = [loader.wp(i) for i in range(n)]
        assert items[0].command == 16 and items[0].frame == 0  # home
        assert all(it.command == 16 and it.frame == 3 and it.param2 == 50.0 for it in items[1:-1])
        assert items[-1].command == 17 and items[-1].frame == 3  # loiter unlimited at the target
        assert all(it.z == 120.0 for it in items[1:])
        latlon = np.array([[it.x, it.y] for it in items])
        np.testing.assert_allclose(frame.latlon_to_xy(latlon), wps, atol=0.02)


def test_bad_scenario_exits_2_with_the_key(tmp_path):
    text = (ROOT / "scenarios" / "paper-horizontal.toml").read_text().replace("cell_m = 50.0", "cell_m = -50.0")
    bad = tmp_path / "bad.toml"
    bad.write_text(text)
    proc = run_cli("plan", bad)
    assert proc.returncode == 2
    assert "area.cell_m: must be > 0" in proc.stderr
    assert proc.stdout == ""


def test_walled_in_targets_exit_1(tmp_path):
    text = (ROOT / "scenarios" / "paper-fig1-one-agent.toml").read_text()
    # Wall the target's cell (row 28, col 56) in completely.
    text = text.replace("seed = 5\n", "seed = 5\nrects_m = [[2700.0, 1350.0, 2750.0, 1450.0], [2850.0, 1350.0, 2900.0, 1450.0],"
                                      " [2750.0, 1350.0, 2850.0, 1400.0], [2750.0, 1400.0, 2850.0, 1450.0]]\n")
    text = text.replace("x = 2800.0\ny = 1400.0", "x = 2775.0\ny = 1425.0")
    bad = tmp_path / "walled.toml"
    bad.write_text(text)
    proc = run_cli("plan", bad)
    assert proc.returncode == 1
    assert "no feasible plan" in proc.stderr


def test_usage_error_exits_2():
    proc = run_cli("plan")
    assert proc.returncode == 2
