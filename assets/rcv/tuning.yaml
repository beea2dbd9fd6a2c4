# Default tunings of the four MPCs on the RCV, used by any scenario that does not tune a
# controller itself (a scenario's `controllers:` entry replaces the default for that
# controller; the thesis's scenarios keep their own tunings, so `reproduce` never moves).
#
# Chosen for recorded roads and speeds nobody tuned for (2-25 m/s, hairpins down to R 10 m,
# urban corners of R 8 m) on tracks made by rcvsim.paths.track_generator (TUNING_TRACKS,
# URBAN_TUNING, HIGHWAY_TUNING), then checked on other generated tracks (CHECK_TRACKS,
# URBAN_CHECK, HIGHWAY_CHECK: docs/recorded_tracks.md, tools/recorded_tracks.py;
# docs/four_wheel_steering.md, tools/four_wheel_steering.py). The steering rate limit is the
# vehicle's own (params.yaml vehicle.steer_rate_max_radps, front and rear): the thesis's
# 0.12 rad/s, chosen for 50 kph, cannot follow a hairpin at 5-10 m/s.
# Weights: q on [vx, psi, X, Y] (+ [vy, r] for the dynamic models), r on [ax, delta_f]
# (+ delta_r for 4WS); p = q unless given.
# ax_rate_max_mps3: 2.5 m/s^3 (the thesis's 0.9 is too slow to follow a speed profile: the car
# still enters a 12 m hairpin at 10.4 m/s when the profile asks 7.1). kinematic_point:
# rear_axle, where a kinematic bicycle's heading really points: with the CoG the kinematic
# MPCs fall into a growing steering cycle on a straight at 10 m/s (max ε 0.24 against 0.05).
#
# actuator_model: lag (all four; mpc.lag_model, mpc.kinematic_lag): the MPCs predict the
# steering servo's lag and the tyres' relaxation of the car the MJCF is made from. Without it
# the MuJoCo car cycles: the kinematic MPCs left the road at 15 m/s on the chicane and from
# 17-21 m/s on a highway, and even the dynamic MPCs hold a 35 mrad steering cycle at 25 m/s
# there (13 mrad with the lag model). The bicycle plant has no lags: there a default-tuned
# dynamic MPC predicts none (rcvsim.pipeline.session), since predicting them cost ε in tight corners
# (dynamic-2ws 0.24 -> 0.39 m on the tuning urban R 8 m course at 5 m/s) and drove dynamic-2ws
# into a rate-limit steering cycle on an R 20 m arc from 3.7 to 7.5 m/s (24 mrad steps); the
# kinematic MPCs keep it (their model has no lateral dynamics; without it kinematic-2ws
# leaves the lane at 25 m/s on the bicycle plant too).
# A stated mpc.actuator_model (scenario or --set) wins over it; with a stated
# mpc.delay_compensation: predict the lag states are predicted through the delay too.
#
# reference_side_slip: steady (the dynamic MPCs; mpc.side_slip): the references take the linear
# bicycle's steady side slip on the path's curvature (vy = vx beta, heading = tangent - beta).
# With the thesis's vy = 0 and tangent heading, which a cornering car cannot both hold, the MPC
# held the MuJoCo car inside tight corners: dynamic-2ws 0.30 m on the check hairpin-r10-s24 at
# 5 m/s (0.017 m with it); on the tuning tracks at 2-15 m/s max ε 0.250 -> 0.079 m (MuJoCo),
# 0.099 -> 0.083 m (bicycle). reference_side_slip_fade_mps [10, 15]: each reference row's beta
# whole up to a reference speed of 10 m/s, none from 15 m/s. Whole at every speed it cost on
# the highways (20-25 m/s): dynamic-2ws ε 0.06 -> 0.16 m on the bicycle plant and a 25 mrad
# steering cycle at 25 m/s on MuJoCo, where beta's tyre term (m lf vx^2 kappa / (Cr L),
# 3.2 m x kappa at 25 m/s against lr = 0.9 m) dominates; with the fade the highway runs are
# those without it. Chosen on the tuning tracks at 10 and 15 m/s (dynamic-2ws max ε, MuJoCo /
# bicycle, with the fade by the measured speed): whole 0.080 / 0.091 m, [10, 15] 0.082 / 0.091,
# [6, 12] 0.085 / 0.091, none 0.191 / 0.099. The kinematic defaults keep none (with it
# kinematic-4ws lost 0.01-0.06 m at 10-15 m/s on the tracks; measured when the kinematic lag
# model's tyre slip was m lf vx r / (Cr L), 1/vx of the steady bicycle's, since corrected).
#
# schedule (mpc.schedule): q, p, r by the measured speed, linear between breakpoints, held
# beyond. The kinematic MPCs weigh position and heading less and steering more than the
# dynamic ones around 6-10 m/s: their model turns the heading with the steering at once, and on
# the MuJoCo car the thesis-like q [1, 100, 100, 100], r [1, 1] cycles and leaves a 12 m
# hairpin course at 10 m/s (ε 4-5 m); q [1, 30, 10, 10], r [1, 20] keeps ε <= 0.2 m. With the
# lag model X, Y can weigh 60 from 6 to 10 m/s (kinematic-2ws on the tuning hairpin-r12-s1 and
# mixed-r12-s3 at 10 m/s: ε 0.22 -> 0.13 m on the bicycle plant, 0.24 -> 0.14 m on MuJoCo; on
# the check tracks at 10 m/s at most 0.17 / 0.18 m, 0.255 m before). At 2 m/s
# that is too loose (ε 0.31 m on the tuning hairpin, the horizon sees only 1.4 m of road):
# X, Y weigh 100 there (ε 0.04 m). Above 10 m/s the heading and the steering weigh more, to
# q_psi 100 and r_delta 200 at 20 m/s: at 25 m/s r_delta 20 let the bicycle plant cycle out of
# the lane (ε 3.3 m, 206 mrad at 0.64 Hz), and on MuJoCo at 15 m/s r_delta 100 takes the
# chicane where 20 left the lane (ε 0.14 against 1.9 m). With the interpolated reference
# r_delta 100 still left a 20 mrad cycle at 25 m/s on the tuning highways (bicycle,
# kinematic-2ws: 20.1 / 17.1 mrad, ε 0.25 m); 200 gives 15.4 / 14.2 mrad, ε 0.21 / 0.14 m.
#
# Four-wheel steering: rear_steer_reference counter_phase (δr = -δf of the path's curvature,
# mpc.reference), so in an R 8 m corner each axle steers ~Lκ/2 = 0.125 rad instead of the
# front alone at its 0.24 rad limit (L / tan 0.24 = 8.2 m): on the tuning urban course at 5 m/s
# max ε 0.29 -> 0.07 m (kinematic), 0.24 -> 0.05 m (dynamic). The rear weight stays 1000 so
# the rear follows that reference and does not join the feedback: with 10 the dynamic-4ws
# cycles on MuJoCo (138 mrad). The counter-phase reference fades into zero rear steering
# between 6 and 12 m/s (rear_counter_phase_fade_mps) and the rear weight rises to 10000 at
# 20 m/s: in wide corners and at speed the rear axle does not help (on R 30 m at 10 m/s the
# full counter-phase doubled dynamic-4ws's ε to 0.061 m) and should stay calm (max |δr| at
# over 12 m/s on the highway 0.03 -> 0.01 rad).
#
# steer_rate_by_speed (the dynamic MPCs; mpc.steer_rate_by_speed, a stated one wins): the
# steering rate limit falls from 0.8 rad/s at 15 m/s to 0.3 at 25 m/s. Their light steering
# weight (r_delta 1) lets them answer the fitted road's curvature ripple (a few mrad of δf_ref
# at 2-6 Hz at 25 m/s) with a 2-3 Hz steering cycle of 13-14 mrad on the MuJoCo car on the
# tuning highways, and 20 mrad on a check highway (highway-r200-s11, docs/four_wheel_steering.md)
# once the speed profile's jerk limit moved its speeds: at the 0.02 rad limit of that document.
# Chosen on the tuning highways at 25 m/s (MuJoCo, dynamic-2ws / dynamic-4ws, s1 and s2): the
# cycle 13.6 / 12.5 and 14.3 / 13.2 mrad -> 9.9 / 8.9 and 9.7 / 9.4, max ε 0.082 / 0.084 and
# 0.087 / 0.126 m -> 0.100 / 0.088 and 0.088 / 0.126 (0.3 rad/s at 25 m/s; 0.5 left 10.9-12.2
# mrad; from 20 m/s instead of 15 only 10.7-13.2). At 20 m/s it costs dynamic-2ws on MuJoCo ε
# 0.052 -> 0.079 m (s1). The kinematic MPCs keep 0.8: the same table doubled their ε on the
# bicycle plant (kinematic-2ws 0.215 -> 0.412 m at 25 m/s) for a smaller gain.
controllers:
  kinematic-2ws:
    q: [1, 30, 10, 10]
    r: [1, 20]
    steer_rate_max_radps: 0.8
    ax_rate_max_mps3: 2.5
    kinematic_point: rear_axle
    actuator_model: lag
    schedule:
      - {speed_mps: 2, q: [1, 30, 100, 100]}
      - {speed_mps: 6, q: [1, 30, 60, 60]}
      - {speed_mps: 10, q: [1, 30, 60, 60]}
      - {speed_mps: 20, q: [1, 100, 10, 10], r: [1, 200]}
  dynamic-2ws:
    q: [1, 100, 100, 100, 10, 0.1]
    r: [1, 1]
    steer_rate_max_radps: 0.8
    ax_rate_max_mps3: 2.5
    actuator_model: lag
    reference_side_slip: steady
    reference_side_slip_fade_mps: [10, 15]
    steer_rate_by_speed: [[15, 0.8], [25, 0.3]]
  kinematic-4ws:
    q: [1, 30, 10, 10]
    r: [1, 20, 1000]
    steer_rate_max_radps: 0.8
    ax_rate_max_mps3: 2.5
    kinematic_point: rear_axle
    actuator_model: lag
    rear_steer_reference: counter_phase
    rear_counter_phase_fade_mps: [6, 12]
    schedule:
      - {speed_mps: 2, q: [1, 30, 100, 100]}
      - {speed_mps: 6}
      - {speed_mps: 10}
      - {speed_mps: 20, q: [1, 100, 10, 10], r: [1, 200, 10000]}
  dynamic-4ws:
    q: [1, 100, 100, 100, 10, 0.1]
    r: [1, 1, 1000]
    steer_rate_max_radps: 0.8
    ax_rate_max_mps3: 2.5
    actuator_model: lag
    reference_side_slip: steady
    reference_side_slip_fade_mps: [10, 15]
    steer_rate_by_speed: [[15, 0.8], [25, 0.3]]
    rear_steer_reference: counter_phase
    rear_counter_phase_fade_mps: [6, 12]
    schedule:
      - {speed_mps: 10}
      - {speed_mps: 20, r: [1, 1, 10000]}
