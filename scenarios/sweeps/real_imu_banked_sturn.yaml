# Issue 23: the EKF with the real IMU (noise.imu: real: specific force with gravity, the lever
# arm, walking biases) on banked_sturn, MuJoCo, against the raw measurements (estimator: none, the
# thesis's noise model), both MPCs with a dynamic model. Seeds 40-59: none of them tuned on
# (the EKF: sturn_noisy seeds 1-3, 7, 11, 12; the body gains: sturn, noise off). The seed is the
# first axis, so a sweep stopped early holds whole seeds. `make docs-estimation-real` runs it
# and tools/estimation_table.py --real writes docs/estimation_real_imu.md.
scenario: banked_sturn
plant: mujoco
set: {mpc.actuator_model: lag, noise.imu: real, noise.enabled: true}
axes:
  seed: {start: 40, stop: 59, step: 1}
  estimator: [none, ekf]
  controller: [dynamic-2ws, dynamic-4ws]
metrics: [max_deviation_m, rms_deviation_m, nees_mean, nees_fraction_in_band, est_rms_error_x_m,
          est_rms_error_y_m, est_rms_error_yaw_rad, est_rms_error_vx_mps, est_rms_error_vy_mps,
          est_rms_error_yaw_rate_radps, raw_heading_rms_error_rad, heading_error_ratio,
          nis_position_mean, nis_heading_mean, nis_velocity_mean, nis_gyro_mean, nis_wheel_mean]
group_by: [estimator, controller]
