"""The hub against scripted fake vehicles: retries, rejections, timeouts, bad input."""

from __future__ import annotations

import random
import socket
import time

import pytest

from gcs.mavlink import (DuplicateSysid, Mavlink1Peer, MavlinkHub, MissionTimeouts, MissionTransferError,
                         VehicleDiscovered)
from gcs.mavlink.wire import to_wire

from gcsmav_fakes import FakeVehicle, m
from gcsmav_helpers import ORIGIN, free_port_base, wait_until
from planner.geodesy import LocalFrame

FRAME = LocalFrame(ORIGIN["lat"], ORIGIN["lon"], 0.0)
#: Short timeouts keep the timeout tests quick; the counts and ratios are what is checked.
FAST = MissionTimeouts(transfer_s=0.3, item_s=0.1, backoff_s=0.05, backoff_max_s=0.2, download_window=1)


def _items(n=5):
    from gcs.missions import build_mission
    pts = [[100.0 + 200.0 * k, 400.0 + 50.0 * (k % 2)] for k in range(n)]
    return build_mission(FRAME, pts, alt_m=100.0, acceptance_radius_m=50.0)


def _sent_keys(fake):
    """What the fake stored, in wire units."""
    from gcs.mavlink.wire import from_wire
    return [from_wire(x)[0].key() for x in fake.stored]


def _hub(port, **kw):
    return MavlinkHub([f"udpin:127.0.0.1:{port}"], **kw)


def _counts(fake):
    return [t for t, _ in fake.of_type("MISSION_COUNT")]


def test_denied_then_accepted_is_retried_after_a_back_off():
    port = free_port_base(1)
    items = _items(5)
    with _hub(port) as hub, FakeVehicle(port, count_replies=["deny"]) as fake:
        assert 7 in hub.wait_for_vehicles([7], timeout_s=3.0)
        r = hub.upload_mission(7, items).result(timeout=10.0)
        assert r.ok and r.result == "MAV_MISSION_ACCEPTED" and r.retries == 1
        c = _counts(fake)
        assert len(c) == 2
        assert 0.25 <= c[1] - c[0] < 0.6  # back-off 0.25 s, then MISSION_COUNT again
        assert _sent_keys(fake) == [to_wire(i).key() for i in items]
        assert all(x.mission_type == 0 for _, x in fake.of_type("MISSION_COUNT", "MISSION_ITEM_INT"))


@pytest.mark.parametrize("script,expected", [
    (dict(item_acks={0: m.MAV_MISSION_INVALID_SEQUENCE}), "MAV_MISSION_INVALID_SEQUENCE"),
    (dict(count_replies=["no_space"]), "MAV_MISSION_NO_SPACE"),
    (dict(item_acks={2: m.MAV_MISSION_UNSUPPORTED_FRAME}), "MAV_MISSION_UNSUPPORTED_FRAME"),
    (dict(item_acks={1: m.MAV_MISSION_INVALID_PARAM5_X}), "MAV_MISSION_INVALID_PARAM5_X"),
])
def test_rejections_are_reported_and_not_looped(script, expected):
    port = free_port_base(1)
    with _hub(port, mission_timeouts=FAST) as hub, FakeVehicle(port, **script) as fake:
        assert 7 in hub.wait_for_vehicles([7], timeout_s=3.0)
        t0 = time.monotonic()
        r = hub.upload_mission(7, _items(5)).result(timeout=5.0)
        assert time.monotonic() - t0 < 0.5
        assert not r.ok and r.result == expected and r.retries == 0 and r.error
        time.sleep(1.0)  # longer than every timeout of FAST: nothing more is sent
        assert len(_counts(fake)) == 1
        # items only ever in answer to a request: as many as the fake asked for before its ACK
        if "item_acks" in script:
            assert [x.seq for x in fake.served_items] == list(range(min(script["item_acks"]) + 1))
        else:
            assert fake.served_items == []


def test_vehicle_that_never_answers_times_out_after_bounded_retries():
    port = free_port_base(1)
    with _hub(port, mission_timeouts=FAST) as hub, FakeVehicle(port, count_replies=["silent"] * 10) as fake:
        assert 7 in hub.wait_for_vehicles([7], timeout_s=3.0)
        r = hub.upload_mission(7, _items(3)).result(timeout=10.0)
        assert not r.ok and r.result == "TIMEOUT" and r.retries == FAST.max_retries
        c = _counts(fake)
        assert len(c) == 1 + FAST.max_retries
        gaps = [b - a for a, b in zip(c, c[1:])]
        # A lost answer is re-sent at once after a wait that doubles from item_s up to
        # transfer_s (0.1, 0.2, 0.3, 0.3, 0.3 s here); no back-off on top (that is for DENIED).
        expect = [FAST.first_answer_s(k) for k in range(FAST.max_retries)]
        assert expect == [0.1, 0.2, 0.3, 0.3, 0.3]
        assert all(e - 0.02 <= g <= e + 0.25 for g, e in zip(gaps, expect)), (gaps, expect)
        assert r.duration_s == pytest.approx(sum(expect) + FAST.first_answer_s(FAST.max_retries), abs=0.5)
        time.sleep(0.6)
        assert len(_counts(fake)) == 1 + FAST.max_retries  # and then it stops


def test_items_requested_out_of_order_and_repeated_are_answered():
    port = free_port_base(1)
    items = _items(5)
    order = [0, 3, 1, 2, 2, 4]
    with _hub(port) as hub, FakeVehicle(port, order=order) as fake:
        assert 7 in hub.wait_for_vehicles([7], timeout_s=3.0)
        r = hub.upload_mission(7, items).result(timeout=5.0)
        assert r.ok and r.rerequests == 1 and r.retries == 0
        assert [x.seq for x in fake.served_items] == order
        assert _sent_keys(fake) == [to_wire(i).key() for i in items]


def test_legacy_mission_request_is_answered_with_mission_item_int():
    port = free_port_base(1)
    items = _items(4)
    with _hub(port) as hub, FakeVehicle(port, legacy_requests=True) as fake:
        assert 7 in hub.wait_for_vehicles([7], timeout_s=3.0)
        assert hub.upload_mission(7, items).result(timeout=5.0).ok
        assert [x.get_type() for x in fake.served_items] == ["MISSION_ITEM_INT"] * 4
        assert _sent_keys(fake) == [to_wire(i).key() for i in items]


def test_ack_for_another_gcs_is_ignored():
    port = free_port_base(1)
    items = _items(4)
    with _hub(port) as hub, FakeVehicle(port, foreign_ack=True) as fake:
        assert 7 in hub.wait_for_vehicles([7], timeout_s=3.0)
        r = hub.upload_mission(7, items).result(timeout=5.0)
        assert r.ok and len(fake.served_items) == 4  # did not stop at the ACK meant for GCS 254
        assert hub.foreign_messages >= 1


def test_download_re_requests_a_lost_item_after_the_item_timeout():
    port = free_port_base(1)
    items = _items(4)
    with _hub(port, mission_timeouts=MissionTimeouts(download_window=1)) as hub, \
            FakeVehicle(port, drop_requests={2}) as fake:
        assert 7 in hub.wait_for_vehicles([7], timeout_s=3.0)
        assert hub.upload_mission(7, items).result(timeout=5.0).ok
        t0 = time.monotonic()
        got = hub.download_mission(7).result(timeout=5.0)
        dt = time.monotonic() - t0
        assert [to_wire(i).key() for i in got] == [to_wire(i).key() for i in items]
        reqs = [(t, x.seq) for t, x in fake.of_type("MISSION_REQUEST_INT")]
        seqs = [s for _, s in reqs]
        assert seqs == [0, 1, 2, 2, 3]
        # The item timeout is 0.25 s from the hub's send; the fake stamps each request when
        # it reads it, and reading the first one late shortens the gap it sees (by 0.3 ms,
        # once, in a loaded suite run): 5 ms of that allowed.
        assert 0.245 <= reqs[3][0] - reqs[2][0] < 0.4 and dt < 0.6
        acks = wait_until(lambda: fake.of_type("MISSION_ACK"), timeout_s=1.0)
        assert acks and acks[-1][1].type == m.MAV_MISSION_ACCEPTED


@pytest.mark.parametrize("autopilot, window", [(m.MAV_AUTOPILOT_ARDUPILOTMEGA, 8), (m.MAV_AUTOPILOT_PX4, 1)])
def test_download_window_follows_the_autopilot(autopilot, window):
    """ArduPilot-type vehicles answer every request on its own: 8 in flight, a lost item is
    re-requested while the others arrive. PX4 needs them in order: one at a time."""
    port = free_port_base(1)
    items = _items(12)
    with _hub(port) as hub, FakeVehicle(port, drop_requests={2}, autopilot=autopilot) as fake:
        assert 7 in hub.wait_for_vehicles([7], timeout_s=3.0)
        assert hub.upload_mission(7, items).result(timeout=5.0).ok
        t0 = time.monotonic()
        got = hub.download_mission(7).result(timeout=5.0)
        dt = time.monotonic() - t0
        assert [to_wire(i).key() for i in got] == [to_wire(i).key() for i in items]
        seqs = [x.seq for _, x in fake.of_type("MISSION_REQUEST_INT")]
        assert sorted(seqs) == sorted(list(range(12)) + [2])
        if window == 8:
            assert seqs[:8] == list(range(8)) and seqs.index(2, 3) > 8  # 8 asked before any answer
        else:
            assert seqs == [0, 1, 2, 2] + list(range(3, 12))
        assert 0.25 <= dt < 1.5


def test_download_resumes_after_an_item_exhausts_its_retries():
    port = free_port_base(1)
    items = _items(5)
    with _hub(port, mission_timeouts=FAST) as hub, FakeVehicle(port) as fake:
        assert 7 in hub.wait_for_vehicles([7], timeout_s=3.0)
        assert hub.upload_mission(7, items).result(timeout=5.0).ok
        fake.drop_requests = {3: FAST.max_retries + 1}  # item 3 lost six times in a row
        got = hub.download_mission(7).result(timeout=10.0)
        assert [to_wire(i).key() for i in got] == [to_wire(i).key() for i in items]
        seqs = [x.seq for _, x in fake.of_type("MISSION_REQUEST_INT")]
        assert seqs == [0, 1, 2] + [3] * (FAST.max_retries + 2) + [4]  # items 0-2 not fetched again
        assert len(fake.of_type("MISSION_REQUEST_LIST")) == 2


def test_download_failure_raises_with_the_result():
    port = free_port_base(1)
    with _hub(port, mission_timeouts=FAST) as hub, FakeVehicle(port, drop_requests=set()) as fake:
        assert 7 in hub.wait_for_vehicles([7], timeout_s=3.0)
        fake.stored = []
        fake.handle = lambda msg: None  # deaf from now on
        with pytest.raises(MissionTransferError) as exc:
            hub.download_mission(7).result(timeout=10.0)
        assert exc.value.result.result == "TIMEOUT" and exc.value.result.retries == FAST.max_retries


def test_command_retried_on_lost_ack_and_denied_not_retried():
    port = free_port_base(1)
    script = {m.MAV_CMD_COMPONENT_ARM_DISARM: [None], m.MAV_CMD_MISSION_START: [m.MAV_RESULT_DENIED]}
    with _hub(port) as hub, FakeVehicle(port, command_script=script) as fake:
        assert 7 in hub.wait_for_vehicles([7], timeout_s=3.0)
        c = hub.arm(7).result(timeout=5.0)
        assert c.ok and c.retries == 1
        sends = [x for _, x in fake.of_type("COMMAND_LONG") if x.command == m.MAV_CMD_COMPONENT_ARM_DISARM]
        assert [x.confirmation for x in sends] == [0, 1] and sends[0].param1 == 1.0
        d = hub.mission_start(7).result(timeout=5.0)
        assert not d.ok and d.result == "MAV_RESULT_DENIED" and d.retries == 0
        time.sleep(1.2)
        assert len([x for _, x in fake.of_type("COMMAND_LONG") if x.command == m.MAV_CMD_MISSION_START]) == 1
        mode = hub.set_mode(7, "RTL").result(timeout=5.0)
        assert mode.ok
        cmd = [x for _, x in fake.of_type("COMMAND_LONG") if x.command == m.MAV_CMD_DO_SET_MODE][-1]
        assert (cmd.param1, cmd.param2) == (m.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED, 11)  # ArduPlane RTL


def test_mavlink1_only_peer_is_reported_and_refused():
    port = free_port_base(1)
    with _hub(port, mavlink1_grace_s=1.0) as hub, FakeVehicle(port, sysid=8, version=1):
        assert 8 in hub.wait_for_vehicles([8], timeout_s=3.0)
        ev = wait_until(lambda: [e for e in hub.events() if isinstance(e, Mavlink1Peer)], timeout_s=3.0)
        assert ev and ev[0].sysid == 8 and ev[0].link == f"udpin:127.0.0.1:{port}"
        assert hub.vehicle(8).mavlink_version == 1
        r = hub.upload_mission(8, _items(3)).result(timeout=1.0)
        assert not r.ok and r.result == "MAVLINK1_PEER" and "MAVLink 1" in r.error


def test_garbage_and_bad_crc_do_not_stop_the_hub():
    port = free_port_base(1)
    rng = random.Random(5)
    with _hub(port) as hub:
        junk = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        try:
            enc = m.MAVLink(None, srcSystem=9, srcComponent=1)
            hb = bytearray(m.MAVLink_heartbeat_message(m.MAV_TYPE_FIXED_WING, m.MAV_AUTOPILOT_ARDUPILOTMEGA,
                                                       0, 0, 0, 3).pack(enc))
            bad_crc = bytes(hb[:-1] + bytes([hb[-1] ^ 0xFF]))
            sent = 0
            for k in range(200):
                data = bytes(rng.getrandbits(8) for _ in range(rng.randint(1, 300)))
                if k % 3 == 0:
                    data = b"\xfd" + data  # looks like the start of a MAVLink 2 frame
                junk.sendto(data, ("127.0.0.1", port))
                sent += 1
            for _ in range(20):
                junk.sendto(bad_crc, ("127.0.0.1", port))
                junk.sendto(bytes(hb[:7]), ("127.0.0.1", port))  # truncated
                sent += 2
            assert wait_until(lambda: hub.bad_packets >= sent, timeout_s=3.0), (hub.bad_packets, sent)
            assert hub.running and 9 not in hub.vehicles()
            # a real vehicle on the same port still works
            with FakeVehicle(port, sysid=3) as fake:
                assert 3 in hub.wait_for_vehicles([3], timeout_s=3.0)
                assert hub.upload_mission(3, _items(3)).result(timeout=5.0).ok
                assert len(fake.stored) == 3
            assert hub.errors == 0
        finally:
            junk.close()


def test_other_gcs_and_non_autopilot_components_are_not_vehicles():
    port = free_port_base(1)
    with _hub(port) as hub:
        with FakeVehicle(port, sysid=250, compid=190, mav_type=m.MAV_TYPE_GCS, autopilot=m.MAV_AUTOPILOT_INVALID), \
                FakeVehicle(port, sysid=5, compid=154, mav_type=m.MAV_TYPE_GIMBAL, autopilot=m.MAV_AUTOPILOT_INVALID), \
                FakeVehicle(port, sysid=6, compid=1):
            assert 6 in hub.wait_for_vehicles([6], timeout_s=3.0)
            time.sleep(0.5)
            assert sorted(hub.vehicles()) == [6]
            assert [e for e in hub.events() if isinstance(e, VehicleDiscovered)] == [
                VehicleDiscovered(6, f"udpin:127.0.0.1:{port}")]


def test_duplicate_sysid_from_two_endpoints_is_reported():
    port = free_port_base(1)
    with _hub(port) as hub, FakeVehicle(port, sysid=4), FakeVehicle(port, sysid=4):
        ev = wait_until(lambda: [e for e in hub.events() if isinstance(e, DuplicateSysid)], timeout_s=3.0)
        assert ev and ev[0].sysid == 4 and len(ev[0].links) == 2
        assert all(name.startswith(f"udpin:127.0.0.1:{port} from 127.0.0.1:") for name in ev[0].links)


def test_unknown_vehicle_and_closed_hub_resolve_at_once():
    port = free_port_base(1)
    hub = _hub(port)
    try:
        hub.start()
        r = hub.upload_mission(42, _items(2)).result(timeout=1.0)
        assert not r.ok and r.result == "NOT_CONNECTED"
        with pytest.raises(ValueError):
            hub.upload_mission(42, list(_items(3))[1:])  # not numbered from 0
    finally:
        hub.close()
        hub.close()  # idempotent
    assert hub.arm(1).result(timeout=1.0).result == "CLOSED"
    with pytest.raises(OSError):
        # the port is ours while a hub holds it: a second binder fails loudly
        with _hub(port), _hub(port):
            pass
