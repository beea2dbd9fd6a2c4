"""Reference generation of thesis §4.1.4.

A ReferencePath holds the offline part: reference points [Xr, Yr] spaced `spacing_m` apart,
their headings (atan2 of successive points, unwrapped, eq 4.3 corrected) and the heading
increments from which yaw-rate (eq 4.4) and steering (eq 4.5, 4.6) references follow. The
ReferenceGenerator does the online part each control step: find the closest reference point
(a windowed search around the previous one, so a 100k-point path costs no more than a short
one), pick every zeta-th point ahead (eq 4.7, clamped to >= 1) and assemble the state and input
references over the horizon.

Where the differences of eq 4.3-4.6 are taken is an implementation choice. §4.1.4 says the
selected points [Xr(n + xi), Yr(n + xi)] "are used to calculate references ... with (4.3) -
(4.6)", so by default (differences="horizon") the heading is the chord heading from one selected
point to the next and the yaw-rate and steering references come from the heading change between
successive chords over their arc length zeta * spacing. A curvature step then shows up in the
steering reference as a two-sample ramp whose timing follows where the step lies between the
samples, and the heading reference leads the tangent by half a step. differences="path" takes the
differences between neighbouring path points (spacing_m apart) instead: the steering reference is
then a one-sample step at the first selected point inside the curve, up to one control period
late, and u-turn results jump with the sub-step position of the curve start (dynamic 2WS at
p = 0.47: max deviation 0.42-0.66 m for lead-ins 150.00-150.40 m, against 0.30-0.33 m with
"horizon").

How far apart the selected points are (reference_step): "thesis" takes every zeta-th point,
zeta = ceil(vx Ts / spacing) (eq 4.7), so the reference's step length jumps by one spacing
where vx Ts crosses a multiple of it (at 5 m/s on a 0.05 m path zeta goes 3 -> 4, and the
MPCs answered with a full rate-limit step of the front steering). "interpolated" (the default
outside the thesis's scenarios) starts at the car's projection onto the path and steps exactly
vx Ts along it, interpolating positions, headings, curvature and the speed profile between
points, so the references move continuously with speed and position.
"""

from __future__ import annotations

import dataclasses
import math

import numpy as np

from mpc.errors import MpcInputError
from mpc.reference_kernels import (
    chords,
    closest_index,
    fill_references,
    fractional_position,
    sample_indices,
    sample_mean_headings,
    sample_positions,
    sample_values,
    unwrapped_curvature,
    unwrapped_headings_curvature,
    unwrapped_in_place,
)
from mpc.types import VehicleState


# Not `ReferenceError`: that is a Python builtin (a dead weak reference), which this would shadow.
class ReferencePathError(MpcInputError):
    """The reference path or generator settings are invalid; str(error) is one line naming the field."""


@dataclasses.dataclass(frozen=True, eq=False)
class ReferencePath:
    """Reference points and their per-point headings.

    points_xy: (N, 2) [m]; heading_rad: (N,) unwrapped heading of each point (for the last
    point, the heading of the last segment); heading_step_rad: (N,) psi_r(n+1) - psi_r(n)
    (0 for the last point). speed_mps, accel_mps2: (N,) a speed profile over the points
    (speed and its time derivative along the path), or None for the controller's constant
    speed reference.
    """

    points_xy: np.ndarray
    spacing_m: float
    heading_rad: np.ndarray
    heading_step_rad: np.ndarray
    speed_mps: np.ndarray | None = None
    accel_mps2: np.ndarray | None = None

    @classmethod
    def from_points(cls, points_xy: np.ndarray, *, spacing_m: float,
                    heading_rad: np.ndarray | None = None, speed_mps: np.ndarray | None = None,
                    accel_mps2: np.ndarray | None = None) -> ReferencePath:
        """Build from points; headings from atan2 of successive points unless given."""
        points = np.asarray(points_xy, dtype=float)
        if points.ndim != 2 or points.shape[1] != 2 or len(points) < 2:
            raise ReferencePathError(f"points_xy: expected shape (N >= 2, 2), got {points.shape}")
        if not np.all(np.isfinite(points)):
            raise ReferencePathError("points_xy: contains NaN or infinite values")
        if not (spacing_m > 0.0 and math.isfinite(spacing_m)):
            raise ReferencePathError(f"spacing_m: must be positive, got {spacing_m!r}")
        if heading_rad is None:
            deltas = np.diff(points, axis=0)
            segment_heading = np.unwrap(np.arctan2(deltas[:, 1], deltas[:, 0]))
            heading = np.append(segment_heading, segment_heading[-1])
        else:
            heading = np.unwrap(np.asarray(heading_rad, dtype=float))
            if heading.shape != (len(points),):
                raise ReferencePathError(
                    f"heading_rad: expected shape ({len(points)},), got {heading.shape}")
        step = np.append(np.diff(heading), 0.0)
        profile = []
        for name, values in (("speed_mps", speed_mps), ("accel_mps2", accel_mps2)):
            if values is not None:
                values = np.asarray(values, dtype=float)
                if values.shape != (len(points),) or not np.all(np.isfinite(values)):
                    raise ReferencePathError(f"{name}: expected ({len(points)},) finite values, "
                                             f"got shape {values.shape}")
            profile.append(values)
        if (profile[0] is None) != (profile[1] is None):
            raise ReferencePathError("speed_mps, accel_mps2: give both or neither")
        if profile[0] is not None and np.any(profile[0] < 0.0):
            raise ReferencePathError("speed_mps: must be >= 0 everywhere")
        return cls(points_xy=points, spacing_m=float(spacing_m), heading_rad=heading,
                   heading_step_rad=step, speed_mps=profile[0], accel_mps2=profile[1])

    def speed_at(self, index: int, default_mps: float) -> float:
        """Profile speed at a point, or the constant reference when there is no profile."""
        return default_mps if self.speed_mps is None else float(self.speed_mps[index])

    def accel_at(self, index: int) -> float:
        """Profile acceleration along the path at a point [m/s²], 0 without a profile."""
        return 0.0 if self.accel_mps2 is None else float(self.accel_mps2[index])

    def __len__(self) -> int:
        return len(self.points_xy)


@dataclasses.dataclass(frozen=True)
class Reference:
    """References over one horizon.

    states: (hp + 1, nz) — row 0 is the reference for the current state, rows 1..hp for the
    predicted ones; inputs: (hp, nu) for the inputs applied at steps 0..hp-1. Column order is the
    prediction model's (see mpc.models). indices: (hp + 1,) reference-point indices used.
    """

    states: np.ndarray
    inputs: np.ndarray
    indices: np.ndarray
    closest_index: int
    zeta: int
    distance_m: float
    # Reference step in path points: zeta ("thesis") or the fractional vx Ts / spacing
    # ("interpolated", where zeta is 0).
    step_points: float = 0.0


DIFFERENCES = ("horizon", "path")
REFERENCE_STEPS = ("thesis", "interpolated")
# A start from rest: below this speed chord references span at least START_CHORD_M.
START_SPEED_MPS = 1.0
START_CHORD_M = 1.0


def start_chord_m(vx_mps: float) -> float:
    """Shortest chord of the interpolated reference at speed vx [m]: START_CHORD_M up to
    START_SPEED_MPS, then linearly down to 0 at twice that speed, so the chord length (and the
    reference heading with it) has no jump at any speed."""
    fade = (2.0 * START_SPEED_MPS - vx_mps) / START_SPEED_MPS
    return START_CHORD_M * min(max(fade, 0.0), 1.0)


class PathCursor:
    """Closest reference point to a moving vehicle: a full search the first time, then a
    window around the previous point (a quarter behind, the rest ahead) that slides on while
    the closest point sits at its far edge, so a 100k-point path costs no more than a short
    one and the other leg of a hairpin is never picked."""

    def __init__(self, path: ReferencePath, *, search_window_m: float = 10.0) -> None:
        self._points = path.points_xy
        self._window_points = max(int(math.ceil(search_window_m / path.spacing_m)), 4)
        self._last_index: int | None = None

    def reset(self) -> None:
        self._last_index = None

    def closest_index(self, x_m: float, y_m: float) -> int:
        index = closest_index(self._points, x_m, y_m, -1 if self._last_index is None else self._last_index,
                              self._window_points)
        self._last_index = index
        return index


class ReferenceGenerator:
    """Online part of §4.1.4 for one prediction model kind.

    dynamic=False produces [vx, psi, X, Y] states, dynamic=True [vx, psi, X, Y, vy, r].
    rear_steer_reference: "zero" (the thesis's choice for its 4WS MPCs) or "counter_phase"
    (delta_r = -delta_f with eq 4.6). differences: "horizon" (eq 4.3-4.6 between the selected
    points, the default) or "path" (between neighbouring path points); step: "interpolated"
    (fractional steps of vx Ts along the path, the default) or "thesis" (every zeta-th point,
    eq 4.7); see the module docstring.
    """

    def __init__(self, path: ReferencePath, *, wheelbase_m: float, ts_s: float, horizon: int,
                 speed_mps: float, dynamic: bool, four_wheel_steering: bool,
                 rear_steer_reference: str = "zero", differences: str = "horizon",
                 step: str = "interpolated", search_window_m: float = 10.0) -> None:
        if horizon < 1:
            raise ReferencePathError(f"horizon: must be >= 1, got {horizon}")
        if rear_steer_reference not in ("zero", "counter_phase"):
            raise ReferencePathError(
                f"rear_steer_reference: unknown {rear_steer_reference!r}; accepted: zero, counter_phase")
        if differences not in DIFFERENCES:
            raise ReferencePathError(
                f"differences: unknown {differences!r}; accepted: {', '.join(DIFFERENCES)}")
        if step not in REFERENCE_STEPS:
            raise ReferencePathError(f"step: unknown {step!r}; accepted: {', '.join(REFERENCE_STEPS)}")
        self._differences = differences
        self._interpolated = step == "interpolated"
        # The interpolated references' tangent: the segments' headings (unwrapped), linear
        # between the segments' middles, and its integral at the middles (points x rad), for
        # mpc.reference_kernels.sample_mean_headings; straight on before the first point and
        # past the last one.
        deltas = np.diff(path.points_xy, axis=0)
        self._segment_heading = np.unwrap(np.arctan2(deltas[:, 1], deltas[:, 0]))
        self._knot_integral = np.concatenate([[0.5 * self._segment_heading[0]], 0.5 * self._segment_heading[0]
                                              + np.cumsum(0.5 * (self._segment_heading[1:]
                                                                 + self._segment_heading[:-1]))])
        ends = self._segment_heading[[0, -1]]
        self._start_dir = np.array([math.cos(ends[0]), math.sin(ends[0])])
        self._end_dir = np.array([math.cos(ends[1]), math.sin(ends[1])])
        self._path = path
        self._wheelbase_m = wheelbase_m
        self._ts_s = ts_s
        self._horizon = horizon
        self._speed_mps = speed_mps
        self._dynamic = dynamic
        self._four_wheel_steering = four_wheel_steering
        self._counter_phase = rear_steer_reference == "counter_phase"
        self._cursor = PathCursor(path, search_window_m=search_window_m)
        self._steps = np.arange(horizon + 1)
        self._last = len(path) - 1
        # _chord_references' scratch (its points, chords, headings and curvature feed the
        # references, which are fresh arrays): made once, not every step.
        count = horizon + 3
        self._chord_points, self._chord_xy = np.empty((count, 2)), np.empty((2, count - 1))
        self._chord_heading, self._chord_curvature = np.empty(count - 1), np.empty(horizon + 1)
        empty = np.empty(0)
        self._speed_profile = empty if path.speed_mps is None else path.speed_mps
        self._accel_profile = empty if path.accel_mps2 is None else path.accel_mps2

    @property
    def path(self) -> ReferencePath:
        return self._path

    def reset(self) -> None:
        self._cursor.reset()

    def closest_index(self, x_m: float, y_m: float) -> int:
        """Index of the closest reference point, searched near the previous one."""
        return self._cursor.closest_index(x_m, y_m)

    def generate(self, measured: VehicleState) -> Reference:
        path = self._path
        n = self.closest_index(measured.x_m, measured.y_m)
        if self._interpolated:
            return self._generate_interpolated(measured, n)
        zeta = max(int(math.ceil(measured.vx_mps * self._ts_s / path.spacing_m)), 1)
        last = self._last
        wanted = n + zeta * self._steps if n + zeta * self._horizon > last else None   # past the end
        points = None

        if self._differences == "horizon":
            # At (near) standstill the selected points are one spacing apart, and the chord
            # between two points 1-5 cm apart on a recorded path points anywhere (2.5 cm of
            # noise gives +-0.4 rad): the MPC then plans to reverse. Below START_SPEED_MPS the
            # chords are at least START_CHORD_M long. On an exact straight start (the thesis's
            # paths) the headings are the same either way.
            chord_zeta = zeta
            if measured.vx_mps < START_SPEED_MPS:
                chord_zeta = max(zeta, int(math.ceil(START_CHORD_M / path.spacing_m)))
            heading, curvature, chord_indices, chord_points = self._chord_references(n, chord_zeta)
            if chord_zeta == zeta:   # the chords' first hp + 1 points are the selected ones
                indices, points = chord_indices[: self._horizon + 1], chord_points[: self._horizon + 1]
            else:
                indices = np.minimum(n + zeta * self._steps, last)
        else:
            indices = np.minimum(n + zeta * self._steps, last)
            heading = path.heading_rad[indices]
            # Beyond the path's end the heading step is zero: the references hold straight on.
            curvature = path.heading_step_rad[indices] / path.spacing_m
        # Unwrap the references onto the measured heading so errors lie in (-pi, pi].
        offset = 2.0 * math.pi * round((measured.yaw_rad - float(heading[0])) / (2.0 * math.pi))
        if points is None:
            points = path.points_xy[indices]
        # Fresh arrays every step: the runner's trace keeps views of them.
        states = np.empty((len(indices), 6 if self._dynamic else 4))
        inputs = np.empty((self._horizon, 3 if self._four_wheel_steering else 2))
        fill_references(heading, offset, self._speed_mps, self._speed_profile, self._accel_profile, indices,
                        points, curvature, self._wheelbase_m, self._counter_phase, states, inputs)
        if wanted is not None:
            # Past the path's end the references hold straight on (as the heading does), so a
            # car reaching the end is not asked to stop on its last point.
            beyond_m = np.maximum(wanted - last, 0) * path.spacing_m
            end_heading = path.heading_rad[last]
            states[:, 2:4] += beyond_m[:, None] * np.array([math.cos(end_heading), math.sin(end_heading)])
        self._steering_inputs(inputs)
        distance = float(np.hypot(states[0, 2] - measured.x_m, states[0, 3] - measured.y_m))
        return Reference(states=states, inputs=inputs, indices=indices, closest_index=n,
                         zeta=zeta, distance_m=distance, step_points=float(zeta))

    def _steering_inputs(self, inputs: np.ndarray) -> None:
        """In place: inputs[:, 1] from tan to the front angle (eq 4.5, 4.6) and the rear column
        (4WS) counter-phase (fill_references has zeroed it for the zero-rear reference)."""
        front = inputs[:, 1]
        np.arctan(front, out=front)
        if self._four_wheel_steering and self._counter_phase:
            np.negative(front, out=inputs[:, 2])

    def _generate_interpolated(self, measured: VehicleState, n: int) -> Reference:
        """The references at fractional steps of vx Ts along the path from the car's
        projection (reference_step "interpolated"), see the module docstring.

        Row k's point lies at s_k = s_0 + k vx Ts / spacing points. Its heading is the mean of the
        path's segment headings over the chord ahead ("horizon": the chord of eq 4.3 is the step,
        but at least one spacing and, near standstill, start_chord_m; on the polygon of path
        points the mean heading is the chord heading of the curve through them) or the path's
        heading interpolated ("path"); its curvature is the heading change to the point h =
        max(step, 1 spacing) further over h.
        """
        path = self._path
        rows = self._horizon + 1
        step = max(measured.vx_mps, 0.0) * self._ts_s / path.spacing_m
        s0 = fractional_position(path.points_xy, n, measured.x_m, measured.y_m)
        ahead = max(step, 1.0)
        points = np.empty((1, rows, 2))
        sample_positions(path.points_xy, self._start_dir, self._end_dir, path.spacing_m, s0, step,
                         np.zeros(1), points)
        points = points[0]
        heading, heading_ahead = np.empty(rows), np.empty(rows)
        if self._differences == "horizon":
            chord = max(step, start_chord_m(measured.vx_mps) / path.spacing_m, 1.0)
            sample_mean_headings(self._knot_integral, self._segment_heading, s0, step, 0.0, chord, heading)
            sample_mean_headings(self._knot_integral, self._segment_heading, s0, step, ahead, chord, heading_ahead)
        else:
            sample_values(path.heading_rad, s0, step, 0.0, heading)
            sample_values(path.heading_rad, s0, step, ahead, heading_ahead)
        curvature = np.empty(rows)
        unwrapped_headings_curvature(heading, heading_ahead, ahead * path.spacing_m, curvature)
        offset = 2.0 * math.pi * round((measured.yaw_rad - heading[0]) / (2.0 * math.pi))
        speed_profile, accel_profile = self._speed_profile, self._accel_profile
        if len(speed_profile):
            speed_profile, accel_profile = np.empty(rows), np.empty(rows)
            sample_values(self._speed_profile, s0, step, 0.0, speed_profile)
            sample_values(self._accel_profile, s0, step, 0.0, accel_profile)
        states = np.empty((rows, 6 if self._dynamic else 4))
        inputs = np.empty((self._horizon, 3 if self._four_wheel_steering else 2))
        # fill_references reads the profiles at `indices`: here they are already per row.
        fill_references(heading, offset, self._speed_mps, speed_profile, accel_profile, self._steps,
                        points, curvature, self._wheelbase_m, self._counter_phase, states, inputs)
        self._steering_inputs(inputs)
        indices = np.empty(rows, dtype=np.int64)
        sample_indices(s0, step, len(path) - 1, indices)
        distance = float(np.hypot(points[0, 0] - measured.x_m, points[0, 1] - measured.y_m))
        return Reference(states=states, inputs=inputs, indices=indices, closest_index=n, zeta=0,
                         distance_m=distance, step_points=step)

    def _chord_references(self, n: int, zeta: int) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
        """Eq 4.3 and the curvature of eq 4.4/4.5 between the selected points.

        Returns heading (hp + 1,) [rad], unwrapped along the horizon, curvature (hp + 1,)
        [1/m], and the chords' points' indices (hp + 3,) and points (hp + 3, 2). One more
        point than the horizon is selected so that the last row has a chord.
        """
        path = self._path
        last = self._last
        indices, points, chord = np.empty(self._horizon + 3, dtype=np.int64), self._chord_points, self._chord_xy
        chords(path.points_xy, n, zeta, last, indices, points, chord)
        heading = np.arctan2(chord[1], chord[0], out=self._chord_heading)
        if indices[-1] < last:
            # Every chord spans zeta spacings: the arc lengths are one number.
            curvature = self._chord_curvature
            if not unwrapped_curvature(heading, zeta * path.spacing_m, self._horizon + 1, curvature):
                heading = np.unwrap(heading)
                curvature = (heading[1:] - heading[:-1]) / (zeta * path.spacing_m)
        else:
            length_m = (indices[1:] - indices[:-1]) * path.spacing_m
            # Past the path's end the selected points coincide: keep the last path heading there,
            # so the references hold straight on.
            heading = _unwrapped(np.where(length_m > 0.0, heading, path.heading_rad[indices[:-1]]))
            step_length_m = length_m[:-1]
            curvature = np.divide(heading[1:] - heading[:-1], step_length_m, out=np.zeros(len(step_length_m)),
                                  where=step_length_m > 0.0)
        return heading[: self._horizon + 1], curvature[: self._horizon + 1], indices, points


def _unwrapped(angles_rad: np.ndarray) -> np.ndarray:
    """np.unwrap(angles_rad), with its result to the bit, skipping its work when no step
    reaches pi (the usual case: successive chords of a horizon turn by far less)."""
    out = np.array(angles_rad, dtype=float)
    return out if unwrapped_in_place(out) else np.unwrap(angles_rad)
