"""Geodesy of the simulated vehicles: NED metres from home <-> WGS84, through pymap3d.

Independent of `mission/` on purpose (see DESIGN.md). Pure functions; altitude is AMSL
(the WGS84 ellipsoid height is used as "AMSL", as PX4 SITL does with its fixed home).
"""

from __future__ import annotations

import pymap3d


def ned2geodetic(
    n_m: float, e_m: float, d_m: float, lat0_deg: float, lon0_deg: float, alt0_amsl_m: float
) -> tuple[float, float, float]:
    """NED offset from the origin -> (lat_deg, lon_deg, alt_amsl_m)."""
    lat, lon, alt = pymap3d.ned2geodetic(n_m, e_m, d_m, lat0_deg, lon0_deg, alt0_amsl_m)
    return float(lat), float(lon), float(alt)


def geodetic2ned(
    lat_deg: float,
    lon_deg: float,
    alt_amsl_m: float,
    lat0_deg: float,
    lon0_deg: float,
    alt0_amsl_m: float,
) -> tuple[float, float, float]:
    """(lat_deg, lon_deg, alt_amsl_m) -> NED metres from the origin."""
    n, e, d = pymap3d.geodetic2ned(lat_deg, lon_deg, alt_amsl_m, lat0_deg, lon0_deg, alt0_amsl_m)
    return float(n), float(e), float(d)


class LocalTangentPlane:
    """A fixed origin with a fast local conversion for per-step telemetry.

    pymap3d is exact but costs ~20 us per call; telemetry of 100 vehicles at 50 Hz would spend a
    visible share of a core there. This caches the metres-per-degree of the origin from pymap3d
    (finite differences of `ned2geodetic`) and converts linearly; the linearization error is
    below 1 mm within 1 km of home. `exact_*` methods go through pymap3d.
    """

    def __init__(self, lat0_deg: float, lon0_deg: float, alt0_amsl_m: float) -> None:
        self.lat0_deg = float(lat0_deg)
        self.lon0_deg = float(lon0_deg)
        self.alt0_amsl_m = float(alt0_amsl_m)
        lat_n, _, _ = ned2geodetic(100.0, 0.0, 0.0, lat0_deg, lon0_deg, alt0_amsl_m)
        _, lon_e, _ = ned2geodetic(0.0, 100.0, 0.0, lat0_deg, lon0_deg, alt0_amsl_m)
        self._deg_per_m_n = (lat_n - self.lat0_deg) / 100.0
        self._deg_per_m_e = (lon_e - self.lon0_deg) / 100.0

    def to_geodetic(self, n_m: float, e_m: float, d_m: float) -> tuple[float, float, float]:
        """NED from the origin -> (lat_deg, lon_deg, alt_amsl_m), linearized (see class doc)."""
        return (
            self.lat0_deg + n_m * self._deg_per_m_n,
            self.lon0_deg + e_m * self._deg_per_m_e,
            self.alt0_amsl_m - d_m,
        )

    def to_ned(
        self, lat_deg: float, lon_deg: float, alt_amsl_m: float
    ) -> tuple[float, float, float]:
        """(lat_deg, lon_deg, alt_amsl_m) -> NED metres from the origin, exact (pymap3d)."""
        return geodetic2ned(
            lat_deg, lon_deg, alt_amsl_m, self.lat0_deg, self.lon0_deg, self.alt0_amsl_m
        )
