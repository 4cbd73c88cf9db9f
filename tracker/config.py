"""Configuration of the GLMB filter: birth terms and filter parameters.

These are the objects the ground station builds from a scenario's ``[tracker.agents]``
and ``[tracker.targets]`` tables. All fields are SI: metres, metres per second,
metres per second squared, seconds. Every object is a frozen dataclass that validates
itself on construction and raises :class:`ValueError` naming the offending field.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

__all__ = ["BirthComponent", "GLMBConfig", "MOTION_MODELS"]

#: Values of :attr:`GLMBConfig.motion`: constant velocity, coordinated turn, and the
#: jump-Markov (IMM) mixture of the two.
MOTION_MODELS = ("cv", "ct", "imm")


def _finite(name: str, value: float) -> None:
    if not isinstance(value, (int, float)) or isinstance(value, bool) or not math.isfinite(value):
        raise ValueError(f"{name} must be a finite number, got {value!r}")


def _open_unit(name: str, value: float) -> None:
    _finite(name, value)
    if not 0.0 < value < 1.0:
        raise ValueError(f"{name} must be in (0, 1), got {value!r}")


def _positive(name: str, value: float) -> None:
    _finite(name, value)
    if value <= 0.0:
        raise ValueError(f"{name} must be > 0, got {value!r}")


@dataclass(frozen=True)
class BirthComponent:
    """One term of the labelled multi-Bernoulli birth: a Gaussian where a track may appear.

    Parameters
    ----------
    x, y : float
        Mean position of the birth density, ENU metres.
    vx, vy : float
        Mean velocity, m/s.
    sigma_pos_m : float
        Standard deviation of each position coordinate, metres.
    sigma_vel : float
        Standard deviation of each velocity coordinate, m/s.
    r : float
        Probability that a new track is born from this term at a scan, in (0, 1).
    """

    x: float
    y: float
    vx: float = 0.0
    vy: float = 0.0
    sigma_pos_m: float = 50.0
    sigma_vel: float = 10.0
    r: float = 0.03

    def __post_init__(self) -> None:
        for name in ("x", "y", "vx", "vy"):
            _finite(name, getattr(self, name))
        _positive("sigma_pos_m", self.sigma_pos_m)
        _positive("sigma_vel", self.sigma_vel)
        _open_unit("r", self.r)

    def mean(self) -> np.ndarray:
        """Mean state, shape (4,), ``[x, vx, y, vy]`` (m, m/s)."""
        return np.array([self.x, self.vx, self.y, self.vy], dtype=float)

    def covariance(self) -> np.ndarray:
        """Covariance, shape (4, 4), diagonal ``[sp^2, sv^2, sp^2, sv^2]``."""
        sp2 = self.sigma_pos_m**2
        sv2 = self.sigma_vel**2
        return np.diag([sp2, sv2, sp2, sv2])


@dataclass(frozen=True)
class GLMBConfig:
    """Parameters of a :class:`tracker.glmb.GLMBFilter`.

    Parameters
    ----------
    p_survival : float
        Probability that a track survives from one scan to the next, in (0, 1).
    p_detect : float
        Probability that a present track is detected in a scan, in (0, 1).
    sigma_accel : float
        Standard deviation of the white acceleration of the constant-velocity model,
        m/s^2 per axis.
    sigma_meas_m : float
        Standard deviation of the position measurement noise, metres per axis.
    clutter_rate : float
        Mean number of false detections per scan (Poisson), uniform over the filter's
        bounds; > 0.
    births : tuple of BirthComponent
        Configured labelled multi-Bernoulli birth terms, used at every scan. A list is
        accepted and stored as a tuple.
    max_hypotheses : int
        Cap on the number of GLMB hypotheses kept after each scan.
    adaptive_birth : bool
        Add measurement-driven births (Reuter et al. 2014): detections of a scan that the
        filter did not explain seed birth terms for the next scan.
    gibbs_samples : int
        Total Gibbs sample budget per scan, shared among the prior hypotheses in
        proportion to the square root of their weights (Vo, Vo, Hoang 2017).
    gate_probability : float
        Probability mass of the chi-square measurement gate of each track, in (0, 1).
        Pairs outside the gate are never associated.
    hypothesis_threshold : float
        Hypotheses whose normalised weight falls below this are pruned, in [0, 1).
    adaptive_birth_rate : float
        Expected number of measurement-driven births per scan (lambda_B of Reuter).
    adaptive_birth_r_max : float
        Upper bound of the existence probability of one adaptive birth term, in (0, 1).
    adaptive_birth_sigma_vel : float
        Velocity standard deviation of adaptive birth terms (their mean velocity is 0), m/s.
    adaptive_birth_min_r : float
        Adaptive birth terms with a smaller existence probability are not created.
    max_adaptive_births : int
        At most this many adaptive birth terms per scan (the most probable are kept).
    motion : {"cv", "ct", "imm"}
        The motion model. ``"cv"`` (default): nearly constant velocity, state
        ``[x, vx, y, vy]`` (:class:`tracker.models.ConstantVelocity`, ``sigma_accel``).
        ``"ct"``: coordinated turn with the turn rate in the state,
        ``[x, vx, y, vy, omega]`` (m, m/s, rad/s), by an EKF
        (:class:`tracker.models.CoordinatedTurn`, ``sigma_accel`` and ``sigma_turn_rate``).
        ``"imm"``: each track a jump-Markov mixture of constant velocity (turn rate 0) and
        the coordinated turn on the same five-entry state, switching by
        ``imm_transition`` (IMM interaction, :mod:`tracker.imm`).
    sigma_turn_rate : float
        ``"ct"`` and ``"imm"``: standard deviation of the turn rate's white derivative,
        rad/s^2 (over a step ``dt`` the turn rate's variance grows by
        ``(sigma_turn_rate dt)^2``), > 0.
    birth_sigma_turn_rate : float
        ``"ct"`` and ``"imm"``: standard deviation of a newborn track's turn rate (its mean
        is 0), rad/s, > 0; for configured and adaptive births alike.
    imm_transition : tuple of 2 tuples of 2 floats
        ``"imm"``: the mode switching matrix per scan, rows and columns in the order
        (constant velocity, coordinated turn): ``imm_transition[i][j]`` is the probability
        of mode ``j`` at a scan given mode ``i`` at the previous one. Rows sum to 1;
        default ``((0.9, 0.1), (0.1, 0.9))``.
    imm_birth_probabilities : tuple of 2 floats
        ``"imm"``: mode probabilities of a newborn track (constant velocity, coordinated
        turn), summing to 1; default ``(0.5, 0.5)``.
    """

    p_survival: float = 0.99
    p_detect: float = 0.95
    sigma_accel: float = 5.0
    sigma_meas_m: float = 10.0
    clutter_rate: float = 20.0
    births: tuple[BirthComponent, ...] = ()
    max_hypotheses: int = 1000
    adaptive_birth: bool = False
    gibbs_samples: int = 1000
    gate_probability: float = 0.9999
    hypothesis_threshold: float = 1e-15
    adaptive_birth_rate: float = 0.1
    adaptive_birth_r_max: float = 0.05
    adaptive_birth_sigma_vel: float = 10.0
    adaptive_birth_min_r: float = 1e-4
    max_adaptive_births: int = 50
    motion: str = "cv"
    sigma_turn_rate: float = 0.02
    birth_sigma_turn_rate: float = 0.1
    imm_transition: tuple[tuple[float, float], tuple[float, float]] = ((0.9, 0.1), (0.1, 0.9))
    imm_birth_probabilities: tuple[float, float] = (0.5, 0.5)

    def __post_init__(self) -> None:
        births = self.births
        if isinstance(births, list):
            births = tuple(births)
            object.__setattr__(self, "births", births)
        if not isinstance(births, tuple) or not all(isinstance(b, BirthComponent) for b in births):
            raise ValueError("births must be a tuple of BirthComponent")
        _open_unit("p_survival", self.p_survival)
        _open_unit("p_detect", self.p_detect)
        _positive("sigma_accel", self.sigma_accel)
        _positive("sigma_meas_m", self.sigma_meas_m)
        _positive("clutter_rate", self.clutter_rate)
        for name in ("max_hypotheses", "gibbs_samples", "max_adaptive_births"):
            value = getattr(self, name)
            if not isinstance(value, int) or isinstance(value, bool) or value < 1:
                raise ValueError(f"{name} must be an integer >= 1, got {value!r}")
        if not isinstance(self.adaptive_birth, bool):
            raise ValueError(f"adaptive_birth must be a bool, got {self.adaptive_birth!r}")
        _open_unit("gate_probability", self.gate_probability)
        _finite("hypothesis_threshold", self.hypothesis_threshold)
        if not 0.0 <= self.hypothesis_threshold < 1.0:
            raise ValueError(f"hypothesis_threshold must be in [0, 1), got {self.hypothesis_threshold!r}")
        _positive("adaptive_birth_rate", self.adaptive_birth_rate)
        _open_unit("adaptive_birth_r_max", self.adaptive_birth_r_max)
        _positive("adaptive_birth_sigma_vel", self.adaptive_birth_sigma_vel)
        _open_unit("adaptive_birth_min_r", self.adaptive_birth_min_r)
        self._check_motion()

    def _check_motion(self) -> None:
        if self.motion not in MOTION_MODELS:
            raise ValueError(f"motion must be one of {MOTION_MODELS}, got {self.motion!r}")
        _positive("sigma_turn_rate", self.sigma_turn_rate)
        _positive("birth_sigma_turn_rate", self.birth_sigma_turn_rate)
        try:
            rows = tuple(tuple(float(v) for v in row) for row in self.imm_transition)
            birth = tuple(float(v) for v in self.imm_birth_probabilities)
        except (TypeError, ValueError):
            raise ValueError("imm_transition must be 2 rows of 2 numbers and imm_birth_probabilities 2 numbers") from None
        if len(rows) != 2 or any(len(row) != 2 for row in rows):
            raise ValueError(f"imm_transition must be 2 rows of 2 probabilities, got {self.imm_transition!r}")
        for name, values in (("imm_transition", [v for row in rows for v in row]), ("imm_birth_probabilities", birth)):
            if not all(math.isfinite(v) and 0.0 <= v <= 1.0 for v in values):
                raise ValueError(f"{name} entries must be probabilities in [0, 1], got {getattr(self, name)!r}")
        if any(abs(sum(row) - 1.0) > 1e-9 for row in rows):
            raise ValueError(f"imm_transition rows must sum to 1, got {self.imm_transition!r}")
        if len(birth) != 2 or abs(sum(birth) - 1.0) > 1e-9:
            raise ValueError(f"imm_birth_probabilities must be 2 probabilities summing to 1, got {self.imm_birth_probabilities!r}")
        object.__setattr__(self, "imm_transition", rows)
        object.__setattr__(self, "imm_birth_probabilities", birth)
