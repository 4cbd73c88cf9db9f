"""The delta-GLMB filter with joint prediction and update (Vo, Vo, Hoang, IEEE TSP 65(8), 2017).

Representation
--------------
The filter density is a delta-GLMB: a set of hypotheses, each a set of track components,
with log-weights. Track components live in one table (``means``, ``covs``, ``labels``);
a hypothesis is a sorted list of row indices into that table (CSR: ``hyp_ptr``,
``hyp_idx``). Several hypotheses share a component when they agree on its association
history, so every prediction and Kalman update is computed once per component (and per
measurement) and shared.

One scan (Sec. IV of the paper)
-------------------------------
1. Predict every component over ``dt`` and append the birth terms of this scan; these are
   the rows ``i`` of the joint problem, labelled; births get labels ``(scan, index)``.
2. Per row, the innovation and gain once; per gated (row, measurement) pair the
   log-likelihood. The row costs are, for a surviving component and a birth term
   (``r_B``) respectively:
   ``eta(-1) = 1 - P_S | 1 - r_B``, ``eta(0) = P_S (1 - P_D) | r_B (1 - P_D)``,
   ``eta(j) = P_S P_D q(z_j) / kappa | r_B P_D q_B(z_j) / kappa`` with clutter intensity
   ``kappa = lambda / area``.
3. For each prior hypothesis, a Gibbs chain over its rows plus all birth rows, with a
   sample budget proportional to the square root of its weight; the distinct samples are
   its children, with weight ``w_parent * prod_i eta_i(gamma_i)``.
4. Children holding the same set of components are merged (weights add), weights are
   normalised in the log domain, hypotheses below a threshold are pruned and the rest capped.
5. The component table is rebuilt from the components the kept hypotheses use: a missed
   detection keeps the prediction, a detection takes the pair's posterior.

Motion models
-------------
``GLMBConfig.motion`` picks the track density: ``"cv"`` and ``"ct"`` one Gaussian per
component (constant velocity, or the coordinated-turn EKF with the turn rate as a fifth
state entry); ``"imm"`` a mixture of one Gaussian per motion mode with mode probabilities
(:mod:`tracker.imm`: the IMM approximation of the jump-Markov GLMB). The hypotheses, costs
and Gibbs sampling are the same for all three; with ``"imm"`` a component's likelihood is
its mode mixture's, and the table also holds each component's per-mode Gaussians and mode
probabilities (``_mix_means``, ``_mix_covs``, ``_probs``) besides the moment-matched
``_means`` and ``_covs`` that estimates report. Entries after ``[x, vx, y, vy]`` (the turn
rate) are born with mean 0 and std ``birth_sigma_turn_rate``.
"""

from __future__ import annotations

import math

import numpy as np
from scipy.special import logsumexp
from scipy.stats import chi2

from . import imm, kalman
from ._rows import group_rows
from .birth import AdaptiveBirth, BirthTerms, configured_births
from .config import GLMBConfig
from .estimate import TrackEstimate, cardinality_distribution, extract_estimates
from .gibbs import GibbsProblem, sample
from .imm import JumpMarkovMotion
from .models import (
    ConstantVelocity,
    CoordinatedTurn,
    MeasurementModel,
    MotionModel,
    PositionMeasurement,
    ZeroTurnConstantVelocity,
)

__all__ = ["GLMBFilter", "motion_model"]

_SENTINEL = np.iinfo(np.int64).max


def motion_model(config: GLMBConfig) -> MotionModel | JumpMarkovMotion:
    """The motion model ``config.motion`` names, with the config's parameters.

    Parameters
    ----------
    config : GLMBConfig

    Returns
    -------
    MotionModel or JumpMarkovMotion
        ``"cv"``: ``ConstantVelocity(sigma_accel)``; ``"ct"``:
        ``CoordinatedTurn(sigma_accel, sigma_turn_rate)``; ``"imm"``: a
        :class:`~tracker.imm.JumpMarkovMotion` of
        ``ZeroTurnConstantVelocity(sigma_accel)`` (mode 0) and the coordinated turn (mode 1)
        with ``imm_transition`` and ``imm_birth_probabilities``.
    """
    if config.motion == "cv":
        return ConstantVelocity(config.sigma_accel)
    ct = CoordinatedTurn(config.sigma_accel, config.sigma_turn_rate)
    if config.motion == "ct":
        return ct
    return JumpMarkovMotion(
        models=(ZeroTurnConstantVelocity(config.sigma_accel), ct),
        transition=np.array(config.imm_transition),
        birth_probabilities=np.array(config.imm_birth_probabilities),
    )


def _validate_detections(detections, ndim: int) -> np.ndarray:
    z = np.asarray(detections, dtype=float)
    if z.size == 0:
        return np.zeros((0, ndim))
    if z.ndim != 2 or z.shape[1] != ndim:
        raise ValueError(f"detections must have shape (N, {ndim}), got {z.shape}")
    if not np.all(np.isfinite(z)):
        raise ValueError("detections must be finite")
    return z


class GLMBFilter:
    """Delta-GLMB multi-target filter with joint prediction/update and Gibbs truncation.

    Parameters
    ----------
    config : GLMBConfig
    bounds : tuple of 4 floats
        ``(xmin, ymin, xmax, ymax)`` in ENU metres: the surveillance region over which
        clutter is uniform (clutter intensity ``clutter_rate / area``).
    rng : numpy.random.Generator
        The only source of randomness (Gibbs sampling).
    motion : MotionModel or JumpMarkovMotion, optional
        Defaults to the model ``config.motion`` names (:func:`motion_model`): constant
        velocity with ``config.sigma_accel`` unless configured otherwise. A
        :class:`~tracker.imm.JumpMarkovMotion` makes every track a mode mixture. The state
        has ``[x, vx, y, vy]`` first and may have more entries after them.
    measurement : MeasurementModel, optional
        Defaults to :class:`~tracker.models.PositionMeasurement` with ``config.sigma_meas_m``.

    Examples
    --------
    >>> import numpy as np
    >>> from tracker import GLMBConfig, BirthComponent, GLMBFilter
    >>> cfg = GLMBConfig(births=(BirthComponent(0.0, 0.0),))
    >>> f = GLMBFilter(cfg, bounds=(-1000.0, -1000.0, 1000.0, 1000.0), rng=np.random.default_rng(0))
    >>> estimates = f.step(0.0, np.array([[1.0, 2.0]]))
    """

    def __init__(
        self,
        config: GLMBConfig,
        *,
        bounds: tuple[float, float, float, float],
        rng: np.random.Generator,
        motion: MotionModel | JumpMarkovMotion | None = None,
        measurement: MeasurementModel | None = None,
    ) -> None:
        if not isinstance(config, GLMBConfig):
            raise TypeError("config must be a GLMBConfig")
        if not isinstance(rng, np.random.Generator):
            raise TypeError("rng must be a numpy.random.Generator")
        b = tuple(float(v) for v in bounds)
        if len(b) != 4 or not all(math.isfinite(v) for v in b) or b[2] <= b[0] or b[3] <= b[1]:
            raise ValueError(f"bounds must be finite (xmin, ymin, xmax, ymax) with xmax > xmin, ymax > ymin; got {bounds!r}")
        self.config = config
        self.bounds = b
        self._rng = rng
        self.motion = motion if motion is not None else motion_model(config)
        if not isinstance(self.motion, (MotionModel, JumpMarkovMotion)):
            raise TypeError("motion must be a MotionModel or a JumpMarkovMotion")
        self._jmm = self.motion if isinstance(self.motion, JumpMarkovMotion) else None
        self.measurement = measurement if measurement is not None else PositionMeasurement(config.sigma_meas_m)
        n = self.motion.ndim_state
        if n < 4:
            raise ValueError(f"the motion model's state must start with [x, vx, y, vy], got ndim_state {n}")
        self._extra_std = np.full(n - 4, config.birth_sigma_turn_rate)
        self._area = (b[2] - b[0]) * (b[3] - b[1])
        self._log_kappa = math.log(config.clutter_rate / self._area)
        self._gates: dict[int, float] = {}
        self._births = configured_births(config.births).extended(n, self._extra_std)
        self._adaptive = (
            AdaptiveBirth(
                rate=config.adaptive_birth_rate,
                r_max=config.adaptive_birth_r_max,
                min_r=config.adaptive_birth_min_r,
                sigma_pos_m=config.sigma_meas_m,
                sigma_vel=config.adaptive_birth_sigma_vel,
                max_births=config.max_adaptive_births,
            )
            if config.adaptive_birth
            else None
        )
        self._pending = BirthTerms.empty()
        # Component table and hypotheses (start: one empty hypothesis with weight 1).
        self._means = np.zeros((0, n))
        self._covs = np.zeros((0, n, n))
        self._labels = np.zeros((0, 2), dtype=np.int64)
        self._reset_mixtures()
        self._log_w = np.zeros(1)
        self._hyp_ptr = np.zeros(2, dtype=np.int64)
        self._hyp_idx = np.zeros(0, dtype=np.int64)
        self._time: float | None = None
        self._scan = 0
        self._assoc_prob = np.zeros(0)
        self._estimates: list[TrackEstimate] = []

    # ------------------------------------------------------------------ inspection
    @property
    def scan_index(self) -> int:
        """Number of scans processed so far (the next scan's index)."""
        return self._scan

    @property
    def time(self) -> float | None:
        """Timestamp of the last scan, seconds (None before the first)."""
        return self._time

    @property
    def num_hypotheses(self) -> int:
        """Number of hypotheses of the current density."""
        return int(self._log_w.shape[0])

    @property
    def num_components(self) -> int:
        """Number of distinct track components held by the hypotheses."""
        return int(self._means.shape[0])

    @property
    def weights(self) -> np.ndarray:
        """Normalised hypothesis weights, shape (H,)."""
        return np.exp(self._log_w)

    @property
    def cardinality_pmf(self) -> np.ndarray:
        """Posterior cardinality distribution, shape (N_max + 1,)."""
        return cardinality_distribution(self.weights, np.diff(self._hyp_ptr))

    @property
    def association_probabilities(self) -> np.ndarray:
        """Per detection of the last scan, the probability it was associated with a track, shape (M,)."""
        return self._assoc_prob.copy()

    @property
    def estimates(self) -> list[TrackEstimate]:
        """The estimates of the last scan."""
        return list(self._estimates)

    def existence_probabilities(self) -> dict[tuple[int, int], float]:
        """Existence probability of every label held by some hypothesis."""
        if self._hyp_idx.shape[0] == 0:
            return {}
        keys, inv = np.unique(self._labels, axis=0, return_inverse=True)
        inv = inv.reshape(-1)
        w = np.repeat(self.weights, np.diff(self._hyp_ptr))
        r = np.bincount(inv[self._hyp_idx], weights=w, minlength=keys.shape[0])
        return {(int(k[0]), int(k[1])): float(min(1.0, v)) for k, v in zip(keys, r) if v > 0}

    def hypotheses(self) -> list[tuple[float, list[TrackEstimate]]]:
        """Every hypothesis of the current density, heaviest first.

        For questions the single-hypothesis estimate cannot answer, such as the posterior
        probability that a label follows one target rather than another.

        Returns
        -------
        list of (float, list of TrackEstimate)
            Normalised weight and the hypothesis's tracks, sorted by label; a track's
            ``existence`` is that of its label (as in :attr:`estimates`).
        """
        existence = self.existence_probabilities()
        out = []
        for h, w in enumerate(self.weights):
            tracks = []
            for t in self._hyp_idx[self._hyp_ptr[h] : self._hyp_ptr[h + 1]]:
                label = (int(self._labels[t, 0]), int(self._labels[t, 1]))
                tracks.append(TrackEstimate(label=label, mean=self._means[t], cov=self._covs[t],
                                            existence=existence.get(label, 0.0),
                                            model_probabilities=None if self._probs is None else self._probs[t]))
            tracks.sort(key=lambda e: e.label)
            out.append((float(w), tracks))
        return out

    # ------------------------------------------------------------------ the filter
    def _gate(self, ndim: int) -> float:
        if ndim not in self._gates:
            self._gates[ndim] = float(chi2.ppf(self.config.gate_probability, ndim))
        return self._gates[ndim]

    def step(self, t: float, detections: np.ndarray, *,
             measurement: MeasurementModel | None = None, max_tracks: int | None = None,
             births: BirthTerms | None = None) -> list[TrackEstimate]:
        """Process one scan: joint prediction to ``t`` and update with ``detections``.

        Parameters
        ----------
        t : float
            Scan timestamp, seconds; not earlier than the previous scan's.
        detections : ndarray, shape (N, m)
            Measurements of the scan's model (``N`` may be 0): ENU positions (m) for the
            default position model.
        measurement : MeasurementModel, optional
            This scan's model (e.g. a radar's range-bearing model about its position);
            defaults to the filter's ``measurement``.
        max_tracks : int, optional
            A known bound on the number of objects (e.g. the agents the ground station
            flies): hypotheses with more tracks are dropped after the update, the
            cardinality prior truncated at ``max_tracks`` (kept all if every hypothesis has
            more). None (default): no bound.
        births : BirthTerms, optional
            Further birth terms for this scan only, at the time of the previous scan (they
            are predicted over the scan interval, as measurement-driven births are), after
            the configured and adaptive ones; ``[x, vx, y, vy]`` terms are extended to the
            model's state as configured births are. E.g. the ground station's re-acquisition
            of an agent whose track was lost.

        Returns
        -------
        list of TrackEstimate
            The estimates after the scan, sorted by label.
        """
        # The numbered stages hand flat arrays (the hypotheses in compressed-row layout) to
        # each other; the self-contained ones are module functions below. The whole is tested
        # through the filter against closed forms and exact enumeration.
        t = float(t)
        if not math.isfinite(t):
            raise ValueError("t must be finite")
        if self._time is not None and t < self._time:
            raise ValueError(f"scan time {t} is earlier than the previous scan's {self._time}")
        model = self.measurement if measurement is None else measurement
        if max_tracks is not None and (isinstance(max_tracks, bool) or int(max_tracks) != max_tracks or max_tracks < 0):
            raise ValueError(f"max_tracks must be an integer >= 0 or None, got {max_tracks!r}")
        z = _validate_detections(detections, model.ndim_meas)
        dt = 0.0 if self._time is None else t - self._time
        cfg = self.config
        n_meas = z.shape[0]

        # 1. Prediction of the components and this scan's birth terms.
        rows_state, birth_r, n_surv = self._predict_with(dt, births)
        n_birth = birth_r.shape[0]
        birth_labels = np.stack([np.full(n_birth, self._scan), np.arange(n_birth)], axis=1).astype(np.int64)
        rows_labels = np.concatenate([self._labels, birth_labels])
        n_rows = n_surv + n_birth

        # 2. Per-row innovations, per-pair likelihoods, gating and costs.
        innov, mode_loglik, problem = self._gated_problem(model, rows_state, birth_r, n_surv, z)

        # 3. Gibbs chains: each prior hypothesis's rows plus all birth rows.
        new_ptr, hyp_rows = _chain_rows(self._hyp_ptr, self._hyp_idx, n_surv, n_rows)
        sqrt_w = np.exp(0.5 * (self._log_w - np.max(self._log_w)))
        budgets = np.maximum(1, np.rint(cfg.gibbs_samples * sqrt_w / np.sum(sqrt_w))).astype(np.int64)
        assign, sample_hyp, sample_ptr, cost = sample(problem, new_ptr, hyp_rows, budgets, rng=self._rng)

        keys = _sample_keys(assign, sample_hyp, sample_ptr, hyp_rows, new_ptr, n_meas)

        log_w, groups = _merge_children(self._log_w, sample_hyp, cost, keys)
        if log_w.shape[0] == 0:
            self._reset_empty(t)
            return []

        if max_tracks is not None:
            log_w, groups = _truncate_cardinality(log_w, groups, int(max_tracks))

        # 4. Pruning and capping.
        log_w, groups = _prune(log_w, groups, threshold=cfg.hypothesis_threshold, cap=cfg.max_hypotheses)

        # 5. Rebuild the component table from the components in use, and the detections'
        # association probabilities (for adaptive birth and two-filter use).
        w = self._rebuild(model, rows_state, innov, mode_loglik, z, rows_labels, log_w, groups)

        self._time = t
        self._scan += 1
        self._estimates = extract_estimates(w, self._hyp_ptr, self._hyp_idx, self._means, self._covs, self._labels,
                                            model_probabilities=self._probs)
        return list(self._estimates)

    def _predict_with(self, dt: float, births: BirthTerms | None):
        """:meth:`_predict_rows` with ``births`` added to this scan's pending birth terms only."""
        if births is not None and not isinstance(births, BirthTerms):
            raise TypeError("births must be BirthTerms")
        if births is None or not len(births):
            return self._predict_rows(dt)
        pending = self._pending          # this scan's only: the adaptive ones stay as they are
        extra = births.extended(self.motion.ndim_state, self._extra_std)
        self._pending = BirthTerms.concatenate(pending, extra) if len(pending) else extra
        try:
            return self._predict_rows(dt)
        finally:
            self._pending = pending

    def _gated_problem(self, model, rows_state, birth_r, n_surv: int, z):
        """``(innovations, per-mode log-likelihoods or None, GibbsProblem)`` of the predicted
        rows (``n_surv`` surviving, then the births of existence ``birth_r``) against the
        scan ``z``: the pairs inside the gate and their costs."""
        cfg = self.config
        n_meas, n_rows = z.shape[0], n_surv + birth_r.shape[0]
        mode_loglik = None
        if self._jmm is None:
            innov = kalman.innovate(model, *rows_state)
        else:
            innov = imm.mixture_innovate(model, *rows_state)
        log_exist = np.concatenate([np.full(n_surv, math.log(cfg.p_survival)), np.log(birth_r)])
        log_absent = np.concatenate([np.full(n_surv, math.log1p(-cfg.p_survival)), np.log1p(-birth_r)])
        log_miss = log_exist + math.log1p(-cfg.p_detect)
        if n_meas and n_rows:
            if self._jmm is None:
                d2, loglik = kalman.pair_statistics(model, innov, z)
            else:
                d2, loglik, mode_loglik = imm.mixture_pair_statistics(model, innov, z)
            g_rows, g_meas = np.nonzero(d2 < self._gate(model.ndim_meas))
            # Clutter intensity in measurement space: uniform in ENU times the map's Jacobian.
            log_kappa = self._log_kappa + model.log_clutter_jacobian(z)
            g_val = log_exist[g_rows] + math.log(cfg.p_detect) + loglik[g_rows, g_meas] - log_kappa[g_meas]
        else:
            g_rows = np.zeros(0, dtype=np.int64)
            g_meas = np.zeros(0, dtype=np.int64)
            g_val = np.zeros(0)
        gate_ptr = np.zeros(n_rows + 1, dtype=np.int64)
        np.cumsum(np.bincount(g_rows, minlength=n_rows), out=gate_ptr[1:])
        return innov, mode_loglik, GibbsProblem(log_absent, log_miss, gate_ptr, g_meas, g_val, n_meas)

    def _rebuild(self, model, rows_state, innov, mode_loglik, z, rows_labels, log_w, groups) -> np.ndarray:
        """Keep the hypotheses ``log_w`` (H,) with their ``groups`` (H, max tracks) of
        (row, measurement) ids: the component table of the components in use, the labels,
        the compressed-row hypotheses, each detection's association probability, and the
        next scan's adaptive birth terms. Returns the weights ``exp(log_w)``."""
        n_meas = z.shape[0]
        held = groups != _SENTINEL
        counts = np.sum(held, axis=1)
        flat = groups[held]  # row-major: hypothesis by hypothesis, ascending ids
        uid, new_idx = np.unique(flat, return_inverse=True)
        new_idx = new_idx.reshape(-1).astype(np.int64)
        rows = uid // (n_meas + 1)
        meas = uid % (n_meas + 1) - 1  # -1: missed
        self._set_components(model, rows_state, innov, mode_loglik, z, rows, meas)
        self._labels = rows_labels[rows]
        self._log_w = log_w
        self._hyp_ptr = np.zeros(log_w.shape[0] + 1, dtype=np.int64)
        np.cumsum(counts, out=self._hyp_ptr[1:])
        self._hyp_idx = new_idx
        w = np.exp(log_w)
        self._assoc_prob = _association_probability(w, counts, meas[new_idx], n_meas)
        if self._adaptive is not None:
            birth_xy, birth_cov = model.birth_positions(z)
            self._pending = self._adaptive.propose(birth_xy, self._assoc_prob, covariances=birth_cov).extended(
                self.motion.ndim_state, self._extra_std)
        return w

    def condition(self, fixes: dict[tuple[int, int], np.ndarray], *, sigma_m: float) -> list[TrackEstimate]:
        """Update given tracks with direct position measurements, after a scan.

        Extra information on the tracks of the last scan: e.g. an agent's own telemetry
        position, matched to the agent's track. Every component of a listed label, in
        every hypothesis, takes the Kalman (or per-mode IMM) update with its position
        ``z`` and noise ``sigma_m^2 I``; every hypothesis's weight is multiplied by the
        likelihoods of its components of the listed labels, and, for a listed label it
        does not hold, by the likelihood at the edge of the gate
        (``chi2_2(gate_probability)``), so hypotheses in which the track took another
        object's detections lose weight against those in which it follows ``z``.

        Parameters
        ----------
        fixes : dict of (int, int) -> array_like of shape (2,)
            Label to position (ENU m) at the last scan's time; labels the filter does not
            hold are ignored.
        sigma_m : float
            Noise standard deviation of the positions, m per axis, > 0.

        Returns
        -------
        list of TrackEstimate
            The estimates after the update, sorted by label (also :attr:`estimates`).
        """
        if not (isinstance(sigma_m, (int, float)) and math.isfinite(sigma_m) and sigma_m > 0):
            raise ValueError(f"sigma_m must be finite and > 0, got {sigma_m!r}")
        keys = [(int(k[0]), int(k[1])) for k in fixes]
        if not keys or self._means.shape[0] == 0:
            return list(self._estimates)
        z = np.array([np.asarray(fixes[k], dtype=float).reshape(2) for k in fixes])
        if not np.all(np.isfinite(z)):
            raise ValueError("fix positions must be finite")
        index = {k: i for i, k in enumerate(keys)}
        comp_fix = np.array([index.get((int(a), int(b)), -1) for a, b in self._labels], dtype=np.int64)
        rows = np.flatnonzero(comp_fix >= 0)
        if rows.shape[0] == 0:
            return list(self._estimates)
        meas = comp_fix[rows]
        local = np.arange(rows.shape[0])
        model = PositionMeasurement(float(sigma_m))
        if self._jmm is None:
            innov = kalman.innovate(model, self._means[rows], self._covs[rows])
            _, loglik = kalman.pair_statistics(model, innov, z)
            self._means[rows] = kalman.updated_means(model, self._means[rows], innov, z, local, meas)
            self._covs[rows] = innov.cov_post
            log_norm = innov.log_norm
        else:
            mi = imm.mixture_innovate(model, self._mix_means[rows], self._mix_covs[rows], self._probs[rows])
            _, loglik, mode_ll = imm.mixture_pair_statistics(model, mi, z)
            post = imm.mixture_posteriors(model, self._mix_means[rows], mi, mode_ll, z, local, meas)
            self._mix_means[rows], self._mix_covs[rows], self._probs[rows] = post
            self._means[rows], self._covs[rows] = imm.combine(*post)
            log_norm = np.min(mi.innovation.log_norm.reshape(rows.shape[0], -1), axis=1)
        comp_ll = np.zeros(self._means.shape[0])
        comp_ll[rows] = loglik[local, meas]
        floor = np.full(len(keys), np.inf)
        np.minimum.at(floor, meas, log_norm - 0.5 * self._gate(2))
        floor[~np.isfinite(floor)] = 0.0       # a label no component holds: no information
        counts = np.diff(self._hyp_ptr)
        hyp_of_entry = np.repeat(np.arange(counts.shape[0]), counts)
        present = np.zeros((counts.shape[0], len(keys)), dtype=bool)
        entry_fix = comp_fix[self._hyp_idx]
        held = entry_fix >= 0
        present[hyp_of_entry[held], entry_fix[held]] = True
        self._reweight(comp_ll, present, floor)
        return list(self._estimates)

    def constrain_speed(self, speed_mps: float, *, sigma_mps: float, min_speed_mps: float) -> list[TrackEstimate]:
        """Tell every track, after a scan, that its object flies at a known speed.

        For objects of known constant speed (fixed-wing aircraft at cruise, no wind): each
        component's density ``p(x)`` becomes ``p(x) g(x)`` normalised, with
        ``g(x) = exp(-(|v| - speed)^2 / (2 sigma^2))``, by the extended Kalman update of
        the pseudo-measurement ``|v| = speed`` (``|v| = sqrt(vx^2 + vy^2)`` linearised at the
        component's mean; ``S = H P H^T + sigma^2``). Each hypothesis's weight is multiplied,
        per component, by ``exp(-(|v_mean| - speed)^2 / (2 S))``: the likelihood of the
        component's speed relative to that of a component at exactly ``speed``, so a
        hypothesis in which an aircraft's track slowed down to follow a slow object's
        detections loses weight against one in which it keeps flying. A component slower
        than ``min_speed_mps`` (a newborn track, whose heading is unknown) is left as it is.

        Parameters
        ----------
        speed_mps : float
            The objects' speed, m/s, > 0.
        sigma_mps : float
            Its spread (wind, speed changes), m/s, > 0.
        min_speed_mps : float
            Components with a slower mean velocity are not constrained, m/s, >= 0.

        Returns
        -------
        list of TrackEstimate
            The estimates after the update, sorted by label (also :attr:`estimates`).
        """
        for name, value in (("speed_mps", speed_mps), ("sigma_mps", sigma_mps)):
            if not (isinstance(value, (int, float)) and math.isfinite(value) and value > 0):
                raise ValueError(f"{name} must be finite and > 0, got {value!r}")
        if not (isinstance(min_speed_mps, (int, float)) and math.isfinite(min_speed_mps) and min_speed_mps >= 0):
            raise ValueError(f"min_speed_mps must be finite and >= 0, got {min_speed_mps!r}")
        if self._means.shape[0] == 0:
            return list(self._estimates)
        if self._jmm is None:
            self._means, self._covs, comp_log = _speed_update(self._means, self._covs, float(speed_mps),
                                                             float(sigma_mps), float(min_speed_mps))
        else:
            c, m, n = self._mix_means.shape
            mm, mc, mode_log = _speed_update(self._mix_means.reshape(c * m, n), self._mix_covs.reshape(c * m, n, n),
                                             float(speed_mps), float(sigma_mps), float(min_speed_mps))
            with np.errstate(divide="ignore"):
                log_p = np.log(self._probs) + mode_log.reshape(c, m)
            comp_log = logsumexp(log_p, axis=1)
            self._mix_means, self._mix_covs = mm.reshape(c, m, n), mc.reshape(c, m, n, n)
            self._probs = np.exp(log_p - comp_log[:, None])
            self._means, self._covs = imm.combine(self._mix_means, self._mix_covs, self._probs)
        self._reweight(comp_log, np.zeros((self.num_hypotheses, 0), dtype=bool), np.zeros(0))
        return list(self._estimates)

    def _reweight(self, comp_log: np.ndarray, present: np.ndarray, absent_log: np.ndarray) -> None:
        """Multiply every hypothesis's weight by its components' factors ``comp_log`` (C,),
        and by ``absent_log[f]`` for each ``f`` where ``present[h, f]`` is False; sort the
        hypotheses heaviest first again and refresh the estimates."""
        counts = np.diff(self._hyp_ptr)
        n_hyp = counts.shape[0]
        hyp_of_entry = np.repeat(np.arange(n_hyp), counts)
        log_w = self._log_w + np.bincount(hyp_of_entry, weights=comp_log[self._hyp_idx], minlength=n_hyp)
        if absent_log.shape[0]:
            log_w = log_w + (~present).astype(float) @ absent_log
        order = np.argsort(-log_w, kind="stable")
        sizes = counts[order]
        new_ptr = np.zeros(n_hyp + 1, dtype=np.int64)
        np.cumsum(sizes, out=new_ptr[1:])
        entries = np.arange(new_ptr[-1]) - np.repeat(new_ptr[:-1], sizes) + np.repeat(self._hyp_ptr[order], sizes)
        self._hyp_idx = self._hyp_idx[entries]
        self._hyp_ptr = new_ptr
        self._log_w = log_w[order] - logsumexp(log_w)
        self._estimates = extract_estimates(np.exp(self._log_w), self._hyp_ptr, self._hyp_idx, self._means, self._covs,
                                            self._labels, model_probabilities=self._probs)

    def _predict_rows(self, dt: float):
        """Stage 1 of :meth:`step`: the surviving components predicted over ``dt`` and this
        scan's birth terms after them. Returns ``(rows_state, birth_r, n_surv)``:
        ``rows_state`` is ``(means, covs)`` of every row, or the per-mode mixtures
        ``(means, covs, probabilities)`` under a jump-Markov model."""
        if self._jmm is not None:
            return self._predict_mixtures(dt)
        means_s, covs_s = kalman.predict(self.motion, self._means, self._covs, dt)
        births = self._births
        if len(self._pending):
            pm, pc = kalman.predict(self.motion, self._pending.means, self._pending.covs, dt)
            births = BirthTerms.concatenate(births, BirthTerms(pm, pc, self._pending.r))
        if len(births):
            return (np.concatenate([means_s, births.means]), np.concatenate([covs_s, births.covs])), births.r, \
                means_s.shape[0]
        return (means_s, covs_s), births.r, means_s.shape[0]

    def _set_components(self, model, rows_state, innov, mode_loglik, z, rows, meas) -> None:
        """Stage 5 of :meth:`step`: the component table from the rows in use, ``rows`` with
        their measurement ``meas`` (-1: missed), updated where detected."""
        detected = meas >= 0
        if self._jmm is None:
            rows_means, rows_covs = rows_state
            means_new = rows_means[rows].copy()
            covs_new = rows_covs[rows].copy()
            if np.any(detected):
                means_new[detected] = kalman.updated_means(model, rows_means, innov, z, rows[detected], meas[detected])
                covs_new[detected] = innov.cov_post[rows[detected]]
            self._means, self._covs = means_new, covs_new
            return
        mix_m, mix_c, mix_p = (a[rows].copy() for a in rows_state)
        if np.any(detected):
            post = imm.mixture_posteriors(model, rows_state[0], innov, mode_loglik, z, rows[detected], meas[detected])
            mix_m[detected], mix_c[detected], mix_p[detected] = post
        self._mix_means, self._mix_covs, self._probs = mix_m, mix_c, mix_p
        self._means, self._covs = imm.combine(mix_m, mix_c, mix_p)

    def _reset_mixtures(self) -> None:
        """Empty per-mode tables of a multiple-model filter (None for a single model)."""
        if self._jmm is None:
            self._mix_means = self._mix_covs = self._probs = None
            return
        n, m = self._jmm.ndim_state, self._jmm.num_models
        self._mix_means = np.zeros((0, m, n))
        self._mix_covs = np.zeros((0, m, n, n))
        self._probs = np.zeros((0, m))

    def _predict_mixtures(self, dt: float) -> tuple[tuple[np.ndarray, np.ndarray, np.ndarray], np.ndarray, int]:
        """Stage 1 of a multiple-model filter: the components' IMM prediction, then this
        scan's birth terms as mode mixtures (the pending adaptive ones predicted over ``dt``).

        Returns ``((means (R, M, n), covs (R, M, n, n), probs (R, M)), birth r (B,), surviving rows)``.
        """
        jm = self._jmm
        parts = [jm.predict(self._mix_means, self._mix_covs, self._probs, dt)]
        n_surv = parts[0][0].shape[0]
        birth_r = [self._births.r]
        parts.append(jm.birth_mixture(self._births.means, self._births.covs))
        if len(self._pending):
            pending = jm.birth_mixture(self._pending.means, self._pending.covs)
            parts.append(jm.predict(*pending, dt))
            birth_r.append(self._pending.r)
        rows = tuple(np.concatenate([p[i] for p in parts]) for i in range(3))
        return rows, np.concatenate(birth_r), n_surv

    def _reset_empty(self, t: float) -> None:
        n = self.motion.ndim_state
        self._means = np.zeros((0, n))
        self._covs = np.zeros((0, n, n))
        self._labels = np.zeros((0, 2), dtype=np.int64)
        self._reset_mixtures()
        self._log_w = np.zeros(1)
        self._hyp_ptr = np.zeros(2, dtype=np.int64)
        self._hyp_idx = np.zeros(0, dtype=np.int64)
        self._assoc_prob = np.zeros(0)
        self._time = t
        self._scan += 1
        self._estimates = []


# -- stages of GLMBFilter.step ------------------------------------------------------------
def _speed_update(means, covs, speed: float, sigma: float, min_speed: float):
    """The pseudo-measurement ``|v| = speed`` (noise ``sigma``) on ``C`` Gaussians over
    ``[x, vx, y, vy, ...]``: ``(means (C, n), covs (C, n, n), log factors (C,))``, the
    factor ``-(|v_mean| - speed)^2 / (2 S)`` (0 for components slower than ``min_speed``)."""
    means = np.array(means, dtype=float)
    covs = np.array(covs, dtype=float)
    c, n = means.shape
    vel = means[:, [1, 3]]
    r = np.hypot(vel[:, 0], vel[:, 1])
    on = r >= max(min_speed, 1e-6)
    log_f = np.zeros(c)
    if not np.any(on):
        return means, covs, log_f
    h = np.zeros((int(np.sum(on)), n))
    h[:, 1] = vel[on, 0] / r[on]
    h[:, 3] = vel[on, 1] / r[on]
    p = covs[on]
    ph = np.einsum("cij,cj->ci", p, h)                       # P H^T, (C', n)
    s = np.einsum("ci,ci->c", h, ph) + sigma**2              # (C',)
    k = ph / s[:, None]
    resid = speed - r[on]
    means[on] = means[on] + k * resid[:, None]
    i_kh = np.eye(n)[None] - k[:, :, None] * h[:, None, :]
    post = i_kh @ p @ np.swapaxes(i_kh, -1, -2) + sigma**2 * k[:, :, None] * k[:, None, :]
    covs[on] = 0.5 * (post + np.swapaxes(post, -1, -2))
    log_f[on] = -0.5 * resid**2 / s
    return means, covs, log_f


def _truncate_cardinality(log_w, groups, max_tracks: int) -> tuple[np.ndarray, np.ndarray]:
    """The hypotheses holding at most ``max_tracks`` components, renormalised; all of
    them if none does. Returns ``(log_w, groups)``."""
    keep = np.sum(groups != _SENTINEL, axis=1) <= max_tracks
    if np.all(keep) or not np.any(keep):
        return log_w, groups
    log_w = log_w[keep]
    return log_w - logsumexp(log_w), groups[keep]


def _chain_rows(hyp_ptr, hyp_idx, n_surv: int, n_rows: int) -> tuple[np.ndarray, np.ndarray]:
    """Rows of each Gibbs chain in compressed-row layout: every prior hypothesis's
    surviving rows followed by all birth rows ``n_surv .. n_rows - 1``.

    Returns ``(new_ptr (H + 1,), hyp_rows)``, chain ``h`` being
    ``hyp_rows[new_ptr[h]:new_ptr[h + 1]]``.
    """
    n_hyp = hyp_ptr.shape[0] - 1
    n_birth = n_rows - n_surv
    sizes = np.diff(hyp_ptr)
    new_ptr = hyp_ptr + np.arange(n_hyp + 1) * n_birth
    hyp_rows = np.empty(int(new_ptr[-1]), dtype=np.int64)
    hyp_of_entry = np.repeat(np.arange(n_hyp), sizes)
    pos_in_hyp = np.arange(hyp_idx.shape[0]) - hyp_ptr[hyp_of_entry]
    hyp_rows[new_ptr[hyp_of_entry] + pos_in_hyp] = hyp_idx
    if n_birth:
        birth_pos = (new_ptr[:-1] + sizes)[:, None] + np.arange(n_birth)[None, :]
        hyp_rows[birth_pos.reshape(-1)] = np.tile(np.arange(n_surv, n_rows), n_hyp)
    return new_ptr, hyp_rows


def _sample_keys(assign, sample_hyp, sample_ptr, hyp_rows, new_ptr, n_meas: int) -> np.ndarray:
    """Each Gibbs sample's child components as sorted ids, one row per sample, padded with
    the sentinel: ``row * (M + 1) + association`` (association 0 = missed), the rows a
    sample leaves absent dropped."""
    n_samples = sample_hyp.shape[0]
    sample_of_entry = np.repeat(np.arange(n_samples), np.diff(sample_ptr))
    slot = np.arange(assign.shape[0]) - sample_ptr[sample_of_entry]
    entry_rows = hyp_rows[new_ptr[sample_hyp[sample_of_entry]] + slot]
    ids = np.where(assign >= 0, entry_rows * (n_meas + 1) + assign, _SENTINEL)
    width = int(np.max(np.diff(new_ptr))) if new_ptr.shape[0] > 1 else 0
    keys = np.full((n_samples, max(width, 1)), _SENTINEL, dtype=np.int64)
    keys[sample_of_entry, slot] = ids
    keys.sort(axis=1)
    present = keys != _SENTINEL
    n_cols = max(1, int(np.max(np.sum(present, axis=1))) if n_samples else 0)
    return keys[:, :n_cols]


def _merge_children(prior_log_w, sample_hyp, cost, keys) -> tuple[np.ndarray, np.ndarray]:
    """Child hypotheses: the distinct samples of each parent, weighted by the parent's
    weight and the sample's cost, then children with equal component sets merged (weights
    summed) and normalised; returns ``(log_w (C,), groups (C, K))``, empty when no child
    has a finite weight."""
    parent_keys = np.concatenate([sample_hyp[:, None], keys], axis=1)
    _, first = group_rows(parent_keys)
    child_log_w = prior_log_w[sample_hyp[first]] + cost[first]
    child_keys = keys[first]
    finite = np.isfinite(child_log_w)
    child_log_w, child_keys = child_log_w[finite], child_keys[finite]
    if child_log_w.shape[0] == 0:
        return child_log_w, child_keys
    group_of, group_first = group_rows(child_keys)
    order = np.argsort(group_of, kind="stable")
    starts = np.flatnonzero(np.r_[True, np.diff(group_of[order]) != 0])
    log_w = np.logaddexp.reduceat(child_log_w[order], starts)
    return log_w - logsumexp(log_w), child_keys[group_first]


def _prune(log_w, groups, *, threshold: float, cap: int) -> tuple[np.ndarray, np.ndarray]:
    """Hypotheses with weight at least ``threshold`` (0: all; the best one if none), at most
    ``cap`` of them, heaviest first and renormalised; returns ``(log_w, groups)``."""
    keep = np.flatnonzero(log_w >= math.log(threshold)) if threshold > 0 else np.arange(log_w.shape[0])
    if keep.shape[0] == 0:
        keep = np.array([int(np.argmax(log_w))])
    if keep.shape[0] > cap:
        top = np.argpartition(-log_w[keep], cap - 1)[:cap]
        keep = keep[top]
    keep = keep[np.argsort(-log_w[keep], kind="stable")]
    return log_w[keep] - logsumexp(log_w[keep]), groups[keep]


def _association_probability(w, counts, entry_meas, n_meas: int) -> np.ndarray:
    """Probability (M,) that each detection is associated with some track: the weight of
    the hypotheses that use it (``entry_meas``: each hypothesis entry's detection, -1 for a
    miss; ``counts``: entries per hypothesis)."""
    entry_w = np.repeat(w, counts)
    used = entry_meas >= 0
    return np.minimum(1.0, np.bincount(entry_meas[used], weights=entry_w[used], minlength=n_meas))
