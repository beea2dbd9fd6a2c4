name: banked_sturn
description: "The s-turn on a 3D road: superelevated curves (6 %) and a rolling 4 % grade, 50 kph"
notes: >
  Not a thesis test: the thesis's s-turn geometry (scenarios/sturn.yaml) on a road that is not a
  plane, so the MuJoCo car drives a procedurally generated prism-chain road. The curves are
  superelevated by 6 % toward their centres (cross slope ramped in over the clothoids; with the
  convention "cross slope > 0 falls to the left", a right-hand curve has a negative one) and the
  road rises 4 % and falls again around the curves. The bicycle plant feels the same grade and
  bank through eq 4.8-4.11.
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
surface:
  type: profile
  grade: [[0, 0.0], [100, 0.0], [130, 0.04], [200, 0.04], [230, -0.04], [300, -0.04], [330, 0.0]]
  cross_slope: [[120, 0.0], [150, -0.06], [195, -0.06], [225, 0.0], [255, 0.06], [300, 0.06], [330, 0.0]]
speed_mps: 13.89
duration_s: 60.0
controllers:
  dynamic-4ws:   {q: [1, 100, 100, 100, 10, 0.1], r: [1, 1, 1], steer_rate_max_radps: 0.12}
  kinematic-2ws: {q: [1, 100, 100, 100], r: [1, 1], steer_rate_max_radps: 0.12}
  dynamic-2ws:   {q: [1, 100, 100, 100, 10, 0.1], r: [1, 1], steer_rate_max_radps: 0.12}
  kinematic-4ws: {q: [1, 100, 100, 100], r: [1, 1, 1], steer_rate_max_radps: 0.12}
