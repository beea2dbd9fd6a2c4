"""Plan-view geometry of one road: each record evaluated in closed form from its own start.

* line, arc: exact.
* spiral (Euler spiral / clothoid): curvature k0 + c u, heading h + k0 u + c u^2 / 2; the
  position is the Fresnel integral (scipy.special.fresnel) about the point where the
  curvature would be zero. Where that point lies so far away that the Fresnel arguments are
  large (a spiral whose curvature barely changes) the same integral is taken by Gauss-Legendre
  quadrature instead, which is then exact to ~1e-12 m.
* poly3 (v(u) in the local frame) and paramPoly3 (u(p), v(p), pRange arcLength or
  normalized): the curve is parameterised by its true arc length, found by Newton steps on
  a Gauss-Legendre arc-length table. A paramPoly3 whose true length differs from its length
  attribute is spread over [s, s + length] in proportion.

`PlanView` checks that every record starts where the previous one ends (within
GAP_TOLERANCE_M and HEADING_TOLERANCE_RAD) and that the records cover the road's length.
"""

from __future__ import annotations

import math
from collections.abc import Sequence

import numpy as np
from scipy.special import fresnel

from rcvsim.opendrive.profiles import record_groups
from rcvsim.opendrive.records import Arc, Geometry, Line, ParamPoly3, Poly3, Spiral
from rcvsim.util.errors import InputError

# A record may start this far from where the previous one ends (position, heading). Tools
# write 6-17 significant digits; a larger gap is a broken file, not rounding.
GAP_TOLERANCE_M = 0.01
HEADING_TOLERANCE_RAD = 1e-3
# The record's s attributes and the road's length must agree with the summed lengths this well.
S_TOLERANCE_M = 1e-3
# Fresnel arguments beyond this lose digits to the huge phase pi t^2 / 2; quadrature instead.
_FRESNEL_ARG_MAX = 50.0
_GL_NODES, _GL_WEIGHTS = np.polynomial.legendre.leggauss(8)
# Arc-length table of a polynomial record: one Gauss-Legendre interval per this much parameter
# length (and at least _TABLE_MIN intervals): the speed is smooth, 8 nodes leave ~1e-13 m.
_TABLE_STEP_M = 1.0
_TABLE_MIN = 16
_NEWTON_STEPS = 4


class GeometryError(InputError):
    """The plan view is inconsistent; the message names the record (the caller adds file/road)."""


def _rotate(h: float, lu: np.ndarray, lv: np.ndarray, x0: float, y0: float) -> tuple[np.ndarray, np.ndarray]:
    c, s = math.cos(h), math.sin(h)
    return x0 + c * lu - s * lv, y0 + s * lu + c * lv


def _spiral_xy(g: Geometry, u: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    k0, k1 = g.shape.curv_start_1pm, g.shape.curv_end_1pm
    c = (k1 - k0) / g.length_m
    t_scale = math.sqrt(abs(c) / math.pi) if c != 0.0 else 0.0
    shift = k0 / c if c != 0.0 else math.inf
    if c == 0.0 or max(abs(shift), abs(shift + g.length_m)) * t_scale > _FRESNEL_ARG_MAX:
        return _quadrature_xy(g, u, k0=k0, c=c)
    # theta(u) = sign (pi / 2) t^2 + phi0 with t = (u + k0 / c) sqrt(|c| / pi).
    phi0 = g.hdg_rad - k0 * k0 / (2.0 * c)
    sign = 1.0 if c > 0.0 else -1.0
    s0, c0 = fresnel(shift * t_scale)
    s1, c1 = fresnel((u + shift) * t_scale)
    z = np.exp(1j * phi0) * (1.0 / t_scale) * ((c1 - c0) + 1j * sign * (s1 - s0))
    return g.x_m + z.real, g.y_m + z.imag


def _quadrature_xy(g: Geometry, u: np.ndarray, *, k0: float, c: float) -> tuple[np.ndarray, np.ndarray]:
    """integral_0^u exp(i theta) by composite 8-node Gauss-Legendre, sub-intervals <= 0.5 m
    and <= 0.05 rad of turn (the integrand is then a low-order polynomial to 1e-16)."""
    turn = abs(k0) * g.length_m + 0.5 * abs(c) * g.length_m ** 2
    n = max(1, int(math.ceil(max(g.length_m / 0.5, turn / 0.05))))
    edges = np.linspace(0.0, g.length_m, n + 1)
    mid, half = 0.5 * (edges[1:] + edges[:-1]), 0.5 * np.diff(edges)
    def integral(a, b):
        m, hw = 0.5 * (a + b), 0.5 * (b - a)
        tau = m[..., None] + hw[..., None] * _GL_NODES
        theta = g.hdg_rad + k0 * tau + 0.5 * c * tau * tau
        return hw * np.sum(_GL_WEIGHTS * np.exp(1j * theta), axis=-1)
    full = np.concatenate([[0.0], np.cumsum(integral(mid - half, mid + half))])
    j = np.clip(np.searchsorted(edges, u, side="right") - 1, 0, n - 1)
    z = full[j] + integral(edges[j], u)
    return g.x_m + z.real, g.y_m + z.imag


class _Cubic2D:
    """A polynomial curve (u(p), v(p)) of the local frame, evaluated by its arc length."""

    def __init__(self, u: tuple[float, ...], v: tuple[float, ...], *, p_end: float | None, length_m: float) -> None:
        self.u = np.polynomial.Polynomial(u)
        self.v = np.polynomial.Polynomial(v)
        self.du, self.dv = self.u.deriv(), self.v.deriv()
        self.ddu, self.ddv = self.du.deriv(), self.dv.deriv()
        if p_end is None:       # poly3: u = p, find p where the arc length reaches length_m
            p_end = self._solve_poly3_end(length_m)
        self.p_end = p_end
        n = max(_TABLE_MIN, int(math.ceil(p_end * self._speed_bound() / _TABLE_STEP_M)))
        self.table_p = np.linspace(0.0, p_end, n + 1)
        self.table_s = np.concatenate([[0.0], np.cumsum(self._integral(self.table_p[:-1], self.table_p[1:]))])
        self.true_length_m = float(self.table_s[-1])

    def degenerate(self) -> str | None:
        """Why the curve has no heading somewhere (it stands still: du/dp = dv/dp = 0), or None."""
        p = np.linspace(0.0, self.p_end, 1025)
        speed = self._speed(p)
        if not np.all(np.isfinite(speed)) or self.true_length_m <= 1e-9 or not self.p_end > 0.0:
            return "its curve has no length (every coefficient but a is zero)"
        stop = int(np.argmin(speed))
        if speed[stop] <= 1e-9 * float(np.max(speed)):
            return f"its curve stands still at p = {p[stop]:.6g} (du/dp = dv/dp = 0): no heading there"
        return None

    def _speed(self, p):
        return np.hypot(self.du(p), self.dv(p))

    def _speed_bound(self) -> float:
        return max(1e-9, float(np.max(self._speed(np.linspace(0.0, self.p_end, 33)))))

    def _integral(self, a, b):
        a, b = np.asarray(a, float), np.asarray(b, float)
        m, hw = 0.5 * (a + b), 0.5 * (b - a)
        return hw * np.sum(_GL_WEIGHTS * self._speed(m[..., None] + hw[..., None] * _GL_NODES), axis=-1)

    def _solve_poly3_end(self, length_m: float) -> float:
        p = length_m
        for _ in range(50):
            n = max(_TABLE_MIN, int(math.ceil(p / _TABLE_STEP_M)))
            edges = np.linspace(0.0, p, n + 1)
            s = float(np.sum(self._integral(edges[:-1], edges[1:])))
            step = (s - length_m) / float(self._speed(p))
            p -= step
            if abs(step) < 1e-13 * max(1.0, length_m):
                break
        return p

    def parameter_at(self, sigma: np.ndarray) -> np.ndarray:
        """p with arc length sigma from p = 0 (sigma within [0, true_length_m])."""
        tp, ts = self.table_p, self.table_s
        j = np.clip(np.searchsorted(ts, sigma, side="right") - 1, 0, len(tp) - 2)
        p = np.interp(sigma, ts, tp)
        for _ in range(_NEWTON_STEPS):
            p = p - (ts[j] + self._integral(tp[j], p) - sigma) / self._speed(p)
        return p

    def local(self, sigma: np.ndarray):
        """(u, v, tangent angle, curvature) at arc lengths sigma."""
        p = self.parameter_at(sigma)
        du, dv = self.du(p), self.dv(p)
        curvature = (du * self.ddv(p) - dv * self.ddu(p)) / np.hypot(du, dv) ** 3
        return self.u(p), self.v(p), np.arctan2(dv, du), curvature


class Record:
    """One geometry record ready for evaluation at u in [0, length_m] from its start."""

    def __init__(self, geometry: Geometry, *, hdg_offset_rad: float = 0.0, where: str | None = None) -> None:
        # where: the record's place in error messages (planView/geometry[i]); its kind follows.
        self.g = geometry
        self.hdg_offset_rad = hdg_offset_rad     # 2 pi multiples keeping headings unwrapped
        shape = geometry.shape
        self._curve = None
        if isinstance(shape, Poly3):
            self._curve = _Cubic2D((0.0, 1.0), (shape.a, shape.b, shape.c, shape.d), p_end=None,
                                   length_m=geometry.length_m)
        elif isinstance(shape, ParamPoly3):
            p_end = geometry.length_m if shape.p_range == "arcLength" else 1.0
            self._curve = _Cubic2D(shape.u, shape.v, p_end=p_end, length_m=geometry.length_m)
        problem = self._curve.degenerate() if self._curve is not None else None
        if problem is not None:
            at = geometry.kind if where is None else f"{where}/{geometry.kind}"
            raise GeometryError(f"{at}: {problem}")

    def evaluate(self, u: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
        """(x, y, heading, curvature) at u (M,), u within [0, length_m]."""
        g, shape = self.g, self.g.shape
        u = np.asarray(u, dtype=float)
        h = g.hdg_rad + self.hdg_offset_rad
        if isinstance(shape, Line):
            x, y = _rotate(h, u, np.zeros_like(u), g.x_m, g.y_m)
            return x, y, np.full_like(u, h), np.zeros_like(u)
        if isinstance(shape, Arc):
            k = shape.curvature_1pm
            if k == 0.0:
                x, y = _rotate(h, u, np.zeros_like(u), g.x_m, g.y_m)
            else:
                x = g.x_m + (np.sin(h + k * u) - math.sin(h)) / k
                y = g.y_m - (np.cos(h + k * u) - math.cos(h)) / k
            return x, y, h + k * u, np.full_like(u, k)
        if isinstance(shape, Spiral):
            k0 = shape.curv_start_1pm
            c = (shape.curv_end_1pm - k0) / g.length_m
            x, y = _spiral_xy(g, u)
            return x, y, h + k0 * u + 0.5 * c * u * u, k0 + c * u
        sigma = u * (self._curve.true_length_m / g.length_m)
        lu, lv, angle, curvature = self._curve.local(sigma)
        x, y = _rotate(h, lu, lv, g.x_m, g.y_m)
        return x, y, h + angle, curvature

    def curvature_slope(self, u: np.ndarray) -> np.ndarray:
        """d curvature / du (M,): exact for line, arc, spiral; central differences (1 mm) on the
        polynomial records."""
        shape, length = self.g.shape, self.g.length_m
        u = np.asarray(u, dtype=float)
        if isinstance(shape, (Line, Arc)):
            return np.zeros_like(u)
        if isinstance(shape, Spiral):
            return np.full_like(u, (shape.curv_end_1pm - shape.curv_start_1pm) / length)
        d = min(1e-3, 0.25 * length)
        a, b = np.clip(u - d, 0.0, length), np.clip(u + d, 0.0, length)
        return (self.evaluate(b)[3] - self.evaluate(a)[3]) / (b - a)


class _SimpleRecords:
    """The line and arc records of a plan view as arrays, evaluated for many records at once
    (a road may hold 100 000 records; a Python call per record cost most of its set-up)."""

    def __init__(self, records: Sequence[Record]) -> None:
        self.is_simple = np.array([isinstance(r.g.shape, (Line, Arc)) for r in records])
        self.x_m = np.array([r.g.x_m for r in records])
        self.y_m = np.array([r.g.y_m for r in records])
        self.hdg_rad = np.array([r.g.hdg_rad + r.hdg_offset_rad for r in records])
        # cos and sin of each start heading as Record.evaluate computes them (math, per record)
        self.cos_hdg = np.array([math.cos(h) for h in self.hdg_rad])
        self.sin_hdg = np.array([math.sin(h) for h in self.hdg_rad])
        self.curvature_1pm = np.array([r.g.shape.curvature_1pm if isinstance(r.g.shape, Arc) else 0.0
                                       for r in records])
        self.length_m = np.array([r.g.length_m for r in records])

    def evaluate(self, k: np.ndarray, u: np.ndarray) -> np.ndarray:
        """(4, M) x, y, heading, curvature of line/arc records k (M,) at u (M,) from their
        starts (clipped into each record), with Record.evaluate's formulas."""
        u = np.clip(u, 0.0, self.length_m[k])
        h, curv = self.hdg_rad[k], self.curvature_1pm[k]
        x = self.x_m[k] + self.cos_hdg[k] * u
        y = self.y_m[k] + self.sin_hdg[k] * u
        bent = curv != 0.0
        if np.any(bent):
            kb, hb, ub = curv[bent], h[bent], u[bent]
            x[bent] = self.x_m[k][bent] + (np.sin(hb + kb * ub) - self.sin_hdg[k][bent]) / kb
            y[bent] = self.y_m[k][bent] - (np.cos(hb + kb * ub) - self.cos_hdg[k][bent]) / kb
        return np.stack([x, y, h + curv * u, curv])


def _simple_or_each(records: Sequence[Record], simple: _SimpleRecords,
                    u: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """(x, y, heading) of each record at its own u (one value per record); simple: the
    records' _SimpleRecords."""
    out = np.empty((4, len(records)))
    at = np.nonzero(simple.is_simple)[0]
    out[:, at] = simple.evaluate(at, u[at])
    for i in np.nonzero(~simple.is_simple)[0]:
        out[:, i] = [float(v[0]) for v in records[i].evaluate(np.array([u[i]]))]
    return out[0], out[1], out[2]


def join_offset(*, end: tuple[float, float, float], start: tuple[float, float, float]
                ) -> tuple[float, float, float]:
    """How a piece starting at pose `start` (x, y, heading) continues one ending at `end`:
    (heading offset, the multiple of 2 pi that keeps the heading unwrapped across the join;
    plan gap [m]; heading miss [rad] left after the offset). The caller judges the tolerances."""
    ex, ey, eh = end
    sx, sy, sh = start
    offset = 2.0 * math.pi * round((eh - sh) / (2.0 * math.pi))
    return offset, math.hypot(sx - ex, sy - ey), abs(sh + offset - eh)


class PlanView:
    """A road's reference line: s in [0, length_m] -> position, heading (unwrapped), curvature."""

    def __init__(self, geometries: tuple[Geometry, ...], *, length_m: float) -> None:
        raw = [Record(g, where=f"planView/geometry[{i}]") for i, g in enumerate(geometries)]
        # Each record's pose at its start and its end, without heading offsets, in one batch:
        # a road of 100 000 records spent most of its set-up in two calls per record.
        simple = _SimpleRecords(raw)
        starts = _simple_or_each(raw, simple, np.zeros(len(raw)))
        ends = _simple_or_each(raw, simple, simple.length_m)
        records: list[Record] = []
        offset = 0.0
        for i, g in enumerate(geometries):
            if i == 0:
                if abs(g.s_m) > S_TOLERANCE_M:
                    raise GeometryError(f"planView/geometry[0]: attribute 's' must be 0, got {g.s_m:g}")
                records.append(raw[0])
                continue
            prev = records[-1]
            end_s = prev.g.s_m + prev.g.length_m
            if abs(g.s_m - end_s) > S_TOLERANCE_M:
                raise GeometryError(f"planView/geometry[{i}]: attribute 's' is {g.s_m:.6g} but geometry[{i - 1}] "
                                    f"ends at s {end_s:.6g}")
            ex, ey, eh = ends[0][i - 1], ends[1][i - 1], ends[2][i - 1] + prev.hdg_offset_rad
            sx, sy, sh = starts[0][i], starts[1][i], starts[2][i]
            offset, gap, miss = join_offset(end=(ex, ey, eh), start=(sx, sy, sh))
            if gap > GAP_TOLERANCE_M:
                raise GeometryError(f"planView/geometry[{i}]: starts {gap:.3f} m from where geometry[{i - 1}] "
                                    f"({prev.g.kind}) ends (x {ex:.3f}, y {ey:.3f}); the tolerance is "
                                    f"{GAP_TOLERANCE_M:g} m")
            if miss > HEADING_TOLERANCE_RAD:
                raise GeometryError(f"planView/geometry[{i}]: starts at heading {sh:.6f} rad, geometry[{i - 1}] "
                                    f"({prev.g.kind}) ends at {eh - offset:.6f} rad; the tolerance is "
                                    f"{HEADING_TOLERANCE_RAD:g} rad")
            records.append(raw[i] if offset == 0.0 else Record(g, hdg_offset_rad=offset))
        end_s = records[-1].g.s_m + records[-1].g.length_m
        if abs(end_s - length_m) > S_TOLERANCE_M:
            raise GeometryError(f"planView: the geometry records end at s {end_s:.6g}, the road's length "
                                f"attribute is {length_m:.6g}")
        self.records = tuple(records)
        self.length_m = float(length_m)
        self._starts = np.array([r.g.s_m for r in records])
        self._simple = _SimpleRecords(records)

    def evaluate(self, s_m: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
        """(x, y, heading, curvature), each shaped like s_m; s_m clipped into each record."""
        s = np.asarray(s_m, dtype=float).reshape(-1)
        out = np.empty((4, s.size))
        j = np.clip(np.searchsorted(self._starts, s, side="right") - 1, 0, len(self.records) - 1)
        simple = self._simple.is_simple[j]
        if np.any(simple):
            at = np.nonzero(simple)[0]
            out[:, at] = self._simple.evaluate(j[at], s[at] - self._starts[j[at]])
        if not np.all(simple):
            rest = np.nonzero(~simple)[0]
            for k, idx in record_groups(self._starts, s[rest]):
                record = self.records[k]
                u = np.clip(s[rest[idx]] - record.g.s_m, 0.0, record.g.length_m)
                out[:, rest[idx]] = np.stack(record.evaluate(u))
        shape = np.shape(s_m)
        return tuple(row.reshape(shape) for row in out)

    def curvature_slope(self, s_m: np.ndarray) -> np.ndarray:
        s = np.asarray(s_m, dtype=float).reshape(-1)
        out = np.zeros(s.size)        # lines and arcs: constant curvature
        j = np.clip(np.searchsorted(self._starts, s, side="right") - 1, 0, len(self.records) - 1)
        rest = np.nonzero(~self._simple.is_simple[j])[0]
        for k, idx in record_groups(self._starts, s[rest]):
            record = self.records[k]
            at = rest[idx]
            out[at] = record.curvature_slope(np.clip(s[at] - record.g.s_m, 0.0, record.g.length_m))
        return out.reshape(np.shape(s_m))

    def record_starts_s_m(self) -> np.ndarray:
        return self._starts.copy()
