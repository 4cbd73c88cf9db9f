"""The paper's two GLMB filters on the same scans, one for agents and one for targets.

Beyond the paper: the target filter can be fed only the detections the agents do not
explain (their known positions, or else the agent filter's estimates), so an agent flying
over its target does not spawn a false target. An agent explains at most one detection
(the sensor sees it once per scan): agents and detections are matched one to one inside a
chi-square gate, and only the matched detections are removed. Removing every detection in
an agent's gate instead would also remove its target's detection whenever the agent flies
over it, and the target's track would die under the agent that is meant to be on it.

:class:`PairingConfig` adds what the brain knows about its agents (issue 17, part 2),
each part off by default:

* ``joint_exclusion``: before either filter steps, the two filters' tracks, predicted to
  the scan, take the scan's detections in one global nearest-neighbour assignment
  (:func:`tracker.exclusion.joint_claims`); a detection a target track takes is withheld
  from the agent filter, so a circling agent's track cannot take its target's detection,
  and the target filter gets it back even when the agent filter's estimate lies on it.
* ``known_count``: the agent filter holds at most as many tracks as there are agents
  (hypotheses with more are dropped: the cardinality prior truncated at the count).
* ``agent_speed``: the agents fly at their known cruise speed (fixed-wings at 25 m/s,
  the targets slower): the agent tracks' speed is constrained to it after every scan
  (:meth:`tracker.glmb.GLMBFilter.constrain_speed`), and hypotheses in which an agent's
  track slowed down onto a target's detections lose weight.
* ``agent_rebirth``: while the agent filter holds fewer tracks than there are agents, the
  last scan's detections that neither filter explained, within reach of where a lost
  agent's track ended, seed agent birth terms (at rest, with a velocity spread of the
  agents' speed), so an agent whose track was lost in a turn is found again where it
  flies, not only at its launch point.
* ``telemetry_update``: fresh telemetry positions, matched one to one to the agent tracks,
  update them as measurements of noise ``telemetry_sigma_m``
  (:meth:`tracker.glmb.GLMBFilter.condition`).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from tracker import GLMBConfig, GLMBFilter, unexplained_by_estimates, unexplained_mask
from tracker.birth import BirthTerms
from tracker.exclusion import joint_claims, predicted_positions
from tracker.partitioned import PartitionedGLMBFilter

from .polar import step_polar
from .records import PolarPlots

__all__ = ["PAIRING_DEFAULT", "PairingConfig", "TrackerPair"]


@dataclass(frozen=True)
class PairingConfig:
    """How the agent and target filters share a scan, and what the agent filter is told.

    Parameters
    ----------
    joint_exclusion : bool
        Detections go to the agent filter only if no target track takes them in the joint
        assignment of both filters' predicted tracks (see the module's docstring).
    claim_gate_probability : float
        Gate mass of that assignment, in (0, 1).
    claim_speed_fraction : float
        With ``agent_speeds``, only target tracks slower than this fraction of the slowest
        agent's speed take part in the joint assignment (> 0): a target track at an
        agent's speed may be following an agent whose own track was lost. For
        ``agent_rebirth``, the detections such a fast target track takes count as
        unexplained.
    known_count : bool
        The agent filter never holds more tracks than there are agents (the length of
        ``agent_speeds`` passed to :meth:`TrackerPair.step`).
    agent_speed : bool
        Constrain the agent tracks' speed to the agents' cruise speed (the median of
        ``agent_speeds``).
    agent_speed_sigma_mps : float
        Spread of the agents' ground speed about it, m/s, > 0 (at least half the range of
        ``agent_speeds`` is used).
    agent_speed_min_fraction : float
        Tracks slower than this fraction of the speed (newborn ones) are left alone, in [0, 1).
    agent_rebirth : bool
        Re-acquire lost agents from unexplained detections (needs ``agent_speeds``).
    rebirth_r_max : float
        Largest existence probability of one such birth term, in (0, 1); the terms share
        an expected number of births equal to the number of agents without a track.
    rebirth_after_scans : int
        No such births in the filter's first scans (>= 0).
    rebirth_reach_m : float
        Births only within this distance (m, > 0) plus the agents' speed times the time
        since of where an agent's track ended (carried forward at most 2 s), so an agent
        is looked for where it can be, not on a target across the area.
    registry_reach : bool
        The brain's agent registry matches a vehicle that lost its track to a new one
        within the distance it can have flown since
        (:meth:`gcs.brain.identity.AgentRegistry.update`, ``reach``).
    telemetry_update : bool
        Fresh telemetry updates the agent tracks it matches (default position source only;
        with ``position_source = "tracker"`` the brain passes none).
    telemetry_sigma_m : float
        Noise standard deviation of a telemetry position, m per axis, > 0.
    telemetry_gate_m : float
        A telemetry position updates the agent track matched to it only within this
        distance (m, > 0) of the track's estimate.
    """

    joint_exclusion: bool = False
    claim_gate_probability: float = 0.99
    claim_speed_fraction: float = 0.8
    known_count: bool = False
    agent_speed: bool = False
    agent_speed_sigma_mps: float = 2.0
    agent_speed_min_fraction: float = 0.5
    agent_rebirth: bool = False
    rebirth_r_max: float = 0.1
    rebirth_after_scans: int = 5
    rebirth_reach_m: float = 150.0
    registry_reach: bool = False
    telemetry_update: bool = False
    telemetry_sigma_m: float = 3.0
    telemetry_gate_m: float = 150.0

    def __post_init__(self) -> None:
        for name in ("joint_exclusion", "known_count", "agent_speed", "agent_rebirth", "telemetry_update",
                     "registry_reach"):
            if not isinstance(getattr(self, name), bool):
                raise ValueError(f"{name} must be a bool")
        if not (isinstance(self.claim_speed_fraction, (int, float)) and self.claim_speed_fraction > 0):
            raise ValueError("claim_speed_fraction must be > 0")
        if not 0.0 < self.claim_gate_probability < 1.0:
            raise ValueError("claim_gate_probability must be in (0, 1)")
        if isinstance(self.rebirth_after_scans, bool) or not isinstance(self.rebirth_after_scans, int) \
                or self.rebirth_after_scans < 0:
            raise ValueError("rebirth_after_scans must be an integer >= 0")
        if not 0.0 < self.rebirth_r_max < 1.0:
            raise ValueError("rebirth_r_max must be in (0, 1)")
        if not 0.0 <= self.agent_speed_min_fraction < 1.0:
            raise ValueError("agent_speed_min_fraction must be in [0, 1)")
        for name in ("telemetry_sigma_m", "telemetry_gate_m", "agent_speed_sigma_mps", "rebirth_reach_m"):
            value = getattr(self, name)
            if not (isinstance(value, (int, float)) and math.isfinite(value) and value > 0):
                raise ValueError(f"{name} must be finite and > 0")

    @property
    def any(self) -> bool:
        """Whether any part is on (off: the pair behaves exactly as without a config)."""
        return (self.joint_exclusion or self.known_count or self.agent_speed or self.agent_rebirth
                or self.telemetry_update)


#: The brain's default (:attr:`gcs.brain.BrainConfig.pairing`): the agents' known count,
#: known speed, re-acquisition, the registry's reach and telemetry updates; the joint
#: exclusion stays off (docs/tracker.md: it let target tracks take agents' detections in
#: the circling scene, and was no better over the paper scenarios' first seeds).
PAIRING_DEFAULT = PairingConfig(known_count=True, agent_speed=True, agent_rebirth=True, registry_reach=True,
                                telemetry_update=True)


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
    partitioned_targets : bool
        The target filter is a :class:`~tracker.partitioned.PartitionedGLMBFilter` (one GLMB
        per cluster of interacting targets: hundreds of targets) instead of one joint GLMB.
    """

    def __init__(self, agents: GLMBConfig, targets: GLMBConfig, *, bounds, rng: np.random.Generator,
                 drop_agent_detections: bool = True, partitioned_targets: bool = False) -> None:
        rng_agents, rng_targets = rng.spawn(2)
        self.agent_filter = GLMBFilter(agents, bounds=bounds, rng=rng_agents)
        target_class = PartitionedGLMBFilter if partitioned_targets else GLMBFilter
        self.target_filter = target_class(targets, bounds=bounds, rng=rng_targets)
        self.drop_agent_detections = drop_agent_detections
        self.agent_estimates: list = []
        self.target_estimates: list = []
        self.dropped = 0
        self.claimed = 0       # detections withheld from the agent filter (joint exclusion)
        self._free = np.zeros((0, 2))   # last scan's detections neither filter explained (agent_rebirth)
        self._gone: dict = {}            # agent label -> (t, position, velocity) when its track ended

    def step(self, t: float, detections: np.ndarray, *, agent_positions: np.ndarray | None = None,
             polar: PolarPlots | None = None, pairing: PairingConfig | None = None,
             agent_fresh: np.ndarray | None = None, agent_speeds: np.ndarray | None = None):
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
            model (:mod:`gcs.brain.polar`); ``pairing`` is not applied to them.
        pairing : PairingConfig, optional
            None, or every part off: the pair as without it, bit for bit.
        agent_fresh : ndarray of bool, shape (N,), optional
            Which rows of ``agent_positions`` are fresh telemetry (default: all).
        agent_speeds : ndarray of shape (N,), optional
            Cruise speed of every agent that exists, m/s (``pairing.known_count`` and
            ``pairing.agent_speed``; without it neither applies).

        Returns
        -------
        (list of TrackEstimate, list of TrackEstimate)
            Agent and target estimates.
        """
        if polar is not None:
            return step_polar(self, t, detections, polar, agent_positions=agent_positions)
        det = np.asarray(detections, dtype=float).reshape(-1, 2)
        if pairing is not None and pairing.any:
            return self._step_paired(t, det, pairing, agent_positions, agent_fresh, agent_speeds)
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

    # -- with a PairingConfig ------------------------------------------------------------
    def _dt(self, f: GLMBFilter, t: float) -> float:
        return 0.0 if f.time is None else max(0.0, t - f.time)

    def _step_paired(self, t: float, det: np.ndarray, pairing: PairingConfig, agent_positions, agent_fresh,
                     agent_speeds):
        known = None if agent_positions is None else np.asarray(agent_positions, float).reshape(-1, 2)
        fresh = None
        if known is not None:
            fresh = (np.ones(known.shape[0], dtype=bool) if agent_fresh is None
                     else np.asarray(agent_fresh, dtype=bool).reshape(-1))
            if fresh.shape[0] != known.shape[0]:
                raise ValueError("agent_fresh must have one entry per agent position")
        acfg, tcfg = self.agent_filter.config, self.target_filter.config
        speeds = None if agent_speeds is None else np.asarray(agent_speeds, dtype=float).reshape(-1)
        to_agents = np.ones(det.shape[0], dtype=bool)
        if pairing.joint_exclusion and len(det):
            a_pos, a_cov = predicted_positions(self.agent_estimates, self._dt(self.agent_filter, t),
                                               sigma_accel=acfg.sigma_accel)
            if known is not None and np.any(fresh):
                # Telemetry where fresh is the agents' position (taken as exact, as for the
                # target filter's exclusion below).
                a_pos, a_cov = known[fresh], np.zeros((int(np.sum(fresh)), 2, 2))
            claimers = self.target_estimates
            if speeds is not None and speeds.shape[0]:
                # A target track flying at an agent's speed may be an agent's (a lost agent
                # track's detections taken up by the target filter): it claims nothing.
                limit = pairing.claim_speed_fraction * float(np.min(speeds))
                claimers = [e for e in claimers if np.hypot(*e.velocity) <= limit]
            t_pos, t_cov = predicted_positions(claimers, self._dt(self.target_filter, t),
                                               sigma_accel=tcfg.sigma_accel)
            owner = joint_claims(det, [(a_pos, a_cov, acfg.sigma_meas_m), (t_pos, t_cov, tcfg.sigma_meas_m)],
                                 gate_probability=pairing.claim_gate_probability)
            to_agents = owner != 1
            self.claimed += int(np.sum(~to_agents))
        max_tracks = speeds.shape[0] if pairing.known_count and speeds is not None else None
        births = None
        if pairing.agent_rebirth and speeds is not None and speeds.shape[0]:
            births = self._rebirth_terms(t, speeds, pairing)
        before = {e.label: e for e in self.agent_estimates}
        t_before = t if self.agent_filter.time is None else self.agent_filter.time
        self.agent_estimates = self.agent_filter.step(t, det[to_agents], max_tracks=max_tracks, births=births)
        if pairing.agent_rebirth:
            now = {e.label for e in self.agent_estimates}
            for label, e in before.items():
                if label not in now:
                    self._gone[label] = (t_before, e.position.copy(), e.velocity.copy())
        agent_assoc = np.zeros(det.shape[0])
        agent_assoc[to_agents] = self.agent_filter.association_probabilities
        if pairing.agent_speed and speeds is not None and speeds.shape[0] and self.agent_estimates:
            v = float(np.median(speeds))
            sigma = max(pairing.agent_speed_sigma_mps, 0.5 * float(np.ptp(speeds)))
            self.agent_estimates = self.agent_filter.constrain_speed(
                v, sigma_mps=sigma, min_speed_mps=pairing.agent_speed_min_fraction * v)
        if pairing.telemetry_update and known is not None and np.any(fresh) and self.agent_estimates:
            self.agent_estimates = self._telemetry_update(known[fresh], pairing)
        keep = np.ones(det.shape[0], dtype=bool)
        if self.drop_agent_detections and len(det):
            sigma = tcfg.sigma_meas_m
            sub = np.flatnonzero(to_agents)
            if known is not None and len(known):
                keep[sub] = unexplained_mask(det[sub], known, sigma_meas_m=sigma, one_to_one=True)
            else:
                keep[sub] = unexplained_by_estimates(det[sub], self.agent_estimates, sigma_meas_m=sigma,
                                                     one_to_one=True)
            self.dropped += int(np.sum(~keep))
        self.target_estimates = self.target_filter.step(t, det[keep])
        if pairing.agent_rebirth:
            target_assoc = np.ones(det.shape[0])
            target_assoc[keep] = self.target_filter.association_probabilities
            # Not the agent filter's, and not the target filter's (a detection an agent's
            # telemetry explains was not even offered to the target filter).
            free = (agent_assoc < 0.5) & ((target_assoc < 0.5) | ~keep)
            if speeds is not None and speeds.shape[0] and self.target_estimates:
                # ... or taken by a target track at an agent's speed (see claim_speed_fraction).
                limit = pairing.claim_speed_fraction * float(np.min(speeds))
                fast = [e for e in self.target_estimates if np.hypot(*e.velocity) > limit]
                if fast:
                    near = ~unexplained_by_estimates(det, fast, sigma_meas_m=tcfg.sigma_meas_m, one_to_one=True)
                    free |= (agent_assoc < 0.5) & near
            self._free = det[free]
        return self.agent_estimates, self.target_estimates

    def _rebirth_terms(self, t: float, speeds: np.ndarray, pairing: PairingConfig):
        """Birth terms at the last scan's unexplained detections that an agent whose track
        ended can have reached, while agents lack a track; None for none."""
        missing = speeds.shape[0] - len(self.agent_estimates)
        if missing <= 0:
            self._gone = {}
            return None
        # The agents' tracks that ended most recently stand for the missing agents.
        recent = sorted(self._gone.items(), key=lambda kv: -kv[1][0])[:missing]
        self._gone = dict(recent)
        # Not in the first scans: the launch points' births find the agents there, and the
        # targets' tracks do not explain their detections yet.
        if not recent or self._free.shape[0] == 0 or self.agent_filter.scan_index < pairing.rebirth_after_scans:
            return None
        t_prev = self.agent_filter.time if self.agent_filter.time is not None else t
        vmax = float(np.max(speeds))
        near = np.zeros(self._free.shape[0], dtype=bool)
        for t_end, pos, vel in self._gone.values():
            dt = max(0.0, t_prev - t_end)
            centre = pos + vel * min(dt, 2.0)
            near |= np.hypot(*(self._free - centre).T) <= pairing.rebirth_reach_m + vmax * dt
        free = self._free[near]
        if free.shape[0] == 0:
            return None
        m = free.shape[0]
        r = np.full(m, min(pairing.rebirth_r_max, missing / m))
        sp = self.agent_filter.config.sigma_meas_m
        sv = vmax / math.sqrt(2.0)
        means = np.zeros((m, 4))
        means[:, 0], means[:, 2] = free[:, 0], free[:, 1]
        covs = np.broadcast_to(np.diag([sp**2, sv**2, sp**2, sv**2]), (m, 4, 4)).copy()
        return BirthTerms(means, covs, r)

    def _telemetry_update(self, tel: np.ndarray, pairing: PairingConfig):
        from scipy.optimize import linear_sum_assignment

        est = self.agent_estimates
        pos = np.stack([e.position for e in est])
        dist = np.hypot(*(pos[:, None, :] - tel[None, :, :]).transpose(2, 0, 1))
        gate = pairing.telemetry_gate_m
        rows, cols = linear_sum_assignment(np.where(dist <= gate, dist, gate * 10.0 + 1.0))
        fixes = {est[r].label: tel[c] for r, c in zip(rows, cols) if dist[r, c] <= gate}
        if not fixes:
            return est
        return self.agent_filter.condition(fixes, sigma_m=pairing.telemetry_sigma_m)
