"""Batched Kalman prediction and update, computed once per track and per (track, measurement).

The per-track quantities of an update (predicted measurement, innovation covariance, its
Cholesky factor, gain, posterior covariance) do not depend on the measurement, so they
are computed once per track (:func:`innovate`). The per-pair quantities (squared
Mahalanobis distance, log-likelihood, posterior mean) are computed for all pairs at once
(:func:`pair_statistics`, :func:`updated_means`). Every hypothesis of the GLMB that holds
a track shares these results.

No inverse of ``S`` is formed: gains come from linear solves against ``S``; distances use
the whitening factor ``L^{-1}`` of its Cholesky factor ``L`` (obtained by a solve, once per
track, and applied to every innovation of that track), and the log-determinant comes from
the diagonal of ``L``. The covariance
update is Joseph's form (as in :class:`filterpy.kalman.KalmanFilter`), which keeps the
posterior symmetric positive definite.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from .models import MeasurementModel, MotionModel

__all__ = ["Innovation", "predict", "innovate", "pair_statistics", "updated_means"]

_LOG_2PI = float(np.log(2.0 * np.pi))


@dataclass(frozen=True)
class Innovation:
    """Per-track update quantities, shared by every measurement.

    Attributes
    ----------
    z_hat : ndarray, shape (T, m)
        Predicted measurements.
    chol : ndarray, shape (T, m, m)
        Lower Cholesky factor of the innovation covariance ``S = H P H^T + R``.
    whitener : ndarray, shape (T, m, m)
        ``L^{-1}`` obtained by a triangular solve, so that ``|L^{-1} nu|^2`` is the squared
        Mahalanobis distance of an innovation ``nu``.
    log_norm : ndarray, shape (T,)
        ``-0.5 * (m log 2 pi + log det S)``, the log of the Gaussian normaliser.
    gain : ndarray, shape (T, n, m)
        Kalman gains ``K = P H^T S^{-1}``.
    cov_post : ndarray, shape (T, n, n)
        Posterior covariances (Joseph form), identical for every measurement.
    """

    z_hat: np.ndarray
    chol: np.ndarray
    whitener: np.ndarray
    log_norm: np.ndarray
    gain: np.ndarray
    cov_post: np.ndarray


def predict(
    model: MotionModel, means: np.ndarray, covs: np.ndarray, dt: float
) -> tuple[np.ndarray, np.ndarray]:
    """Predict ``T`` Gaussian densities over ``dt`` seconds.

    Parameters
    ----------
    model : MotionModel
    means : ndarray, shape (T, n)
    covs : ndarray, shape (T, n, n)
    dt : float
        Seconds, >= 0.

    Returns
    -------
    means, covs : ndarray, shapes (T, n), (T, n, n)
    """
    means = np.asarray(means, dtype=float)
    covs = np.asarray(covs, dtype=float)
    if means.shape[0] == 0:
        return means.copy(), covs.copy()
    new_means, new_covs = model.predict(means, covs, dt)
    # Symmetrise against round-off growth over long runs.
    new_covs = 0.5 * (new_covs + np.swapaxes(new_covs, -1, -2))
    return new_means, new_covs


def innovate(model: MeasurementModel, means: np.ndarray, covs: np.ndarray) -> Innovation:
    """Per-track update quantities for ``T`` predicted densities.

    Parameters
    ----------
    model : MeasurementModel
    means : ndarray, shape (T, n)
    covs : ndarray, shape (T, n, n)

    Returns
    -------
    Innovation
    """
    means = np.asarray(means, dtype=float)
    covs = np.asarray(covs, dtype=float)
    n_tracks, n = means.shape
    m = model.ndim_meas
    r = model.noise_covariance()
    if n_tracks == 0:
        return Innovation(
            z_hat=np.zeros((0, m)),
            chol=np.zeros((0, m, m)),
            whitener=np.zeros((0, m, m)),
            log_norm=np.zeros(0),
            gain=np.zeros((0, n, m)),
            cov_post=np.zeros((0, n, n)),
        )
    z_hat, h = model.predict_measurement(means)
    hp = h @ covs  # (T, m, n)
    s = hp @ np.swapaxes(h, -1, -2) + r
    s = 0.5 * (s + np.swapaxes(s, -1, -2))
    chol = np.linalg.cholesky(s)
    eye = np.broadcast_to(np.eye(m), s.shape)
    whitener = np.linalg.solve(chol, eye)
    log_det = 2.0 * np.sum(np.log(np.diagonal(chol, axis1=-2, axis2=-1)), axis=-1)
    log_norm = -0.5 * (m * _LOG_2PI + log_det)
    # K^T = S^{-1} H P  (S symmetric), by a solve rather than an inverse.
    gain = np.swapaxes(np.linalg.solve(s, hp), -1, -2)  # (T, n, m)
    i_kh = np.eye(n) - gain @ h
    cov_post = i_kh @ covs @ np.swapaxes(i_kh, -1, -2) + gain @ r @ np.swapaxes(gain, -1, -2)
    cov_post = 0.5 * (cov_post + np.swapaxes(cov_post, -1, -2))
    return Innovation(z_hat=z_hat, chol=chol, whitener=whitener, log_norm=log_norm, gain=gain, cov_post=cov_post)


def pair_statistics(
    model: MeasurementModel, innovation: Innovation, z: np.ndarray
) -> tuple[np.ndarray, np.ndarray]:
    """Squared Mahalanobis distance and Gaussian log-likelihood of every (track, measurement) pair.

    Parameters
    ----------
    model : MeasurementModel
    innovation : Innovation
        For ``T`` tracks.
    z : ndarray, shape (M, m)
        Measurements.

    Returns
    -------
    d2 : ndarray, shape (T, M)
        Squared Mahalanobis distances (dimensionless).
    loglik : ndarray, shape (T, M)
        ``log N(z_j; z_hat_t, S_t)``, in log of 1/measurement-unit^m.
    """
    z = np.asarray(z, dtype=float).reshape(-1, model.ndim_meas)
    nu = model.residual(z[None, :, :], innovation.z_hat[:, None, :])  # (T, M, m)
    white = np.einsum("tij,tmj->tmi", innovation.whitener, nu)
    d2 = np.einsum("tmi,tmi->tm", white, white)
    loglik = innovation.log_norm[:, None] - 0.5 * d2
    return d2, loglik


def updated_means(
    model: MeasurementModel,
    means: np.ndarray,
    innovation: Innovation,
    z: np.ndarray,
    track_index: np.ndarray,
    meas_index: np.ndarray,
) -> np.ndarray:
    """Posterior means for the listed (track, measurement) pairs.

    Parameters
    ----------
    model : MeasurementModel
    means : ndarray, shape (T, n)
        Predicted means.
    innovation : Innovation
        Of the same ``T`` tracks.
    z : ndarray, shape (M, m)
    track_index, meas_index : ndarray of int, shape (P,)
        The pairs.

    Returns
    -------
    ndarray, shape (P, n)
    """
    track_index = np.asarray(track_index, dtype=np.int64)
    meas_index = np.asarray(meas_index, dtype=np.int64)
    nu = model.residual(np.asarray(z, dtype=float)[meas_index], innovation.z_hat[track_index])
    return means[track_index] + np.einsum("pij,pj->pi", innovation.gain[track_index], nu)
