"""Track estimates of a GLMB density, per Vo & Vo (TSP 2013, Sec. V-C).

The estimate is the maximum a posteriori cardinality ``N``, then the highest-weight
hypothesis of cardinality ``N``; each of its tracks is reported with its label, mean,
covariance and the existence probability of its label (the total weight of the
hypotheses that hold the label). A filter with a multiple-model track density
(:mod:`tracker.imm`) reports each track's moment-matched mean and covariance over its
models and the model probabilities.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

__all__ = ["TrackEstimate", "extract_estimates", "cardinality_distribution"]


@dataclass(frozen=True)
class TrackEstimate:
    """One estimated track.

    Attributes
    ----------
    label : tuple of (int, int)
        ``(birth scan index, index within that scan's births)``; fixed for the track's life.
    mean : ndarray, shape (n,)
        ``[x, vx, y, vy]`` in ENU metres and m/s, then the model's further entries if any
        (``n >= 4``; the coordinated-turn and IMM filters add the turn rate ``omega``, rad/s),
        read-only. Readers of position and velocity use :attr:`position`, :attr:`velocity`
        or entries 0-3, which mean the same for every model.
    cov : ndarray, shape (n, n)
        Covariance of ``mean`` (read-only).
    existence : float
        Posterior probability that a track with this label exists, in [0, 1].
    model_probabilities : ndarray, shape (M,), optional
        Of a multiple-model filter: the posterior probability of each motion model (in the
        order of its models, e.g. constant velocity then coordinated turn), read-only;
        None for a single-model filter.
    """

    label: tuple[int, int]
    mean: np.ndarray
    cov: np.ndarray
    existence: float
    model_probabilities: np.ndarray | None = None

    def __post_init__(self) -> None:
        label = tuple(int(v) for v in self.label)
        if len(label) != 2:
            raise ValueError("label must be a pair (birth scan, index)")
        mean = np.array(self.mean, dtype=float).reshape(-1)
        cov = np.array(self.cov, dtype=float)
        n = mean.shape[0]
        if n < 4 or cov.shape != (n, n):
            raise ValueError(f"mean must have shape (n,) with n >= 4 and cov (n, n), got {mean.shape} and {cov.shape}")
        existence = float(self.existence)
        if not 0.0 <= existence <= 1.0 + 1e-9:
            raise ValueError(f"existence must be in [0, 1], got {existence!r}")
        mean.setflags(write=False)
        cov.setflags(write=False)
        object.__setattr__(self, "label", label)
        object.__setattr__(self, "mean", mean)
        object.__setattr__(self, "cov", cov)
        object.__setattr__(self, "existence", min(existence, 1.0))
        if self.model_probabilities is not None:
            mu = np.array(self.model_probabilities, dtype=float).reshape(-1)
            if mu.shape[0] < 1 or not np.all(np.isfinite(mu)) or np.any(mu < 0):
                raise ValueError(f"model_probabilities must be finite and >= 0, got {self.model_probabilities!r}")
            mu.setflags(write=False)
            object.__setattr__(self, "model_probabilities", mu)

    @property
    def position(self) -> np.ndarray:
        """``[x, y]``, shape (2,), metres."""
        return self.mean[[0, 2]]

    @property
    def velocity(self) -> np.ndarray:
        """``[vx, vy]``, shape (2,), m/s."""
        return self.mean[[1, 3]]

    @property
    def turn_rate(self) -> float | None:
        """The turn rate ``omega`` (rad/s, counterclockwise positive) of a coordinated-turn or
        IMM state (its fifth entry); None for a ``[x, vx, y, vy]`` state."""
        return float(self.mean[4]) if self.mean.shape[0] >= 5 else None


def cardinality_distribution(weights: np.ndarray, sizes: np.ndarray) -> np.ndarray:
    """Cardinality probability mass function of a GLMB.

    Parameters
    ----------
    weights : ndarray, shape (H,)
        Normalised hypothesis weights.
    sizes : ndarray of int, shape (H,)
        Number of tracks of each hypothesis.

    Returns
    -------
    ndarray, shape (max(sizes) + 1,)
        ``P(N = n)``.
    """
    sizes = np.asarray(sizes, dtype=np.int64)
    if sizes.shape[0] == 0:
        return np.ones(1)
    return np.bincount(sizes, weights=np.asarray(weights, dtype=float))


def extract_estimates(
    weights: np.ndarray,
    hyp_ptr: np.ndarray,
    hyp_idx: np.ndarray,
    means: np.ndarray,
    covs: np.ndarray,
    labels: np.ndarray,
    model_probabilities: np.ndarray | None = None,
) -> list[TrackEstimate]:
    """Estimates of a GLMB density (MAP cardinality, then best hypothesis of it).

    Parameters
    ----------
    weights : ndarray, shape (H,)
        Normalised hypothesis weights.
    hyp_ptr : ndarray of int, shape (H + 1,)
        CSR pointers into ``hyp_idx``.
    hyp_idx : ndarray of int, shape (E,)
        Track indices of each hypothesis.
    means : ndarray, shape (T, n)
    covs : ndarray, shape (T, n, n)
    labels : ndarray of int, shape (T, 2)
    model_probabilities : ndarray, shape (T, M), optional
        Per track, its model probabilities (a multiple-model filter).

    Returns
    -------
    list of TrackEstimate
        Sorted by label.
    """
    weights = np.asarray(weights, dtype=float)
    if weights.shape[0] == 0 or hyp_idx.shape[0] == 0:
        return []
    sizes = np.diff(hyp_ptr)
    cdn = cardinality_distribution(weights, sizes)
    n_map = int(np.argmax(cdn))
    if n_map == 0:
        return []
    masked = np.where(sizes == n_map, weights, -1.0)
    best = int(np.argmax(masked))
    tracks = hyp_idx[hyp_ptr[best] : hyp_ptr[best + 1]]
    # Existence of a label: total weight of hypotheses holding any track with that label.
    label_keys, label_of_track = np.unique(labels, axis=0, return_inverse=True)
    label_of_track = label_of_track.reshape(-1)
    entry_w = np.repeat(weights, sizes)
    existence = np.bincount(label_of_track[hyp_idx], weights=entry_w, minlength=label_keys.shape[0])
    out = [
        TrackEstimate(
            label=(int(labels[t, 0]), int(labels[t, 1])),
            mean=means[t],
            cov=covs[t],
            existence=float(min(1.0, existence[label_of_track[t]])),
            model_probabilities=None if model_probabilities is None else model_probabilities[t],
        )
        for t in tracks
    ]
    out.sort(key=lambda e: e.label)
    return out
