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
def _switch_distance(wps, acceptance, px, py, k, l1, wp_radius):
    """How close to waypoint ``k`` (m) the leg from ``(px, py)`` switches to the next: its
    acceptance distance when it has one, else ArduPlane's turn distance (0 for the last)."""
    if k >= wps.shape[0] - 1:
        return 0.0
    if acceptance[k] > 0.0:
        return acceptance[k]
    turn = abs(turn_angle(px, py, wps[k, 0], wps[k, 1], wps[k + 1, 0], wps[k + 1, 1]))
    return min(wp_radius, l1) * (min(turn, 0.5 * math.pi) / (0.5 * math.pi))


@_jit
def fly_from(wps, acceptance, x, y, psi, rate, px, py, k, n, speed, accel_limit, l1, damping, wp_radius, roll_lag, dt,
             max_steps, goal_radius, out_xy, out_active, loiter_radius, loiter_dir, loiter_steps, period, stop_k):
    """Fly ``wps[k:]`` on from a state: the first ``n`` samples are in ``out_xy``
    (max_steps + 1, 2) and ``out_active`` (max_steps + 1,) (a flight's start: ``n = 1``,
    ``k = 1``, ``(px, py) = (x, y) = wps[0]``), the aircraft at ``(x, y)`` heading ``psi``
    turning at ``rate`` (rad/s), flying the leg from ``(px, py)`` to waypoint ``k``. It
    goes on until ``n - 1`` steps are flown in all, or the flight ends, or (``stop_k > 0``)
    waypoint ``stop_k`` becomes the active one.

    ``acceptance[k] > 0`` is waypoint ``k``'s acceptance distance (ArduPlane's param2,
    which replaces its turn distance); ``<= 0`` leaves the turn distance. The flight
    ends once the last waypoint is within ``goal_radius`` or passed.

    With ``loiter_radius > 0`` the last waypoint is a loiter (``NAV_LOITER_UNLIM``) of that
    radius and direction (``loiter_dir`` +1 clockwise): flown as a leg until it is within
    :data:`LOITER_CAPTURE_RADII` radii, then with :func:`loiter_accel` (L1 period
    ``period``) for ``loiter_steps`` steps, which end the flight; ``out_active`` is
    ``n_wp`` on those samples.

    Returns ``(n, x, y, psi, rate, px, py, k)``: the samples written and the state after
    the last one. Until waypoint ``k`` is switched past, the flight reads only ``wps[:k + 2]``
    and ``acceptance[:k + 1]``; a state reached with ``stop_k`` is thus a start for any
    mission sharing ``wps[:stop_k + 1]`` and ``acceptance[:stop_k]``.
    """
    n_wp = wps.shape[0]
    blend = 1.0 - math.exp(-dt / roll_lag) if roll_lag > 0.0 else 1.0
    circling = False
    circled = 0
    # The leg's switching distance changes only with the leg: worked out once per leg.
    reach = _switch_distance(wps, acceptance, px, py, k, l1, wp_radius)
    s_psi, c_psi = math.sin(psi), math.cos(psi)
    while n - 1 < max_steps:
        vx, vy = speed * s_psi, speed * c_psi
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
        s_psi, c_psi = math.sin(psi), math.cos(psi)
        x += speed * s_psi * dt
        y += speed * c_psi * dt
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
        if d <= reach or passed(x, y, px, py, bx, by):
            px, py = bx, by
            k += 1
            # ArduPlane's set_next_WP: already past the new point's finish line, the leg
            # starts where the aircraft is.
            if passed(x, y, px, py, wps[k, 0], wps[k, 1]):
                px, py = x, y
            if k == stop_k:
                break
            reach = _switch_distance(wps, acceptance, px, py, k, l1, wp_radius)
    return n, x, y, psi, rate, px, py, k


@_jit
def polyline_length(wps):
    """Length (m) of the polyline ``wps`` (W, 2)."""
    total = 0.0
    for i in range(wps.shape[0] - 1):
        total += math.hypot(wps[i + 1, 0] - wps[i, 0], wps[i + 1, 1] - wps[i, 1])
    return total


@_jit
def starts_with(wps, acc, head_wps, head_acc):
    """Whether ``wps`` (W, 2) begins with ``head_wps`` (U + 1, 2) and ``acc`` (W,) with ``head_acc`` (U,)."""
    if wps.shape[0] < head_wps.shape[0]:
        return False
    for i in range(head_wps.shape[0]):
        if wps[i, 0] != head_wps[i, 0] or wps[i, 1] != head_wps[i, 1]:
            return False
    for i in range(head_acc.shape[0]):
        if acc[i] != head_acc[i]:
            return False
    return True


def empty_outputs(max_steps: int) -> tuple[np.ndarray, np.ndarray]:
    """Output buffers for :func:`fly_from`."""
    return np.empty((max_steps + 1, 2)), np.empty(max_steps + 1, dtype=np.int64)
