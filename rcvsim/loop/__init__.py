"""The closed loop: the world a scenario builds, controllers and plug-ins, sensors and the estimator
in the loop, dead time, the runner, its trace and metrics. Writes no run directory (rcvsim.pipeline does)."""
