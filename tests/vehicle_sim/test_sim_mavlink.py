"""Loopback tests against real pymavlink peers on 127.0.0.1 (free ports, bounded waits)."""

from __future__ import annotations

import math
import socket
import time

import numpy as np
import pytest

from vehicle_sim.scenario import load_sim_scenario

from vehicle_sim.mav.mission_server import ITEM_TIMEOUT_S

from sim_mavpeer import (SimThread, command, download, free_port_base, gcs, mavlink, make_loader, upload, wait_msg,
                      wait_vehicle)


@pytest.fixture
def scenario(write_scenario):
    return load_sim_scenario(write_scenario())


def _items_equal(got, loader):
    assert len(got) == loader.count()
    for g in got:
        w = loader.wp(g.seq)
        assert (g.frame, g.command, g.autocontinue) == (w.frame, w.command, w.autocontinue)
        assert (g.x, g.y) == (int(round(w.x * 1e7)), int(round(w.y * 1e7)))
        assert g.z == pytest.approx(w.z)
        assert [g.param1, g.param2, g.param3, g.param4] == [w.param1, w.param2, w.param3, w.param4]


def test_identity_telemetry_and_commands(scenario):
    base = free_port_base(2)
    g0, g1 = gcs(base), gcs(base + 10)
    try:
        with SimThread(scenario, speedup=4.0, port_base=base) as sim:
            hb = wait_vehicle(g0, 1)
            assert hb.autopilot == mavlink.MAV_AUTOPILOT_ARDUPILOTMEGA and hb.custom_mode == 10
            assert hb.base_mode & mavlink.MAV_MODE_FLAG_SAFETY_ARMED
            assert wait_vehicle(g1, 2).get_srcComponent() == 1
            # position matches the world's truth through pymap3d
            gp = wait_msg(g0, "GLOBAL_POSITION_INT", sysid=1)
            frame = scenario.mission.area.origin
            xy = frame.latlon_to_xy(np.array([gp.lat * 1e-7, gp.lon * 1e-7]))
            t_msg = gp.time_boot_ms / 1000.0
            assert t_msg <= sim.world.t + 1e-6
            assert gp.relative_alt == 120000
            # heading 90 at start, flying east at 25 m/s
            assert abs(xy[1] - 400.0) < 200 and xy[0] > 99.0
            # 4 Hz position in simulated time
            stamps = []
            while len(stamps) < 6:
                m = wait_msg(g0, "GLOBAL_POSITION_INT", sysid=1)
                assert m is not None
                stamps.append(m.time_boot_ms)
            assert np.allclose(np.diff(stamps), 250, atol=1)
            assert wait_msg(g0, "ATTITUDE", sysid=1) is not None
            assert wait_msg(g0, "SYS_STATUS", sysid=1) is not None
            # AUTOPILOT_VERSION with the capability bits
            ack = command(g0, 1, mavlink.MAV_CMD_REQUEST_MESSAGE, mavlink.MAVLINK_MSG_ID_AUTOPILOT_VERSION)
            assert ack.result == mavlink.MAV_RESULT_ACCEPTED and ack.target_system == 255 and ack.target_component == 190
            av = wait_msg(g0, "AUTOPILOT_VERSION", sysid=1)
            assert av.capabilities & mavlink.MAV_PROTOCOL_CAPABILITY_MISSION_INT
            assert av.capabilities & mavlink.MAV_PROTOCOL_CAPABILITY_MAVLINK2
            ack = command(g0, 1, mavlink.MAV_CMD_GET_HOME_POSITION)
            assert ack.result == mavlink.MAV_RESULT_ACCEPTED
            home = wait_msg(g0, "HOME_POSITION", sysid=1)
            assert frame.latlon_to_xy(np.array([home.latitude * 1e-7, home.longitude * 1e-7])) == \
                pytest.approx([100.0, 400.0], abs=0.01)
            # unsupported command -> UNSUPPORTED, never silence
            assert command(g0, 1, mavlink.MAV_CMD_DO_SET_SERVO, 5, 1500).result == mavlink.MAV_RESULT_UNSUPPORTED
            # disarm in flight refused unless forced; arm accepted
            assert command(g0, 1, mavlink.MAV_CMD_COMPONENT_ARM_DISARM, 0).result == mavlink.MAV_RESULT_DENIED
            assert command(g0, 1, mavlink.MAV_CMD_COMPONENT_ARM_DISARM, 1).result == mavlink.MAV_RESULT_ACCEPTED
            # mode changes: LOITER, RTL, bad mode
            ack = command(g0, 1, mavlink.MAV_CMD_DO_SET_MODE, mavlink.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED, 12)
            assert ack.result == mavlink.MAV_RESULT_ACCEPTED
            assert wait_msg(g0, "HEARTBEAT", sysid=1, cond=lambda m: m.custom_mode == 12) is not None
            ack = command(g0, 1, mavlink.MAV_CMD_DO_SET_MODE, mavlink.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED, 11)
            assert ack.result == mavlink.MAV_RESULT_ACCEPTED
            ack = command(g0, 1, mavlink.MAV_CMD_DO_SET_MODE, mavlink.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED, 99)
            assert ack.result == mavlink.MAV_RESULT_DENIED
            # a command for vehicle 2 sent to vehicle 1's link is not answered by vehicle 1
            g0.mav.command_long_send(2, 1, mavlink.MAV_CMD_DO_SET_SERVO, 0, 0, 0, 0, 0, 0, 0, 0)
            assert wait_msg(g0, "COMMAND_ACK", timeout=0.6) is None
            # vehicle 2 was not disturbed: still AUTO
            assert wait_msg(g1, "HEARTBEAT", sysid=2, cond=lambda m: m.custom_mode == 10) is not None
    finally:
        g0.close()
        g1.close()


def test_mavwp_upload_download_clear_and_rerequest(scenario):
    base = free_port_base(1)
    g = gcs(base)
    frame = scenario.mission.area.origin
    try:
        with SimThread(scenario, speedup=1.0, port_base=base):
            wait_vehicle(g, 1)
            loader = make_loader(frame, [(600.0, 400.0), (900.0, 900.0), (1500.0, 900.0)], home_xy=(100.0, 400.0))
            ack, requested = upload(g, 1, loader)
            assert ack is not None and ack.type == mavlink.MAV_MISSION_ACCEPTED
            assert requested == [0, 1, 2, 3]
            _items_equal(download(g, 1), loader)
            # an item lost in transit: the vehicle re-requests it after its timeout
            loader2 = make_loader(frame, [(700.0, 500.0)], home_xy=(100.0, 400.0))
            t0 = time.monotonic()
            ack, requested = upload(g, 1, loader2, skip_first_request=True)
            assert ack.type == mavlink.MAV_MISSION_ACCEPTED
            assert requested[:2] == [0, 0] and requested == [0, 0, 1]
            assert time.monotonic() - t0 >= 0.9 * ITEM_TIMEOUT_S
            _items_equal(download(g, 1), loader2)
            # clear: back to the home item only (ArduPilot)
            g.mav.mission_clear_all_send(1, 1, 0)
            ack = wait_msg(g, "MISSION_ACK", sysid=1)
            assert ack.type == mavlink.MAV_MISSION_ACCEPTED
            items = download(g, 1)
            assert len(items) == 1 and items[0].seq == 0
            assert frame.latlon_to_xy(np.array([items[0].x * 1e-7, items[0].y * 1e-7])) == \
                pytest.approx([100.0, 400.0], abs=0.02)
            # fence list is separate and starts empty
            g.mav.mission_request_list_send(1, 1, mavlink.MAV_MISSION_TYPE_FENCE)
            c = wait_msg(g, "MISSION_COUNT", sysid=1, cond=lambda m: m.mission_type == 1)
            assert c.count == 0
    finally:
        g.close()


def test_mission_ack_error_codes_and_second_uploader_denied(scenario):
    base = free_port_base(1)
    g = gcs(base)
    # a second, independent GCS (sysid 254) talking to the same vehicle from another port
    other = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    other.bind(("127.0.0.1", 0))
    other.settimeout(0.2)
    from pymavlink.dialects.v20 import ardupilotmega as ml

    class _W:
        def write(self, b):
            other.sendto(bytes(b), vehicle_addr)

    omav = ml.MAVLink(_W(), srcSystem=254, srcComponent=190)
    frame = scenario.mission.area.origin
    try:
        with SimThread(scenario, speedup=1.0, port_base=base) as sim:
            wait_vehicle(g, 1)
            vehicle_addr = sim.rt.links[0].local_address

            def other_ack(timeout=3.0):
                parser = ml.MAVLink(None)
                deadline = time.monotonic() + timeout
                while time.monotonic() < deadline:
                    try:
                        data = other.recv(65535)
                    except socket.timeout:
                        continue
                    for m in parser.parse_buffer(data) or []:
                        if m.get_type() == "MISSION_ACK" and m.target_system == 254:
                            return m
                return None

            # NO_SPACE
            g.mav.mission_count_send(1, 1, 60000, 0)
            assert wait_msg(g, "MISSION_ACK", sysid=1).type == mavlink.MAV_MISSION_NO_SPACE
            # start an upload from the GCS, then the other system tries: DENIED, GCS unaffected
            g.mav.mission_count_send(1, 1, 2, 0)
            req = wait_msg(g, "MISSION_REQUEST_INT", sysid=1)
            assert req.seq == 0
            omav.mission_count_send(1, 1, 3, 0)
            ack = other_ack()
            assert ack is not None and ack.type == mavlink.MAV_MISSION_DENIED
            loader = make_loader(frame, [(800.0, 800.0)], home_xy=(100.0, 400.0))
            # out of sequence item: INVALID_SEQUENCE, and the transfer goes on
            w = loader.wp(1)
            g.mav.mission_item_int_send(1, 1, 1, w.frame, w.command, 0, 1, 0, 0, 0, 0,
                                        int(w.x * 1e7), int(w.y * 1e7), w.z, 0)
            assert wait_msg(g, "MISSION_ACK", sysid=1).type == mavlink.MAV_MISSION_INVALID_SEQUENCE
            ack, req = upload(g, 1, loader)
            assert ack.type == mavlink.MAV_MISSION_ACCEPTED
            # unsupported frame (LOCAL_NED) aborts the upload
            g.mav.mission_count_send(1, 1, 2, 0)
            assert wait_msg(g, "MISSION_REQUEST_INT", sysid=1).seq == 0
            h = loader.wp(0)
            g.mav.mission_item_int_send(1, 1, 0, h.frame, h.command, 0, 1, 0, 0, 0, 0,
                                        int(h.x * 1e7), int(h.y * 1e7), h.z, 0)
            assert wait_msg(g, "MISSION_REQUEST_INT", sysid=1).seq == 1
            g.mav.mission_item_int_send(1, 1, 1, mavlink.MAV_FRAME_LOCAL_NED, 16, 0, 1, 0, 0, 0, 0, 10, 10, -50, 0)
            assert wait_msg(g, "MISSION_ACK", sysid=1).type == mavlink.MAV_MISSION_UNSUPPORTED_FRAME
            # the previous mission is intact
            _items_equal(download(g, 1), loader)
            # legacy MISSION_ITEM accepted, legacy MISSION_REQUEST answered with MISSION_ITEM
            g.mav.mission_count_send(1, 1, 2, 0)
            for seq in range(2):
                r = wait_msg(g, "MISSION_REQUEST_INT", sysid=1)
                assert r.seq == seq
                w = loader.wp(seq)
                g.mav.mission_item_send(1, 1, seq, w.frame, w.command, 0, 1, 0, 0, 0, 0, w.x, w.y, w.z, 0)
            assert wait_msg(g, "MISSION_ACK", sysid=1).type == mavlink.MAV_MISSION_ACCEPTED
            g.mav.mission_request_send(1, 1, 1, 0)
            it = wait_msg(g, "MISSION_ITEM", sysid=1)
            # float32 on the wire: about 4e-6 degrees of resolution at this latitude
            assert it.seq == 1 and it.x == pytest.approx(loader.wp(1).x, abs=4e-6)
            # unknown mission type
            g.mav.mission_count_send(1, 1, 1, 77)
            assert wait_msg(g, "MISSION_ACK", sysid=1).type == mavlink.MAV_MISSION_UNSUPPORTED
            # garbage datagrams do not hurt
            for junk in (b"", b"\xfd", b"\xfd\x09" + b"\x00" * 40, bytes(range(256)) * 3):
                other.sendto(junk, vehicle_addr)
            assert command(g, 1, mavlink.MAV_CMD_COMPONENT_ARM_DISARM, 1).result == mavlink.MAV_RESULT_ACCEPTED
    finally:
        g.close()
        other.close()


def test_auto_flies_uploaded_mission_and_reports_items_in_order(scenario):
    base = free_port_base(2)
    g = gcs(base)
    frame = scenario.mission.area.origin
    try:
        with SimThread(scenario, speedup=40.0, port_base=base) as sim:
            wait_vehicle(g, 1)
            pts = [(500.0, 400.0), (800.0, 700.0), (1100.0, 700.0)]
            loader = make_loader(frame, pts, home_xy=(100.0, 400.0), loiter_last=True)
            ack, _ = upload(g, 1, loader)
            assert ack.type == mavlink.MAV_MISSION_ACCEPTED
            ack = command(g, 1, mavlink.MAV_CMD_MISSION_START, 0, 0)
            assert ack.result == mavlink.MAV_RESULT_ACCEPTED
            reached, currents = [], []
            last_pos = None
            deadline = time.monotonic() + 20.0
            while len(reached) < 3 and time.monotonic() < deadline:
                m = wait_msg(g, ["MISSION_ITEM_REACHED", "MISSION_CURRENT", "GLOBAL_POSITION_INT"], sysid=1,
                             timeout=1.0)
                if m is None:
                    continue
                if m.get_type() == "GLOBAL_POSITION_INT":
                    last_pos = frame.latlon_to_xy(np.array([m.lat * 1e-7, m.lon * 1e-7]))
                elif m.get_type() == "MISSION_ITEM_REACHED":
                    reached.append(m.seq)
                    # The position report just before it (<= 1/4 s earlier in simulated time, same
                    # socket, so in order) is within the acceptance radius plus 1/4 s of flight.
                    assert math.dist(last_pos, pts[m.seq - 1]) < 50.0 + 25.0 * 0.26
                else:
                    currents.append(m.seq)
            assert reached == [1, 2, 3]
            assert currents[0] >= 1 and sorted(currents) == currents
            # after the loiter item: circles it, current stays on the last item
            m = wait_msg(g, "MISSION_CURRENT", sysid=1)
            assert m.seq == 3
    finally:
        g.close()


def test_mission_replaced_in_flight_keeps_current_index(scenario):
    base = free_port_base(1)
    g = gcs(base)
    frame = scenario.mission.area.origin
    try:
        with SimThread(scenario, speedup=20.0, port_base=base) as sim:
            wait_vehicle(g, 1)
            loader = make_loader(frame, [(500.0, 400.0), (900.0, 1400.0), (1500.0, 1400.0)], home_xy=(100.0, 400.0))
            assert upload(g, 1, loader)[0].type == mavlink.MAV_MISSION_ACCEPTED
            assert command(g, 1, mavlink.MAV_CMD_MISSION_START).result == mavlink.MAV_RESULT_ACCEPTED
            assert wait_msg(g, "MISSION_ITEM_REACHED", sysid=1, timeout=10.0).seq == 1
            assert wait_msg(g, "MISSION_CURRENT", sysid=1, cond=lambda m: m.seq == 2) is not None
            # replace with a new list: index 2 is kept and now means the new item 2
            new = make_loader(frame, [(300.0, 300.0), (400.0, 1800.0), (2500.0, 1800.0)], home_xy=(100.0, 400.0))
            assert upload(g, 1, new)[0].type == mavlink.MAV_MISSION_ACCEPTED
            assert wait_msg(g, "MISSION_CURRENT", sysid=1).seq == 2
            nav = sim.world.navigator
            assert nav.current_seq(0) == 2
            assert tuple(nav.point[0]) == pytest.approx(tuple(frame.latlon_to_xy(
                np.array([new.wp(2).x, new.wp(2).y]))), abs=0.05)
            # until the GCS sets another one
            g.mav.mission_set_current_send(1, 1, 1)
            assert wait_msg(g, "MISSION_CURRENT", sysid=1, cond=lambda m: m.seq == 1) is not None
            assert command(g, 1, mavlink.MAV_CMD_DO_SET_MISSION_CURRENT, 3).result == mavlink.MAV_RESULT_ACCEPTED
            assert nav.current_seq(0) == 3
            assert command(g, 1, mavlink.MAV_CMD_DO_SET_MISSION_CURRENT, 9).result == mavlink.MAV_RESULT_DENIED
    finally:
        g.close()


def test_single_port_mode_routes_by_sysid(scenario):
    base = free_port_base(1)
    g = gcs(base)
    try:
        with SimThread(scenario, speedup=2.0, single_port=("127.0.0.1", base)):
            wait_vehicle(g, 1)
            wait_vehicle(g, 2)
            ack = command(g, 2, mavlink.MAV_CMD_DO_SET_MODE, mavlink.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED, 12)
            assert ack.result == mavlink.MAV_RESULT_ACCEPTED and ack.get_srcSystem() == 2
            assert wait_msg(g, "HEARTBEAT", sysid=2, cond=lambda m: m.custom_mode == 12) is not None
            # vehicle 1 did not change mode and did not answer
            assert wait_msg(g, "HEARTBEAT", sysid=1, cond=lambda m: m.custom_mode == 10) is not None
            g.mav.mission_request_list_send(0, 0, 0)  # broadcast: both answer
            got = set()
            deadline = time.monotonic() + 3
            while len(got) < 2 and time.monotonic() < deadline:
                m = wait_msg(g, "MISSION_COUNT", timeout=1.0)
                if m is not None:
                    got.add(m.get_srcSystem())
            assert got == {1, 2}
    finally:
        g.close()


def test_set_message_interval_changes_stream_rates(scenario):
    base = free_port_base(2)
    g = gcs(base)
    try:
        with SimThread(scenario, speedup=4.0, port_base=base):
            wait_vehicle(g, 1)
            ack = command(g, 1, mavlink.MAV_CMD_SET_MESSAGE_INTERVAL, mavlink.MAVLINK_MSG_ID_GLOBAL_POSITION_INT, 100000)
            assert ack.result == mavlink.MAV_RESULT_ACCEPTED
            ack = command(g, 1, mavlink.MAV_CMD_SET_MESSAGE_INTERVAL, mavlink.MAVLINK_MSG_ID_ATTITUDE, -1)
            assert ack.result == mavlink.MAV_RESULT_ACCEPTED
            # a message the vehicle does not send
            ack = command(g, 1, mavlink.MAV_CMD_SET_MESSAGE_INTERVAL, mavlink.MAVLINK_MSG_ID_RAW_IMU, 100000)
            assert ack.result == mavlink.MAV_RESULT_UNSUPPORTED
            assert command(g, 1, mavlink.MAV_CMD_GET_MESSAGE_INTERVAL,
                           mavlink.MAVLINK_MSG_ID_GLOBAL_POSITION_INT).result == mavlink.MAV_RESULT_ACCEPTED
            mi = wait_msg(g, "MESSAGE_INTERVAL", sysid=1)
            assert (mi.message_id, mi.interval_us) == (33, 100000)
            time.sleep(0.3)
            while g.recv_match(blocking=False) is not None:
                pass
            stamps, attitudes = [], 0
            deadline = time.monotonic() + 1.5
            while time.monotonic() < deadline:
                m = wait_msg(g, ["GLOBAL_POSITION_INT", "ATTITUDE"], sysid=1, timeout=0.3)
                if m is None:
                    continue
                if m.get_type() == "ATTITUDE":
                    attitudes += 1
                else:
                    stamps.append(m.time_boot_ms)
            assert attitudes == 0
            assert len(stamps) > 10 and np.allclose(np.diff(stamps), 100, atol=1)
    finally:
        g.close()


def test_a_waypoints_param2_is_its_own_acceptance_and_zero_leaves_the_turn_distance(scenario):
    # ArduPlane's verify_nav_wp: param2 > 0 replaces the turn distance; 0 keeps it.
    base = free_port_base(1)
    g = gcs(base)
    frame = scenario.mission.area.origin
    try:
        with SimThread(scenario, speedup=20.0, port_base=base) as sim:
            wait_vehicle(g, 1)
            loader = make_loader(frame, [(500.0, 400.0), (800.0, 700.0), (1100.0, 700.0)], home_xy=(100.0, 400.0))
            loader.wp(2).param2 = 30.0
            ack, _ = upload(g, 1, loader)
            assert ack.type == mavlink.MAV_MISSION_ACCEPTED
            assert command(g, 1, mavlink.MAV_CMD_MISSION_START, 0, 0).result == mavlink.MAV_RESULT_ACCEPTED
            deadline = time.monotonic() + 5.0
            while not sim.world.navigator.routes[0] and time.monotonic() < deadline:
                time.sleep(0.05)
            route = sim.world.navigator.routes[0]
            assert [p.seq for p in route] == [1, 2, 3]
            assert [p.acceptance_given for p in route[:2]] == [False, True] and route[1].acceptance_m == 30.0
    finally:
        g.close()
