"""Plug-in controllers: a user's controller behind the testbed's one contract.

A plug-in is named `package.module:Name` (imported from sys.path) or `path/to/file.py:Name`
(loaded from that file). `Name` is a class or a factory function; the testbed calls it with
keyword arguments only, the ones the built-in controllers get:

    Name(scenario=Scenario, params=VehicleParams, path=ReferencePath, speed_mps=float, ts_s=float)

path is the reference path with its speed profile (rcvsim.loop.world.reference_path: points_xy
(N, 2) m, heading_rad (N,), speed_at(i, speed_mps), accel_at(i)); speed_mps is the scenario's
top (constant) speed; ts_s the control period (the scenario's mpc.ts_s, as for the baselines).
It returns an object with `reset()` and `step(measured: VehicleState, *, time_s: float)`;
step returns a ControllerStep (mpc.controller) or a bare Command (mpc.types). An object with
reset/step may also be given directly (the Python API).

Units and frames: SI; the measured state is at the CoG, world pose, body-frame velocities
(ISO 8855); steering angles are positive to the left; ax_mps2 is propulsive force over mass.

What the testbed does with a command (PluginController): every command is clipped to the
vehicle's limits before it reaches the plant, |steer| <= params.steer_max_rad, |steer change|
<= params.steer_rate_max_radps * ts_s per period (front and rear), |ax| <= the scenario's
ax_max_mps2; the trace's cmd_* columns hold the clipped command, `clipped_steps` counts the
steps that needed it and `clip_counts` the steps each limit (ax, steering angle, steering rate)
bound on. A non-finite command, a step that raises, or one that returns neither a
ControllerStep nor a Command ends the plug-in's driving: from then on the testbed brakes the car
to a stop at -ax_max_mps2 with the steering held (the MPC's safe stop) and the run ends
`controller_failed` with the reason; a step that raised keeps its traceback
(`failure_traceback`, with the step's time), which the run prints, writes to
controller_error.txt and puts on RunResult.controller_error. Before any run the plug-in is
probed once (reset, one step at the start pose, reset again), so a spec that cannot work fails
with one line first, which keeps the exception's message whole and says where in the user's
code it was raised.
"""

from __future__ import annotations

import dataclasses
import math
import time
from collections.abc import Callable
from typing import Any

import numpy as np

from mpc.controller import STOPPING_STATUS, ControllerStep, clip_to_limits
from mpc.params import VehicleParams
from mpc.reference import ReferencePath
from mpc.types import Command, VehicleState
from rcvsim.inputs.scenario import Scenario
from rcvsim.loop.plugin_load import (
    PLUGIN_RAISES,
    PluginError,
    PluginFailure,
    construct,
    normalized_fields,
    normalized_step,
    one_line,
    spec_shown,
    user_traceback,
)

# The limits a plug-in's command is clipped to, in the order the run's warning lists them.
CLIP_LIMITS = ("ax", "steering angle", "steering rate")
_NAME_CHARS_MAX = 64


@dataclasses.dataclass(frozen=True)
class PluginConfig:
    """The limits the testbed holds a plug-in's commands to (see the module docstring)."""

    ts_s: float
    ax_max_mps2: float
    steer_max_rad: float
    steer_rate_max_radps: float


def make_plugin(controller: Any, *, scenario: Scenario, params: VehicleParams, path: ReferencePath,
                start: VehicleState, label: str | None = None,
                stop_requested: Callable[[], bool] | None = None) -> PluginController:
    """A plug-in (a spec string, a class/factory, or an object with reset/step) constructed,
    probed and wrapped; PluginError names what is wrong.

    A spec string runs in a child process under the scenario's controller_deadline (rcvsim.inputs.deadline,
    rcvsim.loop.plugin_process) unless the deadline is disabled; a class, factory or object (the Python
    API) runs in this process. stop_requested: polled while waiting for the child (the CLI's
    signal handlers set it); True abandons the call with rcvsim.util.signals.StepInterrupted."""
    ts_s = scenario.baselines.ts_s
    deadline = scenario.controller_deadline
    config = PluginConfig(ts_s=ts_s, ax_max_mps2=scenario.baselines.ax_max_mps2,
                          steer_max_rad=params.steer_max_rad, steer_rate_max_radps=params.steer_rate_max_radps)
    if isinstance(controller, str) and deadline.enabled:
        from rcvsim.loop.plugin_process import RemotePlugin

        label = label or controller
        remote = RemotePlugin(controller, scenario=scenario, params=params, path=path,
                              hard_limit_s=deadline.hard_limit_s, stop_requested=stop_requested)
        wrapped = PluginController(remote, name=remote.name[:_NAME_CHARS_MAX], config=config)
        try:
            wrapped.probe(start, where=f"controller {spec_shown(label)}")
        except BaseException:
            wrapped.close()
            raise
        return wrapped
    controller, name = construct(controller, scenario=scenario, params=params, path=path, label=label)
    wrapped = PluginController(controller, name=name[:_NAME_CHARS_MAX], config=config)
    wrapped.probe(start, where=f"controller {spec_shown(label or name)}")
    return wrapped


class PluginController:
    """A user's controller with the testbed's command contract (module docstring)."""

    def __init__(self, inner: Any, *, name: str, config: PluginConfig) -> None:
        self.inner = inner
        self.name = name
        self._config = config
        self._u_max = np.array([config.ax_max_mps2, config.steer_max_rad, config.steer_max_rad], dtype=float)
        # ax has no rate limit of the vehicle's; only the steering's slew is physical.
        self._rate_max_step = np.array([math.inf, config.steer_rate_max_radps * config.ts_s,
                                        config.steer_rate_max_radps * config.ts_s])
        self._u_prev = (0.0, 0.0, 0.0)
        self._failure = ""
        # A failure no reset clears (the plug-in's process is gone): set by probe or a call.
        self._fatal = ""
        self.failure_traceback = ""
        self.clipped_steps = 0
        self.clip_counts = dict.fromkeys(CLIP_LIMITS, 0)

    @property
    def config(self) -> PluginConfig:
        return self._config

    def probe(self, start: VehicleState, *, where: str) -> None:
        """reset, one step at `start`, reset: a plug-in that cannot step fails here, with one line.
        A plug-in past its hard limit (or whose process died) does not: the run then starts with
        its driving ended and ends `controller_failed` with the reason, as it would later."""
        try:
            self.inner.reset()
            out = self.inner.step(start, time_s=0.0)
        except PluginFailure as exc:
            if exc.fatal:
                self._fatal = f"plug-in {exc.line} (probing it at the start pose)"
                return
            if exc.raised:
                raise PluginError(f"{where}: probing it at the start pose raised {exc.located or exc.line}") from None
            raise PluginError(f"{where}: {exc.line}") from None
        except PLUGIN_RAISES as exc:  # noqa: BLE001
            raise PluginError(f"{where}: probing it at the start pose raised "
                              f"{one_line(exc, located=True)}") from None
        _, problem = normalized_step(out)
        if problem:
            raise PluginError(f"{where}: {problem}")
        self.reset()

    def reset(self) -> None:
        self._u_prev = (0.0, 0.0, 0.0)
        self._failure = self._fatal
        self.failure_traceback = ""
        self.clipped_steps = 0
        self.clip_counts = dict.fromkeys(CLIP_LIMITS, 0)
        if self._fatal:
            return
        try:
            self.inner.reset()
        except PluginFailure as exc:
            self._fail(f"plug-in reset raised {exc.line}" if exc.raised else f"plug-in {exc.line}",
                       details=exc.details, fatal=exc.fatal, time_s=0.0)
        except PLUGIN_RAISES as exc:  # noqa: BLE001 - the run records it instead of dying with it
            self._fail(f"plug-in reset raised {one_line(exc)}", details=user_traceback(exc), time_s=0.0)

    def close(self) -> None:
        """End the plug-in's process, if it has one (idempotent)."""
        close = getattr(self.inner, "close", None)
        if callable(close) and hasattr(self.inner, "hard_limit_s"):
            close()

    def _fail(self, reason: str, *, details: str, time_s: float, fatal: bool = False) -> None:
        self._failure = reason
        if fatal:
            self._fatal = reason
        # The whole traceback, for the user to debug with: the run prints it, writes it to
        # controller_error.txt and puts it on RunResult.controller_error.
        if details:
            self.failure_traceback = f"at t = {time_s:.2f} s: {details}"

    def step(self, measured: VehicleState, *, time_s: float) -> ControllerStep:
        start = time.perf_counter()
        if self._failure:
            return self._braking(start)
        try:
            out = self.inner.step(measured, time_s=time_s)
        except PluginFailure as exc:
            self._fail(f"plug-in {exc.line}" if not exc.raised else f"plug-in step raised {exc.line}",
                       details=exc.details, fatal=exc.fatal, time_s=time_s)
            return self._braking(start)
        except PLUGIN_RAISES as exc:  # noqa: BLE001 - the run records it instead of dying with it
            self._fail(f"plug-in step raised {one_line(exc)}", details=user_traceback(exc), time_s=time_s)
            return self._braking(start)
        fields, problem = normalized_fields(out)
        if problem:
            self._failure = f"plug-in {problem}"
            return self._braking(start)
        command = fields["command"]
        u = (command.ax_mps2, command.steer_front_rad, command.steer_rear_rad)     # floats: normalized
        clipped = self._clip(u)
        self._u_prev = clipped
        if clipped != u:
            self._count_clipping(u, clipped)
            self.clipped_steps += 1
            fields["command"] = Command(ax_mps2=clipped[0], steer_front_rad=clipped[1], steer_rear_rad=clipped[2])
        fields["step_time_s"] = max(fields["step_time_s"], time.perf_counter() - start)
        return ControllerStep(**fields)

    def _count_clipping(self, u: tuple[float, float, float], clipped: tuple[float, ...]) -> None:
        """Which limits this step's command met (each counted once a step, front and rear
        together): the angle where the command was beyond ±steer_max, the rate where the
        angle-limited command still moved too far from the previous one."""
        met = set()
        if clipped[0] != u[0]:
            met.add("ax")
        angle_limited = clip_to_limits(np.array(u), u_prev=np.zeros(3), u_max=self._u_max,
                                       rate_max_per_step=np.full(3, math.inf))
        for k in (1, 2):
            if angle_limited[k] != u[k]:
                met.add("steering angle")
            if clipped[k] != angle_limited[k]:
                met.add("steering rate")
        for limit in met:
            self.clip_counts[limit] += 1

    def clipping_summary(self, steps: int) -> str:
        """'172 of 868 commands clipped to the vehicle's limits: ax 172 (|ax| <= 2.45 m/s²)', or ''."""
        if not self.clipped_steps:
            return ""
        c = self._config
        bounds = {"ax": f"|ax| <= {c.ax_max_mps2:g} m/s²", "steering angle": f"|δ| <= {c.steer_max_rad:g} rad",
                  "steering rate": f"|δ̇| <= {c.steer_rate_max_radps:g} rad/s"}
        met = ", ".join(f"{limit} {n} ({bounds[limit]})" for limit, n in self.clip_counts.items() if n)
        return f"{self.clipped_steps} of {steps} commands clipped to the vehicle's limits: {met}"

    def _clip(self, u: tuple[float, float, float]) -> tuple[float, ...]:
        """u (ax, front, rear) held to the limits against the previous command, by the one
        clipper the MPC and the baselines use (mpc.controller.clip_to_limits), as floats."""
        clipped = clip_to_limits(np.array(u, dtype=float), u_prev=np.array(self._u_prev, dtype=float),
                                 u_max=self._u_max, rate_max_per_step=self._rate_max_step)
        return tuple(clipped.tolist())

    def _braking(self, start: float) -> ControllerStep:
        u = self._clip((-float(self._config.ax_max_mps2), self._u_prev[1], self._u_prev[2]))
        self._u_prev = u
        return ControllerStep(command=Command(ax_mps2=u[0], steer_front_rad=u[1], steer_rear_rad=u[2]),
                              solver_status=STOPPING_STATUS, solve_time_s=0.0,
                              step_time_s=time.perf_counter() - start, stopping=True,
                              failure_reason=self._failure)


