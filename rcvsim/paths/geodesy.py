"""Geodetic latitude/longitude to local flat-earth X (east), Y (north), thesis eq 4.12-4.15.

The thesis converts GPS fixes with the radii of curvature of the WGS-84 ellipsoid at the
origin latitude: RN (prime vertical) and RM (meridian). Degrees of longitude/latitude are
divided by the angle one metre subtends, atan(1/(RN cos mu0)) and atan(1/RM) [rad/m], and the
result, in degree-metres per radian, is scaled by pi/180. This is accurate to well below a
millimetre per 100 m over a test track.
"""

from __future__ import annotations

import math

import numpy as np

from rcvsim.util.errors import InputError

WGS84_SEMI_MAJOR_AXIS_M = 6378137.0
WGS84_FLATTENING = 1.0 / 298.257223563


class GeodesyError(InputError):
    """Invalid geodetic input; the message names the argument."""


def radii_of_curvature_m(origin_lat_deg: float) -> tuple[float, float]:
    """(RN, RM) of eq 4.13 at latitude origin_lat_deg: prime-vertical and meridian radii."""
    e2 = 2.0 * WGS84_FLATTENING - WGS84_FLATTENING ** 2
    sin_mu0 = math.sin(math.radians(origin_lat_deg))
    denom = 1.0 - e2 * sin_mu0 ** 2
    rn = WGS84_SEMI_MAJOR_AXIS_M / math.sqrt(denom)
    rm = rn * (1.0 - e2) / denom
    return rn, rm


def _metres_per_degree(origin_lat_deg: float) -> tuple[float, float]:
    """Eq 4.14 + 4.15 as scale factors: X = dlon * east_scale, Y = dlat * north_scale."""
    rn, rm = radii_of_curvature_m(origin_lat_deg)
    east = (math.pi / 180.0) / math.atan(1.0 / (rn * math.cos(math.radians(origin_lat_deg))))
    north = (math.pi / 180.0) / math.atan(1.0 / rm)
    return east, north


def _as_angles(values, *, name: str, limit_deg: float) -> np.ndarray:
    arr = np.asarray(values, dtype=float)
    if arr.ndim != 1 or arr.size == 0:
        raise GeodesyError(f"{name}: expected a non-empty 1-D array, got shape {arr.shape}")
    if not np.all(np.isfinite(arr)):
        raise GeodesyError(f"{name}: contains non-finite values")
    if np.any(np.abs(arr) > limit_deg):
        raise GeodesyError(f"{name}: values must lie in [-{limit_deg:g}, {limit_deg:g}] degrees")
    return arr


def _origin(origin_lat_deg, origin_lon_deg, lat: np.ndarray, lon: np.ndarray):
    if (origin_lat_deg is None) != (origin_lon_deg is None):
        raise GeodesyError("origin_lat_deg, origin_lon_deg: give both or neither")
    if origin_lat_deg is None:
        return float(lat[0]), float(lon[0])
    lat0 = _as_angles([origin_lat_deg], name="origin_lat_deg", limit_deg=90.0)[0]
    lon0 = _as_angles([origin_lon_deg], name="origin_lon_deg", limit_deg=180.0)[0]
    if abs(lat0) >= 90.0:
        raise GeodesyError(f"origin_lat_deg: must be strictly inside (-90, 90), got {lat0!r}")
    return float(lat0), float(lon0)


def _wrap_deg(delta_deg: np.ndarray) -> np.ndarray:
    """Longitudes into [-180, 180] so tracks across the antimeridian stay local.

    Values already in range are returned untouched (the modulo would add round-off).
    """
    return np.where(np.abs(delta_deg) > 180.0, (delta_deg + 180.0) % 360.0 - 180.0, delta_deg)


def latlon_to_local_xy(lat_deg: np.ndarray, lon_deg: np.ndarray, *,
                       origin_lat_deg: float | None = None,
                       origin_lon_deg: float | None = None) -> np.ndarray:
    """(N,) latitudes and longitudes [deg] -> (N, 2) local X east, Y north [m] (eq 4.12-4.15).

    The origin defaults to the first sample.
    """
    lat = _as_angles(lat_deg, name="lat_deg", limit_deg=90.0)
    lon = _as_angles(lon_deg, name="lon_deg", limit_deg=180.0)
    if lat.shape != lon.shape:
        raise GeodesyError(f"lat_deg, lon_deg: shapes differ, {lat.shape} vs {lon.shape}")
    lat0, lon0 = _origin(origin_lat_deg, origin_lon_deg, lat, lon)
    if abs(lat0) >= 90.0:
        raise GeodesyError(f"origin_lat_deg: must be strictly inside (-90, 90), got {lat0!r}")
    east, north = _metres_per_degree(lat0)
    d_lon = _wrap_deg(lon - lon0)   # eq 4.12a
    d_lat = lat - lat0              # eq 4.12b
    return np.stack([d_lon * east, d_lat * north], axis=1)


def local_xy_to_latlon(xy_m: np.ndarray, *, origin_lat_deg: float,
                       origin_lon_deg: float) -> tuple[np.ndarray, np.ndarray]:
    """Exact inverse of latlon_to_local_xy for a given origin: (N, 2) -> (lat (N,), lon (N,))."""
    xy = np.asarray(xy_m, dtype=float)
    if xy.ndim != 2 or xy.shape[1] != 2:
        raise GeodesyError(f"xy_m: expected shape (N, 2), got {xy.shape}")
    if not np.all(np.isfinite(xy)):
        raise GeodesyError("xy_m: contains non-finite values")
    dummy = np.zeros(1)
    lat0, lon0 = _origin(origin_lat_deg, origin_lon_deg, dummy, dummy)
    east, north = _metres_per_degree(lat0)
    lon = _wrap_deg(lon0 + xy[:, 0] / east)
    return lat0 + xy[:, 1] / north, lon
