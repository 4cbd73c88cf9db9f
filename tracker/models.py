"""Motion and measurement models behind two small interfaces.

The filter only talks to :class:`MotionModel` and :class:`MeasurementModel`, so a
nonlinear model (an EKF range-bearing sensor, say) can be added by implementing
:meth:`MeasurementModel.predict_measurement` (returning the Jacobian) and
:meth:`MeasurementModel.residual` (wrapping angles); a model whose measurement is not the
position also says how clutter uniform in ENU looks in its space
(:meth:`MeasurementModel.log_clutter_jacobian`) and where its measurements put new tracks
(:meth:`MeasurementModel.birth_positions`). :mod:`tracker.range_bearing` is one.

State convention everywhere: the first four entries are ``[x, vx, y, vy]`` in ENU metres
and m/s; a model may carry more entries after them. :class:`CoordinatedTurn` (and
:class:`ZeroTurnConstantVelocity`, its straight-flight partner in the jump-Markov filter of
:mod:`tracker.imm`) use ``[x, vx, y, vy, omega]`` with the turn rate ``omega`` in rad/s,
positive counterclockwise (from east towards north).
"""

from __future__ import annotations

import math
from abc import ABC, abstractmethod
from dataclasses import dataclass

import numpy as np

from . import _motion

__all__ = [
    "MotionModel",
    "MeasurementModel",
    "ConstantVelocity",
    "CoordinatedTurn",
    "ZeroTurnConstantVelocity",
    "PositionMeasurement",
    "ct_transition",
    "ct_jacobian",
]


class MotionModel(ABC):
    """A Markov motion model ``x_k = f(x_{k-1}) + w``, ``w ~ N(0, Q(dt))``."""

    #: Dimension of the state vector.
    ndim_state: int

    @abstractmethod
    def predict(self, means: np.ndarray, covs: np.ndarray, dt: float) -> tuple[np.ndarray, np.ndarray]:
        """Propagate Gaussian densities over ``dt``.

        Parameters
        ----------
        means : ndarray, shape (T, n)
        covs : ndarray, shape (T, n, n)
        dt : float
            Time step, seconds, >= 0.

        Returns
        -------
        means, covs : ndarray, shapes (T, n) and (T, n, n)
        """


class MeasurementModel(ABC):
    """A measurement model ``z = h(x) + v``, ``v ~ N(0, R)``, linearised per track."""

    #: Dimension of the measurement vector.
    ndim_meas: int

    @abstractmethod
    def predict_measurement(self, means: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Predicted measurement and its Jacobian at each mean.

        Parameters
        ----------
        means : ndarray, shape (T, n)

        Returns
        -------
        z_hat : ndarray, shape (T, m)
        H : ndarray, shape (T, m, n)
        """

    @abstractmethod
    def noise_covariance(self) -> np.ndarray:
        """Measurement noise covariance ``R``, shape (m, m)."""

    def residual(self, z: np.ndarray, z_hat: np.ndarray) -> np.ndarray:
        """Innovation ``z - z_hat`` (override to wrap angles); broadcasting shapes (..., m)."""
        return z - z_hat

    def log_clutter_jacobian(self, z: np.ndarray) -> np.ndarray:
        """``log |det d(x, y) / dz|`` per measurement, shape (M,).

        Clutter uniform over the filter's ENU bounds (intensity ``kappa`` per m^2) has the
        intensity ``kappa |det d(x, y) / dz|`` in measurement space; a measurement of the
        position itself has 0 (the default).
        """
        return np.zeros(np.asarray(z).reshape(-1, self.ndim_meas).shape[0])

    def birth_positions(self, z: np.ndarray) -> tuple[np.ndarray, np.ndarray | None]:
        """Where measurements put measurement-driven births: ENU positions (M, 2) and their
        covariances (M, 2, 2), or None for the filter's isotropic ``sigma_meas_m``.

        The default takes the measurement as the position (a position measurement).
        """
        return np.asarray(z, dtype=float).reshape(-1, 2), None


@dataclass(frozen=True)
class ConstantVelocity(MotionModel):
    """Nearly-constant-velocity model in 2-D with discrete white-noise acceleration.

    ``F = blkdiag([[1, dt], [0, 1]])`` and ``Q = sigma_accel^2 G G^T`` with
    ``G = blkdiag([dt^2/2, dt])`` per axis (Bar-Shalom's discrete white-noise
    acceleration model, the one of Vo's linear-Gaussian benchmark).

    Parameters
    ----------
    sigma_accel : float
        Acceleration noise standard deviation, m/s^2 per axis, > 0.
    """

    sigma_accel: float
    ndim_state: int = 4

    def __post_init__(self) -> None:
        if not math.isfinite(self.sigma_accel) or self.sigma_accel <= 0:
            raise ValueError(f"sigma_accel must be finite and > 0, got {self.sigma_accel!r}")
        if self.ndim_state != 4:
            raise ValueError("ConstantVelocity has a 4-dimensional state")

    def transition(self, dt: float) -> np.ndarray:
        """Transition matrix ``F``, shape (4, 4), for a step of ``dt`` seconds."""
        f = np.array([[1.0, dt], [0.0, 1.0]])
        out = np.zeros((4, 4))
        out[:2, :2] = f
        out[2:, 2:] = f
        return out

    def noise(self, dt: float) -> np.ndarray:
        """Process noise ``Q = sigma_accel^2 G G^T``, shape (4, 4)."""
        g = np.array([[dt * dt / 2.0], [dt]])
        block = self.sigma_accel**2 * (g @ g.T)
        out = np.zeros((4, 4))
        out[:2, :2] = block
        out[2:, 2:] = block
        return out

    def predict(self, means: np.ndarray, covs: np.ndarray, dt: float) -> tuple[np.ndarray, np.ndarray]:
        if not math.isfinite(dt) or dt < 0:
            raise ValueError(f"dt must be finite and >= 0, got {dt!r}")
        f = self.transition(dt)
        q = self.noise(dt)
        new_means = means @ f.T
        new_covs = f @ covs @ f.T + q
        return new_means, new_covs


def _ct_coefficients(omega: float, dt: float) -> tuple[float, float, float, float, float, float]:
    """``(sin, cos, a, b, da, db)`` of ``theta = omega dt`` (plain Python; see :func:`ct_transition`)."""
    th = omega * dt
    s, c = math.sin(th), math.cos(th)
    if abs(th) < _motion.SERIES_BELOW:
        t2 = th * th
        a = dt * (1.0 - t2 / 6.0 + t2**2 / 120.0 - t2**3 / 5040.0)
        b = dt * th * (0.5 - t2 / 24.0 + t2**2 / 720.0)
        da = dt**2 * th * (-1.0 / 3.0 + t2 / 30.0 - t2**2 / 840.0)
        db = dt**2 * (0.5 - t2 / 8.0 + t2**2 / 144.0)
    else:
        a = s / omega
        b = (1.0 - c) / omega
        da = (th * c - s) / omega**2
        db = (th * s - (1.0 - c)) / omega**2
    return s, c, a, b, da, db


def ct_transition(state: np.ndarray, dt: float) -> np.ndarray:
    """The coordinated-turn transition ``f(x)`` of one state over ``dt`` seconds.

    The velocity turns through ``theta = omega dt`` at constant speed and the position
    follows the arc::

        x'  = x + a vx - b vy        vx' = cos(theta) vx - sin(theta) vy
        y'  = y + b vx + a vy        vy' = sin(theta) vx + cos(theta) vy      omega' = omega

    with ``a = sin(theta) / omega`` and ``b = (1 - cos(theta)) / omega``. For
    ``|theta| < 1e-2`` ``a`` and ``b`` come from their Taylor series, so ``omega = 0`` is the
    constant-velocity step exactly (``a = dt``, ``b = 0``) and nothing divides by zero.

    Parameters
    ----------
    state : ndarray, shape (5,)
        ``[x, vx, y, vy, omega]`` (m, m/s, m, m/s, rad/s).
    dt : float
        Seconds.

    Returns
    -------
    ndarray, shape (5,)
    """
    x, vx, y, vy, w = (float(v) for v in np.asarray(state, dtype=float).reshape(5))
    s, c, a, b, _, _ = _ct_coefficients(w, float(dt))
    return np.array([x + a * vx - b * vy, c * vx - s * vy, y + b * vx + a * vy, s * vx + c * vy, w])


def ct_jacobian(state: np.ndarray, dt: float) -> np.ndarray:
    """Jacobian ``d f / d x`` of :func:`ct_transition` at ``state``, shape (5, 5).

    The omega column uses ``da/domega = (theta cos(theta) - sin(theta)) / omega^2`` and
    ``db/domega = (theta sin(theta) - (1 - cos(theta))) / omega^2`` (their series, ``-theta
    dt / 3`` and ``dt^2 / 2`` at the limit, below ``|theta| = 1e-2``).

    Parameters
    ----------
    state : ndarray, shape (5,)
        ``[x, vx, y, vy, omega]``.
    dt : float
        Seconds.

    Returns
    -------
    ndarray, shape (5, 5)
    """
    _, vx, _, vy, w = (float(v) for v in np.asarray(state, dtype=float).reshape(5))
    s, c, a, b, da, db = _ct_coefficients(w, float(dt))
    return np.array(
        [
            [1.0, a, 0.0, -b, da * vx - db * vy],
            [0.0, c, 0.0, -s, -dt * (s * vx + c * vy)],
            [0.0, b, 1.0, a, db * vx + da * vy],
            [0.0, s, 0.0, c, dt * (c * vx - s * vy)],
            [0.0, 0.0, 0.0, 0.0, 1.0],
        ]
    )


def _check_dt(dt: float) -> None:
    if not math.isfinite(dt) or dt < 0:
        raise ValueError(f"dt must be finite and >= 0, got {dt!r}")


@dataclass(frozen=True)
class CoordinatedTurn(MotionModel):
    """Coordinated turn with unknown turn rate, propagated by an extended Kalman filter.

    State ``[x, vx, y, vy, omega]``: ENU position (m), velocity (m/s) and turn rate
    (rad/s, positive counterclockwise). The mean goes through the nonlinear transition
    (:func:`ct_transition`: the velocity turns through ``omega dt`` at constant speed), the
    covariance through its analytic Jacobian ``F`` (:func:`ct_jacobian`), ``P' = F P F^T + Q``
    (a first-order EKF, as in Bar-Shalom, Li and Kirubarajan, *Estimation with Applications
    to Tracking and Navigation*, 2001, Sec. 11.7). ``omega -> 0`` is handled by series, and
    at ``omega = 0`` the step is :class:`ConstantVelocity`'s.

    Process noise: the :class:`ConstantVelocity` discrete white-noise acceleration on each
    Cartesian axis (``sigma_accel^2 G G^T``, ``G = [dt^2/2, dt]``) and a random walk of the
    turn rate, ``omega' = omega + dt w`` with ``w ~ N(0, sigma_turn_rate^2)`` (variance
    ``(sigma_turn_rate dt)^2``), independent:
    ``Q = blkdiag(sigma_accel^2 G G^T, sigma_accel^2 G G^T, (sigma_turn_rate dt)^2)`` in
    the order ``x, vx, y, vy, omega``.

    The prediction of many tracks is one compiled pass (:func:`tracker._motion.ct_predict`).

    Parameters
    ----------
    sigma_accel : float
        Acceleration noise standard deviation, m/s^2 per axis, > 0.
    sigma_turn_rate : float
        Standard deviation of the turn rate's white derivative, rad/s^2, > 0.
    """

    sigma_accel: float
    sigma_turn_rate: float
    ndim_state: int = 5

    def __post_init__(self) -> None:
        for name in ("sigma_accel", "sigma_turn_rate"):
            v = getattr(self, name)
            if not isinstance(v, (int, float)) or not math.isfinite(v) or v <= 0:
                raise ValueError(f"{name} must be finite and > 0, got {v!r}")
        if self.ndim_state != 5:
            raise ValueError("CoordinatedTurn has a 5-dimensional state")

    def noise(self, dt: float) -> np.ndarray:
        """Process noise ``Q``, shape (5, 5), over ``dt`` seconds."""
        q = np.zeros((5, 5))
        q[:4, :4] = ConstantVelocity(self.sigma_accel).noise(dt)
        q[4, 4] = (self.sigma_turn_rate * dt) ** 2
        return q

    def predict(self, means: np.ndarray, covs: np.ndarray, dt: float) -> tuple[np.ndarray, np.ndarray]:
        _check_dt(dt)
        means = np.ascontiguousarray(means, dtype=float)
        covs = np.ascontiguousarray(covs, dtype=float)
        if means.ndim != 2 or means.shape[1] != 5 or covs.shape != (means.shape[0], 5, 5):
            raise ValueError(f"CoordinatedTurn needs means (T, 5) and covs (T, 5, 5), got {means.shape}, {covs.shape}")
        return _motion.ct_predict(means, covs, float(dt), self.noise(dt))


@dataclass(frozen=True)
class ZeroTurnConstantVelocity(MotionModel):
    """Constant velocity in the coordinated-turn state ``[x, vx, y, vy, omega]``.

    The straight-flight model of the jump-Markov filter (:mod:`tracker.imm`), which needs
    every model on the same state: ``[x, vx, y, vy]`` move exactly as
    :class:`ConstantVelocity` (same ``F`` and ``Q``) and the turn rate is 0 in this mode,
    so the prediction sets it to 0 with no variance (``F[4, 4] = 0``, ``Q[4, 4] = 0``). When
    the filter switches to the coordinated turn, the IMM mixing starts the turn from this
    zero rate, weighted by the probability that the target was flying straight.

    Parameters
    ----------
    sigma_accel : float
        Acceleration noise standard deviation, m/s^2 per axis, > 0.
    """

    sigma_accel: float
    ndim_state: int = 5

    def __post_init__(self) -> None:
        ConstantVelocity(self.sigma_accel)  # validates sigma_accel
        if self.ndim_state != 5:
            raise ValueError("ZeroTurnConstantVelocity has a 5-dimensional state")

    def transition(self, dt: float) -> np.ndarray:
        """Transition matrix, shape (5, 5): CV on the first four entries, 0 for the turn rate."""
        out = np.zeros((5, 5))
        out[:4, :4] = ConstantVelocity(self.sigma_accel).transition(dt)
        return out

    def noise(self, dt: float) -> np.ndarray:
        """Process noise, shape (5, 5): CV's on the first four entries, none on the turn rate."""
        out = np.zeros((5, 5))
        out[:4, :4] = ConstantVelocity(self.sigma_accel).noise(dt)
        return out

    def predict(self, means: np.ndarray, covs: np.ndarray, dt: float) -> tuple[np.ndarray, np.ndarray]:
        _check_dt(dt)
        f = self.transition(dt)
        return means @ f.T, f @ covs @ f.T + self.noise(dt)


@dataclass(frozen=True)
class PositionMeasurement(MeasurementModel):
    """Linear position measurement ``z = [x, y] + v`` with ``v ~ N(0, sigma_m^2 I)``.

    Parameters
    ----------
    sigma_m : float
        Noise standard deviation per axis, metres, > 0.
    """

    sigma_m: float
    ndim_meas: int = 2

    def __post_init__(self) -> None:
        if not math.isfinite(self.sigma_m) or self.sigma_m <= 0:
            raise ValueError(f"sigma_m must be finite and > 0, got {self.sigma_m!r}")
        if self.ndim_meas != 2:
            raise ValueError("PositionMeasurement has a 2-dimensional measurement")

    #: Measurement matrix, shape (2, 4), of the state ``[x, vx, y, vy]``.
    @property
    def matrix(self) -> np.ndarray:
        return self.matrix_for(4)

    def matrix_for(self, ndim_state: int) -> np.ndarray:
        """Measurement matrix, shape (2, ndim_state), of a state whose first four entries are ``[x, vx, y, vy]``."""
        h = np.zeros((2, ndim_state))
        h[0, 0] = 1.0
        h[1, 2] = 1.0
        return h

    def predict_measurement(self, means: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """``z_hat = [x, y]`` (T, 2) and ``H`` (T, 2, n) for means (T, n), n >= 4."""
        means = np.asarray(means, dtype=float)
        z_hat = means[:, [0, 2]]
        h = np.broadcast_to(self.matrix_for(means.shape[1]), (means.shape[0], 2, means.shape[1]))
        return z_hat, h

    def noise_covariance(self) -> np.ndarray:
        return np.eye(2) * self.sigma_m**2

    def residual(self, z: np.ndarray, z_hat: np.ndarray) -> np.ndarray:
        return z - z_hat
