name: sturn
description: "Thesis s-turn without disturbances: right then left, linearly changing curvature, 50 kph"
notes: >
  Thesis Figure 4.14 shows an s-turn with linearly changing curvature spanning ~200 m in X and
  -60 m in Y; its exact geometry is not given. rcvsim's curves follow the figure's extent: a
  30 m clothoid to 1/50 1/m (right), a 0.3 rad arc of radius 50 m, a 30 m clothoid back to 0,
  the mirror image to the left, a 35 m straight (the curves span 163 m in X and -62 m in Y).
  They are preceded by a 120 m straight: the car starts at rest, and with a shorter straight it
  enters the first clothoid while its speed still overshoots the reference, which then
  dominates the deviation. Deviation and max |v̇y| here are 2-7x below the thesis's; both scale
  with how fast curvature changes, which the figure does not pin down (with radius 25 m and
  15 m clothoids they come within ~2x, but that s-turn needs 0.94 mu g at 50 kph).
path:
  spacing_m: 0.01
  segments:
    - {type: straight, length_m: 120.0}
    - {type: clothoid, length_m: 30.0, curvature_end_1pm: -0.02}
    - {type: arc, radius_m: 50.0, angle_rad: -0.3}
    - {type: clothoid, length_m: 30.0, curvature_end_1pm: 0.0}
    - {type: clothoid, length_m: 30.0, curvature_end_1pm: 0.02}
    - {type: arc, radius_m: 50.0, angle_rad: 0.3}
    - {type: clothoid, length_m: 30.0, curvature_end_1pm: 0.0}
    - {type: straight, length_m: 35.0}
speed_mps: 13.89
# The thesis's reference step (eq 4.7, every zeta-th point), as the reproduction was recorded.
mpc: {reference_step: thesis}
duration_s: 60.0
controllers:
  dynamic-4ws:   {q: [1, 100, 100, 100, 10, 0.1], r: [1, 1, 1], steer_rate_max_radps: 0.12}
  kinematic-2ws: {q: [1, 100, 100, 100], r: [1, 1], steer_rate_max_radps: 0.12}
  dynamic-2ws:   {q: [1, 100, 100, 100, 10, 0.1], r: [1, 1], steer_rate_max_radps: 0.12}
  kinematic-4ws: {q: [1, 100, 100, 100], r: [1, 1, 1], steer_rate_max_radps: 0.12}
