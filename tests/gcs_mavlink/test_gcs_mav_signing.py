"""MAVLink 2 signing: key files, the two implementations (GCS, simulator) against each other
and against pymavlink's own check, the state file across restarts, and loopback GCS <-> sim."""

from __future__ import annotations

import json
import os
import socket

import numpy as np
import pytest

import gcs.mavlink.signing as gsig
import vehicle_sim.mav.signing as ssig
from gcs.mavlink import MavlinkHub, MissionTimeouts, SigningConfig, tlog_name
from gcs.mavlink._pymavlink import mavlink, mavutil

from gcsmav_helpers import SimThread, free_port_base, mission, scenario_file, wait_until, wire_keys

KEY = bytes(range(1, 33))
OTHER_KEY = bytes(range(101, 133))
T_NOW = 1.75e9  # a Unix time (2025)


def _key_file(tmp_path, data: bytes, mode: int = 0o600, name: str = "key"):
    p = tmp_path / name
    p.write_bytes(data)
    os.chmod(p, mode)
    return p


# -- key files ------------------------------------------------------------------------------
@pytest.mark.parametrize("mod", [gsig, ssig], ids=["gcs", "sim"])
def test_key_file_forms_and_refusals(tmp_path, mod):
    assert mod.load_key(_key_file(tmp_path, KEY, name="raw")) == KEY
    assert mod.load_key(_key_file(tmp_path, KEY.hex().encode() + b"\n", name="hex")) == KEY
    assert mod.load_key(_key_file(tmp_path, b"  " + KEY.hex().upper().encode() + b"\r\n", name="hexu")) == KEY
    for mode in (0o640, 0o604, 0o644, 0o660):
        p = _key_file(tmp_path, KEY.hex().encode(), mode, name=f"open{mode:o}")
        with pytest.raises(mod.SigningKeyError) as e:
            mod.load_key(p)
        msg = str(e.value)
        assert f"{mode:04o}" in msg and "chmod 600" in msg and str(p) in msg
        assert KEY.hex() not in msg.lower()
    for bad in (b"", b"x" * 31, b"x" * 33, b"g" * 64, KEY.hex().encode()[:-1]):
        with pytest.raises(mod.SigningKeyError, match="32 raw bytes or 64 hex digits"):
            mod.load_key(_key_file(tmp_path, bad, name="bad"))
    with pytest.raises(mod.SigningKeyError, match="all-zero"):
        mod.load_key(_key_file(tmp_path, bytes(32), name="zero"))
    with pytest.raises(mod.SigningKeyError, match="No such file"):
        mod.load_key(tmp_path / "missing")
    with pytest.raises(mod.SigningKeyError, match="not a regular file"):
        mod.load_key(tmp_path)


def test_config_and_signer_never_show_the_key():
    cfg = SigningConfig(KEY)
    signer = gsig.LinkSigner(KEY, gsig.SigningState(None), channel="udpin:x", link_id=3)
    for text in (repr(cfg), str(cfg), repr(signer)):
        assert KEY.hex() not in text and repr(KEY) not in text
    with pytest.raises(ValueError):
        SigningConfig(bytes(32))
    with pytest.raises(ValueError):
        SigningConfig(b"short")


# -- the signature on the wire --------------------------------------------------------------
def _encoder(mod, key, state, *, sysid=255, compid=190, link_id=0, clock=lambda: T_NOW):
    mav = mavlink.MAVLink(None, srcSystem=sysid, srcComponent=compid)
    signer = mod.LinkSigner(key, state, channel="c", link_id=link_id, clock=clock)
    signer.attach(mav)
    return mav, signer


def _frame(mav, signer, msg) -> bytes:
    signer.stamp(mav)
    buf = bytes(msg.pack(mav))
    mav.seq = (mav.seq + 1) % 256
    return buf


def _decode(buf: bytes):
    p = mavlink.MAVLink(None)
    p.robust_parsing = True
    (m,) = p.parse_buffer(buf)
    return m


def test_signed_frame_layout_and_pymavlink_accepts_it():
    mav, signer = _encoder(gsig, KEY, gsig.SigningState(None), link_id=7)
    buf = _frame(mav, signer, mavlink.MAVLink_command_long_message(1, 1, 176, 0, 1, 10, 0, 0, 0, 0, 0))
    assert buf[0] == 0xFD and buf[2] & 0x01  # MAVLink 2, incompat flag SIGNED
    assert buf[-13] == 7
    ts = int.from_bytes(buf[-12:-6], "little")
    assert ts == gsig.signing_timestamp(T_NOW) == int((T_NOW - 1420070400) * 100_000)
    import hashlib
    assert buf[-6:] == hashlib.sha256(KEY + buf[:-6]).digest()[:6]
    # pymavlink's own decoder with the key (the reference implementation) accepts it ...
    ref = mavlink.MAVLink(None)
    ref.signing.secret_key = KEY
    (m,) = ref.parse_buffer(buf)
    assert m.get_type() == "COMMAND_LONG" and m.get_signed()
    # ... and refuses it under another key
    ref2 = mavlink.MAVLink(None)
    ref2.signing.secret_key = OTHER_KEY
    with pytest.raises(mavlink.MAVError, match="Invalid signature"):
        ref2.parse_buffer(buf)


def _corpus(rng: np.random.Generator, n: int):
    """Frames from three senders: right key, wrong key, unsigned; with replays and reorders."""
    senders = []
    for k, (key, sysid) in enumerate([(KEY, 255), (KEY, 254), (OTHER_KEY, 255)]):
        clock_t = [T_NOW + 0.5 * k]
        mav, signer = _encoder(gsig, key, gsig.SigningState(None), sysid=sysid, link_id=k,
                               clock=lambda c=clock_t: c[0])
        senders.append((mav, signer, clock_t))
    plain = mavlink.MAVLink(None, srcSystem=255, srcComponent=190)
    out = []
    for _ in range(n):
        r = rng.random()
        if r < 0.15 and out:
            out.append(out[int(rng.integers(len(out)))])  # a replay of anything seen
            continue
        msg = mavlink.MAVLink_mission_count_message(1, 1, int(rng.integers(0, 100)), 0)
        if r < 0.25:
            out.append(bytes(msg.pack(plain)))
            continue
        mav, signer, clock_t = senders[int(rng.integers(3))]
        clock_t[0] += float(rng.uniform(0, 2e-5))  # several packets in one 10 us tick
        out.append(_frame(mav, signer, msg))
    return out


def test_gcs_and_simulator_checks_agree_and_refuse_replays():
    rng = np.random.default_rng(20240611)
    frames = _corpus(rng, 3000)
    g = gsig.LinkSigner(KEY, gsig.SigningState(None), channel="rx", link_id=0, clock=lambda: T_NOW)
    s = ssig.LinkSigner(KEY, ssig.SigningState(None), channel="rx", link_id=0, clock=lambda: T_NOW)
    seen_ok = set()
    for buf in frames:
        m = _decode(buf)
        vg, vs = g.check(m), s.check(m)
        assert vg == vs
        if vg is None:
            assert buf not in seen_ok  # an accepted frame is never accepted twice
            seen_ok.add(buf)
    assert g.counts == s.counts
    assert all(g.counts[k] > 50 for k in ("accepted", "unsigned", "bad_signature", "replayed")), g.counts
    # a stream never moves on a forged packet: a wrong-key frame with a far-future timestamp
    # does not lock the genuine sender out (pymavlink's own check would)
    mav_bad, sig_bad = _encoder(gsig, OTHER_KEY, gsig.SigningState(None), clock=lambda: T_NOW + 1e6)
    assert g.check(_decode(_frame(mav_bad, sig_bad, mavlink.MAVLink_heartbeat_message(6, 8, 0, 0, 4, 3)))) \
        == "bad_signature"
    mav_ok, sig_ok = _encoder(gsig, KEY, gsig.SigningState(None), sysid=255, link_id=0, clock=lambda: T_NOW + 5)
    assert g.check(_decode(_frame(mav_ok, sig_ok, mavlink.MAVLink_heartbeat_message(6, 8, 0, 0, 4, 3)))) is None


def test_new_stream_more_than_a_minute_behind_is_refused():
    rx = gsig.LinkSigner(KEY, gsig.SigningState(None), channel="rx", link_id=0, clock=lambda: T_NOW)
    for dt, verdict in ((-59.0, None), (-61.0, "replayed")):
        mav, s = _encoder(gsig, KEY, gsig.SigningState(None), sysid=int(100 - dt), clock=lambda d=dt: T_NOW + d)
        assert rx.check(_decode(_frame(mav, s, mavlink.MAVLink_heartbeat_message(6, 8, 0, 0, 4, 3)))) == verdict


# -- state across restarts ------------------------------------------------------------------
@pytest.mark.parametrize("mod", [gsig, ssig], ids=["gcs", "sim"])
def test_state_file_keeps_timestamps_ahead_across_restarts(tmp_path, mod):
    path = tmp_path / "state.json"
    st = mod.SigningState(path)
    mav, tx = _encoder(mod, KEY, st, clock=lambda: T_NOW)
    sent = [_frame(mav, tx, mavlink.MAVLink_heartbeat_message(6, 8, 0, 0, 4, 3)) for _ in range(5)]
    last_sent = int.from_bytes(sent[-1][-12:-6], "little")
    rx = mod.LinkSigner(KEY, st, channel="rx", link_id=0, clock=lambda: T_NOW)
    peer, ptx = _encoder(mod, KEY, mod.SigningState(None), sysid=1, compid=1, clock=lambda: T_NOW)
    captured = _frame(peer, ptx, mavlink.MAVLink_command_long_message(255, 190, 176, 0, 1, 12, 0, 0, 0, 0, 0))
    assert rx.check(_decode(captured)) is None
    st.close()
    doc = json.loads(path.read_text())
    assert doc["clean"] is True and doc["tx_reserved"] > last_sent
    assert oct(path.stat().st_mode & 0o777) == "0o600"
    # Restart with the wall clock set back a year: the first timestamp is still ahead.
    st2 = mod.SigningState(path)
    mav2, tx2 = _encoder(mod, KEY, st2, clock=lambda: T_NOW - 3.15e7)
    first = _frame(mav2, tx2, mavlink.MAVLink_heartbeat_message(6, 8, 0, 0, 4, 3))
    assert int.from_bytes(first[-12:-6], "little") >= doc["tx_reserved"] > last_sent
    # ... and the packet accepted before the restart is refused after it.
    rx2 = mod.LinkSigner(KEY, st2, channel="rx", link_id=0, clock=lambda: T_NOW)
    assert rx2.check(_decode(captured)) == "replayed"
    # A crash (file not closed cleanly): floors raised by the margin.
    st2.save(clean=False)
    st3 = mod.SigningState(path)
    assert st3.recovered_from_crash
    key = (0, 1, 1)
    assert st3.streams("rx")[key] == st2.streams("rx")[key] + mod.CRASH_MARGIN_TICKS
    # A damaged file stops the start instead of being silently forgotten.
    path.write_text("{not json")
    with pytest.raises(mod.SigningStateError, match="cannot be read"):
        mod.SigningState(path)


def test_reservation_is_on_disk_before_a_timestamp_beyond_it_is_used(tmp_path):
    path = tmp_path / "s.json"
    st = gsig.SigningState(path)
    t = [T_NOW]
    mav, tx = _encoder(gsig, KEY, st, clock=lambda: t[0])
    for _ in range(40):
        t[0] += 0.7
        buf = _frame(mav, tx, mavlink.MAVLink_heartbeat_message(6, 8, 0, 0, 4, 3))
        used = int.from_bytes(buf[-12:-6], "little")
        assert json.loads(path.read_text())["tx_reserved"] > used
    assert st.saves <= 6  # one write per 10 s of timestamps, not one per packet


# -- loopback: the hub and the simulator ----------------------------------------------------
def _replay_socket():
    s = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    s.bind(("127.0.0.1", 0))
    return s


def _sent_by_gcs(path, msg_type: str) -> list[bytes]:
    conn = mavutil.mavlink_connection(str(path))
    out = []
    for _ in range(100000):
        m = conn.recv_msg()
        if m is None:
            break
        if m.get_srcSystem() == 255 and m.get_type() == msg_type:
            out.append(bytes(m.get_msgbuf()))
    conn.close()
    return out


def test_signed_loopback_upload_verify_and_replays_refused(tmp_path):
    port = free_port_base(1)
    scen = scenario_file(tmp_path, 1)
    sim_state = tmp_path / "sim-state.json"
    cfg = SigningConfig(KEY, state_path=tmp_path / "gcs-state.json")
    with MavlinkHub([f"udpin:127.0.0.1:{port}"], tlog_dir=tmp_path / "t", signing=cfg) as hub:
        with SimThread(scen, speedup=5.0, port_base=port, signing_key=KEY, signing_state=sim_state) as sim:
            veh = sim.rt.vehicles[0]
            assert 1 in hub.wait_for_vehicles([1], timeout_s=5.0)
            items = mission(sim.frame, (100.0, 200.0), [(600.0, 200.0), (900.0, 400.0), (1200.0, 300.0)])
            r = hub.upload_mission(1, items, verify=True).result(timeout=15.0)
            assert r.ok and r.verified is True
            assert wire_keys(hub.download_mission(1).result(timeout=10.0)) == wire_keys(items)
            assert hub.set_mode(1, "LOITER").result(timeout=5.0).ok
            assert hub.set_mode(1, "AUTO").result(timeout=5.0).ok
            assert veh.mode == 10
            assert veh.signing_rejects == {"unsigned": 0, "bad_signature": 0, "replayed": 0}
            assert hub.signing_rejects == {"unsigned": 0, "bad_signature": 0, "replayed": 0}
            assert veh.signer.counts["accepted"] > 10
            hub._tlog.flush()
            counts = _sent_by_gcs(tmp_path / "t" / tlog_name(1), "MISSION_COUNT")
            commands = _sent_by_gcs(tmp_path / "t" / tlog_name(1), "COMMAND_LONG")
            assert counts and len(commands) >= 2 and all(b[2] & 1 for b in counts + commands)
            # Replay, verbatim, the captured MISSION_COUNT and the "LOITER" command.
            dest = sim.rt.links[0].local_address
            handled = veh.handled
            with _replay_socket() as s:
                s.sendto(counts[0], dest)
                s.sendto(commands[0], dest)
                assert wait_until(lambda: veh.signing_rejects["replayed"] >= 2, timeout_s=3.0)
            assert veh.signing_rejects["replayed"] == 2
            assert veh.handled == handled and veh.missions.upload is None and veh.mode == 10
    assert json.loads(sim_state.read_text())["clean"] is True
    # The simulator restarts with its state file: the same packets are still refused.
    with SimThread(scen, speedup=5.0, port_base=port, signing_key=KEY, signing_state=sim_state) as sim2:
        veh2 = sim2.rt.vehicles[0]
        with _replay_socket() as s:
            s.sendto(commands[0], sim2.rt.links[0].local_address)
            s.sendto(counts[-1], sim2.rt.links[0].local_address)
            assert wait_until(lambda: veh2.signing_rejects["replayed"] >= 2, timeout_s=3.0)
        assert veh2.handled == 0 and veh2.missions.upload is None and veh2.signer.counts["accepted"] == 0


def test_gcs_without_key_or_with_another_key_gets_nothing_accepted(tmp_path):
    port = free_port_base(1)
    scen = scenario_file(tmp_path, 1)
    fast = MissionTimeouts(transfer_s=0.3, max_retries=1, backoff_s=0.05)
    with SimThread(scen, speedup=5.0, port_base=port, signing_key=KEY) as sim:
        veh = sim.rt.vehicles[0]
        # No key: the hub reads the signed telemetry (nothing checks it), but every command
        # and mission write it sends is refused and counted by the vehicle.
        with MavlinkHub([f"udpin:127.0.0.1:{port}"], mission_timeouts=fast) as hub:
            assert 1 in hub.wait_for_vehicles([1], timeout_s=5.0)
            items = mission(sim.frame, (100.0, 200.0), [(600.0, 200.0), (900.0, 400.0)])
            r = hub.upload_mission(1, items).result(timeout=10.0)
            assert not r.ok and r.result == "TIMEOUT"
            c = hub.set_mode(1, "LOITER").result(timeout=10.0)
            assert not c.ok and c.result == "TIMEOUT"
        assert veh.handled == 0 and veh.mode == 10 and len(veh.missions.items(0)) == 1
        assert veh.signing_rejects["unsigned"] >= 2 + 4  # MISSION_COUNT x2, COMMAND_LONG x4, heartbeats
        # Another key: the vehicle is never discovered (its packets fail our check) and what we
        # send (heartbeats) fails the vehicle's.
        before = veh.signing_rejects["bad_signature"]
        with MavlinkHub([f"udpin:127.0.0.1:{port + 1}", f"udpin:127.0.0.1:{port}"],
                        signing=SigningConfig(OTHER_KEY)) as hub:
            assert hub.wait_for_vehicles([1], timeout_s=2.5) == {}
            st = hub.link_stats()[f"udpin:127.0.0.1:{port}"]
            assert st.rx_bad_signature > 5 and st.rx_messages == 0
            assert hub.upload_mission(1, items).result(timeout=2.0).result == "NOT_CONNECTED"
        assert veh.signing_rejects["bad_signature"] > before
        assert veh.handled == 0 and len(veh.missions.items(0)) == 1
