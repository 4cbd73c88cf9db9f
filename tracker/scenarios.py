"""Simulated tracking scenarios: ground truth and sensor scans (pure; explicit ``rng``).

:func:`vo_benchmark_truth` is the linear-Gaussian scenario of B.-N. Vo's reference code
and most GLMB papers (12 targets over 100 one-second scans, up to 10 at a time, born at
four sites, two last present at scan 70), exactly as that code generates it, and the
variant this project used before. :func:`many_targets_truth` is a scale case.
:func:`turning_pair_truth` and :func:`manoeuvring_truth` are manoeuvring (coordinated-turn)
targets for the CT and IMM motion models.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from .config import BirthComponent, GLMBConfig
from .models import ct_transition

__all__ = [
    "Truth",
    "vo_benchmark_truth",
    "VO_TRUTHS",
    "vo_benchmark_config",
    "VO_BOUNDS",
    "many_targets_truth",
    "simulate_scans",
    "MANOEUVRE_BOUNDS",
    "turning_pair_truth",
    "manoeuvring_truth",
]

#: Surveillance region of the standard benchmark, ``(xmin, ymin, xmax, ymax)`` metres.
VO_BOUNDS = (-1000.0, -1000.0, 1000.0, 1000.0)


@dataclass(frozen=True)
class Truth:
    """Ground truth of a scenario on a scan grid.

    Attributes
    ----------
    times : ndarray, shape (K,)
        Scan timestamps, seconds.
    states : ndarray, shape (K, N, 4)
        ``[x, vx, y, vy]`` of target ``n`` at scan ``k``; NaN while absent.
    """

    times: np.ndarray
    states: np.ndarray

    def __post_init__(self) -> None:
        times = np.asarray(self.times, dtype=float)
        states = np.asarray(self.states, dtype=float)
        if states.ndim != 3 or states.shape[0] != times.shape[0] or states.shape[2] != 4:
            raise ValueError("states must have shape (K, N, 4) with K = len(times)")
        if np.any(np.diff(times) < 0):
            raise ValueError("times must be non-decreasing")
        object.__setattr__(self, "times", times)
        object.__setattr__(self, "states", states)

    @property
    def present(self) -> np.ndarray:
        """Presence mask, shape (K, N)."""
        return np.all(np.isfinite(self.states), axis=2)

    @property
    def cardinality(self) -> np.ndarray:
        """Number of targets present per scan, shape (K,)."""
        return np.sum(self.present, axis=1)

    def positions(self, k: int) -> np.ndarray:
        """Positions of the targets present at scan ``k``, shape (n_k, 2)."""
        s = self.states[k][self.present[k]]
        return s[:, [0, 2]]


def _propagate(
    starts: np.ndarray, births: np.ndarray, deaths: np.ndarray, times: np.ndarray, *, lead_s: float = 0.0
) -> np.ndarray:
    """Noiseless constant-velocity trajectories; present for birth <= k < death (scan indices).

    ``lead_s`` seconds of motion are applied to a start state before it is recorded at its
    birth scan (0: the start state itself is the first recorded state).
    """
    k_count = times.shape[0]
    out = np.full((k_count, starts.shape[0], 4), np.nan)

    def step(s: np.ndarray, dt: float) -> np.ndarray:
        return np.array([s[0] + dt * s[1], s[1], s[2] + dt * s[3], s[3]])

    for n in range(starts.shape[0]):
        s = step(starts[n], lead_s) if lead_s else starts[n].copy()
        for k in range(births[n], min(deaths[n], k_count)):
            if k > births[n]:
                s = step(s, times[k] - times[k - 1])
            out[k, n] = s
    return out


#: The two truths of :func:`vo_benchmark_truth`: ``"reference"`` is the one Vo's reference
#: code (``gen_truth.m``) generates; ``"recorded-at-birth"`` is this project's earlier one.
VO_TRUTHS = ("reference", "recorded-at-birth")

#: Start states ``[x, vx, y, vy]`` and 1-based birth and death scans of ``gen_truth.m``.
_VO_STARTS = np.array(
    [
        [0.0, 0.0, 0.0, -10.0],
        [400.0, -10.0, -600.0, 5.0],
        [-800.0, 20.0, -200.0, -5.0],
        [400.0, -7.0, -600.0, -4.0],
        [400.0, -2.5, -600.0, 10.0],
        [0.0, 7.5, 0.0, -5.0],
        [-800.0, 12.0, -200.0, 7.0],
        [-200.0, 15.0, 800.0, -10.0],
        [-800.0, 3.0, -200.0, 15.0],
        [-200.0, -3.0, 800.0, -15.0],
        [0.0, -20.0, 0.0, -15.0],
        [-200.0, 15.0, 800.0, -5.0],
    ]
)
_VO_TBIRTH = np.array([1, 1, 1, 20, 20, 20, 40, 40, 60, 60, 80, 80])
_VO_TDEATH = np.array([70, 101, 70, 101, 101, 101, 101, 101, 101, 101, 101, 101])  # K + 1: alive to the end
_VO_K = 100
_VO_T = 1.0


def vo_benchmark_truth(truth: str = "reference") -> Truth:
    """The 12-target truth of Vo's linear-Gaussian benchmark (100 scans, T = 1 s).

    Scan ``k`` (0-based) is at ``t = k + 1`` seconds. Targets are born at scans 1, 20, 40,
    60, 80 (1-based) from the four sites (0, 0), (400, -600), (-800, -200), (-200, 800);
    two have death scan 70. Motion is noiseless constant velocity.

    Parameters
    ----------
    truth : {"reference", "recorded-at-birth"}
        ``"reference"`` (default) is the truth of Vo's reference code (``gen_truth.m``): a
        target's start state is propagated once before it is recorded at its birth scan
        ``tbirth`` (so it is first seen one step, ``T`` times its velocity, from its birth
        site), and it is present up to and including ``min(tdeath, K)``: 729 target-scans.
        ``"recorded-at-birth"`` records the start state itself at the birth scan and ends a
        target one scan before ``tdeath`` (the two dying targets leave after scan 69, the
        others are unaffected): 727 target-scans.

    Returns
    -------
    Truth
    """
    times = _VO_T * np.arange(1.0, _VO_K + 1.0)
    births = _VO_TBIRTH - 1  # 0-based scan index of the first recorded state
    if truth == "reference":
        # Last recorded scan min(tdeath, K) (1-based) is 0-based index tdeath - 1: exclusive bound tdeath.
        states = _propagate(_VO_STARTS, births, _VO_TDEATH, times, lead_s=_VO_T)
    elif truth == "recorded-at-birth":
        states = _propagate(_VO_STARTS, births, _VO_TDEATH - 1, times)
    else:
        raise ValueError(f"truth must be one of {VO_TRUTHS}, not {truth!r}")
    return Truth(times, states)


def vo_benchmark_config(**overrides) -> GLMBConfig:
    """The filter parameters of the standard benchmark.

    ``sigma_accel = 5``, ``P_S = 0.99``, ``P_D = 0.98``, ``sigma_meas = 10`` m,
    ``lambda = 30``; four birth terms with ``r = 0.03`` and standard deviation 10 (m and
    m/s) at the four sites. Keyword arguments override fields of :class:`GLMBConfig`.
    """
    sites = ((0.0, 0.0), (400.0, -600.0), (-800.0, -200.0), (-200.0, 800.0))
    births = tuple(BirthComponent(x, y, sigma_pos_m=10.0, sigma_vel=10.0, r=0.03) for x, y in sites)
    params = dict(
        p_survival=0.99,
        p_detect=0.98,
        sigma_accel=5.0,
        sigma_meas_m=10.0,
        clutter_rate=30.0,
        births=births,
        max_hypotheses=1000,
        gibbs_samples=1000,
    )
    params.update(overrides)
    return GLMBConfig(**params)


def many_targets_truth(
    n_targets: int = 50,
    *,
    rng: np.random.Generator,
    n_sites: int = 10,
    n_scans: int = 100,
    wave_every: int = 10,
    speed_range: tuple[float, float] = (8.0, 12.0),
    spread_deg: float = 45.0,
    bounds: tuple[float, float, float, float] = VO_BOUNDS,
) -> tuple[Truth, tuple[BirthComponent, ...]]:
    """A scale case: ``n_targets`` born in waves at ``n_sites`` sites, all alive to the end.

    Sites are on a ring of radius 60 % of the region's half-width; wave ``w`` (at scan
    ``w * wave_every``) gives birth to one target per site, heading towards the centre
    within ``spread_deg`` degrees, at a speed in ``speed_range`` m/s (so a wave has left
    its site before the next one, and the default 100 scans keep every target inside the
    region); the number present grows to ``n_targets``.

    Returns
    -------
    truth : Truth
    births : tuple of BirthComponent
        One per site (std 10 m and 10 m/s, ``r = 0.03``), for the filter's configuration.
    """
    cx = 0.5 * (bounds[0] + bounds[2])
    cy = 0.5 * (bounds[1] + bounds[3])
    radius = 0.6 * 0.5 * min(bounds[2] - bounds[0], bounds[3] - bounds[1])
    ang = 2.0 * np.pi * np.arange(n_sites) / n_sites
    sites = np.stack([cx + radius * np.cos(ang), cy + radius * np.sin(ang)], axis=1)
    starts = np.zeros((n_targets, 4))
    births = np.zeros(n_targets, dtype=np.int64)
    for n in range(n_targets):
        site = sites[n % n_sites]
        heading = ang[n % n_sites] + np.pi + np.deg2rad(rng.uniform(-spread_deg, spread_deg))
        speed = rng.uniform(*speed_range)
        starts[n] = [site[0], speed * np.cos(heading), site[1], speed * np.sin(heading)]
        births[n] = (n // n_sites) * wave_every
    deaths = np.full(n_targets, n_scans)
    times = np.arange(1.0, n_scans + 1.0)
    truth = Truth(times, _propagate(starts, births, deaths, times))
    comps = tuple(BirthComponent(float(x), float(y), sigma_pos_m=10.0, sigma_vel=10.0, r=0.03) for x, y in sites)
    return truth, comps


def simulate_scans(
    truth: Truth,
    *,
    p_detect: float,
    sigma_m: float,
    clutter_rate: float,
    bounds: tuple[float, float, float, float],
    rng: np.random.Generator,
) -> list[np.ndarray]:
    """Sensor scans of a truth: detections with probability ``p_detect`` plus Poisson clutter.

    Parameters
    ----------
    truth : Truth
    p_detect : float
        Detection probability per present target and scan.
    sigma_m : float
        Position noise standard deviation per axis, metres.
    clutter_rate : float
        Mean number of false detections per scan, uniform over ``bounds``.
    bounds : tuple of 4 floats
        ``(xmin, ymin, xmax, ymax)`` metres.
    rng : numpy.random.Generator

    Returns
    -------
    list of ndarray, each shape (M_k, 2)
        Detections of each scan in random order (target detections and clutter mixed).
    """
    scans = []
    lo = np.array([bounds[0], bounds[1]])
    hi = np.array([bounds[2], bounds[3]])
    for k in range(truth.times.shape[0]):
        pos = truth.positions(k)
        hit = rng.random(pos.shape[0]) < p_detect
        det = pos[hit] + sigma_m * rng.standard_normal((int(np.sum(hit)), 2))
        n_clutter = rng.poisson(clutter_rate)
        clutter = lo + (hi - lo) * rng.random((n_clutter, 2))
        z = np.concatenate([det, clutter])
        scans.append(z[rng.permutation(z.shape[0])])
    return scans


def _ct_track(start: np.ndarray, turn_rates: np.ndarray, times: np.ndarray) -> np.ndarray:
    """Noiseless coordinated-turn states (K, 4) from ``start`` ``[x, vx, y, vy]`` at ``times[0]``;
    ``turn_rates[k]`` (rad/s) is flown over the step from ``times[k - 1]`` to ``times[k]``."""
    out = np.empty((times.shape[0], 4))
    s = np.append(np.asarray(start, dtype=float), 0.0)
    out[0] = s[:4]
    for k in range(1, times.shape[0]):
        s[4] = turn_rates[k]
        s = ct_transition(s, float(times[k] - times[k - 1]))
        out[k] = s[:4]
    return out


#: Surveillance region of the manoeuvring-target scenes, ``(xmin, ymin, xmax, ymax)`` metres.
MANOEUVRE_BOUNDS = (-2000.0, -2000.0, 2000.0, 2000.0)


def turning_pair_truth(
    *, n_scans: int = 80, turn_rate: float = 0.1, turn_from_scan: int = 10
) -> tuple[Truth, tuple[BirthComponent, ...]]:
    """Two targets, one flying straight and one turning: the manoeuvring-target test scene.

    Target 0 flies east at 15 m/s from (-600, 300); target 1 flies north at 20 m/s from
    (0, -600), straight for ``turn_from_scan`` scans and then turns left at ``turn_rate``
    rad/s to the end (a circle of radius ``20 / turn_rate`` m: 200 m at 0.1 rad/s, like a
    fixed-wing agent loitering). Both are present from the first scan (``t = 1`` s) to the
    last, one scan per second.

    Returns
    -------
    truth : Truth
    births : tuple of BirthComponent
        One at each start position (std 10 m and 20 m/s, mean velocity 0, ``r = 0.03``).
    """
    times = np.arange(1.0, n_scans + 1.0)
    starts = np.array([[-600.0, 15.0, 300.0, 0.0], [0.0, 0.0, -600.0, 20.0]])
    rates = np.zeros((2, n_scans))
    rates[1, turn_from_scan + 1 :] = turn_rate
    states = np.stack([_ct_track(starts[n], rates[n], times) for n in range(2)], axis=1)
    births = tuple(BirthComponent(float(s[0]), float(s[2]), sigma_pos_m=10.0, sigma_vel=20.0, r=0.03) for s in starts)
    return Truth(times, states), births


def manoeuvring_truth(
    n_targets: int = 8,
    *,
    rng: np.random.Generator,
    n_scans: int = 100,
    speed_range: tuple[float, float] = (15.0, 25.0),
    turn_rate_range: tuple[float, float] = (0.05, 0.15),
    straight_s: tuple[float, float] = (10.0, 25.0),
    turn_s: tuple[float, float] = (10.0, 30.0),
) -> tuple[Truth, tuple[BirthComponent, ...]]:
    """Fixed-wing-like targets alternating straight legs and coordinated turns.

    Each target starts at a uniform position in ``[-800, 800]^2`` m with a uniform heading
    and a speed in ``speed_range`` (m/s), then alternates a straight leg (duration uniform
    in ``straight_s``, seconds) and a turn (duration uniform in ``turn_s``, turn rate of
    uniform magnitude in ``turn_rate_range`` rad/s and random sign), noiseless, one scan per
    second from ``t = 1`` s; all targets are present at every scan. Meant for the region
    :data:`MANOEUVRE_BOUNDS`.

    Returns
    -------
    truth : Truth
    births : tuple of BirthComponent
        One at each start position (std 10 m and 20 m/s, mean velocity 0, ``r = 0.03``).
    """
    times = np.arange(1.0, n_scans + 1.0)
    states = np.empty((n_scans, n_targets, 4))
    births = []
    for n in range(n_targets):
        x, y = rng.uniform(-800.0, 800.0, 2)
        heading = rng.uniform(-np.pi, np.pi)
        speed = rng.uniform(*speed_range)
        rates = np.zeros(n_scans)
        k = int(round(rng.uniform(*straight_s)))
        while k < n_scans:
            length = int(round(rng.uniform(*turn_s)))
            rates[k : k + length] = rng.choice([-1.0, 1.0]) * rng.uniform(*turn_rate_range)
            k += length + int(round(rng.uniform(*straight_s)))
        start = np.array([x, speed * np.cos(heading), y, speed * np.sin(heading)])
        states[:, n] = _ct_track(start, rates, times)
        births.append(BirthComponent(float(x), float(y), sigma_pos_m=10.0, sigma_vel=20.0, r=0.03))
    return Truth(times, states), tuple(births)
