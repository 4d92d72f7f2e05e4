"""Geo-referencing: local ENU metres ↔ WGS84, through pymap3d with an explicit origin.

The origin's `alt_amsl_m` is passed to pymap3d as the ellipsoidal height: over a flight field
the geoid undulation is constant to millimetres, so ENU up differences equal AMSL differences
and AMSL altitudes come back exactly (the WGS84 ellipsoid is named explicitly). Functions never
modify their inputs.
"""

from __future__ import annotations

import numpy as np
import pymap3d

from mission.model import GeoPoint

WGS84 = pymap3d.Ellipsoid.from_name("wgs84")


def enu_to_geodetic(pos_enu_m: np.ndarray, origin: GeoPoint
                    ) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """(N, 3) ENU metres → (lat_deg, lon_deg, alt_amsl_m), each (N,)."""
    p = np.asarray(pos_enu_m, dtype=float).reshape(-1, 3)
    lat, lon, alt = pymap3d.enu2geodetic(p[:, 0], p[:, 1], p[:, 2], origin.lat_deg,
                                         origin.lon_deg, origin.alt_amsl_m, ell=WGS84)
    return np.asarray(lat, dtype=float), np.asarray(lon, dtype=float), np.asarray(alt, float)


def geodetic_to_enu(lat_deg: np.ndarray, lon_deg: np.ndarray, alt_amsl_m: np.ndarray,
                    origin: GeoPoint) -> np.ndarray:
    """WGS84 (degrees, AMSL metres) → (N, 3) ENU metres from `origin`."""
    e, n, u = pymap3d.geodetic2enu(np.asarray(lat_deg, float), np.asarray(lon_deg, float),
                                   np.asarray(alt_amsl_m, float), origin.lat_deg,
                                   origin.lon_deg, origin.alt_amsl_m, ell=WGS84)
    return np.column_stack([np.atleast_1d(e), np.atleast_1d(n), np.atleast_1d(u)])


def alt_rel_home_m(alt_amsl_m: np.ndarray, home: GeoPoint) -> np.ndarray:
    """AMSL altitudes → altitudes relative to `home`, metres."""
    return np.asarray(alt_amsl_m, dtype=float) - home.alt_amsl_m


def alt_amsl_m(alt_rel_home: np.ndarray, home: GeoPoint) -> np.ndarray:
    """Altitudes relative to `home` → AMSL metres."""
    return np.asarray(alt_rel_home, dtype=float) + home.alt_amsl_m


def to_e7(deg: np.ndarray) -> np.ndarray:
    """Degrees → MAVLink int32 degrees × 1e7 (rounded to nearest)."""
    return np.rint(np.asarray(deg, dtype=float) * 1e7).astype(np.int64)
