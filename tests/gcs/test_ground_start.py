"""The rules by which the ground station starts aircraft found on the ground."""

import math
from dataclasses import dataclass, replace

import pytest

from gcs.live.ground_start import PREARM_BIT, GroundStart, GroundStartConfig, takeoff_run_m
from gcs.missions import build_mission
from gcs.missions.items import MAV_CMD_NAV_TAKEOFF, MAV_CMD_NAV_WAYPOINT
from planner.geodesy import LocalFrame


@dataclass(frozen=True)
class V:
    armed: bool = False
    gps_fix: int | None = None
    sensors_present: int | None = None
    sensors_health: int | None = None
    last_text: str = ""
    mission_seq: int | None = None
    alt_rel_m: float | None = 0.0

    def sensor_ok(self, bit):
        if self.sensors_present is None or not self.sensors_present & bit:
            return None
        return bool(self.sensors_health & bit)


def test_takeoff_run_is_the_climbs_ground_distance():
    assert takeoff_run_m(100.0, 45.0) == pytest.approx(100.0)
    assert takeoff_run_m(120.0, 15.0) == pytest.approx(120.0 / math.tan(math.radians(15.0)))   # 447.8 m


def test_waits_for_a_fix_and_the_prearm_checks_then_arms_once_uploaded():
    g = GroundStart(GroundStartConfig(ready_timeout_s=60.0, arm_retry_s=3.0))
    run = g.add(1, 120.0, now=0.0)
    assert run == pytest.approx(takeoff_run_m(120.0, 15.0)) and g.on_ground(1) and not g.holding(1)
    out = g.update({1: V(gps_fix=1, last_text="PreArm: GPS 1: Bad fix")}, 1.0)
    assert out == [("state", 1, "waiting: GPS fix type 1 (3D needed): PreArm: GPS 1: Bad fix")]
    # A fix, but the autopilot's own checks still fail.
    out = g.update({1: V(gps_fix=3, sensors_present=PREARM_BIT, sensors_health=0)}, 2.0)
    assert out == [("state", 1, "waiting: pre-arm checks failing")]
    ready = V(gps_fix=3, sensors_present=PREARM_BIT, sensors_health=PREARM_BIT)
    assert g.update({1: ready}, 3.0) == [("state", 1, "ready: ready, waiting for its mission")]
    g.uploaded(1)
    assert ("arm", 1, "") in g.update({1: ready}, 4.0) and g.holding(1)
    # Refused anyway: tried again after arm_retry_s, not before.
    g.arm_result(1, False, "arm FAILED (PreArm: Compass not calibrated)", 4.5)
    assert not any(a == "arm" for a, *_ in g.update({1: ready}, 5.0))
    assert ("arm", 1, "") in g.update({1: ready}, 7.6)
    g.arm_result(1, True, "", 8.0)
    assert not g.on_ground(1) and g.holding(1)
    # Airborne once past the takeoff item (or near its altitude); uploads flow again.
    assert g.update({1: replace(ready, armed=True, mission_seq=1, alt_rel_m=60.0)}, 12.0) == []
    out = g.update({1: replace(ready, armed=True, mission_seq=2, alt_rel_m=95.0)}, 20.0)
    assert ("airborne", 1, "") in out and not g.holding(1)
    s = g.summary()["1"]
    assert (s["state"], s["ready_s"], s["armed_s"], s["airborne_s"], s["arm_attempts"]) == ("airborne", 3.0, 8.0,
                                                                                            20.0, 2)


def test_airborne_by_altitude_and_a_pilot_may_arm_it():
    g = GroundStart(arm=False)
    g.add(2, 100.0, now=0.0)
    g.uploaded(2)
    out = g.update({2: V(gps_fix=3)}, 1.0)
    assert out == [("state", 2, "ready: ready, for its pilot to arm")]
    assert g.update({2: V(gps_fix=3, armed=True, mission_seq=1)}, 2.0)[0][0] == "state"   # taking off
    assert ("airborne", 2, "") in g.update({2: V(gps_fix=3, armed=True, mission_seq=1, alt_rel_m=91.0)}, 3.0)


def test_a_vehicle_never_ready_is_given_up_after_the_timeout_with_why():
    g = GroundStart(GroundStartConfig(ready_timeout_s=30.0))
    g.add(3, 100.0, now=0.0)
    g.uploaded(3)
    never = V(gps_fix=0, last_text="PreArm: GPS 1: Bad fix")
    assert not any(a == "give-up" for a, *_ in g.update({3: never}, 29.0))
    out = g.update({3: never}, 31.0)
    [(_, _, why)] = [x for x in out if x[0] == "give-up"]
    assert why.startswith("not armed 30 s after it was found on the ground") and "Bad fix" in why
    assert g.holding(3) and not g.on_ground(3) and g.update({3: never}, 40.0) == []


def test_missions_of_an_aircraft_on_the_ground_begin_with_the_takeoff():
    frame = LocalFrame(33.2, -87.5, 0.0)
    wps = [[0.0, 0.0], [400.0, 0.0], [900.0, 300.0], [1500.0, 300.0]]
    flying = build_mission(frame, wps, alt_m=120.0, acceptance_radius_m=50.0)
    ground = build_mission(frame, wps, alt_m=120.0, acceptance_radius_m=50.0, takeoff_pitch_deg=15.0)
    assert len(ground) == len(flying) + 1 and [it.seq for it in ground] == list(range(len(ground)))
    assert ground[1].command == MAV_CMD_NAV_TAKEOFF and ground[1].param1 == 15.0 and ground[1].alt == 120.0
    assert (ground[1].lat, ground[1].lon) == (flying[0].lat, flying[0].lon)
    assert [it.command for it in ground[2:]] == [it.command for it in flying[1:]]
    assert ground[2].command == MAV_CMD_NAV_WAYPOINT and (ground[2].lat, ground[2].lon) == (flying[1].lat,
                                                                                           flying[1].lon)
    with pytest.raises(ValueError, match="takeoff_pitch_deg"):
        build_mission(frame, wps, alt_m=120.0, acceptance_radius_m=50.0, takeoff_pitch_deg=60.0)


def test_the_brain_plans_an_aircraft_on_the_ground_from_the_end_of_its_takeoff(write_scenario):
    import numpy as np

    from gcs.brain import Brain
    from gcs.scenario import load_scenario

    path = write_scenario(agents=((100.0, 300.0), (100.0, 900.0)),
                          targets=((1800.0, 300.0, 0.0, 0.0), (1800.0, 900.0, 0.0, 0.0)), density=0.0)
    brain = Brain(load_scenario(path), rng=np.random.default_rng(0))
    brain.set_takeoff(0, 400.0)
    orders = {o.agent: o for o in brain.start(0.0)}
    # Heading east (90 deg): agent 0's mission leaves home, then starts 400 m east of it.
    np.testing.assert_allclose(orders[0].waypoints[0], [100.0, 300.0])
    np.testing.assert_allclose(orders[0].waypoints[1], [500.0, 300.0], atol=1e-6)
    assert np.hypot(*(orders[1].waypoints[1] - orders[1].waypoints[0])) != pytest.approx(400.0)
    assert brain.on_ground(0) and not brain.on_ground(1)
    brain.set_takeoff(0, None)
    assert not brain.on_ground(0)
    with pytest.raises(ValueError):
        brain.set_takeoff(5, 10.0)


def test_a_px4_mission_has_no_home_item():
    frame = LocalFrame(33.2, -87.5, 0.0)
    wps = [[0.0, 0.0], [400.0, 0.0], [900.0, 300.0], [1500.0, 300.0]]
    ardu = build_mission(frame, wps, alt_m=120.0, acceptance_radius_m=50.0, takeoff_pitch_deg=15.0)
    px4 = build_mission(frame, wps, alt_m=120.0, acceptance_radius_m=50.0, takeoff_pitch_deg=15.0, home_item=False)
    assert [it.seq for it in px4] == list(range(len(ardu) - 1))
    assert [(it.command, it.lat, it.lon, it.alt) for it in px4] == [(it.command, it.lat, it.lon, it.alt)
                                                                    for it in ardu[1:]]
    assert px4[0].command == MAV_CMD_NAV_TAKEOFF and px4[0].current == 1
    flying = build_mission(frame, wps, alt_m=120.0, acceptance_radius_m=50.0, home_item=False)
    assert flying[0].command == MAV_CMD_NAV_WAYPOINT and flying[0].current == 1 and len(flying) == len(wps) - 1
    # PX4's takeoff item is item 0: airborne once the mission is past it.
    g = GroundStart()
    g.add(4, 100.0, now=0.0, takeoff_seq=0)
    g.uploaded(4)
    g.update({4: V(gps_fix=3)}, 1.0)
    g.arm_result(4, True, "", 1.5)
    assert ("airborne", 4, "") in g.update({4: V(gps_fix=3, armed=True, mission_seq=1, alt_rel_m=40.0)}, 5.0)
