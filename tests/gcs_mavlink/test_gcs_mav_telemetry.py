"""Asking a vehicle for telemetry: SET_MESSAGE_INTERVAL per message, REQUEST_DATA_STREAM
where it is refused or never answered, and the hub's per-message ages (scripted vehicle)."""

from __future__ import annotations

import time

import pytest

from gcs.mavlink import CommandTimeouts, MavlinkHub

from gcsmav_fakes import FakeVehicle, m
from gcsmav_helpers import free_port_base, wait_until

WANT = {"GLOBAL_POSITION_INT": 4.0, "ATTITUDE": 4.0, "MISSION_CURRENT": 1.0, "SYS_STATUS": 1.0}
FAST = CommandTimeouts(ack_s=0.1, max_retries=2)


def _request(script, want=WANT):
    port = free_port_base(1)
    with MavlinkHub([f"udpin:127.0.0.1:{port}"], command_timeouts=FAST) as hub, \
            FakeVehicle(port, command_script={m.MAV_CMD_SET_MESSAGE_INTERVAL: script}) as fake:
        assert 7 in hub.wait_for_vehicles([7], timeout_s=3.0)
        r = hub.request_telemetry(7, want).result(timeout=10.0)
        time.sleep(0.3)   # the second REQUEST_DATA_STREAM is 0.1 s after the first
        return r, fake


def test_each_message_gets_its_interval_in_microseconds():
    r, fake = _request([])
    assert r.ok and r.streams == () and set(r.results.values()) == {"MAV_RESULT_ACCEPTED"}
    sent = [x for _, x in fake.of_type("COMMAND_LONG") if x.command == m.MAV_CMD_SET_MESSAGE_INTERVAL]
    assert [(int(x.param1), x.param2) for x in sent] == [
        (m.MAVLINK_MSG_ID_GLOBAL_POSITION_INT, 250000.0), (m.MAVLINK_MSG_ID_ATTITUDE, 250000.0),
        (m.MAVLINK_MSG_ID_MISSION_CURRENT, 1e6), (m.MAVLINK_MSG_ID_SYS_STATUS, 1e6)]
    assert not fake.of_type("REQUEST_DATA_STREAM")


def test_refused_intervals_fall_back_to_their_data_streams():
    # Position accepted; attitude unsupported; mission-current and status denied.
    r, fake = _request([m.MAV_RESULT_ACCEPTED, m.MAV_RESULT_UNSUPPORTED, m.MAV_RESULT_DENIED, m.MAV_RESULT_DENIED])
    assert r.ok
    assert r.results["GLOBAL_POSITION_INT"] == "MAV_RESULT_ACCEPTED"
    assert r.results["ATTITUDE"] == f"MAV_RESULT_UNSUPPORTED -> stream {m.MAV_DATA_STREAM_EXTRA1}"
    assert r.streams == (m.MAV_DATA_STREAM_EXTENDED_STATUS, m.MAV_DATA_STREAM_EXTRA1)
    streams = [(x.req_stream_id, x.req_message_rate, x.start_stop) for _, x in fake.of_type("REQUEST_DATA_STREAM")]
    # Each group once per repeat, at the highest rate wanted of it; twice (nothing acknowledges it).
    assert sorted(streams) == sorted([(m.MAV_DATA_STREAM_EXTENDED_STATUS, 1, 1), (m.MAV_DATA_STREAM_EXTRA1, 4, 1)] * 2)


def test_a_vehicle_that_never_answers_gets_data_streams_after_the_retries():
    r, fake = _request([None] * 20)
    sent = [x for _, x in fake.of_type("COMMAND_LONG") if x.command == m.MAV_CMD_SET_MESSAGE_INTERVAL]
    assert len(sent) == len(WANT) * (FAST.max_retries + 1)
    assert all(v.startswith("TIMEOUT -> stream") for v in r.results.values())
    assert {x.req_stream_id for _, x in fake.of_type("REQUEST_DATA_STREAM")} == \
        {m.MAV_DATA_STREAM_POSITION, m.MAV_DATA_STREAM_EXTRA1, m.MAV_DATA_STREAM_EXTENDED_STATUS}


def test_unknown_messages_and_rates_are_refused_before_sending():
    port = free_port_base(1)
    with MavlinkHub([f"udpin:127.0.0.1:{port}"]) as hub:
        with pytest.raises(ValueError, match="no MAVLink message"):
            hub.request_telemetry(7, {"POSITION_PLEASE": 4.0})
        with pytest.raises(ValueError, match="rate"):
            hub.request_telemetry(7, {"ATTITUDE": 0.0})


def test_message_ages_say_what_the_vehicle_sends():
    port = free_port_base(1)
    with MavlinkHub([f"udpin:127.0.0.1:{port}"]) as hub, FakeVehicle(port) as fake:
        assert 7 in hub.wait_for_vehicles([7], timeout_s=3.0)
        assert "GLOBAL_POSITION_INT" not in hub.message_ages(7)
        fake.send(m.MAVLink_global_position_int_message(0, 332140000, -875440000, 100000, 100000, 0, 0, 0, 9000))
        ages = wait_until(lambda: hub.message_ages(7).get("GLOBAL_POSITION_INT") is not None and hub.message_ages(7),
                          timeout_s=2.0)
        assert ages["GLOBAL_POSITION_INT"] < 1.0 and ages["HEARTBEAT"] < 1.0
        time.sleep(0.5)
        assert hub.message_ages(7)["GLOBAL_POSITION_INT"] >= 0.5
