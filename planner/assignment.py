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

Under ``objective="weighted-time"`` (``[planner] objective``) every rule above works on the
priority-weighted cost of :func:`objective_cost` instead of the cost itself; see that
function for the objective and why. With every priority equal it is the ``"time"``
objective exactly (the same assignment, bit for bit).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
from scipy.optimize import linear_sum_assignment

from .mission import EXTRA_TARGET_POLICIES, OBJECTIVES, SPARE_AGENT_POLICIES

__all__ = ["Assignment", "InfeasibleAssignmentError", "assign_targets", "objective_cost", "unserved_charge"]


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
        Sum of the chosen pairs' costs (path lengths, m, or times, s), unweighted.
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


def unserved_charge(cost) -> float:
    """What ``objective="weighted-time"`` charges per unit of priority for a target left
    without an agent: the second wave's bound, ``2 * max(finite cost) + 1``.

    An agent that has reached its target could go on to one left over; that takes it at most
    the longest time-to-reach of the matrix to get to its own and as long again to get to the
    other, so a target left unserved is reached no sooner than about twice the longest
    time-to-reach (the ``+ 1``, in the cost's unit, keeps the charge positive when every cost
    is 0).

    Parameters
    ----------
    cost : array_like of float, shape (N, M)
        Time-to-reach (s) or path length (m); ``inf`` where unreachable.

    Returns
    -------
    float
        In the unit of ``cost``; 1 when no pair is finite.
    """
    cost = np.asarray(cost, dtype=float)
    finite = cost[np.isfinite(cost)]
    return 2.0 * float(finite.max()) + 1.0 if finite.size else 1.0


def objective_cost(cost, *, objective: str = "time", priority=None, unserved_cost: float | None = None) -> np.ndarray:
    """The per-pair cost the assignment minimises under ``objective``.

    ``"time"`` (the paper's) is the cost itself: every target alike.

    ``"weighted-time"`` is ``w_j * (cost_ij - H)`` for a reachable pair (``inf`` stays
    ``inf``), with ``w_j`` the target's priority and ``H`` the charge of a target left
    without an agent (:func:`unserved_charge` by default). The assignment then minimises

        sum over served targets of w_j * T_j  +  sum over unserved targets of w_j * H

    (``T_j`` the time-to-reach of the agent sent; the two differ by the constant
    ``H * sum_j w_j``): the priority-weighted time until each target is reached, a target
    left over counted as reached by the second wave. Why this one:

    * When every target gets an agent the charge is a constant and what is left is
      ``sum_j w_j T_j``: important targets get the agents that reach them soonest, at the
      price of longer flights to the others.
    * When targets outnumber agents the charge decides which are served: serving ``j``
      instead of leaving it saves ``w_j (H - T_j) >= w_j H / 2`` (as ``T_j <= max cost
      < H / 2``), so an agent that could serve either of two targets serves the one of
      more than twice the priority whatever their times; closer priorities trade against
      time (with the default charge). Without the charge (``sum w T`` over the served only) leaving out the most
      important target, whose term is largest, would look best.
    * A spare agent (more agents than targets, ``spare_agents="closest"``) goes to the
      target of least ``w_j (cost_ij - H)``, most priority times time saved against the
      second wave: it is valued as the backup that serves the target if the first agent
      does not (a lost track, a kill, an intercept that missed), so it goes to a target of
      more than twice the priority of the closest whenever it can reach one, and to its
      closest among targets of one priority, which is the paper's rule.
    * ``extra_targets="drop-farthest"`` drops the targets of largest column minimum of
      this cost: the least priority times time saved, unreachable first.

    With every priority equal the weighted cost is an increasing affine map of the cost
    applied to assignments of the same size, so each rule chooses what it chooses under
    ``"time"``; the cost itself is then returned, so the assignment is also the same bit
    for bit (no rounding of ``cost - H``).

    Parameters
    ----------
    cost : array_like of float, shape (N, M)
        Time-to-reach (s; or path length, m) from agent i to target j, >= 0; ``inf`` when
        unreachable.
    objective : {"time", "weighted-time"}, keyword-only
    priority : array_like of float, shape (M,), keyword-only
        Target priorities (> 0, finite); ignored under ``"time"``; all 1 when None.
    unserved_cost : float, keyword-only
        ``H``, in the unit of ``cost``, larger than every finite cost; default
        :func:`unserved_charge` of ``cost``. Pass the full matrix's when assigning a part of
        it, so both see one objective.

    Returns
    -------
    ndarray of float, shape (N, M)
        ``cost`` itself (as an array) under ``"time"`` or with equal priorities, else the
        weighted cost (<= 0 where finite).

    Raises
    ------
    ValueError
        On an unknown objective, a priority of the wrong shape, not finite or not > 0, or
        an ``unserved_cost`` not above every finite cost.
    """
    cost = np.asarray(cost, dtype=float)
    if objective not in OBJECTIVES:
        raise ValueError(f"objective must be one of {OBJECTIVES}, got {objective!r}")
    if objective == "time" or priority is None:
        return cost
    w = np.asarray(priority, dtype=float)
    if w.shape != (cost.shape[-1],):
        raise ValueError(f"priority must have shape ({cost.shape[-1]},) (one per target), got {w.shape}")
    if not (np.isfinite(w).all() and (w > 0).all()):
        raise ValueError("priority must be finite and > 0")
    if w.size == 0 or (w == w[0]).all():
        return cost
    finite = np.isfinite(cost)
    h = unserved_charge(cost) if unserved_cost is None else float(unserved_cost)
    if not (math.isfinite(h) and (not finite.any() or h > cost[finite].max())):
        raise ValueError(f"unserved_cost must be finite and above every finite cost, got {h}")
    return np.where(finite, w[None, :] * (np.where(finite, cost, 0.0) - h), np.inf)


def assign_targets(cost, *, spare_agents: str = "closest", extra_targets: str = "optimal", objective: str = "time",
                   priority=None, unserved_cost: float | None = None) -> Assignment:
    """Assign targets to agents on path lengths (or times-to-reach).

    Parameters
    ----------
    cost : array_like of float, shape (N, M)
        Path length (m) or time-to-reach (s) from agent i to target j; ``inf`` when
        unreachable.
    spare_agents : {"closest", "loiter"}, keyword-only
    extra_targets : {"optimal", "drop-farthest"}, keyword-only
    objective : {"time", "weighted-time"}, keyword-only
        ``"weighted-time"``: every rule works on :func:`objective_cost` (priorities count).
    priority : array_like of float, shape (M,), keyword-only
        Target priorities (> 0); only under ``"weighted-time"``; all 1 when None.
    unserved_cost : float, keyword-only
        The charge of a target left unserved (:func:`objective_cost`), in the unit of cost.

    Returns
    -------
    Assignment

    Raises
    ------
    InfeasibleAssignmentError
        When no agent can reach any target (or there is no agent or no target).
    ValueError
        On NaN or negative costs, an unknown policy or objective, or bad priorities.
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
    work = objective_cost(cost, objective=objective, priority=priority, unserved_cost=unserved_cost)
    n_agents, n_targets = cost.shape
    if not np.isfinite(cost).any():
        raise InfeasibleAssignmentError(
            f"no agent can reach any target ({n_agents} agents, {n_targets} targets): "
            "every target is walled in by obstacles or every agent is")

    columns = np.arange(n_targets)
    if n_targets > n_agents and extra_targets == "drop-farthest":
        nearest = np.min(work, axis=0)
        # Farthest first: unreachable (inf) ones, then by distance; ties drop the larger index.
        order = sorted(range(n_targets), key=lambda j: (nearest[j], j), reverse=True)
        columns = np.array(sorted(order[n_targets - n_agents:]), dtype=np.int64)

    target_of_agent = np.full(n_agents, -1, dtype=np.int64)
    for a, t in _max_finite_min_cost(work[:, columns]):
        target_of_agent[a] = columns[t]

    if n_agents > n_targets and spare_agents == "closest":
        for a in np.flatnonzero(target_of_agent < 0):
            row = work[a]
            if np.isfinite(row).any():
                target_of_agent[a] = int(np.argmin(row))

    chosen = target_of_agent >= 0
    total = float(cost[np.flatnonzero(chosen), target_of_agent[chosen]].sum())
    assigned = set(int(t) for t in target_of_agent[chosen])
    unassigned = tuple(j for j in range(n_targets) if j not in assigned)
    return Assignment(target_of_agent, unassigned, total)
