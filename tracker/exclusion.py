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

__all__ = ["unexplained_mask", "unexplained_by_estimates", "predicted_positions", "joint_claims"]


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


def predicted_positions(
    estimates: Sequence[TrackEstimate], dt: float, *, sigma_accel: float
) -> tuple[np.ndarray, np.ndarray]:
    """Positions and position covariances of track estimates predicted ``dt`` ahead.

    The nearly-constant-velocity prediction of the first four state entries
    ``[x, vx, y, vy]`` (whatever the filter's own model), for gating only.

    Parameters
    ----------
    estimates : sequence of TrackEstimate
        Of ``K`` tracks.
    dt : float
        Seconds, >= 0.
    sigma_accel : float
        White acceleration standard deviation, m/s^2 per axis, > 0.

    Returns
    -------
    positions : ndarray, shape (K, 2)
        ENU metres.
    covariances : ndarray, shape (K, 2, 2)
        m^2.
    """
    if not (np.isfinite(dt) and dt >= 0):
        raise ValueError("dt must be finite and >= 0")
    if not (np.isfinite(sigma_accel) and sigma_accel > 0):
        raise ValueError("sigma_accel must be finite and > 0")
    if len(estimates) == 0:
        return np.zeros((0, 2)), np.zeros((0, 2, 2))
    f = np.array([[1.0, dt, 0, 0], [0, 1.0, 0, 0], [0, 0, 1.0, dt], [0, 0, 0, 1.0]])
    q1 = sigma_accel**2 * np.array([[dt**4 / 4, dt**3 / 2], [dt**3 / 2, dt**2]])
    q = np.zeros((4, 4))
    q[np.ix_([0, 1], [0, 1])] = q1
    q[np.ix_([2, 3], [2, 3])] = q1
    means = np.stack([e.mean[:4] for e in estimates])
    covs = np.stack([e.cov[:4, :4] for e in estimates])
    m = means @ f.T
    p = f @ covs @ f.T + q
    return m[:, [0, 2]], p[:, [0, 2]][:, :, [0, 2]]


def joint_claims(
    detections: np.ndarray,
    groups: Sequence[tuple[np.ndarray, np.ndarray, float]],
    *,
    gate_probability: float = 0.99,
) -> np.ndarray:
    """Which group of tracks claims each detection: one global nearest-neighbour assignment.

    The tracks of several filters (e.g. the agents' and the targets') compete for the
    detections of one scan. Every track takes at most one detection and every detection
    goes to at most one track, so that the total cost is least, the cost of a pair being
    the Gaussian negative log-likelihood ``d^2 + log det S`` (``d^2`` the squared
    Mahalanobis distance, ``S = P + sigma^2 I``) and that of a track left without a
    detection the gate's ``chi2_2(gate_probability) + log det S``; a pair outside the
    gate is never made. A detection near an agent circling its target then goes to
    whichever of the two tracks explains it better jointly, not to the first filter that
    asks.

    Parameters
    ----------
    detections : ndarray, shape (N, 2)
        ENU metres.
    groups : sequence of (positions (K_g, 2), covariances (K_g, 2, 2), sigma_meas_m)
        Per group (filter), its tracks' predicted positions (m), their covariances (m^2)
        and the filter's measurement noise standard deviation (m, > 0).
    gate_probability : float
        Gate mass in (0, 1).

    Returns
    -------
    ndarray of int, shape (N,)
        The index of the group whose track takes each detection, -1 for none.
    """
    if not 0.0 < gate_probability < 1.0:
        raise ValueError("gate_probability must be in (0, 1)")
    z = np.asarray(detections, dtype=float).reshape(-1, 2)
    owner = np.full(z.shape[0], -1, dtype=np.int64)
    pos, cov, grp = [], [], []
    for g, (p, c, sigma) in enumerate(groups):
        if not (np.isfinite(sigma) and sigma > 0):
            raise ValueError("sigma_meas_m must be finite and > 0")
        p = np.asarray(p, dtype=float).reshape(-1, 2)
        c = np.asarray(c, dtype=float).reshape(-1, 2, 2)
        if c.shape[0] != p.shape[0]:
            raise ValueError("each group needs one covariance per position")
        pos.append(p)
        cov.append(c + np.eye(2) * sigma**2)
        grp.append(np.full(p.shape[0], g, dtype=np.int64))
    if z.shape[0] == 0 or not pos or sum(p.shape[0] for p in pos) == 0:
        return owner
    p, s, g = np.concatenate(pos), np.concatenate(cov), np.concatenate(grp)
    chol = np.linalg.cholesky(s)
    nu = z[None, :, :] - p[:, None, :]  # (K, N, 2)
    white = np.linalg.solve(chol[:, None, :, :], nu[..., None])[..., 0]
    d2 = np.sum(white**2, axis=-1)  # (K, N)
    logdet = 2.0 * np.sum(np.log(np.diagonal(chol, axis1=1, axis2=2)), axis=1)  # (K,)
    gate = chi2.ppf(gate_probability, 2)
    k = p.shape[0]
    miss = gate + logdet
    big = float(np.max(miss) + gate) * 10.0 + 1e6
    cost = np.full((k, z.shape[0] + k), big)
    cost[:, : z.shape[0]] = np.where(d2 < gate, d2 + logdet[:, None], big)
    cost[np.arange(k), z.shape[0] + np.arange(k)] = miss
    rows, cols = linear_sum_assignment(cost)
    taken = (cols < z.shape[0]) & (cost[rows, cols] < big)
    owner[cols[taken]] = g[rows[taken]]
    return owner
