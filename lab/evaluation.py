"""Mission metrics from truth: what the offline runner measures, per run and over seeds.

:class:`MissionJudge` watches a run from the simulator's truth: which true target each
agent's assigned target id stands for, when the agent comes within the acceptance radius
of it (a capture), and when the mission is complete. :class:`TrackingScore`
(:mod:`tracker.metrics`, where the live report uses it too) accumulates OSPA per scan and
OSPA(2) over a sliding window for one tracker. :func:`summarise` turns per-run metrics into
mean, median and 90 % interval over seeds.
"""

from __future__ import annotations

import math

import numpy as np

from tracker.metrics import TrackingScore

__all__ = ["MissionJudge", "TrackingScore", "summarise"]


class MissionJudge:
    """Captures and completion from truth.

    A capture is agent ``i`` within the acceptance radius of the true target it is
    assigned to at that moment. The mission is complete at the first instant when distinct
    alive agents have captured distinct targets, as many as there are agents alive or
    targets live (whichever is fewer): a maximum matching between agents and the targets
    each has captured. Captures are kept once made, as the brain keeps an agent on the
    target it reached: a target faster than its agent may escape afterwards, the capture
    stands.

    Parameters
    ----------
    n_agents, n_targets : int
    radius_m : float
        Acceptance radius (m).
    """

    def __init__(self, n_agents: int, n_targets: int, *, radius_m: float) -> None:
        self.radius_m = radius_m
        self.n_targets = n_targets
        self.capture_t = np.full(n_targets, np.nan)            # first capture of each true target
        self.captures: list[set[int]] = [set() for _ in range(n_agents)]
        self.t_complete = math.nan

    def true_target_of(self, target_id: int, est_xy, truth_xy, truth_alive, *, gate_m: float = 150.0) -> int:
        """The true target a brain target id stands for now: the live true target nearest
        the brain's estimate of it, within ``gate_m`` (else -1: the brain chases nothing real).

        Not the id itself: when targets cross, a track (and so an id) can move from one
        true target to another, and the agent chases what the track follows.
        """
        if est_xy is None or not np.any(truth_alive):
            return -1
        d = np.hypot(*(np.asarray(truth_xy) - np.asarray(est_xy)).T)
        d[~np.asarray(truth_alive)] = np.inf
        j = int(np.argmin(d))
        return j if d[j] <= gate_m else -1

    def update(self, t: float, assigned_true: np.ndarray, agent_xy, agent_alive, target_xy, target_alive) -> None:
        """One look at the truth; ``assigned_true[i]`` is agent i's true target or -1."""
        for i, j in enumerate(np.asarray(assigned_true)):
            if j < 0 or not agent_alive[i] or not target_alive[j]:
                continue
            if np.hypot(*(agent_xy[i] - target_xy[j])) <= self.radius_m:
                self.captures[i].add(int(j))
                if np.isnan(self.capture_t[j]):
                    self.capture_t[j] = t
        if math.isnan(self.t_complete) and self._complete(agent_alive, target_alive):
            self.t_complete = t

    def _complete(self, agent_alive, target_alive) -> bool:
        alive = [i for i in np.flatnonzero(agent_alive)]
        need = min(len(alive), int(np.sum(target_alive)))
        if need == 0:
            return False
        edges = {i: [j for j in self.captures[i] if target_alive[j]] for i in alive}
        if sum(1 for i in alive if edges[i]) < need:
            return False
        return _max_matching(edges) >= need

    @property
    def complete(self) -> bool:
        return not math.isnan(self.t_complete)


def _max_matching(edges: dict[int, list[int]]) -> int:
    """Size of a maximum bipartite matching (augmenting paths; a handful of agents)."""
    owner: dict[int, int] = {}

    def augment(i: int, seen: set[int]) -> bool:
        for j in edges[i]:
            if j in seen:
                continue
            seen.add(j)
            if j not in owner or augment(owner[j], seen):
                owner[j] = i
                return True
        return False

    return sum(1 for i in edges if augment(i, set()))


def summarise(values) -> dict:
    """Mean, median and 90 % interval (5th-95th percentile) of finite values."""
    arr = np.array([v for v in values if v is not None and np.isfinite(v)], dtype=float)
    if len(arr) == 0:
        return {"n": 0, "mean": None, "median": None, "p05": None, "p95": None}
    return {"n": int(len(arr)), "mean": float(arr.mean()), "median": float(np.median(arr)),
            "p05": float(np.percentile(arr, 5)), "p95": float(np.percentile(arr, 95))}
