"""Feed v1 ``obstacle`` messages: the encoding, the validator's refusals by reason, the
wgs84 rect, the shared key, and the JSON adapter handing them out among the scans."""

from __future__ import annotations

import json

import numpy as np
import pytest

import feedwire
from gcs.brain.records import ObstacleReport
from gcs.feeds import FeedObstacle, FeedScan, FeedValidator, JsonFeedAdapter
from gcs.feeds.validator import decode_obstacle
from planner.geodesy import LocalFrame

FRAME = LocalFrame(33.2140, -87.5440, 0.0)
KEY = bytes(range(7, 39))


def obstacle(**kw) -> str:
    obj = {"type": "obstacle", "v": 1, "sensor": "central-1", "seq": 18, "t": 30.0, "frame": "enu", "id": "o1",
           "rect": [900.0, 300.0, 1000.0, 500.0]}
    obj.update(kw)
    return json.dumps({k: v for k, v in obj.items() if v is not _DROP})


_DROP = object()


def scan_bytes(seq, t, dets=((1.0, 2.0),), key=None) -> bytes:
    return feedwire.encode_scan(sensor="central-1", seq=seq, t=t, detections=dets, key=key)[0]


def test_encoding_round_trips_exactly_through_the_validator():
    rect = [900.1234567891, -300.5, 1000.0, 500.000001]
    data = feedwire.encode_obstacle(sensor="central-1", seq=18, t=30.0, rect=rect, id="o1")
    obj = json.loads(data)
    assert obj == {"type": "obstacle", "v": 1, "sensor": "central-1", "seq": 18, "t": 30.0, "frame": "enu",
                   "id": "o1", "rect": rect}
    assert b"\n" not in data
    v = FeedValidator(frame=FRAME)
    got = v.accept_item(data)
    assert isinstance(got, ObstacleReport) and got.source == "feed" and got.name == "o1" and got.t == 30.0
    assert got.rect_m.tolist() == rect            # not rounded: the same cells on both ends
    assert v.obstacles == 1 and v.accepted == 0 and not v.rejected
    # No id: the member is left out, the report's name is "".
    data = feedwire.encode_obstacle(sensor="s", seq=0, t=0.0, rect=rect)
    assert "id" not in json.loads(data)
    assert decode_obstacle(data, frame=FRAME).obstacle.name == ""


@pytest.mark.parametrize("kw", [{"rect": [1.0, 0.0, 1.0, 5.0]}, {"rect": [0.0, 0.0, 1.0]},
                                {"rect": [0.0, 0.0, float("nan"), 1.0]}, {"frame": "ned"}, {"id": ""},
                                {"id": "x" * 65}, {"frame": "wgs84", "rect": [33.3, -87.5, 33.2, -87.4]}])
def test_the_encoder_refuses_what_the_receiver_would(kw):
    args = {"sensor": "s", "seq": 1, "t": 1.0, "rect": [0.0, 0.0, 1.0, 1.0], "id": "o"}
    args.update(kw)
    if args["id"] == "":
        # An empty id is no id (the member is left out), not an error.
        assert "id" not in json.loads(feedwire.encode_obstacle(**args))
        return
    with pytest.raises(ValueError):
        feedwire.encode_obstacle(**args)


@pytest.mark.parametrize("data,reason", [
    (obstacle(rect=[1000.0, 300.0, 900.0, 500.0]), "field-rect"),     # x0 > x1
    (obstacle(rect=[900.0, 300.0, 1000.0, 300.0]), "field-rect"),     # no area
    (obstacle(rect=[900.0, 300.0, 1000.0]), "field-rect"),
    (obstacle(rect=[900.0, 300.0, 1000.0, "500"]), "field-rect"),
    (obstacle(rect=[900.0, 300.0, 1000.0, True]), "field-rect"),
    (obstacle(rect={"x0": 1}), "field-rect"),
    (obstacle(rect=_DROP), "field-rect"),
    ('{"type": "obstacle", "v": 1, "sensor": "s", "seq": 1, "t": 1, "frame": "enu", "rect": [0, 0, Infinity, 1]}',
     "field-rect"),
    ('{"type": "obstacle", "v": 1, "sensor": "s", "seq": 1, "t": 1, "frame": "enu", "rect": [NaN, 0, 1, 1]}',
     "field-rect"),
    (obstacle(frame="wgs84", rect=[95.0, -87.5, 96.0, -87.4]), "field-rect"),
    (obstacle(frame="wgs84", rect=[33.3, -87.5, 33.2, -87.4]), "field-rect"),  # north before south
    (obstacle(frame="wgs84", rect=[33.2, -187.5, 33.3, -87.4]), "field-rect"),
    (obstacle(id=""), "field-id"),
    (obstacle(id=7), "field-id"),
    (obstacle(id="x" * 65), "field-id"),
    (obstacle(id=None), "field-id"),
    (obstacle(frame="ned"), "field-frame"),
    (obstacle(frame=_DROP), "field-frame"),
    (obstacle(type="obstacles"), "type"),
    (obstacle(type=["obstacle"]), "type"),
    (obstacle(v=2), "version"),
    (obstacle(sensor=""), "field-sensor"),
    (obstacle(seq=-1), "field-seq"),
    (obstacle(seq=True), "field-seq"),
    (obstacle(t="soon"), "field-t"),
    ('{"type": "obstacle", "v": 1, "sensor": "s", "seq": 1, "t": NaN, "frame": "enu", "rect": [0, 0, 1, 1]}',
     "field-t"),
    (obstacle(id="x" * 70000), "oversize"),
    ("{\"type\": \"obstacle\"", "json"),
])
def test_malformed_obstacles_are_refused_with_their_reason(data, reason):
    v = FeedValidator(frame=FRAME)
    assert v.accept_item(data) is None
    assert dict(v.rejected) == {reason: 1}
    assert v.obstacles == 0 and v.accepted == 0
    ad = JsonFeedAdapter(FeedValidator(frame=FRAME))
    assert ad.accept(data) == [] and dict(ad.rejected) == {reason: 1}


def test_scans_and_obstacles_of_a_sensor_share_its_order_rule():
    v = FeedValidator(frame=FRAME)
    assert v.accept_item(scan_bytes(17, 29.0)) is not None
    assert v.accept_item(obstacle(seq=17)) is None                 # the scan's seq again
    assert v.accept_item(obstacle(seq=16)) is None                 # out of order
    assert v.accept_item(obstacle(seq=18, t=28.0)) is None         # time going back
    assert v.accept_item(obstacle(seq=18, t=30.0)) is not None
    assert v.accept_item(scan_bytes(18, 31.0)) is None             # the obstacle took 18
    assert v.accept_item(scan_bytes(19, 29.5)) is None             # before the obstacle's t
    assert v.accept_item(scan_bytes(19, 30.0)) is not None         # the same instant is fine
    assert v.accept_item(obstacle(seq=20, t=30.0, sensor="other")) is not None    # its own sequence
    assert dict(v.rejected) == {"seq-order": 3, "time-order": 2}
    assert v.accepted == 2 and v.obstacles == 2


def test_accept_still_takes_scans_only():
    v = FeedValidator(frame=FRAME)
    assert v.accept(obstacle()) is None and dict(v.rejected) == {"type": 1}
    assert v.accept(scan_bytes(1, 1.0)) is not None


def test_a_wgs84_rect_is_the_enu_bounding_box_of_its_corners():
    enu = np.array([-1200.0, 350.0, 2500.0, 1900.0])
    corners = np.array([[enu[0], enu[1]], [enu[2], enu[1]], [enu[0], enu[3]], [enu[2], enu[3]]])
    ll = FRAME.xy_to_latlon(corners)
    sw, ne = ll.min(axis=0), ll.max(axis=0)
    data = feedwire.encode_obstacle(sensor="s", seq=1, t=5.0, rect=[sw[0], sw[1], ne[0], ne[1]], frame="wgs84",
                                    id="hill")
    assert json.loads(data)["frame"] == "wgs84"
    got = FeedValidator(frame=FRAME).accept_item(data)
    # The lat/lon box holds the ENU rectangle, and its ENU bounding box is hardly larger.
    r = got.rect_m
    assert r[0] <= enu[0] + 1e-6 and r[1] <= enu[1] + 1e-6 and r[2] >= enu[2] - 1e-6 and r[3] >= enu[3] - 1e-6
    np.testing.assert_allclose(r, enu, atol=1.0)
    # The same conversion as the wgs84 detections of a scan: its corners where a scan's land.
    lat0, lon0, lat1, lon1 = sw[0], sw[1], ne[0], ne[1]
    dets = [[lat0, lon0], [lat0, lon1], [lat1, lon0], [lat1, lon1]]
    sc = FeedValidator(frame=FRAME).accept(json.dumps({"type": "scan", "v": 1, "sensor": "s", "seq": 1, "t": 5.0,
                                                       "frame": "wgs84", "detections": dets}))
    np.testing.assert_allclose(r, np.concatenate([sc.detections.min(axis=0), sc.detections.max(axis=0)]), atol=1e-9)


def test_with_a_key_obstacles_need_their_mac():
    signed = feedwire.encode_obstacle(sensor="central-1", seq=3, t=3.0, rect=[0.0, 0.0, 50.0, 50.0], id="o1",
                                      key=KEY)
    assert signed.endswith(b'"}') and b'"mac":"' in signed
    feedwire.verify_datagram(signed, KEY)
    v = FeedValidator(frame=FRAME, key=KEY)
    unsigned = feedwire.encode_obstacle(sensor="central-1", seq=4, t=4.0, rect=[0.0, 0.0, 50.0, 50.0])
    other = feedwire.encode_obstacle(sensor="central-1", seq=5, t=5.0, rect=[0.0, 0.0, 50.0, 50.0],
                                     key=bytes(32))
    tampered = signed.replace(b"50.0]", b"90.0]", 1)
    assert v.accept_item(unsigned) is None and v.accept_item(other) is None and v.accept_item(tampered) is None
    assert v.accept_item(signed) is not None
    assert v.accept_item(signed) is None                      # a replay: the seq rule
    assert dict(v.rejected) == {"unauthenticated": 1, "bad-mac": 2, "seq-order": 1}
    # Without a key the member is ignored: a signed recording replays anywhere.
    assert FeedValidator(frame=FRAME).accept_item(signed).name == "o1"


def test_the_adapter_hands_scans_and_obstacles_out_in_arrival_order():
    ad = JsonFeedAdapter(FeedValidator(frame=FRAME, key=KEY))
    lines = [scan_bytes(0, 0.0, key=KEY),
             feedwire.encode_obstacle(sensor="central-1", seq=1, t=0.5, rect=[0.0, 0.0, 50.0, 50.0], id="a", key=KEY),
             scan_bytes(2, 1.0, key=KEY),
             scan_bytes(2, 1.0, key=KEY),                                            # refused: duplicate
             feedwire.encode_obstacle(sensor="central-1", seq=3, t=1.0, rect=[10.0, 0.0, 60.0, 50.0], id="b",
                                      key=KEY),
             feedwire.encode_obstacle(sensor="central-1", seq=4, t=1.0, rect=[10.0, 0.0, 60.0, 50.0], id="c"),
             scan_bytes(5, 2.0, key=KEY) + b"\n"]                                    # a recorded line
    got = [item for line in lines for item in ad.accept(line)]
    assert [type(g).__name__ for g in got] == ["FeedScan", "FeedObstacle", "FeedScan", "FeedObstacle", "FeedScan"]
    assert [g.scan.seq for g in got if isinstance(g, FeedScan)] == [0, 2, 5]
    obs = [g for g in got if isinstance(g, FeedObstacle)]
    assert [o.obstacle.name for o in obs] == ["a", "b"] and obs[1].obstacle.rect_m.tolist() == [10.0, 0.0, 60.0, 50.0]
    assert obs[0].record == lines[1] and got[-1].record == lines[-1].rstrip(b"\n")    # record = the datagram line
    assert ad.accepted == 3 and ad.obstacles == 2
    assert dict(ad.rejected) == {"seq-order": 1, "unauthenticated": 1}
    st = ad.status()
    assert st["scans_accepted"] == 3 and st["obstacles_accepted"] == 2 and st["scans_rejected"] == dict(ad.rejected)
    # A recorded line read back is the same obstacle.
    again = JsonFeedAdapter(FeedValidator(frame=FRAME)).accept(obs[1].record)
    assert isinstance(again[0], FeedObstacle) and again[0].obstacle.rect_m.tolist() == [10.0, 0.0, 60.0, 50.0]


def test_track_skips_obstacle_lines_of_a_recording(tmp_path, capsys):
    from pathlib import Path

    from lab.track import track_recording

    scenario = Path(__file__).parents[2] / "scenarios" / "paper-horizontal.toml"
    lines = [scan_bytes(0, 0.0), feedwire.encode_obstacle(sensor="central-1", seq=1, t=0.5,
                                                          rect=[0.0, 0.0, 50.0, 50.0], id="o1"),
             scan_bytes(2, 1.0), scan_bytes(3, 2.0)]
    out = tmp_path / "tracks.jsonl"
    assert track_recording(scenario, b"\n".join(lines) + b"\n", feed_name="feed.jsonl", out=out) == 0
    assert [json.loads(x)["t"] for x in out.read_text().splitlines()] == [0.0, 1.0, 2.0]
    assert "3 scans tracked" in capsys.readouterr().err
