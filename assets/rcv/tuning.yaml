# Default tunings of the four MPCs on the RCV, used by any scenario that does not tune a
# controller itself (a scenario's `controllers:` entry replaces the default for that
# controller; the thesis's scenarios keep their own tunings, so `reproduce` never moves).
#
# Chosen for recorded roads and speeds nobody tuned for (2-15 m/s, hairpins down to R 10 m)
# on tracks made by rcvsim.track_generator, then checked on other generated tracks
# (docs/recorded_tracks.md, tools/recorded_tracks.py). The steering rate limit is the
# vehicle's own (params.yaml vehicle.steer_rate_max_radps): the thesis's 0.12 rad/s, chosen for
# 50 kph, cannot follow a hairpin at 5-10 m/s.
# Weights: q on [vx, psi, X, Y] (+ [vy, r] for the dynamic models), r on [ax, delta_f]
# (+ delta_r for 4WS); p = q unless given.
# ax_rate_max_mps3: 2.5 m/s^3 (the thesis's 0.9 is too slow to follow a speed profile: the car
# still enters a 12 m hairpin at 10.4 m/s when the profile asks 7.1). kinematic_point:
# rear_axle, where a kinematic bicycle's heading really points: with the CoG the kinematic
# MPCs fall into a growing steering cycle on a straight at 10 m/s (max ε 0.24 against 0.05).
# The kinematic MPCs weigh position and heading less and steering more than the dynamic ones:
# their model turns the heading with the steering at once, and on the MuJoCo car (yaw inertia,
# tyre relaxation, servo lag) the thesis-like q [1, 100, 100, 100], r [1, 1] cycles and leaves a
# 12 m hairpin course at 10 m/s (ε 4-5 m); q [1, 30, 10, 10], r [1, 20] keeps ε <= 0.2 m
# (r [1, 10] still cycles after the hairpin of the mixed course).
controllers:
  kinematic-2ws: {q: [1, 30, 10, 10], r: [1, 20], steer_rate_max_radps: 0.8, ax_rate_max_mps3: 2.5,
                  kinematic_point: rear_axle}
  dynamic-2ws:   {q: [1, 100, 100, 100, 10, 0.1], r: [1, 1], steer_rate_max_radps: 0.8, ax_rate_max_mps3: 2.5}
  kinematic-4ws: {q: [1, 30, 10, 10], r: [1, 20, 1000], steer_rate_max_radps: 0.8, ax_rate_max_mps3: 2.5,
                  kinematic_point: rear_axle}
  dynamic-4ws:   {q: [1, 100, 100, 100, 10, 0.1], r: [1, 1, 1000], steer_rate_max_radps: 0.8,
                  ax_rate_max_mps3: 2.5}
