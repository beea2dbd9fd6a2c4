"""One geometry source for drawing the RCV in Rerun: the MuJoCo car model's visual geoms.

The MJCF car (rcvsim.plants.mujoco.model.build_vehicle_spec, itself generated from
assets/rcv/params.yaml) is compiled once and its visual geoms are turned into triangle meshes in
their body frames: the chassis shell in the chassis frame (origin = design CoG), each tyre and hub
in its wheel frame. If that model cannot be built (MuJoCo missing), a box chassis and four
cylinders sized from VehicleParams stand in.

Poses come either from a MuJoCo plant's data (`poses_from_mujoco`) or, for the bicycle plant,
from the planar state placed on the road surface (`poses_from_state`).
"""

from __future__ import annotations

import dataclasses
import math

import numpy as np
import trimesh

from mpc.params import VehicleParams

CORNERS = ("FL", "FR", "RL", "RR")
_CYLINDER_SECTIONS = 24


@dataclasses.dataclass(frozen=True)
class MeshPart:
    """A coloured triangle mesh in its body frame: vertices (V, 3) m, faces (F, 3), rgba (4,) uint8."""

    name: str
    vertices_m: np.ndarray
    faces: np.ndarray
    rgba: np.ndarray


@dataclasses.dataclass(frozen=True)
class CarGeometry:
    """Chassis parts (chassis frame), wheel parts per corner (wheel frame, spin about y) and the
    wheel centres (4, 3) in the chassis frame at ride height, order FL, FR, RL, RR."""

    chassis_parts: tuple[MeshPart, ...]
    wheel_parts: dict[str, tuple[MeshPart, ...]]
    wheel_centres_m: np.ndarray
    cog_height_m: float
    source: str          # "mjcf" (the MuJoCo model's visual geoms) or "params" (fallback boxes)


@dataclasses.dataclass(frozen=True)
class Pose:
    """World pose: position_m (3,), rotation (3, 3) whose columns are the body axes in world."""

    position_m: np.ndarray
    rotation: np.ndarray


@dataclasses.dataclass(frozen=True)
class CarPose:
    chassis: Pose
    wheels: dict[str, Pose]    # FL, FR, RL, RR


def car_geometry(params: VehicleParams) -> CarGeometry:
    """The car's geometry from the MuJoCo model if it can be built, else from params alone."""
    try:
        return _geometry_from_mjcf(params)
    except ImportError:
        return _geometry_from_params(params)


def _geometry_from_mjcf(params: VehicleParams) -> CarGeometry:
    import mujoco

    from rcvsim.plants.mujoco import model as mjmodel
    from rcvsim.plants.mujoco.params import load_mujoco_params

    model = mjmodel.build_vehicle_spec(params, load_mujoco_params()).compile()
    chassis_id = mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_BODY, mjmodel.CHASSIS_BODY)
    wheel_ids = {c: mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_BODY, mjmodel.wheel_body(c)) for c in CORNERS}
    chassis: list[MeshPart] = []
    wheels: dict[str, list[MeshPart]] = {c: [] for c in CORNERS}
    for g in range(model.ngeom):
        if model.geom_group[g] != mjmodel.VISUAL_GROUP:
            continue
        part = _geom_part(model, g)
        if part is None:
            continue
        body = int(model.geom_bodyid[g])
        if body == chassis_id:
            chassis.append(part)
        for corner, wid in wheel_ids.items():
            if body == wid:
                wheels[corner].append(part)
    centres = np.array([model.body_pos[mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_BODY,
                                                         mjmodel.knuckle_body(c))] for c in CORNERS])
    return CarGeometry(chassis_parts=tuple(chassis), wheel_parts={c: tuple(p) for c, p in wheels.items()},
                       wheel_centres_m=centres, cog_height_m=params.cog_height_m, source="mjcf")


def _geom_part(model, g: int) -> MeshPart | None:
    import mujoco

    kind = int(model.geom_type[g])
    size = model.geom_size[g]
    if kind == mujoco.mjtGeom.mjGEOM_BOX:
        mesh = trimesh.creation.box(extents=2.0 * size)
    elif kind == mujoco.mjtGeom.mjGEOM_CYLINDER:     # both MuJoCo's and trimesh's along local z
        mesh = trimesh.creation.cylinder(radius=size[0], height=2.0 * size[1], sections=_CYLINDER_SECTIONS)
    elif kind == mujoco.mjtGeom.mjGEOM_SPHERE:
        mesh = trimesh.creation.icosphere(subdivisions=2, radius=size[0])
    else:
        return None
    rotation = np.zeros(9)
    mujoco.mju_quat2Mat(rotation, model.geom_quat[g])
    vertices = np.asarray(mesh.vertices) @ rotation.reshape(3, 3).T + model.geom_pos[g]
    name = mujoco.mj_id2name(model, mujoco.mjtObj.mjOBJ_GEOM, g) or f"geom{g}"
    rgba = np.clip(np.round(255.0 * model.geom_rgba[g]), 0, 255).astype(np.uint8)
    return MeshPart(name=name, vertices_m=vertices, faces=np.asarray(mesh.faces, dtype=np.uint32), rgba=rgba)


def _geometry_from_params(params: VehicleParams) -> CarGeometry:
    """Box chassis between the axles and four wheel cylinders (axis along wheel y)."""
    wheel_z = params.wheel_radius_m - params.cog_height_m
    half_track = 0.5 * params.track_width_m
    centres = np.array([[params.lf_m, half_track, wheel_z], [params.lf_m, -half_track, wheel_z],
                        [-params.lr_m, half_track, wheel_z], [-params.lr_m, -half_track, wheel_z]])
    length = params.wheelbase_m + 2.0 * params.wheel_radius_m
    box = trimesh.creation.box(extents=[length, params.track_width_m - 0.3, 0.6])
    box.apply_translation([0.5 * (params.lf_m - params.lr_m), 0.0, -params.cog_height_m + 0.5])
    chassis = MeshPart(name="shell", vertices_m=np.asarray(box.vertices),
                       faces=np.asarray(box.faces, dtype=np.uint32), rgba=np.array([216, 216, 230, 255], np.uint8))
    tyre = trimesh.creation.cylinder(radius=params.wheel_radius_m, height=0.2, sections=_CYLINDER_SECTIONS)
    tyre.apply_transform(trimesh.transformations.rotation_matrix(math.pi / 2, [1.0, 0.0, 0.0]))
    part = MeshPart(name="tyre", vertices_m=np.asarray(tyre.vertices), faces=np.asarray(tyre.faces, dtype=np.uint32),
                    rgba=np.array([20, 20, 20, 255], np.uint8))
    return CarGeometry(chassis_parts=(chassis,), wheel_parts={c: (part,) for c in CORNERS},
                       wheel_centres_m=centres, cog_height_m=params.cog_height_m, source="params")


def rotation_z(angle_rad: float) -> np.ndarray:
    c, s = math.cos(angle_rad), math.sin(angle_rad)
    return np.array([[c, -s, 0.0], [s, c, 0.0], [0.0, 0.0, 1.0]])


def chassis_pose_on_surface(*, x_m: float, y_m: float, yaw_rad: float, surface, cog_height_m: float) -> Pose:
    """Chassis pose of a planar state on a road surface: z axis along the surface normal, x axis
    the heading projected on the tangent plane, origin cog_height_m above the surface point."""
    normal = np.asarray(surface.normal(np.array(x_m), np.array(y_m)), dtype=float).reshape(3)
    heading = np.array([math.cos(yaw_rad), math.sin(yaw_rad), 0.0])
    x_axis = heading - heading.dot(normal) * normal
    x_axis /= np.linalg.norm(x_axis)
    y_axis = np.cross(normal, x_axis)
    ground = np.array([x_m, y_m, float(surface.height_m(np.array(x_m), np.array(y_m)))])
    return Pose(position_m=ground + cog_height_m * normal, rotation=np.column_stack([x_axis, y_axis, normal]))


def poses_from_state(geometry: CarGeometry, *, chassis: Pose, steer_front_rad: float,
                     steer_rear_rad: float, spin_rad: float = 0.0) -> CarPose:
    """Wheels at their ride-height centres, steered about the chassis z axis; spin about wheel y."""
    spin = np.array([[math.cos(spin_rad), 0.0, math.sin(spin_rad)], [0.0, 1.0, 0.0],
                     [-math.sin(spin_rad), 0.0, math.cos(spin_rad)]])
    wheels = {}
    for corner, centre in zip(CORNERS, geometry.wheel_centres_m):
        steer = steer_front_rad if corner[0] == "F" else steer_rear_rad
        wheels[corner] = Pose(position_m=chassis.position_m + chassis.rotation @ centre,
                              rotation=chassis.rotation @ rotation_z(steer) @ spin)
    return CarPose(chassis=chassis, wheels=wheels)


def poses_from_mujoco(model, data) -> CarPose:
    """Chassis and wheel-body world poses from a MuJoCo car model's data (FL, FR, RL, RR)."""
    import mujoco

    from rcvsim.plants.mujoco import model as mjmodel

    def pose(body_name: str) -> Pose:
        body = mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_BODY, body_name)
        return Pose(position_m=data.xpos[body].copy(), rotation=data.xmat[body].reshape(3, 3).copy())

    return CarPose(chassis=pose(mjmodel.CHASSIS_BODY),
                   wheels={c: pose(mjmodel.wheel_body(c)) for c in CORNERS})

