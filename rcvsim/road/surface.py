"""Road surfaces: the height field the plants drive on and the inclination they feel.

Sign conventions (ISO 8855, world Z up):
* grade_rad = atan(dh/du) along the heading u = (cos yaw, sin yaw): > 0 when the road rises
  ahead, so gravity decelerates (Fs = m g sin(grade), eq 4.11).
* bank_rad = atan(-dh/dl) along the vehicle's left l = (-sin yaw, cos yaw): > 0 when the road
  falls to the vehicle's left, so gravity pushes toward +y (Fb = m g sin(bank), eq 4.9).
"""

from __future__ import annotations

import math
from collections.abc import Mapping, Sequence
from typing import Protocol, runtime_checkable

import numpy as np

from mpc.types import RoadFeel
from rcvsim.paths.path import Path
from rcvsim.util.errors import InputError
from rcvsim.util.numbers import real_number

# Central-difference step for gradients of surfaces without a closed form. Heights are
# piecewise quadratic in s and linear across, so the truncation error is negligible; the step
# spans several 0.01 m path segments so polyline facets do not show.
_FD_STEP_M = 0.05
_GRADE_MAX = 1.0


class SurfaceConfigError(InputError):
    """A surface definition is invalid; the message names the field and what is allowed."""


@runtime_checkable
class RoadSurface(Protocol):
    """Height field z = h(x, y) of the road and its derived quantities."""

    is_planar: bool   # True when the whole surface is one plane

    def height_m(self, x_m: np.ndarray, y_m: np.ndarray) -> np.ndarray:
        """Height [m] at world (x, y); vectorised, same shape as the inputs."""

    def normal(self, x_m: np.ndarray, y_m: np.ndarray) -> np.ndarray:
        """(..., 3) unit upward normal at world (x, y)."""

    def feel(self, *, x_m: float, y_m: float, yaw_rad: float) -> RoadFeel:
        """Grade and bank felt by a vehicle at (x, y) heading yaw_rad."""


def normal_from_gradient(gx: np.ndarray, gy: np.ndarray) -> np.ndarray:
    n = np.stack([-gx, -gy, np.ones_like(gx)], axis=-1)
    return n / np.linalg.norm(n, axis=-1, keepdims=True)


def slopes_along(gx: np.ndarray, gy: np.ndarray, heading_rad: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """(tan grade, tan bank) felt heading heading_rad where the gradient is (gx, gy): the rise
    along the heading and the fall to its left; arrays broadcast (_feel_from_gradient for one
    point, in math's scalar functions)."""
    c, s = np.cos(heading_rad), np.sin(heading_rad)
    return gx * c + gy * s, gx * s - gy * c


def _feel_from_gradient(gx: float, gy: float, yaw_rad: float) -> RoadFeel:
    c, s = math.cos(yaw_rad), math.sin(yaw_rad)
    along = gx * c + gy * s
    left = -gx * s + gy * c
    return RoadFeel(grade_rad=math.atan(along), bank_rad=math.atan(-left))


class GradientSurface:
    """What a surface with `gradient` (and, along a path, `gradient_on_path`) derives from
    them: its normals and the grade and bank a vehicle feels."""

    def normal(self, x_m, y_m) -> np.ndarray:
        """(..., 3) unit upward normal at world (x, y)."""
        gx, gy = self.gradient(x_m, y_m)
        return normal_from_gradient(gx, gy)

    def normal_on_path(self, s_m, lateral_m) -> np.ndarray:
        """(..., 3) unit upward normal at the points of height_on_path_m."""
        gx, gy = self.gradient_on_path(s_m, lateral_m)
        return normal_from_gradient(gx, gy)

    def feel(self, *, x_m: float, y_m: float, yaw_rad: float) -> RoadFeel:
        gx, gy = self.gradient(np.array([x_m]), np.array([y_m]))
        return _feel_from_gradient(float(gx[0]), float(gy[0]), yaw_rad)


def _number(value, *, name: str) -> float:
    return real_number(value, name=name, error=SurfaceConfigError)


def _at(where: str | None, name: str) -> str:
    """A field's name in error messages: `<where>.<name>` (the scenario's `surface.grade`), or
    the bare argument name for a surface built in code."""
    return name if where is None else f"{where}.{name}"


class FlatSurface:
    """The horizontal plane z = 0."""

    is_planar = True

    def height_m(self, x_m, y_m) -> np.ndarray:
        x, y = np.broadcast_arrays(np.asarray(x_m, dtype=float), np.asarray(y_m, dtype=float))
        return np.zeros(x.shape)

    def normal(self, x_m, y_m) -> np.ndarray:
        x, _ = np.broadcast_arrays(np.asarray(x_m, dtype=float), np.asarray(y_m, dtype=float))
        return normal_from_gradient(np.zeros(x.shape), np.zeros(x.shape))

    def feel(self, *, x_m: float, y_m: float, yaw_rad: float) -> RoadFeel:
        return RoadFeel(grade_rad=0.0, bank_rad=0.0)


class InclinedPlane:
    """A plane falling by `grade` (rise/run, 0.10 = 10 %) along downhill_heading_rad.

    h(p) = -grade * ((p - origin) . d), d = (cos, sin)(downhill_heading_rad). A vehicle heading
    downhill feels grade_rad = -atan(grade), bank 0; after a 90 deg left turn the downhill
    side is on its right, so it feels bank_rad = -atan(grade).
    """

    is_planar = True

    def __init__(self, *, grade: float, downhill_heading_rad: float,
                 origin_xy_m: Sequence[float] = (0.0, 0.0), where: str | None = None) -> None:
        # where: the surface's place in error messages (the scenario's `surface`).
        self.grade = _number(grade, name=_at(where, "grade"))
        if not 0.0 <= self.grade <= _GRADE_MAX:
            raise SurfaceConfigError(f"{_at(where, 'grade')}: must be in [0, {_GRADE_MAX:g}] (rise/run), "
                                     f"got {grade!r}")
        self.downhill_heading_rad = _number(downhill_heading_rad, name=_at(where, "downhill_heading_rad"))
        try:
            ox, oy = origin_xy_m
        except (TypeError, ValueError):
            raise SurfaceConfigError(f"{_at(where, 'origin_xy_m')}: expected two numbers, got "
                                     f"{origin_xy_m!r}") from None
        self.origin_xy_m = (_number(ox, name=_at(where, "origin_xy_m")),
                            _number(oy, name=_at(where, "origin_xy_m")))
        self._dx = math.cos(self.downhill_heading_rad)
        self._dy = math.sin(self.downhill_heading_rad)
        # Gradient of h: constant.
        self._gx = -self.grade * self._dx
        self._gy = -self.grade * self._dy

    def height_m(self, x_m, y_m) -> np.ndarray:
        x = np.asarray(x_m, dtype=float) - self.origin_xy_m[0]
        y = np.asarray(y_m, dtype=float) - self.origin_xy_m[1]
        return self._gx * x + self._gy * y

    def normal(self, x_m, y_m) -> np.ndarray:
        x, _ = np.broadcast_arrays(np.asarray(x_m, dtype=float), np.asarray(y_m, dtype=float))
        return normal_from_gradient(np.full(x.shape, self._gx), np.full(x.shape, self._gy))

    def feel(self, *, x_m: float, y_m: float, yaw_rad: float) -> RoadFeel:
        return _feel_from_gradient(self._gx, self._gy, yaw_rad)


def _knots(profile, *, name: str) -> tuple[np.ndarray, np.ndarray]:
    """Validate (s_m, value) knots: at least one, s strictly increasing, all finite."""
    try:
        items = list(profile)
    except TypeError:
        raise SurfaceConfigError(f"{name}: expected a list of [s_m, value] pairs, got "
                                 f"{profile!r}") from None
    if not items:
        raise SurfaceConfigError(f"{name}: expected at least one [s_m, value] pair")
    s, v = [], []
    for i, item in enumerate(items):
        if isinstance(item, (str, bytes)) or not hasattr(item, "__len__") or len(item) != 2:
            raise SurfaceConfigError(f"{name}[{i}]: expected a pair [s_m, value], got {item!r}")
        s.append(_number(item[0], name=f"{name}[{i}]"))
        v.append(_number(item[1], name=f"{name}[{i}]"))
    s_arr, v_arr = np.array(s), np.array(v)
    if np.any(np.diff(s_arr) <= 0.0):
        raise SurfaceConfigError(f"{name}: knot s_m values must be strictly increasing")
    if np.any(np.abs(v_arr) > _GRADE_MAX):
        raise SurfaceConfigError(f"{name}: values must be in [-{_GRADE_MAX:g}, {_GRADE_MAX:g}] "
                                 f"(rise/run)")
    return s_arr, v_arr


class PathProfileSurface(GradientSurface):
    """A road surface defined along a path by grade and cross-slope profiles.

    grade_profile, cross_slope_profile: (s_m, value) knots in rise/run, linearly interpolated
    in arc length and held constant outside the knots.
    * grade > 0: the road rises along the path direction. The centre-line height is
      h_c(s) = integral_0^s grade (exactly; piecewise quadratic), h_c(0) = 0.
    * cross_slope > 0: the road FALLS to the LEFT of the path direction, so a vehicle driving
      along the path feels bank_rad = atan(cross_slope). Superelevation that tilts a vehicle
      toward the curve centre is therefore POSITIVE in a LEFT-hand curve (centre on the left)
      and NEGATIVE in a right-hand curve: its sign is that of the path curvature.
    Height at (x, y): with the smooth curvilinear coordinates (s, n) of Path.frenet_many
    (n left positive), h = h_c(s) - cross_slope(s) * n. Beyond the path ends the road is
    continued straight along the end tangent (s extends past 0 or the length, end values held).
    """

    is_planar = False

    def __init__(self, *, path: Path, grade_profile: Sequence[tuple[float, float]],
                 cross_slope_profile: Sequence[tuple[float, float]], where: str | None = None) -> None:
        # where: the surface's place in error messages (the scenario's `surface`).
        if not isinstance(path, Path):
            raise SurfaceConfigError(f"{_at(where, 'path')}: expected a rcvsim.paths.path.Path, got "
                                     f"{type(path).__name__}")
        self.path = path
        self._grade_s, self._grade_v = _knots(grade_profile, name=_at(where, "grade"))
        self._cross_s, self._cross_v = _knots(cross_slope_profile, name=_at(where, "cross_slope"))
        self.is_planar = bool(np.all(self._grade_v == 0.0) and np.all(self._cross_v == 0.0))
        # Cumulative integral of grade at its knots (from the first knot).
        g, s = self._grade_v, self._grade_s
        self._grade_cum = np.concatenate([[0.0], np.cumsum(0.5 * (g[1:] + g[:-1]) * np.diff(s))])
        self._h_at_zero = float(self._grade_integral(np.array([0.0]))[0])

    def grade_at(self, s_m) -> np.ndarray:
        return np.interp(np.asarray(s_m, dtype=float), self._grade_s, self._grade_v)

    def cross_slope_at(self, s_m) -> np.ndarray:
        return np.interp(np.asarray(s_m, dtype=float), self._cross_s, self._cross_v)

    def centre_height_m(self, s_m) -> np.ndarray:
        """h_c(s) = integral of grade from 0 to s (s may lie outside the path)."""
        s = np.asarray(s_m, dtype=float)
        return self._grade_integral(s.reshape(-1)).reshape(s.shape) - self._h_at_zero

    def _grade_integral(self, s: np.ndarray) -> np.ndarray:
        ks, kv, cum = self._grade_s, self._grade_v, self._grade_cum
        j = np.clip(np.searchsorted(ks, s, side="right") - 1, 0, len(ks) - 1)
        u = s - ks[j]
        slope = np.zeros_like(u)
        if len(ks) > 1:
            jj = np.minimum(j, len(ks) - 2)
            inside = (s >= ks[0]) & (s < ks[-1])
            slope = np.where(inside, (kv[jj + 1] - kv[jj]) / (ks[jj + 1] - ks[jj]), 0.0)
        out = cum[j] + kv[j] * u + 0.5 * slope * u * u
        before = s < ks[0]
        return np.where(before, kv[0] * (s - ks[0]), out)

    def height_m(self, x_m, y_m) -> np.ndarray:
        x, y = np.broadcast_arrays(np.asarray(x_m, dtype=float), np.asarray(y_m, dtype=float))
        if self.is_planar:
            return np.zeros(x.shape)
        s, n = self.path.frenet_many(np.stack([x.reshape(-1), y.reshape(-1)], axis=1))
        h = self.centre_height_m(s) - self.cross_slope_at(s) * n
        return h.reshape(x.shape)

    def breakpoints_s_m(self) -> np.ndarray:
        """(K,) arc lengths where the profiles have knots: the cross slope (so the height away
        from the centre line) has a kink there and the grade a kink in its derivative. A
        surface mesh keeps a cross-section at each one (rcvsim.road.stations)."""
        return np.unique(np.concatenate([self._grade_s, self._cross_s]))

    def height_on_path_m(self, s_m, lateral_m) -> np.ndarray:
        """Height of the point lateral_m left of self.path at arc length s_m (the point
        rcvsim.road.mesh.centre_line_at(s) + lateral * left normal, continued straight past the
        ends); shapes broadcast. frenet_many maps that point back to (s_m, lateral_m), so this
        is height_m there (to ~1e-10 m) without the projection, which costs ~10 us a point."""
        s, n = np.broadcast_arrays(np.asarray(s_m, dtype=float), np.asarray(lateral_m, dtype=float))
        return self.centre_height_m(s) - self.cross_slope_at(s) * n

    def gradient_on_path(self, s_m, lateral_m) -> tuple[np.ndarray, np.ndarray]:
        """(dh/dx, dh/dy) at the points of height_on_path_m, from dh/ds (along the tangent,
        stretched by 1 / (1 - n kappa)) and dh/dn = -cross_slope (along the left normal);
        kappa and d cross_slope / ds by central differences over 0.05 m, like gradient()."""
        s, n = np.broadcast_arrays(np.asarray(s_m, dtype=float), np.asarray(lateral_m, dtype=float))
        d = _FD_STEP_M
        path = self.path
        inside = np.clip(s, 0.0, path.length_m)
        heading = np.asarray(path.heading_at(inside.reshape(-1)), dtype=float).reshape(s.shape)
        kappa = (np.asarray(path.heading_at(np.clip(s + d, 0.0, path.length_m).reshape(-1))).reshape(s.shape)
                 - np.asarray(path.heading_at(np.clip(s - d, 0.0, path.length_m).reshape(-1))).reshape(s.shape)
                 ) / (2.0 * d)
        dc_ds = (self.cross_slope_at(s + d) - self.cross_slope_at(s - d)) / (2.0 * d)
        dh_ds = (self.centre_height_m(s + d) - self.centre_height_m(s - d)) / (2.0 * d) - dc_ds * n
        dh_dn = -self.cross_slope_at(s)
        along = dh_ds / (1.0 - n * kappa)
        c, sn = np.cos(heading), np.sin(heading)
        return along * c - dh_dn * sn, along * sn + dh_dn * c

    def height_and_gradient_on_path(self, s_m, lateral_m) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """(height_on_path_m, *gradient_on_path): the same call as OpenDriveSurface's, which
        solves for both at once."""
        gx, gy = self.gradient_on_path(s_m, lateral_m)
        return self.height_on_path_m(s_m, lateral_m), gx, gy

    def gradient(self, x_m, y_m) -> tuple[np.ndarray, np.ndarray]:
        """(dh/dx, dh/dy) by central differences of height_m, step 0.05 m; same shape."""
        x, y = np.broadcast_arrays(np.asarray(x_m, dtype=float), np.asarray(y_m, dtype=float))
        fx, fy = x.reshape(-1), y.reshape(-1)
        d = _FD_STEP_M
        xs = np.concatenate([fx + d, fx - d, fx, fx])
        ys = np.concatenate([fy, fy, fy + d, fy - d])
        h = self.height_m(xs, ys).reshape(4, -1)
        gx = (h[0] - h[1]) / (2.0 * d)
        gy = (h[2] - h[3]) / (2.0 * d)
        return gx.reshape(x.shape), gy.reshape(x.shape)



_ACCEPTED_KEYS: dict[str, tuple[str, ...]] = {
    "flat": ("type",),
    "inclined_plane": ("type", "grade", "downhill_heading_rad", "origin_xy_m"),
    "profile": ("type", "grade", "cross_slope"),
}


def surface_from_config(config: Mapping, *, path: Path) -> RoadSurface:
    """Build a surface from a scenario's `surface:` mapping.

    {type: flat} | {type: inclined_plane, grade: 0.1, downhill_heading_rad: 0.0,
    [origin_xy_m: [x, y]]} | {type: profile, [grade: [[s, g], ...]], [cross_slope: [[s, c],
    ...]]} (profiles default to [[0, 0]]). {type: opendrive}, the surface of a path read from
    an OpenDRIVE file, is built a floor up (rcvsim.loop.world), where rcvsim.opendrive is known.
    """
    if not isinstance(config, Mapping):
        raise SurfaceConfigError(f"surface: expected a mapping with a 'type', got {config!r}")
    kind = config.get("type")
    if kind not in _ACCEPTED_KEYS:
        raise SurfaceConfigError(f"surface.type: unknown surface type {kind!r}; accepted: "
                                 f"{', '.join(_ACCEPTED_KEYS)}")
    accepted = _ACCEPTED_KEYS[kind]
    unknown = sorted(set(config) - set(accepted), key=str)
    if unknown:
        raise SurfaceConfigError(f"surface.{unknown[0]}: unknown key for type {kind}; accepted: "
                                 f"{', '.join(accepted)}")
    if kind == "flat":
        return FlatSurface()
    if kind == "inclined_plane":
        for key in ("grade", "downhill_heading_rad"):
            if key not in config:
                raise SurfaceConfigError(f"surface.{key}: missing (required for type inclined_plane)")
        return InclinedPlane(grade=config["grade"], downhill_heading_rad=config["downhill_heading_rad"],
                             origin_xy_m=config.get("origin_xy_m", (0.0, 0.0)), where="surface")
    return PathProfileSurface(path=path, grade_profile=config.get("grade", [[0.0, 0.0]]),
                              cross_slope_profile=config.get("cross_slope", [[0.0, 0.0]]), where="surface")
