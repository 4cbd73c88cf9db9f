"""The third-party "central command" sensor: detections with misses, noise and clutter.

One scan sees every live object (agents and targets alike, it cannot tell them apart)
independently with probability ``p_detect``, adds Gaussian noise of ``sigma_m`` per
axis, and adds ``Poisson(clutter_rate)`` false detections uniform over the area. The
detections are shuffled so their order says nothing about which object made them.

A radar (``[sensor] kind = "radar"``, :func:`radar_scan`) measures the same way in its own
coordinates: slant range and azimuth from its antenna, with Gaussian noise of
``sigma_range_m`` and ``sigma_azimuth_deg``; its clutter is uniform over the area too.
The scan keeps the plots as measured (what ASTERIX CAT048 carries) and their positions in
the mission frame at the radar's ``target_alt_m`` (what a receiver without altitudes
computes, and what the JSON feed then sends).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from planner.radar import RadarGeometry

from .scenario import SensorConfig

__all__ = ["ObstacleMessage", "Scan", "radar_scan", "scan"]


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
    plots : ndarray (K, 2), optional
        A radar's scan: ``[slant range (m), azimuth (degrees in [0, 360))]`` per detection,
        row for row, as the radar measured them.
    """

    seq: int
    t: float
    detections: np.ndarray
    source: np.ndarray
    plots: np.ndarray | None = None


@dataclass(frozen=True)
class ObstacleMessage:
    """One obstacle report the sensor sends (feed v1 ``obstacle``, :func:`feedwire.encode_obstacle`).

    Attributes
    ----------
    seq : int
        The next number of the sensor's sequence, which scans and obstacle reports share.
    t : float
        Simulated time it appeared (s).
    rect : (x0, y0, x1, y1)
        ENU metres.
    id : str
        Its name on the feed.
    event : str
        The ``[faults]`` event's id (a ``cells`` event sent as several rectangles has one
        message per rectangle, ids ``<event>.1``, ``<event>.2``, ...).
    """

    seq: int
    t: float
    rect: tuple[float, float, float, float]
    id: str
    event: str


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


def radar_scan(objects_xyz: np.ndarray, cfg: SensorConfig, bounds_m, geometry: RadarGeometry, *,
               rng: np.random.Generator, seq: int = 0, t: float = 0.0) -> Scan:
    """Simulate one radar scan (a snapshot of the truth at ``t``).

    Parameters
    ----------
    objects_xyz : ndarray (L, 3)
        True positions of the live objects in view (ENU m, ``z`` the height above the
        mission plane).
    cfg : SensorConfig
        ``kind = "radar"``: ``p_detect``, ``clutter_rate`` and the radar's noise.
    bounds_m : (xmin, ymin, xmax, ymax)
        Clutter region (ENU m), at the radar's ``target_alt_m``.
    geometry : RadarGeometry
    rng : numpy.random.Generator
    seq, t : int, float
    """
    radar = cfg.radar
    xyz = np.asarray(objects_xyz, dtype=float).reshape(-1, 3)
    hit = rng.random(xyz.shape[0]) < cfg.p_detect
    idx = np.flatnonzero(hit)
    rho, theta = geometry.to_plots(xyz[idx])
    noise = rng.standard_normal((idx.size, 2))
    rho = np.maximum(rho + radar.sigma_range_m * noise[:, 0], 0.0)
    theta = (theta + radar.sigma_azimuth_deg * noise[:, 1]) % 360.0
    n_clutter = int(rng.poisson(cfg.clutter_rate))
    lo = np.asarray(bounds_m[:2], dtype=float)
    hi = np.asarray(bounds_m[2:], dtype=float)
    cxy = lo + (hi - lo) * rng.random((n_clutter, 2))
    c_rho, c_theta = geometry.to_plots(np.column_stack([cxy, np.full(n_clutter, radar.target_alt_m)]))
    plots = np.column_stack([np.concatenate([rho, c_rho]), np.concatenate([theta, c_theta])])
    src = np.concatenate([idx, np.full(n_clutter, -1, dtype=np.int64)])
    order = rng.permutation(plots.shape[0])
    plots = plots[order]
    det = geometry.to_mission(plots[:, 0], plots[:, 1], radar.target_alt_m)
    return Scan(seq=seq, t=t, detections=det, source=src[order], plots=plots)
