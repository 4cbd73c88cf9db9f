"""Compiled kernel of the L1 flight model; private to ``planner``.

The public entry point is :func:`planner.flight_model.fly_l1`, which documents the model.
Conventions: ENU metres, headings radians clockwise from north (the unit direction of
heading ``psi`` is ``(sin psi, cos psi)``), lateral acceleration positive to the right.
"""

from __future__ import annotations

import math

import numba as nb
import numpy as np

_jit = nb.njit(cache=True, nogil=True)

#: Sine of ArduPlane's track capture angle (45 deg).
CAPTURE_SINE = math.sqrt(0.5)

#: ArduPlane flies back at the active point once this many seconds of flight past it.
PAST_B_S = 3.0

#: In AUTO, ArduPlane flies toward a loiter point as a waypoint leg until it is within this
#: many loiter radii of it, then with the loiter law.
LOITER_CAPTURE_RADII = 3.0


@_jit
def eta_to(dx, dy, vx, vy):
    """Angle (rad, positive: ``(dx, dy)`` is to the right) from the velocity to a direction."""
    return -math.atan2(vx * dy - vy * dx, vx * dx + vy * dy)


@_jit
def l1_accel(x, y, vx, vy, px, py, bx, by, l1, damping):
    """ArduPlane's L1 lateral acceleration demand (m/s^2) to follow ``P -> B`` (see
    :func:`vehicle_sim.guidance.l1_lateral_accel`, the simulator's array version)."""
    speed = max(math.hypot(vx, vy), 0.1)
    abx, aby = bx - px, by - py
    ab_len = math.hypot(abx, aby)
    if ab_len < 1e-6:
        abx, aby = bx - x, by - y
        if math.hypot(abx, aby) < 1e-6:
            abx, aby = vx, vy
    norm = math.hypot(abx, aby)
    if norm == 0.0:
        return 0.0
    ux, uy = abx / norm, aby / norm
    ax, ay = x - px, y - py
    along = ax * ux + ay * uy
    right = ax * uy - ay * ux
    s = min(max(-right / max(l1, 0.1), -CAPTURE_SINE), CAPTURE_SINE)
    eta = math.asin(s) + eta_to(ux, uy, vx, vy)
    a_dist = math.hypot(ax, ay)
    if a_dist > l1 and along < -CAPTURE_SINE * max(a_dist, 1.0):
        eta = eta_to(px - x, py - y, vx, vy)
    elif along > ab_len + speed * PAST_B_S:
        eta = eta_to(bx - x, by - y, vx, vy)
    eta = min(max(eta, -0.5 * math.pi), 0.5 * math.pi)
    return 4.0 * damping * damping * speed * speed / l1 * math.sin(eta)


@_jit
def loiter_accel(x, y, vx, vy, cx, cy, radius, direction, period, damping, accel_limit):
    """ArduPlane's loiter law (``AP_L1_Control::update_loiter``): lateral acceleration
    demand (m/s^2, positive right) to circle ``(cx, cy)`` at ``radius`` (widened to the
    bank limit's ``V^2 / accel_limit``), ``direction`` +1 clockwise, -1 counter-clockwise.

    Outside the circle it captures it: the L1 demand toward the centre, until the circle's
    own demand (a PD on the radial error plus the centripetal term) asks for less in the
    circle's direction; on and inside the circle the circle's demand.
    """
    speed = max(math.hypot(vx, vy), 0.1)
    r = max(radius, speed * speed / accel_limit)
    omega = 2.0 * math.pi / period
    l1 = damping * period * speed / math.pi
    qx, qy = x - cx, y - cy
    dist = math.hypot(qx, qy)
    if dist > 0.1:
        ux, uy = qx / dist, qy / dist
    else:
        ux, uy = vx / speed, vy / speed
    v_t = vx * uy - vy * ux              # clockwise tangential speed
    v_in = -(vx * ux + vy * uy)          # speed toward the centre
    nu = min(max(math.atan2(v_t, v_in), -0.5 * math.pi), 0.5 * math.pi)
    a_cap = 4.0 * damping * damping * speed * speed / l1 * math.sin(nu)
    err = dist - r
    pd = err * omega * omega - v_in * 2.0 * damping * omega
    if v_in < 0.0 and direction * v_t < 0.0:
        pd = max(pd, 0.0)                # flying the wrong way: never turn further from the circle
    a_circ = direction * (pd + v_t * v_t / max(0.5 * r, r + err))
    if err > 0.0 and direction * a_cap < direction * a_circ:
        return a_cap
    return a_circ


@_jit
def passed(x, y, px, py, bx, by):
    """Whether ``(x, y)`` is past the line through ``B`` square to ``P -> B``."""
    abx, aby = bx - px, by - py
    ab2 = abx * abx + aby * aby
    if ab2 < 1e-4:
        return True
    return (x - px) * abx + (y - py) * aby >= ab2


@_jit
def turn_angle(px, py, bx, by, cx, cy):
    """Heading change (rad) from ``P -> B`` to ``B -> C``; 90 deg when a leg has no length."""
    ax, ay = bx - px, by - py
    dx, dy = cx - bx, cy - by
    if math.hypot(ax, ay) < 1.0 or math.hypot(dx, dy) < 1.0:
        return 0.5 * math.pi
    d = math.atan2(dx, dy) - math.atan2(ax, ay)
    return math.atan2(math.sin(d), math.cos(d))


@_jit
def fly(wps, acceptance, x0, y0, psi0, rate0, speed, accel_limit, l1, damping, wp_radius, roll_lag, dt, max_steps,
        goal_radius, out_xy, out_active, loiter_radius=0.0, loiter_dir=1.0, loiter_steps=0, period=17.0):
    """Fly ``wps[1:]`` from ``(x0, y0, psi0)`` turning at ``rate0`` (rad/s); fill ``out_xy`` (max_steps + 1, 2) and
    ``out_active`` (max_steps + 1,) and return how many samples were written.

    ``acceptance[k] > 0`` is waypoint ``k``'s acceptance distance (ArduPlane's param2,
    which replaces its turn distance); ``<= 0`` leaves the turn distance. The flight
    ends once the last waypoint is within ``goal_radius`` or passed.

    With ``loiter_radius > 0`` the last waypoint is a loiter (``NAV_LOITER_UNLIM``) of that
    radius and direction (``loiter_dir`` +1 clockwise): flown as a leg until it is within
    :data:`LOITER_CAPTURE_RADII` radii, then with :func:`loiter_accel` (L1 period
    ``period``) for ``loiter_steps`` steps, which end the flight; ``out_active`` is
    ``n_wp`` on those samples.
    """
    n_wp = wps.shape[0]
    x, y, psi, rate = x0, y0, psi0, rate0
    px, py = x0, y0
    k = 1
    blend = 1.0 - math.exp(-dt / roll_lag) if roll_lag > 0.0 else 1.0
    out_xy[0, 0], out_xy[0, 1], out_active[0] = x, y, k
    n = 1
    circling = False
    circled = 0
    for _ in range(max_steps):
        vx, vy = speed * math.sin(psi), speed * math.cos(psi)
        if loiter_radius > 0.0 and not circling and k == n_wp - 1:
            circling = math.hypot(x - wps[k, 0], y - wps[k, 1]) <= LOITER_CAPTURE_RADII * loiter_radius
        if circling:
            a = loiter_accel(x, y, vx, vy, wps[k, 0], wps[k, 1], loiter_radius, loiter_dir, period, damping,
                             accel_limit)
        else:
            a = l1_accel(x, y, vx, vy, px, py, wps[k, 0], wps[k, 1], l1, damping)
        a = min(max(a, -accel_limit), accel_limit)
        rate += (a / speed - rate) * blend
        psi += rate * dt
        x += speed * math.sin(psi) * dt
        y += speed * math.cos(psi) * dt
        out_xy[n, 0], out_xy[n, 1], out_active[n] = x, y, n_wp if circling else k
        n += 1
        if circling:
            circled += 1
            if circled >= loiter_steps:
                break
            continue
        bx, by = wps[k, 0], wps[k, 1]
        d = math.hypot(x - bx, y - by)
        if k == n_wp - 1:
            if loiter_radius > 0.0:
                continue
            if d <= goal_radius or passed(x, y, px, py, bx, by):
                break
            continue
        if acceptance[k] > 0.0:
            reach = acceptance[k]
        else:
            frac = min(abs(turn_angle(px, py, bx, by, wps[k + 1, 0], wps[k + 1, 1])), 0.5 * math.pi) / (0.5 * math.pi)
            reach = min(wp_radius, l1) * frac
        if d <= reach or passed(x, y, px, py, bx, by):
            px, py = bx, by
            k += 1
            # ArduPlane's set_next_WP: already past the new point's finish line, the leg
            # starts where the aircraft is.
            if passed(x, y, px, py, wps[k, 0], wps[k, 1]):
                px, py = x, y
    return n


def empty_outputs(max_steps: int) -> tuple[np.ndarray, np.ndarray]:
    """Output buffers for :func:`fly`."""
    return np.empty((max_steps + 1, 2)), np.empty(max_steps + 1, dtype=np.int64)
