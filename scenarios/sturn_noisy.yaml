name: sturn_noisy
description: "Thesis s-turn with sensor noise (Table 4.1 sigma plus +-0.025 m RTK on X, Y), 50 kph"
notes: >
  Thesis Figure 4.14 shows an s-turn with linearly changing curvature spanning ~200 m in X and
  -60 m in Y; its exact geometry is not given. rcvsim's: a 120 m straight (the car starts at
  rest; with a shorter one it enters the first clothoid while its speed still overshoots the
  reference, which then dominates the deviation), a 20 m clothoid to 1/30 1/m (right), a 0.3 rad
  arc of radius 30 m, a 20 m clothoid back to 0, the mirror image to the left, a 35 m straight
  (the curves span 117 m in X and -43 m in Y). The tighter radius than the figure's suggests
  brings max |v̇y| within about a factor 2 of the thesis's; with radius 50 m and 30 m clothoids it
  is 4-7x lower while the deviations match better.
path:
  spacing_m: 0.01
  segments:
    - {type: straight, length_m: 120.0}
    - {type: clothoid, length_m: 20.0, curvature_end_1pm: -0.0333333333333333}
    - {type: arc, radius_m: 30.0, angle_rad: -0.3}
    - {type: clothoid, length_m: 20.0, curvature_end_1pm: 0.0}
    - {type: clothoid, length_m: 20.0, curvature_end_1pm: 0.0333333333333333}
    - {type: arc, radius_m: 30.0, angle_rad: 0.3}
    - {type: clothoid, length_m: 20.0, curvature_end_1pm: 0.0}
    - {type: straight, length_m: 35.0}
speed_mps: 13.89
duration_s: 60.0
noise: {enabled: true}
seed: 7
controllers:
  dynamic-4ws:   {q: [1, 100, 100, 100, 10, 0.1], r: [1, 1, 1], steer_rate_max_radps: 0.12}
  kinematic-2ws: {q: [1, 100, 100, 100], r: [1, 1], steer_rate_max_radps: 0.11}
  dynamic-2ws:   {q: [1, 100, 100, 100, 10, 0.1], r: [1, 1], steer_rate_max_radps: 0.10}
  kinematic-4ws: {q: [1, 100, 100, 100], r: [1, 1, 1000], steer_rate_max_radps: 0.10}
