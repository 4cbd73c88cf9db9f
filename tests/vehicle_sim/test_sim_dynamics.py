"""Closed-form and reference checks of the lateral dynamics, the LQR and the guidance."""

from __future__ import annotations

import math

import control
import numpy as np
import pytest
import scipy.linalg

from planner.frames import bearing, wrap_pi
from vehicle_sim.aircraft import Fleet
from vehicle_sim.guidance import loiter_heading
from vehicle_sim.lqr import (
    A_LAT,
    B_LAT,
    HeadingLoop,
    continuous_lqr_gain,
    discrete_lqr_gain,
    naive_sampled_loop,
    zoh_plant,
)
from vehicle_sim.navigator import Navigator, NavPoint


def test_matrices_are_the_papers():
    assert A_LAT[0].tolist() == [-2.382, 0, -30.1, 65.49, 0]
    assert A_LAT[1].tolist() == [-0.702, -16.06, 0.872, 0, 0]
    assert A_LAT[2].tolist() == [0.817, -16.65, -3.54, 0, 0]
    assert A_LAT[3].tolist() == [0, 1, 0, 0, 0]
    assert A_LAT[4].tolist() == [0, 0, 1, 0, 0]
    assert B_LAT[:, 0].tolist() == [0, -36.3, -0.673, 0, 0]
    assert B_LAT[:, 1].tolist() == [-7.41, -688, -68.0, 0, 0]


def test_continuous_lqr_satisfies_riccati_and_has_fast_pole():
    K, poles = continuous_lqr_gain()
    P = scipy.linalg.solve_continuous_are(A_LAT, B_LAT, np.eye(5), np.eye(2))
    np.testing.assert_allclose(K, B_LAT.T @ P, rtol=1e-8, atol=1e-10)
    fastest = poles[np.argmin(poles.real)]
    assert fastest.real == pytest.approx(-692.3, abs=1.0)
    assert np.all(poles.real < 0)


def test_gains_and_plant_equal_python_controls():
    # The simulator designs with SciPy's Riccati solvers (python-control costs 1.5 s to
    # import per process); python-control is the reference they must reproduce.
    K, poles = continuous_lqr_gain()
    Kc, _, poles_c = control.lqr(A_LAT, B_LAT, np.eye(5), np.eye(2))
    np.testing.assert_allclose(K, np.asarray(Kc), rtol=1e-9, atol=1e-12)
    np.testing.assert_allclose(np.sort_complex(poles), np.sort_complex(np.asarray(poles_c)), rtol=1e-8)
    for dt in (0.01, 0.05):
        Ad, Bd = zoh_plant(dt)
        ref = control.c2d(control.ss(A_LAT, B_LAT, np.eye(5), np.zeros((5, 2))), dt, "zoh")
        np.testing.assert_allclose(Ad, ref.A, rtol=1e-10, atol=1e-13)
        np.testing.assert_allclose(Bd, ref.B, rtol=1e-10, atol=1e-13)
        Kd, _, _ = control.dlqr(Ad, Bd, np.eye(5), np.eye(2))
        np.testing.assert_allclose(discrete_lqr_gain(Ad, Bd), np.asarray(Kd), rtol=1e-8, atol=1e-12)


def test_simulator_does_not_import_python_control():
    import subprocess
    import sys

    code = "import sys, vehicle_sim.runtime, vehicle_sim.lqr; print('control' in sys.modules)"
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=60, check=True)
    assert out.stdout.strip() == "False"


def test_trap_naive_sampled_continuous_gain_is_unstable():
    mags = np.abs(np.linalg.eigvals(naive_sampled_loop(0.01)))
    assert mags.max() == pytest.approx(6.39, abs=0.05)
    # and it really diverges: a 1 degree heading error blows up within a second
    phi = naive_sampled_loop(0.01)
    x = np.array([0, 0, 0, 0, math.radians(1.0)])
    for _ in range(100):
        x = phi @ x
    assert np.abs(x).max() > 1e6


@pytest.mark.parametrize("design", ["paper", "dlqr"])
def test_heading_loop_is_stable(design):
    loop = HeadingLoop(0.01, design)
    assert np.abs(loop.poles).max() < 1.0
    if design == "paper":
        # exact discretisation of the continuous closed loop: z = exp(s dt)
        K, poles = continuous_lqr_gain()
        np.testing.assert_allclose(np.sort(np.abs(loop.poles)), np.sort(np.exp(poles.real * 0.01)), rtol=1e-6)
    else:
        Ad, Bd = zoh_plant(0.01)
        Kd, _, _ = control.dlqr(Ad, Bd, np.eye(5), np.eye(2))
        np.testing.assert_allclose(loop.phi, Ad - Bd @ Kd, atol=1e-12)


@pytest.mark.parametrize("design", ["paper", "dlqr"])
def test_ninety_degree_heading_change_settles(design):
    loop = HeadingLoop(0.01, design)
    x = np.zeros((1, 5))
    cmd = np.array([math.pi / 2])
    hist = []
    for _ in range(3000):
        x = loop.step(x, cmd)
        hist.append(x[0, 4])
    hist = np.degrees(hist)
    # within 2 degrees after 10 s and stays there, rates die out
    assert np.all(np.abs(hist[1000:] - 90.0) < 2.0)
    # docs/vehicle_sim.md: under 0.5 degrees of overshoot. Measured 0.368 degrees for both
    # designs (at t = 10.3 s); the loop is linear and deterministic, so the documented bound
    # leaves its 0.13 degree margin to round-off and small changes of the gains.
    assert hist.max() < 90.5
    assert abs(hist[-1] - 90.0) < 0.1
    assert np.abs(x[0, :4]).max() < 1e-3


def test_loop_matches_continuous_simulation():
    # The sampled "paper" loop equals the continuous closed loop at the sample times.
    K, _ = continuous_lqr_gain()
    acl = A_LAT - B_LAT @ K
    x0 = np.array([0.5, 0.1, -0.05, 0.02, 0.3])
    ref = scipy.linalg.expm(acl * 1.0) @ x0
    loop = HeadingLoop(0.01, "paper")
    x = x0[None, :].copy()
    for _ in range(100):
        x = loop.step(x, np.zeros(1))
    np.testing.assert_allclose(x[0], ref, atol=1e-9)


@pytest.mark.parametrize("start_deg,goal_deg,expect_sign", [
    (10.0, 350.0, -1),    # short way is left (through north), not 340 degrees right
    (350.0, 10.0, +1),    # short way is right
    (170.0, -170.0, +1),  # across the +-180 seam, right
    (-170.0, 170.0, -1),  # across the seam, left
])
def test_turns_the_short_way(start_deg, goal_deg, expect_sign):
    loop = HeadingLoop()
    x = np.zeros((1, 5))
    x[0, 4] = wrap_pi(math.radians(start_deg))
    cmd = np.array([wrap_pi(math.radians(goal_deg))])
    x1 = loop.step(x, cmd)
    for _ in range(50):
        x1 = loop.step(x1, cmd)
    # yaw rate sign = turn direction (positive r turns right, clockwise)
    assert np.sign(x1[0, 2]) == expect_sign
    for _ in range(3000):
        x1 = loop.step(x1, cmd)
    assert abs(wrap_pi(x1[0, 4] - cmd[0])) < math.radians(0.5)


def test_turn_direction_in_the_plane():
    # Heading north at the origin, a waypoint to the east-north-east: turn right (cw).
    f = Fleet([[0.0, 0.0]], [0.0], [25.0], [100.0], loop=HeadingLoop())
    nav = Navigator(np.zeros((1, 2)))
    nav.set_route(0, (NavPoint(1000.0, 300.0, seq=1),))
    for _ in range(100):
        f.step(nav.headings(f.xy, f.speed, f.heading, lag_s=f.loop.ramp_lag_s))
    assert f.lat[0, 2] > 0 and f.xy[0, 0] > 0
    # mirror image: waypoint to the west: turn left
    f = Fleet([[0.0, 0.0]], [0.0], [25.0], [100.0], loop=HeadingLoop())
    nav.set_route(0, (NavPoint(-1000.0, 300.0, seq=1),))
    for _ in range(100):
        f.step(nav.headings(f.xy, f.speed, f.heading, lag_s=f.loop.ramp_lag_s))
    assert f.lat[0, 2] < 0 and f.xy[0, 0] < 0


def test_straight_flight_kinematics():
    # No lateral motion: position advances u*t along (sin psi, cos psi).
    psi = math.radians(30.0)
    f = Fleet([[10.0, 20.0]], [psi], [25.0], [100.0], loop=HeadingLoop())
    for _ in range(1000):
        f.step(np.array([psi]))
    np.testing.assert_allclose(f.xy[0], [10 + 250 * math.sin(psi), 20 + 250 * math.cos(psi)], atol=1e-9)


def test_guidance_is_eq8_in_our_convention():
    rng = np.random.default_rng(0)
    a = rng.uniform(-1000, 1000, (20, 2))
    b = rng.uniform(-1000, 1000, (20, 2))
    nav = Navigator(a)
    for i in range(20):
        nav.set_route(i, (NavPoint(*b[i], seq=1),))
    cmd = nav.headings(a, np.full(20, 25.0), np.zeros(20), lag_s=1.0)
    np.testing.assert_allclose(cmd, bearing(a, b))
    # paper's eq. 8 is -atan2(dy, dx), clockwise from east: ours = pi/2 + paper's
    paper = -np.arctan2(b[:, 1] - a[:, 1], b[:, 0] - a[:, 0])
    np.testing.assert_allclose(wrap_pi(cmd - (np.pi / 2 + paper)), 0.0, atol=1e-12)


def test_waypoint_capture_order_and_loiter_at_last():
    f = Fleet([[0.0, 0.0]], [0.0], [25.0], [100.0], loop=HeadingLoop())
    nav = Navigator(f.xy.copy())
    pts = [(0.0, 600.0), (600.0, 600.0), (600.0, 0.0)]
    nav.set_route(0, tuple(NavPoint(x, y, seq=k + 1, acceptance_m=50.0, loiter_radius_m=100.0)
                           for k, (x, y) in enumerate(pts)))
    events, dists = [], []
    for k in range(16000):
        f.step(nav.headings(f.xy, f.speed, f.heading, lag_s=f.loop.ramp_lag_s))
        ev = nav.update(f.xy, k * 0.01)
        for e in ev:
            events.append(e.seq)
            # reached means inside the acceptance radius of that point
            assert math.dist(f.xy[0], pts[e.seq - 1]) <= 50.0
        if k > 12000:
            dists.append(math.dist(f.xy[0], pts[-1]))
    assert events == [1, 2, 3]
    assert nav.complete[0]
    # circling the last waypoint at the requested radius
    assert min(dists) > 90.0 and max(dists) < 110.0


@pytest.mark.parametrize("direction", [1, -1])
def test_loiter_circle_radius_and_sense(direction):
    f = Fleet([[700.0, 0.0]], [0.0], [25.0], [100.0], loop=HeadingLoop())
    c = np.zeros((1, 2))
    ang = []
    rad = []
    for k in range(15000):
        f.step(loiter_heading(f.xy, c, np.array([150.0]), np.array([float(direction)]),
                              speed=f.speed, lag_s=f.loop.ramp_lag_s))
        if k > 9000:
            rad.append(math.hypot(*f.xy[0]))
            ang.append(math.atan2(f.xy[0, 0], f.xy[0, 1]))  # bearing from centre, cw from north
    assert abs(np.mean(rad) - 150.0) < 2.0 and np.ptp(rad) < 3.0
    # clockwise seen from above = bearing from the centre increases
    assert np.sign(np.unwrap(ang)[-1] - np.unwrap(ang)[0]) == direction
    # one lap takes 2 pi R / u
    laps = abs(np.unwrap(ang)[-1] - np.unwrap(ang)[0]) / (2 * np.pi)
    assert laps == pytest.approx((len(ang) * 0.01) * 25.0 / (2 * np.pi * 150.0), rel=0.02)


def test_vectorised_step_equals_individual_steps():
    rng = np.random.default_rng(1)
    n = 7
    xy = rng.uniform(0, 1000, (n, 2))
    hd = rng.uniform(-np.pi, np.pi, n)
    sp = rng.uniform(15, 30, n)
    cmd = rng.uniform(-np.pi, np.pi, n)
    batch = Fleet(xy, hd, sp, np.full(n, 100.0), loop=HeadingLoop())
    singles = [Fleet(xy[i:i + 1], hd[i:i + 1], sp[i:i + 1], [100.0], loop=HeadingLoop()) for i in range(n)]
    for _ in range(500):
        batch.step(cmd)
        for i, s in enumerate(singles):
            s.step(cmd[i:i + 1])
    for i, s in enumerate(singles):
        np.testing.assert_allclose(batch.xy[i], s.xy[0], atol=1e-9)
        np.testing.assert_allclose(batch.lat[i], s.lat[0], atol=1e-12)
