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
    bounds : (xmin, ymin, xmax, ymax)
        Extrapolated positions are kept inside the area.
    """

    def __init__(self, seeds_xy, seeds_v, seeds_t_birth, *, t0: float, gate_m: float, confirm_scans: int,
                 drop_scans: int, bounds, seeds_sigma_m=None, seeds_sigma_v=None) -> None:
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
                                         sigma_v=float(sig_v[j])))
        self._by_label: dict[tuple, _Target] = {}
        self.n_listed = len(self._targets)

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
            if tgt is None:
                unbound.append(k)
            else:
                self._observe(tgt, t, positions[k], velocities[k])
                seen.add(tgt.id)
        # Labels that vanished free their target for a successor track.
        live_labels = set(map(tuple, labels))
        for label in [lb for lb in self._by_label if lb not in live_labels]:
            self._by_label.pop(label).label = None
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

    def _observe(self, g: _Target, t: float, xy: np.ndarray, v: np.ndarray) -> None:
        g.sigma_m = g.sigma_v = 0.0    # seen: its track says where it is from now on
        g.xy = xy.copy()
        g.v = v.copy()
        g.t_last = t
        g.streak = max(g.streak, 0) + 1
        g.missing = 0
        g.gone = False
        if g.streak >= self.confirm_scans:
            g.confirmed = True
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
