"""Thesis eq 4.12-4.15 against an independent ellipsoid (ECEF -> local ENU) computation."""

import math

import numpy as np
import pytest

from rcvsim.paths.geodesy import GeodesyError, latlon_to_local_xy, local_xy_to_latlon, radii_of_curvature_m

A_M = 6378137.0
F = 1.0 / 298.257223563


def _enu_reference(lat_deg, lon_deg, lat0_deg, lon0_deg):
    """East/north of points in the tangent plane at the origin, via WGS-84 ECEF coordinates."""
    e2 = F * (2.0 - F)

    def ecef(lat, lon):
        lat, lon = np.radians(lat), np.radians(lon)
        n = A_M / np.sqrt(1.0 - e2 * np.sin(lat) ** 2)
        return np.stack([n * np.cos(lat) * np.cos(lon), n * np.cos(lat) * np.sin(lon),
                         n * (1.0 - e2) * np.sin(lat)], axis=-1)

    d = ecef(np.asarray(lat_deg), np.asarray(lon_deg)) - ecef(lat0_deg, lon0_deg)
    phi, lam = math.radians(lat0_deg), math.radians(lon0_deg)
    east = np.array([-math.sin(lam), math.cos(lam), 0.0])
    north = np.array([-math.sin(phi) * math.cos(lam), -math.sin(phi) * math.sin(lam),
                      math.cos(phi)])
    return np.stack([d @ east, d @ north], axis=-1)


def test_matches_local_tangent_plane_within_1e3_relative():
    rng = np.random.default_rng(1)
    lat0, lon0 = 59.2, 17.63
    lat = lat0 + rng.uniform(-1e-3, 1e-3, 200)   # about +-110 m
    lon = lon0 + rng.uniform(-2e-3, 2e-3, 200)
    xy = latlon_to_local_xy(lat, lon, origin_lat_deg=lat0, origin_lon_deg=lon0)
    ref = _enu_reference(lat, lon, lat0, lon0)
    err = np.hypot(*(xy - ref).T)
    assert np.max(err / np.hypot(*ref.T)) < 1e-3
    assert np.max(err) < 0.05   # metres over +-110 m


def test_meridian_arc_reference():
    # Northing of 1e-4 deg equals the meridian arc length (numerical integral of M(phi)).
    lat0 = 59.2
    y = latlon_to_local_xy(np.array([lat0, lat0 + 1e-4]), np.array([17.63, 17.63]))[1, 1]
    e2 = F * (2.0 - F)
    phi = np.radians(np.linspace(lat0, lat0 + 1e-4, 201))
    m = A_M * (1.0 - e2) / (1.0 - e2 * np.sin(phi) ** 2) ** 1.5
    arc = np.trapezoid(m, phi)
    assert y == pytest.approx(arc, rel=1e-5)


def test_1e5_deg_of_latitude_is_1_11_m():
    xy = latlon_to_local_xy(np.array([59.2, 59.2 + 1e-5]), np.array([17.63, 17.63]))
    assert xy[0] == pytest.approx([0.0, 0.0], abs=0.0)
    assert xy[1, 0] == 0.0
    assert xy[1, 1] == pytest.approx(1.11, abs=0.01)


def test_radii_at_equator_and_pole():
    rn, rm = radii_of_curvature_m(0.0)
    assert rn == A_M
    assert rm == pytest.approx(A_M * (1 - F) ** 2, rel=1e-12)   # a (1 - e^2)
    rn90, rm90 = radii_of_curvature_m(90.0)
    assert rn90 == pytest.approx(rm90, rel=1e-12)               # a / sqrt(1 - e^2) at the pole


def test_inverse_round_trip_and_antimeridian():
    xy = np.array([[0.0, 0.0], [-60.0, 12.5], [30.0, 60.0]])
    lat, lon = local_xy_to_latlon(xy, origin_lat_deg=59.2, origin_lon_deg=17.63)
    back = latlon_to_local_xy(lat, lon)
    assert np.max(np.abs(back - xy)) < 1e-8
    lat, lon = local_xy_to_latlon(np.array([[0.0, 0.0], [500.0, 0.0]]),
                                  origin_lat_deg=10.0, origin_lon_deg=179.999)
    assert lon[1] < 0.0   # wrapped to the western hemisphere
    assert latlon_to_local_xy(lat, lon)[1] == pytest.approx([500.0, 0.0], abs=1e-6)


@pytest.mark.parametrize("call, message", [
    (lambda: latlon_to_local_xy(np.array([1.0, np.nan]), np.array([1.0, 2.0])),
     "lat_deg: contains non-finite values"),
    (lambda: latlon_to_local_xy(np.array([91.0]), np.array([1.0])),
     "lat_deg: values must lie in [-90, 90] degrees"),
    (lambda: latlon_to_local_xy(np.array([1.0, 2.0]), np.array([1.0])),
     "lat_deg, lon_deg: shapes differ, (2,) vs (1,)"),
    (lambda: latlon_to_local_xy(np.array([]), np.array([])),
     "lat_deg: expected a non-empty 1-D array, got shape (0,)"),
    (lambda: latlon_to_local_xy(np.array([1.0]), np.array([1.0]), origin_lat_deg=1.0),
     "origin_lat_deg, origin_lon_deg: give both or neither"),
])
def test_error_messages(call, message):
    with pytest.raises(GeodesyError) as info:
        call()
    assert str(info.value) == message
