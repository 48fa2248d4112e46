"""The one conversion between the local frame (x east, y north, metres around the scenario's
origin) and geodetic latitude/longitude, shared by the simulator side (JSBSim positions, MAVLink
telemetry) and the planner side (MAVLink positions back to the local frame).

Flat earth (local tangent plane) with the WGS-84 radii of curvature at the origin: within the
few hundred kilometres a scenario spans the error is far below the centimetre that MAVLink's
1e-7 degree integers resolve near the origin."""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

_WGS84_A = 6378137.0
_WGS84_E2 = 6.69437999014e-3


@dataclass(frozen=True)
class FlatEarth:
    """Flat-earth conversion between local x east / y north (m) and geodetic lat/lon (deg)."""

    lat0_deg: float
    lon0_deg: float

    @property
    def _radii(self) -> tuple[float, float]:
        s = math.sin(math.radians(self.lat0_deg))
        w = 1.0 - _WGS84_E2 * s * s
        meridian = _WGS84_A * (1.0 - _WGS84_E2) / (w * math.sqrt(w))
        normal = _WGS84_A / math.sqrt(w)
        return meridian, normal * math.cos(math.radians(self.lat0_deg))

    def to_latlon(self, x_m: float, y_m: float) -> tuple[float, float]:
        """Latitude, and longitude wrapped into [-180, 180) (MAVLink's convention)."""
        m, n = self._radii
        lon = self.lon0_deg + math.degrees(x_m / n)
        if not -180.0 <= lon < 180.0:
            lon = (lon + 180.0) % 360.0 - 180.0
        return self.lat0_deg + math.degrees(y_m / m), lon

    def to_xy(self, lat_deg: float, lon_deg: float) -> tuple[float, float]:
        """x, y of a position; its longitude is taken the short way round from the origin's
        (so a flight across the antimeridian stays continuous)."""
        m, n = self._radii
        dlon = lon_deg - self.lon0_deg
        if not -180.0 <= dlon < 180.0:
            dlon = (dlon + 180.0) % 360.0 - 180.0
        return math.radians(dlon) * n, math.radians(lat_deg - self.lat0_deg) * m

    def to_xy_arrays(self, lat_deg: np.ndarray, lon_deg: np.ndarray) -> np.ndarray:
        """:meth:`to_xy` for arrays: returns shape ``lat_deg.shape + (2,)``."""
        m, n = self._radii
        dlon = np.asarray(lon_deg) - self.lon0_deg
        dlon = np.where((dlon < -180.0) | (dlon >= 180.0), (dlon + 180.0) % 360.0 - 180.0, dlon)
        return np.stack(
            [np.radians(dlon) * n, np.radians(lat_deg - self.lat0_deg) * m],
            axis=-1,
        )
