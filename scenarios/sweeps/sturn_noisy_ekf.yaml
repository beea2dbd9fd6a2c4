# Issue 15: what the EKF buys on the noisy s-turn on the MuJoCo car. sturn_noisy (Table 4.1
# noise + RTK, 50 kph) with the raw measurements (estimator: none, the thesis) and with the EKF
# on the car's channels (estimator: ekf, noise.gnss/imu/wheels at their defaults), the four MPCs,
# seeds 20-39: 160 runs. Every MPC predicts the servo lag and tyre relaxation
# (mpc.actuator_model: lag; mpc.lag_model, and mpc.kinematic_lag for the kinematic MPCs). `make
# estimation` runs it and writes docs/estimation_table.md (tools/estimation_table.py).
scenario: sturn_noisy
plant: mujoco
set: {mpc.actuator_model: lag}
axes:
  estimator: [none, ekf]
  controller: [kinematic-2ws, dynamic-2ws, kinematic-4ws, dynamic-4ws]
  seed: {start: 20, stop: 39, step: 1}   # not among the seeds the EKF was tuned on (1-3, 7, 11, 12)
metrics: [max_deviation_m, rms_deviation_m, max_abs_vy_dot_mps2, nees_mean, nees_fraction_in_band,
          est_rms_error_x_m, est_rms_error_y_m, est_rms_error_yaw_rad, est_rms_error_vx_mps,
          est_rms_error_vy_mps, est_rms_error_yaw_rate_radps, est_max_error_x_m, est_max_error_y_m,
          est_max_error_yaw_rad, est_max_error_vx_mps, est_max_error_vy_mps, est_max_error_yaw_rate_radps,
          raw_heading_rms_error_rad, heading_error_ratio]
group_by: [estimator, controller]
figures:
  - {metric: max_deviation_m, x: estimator}
