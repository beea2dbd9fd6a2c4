"""The road surface an OpenDRIVE file describes, as a rcvsim RoadSurface.

At reference-line s and lateral t (plan distance to the left of the direction of travel) the
height is h = elevation(s) + t tan(superelevation(s)): the cross-section is a straight line
rolled by the superelevation angle about the reference line (positive: the road falls to the
right, the standard's sign). In the sign conventions of rcvsim.road.surface a car driving
along the reference line therefore feels bank_rad = -superelevation and
grade_rad = atan(d elevation / ds).

A world point is mapped to (s, t) by Newton steps on the closed-form reference line
(s += (q - R(s)) . T / (1 - k t)), started from the driven path's own projection, so heights
and gradients are exact (to ~1e-10 m) whatever lane is driven. The surface is given on the
driven path (attribute `path`), so the mesh, collision and friction-budget code sample it in
the path's (s, n) coordinates like a PathProfileSurface.
"""

from __future__ import annotations

import numpy as np

from rcvsim.opendrive.lane_path import OpenDriveImport
from rcvsim.paths.path import Path
from rcvsim.road.mesh import centre_line_at
from rcvsim.road.surface import GradientSurface, slopes_along

_NEWTON_STEPS = 4
# Foot-point residual along the tangent at which Newton stops: the height moves by it times
# the grade (~1e-11 m), the foot by its square times the curvature.
_CONVERGED_M = 1e-9


class OpenDriveSurface(GradientSurface):
    """path: the driven Path whose fit is the OpenDriveImport it was read with."""

    def __init__(self, *, path: Path) -> None:
        if not isinstance(getattr(path, "fit", None), OpenDriveImport):
            raise ValueError("path: expected a path read from an OpenDRIVE file (rcvsim.opendrive)")
        self.path = path
        self.source: OpenDriveImport = path.fit
        self.chain = self.source.chain
        self.is_planar = self.chain.is_level
        # Path arc length -> reference s, continued with the end slopes past the ends.
        self._sigma = path.s_m
        self._s_ref = self.source.s_ref_m

    def _s_guess(self, sigma: np.ndarray) -> np.ndarray:
        sig, ref = self._sigma, self._s_ref
        out = np.interp(sigma, sig, ref)
        lo_slope = (ref[1] - ref[0]) / (sig[1] - sig[0])
        hi_slope = (ref[-1] - ref[-2]) / (sig[-1] - sig[-2])
        out = np.where(sigma < 0.0, ref[0] + lo_slope * sigma, out)
        return np.where(sigma > sig[-1], ref[-1] + hi_slope * (sigma - sig[-1]), out)

    def reference_coordinates(self, x_m: np.ndarray, y_m: np.ndarray, s_guess: np.ndarray):
        """(s, t, heading, curvature) of world points (1-D) on the reference line."""
        chain = self.chain
        s = np.asarray(s_guess, dtype=float).copy()
        for step in range(_NEWTON_STEPS + 1):
            rx, ry, hdg, k = chain.pose(s)
            dx, dy = x_m - rx, y_m - ry
            c, sn = np.cos(hdg), np.sin(hdg)
            along = dx * c + dy * sn
            t = -dx * sn + dy * c
            # The guess from the driven path is usually that close already (one pose, no step).
            if step == _NEWTON_STEPS or np.max(np.abs(along), initial=0.0) < _CONVERGED_M:
                return s + along, t, hdg, k
            s = s + along / (1.0 - k * t)
        raise AssertionError("unreachable")

    def _height_and_gradient(self, x, y, s_guess):
        s, t, hdg, k = self.reference_coordinates(x, y, s_guess)
        e, de = self.chain.elevation(s)
        phi, dphi = self.chain.superelevation(s)
        tan_phi = np.tan(phi)
        h = e + t * tan_phi
        dh_ds = de + t * dphi * (1.0 + tan_phi ** 2)
        along = dh_ds / (1.0 - k * t)
        c, sn = np.cos(hdg), np.sin(hdg)
        return h, along * c - tan_phi * sn, along * sn + tan_phi * c

    def _on_path_points(self, s_m, lateral_m):
        s, n = np.broadcast_arrays(np.asarray(s_m, dtype=float), np.asarray(lateral_m, dtype=float))
        flat_s, flat_n = s.reshape(-1), n.reshape(-1)
        xy, heading = centre_line_at(self.path, flat_s)
        x = xy[:, 0] - flat_n * np.sin(heading)
        y = xy[:, 1] + flat_n * np.cos(heading)
        return x, y, self._s_guess(flat_s), s.shape

    def height_and_gradient_on_path(self, s_m, lateral_m) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """(height, dh/dx, dh/dy) at the points of height_on_path_m from one Newton solve:
        the collision and centre-line code need both."""
        x, y, guess, shape = self._on_path_points(s_m, lateral_m)
        h, gx, gy = self._height_and_gradient(x, y, guess)
        return h.reshape(shape), gx.reshape(shape), gy.reshape(shape)

    def height_on_path_m(self, s_m, lateral_m) -> np.ndarray:
        """Height at the point lateral_m left of the path at its arc length s_m (the point of
        rcvsim.road.mesh.centre_line_at(s) + lateral * left normal); shapes broadcast."""
        return self.height_and_gradient_on_path(s_m, lateral_m)[0]

    def gradient_on_path(self, s_m, lateral_m) -> tuple[np.ndarray, np.ndarray]:
        _, gx, gy = self.height_and_gradient_on_path(s_m, lateral_m)
        return gx, gy

    def _world(self, x_m, y_m):
        x, y = np.broadcast_arrays(np.asarray(x_m, dtype=float), np.asarray(y_m, dtype=float))
        fx, fy = x.reshape(-1), y.reshape(-1)
        sigma, _ = self.path.frenet_many(np.stack([fx, fy], axis=1))
        return self._height_and_gradient(fx, fy, self._s_guess(sigma)), x.shape

    def height_m(self, x_m, y_m) -> np.ndarray:
        (h, _, _), shape = self._world(x_m, y_m)
        return h.reshape(shape)

    def gradient(self, x_m, y_m) -> tuple[np.ndarray, np.ndarray]:
        (_, gx, gy), shape = self._world(x_m, y_m)
        return gx.reshape(shape), gy.reshape(shape)


    def feel_on_path(self, s_m) -> tuple[np.ndarray, np.ndarray]:
        """(grade_rad, bank_rad) felt on the path at arc lengths s_m (1-D), heading along it:
        feel() at those points, vectorised."""
        s = np.asarray(s_m, dtype=float)
        gx, gy = self.gradient_on_path(s, np.zeros_like(s))
        heading = np.asarray(self.path.heading_at(np.clip(s, 0.0, self.path.length_m)), dtype=float)
        tan_grade, tan_bank = slopes_along(gx, gy, heading)
        return np.arctan(tan_grade), np.arctan(tan_bank)

    def breakpoints_s_m(self) -> np.ndarray:
        """Path arc lengths of every record start of the file (geometry, profiles, lanes):
        the surface's derivatives may jump there (rcvsim.road.stations keeps a section at each)."""
        return np.unique(np.interp(self.chain.breakpoints_s_m(), self._s_ref, self._sigma))
