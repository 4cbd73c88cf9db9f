"""Targets: static or constant velocity, with birth and death times.

The paper's targets follow a 2-D double integrator with zero acceleration, i.e. constant
velocity; one step is exact at any ``dt``. A target exists for
``t_birth <= t < t_death``; before its birth it sits at its start point (not observed),
after its death it is frozen (not observed).

Random start (``sigma_pos_m > 0``) and velocity (``sigma_vel > 0``) are drawn once, at
construction, from an explicit ``numpy.random.Generator``: Gaussian, per axis, around the
scenario's nominal values (the paper's case (c)). A drawn start outside the area is
clipped onto its edge.

Area edge: a target that reaches an edge of ``bounds_m`` is **reflected** (the velocity
component normal to that edge changes sign), so every live target stays inside the area
the sensor covers and the GCS can plan to it. A target with zero velocity never moves.
"""

from __future__ import annotations

import numpy as np


__all__ = ["TargetSet"]


class TargetSet:
    """M targets stepped together.

    Parameters
    ----------
    specs : sequence of TargetSpec
    bounds_m : (xmin, ymin, xmax, ymax)
        Area (ENU m) the targets are reflected into.
    rng : numpy.random.Generator
        Source of the random starts and velocities (used only where sigmas are > 0,
        but always drawn for every target so adding sigma to one target does not
        change the others' draws).

    Attributes
    ----------
    xy : ndarray (M, 2)
        Positions (ENU m).
    vel : ndarray (M, 2)
        Velocities (m/s).
    t_birth, t_death : ndarray (M,)
    """

    def __init__(self, specs, bounds_m, *, rng: np.random.Generator) -> None:
        specs = tuple(specs)
        m = len(specs)
        self.bounds = np.asarray(bounds_m, dtype=float)
        nominal = np.array([[s.x, s.y] for s in specs], dtype=float).reshape(m, 2)
        vel = np.array([[s.vx, s.vy] for s in specs], dtype=float).reshape(m, 2)
        sp = np.array([s.sigma_pos_m for s in specs], dtype=float)
        sv = np.array([s.sigma_vel for s in specs], dtype=float)
        z_pos = rng.standard_normal((m, 2))
        z_vel = rng.standard_normal((m, 2))
        xy = nominal + sp[:, None] * z_pos
        self.xy = np.clip(xy, self.bounds[:2], self.bounds[2:])
        self.vel = vel + sv[:, None] * z_vel
        self.t_birth = np.array([s.t_birth for s in specs], dtype=float)
        self.t_death = np.array([s.t_death for s in specs], dtype=float)
        self.start_xy = self.xy.copy()

    @property
    def m(self) -> int:
        return self.xy.shape[0]

    def alive(self, t: float) -> np.ndarray:
        """Mask (M,) of the targets that exist at time ``t`` (s)."""
        return (self.t_birth <= t) & (t < self.t_death)

    def step(self, t: float, dt: float) -> None:
        """Advance the live targets from ``t`` to ``t + dt`` (s), reflecting at the edges."""
        live = self.alive(t)
        if not live.any():
            return
        self.xy[live] += dt * self.vel[live]
        lo, hi = self.bounds[:2], self.bounds[2:]
        below = self.xy < lo
        above = self.xy > hi
        if below.any() or above.any():
            self.xy = np.where(below, 2 * lo - self.xy, self.xy)
            self.xy = np.where(above, 2 * hi - self.xy, self.xy)
            self.vel = np.where(below | above, -self.vel, self.vel)
