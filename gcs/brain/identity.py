"""Who is who: stable target ids over tracker labels, and agent tracks matched to vehicles.

A GLMB label is fixed for a track's life, but a track can die (missed detections, an
agent flying over its target) and be born again with a new label. The planner must not
see that as one target vanishing and another appearing, or every glitch would reassign
the swarm. :class:`TargetRegistry` keeps one stable integer id per target: a new track
takes over the id of a known target whose track is gone when it is born within a gate of
where that target should be now, and the mission's targets are the first ids (their
scenario indices), so a plan can always be traced back to the scenario.

:class:`AgentRegistry` does the same for agents, which have a fixed identity (the
vehicle): each agent track is matched to the vehicle whose telemetry, or last estimate,
it is closest to.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
from scipy.optimize import linear_sum_assignment

__all__ = ["AgentRegistry", "TargetRegistry"]

#: A listed target's stated start spread (``[[targets]] sigma_pos_m``, ``sigma_vel``) times
#: this is its gate until a track is bound to it: the 99.9 % circle of a 2-D Gaussian,
#: ``sqrt(chi2_2(0.999))``. With the fixed 300 m gate, one paper-random target in seven
#: (150 m per axis) started outside it and its track became a found target of another id.
SEED_GATE_SIGMAS = 3.717


def _gated_matching(cost: np.ndarray, gate: float) -> list[tuple[int, int]]:
    """Minimum-cost matching keeping only pairs within ``gate``."""
    if cost.size == 0:
        return []
    big = gate * 10.0 + 1.0
    work = np.where(cost <= gate, cost, big)
    rows, cols = linear_sum_assignment(work)
    return [(int(r), int(c)) for r, c in zip(rows, cols) if cost[r, c] <= gate]


@dataclass
class _Target:
    id: int
    xy: np.ndarray
    v: np.ndarray
    t_last: float
    t_active: float = 0.0          # may be bound to a track from this time on
    label: tuple | None = None
    streak: int = 0                # scans in a row with a bound track
    missing: int = 0               # scans in a row without one
    confirmed: bool = False
    gone: bool = False
    t_confirmed: float | None = None       # feed time it was first confirmed
    xy_confirmed: np.ndarray | None = None  # its estimate then
    sigma_m: float = 0.0           # a listed target's stated spread around xy, until a track is bound
    sigma_v: float = 0.0           # and of its velocity (m/s)
    # A listed target's nominal state (xy, v, t_last, sigma_m, sigma_v), to go back to when
    # the first track bound to it is freed before it held the id for confirm_scans scans.
    seed: tuple | None = None
    established: bool = False      # a track held it for confirm_scans scans in a row

    def gate(self, t: float, gate_m: float) -> float:
        """How far from :meth:`predicted` a new track may be to take this id: ``gate_m``, or
        for a listed target never seen yet, the 99.9 % ellipse of its stated spread."""
        spread = math.hypot(self.sigma_m, self.sigma_v * max(0.0, t - self.t_last))
        return max(gate_m, SEED_GATE_SIGMAS * spread)

    def predicted(self, t: float) -> np.ndarray:
        return self.xy + self.v * max(0.0, t - self.t_last)


class TargetRegistry:
    """Stable target ids over tracker labels.

    Parameters
    ----------
    seeds_xy, seeds_v : ndarray of shape (M, 2)
        The mission's targets (nominal positions and velocities); they get ids ``0..M-1``.
    seeds_t_birth : ndarray of shape (M,)
        When each mission target appears; those present at ``t0`` count as live from the
        start (the initial plan is made on them), later ones once a track confirms them.
    t0 : float
    gate_m : float
        A new track takes over the id of a target whose track is gone within this
        distance of where that target should be now.
    seeds_sigma_m, seeds_sigma_v : ndarray of shape (M,), optional
        The stated spread of each mission target's true start around its nominal position
        (m per axis) and velocity (m/s per axis): until a track is bound to it, its gate is
        ``SEED_GATE_SIGMAS`` times that spread (grown with the time since ``t0``) where
        that is wider than ``gate_m``. Default 0: ``gate_m``.
    confirm_scans, drop_scans : int
    acquire_s : float
        For this long after a listed target with a stated spread appears its track is
        chosen again at every scan, jointly with the other listed targets being acquired
        (:meth:`_acquire`); 0 (the default), and targets with no stated spread: the first
        track within its gate keeps it.
    bounds : (xmin, ymin, xmax, ymax)
        Extrapolated positions are kept inside the area.
    """

    def __init__(self, seeds_xy, seeds_v, seeds_t_birth, *, t0: float, gate_m: float, confirm_scans: int,
                 drop_scans: int, bounds, seeds_sigma_m=None, seeds_sigma_v=None, acquire_s: float = 0.0) -> None:
        self.gate_m = gate_m
        self.confirm_scans = confirm_scans
        self.drop_scans = drop_scans
        self.bounds = bounds
        self._targets: list[_Target] = []
        seeds_xy = np.asarray(seeds_xy, float).reshape(-1, 2)
        n = seeds_xy.shape[0]
        sig_m = np.zeros(n) if seeds_sigma_m is None else np.asarray(seeds_sigma_m, float).reshape(n)
        sig_v = np.zeros(n) if seeds_sigma_v is None else np.asarray(seeds_sigma_v, float).reshape(n)
        for j, (xy, v, tb) in enumerate(zip(seeds_xy, np.asarray(seeds_v, float), np.asarray(seeds_t_birth, float))):
            present = tb <= t0
            # A seed known at the start is confirmed: the mission initiator vouched for it.
            # It gets acquisition time before it can be dropped (tracks need scans to form).
            self._targets.append(_Target(j, xy.copy(), v.copy(), t_last=max(t0, tb), t_active=tb,
                                         confirmed=present, missing=-confirm_scans, sigma_m=float(sig_m[j]),
                                         sigma_v=float(sig_v[j]),
                                         seed=(xy.copy(), v.copy(), max(t0, tb), float(sig_m[j]), float(sig_v[j]))))
        self._by_label: dict[tuple, _Target] = {}
        self.n_listed = len(self._targets)
        #: Bound tracks whose estimate jumped out of their target's gate (then matched again).
        self.relabelled = 0
        self.acquire_s = float(acquire_s)
        #: Listed targets given another track by the joint binding while being acquired, and
        #: found targets dropped because a listed one took their track.
        self.rebound = 0
        self.found_dropped = 0

    def _clip(self, xy: np.ndarray) -> np.ndarray:
        xmin, ymin, xmax, ymax = self.bounds
        return np.clip(xy, [xmin, ymin], [xmax, ymax])

    def update(self, t: float, labels, positions, velocities) -> None:
        """Take one scan's target estimates.

        Parameters
        ----------
        t : float
        labels : sequence of (int, int)
        positions, velocities : ndarray of shape (K, 2)
        """
        positions = np.asarray(positions, float).reshape(-1, 2)
        velocities = np.asarray(velocities, float).reshape(-1, 2)
        seen: set[int] = set()
        unbound = []
        for k, label in enumerate(map(tuple, labels)):
            tgt = self._by_label.get(label)
            if tgt is not None and self._jumped(tgt, t, positions[k]):
                # The label now stands for another object: while several birth terms
                # overlap, the filter's best hypothesis can give a label another target's
                # detections (paper-random seed 12: label (0, 3) moved 600 m in a second,
                # onto target 4, and target 3 went on under label (0, 4)). Its id is freed
                # and the label is matched again, like a new track.
                del self._by_label[label]
                self._free(tgt)
                self.relabelled += 1
                tgt = None
            if tgt is None:
                unbound.append(k)
            else:
                self._observe(tgt, t, positions[k], velocities[k])
                seen.add(tgt.id)
        # Labels that vanished free their target for a successor track.
        live_labels = set(map(tuple, labels))
        for label in [lb for lb in self._by_label if lb not in live_labels]:
            self._free(self._by_label.pop(label))
        if self.acquire_s > 0.0:
            unbound = self._acquire(t, labels, positions, velocities, unbound, seen)
        if unbound:
            cands = [g for g in self._targets if g.label is None and g.id not in seen and t >= g.t_active - 1.0]
            if cands:
                pred = np.array([self._clip(g.predicted(t)) for g in cands])
                cost = np.hypot(*(positions[unbound][:, None, :] - pred[None, :, :]).transpose(2, 0, 1))
                gates = np.array([g.gate(t, self.gate_m) for g in cands])
                # Distances in units of each target's gate where a listed target states a
                # wider spread than gate_m; else the matching in metres as it always was.
                wide = bool(np.any(gates > self.gate_m))
                pairs = _gated_matching(cost / gates[None, :], 1.0) if wide else _gated_matching(cost, self.gate_m)
                for r, c in pairs:
                    k = unbound[r]
                    g = cands[c]
                    g.label = tuple(labels[k])
                    g.gone = False
                    self._by_label[g.label] = g
                    self._observe(g, t, positions[k], velocities[k])
                    seen.add(g.id)
            for k in unbound:
                label = tuple(labels[k])
                if label in self._by_label:
                    continue
                g = _Target(len(self._targets), positions[k].copy(), velocities[k].copy(), t_last=t, t_active=t,
                            label=label)
                self._targets.append(g)
                self._by_label[label] = g
                self._observe(g, t, positions[k], velocities[k])
                seen.add(g.id)
        for g in self._targets:
            if g.id not in seen and t >= g.t_active:
                g.streak = 0
                g.missing += 1
                if g.confirmed and g.missing >= self.drop_scans:
                    g.gone = True

    def _seed_gate(self, g: _Target, t: float) -> tuple[np.ndarray, float]:
        """A listed target's nominal position at ``t`` and its gate from the stated spread."""
        xy, v, t_last, sig_m, sig_v = g.seed
        dt = max(0.0, t - t_last)
        return self._clip(xy + v * dt), max(self.gate_m, SEED_GATE_SIGMAS * math.hypot(sig_m, sig_v * dt))

    def _acquire(self, t: float, labels, positions, velocities, unbound: list[int], seen: set[int]) -> list[int]:
        """Bind the listed targets still being acquired jointly; returns the tracks left unbound.

        Within ``acquire_s`` of its appearance a listed target's track is chosen again at
        every scan, over all of them at once: the tracks bound to such targets, those bound
        to targets found in the last ``acquire_s`` and the unbound ones go to those targets
        by the least sum of squared distances to their nominal positions in units of their
        gates (the most likely binding under the stated spread), a track left to the
        matching after this at the cost of a gate's edge. Tracks appear one after another,
        and the first one takes the nearest nominal position, which can be another
        target's when the stated spreads overlap (paper-random: 150 m per axis, 400 m
        apart); a found target whose track a listed one takes is dropped, never reported.
        """
        # Only targets whose start spread is stated: without one the nominal position is
        # where the target is said to be, and a moving target's distance from it says
        # nothing of who is who (streets-grid seed 17: two targets 19 s on, each nearer
        # the other's start, swapped ids, and a reassignment flew one aircraft into a fence).
        pool = [g for g in self._targets[:self.n_listed]
                if g.seed is not None and g.seed[3] > 0.0 and t >= g.t_active - 1.0 and t < g.seed[2] + self.acquire_s]
        if not pool:
            return unbound
        young = [g for g in self._targets[self.n_listed:] if g.label is not None and t - g.t_active < self.acquire_s]
        index = {lb: k for k, lb in enumerate(map(tuple, labels))}
        held = {g.label: g for g in pool + young if g.label is not None and g.label in index}
        ks = sorted(set(unbound) | {index[lb] for lb in held})
        if not ks:
            return unbound
        pred, gates = zip(*(self._seed_gate(g, t) for g in pool))
        d = np.hypot(*(positions[ks][:, None, :] - np.array(pred)[None, :, :]).transpose(2, 0, 1)) / np.array(gates)
        n, m = len(ks), len(pool)
        big = 1e6
        cost = np.full((n, m + n), big)
        cost[:, :m] = np.where(d <= 1.0, d * d, big)
        cost[np.arange(n), m + np.arange(n)] = 1.0
        wanted: dict[int, tuple] = {}
        for r, c in zip(*linear_sum_assignment(cost)):
            if c < m and cost[r, c] < big:
                wanted[c] = tuple(labels[ks[r]])
        moved = [j for j, g in enumerate(pool) if g.label != wanted.get(j)]
        if not moved:
            return unbound
        taken = {wanted[j] for j in moved if j in wanted}
        had = {j for j in moved if pool[j].label is not None}
        for j in moved:                   # unbind first: a label may pass from one target to another
            g = pool[j]
            if g.label is not None:
                del self._by_label[g.label]
                self._free(g)
                seen.discard(g.id)
        for g in young:
            if g.label in taken:
                del self._by_label[g.label]
                g.label, g.gone, g.confirmed, g.t_confirmed, g.xy_confirmed = None, True, False, None, None
                seen.discard(g.id)
                self.found_dropped += 1
        for j in moved:
            if j in wanted:
                g, label = pool[j], wanted[j]
                g.label, g.gone = label, False
                self._by_label[label] = g
                self._observe(g, t, positions[index[label]], velocities[index[label]])
                seen.add(g.id)
                self.rebound += int(j in had)
        return [k for k in ks if tuple(labels[k]) not in self._by_label]

    @staticmethod
    def _free(g: _Target) -> None:
        """Unbind ``g``'s track. A listed target whose first track never held it for
        ``confirm_scans`` scans goes back to its nominal state and stated spread: a track
        that briefly took the id (the nearest of overlapping nominal positions, or a label
        that then jumped) says little about where the target is."""
        g.label = None
        if not g.established and g.seed is not None:
            xy, v, t_last, sig_m, sig_v = g.seed
            g.xy, g.v, g.t_last, g.sigma_m, g.sigma_v = xy.copy(), v.copy(), t_last, sig_m, sig_v

    def _jumped(self, g: _Target, t: float, xy: np.ndarray) -> bool:
        """Whether a bound track's estimate is farther from where its target should be now
        than the gate a new track must be within to take the id."""
        pred = self._clip(g.predicted(t))
        return bool(math.hypot(xy[0] - pred[0], xy[1] - pred[1]) > g.gate(t, self.gate_m))

    def _observe(self, g: _Target, t: float, xy: np.ndarray, v: np.ndarray) -> None:
        g.sigma_m = g.sigma_v = 0.0    # seen: its track says where it is from now on
        g.xy = xy.copy()
        g.v = v.copy()
        g.t_last = t
        g.streak = max(g.streak, 0) + 1
        g.missing = 0
        g.gone = False
        if g.streak >= self.confirm_scans:
            g.confirmed = g.established = True
        if g.confirmed and g.t_confirmed is None:
            g.t_confirmed, g.xy_confirmed = t, xy.copy()

    def live(self, t: float) -> tuple[tuple[int, ...], np.ndarray, np.ndarray]:
        """Targets that count now: ``(ids, positions (K, 2), velocities (K, 2))``.

        A target whose track is missing for a scan or two is extrapolated from its last
        estimate; the mission's targets not yet acquired stand at their nominal positions.
        """
        ids, xy, v = [], [], []
        for g in self._targets:
            if g.confirmed and not g.gone and t >= g.t_active:
                ids.append(g.id)
                xy.append(self._clip(g.predicted(t)))
                v.append(g.v)
        return tuple(ids), np.array(xy).reshape(-1, 2), np.array(v).reshape(-1, 2)

    def found(self) -> list[tuple[int, float, np.ndarray]]:
        """Targets the mission did not list (ids from ``n_listed`` on) that were confirmed:
        ``(id, feed time first confirmed (s), estimate then (2,))``, by id; whether gone
        since or not."""
        return [(g.id, float(g.t_confirmed), g.xy_confirmed.copy()) for g in self._targets[self.n_listed:]
                if g.t_confirmed is not None]

    def label_of(self, target_id: int) -> tuple | None:
        return self._targets[target_id].label if 0 <= target_id < len(self._targets) else None

    def ids_by_label(self) -> dict[tuple, int]:
        """The target id each bound track label stands for (targets not gone)."""
        return {tuple(g.label): g.id for g in self._targets if g.label is not None and not g.gone}


@dataclass
class _Agent:
    xy: np.ndarray
    heading: float
    speed: float
    track_xy: np.ndarray | None = None
    track_v: np.ndarray | None = None
    track_t: float = -np.inf
    tel_xy: np.ndarray | None = None
    tel_heading: float = 0.0
    tel_t: float = -np.inf
    label: tuple | None = None


class AgentRegistry:
    """Agent tracks matched to vehicles, and each vehicle's best position now.

    Parameters
    ----------
    start_xy : ndarray of shape (N, 2)
    start_heading : ndarray of shape (N,)
        Radians clockwise from north.
    speed : ndarray of shape (N,)
        Forward speeds (m/s).
    t0 : float
    gate_m : float
    """

    def __init__(self, start_xy, start_heading, speed, *, t0: float, gate_m: float) -> None:
        self.gate_m = gate_m
        self.t0 = t0
        self._agents = [_Agent(np.asarray(xy, float).copy(), float(h), float(s))
                        for xy, h, s in zip(start_xy, start_heading, speed)]
        self._by_label: dict[tuple, int] = {}

    @property
    def n(self) -> int:
        return len(self._agents)

    def on_telemetry(self, agent: int, t: float, xy, heading: float) -> None:
        a = self._agents[agent]
        if t >= a.tel_t:
            a.tel_xy = np.asarray(xy, float).copy()
            a.tel_heading = float(heading)
            a.tel_t = float(t)

    def _reference(self, a: _Agent, t: float, fresh_s: float) -> np.ndarray:
        if a.tel_xy is not None and t - a.tel_t <= fresh_s:
            return a.tel_xy
        if a.track_xy is not None:
            return a.track_xy + a.track_v * (t - a.track_t)
        if a.tel_xy is not None:
            return a.tel_xy
        return a.xy

    def update(self, t: float, labels, positions, velocities, *, fresh_s: float, reach: bool = False) -> None:
        """Take one scan's agent estimates and match new tracks to vehicles.

        Parameters
        ----------
        t : float
        labels : sequence of (int, int)
        positions, velocities : ndarray of shape (K, 2)
            ENU m and m/s.
        fresh_s : float
            Telemetry older than this (s) is not a vehicle's position.
        reach : bool
            A vehicle without a track and without fresh telemetry is matched within
            ``gate_m`` plus the distance it can have flown (its speed times the time
            since its last track), about its last track's position carried forward at
            most 2 s, instead of within ``gate_m`` of its last track carried forward
            all that time: an agent whose track was lost in a turn did not fly on
            straight, and with the sensor alone its new track is its only sign of life.
        """
        positions = np.asarray(positions, float).reshape(-1, 2)
        velocities = np.asarray(velocities, float).reshape(-1, 2)
        labels = [tuple(lb) for lb in labels]
        live = set(labels)
        for label in [lb for lb in self._by_label if lb not in live]:
            self._agents[self._by_label.pop(label)].label = None
        unbound = []
        for k, label in enumerate(labels):
            i = self._by_label.get(label)
            if i is None:
                unbound.append(k)
                continue
            a = self._agents[i]
            # A bound track that drifted far from fresh telemetry is not this agent's any more.
            if a.tel_xy is not None and t - a.tel_t <= fresh_s and np.hypot(*(positions[k] - a.tel_xy)) > 2 * self.gate_m:
                del self._by_label[label]
                a.label = None
                unbound.append(k)
                continue
            a.track_xy, a.track_v, a.track_t = positions[k].copy(), velocities[k].copy(), t
        free = [i for i, a in enumerate(self._agents) if a.label is None]
        if unbound and free:
            pos = positions[unbound]
            if reach:
                refs, gates = zip(*(self._reach(self._agents[i], t, fresh_s) for i in free))
                refs, gates = np.array(refs), np.array(gates)
                dist = np.hypot(*(pos[:, None, :] - refs[None, :, :]).transpose(2, 0, 1))
                cost = dist / gates[None, :]          # in gates: 1 is the edge of every one
                gate = 1.0
            else:
                refs = np.array([self._reference(self._agents[i], t, fresh_s) for i in free])
                cost = np.hypot(*(pos[:, None, :] - refs[None, :, :]).transpose(2, 0, 1))
                gate = self.gate_m
            for r, c in _gated_matching(cost, gate):
                k, i = unbound[r], free[c]
                a = self._agents[i]
                a.label = labels[k]
                self._by_label[a.label] = i
                a.track_xy, a.track_v, a.track_t = positions[k].copy(), velocities[k].copy(), t

    def _reach(self, a: _Agent, t: float, fresh_s: float) -> tuple[np.ndarray, float]:
        """Where a vehicle without a track can be matched: ``(centre (2,), radius m)``."""
        if a.tel_xy is not None and t - a.tel_t <= fresh_s:
            return a.tel_xy, self.gate_m
        if a.track_xy is not None:
            dt = max(0.0, t - a.track_t)
            return a.track_xy + a.track_v * min(dt, 2.0), self.gate_m + a.speed * dt
        return self._reference(a, t, fresh_s), self.gate_m

    def state(self, agent: int, t: float, *, source: str, fresh_s: float) -> tuple[np.ndarray, float, float]:
        """``(position (2,), heading (rad), last seen (s))`` of one agent under a position source.

        Telemetry a little older than ``t`` (latency, a 4 Hz position stream against a 1 Hz
        feed, a simulator at speedup) is carried forward along the heading at the agent's
        speed, so a vehicle's position at a scan's time is where it is in the scan.
        """
        a = self._agents[agent]
        tel_ok = a.tel_xy is not None and source in ("both", "telemetry")
        trk_ok = a.track_xy is not None and source in ("both", "tracker")
        use_tel = tel_ok and (source == "telemetry" or t - a.tel_t <= fresh_s or not trk_ok or a.tel_t >= a.track_t)
        if use_tel:
            lag = t - a.tel_t
            xy = a.tel_xy.copy()
            if 0.0 < lag <= fresh_s:
                xy = xy + np.array([np.sin(a.tel_heading), np.cos(a.tel_heading)]) * a.speed * lag
            return xy, a.tel_heading, a.tel_t
        if trk_ok:
            v = a.track_v
            heading = float(np.arctan2(v[0], v[1])) if np.hypot(*v) > 1.0 else a.heading
            return a.track_xy + v * max(0.0, t - a.track_t), heading, a.track_t
        return a.xy.copy(), a.heading, self.t0

    def last_seen(self, agent: int, *, source: str) -> float:
        a = self._agents[agent]
        seen = [self.t0]
        if source in ("both", "telemetry"):
            seen.append(a.tel_t)
        if source in ("both", "tracker"):
            seen.append(a.track_t)
        return max(seen)

    def speed(self, agent: int) -> float:
        return self._agents[agent].speed

    def set_speed(self, agent: int, speed: float) -> None:
        """The vehicle's own cruise speed (m/s, > 0), from its parameters."""
        if not speed > 0:
            raise ValueError("speed must be > 0")
        self._agents[agent].speed = float(speed)
