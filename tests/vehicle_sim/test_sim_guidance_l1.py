"""``[sim] guidance = "l1"``: ArduPlane's L1 line following beside the paper's pure pursuit.

Closed forms of the law, then measurements on the paper's airframe (100 Hz, the LQR
heading loop): convergence to a line, a 90-degree corner against pure pursuit, the turn
radius against the bank limit, turn anticipation and the passed-point test; the ``[sim]``
section's parsing, and launch altitudes in the altitude layers. Everything is
deterministic (no random stream is drawn) and every loop is bounded by a step count.
"""

from __future__ import annotations

import copy
import math
from pathlib import Path

import numpy as np
import pytest

from gcs.scenario import parse_scenario
from planner.mission import G0, agent_altitudes, turn_radius_m
from planner.schema import ScenarioError, load_toml
from vehicle_sim.aircraft import Fleet
from vehicle_sim.guidance import (
    heading_rate_gain,
    l1_distance,
    l1_heading,
    l1_lateral_accel,
    lateral_accel_limit,
    passed_point,
    turn_distance,
)
from vehicle_sim.lqr import HeadingLoop
from vehicle_sim.navigator import LOITER, ROUTE, Navigator, NavPoint
from vehicle_sim.scenario import SimConfig, load_sim_scenario, parse_sim_scenario
from vehicle_sim.world import World

ROOT = Path(__file__).parents[2]
DT = 0.01
U = 25.0


# -- helpers -------------------------------------------------------------------------------
def _flight(config: SimConfig, route, *, start=(0.0, 0.0), heading_deg=0.0, bank_deg=45.0, seconds=60.0,
            leg_from=None, design="paper"):
    """Fly aircraft at ``U`` along ``route`` (tuple of NavPoint) with Fleet + Navigator,
    one per entry of ``bank_deg`` (a float: one aircraft), all from ``start``.

    Returns positions (K, 2), ground velocities (K, 2), navigator modes (K,) after each
    step (each with an aircraft axis after K when ``bank_deg`` is a list), and the Reached
    events as ``(seq, t, distance to the point)`` (of the first aircraft).
    """
    banks = np.atleast_1d(np.asarray(bank_deg, dtype=float))
    n = banks.size
    loop = HeadingLoop(DT, design)
    f = Fleet([start] * n, [math.radians(heading_deg)] * n, [U] * n, [100.0] * n, loop=loop)
    nav = Navigator(f.xy.copy(), config=config, speed=f.speed, bank_limit_deg=banks,
                    rate_gain=heading_rate_gain(loop))
    for i in range(n):
        nav.set_route(i, tuple(route), from_xy=f.xy[i] if leg_from is None else leg_from)
    steps = int(round(seconds / DT))
    xy, vel, mode, reached = np.empty((steps, n, 2)), np.empty((steps, n, 2)), np.empty((steps, n), dtype=int), []
    for k in range(steps):
        f.step(nav.headings(f.xy, f.speed, f.heading, lag_s=loop.ramp_lag_s, velocity=f.ground_velocity()))
        for ev in nav.update(f.xy, (k + 1) * DT):
            if ev.agent == 0:
                p = route[ev.seq - 1]
                reached.append((ev.seq, ev.t, math.dist(f.xy[0], (p.x, p.y))))
        xy[k], vel[k], mode[k] = f.xy, f.ground_velocity(), nav.mode
    if np.ndim(bank_deg) == 0:
        xy, vel, mode = xy[:, 0], vel[:, 0], mode[:, 0]
    return xy, vel, mode, reached


def _radii(vel: np.ndarray) -> np.ndarray:
    """Flown turn radius (K-1,) (m) from consecutive ground velocities: |V| / course rate."""
    course = np.unwrap(np.arctan2(vel[:, 0], vel[:, 1]))
    rate = np.abs(np.diff(course)) / DT
    return np.hypot(vel[1:, 0], vel[1:, 1]) / np.maximum(rate, 1e-12)


def _route(points, *, acceptance_m=50.0):
    return tuple(NavPoint(float(x), float(y), seq=k + 1, acceptance_m=acceptance_m) for k, (x, y) in enumerate(points))


L1 = SimConfig(guidance="l1")
PURSUIT = SimConfig()


# -- the law in closed form ------------------------------------------------------------
def test_heading_rate_gain_is_the_steady_rate_of_a_held_error():
    """The conversion's ratio, measured: hold the command ``e`` ahead of the heading and
    time the steady turn rate."""
    for design in ("paper", "dlqr"):
        loop = HeadingLoop(DT, design)
        gain = heading_rate_gain(loop)
        x = np.zeros((1, 5))
        e = 0.3
        for _ in range(3000):   # 30 s, the slow pole (|z| = 0.9947) has decayed by 1e-7
            x = loop.step(x, x[:, 4] + e)
        turned = 0.0
        for _ in range(100):   # 1 s more, summing the (wrapped) heading increments
            psi0 = x[0, 4]
            x = loop.step(x, x[:, 4] + e)
            turned += math.remainder(x[0, 4] - psi0, 2 * math.pi)
        rate = turned / 1.0
        assert rate == pytest.approx(gain * e, rel=1e-6)
        assert gain == pytest.approx(1.0 / loop.ramp_lag_s, rel=1e-3)   # the same loop seen through a ramp


def test_l1_distance_and_demand_are_ardupilots_closed_forms():
    # L1 = damping * period * V / pi; K = 4 damping^2 (2 at damping 1/sqrt 2, Park's law).
    assert l1_distance(25.0, period_s=17.0, damping=0.75) == pytest.approx(0.75 * 17.0 * 25.0 / math.pi)
    l1 = l1_distance(25.0, period_s=17.0, damping=0.75)
    prev, point = np.array([[0.0, 0.0]]), np.array([[0.0, 1000.0]])
    north = np.array([[0.0, 25.0]])
    # On the line, along it: nothing.
    assert l1_lateral_accel(np.array([[0.0, 300.0]]), north, prev, point, period_s=17.0, damping=0.75)[0] == 0.0
    # 30 m left (west) of a northbound track, flying north: turn right, a = K V^2/L1 * y/L1.
    a = l1_lateral_accel(np.array([[-30.0, 300.0]]), north, prev, point, period_s=17.0, damping=0.75)[0]
    assert a == pytest.approx(4 * 0.75 ** 2 * 25.0 ** 2 / l1 * (30.0 / l1))
    # Mirror image: right of the track, the same demand to the left.
    b = l1_lateral_accel(np.array([[30.0, 300.0]]), north, prev, point, period_s=17.0, damping=0.75)[0]
    assert b == pytest.approx(-a)
    # On the line, heading 20 deg right of it: eta = -20 deg.
    v = 25.0 * np.array([[math.sin(math.radians(20)), math.cos(math.radians(20))]])
    c = l1_lateral_accel(np.array([[0.0, 300.0]]), v, prev, point, period_s=17.0, damping=0.75)[0]
    assert c == pytest.approx(-4 * 0.75 ** 2 * 25.0 ** 2 / l1 * math.sin(math.radians(20)))
    # Far off the line the L1 point is held at 45 deg off the track (ArduPlane's capture angle).
    d = l1_lateral_accel(np.array([[-900.0, 300.0]]), north, prev, point, period_s=17.0, damping=0.75)[0]
    assert d == pytest.approx(4 * 0.75 ** 2 * 25.0 ** 2 / l1 * math.sqrt(0.5))
    # Flying away from the line's start, beyond L1 and behind the 135 deg arc: fly at the start;
    # heading straight away from it, eta is limited to 90 deg.
    e = l1_lateral_accel(np.array([[0.0, -500.0]]), -north, prev, point, period_s=17.0, damping=0.75)[0]
    assert abs(e) == pytest.approx(4 * 0.75 ** 2 * 25.0 ** 2 / l1)
    # More than 3 s past the end, flying on: head back to the end.
    f = l1_lateral_accel(np.array([[-1.0, 1200.0]]), north, prev, point, period_s=17.0, damping=0.75)[0]
    assert abs(f) == pytest.approx(4 * 0.75 ** 2 * 25.0 ** 2 / l1, rel=1e-3)


def test_l1_heading_caps_the_demand_at_the_bank_limit():
    loop = HeadingLoop()
    gain = heading_rate_gain(loop)
    prev, point = np.array([[0.0, 0.0]] * 2), np.array([[0.0, 1000.0]] * 2)
    # 10 m off, flying along the line; 900 m off, flying away from it (eta = 90 deg).
    xy = np.array([[-10.0, 300.0], [-900.0, 300.0]])
    vel = np.array([[0.0, 25.0], [-25.0, 0.0]])
    limit = lateral_accel_limit(np.array([45.0, 45.0]))
    assert limit[0] == pytest.approx(G0)
    heading = np.array([0.0, -0.5 * math.pi])
    cmd = l1_heading(xy, vel, heading, prev, point, period_s=17.0, damping=0.75, accel_limit=limit,
                     rate_gain=gain)
    demand = l1_lateral_accel(xy, vel, prev, point, period_s=17.0, damping=0.75)
    assert demand[0] < G0 < demand[1]
    assert cmd[0] == pytest.approx(demand[0] / (25.0 * gain))            # below the cap: the demand itself
    assert cmd[1] - heading[1] == pytest.approx(G0 / (25.0 * gain))      # the cap, g tan(45 deg)


def test_turn_distance_and_passed_point():
    # ArduPlane: min(radius, L1), linear in the turn angle below 90 deg.
    assert turn_distance(90.0, math.pi / 2, 101.0) == pytest.approx(90.0)
    assert turn_distance(90.0, -math.pi, 101.0) == pytest.approx(90.0)
    assert turn_distance(150.0, math.pi / 2, 101.0) == pytest.approx(101.0)
    assert turn_distance(90.0, math.radians(30.0), 101.0) == pytest.approx(30.0)
    assert turn_distance(90.0, 0.0, 101.0) == 0.0
    prev, point = np.zeros((3, 2)), np.array([[0.0, 100.0]] * 3)
    xy = np.array([[40.0, 99.0], [-40.0, 100.0], [5.0, 130.0]])
    np.testing.assert_array_equal(passed_point(xy, prev, point), [False, True, True])
    # A leg of no length is passed at once (nothing to fly).
    assert passed_point(np.array([[9.0, 9.0]]), np.zeros((1, 2)), np.zeros((1, 2)))[0]


# -- (a) a straight leg with a cross-track offset ---------------------------------------
@pytest.mark.parametrize("offset_m", [20.0, -30.0])
def test_a_cross_track_offset_decays_inside_the_lagged_second_order_envelope(offset_m):
    """Linearised, the L1 law is ``y'' + 2 z w y' + w^2 y = 0`` with ``w = 2 pi / period``
    and ``z = damping`` (that is what ``K = 4 z^2`` and ``L1 = z T V / pi`` are chosen
    for); from rest at ``y0`` its envelope is ``|y0| exp(-z w t) / sqrt(1 - z^2)``. The
    heading loop delays every turn by at most its ramp lag ``tau`` (2.83 s), so the flown
    error must stay inside that envelope shifted by ``tau``. 20 and 30 m are inside the
    linear range (below L1 / sqrt 2 = 71 m, and a demand under the bank limit)."""
    cfg = L1
    w = 2 * math.pi / cfg.l1_period_s
    z = cfg.l1_damping
    tau = HeadingLoop().ramp_lag_s
    xy, _, _, _ = _flight(cfg, _route([(0.0, 5000.0)]), start=(offset_m, 0.0), seconds=60.0, leg_from=(0.0, 0.0))
    t = np.arange(1, xy.shape[0] + 1) * DT
    envelope = abs(offset_m) * np.exp(-z * w * np.maximum(t - tau, 0.0)) / math.sqrt(1 - z * z)
    assert np.all(np.abs(xy[:, 0]) <= envelope)
    # After 40 s (2.4 periods) the envelope is 0.11 m (20 m) / 0.17 m (30 m).
    assert abs(xy[int(40.0 / DT) - 1, 0]) < abs(offset_m) * math.exp(-z * w * (40.0 - tau)) / math.sqrt(1 - z * z)
    assert np.abs(xy[int(40.0 / DT):, 0]).max() < 0.01


def test_a_distant_line_is_joined_at_the_45_degree_capture_angle():
    # 600 m off, flying parallel: the aircraft turns in to about 45 deg (ArduPlane's capture
    # angle; the heading loop overshoots it by a few degrees), holds it, then rolls out.
    xy, vel, _, _ = _flight(L1, _route([(0.0, 6000.0)]), start=(600.0, 0.0), seconds=60.0, leg_from=(0.0, 0.0))
    course = np.degrees(np.arctan2(vel[:, 0], vel[:, 1]))
    assert -50.0 < course.min() < -45.0
    assert course[int(15.0 / DT)] == pytest.approx(-45.0, abs=1.0)
    assert abs(xy[-1, 0]) < 0.5


# -- (b) a 90-degree corner: L1 against pure pursuit ------------------------------------
def _corner_metrics(xy: np.ndarray, corner_y: float) -> tuple[float, float]:
    """(overshoot, inside cut) (m) of a track around the corner (0, corner_y) of the legs
    (0, 0) -> (0, corner_y) -> east: the largest distance from the polyline outside it
    (north of the second leg or west of the first) and inside it (the corner's quadrant)."""
    x, y = xy[:, 0], xy[:, 1] - corner_y
    outside = np.maximum(np.maximum(y, 0.0), np.maximum(-x, 0.0))
    inside = np.where((x > 0) & (y < 0), np.minimum(x, -y), 0.0)
    return float(outside.max()), float(inside.max())


def test_a_90_degree_corner_l1_overshoots_far_less_than_pursuit():
    """Both modes fly the same two legs with the ground station's 50 m acceptance radius
    (its param2). Pursuit turns when 50 m short and, behind its 2.8 s heading lag, swings
    wide of the new leg. L1 starts the turn at ArduPlane's turn distance (min(WP_RADIUS
    90 m, L1 101 m) for 90 deg) and rolls onto the new line. Bound: the fillet depth
    ``R (sec 45 deg - 1)`` (26.4 m at R = 63.7 m), the inside cut of the ideal turn of
    radius R tangent to both legs: l1 must overshoot less than a perfect turn cuts, and
    (turning no tighter than R) cut no deeper than it."""
    route = _route([(0.0, 800.0), (800.0, 800.0)])
    r = turn_radius_m(U, 45.0)
    fillet = r * (1.0 / math.cos(math.radians(45.0)) - 1.0)
    out = {}
    for name, cfg in (("pursuit", PURSUIT), ("l1", L1)):
        xy, _, _, reached = _flight(cfg, route, seconds=62.0)
        before_end = xy[:, 0] < 600.0   # the corner, not the circle at the end
        out[name] = _corner_metrics(xy[before_end], 800.0)
        out[name + "_switch"] = reached[0][2]
    (p_over, p_in), (l_over, l_in) = out["pursuit"], out["l1"]
    figures = f"overshoot / inside cut: pursuit {p_over:.1f} / {p_in:.1f} m, l1 {l_over:.1f} / {l_in:.1f} m"
    assert out["pursuit_switch"] == pytest.approx(50.0, abs=0.3)
    assert out["l1_switch"] == pytest.approx(90.0, abs=0.3)
    assert l_over < 0.25 * p_over, figures   # measured 6.5 m against 38.9 m
    assert l_over < fillet, figures
    assert p_over > fillet, figures          # what the L1 mode is for
    # Inside, L1 cuts more than pursuit (21.7 against 7.9 m: pursuit turns late and swings
    # wide), but no deeper than the ideal fillet: it never turns tighter than R.
    assert p_in < l_in < fillet, figures


def test_a_square_circuit_is_flown_on_its_legs_with_l1():
    # 300 m legs, four 90 deg corners: the mean distance from the polyline (a measure of
    # how much of the time the aircraft is off its legs).
    pts = [(0.0, 300.0), (300.0, 300.0), (300.0, 0.0), (600.0, 0.0), (600.0, 300.0)]
    poly = np.array([(0.0, 0.0)] + pts)

    def mean_dev(cfg):
        xy, _, mode, reached = _flight(cfg, _route(pts), seconds=80.0)
        assert [s for s, _, _ in reached] == [1, 2, 3, 4, 5]
        xy = xy[mode == ROUTE]
        best = np.full(len(xy), np.inf)
        for a, b in zip(poly[:-1], poly[1:]):
            t = np.clip(((xy - a) @ (b - a)) / ((b - a) @ (b - a)), 0.0, 1.0)
            best = np.minimum(best, np.hypot(*(xy - (a + t[:, None] * (b - a))).T))
        return best.mean()

    pursuit, l1 = mean_dev(PURSUIT), mean_dev(L1)
    assert l1 < pursuit / 3.0                # measured 4.5 m against 18.9 m


# -- (c) the bank limit ----------------------------------------------------------------
#: A route of 90, 135 and 180 deg turns entered by a perpendicular capture, and its start.
HARD_ROUTE = _route([(0.0, 400.0), (400.0, 400.0), (0.0, 0.0), (0.0, 600.0), (0.0, 200.0), (500.0, 200.0)])
HARD_START = {"start": (-400.0, -200.0), "heading_deg": 90.0, "seconds": 150.0, "leg_from": (0.0, 0.0)}


def _route_radii(vel: np.ndarray, mode: np.ndarray) -> np.ndarray:
    """Flown radii (m) of the steps flown on the route (loiter, the same in both modes, left out)."""
    flying = (mode[1:] == ROUTE) & (mode[:-1] == ROUTE)
    return _radii(vel)[flying]


def test_l1_never_turns_tighter_than_the_bank_limit_allows():
    """At bank limits 45 and 30 deg the course rate never exceeds ``g tan(bank) / u``, so
    the flown radius is at least ``AgentSpec.turn_radius_m`` (2 % tolerance: the heading
    loop's course-rate response to a changing error can exceed its steady value by at
    most the sum of the negative lobes of its impulse response, 3 %, and only for an
    error that flips sign every step). The limit is reached (within 5 %), so the check
    bites."""
    banks = [45.0, 30.0]
    # 200 s: the 30 deg aircraft joins its last circle (110 m) from outside under the loiter
    # law and counts it reached some 50 s after the 45 deg one.
    _, vel, mode, reached = _flight(L1, HARD_ROUTE, bank_deg=banks, **{**HARD_START, "seconds": 200.0})
    assert [s for s, _, _ in reached] == [1, 2, 3, 4, 5, 6]
    assert np.all(mode[-1] == LOITER)        # both flew the whole route (measured: R to 0.01 %)
    for i, bank in enumerate(banks):
        r = turn_radius_m(U, bank)
        radii = _route_radii(vel[:, i], mode[:, i])
        assert r * (1.0 - 0.02) <= radii.min() <= r * 1.05, (bank, radii.min(), r)


def test_pursuit_knows_no_bank_limit():
    # The paper's guidance on the same route turns tighter than a 45 deg bank allows
    # (measured: 33.5 m against 63.7 m).
    _, vel, mode, _ = _flight(PURSUIT, HARD_ROUTE, **HARD_START)
    assert _route_radii(vel, mode).min() < turn_radius_m(U, 45.0)


# -- switching: turn anticipation and the passed point ----------------------------------
@pytest.mark.parametrize("turn_deg,expect_m", [(90.0, 90.0), (120.0, 90.0), (60.0, 60.0), (30.0, 30.0)])
def test_a_waypoint_is_reached_at_its_turn_distance_unless_the_item_gives_its_own(turn_deg, expect_m):
    # ArduPlane's verify_nav_wp: turn distance = min(WP_RADIUS 90, L1 = 101 m) * turn / 90
    # deg when the item has no acceptance distance (param2 = 0); the item's own when it has.
    a = math.radians(turn_deg)
    points = [(0.0, 600.0), (600.0 * math.sin(a), 600.0 + 600.0 * math.cos(a))]
    route = tuple(NavPoint(float(x), float(y), seq=k + 1) for k, (x, y) in enumerate(points))
    _, _, _, reached = _flight(L1, route, seconds=23.0)   # 600 m at 25 m/s: 24 s to the point
    assert reached[0][0] == 1 and reached[0][2] == pytest.approx(expect_m, abs=0.3)
    for given in (20.0, 120.0):
        route = tuple(NavPoint(float(x), float(y), seq=k + 1, acceptance_m=given, acceptance_given=True)
                      for k, (x, y) in enumerate(points))
        _, _, _, reached = _flight(L1, route, seconds=23.6)    # 580 m: 23.2 s
        assert reached[0][2] == pytest.approx(given, abs=0.3)


def test_a_point_out_of_reach_is_passed_not_circled():
    # A 1 m acceptance radius 60 m ahead and 30 m to the side, the last point: pursuit
    # (radius 64 m) can never get inside it and circles it; L1 counts it as reached when
    # its projection on the leg reaches the point (ArduPlane's "passed waypoint").
    route = (NavPoint(30.0, 60.0, seq=1, acceptance_m=1.0),)
    _, _, mode, reached = _flight(SimConfig(guidance="l1", wp_radius_m=0.0), route, seconds=60.0)
    assert len(reached) == 1 and reached[0][1] < 5.0 and reached[0][2] > 1.0
    assert mode[-1] == LOITER
    _, _, pmode, preached = _flight(PURSUIT, route, seconds=60.0)
    assert preached == [] and np.all(pmode == ROUTE)


def test_the_next_leg_starts_where_the_aircraft_is_when_it_is_already_past_it():
    # ArduPlane's set_next_WP: the aircraft passed point 1 (reached by passing) and is
    # already beyond point 2's finish line seen from point 1: the leg starts where it is.
    f_xy = np.array([[0.0, 0.0]])
    nav = Navigator(f_xy, config=L1, speed=[U], bank_limit_deg=[45.0], rate_gain=0.35)
    nav.set_route(0, _route([(0.0, 100.0), (0.0, 150.0)], acceptance_m=1.0), from_xy=(0.0, 0.0))
    ev = nav.update(np.array([[3.0, 160.0]]), 1.0)
    assert [e.seq for e in ev] == [1]
    np.testing.assert_allclose(nav.prev[0], [3.0, 160.0])
    np.testing.assert_allclose(nav.point[0], [0.0, 150.0])


# -- the world, the section, the altitudes ----------------------------------------------
BASE = load_toml(ROOT / "scenarios" / "paper-horizontal.toml")


def _doc(**sections) -> dict:
    doc = copy.deepcopy(BASE)
    for name, keys in sections.items():
        doc.setdefault(name, {}).update(keys)
    return doc


def test_sim_section_defaults_and_values(write_scenario):
    sc = load_sim_scenario(write_scenario())
    assert sc.sim == SimConfig() and sc.sim.guidance == "pursuit" and not sc.sim.l1
    assert (sc.sim.l1_period_s, sc.sim.l1_damping, sc.sim.wp_radius_m) == (17.0, 0.75, 90.0)
    sc = load_sim_scenario(write_scenario("""
        [sim]
        guidance = "l1"
        l1_period_s = 20
        l1_damping = 0.8
        wp_radius_m = 60.0
    """))
    assert sc.sim == SimConfig(guidance="l1", l1_period_s=20.0, l1_damping=0.8, wp_radius_m=60.0)


@pytest.mark.parametrize("extra,key", [
    ('[sim]\nguidance = "foo"\n', "sim.guidance"),
    ("[sim]\nguidance = 1\n", "sim.guidance"),
    ("[sim]\nl1_period_s = 0.5\n", "sim.l1_period_s"),
    ("[sim]\nl1_period_s = 61\n", "sim.l1_period_s"),
    ('[sim]\nl1_period_s = "17"\n', "sim.l1_period_s"),
    ("[sim]\nl1_damping = 0.5\n", "sim.l1_damping"),
    ("[sim]\nl1_damping = 1.2\n", "sim.l1_damping"),
    ("[sim]\nwp_radius_m = -1.0\n", "sim.wp_radius_m"),
    ("[sim]\nl1_periods = 17\n", "sim.l1_periods"),
    ("sim = 3\n", "sim"),
])
def test_sim_section_errors_name_the_key(write_scenario, extra, key):
    # A top-level "sim = 3" must come before the first table: prepend it to the base.
    path = write_scenario(base=extra + write_scenario.base) if extra.startswith("sim =") else write_scenario(extra)
    with pytest.raises(ScenarioError) as info:
        load_sim_scenario(path)
    assert info.value.key == key


def test_sim_config_validates_itself():
    for kwargs in ({"guidance": "L1"}, {"l1_period_s": 0.0}, {"l1_damping": 0.1}, {"wp_radius_m": -5.0}):
        with pytest.raises(ValueError):
            SimConfig(**kwargs)


def test_the_ground_station_accepts_and_ignores_the_sim_section():
    sc = parse_scenario(_doc(sim={"guidance": "l1", "l1_period_s": 20.0}))
    plain = parse_scenario(copy.deepcopy(BASE))
    assert sc.mission == plain.mission and sc.planner == plain.planner
    with pytest.raises(ScenarioError) as info:
        parse_scenario({**copy.deepcopy(BASE), "sim": 3})
    assert info.value.key == "sim"


def test_the_world_flies_l1_with_each_agents_bank_limit():
    doc = _doc(sim={"guidance": "l1"})
    doc["agents"][1]["bank_limit_deg"] = 30.0
    world = World(parse_sim_scenario(doc), seed=1)
    nav = world.navigator
    assert nav.config.l1
    np.testing.assert_allclose(nav.accel_limit[:2], [G0, G0 * math.tan(math.radians(30.0))])
    assert nav.rate_gain == pytest.approx(heading_rate_gain(world.fleet.loop))
    start = world.agent_xy[1].copy()
    world.set_mission(1, [[start[0] + 600.0, start[1]], [start[0] + 600.0, start[1] + 600.0]])
    np.testing.assert_allclose(nav.prev[1], start)
    vel, mode = [], []
    for _ in range(5500):   # 55 s: both points (1200 m of legs), the second at a 90 deg turn
        world.step()
        vel.append(world.agent_velocity[1].copy())
        mode.append(nav.mode[1])
    assert [e.seq for e in world.drain_reached() if e.agent == 1] == [1, 2]
    spec = world.scenario.mission.agents[1]
    flying = (np.array(mode[1:]) == ROUTE) & (np.array(mode[:-1]) == ROUTE)
    assert _radii(np.array(vel))[flying].min() >= spec.turn_radius_m * 0.98
    # A later mission's first leg starts where the aircraft is then, not at launch.
    here = world.agent_xy[1].copy()
    world.set_mission(1, [[200.0, 200.0]])
    np.testing.assert_allclose(nav.prev[1], here)


def test_pursuit_is_the_default_and_unchanged():
    """No [sim] and guidance = "pursuit" fly the same world, step for step; l1 does not."""
    tracks = {}
    for name, doc in (("none", copy.deepcopy(BASE)), ("pursuit", _doc(sim={"guidance": "pursuit"})),
                      ("l1", _doc(sim={"guidance": "l1"}))):
        world = World(parse_sim_scenario(doc), seed=1, sensor=False)
        world.set_mission(0, [[1000.0, 400.0], [1000.0, 1000.0]])
        world.run_until(40.0)
        tracks[name] = world.agent_xy.copy()
    np.testing.assert_array_equal(tracks["none"], tracks["pursuit"])
    assert not np.allclose(tracks["none"][0], tracks["l1"][0])


def test_launch_altitudes_follow_the_altitude_layers():
    doc = _doc(planner={"altitude_layers_m": 60.0})
    sc = parse_sim_scenario(doc)
    layers = agent_altitudes(sc.mission, sc.planner)
    base = np.array([a.alt for a in sc.mission.agents])
    np.testing.assert_allclose(layers, base + 60.0 * np.arange(len(base)))
    world = World(sc, seed=1)
    np.testing.assert_allclose(world.fleet.alt, layers)
    np.testing.assert_allclose(world.safety._alt, layers)
    world.run_until(20.0)   # no mission yet: they hold their layers
    np.testing.assert_allclose(world.fleet.alt, layers)
    # The paper's: no layers, every aircraft at its own alt.
    plain = World(parse_sim_scenario(copy.deepcopy(BASE)), seed=1)
    np.testing.assert_allclose(plain.fleet.alt, base)
    with pytest.raises(ScenarioError) as info:
        parse_sim_scenario(_doc(planner={"altitude_layers_m": -1.0}))
    assert info.value.key == "planner.altitude_layers_m"
