"""The ground station's landing (``[run] on_complete = "land"``) without a network: the landing
line at the launch point, the approach planned around the obstacles, the mission's items for
ArduPilot and PX4, what the watch makes of the telemetry, and the report's lines."""

from __future__ import annotations

import json
import math
from types import SimpleNamespace

import numpy as np
import pytest

from gcs.live.landing import ALIGN_M, LandingWatch, choose_approach, landing_mission, landing_route
from gcs.missions.landing import MAV_CMD_DO_LAND_START, MAV_CMD_NAV_LAND, build_landing_mission
from gcs.report import _landing_section
from gcs.scenario import parse_scenario
from planner.grid import build_occupancy
from planner.schema import load_toml
from planner.stat import StatPlanner
from planner.waypoints import segment_clear

#: A building across the line east of the launch point at (100, 300): a final flown
#: westward into the site, the reverse of the launch heading (90 deg), is the first to fit.
BUILDING = "rects_m = [[1000.0, 150.0, 1100.0, 600.0]]\n"


def _scenario(write_scenario, rects: str = ""):
    path = write_scenario(agents=((100.0, 300.0),), targets=((1500.0, 1000.0, 0.0, 0.0),), density=0.0)
    path.write_text(path.read_text().replace("random_density = 0.0\n", "random_density = 0.0\n" + rects, 1))
    sc = parse_scenario(load_toml(path))
    return sc, build_occupancy(sc.mission)


def test_the_landing_line_is_the_launch_heading_where_clear_else_another_and_none_on_a_blocked_site(write_scenario):
    sc, grid = _scenario(write_scenario)
    bounds = sc.mission.area.bounds_m
    # Eastward (the launch heading) the final would start west of the area: the reverse fits.
    a = choose_approach(grid, (100.0, 300.0), alt_m=100.0, heading_deg=90.0, bounds=bounds)
    final = 100.0 / math.tan(math.radians(5.0))
    assert a.bearing_deg == pytest.approx(270.0) and a.final_m == pytest.approx(final)
    assert a.final_xy == pytest.approx((100.0 + final, 300.0)) and a.align_xy == pytest.approx((100.0 + final + ALIGN_M,
                                                                                                 300.0))
    # A building on that line: the next heading whose final, alignment and roll-out are clear.
    sc2, grid2 = _scenario(write_scenario, BUILDING)
    b = choose_approach(grid2, (100.0, 300.0), alt_m=100.0, heading_deg=90.0, bounds=bounds)
    assert b is not None and b.bearing_deg not in (90.0, 270.0)
    assert segment_clear(grid2, b.align_xy, b.site_xy)
    # A site in a blocked cell has no landing line.
    assert choose_approach(grid2, (1050.0, 300.0), alt_m=100.0, heading_deg=90.0, bounds=bounds) is None


def test_the_approach_is_planned_around_the_obstacles_and_the_items_follow_the_layout(write_scenario):
    sc, grid = _scenario(write_scenario, BUILDING)
    frame, bounds = sc.mission.area.origin, sc.mission.area.bounds_m
    planner = StatPlanner(grid, sc.planner)
    here = (1500.0, 400.0)
    a = choose_approach(grid, (100.0, 300.0), alt_m=100.0, heading_deg=90.0, bounds=bounds)
    route = landing_route(planner, here, a)
    pts = np.vstack([here, route])
    assert np.allclose(pts[-2], a.align_xy) and np.allclose(pts[-1], a.final_xy)
    cells = [tuple(int(v) for v in grid.geometry.world_to_cell(np.asarray(p))) for p in (pts[0], pts[-1])]
    assert all(segment_clear(grid, p, q, allow_cells=cells) for p, q in zip(pts[:-1], pts[1:]))
    (items, got), why = landing_mission(frame, planner, grid, here_xy=here, site_xy=(100.0, 300.0), alt_m=100.0,
                                        heading_deg=90.0, bounds=bounds, acceptance_m=0.0, home_item=True)
    assert why == "" and got == a
    cmds = [it.command for it in items]
    assert cmds[0] == 16 and cmds[-4:] == [MAV_CMD_DO_LAND_START, 16, 16, MAV_CMD_NAV_LAND]
    assert [it.seq for it in items] == list(range(len(items))) and items[0].current == 1
    land = items[-1]
    assert land.alt == 0.0 and (land.lat, land.lon) == pytest.approx(tuple(frame.xy_to_latlon(np.array([[100.0, 300.0]]))[0]))
    assert all(it.alt == 100.0 for it in items[1:-1])
    # PX4: no home item, the first waypoint is item 0 and current.
    px4 = build_landing_mission(frame, route, (100.0, 300.0), alt_m=100.0, acceptance_m=0.0, home_item=False)
    assert [it.command for it in px4] == cmds[1:] and px4[0].seq == 0 and px4[0].current == 1
    with pytest.raises(ValueError):
        build_landing_mission(frame, route[-1:], (100.0, 300.0), alt_m=100.0, acceptance_m=0.0)
    # Outside the planning grid there is no path.
    assert landing_route(planner, (-500.0, 300.0), a) is None


def _snap(lat, lon, alt, armed):
    return SimpleNamespace(lat=lat, lon=lon, alt_rel_m=alt, armed=armed)


def test_the_watch_says_touchdown_then_disarm_and_times_out_the_others(write_scenario):
    sc, _ = _scenario(write_scenario)
    frame = sc.mission.area.origin
    (lat, lon), = frame.xy_to_latlon(np.array([[130.0, 300.0]]))
    w = LandingWatch(frame, t0=100.0)
    w.add(1, (100.0, 300.0))
    w.add(2, (100.0, 900.0))
    w.add(3, (100.0, 900.0), result="no approach", detail="no approach (no clear landing line at the site)")
    assert w.update({1: _snap(lat, lon, 40.0, True)}, 101.0) == []
    assert w.update({1: _snap(lat, lon, 0.4, True)}, 110.0) == [(1, "touched down", "touched down 30 m from its landing site")]
    assert w.update({1: _snap(lat, lon, 0.0, False)}, 113.0) == [(1, "disarmed",
                                                                  "disarmed on the ground 30 m from its landing site")]
    assert w.pending() == [2]
    w.finish()
    got = w.summary()
    assert {s: v["result"] for s, v in got.items()} == {"1": "disarmed", "2": "timed out", "3": "no approach"}
    assert got["1"]["touchdown_s"] == 10.0 and got["1"]["disarmed_s"] == 13.0 and got["1"]["stop_error_m"] == 30.0
    json.dumps(got)
    lines = _landing_section(got)
    assert lines[2].startswith("| sysid | result |") and "| 1 | disarmed | [100.0, 300.0] | 10.00 s | 13.00 s |" in lines[4]
    assert _landing_section({}) == []
