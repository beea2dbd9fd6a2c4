# Vehicle model identified by `rcvsim identify` (docs/identify.md). Load it into an MPC with
# `mpc.model: FILE` in a scenario or `--set mpc.model=FILE`.
kind: rcvsim-vehicle-model
version: 1
vehicle:
  mass_kg: 600.0
  cornering_stiffness_front_npr: 48980.2
  cornering_stiffness_rear_npr: 50171.9
  yaw_inertia_kgm2: 985.559
  rolling_resistance_coeff: 0.0190718
  drag_coefficient: 1.23544
actuator:
  steer_lag_front_s: 0.050669
  steer_lag_rear_s: 0.0250942
  dead_time_front_s: 2.21067e-42
  dead_time_rear_s: 0.0211177
  relaxation_length_m: 0.403431
discretisation:
  prediction_substeps: 10
uncertainty:
  cornering_stiffness_front_npr: 153.766
  cornering_stiffness_rear_npr: 52.7607
  yaw_inertia_kgm2: 2.85637
  steer_lag_front_s: 0.000854591
  steer_lag_rear_s: 0.000842732
  dead_time_front_s: 0.000819012
  dead_time_rear_s: 0.000907969
  relaxation_length_m: 0.00344904
  rolling_resistance_coeff: 4.47262e-05
  drag_coefficient: 0.00168152
fit:
  command: python -m rcvsim identify --plant mujoco --out docs/identify/mujoco
  provenance: _Made by `python -m rcvsim identify --plant mujoco --out docs/identify/mujoco`
    from commit 81af16f9cd7c on 2026-12-24 (AMD EPYC, 2 cores; Python 3.11.7; mujoco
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
    vy_mps: 0.00485153
    yaw_rate_radps: 0.00269915
    ay_mps2: 0.0741796
  rms_held_out:
    vy_mps: 0.00228996
    yaw_rate_radps: 0.00176429
    ay_mps2: 0.0279917
  rms_held_out_parameter_file:
    vy_mps: 0.0103791
    yaw_rate_radps: 0.00750162
    ay_mps2: 0.182013
  rear_tied_to_front: false
  samples: 7954
  stiffness_held_from_quasi_steady: true
  simulation_refine: 10
  quasi_steady:
    fitted:
    - step_steer_10
    - steer_ramp_8
    cornering_stiffness_front_npr: 48980.2
    cornering_stiffness_rear_npr: 50171.9
    yaw_inertia_kgm2: 994.112
    cornering_stiffness_front_npr_std: 153.766
    cornering_stiffness_rear_npr_std: 52.7607
    yaw_inertia_kgm2_std: 3.6223
