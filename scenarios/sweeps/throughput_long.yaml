# Sweep throughput in steady state (BENCHMARKS.md): 40 equal-sized bicycle runs of ~2.5 s each
# (the clean s-turn with dynamic-4ws over 40 reference speeds), long enough that starting the
# workers (~1.5 s for the local pool, ~5 s for a local Ray) is a small share of the wall time.
scenario: sturn
plant: bicycle
controller: dynamic-4ws
axes:
  speed_mps: {linspace: [11.0, 14.0, 40]}
metrics: [max_deviation_m, max_abs_ay_mps2]
