"""The third-party "central command" sensor: detections with misses, noise and clutter.

One scan sees every live object (agents and targets alike, it cannot tell them apart)
independently with probability ``p_detect``, adds Gaussian noise of ``sigma_m`` per
axis, and adds ``Poisson(clutter_rate)`` false detections uniform over the area. The
detections are shuffled so their order says nothing about which object made them.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from .scenario import SensorConfig

__all__ = ["Scan", "scan"]


@dataclass(frozen=True, eq=False)
class Scan:
    """One sensor scan.

    Attributes
    ----------
    seq : int
        Scan counter, from 0.
    t : float
        Simulated time of the scan (s).
    detections : ndarray (K, 2)
        ENU positions (m), shuffled.
    source : ndarray of int (K,)
        For evaluation only (never on the wire): index into the scanned objects of the
        detection's origin, ``-1`` for clutter.
    """

    seq: int
    t: float
    detections: np.ndarray
    source: np.ndarray


def scan(objects_xy: np.ndarray, cfg: SensorConfig, bounds_m, *, rng: np.random.Generator,
         seq: int = 0, t: float = 0.0) -> Scan:
    """Simulate one scan.

    Parameters
    ----------
    objects_xy : ndarray (L, 2)
        True positions (ENU m) of the live objects in view.
    cfg : SensorConfig
    bounds_m : (xmin, ymin, xmax, ymax)
        Clutter region (ENU m).
    rng : numpy.random.Generator
    seq, t : int, float
        Stamped on the scan.
    """
    objects_xy = np.asarray(objects_xy, dtype=float).reshape(-1, 2)
    hit = rng.random(objects_xy.shape[0]) < cfg.p_detect
    idx = np.flatnonzero(hit)
    det = objects_xy[idx] + cfg.sigma_m * rng.standard_normal((idx.size, 2))
    n_clutter = int(rng.poisson(cfg.clutter_rate))
    lo = np.asarray(bounds_m[:2], dtype=float)
    hi = np.asarray(bounds_m[2:], dtype=float)
    clutter = lo + (hi - lo) * rng.random((n_clutter, 2))
    allp = np.concatenate([det, clutter], axis=0)
    src = np.concatenate([idx, np.full(n_clutter, -1, dtype=np.int64)])
    order = rng.permutation(allp.shape[0])
    return Scan(seq=seq, t=t, detections=allp[order], source=src[order])
