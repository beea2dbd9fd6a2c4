"""Combined-slip Magic Formula tyre with relaxation-length (deflection) dynamics.

One model object holds the n wheels of a car, each calibrated at its own static load; the
per-wheel step (advance_tyre, compiled with numba: it runs four times per physics sub-step, where
its Python floats cost ~1.5 us a wheel, the compiled step ~0.1-0.2 us) works on a wheel's row of
the model's arrays, and
the plant's compiled sub-step (rcvsim.plants.mujoco.wheel_kernels) runs it for its four wheels.
The calibration queries (steady_force, cornering_stiffness_npr, ...) call the same compiled
formulas (friction_coefficient, cornering_stiffness, peak_slips, force_per_slip). No
MuJoCo here: the plant feeds in contact-patch velocities and normal loads and applies the
returned forces.

Sign conventions (per wheel, tyre frame on the road surface): x along the wheel heading, y to
the wheel's left. slip_ratio kappa > 0 when the wheel turns faster than it rolls (drive force
+x); slip angle alpha > 0 when the lateral force is +y, i.e. alpha = -atan(vy / |vx|) in steady
state (Pacejka's sign, Fy = C_alpha * alpha for small slip).

Model.
* Stiffness at load Fz (Fz0 = the wheel's static load, which is where calibration holds):
  C_alpha(Fz) = C_alpha0 sin(2 atan(Fz / (c2 Fz0))) / sin(2 atan(1 / c2))  (load sensitivity);
  C_kappa(Fz) = k_kappa Fz;  mu(Fz) = mu_road (1 + p (Fz - Fz0) / Fz0).
* Combined slip by normalised slip (Pacejka's similarity method): the peak slips are
  kappa_pk = mu Fz B C / C_kappa and alpha_pk = mu Fz B C / C_alpha; s = |(kappa/kappa_pk,
  tan(alpha)/alpha_pk)|; |F| = mu Fz sin(C atan(B s)), directed along the normalised slip
  vector. B = tan(pi / (2C)) puts the peak (|F| = mu Fz) at s = 1, so for small slip
  Fx = C_kappa kappa and Fy = C_alpha alpha exactly, and the friction circle |F| <= mu Fz
  always holds.
* Relaxation: the slips are tyre deflections u over relaxation lengths sigma,
  kappa = u_x / sigma_x, tan(alpha) = u_y / sigma_y, with du/dt = -v_slip - |vx| u / sigma
  (Pacejka, Tire and Vehicle Dynamics, ch. 7). At speed this is a first-order lag of
  sigma/|vx| behind the kinematic slip; at standstill u integrates the sliding velocity, so
  the tyre is a spring (k = C / sigma) and a parked car holds on a slope. A damper
  2 zeta sqrt(k m) on the slip velocity blends in below low_speed_mps so that spring does not
  ring. Deflections are clipped at normalised slip max_normalised_slip (sliding: no wind-up).
  A tyre without contact makes no force and its deflection decays (relaxation at >= 1 m/s).
  The update is exact for inputs held over the step (exponential, not Euler).
"""

from __future__ import annotations

import math
from collections.abc import Sequence

import numpy as np

from mpc.compiled import step
from rcvsim.plants.mujoco.params import TyreParams
from rcvsim.util.errors import InputError

_AIRBORNE_RELAX_SPEED_MPS = 1.0

# Columns of TyreModel.coefficients (one row per wheel: its calibration, then the shared constants).
(COEF_NOMINAL_LOAD, COEF_C_ALPHA0, COEF_DAMP_X, COEF_DAMP_Y, COEF_SHAPE_B, COEF_SHAPE_C, COEF_BC, COEF_C2,
 COEF_C_ALPHA_NORM, COEF_K_KAPPA, COEF_P_MU, COEF_SIGMA_X, COEF_SIGMA_Y, COEF_S_MAX, COEF_LOW_SPEED) = range(15)
# Columns of TyreModel.state (one row per wheel).
STATE_DEFLECTION_X, STATE_DEFLECTION_Y, STATE_FX, STATE_FY, STATE_SLIP_RATIO, STATE_SLIP_ANGLE = range(6)


class TyreInputError(InputError):
    """Bad calibration input for the tyre model."""


class TyreModel:
    """n tyres sharing TyreParams; wheel i is calibrated at nominal_load_n[i]."""

    def __init__(
        self,
        *,
        params: TyreParams,
        nominal_load_n: Sequence[float],
        cornering_stiffness_npr: Sequence[float],
        wheel_radius_m: float,
        wheel_spin_inertia_kgm2: float,
        gravity_mps2: float,
    ) -> None:
        """nominal_load_n, cornering_stiffness_npr: length n, per wheel (an axle's C / 2)."""
        fz0 = [float(f) for f in nominal_load_n]
        c_alpha0 = [float(c) for c in cornering_stiffness_npr]
        if len(fz0) != len(c_alpha0) or not fz0:
            raise TyreInputError(
                f"nominal_load_n and cornering_stiffness_npr must have equal non-zero length, "
                f"got {len(fz0)} and {len(c_alpha0)}")
        for name, values in (("nominal_load_n", fz0), ("cornering_stiffness_npr", c_alpha0)):
            if not all(math.isfinite(x) and x > 0.0 for x in values):
                raise TyreInputError(f"{name}: must be finite and positive, got {values!r}")
        self.params = params
        self.n = len(fz0)
        self.nominal_load_n = tuple(fz0)
        self.cornering_stiffness0_npr = tuple(c_alpha0)
        self.shape_c = params.shape_factor
        self.shape_b = math.tan(math.pi / (2.0 * params.shape_factor))
        self._bc = self.shape_b * self.shape_c
        self._c2 = params.cornering_load_sensitivity
        self._c_alpha_norm = math.sin(2.0 * math.atan(1.0 / self._c2))
        self._k_kappa = params.longitudinal_stiffness_per_load
        self._p_mu = params.friction_load_sensitivity
        self._sigma_x = params.longitudinal_relaxation_length_m
        self._sigma_y = params.lateral_relaxation_length_m
        self._s_max = params.max_normalised_slip
        self._v_low = params.low_speed_mps
        # Standstill dampers: lateral against the corner's share of the car, longitudinal against
        # the wheel's spin inertia seen at the contact patch (the lighter of the two masses in
        # series, so the one that rings).
        zeta = params.low_speed_damping_ratio
        self._damp_y = tuple(
            2.0 * zeta * math.sqrt(c / self._sigma_y * f / gravity_mps2) for c, f in zip(c_alpha0, fz0))
        self._damp_x = tuple(
            2.0 * zeta * math.sqrt(self._k_kappa * f / self._sigma_x * wheel_spin_inertia_kgm2 / wheel_radius_m**2)
            for f in fz0)
        # What the compiled step (advance_tyre) reads: per wheel, columns COEF_*.
        shared = [self.shape_b, self.shape_c, self._bc, self._c2, self._c_alpha_norm, self._k_kappa, self._p_mu,
                  self._sigma_x, self._sigma_y, self._s_max, self._v_low]
        self.coefficients = np.array([[f, c, dx, dy, *shared] for f, c, dx, dy in
                                      zip(fz0, c_alpha0, self._damp_x, self._damp_y)], dtype=np.float64)
        # Per-wheel state the step advances (columns STATE_*: deflections [m], then the outputs of
        # the last step: forces [N], slip ratio, slip angle [rad]), and the saturation flags.
        self.state = np.zeros((self.n, 6))
        self.saturated = np.zeros(self.n, dtype=np.bool_)
        self.deflection_x_m = self.state[:, STATE_DEFLECTION_X]
        self.deflection_y_m = self.state[:, STATE_DEFLECTION_Y]
        self.fx_n = self.state[:, STATE_FX]
        self.fy_n = self.state[:, STATE_FY]
        self.slip_ratio = self.state[:, STATE_SLIP_RATIO]
        self.slip_angle_rad = self.state[:, STATE_SLIP_ANGLE]

    def reset(self) -> None:
        self.state[:] = 0.0
        self.saturated[:] = False

    def cornering_stiffness_npr(self, wheel: int, normal_load_n: float) -> float:
        """C_alpha of wheel at the given load (N/rad)."""
        return cornering_stiffness(max(float(normal_load_n), 0.0), *self._stiffness_row(wheel))

    def longitudinal_stiffness_n(self, normal_load_n: float) -> float:
        """C_kappa (N per unit slip ratio) at the given load."""
        return longitudinal_stiffness(max(float(normal_load_n), 0.0), self._k_kappa)

    def friction_coefficient(self, wheel: int, normal_load_n: float, road_friction: float) -> float:
        """Load-sensitive peak friction coefficient of wheel."""
        return friction_coefficient(max(float(normal_load_n), 0.0), self.nominal_load_n[wheel], self._p_mu,
                                    float(road_friction))

    def _peak_slips(self, wheel: int, fz: float, mu: float) -> tuple[float, float]:
        """(kappa_pk, alpha_pk) of wheel at load fz >= 0 and friction coefficient mu."""
        return peak_slips(float(fz), float(mu), self._bc, self._k_kappa, *self._stiffness_row(wheel))

    def _stiffness_row(self, wheel: int) -> tuple[float, float, float, float]:
        """The arguments after the load of the compiled cornering_stiffness for wheel. (float():
        one compiled specialisation of each formula whatever numbers the caller passes.)"""
        return self.nominal_load_n[wheel], self.cornering_stiffness0_npr[wheel], self._c2, self._c_alpha_norm

    def steady_force(
        self, wheel: int, *, slip_ratio: float, tan_slip_angle: float, normal_load_n: float,
        road_friction: float,
    ) -> tuple[float, float]:
        """(Fx, Fy) in N of wheel at given slips and load: no dynamics, no damping."""
        fz = max(normal_load_n, 0.0)
        mu = self.friction_coefficient(wheel, fz, road_friction)
        kappa_pk, alpha_pk = self._peak_slips(wheel, fz, mu)
        sx = slip_ratio / kappa_pk
        sy = tan_slip_angle / alpha_pk
        per_slip = force_per_slip(math.hypot(sx, sy), mu * fz, self.shape_b, self.shape_c, self._bc)
        return per_slip * sx, per_slip * sy

    def step_wheel(
        self,
        wheel: int,
        *,
        vx_mps: float,
        vy_mps: float,
        rolling_speed_mps: float,
        normal_load_n: float,
        in_contact: bool,
        road_friction: float,
        dt_s: float,
    ) -> tuple[float, float]:
        """Advance wheel's deflections over dt_s and return its (Fx, Fy) in N.

        vx_mps, vy_mps: velocity of the contact point moving with the (non-spinning) knuckle,
        along the tyre's x and y; rolling_speed_mps: spin rate times wheel radius. The slips,
        forces and saturation flag are also kept in the per-wheel output arrays. The plant's
        sub-step kernel runs the same compiled step (advance_tyre) for its four wheels.
        """
        # float()/bool(): one compiled specialisation whatever numbers the caller passes.
        fx, fy = advance_tyre(self.coefficients, self.state, self.saturated, int(wheel), float(vx_mps),
                              float(vy_mps), float(rolling_speed_mps), float(normal_load_n),
                              bool(in_contact), float(road_friction), float(dt_s))
        return fx, fy


@step
def advance_tyre(coefficients, state, saturated, wheel, vx_mps, vy_mps, rolling_speed_mps, normal_load_n,
                 in_contact, road_friction, dt_s):
    """TyreModel.step_wheel compiled: advance wheel's deflections over dt_s, write its forces,
    slips and saturation flag into state[wheel] (columns STATE_*) and saturated[wheel], and
    return (Fx, Fy) [N]. coefficients: TyreModel.coefficients (columns COEF_*).

    The operations of the plain-Python step it replaced, in its order; max(a, b) written as
    the comparison Python's max makes. tests/reference_substep.py keeps that step. The
    friction, stiffness and Magic-Formula steps below are the ones TyreModel's queries call.
    """
    c = coefficients[wheel]
    sigma_x, sigma_y = c[COEF_SIGMA_X], c[COEF_SIGMA_Y]
    speed = abs(vx_mps)
    if not in_contact:
        # An airborne tyre makes no force; its deflection relaxes as if rolling at >= 1 m/s
        # (not at once: a wheel skipping over a seam for one sub-step keeps its slip).
        relax = _AIRBORNE_RELAX_SPEED_MPS if _AIRBORNE_RELAX_SPEED_MPS > speed else speed
        decay = math.exp(-relax * dt_s / sigma_y)
        state[wheel, STATE_DEFLECTION_X] *= decay
        state[wheel, STATE_DEFLECTION_Y] *= decay
        state[wheel, STATE_FX] = 0.0
        state[wheel, STATE_FY] = 0.0
        state[wheel, STATE_SLIP_RATIO] = state[wheel, STATE_DEFLECTION_X] / sigma_x
        state[wheel, STATE_SLIP_ANGLE] = math.atan(state[wheel, STATE_DEFLECTION_Y] / sigma_y)
        saturated[wheel] = False
        return 0.0, 0.0
    slip_x = vx_mps - rolling_speed_mps  # longitudinal sliding velocity of the patch
    z_x = speed * dt_s / sigma_x
    z_y = speed * dt_s / sigma_y
    # Exact update for inputs held over dt: u e^-z - v_slip dt (1 - e^-z) / z.
    gain_x = -math.expm1(-z_x) / z_x * dt_s if z_x > 1e-9 else dt_s
    gain_y = -math.expm1(-z_y) / z_y * dt_s if z_y > 1e-9 else dt_s
    u_x = state[wheel, STATE_DEFLECTION_X] * math.exp(-z_x) - slip_x * gain_x
    u_y = state[wheel, STATE_DEFLECTION_Y] * math.exp(-z_y) - vy_mps * gain_y

    fz = 0.0 if 0.0 > normal_load_n else normal_load_n
    fz0 = c[COEF_NOMINAL_LOAD]
    mu = friction_coefficient(fz, fz0, c[COEF_P_MU], road_friction)
    f_max = mu * fz
    bc = c[COEF_BC]
    kappa_pk, alpha_pk = peak_slips(fz, mu, bc, c[COEF_K_KAPPA], fz0, c[COEF_C_ALPHA0], c[COEF_C2],
                                    c[COEF_C_ALPHA_NORM])
    sx = u_x / (sigma_x * kappa_pk)
    sy = u_y / (sigma_y * alpha_pk)
    s = math.hypot(sx, sy)
    s_max = c[COEF_S_MAX]
    if s > s_max:
        # Sliding: cap the deflection so there is no wind-up to unwind later.
        scale = s_max / s
        u_x *= scale
        u_y *= scale
        sx *= scale
        sy *= scale
        s = s_max
    state[wheel, STATE_DEFLECTION_X] = u_x
    state[wheel, STATE_DEFLECTION_Y] = u_y
    per_slip = force_per_slip(s, f_max, c[COEF_SHAPE_B], c[COEF_SHAPE_C], bc)
    fx = per_slip * sx
    fy = per_slip * sy
    blend = 1.0 - speed / c[COEF_LOW_SPEED]
    if blend > 0.0:
        fx -= c[COEF_DAMP_X] * blend * slip_x
        fy -= c[COEF_DAMP_Y] * blend * vy_mps
    magnitude = math.hypot(fx, fy)
    if magnitude > f_max:
        cap = f_max / magnitude
        fx *= cap
        fy *= cap
        magnitude = f_max
    state[wheel, STATE_FX] = fx
    state[wheel, STATE_FY] = fy
    state[wheel, STATE_SLIP_RATIO] = u_x / sigma_x
    state[wheel, STATE_SLIP_ANGLE] = math.atan(u_y / sigma_y)
    saturated[wheel] = f_max > 0.0 and (s >= 1.0 or magnitude >= 0.95 * f_max)
    return fx, fy


# The Magic Formula's pieces, compiled: advance_tyre inlines them (mpc.compiled.step) and the
# calibration queries of TyreModel call them, so each formula is written once. A load fz here
# is >= 0 (the callers clamp it); Python's max(a, b) is written as the comparison it makes.
@step
def friction_coefficient(fz, fz0, p_mu, road_friction):
    """mu_road max(1 + p (Fz - Fz0) / Fz0, 0.1): the load-sensitive peak friction coefficient."""
    mu_scale = 1.0 + p_mu * ((fz - fz0) / fz0)
    return road_friction * (0.1 if 0.1 > mu_scale else mu_scale)


@step
def cornering_stiffness(fz, fz0, c_alpha0, c2, c_alpha_norm):
    """C_alpha(Fz) = C_alpha0 sin(2 atan(Fz / (c2 Fz0))) / sin(2 atan(1 / c2)) [N/rad]."""
    return c_alpha0 * math.sin(2.0 * math.atan(fz / (c2 * fz0))) / c_alpha_norm


@step
def longitudinal_stiffness(fz, k_kappa):
    """C_kappa(Fz) = k_kappa Fz [N per unit slip ratio]."""
    return k_kappa * fz


@step
def peak_slips(fz, mu, bc, k_kappa, fz0, c_alpha0, c2, c_alpha_norm):
    """(kappa_pk, alpha_pk) = mu Fz B C / (C_kappa, C_alpha), the load floored at 1e-3 Fz0 so they
    stay finite as a wheel unloads (the force goes to 0 anyway)."""
    fz_floor = 1e-3 * fz0
    fz_safe = fz_floor if fz_floor > fz else fz
    f_peak = mu * fz_safe * bc
    return (f_peak / longitudinal_stiffness(fz_safe, k_kappa),
            f_peak / cornering_stiffness(fz_safe, fz0, c_alpha0, c2, c_alpha_norm))


@step
def force_per_slip(s, f_max, shape_b, shape_c, bc):
    """|F| / s of the Magic Formula, f_max sin(C atan(B s)) / s; finite at s -> 0 (f_max B C)."""
    if s < 1e-12:
        return f_max * bc
    return f_max * math.sin(shape_c * math.atan(shape_b * s)) / s


def rolling_resistance_torque_nm(
    *, normal_load_n: float, rolling_speed_mps: float, coefficient: float,
    wheel_radius_m: float, blend_mps: float,
) -> float:
    """Spin-axis torque of rolling resistance: -fr Fz r sign(v), the sign smoothed over blend_mps.

    Applied as a moment on the wheel (as the offset normal force acts), so the ground force
    -fr Fz that decelerates the car arises through the tyre, as on a real free-rolling wheel.
    """
    return rolling_resistance_torque(float(normal_load_n), float(rolling_speed_mps), float(coefficient),
                                     float(wheel_radius_m), float(blend_mps))


@step
def rolling_resistance_torque(normal_load_n, rolling_speed_mps, coefficient, wheel_radius_m, blend_mps):
    """rolling_resistance_torque_nm compiled, positional (the plant's sub-step kernel calls it):
    -fr max(Fz, 0) r max(-1, min(1, v / blend)), Python's min and max written as their comparisons."""
    ratio = rolling_speed_mps / blend_mps
    upper = ratio if ratio < 1.0 else 1.0
    sign = upper if upper > -1.0 else -1.0
    load = 0.0 if 0.0 > normal_load_n else normal_load_n
    return -coefficient * load * wheel_radius_m * sign
