"""MAVLink 2 signing on the ground station's hub, on loopback: uploads to a signed
simulator, replays refused by the vehicle, a hub without the key or with another one, and
what a signed hub refuses itself (unsigned heartbeats for discovery and routing, forged
and replayed packets), against vehicles that sign with pymavlink's own signing.

The signing rules themselves (signature, timestamps, replay windows, the state file, key
files) are tested against an independent reference in ``tests/mavsign/``."""

from __future__ import annotations

import json
import logging
import socket
import time

import pytest

from gcs.mavlink import (CommandTimeouts, DuplicateSysid, ItemReached, MavlinkHub, MissionTimeouts, SigningConfig,
                         StatusText, VehicleDiscovered, tlog_name)
from gcs.mavlink._pymavlink import mavlink, mavutil
from gcs.mavlink.signing import LinkSigner, SigningState
from planner.geodesy import LocalFrame

from gcsmav_fakes import FakeVehicle
from gcsmav_helpers import ORIGIN, SimThread, free_port_base, mission, scenario_file, wait_until, wire_keys

KEY = bytes(range(1, 33))
OTHER_KEY = bytes(range(101, 133))
_FRAME = LocalFrame(ORIGIN["lat"], ORIGIN["lon"], 0.0)


def test_config_and_signer_never_show_the_key():
    cfg = SigningConfig(KEY)
    signer = LinkSigner(KEY, SigningState(None), channel="udpin:x", link_id=3)
    for text in (repr(cfg), str(cfg), repr(signer)):
        assert KEY.hex() not in text and repr(KEY) not in text
    with pytest.raises(ValueError):
        SigningConfig(bytes(32))
    with pytest.raises(ValueError):
        SigningConfig(b"short")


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
    fast_cmd = CommandTimeouts(ack_s=0.3)  # 4 unanswered sends in 1.2 s instead of 4 s
    with SimThread(scen, speedup=5.0, port_base=port, signing_key=KEY) as sim:
        veh = sim.rt.vehicles[0]
        # No key: the hub reads the signed telemetry (nothing checks it), but every command
        # and mission write it sends is refused and counted by the vehicle.
        with MavlinkHub([f"udpin:127.0.0.1:{port}"], mission_timeouts=fast, command_timeouts=fast_cmd) as hub:
            assert 1 in hub.wait_for_vehicles([1], timeout_s=5.0)
            items = mission(sim.frame, (100.0, 200.0), [(600.0, 200.0), (900.0, 400.0)])
            r = hub.upload_mission(1, items).result(timeout=10.0)
            assert not r.ok and r.result == "TIMEOUT"
            c = hub.set_mode(1, "LOITER").result(timeout=10.0)
            assert not c.ok and c.result == "TIMEOUT"
        assert veh.handled == 0 and veh.mode == 10 and len(veh.missions.items(0)) == 1
        assert veh.signing_rejects["unsigned"] >= 2 + 4  # MISSION_COUNT x2, COMMAND_LONG x4, heartbeats
        # Another key: the vehicle is never discovered (its packets fail our check), and its
        # address never becomes a peer of our udpin link (only a packet that passes the check
        # makes one), so we send it nothing at all, not even a heartbeat.
        before = veh.signing_rejects["bad_signature"]
        with MavlinkHub([f"udpin:127.0.0.1:{port + 1}", f"udpin:127.0.0.1:{port}"],
                        signing=SigningConfig(OTHER_KEY)) as hub:
            assert hub.wait_for_vehicles([1], timeout_s=2.5) == {}
            st = hub.link_stats()[f"udpin:127.0.0.1:{port}"]
            assert st.rx_bad_signature > 5 and st.rx_messages == 0 and st.peers == 0
            assert hub.upload_mission(1, items).result(timeout=2.0).result == "NOT_CONNECTED"
        assert veh.signing_rejects["bad_signature"] == before == 0
        assert veh.handled == 0 and len(veh.missions.items(0)) == 1


# -- what a signed hub refuses itself -------------------------------------------------------
# The vehicles below sign with pymavlink's own signing (``FakeVehicle(signing_key=...)``,
# ``_pymavlink_signer``), not with ``mavsign``: the hub's checks meet a second implementation.
def _pymavlink_signer(sysid: int, compid: int, *, link_id: int, key: bytes = KEY):
    mav = mavlink.MAVLink(None, srcSystem=sysid, srcComponent=compid)
    mav.signing.secret_key = key
    mav.signing.sign_outgoing = True
    mav.signing.link_id = link_id
    mav.signing.timestamp = int((time.time() - 1420070400) * 100_000)  # 10 us since 2015-01-01 UTC
    return mav


def _pack(mav, msg) -> bytes:
    buf = bytes(msg.pack(mav))
    mav.seq = (mav.seq + 1) % 256
    return buf


def _position(lat_deg: float):
    return mavlink.MAVLink_global_position_int_message(1000, int(lat_deg * 1e7), -875_440_000, 120_000, 120_000,
                                                       0, 0, 0, 9000)


def _heartbeat():
    return mavlink.MAVLink_heartbeat_message(mavlink.MAV_TYPE_FIXED_WING, mavlink.MAV_AUTOPILOT_ARDUPILOTMEGA,
                                             mavlink.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED, 10, 4, 3)


def _heard_within(sock: socket.socket, window_s: float) -> list[bytes]:
    """Every datagram reaching ``sock`` within ``window_s`` (bounded: 50 ms reads until then)."""
    got = []
    sock.settimeout(0.05)
    deadline = time.monotonic() + window_s
    while time.monotonic() < deadline:
        try:
            got.append(sock.recv(65535))
        except socket.timeout:
            continue
    return got


def _events_into(hub, seen: list, cond, timeout_s: float):
    """Drain the hub's events into ``seen`` until ``cond(seen)``, at most ``timeout_s``."""
    def step():
        seen.extend(hub.events())
        return cond(seen)
    return wait_until(step, timeout_s=timeout_s)


def test_signed_hub_does_not_discover_or_listen_to_an_unsigned_vehicle(caplog):
    caplog.set_level(logging.WARNING, logger="gcs.mavlink")
    port = free_port_base(1)
    url = f"udpin:127.0.0.1:{port}"
    with MavlinkHub([url], signing=SigningConfig(KEY), heartbeat_period_s=0.2) as hub, \
            FakeVehicle(port, sysid=7) as plain:
        # Heartbeats every 0.2 s: unsigned, each one is refused (and would discover at once).
        assert wait_until(lambda: hub.link_stats()[url].rx_unsigned >= 5, timeout_s=3.0)
        plain.send(_position(33.5))
        plain.send(mavlink.MAVLink_statustext_message(mavlink.MAV_SEVERITY_WARNING, b"unsigned text"))
        plain.send(mavlink.MAVLink_mission_item_reached_message(3))
        plain.heartbeats = False
        # Every packet it sent reached the hub and was refused as unsigned; none got through.
        assert wait_until(lambda: hub.link_stats()[url].rx_unsigned == plain.sent, timeout_s=2.0), \
            (hub.link_stats()[url], plain.sent)
        st = hub.link_stats()[url]
        assert (st.rx_messages, st.rx_bad, st.rx_bad_signature, st.rx_replayed) == (0, 0, 0, 0)
        assert hub.wait_for_vehicles([7], timeout_s=0.3) == {} and hub.vehicles() == {}
        assert not [e for e in hub.events() if isinstance(e, (VehicleDiscovered, StatusText, ItemReached))]
        items = mission(_FRAME, (100.0, 200.0), [(600.0, 200.0)])
        assert hub.upload_mission(7, items).result(timeout=2.0).result == "NOT_CONNECTED"
        assert hub.mission_start(7).result(timeout=2.0).result == "NOT_CONNECTED"
        # Nothing was sent to it: no replies, and not even the GCS heartbeat (an address is a
        # peer of the link only once a packet from it passed the check).
        assert plain.received == []
        # The diagnostic: one warning for that sender and reason, however many it sent.
        refused = [r.getMessage() for r in caplog.records if "refused unsigned" in r.getMessage()]
        assert len(refused) == 1 and "HEARTBEAT from sysid 7/1" in refused[0] and "signing" in refused[0], refused
        # Control: the same hub and port discover a vehicle that signs with the key.
        with FakeVehicle(port, sysid=8, signing_key=KEY) as signed:
            assert sorted(hub.wait_for_vehicles([8], timeout_s=3.0)) == [8]
            assert wait_until(lambda: signed.of_type("HEARTBEAT"), timeout_s=2.0)  # it hears us
        assert sorted(hub.vehicles()) == [8]
    assert plain.received == []


def test_unsigned_forged_or_replayed_packets_do_not_redirect_or_update_a_vehicle():
    port = free_port_base(1)
    url = f"udpin:127.0.0.1:{port}"
    with MavlinkHub([url], signing=SigningConfig(KEY), heartbeat_period_s=0.2) as hub, \
            FakeVehicle(port, sysid=7, signing_key=KEY) as veh:
        assert 7 in hub.wait_for_vehicles([7], timeout_s=3.0)
        home = "127.0.0.1:%d" % veh.sock.getsockname()[1]
        # The vehicle's position on a second signed stream (link id 1), from its own socket.
        pos = _pymavlink_signer(7, 1, link_id=1)
        genuine = _pack(pos, _position(33.25))
        veh.send_raw(genuine)
        assert wait_until(lambda: hub.vehicle(7).lat is not None, timeout_s=2.0)
        assert hub.vehicle(7).lat == pytest.approx(33.25) and hub.vehicle(7).peer == home
        with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as intruder:
            intruder.bind(("127.0.0.1", 0))
            plain = mavlink.MAVLink(None, srcSystem=7, srcComponent=1)
            forger = _pymavlink_signer(7, 1, link_id=0, key=OTHER_KEY)
            # Claims to be vehicle 7 from another address: unsigned, under another key, and
            # the vehicle's own signed packet replayed verbatim. Any one taken would move the
            # vehicle's route here (replies go where a sysid was last heard from), report a
            # duplicate sysid, or put the vehicle at 10 degrees north.
            for buf in (_pack(plain, _heartbeat()), _pack(plain, _position(10.0)),
                        _pack(forger, _heartbeat()), _pack(forger, _position(10.0)), genuine):
                intruder.sendto(buf, ("127.0.0.1", port))
            assert wait_until(lambda: hub.signing_rejects == {"unsigned": 2, "bad_signature": 2, "replayed": 1},
                              timeout_s=2.0), hub.signing_rejects
            # A command still goes to the vehicle's own address and is answered from there ...
            c = hub.mission_start(7).result(timeout=5.0)
            assert c.ok, c
            assert len(veh.of_type("COMMAND_LONG")) == 1
            # ... and the intruder hears nothing at all: no reply, no GCS heartbeat (5 a second).
            assert _heard_within(intruder, 0.6) == []
        v = hub.vehicle(7)
        assert (v.peer, v.lat, v.link_ok) == (home, pytest.approx(33.25), True)
        assert not [e for e in hub.events() if isinstance(e, DuplicateSysid)]
        assert hub.link_stats()[url].peers == 1
        assert hub.errors == 0


def test_replayed_packets_are_refused_and_the_state_file_keeps_refusing_them(tmp_path):
    port = free_port_base(1)
    url = f"udpin:127.0.0.1:{port}"
    cfg = SigningConfig(KEY, state_path=tmp_path / "gcs-state.json")
    acts = (ItemReached, StatusText)
    with FakeVehicle(port, sysid=7, signing_key=KEY) as veh:
        enc = _pymavlink_signer(7, 1, link_id=1)
        reached3 = _pack(enc, mavlink.MAVLink_mission_item_reached_message(3))
        text = _pack(enc, mavlink.MAVLink_statustext_message(mavlink.MAV_SEVERITY_INFO, b"first"))
        reached4 = _pack(enc, mavlink.MAVLink_mission_item_reached_message(4))
        reached5 = _pack(enc, mavlink.MAVLink_mission_item_reached_message(5))
        with MavlinkHub([url], signing=cfg) as hub:
            assert 7 in hub.wait_for_vehicles([7], timeout_s=3.0)
            seen: list = []
            veh.send_raw(reached3)
            veh.send_raw(text)
            assert _events_into(hub, seen, lambda s: len([e for e in s if isinstance(e, acts)]) == 2, 2.0)
            # The same packets again, twice, from the vehicle's own address (a replay needs no
            # other address); then two newer ones in the wrong order: the older one is late.
            for _ in range(2):
                veh.send_raw(reached3)
                veh.send_raw(text)
            veh.send_raw(reached5)
            veh.send_raw(reached4)
            assert _events_into(hub, seen, lambda s: hub.link_stats()[url].rx_replayed == 5, 2.0), \
                hub.link_stats()[url]
            assert _events_into(hub, seen, lambda s: len([e for e in s if isinstance(e, acts)]) == 3, 2.0)
            assert [e for e in seen if isinstance(e, acts)] == [ItemReached(7, 3),
                                                                StatusText(7, "first", mavlink.MAV_SEVERITY_INFO),
                                                                ItemReached(7, 5)]
            assert hub.signing_rejects == {"unsigned": 0, "bad_signature": 0, "replayed": 5}
        assert json.loads(cfg.state_path.read_text())["clean"] is True
        # A new hub with the same state file: the packets captured before are still refused.
        with MavlinkHub([url], signing=cfg) as hub:
            assert 7 in hub.wait_for_vehicles([7], timeout_s=3.0)
            veh.send_raw(reached5)
            veh.send_raw(text)
            assert wait_until(lambda: hub.link_stats()[url].rx_replayed == 2, timeout_s=2.0), hub.link_stats()[url]
            assert not [e for e in hub.events() if isinstance(e, acts)]
        # Control: a hub without that file takes the newest of them (a stream it never saw,
        # seconds old), so the refusals above are the state file's doing.
        with MavlinkHub([url], signing=SigningConfig(KEY)) as hub:
            assert 7 in hub.wait_for_vehicles([7], timeout_s=3.0)
            veh.send_raw(reached5)
            seen = []
            assert _events_into(hub, seen, lambda s: ItemReached(7, 5) in s, 2.0)
