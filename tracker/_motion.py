"""Compiled kernels of the manoeuvring-target models; private to :mod:`tracker.models` and :mod:`tracker.imm`.

Both loop over tracks and work on 5 x 5 (or ``n x n``) matrices, where NumPy's batched
``matmul`` and the two dozen element-wise passes of a vectorised Jacobian cost more than the
arithmetic: one pass per track here.

* :func:`ct_predict`: the coordinated-turn EKF prediction (mean through the nonlinear
  transition, covariance through its analytic Jacobian). The plain reference of the same
  formulas is :func:`tracker.models.ct_transition` / :func:`tracker.models.ct_jacobian`,
  one state at a time; the tests hold the two together.
* :func:`imm_mix`: the interaction (mixing) step of the IMM estimator.
"""

from __future__ import annotations

import math

import numba as nb
import numpy as np

__all__ = ["ct_predict", "imm_mix", "SERIES_BELOW"]

#: Below this ``|omega dt|`` (rad) the CT coefficients are evaluated by their Taylor series
#: (no division by omega; the closed forms cancel there). The series' first omitted terms
#: are below 1e-16 relative at this bound.
SERIES_BELOW = 1e-2


@nb.njit(cache=True, nogil=True, inline="always")
def _coefficients(omega, dt):
    """``(sin, cos, a, b, da, db)`` of ``theta = omega dt``: ``a = sin(theta) / omega``,
    ``b = (1 - cos(theta)) / omega`` and their derivatives with respect to ``omega``."""
    th = omega * dt
    s = math.sin(th)
    c = math.cos(th)
    if abs(th) < SERIES_BELOW:
        t2 = th * th
        a = dt * (1.0 - t2 / 6.0 + t2 * t2 / 120.0 - t2 * t2 * t2 / 5040.0)
        b = dt * th * (0.5 - t2 / 24.0 + t2 * t2 / 720.0)
        da = dt * dt * th * (-1.0 / 3.0 + t2 / 30.0 - t2 * t2 / 840.0)
        db = dt * dt * (0.5 - t2 / 8.0 + t2 * t2 / 144.0)
    else:
        a = s / omega
        b = (1.0 - c) / omega
        da = (th * c - s) / (omega * omega)
        db = (th * s - (1.0 - c)) / (omega * omega)
    return s, c, a, b, da, db


@nb.njit(cache=True, nogil=True)
def ct_predict(means, covs, dt, q):
    """EKF prediction of ``T`` coordinated-turn densities over ``dt`` seconds.

    Parameters
    ----------
    means : ndarray, shape (T, 5)
        ``[x, vx, y, vy, omega]`` (m, m/s, rad/s).
    covs : ndarray, shape (T, 5, 5)
    dt : float
        Seconds, >= 0.
    q : ndarray, shape (5, 5)
        Process noise over ``dt``.

    Returns
    -------
    means, covs : ndarray, shapes (T, 5), (T, 5, 5)
        ``f(x)`` and ``F P F^T + Q`` with ``F`` the Jacobian of ``f`` at the prior mean.
    """
    n_tracks = means.shape[0]
    out_m = np.empty((n_tracks, 5))
    out_c = np.empty((n_tracks, 5, 5))
    f = np.zeros((5, 5))
    fp = np.empty((5, 5))
    f[0, 0] = 1.0
    f[2, 2] = 1.0
    f[4, 4] = 1.0
    for t in range(n_tracks):
        x = means[t, 0]
        vx = means[t, 1]
        y = means[t, 2]
        vy = means[t, 3]
        w = means[t, 4]
        s, c, a, b, da, db = _coefficients(w, dt)
        out_m[t, 0] = x + a * vx - b * vy
        out_m[t, 1] = c * vx - s * vy
        out_m[t, 2] = y + b * vx + a * vy
        out_m[t, 3] = s * vx + c * vy
        out_m[t, 4] = w
        f[0, 1] = a
        f[0, 3] = -b
        f[0, 4] = da * vx - db * vy
        f[1, 1] = c
        f[1, 3] = -s
        f[1, 4] = -dt * (s * vx + c * vy)
        f[2, 1] = b
        f[2, 3] = a
        f[2, 4] = db * vx + da * vy
        f[3, 1] = s
        f[3, 3] = c
        f[3, 4] = dt * (c * vx - s * vy)
        for i in range(5):
            for j in range(5):
                acc = 0.0
                for k in range(5):
                    acc += f[i, k] * covs[t, k, j]
                fp[i, j] = acc
        for i in range(5):
            for j in range(5):
                acc = 0.0
                for k in range(5):
                    acc += fp[i, k] * f[j, k]
                out_c[t, i, j] = acc + q[i, j]
    return out_m, out_c


@nb.njit(cache=True, nogil=True)
def imm_mix(means, covs, probs, transition):
    """IMM interaction: each model's mixed initial density and the predicted model probabilities.

    With ``Pi[i, j] = P(model j at k | model i at k - 1)`` and ``mu_i`` the model
    probabilities: ``cbar_j = sum_i Pi[i, j] mu_i``, mixing weights
    ``w_ij = Pi[i, j] mu_i / cbar_j``, mixed mean ``x0_j = sum_i w_ij x_i`` and covariance
    ``P0_j = sum_i w_ij (P_i + (x_i - x0_j)(x_i - x0_j)^T)``. A model with ``cbar_j = 0``
    keeps its own density (it has no weight).

    Parameters
    ----------
    means : ndarray, shape (T, M, n)
    covs : ndarray, shape (T, M, n, n)
    probs : ndarray, shape (T, M)
        Model probabilities, rows summing to 1.
    transition : ndarray, shape (M, M)
        Row-stochastic switching matrix.

    Returns
    -------
    means, covs : ndarray, shapes (T, M, n), (T, M, n, n)
        Mixed initial densities.
    cbar : ndarray, shape (T, M)
        Predicted model probabilities.
    """
    n_tracks, n_models, n = means.shape
    out_m = np.zeros((n_tracks, n_models, n))
    out_c = np.zeros((n_tracks, n_models, n, n))
    cbar = np.zeros((n_tracks, n_models))
    d = np.empty(n)
    for t in range(n_tracks):
        for j in range(n_models):
            cj = 0.0
            for i in range(n_models):
                cj += transition[i, j] * probs[t, i]
            cbar[t, j] = cj
            if cj <= 0.0:
                out_m[t, j] = means[t, j]
                out_c[t, j] = covs[t, j]
                continue
            for i in range(n_models):
                w = transition[i, j] * probs[t, i] / cj
                for a in range(n):
                    out_m[t, j, a] += w * means[t, i, a]
            for i in range(n_models):
                w = transition[i, j] * probs[t, i] / cj
                if w == 0.0:
                    continue
                for a in range(n):
                    d[a] = means[t, i, a] - out_m[t, j, a]
                for a in range(n):
                    for b in range(n):
                        out_c[t, j, a, b] += w * (covs[t, i, a, b] + d[a] * d[b])
    return out_m, out_c, cbar
