"""ASTERIX on the wire, octet by octet: datablocks built by hand from the specifications'
layout (EUROCONTROL ASTERIX Part 1: CAT, LEN, records of FSPEC + items in UAP order;
CAT048 and CAT034 item layouts), decoded by the ground station, and produced by the
simulator's encoder."""

import numpy as np
import pytest

from gcs.feeds.asterix_codec import (
    SUPPORTED_EDITIONS,
    Plot,
    ServiceMessage,
    decode_datagram,
    edition_class,
)
from planner.radar import RadarConfig
from vehicle_sim.asterix import AsterixEncoder, Cat034, Cat048
from vehicle_sim.sensor import Scan

# CAT048, one primary plot: SAC 7, SIC 21, 12:00:01.5 UTC, RHO 10.5 NM, THETA 45 deg.
PLOT_PSR = bytes([
    0x30, 0x00, 0x0E,        # CAT 048, LEN 14 (the whole datablock)
    0xF0,                    # FSPEC 1111 000|0: I010 I140 I020 I040 (FRN 1-4), FX = 0
    0x07, 0x15,              # I010 SAC 7, SIC 21
    0x54, 0x60, 0xC0,        # I140 time of day, 1/128 s: 43201.5 * 128 = 5529792
    0x20,                    # I020 TYP 001 (single PSR detection), SIM 0, RDP 0, SPI 0, RAB 0, FX 0
    0x0A, 0x80,              # I040 RHO, 1/256 NM: 10.5 * 256 = 2688
    0x20, 0x00,              # I040 THETA, 360/2^16 deg: 45 deg = 8192
])

# CAT048, two records in one datablock; the second needs a second FSPEC octet.
TWO_PLOTS = bytes([
    0x30, 0x00, 0x2B,        # CAT 048, LEN 43 = 3 + 11 + 17 + 12
    # record 1: primary plot, RHO 0.5 NM, THETA 359.994507 deg (65535)
    0xF0,
    0x07, 0x15,
    0x54, 0x60, 0xC1,        # 43201.5078125 s
    0x20,
    0x00, 0x80,              # RHO 128/256 NM
    0xFF, 0xFF,              # THETA 65535 * 360 / 65536
    # record 2: SSR + PSR plot with Mode C and an aircraft address (FRN 8)
    0xF5, 0x80,              # FSPEC 1111 010|1: FRN 1-4 and 6 (I090), FX; 1000 000|0: FRN 8 (I220)
    0x07, 0x15,
    0x54, 0x60, 0xC1,
    0x60,                    # I020 TYP 011 (SSR + PSR detection)
    0x64, 0x00,              # RHO 100 NM
    0xC0, 0x00,              # THETA 270 deg
    0x00, 0x8C,              # I090 V 0, G 0, FL 140 / 4 = 35
    0xAB, 0xCD, 0xEF,        # I220 aircraft address
    # record 3: a test target (I020 TST), ignored
    0xF0,
    0x07, 0x15,
    0x54, 0x60, 0xC1,
    0x21, 0x80,              # I020 TYP 001, FX; TST 1, FX 0
    0x01, 0x00,
    0x40, 0x00,
])

# CAT034 north marker: 12:00:01.5, antenna rotation period 4 s.
NORTH = bytes([
    0x22, 0x00, 0x0C,        # CAT 034, LEN 12
    0xE8,                    # FSPEC 1110 100|0: I010 I000 I030 . I041 (FRN 1, 2, 3, 5)
    0x07, 0x15,              # I010
    0x01,                    # I000 message type 1: north marker
    0x54, 0x60, 0xC0,        # I030 time of day, 1/128 s
    0x02, 0x00,              # I041 antenna rotation period, 1/128 s: 4 * 128 = 512
])

# CAT034 sector crossing at 90 deg.
SECTOR = bytes([
    0x22, 0x00, 0x0B,        # CAT 034, LEN 11
    0xF0,                    # FSPEC 1111 000|0: I010 I000 I030 I020
    0x07, 0x15,
    0x02,                    # I000 message type 2: sector crossing
    0x54, 0x60, 0xC0,
    0x40,                    # I020 sector number, 360/2^8 deg: 64 = 90 deg
])


def test_hand_built_primary_plot_decodes_to_its_values():
    dec = decode_datagram(PLOT_PSR)
    assert not dec.rejected and not dec.ignored
    assert dec.messages == [Plot(sac=7, sic=21, tod=43201.5, rho_m=10.5 * 1852.0, theta_deg=45.0,
                                 flight_level=None, typ=1)]


def test_hand_built_datablock_of_three_records():
    dec = decode_datagram(TWO_PLOTS)
    assert not dec.rejected
    assert dec.ignored == {"cat048-test-target": 1}
    a, b = dec.messages
    assert a.tod == pytest.approx(43201.5 + 1 / 128) and a.rho_m == pytest.approx(0.5 * 1852.0)
    assert a.theta_deg == pytest.approx(65535 * 360 / 65536)
    assert b.typ == 3 and b.rho_m == pytest.approx(100 * 1852.0) and b.theta_deg == pytest.approx(270.0)
    assert b.flight_level == pytest.approx(35.0)


def test_hand_built_service_messages_and_a_datagram_of_several_datablocks():
    dec = decode_datagram(NORTH + SECTOR + PLOT_PSR)
    assert not dec.rejected
    assert dec.messages[:2] == [ServiceMessage(7, 21, 43201.5, "north", None, 4.0),
                                ServiceMessage(7, 21, 43201.5, "sector", 90.0, None)]
    assert isinstance(dec.messages[2], Plot)


@pytest.mark.parametrize("cat", sorted(SUPPORTED_EDITIONS))
def test_every_supported_edition_reads_the_same_datablocks(cat):
    ref = decode_datagram(NORTH + SECTOR + PLOT_PSR + TWO_PLOTS).messages
    for ed in SUPPORTED_EDITIONS[cat]:
        dec = decode_datagram(NORTH + SECTOR + PLOT_PSR + TWO_PLOTS, editions={cat: ed})
        assert dec.messages == ref and not dec.rejected, ed


def test_unsupported_editions_are_refused_by_name():
    with pytest.raises(ValueError, match="CAT048 edition '1.15' is not supported"):
        edition_class(48, "1.15")
    with pytest.raises(ValueError, match="category 062"):
        edition_class(62, "1.19")


def _radar(**kw):
    return RadarConfig(33.0, -87.0, 30.0, sac=7, sic=21, **kw)


def test_encoder_plot_record_is_the_hand_built_datablock_but_for_the_sim_bit():
    enc = AsterixEncoder(_radar(), tod_start_s=43200.0)
    rec = enc.plot_record(enc.tod_raw(1.5), 10.5 * 1852.0, 45.0)
    got = Cat048.create([rec]).unparse().to_bytes()
    # The simulator flags its plots as simulated (I020 SIM, 0x10).
    assert got == PLOT_PSR[:9] + bytes([0x30]) + PLOT_PSR[10:]


def test_encoder_service_records_are_the_hand_built_datablocks():
    enc = AsterixEncoder(_radar(rotation_period_s=4.0, sectors=4), tod_start_s=43200.0)
    tod = enc.tod_raw(1.5)
    assert Cat034.create([enc.service_record(tod, sector=None)]).unparse().to_bytes() == NORTH
    assert Cat034.create([enc.service_record(tod, sector=1)]).unparse().to_bytes() == SECTOR


def test_encoder_wraps_theta_and_time_of_day():
    enc = AsterixEncoder(_radar(), tod_start_s=86399.0)
    assert enc.tod_raw(1.0) == 0                 # midnight: 86400 s is 00:00:00
    rec = Cat048.create([enc.plot_record(enc.tod_raw(0.0), 1852.0, 359.9999)]).unparse().to_bytes()
    assert rec[-2:] == b"\x00\x00"              # THETA 65536 is 0
    with pytest.raises(ValueError, match="256 NM"):
        enc.plot_record(0, 257 * 1852.0, 0.0)


def test_encoded_rotation_is_sectors_then_the_north_marker():
    radar = _radar(rotation_period_s=4.0, sectors=4)
    enc = AsterixEncoder(radar, tod_start_s=43200.0)
    plots = np.array([[5000.0, 300.0], [7000.0, 10.0], [9000.0, 100.0], [6000.0, 5.0]])
    scan = Scan(seq=0, t=1.5, detections=np.zeros((4, 2)), source=np.zeros(4, dtype=int), plots=plots)
    grams = enc.encode_scan(scan)
    dec = decode_datagram(b"".join(grams))
    kinds = [(m.kind, m.azimuth_deg) if isinstance(m, ServiceMessage) else ("plot", round(m.theta_deg, 1))
             for m in dec.messages]
    assert kinds == [("plot", 5.0), ("plot", 10.0), ("sector", 90.0), ("plot", 100.0), ("sector", 180.0),
                     ("sector", 270.0), ("plot", 300.0), ("north", None)]
    assert all(m.tod == 43201.5 for m in dec.messages)
    rho = [m.rho_m for m in dec.messages if isinstance(m, Plot)]
    np.testing.assert_allclose(rho, [6000.0, 7000.0, 9000.0, 5000.0], atol=1852.0 / 512)
