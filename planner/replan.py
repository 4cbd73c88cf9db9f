"""When to replan: the paper's trigger, made explicit.

The GCS remembers what the last plan was made from (:class:`PlanBasis`: the targets'
positions and the agents it counted on). At every replan period it compares the new
estimates with that basis; :func:`replan_decision` says whether to replan and lists
every reason, so the log can say *why* missions were re-uploaded:

* a target moved at least ``move_threshold_m`` since the plan (the paper: 50 m);
* a target appeared (a new id) or vanished (an id of the plan is gone);
* an agent of the plan was lost, or a new agent joined.

Ids are whatever the caller uses consistently: scenario indices, tracker labels, sysids.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

__all__ = ["PlanBasis", "ReplanDecision", "replan_decision"]


@dataclass(frozen=True, eq=False)
class PlanBasis:
    """What a plan was computed from.

    Parameters
    ----------
    target_ids : tuple
        One hashable id per target.
    target_xy : ndarray of shape (M, 2)
        Their ENU positions (m) when the plan was made.
    agent_ids : tuple
        Agents the plan assigned (or considered).
    """

    target_ids: tuple
    target_xy: np.ndarray
    agent_ids: tuple

    def __post_init__(self) -> None:
        xy = np.asarray(self.target_xy, dtype=float).reshape(-1, 2)
        if len(xy) != len(self.target_ids):
            raise ValueError("target_xy needs one row per target id")
        if len(set(self.target_ids)) != len(self.target_ids) or len(set(self.agent_ids)) != len(self.agent_ids):
            raise ValueError("ids must be unique")
        object.__setattr__(self, "target_xy", xy)


@dataclass(frozen=True)
class ReplanDecision:
    """Outcome of :func:`replan_decision`.

    Parameters
    ----------
    replan : bool
    reasons : tuple of str
        Human-readable, one per cause, e.g. ``"target 3 moved 62 m"``.
    moved : tuple
        Ids of targets that moved at least the threshold.
    appeared, vanished, agents_lost, agents_joined : tuple
        Ids per cause.
    """

    replan: bool
    reasons: tuple[str, ...] = ()
    moved: tuple = ()
    appeared: tuple = ()
    vanished: tuple = ()
    agents_lost: tuple = ()
    agents_joined: tuple = ()


def replan_decision(basis: PlanBasis, *, target_ids, target_xy, agent_ids, move_threshold_m: float) -> ReplanDecision:
    """Compare new estimates with the plan's basis.

    Parameters
    ----------
    basis : PlanBasis
    target_ids : sequence
        Ids of the targets now estimated.
    target_xy : array_like of shape (M', 2)
        Their ENU positions (m).
    agent_ids : sequence
        Agents now alive (tracked or heard).
    move_threshold_m : float, keyword-only
        Replan when a target moved at least this far.

    Returns
    -------
    ReplanDecision
    """
    if not move_threshold_m > 0:
        raise ValueError("move_threshold_m must be > 0")
    target_ids = tuple(target_ids)
    xy = np.asarray(target_xy, dtype=float).reshape(-1, 2)
    if len(xy) != len(target_ids):
        raise ValueError("target_xy needs one row per target id")
    old = dict(zip(basis.target_ids, basis.target_xy))
    new = dict(zip(target_ids, xy))
    reasons: list[str] = []
    moved = []
    for tid in basis.target_ids:
        if tid in new:
            d = float(np.hypot(*(new[tid] - old[tid])))
            if d >= move_threshold_m:
                moved.append(tid)
                reasons.append(f"target {tid} moved {d:.0f} m")
    appeared = tuple(t for t in target_ids if t not in old)
    vanished = tuple(t for t in basis.target_ids if t not in new)
    reasons += [f"target {t} appeared" for t in appeared]
    reasons += [f"target {t} vanished" for t in vanished]
    alive = set(agent_ids)
    lost = tuple(a for a in basis.agent_ids if a not in alive)
    known = set(basis.agent_ids)
    joined = tuple(a for a in agent_ids if a not in known)
    reasons += [f"agent {a} lost" for a in lost]
    reasons += [f"agent {a} joined" for a in joined]
    return ReplanDecision(
        replan=bool(reasons), reasons=tuple(reasons), moved=tuple(moved), appeared=appeared,
        vanished=vanished, agents_lost=lost, agents_joined=joined,
    )
