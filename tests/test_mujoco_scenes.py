"""MJCF assets of the RCV: generated from params.yaml, compile, step cleanly, right mass properties."""

from __future__ import annotations

import dataclasses
from pathlib import Path

import mujoco
import numpy as np
import pytest

from mpc.params import DEFAULT_PARAMS_PATH, ParameterError
from rcvsim.plants.mujoco import model as mjmodel
from rcvsim.plants.mujoco.params import MujocoParams, load_mujoco_params, load_params_file

ASSETS = DEFAULT_PARAMS_PATH.parent.parent
SCENES = sorted(ASSETS.rglob("*.xml"))


@pytest.fixture(scope="module")
def mj() -> MujocoParams:
    return load_mujoco_params()


@pytest.fixture(scope="module")
def car(params, mj):
    model = mjmodel.build_vehicle_spec(params, mj).compile()
    data = mujoco.MjData(model)
    mujoco.mj_resetDataKeyframe(model, data, model.key(mjmodel.HOME_KEY).id)
    mujoco.mj_forward(model, data)
    return model, data


def test_there_are_scenes():
    names = {p.name for p in SCENES}
    assert {"rcv.xml", "scene.xml"} <= names


# MuJoCo's XML writer prints numbers to 6 significant digits (gainprm="13333.3"), and its text
# changes between versions (4.2 stopped writing mass="0"); so the committed file is checked by
# what it compiles to. 6 digits round by at most 5e-6 relative.
XML_WRITER_RTOL = 1e-5
# What the plant relies on: sizes, tree, masses and inertias, joints, actuators, contact geoms.
COMPILED_FIELDS = ("nq", "nv", "nu", "nbody", "njnt", "ngeom", "nsite", "nkey",
                   "body_parentid", "body_pos", "body_quat", "body_ipos", "body_iquat", "body_mass",
                   "body_inertia", "jnt_type", "jnt_bodyid", "jnt_axis", "jnt_pos", "jnt_range",
                   "jnt_limited", "jnt_stiffness", "qpos_spring", "dof_damping", "dof_armature",
                   "dof_frictionloss", "actuator_trntype", "actuator_trnid", "actuator_gear",
                   "actuator_ctrlrange", "actuator_ctrllimited", "actuator_gainprm", "actuator_biasprm",
                   "actuator_biastype", "actuator_forcerange", "geom_type", "geom_bodyid", "geom_size",
                   "geom_pos", "geom_quat", "geom_friction", "geom_contype", "geom_conaffinity",
                   "geom_condim", "geom_priority", "key_qpos", "opt.timestep", "opt.gravity",
                   "opt.integrator", "opt.cone")


def _field(model: mujoco.MjModel, name: str):
    value = model
    for part in name.split("."):
        value = getattr(value, part)
    return np.asarray(value)


def test_committed_xml_compiles_to_the_generator_s_model(params, mj):
    # tools/generate_rcv_mjcf.py writes these; regenerate after editing params.yaml.
    committed = mujoco.MjModel.from_xml_path(str(ASSETS / "rcv" / "rcv.xml"))
    generated = mjmodel.build_vehicle_spec(params, mj).compile()
    for name in COMPILED_FIELDS:
        np.testing.assert_allclose(_field(committed, name), _field(generated, name), rtol=XML_WRITER_RTOL,
                                   atol=1e-12, err_msg=name)
    for obj, count in ((mujoco.mjtObj.mjOBJ_BODY, "nbody"), (mujoco.mjtObj.mjOBJ_JOINT, "njnt"),
                       (mujoco.mjtObj.mjOBJ_ACTUATOR, "nu"), (mujoco.mjtObj.mjOBJ_GEOM, "ngeom")):
        assert [mujoco.mj_id2name(committed, obj, i) for i in range(getattr(committed, count))] == \
            [mujoco.mj_id2name(generated, obj, i) for i in range(getattr(generated, count))], count
    assert (ASSETS / "rcv" / "scene.xml").read_text() == mjmodel.scene_xml()


@pytest.mark.parametrize("path", SCENES, ids=[p.name for p in SCENES])
def test_scene_compiles_and_steps_5s_with_random_inputs_without_warnings(path: Path):
    model = mujoco.MjModel.from_xml_path(str(path))
    data = mujoco.MjData(model)
    if model.nkey:
        mujoco.mj_resetDataKeyframe(model, data, 0)
    rng = np.random.default_rng(7)
    low, high = model.actuator_ctrlrange[:, 0], model.actuator_ctrlrange[:, 1]
    steps = int(round(5.0 / model.opt.timestep))
    for k in range(steps):
        if k % 10 == 0:
            data.ctrl[:] = rng.uniform(low, high)
        mujoco.mj_step(model, data)
    assert data.time == pytest.approx(5.0, abs=model.opt.timestep)
    assert np.all(np.isfinite(data.qpos)) and np.all(np.isfinite(data.qvel))
    assert data.warning.number.tolist() == [0] * len(data.warning.number)


def test_model_options_and_names(car, params, mj):
    model, _ = car
    assert model.opt.integrator == mujoco.mjtIntegrator.mjINT_IMPLICITFAST
    assert model.opt.cone == mujoco.mjtCone.mjCONE_ELLIPTIC
    assert model.opt.timestep == mj.timestep_s
    for corner in mjmodel.CORNERS:
        for name, kind in ((mjmodel.suspension_joint(corner), mujoco.mjtJoint.mjJNT_SLIDE),
                           (mjmodel.steer_joint(corner), mujoco.mjtJoint.mjJNT_HINGE),
                           (mjmodel.spin_joint(corner), mujoco.mjtJoint.mjJNT_HINGE)):
            assert model.joint(name).type == kind
        # Radians: the steering stop is 0.26, not 0.26 degrees.
        assert model.joint(mjmodel.steer_joint(corner)).range.tolist() == pytest.approx(
            [-mj.steer_joint_limit_rad, mj.steer_joint_limit_rad])
        assert model.actuator(mjmodel.steer_actuator(corner)).ctrlrange.tolist() == pytest.approx(
            [-params.steer_max_rad, params.steer_max_rad])
        assert model.geom(mjmodel.wheel_geom(corner)).condim == 1
        # Unsprung mass per corner: knuckle + wheel.
        unsprung = model.body(mjmodel.knuckle_body(corner)).mass[0] + model.body(mjmodel.wheel_body(corner)).mass[0]
        assert unsprung == pytest.approx(params.unsprung_mass_kg)
    assert model.nkey == 1 and model.key(0).name == mjmodel.HOME_KEY


def test_total_mass_cog_and_yaw_inertia_match_table_3_1(car, params):
    model, data = car
    chassis = model.body(mjmodel.CHASSIS_BODY).id
    assert model.body_subtreemass[chassis] == pytest.approx(params.mass_kg, rel=1e-12)
    # CoG at the chassis frame origin (lf behind the front axle, lr ahead of the rear).
    cog = data.subtree_com[chassis]
    np.testing.assert_allclose(cog, data.xpos[chassis], atol=1e-9)
    front = data.xpos[model.body("FL_knuckle").id][0]
    rear = data.xpos[model.body("RL_knuckle").id][0]
    assert front - cog[0] == pytest.approx(params.lf_m, abs=1e-9)
    assert cog[0] - rear == pytest.approx(params.lr_m, abs=1e-9)
    # Yaw inertia of the whole car about the vertical through the CoG.
    jz = 0.0
    for b in range(1, model.nbody):
        rot = data.ximat[b].reshape(3, 3)
        inertia = rot @ np.diag(model.body_inertia[b]) @ rot.T
        offset = data.xipos[b] - cog
        jz += inertia[2, 2] + model.body_mass[b] * (offset[0] ** 2 + offset[1] ** 2)
    assert jz == pytest.approx(params.yaw_inertia_kgm2, rel=1e-9)


def test_home_keyframe_sits_at_ride_height(car, params):
    model, data = car
    assert data.xpos[model.body(mjmodel.CHASSIS_BODY).id][2] == pytest.approx(params.cog_height_m)
    wheel_z = data.xpos[model.body("FL_wheel").id][2]
    assert wheel_z == pytest.approx(params.wheel_radius_m)


def test_spring_preload_carries_the_static_corner_load(params, mj):
    for corner in mjmodel.corner_layouts(params, mj):
        sprung_load = corner.static_load_n - params.unsprung_mass_kg * params.gravity_mps2
        assert corner.spring_npm * corner.static_sag_m == pytest.approx(sprung_load, rel=1e-12)
    loads = [c.static_load_n for c in mjmodel.corner_layouts(params, mj)]
    assert sum(loads[:2]) / sum(loads) == pytest.approx(params.lr_m / params.wheelbase_m)


def test_unknown_and_inconsistent_mujoco_params_are_rejected(params, mj):
    data = dict(load_params_file()["mujoco"])
    data["tyre_stiffness"] = 1.0
    with pytest.raises(ParameterError, match=r"^mujoco\.tyre_stiffness: unknown parameter; accepted: timestep_s, "):
        MujocoParams.from_mapping(data)
    with pytest.raises(ParameterError, match=r"^mujoco\.wheel_mass_kg: knuckle_mass_kg \+ wheel_mass_kg must equal"):
        mjmodel.mass_layout(params, mj.replace(wheel_mass_kg=20.0))
    with pytest.raises(ParameterError, match=r"^mujoco\.contact_timeconst_s: must be >= 2 \* timestep_s"):
        mj.replace(contact_timeconst_s=0.001)
    # 25 kg corner on a 2.5 MN/m tyre: omega = 316 rad/s, omega dt = 1.58 at 5 ms.
    with pytest.raises(ParameterError, match=r"^mujoco\.tyre\.vertical_stiffness_npm: wheel-hop mode too stiff "
                                             r"for timestep_s \(omega dt = 1\.58 > 1\), got 2500000\.0$"):
        mj.replace(tyre=dataclasses.replace(mj.tyre, vertical_stiffness_npm=2.5e6))
    tyre = dict(load_params_file()["mujoco"]["tyre"])
    tyre["shape_factor"] = 2.5
    with pytest.raises(ParameterError, match=r"^mujoco\.tyre\.shape_factor: must be in \(1, 2\)"):
        MujocoParams.from_mapping({**load_params_file()["mujoco"], "tyre": tyre})
