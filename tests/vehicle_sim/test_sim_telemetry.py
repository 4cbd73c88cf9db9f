"""Telemetry on request: the per-message schedules (``[sim] telemetry``), SET/GET_MESSAGE_INTERVAL
and REQUEST_DATA_STREAM, in process and over real UDP MAVLink (loopback, bounded waits; rates
counted in simulated time from the messages' own timestamps)."""

from __future__ import annotations

import time

import numpy as np
import pytest
from sim_mavpeer import SimThread, command, free_port_base, gcs, mavlink, wait_msg

from vehicle_sim.mav.telemetry import ON_REQUEST, STREAM_GROUPS, STREAMING, TelemetrySchedule
from vehicle_sim.mav.vehicle import DEFAULT_INTERVALS_S, STEP_S
from vehicle_sim.scenario import load_sim_scenario

HB, GPI = mavlink.MAVLINK_MSG_ID_HEARTBEAT, mavlink.MAVLINK_MSG_ID_GLOBAL_POSITION_INT
ATT, SYS = mavlink.MAVLINK_MSG_ID_ATTITUDE, mavlink.MAVLINK_MSG_ID_SYS_STATUS
CUR, GPS = mavlink.MAVLINK_MSG_ID_MISSION_CURRENT, mavlink.MAVLINK_MSG_ID_GPS_RAW_INT
HUD = mavlink.MAVLINK_MSG_ID_VFR_HUD
ON_REQUEST_TOML = '[sim]\ntelemetry = "on-request"\n'
UNSENDABLE = mavlink.MAVLINK_MSG_ID_HIGHRES_IMU   # a message the simulated vehicle never sends


def _schedule(mode=STREAMING):
    return TelemetrySchedule(DEFAULT_INTERVALS_S, step_s=STEP_S, mode=mode, always_on=(HB,))


# -- the schedule --------------------------------------------------------------------------
def test_streaming_schedule_is_every_default_and_on_request_only_the_heartbeat():
    s = _schedule()
    assert s.interval_steps == {k: round(v / STEP_S) for k, v in DEFAULT_INTERVALS_S.items()}
    assert s.interval_steps[GPI] == 25 and s.interval_steps[HUD] == 100 and s.interval_steps[GPS] == 100
    assert s.due(0) == list(DEFAULT_INTERVALS_S) and s.due(1) == [] and s.due(25) == [GPI, ATT]
    assert s.next_due_step() == 50
    r = _schedule(ON_REQUEST)
    assert {k for k, n in r.interval_steps.items() if n} == {HB} and r.due(0) == [HB]
    assert r.interval_us(GPI) == -1 and r.interval_us(HB) == 1_000_000 and r.interval_us(UNSENDABLE) is None
    with pytest.raises(ValueError):
        TelemetrySchedule(DEFAULT_INTERVALS_S, step_s=STEP_S, mode="push")
    with pytest.raises(ValueError):
        TelemetrySchedule({HB: 0.0}, step_s=STEP_S)


def test_set_interval_and_data_stream_requests_set_rates_and_the_latest_wins():
    s = _schedule(ON_REQUEST)
    assert s.due(0) == [HB]
    assert s.set_interval(GPI, 200_000) and s.interval_steps[GPI] == 20 and s.changed
    assert s.due(1007) == [HB, GPI] and s.next_due[GPI] == 1027   # due at once, then every interval
    assert s.set_interval(GPI, 0) and s.interval_us(GPI) == 250_000   # its default
    assert s.set_interval(GPI, -1) and s.interval_us(GPI) == -1
    assert s.set_interval(GPI, 1) and s.interval_steps[GPI] == 1   # at most one per step
    assert not s.set_interval(UNSENDABLE, 100_000) and not s.set_interval(GPI, float("nan"))
    # A group: every message of it the vehicle may send (NAV_CONTROLLER_OUTPUT is in
    # ArduPilot's group, never sent here).
    ext = mavlink.MAV_DATA_STREAM_EXTENDED_STATUS
    got = s.request_data_stream(ext, 2, True)
    assert got == [m for m in STREAM_GROUPS[ext] if m in DEFAULT_INTERVALS_S] and {SYS, CUR, GPS} <= set(got)
    assert mavlink.MAVLINK_MSG_ID_NAV_CONTROLLER_OUTPUT not in got
    assert [s.interval_us(m) for m in (SYS, CUR, GPS)] == [500_000] * 3
    assert s.request_data_stream(mavlink.MAV_DATA_STREAM_POSITION, 10, True) == [GPI] and s.interval_us(GPI) == 100_000
    assert s.request_data_stream(mavlink.MAV_DATA_STREAM_EXTRA1, 4, True) == [ATT]
    assert s.request_data_stream(mavlink.MAV_DATA_STREAM_EXTRA2, 4, True) == [HUD]
    assert s.request_data_stream(mavlink.MAV_DATA_STREAM_EXTRA2, 4, False) == [HUD] and s.interval_us(HUD) == -1
    assert s.request_data_stream(mavlink.MAV_DATA_STREAM_EXTRA1, 0, True) == [ATT] and s.interval_us(ATT) == -1
    assert s.request_data_stream(99, 4, True) == []
    assert s.set_interval(GPI, 1_000_000) and s.interval_us(GPI) == 1_000_000   # the latest request wins
    s.request_data_stream(mavlink.MAV_DATA_STREAM_ALL, 1, False)
    assert {k for k, n in s.interval_steps.items() if n} == {HB}   # HEARTBEAT and HOME are in no group
    assert set(STREAM_GROUPS[mavlink.MAV_DATA_STREAM_EXTENDED_STATUS]) >= {SYS, CUR, GPS}


def test_a_new_default_moves_a_streaming_message_but_does_not_start_one_off():
    s = _schedule()
    s.set_default(GPI, 0.1)
    assert s.interval_us(GPI) == 100_000
    r = _schedule(ON_REQUEST)
    r.set_default(GPI, 0.1)
    assert r.interval_us(GPI) == -1 and r.set_interval(GPI, 0) and r.interval_us(GPI) == 100_000
    with pytest.raises(ValueError):
        r.set_default(GPI, -1.0)


# -- over UDP ------------------------------------------------------------------------------
def _collect(conn, sysid, seconds_sim, sim, *, types=None):
    """Every message from ``sysid`` during the next ``seconds_sim`` of simulated time (bounded
    in count and wall time too)."""
    t_end = sim.world.t + seconds_sim
    deadline = time.monotonic() + 10.0
    out = []
    for _ in range(20000):
        if sim.world.t >= t_end or time.monotonic() > deadline:
            break
        m = conn.recv_match(type=types, blocking=True, timeout=0.1)
        if m is not None and m.get_srcSystem() == sysid and m.get_type() != "BAD_DATA":
            out.append(m)
    return out


def _drain(conn):
    for _ in range(100000):
        if conn.recv_match(blocking=False) is None:
            return


def _stamps(msgs, kind):
    if kind == "GPS_RAW_INT":
        return np.array([m.time_usec / 1000.0 for m in msgs if m.get_type() == kind])
    return np.array([m.time_boot_ms for m in msgs if m.get_type() == kind], dtype=float)


def test_on_request_sends_only_heartbeats_until_asked_then_what_is_asked_at_that_rate(write_scenario):
    sc = load_sim_scenario(write_scenario(ON_REQUEST_TOML))
    base = free_port_base(2)
    g = gcs(base)
    try:
        with SimThread(sc, speedup=5.0, port_base=base) as sim:
            assert wait_msg(g, "HEARTBEAT", sysid=1) is not None
            quiet = _collect(g, 1, 3.0, sim)
            assert quiet and {m.get_type() for m in quiet} == {"HEARTBEAT"}
            assert 2 <= len(quiet) <= 5   # 1 Hz of simulated time (and once per wall second)
            # Answers still come: a parameter read, a command.
            g.mav.param_request_read_send(1, 1, b"WP_RADIUS", -1)
            assert wait_msg(g, "PARAM_VALUE", sysid=1).param_id == "WP_RADIUS"
            ack = command(g, 1, mavlink.MAV_CMD_SET_MESSAGE_INTERVAL, GPI, 200_000)
            assert ack.result == mavlink.MAV_RESULT_ACCEPTED
            assert command(g, 1, mavlink.MAV_CMD_SET_MESSAGE_INTERVAL, UNSENDABLE,
                           100_000).result == mavlink.MAV_RESULT_UNSUPPORTED
            assert command(g, 1, mavlink.MAV_CMD_GET_MESSAGE_INTERVAL, GPI).result == mavlink.MAV_RESULT_ACCEPTED
            mi = wait_msg(g, "MESSAGE_INTERVAL", sysid=1)
            assert (mi.message_id, mi.interval_us) == (GPI, 200_000)
            assert command(g, 1, mavlink.MAV_CMD_GET_MESSAGE_INTERVAL, ATT).result == mavlink.MAV_RESULT_ACCEPTED
            assert wait_msg(g, "MESSAGE_INTERVAL", sysid=1, cond=lambda m: m.message_id == ATT).interval_us == -1
            msgs = _collect(g, 1, 4.0, sim)
            assert {m.get_type() for m in msgs} == {"HEARTBEAT", "GLOBAL_POSITION_INT"}
            st = _stamps(msgs, "GLOBAL_POSITION_INT")
            span = (st[-1] - st[0]) / 1000.0
            assert span >= 3.0 and len(st) == pytest.approx(span / 0.2 + 1, abs=1)
            assert np.allclose(np.diff(st), 200, atol=1)
            # -1 stops it.
            assert command(g, 1, mavlink.MAV_CMD_SET_MESSAGE_INTERVAL, GPI, -1).result == mavlink.MAV_RESULT_ACCEPTED
            time.sleep(0.1)
            _drain(g)
            assert {m.get_type() for m in _collect(g, 1, 2.0, sim)} == {"HEARTBEAT"}
    finally:
        g.close()


def test_request_data_stream_brings_its_group_on_request_and_changes_rates_when_streaming(write_scenario):
    base = free_port_base(2)
    g = gcs(base)
    try:
        with SimThread(load_sim_scenario(write_scenario(ON_REQUEST_TOML)), speedup=5.0, port_base=base) as sim:
            assert wait_msg(g, "HEARTBEAT", sysid=1) is not None
            g.mav.request_data_stream_send(1, 1, mavlink.MAV_DATA_STREAM_EXTENDED_STATUS, 2, 1)
            g.mav.request_data_stream_send(1, 1, mavlink.MAV_DATA_STREAM_EXTRA2, 4, 1)
            msgs = _collect(g, 1, 4.0, sim)
            kinds = {m.get_type() for m in msgs}
            assert kinds == {"HEARTBEAT", "SYS_STATUS", "MISSION_CURRENT", "GPS_RAW_INT", "VFR_HUD"}
            assert not any(m.get_type() == "COMMAND_ACK" for m in msgs)   # no reply, as ArduPilot
            gps = _stamps(msgs, "GPS_RAW_INT")
            assert len(gps) >= 6 and np.allclose(np.diff(gps), 500, atol=1)
            assert sum(m.get_type() == "MISSION_CURRENT" for m in msgs) == pytest.approx(len(gps), abs=1)
            assert sum(m.get_type() == "VFR_HUD" for m in msgs) == pytest.approx(4 * len(gps) / 2, abs=3)
            hud = [m for m in msgs if m.get_type() == "VFR_HUD"]
            assert hud[-1].airspeed == pytest.approx(25.0) and hud[-1].alt == pytest.approx(120.0, abs=0.01)
            fix = [m for m in msgs if m.get_type() == "GPS_RAW_INT"][-1]
            assert (fix.fix_type, fix.satellites_visible) == (3, 12)   # airborne: fixed from the start
            g.mav.request_data_stream_send(1, 1, mavlink.MAV_DATA_STREAM_ALL, 0, 0)
            time.sleep(0.1)
            _drain(g)
            assert {m.get_type() for m in _collect(g, 1, 2.0, sim)} == {"HEARTBEAT"}
        # Streaming (the default): every stream from the start; a group request changes its rate.
        with SimThread(load_sim_scenario(write_scenario()), speedup=5.0, port_base=base) as sim:
            assert wait_msg(g, "HEARTBEAT", sysid=1) is not None
            msgs = _collect(g, 1, 3.0, sim)
            assert {m.get_type() for m in msgs} >= {"HEARTBEAT", "GLOBAL_POSITION_INT", "ATTITUDE", "SYS_STATUS",
                                                    "MISSION_CURRENT", "GPS_RAW_INT", "VFR_HUD"}
            g.mav.request_data_stream_send(1, 1, mavlink.MAV_DATA_STREAM_POSITION, 10, 1)
            g.mav.request_data_stream_send(1, 1, mavlink.MAV_DATA_STREAM_EXTRA1, 4, 0)
            time.sleep(0.1)
            _drain(g)
            msgs = _collect(g, 1, 3.0, sim, types=["GLOBAL_POSITION_INT", "ATTITUDE"])
            st = _stamps(msgs, "GLOBAL_POSITION_INT")
            assert len(st) >= 20 and np.allclose(np.diff(st), 100, atol=1)
            assert not any(m.get_type() == "ATTITUDE" for m in msgs)
    finally:
        g.close()
