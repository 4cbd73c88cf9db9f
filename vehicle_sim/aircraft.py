"""A batch of fixed-wing aircraft: lateral LQR dynamics plus planar kinematics.

Each aircraft flies at a constant body forward speed ``u`` (held by a longitudinal loop
the paper does not model); its altitude follows the commanded one at a fixed climb or
sink rate (a rate-limited first order, enough for altitude layers; the lateral dynamics
do not depend on it). The lateral state follows
:class:`vehicle_sim.lqr.HeadingLoop`; the position integrates the body velocities
``(u, v)`` rotated by the heading (clockwise from north, :mod:`planner.frames`)::

    xdot = u sin(psi) + v cos(psi)      (east)
    ydot = u cos(psi) - v sin(psi)      (north)

(the body y axis points to the right wing, heading + 90 degrees). The velocities are
averaged over the step (trapezoid), so a steady turn closes its circle.
"""

from __future__ import annotations

import numpy as np

from .lqr import HeadingLoop

__all__ = ["Fleet"]


class Fleet:
    """N aircraft stepped together (one array step for all).

    Parameters
    ----------
    xy : array_like (N, 2)
        Start positions (ENU m).
    heading : array_like (N,)
        Start headings (rad, clockwise from north).
    speed : array_like (N,)
        Body forward speeds ``u`` (m/s), > 0.
    alt : array_like (N,)
        Altitudes above the origin (m).
    loop : HeadingLoop
        The discrete lateral closed loop; its ``dt`` is the fleet's step.
    climb_rate_mps : float
        Climb and sink rate toward a commanded altitude (m/s; ArduPlane's TECS limits are
        about 5 m/s): the vertical model is a rate-limited first order, the lateral
        dynamics do not change with it.

    Attributes
    ----------
    lat : ndarray (N, 5)
        ``[v, p, r, phi, psi]`` per aircraft.
    xy : ndarray (N, 2)
        Positions (ENU m).
    alive : ndarray of bool (N,)
        Dead aircraft are frozen where they died.
    alt_cmd : ndarray (N,)
        Commanded altitudes (m); the start altitudes until a mission commands another.
    climb_rate : ndarray (N,)
        Each aircraft's climb and sink rate limit (m/s): ``climb_rate_mps``, except during a
        takeoff climb (:mod:`vehicle_sim.ground`), which climbs at its own.
    climb : ndarray (N,)
        Vertical speed over the last step (m/s, up positive).
    parked : ndarray of bool (N,)
        Aircraft on the ground and not rolling: frozen as dead ones are (they still count as
        alive: seen by the sensor, answering on MAVLink).
    """

    def __init__(self, xy, heading, speed, alt, *, loop: HeadingLoop, climb_rate_mps: float = 5.0) -> None:
        self.xy = np.array(xy, dtype=float).reshape(-1, 2)
        n = self.xy.shape[0]
        self.speed = np.array(speed, dtype=float).reshape(n)
        self.alt = np.array(alt, dtype=float).reshape(n)
        self.alt_cmd = self.alt.copy()
        if np.any(self.speed <= 0):
            raise ValueError("speeds must be > 0")
        if not climb_rate_mps > 0:
            raise ValueError("climb_rate_mps must be > 0")
        self.climb_rate_mps = float(climb_rate_mps)
        self.climb_rate = np.full(n, self.climb_rate_mps)
        self.climb = np.zeros(n)
        self.parked = np.zeros(n, dtype=bool)
        self.lat = np.zeros((n, 5))
        h = np.asarray(heading, dtype=float).reshape(n)
        self.lat[:, 4] = np.pi - np.mod(np.pi - h, 2.0 * np.pi)
        self.alive = np.ones(n, dtype=bool)
        self.loop = loop
        self._vel: np.ndarray | None = None

    @property
    def n(self) -> int:
        return self.xy.shape[0]

    @property
    def dt(self) -> float:
        return self.loop.dt

    @property
    def heading(self) -> np.ndarray:
        """Headings (N,) in ``(-pi, pi]`` rad, clockwise from north."""
        return self.lat[:, 4]

    def ground_velocity(self, lat: np.ndarray | None = None) -> np.ndarray:
        """ENU velocity (N, 2) (m/s) of the body velocities ``(u, v)``."""
        lat = self.lat if lat is None else lat
        s, c = np.sin(lat[:, 4]), np.cos(lat[:, 4])
        v = lat[:, 0]
        out = np.empty((lat.shape[0], 2))
        out[:, 0] = self.speed * s + v * c
        out[:, 1] = self.speed * c - v * s
        return out

    def step(self, psi_des: np.ndarray) -> None:
        """Advance every live aircraft by ``dt`` toward its heading command (N,) (rad)."""
        old_vel = self._vel if self._vel is not None else self.ground_velocity()
        new = self.loop.step(self.lat, psi_des)
        new_vel = self.ground_velocity(new)
        moving = self.alive
        if not self.alive.all() or self.parked.any():
            still = ~self.alive | self.parked
            moving = ~still
            new[still] = self.lat[still]
            new_vel[still] = 0.0
            old_vel = old_vel.copy()
            old_vel[still] = 0.0
        self.xy += (0.5 * self.dt) * (old_vel + new_vel)
        step = self.climb_rate * self.dt
        dz = np.where(moving, np.clip(self.alt_cmd - self.alt, -step, step), 0.0)
        self.alt += dz
        self.climb = dz / self.dt
        self.lat = new
        # The end velocity of this step is the start velocity of the next one.
        self._vel = new_vel
