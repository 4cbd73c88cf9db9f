"""Target assignment on path lengths: the Hungarian method with the paper's count rules.

:func:`assign_targets` takes the agent x target matrix of shortest path lengths (``inf``
where a target cannot be reached) and returns one target per agent (or none):

* Every solution first maximises the number of reachable agent-target pairs, then
  minimises their total path length (an infinite pair is never chosen while a finite
  alternative exists). This is ``scipy.optimize.linear_sum_assignment`` on the matrix with
  each ``inf`` replaced by a penalty larger than any finite total.
* More agents than targets: each target gets one agent (the optimal rectangular
  assignment); then each spare agent goes to its closest reachable target
  (``spare_agents="closest"``, the paper's rule) or gets none (``"loiter"``).
* More targets than agents: ``extra_targets="optimal"`` solves the rectangular
  assignment; ``"drop-farthest"`` first leaves out the targets farthest from every agent
  (largest shortest path over agents, unreachable first; ties by larger index), as the
  paper does, then assigns the rest.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from scipy.optimize import linear_sum_assignment

from .mission import EXTRA_TARGET_POLICIES, SPARE_AGENT_POLICIES

__all__ = ["Assignment", "InfeasibleAssignmentError", "assign_targets"]


class InfeasibleAssignmentError(ValueError):
    """No agent can reach any target."""


@dataclass(frozen=True, eq=False)
class Assignment:
    """Result of :func:`assign_targets`.

    Parameters
    ----------
    target_of_agent : ndarray of int64, shape (N,)
        Target index per agent, -1 for none (loiter).
    unassigned_targets : tuple of int
        Targets no agent goes to, in increasing order.
    total_cost : float
        Sum of the chosen pairs' path lengths (m).
    """

    target_of_agent: np.ndarray
    unassigned_targets: tuple[int, ...]
    total_cost: float

    def pairs(self) -> list[tuple[int, int]]:
        """``(agent, target)`` for every agent with a target."""
        return [(int(a), int(t)) for a, t in enumerate(self.target_of_agent) if t >= 0]


def _max_finite_min_cost(cost: np.ndarray) -> list[tuple[int, int]]:
    """Pairs of a rectangular assignment: most finite pairs first, then least total."""
    if cost.size == 0:
        return []
    finite = np.isfinite(cost)
    if not finite.any():
        return []
    # A penalty above any finite total makes one more finite pair always worth more than
    # any saving in length among the others.
    penalty = float(np.sum(np.abs(cost[finite]))) * 2.0 + 1.0
    work = np.where(finite, cost, penalty)
    rows, cols = linear_sum_assignment(work)
    return [(int(r), int(c)) for r, c in zip(rows, cols) if finite[r, c]]


def assign_targets(cost, *, spare_agents: str = "closest", extra_targets: str = "optimal") -> Assignment:
    """Assign targets to agents on path lengths.

    Parameters
    ----------
    cost : array_like of float, shape (N, M)
        Path length (m) from agent i to target j; ``inf`` when unreachable.
    spare_agents : {"closest", "loiter"}, keyword-only
    extra_targets : {"optimal", "drop-farthest"}, keyword-only

    Returns
    -------
    Assignment

    Raises
    ------
    InfeasibleAssignmentError
        When no agent can reach any target (or there is no agent or no target).
    ValueError
        On NaN or negative costs, or an unknown policy.
    """
    cost = np.asarray(cost, dtype=float)
    if cost.ndim != 2:
        raise ValueError(f"cost must be 2-D (agents, targets), got shape {cost.shape}")
    if np.isnan(cost).any() or (cost < 0).any():
        raise ValueError("cost must be non-negative, with inf for unreachable pairs")
    if spare_agents not in SPARE_AGENT_POLICIES:
        raise ValueError(f"spare_agents must be one of {SPARE_AGENT_POLICIES}, got {spare_agents!r}")
    if extra_targets not in EXTRA_TARGET_POLICIES:
        raise ValueError(f"extra_targets must be one of {EXTRA_TARGET_POLICIES}, got {extra_targets!r}")
    n_agents, n_targets = cost.shape
    if not np.isfinite(cost).any():
        raise InfeasibleAssignmentError(
            f"no agent can reach any target ({n_agents} agents, {n_targets} targets): "
            "every target is walled in by obstacles or every agent is")

    columns = np.arange(n_targets)
    if n_targets > n_agents and extra_targets == "drop-farthest":
        nearest = np.min(cost, axis=0)
        # Farthest first: unreachable (inf) ones, then by distance; ties drop the larger index.
        order = sorted(range(n_targets), key=lambda j: (nearest[j], j), reverse=True)
        columns = np.array(sorted(order[n_targets - n_agents:]), dtype=np.int64)

    target_of_agent = np.full(n_agents, -1, dtype=np.int64)
    for a, t in _max_finite_min_cost(cost[:, columns]):
        target_of_agent[a] = columns[t]

    if n_agents > n_targets and spare_agents == "closest":
        for a in np.flatnonzero(target_of_agent < 0):
            row = cost[a]
            if np.isfinite(row).any():
                target_of_agent[a] = int(np.argmin(row))

    chosen = target_of_agent >= 0
    total = float(cost[np.flatnonzero(chosen), target_of_agent[chosen]].sum())
    assigned = set(int(t) for t in target_of_agent[chosen])
    unassigned = tuple(j for j in range(n_targets) if j not in assigned)
    return Assignment(target_of_agent, unassigned, total)
