"""Range-bearing measurement model of a radar: an extended Kalman (EKF) linearisation.

A radar plot is a ground range ``rho`` (m) and an azimuth ``theta`` (rad, clockwise from
north, as radar azimuths and MAVLink headings are) from the radar's position ``s`` in the
mission's ENU frame::

    h(x) = [ hypot(x - s_x, y - s_y),  atan2(x - s_x, y - s_y) ]

with independent noise ``R = diag(sigma_range^2, sigma_azimuth^2)``. Fusing the plot in its
own coordinates keeps the covariance right: converted to ENU, the same plot has a covariance
elongated across the line of sight (``rho * sigma_azimuth`` against ``sigma_range``) that a
fixed isotropic covariance cannot represent.

The filter calls :meth:`predict_measurement` (predicted plot and Jacobian per track) and
:meth:`residual` (the azimuth difference wrapped to ``(-pi, pi]``, so a track across north
is not 2 pi away from its plots). Clutter uniform over the ENU bounds has, in these
coordinates, the intensity ``kappa * rho`` (the Jacobian of the polar map); the filter adds
:meth:`log_clutter_jacobian` to ``log kappa``. New tracks are born where the plots are,
with the plots' own ENU covariance (:meth:`birth_positions`).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from .models import MeasurementModel

__all__ = ["MIN_RANGE_M", "RangeBearingMeasurement", "wrap_angle"]

#: Ranges below this (m) are clamped in the Jacobian: at the radar itself the bearing is undefined.
MIN_RANGE_M = 1.0


def wrap_angle(a: np.ndarray) -> np.ndarray:
    """Angles (rad) wrapped to ``[-pi, pi)``; any shape."""
    return (np.asarray(a, dtype=float) + np.pi) % (2.0 * np.pi) - np.pi


@dataclass(frozen=True)
class RangeBearingMeasurement(MeasurementModel):
    """Ground range and azimuth from a sensor at ``(sensor_x, sensor_y)``.

    Parameters
    ----------
    sensor_x, sensor_y : float
        Sensor position, ENU metres of the mission frame.
    sigma_range_m : float
        Range noise standard deviation (m), > 0.
    sigma_azimuth_rad : float
        Azimuth noise standard deviation (rad), > 0.

    Notes
    -----
    Measurements are rows ``[range_m, azimuth_rad]``; azimuths are clockwise from the
    mission frame's north (the ``y`` axis), any branch (residuals are wrapped).
    """

    sensor_x: float
    sensor_y: float
    sigma_range_m: float
    sigma_azimuth_rad: float
    ndim_meas: int = 2

    def __post_init__(self) -> None:
        for name in ("sensor_x", "sensor_y"):
            if not math.isfinite(getattr(self, name)):
                raise ValueError(f"{name} must be finite")
        for name in ("sigma_range_m", "sigma_azimuth_rad"):
            v = getattr(self, name)
            if not (math.isfinite(v) and v > 0):
                raise ValueError(f"{name} must be finite and > 0, got {v!r}")
        if self.ndim_meas != 2:
            raise ValueError("RangeBearingMeasurement has a 2-dimensional measurement")

    # -- the model interface ------------------------------------------------------------
    def predict_measurement(self, means: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Predicted ``[range, azimuth]`` (T, 2) and Jacobian (T, 2, n) at each state (T, n) whose
        first four entries are ``[x, vx, y, vy]`` (later entries, e.g. a turn rate, do not enter)."""
        means = np.asarray(means, dtype=float)
        dx = means[:, 0] - self.sensor_x
        dy = means[:, 2] - self.sensor_y
        rho = np.hypot(dx, dy)
        z_hat = np.stack([rho, np.arctan2(dx, dy)], axis=1)
        r = np.maximum(rho, MIN_RANGE_M)
        h = np.zeros((means.shape[0], 2, means.shape[1]))
        h[:, 0, 0] = dx / r
        h[:, 0, 2] = dy / r
        # d atan2(dx, dy) / d dx = dy / r^2, / d dy = -dx / r^2
        h[:, 1, 0] = dy / r**2
        h[:, 1, 2] = -dx / r**2
        return z_hat, h

    def noise_covariance(self) -> np.ndarray:
        """``R = diag(sigma_range^2, sigma_azimuth^2)`` (m^2, rad^2), shape (2, 2)."""
        return np.diag([self.sigma_range_m**2, self.sigma_azimuth_rad**2])

    def residual(self, z: np.ndarray, z_hat: np.ndarray) -> np.ndarray:
        """``z - z_hat`` with the azimuth wrapped to ``[-pi, pi)``; shapes (..., 2)."""
        d = np.asarray(z, dtype=float) - np.asarray(z_hat, dtype=float)
        d[..., 1] = wrap_angle(d[..., 1])
        return d

    def log_clutter_jacobian(self, z: np.ndarray) -> np.ndarray:
        """``log rho`` per plot, shape (M,): ``dx dy = rho drho dtheta``."""
        z = np.asarray(z, dtype=float).reshape(-1, 2)
        return np.log(np.maximum(z[:, 0], MIN_RANGE_M))

    def birth_positions(self, z: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """ENU positions (M, 2) of plots and their first-order covariances (M, 2, 2)."""
        xy = self.to_cartesian(z)
        return xy, self.position_covariance(xy)

    # -- conversions --------------------------------------------------------------------
    def to_cartesian(self, z: np.ndarray) -> np.ndarray:
        """Plots ``[range, azimuth]`` (M, 2) to ENU positions (M, 2), metres."""
        z = np.asarray(z, dtype=float).reshape(-1, 2)
        return np.stack([self.sensor_x + z[:, 0] * np.sin(z[:, 1]),
                         self.sensor_y + z[:, 0] * np.cos(z[:, 1])], axis=1)

    def from_cartesian(self, xy: np.ndarray) -> np.ndarray:
        """ENU positions (M, 2) to noise-free plots ``[range, azimuth]`` (M, 2), azimuth in ``[-pi, pi]``."""
        xy = np.asarray(xy, dtype=float).reshape(-1, 2)
        dx = xy[:, 0] - self.sensor_x
        dy = xy[:, 1] - self.sensor_y
        return np.stack([np.hypot(dx, dy), np.arctan2(dx, dy)], axis=1)

    def position_covariance(self, xy: np.ndarray) -> np.ndarray:
        """ENU covariance (M, 2, 2), m^2, of a plot of an object at each position (M, 2).

        ``J R J^T`` with ``J`` the Jacobian of the polar-to-ENU map: ``sigma_range^2`` along
        the line of sight, ``(rho sigma_azimuth)^2`` across it.
        """
        z = self.from_cartesian(xy)
        rho = np.maximum(z[:, 0], MIN_RANGE_M)
        s, c = np.sin(z[:, 1]), np.cos(z[:, 1])
        j = np.empty((z.shape[0], 2, 2))
        j[:, 0, 0] = s            # dx / drho
        j[:, 0, 1] = rho * c      # dx / dtheta
        j[:, 1, 0] = c            # dy / drho
        j[:, 1, 1] = -rho * s     # dy / dtheta
        return j @ self.noise_covariance() @ np.swapaxes(j, -1, -2)
