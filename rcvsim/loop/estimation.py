"""The estimator in the closed loop (`estimator: ekf`): the car's sensors read the plant, the
EKF fuses them, the controller gets the estimate; the trace gets the estimate, its standard
deviations, the raw channels and the NEES of each step (ESTIMATION_COLUMNS)."""

from __future__ import annotations

import dataclasses
import math

import numpy as np

from mpc.params import VehicleParams
from mpc.types import VehicleState
from rcvsim.estimation import model
from rcvsim.estimation.channels import CarSensors
from rcvsim.estimation.config import ChannelSpec
from rcvsim.estimation.consistency import NIS_DOF
from rcvsim.estimation.ekf import PLANT_TUNING, Ekf, EkfTuning, Estimate
from rcvsim.plants.base import PlantObservation

_OUT = model.STATE_NAMES[:6]
# The filter's update kinds (rcvsim.estimation.ekf) and the dof of one step's NIS of each.
NIS_KINDS = tuple(NIS_DOF)
WHEEL_COLUMNS = ("wheel_speed_fl_mps", "wheel_speed_fr_mps", "wheel_speed_rl_mps", "wheel_speed_rr_mps")
ESTIMATION_COLUMNS = (
    *(f"est_{n}" for n in _OUT),
    *(f"est_sd_{n}" for n in _OUT),
    "est_corr_xy",                       # correlation of x and y (the covariance ellipse)
    "est_yaw_rate_bias_radps", "est_ax_bias_mps2", "est_ay_bias_mps2", "est_wheel_slip",
    "true_yaw_rate_bias_radps", "true_ax_bias_mps2", "true_ay_bias_mps2",
    "nees",                              # (truth - estimate)' P^-1 (truth - estimate) over the 6 outputs
    *(f"nis_{kind}" for kind in NIS_KINDS),   # the updates' NIS this step (GNSS: the fix delivered), or NaN
    "gnss_sample_time_s", "gnss_x_m", "gnss_y_m", "gnss_yaw_rad",   # the fix delivered this step, or NaN
    "imu_yaw_rate_radps", "imu_ax_mps2", "imu_ay_mps2",
    *WHEEL_COLUMNS,
)


class Estimation:
    """The estimator in the loop (scenario `estimator: ekf`): the car's sensors and the EKF.

    `measure(observation)` reads the sensors on the plant's true observation, steps the EKF
    and returns the estimate the controller gets, the raw measurement (the last GNSS fix held)
    for the trace's meas_ columns, and the step's estimation columns. The EKF's tuning is
    picked by plant_name (rcvsim.estimation.ekf.PLANT_TUNING).
    """

    def __init__(self, channels: ChannelSpec, *, rng: np.random.Generator, ts_s: float,
                 params: VehicleParams, surface=None, plant_name: str = "",
                 integrator_lead_s: float = 0.0) -> None:
        """surface: the road's (its map, which the filter reads grade and bank from); None: flat.
        integrator_lead_s: the plant's (EkfTuning.integrator_lead_s)."""
        wheels = model.wheel_positions_m(lf_m=params.lf_m, lr_m=params.lr_m, track_width_m=params.track_width_m)
        self.sensors = CarSensors(channels, rng=rng, ts_s=ts_s, wheel_positions_m=wheels,
                                  wheel_radius_m=params.wheel_radius_m, gravity_mps2=params.gravity_mps2)
        tuning = dataclasses.replace(EkfTuning(), **PLANT_TUNING.get(plant_name, {}),
                                     integrator_lead_s=integrator_lead_s)
        self.ekf = Ekf(channels, ts_s=ts_s, wheel_positions_m=wheels, latency_steps=self.sensors.latency_steps,
                       surface=surface, gravity_mps2=params.gravity_mps2, tuning=tuning)
        self._ts_s = ts_s
        self._held_fix = None

    def measure(self, observation: PlantObservation) -> tuple[Estimate, VehicleState, dict]:
        """(the estimate for the controller, the raw measurement for the trace's meas_ columns,
        the trace's ESTIMATION_COLUMNS of this step)."""
        true = observation.state
        readings = self.sensors.read(true, steer_front_rad=observation.applied.steer_front_rad,
                                     steer_rear_rad=observation.applied.steer_rear_rad,
                                     spins_radps=tuple(w.spin_radps for w in observation.wheels),
                                     grade_rad=observation.grade_rad, bank_rad=observation.bank_rad,
                                     up_body=observation.up_body)
        estimate = self.ekf.step(readings)
        fix = readings.fixes[-1] if readings.fixes else None
        if fix is not None:
            self._held_fix = fix
        held = self._held_fix
        heading = held.heading_rad if held.heading_rad is not None else estimate.state.yaw_rad
        if held.velocity_mps is not None:
            c, s = math.cos(heading), math.sin(heading)
            vy = -s * held.velocity_mps[0] + c * held.velocity_mps[1]
        else:
            vy = math.nan
        measured = VehicleState(x_m=held.position_m[0], y_m=held.position_m[1], yaw_rad=heading,
                                vx_mps=float(np.mean(readings.wheel_speeds_mps)), vy_mps=vy,
                                yaw_rate_radps=readings.yaw_rate_radps)
        row = _row(estimate, true=true, biases=self.sensors.biases, fix=fix, ts_s=self._ts_s)
        row.update({"imu_yaw_rate_radps": readings.yaw_rate_radps, "imu_ax_mps2": readings.ax_mps2,
                    "imu_ay_mps2": readings.ay_mps2})
        row.update(dict(zip(WHEEL_COLUMNS, readings.wheel_speeds_mps)))
        return estimate, measured, row


def nees(estimate: Estimate, true: VehicleState) -> float:
    error = output_error(estimate.state, true)
    try:
        return float(error @ np.linalg.solve(estimate.covariance, error))
    except np.linalg.LinAlgError:
        return math.nan


def output_error(estimate: VehicleState, true: VehicleState) -> np.ndarray:
    """truth - estimate over model.OUTPUT, (6,); the heading error in (-pi, pi]."""
    error = np.array([getattr(true, n) - getattr(estimate, n) for n in _OUT])
    error[2] = math.remainder(error[2], 2.0 * math.pi)
    return error


def _row(estimate: Estimate, *, true: VehicleState, biases, fix, ts_s: float) -> dict:
    p = estimate.covariance
    sd = np.sqrt(np.clip(np.diag(p), 0.0, None))
    row = {f"est_{n}": getattr(estimate.state, n) for n in _OUT}
    row.update({f"est_sd_{n}": float(v) for n, v in zip(_OUT, sd)})
    row["est_corr_xy"] = float(p[0, 1] / (sd[0] * sd[1])) if sd[0] > 0 and sd[1] > 0 else 0.0
    b = estimate.full_state[model.B_R:]
    row.update({"est_yaw_rate_bias_radps": float(b[0]), "est_ax_bias_mps2": float(b[1]),
                "est_ay_bias_mps2": float(b[2]), "est_wheel_slip": float(b[3]), "true_yaw_rate_bias_radps": biases[0],
                "true_ax_bias_mps2": biases[1], "true_ay_bias_mps2": biases[2],
                "nees": nees(estimate, true)})
    for kind in NIS_KINDS:
        value = estimate.nis.get(kind)
        # Only a whole update counts (a fix without heading has no heading NIS).
        row[f"nis_{kind}"] = value[0] if value is not None and value[1] == NIS_DOF[kind] else math.nan
    if fix is None:
        row.update({"gnss_sample_time_s": math.nan, "gnss_x_m": math.nan, "gnss_y_m": math.nan,
                    "gnss_yaw_rad": math.nan})
    else:
        row.update({"gnss_sample_time_s": fix.sample_step * ts_s, "gnss_x_m": fix.position_m[0],
                    "gnss_y_m": fix.position_m[1],
                    "gnss_yaw_rad": math.nan if fix.heading_rad is None else fix.heading_rad})
    return row
