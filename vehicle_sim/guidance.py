"""Heading commands: toward a waypoint, or around a loiter circle.

Headings are radians clockwise from north (:mod:`planner.frames`). Toward a waypoint the
command is the bearing of the line of sight, the paper's equation (8)
``psi_des = -atan2(dy, dx)`` written in this convention (``atan2(dx, dy)``); the heading
loop wraps the error to ``(-pi, pi]`` so the aircraft turns the short way.

Loiter uses a vector field around the circle (centre ``c``, radius ``R``, direction
``+1`` clockwise as ArduPlane's positive loiter radius, ``-1`` counter-clockwise)::

    psi_des = beta - dir * (pi/2 - atan(k (d - R))) + dir * (u / R) * lag

with ``beta`` the bearing to the centre and ``d`` the distance to it: far away the
aircraft flies at the centre, on the circle it flies the tangent, inside it heads out.
The last term feeds forward the heading loop's lag behind a steadily turning command
(:attr:`vehicle_sim.lqr.HeadingLoop.ramp_lag_s`); without it the type-1 heading loop
settles on a circle some 60 % wider than asked.
"""

from __future__ import annotations

import numpy as np

__all__ = ["DEFAULT_LOITER_RADIUS_M", "loiter_heading", "waypoint_heading"]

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
