"""``[planner] priority_order = "strict"``: which agents hold short of their target, and why.

A time-minimising assignment gives the important targets the agents that reach them
soonest, but cannot make the others later: with every target about as far from the
agents, the captures fall within seconds of each other in an order the obstacles set
(docs/planner.md "Target priorities"). Under ``"strict"`` an agent whose target is of lower
priority than another target that is served (some other agent is assigned to it), live and
not yet reached holds: it is sent to circle short of its own target
(:func:`planner.hold.hold_point`) and released, its mission then planned to the target,
once none is left: each reached (an agent assigned to it is on station, the brain's
capture), vanished, or left without an agent (lost, reassigned). A hold is bounded:
no agent is held more than ``priority_hold_max_s`` after its first hold, so a target that is
never reached (an agent that cannot catch it) does not hold the others for the mission.

:class:`PriorityHolds` keeps that state and words every change for the replan's record; it
knows nothing of paths (the brain plans the held missions).
"""

from __future__ import annotations

from dataclasses import dataclass

__all__ = ["Hold", "PriorityHolds"]


@dataclass(frozen=True)
class Hold:
    """An agent holding.

    Parameters
    ----------
    target : int
        Its target's id.
    waits_for : tuple of int
        The more important targets not yet reached that it waits for, by id.
    """

    target: int
    waits_for: tuple[int, ...]

    def __post_init__(self) -> None:
        if not self.waits_for:
            raise ValueError("a hold waits for at least one target")


def _ids(tids) -> str:
    tids = list(tids)
    return ("target " if len(tids) == 1 else "targets ") + ", ".join(str(j) for j in tids)


class PriorityHolds:
    """Which agents hold (``held``: agent -> :class:`Hold`), updated at each replan.

    Parameters
    ----------
    hold_m : float
        How far short of its target a held agent circles (m), for the reasons' words.
    max_s : float
        No agent is held later than this (s of feed time) after its first hold.
    """

    def __init__(self, *, hold_m: float, max_s: float) -> None:
        if not (hold_m > 0 and max_s > 0):
            raise ValueError("hold_m and max_s must be > 0")
        self.hold_m = float(hold_m)
        self.max_s = float(max_s)
        self.held: dict[int, Hold] = {}
        self.reached: set[int] = set()       # target ids ever reached: a reached target holds no one again
        self._first: dict[int, float] = {}   # agent -> feed time of its first hold

    def wanted(self, t: float, assignment: dict[int, int], *, captured, live_ids, priority_of) -> dict[int, Hold]:
        """The holds ``assignment`` (agent -> target id) calls for at feed time ``t``.

        Parameters
        ----------
        captured : container of int
            Agents on station over their target (the brain's captures).
        live_ids : container of int
            The targets the brain plans on now.
        priority_of : callable
            ``priority_of(target_id) -> float``.
        """
        reached = self.reached | {tid for a, tid in assignment.items() if a in captured}
        out = {}
        for agent, tid in assignment.items():
            if agent in captured or t - self._first.get(agent, t) >= self.max_s:
                continue
            mine = priority_of(tid)
            waits = sorted({j for a, j in assignment.items() if a != agent and j in live_ids
                            and j not in reached and priority_of(j) > mine})
            if waits:
                out[agent] = Hold(target=tid, waits_for=tuple(waits))
        return out

    def changing(self, t: float, assignment: dict[int, int], **state) -> bool:
        """Whether an agent would start or stop holding (a replan is due)."""
        return set(self.wanted(t, assignment, **state)) != set(self.held)

    def update(self, t: float, assignment: dict[int, int], *, captured, live_ids, priority_of) -> dict[int, str]:
        """Take the holds ``assignment`` calls for; return why each agent that starts or
        stops holding does, by agent (agents no longer assigned leave without a word)."""
        self.reached |= {tid for a, tid in assignment.items() if a in captured}
        wanted = self.wanted(t, assignment, captured=captured, live_ids=live_ids, priority_of=priority_of)
        why = {}
        for agent, hold in sorted(wanted.items()):
            if agent not in self.held:
                self._first.setdefault(agent, t)
                why[agent] = self._held_words(agent, hold, priority_of)
        for agent, old in sorted(self.held.items()):
            if agent not in wanted and agent in assignment:
                why[agent] = self._release_words(t, agent, old, assignment, captured=captured, live_ids=live_ids)
        self.held = wanted
        return why

    def _held_words(self, agent: int, hold: Hold, priority_of) -> str:
        tops = ", ".join(f"{j} (priority {priority_of(j):g})" for j in hold.waits_for)
        return (f"agent {agent} holds {self.hold_m:.0f} m short of target {hold.target} (priority "
                f"{priority_of(hold.target):g}) until {'target' if len(hold.waits_for) == 1 else 'targets'} "
                f"{tops} {'is' if len(hold.waits_for) == 1 else 'are'} reached (priority_order strict)")

    def _release_words(self, t, agent, old: Hold, assignment, *, captured, live_ids) -> str:
        tid = assignment[agent]
        if agent in captured:
            return f"agent {agent} reached target {tid} while holding: no longer held"
        if tid != old.target:
            return f"agent {agent} no longer holds: its new target {tid} waits for no other"
        head = f"agent {agent} released to target {tid}: "
        since = self._first.get(agent, t)
        if t - since >= self.max_s:
            return head + f"held {t - since:.0f} s, the bound (priority_hold_max_s {self.max_s:g} s)"
        served = {j for a, j in assignment.items() if a != agent}
        parts = []
        for label, tids in (("reached", [j for j in old.waits_for if j in self.reached]),
                            ("vanished", [j for j in old.waits_for if j not in self.reached and j not in live_ids]),
                            ("left without an agent", [j for j in old.waits_for if j not in self.reached
                                                       and j in live_ids and j not in served])):
            if tids:
                parts.append(f"{_ids(tids)} {label}")
        return head + ("; ".join(parts) or "no more important target left to wait for")
