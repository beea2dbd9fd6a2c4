"""The MujocoPlant's compiled sub-step (rcvsim.plants.mujoco.wheel_kernels, tyre.advance_tyre)
against the plain-Python code it replaced (tests/reference_substep.py).

Two claims:
* the kernels' Python source, run by the interpreter, gives the reference's numbers to the bit:
  the same operations in the same order (Python's max(a, b) written as its comparison);
* compiled, they agree with the reference to TOLERANCE. What may differ is the C library's
  exp, expm1, atan, sin and hypot that numba calls against CPython's math (CPython's hypot is
  its own algorithm: measured on 1e5 random pairs, 0.6 % differ by 1 ulp; exp, expm1, atan
  and sin were identical there, but are only promised to within an ulp). One step takes at
  most two hypots and five other such calls in a chain whose relative condition is O(1) (the
  Magic Formula's d ln F / d ln s is within [-1, 1]; the caps divide by a hypot), so an output
  moves by a few ulp of the largest term it is made of: forces by ~1e-16 of mu Fz + the
  low-speed damper force (< 1e4 N here), deflections of ~1e-16 of 1 m. TOLERANCE = 1e-12
  max(1, |reference|) in SI units (N, m, rad, N m): an output near zero is a sum of terms of up
  to ~1e4 whose rounding is ~1e-16 of them. Measured worst over these tests: 4e-15 (real plant
  sub-steps), <= 1e-15 (random inputs). A wrong term or coefficient moves an output by far more.
  The flags: contact is plain IEEE arithmetic (equal); the saturation flag s >= 1 or
  |F| >= 0.95 mu Fz may flip where an ulp moves s or |F| across its threshold, so it must
  equal the reference's except within FLAG_MARGIN of a threshold.
"""

from __future__ import annotations

import math

import mujoco
import numpy as np
import pytest
import reference_substep as ref
from numba.core.registry import CPUDispatcher

import rcvsim.plants.mujoco.actuation as actuation
import rcvsim.plants.mujoco.tyre as tyre_module
import rcvsim.plants.mujoco.wheel_kernels as kernels
from mpc.types import Command, VehicleState
from rcvsim.paths.path import Arc, Clothoid, Straight, build_path
from rcvsim.plants.mujoco.model import corner_layouts
from rcvsim.plants.mujoco.params import load_mujoco_params
from rcvsim.plants.mujoco.plant import MujocoPlant
from rcvsim.plants.mujoco.tyre import TyreModel
from rcvsim.road.road import Road
from rcvsim.road.surface import FlatSurface, PathProfileSurface

TOLERANCE = 1e-12
FLAG_MARGIN = 1e-12
MU = 0.9
STATE_COLUMNS = ("deflection_x_m", "deflection_y_m", "fx_n", "fy_n", "slip_ratio", "slip_angle_rad")


@pytest.fixture(scope="module")
def mj():
    return load_mujoco_params()


def _tyre_pair(params, mj):
    kwargs = dict(params=mj.tyre, nominal_load_n=[c.static_load_n for c in corner_layouts(params, mj)],
                  cornering_stiffness_npr=[0.5 * params.cornering_stiffness_front_npr] * 2
                  + [0.5 * params.cornering_stiffness_rear_npr] * 2,
                  wheel_radius_m=params.wheel_radius_m, wheel_spin_inertia_kgm2=mj.wheel_spin_inertia_kgm2,
                  gravity_mps2=params.gravity_mps2)
    return TyreModel(**kwargs), ref.ReferenceTyre(**kwargs)


def _close(got, expected) -> bool:
    got, expected = np.asarray(got, dtype=float), np.asarray(expected, dtype=float)
    return bool(np.all(np.abs(got - expected) <= TOLERANCE * np.maximum(1.0, np.abs(expected))))


def _same_bits(got, expected) -> bool:
    return np.asarray(got, dtype=float).tobytes() == np.asarray(expected, dtype=float).tobytes()


def _flags_agree(got: bool, expected: bool, margins: tuple[float, float]) -> bool:
    return got == expected or min(margins) < FLAG_MARGIN


def _reference_state(reference: ref.ReferenceTyre) -> np.ndarray:
    return np.column_stack([getattr(reference, name) for name in STATE_COLUMNS])


def _random_tyre_inputs(rng, tyre: TyreModel, mj):
    """One wheel's prior deflections and step inputs, drawn to reach every branch: airborne,
    standstill and the low-speed damper, sliding (s > s_max) and the friction cap, loads from
    negative through 0 and the 1e-3 Fz0 floor to 3 Fz0."""
    t = mj.tyre
    wheel = int(rng.integers(0, 4))
    fz0 = tyre.nominal_load_n[wheel]
    vx = float(rng.choice([0.0, 1e-12, rng.uniform(-1, 1) * t.low_speed_mps, rng.uniform(-30.0, 30.0)]))
    rolling = float(rng.choice([0.0, vx, vx * (1.0 + rng.uniform(-0.3, 0.3)), rng.uniform(-30.0, 30.0)]))
    vy = float(rng.choice([0.0, rng.normal(0.0, 0.3), rng.normal(0.0, 5.0)]))
    load = float(rng.choice([-100.0, 0.0, 1e-9, 1e-3 * fz0, 1e-3 * fz0 * (1 + 1e-15), rng.uniform(0.0, 3.0) * fz0]))
    deflection = rng.normal(0.0, [t.longitudinal_relaxation_length_m, t.lateral_relaxation_length_m]) \
        * float(rng.choice([0.0, 1e-3, 0.05, 1.0]))
    inputs = dict(vx_mps=vx, vy_mps=vy, rolling_speed_mps=rolling, normal_load_n=load,
                  in_contact=bool(rng.random() < 0.85), road_friction=float(rng.uniform(0.1, 1.5)),
                  dt_s=float(rng.choice([0.001, 0.005, 0.01])))
    return wheel, deflection, inputs


def _step_both(tyre, reference, wheel, deflection, inputs):
    tyre.state[wheel, :2] = deflection
    reference.deflection_x_m[wheel], reference.deflection_y_m[wheel] = (float(x) for x in deflection)
    return tyre.step_wheel(wheel, **inputs), reference.step_wheel(wheel, **inputs)


def test_the_compiled_tyre_step_is_the_python_step_within_tolerance(params, mj):
    tyre, reference = _tyre_pair(params, mj)
    rng = np.random.default_rng(26)
    branches = set()
    for _ in range(20000):
        wheel, deflection, inputs = _random_tyre_inputs(rng, tyre, mj)
        got, expected = _step_both(tyre, reference, wheel, deflection, inputs)
        assert _close(got, expected) and _close(tyre.state[wheel], _reference_state(reference)[wheel]), inputs
        assert _flags_agree(bool(tyre.saturated[wheel]), reference.saturated[wheel], reference.flag_margins[wheel])
        if not inputs["in_contact"]:
            branches.add("airborne")
        elif inputs["normal_load_n"] <= 0.0:
            branches.add("no load")
        elif abs(inputs["vx_mps"]) < mj.tyre.low_speed_mps:
            branches.add("low speed")
        if reference.saturated[wheel]:
            branches.add("saturated")
    assert branches == {"airborne", "no load", "low speed", "saturated"}


@pytest.mark.parametrize("case", [
    dict(vx_mps=0.0, vy_mps=0.0, rolling_speed_mps=0.0, normal_load_n=1500.0, in_contact=True),   # parked
    dict(vx_mps=0.0, vy_mps=-2.0, rolling_speed_mps=0.0, normal_load_n=1500.0, in_contact=True),  # sliding
    dict(vx_mps=12.0, vy_mps=3.0, rolling_speed_mps=20.0, normal_load_n=1500.0, in_contact=True),  # saturated
    dict(vx_mps=12.0, vy_mps=0.5, rolling_speed_mps=12.0, normal_load_n=0.0, in_contact=True),    # no load
    dict(vx_mps=12.0, vy_mps=0.5, rolling_speed_mps=12.0, normal_load_n=1e-6, in_contact=True),   # load ~ 0
    dict(vx_mps=0.3, vy_mps=0.5, rolling_speed_mps=12.0, normal_load_n=1500.0, in_contact=False),  # airborne
])
def test_edge_cases_over_many_steps(params, mj, case):
    """Sequences of 300 steps from rest: the deflections each step carries over stay within
    tolerance of the Python step's (the error does not grow: every step contracts or caps them)."""
    tyre, reference = _tyre_pair(params, mj)
    tyre.state[0, :2] = reference.deflection_x_m[0], reference.deflection_y_m[0] = (0.01, -0.02)
    for _ in range(300):
        got = tyre.step_wheel(0, road_friction=MU, dt_s=0.005, **case)
        expected = reference.step_wheel(0, road_friction=MU, dt_s=0.005, **case)
        assert _close(got, expected) and _close(tyre.state, _reference_state(reference))
        assert _flags_agree(bool(tyre.saturated[0]), reference.saturated[0], reference.flag_margins[0])


def _interpreted(monkeypatch) -> None:
    """The kernels (and the steps they inline) replaced by their Python source (py_func)."""
    for module in (tyre_module, kernels):
        for name, value in list(vars(module).items()):
            if isinstance(value, CPUDispatcher):
                monkeypatch.setattr(module, name, value.py_func)


def test_the_tyre_steps_python_source_is_the_python_step_to_the_bit(params, mj, monkeypatch):
    _interpreted(monkeypatch)
    tyre, reference = _tyre_pair(params, mj)
    rng = np.random.default_rng(27)
    for _ in range(3000):
        wheel, deflection, inputs = _random_tyre_inputs(rng, tyre, mj)
        got, expected = _step_both(tyre, reference, wheel, deflection, inputs)
        assert _same_bits(got, expected) and _same_bits(tyre.state, _reference_state(reference)), inputs
        assert bool(tyre.saturated[wheel]) == reference.saturated[wheel]


# ---- the whole sub-step kernel ---------------------------------------------------------------

NBODY, NV = 10, 16
KNUCKLES, WHEELS, SPIN_DOFS, CHASSIS = [2, 4, 6, 8], [3, 5, 7, 9], [7, 9, 12, 14], 1
CONSTANTS = dict(radius_m=0.3, vertical_stiffness_npm=2.0e5, vertical_damping_nspm=2.0e3, dt_s=0.005,
                 friction=MU, rolling_coeff=0.015, rolling_blend_mps=0.1, drag_coeff=0.6)


class _Kernel:
    """wheel_and_drag_wrenches (the one in the module when made) with its arrays, as the plant
    holds them."""

    def __init__(self, tyre: TyreModel) -> None:
        self.function = kernels.wheel_and_drag_wrenches
        self.tyre = tyre
        self.ids = np.array([KNUCKLES, WHEELS, SPIN_DOFS], dtype=np.int64)
        self.chassis = CHASSIS
        self.constants = np.array(list(CONSTANTS.values()))
        self.in_contact = np.zeros(4, dtype=np.bool_)
        self.load = np.zeros(4)
        self.deflection = np.full(4, np.nan)
        self.no_contact_s = np.zeros(4)
        self.point = np.zeros((4, 3))
        self.normal = np.tile([0.0, 0.0, 1.0], (4, 1))
        self.force = np.zeros((4, 3))

    def __call__(self, arrays, xfrc, qfrc):
        t = self.tyre
        self.function(
            arrays["xmat"], arrays["xpos"], arrays["xipos"], arrays["cvel"], arrays["subtree_com"], arrays["qvel"],
            arrays["ray_distance_m"], arrays["ray_normal"], self.ids, self.chassis, self.constants, t.coefficients,
            t.state, t.saturated, self.in_contact, self.load, self.deflection, self.no_contact_s, self.point,
            self.normal, self.force, xfrc, qfrc)


def _reference_wheels(reference_tyre) -> ref.ReferenceWheels:
    return ref.ReferenceWheels(tyre=reference_tyre, knuckles=KNUCKLES, wheel_bodies=WHEELS, spin_dofs=SPIN_DOFS,
                               chassis=CHASSIS, **CONSTANTS)


def _random_arrays(rng):
    """MuJoCo-like arrays after mj_step1: rotations from random unit quaternions (most near
    upright, as a car's), positions, velocities, ray hits (or misses, or faces further than a
    radius, or normals pointing down)."""
    xmat = np.empty((NBODY, 9))
    for b in range(NBODY):
        quat = rng.normal(size=4) if rng.random() < 0.3 else np.array([1.0, *rng.normal(0.0, 0.05, 3)])
        mujoco.mju_quat2Mat(xmat[b], quat / np.linalg.norm(quat))
    normal = rng.normal([0.0, 0.0, 1.0], 0.1, (4, 3))
    normal /= np.linalg.norm(normal, axis=1, keepdims=True)
    normal[rng.random(4) < 0.2] *= -1.0
    distance = rng.uniform(0.0, 2.0 * CONSTANTS["radius_m"], 4) + CONSTANTS["radius_m"] * 0.5
    distance[rng.random(4) < 0.1] = -1.0
    return dict(xmat=xmat, xpos=rng.normal(0.0, 50.0, (NBODY, 3)), xipos=rng.normal(0.0, 50.0, (NBODY, 3)),
                cvel=rng.normal(0.0, [1.0, 1.0, 1.0, 10.0, 10.0, 1.0], (NBODY, 6)),
                subtree_com=rng.normal(0.0, 50.0, (NBODY, 3)), qvel=rng.normal(0.0, 40.0, NV),
                ray_distance_m=distance, ray_normal=normal)


def _compare_substep(kernel: _Kernel, wheels: ref.ReferenceWheels, arrays, *, check, xfrc=None, qfrc=None) -> None:
    """One sub-step of both from the kernel's state (the reference's state synced to it first),
    every output compared by check (_close or _same_bits). The kernel writes into xfrc, qfrc
    (default: zeros of MuJoCo's shapes)."""
    t = kernel.tyre
    wheels.tyre.deflection_x_m[:] = t.deflection_x_m.tolist()
    wheels.tyre.deflection_y_m[:] = t.deflection_y_m.tolist()
    wheels.deflection_m[:] = [None if math.isnan(x) else x for x in kernel.deflection.tolist()]
    wheels.no_contact_s[:] = kernel.no_contact_s.tolist()
    xfrc = np.zeros((arrays["xpos"].shape[0], 6)) if xfrc is None else xfrc
    qfrc = np.zeros(arrays["qvel"].shape[0]) if qfrc is None else qfrc
    expected_wrench, expected_torque, expected_drag = wheels.substep(**arrays)
    kernel(arrays, xfrc, qfrc)
    wheel_bodies, spin_dofs = kernel.ids[kernels.IDS_WHEEL], kernel.ids[kernels.IDS_SPIN_DOF]
    assert check(xfrc[wheel_bodies], expected_wrench)
    assert np.array_equal(xfrc[wheel_bodies, :3], kernel.force)
    assert check(qfrc[spin_dofs], expected_torque)
    assert check(xfrc[kernel.chassis], expected_drag)
    assert check(t.state, _reference_state(wheels.tyre))
    assert check(kernel.load, wheels.normal_load)
    assert check(kernel.point, wheels.last_points) and check(kernel.normal, wheels.last_normals)
    assert check(kernel.no_contact_s, wheels.no_contact_s)
    off_road = [x is None for x in wheels.deflection_m]
    assert np.isnan(kernel.deflection).tolist() == off_road
    assert check(kernel.deflection[~np.array(off_road)], [x for x in wheels.deflection_m if x is not None])
    assert kernel.in_contact.tolist() == wheels.in_contact
    for w in range(4):
        assert _flags_agree(bool(t.saturated[w]), wheels.tyre.saturated[w], wheels.tyre.flag_margins[w])


def _random_substeps(params, mj, *, check, count: int, seed: int) -> set[str]:
    tyre, reference_tyre = _tyre_pair(params, mj)
    kernel, wheels = _Kernel(tyre), _reference_wheels(reference_tyre)
    rng = np.random.default_rng(seed)
    seen = set()
    for _ in range(count):
        arrays = _random_arrays(rng)
        _compare_substep(kernel, wheels, arrays, check=check)
        seen |= {"contact" if c else "no contact" for c in wheels.in_contact}
        seen |= {"saturated" for s in reference_tyre.saturated if s}
        seen |= {"miss" for d in arrays["ray_distance_m"] if d < 0.0}
    return seen


def test_the_compiled_substep_is_the_python_substep_within_tolerance(params, mj):
    seen = _random_substeps(params, mj, check=_close, count=3000, seed=28)
    assert seen == {"contact", "no contact", "saturated", "miss"}


def test_the_substeps_python_source_is_the_python_substep_to_the_bit(params, mj, monkeypatch):
    _interpreted(monkeypatch)
    _random_substeps(params, mj, check=_same_bits, count=300, seed=29)


def test_a_plant_runs_the_kernel_on_its_own_arrays_as_the_python_substep(params, mj, monkeypatch):
    """A real MujocoPlant on a banked, sloped s-curve (a prism chain), accelerating hard into
    the bend then braking hard: at every sub-step the kernel's outputs on MuJoCo's own arrays
    agree with the reference's, and the plant reports the kernel's numbers."""
    path = build_path([Straight(10.0), Clothoid(20.0, 1 / 25.0), Arc(20.0, 0.6), Clothoid(20.0, -1 / 25.0),
                       Straight(60.0)], spacing_m=0.1)
    surface = PathProfileSurface(path=path, grade_profile=[(0.0, 0.0), (40.0, 0.06), (130.0, 0.0)],
                                 cross_slope_profile=[(0.0, 0.0), (30.0, 0.05), (130.0, -0.03)])
    plant = MujocoPlant(road=Road(centreline=path, surface=surface, width_m=12.0), params=params, visual_road=False)
    constants = plant._kernel_constants
    wheels = ref.ReferenceWheels(
        tyre=_tyre_pair(params, mj)[1], knuckles=plant._knuckle, wheel_bodies=plant._wheel_body,
        spin_dofs=plant._spin_dof, chassis=plant._chassis,
        **{name: float(constants[i]) for i, name in enumerate(CONSTANTS)})
    kernel = _Kernel(plant.tyre)
    kernel.ids, kernel.chassis, kernel.constants = plant._wheel_ids, plant._chassis, constants
    kernel.in_contact, kernel.load, kernel.deflection = plant._in_contact, plant._normal_load, plant._deflection_m
    kernel.no_contact_s, kernel.point = plant._no_contact_s, plant._contact_point
    kernel.normal, kernel.force = plant._last_normals, plant._wheel_force
    counts = {"substeps": 0, "saturated": 0}

    down, normal = np.array([0.0, 0.0, -1.0]), np.zeros(3)

    def checked(xmat, xpos, xipos, cvel, subtree_com, qvel, ray_distance_m, ray_normal, *state, xfrc, qfrc):
        arrays = dict(xmat=xmat, xpos=xpos, xipos=xipos, cvel=cvel, subtree_com=subtree_com, qvel=qvel,
                      ray_distance_m=ray_distance_m, ray_normal=ray_normal)
        # The plant's rays (mj_rayMesh on the one wheel-surface mesh) are mj_ray's, to the bit.
        for w in range(4):
            assert mujoco.mj_ray(plant.model, plant.data, plant._ray_origins[w], down, plant._road_groups, 1, -1,
                                 None, normal) == ray_distance_m[w] and np.array_equal(normal, ray_normal[w])
        assert state[0] is kernel.ids and state[1] == kernel.chassis and state[2] is kernel.constants
        _compare_substep(kernel, wheels, arrays, check=_close, xfrc=xfrc, qfrc=qfrc)
        counts["substeps"] += 1
        counts["saturated"] += int(np.sum(plant.tyre.saturated))

    assert plant._road_mesh is not None
    monkeypatch.setattr(kernels, "wheel_and_drag_wrenches",
                        lambda *args: checked(*args[:-2], xfrc=args[-2], qfrc=args[-1]))
    start = path.point_at(2.0)
    obs = plant.reset(initial_state=VehicleState(float(start[0]), float(start[1]), float(path.heading_at(2.0)), 8.0))
    for k in range(60):
        obs = plant.advance(Command(4.0 if k < 40 else -8.0, 0.15), duration_s=0.03)
    assert obs.status.value == "ok"
    assert counts["substeps"] > 300 and counts["saturated"] > 0
    forces = plant.tyre_forces()
    assert all(np.array_equal(f.force_n, plant.data.xfrc_applied[b, :3]) for f, b in zip(forces, plant._wheel_body))
    assert [w.normal_load_n for w in obs.wheels] == plant._normal_load.tolist()
    assert [w.slip_angle_rad for w in obs.wheels] == plant.tyre.slip_angle_rad.tolist()


def test_the_kernels_are_cached_with_numpy_errors_and_no_fastmath():
    found = {id(value): value for module in (tyre_module, kernels, actuation) for value in vars(module).values()
             if isinstance(value, CPUDispatcher)}.values()
    # The tyre's 7 (its step, rolling resistance, 5 formulas), wheel_kernels' 4, actuation's 1.
    assert len(found) == 12
    for value in found:
        assert value.stats.cache_path is not None
        assert value.targetoptions.get("error_model") == "numpy" and not value.targetoptions.get("fastmath")


def test_a_planar_road_keeps_mj_ray(params):
    """Planes are mj_ray's targets whatever their group (the road's collision plane too), so a
    planar road's rays stay mj_ray over the wheel-surface group."""
    path = build_path([Straight(50.0)], spacing_m=1.0)
    plant = MujocoPlant(road=Road(centreline=path, surface=FlatSurface(), width_m=10.0), params=params,
                        visual_road=False)
    assert plant._road_mesh is None


def test_the_compiled_slew_is_the_python_slew_to_the_bit():
    """Only IEEE arithmetic and comparisons: equal to the bit, ties (a target exactly a step
    away), signed zeros and an infinite target included; the controls written where told."""
    rng = np.random.default_rng(30)
    values = np.concatenate([rng.normal(0.0, 0.2, 200), [0.0, -0.0, 0.01, -0.01, np.inf]])
    slew = actuation.SteeringSlew(steer_max_rad=0.24, steer_rate_max_radps=2.0)
    steer, motor = np.array([5, 2, 7, 0], dtype=np.int64), np.array([1, 3, 4, 6], dtype=np.int64)
    ctrl = np.zeros(8)
    for _ in range(2000):
        setpoint, target = rng.choice(values, 4), rng.choice(values, 4)
        dt = float(rng.choice([0.005, 0.01 / 2.0, 0.0]))
        slew.setpoint_rad[:], slew._target_rad[:] = setpoint, target
        expected = ref.slew_setpoints(setpoint.tolist(), target.tolist(), steer_rate_max_radps=2.0, dt_s=dt)
        slew.advance_into(ctrl, dt_s=dt, steer_actuators=steer, motor_actuators=motor, torque_nm=-3.5)
        assert _same_bits(slew.setpoint_rad, expected) and _same_bits(ctrl[steer], expected)
        assert ctrl[motor].tolist() == [-3.5] * 4
