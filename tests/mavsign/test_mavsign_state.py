"""``mavsign`` across restarts: the send timestamps stay ahead of everything sent before
(even with the clock set back, even after a crash), accepted timestamps are remembered so a
packet captured before a restart is refused after it; and the key file rules."""

from __future__ import annotations

import hashlib
import json

import pytest
from pymavlink.dialects.v20 import common as mav2

from mavsign import LinkSigner, SigningKeyError, SigningState, SigningStateError, load_key

import mavsign_ref as ref
from mavsign_ref import KEY, T0, ticks

YEAR_S = 365 * 86_400.0


def _sender(state, clock, *, link_id=0):
    mav = mav2.MAVLink(None, srcSystem=255, srcComponent=190)
    signer = LinkSigner(KEY, state, channel="tx", link_id=link_id, clock=clock)
    signer.attach(mav)
    return mav, signer


def _send(mav, signer) -> int:
    """Sign one HEARTBEAT; returns the timestamp it carries on the wire."""
    signer.stamp(mav)
    buf = bytes(mav2.MAVLink_heartbeat_message(6, 8, 0, 0, 4, 3).pack(mav))
    mav.seq = (mav.seq + 1) % 256
    return ref.frame_timestamp(buf)


def _on_disk(path) -> dict:
    return json.loads(path.read_text(encoding="utf-8"))


# -- sending ------------------------------------------------------------------------------
def test_clean_restart_with_the_clock_a_year_back_starts_after_everything_sent(tmp_path):
    path = tmp_path / "state.json"
    st = SigningState(path)
    mav, tx = _sender(st, lambda: T0)
    sent = [_send(mav, tx) for _ in range(5)]
    assert sent == [ticks(T0) + k for k in range(5)]
    st.close()
    doc = _on_disk(path)
    assert doc["clean"] is True and doc["tx_reserved"] > max(sent)
    assert path.stat().st_mode & 0o777 == 0o600
    st2 = SigningState(path)
    mav2_, tx2 = _sender(st2, lambda: T0 - YEAR_S)
    again = [_send(mav2_, tx2) for _ in range(3)]
    assert again[0] > max(sent) and again[0] >= doc["tx_reserved"]
    assert again == [again[0], again[0] + 1, again[0] + 2]


def test_reservation_is_on_disk_before_it_is_used_so_a_crash_cannot_reuse_timestamps(tmp_path):
    path = tmp_path / "state.json"
    st = SigningState(path)
    t = [T0]
    mav, tx = _sender(st, lambda: t[0])
    sent = []
    for _ in range(40):  # 30 s of packets, 0.75 s apart
        t[0] += 0.75
        sent.append(_send(mav, tx))
        # whatever a crash right now leaves behind covers this packet
        assert _on_disk(path)["tx_reserved"] > sent[-1]
    assert sent == [ticks(T0 + 0.75 * (k + 1)) for k in range(40)]
    assert st.saves <= 5  # about one write per 10 s of timestamps, not one per packet
    # Crash: no close(). The restart, with the clock back where it started, is still ahead.
    st2 = SigningState(path)
    assert st2.recovered_from_crash
    mav2_, tx2 = _sender(st2, lambda: T0)
    assert _send(mav2_, tx2) > max(sent)


# -- receiving ----------------------------------------------------------------------------
def test_packet_accepted_before_a_restart_is_refused_after_it(tmp_path, receiver, decode):
    path = tmp_path / "state.json"
    captured = ref.signed_heartbeat(sysid=1, timestamp=ticks(T0 - 2.0))
    st = SigningState(path)
    assert receiver(state=st).check(decode(captured)) is None
    st.close()
    assert _on_disk(path)["channels"] == {"rx": {"0/1/1": ticks(T0 - 2.0)}}
    after = receiver(state=SigningState(path))
    assert after.check(decode(captured)) == "replayed"
    # a clean close raises no floor: the very next timestamp is new
    assert after.check(decode(ref.signed_heartbeat(sysid=1, timestamp=ticks(T0 - 2.0) + 1))) is None
    # Control: without the file the same packet passes (new stream, 2 s old), so the refusal
    # above is the state file's doing.
    assert receiver().check(decode(captured)) is None


def test_after_a_crash_floors_rise_by_two_seconds(tmp_path, receiver, decode):
    path = tmp_path / "state.json"
    mono = [100.0]
    st = SigningState(path, clock=lambda: mono[0])
    rx = receiver(state=st)
    x = ticks(T0 - 5.0)
    assert rx.check(decode(ref.signed_heartbeat(sysid=1, timestamp=x))) is None
    st.maybe_save()  # first change: written at once
    mono[0] += 0.5
    late = ref.signed_heartbeat(sysid=1, timestamp=x + 150_000, seq=1)  # 1.5 s later
    assert rx.check(decode(late)) is None
    st.maybe_save()  # within the 1 s write interval: not written
    assert _on_disk(path)["channels"]["rx"]["0/1/1"] == x and _on_disk(path)["clean"] is False
    # Crash here (no close): the file misses `late`. The restart raises the floor by 2 s of
    # timestamps (200,000 ticks), which covers it.
    rx2 = receiver(state=SigningState(path))
    assert rx2.check(decode(late)) == "replayed"
    assert rx2.check(decode(ref.signed_heartbeat(sysid=1, timestamp=x + 200_000, seq=2))) == "replayed"
    assert rx2.check(decode(ref.signed_heartbeat(sysid=1, timestamp=x + 200_001, seq=3))) is None


def test_stream_table_is_written_at_most_once_a_second(tmp_path, receiver, decode):
    path = tmp_path / "state.json"
    mono = [0.0]
    st = SigningState(path, clock=lambda: mono[0])
    rx = receiver(state=st)
    for k in range(50):  # 50 packets over 2.45 s (monotonic), one save attempt after each
        mono[0] = 0.05 * k
        assert rx.check(decode(ref.signed_heartbeat(sysid=1, timestamp=ticks(T0) + k, seq=k))) is None
        st.maybe_save()
    assert st.saves == 3  # at 0.0, 1.0 and 2.0 s
    assert _on_disk(path)["channels"]["rx"]["0/1/1"] == ticks(T0) + 40


@pytest.mark.parametrize("text", [
    "{not json",
    json.dumps({"format": "something-else", "version": 1, "tx_reserved": 0}),
    json.dumps({"format": "mavlink-signing-state", "version": 2, "tx_reserved": 0}),
    json.dumps({"format": "mavlink-signing-state", "version": 1}),
    json.dumps({"format": "mavlink-signing-state", "version": 1, "tx_reserved": 0, "channels": {"rx": {"0/1": 5}}}),
    json.dumps({"format": "mavlink-signing-state", "version": 1, "tx_reserved": 0,
                "channels": {"rx": {"0/256/1": 5}}}),
], ids=["not-json", "format", "version", "no-reservation", "short-stream", "sysid-256"])
def test_damaged_state_file_stops_the_start(tmp_path, text):
    path = tmp_path / "state.json"
    path.write_text(text)
    with pytest.raises(SigningStateError, match="cannot be read"):
        SigningState(path)


# -- key files ------------------------------------------------------------------------------
def test_key_file_forms(write_key):
    assert load_key(write_key(KEY, name="raw")) == KEY
    assert load_key(write_key(KEY.hex().encode() + b"\n", name="hex")) == KEY
    assert load_key(write_key(b"  " + KEY.hex().upper().encode() + b"\r\n", name="hexu")) == KEY
    # `printf %s PASSPHRASE | sha256sum | cut -c1-64` is MAVProxy's `signing setup PASSPHRASE` key
    phrase = b"correct horse battery staple"
    assert load_key(write_key(hashlib.sha256(phrase).hexdigest().encode() + b"\n", name="mp")) == \
        hashlib.sha256(phrase).digest()


@pytest.mark.parametrize("mode", [0o640, 0o604, 0o644, 0o660, 0o620, 0o602])
def test_key_file_open_to_others_is_refused(write_key, mode):
    p = write_key(KEY.hex().encode(), mode)
    with pytest.raises(SigningKeyError) as e:
        load_key(p)
    msg = str(e.value)
    assert f"{mode:04o}" in msg and f"chmod 600 {p}" in msg
    assert KEY.hex() not in msg.lower()


def test_key_file_contents_refused(write_key, tmp_path):
    for k, bad in enumerate((b"", b"x" * 31, b"x" * 33, b"g" * 64, KEY.hex().encode()[:-1], b"\xff" * 64)):
        with pytest.raises(SigningKeyError, match="32 raw bytes or 64 hex digits"):
            load_key(write_key(bad, name=f"bad{k}"))
    with pytest.raises(SigningKeyError, match="all-zero"):
        load_key(write_key(bytes(32), name="zero"))
    with pytest.raises(SigningKeyError, match="all-zero"):
        load_key(write_key(b"0" * 64, name="zerohex"))
    with pytest.raises(SigningKeyError, match="No such file"):
        load_key(tmp_path / "missing")
    with pytest.raises(SigningKeyError, match="not a regular file"):
        load_key(tmp_path)
    assert KEY.hex() not in repr(LinkSigner(KEY, SigningState(None), channel="c", link_id=1))
