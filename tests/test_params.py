"""mpc.params: the positive-number checks of LagParams and load_vehicle_limits name their key
with one message, and load_vehicle_limits reads its file once."""

from __future__ import annotations

import math

import pytest
import yaml

import mpc.params
from mpc.params import DEFAULT_PARAMS_PATH, LagParams, ParameterError, load_vehicle_limits, load_vehicle_params

BAD_VALUES = [(True, "True"), ("0.03", "'0.03'"), (math.nan, "nan"), (math.inf, "inf"), (0.0, "0.0"),
              (-1, "-1"), (None, "None")]


def _params_file(tmp_path, **mujoco_changes):
    data = yaml.safe_load(DEFAULT_PARAMS_PATH.read_text())
    data["mujoco"].update(mujoco_changes)
    path = tmp_path / "params.yaml"
    path.write_text(yaml.safe_dump(data))
    return path


@pytest.mark.parametrize(("value", "shown"), BAD_VALUES)
def test_lag_params_name_the_file_key_of_a_bad_value(value, shown):
    message = f"mujoco.tyre.lateral_relaxation_length_m: must be a positive finite number, got {shown}"
    with pytest.raises(ParameterError) as raised:
        LagParams(steer_servo_time_constant_s=0.03, lateral_relaxation_length_m=value)
    assert str(raised.value) == message


@pytest.mark.parametrize("key", ["motor_torque_max_nm", "timestep_s"])
@pytest.mark.parametrize(("value", "shown"), BAD_VALUES)
def test_vehicle_limits_name_the_key_of_a_bad_value(tmp_path, key, value, shown):
    path = _params_file(tmp_path, **{key: value})
    with pytest.raises(ParameterError) as raised:
        load_vehicle_limits(path)
    assert str(raised.value) == f"mujoco.{key}: must be a positive finite number, got {shown}"


def test_vehicle_limits_report_a_missing_section(tmp_path):
    path = tmp_path / "params.yaml"
    path.write_text("mujoco: {motor_torque_max_nm: 300.0, timestep_s: 0.005}\n")
    with pytest.raises(ParameterError) as raised:
        load_vehicle_limits(path)
    assert str(raised.value) == f"{path}: missing section 'vehicle'"
    data = yaml.safe_load(DEFAULT_PARAMS_PATH.read_text())
    path.write_text(yaml.safe_dump({"vehicle": data["vehicle"]}))
    with pytest.raises(ParameterError) as raised:
        load_vehicle_limits(path)
    assert str(raised.value) == f"{path}: missing section 'mujoco'"


def test_vehicle_limits_read_the_file_once(monkeypatch):
    reads = []
    read = mpc.params.read_yaml_file

    def counting(path, **kwargs):
        reads.append(path)
        return read(path, **kwargs)

    monkeypatch.setattr(mpc.params, "read_yaml_file", counting)
    limits = load_vehicle_limits()
    assert len(reads) == 1
    vehicle = load_vehicle_params()
    assert (limits.steer_max_rad, limits.mass_kg, limits.wheel_radius_m) == (
        vehicle.steer_max_rad, vehicle.mass_kg, vehicle.wheel_radius_m)
    assert limits.motor_torque_max_nm == 300.0 and limits.physics_timestep_s == 0.005
