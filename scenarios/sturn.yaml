name: sturn
description: "Thesis s-turn without disturbances: right then left, linearly changing curvature, 50 kph"
notes: >
  Thesis Figure 4.14 shows an s-turn spanning ~200 m in X and -60 m in Y with linearly changing
  curvature; its exact geometry is not given. rcvsim's: 35 m straight, 30 m clothoid to
  1/50 1/m (right), 15 m arc, 30 m clothoid to 0, the mirror image to the left, 35 m straight
  (ends at X 198 m, Y -61.8 m, heading 0).
path:
  spacing_m: 0.01
  segments:
    - {type: straight, length_m: 35.0}
    - {type: clothoid, length_m: 30.0, curvature_end_1pm: -0.02}
    - {type: arc, radius_m: 50.0, angle_rad: -0.3}
    - {type: clothoid, length_m: 30.0, curvature_end_1pm: 0.0}
    - {type: clothoid, length_m: 30.0, curvature_end_1pm: 0.02}
    - {type: arc, radius_m: 50.0, angle_rad: 0.3}
    - {type: clothoid, length_m: 30.0, curvature_end_1pm: 0.0}
    - {type: straight, length_m: 35.0}
speed_mps: 13.89
duration_s: 60.0
controllers:
  dynamic-4ws:   {q: [1, 100, 100, 100, 10, 0.1], r: [1, 1, 1], steer_rate_max_radps: 0.12}
  kinematic-2ws: {q: [1, 100, 100, 100], r: [1, 1], steer_rate_max_radps: 0.12}
  dynamic-2ws:   {q: [1, 100, 100, 100, 10, 0.1], r: [1, 1], steer_rate_max_radps: 0.12}
  kinematic-4ws: {q: [1, 100, 100, 100], r: [1, 1, 1], steer_rate_max_radps: 0.12}
