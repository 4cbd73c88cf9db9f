"""The live frame builder: hand-made vehicles, tracks and truth give the frame the
protocol says (positions, link health, the waypoint being flown, trails, ellipses)."""

from __future__ import annotations

import json
from types import SimpleNamespace

import numpy as np
import pytest

from gcs.brain import MissionOrder
from gcs.scenario import load_scenario
from gcs.view.live import LiveView, TruthTail
from gcs.view.protocol import LINK_LOST_S, LINK_STALE_S, link_health
from gcs.view.scene import mission_current
from planner.grid import build_occupancy
from tracker import TrackEstimate

SCENARIO = "scenarios/paper-horizontal.toml"


def _snapshot(**kw):
    base = dict(lat=None, lon=None, x_m=None, y_m=None, alt_rel_m=120.0, heading_deg=90.0, mode="AUTO", armed=True,
                mission_seq=3, last_heartbeat=100.0, link_ok=True, groundspeed_mps=25.0, battery_remaining=80,
                voltage_v=12.1, gps_fix=3, last_text="")
    base.update(kw)
    return SimpleNamespace(**base)


def _brain(targets=(), agents=(), ids=None):
    return SimpleNamespace(target_estimates=list(targets), agent_estimates=list(agents), assignment={0: 2},
                           replans=[], target_ids_by_label=lambda: dict(ids or {}))


@pytest.fixture(scope="module")
def view():
    sc = load_scenario(SCENARIO)
    return LiveView(sc, build_occupancy(sc.mission), name="paper-horizontal"), sc


def test_link_health_thresholds() -> None:
    assert link_health(0.0) == "ok"
    assert link_health(LINK_STALE_S - 0.01) == "ok"
    assert link_health(LINK_STALE_S) == "stale"
    assert link_health(LINK_LOST_S) == "lost"
    assert link_health(0.1, link_ok=False) == "lost"
    assert link_health(None) == "lost"


def test_mission_current_maps_items_to_waypoints() -> None:
    # 5 waypoints: ArduPilot (home first): items 5, item 3 is waypoint 3.
    assert mission_current(3, 5, 5) == 3
    # With a takeoff after home: 6 items, item 3 is waypoint 2.
    assert mission_current(3, 6, 5) == 2
    # PX4 (no home): 4 items, item 3 is waypoint 4, the loiter.
    assert mission_current(3, 4, 5) == 4
    assert mission_current(None, 5, 5) is None


def test_frame_positions_states_tracks_and_trails(view) -> None:
    lv, sc = view
    frame = sc.mission.area.origin
    lat, lon = frame.xy_to_latlon(np.array([[812.0, 401.5]]))[0]
    vehicles = {1: _snapshot(lat=lat, lon=lon, last_heartbeat=100.0),
                2: _snapshot(lat=lat, lon=lon, last_heartbeat=100.0 - LINK_STALE_S - 0.5),
                3: _snapshot(link_ok=False)}
    order = MissionOrder(agent=0, target_id=2, waypoints=np.array([[800.0, 400.0], [1000.0, 400.0], [1200.0, 600.0],
                                                                   [1400.0, 600.0], [1500.0, 700.0]]), t=3.0,
                         plan_index=4, reason="replan", loiter_radius_m=80.0)
    cov = np.diag([100.0, 4.0, 400.0, 4.0])
    cov[0, 2] = cov[2, 0] = 30.0
    tr = TrackEstimate((4, 0), np.array([1204.9, 1.2, 330.0, 0.0]), cov, 0.97)
    ag = TrackEstimate((0, 3), np.array([812.0, 25.0, 400.0, 0.0]), np.eye(4) * 9.0, 0.99)
    f = lv.frame(t=10.0, rate=5.0, wall=1.0, now=100.2, vehicles=vehicles, to_xy=frame.latlon_to_xy,
                 missions={1: (order, 5)}, states={1: ("flying", ""), 3: ("offline", "no HEARTBEAT")},
                 brain=_brain([tr], [ag], {(4, 0): 2}), detections=np.array([[1.0, 2.0], [3.0, 4.0]]), scan_t=10.0)
    assert f["type"] == "frame" and f["t"] == 10.0 and f["rate"] == 5.0
    v1, v2, v3 = f["vehicles"][:3]
    assert (v1["x"], v1["y"]) == pytest.approx((812.0, 401.5), abs=0.05)
    assert v1["link"] == "ok" and v2["link"] == "stale" and v3["link"] == "lost"
    assert v3["state"] == "offline" and v3["x"] is None
    assert v1["mission"]["current"] == 3 and v1["mission"]["target"] == 2 and v1["target"] == 2
    assert v1["mission"]["waypoints"][0] == [800.0, 400.0]
    assert f["targets"] == [{"label": [4, 0], "x": 1204.9, "y": 330.0, "vx": 1.2, "vy": 0.0, "r": 0.97,
                             "cov": [100.0, 30.0, 400.0], "id": 2}]
    assert f["agent_tracks"][0]["cov"] == [9.0, 0.0, 9.0]
    assert f["detections"] == [[1.0, 2.0], [3.0, 4.0]]
    assert f["counts"] == {"vehicles": 2, "targets": 1, "agent_tracks": 1, "detections": 2}
    # Vehicles 4.. of the scenario are listed as not heard.
    assert [v["state"] for v in f["vehicles"][3:]] == ["waiting"] * (lv.n - 3)
    json.dumps(f)       # JSON-ready as it is

    # The trail: a point a second at most, 60 s of them.
    for k in range(1, 200):
        f = lv.frame(t=10.0 + 0.5 * k, rate=5.0, wall=1.0, now=100.2, vehicles=vehicles, to_xy=frame.latlon_to_xy,
                     missions={}, states={}, brain=_brain(), detections=np.zeros((0, 2)), scan_t=None)
    trail = f["vehicles"][0]["trail"]
    assert 60 <= len(trail) <= 62


def test_commands_for_unknown_vehicles_are_refused(view) -> None:
    lv, _ = view
    with pytest.raises(ValueError, match="no vehicle 99"):
        lv.submit_command({"id": "a", "action": "hold", "sysids": [99]}, reply=lambda m: None)
    lv.submit_command({"id": "b", "action": "hold", "sysids": "all"}, reply=None)
    assert [c["id"] for c, _ in lv.take_commands()] == ["b"]
    assert lv.take_commands() == []


def test_truth_tail_reads_only_whole_lines(tmp_path) -> None:
    p = tmp_path / "truth.jsonl"
    tail = TruthTail(p)
    assert tail.poll() is None                     # no file yet
    p.write_text(json.dumps({"t": 1.0, "agents": [], "targets": []}) + "\n" + '{"t": 2.0, "age')
    assert tail.poll()["t"] == 1.0                 # the partial line waits
    with open(p, "a") as f:
        f.write('nts": [], "targets": []}\n')
    assert tail.poll()["t"] == 2.0
    assert tail.poll()["t"] == 2.0                 # nothing new: the last one stays
