"""Geodesy of the simulated vehicles: NED metres from home <-> WGS84 (pymap3d's frames).

`ned2geodetic` / `geodetic2ned` call pymap3d; `LocalTangentPlane` is the same conversion for
per-step telemetry, in closed form (its accuracy and cost, measured against pymap3d, are in its
docstring).

Independent of `mission/` on purpose (see DESIGN.md). Pure functions; altitude is AMSL
(the WGS84 ellipsoid height is used as "AMSL", as PX4 SITL does with its fixed home).
"""

from __future__ import annotations

import math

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


# WGS84, from pymap3d so that both conversions use the very same ellipsoid
_WGS84 = pymap3d.Ellipsoid.from_name("wgs84")
_A = float(_WGS84.semimajor_axis)
_B = float(_WGS84.semiminor_axis)
_E2 = 1.0 - (_B / _A) ** 2  # first eccentricity squared
_EP2 = (_A / _B) ** 2 - 1.0  # second eccentricity squared


def _geodetic_to_ecef(lat_rad: float, lon_rad: float, h_m: float) -> tuple[float, float, float]:
    """Closed form (exact)."""
    sp, cp = math.sin(lat_rad), math.cos(lat_rad)
    n = _A / math.sqrt(1.0 - _E2 * sp * sp)
    return (n + h_m) * cp * math.cos(lon_rad), (n + h_m) * cp * math.sin(lon_rad), \
        (n * (1.0 - _E2) + h_m) * sp


def _ecef_to_geodetic(x: float, y: float, z: float) -> tuple[float, float, float]:
    """One Bowring (1976) iteration from the reduced latitude: (lat_rad, lon_rad, h_m)."""
    p = math.hypot(x, y)
    beta = math.atan2(_A * z, _B * p)
    sb, cb = math.sin(beta), math.cos(beta)
    lat = math.atan2(z + _EP2 * _B * sb * sb * sb, p - _E2 * _A * cb * cb * cb)
    sl, cl = math.sin(lat), math.cos(lat)
    return lat, math.atan2(y, x), p * cl + z * sl - _A * math.sqrt(1.0 - _E2 * sl * sl)


class LocalTangentPlane:
    """A fixed origin with a fast conversion for per-step telemetry, exact to a micrometre.

    NED is pymap3d's: the WGS84 tangent plane at the origin (down along the origin's normal).
    Both directions go through ECEF in closed form: NED → ECEF is the origin's ECEF point plus a
    fixed rotation, then one Bowring iteration to geodetic; geodetic → ECEF is exact. Measured
    against pymap3d (tests/sim_harness/test_geodesy.py holds it to 10 µm) at 100 m, 500 m, 1 km
    and 10 km from home, 0–1 km above it, latitudes 0–85°, homes 0–3000 m AMSL: `to_geodetic`
    within 0.15 µm, `to_ned` within 0.01 µm. Cost per call (2 busy cores): `to_geodetic` 3–4 µs
    (the linear metres-per-degree it replaced: 0.5 µs, but 2.5–4.3 mm off at 100 m and 8–34 cm
    at 1 km within 120 m of home altitude), `to_ned` 2.4 µs (pymap3d's geodetic2ned: 35–45 µs;
    ned2geodetic: 450–600 µs).
    """

    def __init__(self, lat0_deg: float, lon0_deg: float, alt0_amsl_m: float) -> None:
        self.lat0_deg = float(lat0_deg)
        self.lon0_deg = float(lon0_deg)
        self.alt0_amsl_m = float(alt0_amsl_m)
        la, lo = math.radians(self.lat0_deg), math.radians(self.lon0_deg)
        self._x0 = _geodetic_to_ecef(la, lo, self.alt0_amsl_m)
        sp, cp, sl, cl = math.sin(la), math.cos(la), math.sin(lo), math.cos(lo)
        # rows: the north, east and down unit vectors in ECEF
        self._r = ((-sp * cl, -sp * sl, cp), (-sl, cl, 0.0), (-cp * cl, -cp * sl, -sp))
        self._last: tuple[tuple[float, float, float], tuple[float, float, float]] | None = None

    def to_geodetic(self, n_m: float, e_m: float, d_m: float) -> tuple[float, float, float]:
        """NED from the origin -> (lat_deg, lon_deg, alt_amsl_m) (see the class doc). The last
        answer is kept: telemetry asks for lat, lon and alt of one position one after another."""
        ned = (n_m, e_m, d_m)
        if self._last is not None and self._last[0] == ned:
            return self._last[1]
        (nx, ny, nz), (ex, ey, _), (dx, dy, dz) = self._r
        x0, y0, z0 = self._x0
        lat, lon, h = _ecef_to_geodetic(x0 + n_m * nx + e_m * ex + d_m * dx,
                                        y0 + n_m * ny + e_m * ey + d_m * dy,
                                        z0 + n_m * nz + d_m * dz)
        out = (math.degrees(lat), math.degrees(lon), h)
        self._last = (ned, out)
        return out

    def to_ned(
        self, lat_deg: float, lon_deg: float, alt_amsl_m: float
    ) -> tuple[float, float, float]:
        """(lat_deg, lon_deg, alt_amsl_m) -> NED metres from the origin (see the class doc)."""
        x, y, z = _geodetic_to_ecef(math.radians(lat_deg), math.radians(lon_deg), alt_amsl_m)
        x0, y0, z0 = self._x0
        dx, dy, dz = x - x0, y - y0, z - z0
        (nx, ny, nz), (ex, ey, _), (dnx, dny, dnz) = self._r
        return nx * dx + ny * dy + nz * dz, ex * dx + ey * dy, dnx * dx + dny * dy + dnz * dz
