"""Studies built on many runs: the thesis reproduction, the model-plant gap, benchmarks, sweeps,
system identification and the OpenDRIVE example runs."""
