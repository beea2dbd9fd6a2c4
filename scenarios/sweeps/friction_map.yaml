# Where each MPC stays on the road: the 10 % downhill u-turn on the MuJoCo car over speed and
# friction, with the constant speed reference and with the friction-limited speed profile
# (speed_profile.kind limit). docs/studies.md shows the result. A coarse 3 x 3 grid; a finer
# one is a matter of the linspace counts (and time: ~5 s a run on one core).
scenario: downhill_uturn
plant: mujoco
axes:
  controller: [kinematic-2ws, dynamic-2ws, kinematic-4ws, dynamic-4ws]
  speed_profile.kind: [constant, limit]
  speed_mps: {linspace: [8.0, 16.0, 3]}
  road.friction: {linspace: [0.5, 1.0, 3]}
metrics: [max_deviation_m, max_abs_ay_mps2]
group_by: [controller, speed_profile.kind, speed_mps, road.friction]
figures:
  - {metric: max_deviation_m, x: speed_mps, y: road.friction}
  - {metric: max_deviation_m, x: speed_mps}
