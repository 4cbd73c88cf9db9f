"""The battery: consumption against its closed form, the voltage curve, ArduPilot's
failsafe levels, what SYS_STATUS and BATTERY_STATUS report, and the low-battery failsafe
over UDP loopback (a pymavlink GCS watches one vehicle warn and return, another only warn).

Deterministic where no socket is involved; the loopback tests bind 127.0.0.1, wait a
bounded time for every message and end their simulator.
"""

from __future__ import annotations

import time

import numpy as np
import pytest
from pymavlink.dialects.v20 import ardupilotmega as ml
from sim_mavpeer import SimThread, free_port_base, gcs, mavlink, wait_msg, wait_vehicle

from planner.schema import ScenarioError
from vehicle_sim.battery import (
    CRUISE_CURRENT_A,
    EMPTY_V,
    FULL_V,
    LEVEL_CRITICAL,
    LEVEL_LOW,
    LEVEL_NONE,
    Battery,
    energy_j,
    remaining_pct,
    voltage,
)
from vehicle_sim.mav.vehicle import Vehicle
from vehicle_sim.scenario import load_sim_scenario
from vehicle_sim.world import World

SEV_CRITICAL = ml.MAV_SEVERITY_CRITICAL


def _agent_table(agent, **keys) -> str:
    body = "".join(f"{k} = {v}\n" for k, v in keys.items())
    return f"[[sim.agents]]\nagent = {agent}\n{body}"


def _params_table(agent, **keys) -> str:
    body = "".join(f"{k} = {v}\n" for k, v in keys.items())
    return f"[[sim.vehicle_params]]\nagent = {agent}\n{body}"


def _vehicle(world, index=0):
    out = []
    dec = ml.MAVLink(None)
    v = Vehicle(index, world, lambda data: out.extend(dec.parse_buffer(data) or []),
                frame=world.scenario.mission.area.origin)
    return v, out


def _of(out, kind):
    return [m for m in out if m.get_type() == kind]


# -- the model -------------------------------------------------------------------------------
def test_consumption_is_current_times_time_over_3_6(write_scenario):
    sc = load_sim_scenario(write_scenario("[sim]\nbattery_current_a = 12.5\n" + _agent_table(1, battery_used_mah=100)
                                          + '[faults]\nevents = [ { t = 50.0, kind = "kill", agent = 0 } ]\n'))
    w = World(sc, sensor=False)
    assert w.autopilot.battery.used_mah.tolist() == [0.0, 100.0]
    for t in (10.0, 49.99, 123.45, 300.0):
        w.run_until(t)
        flown = np.array([min(t, 50.0), t])          # agent 0 is killed at 50 s: it draws no more
        np.testing.assert_allclose(w.autopilot.battery.used_mah, [0.0, 100.0] + 12.5 * flown / 3.6, rtol=1e-12)
    # the default current
    w = World(load_sim_scenario(write_scenario()), sensor=False)
    w.run_until(36.0)
    assert w.autopilot.battery.used_mah[0] == pytest.approx(CRUISE_CURRENT_A * 10.0, rel=1e-12)   # 150 mAh


def test_voltage_curve_endpoints_remaining_and_energy():
    assert (FULL_V, EMPTY_V) == (pytest.approx(12.6), pytest.approx(10.5))
    np.testing.assert_allclose(voltage([0.0, 1650.0, 3300.0, 5000.0], 3300.0), [12.6, 11.55, 10.5, 10.5])
    assert float(voltage(500.0, 0.0)) == pytest.approx(12.6)    # no capacity: nothing to go by
    assert remaining_pct([0.0, 1.0, 1650.0, 3299.0, 3300.0, 4000.0], 3300.0).tolist() == [100, 99, 50, 0, 0, 0]
    assert int(remaining_pct(10.0, 0.0)) == -1
    # energy: the integral of V over the charge (trapezoids on a fine grid)
    q = np.linspace(0.0, 4000.0, 400001)
    v = voltage(q, 3300.0)
    numeric = 3.6 * np.concatenate([[0.0], np.cumsum(0.5 * (v[1:] + v[:-1]) * np.diff(q))])
    for used in (0.0, 1000.0, 3300.0, 4000.0):
        k = int(round(used / 0.01))
        assert float(energy_j(used, 3300.0)) == pytest.approx(numeric[k], rel=1e-6)
    # a full 3S 3300 mAh pack: 3.3 Ah x 11.55 V mean = 38.1 Wh
    assert float(energy_j(3300.0, 3300.0)) / 3600.0 == pytest.approx(3.3 * 11.55)
    # the per-vehicle report's plain-float path is the same curve
    b = Battery([0.0, 1000.0, 3000.0, 0.0], [3300.0, 3300.0, 3300.0, 0.0], dt=0.01)
    b.steps[:] = [0, 36000, 72000, 1000]          # 0, 360, 720 and 10 s at 15 A
    for i in range(4):
        used, volts, energy = b.one(i)
        assert used == pytest.approx(float(b.used_mah[i]), rel=1e-12)
        assert volts == pytest.approx(float(b.volts[i]), rel=1e-12)
        assert energy == pytest.approx(float(energy_j(used, b.pack_mah[i])), rel=1e-12)


def test_failsafe_levels_rise_once_with_the_voltage_timer():
    b = Battery([0.0, 0.0, 0.0], [3300.0] * 3, dt=0.01)
    n = 3
    cap = np.full(n, 3300.0)
    z = np.zeros(n)

    def check(step, used, **kw):
        b.used0[:] = used
        args = {"low_mah": z, "low_v": z, "crt_mah": z, "crt_v": z, **kw}
        return b.check(step, np.arange(n), cap, np.array([True, True, False]), args["low_mah"], args["low_v"],
                       args["crt_mah"], args["crt_v"])

    low = np.full(n, 1000.0)
    crt = np.full(n, 400.0)
    # remaining 1100: nothing; 900: low (not the voltage-only monitor, #2); 300: critical
    assert check(0, 2200.0, low_mah=low, crt_mah=crt) == []
    assert check(10, 2400.0, low_mah=low, crt_mah=crt) == [(0, LEVEL_LOW), (1, LEVEL_LOW)]
    assert check(20, 2400.0, low_mah=low, crt_mah=crt) == []                       # once
    assert check(30, 3000.0, low_mah=low, crt_mah=crt) == [(0, LEVEL_CRITICAL), (1, LEVEL_CRITICAL)]
    assert check(40, 2000.0, low_mah=low, crt_mah=crt) == [] and b.level.tolist() == [2, 2, 0]   # never falls
    # the voltage rule: below for more than 10 s (1000 steps), as ArduPilot's BATT_LOW_TIMER
    b = Battery([0.0] * 3, [3300.0] * 3, dt=0.01)
    lv = np.full(n, 11.0)                      # 11 V after 2514 mAh
    assert check(0, 2600.0, low_v=lv) == []
    assert check(1000, 2600.0, low_v=lv) == []                                     # exactly 10 s: not yet
    assert check(1010, 2600.0, low_v=lv) == [(0, LEVEL_LOW), (1, LEVEL_LOW), (2, LEVEL_LOW)]
    b = Battery([0.0] * 3, [3300.0] * 3, dt=0.01)
    assert check(0, 2600.0, low_v=lv) == [] and check(500, 2000.0, low_v=lv) == []   # back above: the timer restarts
    assert check(600, 2600.0, low_v=lv) == [] and check(1610, 2600.0, low_v=lv) != []
    # straight to critical: no low level on the way
    b = Battery([0.0] * 3, [3300.0] * 3, dt=0.01)
    assert check(0, 3200.0, low_mah=low, crt_mah=crt) == [(0, LEVEL_CRITICAL), (1, LEVEL_CRITICAL)]
    assert b.level.tolist() == [LEVEL_CRITICAL, LEVEL_CRITICAL, LEVEL_NONE]


def test_scenario_keys_are_checked(write_scenario):
    sc = load_sim_scenario(write_scenario(_agent_table(0, battery_used_mah=2800.5)))
    assert sc.sim.agent(0).battery_used_mah == 2800.5 and sc.sim.agent(1).battery_used_mah == 0.0
    assert sc.sim.battery_current_a == CRUISE_CURRENT_A
    bad = {
        _agent_table(0, battery_used_mah=-1): "sim.agents[0].battery_used_mah",
        _agent_table(0, battery_used_mah='"half"'): "sim.agents[0].battery_used_mah",
        "[sim]\nbattery_current_a = -2\n": "sim.battery_current_a",
        "[sim]\nbattery_current_a = 5000\n": "sim.battery_current_a",
    }
    for text, key in bad.items():
        with pytest.raises(ScenarioError) as exc:
            load_sim_scenario(write_scenario(text, name="bad.toml"))
        assert exc.value.key == key, (text, str(exc.value))


# -- what the vehicle reports, in process ------------------------------------------------------
def test_sys_status_and_battery_status_report_the_pack(write_scenario):
    sc = load_sim_scenario(write_scenario(_agent_table(0, battery_used_mah=1650) + _params_table(1, BATT_MONITOR=0)))
    w = World(sc, sensor=False)
    v, out = _vehicle(w)
    v2, out2 = _vehicle(w, 1)
    w.run_until(36.0)                                  # 150 mAh more
    v.send_sys_status()
    v.send_battery_status()
    s, (b,) = _of(out, "SYS_STATUS")[-1], _of(out, "BATTERY_STATUS")
    batt = ml.MAV_SYS_STATUS_SENSOR_BATTERY
    volts = 12.6 - 2.1 * 1800.0 / 3300.0
    assert s.voltage_battery == round(volts * 1000) and s.current_battery == 1500 and s.battery_remaining == 45
    assert s.onboard_control_sensors_present & batt and s.onboard_control_sensors_enabled & batt
    assert s.onboard_control_sensors_health & batt
    assert b.id == 0 and b.voltages[0] == round(volts * 1000) and list(b.voltages[1:]) == [65535] * 9
    assert (b.current_battery, b.current_consumed, b.battery_remaining) == (1500, 1800, 45)
    assert b.energy_consumed == round(float(energy_j(1800.0, 3300.0)) / 100.0)
    assert b.charge_state == ml.MAV_BATTERY_CHARGE_STATE_OK
    # BATT_MONITOR 0: no battery at all
    v2.send_sys_status()
    v2.send_battery_status()
    s2 = _of(out2, "SYS_STATUS")[-1]
    assert (s2.voltage_battery, s2.current_battery, s2.battery_remaining) == (65535, -1, -1)
    assert not s2.onboard_control_sensors_present & batt and _of(out2, "BATTERY_STATUS") == []
    # BATT_MONITOR 3 (voltage only): the voltage, no current, charge or remaining
    w.set_parameter(1, "BATT_MONITOR", 3)
    v2.send_sys_status()
    v2.send_battery_status()
    s2, (b2,) = _of(out2, "SYS_STATUS")[-1], _of(out2, "BATTERY_STATUS")
    assert s2.voltage_battery == round((12.6 - 2.1 * 150.0 / 3300.0) * 1000) and s2.current_battery == -1
    assert (b2.current_consumed, b2.energy_consumed, b2.battery_remaining, b2.current_battery) == (-1, -1, -1, -1)
    # used up: reported empty at 0 %, and it keeps flying (there is no crash model)
    w.run_until(36.0 + 1500.0 * 3.6 / 15.0 + 30.0)
    xy = w.agent_xy[0].copy()
    v.send_sys_status()
    s = _of(out, "SYS_STATUS")[-1]
    assert (s.voltage_battery, s.battery_remaining) == (10500, 0)
    w.run_until(w.t + 5.0)
    assert np.hypot(*(w.agent_xy[0] - xy)) > 100.0


def test_low_failsafe_in_process_at_the_right_step_warn_only_and_other_actions(write_scenario):
    # 2747 mAh used: below 500 mAh left after 53 mAh more, 12.72 s at 15 A; the 10 Hz check at 12.8 s
    sc = load_sim_scenario(write_scenario(
        _agent_table(0, battery_used_mah=2747) + _agent_table(1, battery_used_mah=2747)
        + _params_table(0, BATT_LOW_MAH=500, BATT_FS_LOW_ACT=1, BATT_CRT_MAH=200, BATT_FS_CRT_ACT=2)
        + _params_table(1, BATT_LOW_MAH=500, BATT_FS_LOW_ACT=0)))
    w = World(sc, sensor=False)
    v, out = _vehicle(w)
    v2, out2 = _vehicle(w, 1)
    w.run_until(12.79)
    assert _of(out, "STATUSTEXT") == [] and v.mode == 10
    w.run_until(12.8)
    (text,) = _of(out, "STATUSTEXT")
    assert (text.severity, text.text) == (SEV_CRITICAL, "Battery 1 is low 10.82V used 2800 mAh")
    assert v.mode == 11 and _of(out, "HEARTBEAT")[-1].custom_mode == 11
    (text2,) = _of(out2, "STATUSTEXT")
    assert text2.text == "Battery 1 is low 10.82V used 2800 mAh" and v2.mode == 10        # warn only
    v.send_sys_status()
    v.send_battery_status()
    assert not _of(out, "SYS_STATUS")[-1].onboard_control_sensors_health & ml.MAV_SYS_STATUS_SENSOR_BATTERY
    assert _of(out, "BATTERY_STATUS")[-1].charge_state == ml.MAV_BATTERY_CHARGE_STATE_LOW
    # critical (200 mAh left) 72 s later: BATT_FS_CRT_ACT 2 (land) is flown as RTL, and said
    out.clear()
    w.run_until(12.8 + 300.0 * 3.6 / 15.0 + 0.2)
    texts = [(m.severity, m.text) for m in _of(out, "STATUSTEXT")]
    assert texts[0][1].startswith("Battery 1 is critical ") and texts[0][1].endswith("used 3100 mAh")
    assert texts[1] == (ml.MAV_SEVERITY_WARNING, "BATT_FS_CRT_ACT 2 not simulated: RTL")
    assert len(texts) == 2 and v.mode == 11                                 # already RTL: stays
    events = w.safety_summary()["autopilot_events"]
    assert [(e["agent"], e["t"], e["mode"]) for e in events] == [(0, 12.8, "RTL"), (1, 12.8, None), (0, 84.8, "RTL")]


def test_a_reboot_forgets_the_failsafe_level_not_the_charge(write_scenario):
    sc = load_sim_scenario(write_scenario(
        _agent_table(0, battery_used_mah=2900) + _params_table(0, BATT_LOW_MAH=500, BATT_FS_LOW_ACT=1)
        + '[faults]\nevents = [ { t = 5.0, kind = "reboot", agent = 0, down_s = 3.0 } ]\n'))
    w = World(sc, sensor=False)                     # the world alone flies the action
    w.run_until(1.0)
    assert w.autopilot.battery.level[0] == LEVEL_LOW and w.navigator.routes[0][0].seq == -1   # RTL
    w.run_until(8.0)
    assert w.autopilot.battery.used_mah[0] == pytest.approx(2900 + 15 * 8.0 / 3.6)
    w.run_until(8.1)
    assert w.autopilot.battery.level[0] == LEVEL_LOW                     # found again at once
    assert [e["t"] for e in w.safety_summary()["autopilot_events"]] == [0.1, 8.0]


# -- over UDP loopback -------------------------------------------------------------------------
def test_low_battery_failsafe_over_udp_rtl_and_warn_only(write_scenario):
    sc = load_sim_scenario(write_scenario(
        _agent_table(0, battery_used_mah=2747) + _agent_table(1, battery_used_mah=2747)
        + _params_table(0, BATT_LOW_MAH=500, BATT_FS_LOW_ACT=1) + _params_table(1, BATT_LOW_MAH=500)))
    base = free_port_base(2)
    g0, g1 = gcs(base), gcs(base + 10)
    texts: dict[int, list] = {1: [], 2: []}
    modes: dict[int, list] = {1: [], 2: []}
    batts: dict[int, list] = {1: [], 2: []}
    try:
        with SimThread(sc, speedup=10.0, port_base=base) as sim:
            deadline = time.monotonic() + 10.0
            while time.monotonic() < deadline and not (modes[1][-2:] == [11, 11] and len(modes[2]) > 8):
                for g in (g0, g1):
                    for _ in range(200):    # read both as they come: an unread socket drops what follows
                        m = g.recv_match(blocking=False)
                        if m is None:
                            break
                        s = m.get_srcSystem()
                        if m.get_type() == "STATUSTEXT":
                            texts[s].append((m.severity, m.text))
                        elif m.get_type() == "HEARTBEAT" and m.type == mavlink.MAV_TYPE_FIXED_WING and texts[s]:
                            modes[s].append(m.custom_mode)
                        elif m.get_type() == "BATTERY_STATUS":
                            batts[s].append(m)
                time.sleep(0.005)
            assert texts[1] == [(SEV_CRITICAL, "Battery 1 is low 10.82V used 2800 mAh")]
            assert texts[2] == [(SEV_CRITICAL, "Battery 1 is low 10.82V used 2800 mAh")]
            assert modes[1][-1] == 11 and set(modes[2]) == {10}           # RTL; warn only (BATT_FS_LOW_ACT 0)
            events = sim.world.safety_summary()["autopilot_events"]
            assert [(e["agent"], e["t"], e["mode"]) for e in events] == [(0, 12.8, "RTL"), (1, 12.8, None)]
            # BATTERY_STATUS at 1 Hz: charge used rising by 15 A x 1 s = 4.17 mAh a message, LOW after
            used = [m.current_consumed for m in batts[1]]
            assert len(used) >= 5 and all(3 <= b - a <= 5 for a, b in zip(used, used[1:]))
            assert batts[1][-1].charge_state == mavlink.MAV_BATTERY_CHARGE_STATE_LOW
            assert all(m.current_battery == 1500 for m in batts[1])
            assert all(abs(m.battery_remaining - 100.0 * (3300 - m.current_consumed) / 3300) <= 1 for m in batts[1])
    finally:
        g0.close()
        g1.close()


def test_battery_monitor_0_reports_no_battery_over_udp(write_scenario):
    sc = load_sim_scenario(write_scenario(_params_table(1, BATT_MONITOR=0)))
    base = free_port_base(2)
    g0, g1 = gcs(base), gcs(base + 10)
    try:
        with SimThread(sc, speedup=4.0, port_base=base):
            wait_vehicle(g0, 1)
            wait_vehicle(g1, 2)
            b = wait_msg(g0, "BATTERY_STATUS", sysid=1)
            assert b is not None and b.voltages[0] > 12000 and b.charge_state == mavlink.MAV_BATTERY_CHARGE_STATE_OK
            ss = wait_msg(g0, "SYS_STATUS", sysid=1)
            assert ss.onboard_control_sensors_present & mavlink.MAV_SYS_STATUS_SENSOR_BATTERY
            assert 12000 < ss.voltage_battery <= 12600 and ss.current_battery == 1500
            ss = wait_msg(g1, "SYS_STATUS", sysid=2)
            assert (ss.voltage_battery, ss.current_battery, ss.battery_remaining) == (65535, -1, -1)
            assert not ss.onboard_control_sensors_present & mavlink.MAV_SYS_STATUS_SENSOR_BATTERY
            assert wait_msg(g1, "BATTERY_STATUS", sysid=2, timeout=1.5) is None    # 6 s of simulated time
    finally:
        g0.close()
        g1.close()
