"""Heading commands: toward a waypoint, along a leg (L1), or around a loiter circle.

Headings are radians clockwise from north (:mod:`planner.frames`). Toward a waypoint
(pure pursuit, the paper's) the command is the bearing of the line of sight, the paper's
equation (8) ``psi_des = -atan2(dy, dx)`` written in this convention
(``atan2(dx, dy)``); the heading loop wraps the error to ``(-pi, pi]`` so the aircraft
turns the short way.

Along a leg (``[sim] guidance = "l1"``) ArduPlane's L1 law gives a lateral acceleration
demand (:func:`l1_lateral_accel`), capped at ``g tan(bank limit)``; the command is the
heading plus the error that makes the linear heading loop turn at ``a / V``
(:func:`heading_rate_gain`, :func:`l1_heading`). :func:`turn_distance` and
:func:`passed_point` are ArduPlane's waypoint-switching rules; the navigator uses them.

Loiter uses a vector field around the circle (centre ``c``, radius ``R``, direction
``+1`` clockwise as ArduPlane's positive loiter radius, ``-1`` counter-clockwise)::

    psi_des = beta - dir * (pi/2 - atan(k (d - R))) + dir * (u / R) * lag

with ``beta`` the bearing to the centre and ``d`` the distance to it: far away the
aircraft flies at the centre, on the circle it flies the tangent, inside it heads out.
The last term feeds forward the heading loop's lag behind a steadily turning command
(:attr:`vehicle_sim.lqr.HeadingLoop.ramp_lag_s`); without it the type-1 heading loop
settles on a circle some 60 % wider than asked. That is the paper's (pure pursuit).
Under L1 guidance circles are ArduPlane's loiter law instead (:func:`l1_loiter_accel`),
bank-limited and converted to a heading command as the leg demand is, so a circle of the
bank limit's radius is held.
"""

from __future__ import annotations

import math

import numpy as np

from planner.mission import G0

__all__ = [
    "DEFAULT_LOITER_RADIUS_M",
    "GUIDANCE_MODES",
    "LOITER_CAPTURE_RADII",
    "heading_rate_gain",
    "l1_distance",
    "l1_heading",
    "l1_lateral_accel",
    "l1_loiter_accel",
    "l1_loiter_heading",
    "lateral_accel_limit",
    "loiter_heading",
    "passed_point",
    "turn_distance",
    "waypoint_heading",
]

#: Waypoint guidance modes: the paper's pure pursuit, ArduPlane's L1 line following.
GUIDANCE_MODES = ("pursuit", "l1")

#: Loiter radius when a mission item gives none (m); ArduPlane's WP_LOITER_RAD is 60 m,
#: but the paper's airframe at 25 m/s turns at about 22 deg/s, i.e. ~65 m radius.
DEFAULT_LOITER_RADIUS_M = 80.0

#: Smallest loiter radius per m/s of forward speed (s): the paper's airframe needs a
#: heading error of ``u/R * lag`` to hold a circle, which stops converging (it circles
#: the wrong way on a tiny circle) once that error nears a radian; 3.2 s keeps it at
#: 0.9 rad. Tighter requested radii are widened to ``MIN_RADIUS_PER_SPEED * u``.
MIN_RADIUS_PER_SPEED = 3.2

#: Gain of the loiter vector field per metre of radius (k = LOITER_GAIN / R).
LOITER_GAIN = 1.0


def waypoint_heading(xy: np.ndarray, wp: np.ndarray) -> np.ndarray:
    """Bearing (N,) (rad, cw from north) from positions ``xy`` (N, 2) to ``wp`` (N, 2)."""
    d = wp - xy
    return np.arctan2(d[:, 0], d[:, 1])


def loiter_heading(xy: np.ndarray, centre: np.ndarray, radius: np.ndarray, direction: np.ndarray,
                   *, speed: np.ndarray, lag_s: float) -> np.ndarray:
    """Vector-field heading (N,) (rad) for circling ``centre`` (N, 2).

    Parameters
    ----------
    xy : ndarray (N, 2)
        Positions (ENU m).
    centre : ndarray (N, 2)
        Circle centres (ENU m).
    radius : ndarray (N,)
        Radii (m), > 0; widened to at least ``MIN_RADIUS_PER_SPEED * speed``.
    direction : ndarray (N,)
        ``+1`` clockwise (seen from above), ``-1`` counter-clockwise.
    speed : ndarray (N,)
        Forward speeds (m/s), for the turn-rate feed-forward.
    lag_s : float
        Ramp lag of the heading loop (s).
    """
    radius = np.maximum(radius, MIN_RADIUS_PER_SPEED * speed)
    d = centre - xy
    beta = np.arctan2(d[:, 0], d[:, 1])
    dist = np.hypot(d[:, 0], d[:, 1])
    k = LOITER_GAIN / radius
    return beta - direction * (0.5 * np.pi - np.arctan(k * (dist - radius)) - (speed / radius) * lag_s)


# -- L1 guidance (ArduPlane's AP_L1_Control, waypoint legs) ------------------------------

#: Largest heading offset the L1 conversion commands (rad): clear of the +-pi wrap of the
#: heading loop, past which the aircraft would turn the other way.
MAX_HEADING_OFFSET = 0.9 * np.pi

#: Sine of ArduPlane's track capture angle (45 deg): far from the line the L1 point is no
#: more than 45 deg off the track, so a distant line is joined at 45 deg, not head-on.
_CAPTURE_SINE = math.sqrt(0.5)

#: ArduPlane heads back to the active point once past it by this many seconds of flight.
_PAST_B_S = 3.0


def l1_distance(speed, *, period_s: float, damping: float):
    """L1 distance (m) for ground speed ``speed`` (m/s): ``damping * period * V / pi``."""
    return damping * period_s * np.asarray(speed, dtype=float) / np.pi


def lateral_accel_limit(bank_limit_deg):
    """Lateral acceleration (m/s^2) of a level coordinated turn at the bank limit, ``g tan(bank)``."""
    return G0 * np.tan(np.radians(bank_limit_deg))


def _eta_to(dx: np.ndarray, dy: np.ndarray, vx: np.ndarray, vy: np.ndarray) -> np.ndarray:
    """Angle (N,) (rad, positive: the direction ``(dx, dy)`` is to the right) from the
    velocity ``(vx, vy)`` to the direction ``(dx, dy)`` (ENU components, any length)."""
    # v x d > 0 in ENU (x east, y north) puts d counter-clockwise of v, i.e. to its left:
    # a left turn, which is negative in our clockwise convention.
    return -np.arctan2(vx * dy - vy * dx, vx * dx + vy * dy)


def l1_lateral_accel(xy: np.ndarray, velocity: np.ndarray, prev: np.ndarray, point: np.ndarray, *,
                     period_s: float, damping: float) -> np.ndarray:
    """Lateral acceleration demand (N,) (m/s^2, positive turns right) to follow ``prev -> point``.

    ArduPlane's L1 law (``AP_L1_Control::update_waypoint``, after Park, Deyst and How
    2004): ``a = K V^2 / L1 * sin(eta)`` with ``L1 = damping * period * V / pi``,
    ``K = 4 damping^2`` and ``eta`` (limited to +-pi/2) the angle from the ground velocity
    to the L1 point, which lies on the line, ahead, at most 45 deg off the track. Behind
    ``prev`` (more than L1 away, beyond the 135 deg arc) the aircraft flies at ``prev``;
    3 s of flight past ``point`` along the track, at ``point``.

    Parameters
    ----------
    xy : ndarray (N, 2)
        Positions (ENU m).
    velocity : ndarray (N, 2)
        Ground velocities (ENU m/s).
    prev, point : ndarray (N, 2)
        Start and end of each leg (ENU m); a zero-length leg is flown as the line from
        the aircraft to ``point``.
    period_s : float
        L1 period (s), ArduPlane's ``NAVL1_PERIOD``.
    damping : float
        L1 damping ratio, ``NAVL1_DAMPING``.

    Returns
    -------
    ndarray (N,)
        Demand before any bank limit (m/s^2); zero lateral error and a velocity along the
        track give 0.
    """
    # Component arrays: for the few aircraft of a swarm, numpy's per-call cost dominates.
    vx, vy = velocity[:, 0], velocity[:, 1]
    speed = np.maximum(np.sqrt(vx * vx + vy * vy), 0.1)
    l1 = l1_distance(speed, period_s=period_s, damping=damping)
    abx, aby = point[:, 0] - prev[:, 0], point[:, 1] - prev[:, 1]
    ab_len = np.sqrt(abx * abx + aby * aby)
    if (ab_len < 1e-6).any():
        abx, aby = _zero_legs(abx, aby, ab_len, xy, point, vx, vy)
    norm = np.sqrt(abx * abx + aby * aby)
    norm[norm == 0.0] = 1.0     # no leg, no velocity (a frozen aircraft): no demand
    ux, uy = abx / norm, aby / norm
    ax, ay = xy[:, 0] - prev[:, 0], xy[:, 1] - prev[:, 1]
    along = ax * ux + ay * uy
    right = ax * uy - ay * ux   # offset to the right of the track (m)
    # On the leg: eta = eta1 (toward the L1 point, from the offset) + eta2 (velocity vs track).
    eta = np.arcsin(_clip(-right / np.maximum(l1, 0.1), _CAPTURE_SINE)) + _eta_to(ux, uy, vx, vy)
    # Off the leg's ends: eta = angle from the velocity to the point flown at.
    a_dist = np.sqrt(ax * ax + ay * ay)
    behind = (a_dist > l1) & (along < -_CAPTURE_SINE * np.maximum(a_dist, 1.0))
    past = ~behind & (along > ab_len + speed * _PAST_B_S)
    ends = behind | past
    if ends.any():
        gx = np.where(behind, prev[:, 0], point[:, 0]) - xy[:, 0]
        gy = np.where(behind, prev[:, 1], point[:, 1]) - xy[:, 1]
        eta = np.where(ends, _eta_to(gx, gy, vx, vy), eta)
    eta = _clip(eta, 0.5 * np.pi)
    return (4.0 * damping * damping) * speed * speed / l1 * np.sin(eta)


def _clip(x: np.ndarray, bound) -> np.ndarray:
    """``x`` limited to ``[-bound, bound]`` (``np.clip`` costs several times more per call)."""
    return np.minimum(np.maximum(x, -bound), bound)


def _zero_legs(abx, aby, ab_len, xy, point, vx, vy):
    """Leg directions with zero-length legs replaced by the line of sight to the point, or,
    on the point itself, the velocity (ArduPlane's fallbacks)."""
    zero = ab_len < 1e-6
    sx, sy = point[:, 0] - xy[:, 0], point[:, 1] - xy[:, 1]
    on_point = np.sqrt(sx * sx + sy * sy) < 1e-6
    sx, sy = np.where(on_point, vx, sx), np.where(on_point, vy, sy)
    return np.where(zero, sx, abx), np.where(zero, sy, aby)


def heading_rate_gain(loop) -> float:
    """Steady heading rate per radian of heading error held constant (1/s), from the loop.

    When the command is kept ``e`` ahead of the heading at every step
    (``psi_des = psi + e``), the linear heading loop settles on a steady turn at
    ``gain * e`` rad/s. With the error state held at ``-e`` the other four states settle
    at ``x = (I - A)^-1 b (-e)`` (``A = phi[:4, :4]``, ``b = phi[:4, 4]``), and the heading
    then advances ``e (1 - phi[4, 4]) - e phi[4, :4] (I - A)^-1 b`` per step.

    Parameters
    ----------
    loop : vehicle_sim.lqr.HeadingLoop
        The discrete closed loop (its ``phi`` (5, 5) and ``dt`` (s)).

    Returns
    -------
    float
        ``gain`` (1/s); about ``1 / loop.ramp_lag_s`` (0.35 for the paper's airframe).
    """
    phi = np.asarray(loop.phi, dtype=float)
    x = np.linalg.solve(np.eye(4) - phi[:4, :4], phi[:4, 4])
    return float((1.0 - phi[4, 4] - phi[4, :4] @ x) / loop.dt)


def l1_heading(xy: np.ndarray, velocity: np.ndarray, heading: np.ndarray, prev: np.ndarray, point: np.ndarray,
               *, period_s: float, damping: float, accel_limit: np.ndarray, rate_gain: float) -> np.ndarray:
    """Heading commands (N,) (rad) that make the heading loop fly the L1 demand.

    The demand of :func:`l1_lateral_accel` is capped at ``accel_limit`` (the bank
    limit's ``g tan(bank)``) and turned into the turn rate ``a / V``; the command is set
    that rate's worth of error ahead of the heading, ``psi + a / (V * rate_gain)``, which
    the linear loop turns into that rate (:func:`heading_rate_gain`). The loop's course
    rate response to such an error rises without overshoot, so the flown turn rate stays
    at or below ``accel_limit / V`` and the turn radius at or above ``V^2 / accel_limit``.

    Parameters
    ----------
    xy, velocity : ndarray (N, 2)
        Positions (ENU m) and ground velocities (ENU m/s).
    heading : ndarray (N,)
        Current headings (rad, clockwise from north).
    prev, point : ndarray (N, 2)
        Leg start and end (ENU m).
    period_s, damping : float
        L1 period (s) and damping ratio.
    accel_limit : ndarray (N,)
        Largest lateral acceleration (m/s^2), > 0.
    rate_gain : float
        Steady heading rate per radian of held heading error (1/s).
    """
    a = _clip(l1_lateral_accel(xy, velocity, prev, point, period_s=period_s, damping=damping), accel_limit)
    vx, vy = velocity[:, 0], velocity[:, 1]
    speed = np.maximum(np.sqrt(vx * vx + vy * vy), 0.1)
    offset = _clip(a / (speed * rate_gain), MAX_HEADING_OFFSET)
    return heading + offset


#: Under L1 guidance ArduPlane flies toward a loiter point as a waypoint leg until it is
#: within this many loiter radii of it, then with its loiter law (``[sim] guidance = "l1"``).
LOITER_CAPTURE_RADII = 3.0


def l1_loiter_accel(xy: np.ndarray, velocity: np.ndarray, centre: np.ndarray, radius: np.ndarray,
                    direction: np.ndarray, *, period_s, damping, accel_limit: np.ndarray) -> np.ndarray:
    """ArduPlane's loiter law (``AP_L1_Control::update_loiter``): lateral acceleration
    demand (N,) (m/s^2, positive turns right) to circle ``centre`` (N, 2).

    The radius is widened to the bank limit's ``V^2 / accel_limit`` (ArduPlane's
    ``loiter_radius``). With ``omega = 2 pi / period``, outside the circle the aircraft
    captures it with the L1 demand toward the centre, ``4 damping^2 V^2 / L1 sin(nu)``
    (``nu`` the angle from the velocity to the centre, limited to +-90 deg), until the
    circle's own demand asks for less in the circle's direction; on and inside the circle
    it flies the circle's demand, ``direction * (omega^2 e + 2 damping omega e_dot +
    v_t^2 / max(r / 2, r + e))`` (``e`` the radial error, ``v_t`` the speed along the
    circle), whose PD part never turns an aircraft flying the wrong way further out.

    Parameters
    ----------
    xy, velocity : ndarray (N, 2)
        Positions (ENU m) and ground velocities (ENU m/s).
    centre : ndarray (N, 2)
    radius : ndarray (N,)
        Radii asked for (m), > 0.
    direction : ndarray (N,)
        +1 clockwise, -1 counter-clockwise.
    period_s, damping : float or ndarray (N,)
        ``NAVL1_PERIOD`` (s) and ``NAVL1_DAMPING``.
    accel_limit : ndarray (N,)
        ``g tan(bank limit)`` (m/s^2).
    """
    vx, vy = velocity[:, 0], velocity[:, 1]
    speed = np.maximum(np.sqrt(vx * vx + vy * vy), 0.1)
    r = np.maximum(radius, speed * speed / accel_limit)
    omega = 2.0 * np.pi / np.asarray(period_s, dtype=float)
    l1 = l1_distance(speed, period_s=period_s, damping=damping)
    qx, qy = xy[:, 0] - centre[:, 0], xy[:, 1] - centre[:, 1]
    dist = np.sqrt(qx * qx + qy * qy)
    near = dist <= 0.1
    safe = np.where(near, 1.0, dist)
    ux, uy = np.where(near, vx / speed, qx / safe), np.where(near, vy / speed, qy / safe)
    v_t = vx * uy - vy * ux                  # clockwise tangential speed
    v_in = -(vx * ux + vy * uy)              # speed toward the centre
    nu = _clip(np.arctan2(v_t, v_in), 0.5 * np.pi)
    a_cap = (4.0 * damping * damping) * speed * speed / l1 * np.sin(nu)
    err = dist - r
    pd = err * omega * omega - v_in * (2.0 * damping) * omega
    pd = np.where((v_in < 0.0) & (direction * v_t < 0.0), np.maximum(pd, 0.0), pd)
    a_circ = direction * (pd + v_t * v_t / np.maximum(0.5 * r, r + err))
    capture = (err > 0.0) & (direction * a_cap < direction * a_circ)
    return np.where(capture, a_cap, a_circ)


def l1_loiter_heading(xy: np.ndarray, velocity: np.ndarray, heading: np.ndarray, centre: np.ndarray,
                      radius: np.ndarray, direction: np.ndarray, *, period_s, damping, accel_limit: np.ndarray,
                      rate_gain: float) -> np.ndarray:
    """Heading commands (N,) (rad) that make the heading loop fly :func:`l1_loiter_accel`,
    capped at ``accel_limit`` and converted as :func:`l1_heading` converts the leg demand."""
    a = _clip(l1_loiter_accel(xy, velocity, centre, radius, direction, period_s=period_s, damping=damping,
                              accel_limit=accel_limit), accel_limit)
    vx, vy = velocity[:, 0], velocity[:, 1]
    speed = np.maximum(np.sqrt(vx * vx + vy * vy), 0.1)
    return heading + _clip(a / (speed * rate_gain), MAX_HEADING_OFFSET)


def turn_distance(radius_m, turn_angle, l1_dist_m):
    """ArduPlane's turn distance (m) before a waypoint (``AP_L1_Control::turn_distance``).

    ``min(radius, L1)`` for a turn of 90 deg or more, shrinking linearly to 0 for a
    straight-through waypoint (so a straight leg is not cut short).

    Parameters
    ----------
    radius_m : float or ndarray
        The waypoint radius it is taken from (m).
    turn_angle : float or ndarray
        Heading change from this leg to the next (rad, either sign).
    l1_dist_m : float or ndarray
        L1 distance (m) at the aircraft's speed.
    """
    frac = np.minimum(np.abs(turn_angle), 0.5 * np.pi) / (0.5 * np.pi)
    return np.minimum(radius_m, l1_dist_m) * frac


def passed_point(xy: np.ndarray, prev: np.ndarray, point: np.ndarray) -> np.ndarray:
    """Whether each aircraft is past the line through ``point`` square to ``prev -> point`` (N,) bool.

    ArduPlane's ``past_interval_finish_line``: the projection of the aircraft onto the
    leg has reached its end. A leg shorter than a few centimetres counts as passed.

    Parameters
    ----------
    xy, prev, point : ndarray (N, 2)
        Positions, leg starts and leg ends (ENU m).
    """
    abx, aby = point[:, 0] - prev[:, 0], point[:, 1] - prev[:, 1]
    d2 = abx * abx + aby * aby
    along = (xy[:, 0] - prev[:, 0]) * abx + (xy[:, 1] - prev[:, 1]) * aby
    return (d2 < 1e-3) | (along >= d2)
