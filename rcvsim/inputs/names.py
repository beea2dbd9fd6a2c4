"""The MPCs and plants a scenario or a command may name, without the modules that implement
them: the command line's choices are read from here before its heavy imports (a sweep starts
its workers first thing, rcvsim.cli), and rcvsim.inputs.scenario checks a scenario against them."""

from __future__ import annotations

CONTROLLER_NAMES = ("kinematic-2ws", "dynamic-2ws", "kinematic-4ws", "dynamic-4ws")
PLANT_NAMES = ("bicycle", "mujoco")
