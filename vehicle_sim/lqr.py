"""The paper's lateral model of a small fixed-wing aircraft and its LQR heading loop.

State ``x = [v, p, r, phi, psi]`` (side velocity m/s, roll rate rad/s, yaw rate rad/s,
bank rad, heading rad), input ``u = [delta_a, delta_r]`` (aileron, rudder, rad); the
matrices are the paper's equations (4)-(5) exactly. Full-state LQR with ``Q = I5``,
``R = I2``.

The sampling trap
-----------------
The continuous LQR gain puts one closed-loop pole near -692 rad/s. Applied as a sampled
100 Hz controller (zero-order-hold plant, ``x[k+1] = (Ad - Bd K) x[k]``) that pole maps
outside the unit circle (``|z| ~ 6.4``) and the loop diverges. Two stable designs are
offered:

``"paper"`` (default)
    The paper's equation (6): the *continuous closed loop* ``A - BK`` (with ``BK x_des``
    as its input) is discretised exactly (ZOH of the reference, matrix exponential), so
    the fast pole maps to ``exp(-6.92) ~ 1e-3``.
``"dlqr"``
    A discrete LQR (same ``Q``, ``R``) designed on the ZOH plant, the controller a real
    100 Hz autopilot would run.

Both give the heading loop ``x[k+1] = Phi x_e[k]`` on the *error* state
``x_e = [v, p, r, phi, wrap(psi - psi_des)]``: the heading integrator has no feedback
from the other states, so ``[0, 0, 0, 0, c]`` is an equilibrium for any ``c`` and the
reference can be subtracted from ``psi`` before the step (which is what makes wrapping
the heading error, i.e. turning the short way, exact).

The gains come from SciPy's Riccati solvers, not python-control: the simulator needs two
constant gains, and importing python-control costs about 1.5 s per process start (every
simulated vehicle process, every test that starts one). The tests check these gains
against ``control.lqr`` and ``control.dlqr``.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import scipy.linalg

__all__ = [
    "A_LAT", "B_LAT", "HeadingLoop", "continuous_lqr_gain", "discrete_lqr_gain", "naive_sampled_loop", "zoh_plant",
]

A_LAT = np.array([
    [-2.382, 0.0, -30.1, 65.49, 0.0],
    [-0.702, -16.06, 0.872, 0.0, 0.0],
    [0.817, -16.65, -3.54, 0.0, 0.0],
    [0.0, 1.0, 0.0, 0.0, 0.0],
    [0.0, 0.0, 1.0, 0.0, 0.0],
])
B_LAT = np.array([
    [0.0, -7.41],
    [-36.3, -688.0],
    [-0.673, -68.0],
    [0.0, 0.0],
    [0.0, 0.0],
])
A_LAT.setflags(write=False)
B_LAT.setflags(write=False)

DESIGNS = ("paper", "dlqr")


def continuous_lqr_gain() -> tuple[np.ndarray, np.ndarray]:
    """Continuous LQR gain ``K`` (2, 5) and closed-loop poles (5,) for ``Q = I5, R = I2``.

    ``K = R^-1 B^T P`` with ``P`` the stabilising solution of the continuous algebraic
    Riccati equation (what ``control.lqr`` returns).
    """
    P = scipy.linalg.solve_continuous_are(A_LAT, B_LAT, np.eye(5), np.eye(2))
    K = B_LAT.T @ P
    return K, np.linalg.eigvals(A_LAT - B_LAT @ K)


def discrete_lqr_gain(Ad: np.ndarray, Bd: np.ndarray) -> np.ndarray:
    """Discrete LQR gain ``K`` (2, 5) of the sampled plant for ``Q = I5, R = I2``.

    ``K = (R + Bd^T P Bd)^-1 Bd^T P Ad`` with ``P`` the stabilising solution of the
    discrete algebraic Riccati equation (what ``control.dlqr`` returns).
    """
    P = scipy.linalg.solve_discrete_are(Ad, Bd, np.eye(5), np.eye(2))
    return np.linalg.solve(np.eye(2) + Bd.T @ P @ Bd, Bd.T @ P @ Ad)


def zoh_plant(dt: float) -> tuple[np.ndarray, np.ndarray]:
    """ZOH discretisation ``(Ad (5, 5), Bd (5, 2))`` of the open-loop plant at step ``dt`` (s).

    One matrix exponential of the augmented ``[[A, B], [0, 0]] dt`` (Van Loan): its top
    row of blocks is ``[Ad, Bd]``.
    """
    n, m = B_LAT.shape
    aug = np.zeros((n + m, n + m))
    aug[:n, :n] = A_LAT
    aug[:n, n:] = B_LAT
    e = scipy.linalg.expm(aug * dt)
    return e[:n, :n], e[:n, n:]


def naive_sampled_loop(dt: float = 0.01) -> np.ndarray:
    """``Ad - Bd K`` (5, 5): the continuous gain run as a sampled controller (the trap)."""
    K, _ = continuous_lqr_gain()
    Ad, Bd = zoh_plant(dt)
    return Ad - Bd @ K


@dataclass(frozen=True, eq=False)
class HeadingLoop:
    """Discrete closed-loop lateral dynamics at a fixed step.

    Parameters
    ----------
    dt : float
        Step (s); the simulator runs at 0.01 (100 Hz).
    design : {"paper", "dlqr"}
        See the module docstring.

    Attributes
    ----------
    phi : ndarray (5, 5)
        ``x_e[k+1] = phi @ x_e[k]`` (error state, see module docstring).
    gain : ndarray (2, 5)
        Feedback gain; the surface deflections are ``-gain @ x_e`` (reported, not needed
        by the step for the ``"paper"`` design).
    """

    dt: float = 0.01
    design: str = "paper"

    def __post_init__(self) -> None:
        if not 0.0 < self.dt <= 0.1:
            raise ValueError("dt must be in (0, 0.1] s")
        if self.design not in DESIGNS:
            raise ValueError(f"design must be one of {DESIGNS}")
        if self.design == "paper":
            K, _ = continuous_lqr_gain()
            # Exact discretisation of the continuous closed loop x' = (A - BK) x_e.
            phi = scipy.linalg.expm((A_LAT - B_LAT @ K) * self.dt)
        else:
            Ad, Bd = zoh_plant(self.dt)
            K = discrete_lqr_gain(Ad, Bd)
            phi = Ad - Bd @ K
        phi = np.ascontiguousarray(phi)
        phi.setflags(write=False)
        K.setflags(write=False)
        object.__setattr__(self, "phi", phi)
        object.__setattr__(self, "gain", K)
        # Row-vector form for the batched step: X_next = X_e @ phi.T.
        object.__setattr__(self, "_phi_t", np.ascontiguousarray(phi.T))

    @property
    def ramp_lag_s(self) -> float:
        """Steady lag (s) of the heading behind a ramp command: ``e_ss = -rate * lag``.

        From the error dynamics ``x_e[k+1] = phi x_e[k] - rate dt e5``: the steady error
        is ``-rate dt [(I - phi)^-1]_44``. The loiter guidance feeds it forward.
        """
        inv = np.linalg.inv(np.eye(5) - self.phi)
        return float(self.dt * inv[4, 4])

    @property
    def poles(self) -> np.ndarray:
        """Discrete closed-loop poles (5,), complex."""
        return np.linalg.eigvals(self.phi)

    def step(self, state: np.ndarray, psi_des: np.ndarray) -> np.ndarray:
        """Advance N aircraft by one step toward heading commands.

        Parameters
        ----------
        state : ndarray (N, 5)
            ``[v, p, r, phi, psi]`` per aircraft (SI units, heading clockwise from north).
        psi_des : ndarray (N,)
            Commanded headings (rad, clockwise from north).

        Returns
        -------
        ndarray (N, 5)
            The next state; ``psi`` wrapped to ``(-pi, pi]``.
        """
        err = state.copy()
        # The short way round: the heading error, not the heading, is fed back.
        e = state[:, 4] - psi_des
        err[:, 4] = np.pi - np.mod(np.pi - e, 2.0 * np.pi)
        nxt = err @ self._phi_t
        psi = nxt[:, 4] + psi_des
        nxt[:, 4] = np.pi - np.mod(np.pi - psi, 2.0 * np.pi)
        return nxt

    def surfaces(self, state: np.ndarray, psi_des: np.ndarray) -> np.ndarray:
        """Surface deflections ``[delta_a, delta_r]`` (N, 2) (rad) for the current error."""
        err = state.copy()
        e = state[:, 4] - psi_des
        err[:, 4] = np.pi - np.mod(np.pi - e, 2.0 * np.pi)
        return -err @ self.gain.T
