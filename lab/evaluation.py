"""Mission metrics from truth: what the offline runner measures, per run and over seeds.

:class:`MissionJudge` watches a run from the simulator's truth: which true target each
agent's assigned target id stands for, when the agent comes within the acceptance radius
of it (a capture), and when the mission is complete; :class:`UnknownTargetJudge` whether
each target the ground station was not told of was found and reached. :class:`TrackingScore`
(:mod:`tracker.metrics`, where the live report uses it too) accumulates OSPA per scan and
OSPA(2) over a sliding window for one tracker. :func:`summarise` turns per-run metrics into
mean, median and 90 % interval over seeds.
"""

from __future__ import annotations

import math

import numpy as np

from tracker.metrics import TrackingScore

__all__ = ["MissionJudge", "TrackingScore", "UnknownTargetJudge", "summarise"]


class MissionJudge:
    """Captures and completion from truth.

    A capture is agent ``i`` within the acceptance radius of the true target it is
    assigned to at that moment. The mission is complete at the first instant when distinct
    alive agents have captured distinct targets, as many as there are agents alive or
    targets live (whichever is fewer): a maximum matching between agents and the targets
    each has captured. Captures are kept once made, as the brain keeps an agent on the
    target it reached: a target faster than its agent may escape afterwards, the capture
    stands.

    Completion counts the scenario's listed targets only (``listed``): a target the ground
    station was not told of (``[[targets]] known = false``) is captured like any other
    (``capture_t``) but neither adds to nor stands in for the listed ones, so completion
    means the same with and without unknown targets in the world
    (:class:`UnknownTargetJudge` scores those).

    Parameters
    ----------
    n_agents, n_targets : int
    radius_m : float
        Acceptance radius (m).
    listed : array_like of bool, shape (n_targets,), optional
        Which true targets completion counts (all by default).
    """

    def __init__(self, n_agents: int, n_targets: int, *, radius_m: float, listed=None) -> None:
        self.radius_m = radius_m
        self.n_targets = n_targets
        self.listed = np.ones(n_targets, dtype=bool) if listed is None else np.asarray(listed, dtype=bool)
        if self.listed.shape != (n_targets,):
            raise ValueError(f"listed must have shape ({n_targets},), got {self.listed.shape}")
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
        target_alive = np.asarray(target_alive, dtype=bool) & self.listed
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


class UnknownTargetJudge:
    """Found and reached, for each true target the ground station was not told of.

    An unknown target (``[[targets]] known = false``) is **found** when a target the brain
    confirmed and the scenario did not list (a found target, ids from ``n_listed`` on) stood
    for it when confirmed: it was the true target within the gate of that track's estimate
    (:meth:`MissionJudge.true_target_of`, as the run's ``found_targets`` names it). It is
    **reached** when an agent assigned to a found target whose estimate stands for it at
    that moment comes within the acceptance radius of it: the planner chose to send an agent
    to what the sensor found, and the agent got there.

    Parameters
    ----------
    unknown : sequence of int
        The unknown targets' true ids (the simulator's).
    n_listed : int
        The brain's target ids below this are the scenario's listed targets.
    radius_m : float
        Acceptance radius (m).
    """

    def __init__(self, unknown, *, n_listed: int, radius_m: float) -> None:
        self.unknown = tuple(int(j) for j in unknown)
        self.n_listed = int(n_listed)
        self.radius_m = float(radius_m)
        self.t_found = {j: math.nan for j in self.unknown}
        self.found_id: dict[int, int] = {}
        self.t_reached = {j: math.nan for j in self.unknown}
        self.reached_by: dict[int, tuple[int, int]] = {}      # true id -> (agent, brain target id)

    def on_found(self, target_id: int, t: float, true_target: int) -> None:
        """A found target confirmed at ``t``, standing for ``true_target`` (-1: none)."""
        if true_target in self.t_found and math.isnan(self.t_found[true_target]):
            self.t_found[true_target] = float(t)
            self.found_id[true_target] = int(target_id)

    def update(self, t: float, target_ids, assigned_true, agent_xy, agent_alive, target_xy, target_alive) -> None:
        """One look at the truth: ``target_ids[i]`` is agent i's brain target id (-1: none),
        ``assigned_true[i]`` the true target it stands for (-1: none)."""
        for i, (tid, j) in enumerate(zip(target_ids, assigned_true)):
            j = int(j)
            if (tid < self.n_listed or j not in self.t_reached or not math.isnan(self.t_reached[j])
                    or not agent_alive[i] or not target_alive[j]):
                continue
            if np.hypot(*(np.asarray(agent_xy[i]) - np.asarray(target_xy[j]))) <= self.radius_m:
                self.t_reached[j] = float(t)
                self.reached_by[j] = (i, int(tid))

    def settled(self, t: float, t_death) -> bool:
        """Whether nothing is left to see: every unknown target reached or gone (``t_death``
        per true target)."""
        return all(not math.isnan(self.t_reached[j]) or t >= t_death[j] for j in self.unknown)

    def metrics(self, t_birth) -> list[dict]:
        """Per unknown target: ``true_target``, ``t_birth_s``, ``found``, ``t_found_s``,
        ``found_id``, ``reached``, ``t_reached_s``, ``agent`` and ``found_reached``."""
        def r(v):
            return None if math.isnan(v) else round(v, 3)

        rows = []
        for j in self.unknown:
            found, reached = not math.isnan(self.t_found[j]), not math.isnan(self.t_reached[j])
            rows.append({"true_target": j, "t_birth_s": round(float(t_birth[j]), 3), "found": found,
                         "t_found_s": r(self.t_found[j]), "found_id": self.found_id.get(j),
                         "reached": reached, "t_reached_s": r(self.t_reached[j]),
                         "agent": self.reached_by[j][0] if reached else None, "found_reached": found and reached})
        return rows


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
