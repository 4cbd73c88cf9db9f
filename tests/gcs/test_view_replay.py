"""The replay of a run folder (gcs.view.replay): the view protocol's static and frame
messages from a hand-made live folder whose every value is known, and from a real
offline run."""

from __future__ import annotations

import json
import shutil
from pathlib import Path

import numpy as np
import pytest

from gcs.mavlink import mavlink, mavutil
from gcs.mavlink.tlog import TlogRecorder
from gcs.mavlink.vehicles import STATE_MESSAGES
from gcs.scenario import load_scenario
from gcs.view.protocol import VEHICLE_STATES
from gcs.view.replay import RunReplay, TimeMap, read_tlog
from planner.grid import build_occupancy

ROOT = Path(__file__).parents[2]
SCENARIO = ROOT / "scenarios" / "paper-horizontal.toml"

W0 = 1_800_000_000.0
LAT0, LON0 = 332_140_000 + 50_000, -875_440_000 + 30_000       # 1e-7 degrees, near the origin
ARMED_CUSTOM = mavlink.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED | mavlink.MAV_MODE_FLAG_SAFETY_ARMED
AUTO, RTL = 10, 11                                               # ArduPlane custom modes


def wall_of(ft: float) -> float:
    """The folder's true clock: 2 feed s per wall s for 10 wall s, then 1."""
    return W0 + ft / 2.0 if ft <= 20.0 else W0 + 10.0 + (ft - 20.0)


def write_tlog(path: Path, sysid: int, packets) -> None:
    rec = TlogRecorder(path.parent)
    for wall, src, comp, msg in packets:
        rec.write(sysid, msg.pack(mavlink.MAVLink(None, srcSystem=src, srcComponent=comp)), t=wall)
    rec.close()
    assert rec.path(sysid) == path


def hb(custom=AUTO, mav_type=mavlink.MAV_TYPE_FIXED_WING, autopilot=mavlink.MAV_AUTOPILOT_ARDUPILOTMEGA):
    return mavlink.MAVLink_heartbeat_message(mav_type, autopilot, ARMED_CUSTOM, custom, 4, 3)


def gpi(lat, lon, *, vx=2250, vy=0, hdg=9000):
    return mavlink.MAVLink_global_position_int_message(0, lat, lon, 120_000, 120_000, vx, vy, 0, hdg)


def vehicle1_packets():
    """Sysid 1: 4 Hz positions along a diagonal, 1 Hz status, silent from W0+20 to W0+25;
    the GCS's own packets and a camera's, which the replay must not take for the vehicle's."""
    out = []
    for j in range(121):
        w = W0 + 0.25 * j
        if 20.0 < w - W0 < 25.0:
            continue
        if j % 4 == 0:
            out.append((w, 1, 1, hb(AUTO if j < 40 else RTL)))
        out.append((w, 1, 1, gpi(LAT0 + 100 * j, LON0 + 100 * j)))
        if j % 4 == 0:
            k = j // 4
            out.append((w, 1, 1, mavlink.MAVLink_sys_status_message(0, 0, 0, 500, 12600 - 10 * k, 1500, 100 - k,
                                                                    0, 0, 0, 0, 0, 0)))
            out.append((w, 1, 1, mavlink.MAVLink_gps_raw_int_message(0, 3, LAT0, LON0, 0, 80, 120, 2250, 9000, 12)))
            out.append((w, 1, 1, mavlink.MAVLink_vfr_hud_message(25.0, 22.5, 90, 50, 120.0, 0.0)))
            out.append((w, 1, 1, mavlink.MAVLink_mission_current_message(1 + k // 5)))
            out.append((w, 255, 190, hb(0, mavlink.MAV_TYPE_GCS, mavlink.MAV_AUTOPILOT_INVALID)))
    out.append((W0 + 3.1, 1, 1, mavlink.MAVLink_statustext_message(6, b"hello replay")))
    # Not the vehicle's autopilot: a camera's heartbeat, its position, a GCS's position.
    out.append((W0 + 6.05, 1, 100, hb(0, mavlink.MAV_TYPE_CAMERA, mavlink.MAV_AUTOPILOT_INVALID)))
    out.append((W0 + 6.1, 1, 100, gpi(0, 0)))
    out.append((W0 + 6.1, 255, 190, gpi(0, 0)))
    return sorted(out, key=lambda p: p[0])


def vehicle2_packets():
    return [(W0 + 0.5 * j, 2, 1, m) for j in range(61) for m in (hb(), gpi(LAT0 + 5000, LON0))]


def jsonl(path: Path, rows, partial: str = "") -> None:
    path.parent.mkdir(parents=True, exist_ok=True)
    path.write_text("".join(json.dumps(r) + "\n" for r in rows) + partial)


MISSION1 = [[100.0, 400.0], [300.0, 450.0], [600.0, 500.0], [900.0, 520.0], [1200.0, 560.0]]
MISSION3 = [[700.0, 600.0], [900.0, 650.0], [1100.0, 700.0], [1300.0, 720.0]]


def make_live_folder(root: Path, *, clock: bool = True) -> Path:
    """A live run folder with known values: clock (or not), missions and uploads, replans,
    control, ground and operator events, tracks, scans, the simulator's truth, two tlogs;
    partial last lines in events.jsonl, tracks.jsonl and feed.jsonl (a killed run)."""
    out = root / ("live" if clock else "live-noclock")
    out.mkdir(parents=True)
    shutil.copy(SCENARIO, out / "scenario.toml")
    ev = []
    if clock:
        ev += [{"kind": "clock", "wall": W0, "t": 0.0, "rate": 2.0},
               {"kind": "clock", "wall": W0 + 10.0, "t": 20.0, "rate": 2.0},
               {"kind": "clock", "wall": W0 + 20.0, "t": 30.0, "rate": 1.0}]
    ev += [
        {"kind": "vehicle", "wall": W0, "event": "VehicleDiscovered", "sysid": 1, "link": "udpin:x", "t": 12345.6},
        {"kind": "mission", "wall": W0 + 0.2, "t": 0.0, "sysid": 2, "target": 1, "plan": 0, "reason": "initial plan",
         "items": 4, "loiter_radius_m": 90.0, "waypoints": [[100.0, 800.0], [500.0, 800.0], [900.0, 800.0],
                                                              [1300.0, 800.0]]},
        {"kind": "upload", "wall": W0 + 0.3, "sysid": 2, "ok": True},
        {"kind": "ground", "wall": W0 + 0.5, "sysid": 2, "state": "taking-off", "why": ""},
        {"kind": "mission", "wall": W0 + 1.0, "t": 2.0, "sysid": 1, "target": 3, "plan": 0, "reason": "initial plan",
         "items": 6, "loiter_radius_m": 80.0, "waypoints": MISSION1},
        {"kind": "upload", "wall": W0 + 1.5, "sysid": 1, "ok": True},
        {"kind": "ground", "wall": W0 + 2.5, "sysid": 2, "state": "airborne", "why": ""},
        {"kind": "vehicle", "wall": W0 + 8.0, "event": "LinkLost", "sysid": 2, "t": 99.0, "silent_s": 3.5},
        {"kind": "vehicle", "wall": W0 + 8.6, "event": "LinkRestored", "sysid": 2, "t": 99.6},
        {"kind": "mission", "wall": W0 + 12.0, "t": 22.0, "sysid": 1, "target": 4, "plan": 1, "reason": "r",
         "items": 3, "loiter_radius_m": 80.0, "waypoints": [[0.0, 0.0], [1.0, 1.0], [2.0, 2.0]]},
        {"kind": "upload", "wall": W0 + 12.5, "sysid": 1, "ok": False, "result": "TIMEOUT"},
        {"kind": "mission", "wall": W0 + 14.0, "t": 24.0, "sysid": 1, "target": 2, "plan": 2, "reason": "r",
         "items": 4, "loiter_radius_m": 70.0, "waypoints": MISSION3},
        {"kind": "upload", "wall": W0 + 14.5, "sysid": 1, "ok": True},
        {"kind": "control", "wall": W0 + 16.0, "sysid": 2, "commandable": False, "mode": "RTL", "armed": True,
         "why": "RTL: Fence breached", "feed_t": 25.0},
        {"kind": "operator", "wall": W0 + 16.9, "id": "c1", "action": "hold", "sysids": [1], "results": {},
         "state": "pending"},
        {"kind": "operator", "wall": W0 + 17.0, "id": "c1", "action": "hold", "sysids": [1], "results": {"1": "ok"},
         "state": "done"},
        {"kind": "control", "wall": W0 + 18.0, "sysid": 2, "commandable": True, "mode": "AUTO", "armed": True,
         "why": "back in AUTO", "feed_t": 27.0},
        {"kind": "operator", "wall": W0 + 19.0, "id": "c2", "action": "resume", "sysids": [1],
         "results": {"1": "ok"}, "state": "done"},
    ]
    ev += [{"kind": "replan", "wall": wall_of(3.0 * k), "t": 3.0 * k, "plan": k, "reasons": [f"r{k}"],
            "assignments": [[0, 3], [1, 1]], "kept": False, "compute_ms": 10.0 + k} for k in range(14)]
    ev.sort(key=lambda e: e["wall"])
    ev.append({"kind": "end", "wall": W0 + 30.0, "ended_by": "test"})
    jsonl(out / "events.jsonl", ev, partial='{"kind": "mission", "wall": 18000')
    tracks = []
    for k in range(9):
        tgt = {"label": [k, 0], "x": 1000.0 + k, "y": 500.0, "vx": -1.0, "vy": 0.0, "r": 0.9}
        if k >= 2:
            tgt.update(id=3, cov=[4.0, 0.5, 9.0])
        tracks.append({"t": 5.0 * k, "targets": [tgt],
                       "agents": [{"label": [0, 1], "x": 10.0 * k, "y": 400.0, "vx": 25.0, "vy": 0.0, "r": 0.99}]})
    jsonl(out / "tracks.jsonl", tracks, partial='{"t": 41.0, "targets": [{"lab')
    jsonl(out / "feed.jsonl", [{"type": "scan", "v": 1, "sensor": "s", "seq": k, "t": float(k), "frame": "enu",
                                "detections": [[float(k), 2.0 * k], [100.0, 200.0]]} for k in range(41)],
          partial='{"type": "scan", "v": 1, "sensor": "s", "seq": 41, "t": 41.0, "fr')
    jsonl(out / "sim" / "truth.jsonl", [{"t": float(k), "agents": [{"id": i, "x": 100.0 + k + i, "y": 400.0 * (i + 1),
                                                                   "alive": True} for i in range(4)],
                                         "targets": [{"id": j, "x": 2800.0 - k, "y": 200.0 + 400 * j, "alive": j != 4}
                                                     for j in range(5)]} for k in range(45)])
    write_tlog(out / "vehicle_001.tlog", 1, vehicle1_packets())
    write_tlog(out / "vehicle_002.tlog", 2, vehicle2_packets())
    with open(out / "vehicle_001.tlog", "ab") as f:         # a record cut by the kill
        f.write((int((W0 + 30.1) * 1e6)).to_bytes(8, "big") + gpi(0, 0).pack(mavlink.MAVLink(None, 1, 1))[:9])
    return out


@pytest.fixture(scope="module")
def live(tmp_path_factory):
    return RunReplay.open(make_live_folder(tmp_path_factory.mktemp("replay")))


def assert_json_ready(v, where="frame"):
    if isinstance(v, dict):
        for k, x in v.items():
            assert isinstance(k, str), where
            assert_json_ready(x, f"{where}.{k}")
    elif isinstance(v, list):
        for i, x in enumerate(v):
            assert_json_ready(x, f"{where}[{i}]")
    else:
        assert v is None or type(v) in (str, int, float, bool), f"{where} is {type(v).__name__}"


def vehicle(frame, sysid):
    (v,) = [v for v in frame["vehicles"] if v["sysid"] == sysid]
    return v


def xy_of(lat_e7, lon_e7, replay):
    return replay.scenario.mission.area.origin.latlon_to_xy(np.array([[lat_e7 * 1e-7, lon_e7 * 1e-7]]))[0]


# -- the hand-made live folder ----------------------------------------------------------


def test_the_tlog_reader_reads_what_pymavlink_reads(tmp_path):
    folder = make_live_folder(tmp_path)
    mine = [(round(w, 6), str(m)) for w, m in read_tlog(folder / "vehicle_001.tlog", 1)]
    conn = mavutil.mavlink_connection(str(folder / "vehicle_001.tlog"))
    ref = []
    while (m := conn.recv_match(blocking=False)) is not None:
        if m.get_srcSystem() == 1 and m.get_type() in STATE_MESSAGES:
            ref.append((round(m._timestamp, 6), str(m)))
    assert len(mine) > 200 and mine == ref


def test_a_vehicle_from_its_tlog_at_a_known_instant(live):
    f = live.frame_at(12.3)                 # wall W0 + 6.15
    assert f["wall"] == pytest.approx(W0 + 6.15, abs=1e-6)
    assert f["rate"] == 2.0
    v = vehicle(f, 1)
    x, y = xy_of(LAT0 + 2400, LON0 + 2400, live)     # the position sent at W0 + 6.0 (j = 24)
    assert abs(v["x"] - x) < 1e-6 and abs(v["y"] - y) < 1e-6
    assert (v["alt"], v["heading_deg"], v["mode"], v["armed"]) == (120.0, 90.0, "AUTO", True)
    assert (v["battery"], v["voltage"], v["gps_fix"], v["speed"]) == (94, 12.54, 3, 22.5)
    assert v["text"] == "hello replay"
    # The autopilot's heartbeat of W0 + 6.0, not the camera's of W0 + 6.05.
    assert v["age_s"] == pytest.approx(0.15, abs=1e-6) and v["link"] == "ok"
    assert (v["state"], v["why"], v["target"]) == ("flying", "", 3)
    m = v["mission"]
    assert m["waypoints"] == MISSION1 and m["plan"] == 0 and m["target"] == 3 and m["loiter_radius_m"] == 80.0
    # MISSION_CURRENT 2 of 6 items (home, takeoff, 3 waypoints, loiter) over 5 waypoints.
    assert m["current"] == 1
    # Trail: the first position of each feed second (every other 4 Hz report at rate 2).
    assert len(v["trail"]) == 13 and v["trail"][-1] == [round(x, 2), round(y, 2)]
    assert v["trail"][0] == [round(c, 2) for c in xy_of(LAT0, LON0, live)]
    assert vehicle(live.frame_at(25.0), 1)["mode"] == "RTL"


def test_link_ok_stale_lost_and_back_from_heartbeat_age(live):
    # Silent from W0 + 20 to W0 + 25; past the last clock pair (W0 + 20, 30) at its slope 1.
    cases = {31.0: ("ok", 1.0), 32.5: ("stale", 2.5), 34.5: ("lost", 4.5), 35.5: ("ok", 0.5)}
    for t, (link, age) in cases.items():
        v = vehicle(live.frame_at(t), 1)
        assert (v["link"], v["age_s"]) == (link, pytest.approx(age, abs=1e-6)), t
        assert v["state"] == ("offline" if link == "lost" else "flying"), (t, v["state"], v["why"])


def test_missions_on_board_follow_the_uploads(live):
    assert vehicle(live.frame_at(23.0), 1)["mission"]["plan"] == 0        # plan 1's upload failed
    v = vehicle(live.frame_at(24.7), 1)                                   # plan 2 uploaded at W0 + 14.5
    assert v["mission"]["waypoints"] == MISSION3 and v["target"] == 2
    assert v["mission"]["current"] == 3                                   # MISSION_CURRENT 3, 4 items
    assert vehicle(live.frame_at(0.0), 1)["state"] == "waiting"           # heard, nothing on board yet
    assert vehicle(live.frame_at(0.0), 1)["mission"] is None


def test_states_from_ground_control_and_operator_events(live):
    def state(t, s):
        v = vehicle(live.frame_at(t), s)
        return v["state"], v["why"]
    assert state(3.0, 2) == ("on-ground", "taking-off")
    assert state(6.0, 2) == ("flying", "")
    # The hub's LinkLost stands from W0 + 8 to W0 + 8.6 (feed 16 to 17.2), heartbeats or not.
    v = vehicle(live.frame_at(16.5), 2)
    assert (v["link"], v["state"]) == ("lost", "offline") and v["age_s"] < 0.5
    assert vehicle(live.frame_at(17.5), 2)["link"] == "ok"
    assert state(27.0, 2) == ("released", "RTL: Fence breached")
    assert state(28.5, 2) == ("flying", "")
    assert state(26.95, 1) == ("flying", "")          # the hold not answered yet
    s, why = state(27.5, 1)
    assert s == "held" and "c1" in why
    assert state(29.5, 1) == ("flying", "")
    for s in (3, 4):                                   # scenario agents never heard
        v = vehicle(live.frame_at(20.0), s)
        assert (v["state"], v["x"], v["link"]) == ("waiting", None, "lost")
    assert {v["state"] for t in np.arange(0, 40, 0.5) for v in live.frame_at(t)["vehicles"]} <= set(VEHICLE_STATES)


def test_commands_each_at_its_latest_event(live):
    assert [(c["id"], c["state"]) for c in live.frame_at(26.95)["commands"]] == [("c1", "pending")]
    (c1,) = live.frame_at(27.5)["commands"]
    assert c1 == {"id": "c1", "action": "hold", "sysids": [1], "state": "done", "results": {"1": "ok"},
                  "wall": W0 + 17.0}
    assert [c["id"] for c in live.frame_at(29.5)["commands"]] == ["c1", "c2"]
    assert live.frame_at(20.0)["commands"] == []


def test_tracks_scans_replans_truth(live):
    f = live.frame_at(12.3)
    assert f["targets"] == [{"label": [2, 0], "id": 3, "x": 1002.0, "y": 500.0, "vx": -1.0, "vy": 0.0, "r": 0.9,
                             "cov": [4.0, 0.5, 9.0]}]
    assert f["agent_tracks"] == [{"label": [0, 1], "x": 20.0, "y": 400.0, "vx": 25.0, "vy": 0.0, "r": 0.99,
                                  "cov": None}]
    assert live.frame_at(7.0)["targets"][0]["id"] is None and live.frame_at(7.0)["targets"][0]["cov"] is None
    assert f["detections"] == [[12.0, 24.0], [100.0, 200.0]] and f["scan_t"] == 12.0
    assert [r["t"] for r in f["replans"]] == [0.0, 3.0, 6.0, 9.0, 12.0]
    assert f["replans"][-1] == {"t": 12.0, "plan": 4, "reasons": ["r4"], "compute_ms": 14.0,
                                "assignments": [[0, 3], [1, 1]]}
    assert [r["t"] for r in live.frame_at(40.0)["replans"]] == [3.0 * k for k in range(4, 14)]
    truth = f["truth"]
    assert truth["t"] == 12.0 and [a["sysid"] for a in truth["agents"]] == [1, 2, 3, 4]
    assert truth["agents"][1] == {"sysid": 2, "x": 113.0, "y": 800.0, "alive": True}
    assert truth["targets"][4] == {"id": 4, "x": 2788.0, "y": 1800.0, "alive": False}
    # Counted as the live run counts them: vehicles with a position (the two with tlogs).
    assert f["counts"] == {"vehicles": 2, "targets": 1, "agent_tracks": 1, "detections": 2}


def test_span_clamp_determinism_and_json(live):
    # Scans and tracks 0..40 (their partial last lines skipped); the truth runs on to 44.
    assert live.span == (0.0, 40.0)
    assert live.frame_at(-5.0)["t"] == 0.0 and live.frame_at(1e9)["t"] == 40.0
    assert live.frame_at(1e9, seq=3) == live.frame_at(40.0, seq=3)
    a = live.frame_at(27.5, seq=9, playing=True, speed=4.0)
    assert a == live.frame_at(27.5, seq=9, playing=True, speed=4.0)
    assert (a["type"], a["seq"], a["replay"]) == ("frame", 9, {"t": 27.5, "playing": True, "speed": 4.0})
    a["vehicles"][0]["trail"].append([0.0, 0.0])          # the caller's copy, not the index
    a["vehicles"][0]["mission"]["waypoints"].clear()
    assert live.frame_at(27.5, seq=9, playing=True, speed=4.0) != a
    for t in (0.0, 12.3, 27.5, 34.5, 40.0):
        f = live.frame_at(t)
        assert_json_ready(f)
        assert json.loads(json.dumps(f, allow_nan=False)) == f
    s = live.static(commands=True)
    assert_json_ready(s, "static")
    assert (s["type"], s["mode"], s["commands"], s["replay"]) == ("static", "replay", True, {"t0": 0.0, "t1": 40.0})
    assert [v["sysid"] for v in s["vehicles"]] == [1, 2, 3, 4]
    assert s["vehicles"][0]["colour"] == "#1f77b4" and s["vehicles"][1]["colour"] == "#ff7f0e"
    assert [t["id"] for t in s["targets"]] == [0, 1, 2, 3, 4]
    assert live.static()["commands"] is False


def test_without_clock_events_missions_and_replans_map_the_time(tmp_path, live):
    rp = RunReplay.open(make_live_folder(tmp_path, clock=False))
    f = rp.frame_at(12.3)
    assert f["rate"] is None
    assert f["wall"] == pytest.approx(W0 + 6.15, abs=1e-6)        # between replans at 12 and 15
    assert rp.tmap.wall(0.0) == W0                                # t = 0's earliest wall (the replan)
    assert rp.tmap.wall(40.0) == pytest.approx(W0 + 30.0)         # past the last replan (39), slope 1
    assert rp.tmap.wall(-2.0) == pytest.approx(W0 - 1.0)          # before the first pair, slope 2 feed/wall
    assert rp.tmap.feed(W0 + 6.15) == pytest.approx(12.3)
    assert vehicle(f, 1)["x"] == vehicle(live.frame_at(12.3), 1)["x"]


def test_time_map_pairs_single_pair_and_inverse():
    m = TimeMap([(10.0, 0.0), (10.5, 0.0), (12.0, 4.0), (11.0, 5.0), (13.0, 6.0)])
    # t = 0 keeps its earliest wall; (11, 5) goes back in wall time and is dropped.
    assert m.walls.tolist() == [10.0, 12.0, 13.0] and m.feeds.tolist() == [0.0, 4.0, 6.0]
    assert m.wall(2.0) == 11.0 and m.wall(8.0) == 14.0 and m.feed(9.0) == -2.0
    assert m.feed(m.wall(5.3)) == pytest.approx(5.3)
    one = TimeMap([(100.0, 50.0)], rate=5.0)
    assert one.wall(60.0) == 102.0 and one.feed(99.0) == 45.0
    assert TimeMap([(100.0, 50.0)]).wall(52.0) == 102.0
    assert not TimeMap([]) and TimeMap([]).wall(1.0) is None


# -- a real offline run -----------------------------------------------------------------


SMALL = """\
[area]
origin = { lat = 33.2140, lon = -87.5440, alt = 0.0 }
bounds_m = [0.0, 0.0, 2000.0, 1200.0]
cell_m = 50.0

[obstacles]
random_density = 0.15
seed = 4

[[agents]]
x = 100.0
y = 300.0
heading_deg = 90.0
speed = 25.0
alt = 100.0

[[agents]]
x = 100.0
y = 900.0
heading_deg = 90.0
speed = 25.0
alt = 100.0

[[targets]]
x = 1800.0
y = 400.0
vx = -3.0
vy = 0.0

[[targets]]
x = 1750.0
y = 850.0
vx = 0.0
vy = -2.0

[sensor]
rate_hz = 1.0
p_detect = 0.95
sigma_m = 10.0
clutter_rate = 5.0

[tracker.agents]
sigma_accel = 8.0
clutter_rate = 5.0

[tracker.targets]
sigma_accel = 3.0
clutter_rate = 5.0

[run]
duration_s = 25.0
seed = 3
"""


@pytest.fixture(scope="module")
def offline(tmp_path_factory):
    from lab.offline import run_offline, write_run_folder

    root = tmp_path_factory.mktemp("offline")
    path = root / "s.toml"
    path.write_text(SMALL)
    run = run_offline(path, seed=2, duration_s=25.0)
    write_run_folder(run, root / "run", path)
    return run, RunReplay.open(root / "run")


def test_offline_static_has_the_vehicles_and_exactly_the_obstacles(offline):
    run, rp = offline
    s = rp.static()
    sc = run.scenario
    assert [v["sysid"] for v in s["vehicles"]] == list(range(1, len(sc.mission.agents) + 1))
    assert [t["id"] for t in s["targets"]] == list(range(len(sc.mission.targets)))
    assert s["area"] == dict(zip(("xmin", "ymin", "xmax", "ymax"), sc.mission.area.bounds_m, strict=True))
    grid = run.grid                      # the simulated world's own map
    assert np.array_equal(grid.blocked, build_occupancy(load_scenario(rp.dir / "scenario.toml").mission).blocked)
    cell = sc.mission.area.cell_m
    assert s["cell_m"] == cell and grid.blocked.sum() > 20
    area = sum((x1 - x0) * (y1 - y0) for x0, y0, x1, y1 in s["obstacles"])
    assert area == pytest.approx(grid.blocked.sum() * cell ** 2)
    # Every blocked cell's centre in exactly one rectangle, no free cell's in any.
    g = grid.geometry
    rows, cols = np.indices(grid.blocked.shape)
    centres = g.cell_to_world(np.stack([rows.ravel(), cols.ravel()], axis=-1))
    inside = np.zeros(len(centres), dtype=int)
    for x0, y0, x1, y1 in s["obstacles"]:
        inside += (centres[:, 0] > x0) & (centres[:, 0] < x1) & (centres[:, 1] > y0) & (centres[:, 1] < y1)
    assert np.array_equal(inside, grid.blocked.ravel().astype(int))


def test_offline_frames_show_every_agent_from_the_truth(offline):
    run, rp = offline
    t0, t1 = rp.span
    assert t0 == 0.0 and 20.0 <= t1 <= 25.0
    n = len(run.scenario.mission.agents)
    truth = {ln["t"]: ln for ln in run.truth_lines}
    for t in np.linspace(t0, t1, 7):
        f = rp.frame_at(float(t))
        assert f == rp.frame_at(float(t))
        assert f["wall"] is None and f["rate"] is None
        line = truth[max(k for k in truth if k <= t)]
        assert len(f["vehicles"]) == n and all(v["x"] is not None for v in f["vehicles"])
        for v, a in zip(f["vehicles"], line["agents"], strict=True):
            assert (v["sysid"], v["x"], v["y"], v["mode"], v["link"], v["armed"]) == (
                a["id"] + 1, a["x"], a["y"], a["mode"], "ok", True)
            assert v["state"] in ("flying", "waiting") and v["mission"] is not None
            last = [e for e in run.events if e["kind"] == "mission" and e["sysid"] == v["sysid"] and e["t"] <= t][-1]
            assert v["mission"]["plan"] == last["plan"] and v["target"] == last["target"]
            assert len(v["trail"]) <= 62 and v["trail"][-1] == [round(v["x"], 2), round(v["y"], 2)]
        counts = f["counts"]
        assert counts == {"vehicles": n, "targets": len(f["targets"]), "agent_tracks": len(f["agent_tracks"]),
                          "detections": len(f["detections"])}
        assert f["detections"] and f["scan_t"] <= f["t"] and f["truth"]["t"] == line["t"]
        assert len(f["replans"]) <= 10
        assert_json_ready(f)
    assert rp.frame_at(t0 - 100.0) == rp.frame_at(t0) and rp.frame_at(t1 + 100.0)["t"] == t1


# -- not a run folder -------------------------------------------------------------------


def test_a_folder_without_scenario_or_events_is_refused_by_name(tmp_path):
    with pytest.raises(ValueError, match="no such directory"):
        RunReplay.open(tmp_path / "nowhere")
    (tmp_path / "events.jsonl").write_text("")
    with pytest.raises(ValueError, match="scenario.toml"):
        RunReplay.open(tmp_path)
    shutil.copy(SCENARIO, tmp_path / "scenario.toml")
    (tmp_path / "events.jsonl").unlink()
    with pytest.raises(ValueError, match="events.jsonl"):
        RunReplay.open(tmp_path)
    (tmp_path / "events.jsonl").write_text("")
    (tmp_path / "scenario.toml").write_text("[area]\nbounds_m = 3\n")
    with pytest.raises(ValueError, match="scenario.toml"):
        RunReplay.open(tmp_path)
