"""Pop-up obstacles: ``[faults]`` events of kind ``obstacle``, the world's grid at their time,
the safety record of an aircraft they appear on, and the sensor's ``obstacle`` feed message."""

from __future__ import annotations

import json
import math

import numpy as np
import pytest

from gcs.feeds import FeedObstacle, FeedScan, FeedValidator, JsonFeedAdapter
from gcs.scenario import load_scenario
from planner.grid import build_occupancy, with_blocked_rect
from planner.schema import ScenarioError
from vehicle_sim.runtime import RuntimeOptions, SimRuntime
from vehicle_sim.scenario import ObstacleEvent, load_sim_scenario
from vehicle_sim.sensor import ObstacleMessage
from vehicle_sim.world import World

KEY = bytes(range(40, 72))
QUIET = "[sensor]\np_detect = 1.0\nclutter_rate = 0.0\nsigma_m = 0.0\n"


def faults(*events: str) -> str:
    return QUIET + "[faults]\nevents = [ " + ", ".join(events) + " ]\n"


def test_the_schema_reads_rect_and_cells_events(write_scenario):
    path = write_scenario(faults('{ t = 30.0, kind = "obstacle", rect = [900.0, 300.0, 1000.0, 500.0] }',
                                 '{ t = 12.0, kind = "obstacle", cells = [[3, 4], [2, 4], [3, 4]], id = "mast" }',
                                 '{ t = 5.0, kind = "kill", agent = 1 }',
                                 '{ t = 40.0, kind = "obstacle", rect = [0, 0, 3000, 2000] }'))
    sc = load_sim_scenario(path)
    assert sc.faults.obstacles == (ObstacleEvent(30.0, "o1", rect=(900.0, 300.0, 1000.0, 500.0)),
                                   ObstacleEvent(12.0, "mast", cells=((2, 4), (3, 4))),
                                   ObstacleEvent(40.0, "o3", rect=(0.0, 0.0, 3000.0, 2000.0)))
    assert len(sc.faults.kills) == 1
    load_scenario(path)      # the ground station reads the same file ([faults] is the simulator's)


@pytest.mark.parametrize("event,key,says", [
    ('{ t = 1.0, kind = "obstacle" }', "faults.events[0].rect", "exactly one of rect and cells"),
    ('{ t = 1.0, kind = "obstacle", rect = [0, 0, 50, 50], cells = [[0, 0]] }', "faults.events[0].rect", "not both"),
    ('{ t = 1.0, kind = "obstacle", rect = [100, 0, 50, 50] }', "faults.events[0].rect", "x0 < x1"),
    ('{ t = 1.0, kind = "obstacle", rect = [0, 50, 50, 50] }', "faults.events[0].rect", "y0 < y1"),
    ('{ t = 1.0, kind = "obstacle", rect = [-10, 0, 50, 50] }', "faults.events[0].rect", "not inside the area"),
    ('{ t = 1.0, kind = "obstacle", rect = [2900, 1900, 3100, 2000] }', "faults.events[0].rect", "not inside"),
    ('{ t = 1.0, kind = "obstacle", rect = [0, 0, 50] }', "faults.events[0].rect", "4 numbers"),
    ('{ t = 1.0, kind = "obstacle", rect = [0, 0, 50, "a"] }', "faults.events[0].rect[3]", "number"),
    ('{ t = 1.0, kind = "obstacle", rect = [0, 0, 50, nan] }', "faults.events[0].rect[3]", "finite"),
    ('{ t = 1.0, kind = "obstacle", cells = [] }', "faults.events[0].cells", "at least one"),
    ('{ t = 1.0, kind = "obstacle", cells = [[0, 60]] }', "faults.events[0].cells[0]", "outside the 40x60 grid"),
    ('{ t = 1.0, kind = "obstacle", cells = [[-1, 0]] }', "faults.events[0].cells[0]", "outside"),
    ('{ t = 1.0, kind = "obstacle", cells = [[0, 1.5]] }', "faults.events[0].cells[0][1]", "integer"),
    ('{ t = -1.0, kind = "obstacle", cells = [[0, 0]] }', "faults.events[0].t", ">= 0"),
    ('{ kind = "obstacle", cells = [[0, 0]] }', "faults.events[0].t", "required"),
    ('{ t = 1.0, kind = "obstacle", cells = [[0, 0]], id = "" }', "faults.events[0].id", "1-56"),
    ('{ t = 1.0, kind = "obstacle", cells = [[0, 0]], id = 3 }', "faults.events[0].id", "string"),
    ('{ t = 1.0, kind = "obstacle", cells = [[0, 0]], agent = 0 }', "faults.events[0].agent", "unknown key"),
])
def test_the_schema_refuses_bad_obstacle_events(write_scenario, event, key, says):
    with pytest.raises(ScenarioError) as exc:
        load_sim_scenario(write_scenario(faults(event)))
    assert exc.value.key == key and says in exc.value.reason, str(exc.value)


def test_obstacle_ids_are_unique(write_scenario):
    with pytest.raises(ScenarioError) as exc:
        load_sim_scenario(write_scenario(faults('{ t = 1.0, kind = "obstacle", cells = [[0, 0]], id = "o2" }',
                                                '{ t = 2.0, kind = "obstacle", cells = [[0, 1]] }')))
    assert exc.value.key == "faults.events[1].id" and "faults.events[0]" in exc.value.reason


def test_at_t_the_grid_changes_and_an_aircraft_inside_is_reported(write_scenario):
    # Agent 0 flies east from (100, 400) at 25 m/s: at t = 10 it is at x = 350, inside the
    # rect that appears then (cells x 300..500); it leaves it at x = 500 (t = 16). The second
    # rect appears ahead of it and is entered at x = 900 (t = 32): a transit entry.
    sc = load_sim_scenario(write_scenario(faults(
        '{ t = 10.0, kind = "obstacle", rect = [300.0, 300.0, 500.0, 500.0], id = "on-top" }',
        '{ t = 20.0, kind = "obstacle", rect = [900.0, 300.0, 1000.0, 500.0], id = "ahead" }')))
    w = World(sc)
    w.set_mission(0, [[2990.0, 400.0]])
    before = w.grid
    w.run_until(9.99)
    assert w.grid is before and not w.grid.blocked[8, 7]
    w.run_until(10.0)
    assert w.grid is not before and w.grid.blocked[6:10, 6:10].all() and w.grid.blocked.sum() == 16
    assert not before.blocked.any()              # a grid handed out before is never changed
    assert w.safety.grid is w.grid
    w.run_until(40.0)
    inside = w.safety.popup_inside
    assert inside == [{"agent": 0, "t": 10.0, "row": 8, "col": 7, "obstacle": "on-top",
                       "duration_s": pytest.approx(6.0, abs=0.02), "depth_m": 75.0, "ended": True}]
    entries = w.safety.entries
    assert [(e.agent, e.col) for e in entries] == [(0, 18)] and entries[0].t == pytest.approx(32.0, abs=0.05)
    s = w.safety_summary()
    assert s["obstacle_entries_transit"] == 1 and s["popup_inside"] == inside
    assert [(p["id"], p["t"], p["cells"], p["new_cells"]) for p in s["popup_obstacles"]] == [
        ("on-top", 10.0, 16, 16), ("ahead", 20.0, 8, 8)]
    json.dumps(s)


def test_the_report_takes_the_next_seq_before_the_scan_of_its_instant(write_scenario):
    sc = load_sim_scenario(write_scenario(faults(
        '{ t = 0.0, kind = "obstacle", cells = [[30, 50]] }',
        '{ t = 3.0, kind = "obstacle", rect = [1500.0, 1000.0, 1600.0, 1100.0], id = "tower" }',
        '{ t = 4.25, kind = "obstacle", cells = [[20, 20], [20, 21], [21, 20], [25, 30]], id = "L" }')))
    w = World(sc)
    w.run_until(6.0)
    feed = w.drain_feed()
    assert [m.seq for m in feed] == list(range(len(feed)))
    kinds = [(type(m).__name__[0], m.t) for m in feed]
    assert kinds == [("O", 0.0), ("S", 0.0), ("S", 1.0), ("S", 2.0), ("O", 3.0), ("S", 3.0), ("S", 4.0),
                     ("O", 4.25), ("O", 4.25), ("O", 4.25), ("S", 5.0), ("S", 6.0)]
    obs = [m for m in feed if isinstance(m, ObstacleMessage)]
    assert [(m.id, m.event) for m in obs] == [("o1", "o1"), ("tower", "tower"), ("L.1", "L"), ("L.2", "L"),
                                             ("L.3", "L")]
    assert obs[1].rect == (1500.0, 1000.0, 1600.0, 1100.0)
    # The reports block exactly the world's cells on a receiver's grid (planner.grid's rule).
    grid = build_occupancy(sc.mission)            # the map before any pop-up (t = 0's is applied at once)
    assert not grid.blocked.any() and World(sc).grid.blocked[30, 50]
    for m in obs:
        grid, _ = with_blocked_rect(grid, m.rect)
    np.testing.assert_array_equal(grid.blocked, w.grid.blocked)
    assert w.grid.blocked.sum() == 1 + 4 + 4
    # Scans and truth stay one to one; drained apart, each kind keeps its order.
    w.run_until(8.0)
    assert [s.seq for s in w.drain_scans()] == [12, 13] and w.drain_obstacles() == []
    assert len(w.drain_truth()) == 9


def test_without_obstacles_the_scans_are_numbered_as_before(write_scenario):
    w = World(load_sim_scenario(write_scenario(QUIET)))
    w.run_until(5.0)
    assert [s.seq for s in w.drain_feed()] == [0, 1, 2, 3, 4, 5] and w.drain_obstacles() == []
    assert w.safety_summary()["popup_inside"] == [] and w.safety_summary()["popup_obstacles"] == []


def test_the_simulator_feed_carries_the_signed_report_in_its_sequence(write_scenario, tmp_path):
    sc = load_sim_scenario(write_scenario(faults(
        '{ t = 2.5, kind = "obstacle", rect = [900.0, 300.0, 1000.0, 500.0], id = "o1" }')))
    rt = SimRuntime(World(sc), RuntimeOptions(speedup=math.inf, telemetry=False, out_dir=tmp_path, feed_key=KEY))
    try:
        rt.run(5.0)
        rt.write_summary()
    finally:
        rt.close()
    lines = (tmp_path / "feed.jsonl").read_bytes().splitlines()
    objs = [json.loads(x) for x in lines]
    assert [(o["type"], o["seq"], o["t"]) for o in objs] == [
        ("scan", 0, 0.0), ("scan", 1, 1.0), ("scan", 2, 2.0), ("obstacle", 3, 2.5), ("scan", 4, 3.0),
        ("scan", 5, 4.0), ("scan", 6, 5.0)]
    assert objs[3] == {"type": "obstacle", "v": 1, "sensor": "central-1", "seq": 3, "t": 2.5, "frame": "enu",
                       "id": "o1", "rect": [900.0, 300.0, 1000.0, 500.0], "mac": objs[3]["mac"]}
    # The ground station's adapter, with the key: everything accepted, in order.
    ad = JsonFeedAdapter(FeedValidator(frame=sc.mission.area.origin, key=KEY))
    got = [item for line in lines for item in ad.accept(line)]
    assert [isinstance(g, FeedObstacle) for g in got] == [False, False, False, True, False, False, False]
    assert all(isinstance(g, FeedScan) for g in got if not isinstance(g, FeedObstacle))
    assert not ad.rejected and ad.accepted == 6 and ad.obstacles == 1
    assert got[3].obstacle.name == "o1" and got[3].obstacle.t == 2.5 and got[3].record == lines[3]
    summary = json.loads((tmp_path / "safety.json").read_text())
    assert summary["feed"]["obstacles"] == 1 and summary["popup_obstacles"][0]["id"] == "o1"


def test_the_sensor_off_still_changes_the_grid(write_scenario):
    sc = load_sim_scenario(write_scenario(faults('{ t = 1.0, kind = "obstacle", cells = [[5, 5]] }')))
    w = World(sc, sensor=False)
    w.run_until(2.0)
    assert w.grid.blocked[5, 5] and w.drain_feed() == [] and w.popups[0]["messages"] == []
