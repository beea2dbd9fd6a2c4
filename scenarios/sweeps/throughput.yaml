# Sweep throughput (BENCHMARKS.md): 16 equal-sized bicycle runs of ~1 s each, so the wall time
# of `sweep --workers 1` against `--workers 2` measures the engine, not one long row.
scenario: sturn_noisy
plant: bicycle
set: {duration_s: 12.0}
axes:
  controller: [kinematic-2ws, dynamic-2ws, kinematic-4ws, dynamic-4ws]
  seed: [1, 2, 3, 4]
metrics: [max_deviation_m, max_abs_ay_mps2, max_abs_vy_dot_mps2]
