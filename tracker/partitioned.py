"""A partitioned delta-GLMB filter: independent clusters of labels, each its own GLMB.

One joint GLMB with a cap of ``max_hypotheses`` cannot hold hundreds of objects: the
number of hypotheses needed grows with the product of every object's uncertainty, so the
cap truncates objects away (500 targets: about 12 lost on every scan). Objects far apart
do not interact, and their joint density is the product of their own. This filter keeps
that product explicitly (Beard, Vo and Vo, "A solution for large-scale multi-object
tracking", IEEE TSP 68, 2020): the labels are grouped into clusters, each cluster holds a
GLMB of its labels with its own hypothesis budget, and the whole density is the product.

One scan
--------
1. Predict every component and add this scan's birth terms (configured, adaptive), as the
   joint filter does (:class:`tracker.glmb.GLMBFilter`); gate every row against the scan.
2. Group (:func:`tracker.partition.interaction_groups`): labels and birth terms that gate
   one detection belong together this scan (only then does the update not factor), and
   labels of one cluster stay together while their gates overlap. A cluster whose labels
   fall into several groups is split, each group taking the cluster's marginal on its
   labels (exact for the marginals; what the product then drops is the correlation
   between the parts, which is small once they no longer compete for detections). A
   component held by hypotheses of total weight below ``min_link_weight`` links nothing
   and may take only its own group's detections. Groups holding
   labels of several clusters take the product of their marginals (capped at
   ``max_hypotheses``). Labels are kept through both.
3. Every group's hypotheses get Gibbs chains over their rows plus the group's birth
   terms (one sampler call for all groups, their rows and detections being disjoint),
   with a sample budget per group (``samples_per_row`` times its rows, at most
   ``gibbs_samples``).
4. Children are merged, normalised, pruned (the partition's ``hypothesis_threshold``) and
   capped (``max_hypotheses``) per group; the component table is rebuilt as in the joint filter.
5. Clusters whose expected number of objects is below ``min_cluster_existence`` are
   dropped (a birth term no detection confirmed, a track long unseen).

Estimates are per cluster: its maximum a posteriori cardinality, then its heaviest
hypothesis of that cardinality (:mod:`tracker.estimate`'s rule, cluster by cluster).

Where it equals the joint filter: labels as the joint filter gives them (birth scan, index
among the scan's birth terms), and on objects that never interact (no shared gate) the
same tracks with the same means and covariances, their existence within the joint
sampler's truncation (tested). Where they interact, the two differ by what each
truncates: 50 targets, OSPA 10.38 against 10.33 m; at 200 and more the joint filter's one
cap loses targets and this one does not (``swarm-gcs bench large``).
Single-Gaussian motion models only (``"cv"``, ``"ct"``); the multiple-model ``"imm"``
is not supported here.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
from scipy.spatial import cKDTree
from scipy.stats import chi2

from . import kalman
from ._rows import group_rows
from .birth import AdaptiveBirth, BirthTerms, configured_births
from .config import GLMBConfig
from .estimate import TrackEstimate
from .gibbs import GibbsProblem, sample
from .glmb import _association_probability, _sample_keys, motion_model
from .models import MeasurementModel, MotionModel, PositionMeasurement
from .partition import concatenated_runs, interaction_groups, marginalise, product, segment_logsumexp

__all__ = ["PartitionConfig", "PartitionedGLMBFilter"]

_SENTINEL = np.iinfo(np.int64).max


@dataclass(frozen=True)
class PartitionConfig:
    """The partitioned filter's own parameters (the rest are the :class:`GLMBConfig`'s).

    Parameters
    ----------
    samples_per_row : int
        Gibbs samples of a cluster per row of its problem (its tracks' components and
        birth terms), at most ``GLMBConfig.gibbs_samples``; >= 1.
    min_cluster_existence : float
        Clusters whose expected number of objects falls below this after a scan are
        dropped, in [0, 1).
    min_link_weight : float
        A track component held by hypotheses of less total weight than this does not join
        clusters at a scan, and takes only detections of its own cluster, in [0, 1).
    hypothesis_threshold : float
        A cluster's hypotheses whose weight within the cluster falls below this are pruned,
        in [0, 1); it takes the place of ``GLMBConfig.hypothesis_threshold``. A cluster's
        weights are not the joint density's (a joint hypothesis's weight is the product of
        one per cluster), and with the joint filter's 1e-15 the clusters of 1,000 targets
        held 37,000 hypotheses of little weight: 1e-5 gave 33,000, 13 % less time per scan
        and a better estimate there (OSPA 10.16 against 10.34 m, |card| 3.9 against 5.9),
        and within the seeds' spread at 50 targets (4 seeds: 10.38 against 10.32 m).
    keep_gate_probability : float
        Labels of one cluster stay in it while their components' gates of this probability
        mass overlap (discs in the position plane), in (0, 1). The 0.9999 of the detection
        gate made clusters too large at 1,000 targets (46 clusters; OSPA 10.64 m against
        10.34 m with 0.9).
    """

    samples_per_row: int = 50
    min_cluster_existence: float = 1e-3
    min_link_weight: float = 1e-3
    hypothesis_threshold: float = 1e-5
    keep_gate_probability: float = 0.9

    def __post_init__(self) -> None:
        if isinstance(self.samples_per_row, bool) or not isinstance(self.samples_per_row, int) or self.samples_per_row < 1:
            raise ValueError(f"samples_per_row must be an integer >= 1, got {self.samples_per_row!r}")
        if not (isinstance(self.min_cluster_existence, (int, float)) and 0.0 <= self.min_cluster_existence < 1.0):
            raise ValueError(f"min_cluster_existence must be in [0, 1), got {self.min_cluster_existence!r}")
        if not (isinstance(self.min_link_weight, (int, float)) and 0.0 <= self.min_link_weight < 1.0):
            raise ValueError(f"min_link_weight must be in [0, 1), got {self.min_link_weight!r}")
        if not (isinstance(self.hypothesis_threshold, (int, float)) and 0.0 <= self.hypothesis_threshold < 1.0):
            raise ValueError(f"hypothesis_threshold must be in [0, 1), got {self.hypothesis_threshold!r}")
        if not (isinstance(self.keep_gate_probability, (int, float)) and 0.0 < self.keep_gate_probability < 1.0):
            raise ValueError(f"keep_gate_probability must be in (0, 1), got {self.keep_gate_probability!r}")


class PartitionedGLMBFilter:
    """Delta-GLMB filter as a product of independent clusters (module docstring).

    Parameters
    ----------
    config : GLMBConfig
        As for :class:`tracker.glmb.GLMBFilter`; ``max_hypotheses`` and the Gibbs budget
        apply per cluster, and the pruning threshold is ``partition.hypothesis_threshold``.
    bounds : tuple of 4 floats
        ``(xmin, ymin, xmax, ymax)`` in ENU metres: the surveillance region (uniform clutter).
    rng : numpy.random.Generator
    partition : PartitionConfig, optional
    motion : MotionModel, optional
        Defaults to the model ``config.motion`` names; ``"imm"`` is refused.
    measurement : MeasurementModel, optional
        Defaults to :class:`~tracker.models.PositionMeasurement` with ``config.sigma_meas_m``.
    """

    def __init__(self, config: GLMBConfig, *, bounds: tuple[float, float, float, float], rng: np.random.Generator,
                 partition: PartitionConfig | None = None, motion: MotionModel | None = None,
                 measurement: MeasurementModel | None = None) -> None:
        if not isinstance(config, GLMBConfig):
            raise TypeError("config must be a GLMBConfig")
        if not isinstance(rng, np.random.Generator):
            raise TypeError("rng must be a numpy.random.Generator")
        if motion is None:
            if config.motion == "imm":
                raise ValueError("the partitioned filter takes single-Gaussian motion models (\"cv\", \"ct\"), not \"imm\"")
            motion = motion_model(config)
        if not isinstance(motion, MotionModel):
            raise TypeError("motion must be a MotionModel (the partitioned filter has no multiple-model tracks)")
        b = tuple(float(v) for v in bounds)
        if len(b) != 4 or not all(math.isfinite(v) for v in b) or b[2] <= b[0] or b[3] <= b[1]:
            raise ValueError(f"bounds must be finite (xmin, ymin, xmax, ymax) with xmax > xmin, ymax > ymin; got {bounds!r}")
        self.config = config
        self.partition = partition if partition is not None else PartitionConfig()
        if not isinstance(self.partition, PartitionConfig):
            raise TypeError("partition must be a PartitionConfig")
        self.bounds = b
        self.motion = motion
        self.measurement = measurement if measurement is not None else PositionMeasurement(config.sigma_meas_m)
        self._rng = rng
        n = motion.ndim_state
        self._extra_std = np.full(n - 4, config.birth_sigma_turn_rate)
        self._keep_gate = float(chi2.ppf(self.partition.keep_gate_probability, 2))
        self._log_kappa = math.log(config.clutter_rate / ((b[2] - b[0]) * (b[3] - b[1])))
        self._births = configured_births(config.births).extended(n, self._extra_std)
        self._adaptive = AdaptiveBirth(
            rate=config.adaptive_birth_rate, r_max=config.adaptive_birth_r_max, min_r=config.adaptive_birth_min_r,
            sigma_pos_m=config.sigma_meas_m, sigma_vel=config.adaptive_birth_sigma_vel,
            max_births=config.max_adaptive_births) if config.adaptive_birth else None
        self._pending = BirthTerms.empty()
        self._means = np.zeros((0, n))
        self._covs = np.zeros((0, n, n))
        self._labels = np.zeros((0, 2), dtype=np.int64)
        self._comp_cluster = np.zeros(0, dtype=np.int64)
        # Hypotheses of every cluster, sorted by cluster then weight; weights normalised per cluster.
        self._log_w = np.zeros(0)
        self._hyp_cluster = np.zeros(0, dtype=np.int64)
        self._hyp_ptr = np.zeros(1, dtype=np.int64)
        self._hyp_idx = np.zeros(0, dtype=np.int64)
        self._n_clusters = 0
        self._time: float | None = None
        self._scan = 0
        self._assoc_prob = np.zeros(0)
        self._estimates: list[TrackEstimate] = []

    # ------------------------------------------------------------------ inspection
    @property
    def scan_index(self) -> int:
        """Number of scans processed so far."""
        return self._scan

    @property
    def time(self) -> float | None:
        """Timestamp of the last scan, seconds (None before the first)."""
        return self._time

    @property
    def num_clusters(self) -> int:
        """Number of clusters of the density."""
        return self._n_clusters

    @property
    def num_hypotheses(self) -> int:
        """Hypotheses of all clusters together (the joint density has their product)."""
        return int(self._log_w.shape[0])

    @property
    def num_components(self) -> int:
        """Distinct track components held by the hypotheses."""
        return int(self._means.shape[0])

    @property
    def estimates(self) -> list[TrackEstimate]:
        """The estimates of the last scan."""
        return list(self._estimates)

    @property
    def association_probabilities(self) -> np.ndarray:
        """Per detection of the last scan, the probability it was associated with a track, shape (M,)."""
        return self._assoc_prob.copy()

    @property
    def cluster_sizes(self) -> np.ndarray:
        """Labels per cluster, shape (K,)."""
        if self._labels.shape[0] == 0:
            return np.zeros(self._n_clusters, dtype=np.int64)
        keys = np.unique(self._comp_cluster * (1 << 40) + _label_key(self._labels))
        return np.bincount(keys >> 40, minlength=self._n_clusters)

    def cluster_labels(self) -> list[list[tuple[int, int]]]:
        """The labels of each cluster, sorted (clusters in their internal order)."""
        out: list[set] = [set() for _ in range(self._n_clusters)]
        for k, (a, b) in zip(self._comp_cluster, self._labels):
            out[int(k)].add((int(a), int(b)))
        return [sorted(c) for c in out]

    @property
    def cardinality_pmf(self) -> np.ndarray:
        """Posterior cardinality distribution of the whole density, shape (N_max + 1,): the
        convolution of the clusters' own."""
        pmf = np.ones(1)
        sizes = np.diff(self._hyp_ptr)
        w = np.exp(self._log_w)
        for k in range(self._n_clusters):
            mine = self._hyp_cluster == k
            pmf = np.convolve(pmf, np.bincount(sizes[mine], weights=w[mine]))
        return pmf

    @property
    def cardinality_mean(self) -> float:
        """Expected number of objects."""
        return float(np.sum(np.exp(self._log_w) * np.diff(self._hyp_ptr)))

    def existence_probabilities(self) -> dict[tuple[int, int], float]:
        """Existence probability of every label held by some hypothesis."""
        keys, r, _ = self._existence()
        return {(int(k[0]), int(k[1])): float(min(1.0, v)) for k, v in zip(keys, r) if v > 0}

    def _existence(self):
        """``(labels (L, 2), existence (L,), label index of each component (C,))``."""
        if self._hyp_idx.shape[0] == 0:
            return np.zeros((0, 2), dtype=np.int64), np.zeros(0), np.zeros(0, dtype=np.int64)
        keys, first, inv = np.unique(_label_key(self._labels), return_index=True, return_inverse=True)
        w = np.repeat(np.exp(self._log_w), np.diff(self._hyp_ptr))
        return self._labels[first], np.bincount(inv[self._hyp_idx], weights=w, minlength=keys.shape[0]), inv

    # ------------------------------------------------------------------ the filter
    def step(self, t: float, detections: np.ndarray, *, measurement: MeasurementModel | None = None) -> list[TrackEstimate]:
        """Process one scan.

        Parameters
        ----------
        t : float
            Scan timestamp, seconds; not earlier than the previous scan's.
        detections : ndarray of shape (N, m)
            Measurements of the scan's model (ENU positions, m, for the default model).
        measurement : MeasurementModel, optional
            This scan's model; defaults to the filter's.

        Returns
        -------
        list of TrackEstimate
            Sorted by label.
        """
        t = float(t)
        if not math.isfinite(t):
            raise ValueError("t must be finite")
        if self._time is not None and t < self._time:
            raise ValueError(f"scan time {t} is earlier than the previous scan's {self._time}")
        model = self.measurement if measurement is None else measurement
        z = np.asarray(detections, dtype=float)
        z = np.zeros((0, model.ndim_meas)) if z.size == 0 else z
        if z.ndim != 2 or z.shape[1] != model.ndim_meas:
            raise ValueError(f"detections must have shape (N, {model.ndim_meas}), got {z.shape}")
        if not np.all(np.isfinite(z)):
            raise ValueError("detections must be finite")
        dt = 0.0 if self._time is None else t - self._time
        cfg = self.config
        n_meas = z.shape[0]

        # 1. Prediction, birth terms, gating.
        means, covs, birth_r, n_surv = self._predict_rows(dt)
        n_rows = means.shape[0]
        n_birth = n_rows - n_surv
        rows_labels = np.concatenate([self._labels, np.stack([np.full(n_birth, self._scan), np.arange(n_birth)],
                                                             axis=1).astype(np.int64)])
        innov = kalman.innovate(model, means, covs)
        p_rows, p_meas, p_loglik = _gated_pairs(model, innov, z, float(chi2.ppf(cfg.gate_probability, model.ndim_meas)))

        # 2. Groups of this scan, and each group's prior: marginals of the clusters it
        # takes labels from, multiplied.
        comp_group, birth_group, (p_rows, p_meas, p_loglik) = self._groups(means, covs, n_birth, n_meas,
                                                                          p_rows, p_meas, p_loglik)
        prior = self._group_priors(comp_group, birth_group)
        p_log_w, p_group, p_ptr, p_idx, comp_group, birth_group, n_groups = prior

        # 3. Gibbs chains: a group's hypotheses over their rows and the group's birth rows.
        problem = self._problem(model, z, birth_r, n_surv, p_rows, p_meas, p_loglik)
        chain_ptr, chain_rows = _chain_rows(p_group, p_ptr, p_idx, birth_group, n_surv, n_groups)
        budgets = self._budgets(p_log_w, p_group, comp_group, birth_group, n_groups)
        assign, sample_hyp, sample_ptr, cost = sample(problem, chain_ptr, chain_rows, budgets, rng=self._rng)
        keys = _sample_keys(assign, sample_hyp, sample_ptr, chain_rows, chain_ptr, n_meas)

        # 4. Children merged, normalised, pruned and capped per group.
        log_w, group, children = _merge_children(p_log_w, p_group, sample_hyp, cost, keys, n_groups)
        log_w, group, children = _prune(log_w, group, children, n_groups, threshold=self.partition.hypothesis_threshold,
                                        cap=cfg.max_hypotheses)

        # 5. The component table of the kept children; clusters renumbered, the negligible dropped.
        self._rebuild(model, means, covs, innov, z, rows_labels, log_w, group, children, n_groups)
        self._time = t
        self._scan += 1
        self._estimates = self._extract()
        return list(self._estimates)

    def _groups(self, means, covs, n_birth: int, n_meas: int, p_rows, p_meas, p_loglik):
        """This scan's groups: ``(group of each component (C,), of each birth term (B,),
        the gated pairs a group may use (rows, detections, log-likelihoods))``."""
        n_surv = self._means.shape[0]
        label_keys, label_of_comp = np.unique(_label_key(self._labels), return_inverse=True)
        n_labels = label_keys.shape[0]
        node_of_row = np.concatenate([label_of_comp, n_labels + np.arange(n_birth)]).astype(np.int64)
        # Components held by hypotheses of negligible total weight do not join clusters (one
        # that followed the other target through a crossing would keep the two together for
        # as long as the threshold keeps it); they may take only their own group's detections.
        comp_w = np.bincount(self._hyp_idx, weights=np.repeat(np.exp(self._log_w), np.diff(self._hyp_ptr)),
                             minlength=n_surv)
        strong_comp = comp_w >= self.partition.min_link_weight
        strong = np.concatenate([strong_comp, np.ones(n_birth, dtype=bool)])[p_rows]
        # A cluster is split only where its labels' gates no longer overlap: splitting it as
        # soon as they take no detection in common (a missed scan) lost accuracy (50 targets,
        # 4 seeds: OSPA 10.58 against 10.32 m, the joint filter's 10.33).
        links = self._overlapping(means, covs, strong_comp, label_of_comp)
        node_group = interaction_groups(node_of_row, p_rows[strong], p_meas[strong], n_labels + n_birth, links=links)
        if not np.all(strong):
            meas_group = np.full(n_meas, -1, dtype=np.int64)
            meas_group[p_meas[strong]] = node_group[node_of_row[p_rows[strong]]]
            own = strong | (meas_group[p_meas] == node_group[node_of_row[p_rows]])
            p_rows, p_meas, p_loglik = p_rows[own], p_meas[own], p_loglik[own]
        return node_group[label_of_comp], node_group[n_labels:], (p_rows, p_meas, p_loglik)

    def _problem(self, model, z, birth_r, n_surv: int, p_rows, p_meas, p_loglik) -> GibbsProblem:
        """The association costs of every row (``n_surv`` tracks, then births of existence
        ``birth_r``), as in the joint filter, over the gated pairs."""
        cfg = self.config
        n_rows, n_meas = n_surv + birth_r.shape[0], z.shape[0]
        log_exist = np.concatenate([np.full(n_surv, math.log(cfg.p_survival)), np.log(birth_r)])
        log_absent = np.concatenate([np.full(n_surv, math.log1p(-cfg.p_survival)), np.log1p(-birth_r)])
        log_miss = log_exist + math.log1p(-cfg.p_detect)
        log_kappa = self._log_kappa + model.log_clutter_jacobian(z) if n_meas else np.zeros(0)
        g_val = log_exist[p_rows] + math.log(cfg.p_detect) + p_loglik - (log_kappa[p_meas] if n_meas else 0.0)
        gate_ptr = np.zeros(n_rows + 1, dtype=np.int64)
        np.cumsum(np.bincount(p_rows, minlength=n_rows), out=gate_ptr[1:])
        return GibbsProblem(log_absent, log_miss, gate_ptr, p_meas, g_val, n_meas)

    def _overlapping(self, means, covs, strong, label_of_comp):
        """Pairs of labels of one cluster whose strong components' gate discs overlap, shape
        (L, 2), or None: discs in the position plane of the mass ``keep_gate_probability``
        of the predicted position plus ``sigma_meas_m`` (whatever the scan's model)."""
        idx = np.flatnonzero(strong)
        if idx.shape[0] < 2:
            return None
        pos_cov = covs[idx][:, [0, 2]][:, :, [0, 2]]
        radius = np.sqrt(self._keep_gate * (_largest_eigenvalue(pos_cov) + self.config.sigma_meas_m ** 2))
        xy = means[idx][:, [0, 2]]
        pairs = cKDTree(xy).query_pairs(2.0 * float(np.quantile(radius, 0.95)), output_type="ndarray")
        if pairs.shape[0] == 0:
            return None
        a, b = idx[pairs[:, 0]], idx[pairs[:, 1]]
        d = np.hypot(*(xy[pairs[:, 0]] - xy[pairs[:, 1]]).T)
        keep = (self._comp_cluster[a] == self._comp_cluster[b]) & (d <= radius[pairs[:, 0]] + radius[pairs[:, 1]])
        return np.stack([label_of_comp[a[keep]], label_of_comp[b[keep]]], axis=1)

    def _predict_rows(self, dt: float):
        """Predicted components then this scan's birth terms: ``(means, covs, birth r, n_surv)``."""
        means_s, covs_s = kalman.predict(self.motion, self._means, self._covs, dt)
        births = self._births
        if len(self._pending):
            pm, pc = kalman.predict(self.motion, self._pending.means, self._pending.covs, dt)
            births = BirthTerms.concatenate(births, BirthTerms(pm, pc, self._pending.r))
        return (np.concatenate([means_s, births.means]), np.concatenate([covs_s, births.covs]), births.r,
                means_s.shape[0])

    def _group_priors(self, comp_group: np.ndarray, birth_group: np.ndarray):
        """The prior GLMB of every group of this scan, from the clusters' hypotheses.

        ``comp_group`` (C,): the group of each component (its label's); ``birth_group`` (B,):
        each birth term's. Returns ``(log_w, group, ptr, idx, birth_group, G)``: the
        hypotheses sorted by group (a group with only birth terms has the one empty
        hypothesis), groups renumbered ``0 .. G - 1``.
        """
        used = np.unique(np.concatenate([comp_group, birth_group]))
        renumber = np.full(int(used.max()) + 1 if used.shape[0] else 0, -1, dtype=np.int64)
        renumber[used] = np.arange(used.shape[0])
        comp_group = renumber[comp_group]
        birth_group = renumber[birth_group]
        n_groups = used.shape[0]
        if self._hyp_idx.shape[0] == 0 and self._means.shape[0] == 0:
            return (np.zeros(n_groups), np.arange(n_groups, dtype=np.int64), np.zeros(n_groups + 1, dtype=np.int64),
                    np.zeros(0, dtype=np.int64), comp_group, birth_group, n_groups)
        # Parts: (cluster, group) pairs of the components' labels, consecutive per cluster.
        part_key = self._comp_cluster * n_groups + comp_group
        part_keys, comp_part = np.unique(part_key, return_inverse=True)
        comp_part = comp_part.reshape(-1)
        part_cluster, part_group = np.divmod(part_keys, n_groups)
        # A cluster whose hypotheses hold no component (only "no object") has no part; the
        # filter never keeps one (step 5 drops it), so every cluster has at least one.
        m_part, m_log_w, m_ptr, m_idx = marginalise(self._log_w, self._hyp_cluster, self._hyp_ptr, self._hyp_idx,
                                                     comp_part, part_cluster)
        parts_of_group = np.bincount(part_group, minlength=n_groups)
        m_sizes = np.diff(m_ptr)
        # Groups made of one part take its marginal as it is; the rest multiply theirs.
        keep = (parts_of_group[part_group] == 1)[m_part]
        sel = np.flatnonzero(keep)
        out_w, out_g = [m_log_w[sel]], [part_group[m_part[sel]]]
        out_sizes, out_idx = [m_sizes[sel]], [concatenated_runs(m_idx, m_ptr, sel, m_sizes[sel])]
        part_start = np.searchsorted(m_part, np.arange(part_group.shape[0] + 1))
        for g in np.flatnonzero(parts_of_group > 1):
            factors = []
            for f in np.flatnonzero(part_group == g):
                hs = np.arange(part_start[f], part_start[f + 1])
                sub_ptr = np.zeros(hs.shape[0] + 1, dtype=np.int64)
                np.cumsum(m_sizes[hs], out=sub_ptr[1:])
                factors.append((m_log_w[hs], sub_ptr, concatenated_runs(m_idx, m_ptr, hs, m_sizes[hs])))
            lw, g_ptr, g_idx = product(factors, cap=self.config.max_hypotheses)
            out_w.append(lw)
            out_g.append(np.full(lw.shape[0], g, dtype=np.int64))
            out_sizes.append(np.diff(g_ptr))
            out_idx.append(g_idx)
        # Groups with no part (birth terms only): one empty hypothesis of weight 1.
        empty = np.flatnonzero(parts_of_group == 0)
        out_w.append(np.zeros(empty.shape[0]))
        out_g.append(empty.astype(np.int64))
        out_sizes.append(np.zeros(empty.shape[0], dtype=np.int64))
        log_w = np.concatenate(out_w)
        group = np.concatenate(out_g)
        idx = np.concatenate(out_idx)
        ptr = np.zeros(log_w.shape[0] + 1, dtype=np.int64)
        np.cumsum(np.concatenate(out_sizes), out=ptr[1:])
        order = np.lexsort((-log_w, group))
        log_w, group, ptr, idx = _reorder(log_w, group, ptr, idx, order)
        return log_w, group, ptr, idx, comp_group, birth_group, n_groups

    def _budgets(self, log_w, group, comp_group, birth_group, n_groups: int) -> np.ndarray:
        """Gibbs samples per prior hypothesis: the group's budget (``samples_per_row`` per
        row of its problem, at most ``gibbs_samples``) shared by the square roots of the
        hypotheses' weights, as in the joint filter."""
        distinct = np.bincount(comp_group, minlength=n_groups)
        rows = distinct + np.bincount(birth_group, minlength=n_groups)
        total = np.minimum(self.config.gibbs_samples, self.partition.samples_per_row * np.maximum(rows, 1))
        top = np.full(n_groups, -np.inf)
        np.maximum.at(top, group, log_w)
        sqrt_w = np.exp(0.5 * (log_w - top[group]))
        share = sqrt_w / np.bincount(group, weights=sqrt_w, minlength=n_groups)[group]
        return np.maximum(1, np.rint(total[group] * share)).astype(np.int64)

    def _rebuild(self, model, means, covs, innov, z, rows_labels, log_w, group, children, n_groups: int) -> None:
        """The kept hypotheses as the new density; clusters whose expected number of objects
        is below ``min_cluster_existence`` (or 0: no component) are dropped."""
        n_meas = z.shape[0]
        held = children != _SENTINEL
        counts = np.sum(held, axis=1)
        w = np.exp(log_w)
        expected = np.bincount(group, weights=w * counts, minlength=n_groups)
        alive = expected > max(self.partition.min_cluster_existence, 0.0)
        alive &= np.bincount(group, weights=counts, minlength=n_groups) > 0
        keep = alive[group]
        log_w, group, children, counts, held = log_w[keep], group[keep], children[keep], counts[keep], held[keep]
        renumber = np.cumsum(alive) - 1
        group = renumber[group]
        flat = children[held]
        uid, new_idx = np.unique(flat, return_inverse=True)
        new_idx = new_idx.reshape(-1).astype(np.int64)
        rows = uid // (n_meas + 1)
        meas = uid % (n_meas + 1) - 1
        detected = meas >= 0
        means_new = means[rows].copy()
        covs_new = covs[rows].copy()
        if np.any(detected):
            covs_new[detected] = innov.cov_post[rows[detected]]
            means_new[detected] = kalman.updated_means(model, means, innov, z, rows[detected], meas[detected])
        self._means, self._covs = means_new, covs_new
        self._labels = rows_labels[rows]
        entry_group = np.repeat(group, counts)
        comp_cluster = np.zeros(uid.shape[0], dtype=np.int64)
        comp_cluster[new_idx] = entry_group
        self._comp_cluster = comp_cluster
        self._log_w = log_w
        self._hyp_cluster = group
        self._hyp_ptr = np.zeros(log_w.shape[0] + 1, dtype=np.int64)
        np.cumsum(counts, out=self._hyp_ptr[1:])
        self._hyp_idx = new_idx
        self._n_clusters = int(np.sum(alive))
        self._assoc_prob = _association_probability(np.exp(log_w), counts, meas[new_idx], n_meas)
        if self._adaptive is not None:
            birth_xy, birth_cov = model.birth_positions(z)
            self._pending = self._adaptive.propose(birth_xy, self._assoc_prob, covariances=birth_cov).extended(
                self.motion.ndim_state, self._extra_std)

    def _extract(self) -> list[TrackEstimate]:
        """Per cluster, its MAP cardinality and its heaviest hypothesis of that cardinality."""
        if self._hyp_idx.shape[0] == 0:
            return []
        sizes = np.diff(self._hyp_ptr)
        w = np.exp(self._log_w)
        n_max = int(sizes.max()) + 1
        cdn = np.bincount(self._hyp_cluster * n_max + sizes, weights=w, minlength=self._n_clusters * n_max)
        n_map = np.argmax(cdn.reshape(self._n_clusters, n_max), axis=1)
        masked = np.where(sizes == n_map[self._hyp_cluster], w, -1.0)
        order = np.lexsort((-masked, self._hyp_cluster))
        first = order[np.r_[True, self._hyp_cluster[order][1:] != self._hyp_cluster[order][:-1]]]
        best = first[n_map[self._hyp_cluster[first]] > 0]
        _, r, label_index = self._existence()
        out = []
        for h in best:
            for c in self._hyp_idx[self._hyp_ptr[h]:self._hyp_ptr[h + 1]]:
                out.append(TrackEstimate(label=(int(self._labels[c, 0]), int(self._labels[c, 1])), mean=self._means[c],
                                         cov=self._covs[c], existence=float(min(1.0, r[label_index[c]]))))
        out.sort(key=lambda e: e.label)
        return out


# -- stages of PartitionedGLMBFilter.step ---------------------------------------------------
def _label_key(labels: np.ndarray) -> np.ndarray:
    """One int64 per label ``(scan, index)``, ordered as the labels (index below 2^20)."""
    return labels[:, 0].astype(np.int64) * (1 << 20) + labels[:, 1]


def _largest_eigenvalue(cov2: np.ndarray) -> np.ndarray:
    """Largest eigenvalue of each symmetric 2 x 2 matrix, shape (R,)."""
    a, b, d = cov2[:, 0, 0], cov2[:, 0, 1], cov2[:, 1, 1]
    return 0.5 * (a + d) + np.sqrt(0.25 * (a - d) ** 2 + b * b)


def _gated_pairs(model: MeasurementModel, innov: kalman.Innovation, z: np.ndarray, gate: float):
    """The (row, detection) pairs inside the gate, sorted by row then detection, with their
    log-likelihoods: ``(rows (P,), meas (P,), loglik (P,))``. Position measurements are
    pre-gated through a k-d tree on the detections (each row's gate is inside a disc of
    radius ``sqrt(gate * largest eigenvalue of S)``), so the work grows with the pairs, not
    rows x detections."""
    n_rows, n_meas = innov.z_hat.shape[0], z.shape[0]
    empty = np.zeros(0, dtype=np.int64)
    if n_rows == 0 or n_meas == 0:
        return empty, empty, np.zeros(0)
    if isinstance(model, PositionMeasurement) and n_rows * n_meas > 4096:
        s = innov.chol @ np.swapaxes(innov.chol, -1, -2)
        radius = np.sqrt(gate * _largest_eigenvalue(s)) * (1.0 + 1e-9)
        # Most rows at once with one radius (that of the 90th percentile row), the few with
        # wider gates (long-coasting tracks) one by one; the exact gate below keeps each
        # row's own.
        common = float(np.quantile(radius, 0.9))
        tree = cKDTree(z)
        pairs = cKDTree(innov.z_hat).sparse_distance_matrix(tree, common, output_type="ndarray")
        rows_parts, meas_parts = [pairs["i"].astype(np.int64)], [pairs["j"].astype(np.int64)]
        wide = np.flatnonzero(radius > common)
        if wide.shape[0]:
            hits = tree.query_ball_point(innov.z_hat[wide], radius[wide])
            for r, h in zip(wide, hits):
                # The common radius's pairs of this row are found again here: take them once.
                rows_parts.append(np.full(len(h), r, dtype=np.int64))
                meas_parts.append(np.asarray(h, dtype=np.int64))
            keep_common = ~np.isin(rows_parts[0], wide)
            rows_parts[0], meas_parts[0] = rows_parts[0][keep_common], meas_parts[0][keep_common]
        rows = np.concatenate(rows_parts)
        meas = np.concatenate(meas_parts)
        order = np.lexsort((meas, rows))
        rows, meas = rows[order], meas[order]
    else:
        rows, meas = (a.reshape(-1) for a in np.meshgrid(np.arange(n_rows), np.arange(n_meas), indexing="ij"))
    nu = model.residual(z[meas], innov.z_hat[rows])
    white = np.einsum("pij,pj->pi", innov.whitener[rows], nu)
    d2 = np.einsum("pi,pi->p", white, white)
    inside = d2 < gate
    rows, meas, d2 = rows[inside], meas[inside], d2[inside]
    return rows, meas, innov.log_norm[rows] - 0.5 * d2


def _reorder(log_w, group, ptr, idx, order):
    """Hypotheses ``(log_w, group, compressed rows)`` taken in ``order``."""
    sizes = np.diff(ptr)[order]
    new_ptr = np.zeros(order.shape[0] + 1, dtype=np.int64)
    np.cumsum(sizes, out=new_ptr[1:])
    take = np.repeat(ptr[:-1][order], sizes) + (np.arange(int(new_ptr[-1])) - np.repeat(new_ptr[:-1], sizes))
    return log_w[order], group[order], new_ptr, idx[take]


def _chain_rows(group, ptr, idx, birth_group, n_surv: int, n_groups: int):
    """Rows of each Gibbs chain: a hypothesis's components, then its group's birth rows
    (``n_surv + b`` for birth term ``b``); compressed rows ``(chain_ptr, chain_rows)``."""
    births_by_group = np.argsort(birth_group, kind="stable")
    b_count = np.bincount(birth_group, minlength=n_groups)
    b_ptr = np.zeros(n_groups + 1, dtype=np.int64)
    np.cumsum(b_count, out=b_ptr[1:])
    sizes = np.diff(ptr)
    extra = b_count[group]
    chain_ptr = np.zeros(group.shape[0] + 1, dtype=np.int64)
    np.cumsum(sizes + extra, out=chain_ptr[1:])
    rows = np.empty(int(chain_ptr[-1]), dtype=np.int64)
    own = np.repeat(chain_ptr[:-1], sizes) + (np.arange(idx.shape[0]) - np.repeat(ptr[:-1], sizes))
    rows[own] = idx
    n_extra = int(extra.sum())
    slot = np.arange(n_extra) - np.repeat(np.cumsum(extra) - extra, extra)
    at = np.repeat(chain_ptr[:-1] + sizes, extra) + slot
    rows[at] = n_surv + births_by_group[np.repeat(b_ptr[group], extra) + slot]
    return chain_ptr, rows


def _merge_children(prior_log_w, prior_group, sample_hyp, cost, keys, n_groups: int):
    """Distinct children per parent, weighted ``w_parent * prod eta``, equal component sets of
    one group merged, normalised per group: ``(log_w, group, children (C, K) padded ids)``."""
    parent_keys = np.concatenate([sample_hyp[:, None], keys], axis=1)
    _, first = group_rows(parent_keys)
    child_log_w = prior_log_w[sample_hyp[first]] + cost[first]
    child_group = prior_group[sample_hyp[first]]
    child_keys = keys[first]
    finite = np.isfinite(child_log_w)
    child_log_w, child_group, child_keys = child_log_w[finite], child_group[finite], child_keys[finite]
    set_of, set_first = group_rows(np.concatenate([child_group[:, None], child_keys], axis=1))
    log_w = segment_logsumexp(child_log_w, set_of, set_first.shape[0])
    group = child_group[set_first]
    log_w = log_w - segment_logsumexp(log_w, group, n_groups)[group]
    return log_w, group, child_keys[set_first]


def _prune(log_w, group, children, n_groups: int, *, threshold: float, cap: int):
    """Per group: hypotheses of weight at least ``threshold`` (the best one always), at most
    ``cap``, heaviest first, renormalised; sorted by group."""
    order = np.lexsort((-log_w, group))
    log_w, group, children = log_w[order], group[order], children[order]
    starts = np.flatnonzero(np.r_[True, group[1:] != group[:-1]])
    rank = np.arange(group.shape[0]) - np.repeat(starts, np.diff(np.r_[starts, group.shape[0]]))
    keep = rank < cap
    if threshold > 0:
        keep &= (log_w >= math.log(threshold)) | (rank == 0)
    log_w, group, children = log_w[keep], group[keep], children[keep]
    log_w = log_w - segment_logsumexp(log_w, group, n_groups)[group]
    return log_w, group, children
