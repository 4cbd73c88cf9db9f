"""Multi-target tracking for the ground station: a delta-GLMB filter and OSPA metrics.

Pure library: arrays in, estimates out (no I/O, no MAVLink, no other project package).
State convention ``[x, vx, y, vy]`` in local ENU metres and m/s, first; the coordinated-turn
and IMM motion models (``GLMBConfig.motion = "ct" | "imm"``) add the turn rate ``omega``
(rad/s) as a fifth entry.

Main entry points
-----------------
:class:`GLMBFilter`, :class:`GLMBConfig`, :class:`BirthComponent`, :class:`TrackEstimate`,
:func:`ospa`, :func:`ospa2`, :func:`unexplained_mask`.
"""

from .config import BirthComponent, GLMBConfig
from .estimate import TrackEstimate
from .exclusion import unexplained_by_estimates, unexplained_mask
from .glmb import GLMBFilter
from .metrics import OSPAComponents, ospa, ospa2, ospa_components

__all__ = [
    "BirthComponent",
    "GLMBConfig",
    "GLMBFilter",
    "TrackEstimate",
    "OSPAComponents",
    "ospa",
    "ospa2",
    "ospa_components",
    "unexplained_mask",
    "unexplained_by_estimates",
]
