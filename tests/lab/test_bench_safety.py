"""``swarm-gcs bench safety``: the table's numbers are the runs' own (metrics.json and the
missions sent), the scenario variants carry each configuration's keys and leave the source
alone, a bad scenario name is a clear usage error; and the two street scenarios are
flyable in their streets."""

from __future__ import annotations

import contextlib
import io
import json
import re
import statistics
import tomllib
from pathlib import Path

import numpy as np
import pytest

from lab.bench import safety
from planner.mission import turn_radius_m
from planner.schema import SECTIONS

ROOT = Path(__file__).parents[2]

# Two agents, two targets, one building between them and their targets: captures in about
# 30 s of simulated time, so six runs stay well inside a minute on two cores.
TINY = """\
[area]
origin = { lat = 33.2140, lon = -87.5440, alt = 0.0 }
bounds_m = [0.0, 0.0, 1000.0, 600.0]
cell_m = 50.0

[obstacles]
rects_m = [[450.0, 200.0, 550.0, 400.0]]

[[agents]]
x = 100.0
y = 150.0
heading_deg = 90.0

[[agents]]
x = 100.0
y = 450.0
heading_deg = 90.0

[[targets]]
x = 850.0
y = 150.0

[[targets]]
x = 850.0
y = 450.0
vx = -3.0

[sensor]
clutter_rate = 2.0

[tracker.agents]
clutter_rate = 2.0

[tracker.targets]
clutter_rate = 2.0

[run]
duration_s = 90.0
"""


@pytest.fixture(scope="module")
def bench(tmp_path_factory):
    tmp = tmp_path_factory.mktemp("bench-safety")
    scenario = tmp / "tiny.toml"
    scenario.write_text(TINY)
    out, table_json = tmp / "out", tmp / "table.json"
    stdout, stderr = io.StringIO(), io.StringIO()
    with contextlib.redirect_stdout(stdout), contextlib.redirect_stderr(stderr):
        rc = safety.main(["--scenarios", str(scenario), "--seeds", "1-2", "--quick", "--workers", "2",
                          "--out", str(out), "--json", str(table_json)])
    return {"rc": rc, "out": out, "table": json.loads(table_json.read_text()), "stdout": stdout.getvalue(),
            "stderr": stderr.getvalue(), "scenario": scenario}


def _expected(runs: list[dict]) -> dict:
    """The row's figures recomputed here from the runs' metrics.json."""
    transit = [m["obstacle_entries_transit"] for m in runs]
    seps = [m["min_separation_3d_m"] for m in runs]
    done = [m for m in runs if m["completed"]]
    return {
        "transit_entries_median": statistics.median(transit),
        "transit_entries_max": max(transit),
        "zero_transit_share": transit.count(0) / len(transit),
        "station_entries_median": statistics.median(m["obstacle_entries_station"] for m in runs),
        "min_separation_3d_m": min(seps),
        "seeds_below_separation": sum(s < m["min_separation_m"] for s, m in zip(seps, runs)),
        "targets_reached_median": statistics.median(
            sum(c is not None for c in m["capture_t_s"]) / len(m["capture_t_s"]) for m in runs),
        "completed_seeds": len(done),
        "t_complete_median_s": statistics.median(m["t_complete_s"] for m in done) if done else None,
        "switches_per_vehicle_min_median": statistics.median(m["target_switches_per_agent_min"] for m in runs),
        "uploads_per_vehicle_min_median": statistics.median(m["uploads_per_vehicle_min"] for m in runs),
    }


def _not_flyable_from_events(folder: Path) -> dict | None:
    missions = [json.loads(x) for x in (folder / "events.jsonl").read_text().splitlines()]
    missions = [e for e in missions if e["kind"] == "mission" and "flyable" in e]
    if not missions:
        return None
    bad = [e for e in missions if not e["flyable"]]
    return {"orders": len(bad), "legs": sum(safety._legs_in(e["not_flyable"]) for e in bad),
            "orders_checked": len(missions)}


def test_rows_hold_the_runs_numbers(bench):
    assert bench["rc"] == 0, bench["stderr"]
    rows = bench["table"]["rows"]
    assert [(r["scenario"], r["config"]) for r in rows] == [("tiny", c.name) for c in safety.CONFIGS]
    for row in rows:
        assert row["seeds"] == [1, 2] and row["failed_seeds"] == []
        runs = [json.loads((bench["out"] / r["folder"] / "metrics.json").read_text())["run"] for r in row["runs"]]
        assert [m["seed"] for m in runs] == [1, 2]
        for key, want in _expected(runs).items():
            assert row[key] == pytest.approx(want), (row["config"], key)
        flyable = [_not_flyable_from_events(bench["out"] / r["folder"]) for r in row["runs"]]
        assert [r["not_flyable"] for r in row["runs"]] == flyable
        legs = [f["legs"] for f in flyable if f is not None]
        assert row["legs_not_flyable_median"] == (statistics.median(legs) if legs else None)
        # Every transit entry is put in exactly one of the planner's verdicts.
        assert [sum(r["named"].values()) for r in row["runs"]] == [m["obstacle_entries_transit"] for m in runs]
        assert row["transit_entries_total"] == sum(m["obstacle_entries_transit"] for m in runs)
        assert row["transit_unnamed_total"] == sum(r["named"]["clear"] + r["named"]["before"] for r in row["runs"])
        # The printed line shows the same figures.
        line = next(x for x in bench["stdout"].splitlines() if x.split()[:2] == ["tiny", row["config"]])
        assert f"{row['transit_entries_median']:g}/{row['transit_entries_max']:g}" in line
        assert f"{row['min_separation_3d_m']:.1f}" in line and f"{row['completed_seeds']}/2" in line
        assert f"{row['uploads_per_vehicle_min_median']:.3f}" in line
    n = 2 * len(safety.CONFIGS)
    # Progress off a terminal: one line per run, with the count, the failures and the ETA.
    counts = re.findall(rf"\[(\d+)/{n}, 0 failed, ETA [^\]]+\]", bench["stderr"])
    assert [int(c) for c in counts] == list(range(1, n + 1))


def test_each_transit_entry_is_named_by_the_verdict_on_the_mission_it_was_flown_on():
    events = [
        {"kind": "replan", "t": 0.0},
        {"kind": "mission", "t": 0.0, "sysid": 1, "flyable": True, "caution": "leg 0: passes 3.0 m from ..."},
        {"kind": "mission", "t": 0.0, "sysid": 2, "flyable": False, "not_flyable": "leg 1: enters (3, 4)"},
        {"kind": "mission", "t": 10.0, "sysid": 1, "flyable": True},
        {"kind": "mission", "t": 20.0, "sysid": 1, "flyable": True, "loiter_note": "its entry comes within 4 m"},
    ]

    def entry(agent, t, on_station=False):
        return {"agent": agent, "t": t, "on_station": on_station}

    got = safety.named_entries([entry(0, 5.0), entry(0, 10.0), entry(0, 15.0, on_station=True), entry(0, 25.0),
                                entry(1, 3.0), entry(2, 1.0)], events)
    # agent 0: t 5 on the cautioned mission, t 10 on the clear one sent at 10 (at or
    # before), t 15 on station (not counted), t 25 on the one whose loiter is noted;
    # agent 1 on its not-flyable mission; agent 2 before it had any.
    assert got == {"caution": 2, "clear": 1, "not_flyable": 1, "before": 1}


def test_variants_carry_each_configuration_and_leave_the_source_alone(bench):
    assert bench["scenario"].read_text() == TINY
    for cfg in safety.CONFIGS:
        doc = tomllib.loads((bench["out"] / "tiny" / cfg.slug / "scenario.toml").read_text())
        assert doc["planner"]["path_model"] == cfg.path_model
        assert doc["planner"].get("altitude_layers_m", 0.0) == (cfg.altitude_layers_m or 0.0)
        assert doc.get("sim", {}).get("guidance") == (cfg.guidance if "sim" in SECTIONS else None)
        source = tomllib.loads(TINY)
        assert {k: v for k, v in doc.items() if k not in ("planner", "sim")} == \
            {k: v for k, v in source.items() if k != "planner"}


def test_a_bad_scenario_name_is_a_usage_error(capsys):
    with pytest.raises(SystemExit) as exc:
        safety.main(["--scenarios", "no-such-city", "--quick"])
    assert exc.value.code == 2
    err = capsys.readouterr().err
    assert "unknown scenario 'no-such-city'" in err and "streets-grid" in err


def test_seed_lists_and_the_toml_writer():
    assert safety.parse_seeds("1-3,7,2") == (1, 2, 3, 7)
    for bad in ("", "3-1", "a", "1-"):
        with pytest.raises(ValueError):
            safety.parse_seeds(bad)
    for path in sorted((ROOT / "scenarios").glob("*.toml")):   # every bundled file survives the round trip
        doc = tomllib.loads(path.read_text())
        assert tomllib.loads(safety.toml_dumps(doc)) == doc, path.name


def _gap(a, b) -> float:
    """Street width between two rectangles: the larger of the x and y gaps (0 if they overlap)."""
    return max(b[0] - a[2], a[0] - b[2], b[1] - a[3], a[1] - b[3], 0.0)


def _clearance(x: float, y: float, rects) -> float:
    """Distance (m) from a point to the nearest rectangle."""
    return min(np.hypot(max(r[0] - x, 0.0, x - r[2]), max(r[1] - y, 0.0, y - r[3])) for r in rects)


@pytest.mark.parametrize("name", ["streets-grid", "streets-campus"])
def test_street_scenarios_are_flyable_in_their_streets(name):
    from vehicle_sim.scenario import load_sim_scenario
    from vehicle_sim.targets import TargetSet

    path = ROOT / "scenarios" / f"{name}.toml"
    sc = load_sim_scenario(path)
    rects = sc.mission.obstacles.rects_m
    area, cell = sc.mission.area.bounds_m, sc.mission.area.cell_m
    two_r = 2 * max(float(turn_radius_m(a.speed, a.bank_limit_deg)) for a in sc.mission.agents)
    assert 127.0 < two_r < 130.0   # 25 m/s at 45 deg bank
    # Buildings on cell edges (blocked cells are the buildings), streets >= 150 m > 2 R,
    # including those between a building and the edge of the area.
    assert all(v % cell == 0 for r in rects for v in r)
    assert min(_gap(a, b) for i, a in enumerate(rects) for b in rects[i + 1:]) >= max(150.0, two_r)
    for r in rects:
        assert min(r[0] - area[0], r[1] - area[1], area[2] - r[2], area[3] - r[3]) >= 150.0
    # Agents launch in the open, two radii from any building; targets sit in streets and
    # stay there for the whole run (they reflect at the area's edge).
    assert min(_clearance(a.x, a.y, rects) for a in sc.mission.agents) >= two_r
    targets = TargetSet(sc.mission.targets, area, rng=np.random.default_rng(0))
    for k in range(int(sc.run.duration_s)):
        live = targets.alive(float(k))
        assert all(_clearance(x, y, rects) >= 70.0 for x, y in targets.xy[live]), (name, k)
        targets.step(float(k), 1.0)
    # One altitude in the file, 60 m layers in the air.
    doc = tomllib.loads(path.read_text())
    assert {a["alt"] for a in doc["agents"]} == {120.0} and doc["planner"]["altitude_layers_m"] == 60.0
