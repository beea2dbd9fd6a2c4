"""MujocoPlant: the RCV in MuJoCo with tyre forces from tyre.TyreModel.

One physics sub-step (timestep_s):
  1. slew the steering set-points, set the motor torques (zero-order hold of the command);
  2. mj_step1: kinematics, collisions, velocities of the current state;
  3. per wheel (the ray casts in _cast_rays, the rest of 3 and 4 in one compiled call,
     wheel_kernels.wheel_and_drag_wrenches): the road under the wheel centre by a vertical
     ray cast onto the road's wheel
     surface (rcvsim.road.mjcf, wheel_surface: the exact plane, or a triangulated surface mesh
     with 0.1 m sections), giving the face normal and the centre's distance from the face; the
     normal load from the tyre's radial spring and damper on that deflection
     (tyre.vertical_stiffness_npm, vertical_damping_nspm); the contact-patch velocity of the
     knuckle (non-spinning) in the tyre frame; the spin rate;
  4. normal load and tyre forces applied at the contact point (xfrc_applied on the wheel body,
     with the moment about its CoM), rolling resistance as a spin-axis moment (qfrc_applied),
     aero drag at the CoG (xfrc_applied on the chassis);
  5. mj_step2: constraint solve and integration (implicitfast).

Why a ray cast and not MuJoCo's sphere-road contact: MuJoCo collides with convex shapes, so a
non-planar road is a chain of convex prisms. A sphere rolling onto the next prism first touches
its edge, with a contact normal tilted by ~0.05 rad; at 14 m/s the contact damping sees
~0.7 m/s of approach speed and kicks the wheel off the road for ~10 ms at a seam, and the hull
tops are off the surface by up to ~3 mm with steep ramps at seams (banked_sturn, dynamic-4ws:
lateral jerk up to 88 m/s^3, max ay 6.7 m/s^2 where 3.9 are needed). The wheel surface is
within 0.05 mm of the true surface and continuous, so the load is too (same run: 23 m/s^3,
5.5 m/s^2). The prisms stay for the body shell. The MJCF's tyre spheres keep their MuJoCo
contacts, so scene.xml stands on its own in MuJoCo's viewer; the plant switches them off.

State reported (at the chassis-frame origin, which is the car's design CoG): X, Y of that point;
yaw of the body x axis projected on the horizontal; vx, vy along the body x, y axes; yaw rate
about body z. ay is the body-frame y component of the kinematic acceleration of that point,
from an accelerometer site with gravity removed. Slip angle / slip ratio per wheel are the
relaxed (force-producing) values of the tyre model, signed as the force they make (slip angle
> 0: lateral force to the wheel's left; slip ratio > 0: drive). Grade and bank: see _road_feel.
Outcomes: OFF_ROAD when road.locate finds the CoG off the road (checked every 0.1 s of
simulated time), a wheel has no contact for > wheel_lift_timeout_s, or roll/pitch exceed
rollover_angle_rad; DIVERGED on any MuJoCo warning (MuJoCo then resets its data, so the last
good observation is returned) or non-finite qpos/qvel. After an outcome, advance() returns it
again without stepping.
"""

from __future__ import annotations

import contextlib
import dataclasses
import math
from collections.abc import Callable, Mapping
from typing import Any

import mujoco
import numpy as np

from mpc.params import VehicleParams
from mpc.types import Command, VehicleState
from rcvsim.plants.base import PlantObservation, PlantStatus, WheelObservation
from rcvsim.plants.mujoco import model as mjmodel
from rcvsim.plants.mujoco import wheel_kernels as kernels
from rcvsim.plants.mujoco.actuation import SteeringSlew, check_command, wheel_torque_nm
from rcvsim.plants.mujoco.params import MujocoParams, load_mujoco_params
from rcvsim.plants.mujoco.tyre import TyreModel
from rcvsim.plants.options import MUJOCO_OPTIONS, plant_kwargs
from rcvsim.road.mjcf import add_road_to_spec, wheel_surface_geomgroup
from rcvsim.util.errors import InputError

_ROAD_CHECK_PERIOD_S = 0.1
_DOWN = np.array([0.0, 0.0, -1.0])


class MujocoPlantError(InputError):
    """Bad constructor or call argument for MujocoPlant."""


@dataclasses.dataclass(frozen=True)
class WheelPose:
    """World pose of a wheel body: position_m (3,), rotation (3, 3) with columns = body axes."""

    name: str
    position_m: np.ndarray
    rotation: np.ndarray


@dataclasses.dataclass(frozen=True)
class TyreForce:
    """Force the road applies to one tyre: at point_m (3,), force_n (3,), both world frame."""

    name: str
    point_m: np.ndarray
    force_n: np.ndarray


_WARNING_NAMES = {int(w): name for name, w in mujoco.mjtWarning.__members__.items() if name != "mjNWARNING"}


@contextlib.contextmanager
def _warnings_kept_in_data():
    """While stepping, MuJoCo's warning text goes nowhere: the plant reads data.warning and
    reports DIVERGED with the warning's name, and MuJoCo's default handler would print to
    stdout and write MUJOCO_LOG.TXT into the user's working directory."""
    previous = mujoco.get_mju_user_warning()
    mujoco.set_mju_user_warning(_ignore_warning_text)
    try:
        yield
    finally:
        mujoco.set_mju_user_warning(previous)


def _ignore_warning_text(text: str) -> None:
    pass


def _only_ray_target_mesh(model: mujoco.MjModel, groups: np.ndarray) -> int | None:
    """The geom id if the only geom mj_ray(groups, flg_static=1, no body excluded) can hit is
    one mesh (the wheel surface of every non-planar road), else None.

    mj_ray tests every geom that is visible (rgba or material alpha > 0) and either a plane or
    height field (whatever its group) or in a group set in groups, and for a mesh calls
    mj_rayMesh: with one such geom, mj_rayMesh on it gives mj_ray's distance and normal
    without mj_ray's pass over all geoms (~900 on a prism-chain road: 1.8 -> 0.7 us a ray).
    """
    types = model.geom_type
    alpha = model.geom_rgba[:, 3].copy()
    has_material = model.geom_matid >= 0
    alpha[has_material] = model.mat_rgba[model.geom_matid[has_material], 3]
    in_group = groups[np.clip(model.geom_group, 0, len(groups) - 1)] != 0
    always = (types == mujoco.mjtGeom.mjGEOM_PLANE) | (types == mujoco.mjtGeom.mjGEOM_HFIELD)
    targets = np.flatnonzero((alpha != 0) & (in_group | always))
    if len(targets) == 1 and types[targets[0]] == mujoco.mjtGeom.mjGEOM_MESH:
        return int(targets[0])
    return None


def _checked_mujoco_params(mujoco_params: MujocoParams | None, *, timestep_s: float | None) -> MujocoParams:
    """mujoco_params (default: assets/rcv/params.yaml's) with timestep_s [s] in (0, 0.01] put in;
    the contact time constant stays at least two sub-steps."""
    mj = mujoco_params if mujoco_params is not None else load_mujoco_params()
    if timestep_s is not None:
        if isinstance(timestep_s, bool) or not isinstance(timestep_s, (int, float)) \
                or not 0.0 < timestep_s <= 0.01:
            raise MujocoPlantError(f"timestep_s: must be in (0, 0.01] s, got {timestep_s!r}")
        mj = mj.replace(timestep_s=float(timestep_s),
                        contact_timeconst_s=max(mj.contact_timeconst_s, 2.0 * float(timestep_s)))
    return mj


def _checked_friction(mu: Any) -> float:
    """The peak friction mu if it is a number in (0, 2]."""
    if isinstance(mu, bool) or not isinstance(mu, (int, float)) or not 0.0 < mu <= 2.0:
        raise MujocoPlantError(f"friction: must be in (0, 2], got {mu!r}")
    return mu


def _compile_model(road, params: VehicleParams, mj: MujocoParams, *, visual_road: bool,
                   progress: Callable[[float], None] | None) -> mujoco.MjModel:
    """The car and the road (rcvsim.road.Road) compiled into one MuJoCo model; progress as
    MujocoPlant's (0.7 after the road parts, 1 after the compile)."""
    spec = mjmodel.build_vehicle_spec(params, mj)
    mjmodel.add_scene_extras(spec)
    # The road keeps condim 3 so the body shell scrapes with friction after a rollover; the
    # tyre spheres do not touch it (wheel contact is the plant's ray cast, see the module doc).
    road_progress = None if progress is None else (lambda fraction: progress(0.7 * fraction))
    add_road_to_spec(spec, road, condim=3, visual=visual_road, wheel_surface=True, progress=road_progress)
    model = spec.compile()
    if progress is not None:
        progress(1.0)
    for corner in mjmodel.CORNERS:
        tyre_geom = mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_GEOM, mjmodel.wheel_geom(corner))
        model.geom_contype[tyre_geom] = 0
        model.geom_conaffinity[tyre_geom] = 0
    return model


class MujocoPlant:
    """The RCV on a road in MuJoCo; implements rcvsim.plants.base.Plant.

    advance(command, duration_s) holds the command over physics sub-steps of
    MujocoParams.timestep_s (the module docstring lists one) until the plant's time reaches the
    run's target time to within half a sub-step: steering angles slewed to the
    commanded ones at steer_rate_max_radps, ax turned into the four in-wheel motor torques.
    Per-wheel state of the last sub-step, order FL, FR, RL, RR: contact, normal load [N],
    contact point and world force (tyre_forces()), slips (the observation's wheels). The
    road, friction (peak mu, default road.friction) and timestep are fixed at construction.
    """

    name = "mujoco"

    def __init__(
        self,
        *,
        road,
        params: VehicleParams,
        mujoco_params: MujocoParams | None = None,
        timestep_s: float | None = None,
        friction: float | None = None,
        visual_road: bool = True,
        progress: Callable[[float], None] | None = None,
    ) -> None:
        """road: rcvsim.road.Road; params: the vehicle (shared with the MPC).

        mujoco_params: defaults to the `mujoco:` section of assets/rcv/params.yaml;
        timestep_s overrides its timestep; friction overrides road.friction (peak mu);
        visual_road: add the road's visual mesh (needed for rendering only).
        progress: called with the fraction of the set-up done (road parts, then the compile).
        """
        if not isinstance(params, VehicleParams):
            raise MujocoPlantError(f"params: expected VehicleParams, got {type(params).__name__}")
        mj = _checked_mujoco_params(mujoco_params, timestep_s=timestep_s)
        mu = _checked_friction(road.friction if friction is None else friction)
        self._road = road
        self._vehicle = params
        self._mj = mj
        self._friction = float(mu)
        self._dt = mj.timestep_s
        self._model = _compile_model(road, params, mj, visual_road=visual_road, progress=progress)
        self._data = mujoco.MjData(self._model)
        self._warning_counts = self._data.warning.number   # a live view: read every sub-step
        self._init_indices()
        self._init_wheel_models()
        self._init_run_state()

    # ---- read-only views ------------------------------------------------------------------

    @property
    def model(self) -> mujoco.MjModel:
        return self._model

    @property
    def data(self) -> mujoco.MjData:
        return self._data

    @property
    def friction(self) -> float:
        return self._friction

    @property
    def integrator_lead_s(self) -> float:
        """How far the pose's advance over a control period runs ahead of the trapezoid of the
        velocities sampled at its ends [s]: MuJoCo's (semi-)implicit Euler moves the position by
        each sub-step's end velocity, so a period of sub-steps h moves by the sub-steps'
        trapezoid plus h/2 times the period's velocity change (the same for the yaw). The EKF
        propagates the pose so (rcvsim.estimation.model.propagate's lead_s)."""
        return 0.5 * self._mj.timestep_s

    @property
    def tyre(self) -> TyreModel:
        return self._tyre

    def wheel_poses(self) -> tuple[WheelPose, ...]:
        """World position and rotation of each wheel body (spinning), order FL, FR, RL, RR."""
        d = self._data
        return tuple(
            WheelPose(name=corner, position_m=d.xpos[b].copy(), rotation=d.xmat[b].reshape(3, 3).copy())
            for corner, b in zip(mjmodel.CORNERS, self._wheel_body))

    def tyre_forces(self) -> tuple[TyreForce, ...]:
        """Tyre forces of the last sub-step in world coordinates, order FL, FR, RL, RR."""
        return tuple(
            TyreForce(name=corner, point_m=self._contact_point[w].copy(), force_n=self._wheel_force[w].copy())
            for w, corner in enumerate(mjmodel.CORNERS))

    # ---- setup ----------------------------------------------------------------------------

    def _init_indices(self) -> None:
        m = self._model

        def ident(kind, name):
            index = mujoco.mj_name2id(m, kind, name)
            if index < 0:
                raise MujocoPlantError(f"model has no {kind.name} named {name!r}")
            return index

        obj = mujoco.mjtObj
        self._chassis = ident(obj.mjOBJ_BODY, mjmodel.CHASSIS_BODY)
        root = ident(obj.mjOBJ_JOINT, mjmodel.ROOT_JOINT)
        self._root_qpos = int(m.jnt_qposadr[root])
        self._root_dof = int(m.jnt_dofadr[root])
        corners = mjmodel.CORNERS
        self._knuckle = np.array([ident(obj.mjOBJ_BODY, mjmodel.knuckle_body(c)) for c in corners])
        self._wheel_body = np.array([ident(obj.mjOBJ_BODY, mjmodel.wheel_body(c)) for c in corners])
        spin = [ident(obj.mjOBJ_JOINT, mjmodel.spin_joint(c)) for c in corners]
        steer = [ident(obj.mjOBJ_JOINT, mjmodel.steer_joint(c)) for c in corners]
        susp = [ident(obj.mjOBJ_JOINT, mjmodel.suspension_joint(c)) for c in corners]
        self._spin_dof = np.array([m.jnt_dofadr[j] for j in spin])
        self._spin_qpos = np.array([m.jnt_qposadr[j] for j in spin])
        self._steer_qpos = np.array([m.jnt_qposadr[j] for j in steer])
        self._steer_dof = np.array([m.jnt_dofadr[j] for j in steer])
        self._susp_qpos = np.array([m.jnt_qposadr[j] for j in susp])
        self._steer_act = np.array([ident(obj.mjOBJ_ACTUATOR, mjmodel.steer_actuator(c)) for c in corners])
        self._motor_act = np.array([ident(obj.mjOBJ_ACTUATOR, mjmodel.motor_actuator(c)) for c in corners])
        sensor = ident(obj.mjOBJ_SENSOR, mjmodel.ACCELEROMETER)
        self._acc_adr = int(m.sensor_adr[sensor])
        self._wheel_ids = np.zeros((3, 4), dtype=np.int64)   # rows as wheel_kernels.IDS_*
        self._wheel_ids[kernels.IDS_KNUCKLE] = self._knuckle
        self._wheel_ids[kernels.IDS_WHEEL] = self._wheel_body
        self._wheel_ids[kernels.IDS_SPIN_DOF] = self._spin_dof

    def _init_wheel_models(self) -> None:
        """The tyres, the steering slew and the drag coefficient of the vehicle and MuJoCo parameters."""
        params, mj = self._vehicle, self._mj
        corners = mjmodel.corner_layouts(params, mj)
        axle_stiffness = [params.cornering_stiffness_front_npr] * 2 + [params.cornering_stiffness_rear_npr] * 2
        self._tyre = TyreModel(
            params=mj.tyre,
            nominal_load_n=np.array([c.static_load_n for c in corners]),
            cornering_stiffness_npr=0.5 * np.array(axle_stiffness),
            wheel_radius_m=params.wheel_radius_m,
            wheel_spin_inertia_kgm2=mj.wheel_spin_inertia_kgm2,
            gravity_mps2=params.gravity_mps2,
        )
        self._slew = SteeringSlew(steer_max_rad=params.steer_max_rad,
                                  steer_rate_max_radps=params.steer_rate_max_radps)
        constants = np.zeros(kernels.N_CONSTANTS)
        constants[kernels.CONST_RADIUS] = params.wheel_radius_m
        constants[kernels.CONST_VERTICAL_STIFFNESS] = mj.tyre.vertical_stiffness_npm
        constants[kernels.CONST_VERTICAL_DAMPING] = mj.tyre.vertical_damping_nspm
        constants[kernels.CONST_DT] = self._dt
        constants[kernels.CONST_FRICTION] = self._friction
        constants[kernels.CONST_ROLLING_COEFF] = params.rolling_resistance_coeff
        constants[kernels.CONST_ROLLING_BLEND] = mj.tyre.rolling_resistance_blend_mps
        constants[kernels.CONST_DRAG_COEFF] = (0.5 * params.air_density_kgpm3 * params.drag_coefficient
                                               * params.frontal_area_m2)
        self._kernel_constants = constants

    def _init_run_state(self) -> None:
        """The per-wheel and per-run state the sub-steps carry (reset() sets it again): the
        arrays wheel_kernels.wheel_and_drag_wrenches reads and writes, in its units."""
        self._normal_load = np.zeros(4)
        self._in_contact = np.zeros(4, dtype=np.bool_)
        self._no_contact_s = np.zeros(4)
        self._deflection_m = np.full(4, np.nan)   # last sub-step's radial deflection, NaN off the road
        self._last_normals = np.tile([0.0, 0.0, 1.0], (4, 1))
        self._contact_point = np.zeros((4, 3))
        self._wheel_force = np.zeros((4, 3))
        # The ray casts' origins, distances and normals (rows as views: one mj_ray per row).
        self._ray_origins = np.zeros((4, 3))
        self._ray_distance = np.zeros(4)
        self._ray_normals = np.zeros((4, 3))
        self._ray_rows = [(self._ray_origins[w], self._ray_normals[w]) for w in range(4)]
        self._road_groups = wheel_surface_geomgroup()
        self._road_mesh = _only_ray_target_mesh(self._model, self._road_groups)
        self._warning_base = [0] * len(_WARNING_NAMES)
        self._torque_nm = 0.0
        self._last: PlantObservation | None = None
        self._status = PlantStatus.OK
        self._status_reason = ""
        self._target_time_s = 0.0
        self._next_road_check_s = 0.0
        self._road_hint: int | None = None

    # ---- Plant protocol -------------------------------------------------------------------

    def reset(self, *, initial_state: VehicleState) -> PlantObservation:
        """Place the car on the road at initial_state, settled on its suspension.

        The car is put on the surface tangent plane at (X, Y) 5 mm above ride height and
        settles for settle_time_s with zero command while held in x, y and yaw (tangential
        chassis velocity, yaw rate and wheel spin are zeroed after every sub-step; the tyre
        deflections build up the static side forces). Then X, Y are restored exactly (moving
        along the surface), the requested velocities are set (wheels spinning at free
        rolling), and time restarts at 0.
        """
        s = initial_state
        for field in ("x_m", "y_m", "yaw_rad", "vx_mps", "vy_mps", "yaw_rate_radps"):
            if not math.isfinite(getattr(s, field)):
                raise MujocoPlantError(f"initial_state.{field}: must be finite, got {getattr(s, field)!r}")
        mujoco.mj_resetData(self._model, self._data)
        normal = self._place_on_surface(s)
        self._clear_run_state()
        mujoco.mj_forward(self._model, self._data)
        self._settle(normal)
        self._start_moving(s, normal)
        self._last = self._observe()
        # A settle that blew up (e.g. a start pose inside road geometry) is reported, not raised.
        self._warning_base[:] = [0] * len(_WARNING_NAMES)
        if not self._healthy():
            self._last = dataclasses.replace(self._last, status=self._status, status_reason=self._status_reason)
        self._warning_base[:] = self._data.warning.number.tolist()[:len(_WARNING_NAMES)]
        return self._last

    def _place_on_surface(self, s: VehicleState) -> np.ndarray:
        """Put the chassis on the surface's tangent plane at (s.x_m, s.y_m) facing s.yaw_rad,
        5 mm above ride height; the surface's unit normal there (world, shape (3,))."""
        d, v = self._data, self._vehicle
        normal = np.asarray(self._road.surface.normal(s.x_m, s.y_m), dtype=float).reshape(3)
        normal /= np.linalg.norm(normal)
        height = float(np.asarray(self._road.surface.height_m(s.x_m, s.y_m)).reshape(()))
        # Body x in the surface plane with its horizontal projection along the requested yaw.
        c, si = math.cos(s.yaw_rad), math.sin(s.yaw_rad)
        x_axis = np.array([c, si, -(normal[0] * c + normal[1] * si) / normal[2]])
        x_axis /= np.linalg.norm(x_axis)
        y_axis = np.cross(normal, x_axis)
        rotation = np.column_stack([x_axis, y_axis, normal])
        quat = np.zeros(4)
        mujoco.mju_mat2Quat(quat, rotation.ravel())
        origin = np.array([s.x_m, s.y_m, height]) + normal * (v.cog_height_m + 0.005)
        q0 = self._root_qpos
        d.qpos[q0:q0 + 3] = origin
        d.qpos[q0 + 3:q0 + 7] = quat
        return normal

    def _clear_run_state(self) -> None:
        """Tyres, steering, command and status as at the start of a run."""
        self._tyre.reset()
        self._slew.reset()
        self._torque_nm = 0.0
        self._data.ctrl[:] = 0.0
        self._normal_load[:] = 0.0
        self._deflection_m[:] = np.nan
        self._no_contact_s[:] = 0.0
        self._status = PlantStatus.OK
        self._status_reason = ""
        self._next_road_check_s = 0.0
        self._road_hint = None

    def _settle(self, normal: np.ndarray) -> None:
        """settle_time_s of zero command, held in x, y and yaw: after every sub-step the velocity
        along the surface (unit normal `normal`), the yaw rate and the wheel spin are zeroed."""
        d, dof = self._data, self._root_dof
        for _ in range(int(round(self._mj.settle_time_s / self._dt))):
            self._substep()
            lin = d.qvel[dof:dof + 3]
            lin[:] = normal * float(lin @ normal)
            d.qvel[dof + 5] = 0.0  # free-joint angular velocity is in the body frame: z = yaw
            d.qvel[self._spin_dof] = 0.0

    def _start_moving(self, s: VehicleState, normal: np.ndarray) -> None:
        """The settled car moved back to (s.x_m, s.y_m) in the surface plane (unit normal
        `normal`), given s's velocities (wheels at free rolling), time 0."""
        m, d, v = self._model, self._data, self._vehicle
        dof, q0 = self._root_dof, self._root_qpos
        # Restore X, Y exactly, moving in the surface plane.
        delta = np.array([s.x_m, s.y_m]) - d.qpos[q0:q0 + 2]
        d.qpos[q0:q0 + 2] += delta
        d.qpos[q0 + 2] -= (normal[0] * delta[0] + normal[1] * delta[1]) / normal[2]
        d.qvel[:] = 0.0
        mujoco.mj_forward(m, d)
        body_rot = d.xmat[self._chassis].reshape(3, 3)
        d.qvel[dof:dof + 3] = s.vx_mps * body_rot[:, 0] + s.vy_mps * body_rot[:, 1]
        d.qvel[dof + 5] = s.yaw_rate_radps
        for i, corner in enumerate(mjmodel.corner_layouts(v, self._mj)):
            x_i, y_i, _ = corner.wheel_centre_m
            d.qvel[self._spin_dof[i]] = (s.vx_mps - s.yaw_rate_radps * y_i) / v.wheel_radius_m
        d.time = 0.0
        self._target_time_s = 0.0
        self._no_contact_s[:] = 0.0
        self._deflection_m[:] = np.nan   # the car moved: no deflection rate across the jump
        mujoco.mj_forward(m, d)

    def advance(self, command: Command, *, duration_s: float) -> PlantObservation:
        """Hold command for duration_s; sub-steps run until the plant time reaches the target
        time to within half a sub-step, so the average step is exact for any duration."""
        if self._last is None:
            raise MujocoPlantError("advance() called before reset()")
        if isinstance(duration_s, bool) or not isinstance(duration_s, (int, float)) \
                or not math.isfinite(duration_s) or duration_s <= 0.0:
            raise MujocoPlantError(f"duration_s: must be a positive finite number, got {duration_s!r}")
        check_command(command)
        if self._status is not PlantStatus.OK:
            return self._last
        v = self._vehicle
        self._slew.set_target(command)
        self._torque_nm = wheel_torque_nm(ax_mps2=command.ax_mps2, mass_kg=v.mass_kg,
                                          wheel_radius_m=v.wheel_radius_m,
                                          torque_max_nm=self._mj.motor_torque_max_nm)
        self._target_time_s += duration_s
        d = self._data
        previous = self._last
        with _warnings_kept_in_data():
            while d.time < self._target_time_s - 0.5 * self._dt:
                self._substep()
                if not self._healthy(check_state=False):
                    break
        if self._status is PlantStatus.OK:
            self._healthy()  # also catches a non-finite state MuJoCo did not warn about
        if self._status is not PlantStatus.OK:
            self._last = dataclasses.replace(previous, time_s=float(d.time), status=self._status,
                                             status_reason=self._status_reason)
            return self._last
        # mj_step2 integrated qpos but the body poses (xpos, xmat) are still those mj_step1
        # computed before that sub-step: without this the observation's pose would be one
        # sub-step (V dt = 69 mm at 13.89 m/s) older than its velocities. The next sub-step's
        # mj_step1 recomputes them anyway, so the physics is unchanged.
        mujoco.mj_kinematics(self._model, d)
        self._last = self._observe()
        return self._last

    def close(self) -> None:
        """Nothing to release (no renderer is owned here)."""

    # ---- physics --------------------------------------------------------------------------

    def _substep(self) -> None:
        """One MuJoCo step of dt: the commands, then the wheel and drag wrenches, then the physics.

        The wheel forces: the four ray casts (_cast_rays), then one compiled call
        (wheel_kernels.wheel_and_drag_wrenches) for the contact frames, loads, tyres and wrenches
        on MuJoCo's arrays; for 4 wheels, Python's float loops cost more than MuJoCo's step.
        """
        m, d = self._model, self._data
        dt = self._dt
        self._slew.advance_into(d.ctrl, dt_s=dt, steer_actuators=self._steer_act, motor_actuators=self._motor_act,
                                torque_nm=self._torque_nm)
        mujoco.mj_step1(m, d)
        self._cast_rays()
        tyre = self._tyre
        kernels.wheel_and_drag_wrenches(
            d.xmat, d.xpos, d.xipos, d.cvel, d.subtree_com, d.qvel, self._ray_distance, self._ray_normals,
            self._wheel_ids, self._chassis, self._kernel_constants, tyre.coefficients, tyre.state, tyre.saturated,
            self._in_contact, self._normal_load, self._deflection_m, self._no_contact_s, self._contact_point,
            self._last_normals, self._wheel_force, d.xfrc_applied, d.qfrc_applied)
        mujoco.mj_step2(m, d)

    def _cast_rays(self) -> None:
        """The road below each wheel centre: a vertical ray from one radius above the centre (so
        a deflected tyre still sees the road) onto the road's wheel surface; its distance
        (< 0: off the road geometry) and the normal of the face it hits, into _ray_distance
        and _ray_normals."""
        m, d = self._model, self._data
        kernels.ray_origins(d.xpos, self._wheel_ids, self._vehicle.wheel_radius_m, self._ray_origins)
        groups, distance, mesh = self._road_groups, self._ray_distance, self._road_mesh
        if mesh is None:
            for w, (origin, normal) in enumerate(self._ray_rows):
                distance[w] = mujoco.mj_ray(m, d, origin, _DOWN, groups, 1, -1, None, normal)
        else:
            for w, (origin, normal) in enumerate(self._ray_rows):
                distance[w] = mujoco.mj_rayMesh(m, d, mesh, origin, _DOWN, normal)

    def _healthy(self, *, check_state: bool = True) -> bool:
        """False (and status DIVERGED) after a new MuJoCo warning or, with check_state, on a
        non-finite qpos/qvel. Per sub-step the warnings suffice: MuJoCo flags NaN/huge qpos,
        qvel (BADQPOS/BADQVEL) and qacc (BADQACC) itself."""
        d = self._data
        numbers = self._warning_counts.tolist()
        for i, base in enumerate(self._warning_base):
            if numbers[i] > base:
                self._status = PlantStatus.DIVERGED
                self._status_reason = f"MuJoCo warning {_WARNING_NAMES.get(i, i)} at t = {d.time:.3f} s"
                return False
        if check_state and not (math.isfinite(float(np.sum(d.qpos))) and math.isfinite(float(np.sum(d.qvel)))):
            self._status = PlantStatus.DIVERGED
            self._status_reason = f"non-finite qpos/qvel at t = {d.time:.3f} s"
            return False
        return True

    # ---- observation ----------------------------------------------------------------------

    def _observe(self) -> PlantObservation:
        d, v = self._data, self._vehicle
        c = self._chassis
        rot = d.xmat[c].reshape(3, 3)
        pos = d.xpos[c]
        dof = self._root_dof
        lin = d.qvel[dof:dof + 3]
        x_m, y_m = float(pos[0]), float(pos[1])
        yaw = math.atan2(rot[1, 0], rot[0, 0])
        vx = float(lin @ rot[:, 0])
        vy = float(lin @ rot[:, 1])
        yaw_rate = float(d.qvel[dof + 5])
        # Accelerometer reads a - g in the body frame; add g back (g = (0, 0, -g) in world).
        ay = float(d.sensordata[self._acc_adr + 1]) - v.gravity_mps2 * float(rot[2, 1])
        grade_rad, bank_rad = self._road_feel(x_m=x_m, y_m=y_m, yaw_rad=yaw)
        applied = self._applied_command()
        wheels = self._wheel_observations()
        self._update_status(x_m=x_m, y_m=y_m, rot=rot)
        return PlantObservation(
            time_s=float(d.time),
            state=VehicleState(x_m=x_m, y_m=y_m, yaw_rad=yaw, vx_mps=vx, vy_mps=vy,
                               yaw_rate_radps=yaw_rate),
            ay_mps2=ay,
            vy_dot_mps2=ay - yaw_rate * vx,
            grade_rad=grade_rad,
            bank_rad=bank_rad,
            applied=applied,
            status=self._status,
            status_reason=self._status_reason,
            wheels=wheels,
            # Row 2 of the body-to-world rotation: the world's z axis in body axes.
            up_body=(float(rot[2, 0]), float(rot[2, 1]), float(rot[2, 2])),
        )

    def _applied_command(self) -> Command:
        """What the actuators apply now: ax from the four motor torques, each axle's mean steering angle."""
        d, v = self._data, self._vehicle
        steer = d.qpos[self._steer_qpos]
        applied_torque = d.actuator_force[self._motor_act]
        return Command(
            ax_mps2=float(np.sum(applied_torque)) / (v.wheel_radius_m * v.mass_kg),
            steer_front_rad=float(0.5 * (steer[0] + steer[1])),
            steer_rear_rad=float(0.5 * (steer[2] + steer[3])),
        )

    def _wheel_observations(self) -> tuple[WheelObservation, ...]:
        """Each wheel's slips, load, contact and spin of the last sub-step, order FL, FR, RL, RR."""
        d, tyre = self._data, self._tyre
        return tuple(
            WheelObservation(
                name=corner,
                slip_angle_rad=float(tyre.slip_angle_rad[i]),
                slip_ratio=float(tyre.slip_ratio[i]),
                normal_load_n=float(self._normal_load[i]),
                in_contact=bool(self._in_contact[i]),
                saturated=bool(tyre.saturated[i]),
                spin_radps=float(d.qvel[self._spin_dof[i]]),
            )
            for i, corner in enumerate(mjmodel.CORNERS))

    def _road_feel(self, *, x_m: float, y_m: float, yaw_rad: float) -> tuple[float, float]:
        """Grade and bank felt at the CoG pose.

        Planar roads: road.surface.feel, exact and cheap. Other surfaces: from the mean contact
        normal of the wheels (the plane the car stands on; surface.feel of a path-profile road
        projects onto the path, ~1 ms per call, too slow for every control step).
        """
        surface = self._road.surface
        normals = [n for n, touching in zip(self._last_normals.tolist(), self._in_contact.tolist()) if touching]
        if surface.is_planar or not normals:
            feel = surface.feel(x_m=x_m, y_m=y_m, yaw_rad=yaw_rad)
            return feel.grade_rad, feel.bank_rad
        nx = sum(n[0] for n in normals)
        ny = sum(n[1] for n in normals)
        nz = sum(n[2] for n in normals)
        # Surface gradient from the normal (-gx, -gy, 1) / norm, then as RoadFeel defines it.
        gx, gy = -nx / nz, -ny / nz
        c, si = math.cos(yaw_rad), math.sin(yaw_rad)
        return math.atan(gx * c + gy * si), math.atan(gx * si - gy * c)

    def _update_status(self, *, x_m: float, y_m: float, rot: np.ndarray) -> None:
        if self._status is not PlantStatus.OK:
            return
        mj = self._mj
        up = rot[:, 2]
        roll = math.atan2(rot[2, 1], rot[2, 2])
        pitch = math.asin(max(-1.0, min(1.0, -rot[2, 0])))
        if up[2] < math.cos(mj.rollover_angle_rad) or abs(roll) > mj.rollover_angle_rad \
                or abs(pitch) > mj.rollover_angle_rad:
            self._status = PlantStatus.OFF_ROAD
            self._status_reason = (f"rollover: roll {math.degrees(roll):.0f} deg, pitch "
                                   f"{math.degrees(pitch):.0f} deg at t = {self._data.time:.3f} s")
            return
        lifted = [w for w in range(4) if self._no_contact_s[w] > mj.wheel_lift_timeout_s]
        if lifted:
            self._status = PlantStatus.OFF_ROAD
            self._status_reason = (f"wheel {mjmodel.CORNERS[lifted[0]]} without contact for "
                                   f"{self._no_contact_s[lifted[0]]:.2f} s at t = {self._data.time:.3f} s")
            return
        # The road projection costs ~0.1 ms; checking every 0.1 s of simulated time is plenty
        # (the car moves < 2 m between checks, within the road's shoulder).
        if self._data.time < self._next_road_check_s:
            return
        self._next_road_check_s = self._data.time + _ROAD_CHECK_PERIOD_S
        # A windowed projection from the last index keeps this cheap on long, finely sampled paths.
        on_road, projection = self._road.locate(x_m, y_m, hint_index=self._road_hint)
        self._road_hint = projection.index
        if not on_road:
            self._status = PlantStatus.OFF_ROAD
            self._status_reason = f"left the road at ({x_m:.2f}, {y_m:.2f}) m at t = {self._data.time:.3f} s"


PLANT_OPTIONS = MUJOCO_OPTIONS


def make_mujoco_plant(*, road, params: VehicleParams, options: Mapping[str, Any], where: str,
                      progress: Callable[[float], None] | None = None) -> MujocoPlant:
    """MujocoPlant from a scenario's `plant: mujoco:` options (keys: PLANT_OPTIONS).

    timestep_s: physics step (default params.yaml's); friction: peak mu overriding the road's;
    visual_road: build the road's visual mesh (default true; only rendering needs it).
    Errors are ScenarioErrors naming `where.key`.
    """
    return MujocoPlant(road=road, params=params, progress=progress, **plant_kwargs("mujoco", options, where=where))
