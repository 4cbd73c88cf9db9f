"""Jump-Markov (multiple-model) track densities: the IMM approximation inside the GLMB filter.

Model
-----
Each label carries a discrete motion mode ``m`` (here constant velocity and coordinated
turn) that switches between scans as a Markov chain, ``P(m_k = j | m_{k-1} = i) = Pi[i, j]``.
The exact density of a labelled track is then a mixture whose number of terms grows as
``M^k`` (one per mode history). Carrying the mode in each label's state is the jump-Markov
GLMB of Punchihewa, Vo and Vo ("A Generalized Labeled Multi-Bernoulli Filter for
Maneuvering Targets", FUSION 2016) and the multiple-model LMB of Reuter, Scheel and
Dietmayer ("The Multiple Model Labeled Multi-Bernoulli Filter", FUSION 2015); their
Gaussian-mixture implementations keep (pruned and merged) mixtures per mode.

Approximation used here
-----------------------
Each track component's density is kept as **one Gaussian per mode with a mode
probability** (not a mixture per mode),
``p(x, m) = mu_m N(x; x_m, P_m)``, and the growth is cut by the **IMM interaction** of Blom
and Bar-Shalom ("The Interacting Multiple Model Algorithm for Systems with Markovian
Switching Coefficients", IEEE TAC 33(8), 1988) at every prediction:

1. prediction over ``dt > 0``: the predicted mode probabilities
   ``cbar_j = sum_i Pi[i, j] mu_i``; each mode's mixed initial density is the moment match
   of ``sum_i (Pi[i, j] mu_i / cbar_j) N(x; x_i, P_i)``; each mode's Gaussian is then
   predicted with its own motion model (an EKF for the coordinated turn). With ``dt = 0``
   nothing moves and no mode switches (the density is unchanged);
2. update with a detection ``z``: each mode's Gaussian gets its own Kalman/EKF update and
   likelihood ``q_m(z) = N(z; H x_m, S_m)``; the mode probabilities become
   ``mu_m q_m(z) / q(z)``, and the track's likelihood, which enters the GLMB hypothesis
   weight (``eta(j) = P_S P_D q(z_j) / kappa``), is the **mixture likelihood**
   ``q(z) = sum_m mu_m q_m(z)``; a missed detection leaves the density as predicted
   (``P_D`` does not depend on the state or the mode);
3. gating: a pair is gated when ``z`` is inside the chi-square gate of at least one mode
   with a nonzero probability.

The hypothesis structure (labels, associations, Gibbs truncation) is the filter's own and
is unchanged: only the single-target density inside each component differs. Per label the
recursion is therefore exactly the IMM filter of one target, which the tests check against
:class:`filterpy.kalman.IMMEstimator`. The approximation is IMM's: the mixture of each
mode's predecessors is collapsed to one Gaussian before each prediction (not the exact
``M^k`` mixture).

Estimates report each track's overall moment-matched mean and covariance
(``sum_m mu_m x_m``, ``sum_m mu_m (P_m + (x_m - x)(x_m - x)^T)``) and its mode probabilities.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from . import _motion, kalman
from .kalman import Innovation
from .models import MeasurementModel, MotionModel

__all__ = [
    "JumpMarkovMotion",
    "MixtureInnovation",
    "combine",
    "mixture_innovate",
    "mixture_pair_statistics",
    "mixture_posteriors",
]


def _logsumexp(a: np.ndarray, axis: int, *, keepdims: bool = False) -> np.ndarray:
    """``log sum exp`` along ``axis`` by ``logaddexp`` (a few modes: cheaper than scipy's
    general one); an all ``-inf`` slice gives ``-inf``."""
    out = np.logaddexp.reduce(a, axis=axis)
    return np.expand_dims(out, axis) if keepdims else out


def _stochastic_matrix(name: str, value, n: int | None = None) -> np.ndarray:
    a = np.array(value, dtype=float)
    if a.ndim != 2 or a.shape[0] != a.shape[1] or (n is not None and a.shape[0] != n):
        raise ValueError(f"{name} must be a square matrix ({n} x {n}), got shape {a.shape}")
    if not np.all(np.isfinite(a)) or np.any(a < 0) or np.any(a > 1):
        raise ValueError(f"{name} entries must be in [0, 1]")
    if not np.allclose(a.sum(axis=1), 1.0, rtol=0, atol=1e-9):
        raise ValueError(f"{name} rows must sum to 1, got {a.sum(axis=1)!r}")
    return a


@dataclass(frozen=True)
class JumpMarkovMotion:
    """Several motion models on one state, switching as a Markov chain (the IMM prediction).

    Parameters
    ----------
    models : tuple of MotionModel
        ``M >= 2`` models with the same ``ndim_state`` (a list is accepted).
    transition : ndarray, shape (M, M)
        ``Pi[i, j]``: probability that a track in mode ``i`` at one scan is in mode ``j`` at
        the next; rows sum to 1. It applies per prediction step (per scan with ``dt > 0``),
        whatever ``dt``.
    birth_probabilities : ndarray, shape (M,)
        Mode probabilities of a newborn track; sum to 1.

    Notes
    -----
    Track densities are ``means (T, M, n)``, ``covs (T, M, n, n)`` and mode probabilities
    ``probs (T, M)``. The interaction is one compiled pass over the tracks
    (:func:`tracker._motion.imm_mix`); each model then predicts all tracks at once.
    """

    models: tuple[MotionModel, ...]
    transition: np.ndarray
    birth_probabilities: np.ndarray

    def __post_init__(self) -> None:
        models = tuple(self.models)
        if len(models) < 2 or not all(isinstance(m, MotionModel) for m in models):
            raise ValueError("models must be at least two MotionModel instances")
        if len({m.ndim_state for m in models}) != 1:
            raise ValueError("all models must have the same ndim_state")
        transition = _stochastic_matrix("transition", self.transition, len(models))
        birth = np.array(self.birth_probabilities, dtype=float).reshape(-1)
        if birth.shape[0] != len(models) or not np.all(np.isfinite(birth)) or np.any(birth < 0):
            raise ValueError("birth_probabilities must be M finite probabilities >= 0")
        if abs(float(np.sum(birth)) - 1.0) > 1e-9:
            raise ValueError(f"birth_probabilities must sum to 1, got {birth!r}")
        for a in (transition, birth):
            a.setflags(write=False)
        object.__setattr__(self, "models", models)
        object.__setattr__(self, "transition", transition)
        object.__setattr__(self, "birth_probabilities", birth)

    @property
    def num_models(self) -> int:
        """``M``."""
        return len(self.models)

    @property
    def ndim_state(self) -> int:
        """The common state dimension ``n``."""
        return self.models[0].ndim_state

    def birth_mixture(self, means: np.ndarray, covs: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """Newborn track densities: every mode with the same Gaussian and the birth mode probabilities.

        Parameters
        ----------
        means : ndarray, shape (B, n)
        covs : ndarray, shape (B, n, n)

        Returns
        -------
        means (B, M, n), covs (B, M, n, n), probs (B, M)
        """
        m = self.num_models
        b = means.shape[0]
        return (
            np.repeat(np.asarray(means, dtype=float)[:, None, :], m, axis=1),
            np.repeat(np.asarray(covs, dtype=float)[:, None, :, :], m, axis=1),
            np.broadcast_to(self.birth_probabilities, (b, m)).copy(),
        )

    def predict(
        self, means: np.ndarray, covs: np.ndarray, probs: np.ndarray, dt: float
    ) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """IMM prediction of ``T`` track densities over ``dt`` seconds.

        Parameters
        ----------
        means : ndarray, shape (T, M, n)
        covs : ndarray, shape (T, M, n, n)
        probs : ndarray, shape (T, M)
            Mode probabilities.
        dt : float
            Seconds, >= 0; with 0 the densities are returned unchanged.

        Returns
        -------
        means (T, M, n), covs (T, M, n, n), probs (T, M)
            Each mode's predicted Gaussian and the predicted mode probabilities ``cbar``.
        """
        means = np.ascontiguousarray(means, dtype=float)
        covs = np.ascontiguousarray(covs, dtype=float)
        probs = np.ascontiguousarray(probs, dtype=float)
        if means.shape[0] == 0 or dt == 0.0:
            return means.copy(), covs.copy(), probs.copy()
        mixed_m, mixed_c, cbar = _motion.imm_mix(means, covs, probs, np.ascontiguousarray(self.transition))
        out_m = np.empty_like(mixed_m)
        out_c = np.empty_like(mixed_c)
        for j, model in enumerate(self.models):
            out_m[:, j], out_c[:, j] = kalman.predict(model, mixed_m[:, j], mixed_c[:, j], dt)
        return out_m, out_c, cbar


def combine(means: np.ndarray, covs: np.ndarray, probs: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Moment-matched single Gaussian of each track's mode mixture.

    Parameters
    ----------
    means : ndarray, shape (T, M, n)
    covs : ndarray, shape (T, M, n, n)
    probs : ndarray, shape (T, M)

    Returns
    -------
    mean (T, n), cov (T, n, n)
        ``sum_m mu_m x_m`` and ``sum_m mu_m (P_m + (x_m - x)(x_m - x)^T)``, symmetrised.
    """
    w = probs[:, :, None]
    mean = np.sum(w * means, axis=1)
    d = means - mean[:, None, :]
    cov = np.sum(w[..., None] * (covs + d[:, :, :, None] * d[:, :, None, :]), axis=1)
    return mean, 0.5 * (cov + np.swapaxes(cov, -1, -2))


@dataclass(frozen=True)
class MixtureInnovation:
    """Per-track update quantities of mode-mixture densities.

    Attributes
    ----------
    innovation : Innovation
        Of the ``T * M`` mode Gaussians, row ``t * M + m``.
    log_probs : ndarray, shape (T, M)
        Log mode probabilities (``-inf`` for a mode of probability 0).
    num_models : int
        ``M``.
    """

    innovation: Innovation
    log_probs: np.ndarray
    num_models: int


def mixture_innovate(model: MeasurementModel, means: np.ndarray, covs: np.ndarray, probs: np.ndarray) -> MixtureInnovation:
    """Innovations of every mode of ``T`` mixture densities (see :func:`tracker.kalman.innovate`).

    Parameters
    ----------
    model : MeasurementModel
    means : ndarray, shape (T, M, n)
    covs : ndarray, shape (T, M, n, n)
    probs : ndarray, shape (T, M)

    Returns
    -------
    MixtureInnovation
    """
    t, m, n = means.shape
    innov = kalman.innovate(model, means.reshape(t * m, n), covs.reshape(t * m, n, n))
    with np.errstate(divide="ignore"):
        log_probs = np.log(probs)
    return MixtureInnovation(innovation=innov, log_probs=log_probs, num_models=m)


def mixture_pair_statistics(
    model: MeasurementModel, mi: MixtureInnovation, z: np.ndarray
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Gating distance and mixture log-likelihood of every (track, measurement) pair.

    Parameters
    ----------
    model : MeasurementModel
    mi : MixtureInnovation
        Of ``T`` tracks.
    z : ndarray, shape (Z, m)

    Returns
    -------
    d2 : ndarray, shape (T, Z)
        The smallest squared Mahalanobis distance over the modes of nonzero probability.
    loglik : ndarray, shape (T, Z)
        ``log sum_m mu_m N(z; z_hat_m, S_m)``.
    mode_loglik : ndarray, shape (T, M, Z)
        ``log N(z; z_hat_m, S_m)`` per mode.
    """
    d2_all, ll_all = kalman.pair_statistics(model, mi.innovation, z)
    t, m = mi.log_probs.shape
    d2_all = d2_all.reshape(t, m, -1)
    ll_all = ll_all.reshape(t, m, -1)
    live = np.isfinite(mi.log_probs)[:, :, None]
    d2 = np.min(np.where(live, d2_all, np.inf), axis=1)
    loglik = _logsumexp(mi.log_probs[:, :, None] + ll_all, axis=1)
    return d2, loglik, ll_all


def mixture_posteriors(
    model: MeasurementModel,
    means: np.ndarray,
    mi: MixtureInnovation,
    mode_loglik: np.ndarray,
    z: np.ndarray,
    track_index: np.ndarray,
    meas_index: np.ndarray,
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Posterior mixture densities of the listed (track, measurement) pairs.

    Parameters
    ----------
    model : MeasurementModel
    means : ndarray, shape (T, M, n)
        Predicted mode means.
    mi : MixtureInnovation
        Of the same ``T`` tracks.
    mode_loglik : ndarray, shape (T, M, Z)
        From :func:`mixture_pair_statistics`.
    z : ndarray, shape (Z, m)
    track_index, meas_index : ndarray of int, shape (P,)

    Returns
    -------
    means (P, M, n), covs (P, M, n, n), probs (P, M)
        Each mode's Kalman/EKF posterior and the posterior mode probabilities
        ``mu_m q_m(z) / sum_l mu_l q_l(z)``.
    """
    track_index = np.asarray(track_index, dtype=np.int64)
    meas_index = np.asarray(meas_index, dtype=np.int64)
    t, m, n = means.shape
    p = track_index.shape[0]
    flat_rows = (track_index[:, None] * m + np.arange(m)[None, :]).reshape(-1)
    flat_meas = np.repeat(meas_index, m)
    post_m = kalman.updated_means(model, means.reshape(t * m, n), mi.innovation, z, flat_rows, flat_meas)
    post_c = mi.innovation.cov_post[flat_rows]
    log_w = mi.log_probs[track_index] + mode_loglik[track_index, :, meas_index]
    log_w = log_w - _logsumexp(log_w, axis=1, keepdims=True)
    return post_m.reshape(p, m, n), post_c.reshape(p, m, n, n), np.exp(log_w)
