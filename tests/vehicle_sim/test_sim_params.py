"""The simulated autopilot's parameters: the store, ``[[sim.vehicle_params]]``, the MAVLink
parameter protocol (in process and over UDP loopback), and what a change does to the flight.

Deterministic where no socket is involved; the loopback tests bind 127.0.0.1, wait a
bounded time for every message and end their simulator.
"""

from __future__ import annotations

import math
import textwrap
import time

import numpy as np
import pytest
from pymavlink.dialects.v20 import ardupilotmega as ml
from sim_mavpeer import SimThread, command, free_port_base, gcs, mavlink, wait_msg, wait_vehicle

from planner.mission import G0, turn_radius_m
from planner.schema import ScenarioError
from vehicle_sim import params as P
from vehicle_sim.aircraft import Fleet
from vehicle_sim.guidance import heading_rate_gain
from vehicle_sim.lqr import HeadingLoop
from vehicle_sim.mav.param_server import NO_INDEX, PARAMS_PER_STEP
from vehicle_sim.mav.signing import LinkSigner, SigningState, signing_timestamp
from vehicle_sim.mav.vehicle import Vehicle
from vehicle_sim.navigator import LOITER, ROUTE, Navigator, NavPoint
from vehicle_sim.params import ParameterStore, check_value, effective_airspeed
from vehicle_sim.scenario import SimConfig, VehicleParams, load_sim_scenario
from vehicle_sim.world import World

#: How many parameters the vehicle has (the table's size), and a list's pacing: values
#: sent per world step.
N_PARAMS = len(P.PARAMS)
PACING = [10] * (N_PARAMS // 10) + ([N_PARAMS % 10] if N_PARAMS % 10 else [])

OVERRIDE = """
[[sim.vehicle_params]]
agent = 1
WP_RADIUS = 60
ROLL_LIMIT_DEG = 35
"""


# -- helpers -------------------------------------------------------------------------------
class Peer:
    """Encodes messages as a GCS (sysid 255, compid 190) would and decodes them back, so a
    vehicle can be handed exactly what it would receive; optionally signs them."""

    def __init__(self, *, key: bytes | None = None):
        self.enc = ml.MAVLink(None, srcSystem=255, srcComponent=190)
        if key is not None:
            self.enc.signing.secret_key = key
            self.enc.signing.link_id = 0
            self.enc.signing.sign_outgoing = True
            self.enc.signing.timestamp = signing_timestamp(time.time())
        self.dec = ml.MAVLink(None)

    def msg(self, name, *args):
        m = getattr(self.enc, name + "_encode")(*args)
        return self.dec.parse_buffer(m.pack(self.enc))[0]


def _vehicle(world, index=0, **kw):
    out = []
    dec = ml.MAVLink(None)
    v = Vehicle(index, world, lambda data: out.extend(dec.parse_buffer(data) or []),
                frame=world.scenario.mission.area.origin, **kw)
    return v, out


def _values(out, kind="PARAM_VALUE"):
    return [m for m in out if m.get_type() == kind]


def _circle_radius(xy: np.ndarray) -> float:
    """Radius (m) of the least-squares circle through points ``xy`` (K, 2)."""
    a = np.column_stack([2.0 * xy[:, 0], 2.0 * xy[:, 1], np.ones(len(xy))])
    cx, cy, c = np.linalg.lstsq(a, (xy * xy).sum(axis=1), rcond=None)[0]
    return float(math.sqrt(c + cx * cx + cy * cy))


@pytest.fixture
def scenario(write_scenario):
    return load_sim_scenario(write_scenario())


# -- the table and the store ---------------------------------------------------------------
def test_the_table_is_sorted_with_arduplane_types():
    names = [s.name for s in P.PARAMS]
    assert names == sorted(names) and len(set(names)) == len(names) == N_PARAMS and P.NAMES == tuple(names)
    assert all(len(n) <= 16 for n in names)
    assert (P.INT8, P.INT16, P.INT32, P.REAL32) == (ml.MAV_PARAM_TYPE_INT8, ml.MAV_PARAM_TYPE_INT16,
                                                    ml.MAV_PARAM_TYPE_INT32, ml.MAV_PARAM_TYPE_REAL32)
    types = {s.name: s.type_name for s in P.PARAMS}
    assert {n: types[n] for n in ("WP_RADIUS", "WP_LOITER_RAD", "WP_MAX_RADIUS", "RTL_RADIUS", "TKOFF_ALT",
                                  "SYSID_THISMAV", "SYSID_MYGCS", "AIRSPEED_MIN", "AIRSPEED_MAX")} == dict.fromkeys(
        ("WP_RADIUS", "WP_LOITER_RAD", "WP_MAX_RADIUS", "RTL_RADIUS", "TKOFF_ALT", "SYSID_THISMAV", "SYSID_MYGCS",
         "AIRSPEED_MIN", "AIRSPEED_MAX"), "INT16")
    assert all(types[n] == "REAL32" for n in ("AIRSPEED_CRUISE", "ROLL_LIMIT_DEG", "NAVL1_PERIOD", "NAVL1_DAMPING",
                                              "RTL_ALTITUDE", "FENCE_ALT_MAX", "FENCE_MARGIN", "BATT_LOW_VOLT",
                                              "BATT_LOW_MAH", "BATT_CRT_MAH", "BATT_CRT_VOLT", "FS_LONG_TIMEOUT"))
    assert all(types[n] == "INT8" for n in ("FENCE_ENABLE", "FENCE_ACTION", "FENCE_TYPE", "BATT_MONITOR",
                                            "BATT_FS_LOW_ACT", "FS_LONG_ACTN", "FS_SHORT_ACTN", "FS_GCS_ENABL"))
    assert types["BATT_CAPACITY"] == "INT32"
    # ArduPlane's defaults where the scenario has no say
    d = {s.name: s.default for s in P.PARAMS}
    assert (d["SYSID_MYGCS"], d["FENCE_TYPE"], d["BATT_CAPACITY"], d["TKOFF_ALT"]) == (255.0, 4.0, 3300.0, 50.0)
    assert d["RTL_ALTITUDE"] == -1.0     # not ArduPlane's 100: RTL keeps each agent's altitude layer
    with pytest.raises(ValueError):
        P.ParamSpec("A_NAME_OF_17_CHAR", P.INT8, 0.0, 0.0, 1.0)
    with pytest.raises(ValueError):
        P.ParamSpec("TOO_WIDE", P.INT8, 0.0, 0.0, 300.0)


def test_store_indices_rounding_and_refusals_keep_the_old_value():
    s = ParameterStore()
    assert s.count == N_PARAMS
    for k, spec in enumerate(P.PARAMS):
        assert s.index(spec.name) == k and s.by_index(k) == (spec, spec.default)
    with pytest.raises(IndexError):
        s.by_index(N_PARAMS)
    with pytest.raises(KeyError):
        s.get("WP_RADUIS")
    # integer types are rounded to the nearest whole number, halves away from zero
    assert s.set("WP_RADIUS", 60.6) == (True, 61.0, "")
    assert s.set("WP_LOITER_RAD", -100.5).value == -101.0 and s.set("WP_LOITER_RAD", 100.5).value == 101.0
    got = s.set("AIRSPEED_MIN", -0.4)
    assert got.accepted and got.value == 0.0 and math.copysign(1.0, got.value) == 1.0
    # REAL32 values are kept as given
    assert s.set("NAVL1_DAMPING", 0.8).value == 0.8 and s.get("NAVL1_DAMPING") == 0.8
    # NaN, infinity, out of range, not a number: refused, the old value kept, the reason said
    for name, bad in (("WP_RADIUS", math.nan), ("WP_RADIUS", math.inf), ("WP_RADIUS", 40000),
                      ("WP_RADIUS", -1), ("ROLL_LIMIT_DEG", 90.0), ("AIRSPEED_CRUISE", 0.0), ("FENCE_ENABLE", True)):
        before = s.get(name)
        got = s.set(name, bad)
        assert not got.accepted and got.value == before and s.get(name) == before
        assert got.reason.startswith(name) and len(got.reason) <= 50
    assert s.set("WP_RADIUS", 40000).reason == "WP_RADIUS 40000 out of range [0, 32767]"
    assert s.set("AIRSPEED_CRUISE", 0.0).reason == "AIRSPEED_CRUISE 0 out of range (0, 150]"
    # the limits themselves are in range (except an excluded minimum)
    assert s.set("ROLL_LIMIT_DEG", 80.0).accepted and s.set("WP_RADIUS", 0).accepted
    assert check_value(P.spec("AIRSPEED_CRUISE"), 1e-3)[0] == 1e-3
    with pytest.raises(ValueError, match="WP_RADIUS"):
        ParameterStore({"WP_RADIUS": -5})
    with pytest.raises(ValueError, match="unknown"):
        ParameterStore({"NOPE": 1})
    # what the wire carries: single precision
    assert s.wire_values()["NAVL1_DAMPING"] == pytest.approx(0.8, abs=1e-7) and \
        s.wire_values()["NAVL1_DAMPING"] != 0.8


def test_defaults_come_from_the_scenario_and_fly_as_before(write_scenario):
    sc = load_sim_scenario(write_scenario("[sim]\nguidance = \"l1\"\nl1_damping = 0.8\nwp_radius_m = 70.4\n"))
    w = World(sc)
    v0, v1 = (p.values() for p in w.params)
    assert (v0["AIRSPEED_CRUISE"], v0["AIRSPEED_MIN"], v0["AIRSPEED_MAX"]) == (25.0, 9.0, 25.0)
    assert (v1["AIRSPEED_CRUISE"], v1["AIRSPEED_MIN"], v1["AIRSPEED_MAX"]) == (20.0, 9.0, 22.0)
    assert (v0["SYSID_THISMAV"], v1["SYSID_THISMAV"]) == (1.0, 2.0)
    assert v0["ROLL_LIMIT_DEG"] == 45.0 and v0["NAVL1_PERIOD"] == 17.0 and v0["NAVL1_DAMPING"] == 0.8
    assert v0["WP_RADIUS"] == 70.0  # an INT16: [sim] wp_radius_m rounded
    assert v0["WP_LOITER_RAD"] == 80.0 and v0["RTL_ALTITUDE"] == -1.0
    # the aircraft fly those values
    np.testing.assert_array_equal(w.fleet.speed, [25.0, 20.0])
    np.testing.assert_array_equal(w.navigator.wp_radius, [70.0, 70.0])
    np.testing.assert_array_equal(w.navigator.l1_damping, [0.8, 0.8])
    np.testing.assert_allclose(w.navigator.accel_limit, G0 * np.tan(np.radians([45.0, 45.0])))
    # parameters() is what PARAM_VALUE says: single precision
    reported = w.parameters()
    assert reported[0]["NAVL1_DAMPING"] == float(np.float32(0.8)) and reported[1]["AIRSPEED_MAX"] == 22.0
    assert set(reported[0]) == set(P.NAMES)


def test_the_parameters_fly_the_scenario_to_the_last_bit(write_scenario):
    """With no overrides, or with overrides equal to the values the scenario gives, a World
    flies bit for bit what a Fleet and Navigator built from the scenario alone fly (the
    simulator before it had parameters)."""
    route = [[700.0, 400.0], [900.0, 900.0], [400.0, 1100.0]]
    same = """
        [[sim.vehicle_params]]
        agent = 0
        AIRSPEED_CRUISE = 25.0
        ROLL_LIMIT_DEG = 45.0
        WP_RADIUS = 90
        NAVL1_PERIOD = 17.0
        NAVL1_DAMPING = 0.75
        WP_LOITER_RAD = 80
    """
    runs = []
    for k, extra in enumerate(("", same)):
        w = World(load_sim_scenario(write_scenario('[sim]\nguidance = "l1"\n' + textwrap.dedent(extra),
                                                   name=f"s{k}.toml")), sensor=False)
        w.set_mission(0, route)
        w.run_until(80.0)
        runs.append(w.fleet.lat.copy())
    sc = w.scenario
    agents = sc.mission.agents
    loop = HeadingLoop(0.01, "paper")
    f = Fleet(w.start_xy, [a.heading_rad for a in agents], [a.speed for a in agents], [120.0, 130.0], loop=loop)
    nav = Navigator(w.start_xy, config=sc.sim, speed=f.speed, bank_limit_deg=[a.bank_limit_deg for a in agents],
                    rate_gain=heading_rate_gain(loop))
    nav.set_route(0, tuple(NavPoint(x, y, seq=k + 1, acceptance_m=50.0) for k, (x, y) in enumerate(route)),
                  from_xy=f.xy[0])
    for _ in range(8000):
        f.step(nav.headings(f.xy, f.speed, f.heading, lag_s=loop.ramp_lag_s, velocity=f.ground_velocity()))
        nav.update(f.xy, 0.0)
    np.testing.assert_array_equal(runs[0], f.lat)
    np.testing.assert_array_equal(runs[1], f.lat)


# -- [[sim.vehicle_params]] -------------------------------------------------------------------
def test_vehicle_params_override_one_agent(write_scenario):
    sc = load_sim_scenario(write_scenario('[sim]\nguidance = "l1"\n' + OVERRIDE))
    assert sc.sim.vehicle_params == (VehicleParams(agent=1, values=(("ROLL_LIMIT_DEG", 35.0), ("WP_RADIUS", 60.0))),)
    w = World(sc)
    assert w.params[1].get("WP_RADIUS") == 60.0 and w.params[1].get("ROLL_LIMIT_DEG") == 35.0
    assert w.params[0].get("WP_RADIUS") == 90.0 and w.params[0].get("ROLL_LIMIT_DEG") == 45.0
    np.testing.assert_array_equal(w.navigator.wp_radius, [90.0, 60.0])
    np.testing.assert_allclose(w.navigator.accel_limit, G0 * np.tan(np.radians([45.0, 35.0])))
    # a speed of its own: the aircraft flies it, not the mission file's
    w = World(load_sim_scenario(write_scenario("[[sim.vehicle_params]]\nagent = 0\nAIRSPEED_CRUISE = 22.5\n",
                                               name="b.toml")))
    assert w.fleet.speed[0] == 22.5 and w.scenario.mission.agents[0].speed == 25.0
    w.run_until(10.0)
    assert float(np.hypot(*w.agent_velocity[0])) == pytest.approx(22.5, abs=0.3)


@pytest.mark.parametrize("extra,key,says", [
    ("[[sim.vehicle_params]]\nagent = 0\nWP_RADUIS = 60\n", "sim.vehicle_params[0].WP_RADUIS", "unknown parameter"),
    ("[[sim.vehicle_params]]\nagent = 2\nWP_RADIUS = 60\n", "sim.vehicle_params[0].agent", "must be <= 1"),
    ("[[sim.vehicle_params]]\nWP_RADIUS = 60\n", "sim.vehicle_params[0].agent", "is required"),
    ("[[sim.vehicle_params]]\nagent = 0\nWP_RADIUS = 40000\n", "sim.vehicle_params[0].WP_RADIUS",
     "must be in [0, 32767], got 40000"),
    ("[[sim.vehicle_params]]\nagent = 0\nWP_RADIUS = 60.5\n", "sim.vehicle_params[0].WP_RADIUS",
     "must be a whole number (INT16)"),
    ("[[sim.vehicle_params]]\nagent = 0\nROLL_LIMIT_DEG = 90\n", "sim.vehicle_params[0].ROLL_LIMIT_DEG",
     "must be in [5, 80]"),
    ("[[sim.vehicle_params]]\nagent = 0\nAIRSPEED_CRUISE = 0\n", "sim.vehicle_params[0].AIRSPEED_CRUISE",
     "must be in (0, 150]"),
    ("[[sim.vehicle_params]]\nagent = 0\nWP_RADIUS = \"60\"\n", "sim.vehicle_params[0].WP_RADIUS", "must be a number"),
    ("[[sim.vehicle_params]]\nagent = 1\n[[sim.vehicle_params]]\nagent = 1\nWP_RADIUS = 60\n",
     "sim.vehicle_params[1].agent", "agent 1 already has its table (sim.vehicle_params[0])"),
    ("[sim]\nvehicle_params = 3\n", "sim.vehicle_params", "must be an array of tables"),
])
def test_bad_vehicle_params_name_the_key(write_scenario, extra, key, says):
    with pytest.raises(ScenarioError) as exc:
        load_sim_scenario(write_scenario(extra))
    assert exc.value.key == key and says in str(exc.value), str(exc.value)


def test_vehicle_params_dataclass_checks_itself():
    for bad in (dict(agent=-1), dict(agent=0, values=(("NOPE", 1.0),)), dict(agent=0, values=(("WP_RADIUS", 1.5),)),
                dict(agent=0, values=(("WP_RADIUS", 1.0), ("AIRSPEED_MIN", 1.0)))):
        with pytest.raises(ValueError):
            VehicleParams(**bad)
    with pytest.raises(ValueError, match="two tables"):
        SimConfig(vehicle_params=(VehicleParams(0), VehicleParams(0)))


# -- what a change does --------------------------------------------------------------------
def test_wp_radius_and_speed_change_the_turn_distance_at_once():
    """ArduPlane's turn distance min(WP_RADIUS, L1) for a 90-degree corner, with L1 =
    damping * period * V / pi (101.4 m at 25 m/s), taken afresh when a value changes."""
    nav = Navigator(np.zeros((2, 2)), config=SimConfig(guidance="l1"), speed=[25.0, 25.0],
                    bank_limit_deg=[45.0, 45.0], rate_gain=0.35)
    route = (NavPoint(0.0, 500.0, seq=1), NavPoint(500.0, 500.0, seq=2))
    for i in range(2):
        nav.set_route(i, route, from_xy=(0.0, 0.0))
    assert nav.mode[0] == ROUTE and nav.accept[0] == pytest.approx(90.0)
    nav.set_wp_radius(0, 40.0)
    assert nav.accept[0] == pytest.approx(40.0) and nav.accept[1] == pytest.approx(90.0)
    nav.set_wp_radius(0, 200.0)
    assert nav.accept[0] == pytest.approx(0.75 * 17.0 * 25.0 / math.pi)   # the L1 distance caps it
    nav.set_speed(0, 10.0)
    assert nav.accept[0] == pytest.approx(0.75 * 17.0 * 10.0 / math.pi)
    nav.set_l1(0, period_s=30.0)
    assert nav.accept[0] == pytest.approx(0.75 * 30.0 * 10.0 / math.pi)
    np.testing.assert_array_equal(nav.l1_period, [30.0, 17.0])
    # an item's own acceptance distance is not replaced
    nav.set_route(1, (NavPoint(0.0, 500.0, seq=1, acceptance_m=30.0, acceptance_given=True),) + route[1:])
    nav.set_wp_radius(1, 10.0)
    assert nav.accept[1] == 30.0


def test_world_parameters_act_on_the_aircraft(write_scenario):
    w = World(load_sim_scenario(write_scenario('[sim]\nguidance = "l1"\n')))
    w.set_mission(0, [[100.0, 900.0], [600.0, 900.0]])
    assert w.navigator.accept[0] == pytest.approx(90.0)
    assert w.set_parameter(0, "WP_RADIUS", 55).accepted and w.navigator.accept[0] == pytest.approx(55.0)
    # a refused value changes nothing
    assert not w.set_parameter(0, "WP_RADIUS", -3).accepted and w.navigator.accept[0] == pytest.approx(55.0)
    # speed: the forward speed and the L1 distance; clamped to [AIRSPEED_MIN, AIRSPEED_MAX]
    assert w.set_parameter(0, "AIRSPEED_CRUISE", 20.0).accepted and w.fleet.speed[0] == 20.0
    assert w.navigator.speed[0] == 20.0
    w.set_parameter(0, "AIRSPEED_MAX", 18)
    assert w.fleet.speed[0] == 18.0 and w.params[0].get("AIRSPEED_CRUISE") == 20.0
    w.set_parameter(0, "AIRSPEED_CRUISE", 5.0)
    assert w.fleet.speed[0] == 9.0                       # AIRSPEED_MIN
    assert effective_airspeed({"AIRSPEED_CRUISE": 30.0, "AIRSPEED_MIN": 40.0, "AIRSPEED_MAX": 35.0}) == 35.0
    # bank limit: the L1 lateral-acceleration cap, this aircraft only
    cap = float(w.navigator.accel_limit[0])
    w.set_parameter(0, "ROLL_LIMIT_DEG", 30.0)
    assert w.navigator.accel_limit[0] == pytest.approx(G0 * math.tan(math.radians(30.0)))
    assert w.navigator.accel_limit[0] < cap
    assert w.navigator.accel_limit[1] == pytest.approx(cap)
    w.set_parameter(1, "NAVL1_DAMPING", 0.9)
    assert list(w.navigator.l1_damping) == [0.75, 0.9]
    # stored only
    assert w.set_parameter(0, "FENCE_ENABLE", 1).accepted and w.params[0].get("FENCE_ENABLE") == 1.0


def test_a_lower_roll_limit_widens_the_flown_turns(write_scenario):
    """A 180-degree reversal under L1 guidance: at ROLL_LIMIT_DEG 30 the tightest turn flown
    along the route is no tighter than u^2 / (g tan 30) (110 m at 25 m/s), at 45 it is far
    tighter (circles are not bank-limited, so only the route is measured)."""
    tightest = {}
    for bank in (45.0, 30.0):
        w = World(load_sim_scenario(write_scenario('[sim]\nguidance = "l1"\n', name=f"b{bank:g}.toml")),
                  sensor=False)
        w.set_parameter(0, "ROLL_LIMIT_DEG", bank)
        w.set_mission(0, [[700.0, 400.0], [700.0, 600.0], [100.0, 600.0]])
        vel = []
        for _ in range(9000):
            w.step()
            if w.navigator.mode[0] != ROUTE:
                break
            vel.append(w.agent_velocity[0].copy())
        vel = np.array(vel)
        assert w.navigator.mode[0] == LOITER and len(vel) > 3000     # the whole route was flown
        rate = np.abs(np.diff(np.unwrap(np.arctan2(vel[:, 0], vel[:, 1])))) / 0.01
        tightest[bank] = float(np.min(np.hypot(vel[1:, 0], vel[1:, 1]) / np.maximum(rate, 1e-12)))
    assert tightest[30.0] >= 0.99 * float(turn_radius_m(25.0, 30.0))
    assert tightest[45.0] < 0.8 * float(turn_radius_m(25.0, 30.0))


def test_loiter_radius_and_direction_follow_wp_loiter_rad(write_scenario):
    w = World(load_sim_scenario(write_scenario()), sensor=False)
    w.set_parameter(0, "WP_LOITER_RAD", -150)
    w.loiter(0, centre=(800.0, 800.0))
    w.run_until(150.0)
    pts, course = [], []
    for _ in range(40):
        w.run_until(w.t + 1.0)
        pts.append(w.agent_xy[0].copy())
        course.append(float(w.agent_heading[0]))
    pts = np.array(pts)
    assert np.hypot(*(pts - [800.0, 800.0]).T) == pytest.approx(np.full(40, 150.0), abs=8.0)
    assert np.all(np.diff(np.unwrap(course)) < 0)        # counter-clockwise: the heading decreases
    # a circle with its own radius does not follow it
    w.loiter(1, centre=(800.0, 1500.0), radius_m=120.0)
    w.set_parameter(1, "WP_LOITER_RAD", 200)
    assert w.navigator.radius[1] == 120.0 and w.navigator.mode[1] == LOITER


def test_rtl_altitude_and_radius_are_read_when_rtl_starts(write_scenario):
    w = World(load_sim_scenario(write_scenario()), sensor=False)
    w.return_to_launch(0)
    assert w.navigator.routes[0][0].alt_m is None              # the default -1: the altitude it has
    w.set_parameter(0, "RTL_ALTITUDE", 100.0)
    w.return_to_launch(0)
    assert w.navigator.alt_cmd[0] == 100.0                     # ArduPlane's default, set
    assert w.navigator.routes[0][0].loiter_radius_m is None    # RTL_RADIUS 0: WP_LOITER_RAD
    w.set_parameter(0, "RTL_ALTITUDE", 150.0)
    w.set_parameter(0, "RTL_RADIUS", -120)
    assert w.navigator.alt_cmd[0] == 100.0                     # until the next RTL
    w.return_to_launch(0)
    p = w.navigator.routes[0][0]
    assert w.navigator.alt_cmd[0] == 150.0 and (p.loiter_radius_m, p.direction) == (120.0, -1)
    w.set_parameter(1, "RTL_ALTITUDE", -1.0)
    w.return_to_launch(1)
    assert w.navigator.routes[1][0].alt_m is None              # -1: the altitude it has


# -- the protocol in process -----------------------------------------------------------------
def test_list_is_paced_per_step_and_a_second_request_restarts_it(scenario):
    w = World(scenario)
    v, out = _vehicle(w)
    peer = Peer()
    v.handle(peer.msg("param_request_list", 1, 1))
    assert _values(out) == [] and v.params.pending == N_PARAMS and v.next_due_step() == 0
    assert v.params.pump(5) == PARAMS_PER_STEP and v.params.pump(5) == 0   # at most 10 a step
    assert v.params.pump(6) == 10 and v.params.next_due_step() == 7
    v.handle(peer.msg("param_request_list", 1, 1))                         # restart from index 0
    sent = [v.params.pump(step) for step in range(7, 12)]
    assert sent == PACING + [0] and v.params.pending == 0 and v.params.next_due_step() > 1e15
    got = _values(out)[20:]
    assert [m.param_index for m in got] == list(range(N_PARAMS))
    assert all(m.param_count == N_PARAMS for m in got)
    assert [m.param_id for m in got] == list(P.NAMES)
    assert [m.param_type for m in got] == [s.param_type for s in P.PARAMS]


def test_read_set_and_the_unknown_in_process(scenario):
    w = World(scenario)
    v, out = _vehicle(w)
    peer = Peer()
    v.handle(peer.msg("param_request_read", 1, 1, b"WP_RADIUS", -1))
    m = _values(out)[-1]
    assert (m.param_id, m.param_value, m.param_index, m.param_count, m.param_type) == \
        ("WP_RADIUS", 90.0, P.NAMES.index("WP_RADIUS"), N_PARAMS, ml.MAV_PARAM_TYPE_INT16)
    v.handle(peer.msg("param_request_read", 1, 1, b"", 0))
    assert _values(out)[-1].param_id == "AIRSPEED_CRUISE"
    # the sent type is not looked at; an integer is rounded, echoed outside the list
    v.handle(peer.msg("param_set", 1, 1, b"WP_RADIUS", 60.6, ml.MAV_PARAM_TYPE_REAL32))
    m = _values(out)[-1]
    assert (m.param_id, m.param_value, m.param_index, m.param_type) == \
        ("WP_RADIUS", 61.0, NO_INDEX, ml.MAV_PARAM_TYPE_INT16)
    assert w.params[0].get("WP_RADIUS") == 61.0 and w.navigator.wp_radius[0] == 61.0
    # refused: a warning, then the unchanged value
    n = len(out)
    v.handle(peer.msg("param_set", 1, 1, b"WP_RADIUS", float("nan"), ml.MAV_PARAM_TYPE_INT16))
    text, echo = out[n:]
    assert text.get_type() == "STATUSTEXT" and text.severity == ml.MAV_SEVERITY_WARNING
    assert text.text == "WP_RADIUS: nan is not a finite number"
    assert echo.get_type() == "PARAM_VALUE" and echo.param_value == 61.0 and v.params.refused == 1
    # unknown name, index out of range, unknown set: silence, counted
    n = len(out)
    v.handle(peer.msg("param_request_read", 1, 1, b"NO_SUCH_PARAM", -1))
    v.handle(peer.msg("param_request_read", 1, 1, b"", N_PARAMS))
    v.handle(peer.msg("param_request_read", 1, 1, b"", -2))
    v.handle(peer.msg("param_set", 1, 1, b"NO_SUCH_PARAM", 1.0, ml.MAV_PARAM_TYPE_REAL32))
    assert out[n:] == [] and v.params.unknown == 4 and v.errors == 0
    # for another vehicle: not acted on
    v.handle(peer.msg("param_set", 2, 1, b"WP_RADIUS", 70.0, ml.MAV_PARAM_TYPE_INT16))
    v.handle(peer.msg("param_request_list", 1, 50))
    assert out[n:] == [] and w.params[0].get("WP_RADIUS") == 61.0 and v.params.pending == 0
    # a 16-character name (no NUL on the wire)
    v.handle(peer.msg("param_set", 1, 1, b"FS_SHORT_TIMEOUT", 2.5, ml.MAV_PARAM_TYPE_REAL32))
    assert _values(out)[-1].param_id == "FS_SHORT_TIMEOUT" and w.params[0].get("FS_SHORT_TIMEOUT") == 2.5


def test_values_survive_a_reboot_and_a_list_in_progress_is_dropped(scenario):
    w = World(scenario)
    v, out = _vehicle(w)
    peer = Peer()
    v.handle(peer.msg("param_set", 1, 1, b"WP_LOITER_RAD", -120.0, ml.MAV_PARAM_TYPE_INT16))
    v.handle(peer.msg("param_request_list", 1, 1))
    v.params.pump(1)
    assert v.params.pending == N_PARAMS - 10
    v.reboot()
    assert v.params.pending == 0 and v.params.pump(2) == 0
    assert w.params[0].get("WP_LOITER_RAD") == -120.0
    # the rebooted autopilot circles (LOITER) at its stored radius, counter-clockwise
    assert (w.navigator.radius[0], w.navigator.direction[0]) == (120.0, -1.0)
    out.clear()
    v.handle(peer.msg("param_request_read", 1, 1, b"WP_LOITER_RAD", -1))
    assert _values(out)[-1].param_value == -120.0


def test_a_signing_vehicle_takes_only_signed_param_sets(scenario):
    key = bytes(range(1, 33))
    w = World(scenario)
    v, out = _vehicle(w, signer=LinkSigner(key, SigningState(None), channel="vehicle 1", link_id=0))
    v.handle(Peer().msg("param_set", 1, 1, b"WP_RADIUS", 60.0, ml.MAV_PARAM_TYPE_INT16))
    assert w.params[0].get("WP_RADIUS") == 90.0 and _values(out) == [] and v.signing_rejects["unsigned"] == 1
    v.handle(Peer(key=key).msg("param_set", 1, 1, b"WP_RADIUS", 60.0, ml.MAV_PARAM_TYPE_INT16))
    assert w.params[0].get("WP_RADIUS") == 60.0 and _values(out)[-1].param_value == 60.0


# -- over UDP loopback ---------------------------------------------------------------------
def _drain(g):
    while g.recv_match(blocking=False) is not None:
        pass


def test_fetch_read_and_set_over_udp(write_scenario):
    sc = load_sim_scenario(write_scenario(OVERRIDE))
    base = free_port_base(2)
    g = gcs(base + 10)
    try:
        with SimThread(sc, speedup=1.0, port_base=base) as sim:
            wait_vehicle(g, 2)
            # record the world step each value of a list is sent at (the simulator's thread)
            server, steps = sim.rt.vehicles[1].params, []
            send_value = server._send_value

            def recording(k, param_index):
                if param_index != NO_INDEX:
                    steps.append(sim.world.n_steps)
                send_value(k, param_index)

            server._send_value = recording
            g.mav.param_request_list_send(2, 1)
            got = {}
            deadline = time.monotonic() + 10.0
            while len(got) < N_PARAMS and time.monotonic() < deadline:
                m = wait_msg(g, "PARAM_VALUE", sysid=2, timeout=1.0)
                if m is not None:
                    assert m.param_index not in got and m.param_count == N_PARAMS
                    got[m.param_index] = (m.param_id, m.param_value, m.param_type)
            assert sorted(got) == list(range(N_PARAMS))
            assert wait_msg(g, "PARAM_VALUE", sysid=2, timeout=0.5) is None       # each once
            fetched = {name: value for name, value, _ in got.values()}
            assert fetched == sim.world.parameters()[1]
            assert (fetched["WP_RADIUS"], fetched["ROLL_LIMIT_DEG"], fetched["SYSID_THISMAV"]) == (60.0, 35.0, 2.0)
            # paced: at most 10 a step, on consecutive steps
            per_step = np.bincount(np.array(steps) - steps[0])
            assert list(per_step) == PACING
            # read by name and by index
            g.mav.param_request_read_send(2, 1, b"ROLL_LIMIT_DEG", -1)
            m = wait_msg(g, "PARAM_VALUE", sysid=2)
            assert (m.param_id, m.param_value, m.param_index) == ("ROLL_LIMIT_DEG", 35.0, P.NAMES.index("ROLL_LIMIT_DEG"))
            g.mav.param_request_read_send(2, 1, b"", P.NAMES.index("WP_RADIUS"))
            m = wait_msg(g, "PARAM_VALUE", sysid=2)
            assert (m.param_id, m.param_value, m.param_index) == ("WP_RADIUS", 60.0, P.NAMES.index("WP_RADIUS"))
            # set: echoed, then read back, and flown
            g.mav.param_set_send(2, 1, b"WP_RADIUS", 75.0, mavlink.MAV_PARAM_TYPE_INT16)
            m = wait_msg(g, "PARAM_VALUE", sysid=2)
            assert (m.param_id, m.param_value) == ("WP_RADIUS", 75.0)
            g.mav.param_request_read_send(2, 1, b"WP_RADIUS", -1)
            assert wait_msg(g, "PARAM_VALUE", sysid=2).param_value == 75.0
            assert sim.world.navigator.wp_radius[1] == 75.0
            # out of range: the old value and a warning
            _drain(g)
            g.mav.param_set_send(2, 1, b"ROLL_LIMIT_DEG", 89.0, mavlink.MAV_PARAM_TYPE_REAL32)
            text = wait_msg(g, "STATUSTEXT", sysid=2)
            m = wait_msg(g, "PARAM_VALUE", sysid=2)
            assert text.severity == mavlink.MAV_SEVERITY_WARNING and "ROLL_LIMIT_DEG 89" in text.text
            assert (m.param_id, m.param_value) == ("ROLL_LIMIT_DEG", 35.0)
            # unknown names: no answer
            g.mav.param_request_read_send(2, 1, b"NO_SUCH_PARAM", -1)
            g.mav.param_set_send(2, 1, b"NO_SUCH_PARAM", 1.0, mavlink.MAV_PARAM_TYPE_REAL32)
            assert wait_msg(g, "PARAM_VALUE", sysid=2, timeout=0.8) is None
            assert sim.rt.vehicles[1].params.unknown == 2
    finally:
        g.close()


def test_loiter_radius_and_cruise_speed_set_over_udp_change_the_flight(scenario):
    base = free_port_base(2)
    g0, g1 = gcs(base), gcs(base + 10)
    frame = scenario.mission.area.origin
    try:
        with SimThread(scenario, speedup=25.0, port_base=base) as sim:
            wait_vehicle(g0, 1)
            wait_vehicle(g1, 2)
            g0.mav.param_set_send(1, 1, b"WP_LOITER_RAD", 150.0, mavlink.MAV_PARAM_TYPE_INT16)
            assert wait_msg(g0, "PARAM_VALUE", sysid=1).param_value == 150.0
            ack = command(g0, 1, mavlink.MAV_CMD_DO_SET_MODE, mavlink.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED, 12)
            assert ack.result == mavlink.MAV_RESULT_ACCEPTED
            g1.mav.param_set_send(2, 1, b"AIRSPEED_CRUISE", 20.0, mavlink.MAV_PARAM_TYPE_REAL32)
            assert wait_msg(g1, "PARAM_VALUE", sysid=2).param_value == 20.0
            # vehicle 2 started at 25 m/s: its reported ground speed is now 20
            t_set = sim.world.t
            gp = wait_msg(g1, "GLOBAL_POSITION_INT", sysid=2, cond=lambda m: m.time_boot_ms > 1000 * t_set + 500)
            assert math.hypot(gp.vx, gp.vy) / 100.0 == pytest.approx(20.0, abs=0.3)
            # vehicle 1: settle on the new circle, then one lap of positions (~38 s at 25 m/s)
            t0 = sim.world.t
            pts = []
            deadline = time.monotonic() + 15.0
            while time.monotonic() < deadline:
                m = wait_msg(g0, "GLOBAL_POSITION_INT", sysid=1, timeout=1.0)
                if m is None or m.time_boot_ms < 1000 * (t0 + 40.0):
                    continue
                pts.append(frame.latlon_to_xy(np.array([m.lat * 1e-7, m.lon * 1e-7])))
                if m.time_boot_ms > 1000 * (t0 + 85.0):
                    break
            assert len(pts) > 100
            assert _circle_radius(np.array(pts)) == pytest.approx(150.0, rel=0.05)
    finally:
        g0.close()
        g1.close()
