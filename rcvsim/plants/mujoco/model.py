"""Build the RCV's MJCF with `mujoco.MjSpec` from VehicleParams + MujocoParams.

One source of numbers: every dimension and mass below is derived from assets/rcv/params.yaml.
The committed assets/rcv/rcv.xml and scene.xml are written from these functions by
tools/generate_rcv_mjcf.py, and a test checks they are unchanged.

Frames. The chassis is a free body whose frame origin is the vehicle's design CoG (total, with
the corners) at ride height: x forward, y left, z up (ISO 8855). Wheel centres sit at
(+lf | -lr, +-track/2, wheel_radius - cog_height) in that frame. Each corner is a knuckle body
carrying two joints — a vertical suspension slide (spring + damper) and then the steering hinge
about the vertical through the wheel centre — and a wheel body with the spin hinge about y.

Contacts. The wheels collide as spheres of the wheel radius (one contact along the surface
normal, below the wheel centre, cheap on planes, boxes and mesh prisms) with condim = 1:
MuJoCo supplies only the normal load; every tangential tyre force comes from the tyre model
(tyre.py), so nothing is counted twice. priority = 1 makes the wheel's condim/solref win over
the road geom's. The body shell collides with normal friction (scraping after a rollover).
"""

from __future__ import annotations

import dataclasses
import math

import mujoco
import numpy as np

from mpc.params import ParameterError, VehicleParams
from rcvsim.plants.mujoco.params import MujocoParams

CORNERS = ("FL", "FR", "RL", "RR")
CHASSIS_BODY = "chassis"
ROOT_JOINT = "root"
COG_SITE = "cog"
ACCELEROMETER = "cog_accelerometer"
HOME_KEY = "home"
CHASE_CAMERA = "chase"
VEHICLE_CONTYPE = 1
VEHICLE_CONAFFINITY = 0  # vehicle geoms never collide with each other, only with the road (bit 0)
VISUAL_GROUP = 2
COLLISION_GROUP = 3
_KNUCKLE_INERTIA_KGM2 = 0.05  # small box-like upright; only its sum with the wheel's matters


def suspension_joint(corner: str) -> str:
    return f"{corner}_suspension"


def steer_joint(corner: str) -> str:
    return f"{corner}_steer"


def spin_joint(corner: str) -> str:
    return f"{corner}_spin"


def knuckle_body(corner: str) -> str:
    return f"{corner}_knuckle"


def wheel_body(corner: str) -> str:
    return f"{corner}_wheel"


def wheel_geom(corner: str) -> str:
    return f"{corner}_tyre_collision"


def steer_actuator(corner: str) -> str:
    return f"{corner}_steer_servo"


def motor_actuator(corner: str) -> str:
    return f"{corner}_motor"


@dataclasses.dataclass(frozen=True)
class CornerLayout:
    """Static layout of one corner in the chassis frame."""

    name: str
    wheel_centre_m: tuple[float, float, float]
    static_load_n: float       # wheel load at rest on level ground (axle load / 2)
    spring_npm: float
    damper_nspm: float
    static_sag_m: float


@dataclasses.dataclass(frozen=True)
class MassLayout:
    """Chassis inertial solved so chassis + corners match Table 3.1."""

    chassis_mass_kg: float
    chassis_com_m: tuple[float, float, float]
    chassis_inertia_kgm2: tuple[float, float, float]  # diagonal, about the chassis CoM
    wheel_inertia_kgm2: tuple[float, float, float]    # diagonal in the wheel frame, spin about y


def corner_layouts(vehicle: VehicleParams, mj: MujocoParams) -> tuple[CornerLayout, ...]:
    """Corner positions, static loads and per-axle springs (equal static sag front and rear)."""
    g = vehicle.gravity_mps2
    weight_n = vehicle.mass_kg * g
    wheel_z = vehicle.wheel_radius_m - vehicle.cog_height_m
    half_track = 0.5 * vehicle.track_width_m
    omega = 2.0 * math.pi * mj.suspension_frequency_hz
    sag = g / omega**2
    if sag >= mj.suspension_travel_m:
        raise ParameterError(
            f"mujoco.suspension_travel_m: must exceed the static sag {sag:.3f} m "
            f"(set by suspension_frequency_hz), got {mj.suspension_travel_m!r}")
    layouts = []
    for corner in CORNERS:
        front = corner[0] == "F"
        x = vehicle.lf_m if front else -vehicle.lr_m
        y = half_track if corner[1] == "L" else -half_track
        axle_share = (vehicle.lr_m if front else vehicle.lf_m) / vehicle.wheelbase_m
        load = 0.5 * weight_n * axle_share
        sprung_mass = load / g - vehicle.unsprung_mass_kg
        if sprung_mass <= 0.0:
            raise ParameterError(
                f"vehicle.unsprung_mass_kg: exceeds the static load of corner {corner} "
                f"({load / g:.1f} kg), got {vehicle.unsprung_mass_kg!r}")
        spring = omega**2 * sprung_mass
        damper = 2.0 * mj.suspension_damping_ratio * math.sqrt(spring * sprung_mass)
        layouts.append(CornerLayout(
            name=corner, wheel_centre_m=(x, y, wheel_z), static_load_n=load,
            spring_npm=spring, damper_nspm=damper, static_sag_m=sag))
    return tuple(layouts)


def mass_layout(vehicle: VehicleParams, mj: MujocoParams) -> MassLayout:
    """Solve the chassis CoM and yaw inertia so that the whole car matches Table 3.1."""
    corner_mass = mj.knuckle_mass_kg + mj.wheel_mass_kg
    if abs(corner_mass - vehicle.unsprung_mass_kg) > 1e-9:
        raise ParameterError(
            f"mujoco.wheel_mass_kg: knuckle_mass_kg + wheel_mass_kg must equal "
            f"vehicle.unsprung_mass_kg ({vehicle.unsprung_mass_kg}), got {corner_mass!r}")
    chassis_mass = vehicle.mass_kg - 4.0 * corner_mass
    if chassis_mass <= 0.0:
        raise ParameterError(
            f"vehicle.unsprung_mass_kg: four corners outweigh vehicle.mass_kg ({vehicle.mass_kg})")
    # Wheel: spin inertia given; about a diameter ~ half of it plus the tyre width term.
    wheel_diametral = 0.5 * mj.wheel_spin_inertia_kgm2 + mj.wheel_mass_kg * mj.wheel_width_m**2 / 12.0
    wheel_inertia = (wheel_diametral, mj.wheel_spin_inertia_kgm2, wheel_diametral)
    corners = corner_layouts(vehicle, mj)
    first_moment = np.zeros(3)
    corner_jz = 0.0
    for corner in corners:
        x, y, z = corner.wheel_centre_m
        first_moment += corner_mass * np.array([x, y, z])
        corner_jz += _KNUCKLE_INERTIA_KGM2 + wheel_inertia[2] + corner_mass * (x * x + y * y)
    # Total CoG at the chassis-frame origin: m_c * c + sum(m_i * p_i) = 0.
    com = -first_moment / chassis_mass
    chassis_jz = vehicle.yaw_inertia_kgm2 - corner_jz - chassis_mass * (com[0] ** 2 + com[1] ** 2)
    if chassis_jz <= 0.0:
        raise ParameterError(
            f"vehicle.yaw_inertia_kgm2: too small for the corner masses at lf/lr/track "
            f"(corners alone give {corner_jz:.1f} kg m^2), got {vehicle.yaw_inertia_kgm2!r}")
    inertia = (mj.chassis_roll_inertia_kgm2, mj.chassis_pitch_inertia_kgm2, chassis_jz)
    if not (inertia[0] + inertia[1] >= inertia[2] and inertia[0] + inertia[2] >= inertia[1]
            and inertia[1] + inertia[2] >= inertia[0]):
        raise ParameterError(
            f"mujoco.chassis_roll_inertia_kgm2: chassis inertia {inertia} violates the triangle "
            f"inequality; raise roll/pitch inertia (solved yaw inertia {chassis_jz:.1f} kg m^2)")
    return MassLayout(
        chassis_mass_kg=chassis_mass,
        chassis_com_m=(float(com[0]), float(com[1]), float(com[2])),
        chassis_inertia_kgm2=inertia,
        wheel_inertia_kgm2=wheel_inertia,
    )


def _quat_from_matrix(rotation: np.ndarray) -> list[float]:
    quat = np.zeros(4)
    mujoco.mju_mat2Quat(quat, np.asarray(rotation, dtype=float).ravel())
    return quat.tolist()


def _add_defaults(spec: mujoco.MjSpec, vehicle: VehicleParams, mj: MujocoParams) -> dict[str, mujoco.MjsDefault]:
    root = spec.add_default("rcv", spec.default)
    root.geom.contype = VEHICLE_CONTYPE
    root.geom.conaffinity = VEHICLE_CONAFFINITY
    visual = spec.add_default("rcv_visual", root)
    visual.geom.contype = 0
    visual.geom.conaffinity = 0
    visual.geom.group = VISUAL_GROUP
    visual.geom.mass = 0.0
    tyre = spec.add_default("rcv_tyre", root)
    tyre.geom.type = mujoco.mjtGeom.mjGEOM_SPHERE
    tyre.geom.size = [vehicle.wheel_radius_m, 0.0, 0.0]
    tyre.geom.condim = 1
    tyre.geom.priority = 1
    tyre.geom.group = COLLISION_GROUP
    tyre.geom.solref = [mj.contact_timeconst_s, mj.contact_dampratio]
    tyre.geom.rgba = [0.1, 0.1, 0.1, 0.3]
    shell = spec.add_default("rcv_shell", root)
    shell.geom.condim = 3
    shell.geom.friction = [0.6, 0.005, 0.0001]
    shell.geom.group = COLLISION_GROUP
    suspension = spec.add_default("rcv_suspension", root)
    suspension.joint.type = mujoco.mjtJoint.mjJNT_SLIDE
    suspension.joint.axis = [0.0, 0.0, 1.0]
    suspension.joint.limited = mujoco.mjtLimited.mjLIMITED_TRUE
    suspension.joint.range = [-mj.suspension_travel_m, mj.suspension_travel_m]
    steer = spec.add_default("rcv_steer", root)
    steer.joint.type = mujoco.mjtJoint.mjJNT_HINGE
    steer.joint.axis = [0.0, 0.0, 1.0]
    steer.joint.limited = mujoco.mjtLimited.mjLIMITED_TRUE
    steer.joint.range = [-mj.steer_joint_limit_rad, mj.steer_joint_limit_rad]
    kp = mj.steer_servo_damping_nmsprad / mj.steer_servo_time_constant_s
    steer.actuator.set_to_position(kp=kp, kv=mj.steer_servo_damping_nmsprad)
    steer.actuator.ctrllimited = mujoco.mjtLimited.mjLIMITED_TRUE
    steer.actuator.ctrlrange = [-vehicle.steer_max_rad, vehicle.steer_max_rad]
    spin = spec.add_default("rcv_spin", root)
    spin.joint.type = mujoco.mjtJoint.mjJNT_HINGE
    spin.joint.axis = [0.0, 1.0, 0.0]
    spin.actuator.set_to_motor()
    spin.actuator.ctrllimited = mujoco.mjtLimited.mjLIMITED_TRUE
    spin.actuator.ctrlrange = [-mj.motor_torque_max_nm, mj.motor_torque_max_nm]
    return {"root": root, "visual": visual, "tyre": tyre, "shell": shell,
            "suspension": suspension, "steer": steer, "spin": spin}


def build_vehicle_spec(vehicle: VehicleParams, mj: MujocoParams) -> mujoco.MjSpec:
    """The RCV alone (no road, no light): compiler, options, defaults, bodies, actuators, key."""
    spec = mujoco.MjSpec()
    spec.modelname = "rcv"
    spec.compiler.degree = False
    spec.compiler.autolimits = True
    spec.option.timestep = mj.timestep_s
    spec.option.integrator = mujoco.mjtIntegrator.mjINT_IMPLICITFAST
    spec.option.cone = mujoco.mjtCone.mjCONE_ELLIPTIC
    spec.option.gravity = [0.0, 0.0, -vehicle.gravity_mps2]
    defaults = _add_defaults(spec, vehicle, mj)
    masses = mass_layout(vehicle, mj)
    corners = corner_layouts(vehicle, mj)

    chassis = spec.worldbody.add_body(name=CHASSIS_BODY, pos=[0.0, 0.0, vehicle.cog_height_m],
                                      childclass="rcv")
    chassis.add_freejoint(name=ROOT_JOINT)
    chassis.explicitinertial = True
    chassis.mass = masses.chassis_mass_kg
    chassis.ipos = list(masses.chassis_com_m)
    chassis.inertia = list(masses.chassis_inertia_kgm2)
    shell_size = [0.5 * mj.chassis_length_m,
                  0.5 * (vehicle.track_width_m - mj.wheel_width_m) - 0.05,
                  0.5 * mj.chassis_height_m]
    # Body shell between the axles, its underside ~0.2 m above the road at ride height.
    shell_pos = [0.5 * (vehicle.lf_m - vehicle.lr_m), 0.0,
                 -vehicle.cog_height_m + 0.2 + 0.5 * mj.chassis_height_m]
    chassis.add_geom(default=defaults["shell"], name="shell_collision", type=mujoco.mjtGeom.mjGEOM_BOX,
                     size=shell_size, pos=shell_pos)
    chassis.add_geom(default=defaults["visual"], name="shell_visual", type=mujoco.mjtGeom.mjGEOM_BOX,
                     size=shell_size, pos=shell_pos, rgba=[0.85, 0.85, 0.9, 1.0])
    chassis.add_geom(default=defaults["visual"], name="nose_visual", type=mujoco.mjtGeom.mjGEOM_BOX,
                     size=[0.15, 0.5 * shell_size[1], 0.1],
                     pos=[shell_pos[0] + shell_size[0] - 0.15, 0.0, shell_pos[2] + shell_size[2] + 0.1],
                     rgba=[0.1, 0.3, 0.8, 1.0])
    chassis.add_site(name=COG_SITE, size=[0.05, 0.0, 0.0], group=VISUAL_GROUP)
    pitch = 0.3
    camera_rotation = np.array([[0.0, math.sin(pitch), -math.cos(pitch)],
                                [-1.0, 0.0, 0.0],
                                [0.0, math.cos(pitch), math.sin(pitch)]])
    chassis.add_camera(name=CHASE_CAMERA, pos=[-7.0, 0.0, 2.5], quat=_quat_from_matrix(camera_rotation))

    for corner in corners:
        name = corner.name
        knuckle = chassis.add_body(name=knuckle_body(name), pos=list(corner.wheel_centre_m))
        knuckle.explicitinertial = True
        knuckle.mass = mj.knuckle_mass_kg
        knuckle.ipos = [0.0, 0.0, 0.0]
        knuckle.inertia = [_KNUCKLE_INERTIA_KGM2] * 3
        # q = 0 is ride height; the spring's free length is static_sag below it, so the static
        # wheel load compresses the spring back to q = 0 exactly.
        knuckle.add_joint(default=defaults["suspension"], name=suspension_joint(name),
                          stiffness=corner.spring_npm, damping=corner.damper_nspm,
                          springref=-corner.static_sag_m)
        knuckle.add_joint(default=defaults["steer"], name=steer_joint(name))
        knuckle.add_geom(default=defaults["visual"], name=f"{name}_knuckle_visual",
                         type=mujoco.mjtGeom.mjGEOM_BOX, size=[0.06, 0.04, 0.12],
                         pos=[0.0, -math.copysign(0.14, corner.wheel_centre_m[1]), 0.0],
                         rgba=[0.4, 0.4, 0.45, 1.0])
        wheel = knuckle.add_body(name=wheel_body(name))
        wheel.explicitinertial = True
        wheel.mass = mj.wheel_mass_kg
        wheel.ipos = [0.0, 0.0, 0.0]
        wheel.inertia = list(masses.wheel_inertia_kgm2)
        wheel.add_joint(default=defaults["spin"], name=spin_joint(name))
        wheel.add_geom(default=defaults["tyre"], name=wheel_geom(name))
        wheel.add_geom(default=defaults["visual"], name=f"{name}_tyre_visual",
                       type=mujoco.mjtGeom.mjGEOM_CYLINDER,
                       size=[vehicle.wheel_radius_m, 0.5 * mj.wheel_width_m, 0.0],
                       quat=[math.cos(math.pi / 4), math.sin(math.pi / 4), 0.0, 0.0],
                       rgba=[0.08, 0.08, 0.08, 1.0])
        wheel.add_geom(default=defaults["visual"], name=f"{name}_hub_visual",
                       type=mujoco.mjtGeom.mjGEOM_BOX,
                       size=[0.6 * vehicle.wheel_radius_m, 0.5 * mj.wheel_width_m + 0.005, 0.04],
                       rgba=[0.75, 0.75, 0.75, 1.0])

    # Anti-roll bars: a spring on the left-right travel difference of an axle (fixed tendon).
    for axle, stiffness in (("F", mj.anti_roll_front_npm), ("R", mj.anti_roll_rear_npm)):
        if stiffness > 0.0:
            bar = spec.add_tendon(name=f"{axle}_anti_roll_bar", stiffness=stiffness, springlength=[0.0, 0.0])
            bar.wrap_joint(suspension_joint(f"{axle}L"), 1.0)
            bar.wrap_joint(suspension_joint(f"{axle}R"), -1.0)

    for corner in CORNERS:
        spec.add_actuator(default=defaults["steer"], name=steer_actuator(corner),
                          trntype=mujoco.mjtTrn.mjTRN_JOINT, target=steer_joint(corner))
    for corner in CORNERS:
        spec.add_actuator(default=defaults["spin"], name=motor_actuator(corner),
                          trntype=mujoco.mjtTrn.mjTRN_JOINT, target=spin_joint(corner))
    spec.add_sensor(name=ACCELEROMETER, type=mujoco.mjtSensor.mjSENS_ACCELEROMETER,
                    objtype=mujoco.mjtObj.mjOBJ_SITE, objname=COG_SITE)

    # home: at rest at ride height on level ground (z = 0), every joint at 0.
    home_qpos = [0.0, 0.0, vehicle.cog_height_m, 1.0, 0.0, 0.0, 0.0] + [0.0] * (3 * len(CORNERS))
    spec.add_key(name=HOME_KEY, qpos=home_qpos)
    return spec


def add_scene_extras(spec: mujoco.MjSpec) -> None:
    """Light and offscreen buffer for headless rendering (scene level, not part of the car)."""
    spec.visual.global_.offwidth = 1280
    spec.visual.global_.offheight = 720
    spec.visual.headlight.ambient = [0.4, 0.4, 0.4]
    spec.visual.headlight.diffuse = [0.6, 0.6, 0.6]
    spec.worldbody.add_light(name="sun", pos=[0.0, 0.0, 50.0], dir=[0.3, 0.3, -1.0],
                             type=mujoco.mjtLightType.mjLIGHT_DIRECTIONAL, castshadow=False)
    # A sky so rendered frames have a horizon instead of a black background.
    spec.add_texture(name="sky", type=mujoco.mjtTexture.mjTEXTURE_SKYBOX,
                     builtin=mujoco.mjtBuiltin.mjBUILTIN_GRADIENT, rgb1=[0.55, 0.7, 0.9],
                     rgb2=[0.95, 0.95, 1.0], width=256, height=1536)


def vehicle_xml(vehicle: VehicleParams, mj: MujocoParams) -> str:
    """MJCF text of the car alone, as committed in assets/rcv/rcv.xml."""
    text = build_vehicle_spec(vehicle, mj).to_xml()
    header = '<mujoco model="rcv">'
    if not text.startswith(header):
        raise RuntimeError(f"unexpected MJCF header from MjSpec.to_xml: {text[:40]!r}")
    note = ("\n  <!-- Generated by tools/generate_rcv_mjcf.py from assets/rcv/params.yaml; do not edit."
            "\n       Tyre forces are not in this file: rcvsim's MujocoPlant applies them (wheel"
            "\n       contacts here are normal-force only, condim 1). -->")
    return header + note + text[len(header):]


def scene_xml(*, robot_file: str = "rcv.xml") -> str:
    """MJCF text of assets/rcv/scene.xml: includes the car and adds a level floor and light."""
    return f"""<mujoco model="rcv scene">
  <!-- Generated by tools/generate_rcv_mjcf.py; edit assets/rcv/params.yaml instead. -->
  <include file="{robot_file}"/>
  <visual>
    <global offwidth="1280" offheight="720"/>
    <headlight ambient="0.4 0.4 0.4" diffuse="0.6 0.6 0.6"/>
  </visual>
  <asset>
    <texture name="grid" type="2d" builtin="checker" rgb1="0.3 0.3 0.32" rgb2="0.35 0.35 0.37"
             width="512" height="512"/>
    <material name="grid" texture="grid" texrepeat="20 20" reflectance="0"/>
  </asset>
  <worldbody>
    <light name="sun" pos="0 0 50" dir="0.3 0.3 -1" directional="true" castshadow="false"/>
    <geom name="floor" type="plane" size="0 0 1" material="grid" condim="1"/>
  </worldbody>
</mujoco>
"""
