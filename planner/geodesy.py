"""WGS84 <-> local ENU, the one place the project converts between them.

The mission origin ``(lat0, lon0, alt0)`` is the ENU ``(0, 0, 0)``. Conversions go
through ``pymap3d`` (WGS84 ellipsoid), never through hand-written trigonometry, so a
vehicle 3 km away is placed to the millimetre.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import pymap3d

__all__ = ["LocalFrame"]


@dataclass(frozen=True)
class LocalFrame:
    """A local ENU frame anchored at a WGS84 origin.

    Parameters
    ----------
    lat0, lon0 : float
        Origin latitude and longitude (degrees).
    alt0 : float
        Origin altitude (m above the WGS84 ellipsoid, or above the datum the caller
        uses consistently; MAVLink relative altitudes are taken from it).
    """

    lat0: float
    lon0: float
    alt0: float = 0.0

    def __post_init__(self) -> None:
        if not -90.0 <= self.lat0 <= 90.0:
            raise ValueError(f"lat0 must be in [-90, 90] degrees, got {self.lat0!r}")
        if not -180.0 <= self.lon0 <= 180.0:
            raise ValueError(f"lon0 must be in [-180, 180] degrees, got {self.lon0!r}")
        if not np.isfinite(self.alt0):
            raise ValueError("alt0 must be finite")

    def enu_to_geodetic(self, x, y, z=0.0):
        """ENU metres to ``(lat_deg, lon_deg, alt_m)``; scalars or broadcastable arrays."""
        return pymap3d.enu2geodetic(x, y, z, self.lat0, self.lon0, self.alt0)

    def geodetic_to_enu(self, lat, lon, alt=None):
        """``(lat_deg, lon_deg, alt_m)`` to ENU ``(x, y, z)`` metres.

        ``alt`` defaults to the origin altitude (a point on the local horizontal plane).
        """
        if alt is None:
            alt = self.alt0
        return pymap3d.geodetic2enu(lat, lon, alt, self.lat0, self.lon0, self.alt0)

    def xy_to_latlon(self, xy: np.ndarray) -> np.ndarray:
        """ENU points of shape (..., 2) to ``(lat, lon)`` degrees of the same shape."""
        xy = np.asarray(xy, dtype=float)
        lat, lon, _ = self.enu_to_geodetic(xy[..., 0], xy[..., 1], 0.0)
        return np.stack([np.asarray(lat, dtype=float), np.asarray(lon, dtype=float)], axis=-1)

    def latlon_to_xy(self, latlon: np.ndarray) -> np.ndarray:
        """``(lat, lon)`` degrees of shape (..., 2) to ENU ``(x, y)`` metres.

        Points are taken at the origin altitude; at mission scales (km) the
        difference from the vehicle's real altitude is far below a metre.
        """
        latlon = np.asarray(latlon, dtype=float)
        x, y, _ = self.geodetic_to_enu(latlon[..., 0], latlon[..., 1], self.alt0)
        return np.stack([np.asarray(x, dtype=float), np.asarray(y, dtype=float)], axis=-1)
