"""A surveillance radar in the mission: its site and scan (``[sensor] kind = "radar"``), and
the geometry between its plots and the mission's ENU frame.

Both programs read the radar's keys: the simulator plays the radar, the ground station
needs the radar's position to place its plots (ASTERIX CAT048 carries range and azimuth
from the radar, not the radar's position). :func:`parse_radar` validates them; the rest of
``[sensor]`` is the simulator's.

Geometry (:class:`RadarGeometry`): a plot is a slant range ``rho`` (m, straight line from
the antenna) and an azimuth ``theta`` (degrees clockwise from north in the radar's local
horizontal plane). The radar's local ENU frame (tangent at the antenna) and the mission's
(tangent at ``area.origin``) are related through WGS84 by :mod:`planner.geodesy`, so the
meridian convergence between the two sites (about 0.05 degree per 10 km of easting at 33
degrees latitude, as large as the radar's azimuth noise) and the curvature of the Earth
(30 m of drop at 20 km) are exact. Slant range becomes ground range with the target's
altitude: the plot is the point of that azimuth and slant range whose height above the
mission plane is the target's altitude (solved by fixed-point iteration).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from .geodesy import LocalFrame
from .schema import ScenarioError, Table

__all__ = ["RadarConfig", "RadarGeometry", "parse_radar"]


@dataclass(frozen=True)
class RadarConfig:
    """A rotating surveillance radar.

    Parameters
    ----------
    lat, lon : float
        Antenna position, WGS84 degrees.
    alt : float
        Antenna altitude (m), on the same datum as ``area.origin.alt``.
    rotation_period_s : float
        One antenna rotation (s): one scan.
    sigma_range_m : float
        Range noise standard deviation (m), > 0.
    sigma_azimuth_deg : float
        Azimuth noise standard deviation (degrees), > 0.
    sac, sic : int
        ASTERIX data source identifier (System Area Code, System Identification Code), 0-255.
    sectors : int
        Sectors per rotation, a power of two up to 256 (CAT034 I020 counts azimuth in
        steps of 360/256 degrees): the simulator sends a sector crossing at each boundary.
    target_alt_m : float
        Altitude above the mission origin (m) taken for plots that carry none (primary
        radar plots: no Mode C), for the slant-to-ground range correction.
    """

    lat: float
    lon: float
    alt: float = 0.0
    rotation_period_s: float = 1.0
    sigma_range_m: float = 10.0
    sigma_azimuth_deg: float = 0.1
    sac: int = 0
    sic: int = 1
    sectors: int = 8
    target_alt_m: float = 0.0

    def __post_init__(self) -> None:
        if not -90.0 <= self.lat <= 90.0 or not -180.0 <= self.lon <= 180.0:
            raise ValueError("lat must be in [-90, 90] and lon in [-180, 180] degrees")
        for name in ("alt", "target_alt_m"):
            if not math.isfinite(getattr(self, name)):
                raise ValueError(f"{name} must be finite")
        if not 0.05 <= self.rotation_period_s <= 600.0:
            raise ValueError("rotation_period_s must be in [0.05, 600]")
        if not (math.isfinite(self.sigma_range_m) and self.sigma_range_m > 0):
            raise ValueError("sigma_range_m must be > 0")
        if not (math.isfinite(self.sigma_azimuth_deg) and self.sigma_azimuth_deg > 0):
            raise ValueError("sigma_azimuth_deg must be > 0")
        for name in ("sac", "sic"):
            if not 0 <= getattr(self, name) <= 255:
                raise ValueError(f"{name} must be in [0, 255]")
        if not (1 <= self.sectors <= 256 and self.sectors & (self.sectors - 1) == 0):
            raise ValueError(f"sectors must be a power of two in [1, 256], got {self.sectors}")

    @property
    def sigma_azimuth_rad(self) -> float:
        return math.radians(self.sigma_azimuth_deg)

    @property
    def source(self) -> str:
        """The data source as the feed names it: ``"asterix:SAC/SIC"``."""
        return f"asterix:{self.sac}/{self.sic}"


#: The keys of ``[sensor]`` that describe a radar (besides ``kind``).
RADAR_KEYS = ("position", "rotation_period_s", "sigma_range_m", "sigma_azimuth_deg", "sac", "sic", "sectors",
              "target_alt_m")


def parse_radar(t: Table) -> RadarConfig:
    """Read the radar keys of a ``[sensor]`` table (``kind = "radar"``); the caller owns ``done()``."""
    d = RadarConfig(0.0, 0.0)
    p = t.table("position", required=True)
    lat = p.number("lat", min=-90.0, max=90.0)
    lon = p.number("lon", min=-180.0, max=180.0)
    alt = p.number("alt", 0.0, min=-500.0, max=9000.0)
    p.done()
    try:
        return RadarConfig(
            lat=lat, lon=lon, alt=alt,
            rotation_period_s=t.number("rotation_period_s", d.rotation_period_s, min=0.05, max=600.0),
            sigma_range_m=t.number("sigma_range_m", d.sigma_range_m, gt=0.0, max=10000.0),
            sigma_azimuth_deg=t.number("sigma_azimuth_deg", d.sigma_azimuth_deg, gt=0.0, max=45.0),
            sac=t.integer("sac", d.sac, min=0, max=255),
            sic=t.integer("sic", d.sic, min=0, max=255),
            sectors=_sectors(t, d.sectors),
            target_alt_m=t.number("target_alt_m", d.target_alt_m, min=-500.0, max=30000.0),
        )
    except ValueError as exc:  # a cross-field rule of RadarConfig's own validation
        if isinstance(exc, ScenarioError):
            raise
        raise ScenarioError(t.path, str(exc)) from None


def _sectors(t: Table, default: int) -> int:
    n = t.integer("sectors", default, min=1, max=256)
    if n & (n - 1):
        raise ScenarioError(t.key("sectors"), f"must be a power of two (CAT034 sectors are 360/256 degree steps), got {n}")
    return n


class RadarGeometry:
    """Plots of a radar to and from the mission's ENU frame.

    Parameters
    ----------
    radar : RadarConfig
    frame : LocalFrame
        The mission's frame (``area.origin``).

    Attributes
    ----------
    xy : ndarray, shape (2,)
        The antenna in the mission frame (ENU m).
    z : float
        Its height above the mission plane (m).
    """

    #: Fixed-point iterations of the slant-to-ground solution (converged to well below a
    #: millimetre after three at any elevation under 60 degrees).
    ITERATIONS = 4

    def __init__(self, radar: RadarConfig, frame: LocalFrame) -> None:
        self.radar = radar
        self.frame = frame
        self.local = LocalFrame(radar.lat, radar.lon, radar.alt)
        x, y, z = frame.geodetic_to_enu(radar.lat, radar.lon, radar.alt)
        self.xy = np.array([float(x), float(y)])
        self.z = float(z)

    def _local_to_mission(self, e, n, u) -> np.ndarray:
        lat, lon, alt = self.local.enu_to_geodetic(e, n, u)
        x, y, z = self.frame.geodetic_to_enu(lat, lon, alt)
        return np.stack([np.asarray(x, float), np.asarray(y, float), np.asarray(z, float)], axis=-1)

    def to_plots(self, xyz: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Points of the mission frame (K, 3) (ENU m, ``z`` up) to slant range (K,) (m) and
        azimuth (K,) (degrees in ``[0, 360)``) as this radar measures them (noise-free)."""
        xyz = np.asarray(xyz, dtype=float).reshape(-1, 3)
        lat, lon, alt = self.frame.enu_to_geodetic(xyz[:, 0], xyz[:, 1], xyz[:, 2])
        e, n, u = self.local.geodetic_to_enu(lat, lon, alt)
        e, n, u = (np.asarray(v, float).reshape(-1) for v in (e, n, u))
        rho = np.sqrt(e * e + n * n + u * u)
        theta = np.degrees(np.arctan2(e, n)) % 360.0
        return rho, theta

    def to_mission(self, slant_m: np.ndarray, azimuth_deg: np.ndarray, alt_m) -> np.ndarray:
        """Plots to mission-frame positions (K, 2) (ENU m).

        Parameters
        ----------
        slant_m, azimuth_deg : ndarray, shape (K,)
            Slant range (m) and azimuth (degrees clockwise from the radar's north).
        alt_m : float or ndarray of shape (K,)
            Height of each target above the mission plane (m).

        Notes
        -----
        A slant range shorter than the height difference (a plot above the antenna's
        vertical) is taken at ground range 0.
        """
        rho = np.asarray(slant_m, dtype=float).reshape(-1)
        th = np.radians(np.asarray(azimuth_deg, dtype=float).reshape(-1))
        h = np.broadcast_to(np.asarray(alt_m, dtype=float), rho.shape)
        if rho.size == 0:
            return np.zeros((0, 2))
        s, c = np.sin(th), np.cos(th)
        # Start from the flat-Earth height difference, then correct the radar-local "up" by
        # how far the mission-frame height of the point misses the target's altitude.
        u = h - self.z
        for _ in range(self.ITERATIONS):
            g = np.sqrt(np.maximum(rho * rho - u * u, 0.0))
            p = self._local_to_mission(g * s, g * c, u)
            u = u + (h - p[:, 2])
        g = np.sqrt(np.maximum(rho * rho - u * u, 0.0))
        return self._local_to_mission(g * s, g * c, u)[:, :2]

    def mission_polar(self, xy: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Mission-frame positions (K, 2) to ground range (K,) (m) and azimuth (K,) (rad,
        clockwise from the mission frame's north) about :attr:`xy`: the tracker's plots."""
        xy = np.asarray(xy, dtype=float).reshape(-1, 2)
        d = xy - self.xy
        return np.hypot(d[:, 0], d[:, 1]), np.arctan2(d[:, 0], d[:, 1])
