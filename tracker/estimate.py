"""Track estimates of a GLMB density, per Vo & Vo (TSP 2013, Sec. V-C).

The estimate is the maximum a posteriori cardinality ``N``, then the highest-weight
hypothesis of cardinality ``N``; each of its tracks is reported with its label, mean,
covariance and the existence probability of its label (the total weight of the
hypotheses that hold the label).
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
    mean : ndarray, shape (4,)
        ``[x, vx, y, vy]`` in ENU metres and m/s (read-only).
    cov : ndarray, shape (4, 4)
        Covariance of ``mean`` (read-only).
    existence : float
        Posterior probability that a track with this label exists, in [0, 1].
    """

    label: tuple[int, int]
    mean: np.ndarray
    cov: np.ndarray
    existence: float

    def __post_init__(self) -> None:
        label = tuple(int(v) for v in self.label)
        if len(label) != 2:
            raise ValueError("label must be a pair (birth scan, index)")
        mean = np.array(self.mean, dtype=float).reshape(-1)
        cov = np.array(self.cov, dtype=float)
        if mean.shape != (4,) or cov.shape != (4, 4):
            raise ValueError("mean must have shape (4,) and cov (4, 4)")
        existence = float(self.existence)
        if not 0.0 <= existence <= 1.0 + 1e-9:
            raise ValueError(f"existence must be in [0, 1], got {existence!r}")
        mean.setflags(write=False)
        cov.setflags(write=False)
        object.__setattr__(self, "label", label)
        object.__setattr__(self, "mean", mean)
        object.__setattr__(self, "cov", cov)
        object.__setattr__(self, "existence", min(existence, 1.0))

    @property
    def position(self) -> np.ndarray:
        """``[x, y]``, shape (2,), metres."""
        return self.mean[[0, 2]]

    @property
    def velocity(self) -> np.ndarray:
        """``[vx, vy]``, shape (2,), m/s."""
        return self.mean[[1, 3]]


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
    means : ndarray, shape (T, 4)
    covs : ndarray, shape (T, 4, 4)
    labels : ndarray of int, shape (T, 2)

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
        )
        for t in tracks
    ]
    out.sort(key=lambda e: e.label)
    return out
