"""Both GLMB filters on a radar's plots: the range-bearing model, per scan.

A scan that carries :class:`~gcs.brain.records.PolarPlots` is fused in the radar's own
coordinates (ground range, azimuth) by :class:`tracker.range_bearing.RangeBearingMeasurement`
about the radar's position, so each plot keeps its true covariance: ``sigma_range`` along
the line of sight, ``range * sigma_azimuth`` across it. The agents' detections are still
removed from the target filter's input on the ENU projection of the plots, but with the
plot covariance at each agent's position instead of an isotropic ``sigma_meas_m`` (the
one-to-one matching of :func:`tracker.unexplained_mask`).
"""

from __future__ import annotations

import numpy as np

from tracker import unexplained_mask
from tracker.range_bearing import RangeBearingMeasurement

from .records import PolarPlots

__all__ = ["polar_model", "step_polar"]

#: The isotropic part of the exclusion gate (m): negligible beside the plot covariance,
#: which is passed per agent; :func:`tracker.unexplained_mask` wants a positive one.
_ISOTROPIC_M = 1e-3


def polar_model(polar: PolarPlots) -> RangeBearingMeasurement:
    """The range-bearing model of the radar that made ``polar``."""
    return RangeBearingMeasurement(float(polar.sensor_xy[0]), float(polar.sensor_xy[1]),
                                   polar.sigma_range_m, polar.sigma_azimuth_rad)


def step_polar(pair, t: float, detections: np.ndarray, polar: PolarPlots, *,
               agent_positions: np.ndarray | None = None):
    """:meth:`gcs.brain.trackers.TrackerPair.step` for a scan of radar plots.

    Parameters
    ----------
    pair : TrackerPair
    t : float
    detections : ndarray of shape (K, 2)
        The plots' ENU projection (row for row with ``polar``).
    polar : PolarPlots
    agent_positions : ndarray of shape (N, 2), optional

    Returns
    -------
    (list of TrackEstimate, list of TrackEstimate)
    """
    det = np.asarray(detections, dtype=float).reshape(-1, 2)
    model = polar_model(polar)
    z = polar.measurements
    pair.agent_estimates = pair.agent_filter.step(t, z, measurement=model)
    target_z = z
    if pair.drop_agent_detections and len(det):
        if agent_positions is not None and len(agent_positions):
            pos = np.asarray(agent_positions, dtype=float).reshape(-1, 2)
            cov = model.position_covariance(pos)
        elif pair.agent_estimates:
            pos = np.stack([e.position for e in pair.agent_estimates])
            cov = np.stack([e.cov[np.ix_([0, 2], [0, 2])] for e in pair.agent_estimates])
            cov = cov + model.position_covariance(pos)
        else:
            pos = None
        if pos is not None:
            keep = unexplained_mask(det, pos, sigma_meas_m=_ISOTROPIC_M, covariances=cov, one_to_one=True)
            pair.dropped += int(np.sum(~keep))
            target_z = z[keep]
    pair.target_estimates = pair.target_filter.step(t, target_z, measurement=model)
    return pair.agent_estimates, pair.target_estimates
