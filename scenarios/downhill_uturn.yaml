name: downhill_uturn
description: "Thesis 10 % downhill u-turn at 50 kph on an inclined plane (bank and grade vary with heading)"
notes: >
  Thesis Figures 4.32-4.33: a u-turn with linearly changing curvature on a plane inclined 10 %,
  entered downhill; the grade and bank the vehicle feels vary with its heading. rcvsim's
  geometry: the clothoid u-turn of uturn_clothoid (R 18.45 m, 20 m transitions) on a plane
  falling 10 % along +X (the entry direction), after a 200 m downhill straight: starting at
  rest, the speed overshoots to ~16.6 m/s on the slope and has settled (13.95 m/s, slope and
  drag balanced) only after ~180 m; with shorter straights the deviation depends mostly on
  where in that overshoot the turn begins (0.06-0.37 m for 60-150 m). At 50 kph this turn needs ~10.5 m/s^2 of true
  lateral acceleration: more than a tyre with mu 0.9 can give (see docs/design.md); the bicycle
  plant's linear tyres make it anyway, the MuJoCo car cannot.
path:
  spacing_m: 0.01
  uturn: {steer_fraction: 0.45, lead_in_m: 200.0, lead_out_m: 60.0, transition_m: 20.0}
surface: {type: inclined_plane, grade: 0.10, downhill_heading_rad: 0.0}
speed_mps: 13.89
# The thesis's reference step (eq 4.7, every zeta-th point), as the reproduction was recorded.
mpc: {reference_step: thesis}
duration_s: 60.0
controllers:
  dynamic-4ws:   {q: [1, 100, 100, 100, 10, 0.1], r: [1, 1, 1], steer_rate_max_radps: 0.12}
  kinematic-2ws: {q: [1, 100, 100, 100], r: [1, 1], steer_rate_max_radps: 0.12}
  dynamic-2ws:   {q: [1, 100, 100, 100, 10, 0.1], r: [1, 1], steer_rate_max_radps: 0.12}
  kinematic-4ws: {q: [1, 100, 100, 100], r: [1, 1, 1], steer_rate_max_radps: 0.12}
