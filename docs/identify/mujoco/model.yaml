# Vehicle model identified by `rcvsim identify` (docs/identify.md). Load it into an MPC with
# `mpc.model: FILE` in a scenario or `--set mpc.model=FILE`.
kind: rcvsim-vehicle-model
version: 1
vehicle:
  mass_kg: 600.0
  cornering_stiffness_front_npr: 49038.6
  cornering_stiffness_rear_npr: 50084.5
  yaw_inertia_kgm2: 928.781
  rolling_resistance_coeff: 0.019053
  drag_coefficient: 1.23875
actuator:
  steer_lag_front_s: 0.0743677
  steer_lag_rear_s: 0.0407278
  dead_time_front_s: 1.08066e-43
  dead_time_rear_s: 0.0199604
  relaxation_length_m: 0.283664
uncertainty:
  cornering_stiffness_front_npr: 162.543
  cornering_stiffness_rear_npr: 54.9219
  yaw_inertia_kgm2: 3.04247
  steer_lag_front_s: 0.00078824
  steer_lag_rear_s: 0.000821237
  dead_time_front_s: 0.00067321
  dead_time_rear_s: 0.000854413
  relaxation_length_m: 0.00372807
  rolling_resistance_coeff: 4.41027e-05
  drag_coefficient: 0.00165808
fit:
  command: python -m rcvsim identify --plant mujoco --out docs/identify/mujoco
  provenance: _Made by `python -m rcvsim identify --plant mujoco --out docs/identify/mujoco`
    from commit 4c629a66931a on 2026-12-24 (AMD EPYC, 2 cores; Python 3.11.7; mujoco
    4.0.1, numpy 2.4.6, scipy 1.17.1, osqp 1.1.3, daqp 0.11.0, numba 0.68.1). Regenerate
    with `make docs`; do not edit._
  fitted:
  - step_steer_10
  - sine_sweep_14
  - steer_ramp_8
  - in_phase_12
  - anti_phase_10
  held_out:
  - multisine_12
  - step_steer_13
  rms_fit:
    vy_mps: 0.00515196
    yaw_rate_radps: 0.00277054
    ay_mps2: 0.122689
  rms_held_out:
    vy_mps: 0.00260255
    yaw_rate_radps: 0.00174209
    ay_mps2: 0.0537777
  rms_held_out_parameter_file:
    vy_mps: 0.0121312
    yaw_rate_radps: 0.00853216
    ay_mps2: 0.176904
  rear_tied_to_front: false
  samples: 7954
  stiffness_held_from_quasi_steady: true
  quasi_steady:
    fitted:
    - step_steer_10
    - steer_ramp_8
    cornering_stiffness_front_npr: 49038.6
    cornering_stiffness_rear_npr: 50084.5
    yaw_inertia_kgm2: 915.688
    cornering_stiffness_front_npr_std: 162.543
    cornering_stiffness_rear_npr_std: 54.9219
    yaw_inertia_kgm2_std: 3.9073
