"""Compile the tracker's kernels ahead of the first scan (see :mod:`planner.warmup`).

The Gibbs sampler, the row kernels and the manoeuvring-target models' kernels
(:mod:`tracker.gibbs`, :mod:`tracker._rows`, :mod:`tracker._motion`) are compiled by numba
on first use and cached on disk: several seconds on a cold cache, which a live run would
pay on its first scan. Short filter runs on the reference scenario's model (constant
velocity, then the IMM of constant velocity and coordinated turn) reach them with the
argument types of real use.
"""

from __future__ import annotations

import time

import numpy as np

from . import _motion, _rows, gibbs
from .glmb import GLMBFilter
from .scenarios import VO_BOUNDS, vo_benchmark_config

__all__ = ["compiled_kernels", "warm_up"]


def compiled_kernels() -> dict[str, int]:
    """For each kernel of the tracker: how many signatures this process holds."""
    out = {}
    for module in (gibbs, _rows, _motion):
        for name in dir(module):
            f = getattr(module, name)
            if hasattr(f, "signatures") and hasattr(f, "stats"):
                out[f"{module.__name__}.{name}"] = len(f.signatures)
    return out


def warm_up() -> float:
    """Three scans of a constant-velocity filter and three of an IMM one on random
    detections; returns the wall seconds it took."""
    t0 = time.perf_counter()
    rng = np.random.default_rng(0)
    for motion in ("cv", "imm"):
        f = GLMBFilter(vo_benchmark_config(motion=motion), rng=rng, bounds=VO_BOUNDS)
        for k in range(1, 4):
            f.step(float(k), rng.uniform(-1000.0, 1000.0, (30, 2)))
    return time.perf_counter() - t0
