"""Each aircraft planned with its own parameters: the firmware names read, and what the
brain does with them (speed, turn radius, loiter radius), kept across a resume."""

from __future__ import annotations

import math

import numpy as np
import pytest

from gcs.brain import Brain, BrainConfig
from gcs.mavlink import mavlink
from gcs.mavlink.flight_params import FlightParams, flight_params
from gcs.runfolder.journal import JournalWriter, replay_journal
from gcs.scenario import load_scenario

ARDU = mavlink.MAV_AUTOPILOT_ARDUPILOTMEGA
PX4 = mavlink.MAV_AUTOPILOT_PX4
G = 9.80665


def test_arduplane_names_are_read_with_their_units():
    fp = flight_params({"WP_RADIUS": 60, "WP_LOITER_RAD": -150, "AIRSPEED_CRUISE": 22.0, "ROLL_LIMIT_DEG": 35.0,
                        "RTL_ALTITUDE": 120.0, "NAVL1_PERIOD": 20.0, "NAVL1_DAMPING": 0.8, "FENCE_ENABLE": 1}, ARDU)
    assert (fp.firmware, fp.wp_radius_m, fp.loiter_radius_m, fp.loiter_direction) == ("ardupilot", 60, 150, -1)
    assert (fp.cruise_speed_mps, fp.bank_limit_deg, fp.rtl_alt_m, fp.l1_period_s, fp.l1_damping) == \
        (22.0, 35.0, 120.0, 20.0, 0.8)
    assert fp.sources["loiter_radius_m"] == "WP_LOITER_RAD" and fp.problems == ()
    # A level turn at the bank limit, in closed form.
    assert fp.turn_radius_m() == pytest.approx(22.0 ** 2 / (G * math.tan(math.radians(35.0))))


def test_older_arduplane_names_in_centi_units_are_read_too():
    fp = flight_params({"TRIM_ARSPD_CM": 2200, "LIM_ROLL_CD": 4500, "ALT_HOLD_RTL": 10000}, ARDU)
    assert (fp.cruise_speed_mps, fp.bank_limit_deg, fp.rtl_alt_m) == (22.0, 45.0, 100.0)
    assert fp.sources["cruise_speed_mps"] == "TRIM_ARSPD_CM"
    # The newer name wins when a vehicle reports both.
    assert flight_params({"TRIM_ARSPD_CM": 2200, "AIRSPEED_CRUISE": 18.0}, ARDU).cruise_speed_mps == 18.0


def test_px4_names_are_read_for_a_px4_vehicle_only():
    values = {"NAV_ACC_RAD": 25.0, "NAV_LOITER_RAD": 80.0, "FW_AIRSPD_TRIM": 17.0, "FW_R_LIM": 50.0,
              "RTL_RETURN_ALT": 60.0, "WP_RADIUS": 90}
    fp = flight_params(values, PX4)
    assert (fp.firmware, fp.wp_radius_m, fp.loiter_radius_m, fp.cruise_speed_mps, fp.bank_limit_deg,
            fp.rtl_alt_m) == ("px4", 25.0, 80.0, 17.0, 50.0, 60.0)
    assert flight_params(values, ARDU).wp_radius_m == 90 and flight_params(values, ARDU).cruise_speed_mps is None


def test_values_no_aircraft_flies_with_are_not_used_and_said():
    fp = flight_params({"AIRSPEED_CRUISE": 0.0, "ROLL_LIMIT_DEG": 89.0, "ALT_HOLD_RTL": -1, "WP_RADIUS": 40}, ARDU)
    assert fp.cruise_speed_mps is None and fp.bank_limit_deg is None and fp.rtl_alt_m is None
    assert fp.wp_radius_m == 40
    # ALT_HOLD_RTL = -1 is no problem: RTL keeps its altitude.
    assert len(fp.problems) == 2 and any("ROLL_LIMIT_DEG = 89" in p for p in fp.problems)


def test_flight_params_round_trip_through_their_table():
    fp = flight_params({"WP_RADIUS": 60, "WP_LOITER_RAD": -150, "AIRSPEED_CRUISE": 0.0}, ARDU)
    assert FlightParams.from_dict(fp.to_dict()) == fp
    with pytest.raises(ValueError, match="unknown"):
        FlightParams.from_dict({**fp.to_dict(), "wing_span": 3})


def _brain(write_scenario):
    path = write_scenario(agents=((300.0, 300.0), (300.0, 900.0)),
                          targets=((1700.0, 300.0, 0.0, 0.0), (1700.0, 900.0, 0.0, 0.0)), density=0.0, clutter=1.0)
    return Brain(load_scenario(path), rng=np.random.default_rng(0), config=BrainConfig())


def test_the_brain_plans_an_agent_with_its_own_speed_bank_and_loiter(write_scenario):
    brain = _brain(write_scenario)
    spec = brain.scenario.mission.agents[1]
    fp = flight_params({"AIRSPEED_CRUISE": 20.0, "ROLL_LIMIT_DEG": 30.0, "WP_LOITER_RAD": 200, "WP_RADIUS": 60,
                        "NAVL1_PERIOD": 17.0}, ARDU)
    notes = brain.set_flight_params(1, fp)
    text = " | ".join(notes)
    assert f"AIRSPEED_CRUISE 20 m/s (the scenario's speed is {spec.speed:g} m/s)" in text
    assert "ROLL_LIMIT_DEG 30 deg" in text and "WP_LOITER_RAD 200 m" in text and "WP_RADIUS 60 m" in text
    assert "NAVL1_PERIOD" not in text            # the same as the model's default: nothing to say
    assert len(notes) == 4
    assert brain.speeds[1] == 20.0 and brain.speeds[0] == spec.speed
    assert brain.turn_radii[1] == pytest.approx(400.0 / (G * math.tan(math.radians(30.0))))
    orders = {o.agent: o for o in brain.start(0.0)}
    assert orders[1].loiter_radius_m >= 200.0 - 1e-9
    assert orders[0].loiter_radius_m < 200.0
    assert brain.agents.speed(1) == 20.0


def test_parameters_equal_to_the_scenario_change_nothing_and_say_nothing(write_scenario):
    brain = _brain(write_scenario)
    spec = brain.scenario.mission.agents[0]
    before = (brain.speeds.copy(), brain.turn_radii.copy(), brain.loiter_radii.copy())
    fp = flight_params({"AIRSPEED_CRUISE": spec.speed, "ROLL_LIMIT_DEG": spec.bank_limit_deg, "WP_RADIUS": 90,
                        "WP_LOITER_RAD": 10}, ARDU)
    assert brain.set_flight_params(0, fp) == []
    for a, b in zip(before, (brain.speeds, brain.turn_radii, brain.loiter_radii)):
        assert np.array_equal(a, b)
    with pytest.raises(ValueError, match="not in the mission"):
        brain.set_flight_params(5, fp)


def test_a_resumed_brain_gets_the_same_aircraft_from_the_journal(write_scenario, tmp_path):
    live = _brain(write_scenario)
    early = flight_params({"AIRSPEED_CRUISE": 20.0, "ROLL_LIMIT_DEG": 30.0}, ARDU)
    late = flight_params({"WP_LOITER_RAD": 250}, ARDU)
    live.set_flight_params(1, early)
    j = JournalWriter(tmp_path / "brain.jsonl")
    j.start(0.0, live.config, aircraft={1: early})
    first = live.start(0.0)
    live.set_flight_params(0, late)
    j.aircraft(0, late)
    j.close()
    from gcs.runfolder import read_jsonl
    replay = replay_journal(live.scenario, read_jsonl(tmp_path / "brain.jsonl"), [], decode=lambda b: None,
                            rng_factory=lambda: np.random.default_rng(0))
    again = replay.brain
    assert np.array_equal(again.speeds, live.speeds) and np.array_equal(again.turn_radii, live.turn_radii)
    assert np.array_equal(again.loiter_radii, live.loiter_radii)
    assert [o.waypoints.tolist() for o in first] == [replay.last_orders[o.agent].waypoints.tolist() for o in first]
