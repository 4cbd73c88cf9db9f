"""Multi-object distances: OSPA (Schuhmacher, Vo, Vo, TSP 2008) and OSPA(2) for tracks.

OSPA of order ``p`` with cut-off ``c`` between finite sets ``X`` (m points) and ``Y``
(n points), ``m <= n``::

    d(X, Y) = ( (1/n) * ( min_pi sum_i d_c(x_i, y_pi(i))^p + c^p (n - m) ) )^(1/p)

with ``d_c(x, y) = min(c, |x - y|)``; 0 when both sets are empty, ``c`` when exactly one is.
Its localisation and cardinality components are ``((1/n) sum d_c^p)^(1/p)`` and
``((1/n) c^p (n - m))^(1/p)``; they combine as ``d^p = loc^p + card^p`` (they add only
for ``p = 1``).

OSPA(2) (Beard, Vo, Vo, "OSPA(2): Using the OSPA metric to evaluate multi-target
tracking performance", 2017/2020) is OSPA between sets of *tracks*, with the base distance
between two tracks ``x, y`` over a window being the time average, over the scans where at
least one of them exists, of the OSPA distance (cut-off ``c``) between the singleton or
empty sets ``{x(t)}`` and ``{y(t)}``: ``min(c, |x(t) - y(t)|)`` when both exist, ``c``
when only one does. Tracks are arrays over a common scan grid, NaN where absent.

:class:`TrackingScore` scores one tracker over a run, scan by scan: OSPA per scan, OSPA(2)
over a sliding window of scans, and both cardinalities (the offline runner's and the live
report's figures against a simulator's truth), and CLEAR MOT's identity switches: how
often a true object is matched to another track than before (a swap of labels, or a
track lost and born again under a new one).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from scipy.optimize import linear_sum_assignment

__all__ = [
    "CrossSwapCounter",
    "OSPAComponents",
    "TrackingScore",
    "ospa",
    "ospa_components",
    "track_distance_matrix",
    "ospa2",
    "tracks_from_estimates",
]


@dataclass(frozen=True)
class OSPAComponents:
    """OSPA and its parts.

    Attributes
    ----------
    distance : float
        The OSPA distance (units of the points).
    localisation : float
        Localisation component.
    cardinality : float
        Cardinality component. ``distance**p == localisation**p + cardinality**p``.
    """

    distance: float
    localisation: float
    cardinality: float


def _check(c: float, p: float) -> None:
    if not (np.isfinite(c) and c > 0):
        raise ValueError(f"c must be finite and > 0, got {c!r}")
    if not (np.isfinite(p) and p >= 1):
        raise ValueError(f"p must be finite and >= 1, got {p!r}")


def _ospa_from_cost(cost_cp: np.ndarray, m: int, n: int, c: float, p: float) -> OSPAComponents:
    """OSPA from the (m, n) matrix of cut-off distances raised to ``p`` (m <= n)."""
    if n == 0:
        return OSPAComponents(0.0, 0.0, 0.0)
    if m == 0:
        return OSPAComponents(float(c), 0.0, float(c))
    rows, cols = linear_sum_assignment(cost_cp)
    loc_p = float(np.sum(cost_cp[rows, cols])) / n
    card_p = (c**p) * (n - m) / n
    return OSPAComponents(
        distance=float((loc_p + card_p) ** (1.0 / p)),
        localisation=float(loc_p ** (1.0 / p)),
        cardinality=float(card_p ** (1.0 / p)),
    )


def ospa_components(X: np.ndarray, Y: np.ndarray, *, c: float, p: float = 1.0) -> OSPAComponents:
    """OSPA distance between two point sets, with its localisation and cardinality parts.

    Parameters
    ----------
    X : ndarray, shape (m, d)
    Y : ndarray, shape (n, d)
        Points of the same dimension ``d`` (any ``m``, ``n`` including 0).
    c : float
        Cut-off, > 0 (units of the points).
    p : float
        Order, >= 1.

    Returns
    -------
    OSPAComponents
    """
    _check(c, p)
    X = np.asarray(X, dtype=float)
    Y = np.asarray(Y, dtype=float)
    X = X.reshape(X.shape[0], -1) if X.size else np.zeros((0, Y.shape[1] if Y.ndim == 2 else 1))
    Y = Y.reshape(Y.shape[0], -1) if Y.size else np.zeros((0, X.shape[1]))
    if X.shape[0] > Y.shape[0]:
        X, Y = Y, X
    m, n = X.shape[0], Y.shape[0]
    if m and X.shape[1] != Y.shape[1]:
        raise ValueError("X and Y must have the same point dimension")
    if m == 0:
        return _ospa_from_cost(np.zeros((0, n)), 0, n, c, p)
    dist = np.sqrt(np.sum((X[:, None, :] - Y[None, :, :]) ** 2, axis=2))
    return _ospa_from_cost(np.minimum(dist, c) ** p, m, n, c, p)


def ospa(X: np.ndarray, Y: np.ndarray, *, c: float, p: float = 1.0) -> float:
    """OSPA distance between point sets ``X`` (m, d) and ``Y`` (n, d); see :func:`ospa_components`."""
    return ospa_components(X, Y, c=c, p=p).distance


def track_distance_matrix(X: np.ndarray, Y: np.ndarray, *, c: float, weights: np.ndarray | None = None) -> np.ndarray:
    """OSPA(2) base distances between every pair of tracks.

    Parameters
    ----------
    X : ndarray, shape (m, K, d)
    Y : ndarray, shape (n, K, d)
        Tracks on a common grid of ``K`` scans; NaN (in any coordinate) where absent.
    c : float
        Cut-off, > 0.
    weights : ndarray, shape (K,), optional
        Non-negative time weights (default uniform).

    Returns
    -------
    ndarray, shape (m, n)
        ``sum_t w_t d_t / sum_t w_t`` over scans where either track exists (0 if neither
        ever does), with ``d_t = min(c, |x(t) - y(t)|)`` if both exist, ``c`` if one does.
    """
    X = np.asarray(X, dtype=float)
    Y = np.asarray(Y, dtype=float)
    k_count = X.shape[1] if X.ndim == 3 else Y.shape[1]
    w = np.ones(k_count) if weights is None else np.asarray(weights, dtype=float)
    if w.shape != (k_count,) or np.any(w < 0):
        raise ValueError("weights must be non-negative with shape (K,)")
    px = np.all(np.isfinite(X), axis=2)  # (m, K)
    py = np.all(np.isfinite(Y), axis=2)
    Xf = np.where(px[..., None], X, 0.0)
    Yf = np.where(py[..., None], Y, 0.0)
    dist = np.sqrt(np.sum((Xf[:, None] - Yf[None, :]) ** 2, axis=3))  # (m, n, K)
    both = px[:, None, :] & py[None, :, :]
    either = px[:, None, :] | py[None, :, :]
    d_t = np.where(both, np.minimum(dist, c), np.where(either, c, 0.0))
    num = np.sum(d_t * w, axis=2)
    den = np.sum(either * w, axis=2)
    return np.where(den > 0, num / np.where(den > 0, den, 1.0), 0.0)


def ospa2(
    X: np.ndarray, Y: np.ndarray, *, c: float, p: float = 1.0, weights: np.ndarray | None = None
) -> OSPAComponents:
    """OSPA(2) distance between two sets of tracks over a window.

    Parameters
    ----------
    X : ndarray, shape (m, K, d)
    Y : ndarray, shape (n, K, d)
        Tracks on the window's ``K`` scans, NaN where absent. Tracks absent over the whole
        window still count as elements of the sets; drop them first if that is not meant.
    c : float
        Cut-off, > 0.
    p : float
        Order, >= 1.
    weights : ndarray, shape (K,), optional
        Time weights of the base distance.

    Returns
    -------
    OSPAComponents
    """
    _check(c, p)
    X = np.asarray(X, dtype=float)
    Y = np.asarray(Y, dtype=float)
    if X.shape[0] > Y.shape[0]:
        X, Y = Y, X
    m, n = X.shape[0], Y.shape[0]
    if m == 0:
        return _ospa_from_cost(np.zeros((0, n)), 0, n, c, p)
    base = track_distance_matrix(X, Y, c=c, weights=weights)
    return _ospa_from_cost(np.minimum(base, c) ** p, m, n, c, p)


def tracks_from_estimates(estimates_per_scan, *, dims: tuple[int, ...] = (0, 2)) -> tuple[list[tuple[int, int]], np.ndarray]:
    """Arrange per-scan estimates as tracks (by label) for :func:`ospa2`.

    Parameters
    ----------
    estimates_per_scan : sequence of sequences of TrackEstimate
        ``K`` scans.
    dims : tuple of int
        State coordinates to keep (default the position ``(x, y)``).

    Returns
    -------
    labels : list of (int, int)
        Sorted labels, one per track.
    tracks : ndarray, shape (len(labels), K, len(dims))
        NaN where a label is not estimated.
    """
    labels = sorted({e.label for scan in estimates_per_scan for e in scan})
    index = {lab: i for i, lab in enumerate(labels)}
    out = np.full((len(labels), len(estimates_per_scan), len(dims)), np.nan)
    for k, scan in enumerate(estimates_per_scan):
        for e in scan:
            out[index[e.label], k] = e.mean[list(dims)]
    return labels, out


class TrackingScore:
    """OSPA (per scan) and OSPA(2) (sliding window) of one tracker against truth.

    Parameters
    ----------
    c, p : float
        Cut-off (m) and order (the paper's evaluation: c = 100 m, p = 1).
    window : int
        Scans per OSPA(2) window.
    """

    def __init__(self, *, c: float = 100.0, p: float = 1.0, window: int = 10) -> None:
        self.c, self.p, self.window = c, p, window
        self.t: list[float] = []
        self.ospa: list[float] = []
        self.ospa2: list[float] = []
        self.n_est: list[int] = []
        self.n_true: list[int] = []
        self._est_hist: list[dict] = []
        self._true_hist: list[dict] = []
        self.identity_switches = 0
        self._label_of: dict = {}           # true id -> the track label it was last matched to

    def update(self, t: float, est: dict, truth: dict) -> None:
        """``est`` and ``truth`` map a track label / true id to its position (2,)."""
        X = np.array(list(truth.values())).reshape(-1, 2)
        Y = np.array(list(est.values())).reshape(-1, 2)
        self._match(est, truth)
        self.t.append(t)
        self.ospa.append(ospa_components(X, Y, c=self.c, p=self.p).distance)
        self.n_est.append(len(est))
        self.n_true.append(len(truth))
        self._est_hist.append(est)
        self._true_hist.append(truth)
        self._est_hist = self._est_hist[-self.window:]
        self._true_hist = self._true_hist[-self.window:]
        self.ospa2.append(ospa2(self._tracks(self._true_hist), self._tracks(self._est_hist), c=self.c, p=self.p).distance)

    def _match(self, est: dict, truth: dict) -> None:
        """CLEAR MOT's correspondence (Bernardin and Stiefelhagen, "Evaluating multiple
        object tracking performance: the CLEAR MOT metrics", 2008), with the cut-off ``c``
        as its threshold: a true object keeps the track it was matched to while that track
        exists and is within ``c`` and not taken; the others are matched by least total
        distance among pairs within ``c``. An object matched to a track other than its last
        one (however long ago) is an identity switch."""
        taken, pairs = set(), {}
        for k, x in truth.items():
            lab = self._label_of.get(k)
            if lab in est and lab not in taken and float(np.hypot(*(np.asarray(est[lab]) - x))) < self.c:
                pairs[k] = lab
                taken.add(lab)
        rest_t = [k for k in truth if k not in pairs]
        rest_e = [lab for lab in est if lab not in taken]
        if rest_t and rest_e:
            d = np.hypot(*(np.array([truth[k] for k in rest_t])[:, None, :]
                           - np.array([est[lab] for lab in rest_e])[None, :, :]).transpose(2, 0, 1))
            rows, cols = linear_sum_assignment(np.where(d < self.c, d, 1e3 * self.c))
            for r, c_ in zip(rows, cols):
                if d[r, c_] < self.c:
                    pairs[rest_t[r]] = rest_e[c_]
        for k, lab in pairs.items():
            prev = self._label_of.get(k)
            if prev is not None and prev != lab:
                self.identity_switches += 1
            self._label_of[k] = lab

    @staticmethod
    def _tracks(hist: list[dict]) -> np.ndarray:
        keys = sorted({k for h in hist for k in h})
        out = np.full((len(keys), len(hist), 2), np.nan)
        for j, h in enumerate(hist):
            for i, k in enumerate(keys):
                if k in h:
                    out[i, j] = h[k]
        return out

    def summary(self) -> dict:
        card = np.abs(np.array(self.n_est) - np.array(self.n_true)) if self.t else np.zeros(0)
        return {
            "ospa_mean_m": float(np.mean(self.ospa)) if self.ospa else None,
            "ospa2_mean_m": float(np.mean(self.ospa2)) if self.ospa2 else None,
            "cardinality_error_mean": float(np.mean(card)) if len(card) else None,
            "identity_switches": int(self.identity_switches),
        }


class CrossSwapCounter:
    """Swaps between two classes of objects: a track of one filter taking over an object of the other.

    With two filters on the same scans (agents and targets), a track *follows* a true
    object at a scan when that object is the nearest to it of both classes' live objects
    and within ``gate_m``. A *cross swap* is a track that follows an object of the other
    class (an agent track on a target, a target track on an agent) on ``min_scans``
    scans in a row; each such episode of a label counts once, and a label that returns
    to its own class and swaps again counts again. Momentary closeness (an agent flying
    over its target for a scan or two) is not a swap.

    Parameters
    ----------
    gate_m : float
        Largest distance (m, > 0) at which a track follows an object.
    min_scans : int
        Scans in a row (>= 1) on the other class that make a swap.

    Attributes
    ----------
    swaps : dict of str -> int
        ``"first"`` (tracks of the first filter on objects of the second class) and
        ``"second"`` (the other way round).
    """

    def __init__(self, *, gate_m: float = 40.0, min_scans: int = 3) -> None:
        if not (np.isfinite(gate_m) and gate_m > 0):
            raise ValueError("gate_m must be finite and > 0")
        if isinstance(min_scans, bool) or int(min_scans) != min_scans or min_scans < 1:
            raise ValueError("min_scans must be an integer >= 1")
        self.gate_m = float(gate_m)
        self.min_scans = int(min_scans)
        self.swaps = {"first": 0, "second": 0}
        self._run: dict[tuple[str, tuple], int] = {}

    @property
    def total(self) -> int:
        """Both directions' swaps."""
        return self.swaps["first"] + self.swaps["second"]

    def update(self, first_tracks: dict, second_tracks: dict, first_truth: np.ndarray,
               second_truth: np.ndarray) -> None:
        """One scan.

        Parameters
        ----------
        first_tracks, second_tracks : dict of label -> ndarray of shape (2,)
            Each filter's estimated positions (ENU m) by label.
        first_truth, second_truth : ndarray of shape (N1, 2), (N2, 2)
            The live true objects of each class (ENU m).
        """
        a = np.asarray(first_truth, dtype=float).reshape(-1, 2)
        b = np.asarray(second_truth, dtype=float).reshape(-1, 2)
        for side, tracks, own, other in (("first", first_tracks, a, b), ("second", second_tracks, b, a)):
            seen = set()
            for label, pos in tracks.items():
                key = (side, tuple(label))
                seen.add(key)
                p = np.asarray(pos, dtype=float).reshape(2)
                d_own = float(np.min(np.hypot(*(own - p).T))) if own.shape[0] else np.inf
                d_other = float(np.min(np.hypot(*(other - p).T))) if other.shape[0] else np.inf
                if d_other <= self.gate_m and d_other < d_own:
                    run = self._run.get(key, 0) + 1
                    if run == self.min_scans:
                        self.swaps[side] += 1
                    self._run[key] = run
                else:
                    self._run[key] = 0
            for key in [k for k in self._run if k[0] == side and k not in seen]:
                del self._run[key]
