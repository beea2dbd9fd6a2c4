"""The MujocoPlant's per-sub-step wheel and drag forces as compiled kernels (numba).

Between mj_step1 and mj_step2 the plant needs, per wheel, the tyre frame on the road, the
radial load, the tyre forces and the wrench they make, and the chassis's aero drag: as Python
floats ~50 us per sub-step, more than MuJoCo's own step (BENCHMARKS.md, issue 26). Here that is
one call on MuJoCo's arrays (xmat, xpos, xipos, cvel, subtree_com, qvel), ~2 us plus ~1.5 us of
dispatch, writing xfrc_applied and qfrc_applied rows in place. Only the four ray casts stay
with the plant (one C call each from four origins; mj_multiRay casts from a single origin);
ray_origins gives them their origins.

The operations are those of the plain-Python passes they replaced (kept as the reference in
tests/reference_substep.py), in the same order, so only the transcendental functions (exp,
expm1, atan, sin, hypot: numba calls the C library's, CPython's math its own or the same) may
round differently, by an ulp; tests/test_wheel_kernels.py bounds what that moves. The settings
are mpc.compiled's (cache=True, numpy's error model, no fastmath).

Array layouts (all float64 unless said):
* wheel_ids (3, 4) int64: rows IDS_KNUCKLE (body), IDS_WHEEL (body), IDS_SPIN_DOF, per wheel
  FL, FR, RL, RR;
* constants (N_CONSTANTS,): CONST_* below;
* per wheel (4,) or (4, 3): the ray's distance [m] (< 0: no hit) and normal, the contact flag
  (bool), normal load [N], radial deflection [m] (NaN: none at the last sub-step), time without
  contact [s], contact point [m], the last road normal seen, the world tyre force [N].
"""

from __future__ import annotations

import math

from mpc.compiled import kernel, step
from rcvsim.plants.mujoco.tyre import STATE_FX, STATE_FY, advance_tyre, rolling_resistance_torque

IDS_KNUCKLE, IDS_WHEEL, IDS_SPIN_DOF = range(3)
(CONST_RADIUS, CONST_VERTICAL_STIFFNESS, CONST_VERTICAL_DAMPING, CONST_DT, CONST_FRICTION,
 CONST_ROLLING_COEFF, CONST_ROLLING_BLEND, CONST_DRAG_COEFF) = range(8)
N_CONSTANTS = 8


@kernel
def ray_origins(xpos, wheel_ids, lift_m, origins):
    """origins[w]: lift_m above wheel w's centre (the ray starts there, so a deflected tyre
    still sees the road)."""
    for w in range(4):
        b = wheel_ids[IDS_WHEEL, w]
        origins[w, 0] = xpos[b, 0]
        origins[w, 1] = xpos[b, 1]
        origins[w, 2] = xpos[b, 2] + lift_m


@kernel
def wheel_and_drag_wrenches(xmat, xpos, xipos, cvel, subtree_com, qvel, ray_distance_m, ray_normal,
                            wheel_ids, chassis, constants, tyre_coefficients, tyre_state, tyre_saturated,
                            in_contact, normal_load_n, radial_deflection_m, no_contact_s, contact_point_m,
                            road_normal, wheel_force_n, xfrc_applied, qfrc_applied):
    """One sub-step's wheel forces (after mj_step1 and the ray casts): per wheel the contact
    (in_contact, contact_point_m, road_normal), the radial load (normal_load_n, from the radial
    deflection and its rate over the sub-step), the tyre step (tyre_state, tyre_saturated) and
    the wheel's wrench about its centre (xfrc_applied row, wheel_force_n) with the rolling
    resistance torque (qfrc_applied at the spin dof); then the chassis's aero drag
    (xfrc_applied row). no_contact_s counts each wheel's time without contact."""
    c = chassis
    cx, cy, cz = subtree_com[c, 0], subtree_com[c, 1], subtree_com[c, 2]
    for w in range(4):
        _wheel_wrench(w, xmat, xpos, cvel, cx, cy, cz, qvel, ray_distance_m, ray_normal, wheel_ids, constants,
                      tyre_coefficients, tyre_state, tyre_saturated, in_contact, normal_load_n,
                      radial_deflection_m, no_contact_s, contact_point_m, road_normal, wheel_force_n,
                      xfrc_applied, qfrc_applied)
    _drag_wrench(xmat, xpos, xipos, cvel, c, cx, cy, cz, constants[CONST_DRAG_COEFF], xfrc_applied)


@step
def _wheel_wrench(w, xmat, xpos, cvel, cx, cy, cz, qvel, ray_distance_m, ray_normal, wheel_ids, constants,
                  tyre_coefficients, tyre_state, tyre_saturated, in_contact, normal_load_n, radial_deflection_m,
                  no_contact_s, contact_point_m, road_normal, wheel_force_n, xfrc_applied, qfrc_applied):
    """Wheel w's part of wheel_and_drag_wrenches (cx, cy, cz: the root subtree's CoM, about
    which MuJoCo's cvel is)."""
    radius = constants[CONST_RADIUS]
    dt = constants[CONST_DT]
    k = wheel_ids[IDS_KNUCKLE, w]
    b = wheel_ids[IDS_WHEEL, w]
    # Contact: the road face under the centre (ray hit, normal turned upward) within a radius.
    ax_, ay_, az_ = xmat[k, 1], xmat[k, 4], xmat[k, 7]  # spin axis: knuckle y
    px0, py0, pz0 = xpos[b, 0], xpos[b, 1], xpos[b, 2]
    dist = ray_distance_m[w]
    found = not dist < 0.0
    nx, ny, nz, height = 0.0, 0.0, 1.0, 0.0
    if found:
        nx, ny, nz = ray_normal[w, 0], ray_normal[w, 1], ray_normal[w, 2]
        if nz < 0.0:
            nx, ny, nz = -nx, -ny, -nz
        height = (dist - radius) * nz
    touching = found and height < radius
    if touching:
        px, py, pz = px0 - height * nx, py0 - height * ny, pz0 - height * nz
        road_normal[w, 0], road_normal[w, 1], road_normal[w, 2] = nx, ny, nz
    else:
        nx, ny, nz = xmat[k, 2], xmat[k, 5], xmat[k, 8]
        px, py, pz = px0 - radius * nx, py0 - radius * ny, pz0 - radius * nz
    in_contact[w] = touching
    contact_point_m[w, 0], contact_point_m[w, 1], contact_point_m[w, 2] = px, py, pz
    # Tyre x = spin axis x normal (heading on the road), tyre y = normal x tyre x.
    lx, ly, lz = ay_ * nz - az_ * ny, az_ * nx - ax_ * nz, ax_ * ny - ay_ * nx
    norm = math.sqrt(lx * lx + ly * ly + lz * lz)
    lx, ly, lz = lx / norm, ly / norm, lz / norm
    tx, ty, tz = ny * lz - nz * ly, nz * lx - nx * lz, nx * ly - ny * lx

    # Velocity of the contact point moving with the knuckle (cvel: angular, then linear).
    wx, wy, wz, vx0, vy0, vz0 = cvel[k, 0], cvel[k, 1], cvel[k, 2], cvel[k, 3], cvel[k, 4], cvel[k, 5]
    rx, ry, rz = px - cx, py - cy, pz - cz
    velx = vx0 + wy * rz - wz * ry
    vely = vy0 + wz * rx - wx * rz
    velz = vz0 + wx * ry - wy * rx
    v_long = velx * lx + vely * ly + velz * lz
    v_lat = velx * tx + vely * ty + velz * tz
    rolling = qvel[wheel_ids[IDS_SPIN_DOF, w]] * radius
    load = 0.0
    if touching:
        # Radial spring and damper, pushing only. The damper takes the deflection's rate from
        # successive sub-steps, not the centre's speed along the face normal: at a prism seam
        # that normal tilts by ~0.015 rad for one sub-step, which at 14 m/s would read as
        # ~0.2 m/s of vertical speed.
        deflection = radius - height
        previous = radial_deflection_m[w]
        rate = 0.0 if math.isnan(previous) else (deflection - previous) / dt
        radial_deflection_m[w] = deflection
        push = constants[CONST_VERTICAL_STIFFNESS] * deflection + constants[CONST_VERTICAL_DAMPING] * rate
        load = 0.0 if 0.0 > push else push
        no_contact_s[w] = 0.0
    else:
        radial_deflection_m[w] = math.nan
        no_contact_s[w] += dt
    normal_load_n[w] = load
    advance_tyre(tyre_coefficients, tyre_state, tyre_saturated, w, v_long, v_lat, rolling, load, touching,
                 constants[CONST_FRICTION], dt)
    fx, fy = tyre_state[w, STATE_FX], tyre_state[w, STATE_FY]

    # The world force at the contact point and its moment about the wheel CoM (= wheel centre).
    fwx = fx * lx + fy * tx + load * nx
    fwy = fx * ly + fy * ty + load * ny
    fwz = fx * lz + fy * tz + load * nz
    ox, oy, oz = px - px0, py - py0, pz - pz0
    wheel_force_n[w, 0], wheel_force_n[w, 1], wheel_force_n[w, 2] = fwx, fwy, fwz
    xfrc_applied[b, 0], xfrc_applied[b, 1], xfrc_applied[b, 2] = fwx, fwy, fwz
    xfrc_applied[b, 3] = oy * fwz - oz * fwy
    xfrc_applied[b, 4] = oz * fwx - ox * fwz
    xfrc_applied[b, 5] = ox * fwy - oy * fwx
    qfrc_applied[wheel_ids[IDS_SPIN_DOF, w]] = rolling_resistance_torque(
        load, rolling, constants[CONST_ROLLING_COEFF], radius, constants[CONST_ROLLING_BLEND])


@step
def _drag_wrench(xmat, xpos, xipos, cvel, c, cx, cy, cz, drag_coeff, xfrc_applied):
    """Aerodynamic drag at the CoG (still air), Fa = 0.5 rho Cd Af vx |vx| along body -x, as
    the chassis's xfrc_applied row: the force and its moment about the chassis CoM."""
    bx, by, bz = xmat[c, 0], xmat[c, 3], xmat[c, 6]
    gx, gy, gz = xpos[c, 0], xpos[c, 1], xpos[c, 2]
    wx, wy, wz, vx0, vy0, vz0 = cvel[c, 0], cvel[c, 1], cvel[c, 2], cvel[c, 3], cvel[c, 4], cvel[c, 5]
    rx, ry, rz = gx - cx, gy - cy, gz - cz
    speed_x = ((vx0 + wy * rz - wz * ry) * bx + (vy0 + wz * rx - wx * rz) * by
               + (vz0 + wx * ry - wy * rx) * bz)
    f = -drag_coeff * speed_x * abs(speed_x)
    dx, dy, dz = f * bx, f * by, f * bz
    ox, oy, oz = gx - xipos[c, 0], gy - xipos[c, 1], gz - xipos[c, 2]
    xfrc_applied[c, 0], xfrc_applied[c, 1], xfrc_applied[c, 2] = dx, dy, dz
    xfrc_applied[c, 3] = oy * dz - oz * dy
    xfrc_applied[c, 4] = oz * dx - ox * dz
    xfrc_applied[c, 5] = ox * dy - oy * dx
