"""Replay protection of ``mavsign.LinkSigner.check`` against expectations written by hand:
per-stream timestamps that must increase, the one-minute rule for new streams, forged
packets that must not move a stream, and a seeded mix whose verdicts are known by the
way it is built."""

from __future__ import annotations

import numpy as np
from pymavlink.dialects.v20 import common as mav2

import mavsign_ref as ref
from mavsign_ref import OTHER_KEY, T0, TICKS_PER_S, ticks


def test_one_stream_accepts_only_increasing_timestamps(receiver, decode):
    rx = receiver()
    base = ticks(T0)
    # (timestamp offset, expected verdict): equal or older than the last accepted is a replay
    script = [(0, None), (1, None), (1, "replayed"), (0, "replayed"), (500, None), (499, "replayed"),
              (500, "replayed"), (501, None), (10 * TICKS_PER_S, None), (502, "replayed")]
    got = [rx.check(decode(ref.signed_heartbeat(timestamp=base + dt, seq=k, sysid=9)))
           for k, (dt, _) in enumerate(script)]
    assert got == [v for _, v in script]
    assert rx.counts == {"accepted": 5, "unsigned": 0, "bad_signature": 0, "replayed": 5}


def test_a_stream_is_link_id_sysid_and_component(receiver, decode):
    rx = receiver()
    ts = ticks(T0)
    streams = [(0, 1, 1), (1, 1, 1), (0, 2, 1), (0, 1, 2)]
    # the same timestamp is new on each of the four streams ...
    assert [rx.check(decode(ref.signed_heartbeat(link_id=l, sysid=s, compid=c, timestamp=ts)))
            for l, s, c in streams] == [None] * 4
    # ... and a replay on each afterwards
    assert [rx.check(decode(ref.signed_heartbeat(link_id=l, sysid=s, compid=c, timestamp=ts, seq=1)))
            for l, s, c in streams] == ["replayed"] * 4


def test_new_streams_at_most_one_minute_behind_our_clock(receiver, decode):
    rx = receiver(t=T0)

    def new_stream(sysid: int, t: float):
        return rx.check(decode(ref.signed_heartbeat(sysid=sysid, timestamp=ticks(t))))

    assert new_stream(1, T0 - 59.75) is None
    assert new_stream(2, T0 - 60.25) == "replayed"
    assert new_stream(3, T0 - 3600.0) == "replayed"  # a packet captured an hour ago
    # A stream ahead of us is accepted, and our own time moves up to it (the spec: what we
    # send next is after the newest timestamp accepted) ...
    assert new_stream(4, T0 + 3600.0) is None
    assert new_stream(5, T0) == "replayed"  # now an hour behind
    assert new_stream(6, T0 + 3600.0 - 59.75) is None
    # ... so the next packet this signer signs is stamped after it.
    mav = mav2.MAVLink(None, srcSystem=255, srcComponent=190)
    rx.attach(mav)
    rx.stamp(mav)
    buf = bytes(mav2.MAVLink_heartbeat_message(6, 8, 0, 0, 4, 3).pack(mav))
    assert ref.frame_timestamp(buf) == ticks(T0 + 3600.0) + 1


def test_forged_packets_do_not_move_a_stream(receiver, decode):
    rx = receiver()
    ts = ticks(T0)
    assert rx.check(decode(ref.signed_heartbeat(sysid=1, timestamp=ts))) is None
    # Same stream, far-future timestamps, but not signed with our key: if they moved the
    # stream, every genuine packet after them would be a "replay" for a year.
    year = 365 * 86_400 * TICKS_PER_S
    forged = [ref.signed_heartbeat(key=OTHER_KEY, sysid=1, timestamp=ts + year),
              ref.signed_heartbeat(sysid=1, timestamp=ts + year)[:-6] + bytes(6)]
    assert [rx.check(decode(f)) for f in forged] == ["bad_signature", "bad_signature"]
    # and a forged *new* stream does not move our own clock either
    assert rx.check(decode(ref.signed_heartbeat(key=OTHER_KEY, sysid=77, timestamp=ts + year))) == "bad_signature"
    assert rx.check(decode(ref.signed_heartbeat(sysid=1, timestamp=ts + 1, seq=1))) is None
    assert rx.check(decode(ref.signed_heartbeat(sysid=78, timestamp=ts - 30 * TICKS_PER_S))) is None


def test_seeded_mix_every_verdict_as_built(receiver, decode):
    """3,000 packets from genuine streams, a forger on one of their streams, an unsigned
    sender, with verbatim replays and packets held back and delivered late. Each packet
    carries the verdict it must get, decided when it is built (no checker involved)."""
    rng = np.random.default_rng(20240611)
    base = ticks(T0)
    genuine = [(0, 255, 190), (1, 254, 190), (2, 1, 1)]
    last_sent = {s: base - 20 * TICKS_PER_S for s in genuine}  # timestamps each stream has used
    accepted_top = dict.fromkeys(genuine, -1)  # highest timestamp delivered fresh per stream
    seq = [0]
    out: list[tuple[bytes, str | None]] = []
    held: list[tuple[tuple, int, bytes]] = []

    def fresh(stream):
        link_id, sysid, compid = stream
        last_sent[stream] += int(rng.integers(1, 4))
        seq[0] += 1
        return last_sent[stream], ref.signed_heartbeat(link_id=link_id, sysid=sysid, compid=compid,
                                                       timestamp=last_sent[stream], seq=seq[0])

    def deliver(stream, ts, frame):
        # new on its stream only if above everything delivered on it before
        verdict = None if ts > accepted_top[stream] else "replayed"
        accepted_top[stream] = max(accepted_top[stream], ts)
        out.append((frame, verdict))

    for _ in range(3000):
        r = rng.random()
        if r < 0.12 and out:
            frame, verdict = out[int(rng.integers(len(out)))]
            # A verbatim replay: refused for what it is; a once-accepted packet is now a replay.
            out.append((frame, "replayed" if verdict is None else verdict))
        elif r < 0.20:
            seq[0] += 1
            out.append((ref.unsigned_frame(ref.HEARTBEAT_ID, ref.heartbeat_payload(), ref.HEARTBEAT_EXTRA,
                                           seq=seq[0], sysid=255, compid=190), "unsigned"))
        elif r < 0.30:
            # The forger claims genuine stream 0 with timestamps far ahead of it.
            seq[0] += 1
            ts = last_sent[genuine[0]] + int(rng.integers(1, 10 ** 9))
            out.append((ref.signed_heartbeat(key=OTHER_KEY, link_id=0, sysid=255, compid=190, timestamp=ts,
                                             seq=seq[0]), "bad_signature"))
        elif r < 0.40:
            stream = genuine[int(rng.integers(3))]
            held.append((stream, *fresh(stream)))  # delivered later, after newer ones
        else:
            stream = genuine[int(rng.integers(3))]
            deliver(stream, *fresh(stream))
            if held and rng.random() < 0.3:
                deliver(*held.pop(0))
    for h in held:
        deliver(*h)

    rx = receiver()
    verdicts = [rx.check(decode(frame)) for frame, _ in out]
    wrong = [(k, got, want) for k, (got, (_, want)) in enumerate(zip(verdicts, out)) if got != want]
    assert not wrong, wrong[:10]
    tally = {"accepted": 0, "unsigned": 0, "bad_signature": 0, "replayed": 0}
    for _, want in out:
        tally["accepted" if want is None else want] += 1
    assert rx.counts == tally
    assert min(tally.values()) > 100, tally  # every case is exercised many times
