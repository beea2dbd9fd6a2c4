# The u-turn sharpness search of thesis Tables 4.2/4.3 as a sweep, on the MuJoCo car (corrected
# prediction models, as `reproduce` runs it): every steering fraction p from 0.10 to 0.70 in
# 0.02 steps for each MPC. docs/studies.md reads the sharpest p that keeps max ε <= 0.3 m with
# the thesis's criterion (max |v̇y| <= 1.47 m/s²) and with the true lateral acceleration instead.
scenario: uturn
plant: mujoco
axes:
  controller: [kinematic-2ws, dynamic-2ws, kinematic-4ws, dynamic-4ws]
  path.uturn.steer_fraction: {linspace: [0.10, 0.70, 31]}
metrics: [max_deviation_m, max_abs_vy_dot_mps2, max_abs_ay_mps2]
figures:
  - {metric: max_deviation_m, x: path.uturn.steer_fraction}
  - {metric: max_abs_vy_dot_mps2, x: path.uturn.steer_fraction}
  - {metric: max_abs_ay_mps2, x: path.uturn.steer_fraction}
