# Vehicle model identified by `rcvsim identify` (docs/identify.md). Load it into an MPC with
# `mpc.model: FILE` in a scenario or `--set mpc.model=FILE`.
kind: rcvsim-vehicle-model
version: 1
vehicle:
  mass_kg: 600.0
  cornering_stiffness_front_npr: 39707.7
  cornering_stiffness_rear_npr: 48435.5
  yaw_inertia_kgm2: 942.724
  rolling_resistance_coeff: 0.019075
  drag_coefficient: 1.23785
actuator:
  steer_lag_front_s: 0.0577827
  steer_lag_rear_s: 0.0398734
  dead_time_front_s: 4.50046e-43
  dead_time_rear_s: 0.0173544
  relaxation_length_m: 0.300788
uncertainty:
  cornering_stiffness_front_npr: 202.455
  cornering_stiffness_rear_npr: 132.427
  yaw_inertia_kgm2: 3.22874
  steer_lag_front_s: 0.00105942
  steer_lag_rear_s: 0.000863065
  dead_time_front_s: 0.000818857
  dead_time_rear_s: 0.00085369
  relaxation_length_m: 0.00349202
  rolling_resistance_coeff: 4.38333e-05
  drag_coefficient: 0.00164795
fit:
  command: python -m rcvsim identify --plant mujoco --out docs/identify/mujoco
  provenance: _Made by `python -m rcvsim identify --plant mujoco --out docs/identify/mujoco`
    from commit cc854303b755 on 2026-12-24 (AMD EPYC, 2 cores; Python 3.11.7; mujoco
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
    vy_mps: 0.00479071
    yaw_rate_radps: 0.00240723
    ay_mps2: 0.116992
  rms_held_out:
    vy_mps: 0.00260805
    yaw_rate_radps: 0.00167307
    ay_mps2: 0.0530123
  rms_held_out_parameter_file:
    vy_mps: 0.0121312
    yaw_rate_radps: 0.00853216
    ay_mps2: 0.176904
  rear_tied_to_front: false
  samples: 7954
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
