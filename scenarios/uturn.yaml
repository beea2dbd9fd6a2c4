name: uturn
description: "Thesis u-turn test: step-curvature u-turn at 50 kph, R from 45 % steering (18.45 m)"
notes: >
  Thesis §4.6, Figure 4.3: a straight, a half circle of radius R = (lf + lr) / tan(p * 0.24), a
  straight back. The thesis does not give the straights' lengths. rcvsim uses a 150 m lead-in:
  starting at rest under the |ax| <= 2.45 m/s^2 and |dax| <= 0.9 m/s^3 limits, the MPC (whose
  horizon is only 0.72 s) overshoots the speed reference to ~16 m/s around 70 m, and needs the
  rest of the straight to settle near 13.9 m/s before the turn; with an 80 m lead-in (what
  Figure 4.3's 110 m x-range suggests) the turn is entered at ~16 m/s, which is not the test the
  thesis describes. `reproduce` searches steer_fraction on this path.
path:
  spacing_m: 0.01
  uturn: {steer_fraction: 0.45, lead_in_m: 150.0, lead_out_m: 60.0}
speed_mps: 13.89
duration_s: 60.0
road: {width_m: 7.0, shoulder_m: 1.5, friction: 0.9}
mpc: {ts_s: 0.03, hp: 24, hc: 19, ax_max_mps2: 2.45, ax_rate_max_mps3: 0.9, steer_max_rad: 0.24,
      reference_step: thesis}
controllers:
  dynamic-4ws:   {q: [1, 2000, 100, 100, 10, 0.1], r: [1, 1, 10000], steer_rate_max_radps: 0.21}
  kinematic-2ws: {q: [1, 2000, 100, 100], r: [1, 1], steer_rate_max_radps: 0.15}
  dynamic-2ws:   {q: [1, 2000, 100, 100, 10, 0.1], r: [1, 1], steer_rate_max_radps: 0.14}
  kinematic-4ws: {q: [1, 500, 100, 100], r: [1, 1, 10000], steer_rate_max_radps: 0.18}
