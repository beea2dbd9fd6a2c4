description: >
  Excitation manoeuvres of `rcvsim identify --plant bicycle|mujoco` (rcvsim.studies.identify.manoeuvres).
  role fit: fitted; role check: held out and only predicted. Amplitudes keep the lateral
  acceleration below ~2 m/s^2 (small slip, the linear tyre's range); speeds 8-14 m/s so the
  speed dependence of the lateral modes is seen.
manoeuvres:
  - {name: step_steer_10, kind: step_steer, role: fit, speed_mps: 10.0, duration_s: 12.0, amplitude_rad: 0.02, period_s: 3.0}
  - {name: sine_sweep_14, kind: sine_sweep, role: fit, speed_mps: 14.0, duration_s: 20.0, amplitude_rad: 0.012, f0_hz: 0.2, f1_hz: 3.0}
  - {name: steer_ramp_8, kind: steer_ramp, role: fit, speed_mps: 8.0, duration_s: 16.0, amplitude_rad: 0.04}
  - {name: in_phase_12, kind: in_phase, role: fit, speed_mps: 12.0, duration_s: 16.0, amplitude_rad: 0.012, f0_hz: 0.2, f1_hz: 2.5}
  - {name: anti_phase_10, kind: anti_phase, role: fit, speed_mps: 10.0, duration_s: 16.0, amplitude_rad: 0.01, f0_hz: 0.2, f1_hz: 2.5}
  - {name: multisine_12, kind: multisine, role: check, speed_mps: 12.0, duration_s: 15.0, amplitude_rad: 0.015}
  - {name: step_steer_13, kind: step_steer, role: check, speed_mps: 13.0, duration_s: 12.0, amplitude_rad: 0.015, period_s: 3.0}
