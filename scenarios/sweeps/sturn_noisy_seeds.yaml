# Claim 4 of the thesis (dynamic vs kinematic MPC with sensor noise) judged on a distribution:
# the noisy s-turn over 50 noise seeds per controller. docs/studies.md shows the result.
# Both plants: the bicycle simulator (corrected equations) and the MuJoCo car.
scenario: sturn_noisy
axes:
  plant: [bicycle, mujoco]
  controller: [kinematic-2ws, dynamic-2ws, kinematic-4ws, dynamic-4ws]
  seed: {start: 0, stop: 49, step: 1}
metrics: [max_deviation_m, max_abs_ay_mps2, max_abs_vy_dot_mps2]
group_by: [plant, controller]
figures:
  - {metric: max_deviation_m, x: controller}
  - {metric: max_abs_vy_dot_mps2, x: controller}
  - {metric: max_abs_ay_mps2, x: controller}
