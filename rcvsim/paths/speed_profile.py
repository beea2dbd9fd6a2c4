"""A speed reference over the path that the tyres can hold.

kind "constant" is the thesis's: one speed everywhere. kind "limit" caps the top speed where
the path's curvature would ask more lateral acceleration of the tyres than a stated share of
friction, then runs the classic forward-backward pass over arc length so that the speed
changes within stated acceleration and deceleration limits:

* lateral: the tyres must give v^2 kappa - g sin(bank) (left positive; a bank falling toward
  the inside of the turn helps), within lateral_accel_max * cos(bank) cos(grade);
* longitudinal: accelerating uphill and braking downhill cost g sin(grade) of the ax budget;
* start: from the car's speed at the path's start (a run's car starts at rest), speeding up
  within the acceleration limit, so the car is not asked for the top speed at once;
* jerk: the acceleration changes by at most jerk_max_mps3 a second (rcvsim.paths.jerk_limit),
  by default a share of the driving controller's |dax/dt| limit: a profile that switches from
  full acceleration to full braking at once asks what that limit forbids.

The profile is computed once a run from the road and the driving controller's limits and handed
to the controller as data (docs/design.md):
speed and its rate of change along the path, one value per path point.
"""

from __future__ import annotations

import dataclasses
import math

import numpy as np

from rcvsim.paths.jerk_limit import JerkLimitError, jerk_limited_speed
from rcvsim.paths.path import Path
from rcvsim.util.errors import InputError

KINDS = ("constant", "limit")
# Defaults of kind "limit", as shares of what the road and the controller allow. Half of the
# friction for cornering keeps the tyres in their near-linear range, where the MPCs' linear
# tyre models hold (the Magic Formula's stiffness falls by ~15 % at half the peak force), and
# leaves the rest of the friction circle for braking in the turn.
LATERAL_FRICTION_SHARE = 0.5
ACCEL_SHARE = 0.6     # of the controller's |ax| limit, for speeding up
DECEL_SHARE = 0.6     # of the controller's |ax| limit, for braking
JERK_SHARE = 0.6      # of the controller's |dax/dt| limit, for changing between them
# Never below this, whatever the curvature: a profile of zero would stop the car on the path.
MIN_SPEED_MPS = 1.0
# Curvature is taken as the largest within this distance either side of a point, so the speed
# is already down when the front axle enters a curvature step.
CURVATURE_WINDOW_M = 2.0
_FEEL_STEP_M = 0.25
# A fall of the speed between two path points that counts as slowing: far above the jerk
# limit's solver noise (~1e-7 in v^2), far below a braking profile's fall (~1e-4 m/s a point).
_SLOWING_MPS = 1e-6


class SpeedProfileError(InputError):
    """Invalid speed-profile settings; the message names the field."""


@dataclasses.dataclass(frozen=True)
class SpeedProfileSpec:
    """speed_profile: section of a scenario. None limits take the defaults above."""

    kind: str = "constant"
    lateral_accel_max_mps2: float | None = None
    accel_max_mps2: float | None = None
    decel_max_mps2: float | None = None
    jerk_max_mps3: float | None = None

    def __post_init__(self) -> None:
        if self.kind not in KINDS:
            raise SpeedProfileError(f"speed_profile.kind: unknown {self.kind!r}; accepted: {', '.join(KINDS)}")


@dataclasses.dataclass(frozen=True, eq=False)
class SpeedProfile:
    """speed_mps, accel_mps2: (N,) over the path's points; accel = v dv/ds.

    lateral_accel_max_mps2 etc.: the limits it was computed with (NaN for kind constant;
    jerk_max_mps3 inf when unlimited).
    """

    kind: str
    top_speed_mps: float
    speed_mps: np.ndarray
    accel_mps2: np.ndarray
    lateral_accel_max_mps2: float
    accel_max_mps2: float
    decel_max_mps2: float
    jerk_max_mps3: float

    @property
    def min_speed_mps(self) -> float:
        """The lowest speed the profile asks for past its start (the summary's "slowest"): a
        start from rest climbs until the profile first slows (for a curve or a grade), and the
        minimum is taken from there; a profile that never slows, its last speed."""
        slowing = np.flatnonzero(np.diff(self.speed_mps) < -_SLOWING_MPS)
        return float(np.min(self.speed_mps[slowing[0] if slowing.size else -1:]))

    def required_lateral_accel_mps2(self, path: Path) -> float:
        """max v^2 |kappa| of this profile over the path."""
        return float(np.max(self.speed_mps ** 2 * np.abs(path.curvature_1pm)))

    def as_metrics(self, path: Path) -> dict:
        return {"speed_profile": self.kind, "profile_min_speed_mps": self.min_speed_mps,
                "profile_required_lateral_accel_mps2": self.required_lateral_accel_mps2(path),
                "profile_lateral_accel_max_mps2": self.lateral_accel_max_mps2,
                "profile_jerk_max_mps3": self.jerk_max_mps3}


def _windowed_max(values: np.ndarray, *, half_width: int) -> np.ndarray:
    if half_width <= 0:
        return values
    # scipy.ndimage costs ~45 ms to import: only scenarios with a speed profile need it.
    from scipy.ndimage import maximum_filter1d  # noqa: PLC0415

    return maximum_filter1d(values, size=2 * half_width + 1, mode="nearest")


def _road_angles(path: Path, surface) -> tuple[np.ndarray, np.ndarray]:
    """(grade_rad, bank_rad) felt along the path at its heading, (N,) each."""
    if surface is None:
        zeros = np.zeros(path.num_points)
        return zeros, zeros
    step = max(int(round(_FEEL_STEP_M / path.spacing_m)), 1)
    idx = np.unique(np.append(np.arange(0, path.num_points, step), path.num_points - 1))
    if getattr(surface, "path", None) is path and hasattr(surface, "feel_on_path"):
        # All at once (an OpenDRIVE surface: one call per point would take ~1 ms each).
        grade_at, bank_at = surface.feel_on_path(path.s_m[idx])
    else:
        feels = [surface.feel(x_m=float(path.points_xy[i, 0]), y_m=float(path.points_xy[i, 1]),
                              yaw_rad=float(path.heading_rad[i])) for i in idx]
        grade_at, bank_at = [f.grade_rad for f in feels], [f.bank_rad for f in feels]
    grade = np.interp(path.s_m, path.s_m[idx], grade_at)
    bank = np.interp(path.s_m, path.s_m[idx], bank_at)
    return grade, bank


def constant_profile(path: Path, *, speed_mps: float) -> SpeedProfile:
    n = path.num_points
    return SpeedProfile(kind="constant", top_speed_mps=float(speed_mps), speed_mps=np.full(n, float(speed_mps)),
                        accel_mps2=np.zeros(n), lateral_accel_max_mps2=math.nan,
                        accel_max_mps2=math.nan, decel_max_mps2=math.nan, jerk_max_mps3=math.nan)


def limit_profile(path: Path, *, top_speed_mps: float, lateral_accel_max_mps2: float,
                  accel_max_mps2: float, decel_max_mps2: float, jerk_max_mps3: float,
                  gravity_mps2: float, start_speed_mps: float | None = None, surface=None) -> SpeedProfile:
    """Forward-backward pass over the path, then the jerk limit (math.inf: none); see the
    module docstring. start_speed_mps: the car's speed at the path's start (a run's car starts
    at rest), where the profile starts (at least MIN_SPEED_MPS) and from where it speeds up
    within accel_max_mps2; None: the car is already at the top speed or the curve's there.
    A profile at the top speed from the start had the car accelerate at its controller's full
    |ax| and, its |dax/dt| limited, overshoot: 17.9 m/s against 16 on the downhill u-turn."""
    for name, value in (("top_speed_mps", top_speed_mps), ("lateral_accel_max_mps2", lateral_accel_max_mps2),
                        ("accel_max_mps2", accel_max_mps2), ("decel_max_mps2", decel_max_mps2)):
        if not (math.isfinite(value) and value > 0.0):
            raise SpeedProfileError(f"speed_profile.{name}: must be a positive number, got {value!r}")
    if not jerk_max_mps3 > 0.0:
        raise SpeedProfileError(f"speed_profile.jerk_max_mps3: must be a positive number, got {jerk_max_mps3!r}")
    g = gravity_mps2
    grade, bank = _road_angles(path, surface)
    half = int(round(CURVATURE_WINDOW_M / path.spacing_m))
    kappa = path.curvature_1pm
    # Signed curvature of the largest magnitude within the window.
    k_abs = _windowed_max(np.abs(kappa), half_width=half)
    k_sign = np.sign(_windowed_max(np.maximum(kappa, 0.0), half_width=half)
                     - _windowed_max(np.maximum(-kappa, 0.0), half_width=half))
    tyre_budget = lateral_accel_max_mps2 * np.cos(bank) * np.cos(grade)
    usable = np.maximum(tyre_budget + g * np.sin(bank) * k_sign, 0.0)
    with np.errstate(divide="ignore"):
        v_curve = np.where(k_abs > 1e-9, np.sqrt(usable / np.maximum(k_abs, 1e-12)), np.inf)
    v = np.clip(v_curve, MIN_SPEED_MPS, top_speed_mps)
    if start_speed_mps is not None:
        if not (math.isfinite(start_speed_mps) and start_speed_mps >= 0.0):
            raise SpeedProfileError(f"speed_profile: the start speed must be a number >= 0, got {start_speed_mps!r}")
        v[0] = min(v[0], max(float(start_speed_mps), MIN_SPEED_MPS))
    uphill = g * np.sin(grade)
    accel = np.clip(accel_max_mps2 - np.maximum(uphill, 0.0), 0.1 * accel_max_mps2, accel_max_mps2)
    decel = np.clip(decel_max_mps2 - np.maximum(-uphill, 0.0), 0.1 * decel_max_mps2, decel_max_mps2)
    ds = path.spacing_m
    for i in range(1, len(v)):                                   # forward: speeding up
        v[i] = min(v[i], math.sqrt(v[i - 1] ** 2 + 2.0 * accel[i - 1] * ds))
    for i in range(len(v) - 2, -1, -1):                          # backward: braking
        v[i] = min(v[i], math.sqrt(v[i + 1] ** 2 + 2.0 * decel[i] * ds))
    try:
        v = jerk_limited_speed(s_m=path.s_m, speed_cap_mps=v, accel_max_mps2=accel, decel_max_mps2=decel,
                               jerk_max_mps3=jerk_max_mps3, min_speed_mps=MIN_SPEED_MPS)
    except JerkLimitError as exc:
        raise SpeedProfileError(str(exc)) from None
    dv2 = np.gradient(v ** 2, ds)
    return SpeedProfile(kind="limit", top_speed_mps=float(top_speed_mps), speed_mps=v,
                        accel_mps2=0.5 * dv2, lateral_accel_max_mps2=float(lateral_accel_max_mps2),
                        accel_max_mps2=float(accel_max_mps2), decel_max_mps2=float(decel_max_mps2),
                        jerk_max_mps3=float(jerk_max_mps3))


def make_speed_profile(spec: SpeedProfileSpec, *, path: Path, top_speed_mps: float, friction: float,
                       gravity_mps2: float, ax_max_mps2: float, ax_rate_max_mps3: float,
                       start_speed_mps: float, surface=None) -> SpeedProfile:
    """The scenario's profile, with the defaults above filled in: shares of the road's friction
    and of the driving controller's ax_max_mps2 and ax_rate_max_mps3; kind limit starts at
    start_speed_mps (the car's)."""
    if spec.kind == "constant":
        return constant_profile(path, speed_mps=top_speed_mps)
    lateral = spec.lateral_accel_max_mps2 or LATERAL_FRICTION_SHARE * friction * gravity_mps2
    accel = spec.accel_max_mps2 or ACCEL_SHARE * ax_max_mps2
    decel = spec.decel_max_mps2 or DECEL_SHARE * ax_max_mps2
    jerk = spec.jerk_max_mps3 or JERK_SHARE * ax_rate_max_mps3
    return limit_profile(path, top_speed_mps=top_speed_mps, lateral_accel_max_mps2=lateral,
                         accel_max_mps2=accel, decel_max_mps2=decel, jerk_max_mps3=jerk,
                         gravity_mps2=gravity_mps2, start_speed_mps=start_speed_mps, surface=surface)
