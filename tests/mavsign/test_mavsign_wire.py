"""The signature on the wire: what ``mavsign`` makes pymavlink send, and what it accepts,
against frames built by hand with ``hashlib`` (``mavsign_ref``) and against pymavlink's
own signing in both directions."""

from __future__ import annotations

import pytest
from pymavlink.dialects.v10 import common as mav1
from pymavlink.dialects.v20 import common as mav2

from mavsign import LinkSigner, SigningState

import mavsign_ref as ref
from mavsign_ref import KEY, OTHER_KEY, T0, ticks


def _mavsign_encoder(*, sysid=255, compid=190, link_id=0, clock):
    """A pymavlink encoder made to sign by ``mavsign`` (as the hub and the simulator do)."""
    mav = mav2.MAVLink(None, srcSystem=sysid, srcComponent=compid)
    signer = LinkSigner(KEY, SigningState(None), channel="tx", link_id=link_id, clock=clock)
    signer.attach(mav)
    return mav, signer


def _pack(mav, signer, msg) -> bytes:
    signer.stamp(mav)
    buf = bytes(msg.pack(mav))
    mav.seq = (mav.seq + 1) % 256
    return buf


def _heartbeat(mod=mav2):
    # the fields of ref.heartbeat_payload()'s defaults
    return mod.MAVLink_heartbeat_message(1, 3, 0, 10, 4, 3)


def _pymavlink_signer(*, sysid=1, compid=1, link_id=0, timestamp, key=KEY):
    """pymavlink's own signing: key, sign_outgoing, link id, and a start timestamp that
    pymavlink increments by one per packet."""
    mav = mav2.MAVLink(None, srcSystem=sysid, srcComponent=compid)
    mav.signing.secret_key = key
    mav.signing.sign_outgoing = True
    mav.signing.link_id = link_id
    mav.signing.timestamp = timestamp
    return mav


def _pymavlink_checker(key=KEY):
    """pymavlink's decoder with a key: it checks signatures (and raises on a bad one)."""
    p = mav2.MAVLink(None)
    p.signing.secret_key = key
    return p


def test_reference_frames_are_byte_for_byte_what_pymavlink_sends():
    # The hand-built reference is itself checked against a second implementation first, so
    # the comparisons below cannot pass because of a shared mistake in the reference.
    mav = mav2.MAVLink(None, srcSystem=42, srcComponent=7)
    mav.seq = 200
    assert bytes(_heartbeat().pack(mav)) == ref.unsigned_frame(ref.HEARTBEAT_ID, ref.heartbeat_payload(),
                                                               ref.HEARTBEAT_EXTRA, seq=200, sysid=42, compid=7)
    text = b"mavsign reference"
    assert bytes(mav2.MAVLink_statustext_message(5, text).pack(mav)) == \
        ref.unsigned_frame(ref.STATUSTEXT_ID, ref.statustext_payload(text, 5), ref.STATUSTEXT_EXTRA, seq=200,
                           sysid=42, compid=7)
    ts = ticks(T0) + 12345
    signed = _pymavlink_signer(sysid=42, compid=7, link_id=9, timestamp=ts)
    assert bytes(_heartbeat().pack(signed)) == ref.signed_heartbeat(link_id=9, timestamp=ts, sysid=42, compid=7)
    # the spec's epoch, to the tick
    assert ticks(1420070400.0) == 0 and ticks(1420070401.25) == 125_000


@pytest.mark.parametrize("link_id, sysid, compid, t", [(0, 255, 190, T0), (7, 1, 1, T0 + 0.25),
                                                        (255, 17, 200, T0 + 86_400.5)])
def test_mavsign_signs_exactly_as_the_sha256_reference(link_id, sysid, compid, t):
    clock = [t]
    mav, signer = _mavsign_encoder(sysid=sysid, compid=compid, link_id=link_id, clock=lambda: clock[0])
    frames = [_pack(mav, signer, _heartbeat()) for _ in range(3)]
    # Three packets inside one 10 us tick: the clock's tick, then one more each.
    for k, f in enumerate(frames):
        assert f == ref.signed_heartbeat(link_id=link_id, timestamp=ticks(t) + k, seq=k, sysid=sysid, compid=compid)
    # The wall clock steps back 10 s: timestamps never go back, they keep counting up.
    clock[0] = t - 10.0
    f = _pack(mav, signer, _heartbeat())
    assert f == ref.signed_heartbeat(link_id=link_id, timestamp=ticks(t) + 3, seq=3, sysid=sysid, compid=compid)
    # ... and follow the clock again once it is ahead.
    clock[0] = t + 5.0
    f = _pack(mav, signer, _heartbeat())
    assert f == ref.signed_heartbeat(link_id=link_id, timestamp=ticks(t + 5.0), seq=4, sysid=sysid, compid=compid)


def test_mavsign_check_accepts_reference_frames_and_refuses_every_alteration(receiver, decode):
    rx = receiver()
    ts = ticks(T0)
    good = ref.signed_heartbeat(timestamp=ts, sysid=3, compid=1)
    # Each of the 48 signature bits flipped: refused, and the stream does not move.
    for bit in range(48):
        bad = bytearray(good)
        bad[-6 + bit // 8] ^= 1 << (bit % 8)
        assert rx.check(decode(bytes(bad))) == "bad_signature", bit
    # A payload byte changed (the CRC made right again, the old signature block kept).
    body = ref.unsigned_frame(ref.HEARTBEAT_ID, ref.heartbeat_payload(custom_mode=11), ref.HEARTBEAT_EXTRA,
                              sysid=3, compid=1, incompat=ref.IFLAG_SIGNED)
    assert rx.check(decode(body + good[-13:])) == "bad_signature"
    # The link id or the timestamp changed under the signature.
    assert rx.check(decode(good[:-13] + bytes([1]) + good[-12:])) == "bad_signature"
    assert rx.check(decode(good[:-12] + (ts + 1).to_bytes(6, "little") + good[-6:])) == "bad_signature"
    # Signed with another key.
    assert rx.check(decode(ref.signed_heartbeat(key=OTHER_KEY, timestamp=ts + 2, sysid=3))) == "bad_signature"
    # Not signed at all: a MAVLink 2 frame without the flag, and a MAVLink 1 frame.
    plain = ref.unsigned_frame(ref.HEARTBEAT_ID, ref.heartbeat_payload(), ref.HEARTBEAT_EXTRA, sysid=3)
    assert rx.check(decode(plain)) == "unsigned"
    v1 = bytes(_heartbeat(mav1).pack(mav1.MAVLink(None, srcSystem=3, srcComponent=1)))
    assert v1[0] == 0xFE and rx.check(decode(v1)) == "unsigned"
    # (byte 2 of a MAVLink 1 frame is its sequence number: an odd one is not a signed flag)
    enc1 = mav1.MAVLink(None, srcSystem=3, srcComponent=1)
    enc1.seq = 1
    v1_long = bytes(mav1.MAVLink_command_long_message(255, 190, 176, 0, 1, 10, 0, 0, 0, 0, 0).pack(enc1))
    assert v1_long[2] & 1 and len(v1_long) > 25 and rx.check(decode(v1_long)) == "unsigned"
    # Nothing above moved the stream: the genuine frame is still new.
    assert rx.check(decode(good)) is None
    assert rx.counts == {"accepted": 1, "unsigned": 3, "bad_signature": 48 + 4, "replayed": 0}


def test_pymavlink_agrees_with_the_reference_on_good_and_bad_signatures():
    # The reference frames of the test above, through pymavlink's own keyed check: the same
    # verdicts from a third implementation (a fresh decoder each time, so its stream table
    # plays no part).
    ts = ticks(T0)
    good = ref.signed_heartbeat(timestamp=ts, sysid=3)
    (m,) = _pymavlink_checker().parse_buffer(good)
    assert m.get_type() == "HEARTBEAT" and m.get_signed() and m.custom_mode == 10
    flipped = bytearray(good)
    flipped[-1] ^= 0x80
    for bad in (bytes(flipped), ref.signed_heartbeat(key=OTHER_KEY, timestamp=ts, sysid=3)):
        with pytest.raises(mav2.MAVError, match="Invalid signature"):
            _pymavlink_checker().parse_buffer(bad)


def test_mavsign_verifies_what_pymavlink_signs(receiver, decode):
    ts = ticks(T0) - 5 * ref.TICKS_PER_S  # a vehicle whose clock is 5 s behind ours
    veh = _pymavlink_signer(sysid=1, compid=1, link_id=5, timestamp=ts)
    frames = [bytes(_heartbeat().pack(veh)),
              bytes(mav2.MAVLink_command_ack_message(176, 0).pack(veh)),
              bytes(mav2.MAVLink_statustext_message(4, b"low battery").pack(veh))]
    for k, f in enumerate(frames):
        assert ref.frame_link_id(f) == 5 and ref.frame_timestamp(f) == ts + k
        assert f[-6:] == ref.signature(KEY, f[:-6])
    rx = receiver()
    assert [rx.check(decode(f)) for f in frames] == [None, None, None]
    # Verbatim again (a replay), and an older one after a newer one: refused.
    assert rx.check(decode(frames[1])) == "replayed"
    assert rx.check(decode(frames[0])) == "replayed"
    # A receiver with another key refuses all of them.
    other = receiver(key=OTHER_KEY)
    assert [other.check(decode(f)) for f in frames] == ["bad_signature"] * 3


def test_pymavlink_accepts_what_mavsign_signs():
    clock = [T0]
    mav, signer = _mavsign_encoder(sysid=255, compid=190, link_id=3, clock=lambda: clock[0])
    msgs = [_heartbeat(), mav2.MAVLink_command_long_message(1, 1, 176, 0, 1, 10, 0, 0, 0, 0, 0),
            mav2.MAVLink_mission_count_message(1, 1, 12, 0), _heartbeat()]
    frames = []
    for msg in msgs:
        clock[0] += 0.25
        frames.append(_pack(mav, signer, msg))
    checker = _pymavlink_checker()
    got = [checker.parse_buffer(f)[0] for f in frames]
    assert [g.get_type() for g in got] == ["HEARTBEAT", "COMMAND_LONG", "MISSION_COUNT", "HEARTBEAT"]
    assert all(g.get_signed() and g.get_link_id() == 3 for g in got)
    assert checker.signing.goodsig_count == 4 and checker.signing.badsig_count == 0
    assert got[2].count == 12
    # pymavlink's own replay rule holds for them too: the first frame again is refused.
    with pytest.raises(mav2.MAVError, match="Invalid signature"):
        checker.parse_buffer(frames[0])
    # and under another key nothing passes
    with pytest.raises(mav2.MAVError, match="Invalid signature"):
        _pymavlink_checker(OTHER_KEY).parse_buffer(frames[1])
