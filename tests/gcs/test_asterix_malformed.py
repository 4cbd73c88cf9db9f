"""Malformed ASTERIX is refused and counted by reason, never raised: bad lengths, unknown
categories, truncated FSPECs and items, missing mandatory items; random and mutated
datagrams (hypothesis) never crash the decoder or the adapter."""

import numpy as np
from hypothesis import given, settings
from hypothesis import strategies as st

from gcs.feeds import AsterixFeedAdapter
from gcs.feeds.asterix_codec import decode_datagram
from planner.geodesy import LocalFrame
from planner.radar import RadarConfig

# One good primary plot (see test_asterix_wire.py for the layout) and a north marker.
PLOT = bytes([0x30, 0x00, 0x0E, 0xF0, 0x07, 0x15, 0x54, 0x60, 0xC0, 0x20, 0x0A, 0x80, 0x20, 0x00])
NORTH = bytes([0x22, 0x00, 0x0C, 0xE8, 0x07, 0x15, 0x01, 0x54, 0x60, 0xC0, 0x02, 0x00])

FRAME = LocalFrame(33.2140, -87.5440, 0.0)
RADAR = RadarConfig(33.20, -87.56, 20.0, sac=7, sic=21)


def _reasons(data):
    dec = decode_datagram(data)
    return dict(dec.rejected), len(dec.messages)


def test_bad_lengths():
    assert _reasons(b"") == ({"empty": 1}, 0)
    assert _reasons(b"\x30\x00") == ({"datablock-header": 1}, 0)
    # LEN under the minimum, LEN past the end of the datagram, LEN one short.
    assert _reasons(bytes([0x30, 0x00, 0x02]) + PLOT) == ({"datablock-length": 1}, 0)
    assert _reasons(PLOT[:2] + bytes([0x0F]) + PLOT[3:]) == ({"datablock-length": 1}, 0)
    short = PLOT[:2] + bytes([0x0D]) + PLOT[3:]
    rej, n = _reasons(short)
    assert rej == {"cat048-record": 1, "datablock-header": 1} and n == 0
    # A good datablock before a bad one is kept.
    assert _reasons(PLOT + bytes([0x30, 0xFF, 0xFF])) == ({"datablock-length": 1}, 1)
    assert _reasons(bytes(65537)) == ({"oversize": 1}, 0)


def test_unknown_categories_are_skipped_and_the_rest_decoded():
    cat062 = bytes([62, 0x00, 0x06, 0x80, 0x07, 0x15])
    cat001 = bytes([1, 0x00, 0x04, 0x00])
    rej, n = _reasons(cat062 + PLOT + cat001 + NORTH)
    assert rej == {"category": 2} and n == 2


def test_truncated_and_oversized_fspec():
    # FX set in the last octet of the datablock: the FSPEC never ends.
    assert _reasons(bytes([0x30, 0x00, 0x05, 0xF1, 0x81])) == ({"cat048-fspec": 1}, 0)
    # CAT048 allows four FSPEC octets, CAT034 two.
    assert _reasons(bytes([0x30, 0x00, 0x09, 0x01, 0x01, 0x01, 0x01, 0x00, 0x00])) == ({"cat048-fspec": 1}, 0)
    assert _reasons(bytes([0x22, 0x00, 0x07, 0x01, 0x01, 0x00, 0x00])) == ({"cat034-fspec": 1}, 0)


def test_truncated_items_and_undefined_items():
    # FSPEC announces I040 but the datablock ends in it.
    assert _reasons(bytes([0x30, 0x00, 0x0C]) + PLOT[3:12]) == ({"cat048-record": 1}, 0)
    # CAT034 FRN 15 does not exist (the UAP ends at 14).
    assert _reasons(bytes([0x22, 0x00, 0x06, 0x81, 0x02, 0x00]))[0] == {"cat034-record": 1}


def test_records_without_mandatory_items():
    no_pos = bytes([0x30, 0x00, 0x09, 0xC0, 0x07, 0x15, 0x54, 0x60, 0xC0])          # I010 I140
    no_time = bytes([0x30, 0x00, 0x0A, 0x90, 0x07, 0x15, 0x0A, 0x80, 0x20, 0x00])   # I010 I040
    no_src = bytes([0x30, 0x00, 0x0B, 0x50, 0x54, 0x60, 0xC0, 0x0A, 0x80, 0x20, 0x00])
    assert _reasons(no_pos) == ({"cat048-no-position": 1}, 0)
    assert _reasons(no_time) == ({"cat048-no-time": 1}, 0)
    assert _reasons(no_src) == ({"cat048-no-source": 1}, 0)
    no_type = bytes([0x22, 0x00, 0x09, 0xA0, 0x07, 0x15, 0x54, 0x60, 0xC0])         # I010 I030
    assert _reasons(no_type) == ({"cat034-no-type": 1}, 0)
    jamming = bytes([0x22, 0x00, 0x0A, 0xE0, 0x07, 0x15, 0x04, 0x54, 0x60, 0xC0])   # type 4
    dec = decode_datagram(jamming)
    assert not dec.rejected and dec.ignored == {"cat034-type-4": 1} and not dec.messages


def test_adapter_counts_refusals_and_keeps_going():
    ad = AsterixFeedAdapter(RADAR, FRAME)
    bad = [b"", b"\x30", bytes([0x30, 0x00, 0x05, 0xF1, 0x81]), bytes([62, 0, 4, 0]), b"{\"type\": \"scan\"}"]
    for b in bad:
        assert ad.accept(b) == []
    assert sum(ad.rejected.values()) == 5 and ad.last_error
    out = ad.accept(PLOT) + ad.accept(NORTH)
    assert len(out) == 1 and len(out[0].scan.detections) == 1
    assert ad.status()["asterix"]["datagrams"] == 7


_GOOD = PLOT + NORTH + bytes([0x22, 0x00, 0x0B, 0xF0, 0x07, 0x15, 0x02, 0x54, 0x60, 0xC0, 0x40])


@settings(max_examples=300, deadline=None)
@given(st.binary(max_size=300))
def test_random_bytes_never_raise(data):
    dec = decode_datagram(data)
    assert all(isinstance(v, int) and v > 0 for v in dec.rejected.values())


@settings(max_examples=300, deadline=None)
@given(cut=st.integers(0, len(_GOOD)), flips=st.lists(st.tuples(st.integers(0, len(_GOOD) - 1), st.integers(0, 7)),
                                                          max_size=4))
def test_mutated_datagrams_never_raise_the_adapter(cut, flips):
    data = bytearray(_GOOD[:cut])
    for pos, bit in flips:
        if pos < len(data):
            data[pos] ^= 1 << bit
    ad = AsterixFeedAdapter(RADAR, FRAME)
    for scan in ad.accept(bytes(data)) + ad.flush():
        assert np.all(np.isfinite(scan.scan.detections))
