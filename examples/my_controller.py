"""An example plug-in controller: proportional lateral feedback with curvature feed-forward.

    python -m rcvsim run sturn --controller examples/my_controller.py:Controller --plant bicycle

Steering (front wheels only): delta = atan(L kappa_ahead) - k_e e - k_psi e_psi, where e is
the CoG's lateral offset from the closest path point (> 0 left of the path), e_psi the heading
error and kappa_ahead the path curvature `preview_s` seconds ahead. For the kinematic bicycle
linearised about the path (e' = v e_psi, e_psi' = v delta / L - v kappa) these gains give the
error dynamics s^2 + 2 zeta omega s + omega^2, so they are chosen from a natural frequency and
a damping ratio and scaled with the speed: k_e = L omega^2 / v^2, k_psi = 2 zeta omega L / v.
Speed: ax = a_ref + k_v (v_ref - vx) along the path's speed profile.

The testbed constructs it with keyword arguments (docs/api.md, "Your own controller") and clips its
commands to the vehicle's limits; this controller clips nothing itself.
"""

from __future__ import annotations

import math

import numpy as np

from mpc.types import Command, VehicleState


class Controller:
    name = "p-lateral"

    def __init__(self, *, scenario, params, path, speed_mps: float, ts_s: float,
                 omega_radps: float = 1.2, damping: float = 0.9, preview_s: float = 0.3,
                 speed_gain_1ps: float = 1.0, min_speed_mps: float = 2.0) -> None:
        self._path = path
        self._wheelbase_m = params.wheelbase_m
        self._speed_mps = speed_mps
        self._omega = omega_radps
        self._damping = damping
        self._preview_s = preview_s
        self._speed_gain = speed_gain_1ps
        self._min_speed = min_speed_mps
        # A window around the last closest point keeps the search short on long paths.
        self._window = max(int(round(20.0 / path.spacing_m)), 10)
        self.reset()

    def reset(self) -> None:
        self._closest: int | None = None

    def _closest_index(self, x_m: float, y_m: float) -> int:
        points = self._path.points_xy
        if self._closest is None:
            lo, hi = 0, len(points)
        else:
            lo = max(self._closest - self._window // 4, 0)
            hi = min(self._closest + self._window, len(points))
        offsets = points[lo:hi] - (x_m, y_m)
        self._closest = lo + int(np.argmin(np.einsum("ij,ij->i", offsets, offsets)))
        return self._closest

    def step(self, measured: VehicleState, *, time_s: float) -> Command:
        path = self._path
        i = self._closest_index(measured.x_m, measured.y_m)
        heading = float(path.heading_rad[i])
        dx, dy = measured.x_m - path.points_xy[i, 0], measured.y_m - path.points_xy[i, 1]
        lateral_m = -math.sin(heading) * dx + math.cos(heading) * dy
        heading_error = math.remainder(measured.yaw_rad - heading, 2.0 * math.pi)
        v = max(measured.vx_mps, self._min_speed)
        ahead = min(i + int(round(self._preview_s * v / path.spacing_m)), len(path) - 1)
        curvature = float(path.heading_step_rad[ahead]) / path.spacing_m
        k_e = self._wheelbase_m * self._omega ** 2 / v ** 2
        k_psi = 2.0 * self._damping * self._omega * self._wheelbase_m / v
        steer = math.atan(self._wheelbase_m * curvature) - k_e * lateral_m - k_psi * heading_error
        ax = path.accel_at(i) + self._speed_gain * (path.speed_at(i, self._speed_mps) - measured.vx_mps)
        return Command(ax_mps2=ax, steer_front_rad=steer)
