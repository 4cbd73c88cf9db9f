"""AsterixFeedAdapter: plots grouped into scans (north markers, sector wrap, time windows),
time of day to feed time, radar geometry, and the recorded polar-scan lines replayed."""

import json
from pathlib import Path

import numpy as np
import pytest

from gcs.feeds import (
    AsterixFeedAdapter,
    AsterixOptions,
    FeedValidator,
    JsonFeedAdapter,
    decode_polar_record,
)
from planner.geodesy import LocalFrame
from planner.radar import RadarConfig, RadarGeometry
from vehicle_sim.asterix import AsterixEncoder, Cat034, Cat048

FRAME = LocalFrame(33.2140, -87.5440, 0.0)
_lat, _lon, _ = FRAME.enu_to_geodetic(-6000.0, -8000.0, 0.0)
RADAR = RadarConfig(float(_lat), float(_lon), 35.0, rotation_period_s=1.0, sigma_range_m=10.0,
                    sigma_azimuth_deg=0.15, sac=3, sic=9, sectors=4)
ENC = AsterixEncoder(RADAR)
GEO = RadarGeometry(RADAR, FRAME)


def plot(tod, rho, theta, radar_enc=ENC):
    rec = radar_enc.plot_record(int(round(tod * 128)), rho, theta)
    return Cat048.create([rec]).unparse().to_bytes()


def north(tod, radar_enc=ENC):
    return Cat034.create([radar_enc.service_record(int(round(tod * 128)), sector=None)]).unparse().to_bytes()


def sector(tod, s):
    return Cat034.create([ENC.service_record(int(round(tod * 128)), sector=s)]).unparse().to_bytes()


def feed(adapter, grams):
    out = []
    for g in grams:
        out += adapter.accept(g)
    return out


def test_rotations_between_north_markers_are_scans():
    ad = AsterixFeedAdapter(RADAR, FRAME)
    xyz = np.array([[1500.0, 1000.0, 0.0], [200.0, 300.0, 0.0]])
    rho, th = GEO.to_plots(xyz)
    out = feed(ad, [plot(100.0, rho[0], th[0]), sector(100.0, 1), plot(100.25, rho[1], th[1]), north(100.5)])
    assert len(out) == 1
    s = out[0].scan
    assert (s.seq, s.t) == (0, pytest.approx(0.125))          # mean plot time, on the first message's clock
    np.testing.assert_allclose(s.detections, xyz[:, :2], atol=1852 / 512 + 1e-3)   # RHO quantisation
    np.testing.assert_allclose(s.polar.cartesian(), s.detections)
    np.testing.assert_allclose(s.polar.sensor_xy, GEO.xy)
    assert s.polar.sigma_range_m == 10.0 and s.polar.sigma_azimuth_rad == pytest.approx(np.radians(0.15))
    # A rotation with no plot is an empty scan at its marker's time.
    out = feed(ad, [sector(101.0, 1), north(101.5)])
    assert len(out) == 1 and out[0].scan.seq == 1 and out[0].scan.t == pytest.approx(1.5)
    assert len(out[0].scan.detections) == 0
    assert ad.status()["asterix"]["north_markers"] == 2 and ad.accepted == 2


def test_a_lost_north_marker_is_noticed_at_the_sector_wrap():
    ad = AsterixFeedAdapter(RADAR, FRAME, options=AsterixOptions(grouping="north-marker"))
    rho, th = GEO.to_plots(np.array([[1500.0, 1000.0, 0.0]]))
    out = feed(ad, [north(10.0), plot(10.2, rho[0], th[0]), sector(10.25, 1), sector(10.5, 2), sector(10.75, 3),
                    # the north marker of 11.0 is lost
                    plot(11.1, rho[0], th[0]), sector(11.25, 1)])
    assert [len(o.scan.detections) for o in out] == [0, 1]
    assert ad.implied_north == 1
    out = feed(ad, [north(12.0)])
    assert len(out) == 1 and len(out[0].scan.detections) == 1


def test_time_windows_when_the_radar_sends_no_cat034():
    ad = AsterixFeedAdapter(RADAR, FRAME, options=AsterixOptions(grouping="window", window_s=1.0))
    rho, th = GEO.to_plots(np.array([[1500.0, 1000.0, 0.0]]))
    r, a = rho[0], th[0]
    assert feed(ad, [plot(50.0, r, a), plot(50.2, r, a)]) == []
    out = feed(ad, [plot(51.1, r, a)])
    # Times of day are in 1/128 s.
    assert [(o.scan.t, len(o.scan.detections)) for o in out] == [(pytest.approx(0.1, abs=1 / 128), 2)]
    out = feed(ad, [plot(52.9, r, a)])   # window 2 had plots; window 3 none: no empty scan is made up
    assert [o.scan.t for o in out] == [pytest.approx(1.1, abs=1 / 128)]
    assert feed(ad, [plot(51.6, r, a)]) == [] and ad.rejected["late-plot"] == 1
    out = ad.flush()
    assert [o.scan.t for o in out] == [pytest.approx(2.9, abs=1 / 128)] and ad.flush() == []
    # North markers do not regroup a window adapter.
    assert feed(ad, [north(53.0)]) == []


def test_auto_switches_from_windows_to_north_markers():
    ad = AsterixFeedAdapter(RADAR, FRAME)
    rho, th = GEO.to_plots(np.array([[1500.0, 1000.0, 0.0]]))
    out = feed(ad, [plot(0.0, rho[0], th[0]), plot(1.0, rho[0], th[0])])
    assert len(out) == 1 and ad.status()["asterix"]["grouping"] == "window"
    out = feed(ad, [plot(1.2, rho[0], th[0]), north(1.5)])
    assert [len(o.scan.detections) for o in out] == [2]
    assert ad.status()["asterix"]["grouping"] == "north-marker"


def test_other_radars_are_ignored_and_counted():
    other = AsterixEncoder(RadarConfig(33.0, -87.0, sac=3, sic=10))
    ad = AsterixFeedAdapter(RADAR, FRAME)
    rho, th = GEO.to_plots(np.array([[1500.0, 1000.0, 0.0]]))
    out = feed(ad, [plot(5.0, rho[0], th[0], other), north(5.5, other), plot(5.1, rho[0], th[0]), north(5.5)])
    assert len(out) == 1 and len(out[0].scan.detections) == 1
    assert ad.ignored["other-source"] == 2 and not ad.rejected


def test_time_of_day_crosses_midnight_and_takes_a_configured_origin():
    ad = AsterixFeedAdapter(RADAR, FRAME)
    out = feed(ad, [north(86399.0), north(86399.5), north(0.0), north(0.5)])
    assert [o.scan.t for o in out] == pytest.approx([0.0, 0.5, 1.0, 1.5])
    ad = AsterixFeedAdapter(RADAR, FRAME, options=AsterixOptions(time_origin_tod=86000.0))
    assert [o.scan.t for o in feed(ad, [north(86010.0)])] == pytest.approx([10.0])
    # An older marker than the last scan is refused.
    assert feed(ad, [north(86005.0)]) == [] and ad.rejected["time-order"] == 1


def test_mode_c_altitude_is_used_for_the_ground_range():
    ad = AsterixFeedAdapter(RADAR, FRAME)
    xyz = np.array([[1500.0, 1000.0, 3048.0]])     # FL 100 over a datum at the origin's altitude
    rho, th = GEO.to_plots(xyz)
    rec = ENC.plot_record(0, rho[0], th[0])
    rec = rec.set_item("090", (0, 0, ("FL", (100.0, "FL"))))
    out = feed(ad, [Cat048.create([rec]).unparse().to_bytes(), north(0.0)])
    np.testing.assert_allclose(out[0].scan.detections, xyz[:, :2], atol=5.0)
    # Taken at the radar's target_alt_m (0) instead, the same plot is 400 m further out.
    assert np.hypot(*(GEO.to_mission(rho, th, 0.0)[0] - xyz[0, :2])) > 300.0


def test_too_many_plots():
    ad = AsterixFeedAdapter(RADAR, FRAME, options=AsterixOptions(max_plots=2))
    rho, th = GEO.to_plots(np.array([[1500.0, 1000.0, 0.0]]))
    out = feed(ad, [plot(0.0, rho[0], th[0])] * 3 + [north(0.5)])
    assert len(out[0].scan.detections) == 2 and ad.rejected["too-many-plots"] == 1


def test_options_are_validated():
    with pytest.raises(ValueError, match="grouping"):
        AsterixOptions(grouping="sector")
    with pytest.raises(ValueError, match="edition"):
        AsterixOptions(cat048_edition="1.99")
    with pytest.raises(ValueError, match="window_s"):
        AsterixOptions(window_s=0.0)


def test_recorded_polar_scans_replay_bit_for_bit():
    ad = AsterixFeedAdapter(RADAR, FRAME)
    rng = np.random.default_rng(0)
    xyz = np.column_stack([rng.uniform(0, 3000, 20), rng.uniform(0, 2000, 20), np.zeros(20)])
    rho, th = GEO.to_plots(xyz)
    live = feed(ad, [plot(7.0, r, a) for r, a in zip(rho, th)] + [north(7.0)] + [north(8.0)])
    replay = JsonFeedAdapter(FeedValidator(frame=FRAME))
    back = [s for line in live for s in replay.accept(line.record)]
    assert len(back) == 2 and replay.accepted == 2 and not replay.rejected
    for a, b in zip(live, back):
        assert (a.scan.t, a.scan.seq) == (b.scan.t, b.scan.seq)
        np.testing.assert_array_equal(a.scan.detections, b.scan.detections)
        np.testing.assert_array_equal(a.scan.polar.measurements, b.scan.polar.measurements)
        assert b.record == a.record
    obj = json.loads(live[0].record)
    assert obj["type"] == "polar-scan" and obj["sensor"] == "asterix:3/9" and obj["tod"] == pytest.approx(7.0)
    # Replayed twice: the order rule refuses the duplicates.
    assert replay.accept(live[0].record) == [] and replay.rejected == {"seq-order": 1}
    assert "seq" in replay.last_error


def test_polar_records_are_validated():
    good = {"type": "polar-scan", "v": 1, "sensor": "r", "seq": 0, "t": 0.0, "radar_xy": [0.0, 0.0],
            "sigma_range_m": 10.0, "sigma_azimuth_rad": 0.002, "plots": [[100.0, 0.5]]}
    sensor, scan = decode_polar_record(json.dumps(good))
    assert sensor == "r" and scan.detections.shape == (1, 2)
    cases = {"version": {"v": 2}, "field-radar_xy": {"radar_xy": [0.0]}, "field-sigma": {"sigma_range_m": 0},
             "plot": {"plots": [[-1.0, 0.0]]}, "field-plots": {"plots": {}}, "field-t": {"t": float("nan")}}
    ad = JsonFeedAdapter(FeedValidator(frame=FRAME))
    for reason, change in cases.items():
        assert ad.accept(json.dumps({**good, **change}, allow_nan=True)) == []
        assert ad.rejected[reason] == 1, reason
    assert ad.accept(b'{"type": "polar-scan", "v": 1,') == [] and ad.rejected["json"] == 1
    # Feed v1 still goes through the v1 validator, reasons and all.
    assert ad.accept(b'{"type": "scan", "v": 3}') == [] and ad.rejected["version"] == 2
    v1 = {"type": "scan", "v": 1, "sensor": "c", "seq": 0, "t": 0.0, "frame": "enu", "detections": [[1.0, 2.0]]}
    out = ad.accept(json.dumps(v1).encode())
    assert len(out) == 1 and out[0].record == json.dumps(v1).encode() and out[0].scan.polar is None


def test_a_resumed_adapter_continues_the_recorded_numbering_and_clock():
    ad = AsterixFeedAdapter(RADAR, FRAME)
    live = feed(ad, [north(86390.0), north(86399.0), north(5.0)])
    assert [o.scan.t for o in live] == pytest.approx([0.0, 9.0, 15.0])
    again = AsterixFeedAdapter(RADAR, FRAME)
    again.continue_after(live[-1].record)
    out = feed(again, [north(7.5)])
    assert [(o.scan.seq, o.scan.t) for o in out] == [(3, pytest.approx(17.5))]
    with pytest.raises(ValueError, match="polar-scan record of asterix:3/9"):
        again.continue_after(b'{"type": "scan"}')


def test_make_adapter_and_recordings_of_either_kind(tmp_path):
    from gcs.feeds import make_adapter, recorded_chunks
    from gcs.scenario import parse_scenario
    from planner.schema import load_toml

    doc = load_toml(Path(__file__).parents[2] / "scenarios" / "radar-horizontal.toml")
    sc = parse_scenario(doc)
    assert isinstance(make_adapter(sc, feed_format="asterix"), AsterixFeedAdapter)
    assert isinstance(make_adapter(sc), JsonFeedAdapter)
    plain = parse_scenario(load_toml(Path(__file__).parents[2] / "scenarios" / "paper-horizontal.toml"))
    with pytest.raises(ValueError, match='no \\[sensor\\] kind = "radar"'):
        make_adapter(plain, feed_format="asterix")
    with pytest.raises(ValueError, match="feed format"):
        make_adapter(sc, feed_format="xml")
    raw = north(1.0) + plot(1.2, 9000.0, 30.0) + north(2.0)
    kind, chunks = recorded_chunks(raw + b"\x30\x00")
    assert kind == "asterix" and chunks == [north(1.0), plot(1.2, 9000.0, 30.0), north(2.0), b"\x30\x00"]
    kind, chunks = recorded_chunks(b'\n{"a": 1}\n\n{"b": 2}\n')
    assert kind == "json" and chunks == [b'{"a": 1}', b'{"b": 2}']


def test_a_keyed_json_feed_refuses_unsigned_polar_scans():
    from feedwire import sign_datagram

    ad = AsterixFeedAdapter(RADAR, FRAME)
    line = feed(ad, [north(3.0)])[0].record
    key = bytes(range(32))
    keyed = JsonFeedAdapter(FeedValidator(frame=FRAME, key=key))
    assert keyed.accept(line) == [] and keyed.rejected == {"unauthenticated": 1}
    tampered = sign_datagram(line, key).replace(b'"seq":0', b'"seq":7')
    assert keyed.accept(tampered) == [] and keyed.rejected["bad-mac"] == 1
    assert len(keyed.accept(sign_datagram(line, key))) == 1
