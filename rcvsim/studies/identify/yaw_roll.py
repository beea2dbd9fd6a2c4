"""The yaw-roll single-track model the identification simulates: the dynamic bicycle's vy, r
(mpc.models.DynamicBicycle, linear tyres) with the steering lag and tyre relaxation of
mpc.lag_model, plus the body's roll angle phi and roll rate p.

Why roll: on the MuJoCo car (and a real one) the body rolls in a turn, and a planar fit makes up
for it with steering lag and yaw inertia that are not there (docs/identify.md: as built the
planar fit finds tau 0.053 s and Jz 971 kg m^2, with the roll stiffened 0.032 s and 1137,
against the car's 0.027-0.03 s and 1181). What roll does to the planar motion: the contact
patches sit h below the CoG, so while the body rolls they move sideways at vy + h p relative to
the CoG's vy (p = d phi/dt, positive: the left side rising, as a left turn rolls the body); the
slip angles, and so the forces, follow that velocity. In a turn-in the body rolls outward and
the forces build more slowly than the planar model's: an extra lag.

Equations (small roll angles; the CoG is fixed in the body, so m (v̇y + vx r) is the tyres'
sum whether or not the body rolls; no roll steer, no product of inertia Jxz):

    alpha_i = atan2(vy + x_i r + h p, vx) - delta_i      (x_f = lf, x_r = -lr)
    v̇y = (Ff cos df + Fr cos dr) / m - vx r,   ṙ = (lf Ff cos df - lr Fr cos dr) / Jz
    ṗ = omega^2 (G ay - phi) - 2 zeta omega p,   ay = v̇y + vx r

with h the roll arm (the CoG's height above the roll axis: the whole car rolls about a
ground-level axis when, as on the MuJoCo car, the wheels hang on vertical slides from the body,
so the sprung mass's roll arm m_s h is m h), omega = 2 pi f the roll mode's natural frequency,
zeta its damping ratio, G the steady roll per lateral acceleration (roll gradient). These four
are what traces of roll angle (or rate) and ay identify; the physical roll stiffness, damping
and inertia about the CoG follow from them and m h (physical_roll): Jx phi'' = m h ay -
(k_phi - m g h) phi - c_phi p. G = 0 is the planar model (then phi = p = 0 and h does nothing).

The Euler loop is split as the planar one is (DynamicBicycle.substeps' count, one sub-step from
~5 m/s up, `refine` times as many), and with roll as often again as omega h <= ROLL_STEP_MAX
needs: forward Euler of an oscillator grows by sqrt(1 + (omega h)^2) a step.
"""

from __future__ import annotations

import math

from mpc.compiled import kernel
from mpc.models import MIN_LINEARISATION_SPEED_MPS

ROLL_NAMES = ("roll_arm_m", "roll_frequency_hz", "roll_damping_ratio", "roll_gradient_radpmps2")
# omega h per Euler sub-step: growth sqrt(1 + 0.1^2) - 1 = 0.5 % a step before the damping.
ROLL_STEP_MAX = 0.1


def physical_roll(*, roll_arm_m: float, roll_frequency_hz: float, roll_damping_ratio: float,
                  roll_gradient_radpmps2: float, mass_kg: float, gravity_mps2: float) -> dict[str, float]:
    """The roll stiffness [N m/rad] (the suspension's, gravity's m g h not subtracted), damping
    [N m s/rad] and inertia about the CoG [kg m^2] that the identified ratios and roll arm mean
    (module docstring); empty without roll (G = 0 or h = 0)."""
    if roll_gradient_radpmps2 <= 0.0 or roll_arm_m <= 0.0:
        return {}
    moment_kgm = mass_kg * roll_arm_m
    net_stiffness = moment_kgm / roll_gradient_radpmps2
    omega = 2.0 * math.pi * roll_frequency_hz
    inertia = net_stiffness / omega ** 2
    return {"roll_stiffness_nmprad": net_stiffness + moment_kgm * gravity_mps2,
            "roll_damping_nmsprad": 2.0 * roll_damping_ratio * omega * inertia,
            "roll_inertia_kgm2": inertia}


@kernel
def simulate(t, vx, df, dr, cos_f, cos_r, m, cf, cr, lf, lr, jz, vy, r, sigma, refine,
             arm, omega, zeta, gradient, phi, p, vy_out, r_out, ay_out, phi_out, p_out):
    """The model's response over the samples t (module docstring) from vy, r, phi, p at t[0]:
    vx, df, dr (effective steering) per sample, held over its interval; each output (n,) at the
    samples, ay the step's first sub-step's. The compiled loop takes atan2 and exp from numba
    (equal to numpy's to the last bit or so, which an identification does not need to the bit)."""
    n = len(t)
    c_sum = cf + cr
    c_yaw = cf * lf * lf + cr * lr * lr
    rolls = gradient > 0.0
    alpha_f = math.atan2(vy + lf * r + arm * p, vx[0]) - df[0]
    alpha_r = math.atan2(vy - lr * r + arm * p, vx[0]) - dr[0]
    for k in range(n):
        vy_out[k] = vy
        r_out[k] = r
        phi_out[k] = phi
        p_out[k] = p
        interval = t[k + 1] - t[k] if k < n - 1 else t[k] - t[k - 1]
        speed = max(abs(vx[k]), MIN_LINEARISATION_SPEED_MPS)
        tau = min(m * speed / c_sum, jz * speed / c_yaw)
        substeps = max(math.ceil(interval / tau - 1e-9), 1) * refine
        if rolls:
            substeps = max(substeps, math.ceil(interval * omega / ROLL_STEP_MAX - 1e-9))
        h = interval / substeps
        for i in range(substeps):
            kin_f = math.atan2(vy + lf * r + arm * p, vx[k]) - df[k]
            kin_r = math.atan2(vy - lr * r + arm * p, vx[k]) - dr[k]
            if sigma > 0.0:
                # mpc.lag_model's slip rows: the relaxed slip's mean over the step drives the force.
                x = h * abs(vx[k]) / sigma
                decay = math.exp(-x)
                mean = (1.0 - decay) / x if x > 1e-8 else 1.0 - 0.5 * x
                slip_f = kin_f + mean * (alpha_f - kin_f)
                slip_r = kin_r + mean * (alpha_r - kin_r)
                alpha_f = kin_f + decay * (alpha_f - kin_f)
                alpha_r = kin_r + decay * (alpha_r - kin_r)
            else:
                slip_f, slip_r = kin_f, kin_r
            force_f = -cf * slip_f
            force_r = -cr * slip_r
            vy_dot = (force_f * cos_f[k] + force_r * cos_r[k]) / m - r * vx[k]
            r_dot = (lf * force_f * cos_f[k] - lr * force_r * cos_r[k]) / jz
            ay = vy_dot + vx[k] * r
            if i == 0:
                ay_out[k] = ay
            if k < n - 1:
                vy = vy + h * vy_dot
                r = r + h * r_dot
                if rolls:
                    p_dot = omega * omega * (gradient * ay - phi) - 2.0 * zeta * omega * p
                    phi = phi + h * p
                    p = p + h * p_dot
