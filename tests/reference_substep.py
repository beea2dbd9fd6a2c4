"""The MujocoPlant's per-sub-step wheel and drag forces as plain Python: the reference of the
compiled kernels (rcvsim.plants.mujoco.tyre.advance_tyre, rcvsim.plants.mujoco.wheel_kernels),
for tests/test_wheel_kernels.py.

This is the code the kernels replaced (the plant's _cast_wheel_contacts, _step_tyres,
_assemble_wheel_wrenches, _drag_wrench and TyreModel.step_wheel at 504e19d), changed only to
be functions of the plant's arrays: float loops over lists, CPython's math, the tyre's
constants computed from TyreParams here, not taken from TyreModel.coefficients (so a wrong
coefficient table fails the comparison too).
"""

from __future__ import annotations

import math

import numpy as np

_AIRBORNE_RELAX_SPEED_MPS = 1.0


class ReferenceTyre:
    """TyreModel's step as it was: n wheels, per-wheel state in lists."""

    def __init__(self, *, params, nominal_load_n, cornering_stiffness_npr, wheel_radius_m,
                 wheel_spin_inertia_kgm2, gravity_mps2) -> None:
        fz0 = [float(f) for f in nominal_load_n]
        c_alpha0 = [float(c) for c in cornering_stiffness_npr]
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
        zeta = params.low_speed_damping_ratio
        self._damp_y = tuple(
            2.0 * zeta * math.sqrt(c / self._sigma_y * f / gravity_mps2) for c, f in zip(c_alpha0, fz0))
        self._damp_x = tuple(
            2.0 * zeta * math.sqrt(self._k_kappa * f / self._sigma_x * wheel_spin_inertia_kgm2 / wheel_radius_m**2)
            for f in fz0)
        self.deflection_x_m = [0.0] * self.n
        self.deflection_y_m = [0.0] * self.n
        self.fx_n = [0.0] * self.n
        self.fy_n = [0.0] * self.n
        self.slip_ratio = [0.0] * self.n
        self.slip_angle_rad = [0.0] * self.n
        self.saturated = [False] * self.n
        # Not in the plant's code: how far the last step's s and |F| were from the saturation
        # flag's thresholds (s >= 1, |F| >= 0.95 mu Fz), for the test's treatment of that flag.
        self.flag_margins = [(math.inf, math.inf)] * self.n

    def step_wheel(self, wheel, *, vx_mps, vy_mps, rolling_speed_mps, normal_load_n, in_contact,
                   road_friction, dt_s):
        speed = abs(vx_mps)
        if not in_contact:
            decay = math.exp(-max(speed, _AIRBORNE_RELAX_SPEED_MPS) * dt_s / self._sigma_y)
            self.deflection_x_m[wheel] *= decay
            self.deflection_y_m[wheel] *= decay
            self.fx_n[wheel] = self.fy_n[wheel] = 0.0
            self.slip_ratio[wheel] = self.deflection_x_m[wheel] / self._sigma_x
            self.slip_angle_rad[wheel] = math.atan(self.deflection_y_m[wheel] / self._sigma_y)
            self.saturated[wheel] = False
            self.flag_margins[wheel] = (math.inf, math.inf)
            return 0.0, 0.0
        slip_x = vx_mps - rolling_speed_mps
        z_x = speed * dt_s / self._sigma_x
        z_y = speed * dt_s / self._sigma_y
        gain_x = -math.expm1(-z_x) / z_x * dt_s if z_x > 1e-9 else dt_s
        gain_y = -math.expm1(-z_y) / z_y * dt_s if z_y > 1e-9 else dt_s
        u_x = self.deflection_x_m[wheel] * math.exp(-z_x) - slip_x * gain_x
        u_y = self.deflection_y_m[wheel] * math.exp(-z_y) - vy_mps * gain_y

        fz = max(normal_load_n, 0.0)
        fz0 = self.nominal_load_n[wheel]
        mu = road_friction * max(1.0 + self._p_mu * ((fz - fz0) / fz0), 0.1)
        f_max = mu * fz
        fz_safe = max(fz, 1e-3 * fz0)
        f_peak = mu * fz_safe * self._bc
        kappa_pk = f_peak / (self._k_kappa * fz_safe)
        alpha_pk = f_peak / (self.cornering_stiffness0_npr[wheel]
                             * math.sin(2.0 * math.atan(fz_safe / (self._c2 * fz0)))
                             / self._c_alpha_norm)
        sx = u_x / (self._sigma_x * kappa_pk)
        sy = u_y / (self._sigma_y * alpha_pk)
        s = math.hypot(sx, sy)
        if s > self._s_max:
            scale = self._s_max / s
            u_x *= scale
            u_y *= scale
            sx *= scale
            sy *= scale
            s = self._s_max
        self.deflection_x_m[wheel] = u_x
        self.deflection_y_m[wheel] = u_y
        per_slip = f_max * self._bc if s < 1e-12 else f_max * math.sin(self.shape_c * math.atan(self.shape_b * s)) / s
        fx = per_slip * sx
        fy = per_slip * sy
        blend = 1.0 - speed / self._v_low
        if blend > 0.0:
            fx -= self._damp_x[wheel] * blend * slip_x
            fy -= self._damp_y[wheel] * blend * vy_mps
        magnitude = math.hypot(fx, fy)
        if magnitude > f_max:
            cap = f_max / magnitude
            fx *= cap
            fy *= cap
            magnitude = f_max
        self.fx_n[wheel] = fx
        self.fy_n[wheel] = fy
        self.slip_ratio[wheel] = u_x / self._sigma_x
        self.slip_angle_rad[wheel] = math.atan(u_y / self._sigma_y)
        self.saturated[wheel] = f_max > 0.0 and (s >= 1.0 or magnitude >= 0.95 * f_max)
        self.flag_margins[wheel] = (abs(s - 1.0), abs(magnitude - 0.95 * f_max) / max(f_max, 1e-300))
        return fx, fy


def rolling_resistance_torque_nm(*, normal_load_n, rolling_speed_mps, coefficient, wheel_radius_m, blend_mps):
    sign = max(-1.0, min(1.0, rolling_speed_mps / blend_mps))
    return -coefficient * max(normal_load_n, 0.0) * wheel_radius_m * sign


class ReferenceWheels:
    """The plant's per-wheel state and its three wheel passes and the drag, as they were.

    ids: knuckle bodies, wheel bodies, spin dofs (4 each) and the chassis body; the constants
    by name. substep() takes the MuJoCo arrays after mj_step1 and the four ray results and
    returns the rows the plant wrote into xfrc_applied and qfrc_applied.
    """

    def __init__(self, *, tyre: ReferenceTyre, knuckles, wheel_bodies, spin_dofs, chassis, radius_m,
                 vertical_stiffness_npm, vertical_damping_nspm, dt_s, friction, rolling_coeff,
                 rolling_blend_mps, drag_coeff) -> None:
        self.tyre = tyre
        self.knuckles, self.wheel_bodies = [int(k) for k in knuckles], [int(b) for b in wheel_bodies]
        self.spin_dofs, self.chassis = [int(s) for s in spin_dofs], int(chassis)
        self.radius, self.stiffness, self.damping = radius_m, vertical_stiffness_npm, vertical_damping_nspm
        self.dt, self.mu = dt_s, friction
        self.fr, self.blend, self.drag_coeff = rolling_coeff, rolling_blend_mps, drag_coeff
        self.normal_load = [0.0] * 4
        self.in_contact = [False] * 4
        self.no_contact_s = [0.0] * 4
        self.deflection_m: list[float | None] = [None] * 4
        self.last_normals = [[0.0, 0.0, 1.0] for _ in range(4)]
        self.last_points = [(0.0, 0.0, 0.0)] * 4
        self.wheel_wrench = [[0.0] * 6 for _ in range(4)]
        self.rolling_torque = [0.0] * 4
        self.contact_frames = [(0.0,) * 13] * 4
        self.tyre_force = [(0.0, 0.0, 0.0)] * 4

    def substep(self, *, xmat, xpos, xipos, cvel, subtree_com, qvel, ray_distance_m, ray_normal):
        """Returns (wheel wrench rows (4, 6), rolling torques (4,), chassis drag row (6,))."""
        xmat, xpos, cvel_all = np.asarray(xmat).tolist(), np.asarray(xpos).tolist(), np.asarray(cvel).tolist()
        com = np.asarray(subtree_com)[self.chassis].tolist()
        rays = [(float(dist), np.asarray(normal).tolist()) for dist, normal in zip(ray_distance_m, ray_normal)]
        self._cast_wheel_contacts(xmat, xpos, rays)
        self._step_tyres(cvel_all, com, qvel)
        self._assemble_wheel_wrenches(xpos)
        drag = self._drag_wrench(xmat, xpos, cvel_all, com, np.asarray(xipos)[self.chassis].tolist())
        for w in range(4):
            self.no_contact_s[w] = 0.0 if self.in_contact[w] else self.no_contact_s[w] + self.dt
        return [list(row) for row in self.wheel_wrench], list(self.rolling_torque), list(drag)

    def _road_under(self, ray):
        dist, normal = ray
        if dist < 0.0:
            return False, 0.0, 0.0, 1.0, 0.0
        nx, ny, nz = normal
        if nz < 0.0:
            nx, ny, nz = -nx, -ny, -nz
        return True, nx, ny, nz, (dist - self.radius) * nz

    def _cast_wheel_contacts(self, xmat, xpos, rays):
        radius = self.radius
        for w in range(4):
            r = xmat[self.knuckles[w]]
            ax_, ay_, az_ = r[1], r[4], r[7]
            centre = xpos[self.wheel_bodies[w]]
            found, nx, ny, nz, height = self._road_under(rays[w])
            in_contact = found and height < radius
            if in_contact:
                px, py, pz = centre[0] - height * nx, centre[1] - height * ny, centre[2] - height * nz
                self.last_normals[w] = [nx, ny, nz]
            else:
                nx, ny, nz = r[2], r[5], r[8]
                px, py, pz = centre[0] - radius * nx, centre[1] - radius * ny, centre[2] - radius * nz
            self.in_contact[w] = in_contact
            self.last_points[w] = (px, py, pz)
            lx, ly, lz = ay_ * nz - az_ * ny, az_ * nx - ax_ * nz, ax_ * ny - ay_ * nx
            norm = math.sqrt(lx * lx + ly * ly + lz * lz)
            lx, ly, lz = lx / norm, ly / norm, lz / norm
            tx, ty, tz = ny * lz - nz * ly, nz * lx - nx * lz, nx * ly - ny * lx
            self.contact_frames[w] = (height, px, py, pz, nx, ny, nz, lx, ly, lz, tx, ty, tz)

    def _step_tyres(self, cvel_all, com, qvel):
        dt, radius = self.dt, self.radius
        cx, cy, cz = com
        spin = np.asarray(qvel)[self.spin_dofs].tolist()
        for w in range(4):
            height, px, py, pz, nx, ny, nz, lx, ly, lz, tx, ty, tz = self.contact_frames[w]
            in_contact = self.in_contact[w]
            wx, wy, wz, vx0, vy0, vz0 = cvel_all[self.knuckles[w]]
            rx, ry, rz = px - cx, py - cy, pz - cz
            velx = vx0 + wy * rz - wz * ry
            vely = vy0 + wz * rx - wx * rz
            velz = vz0 + wx * ry - wy * rx
            v_long = velx * lx + vely * ly + velz * lz
            v_lat = velx * tx + vely * ty + velz * tz
            rolling = spin[w] * radius
            load = 0.0
            if in_contact:
                deflection = radius - height
                previous = self.deflection_m[w]
                rate = 0.0 if previous is None else (deflection - previous) / dt
                self.deflection_m[w] = deflection
                load = max(self.stiffness * deflection + self.damping * rate, 0.0)
            else:
                self.deflection_m[w] = None
            self.normal_load[w] = load
            fx, fy = self.tyre.step_wheel(w, vx_mps=v_long, vy_mps=v_lat, rolling_speed_mps=rolling,
                                          normal_load_n=load, in_contact=in_contact, road_friction=self.mu, dt_s=dt)
            self.tyre_force[w] = (fx, fy, rolling)

    def _assemble_wheel_wrenches(self, xpos):
        for w in range(4):
            _, px, py, pz, nx, ny, nz, lx, ly, lz, tx, ty, tz = self.contact_frames[w]
            fx, fy, rolling = self.tyre_force[w]
            load = self.normal_load[w]
            fwx = fx * lx + fy * tx + load * nx
            fwy = fx * ly + fy * ty + load * ny
            fwz = fx * lz + fy * tz + load * nz
            centre = xpos[self.wheel_bodies[w]]
            ox, oy, oz = px - centre[0], py - centre[1], pz - centre[2]
            row = self.wheel_wrench[w]
            row[0], row[1], row[2] = fwx, fwy, fwz
            row[3], row[4], row[5] = oy * fwz - oz * fwy, oz * fwx - ox * fwz, ox * fwy - oy * fwx
            self.rolling_torque[w] = rolling_resistance_torque_nm(
                normal_load_n=load, rolling_speed_mps=rolling, coefficient=self.fr,
                wheel_radius_m=self.radius, blend_mps=self.blend)

    def _drag_wrench(self, xmat, xpos, cvel_all, com, xipos_chassis):
        c = self.chassis
        cx, cy, cz = com
        rot = xmat[c]
        bx, by, bz = rot[0], rot[3], rot[6]
        gx, gy, gz = xpos[c]
        wx, wy, wz, vx0, vy0, vz0 = cvel_all[c]
        rx, ry, rz = gx - cx, gy - cy, gz - cz
        speed_x = ((vx0 + wy * rz - wz * ry) * bx + (vy0 + wz * rx - wx * rz) * by
                   + (vz0 + wx * ry - wy * rx) * bz)
        f = -self.drag_coeff * speed_x * abs(speed_x)
        dx, dy, dz = f * bx, f * by, f * bz
        ix, iy, iz = xipos_chassis
        ox, oy, oz = gx - ix, gy - iy, gz - iz
        return (dx, dy, dz, oy * dz - oz * dy, oz * dx - ox * dz, ox * dy - oy * dx)


def slew_setpoints(setpoint_rad: list, target_rad: list, *, steer_rate_max_radps: float, dt_s: float) -> list:
    """SteeringSlew.advance as it was: the set-points moved toward the targets by at most
    rate * dt (in place), returned."""
    step = steer_rate_max_radps * dt_s
    for i, target in enumerate(target_rad):
        setpoint_rad[i] += min(max(target - setpoint_rad[i], -step), step)
    return setpoint_rad
