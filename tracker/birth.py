"""Labelled multi-Bernoulli birth models: configured terms and measurement-driven (adaptive) births.

A birth model hands the filter a :class:`BirthTerms` at each scan: Gaussian densities
with existence probabilities ``r``. The filter labels them ``(scan, index)``.

The adaptive birth follows Reuter, Vo, Vo, Dietmayer, "The Labeled Multi-Bernoulli
Filter" (IEEE TSP 2014), Sec. III-B: a detection ``z`` of scan ``k`` seeds a birth term
for scan ``k + 1`` with existence

``r_B(z) = min(r_max, lambda_B * (1 - r_U(z)) / sum_xi (1 - r_U(xi)))``

where ``r_U(z)`` is the posterior probability that ``z`` was associated with a track, so
detections the filter already explains hardly spawn births.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from .config import BirthComponent

__all__ = ["BirthTerms", "configured_births", "AdaptiveBirth"]


@dataclass(frozen=True)
class BirthTerms:
    """A set of ``B`` birth terms.

    Attributes
    ----------
    means : ndarray, shape (B, n)
        ``[x, vx, y, vy]`` (m and m/s), then any further state entries (``n >= 4``; e.g.
        the turn rate, rad/s, of the coordinated-turn state). An array that is not 2-D is
        read as rows of 4.
    covs : ndarray, shape (B, n, n)
    r : ndarray, shape (B,)
        Existence probabilities in (0, 1).
    """

    means: np.ndarray
    covs: np.ndarray
    r: np.ndarray

    def __post_init__(self) -> None:
        means = np.asarray(self.means, dtype=float)
        if means.ndim != 2:
            means = means.reshape(-1, 4)
        n = means.shape[1]
        if n < 4:
            raise ValueError(f"birth means need at least the 4 entries [x, vx, y, vy], got {n}")
        covs = np.asarray(self.covs, dtype=float).reshape(-1, n, n)
        r = np.asarray(self.r, dtype=float).reshape(-1)
        if not (means.shape[0] == covs.shape[0] == r.shape[0]):
            raise ValueError("means, covs and r must have the same length")
        if not (np.all(np.isfinite(means)) and np.all(np.isfinite(covs))):
            raise ValueError("birth means and covariances must be finite")
        if np.any((r <= 0.0) | (r >= 1.0)):
            raise ValueError("birth existence probabilities must be in (0, 1)")
        for name, value in (("means", means), ("covs", covs), ("r", r)):
            value.setflags(write=False)
            object.__setattr__(self, name, value)

    def __len__(self) -> int:
        return int(self.r.shape[0])

    @property
    def ndim_state(self) -> int:
        """State dimension ``n`` of the terms."""
        return int(self.means.shape[1])

    def extended(self, ndim_state: int, extra_std: np.ndarray) -> "BirthTerms":
        """The same terms in a larger state: the entries after the present ones with mean 0,
        independent, with standard deviations ``extra_std``.

        Parameters
        ----------
        ndim_state : int
            The new dimension, ``>= self.ndim_state``.
        extra_std : array_like, shape (ndim_state - self.ndim_state,)
            Standard deviations of the added entries, in their units (rad/s for a turn rate), > 0.

        Returns
        -------
        BirthTerms
            ``self`` when the dimension is already ``ndim_state``.
        """
        n0 = self.ndim_state
        extra = np.asarray(extra_std, dtype=float).reshape(-1)
        if ndim_state == n0:
            return self
        if ndim_state < n0 or extra.shape[0] != ndim_state - n0 or not np.all(np.isfinite(extra) & (extra > 0)):
            raise ValueError(f"cannot extend {n0}-dimensional birth terms to {ndim_state} with std {extra_std!r}")
        b = len(self)
        means = np.zeros((b, ndim_state))
        means[:, :n0] = self.means
        covs = np.zeros((b, ndim_state, ndim_state))
        covs[:, :n0, :n0] = self.covs
        covs[:, np.arange(n0, ndim_state), np.arange(n0, ndim_state)] = extra**2
        return BirthTerms(means, covs, self.r)

    @staticmethod
    def empty() -> "BirthTerms":
        """No births."""
        return BirthTerms(np.zeros((0, 4)), np.zeros((0, 4, 4)), np.zeros(0))

    @staticmethod
    def concatenate(first: "BirthTerms", second: "BirthTerms") -> "BirthTerms":
        """The terms of ``first`` followed by those of ``second`` (the same state dimension)."""
        return BirthTerms(
            np.concatenate([first.means, second.means]),
            np.concatenate([first.covs, second.covs]),
            np.concatenate([first.r, second.r]),
        )


def configured_births(components: tuple[BirthComponent, ...]) -> BirthTerms:
    """Birth terms of configured components, in their given order.

    Parameters
    ----------
    components : tuple of BirthComponent

    Returns
    -------
    BirthTerms
    """
    if not components:
        return BirthTerms.empty()
    return BirthTerms(
        np.stack([c.mean() for c in components]),
        np.stack([c.covariance() for c in components]),
        np.array([c.r for c in components]),
    )


@dataclass(frozen=True)
class AdaptiveBirth:
    """Measurement-driven birth (Reuter et al. 2014).

    Parameters
    ----------
    rate : float
        Expected number of births per scan, ``lambda_B`` > 0.
    r_max : float
        Upper bound of one term's existence probability, in (0, 1).
    min_r : float
        Terms with a smaller existence probability are dropped, in (0, 1).
    sigma_pos_m : float
        Position standard deviation of a term (the measurement noise), metres.
    sigma_vel : float
        Velocity standard deviation (mean velocity 0), m/s.
    max_births : int
        At most this many terms per scan (the most probable).
    """

    rate: float
    r_max: float
    min_r: float
    sigma_pos_m: float
    sigma_vel: float
    max_births: int

    def __post_init__(self) -> None:
        for name in ("rate", "sigma_pos_m", "sigma_vel"):
            value = getattr(self, name)
            if not math.isfinite(value) or value <= 0:
                raise ValueError(f"{name} must be finite and > 0, got {value!r}")
        for name in ("r_max", "min_r"):
            value = getattr(self, name)
            if not 0.0 < value < 1.0:
                raise ValueError(f"{name} must be in (0, 1), got {value!r}")
        if int(self.max_births) < 1:
            raise ValueError("max_births must be >= 1")

    def propose(self, detections: np.ndarray, assoc_prob: np.ndarray, *,
                covariances: np.ndarray | None = None) -> BirthTerms:
        """Birth terms for the next scan from this scan's detections.

        Parameters
        ----------
        detections : ndarray, shape (M, 2)
            ENU metres.
        assoc_prob : ndarray, shape (M,)
            ``r_U``: posterior probability that each detection was associated with a track.
        covariances : ndarray, shape (M, 2, 2), optional
            Position covariance of each detection (m^2), e.g. a radar plot's, elongated
            across the line of sight; default ``sigma_pos_m^2 I``.

        Returns
        -------
        BirthTerms
            At the detections' positions with zero mean velocity, at the time of this scan
            (the filter predicts them to the next scan).
        """
        detections = np.asarray(detections, dtype=float).reshape(-1, 2)
        assoc_prob = np.clip(np.asarray(assoc_prob, dtype=float).reshape(-1), 0.0, 1.0)
        if detections.shape[0] == 0:
            return BirthTerms.empty()
        free = 1.0 - assoc_prob
        total = float(np.sum(free))
        if total <= 0.0:
            return BirthTerms.empty()
        r = np.minimum(self.r_max, self.rate * free / total)
        keep = np.nonzero(r >= self.min_r)[0]
        if keep.shape[0] > self.max_births:
            keep = keep[np.argsort(-r[keep], kind="stable")[: self.max_births]]
            keep.sort()
        if keep.shape[0] == 0:
            return BirthTerms.empty()
        z = detections[keep]
        means = np.zeros((keep.shape[0], 4))
        means[:, 0] = z[:, 0]
        means[:, 2] = z[:, 1]
        cov = np.diag([self.sigma_pos_m**2, self.sigma_vel**2, self.sigma_pos_m**2, self.sigma_vel**2])
        covs = np.broadcast_to(cov, (keep.shape[0], 4, 4)).copy()
        if covariances is not None:
            pos = np.asarray(covariances, dtype=float).reshape(-1, 2, 2)[keep]
            covs[np.ix_(np.arange(keep.shape[0]), [0, 2], [0, 2])] = pos
        return BirthTerms(means, covs, np.clip(r[keep], 1e-12, 1.0 - 1e-12))
