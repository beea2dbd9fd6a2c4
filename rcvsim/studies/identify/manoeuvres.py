"""Excitation manoeuvres: open-loop steering sequences driven on either plant.

A manoeuvre file (scenarios/identify/manoeuvres.yaml) lists manoeuvres, each with a kind, a
speed, a duration, an amplitude and a role (`fit` or `check`: the check ones are held out of
the fit and only predicted). Kinds, with A the amplitude [rad] and t the time since the
excitation began:

* step_steer: front steps +A, 0, -A, 0, each held for `period_s` (ramped at STEP_RATE_RADPS so
  the plants' steering-rate limit leaves the command as sent);
* sine_sweep: front A sin(phase), a linear chirp from f0_hz to f1_hz over the duration;
* steer_ramp: front triangle 0 -> A -> -A -> 0 over the duration (the quasi-steady yaw gain
  against steering, the constant-speed form of the constant-radius test);
* in_phase / anti_phase: the sweep on both axles, rear = +front (pure side slip) or -front
  (sharper yaw);
* multisine: front and rear independent sums of three sines (0.3-2.1 Hz), a held-out check
  that no fitted manoeuvre resembles.

The car starts at rest on a straight flat road, accelerates to the speed (ax = 1.5 m/s^2) and
settles for SETTLE_S before the excitation. A slow heading and lateral correction on the front
steering (HOLD_* gains, time constants of seconds) keeps it on the road; it is part of the
recorded command, so the fit sees exactly what was sent. Speed is held by a proportional ax.
The trace also records the body's roll angle (roll_rad; 0 on the bicycle, whose body does not
roll), which the fit's yaw-roll model uses (rcvsim.studies.identify.yaw_roll).
"""

from __future__ import annotations

import dataclasses
import json
import math
from collections.abc import Callable, Sequence
from pathlib import Path as FilePath

import numpy as np

from mpc.params import VehicleParams
from mpc.strict_yaml import YamlError, read_yaml_file
from mpc.types import Command
from rcvsim.util.config import Fields, ScenarioError
from rcvsim.util.files import write_text_atomic
from rcvsim.util.locations import SCENARIO_DIR

KINDS = ("step_steer", "sine_sweep", "steer_ramp", "in_phase", "anti_phase", "multisine")
ROLES = ("fit", "check")
DEFAULT_MANOEUVRES = SCENARIO_DIR / "identify" / "manoeuvres.yaml"
TS_S = 0.03                 # the MPCs' control period: the fit then steps as the MPC predicts
START_AX_MPS2 = 1.5
SETTLE_S = 3.0
SPEED_GAIN_1PS = 1.0
HOLD_YAW_GAIN = 0.3         # rad of front steer per rad of heading error
HOLD_LATERAL_GAIN_1PM = 0.01
HOLD_MAX_RAD = 0.03
STEP_RATE_RADPS = 0.5
AMPLITUDE_MAX_RAD = 0.1
ROAD_LENGTH_MARGIN_M = 60.0
TRACE_COLUMNS = ("time_s", "x_m", "y_m", "yaw_rad", "vx_mps", "vy_mps", "yaw_rate_radps", "ay_mps2",
                 "cmd_ax_mps2", "cmd_steer_front_rad", "cmd_steer_rear_rad",
                 "applied_steer_front_rad", "applied_steer_rear_rad", "roll_rad")


@dataclasses.dataclass(frozen=True)
class Manoeuvre:
    name: str
    kind: str
    role: str
    speed_mps: float
    duration_s: float
    amplitude_rad: float
    period_s: float = 3.0
    f0_hz: float = 0.2
    f1_hz: float = 2.5

    def steering(self, t_s: float) -> tuple[float, float]:
        """(front, rear) excitation [rad] at t_s seconds into the excitation."""
        a, d = self.amplitude_rad, self.duration_s
        if self.kind == "step_steer":
            levels = (a, 0.0, -a, 0.0)
            index = min(int(t_s // self.period_s), len(levels) - 1)
            since = t_s - index * self.period_s
            before = levels[index - 1] if index else 0.0
            target = levels[index]
            move = STEP_RATE_RADPS * since
            return (target if abs(target - before) <= move else before + math.copysign(move, target - before)), 0.0
        if self.kind == "steer_ramp":
            x = t_s / d
            value = 4.0 * x if x < 0.25 else (2.0 - 4.0 * x if x < 0.75 else 4.0 * x - 4.0)
            return a * value, 0.0
        if self.kind == "multisine":
            front = sum(math.sin(2 * math.pi * f * t_s + p) for f, p in ((0.3, 0.0), (0.9, 1.0), (2.1, 2.0))) / 3
            rear = sum(math.sin(2 * math.pi * f * t_s + p) for f, p in ((0.5, 0.5), (1.3, 2.5), (1.7, 4.0))) / 3
            return a * front, 0.6 * a * rear
        phase = 2 * math.pi * (self.f0_hz * t_s + 0.5 * (self.f1_hz - self.f0_hz) / d * t_s ** 2)
        value = a * math.sin(phase)
        if self.kind == "in_phase":
            return value, value
        if self.kind == "anti_phase":
            return value, -value
        return value, 0.0


def load_manoeuvres(path: FilePath = DEFAULT_MANOEUVRES) -> tuple[Manoeuvre, ...]:
    """The manoeuvres of a file; one-line errors naming file, field and what is allowed."""
    path = FilePath(path)
    try:
        data = read_yaml_file(path, kind="manoeuvre file")
    except YamlError as exc:
        raise ScenarioError(str(exc)) from None
    try:
        top = Fields(data, "", accepted=("description", "manoeuvres"))
        raw = top.raw("manoeuvres")
        if not isinstance(raw, list) or not raw:
            raise ScenarioError("manoeuvres: expected a non-empty list")
        out = []
        for i, item in enumerate(raw):
            f = Fields(item, f"manoeuvres[{i}]", accepted=("name", "kind", "role", "speed_mps", "duration_s",
                                                          "amplitude_rad", "period_s", "f0_hz", "f1_hz"))
            m = Manoeuvre(name=f.string("name"), kind=f.string("kind", choices=KINDS),
                          role=f.string("role", choices=ROLES),
                          speed_mps=f.number("speed_mps", minimum=4.0, maximum=30.0),
                          duration_s=f.number("duration_s", positive=True, maximum=120.0),
                          amplitude_rad=f.number("amplitude_rad", positive=True, maximum=AMPLITUDE_MAX_RAD),
                          period_s=f.number("period_s", 3.0, positive=True, maximum=30.0),
                          f0_hz=f.number("f0_hz", 0.2, positive=True, maximum=5.0),
                          f1_hz=f.number("f1_hz", 2.5, positive=True, maximum=5.0))
            if any(o.name == m.name for o in out):
                raise ScenarioError(f"manoeuvres[{i}].name: {m.name!r} appears twice; names name run directories")
            out.append(m)
    except ScenarioError as exc:
        raise ScenarioError(f"{path.name}: {exc}") from None
    if not any(m.role == "fit" for m in out):
        raise ScenarioError(f"{path.name}: manoeuvres: needs at least one with role: fit")
    return tuple(out)


def _scenario(manoeuvre: Manoeuvre):
    from rcvsim.inputs.scenario import scenario_from_mapping

    accel_time = manoeuvre.speed_mps / START_AX_MPS2
    length = (0.5 * START_AX_MPS2 * accel_time ** 2 + manoeuvre.speed_mps * (SETTLE_S + manoeuvre.duration_s)
              + ROAD_LENGTH_MARGIN_M)
    return scenario_from_mapping({
        "name": f"identify-{manoeuvre.name}", "path": {"spacing_m": 0.5, "segments": [
            {"type": "straight", "length_m": float(math.ceil(length))}]},
        "road": {"width_m": 50.0, "shoulder_m": 5.0}, "speed_mps": manoeuvre.speed_mps,
        "duration_s": accel_time + SETTLE_S + manoeuvre.duration_s}, source_name="identify-manoeuvre.yaml")


def roll_rad(observation) -> float:
    """The body's roll angle [rad] (positive: left side up, as a left turn rolls it) from the
    observation's up axis in body axes; 0 for a plant whose body lies in the road plane (the
    bicycle). On the manoeuvres' flat road it is the roll relative to the road."""
    up = observation.up_body
    return 0.0 if up is None else math.atan2(up[1], up[2])


def run_manoeuvre(manoeuvre: Manoeuvre, *, plant: str, params: VehicleParams, out_dir: FilePath,
                  log: Callable[[str], None] = lambda text: None, mujoco_params=None) -> FilePath:
    """Drive the manoeuvre on `plant` (bicycle or mujoco) with `params`; write out_dir/trace.csv
    (TRACE_COLUMNS) and manoeuvre.json. Returns out_dir. mujoco_params: a changed MuJoCo car
    (rcvsim.plants.mujoco.params.MujocoParams; tools/identify_attribution.py), else params.yaml's."""
    from rcvsim.loop.world import make_path, make_road, start_state
    from rcvsim.plants.registry import make_plant

    scenario = _scenario(manoeuvre)
    path = make_path(scenario, params)
    road = make_road(scenario, path, surface_mesh=plant == "mujoco")
    if mujoco_params is not None and plant == "mujoco":
        from rcvsim.plants.mujoco.plant import MujocoPlant

        plant_obj = MujocoPlant(road=road, params=params, mujoco_params=mujoco_params)
    else:
        plant_obj = make_plant(plant, scenario=scenario, road=road, params=params)
    observation = plant_obj.reset(initial_state=start_state(scenario, path))
    accel_time = manoeuvre.speed_mps / START_AX_MPS2
    excitation_start = accel_time + SETTLE_S
    steps = int(round(scenario.duration_s / TS_S))
    rows = []
    for k in range(steps):
        t = k * TS_S
        s = observation.state
        if t < accel_time:
            ax = START_AX_MPS2
        else:
            ax = float(np.clip(SPEED_GAIN_1PS * (manoeuvre.speed_mps - s.vx_mps), -2.0, 2.0))
        hold = float(np.clip(-HOLD_YAW_GAIN * s.yaw_rad - HOLD_LATERAL_GAIN_1PM * s.y_m, -HOLD_MAX_RAD, HOLD_MAX_RAD))
        front, rear = manoeuvre.steering(t - excitation_start) if t >= excitation_start else (0.0, 0.0)
        command = Command(ax, front + hold, rear)
        nxt = plant_obj.advance(command, duration_s=TS_S)
        rows.append((t, s.x_m, s.y_m, s.yaw_rad, s.vx_mps, s.vy_mps, s.yaw_rate_radps, nxt.ay_mps2, ax,
                     command.steer_front_rad, command.steer_rear_rad,
                     nxt.applied.steer_front_rad, nxt.applied.steer_rear_rad, roll_rad(observation)))
        observation = nxt
        if nxt.status.value != "ok":
            raise ScenarioError(f"manoeuvre {manoeuvre.name}: the {plant} plant stopped at {t:.2f} s: "
                                f"{nxt.status.value} ({nxt.status_reason}); lower amplitude_rad or speed_mps")
    # ay of row k is the plant's at the end of step k; the trace convention is the state at t_k and
    # the ay of the step into it, so shift by one (rcvsim.loop.runner writes the observation it steps from).
    rows = [r[:7] + ((rows[i - 1][7] if i else 0.0),) + r[8:] for i, r in enumerate(rows)]
    out_dir.mkdir(parents=True, exist_ok=True)
    lines = [",".join(TRACE_COLUMNS)] + [",".join(f"{v:.9g}" for v in row) for row in rows]
    write_text_atomic(out_dir / "trace.csv", "\n".join(lines) + "\n")
    write_text_atomic(out_dir / "manoeuvre.json", json.dumps(
        {"plant": plant, **dataclasses.asdict(manoeuvre)}, indent=2) + "\n")
    log(f"  {manoeuvre.name}: {manoeuvre.kind} at {manoeuvre.speed_mps:g} m/s on {plant} ({len(rows)} steps)")
    return out_dir


def run_manoeuvres(manoeuvres: Sequence[Manoeuvre], *, plant: str, params: VehicleParams, out_dir: FilePath,
                   log: Callable[[str], None] = lambda text: None) -> dict[str, list[FilePath]]:
    """Each manoeuvre into out_dir/runs/NAME/; {'fit': [...], 'check': [...]} run directories."""
    out: dict[str, list[FilePath]] = {"fit": [], "check": []}
    for m in manoeuvres:
        out[m.role].append(run_manoeuvre(m, plant=plant, params=params, out_dir=out_dir / "runs" / m.name, log=log))
    return out
