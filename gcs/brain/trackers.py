"""The paper's two GLMB filters on the same scans, one for agents and one for targets.

Beyond the paper: the target filter can be fed only the detections the agents do not
explain (their known positions, or else the agent filter's estimates), so an agent flying
over its target does not spawn a false target. An agent explains at most one detection
(the sensor sees it once per scan): agents and detections are matched one to one inside a
chi-square gate, and only the matched detections are removed. Removing every detection in
an agent's gate instead would also remove its target's detection whenever the agent flies
over it, and the target's track would die under the agent that is meant to be on it.
"""

from __future__ import annotations

import numpy as np

from tracker import GLMBConfig, GLMBFilter, unexplained_by_estimates, unexplained_mask

from .polar import step_polar
from .records import PolarPlots

__all__ = ["TrackerPair"]


class TrackerPair:
    """Agent and target GLMB filters stepped together.

    Parameters
    ----------
    agents, targets : GLMBConfig
    bounds : (xmin, ymin, xmax, ymax)
        Surveillance area (clutter is uniform over it).
    rng : numpy.random.Generator
        Split into one stream per filter.
    drop_agent_detections : bool
    """

    def __init__(self, agents: GLMBConfig, targets: GLMBConfig, *, bounds, rng: np.random.Generator,
                 drop_agent_detections: bool = True) -> None:
        rng_agents, rng_targets = rng.spawn(2)
        self.agent_filter = GLMBFilter(agents, bounds=bounds, rng=rng_agents)
        self.target_filter = GLMBFilter(targets, bounds=bounds, rng=rng_targets)
        self.drop_agent_detections = drop_agent_detections
        self.agent_estimates: list = []
        self.target_estimates: list = []
        self.dropped = 0

    def step(self, t: float, detections: np.ndarray, *, agent_positions: np.ndarray | None = None,
             polar: PolarPlots | None = None):
        """Step both filters on one scan.

        Parameters
        ----------
        t : float
        detections : ndarray of shape (K, 2)
        agent_positions : ndarray of shape (N, 2), optional
            Known agent positions (telemetry); without them the agent filter's own
            estimates explain detections.
        polar : PolarPlots, optional
            The detections as a radar's plots: both filters then use the range-bearing
            model (:mod:`gcs.brain.polar`).

        Returns
        -------
        (list of TrackEstimate, list of TrackEstimate)
            Agent and target estimates.
        """
        if polar is not None:
            return step_polar(self, t, detections, polar, agent_positions=agent_positions)
        det = np.asarray(detections, dtype=float).reshape(-1, 2)
        self.agent_estimates = self.agent_filter.step(t, det)
        target_det = det
        if self.drop_agent_detections and len(det):
            sigma = self.target_filter.config.sigma_meas_m
            if agent_positions is not None and len(agent_positions):
                keep = unexplained_mask(det, np.asarray(agent_positions, float).reshape(-1, 2), sigma_meas_m=sigma,
                                        one_to_one=True)
            else:
                keep = unexplained_by_estimates(det, self.agent_estimates, sigma_meas_m=sigma, one_to_one=True)
            self.dropped += int(np.sum(~keep))
            target_det = det[keep]
        self.target_estimates = self.target_filter.step(t, target_det)
        return self.agent_estimates, self.target_estimates

