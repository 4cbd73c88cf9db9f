"""Hostile MAVLink input against the hub, on loopback with real sockets.

A seeded corpus of broken and stray datagrams while a simulated vehicle keeps talking;
messages addressed to another GCS in the middle of our transfers; two of our hubs
uploading to one vehicle at the same moment; 30 % packet loss on every link.
"""

from __future__ import annotations

import threading
import time

import numpy as np

from gcs.mavlink import (DuplicateSysid, LinkLost, Mavlink1Peer, MavlinkHub, VehicleDiscovered)
from gcs.mavlink.results import MissionTransferError
from gcs.mavlink._pymavlink import mavlink as m2
from pymavlink.dialects.v10 import ardupilotmega as m1
from pymavlink.dialects.v20 import ardupilotmega as reference_dialect
from pymavlink.generator.mavcrc import x25crc

from gcsmav_fakes import FakeVehicle, m
from gcsmav_helpers import SimThread, free_port_base, mission, scenario_file, wait_until, wire_keys


# ---------------------------------------------------------------------------------------
# the corpus
# ---------------------------------------------------------------------------------------
def _packer(mod, sysid, compid=1):
    enc = mod.MAVLink(None, srcSystem=sysid, srcComponent=compid)

    def pack(msg) -> bytes:
        buf = bytes(msg.pack(enc))
        enc.seq = (enc.seq + 1) % 256
        return buf
    return pack


def _vehicle_frames() -> list[bytes]:
    """Frames as vehicle 1 would send them: the bases that are flipped, truncated, split."""
    p = _packer(m2, 1)
    return [
        p(m2.MAVLink_heartbeat_message(m2.MAV_TYPE_FIXED_WING, m2.MAV_AUTOPILOT_ARDUPILOTMEGA, 0, 12, 4, 3)),
        p(m2.MAVLink_global_position_int_message(1, 332_140_000, -875_440_000, 100_000, 100_000, 1, 2, 3, 9000)),
        p(m2.MAVLink_mission_request_int_message(255, 190, 3, 0)),
        p(m2.MAVLink_mission_ack_message(255, 190, m2.MAV_MISSION_ACCEPTED, 0)),
        p(m2.MAVLink_mission_item_int_message(255, 190, 2, 6, 16, 0, 1, 0.0, 40.0, 0.0, 0.0, 332_150_000,
                                              -875_430_000, 100.0, 0)),
        p(m2.MAVLink_command_ack_message(m2.MAV_CMD_MISSION_START, m2.MAV_RESULT_ACCEPTED, 0, 0, 255, 190)),
        p(m2.MAVLink_statustext_message(m2.MAV_SEVERITY_WARNING, b"hostile input test: a long status text")),
    ]


def _stray_frames(rng) -> list[bytes]:
    """Valid MAVLink 2 frames that are not from a vehicle (sysid 200 never sends a
    HEARTBEAT; 250 is another GCS)."""
    p, gcs = _packer(m2, 200), _packer(m2, 250, 190)
    out = []
    for k in range(int(rng.integers(2, 6))):
        kind = int(rng.integers(0, 4))
        if kind == 0:
            out.append(p(m2.MAVLink_global_position_int_message(k, int(rng.integers(-900_000_000, 900_000_000)),
                                                                0, 0, 0, 0, 0, 0, 65535)))
        elif kind == 1:
            out.append(p(m2.MAVLink_mission_ack_message(255, 190, m2.MAV_MISSION_NO_SPACE, 0)))
        elif kind == 2:
            out.append(p(m2.MAVLink_mission_request_int_message(255, 190, int(rng.integers(0, 60)), 0)))
        else:
            out.append(gcs(m2.MAVLink_heartbeat_message(m2.MAV_TYPE_GCS, m2.MAV_AUTOPILOT_INVALID, 0, 0, 4, 3)))
    return out


def _v1_frame(rng, p) -> bytes:
    if rng.random() < 0.5:
        return p(m1.MAVLink_sys_status_message(0, 0, 0, 500, 12000, -1, 90, 0, 0, 0, 0, 0, 0))
    return p(m1.MAVLink_mission_request_message(255, 190, int(rng.integers(0, 60))))


def _unknown_id_frame(rng) -> bytes:
    """A well-formed MAVLink 2 frame with a message id no dialect knows."""
    payload = rng.integers(0, 256, int(rng.integers(1, 40))).astype(np.uint8).tobytes()
    msgid = int(rng.integers(20_000, 1 << 24))
    while msgid in m2.mavlink_map:
        msgid += 1
    hdr = bytes([0xFD, len(payload), 0, 0, int(rng.integers(0, 256)), 200, 1,
                 msgid & 0xFF, (msgid >> 8) & 0xFF, msgid >> 16])
    crc = x25crc(hdr[1:] + payload).crc
    return hdr + payload + bytes([crc & 0xFF, crc >> 8])


#: Per datagram: (bad packets in it when known by construction, else None meaning "at least
#: one, how many depends on the random bytes"; valid frames in it).
Expect = tuple[int | None, int]


def build_corpus(rng) -> tuple[list[bytes], list[Expect]]:
    """``(datagrams, expectations)``: >= 5,000 datagrams in random order, and for each what it
    holds by the way it was built."""
    corpus: list[tuple[bytes, Expect]] = []
    bases = _vehicle_frames()
    v1 = _packer(m1, 201)
    v1_bases = [_v1_frame(rng, v1) for _ in range(4)]
    for _ in range(2000):  # random bytes, a third starting like a MAVLink 2 frame, some like MAVLink 1
        data = rng.integers(0, 256, int(rng.integers(1, 281))).astype(np.uint8).tobytes()
        start = rng.random()
        corpus.append((b"\xfd" + data if start < 0.33 else b"\xfe" + data if start < 0.45 else data, (None, 0)))
    for _ in range(1500):  # one byte of a valid frame changed
        a = bytearray(bases[int(rng.integers(0, len(bases)))])
        a[int(rng.integers(0, len(a)))] ^= int(rng.integers(1, 256))
        corpus.append((bytes(a), (None, 0)))
    for f in bases + v1_bases:  # truncated at every length, and split in two at every point
        for cut in range(1, len(f)):
            corpus.append((f[:cut], (1, 0)))  # one frame that never completes
            corpus.append((f[cut:], (None, 0)))
        corpus.append((f[:-1], (1, 0)))
    for _ in range(300):  # well-formed, an unknown message id: one bad packet each
        corpus.append((_unknown_id_frame(rng), (1, 0)))
    for _ in range(400):  # several valid frames in one datagram
        frames = _stray_frames(rng)
        corpus.append((b"".join(frames), (0, len(frames))))
    for _ in range(300):  # MAVLink 1 frames (from a sysid that is not a vehicle)
        corpus.append((_v1_frame(rng, v1), (0, 1)))
    order = rng.permutation(len(corpus))
    return [corpus[k][0] for k in order], [corpus[k][1] for k in order]


def _pymavlink_counts(datagram: bytes) -> tuple[int, int]:
    """``(bad, good)`` packets of one datagram by pymavlink alone, through a fresh decoder (not
    the hub's links or parsers): a BAD_DATA or a message of unknown id is one bad packet,
    bytes still waiting for the rest of a frame at the end of the datagram are one more
    (a truncated frame), every other message is good."""
    dec = reference_dialect.MAVLink(None)
    dec.robust_parsing = True
    msgs = dec.parse_buffer(datagram) or []
    bad = sum(1 for x in msgs if x.get_type() == "BAD_DATA" or x.get_type().startswith("UNKNOWN_"))
    return bad + (1 if dec.buf_len() else 0), len(msgs) - bad


def test_seeded_corpus_flood_while_a_simulated_vehicle_talks_and_an_upload_verifies(tmp_path):
    rng = np.random.default_rng(20240611)
    corpus, expect = build_corpus(rng)
    assert len(corpus) >= 5000
    valid_frames = sum(good for _, good in expect)  # known by construction
    # The bad-packet reference: pymavlink on its own, one datagram at a time, checked first
    # against what each datagram is known to hold.
    ref = [_pymavlink_counts(d) for d in corpus]
    for (bad, good), (want_bad, want_good) in zip(ref, expect):
        assert good == want_good  # nothing built to be bad decodes as a message, and vice versa
        assert bad == want_bad if want_bad is not None else bad >= 1
    ref_bad = sum(bad for bad, _ in ref)
    n_bad = sum(1 for _, good in expect if good == 0)
    assert n_bad <= ref_bad <= 4 * n_bad  # each bad datagram counts once, a random run a few times

    port = free_port_base(1)
    url = f"udpin:127.0.0.1:{port}"
    sent = [0]
    errors: list[BaseException] = []
    upload_done = threading.Event()
    with MavlinkHub([url]) as hub:
        sim = SimThread(scenario_file(tmp_path, 1), speedup=1.0, port_base=port).__enter__()
        try:
            assert 1 in hub.wait_for_vehicles([1], timeout_s=5.0)
            assert wait_until(lambda: hub.vehicle(1).lat is not None, timeout_s=3.0)
            before = hub.link_stats()[url]
            assert before.rx_bad == 0
            sim_link = sim.rt.links[0]

            def flood() -> None:
                import socket
                junk = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
                t_end = time.monotonic() + 60.0
                try:
                    for k, d in enumerate(corpus):
                        if k == 3 * len(corpus) // 4:
                            upload_done.wait(timeout=30.0)  # the upload runs inside the flood
                        # Flow control: at most 64 of ours unread by the hub, so the kernel's
                        # receive buffer never overflows and the counts below are exact.
                        while time.monotonic() < t_end:
                            got = hub.link_stats()[url].rx_datagrams - sim_link.tx_packets
                            if k - got < 64:
                                break
                            time.sleep(0.0005)
                        junk.sendto(d, ("127.0.0.1", port))
                        sent[0] += 1
                        if k % 16 == 15:
                            time.sleep(0.004)  # ~3,000 datagrams/s: a flood that lasts seconds
                except BaseException as exc:  # noqa: BLE001 - surfaced by the test
                    errors.append(exc)
                finally:
                    junk.close()

            # The hub was up before the simulator: it has heard nothing but the vehicle and
            # the corpus, so its totals are compared with the vehicle's own send count.
            flooder = threading.Thread(target=flood, daemon=True)
            flooder.start()
            assert wait_until(lambda: sent[0] >= len(corpus) // 4, timeout_s=30.0)
            x0 = float(sim.world.agent_xy[0, 0])
            items = mission(sim.frame, (100.0, 200.0),
                            [(x0 + 300.0 + 40.0 * k, 200.0 + 25.0 * (k % 7)) for k in range(60)])
            during0 = sent[0]
            r = hub.upload_mission(1, items, verify=True).result(timeout=30.0)
            during = sent[0] - during0
            upload_done.set()
            flooder.join(timeout=60.0)
            assert not flooder.is_alive() and not errors, errors
            assert r.ok and r.verified is True and r.result == "MAV_MISSION_ACCEPTED", r
            assert during > 0  # corpus datagrams went out while the upload ran
            stored = sim.rt.vehicles[0].missions.items(0)
            assert [(it.x, it.y, it.z) for it in stored] == [(i.lat_e7, i.lon_e7, i.alt) for i in items]
            assert sent[0] == len(corpus)
            # Every datagram read (ours and the vehicle's): then the counts are exact.
            assert wait_until(lambda: hub.link_stats()[url].rx_datagrams
                              >= len(corpus) + sim_link.tx_packets - 50, timeout_s=10.0)
            sim.stop()  # the vehicle falls silent: now every count can be compared exactly
            sim_tx = sim_link.tx_packets
            assert wait_until(lambda: hub.link_stats()[url].rx_datagrams == len(corpus) + sim_tx,
                              timeout_s=5.0), (hub.link_stats()[url], len(corpus), sim_tx)
            after = hub.link_stats()[url]
            # exactly what pymavlink alone finds in the corpus, datagram by datagram (the
            # vehicle sent nothing bad) ...
            assert after.rx_bad == ref_bad
            # ... and every vehicle datagram is one message, plus the valid frames we built
            assert after.rx_messages == sim_tx + valid_frames
            # The hub kept its vehicle and only it; nothing raised, the thread is alive.
            assert hub.running and hub.errors == 0
            assert sorted(hub.vehicles()) == [1]
            v = hub.vehicle(1)
            assert (v.link_ok, v.mode, v.armed, v.mavlink_version, v.compid, v.autopilot) == \
                (True, "AUTO", True, 2, 1, m2.MAV_AUTOPILOT_ARDUPILOTMEGA)
            # Descending from 120 m toward the mission's 100 m at 5 m/s: what the hub holds is
            # the simulator's truth within 1.5 s of sinking.
            assert 100.0 - 1e-6 <= v.alt_rel_m <= 120.0 + 1e-6
            assert abs(v.alt_rel_m - sim.world.fleet.alt[0]) < 5.0 * 1.5
            xy = sim.frame.latlon_to_xy(np.array([v.lat, v.lon]))
            assert np.hypot(*(xy - sim.world.agent_xy[0])) < 25.0 * 1.5  # within one 1.5 s of flight
            evs = hub.events()
            assert [e for e in evs if isinstance(e, VehicleDiscovered)] == [VehicleDiscovered(1, url)]
            assert not [e for e in evs if isinstance(e, (LinkLost, DuplicateSysid, Mavlink1Peer))]
        finally:
            if sim.thread.is_alive():
                sim.stop()


# ---------------------------------------------------------------------------------------
# messages addressed to someone else
# ---------------------------------------------------------------------------------------
#: Another GCS (254/190) and another component of ours (255/191).
ELSEWHERE = ((254, 190), (255, 191))


class ChattyVehicle(FakeVehicle):
    """A vehicle that, in the middle of our transfers, also talks to another GCS and to
    another component: before each of its own answers it sends the messages that would
    derail us if we took them (a request for an item out of turn, a final rejection, a
    denied command, a list with another count)."""

    def __init__(self, port: int, **kw) -> None:
        super().__init__(port, **kw)
        self.foreign_sent = 0

    def _foreign(self, msg) -> None:
        self.send(msg)
        self.foreign_sent += 1

    def handle(self, msg) -> None:
        t = msg.get_type()
        if getattr(msg, "target_system", self.sysid) in (0, self.sysid):
            for ts, tc in ELSEWHERE:
                if t == "MISSION_COUNT":
                    self._foreign(m.MAVLink_mission_request_int_message(ts, tc, msg.count - 1, 0))
                    self._foreign(m.MAVLink_mission_ack_message(ts, tc, m.MAV_MISSION_NO_SPACE, 0))
                elif t == "MISSION_ITEM_INT":
                    self._foreign(m.MAVLink_mission_request_int_message(ts, tc, max(0, msg.seq - 1), 0))
                    self._foreign(m.MAVLink_mission_ack_message(ts, tc, m.MAV_MISSION_INVALID_SEQUENCE, 0))
                    self._foreign(m.MAVLink_mission_ack_message(ts, tc, m.MAV_MISSION_ACCEPTED, 0))
                elif t == "MISSION_REQUEST_LIST":
                    self._foreign(m.MAVLink_mission_count_message(ts, tc, 99, 0))
                elif t == "MISSION_REQUEST_INT":
                    self._foreign(m.MAVLink_mission_ack_message(ts, tc, m.MAV_MISSION_ERROR, 0))
                elif t == "COMMAND_LONG":
                    self._foreign(m.MAVLink_command_ack_message(msg.command, m.MAV_RESULT_DENIED, 0, 0, ts, tc))
        super().handle(msg)


def test_messages_for_another_gcs_or_component_do_not_disturb_our_transfers():
    from gcsmav_helpers import ORIGIN
    from planner.geodesy import LocalFrame

    port = free_port_base(1)
    frame = LocalFrame(ORIGIN["lat"], ORIGIN["lon"], 0.0)
    items = mission(frame, (100.0, 400.0), [(300.0 + 150.0 * k, 400.0 + 60.0 * (k % 3)) for k in range(8)])
    with MavlinkHub([f"udpin:127.0.0.1:{port}"]) as hub, ChattyVehicle(port) as fake:
        assert 7 in hub.wait_for_vehicles([7], timeout_s=3.0)
        r = hub.upload_mission(7, items, verify=True).result(timeout=10.0)
        # Taken as ours, the NO_SPACE would end the upload, the out-of-turn requests would
        # be answered, the count of 99 would spoil the verify download.
        assert r.ok and r.verified is True and r.result == "MAV_MISSION_ACCEPTED" and r.retries == 0, r
        assert [x.seq for x in fake.served_items] == list(range(len(items)))
        assert [x.seq for _, x in fake.of_type("MISSION_REQUEST_INT")] == list(range(len(items)))
        got = hub.download_mission(7).result(timeout=5.0)
        assert wire_keys(got) == wire_keys(items)
        for fut in (hub.arm(7), hub.set_mode(7, "AUTO"), hub.mission_start(7)):
            c = fut.result(timeout=5.0)
            assert c.ok and c.result == "MAV_RESULT_ACCEPTED" and c.retries == 0, c
        assert len(fake.of_type("COMMAND_LONG")) == 3 and len(fake.of_type("MISSION_COUNT")) == 1
        # Every one of them was seen and set aside, none was an error.
        assert wait_until(lambda: hub.foreign_messages == fake.foreign_sent, timeout_s=2.0), \
            (hub.foreign_messages, fake.foreign_sent)
        assert fake.foreign_sent == 2 * (2 + 3 * len(items) + 2 + 2 * len(items) + 3)
        assert hub.errors == 0 and hub.bad_packets == 0 and hub.running


# ---------------------------------------------------------------------------------------
# two ground stations, one vehicle
# ---------------------------------------------------------------------------------------
def test_two_ground_stations_upload_to_one_vehicle_at_once(tmp_path):
    """GCS A (255) is the vehicle's destination; GCS B (254) reaches it as an extra peer of
    its link (``udpout`` to the simulator's socket). Both upload at the same moment: the
    vehicle serves one and answers the other DENIED; that one backs off and uploads after."""
    port = free_port_base(1)
    with MavlinkHub([f"udpin:127.0.0.1:{port}"], source_system=255) as hub_a, \
            SimThread(scenario_file(tmp_path, 1), speedup=1.0, port_base=port) as sim:
        assert 1 in hub_a.wait_for_vehicles([1], timeout_s=5.0)
        host, vport = sim.rt.links[0].local_address
        with MavlinkHub([f"udpout:{host}:{vport}"], source_system=254) as hub_b:
            assert 1 in hub_b.wait_for_vehicles([1], timeout_s=5.0)
            missions = {
                "A": mission(sim.frame, (100.0, 200.0), [(600.0 + 80.0 * k, 300.0) for k in range(30)]),
                "B": mission(sim.frame, (100.0, 200.0), [(700.0 + 70.0 * k, 900.0 - 5.0 * k) for k in range(24)]),
            }
            hubs = {"A": hub_a, "B": hub_b}
            server = sim.rt.vehicles[0].missions
            assert server.counters["denied"] == 0 and server.counters["uploads"] == 0
            t0 = time.monotonic()
            futs = {k: hubs[k].upload_mission(1, missions[k], verify=True) for k in ("A", "B")}
            res = {k: f.result(timeout=30.0) for k, f in futs.items()}
            assert time.monotonic() - t0 < 15.0
            assert server.counters["denied"] >= 1 and server.counters["uploads"] == 2, server.counters
            denied = [k for k in res if res[k].retries > 0]
            assert len(denied) == 1, res
            late, early = denied[0], ({"A", "B"} - set(denied)).pop()
            # The one that was denied backed off, uploaded after the other and is verified.
            assert res[late].ok and res[late].verified is True and res[late].result == "MAV_MISSION_ACCEPTED"
            assert res[late].duration_s >= 0.25  # the first back-off
            # The other one finished first: verified, or (if the second upload landed in the
            # middle of its verify download) a clear mismatch; never a hang or an exception.
            assert res[early].result in ("MAV_MISSION_ACCEPTED", "VERIFY_MISMATCH"), res[early]
            assert res[early].ok == (res[early].result == "MAV_MISSION_ACCEPTED")
            # The vehicle holds exactly one of the two missions, intact: the later one.
            for h in hubs.values():
                held = wire_keys(h.download_mission(1).result(timeout=10.0))
                assert [held == wire_keys(missions[k]) for k in ("A", "B")] == [late == "A", late == "B"]
            stored = server.items(0)
            assert [(it.x, it.y) for it in stored] == [(i.lat_e7, i.lon_e7) for i in missions[late]]
            for h in hubs.values():
                assert h.running and h.errors == 0 and h.bad_packets == 0
                assert h.vehicle(1).link_ok and sorted(h.vehicles()) == [1]
                assert h.foreign_messages > 0  # each saw the other's exchange and left it alone


# ---------------------------------------------------------------------------------------
# 30 % packet loss
# ---------------------------------------------------------------------------------------
def test_thirty_percent_packet_loss_every_mission_arrives_intact(tmp_path):
    n = 4
    base = free_port_base(n)
    path = scenario_file(tmp_path, n, extra="[faults]\npacket_loss = 0.3\n")
    urls = [f"udpin:127.0.0.1:{base + 10 * i}" for i in range(n)]
    t0 = time.monotonic()
    with MavlinkHub(urls) as hub, SimThread(path, speedup=1.0, port_base=base) as sim:
        assert sorted(hub.wait_for_vehicles(list(range(1, n + 1)), timeout_s=10.0)) == list(range(1, n + 1))
        missions = {s: mission(sim.frame, (100.0, 200.0 + 300.0 * (s - 1)),
                               [(500.0 + 90.0 * k, 150.0 + 300.0 * (s - 1) + 30.0 * (k % 4)) for k in range(20)])
                    for s in range(1, n + 1)}
        futs = {s: hub.upload_mission(s, items, verify=True) for s, items in missions.items()}
        res = {s: f.result(timeout=45.0) for s, f in futs.items()}
        for s, r in res.items():
            assert r.ok and r.verified is True, r
            assert r.result in ("MAV_MISSION_ACCEPTED", "NO_FINAL_ACK"), r
        # what the GCS re-sent and what the vehicles asked for again
        assert sum(r.retries for r in res.values()) > 0
        assert sum(r.rerequests for r in res.values()) > 0
        for s, items in missions.items():
            # One download gives up after 6 lost exchanges in a row (at 30 % loss each way,
            # about 2 % of them); like the hub's verify, the check tries up to three.
            for attempt in range(3):
                try:
                    got = hub.download_mission(s).result(timeout=30.0)
                    break
                except MissionTransferError:
                    if attempt == 2:
                        raise
            assert wire_keys(got) == wire_keys(items)
            stored = sim.rt.vehicles[s - 1].missions.items(0)
            assert [(it.x, it.y, it.command) for it in stored] == [(i.lat_e7, i.lon_e7, i.command) for i in items]
        # ``sent`` counts the vehicles' datagrams that went out, ``dropped`` the lost ones of
        # both directions, so the share is at least the loss rate.
        dropped, sent = int(sim.rt.dropped.sum()), int(sim.rt.sent.sum())
        assert dropped / (dropped + sent) > 0.25, (dropped, sent)
        assert hub.running and hub.errors == 0 and hub.bad_packets == 0
    assert time.monotonic() - t0 < 60.0
