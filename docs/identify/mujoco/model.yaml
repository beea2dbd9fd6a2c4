# Vehicle model identified by `rcvsim identify` (docs/identify.md). Load it into an MPC with
# `mpc.model: FILE` in a scenario or `--set mpc.model=FILE`.
kind: rcvsim-vehicle-model
version: 1
vehicle:
  mass_kg: 600.0
  cornering_stiffness_front_npr: 48980.2
  cornering_stiffness_rear_npr: 50171.9
  yaw_inertia_kgm2: 1185.64
  rolling_resistance_coeff: 0.0190718
  drag_coefficient: 1.23544
actuator:
  steer_lag_front_s: 0.0244534
  steer_lag_rear_s: 0.0278399
  dead_time_front_s: 0.0055498
  dead_time_rear_s: 3.49737e-19
  relaxation_length_m: 0.3661
discretisation:
  prediction_substeps: 10
roll_model:
  mpc_values: physical
  physical:
    cornering_stiffness_front_npr: 48980.2
    cornering_stiffness_rear_npr: 50171.9
    yaw_inertia_kgm2: 1185.64
    steer_lag_front_s: 0.0244534
    steer_lag_rear_s: 0.0278399
    dead_time_front_s: 0.0055498
    dead_time_rear_s: 3.49737e-19
    relaxation_length_m: 0.3661
  roll_less_equivalent:
    cornering_stiffness_front_npr: 48980.2
    cornering_stiffness_rear_npr: 50171.9
    yaw_inertia_kgm2: 985.559
    steer_lag_front_s: 0.050669
    steer_lag_rear_s: 0.0250942
    dead_time_front_s: 2.21067e-42
    dead_time_rear_s: 0.0211177
    relaxation_length_m: 0.403431
  roll:
    roll_arm_m: 0.501294
    roll_frequency_hz: 2.917
    roll_damping_ratio: 0.189818
    roll_gradient_radpmps2: 0.00338401
    roll_stiffness_nmprad: 91832.4
    roll_damping_nmsprad: 1841.04
    roll_inertia_kgm2: 264.594
uncertainty:
  cornering_stiffness_front_npr: 153.766
  cornering_stiffness_rear_npr: 52.7607
  yaw_inertia_kgm2: 0.462179
  steer_lag_front_s: 0.000241011
  steer_lag_rear_s: 0.000348994
  dead_time_front_s: 0.000227148
  dead_time_rear_s: 0.000345352
  relaxation_length_m: 0.000467181
  rolling_resistance_coeff: 4.47262e-05
  drag_coefficient: 0.00168152
fit:
  command: python -m rcvsim identify --plant mujoco --out docs/identify/mujoco
  provenance: _Made by `python -m rcvsim identify --plant mujoco --out docs/identify/mujoco`
    from commit 574c8e96e75e on 2026-12-24 (AMD EPYC, 2 cores; Python 3.11.7; mujoco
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
    vy_mps: 0.00960193
    yaw_rate_radps: 0.000662465
    ay_mps2: 0.126446
    roll_rad: 0.00202865
  rms_held_out:
    vy_mps: 0.00477464
    yaw_rate_radps: 0.000498097
    ay_mps2: 0.0527579
    roll_rad: 0.00133195
  rms_held_out_parameter_file:
    vy_mps: 0.0103791
    yaw_rate_radps: 0.00750162
    ay_mps2: 0.182013
    roll_rad: 0.00133195
  rear_tied_to_front: false
  samples: 11931
  stiffness_held_from_quasi_steady: true
  simulation_refine: 10
  roll_model:
    rms_fit:
      vy_mps: 0.00072371
      yaw_rate_radps: 0.000518765
      ay_mps2: 0.0127379
      roll_rad: 4.2559e-05
    rms_held_out:
      vy_mps: 0.000568254
      yaw_rate_radps: 0.000441618
      ay_mps2: 0.00862164
      roll_rad: 3.45931e-05
    uncertainty:
      yaw_inertia_kgm2: 0.462179
      steer_lag_front_s: 0.000241011
      steer_lag_rear_s: 0.000348994
      dead_time_front_s: 0.000227148
      dead_time_rear_s: 0.000345352
      relaxation_length_m: 0.000467181
      roll_arm_m: 0.00084106
      roll_frequency_hz: 0.00105109
      roll_damping_ratio: 0.000288024
      roll_gradient_radpmps2: 1.50935e-06
    roll_less_equivalent:
      rms_fit:
        vy_mps: 0.00485153
        yaw_rate_radps: 0.00269915
        ay_mps2: 0.0741796
        roll_rad: 0.00202865
      rms_held_out:
        vy_mps: 0.00228996
        yaw_rate_radps: 0.00176429
        ay_mps2: 0.0279917
        roll_rad: 0.00133195
      uncertainty:
        cornering_stiffness_front_npr: 153.766
        cornering_stiffness_rear_npr: 52.7607
        yaw_inertia_kgm2: 2.85637
        steer_lag_front_s: 0.000854591
        steer_lag_rear_s: 0.000842732
        dead_time_front_s: 0.000819012
        dead_time_rear_s: 0.000907969
        relaxation_length_m: 0.00344904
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
