"""Two-filter use: drop from the target filter's input the detections the agents explain.

The paper runs an agent GLMB and a target GLMB on the same scans. When an agent flies
close to a target's birth region its detections can spawn false targets; these helpers
return the mask of detections that *no* agent explains, to be passed to the target filter:

>>> keep = unexplained_mask(z, agent_xy, sigma_meas_m=10.0)      # doctest: +SKIP
>>> target_filter.step(t, z[keep])                               # doctest: +SKIP

An agent explains a detection when the detection lies inside the agent's chi-square gate
``(z - p)^T (P + R)^{-1} (z - p) < chi2_2(gate_probability)``, with ``P`` the agent's
position covariance (0 for telemetry taken as exact) and ``R = sigma_meas_m^2 I``.
With the agent filter itself, :attr:`tracker.glmb.GLMBFilter.association_probabilities`
of the same scan gives the same information directly (``keep = assoc < 0.5``).
"""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np
from scipy.optimize import linear_sum_assignment
from scipy.stats import chi2

from .estimate import TrackEstimate

__all__ = ["unexplained_mask", "unexplained_by_estimates"]


def unexplained_mask(
    detections: np.ndarray,
    positions: np.ndarray,
    *,
    sigma_meas_m: float,
    covariances: np.ndarray | None = None,
    gate_probability: float = 0.99,
    one_to_one: bool = False,
) -> np.ndarray:
    """Mask of the detections that none of the given positions explains.

    Parameters
    ----------
    detections : ndarray, shape (N, 2)
        ENU metres.
    positions : ndarray, shape (K, 2)
        Agent positions (telemetry or estimates), ENU metres.
    sigma_meas_m : float
        Sensor noise standard deviation per axis, metres, > 0.
    covariances : ndarray, shape (K, 2, 2), optional
        Position covariances of the agents, m^2 (default 0).
    gate_probability : float
        Gate mass in (0, 1).
    one_to_one : bool
        If False, every detection inside some agent's gate is explained. If True, each agent
        explains at most one detection (an agent produces at most one per scan): the
        assignment of agents to gated detections that minimises the total squared
        Mahalanobis distance, so a target detected next to an agent is kept.

    Returns
    -------
    ndarray of bool, shape (N,)
        True for detections to keep (not explained by any agent).
    """
    if not (np.isfinite(sigma_meas_m) and sigma_meas_m > 0):
        raise ValueError("sigma_meas_m must be finite and > 0")
    if not 0.0 < gate_probability < 1.0:
        raise ValueError("gate_probability must be in (0, 1)")
    z = np.asarray(detections, dtype=float).reshape(-1, 2)
    p = np.asarray(positions, dtype=float).reshape(-1, 2)
    if z.shape[0] == 0 or p.shape[0] == 0:
        return np.ones(z.shape[0], dtype=bool)
    s = np.broadcast_to(np.eye(2) * sigma_meas_m**2, (p.shape[0], 2, 2)).copy()
    if covariances is not None:
        cov = np.asarray(covariances, dtype=float)
        if cov.shape != (p.shape[0], 2, 2):
            raise ValueError("covariances must have shape (K, 2, 2)")
        s = s + cov
    chol = np.linalg.cholesky(s)
    nu = z[None, :, :] - p[:, None, :]  # (K, N, 2)
    white = np.linalg.solve(chol[:, None, :, :], nu[..., None])[..., 0]
    d2 = np.sum(white**2, axis=-1)  # (K, N)
    gate = chi2.ppf(gate_probability, 2)
    if not one_to_one:
        return ~np.any(d2 < gate, axis=0)
    # Outside the gate costs more than any gated pair, so gated pairs are preferred.
    big = gate * (1.0 + min(d2.shape))
    cost = np.where(d2 < gate, d2, big)
    rows, cols = linear_sum_assignment(cost)
    keep = np.ones(z.shape[0], dtype=bool)
    keep[cols[d2[rows, cols] < gate]] = False
    return keep


def unexplained_by_estimates(
    detections: np.ndarray,
    estimates: Sequence[TrackEstimate],
    *,
    sigma_meas_m: float,
    gate_probability: float = 0.99,
    one_to_one: bool = False,
) -> np.ndarray:
    """:func:`unexplained_mask` with the agent filter's estimates (their means and position covariances).

    Parameters
    ----------
    detections : ndarray, shape (N, 2)
    estimates : sequence of TrackEstimate
        E.g. the agent filter's output at the previous scan, predicted or not.
    sigma_meas_m : float
    gate_probability : float
    one_to_one : bool
        See :func:`unexplained_mask`.

    Returns
    -------
    ndarray of bool, shape (N,)
    """
    if len(estimates) == 0:
        return np.ones(np.asarray(detections).reshape(-1, 2).shape[0], dtype=bool)
    pos = np.stack([e.position for e in estimates])
    cov = np.stack([e.cov[np.ix_([0, 2], [0, 2])] for e in estimates])
    return unexplained_mask(
        detections, pos, sigma_meas_m=sigma_meas_m, covariances=cov, gate_probability=gate_probability, one_to_one=one_to_one
    )
