name: uturn_clothoid
description: "U-turn with linearly changing curvature (clothoid entry/exit), R 18.45 m, flat, 50 kph"
notes: >
  Thesis Figure 4.4. The thesis does not give the transition length; rcvsim uses 20 m clothoids
  (curvature 0 -> 1/18.45 1/m), which makes the steering reference ramp at ~0.075 rad/s at
  50 kph, inside the 0.12 rad/s rate limits the thesis uses on such paths. Tunings are the
  thesis's s-turn ones (the thesis gives none for this path on flat ground).
path:
  spacing_m: 0.01
  uturn: {steer_fraction: 0.45, lead_in_m: 150.0, lead_out_m: 60.0, transition_m: 20.0}
speed_mps: 13.89
duration_s: 60.0
controllers:
  dynamic-4ws:   {q: [1, 100, 100, 100, 10, 0.1], r: [1, 1, 1], steer_rate_max_radps: 0.12}
  kinematic-2ws: {q: [1, 100, 100, 100], r: [1, 1], steer_rate_max_radps: 0.12}
  dynamic-2ws:   {q: [1, 100, 100, 100, 10, 0.1], r: [1, 1], steer_rate_max_radps: 0.12}
  kinematic-4ws: {q: [1, 100, 100, 100], r: [1, 1, 1], steer_rate_max_radps: 0.12}
