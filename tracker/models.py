"""Motion and measurement models behind two small interfaces.

The filter only talks to :class:`MotionModel` and :class:`MeasurementModel`, so a
nonlinear model (an EKF range-bearing sensor, say) can be added by implementing
:meth:`MeasurementModel.predict_measurement` (returning the Jacobian) and
:meth:`MeasurementModel.residual` (wrapping angles); a model whose measurement is not the
position also says how clutter uniform in ENU looks in its space
(:meth:`MeasurementModel.log_clutter_jacobian`) and where its measurements put new tracks
(:meth:`MeasurementModel.birth_positions`). :mod:`tracker.range_bearing` is one.

State convention everywhere: ``[x, vx, y, vy]`` in ENU metres and m/s.
"""

from __future__ import annotations

import math
from abc import ABC, abstractmethod
from dataclasses import dataclass

import numpy as np

__all__ = ["MotionModel", "MeasurementModel", "ConstantVelocity", "PositionMeasurement"]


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

    #: Measurement matrix, shape (2, 4).
    @property
    def matrix(self) -> np.ndarray:
        h = np.zeros((2, 4))
        h[0, 0] = 1.0
        h[1, 2] = 1.0
        return h

    def predict_measurement(self, means: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        means = np.asarray(means, dtype=float)
        z_hat = means[:, [0, 2]]
        h = np.broadcast_to(self.matrix, (means.shape[0], 2, 4))
        return z_hat, h

    def noise_covariance(self) -> np.ndarray:
        return np.eye(2) * self.sigma_m**2

    def residual(self, z: np.ndarray, z_hat: np.ndarray) -> np.ndarray:
        return z - z_hat
