"""Stable decisions: when a new assignment is worth the switch, and a new path worth an upload.

Pure functions, arrays in and arrays out, no I/O; :class:`gcs.brain.Brain` calls them at each
replan (docs/brain.md, "Decisions").

Assignment hysteresis, in seconds of flight. Each option (the assignment kept from the last
plan, or a fresh one) costs the flight time of its pairs (path length over the agent's
speed) plus, for every agent sent to another target than before, the time it spends turning
onto the new aim point (:func:`turn_time_s`, :func:`switch_cost_s`). The fresh assignment
replaces the kept one only when it covers more targets or agents, or saves more than a fixed
gain and a fraction of the switching agents' remaining flight (:func:`keep_or_switch`). The
kept assignment is first *repaired* (:func:`repair_kept`): its agents whose target vanished
or became unreachable get one of the targets nobody keeps, so it is compared whole and not
thrown away because one agent lost its target.

Uploads: an agent that keeps its target is sent a new mission only if the new path differs
from the one it flies (:func:`path_change`): the symmetric, sampled distance between the two
polylines over the next stretch of flight, and how far the aim point moved once it is within
that stretch (:meth:`PathChange.aim_moved`).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from planner.assignment import InfeasibleAssignmentError, assign_targets, objective_cost, unserved_charge
from planner.frames import wrap_pi

__all__ = ["PathChange", "SwitchDecision", "keep_or_switch", "path_change", "path_distance_m", "path_length_m",
           "remaining_path", "repair_kept", "switch_cost_s", "truncate_path", "turn_time_s"]


# -- assignment ---------------------------------------------------------------------------
def turn_time_s(xy, heading, aim, speed, turn_radius_m) -> np.ndarray:
    """Time a fixed-wing spends turning from its heading onto the bearing of each aim point.

    The arc flown at the turn radius, ``R |dpsi| / u``, with ``dpsi`` the heading error to the
    aim wrapped to ``(-pi, pi]`` (the short way round). It leaves out that a turn also
    displaces the aircraft (by a turn radius or two), so it is an estimate, not a bound: the
    order of what a change of target costs in the air and the grid path lengths leave out.

    Parameters
    ----------
    xy : array_like of shape (N, 2)
        Aircraft positions, ENU m.
    heading : array_like of shape (N,)
        Headings, rad clockwise from north.
    aim : array_like of shape (N, M, 2)
        Aim point of each agent-target pair, ENU m.
    speed : array_like of shape (N,)
        Forward speeds, m/s, > 0.
    turn_radius_m : array_like of shape (N,)
        Turn radii (m), e.g. :attr:`planner.mission.AgentSpec.turn_radius_m`.

    Returns
    -------
    ndarray of shape (N, M)
        Seconds; 0 for an aim point on the aircraft.
    """
    xy = np.asarray(xy, float).reshape(-1, 2)
    aim = np.asarray(aim, float).reshape(len(xy), -1, 2)
    d = aim - xy[:, None, :]
    bearing = np.arctan2(d[..., 0], d[..., 1])                 # compass: (sin psi, cos psi) is east, north
    dpsi = np.abs(wrap_pi(bearing - np.asarray(heading, float).reshape(-1, 1)))
    dpsi = np.where(np.hypot(d[..., 0], d[..., 1]) > 1e-9, dpsi, 0.0)
    radius = np.asarray(turn_radius_m, float).reshape(-1, 1)
    return radius * dpsi / np.asarray(speed, float).reshape(-1, 1)


def switch_cost_s(flight_s, turn_s, previous) -> np.ndarray:
    """Cost (s) of sending each agent to each target: flight time, plus the turn onto the aim
    point when the target is not the agent's previous one.

    A target an agent keeps carries no turn: the agent was sent there and flies its path
    there. So a switch is charged the turns of the agents whose target changes, and a switch
    back to a target an agent has just left pays its turn again. (Charging every pair its
    turn from the present heading makes the kept assignment pay for the turns it is still
    flying; on the fast-target scenario that switched twice as often.)

    Parameters
    ----------
    flight_s : array_like of shape (N, M)
        Path length over speed (s); ``inf`` where unreachable.
    turn_s : array_like of shape (N, M)
        :func:`turn_time_s`.
    previous : array_like of int, shape (N,)
        Column of each agent's previous target, -1 for none.

    Returns
    -------
    ndarray of shape (N, M)
    """
    flight_s = np.asarray(flight_s, float)
    previous = np.asarray(previous, np.int64).reshape(-1, 1)
    changed = np.arange(flight_s.shape[1])[None, :] != previous
    return flight_s + np.where(changed, np.asarray(turn_s, float), 0.0)


def repair_kept(kept, cost_s, *, spare_agents: str, extra_targets: str, objective: str = "time", priority=None,
                unserved_cost: float | None = None) -> np.ndarray:
    """The kept assignment made whole: agents without a kept target get the targets nobody keeps.

    Parameters
    ----------
    kept : array_like of int, shape (N,)
        Each agent's kept target column, -1 where its previous target is gone, unreachable
        or it had none.
    cost_s : array_like of shape (N, M)
        :func:`switch_cost_s`.
    spare_agents, extra_targets : str, keyword-only
        The scenario's count policies (:func:`planner.assignment.assign_targets`); spare
        agents go to their closest target only when there are more agents than targets.
    objective : {"time", "weighted-time"}, keyword-only
        The scenario's objective (:func:`planner.assignment.objective_cost`).
    priority : array_like of float, shape (M,), keyword-only
        Target priorities, under ``"weighted-time"``.
    unserved_cost : float, keyword-only
        The charge of a target left unserved (s), the full matrix's
        (:func:`planner.assignment.unserved_charge` of ``cost_s``) by default.

    Returns
    -------
    ndarray of int, shape (N,)
        ``kept`` with the open agents assigned on the open targets (optimally among
        themselves), -1 where none is reachable.
    """
    out = np.asarray(kept, np.int64).copy()
    cost_s = np.asarray(cost_s, float)
    n, m = cost_s.shape
    weighted = objective != "time" and priority is not None
    if weighted and unserved_cost is None:
        unserved_cost = unserved_charge(cost_s)
    open_agents = np.flatnonzero(out < 0)
    open_targets = np.setdiff1d(np.arange(m), out[out >= 0])
    if len(open_agents) and len(open_targets):
        sub = cost_s[np.ix_(open_agents, open_targets)]
        kw = dict(objective=objective, priority=np.asarray(priority, float)[open_targets],
                  unserved_cost=unserved_cost) if weighted else {}
        try:
            fill = assign_targets(sub, spare_agents="loiter", extra_targets=extra_targets, **kw).target_of_agent
        except InfeasibleAssignmentError:
            fill = np.full(len(open_agents), -1)
        out[open_agents[fill >= 0]] = open_targets[fill[fill >= 0]]
    if spare_agents == "closest" and n > m:
        work = objective_cost(cost_s, objective=objective, priority=priority, unserved_cost=unserved_cost)
        for a in np.flatnonzero(out < 0):
            if np.isfinite(cost_s[a]).any():
                out[a] = int(np.argmin(work[a]))
    return out


@dataclass(frozen=True, eq=False)
class SwitchDecision:
    """Outcome of :func:`keep_or_switch`.

    Parameters
    ----------
    choice : ndarray of int, shape (N,)
        Target column per agent, -1 for none.
    switched : bool
        True when ``choice`` is the fresh assignment and differs from the kept one.
    gain_s : float
        Cost of the kept assignment minus that of the fresh one (s); ``inf`` when the fresh
        one covers more, ``nan`` when there was nothing to keep.
    """

    choice: np.ndarray
    switched: bool
    gain_s: float


def keep_or_switch(candidate, kept, cost_s, flight_s, *, gain_s: float, margin: float = 0.0) -> SwitchDecision:
    """Keep the (repaired) previous assignment unless the fresh one is worth the switch.

    The fresh assignment wins outright when it assigns more distinct targets, or as many and
    more agents; it loses when it covers less. At equal coverage it wins only when it saves more than ``gain_s`` seconds in total,
    turns included, and more than ``margin`` times the flight time the switching agents
    have left on their kept targets.

    Parameters
    ----------
    candidate, kept : array_like of int, shape (N,)
        Target column per agent, -1 for none (``kept`` as :func:`repair_kept` returns it).
    cost_s : array_like of shape (N, M)
        :func:`switch_cost_s`: what each pair costs, turn included (under ``[planner]
        objective = "weighted-time"`` its :func:`planner.assignment.objective_cost`:
        priority-weighted seconds, a target left unserved charged).
    flight_s : array_like of shape (N, M)
        Flight time alone (s), the base of the relative test.
    gain_s : float, keyword-only
        Seconds of flight a switch must save, >= 0.
    margin : float, keyword-only
        Fraction of the switching agents' remaining flight time it must also save, in [0, 1).

    Returns
    -------
    SwitchDecision
    """
    candidate = np.asarray(candidate, np.int64)
    kept = np.asarray(kept, np.int64)
    if not (kept >= 0).any():
        return SwitchDecision(candidate, bool((candidate >= 0).any()), float("nan"))
    # Coverage first, as the assignment itself ranks it: distinct targets, then agents.
    cover_c = (len(set(candidate[candidate >= 0].tolist())), int((candidate >= 0).sum()))
    cover_k = (len(set(kept[kept >= 0].tolist())), int((kept >= 0).sum()))
    if cover_c > cover_k:
        return SwitchDecision(candidate, True, float("inf"))
    if cover_c < cover_k or np.array_equal(candidate, kept):
        return SwitchDecision(kept, False, 0.0)
    cost_s = np.asarray(cost_s, float)
    rows = np.arange(len(kept))

    def total(choice: np.ndarray) -> float:
        return float(cost_s[rows[choice >= 0], choice[choice >= 0]].sum())

    gain = total(kept) - total(candidate)
    moving = (candidate != kept) & (kept >= 0)
    base = float(np.asarray(flight_s, float)[rows[moving], kept[moving]].sum())
    if gain > gain_s and gain > margin * base:
        return SwitchDecision(candidate, True, gain)
    return SwitchDecision(kept, False, gain)


# -- paths --------------------------------------------------------------------------------
def _segment_distances(points: np.ndarray, poly: np.ndarray) -> np.ndarray:
    """Distance (m) from each point (S, 2) to the polyline (K, 2)."""
    if len(poly) == 1:
        return np.hypot(*(points - poly[0]).T)
    a, b = poly[:-1], poly[1:]
    ab = b - a
    den = np.maximum(np.einsum("ij,ij->i", ab, ab), 1e-12)
    u = np.clip(np.einsum("sij,ij->si", points[:, None, :] - a[None], ab) / den, 0.0, 1.0)
    near = a[None] + u[..., None] * ab[None]
    return np.min(np.hypot(*(points[:, None, :] - near).transpose(2, 0, 1)), axis=1)


def remaining_path(waypoints, xy) -> np.ndarray:
    """A mission's polyline from the aircraft forward.

    Parameters
    ----------
    waypoints : array_like of shape (W, 2)
        The mission flown, ENU m (item 0, where it was planned from, included).
    xy : array_like of shape (2,)
        The aircraft now.

    Returns
    -------
    ndarray of shape (K, 2)
        The aircraft, then the waypoints from the end of the leg closest to it on: an
        autopilot flies from where it is to its active waypoint (the pursuit guidance of
        the paper and of the simulator, straight at it), not back onto the leg.
    """
    wps = np.asarray(waypoints, float).reshape(-1, 2)
    xy = np.asarray(xy, float).reshape(2)
    if len(wps) < 2:
        return np.vstack([xy, wps])
    a, ab = wps[:-1], wps[1:] - wps[:-1]
    u = np.clip(np.einsum("ij,ij->i", xy - a, ab) / np.maximum(np.einsum("ij,ij->i", ab, ab), 1e-12), 0.0, 1.0)
    near = a + u[:, None] * ab
    d = np.hypot(*(near - xy).T)
    k = int(np.flatnonzero(d <= d.min() + 1e-6)[-1])       # ties: the one furthest along
    return np.vstack([xy, wps[k + 1:]])


def truncate_path(polyline, length_m: float) -> np.ndarray:
    """The first ``length_m`` metres of a polyline (all of it when shorter), shape (K', 2)."""
    poly = np.asarray(polyline, float).reshape(-1, 2)
    seg = np.hypot(*np.diff(poly, axis=0).T)
    cum = np.concatenate([[0.0], np.cumsum(seg)])
    if cum[-1] <= length_m:
        return poly
    k = int(np.searchsorted(cum, length_m, side="right"))   # the cut lies on segment k - 1
    f = (length_m - cum[k - 1]) / max(seg[k - 1], 1e-12)
    return np.vstack([poly[:k], poly[k - 1] + f * (poly[k] - poly[k - 1])])


def _sample(poly: np.ndarray, step_m: float) -> np.ndarray:
    """Points every ``step_m`` metres or closer along a polyline, both ends included."""
    out = [poly[:1]]
    for p, q in zip(poly[:-1], poly[1:]):
        n = max(1, int(np.ceil(np.hypot(*(q - p)) / step_m)))
        out.append(p + np.linspace(0.0, 1.0, n + 1)[1:, None] * (q - p))
    return np.vstack(out)


def path_distance_m(a, b, *, step_m: float = 10.0) -> float:
    """Symmetric distance between two polylines: the largest distance from a point of either
    to the other (a Hausdorff distance, on points sampled every ``step_m`` metres).

    Parameters
    ----------
    a, b : array_like of shape (K, 2)
        ENU m.
    step_m : float, keyword-only
        Sampling step (m); the result is exact to within half of it.

    Returns
    -------
    float
        Metres.
    """
    a = np.asarray(a, float).reshape(-1, 2)
    b = np.asarray(b, float).reshape(-1, 2)
    return float(max(_segment_distances(_sample(a, step_m), b).max(), _segment_distances(_sample(b, step_m), a).max()))


@dataclass(frozen=True)
class PathChange:
    """How much a new mission differs from the one flown (:func:`path_change`).

    Parameters
    ----------
    distance_m : float
        :func:`path_distance_m` between the two paths from the aircraft forward, each cut
        to the window.
    aim_shift_m : float
        How far the aim point (the last waypoint) moved.
    aim_distance_m : float
        Straight distance from the aircraft to the nearer of the two aim points.
    window_m : float
        Length of path compared (m).
    window_ends : ndarray of shape (2, 2)
        Where the new path and the flown one leave the window (their ends when shorter), ENU m.
    window_lengths_m : ndarray of shape (2,)
        Their lengths within the window (m), new then flown.
    """

    distance_m: float
    aim_shift_m: float
    aim_distance_m: float
    window_m: float
    window_ends: np.ndarray
    window_lengths_m: np.ndarray

    def aim_moved(self, aim_move_m: float) -> bool:
        """The aim point is within the window and moved at least ``aim_move_m`` scaled by its
        distance over the window's length.

        At the window's edge that is ``aim_move_m``, the same change of bearing the path
        comparison sees beyond the window (``atan(aim_move_m / window_m)``); nearer, less:
        an aim that is not corrected is missed by the whole shift, and the nearer it is the
        fewer replans are left to correct it.
        """
        if self.aim_distance_m > self.window_m:
            return False
        return self.aim_shift_m >= aim_move_m * self.aim_distance_m / self.window_m


def path_change(new, flown, xy, *, window_m: float, step_m: float = 10.0) -> PathChange:
    """Compare a new mission with the one the aircraft flies, from the aircraft forward.

    Only the next ``window_m`` metres of each path are compared: that is what the aircraft
    flies before a later replan can correct it, and an aim point shifted sideways far away
    shows there as a change of direction (a shift ``s`` at distance ``D`` moves the end of
    the window by about ``s * window_m / D``). Flying a while towards a stale far aim costs
    little: the detour is second order in the angle. The aim point is compared on its own
    once it is within the window (:meth:`PathChange.aim_moved`).

    Parameters
    ----------
    new : array_like of shape (W, 2)
        The new mission's waypoints, starting at the aircraft, ENU m.
    flown : array_like of shape (W', 2)
        The mission the aircraft flies (as sent).
    xy : array_like of shape (2,)
        The aircraft now.
    window_m : float, keyword-only
        Length of path compared (m), > 0.
    step_m : float, keyword-only
        Sampling step of :func:`path_distance_m`.

    Returns
    -------
    PathChange
    """
    new = np.asarray(new, float).reshape(-1, 2)
    flown = np.asarray(flown, float).reshape(-1, 2)
    xy = np.asarray(xy, float).reshape(2)
    ahead = np.vstack([xy, new]) if np.hypot(*(new[0] - xy)) > 1e-6 else new
    cut = (truncate_path(ahead, window_m), truncate_path(remaining_path(flown, xy), window_m))
    near = float(min(np.hypot(*(new[-1] - xy)), np.hypot(*(flown[-1] - xy))))
    return PathChange(path_distance_m(*cut, step_m=step_m), float(np.hypot(*(new[-1] - flown[-1]))), near,
                      float(window_m), np.array([c[-1] for c in cut]), np.array([path_length_m(c) for c in cut]))


def path_length_m(polyline) -> float:
    """Length (m) of a polyline of shape (K, 2)."""
    return float(np.hypot(*np.diff(np.asarray(polyline, float).reshape(-1, 2), axis=0).T).sum())
