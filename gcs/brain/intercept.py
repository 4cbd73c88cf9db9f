"""Intercept planning: aim where a moving target will be when the agent gets there.

The paper plans to a target's current position and names the missing prediction as its
limitation: a target as fast as the agents outruns them. For each agent-target pair the
arrival time ``T`` solves ``T = detour * |p_t + v_t T - p_a| / u``: the distance to the
predicted point, scaled by the pair's detour factor (grid path length over straight
distance, from the cost matrix, so obstacles count), at the agent's speed. It is found by
fixed-point iteration from ``T = 0``; the predicted point is kept inside the area, which
also bounds the iteration for targets faster than the agent (they are met at the edge).
"""

from __future__ import annotations

import numpy as np

__all__ = ["intercept_points"]


def intercept_points(agent_xy, speed, target_xy, target_v, cost_m, *, bounds, iterations: int = 12,
                     horizon_s: float = np.inf):
    """Aim points and path lengths to them, for every agent-target pair.

    Parameters
    ----------
    agent_xy : ndarray of shape (N, 2)
        ENU metres.
    speed : ndarray of shape (N,)
        Agent forward speeds (m/s), > 0.
    target_xy, target_v : ndarray of shape (M, 2)
        Target positions (m) and velocities (m/s).
    cost_m : ndarray of shape (N, M)
        Grid path lengths to the targets' current positions (m); ``inf`` if unreachable.
    bounds : (xmin, ymin, xmax, ymax)
    iterations : int
    horizon_s : float
        Predict at most this far ahead (s): a velocity estimate is not worth extrapolating
        for minutes (a target turns, or reflects at the area's edge).

    Returns
    -------
    aim : ndarray of shape (N, M, 2)
        Where to meet each target (ENU m).
    length_m : ndarray of shape (N, M)
        Estimated path length to the aim point (m); ``inf`` where unreachable.
    """
    a = np.asarray(agent_xy, float).reshape(-1, 2)
    u = np.asarray(speed, float).reshape(-1)
    p = np.asarray(target_xy, float).reshape(-1, 2)
    v = np.asarray(target_v, float).reshape(-1, 2)
    cost = np.asarray(cost_m, float)
    straight = np.hypot(*(p[None, :, :] - a[:, None, :]).transpose(2, 0, 1))
    with np.errstate(divide="ignore", invalid="ignore"):
        detour = np.where(straight > 1e-9, cost / np.maximum(straight, 1e-9), 1.0)
    detour = np.where(np.isfinite(cost), np.maximum(detour, 1.0), np.inf)
    lo = np.array(bounds[:2], float)
    hi = np.array(bounds[2:], float)
    t = np.zeros(cost.shape)
    aim = np.broadcast_to(p[None, :, :], cost.shape + (2,)).copy()
    finite = np.isfinite(detour)
    for _ in range(iterations):
        aim = np.clip(p[None, :, :] + v[None, :, :] * np.minimum(t, horizon_s)[..., None], lo, hi)
        d = np.hypot(*(aim - a[:, None, :]).transpose(2, 0, 1))
        t = np.where(finite, detour * d / u[:, None], 0.0)
    length = np.where(finite, detour * np.hypot(*(aim - a[:, None, :]).transpose(2, 0, 1)), np.inf)
    return aim, length
