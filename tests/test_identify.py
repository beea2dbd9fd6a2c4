"""rcvsim.studies.identify: the fit recovers a changed bicycle plant, the model file loads into the MPCs,
a car's log goes through `identify` in one command, bad input is one line (issue 27)."""

from __future__ import annotations

import math

import numpy as np
import pytest
import yaml

from mpc.models import DynamicBicycle
from mpc.params import load_params_file, load_vehicle_params
from rcvsim.cli import main
from rcvsim.inputs.model_file import load_vehicle_model
from rcvsim.inputs.scenario import load_scenario
from rcvsim.studies.identify.command import identify
from rcvsim.studies.identify.fit import FIT_SPEED_MIN_MPS, fit_lateral, fit_resistance, simulate_lateral
from rcvsim.studies.identify.manoeuvres import Manoeuvre, load_manoeuvres, run_manoeuvres
from rcvsim.studies.identify.records import Record, read_record, write_log_csv

PARAMS = load_vehicle_params()
# The bicycle plant divides by m + mj (625 kg), the MPC's model by m (600 kg); the fit holds the
# model's mass, so the stiffnesses and Jz it finds are the plant's scaled by 600 / 625 (the same
# v̇y and ṙ: fit.py's docstring).
MASS_RATIO = PARAMS.mass_kg / PARAMS.thesis_mass_kg
# Short manoeuvres (fit) and one held out: enough to excite both axles at two speeds.
SHORT = (Manoeuvre(name="step", kind="step_steer", role="fit", speed_mps=10.0, duration_s=8.0, amplitude_rad=0.02,
                   period_s=2.0),
         Manoeuvre(name="sweep", kind="sine_sweep", role="fit", speed_mps=13.0, duration_s=10.0, amplitude_rad=0.012,
                   f0_hz=0.3, f1_hz=2.5),
         Manoeuvre(name="anti", kind="anti_phase", role="fit", speed_mps=9.0, duration_s=8.0, amplitude_rad=0.01,
                   f0_hz=0.3, f1_hz=2.0),
         Manoeuvre(name="multi", kind="multisine", role="check", speed_mps=11.0, duration_s=8.0, amplitude_rad=0.015))


# One Euler step a period: the same to rounding (numba's atan2 may differ from numpy's in the
# last bit). Several sub-steps (1.5 m/s): the fit holds the measured vx over a period's
# sub-steps, where DynamicBicycle.step lets its vx row move it (~0.3 % here), so 1e-2.
@pytest.mark.parametrize("base_speed_mps, rel", [(10.0, 1e-9), (1.5, 1e-2)])
def test_simulation_is_the_mpc_model(base_speed_mps, rel):
    """simulate_lateral steps vy, r as DynamicBicycle.step does, over 300 steps."""
    rng = np.random.default_rng(3)
    n = 300
    t = np.arange(n) * 0.03
    vx = base_speed_mps * (1.0 + 0.2 * np.sin(0.5 * t))
    df = 0.02 * np.sin(2.0 * t) + 0.005 * rng.standard_normal(n)
    dr = 0.01 * np.sin(3.0 * t)
    rec = Record(name="x", time_s=t, vx_mps=vx, yaw_rate_radps=np.full(n, 0.01), steer_front_rad=df,
                 steer_rear_rad=dr, ax_mps2=np.zeros(n), vy_mps=np.full(n, 0.02))
    vy, r, _ = simulate_lateral(rec, params=PARAMS)
    model = DynamicBicycle(params=PARAMS, four_wheel_steering=True)
    z = np.array([vx[0], 0.0, 0.0, 0.0, 0.02, 0.01])
    states = []
    for k in range(n):
        states.append(z.copy())
        z = model.step(z, np.array([0.0, df[k], dr[k]]), ts_s=0.03)
        z[0] = vx[(k + 1) % n]
    states = np.array(states)
    # Relative to each signal's largest value (both cross zero).
    assert np.max(np.abs(vy - states[:, 4])) <= rel * np.max(np.abs(states[:, 4]))
    assert np.max(np.abs(r - states[:, 5])) <= rel * np.max(np.abs(states[:, 5]))


@pytest.fixture(scope="module")
def changed_runs(tmp_path_factory):
    """The 'real car': the bicycle plant with Cf +30 %, Cr -30 %, Jz +30 %."""
    true = PARAMS.replace(cornering_stiffness_front_npr=1.3 * PARAMS.cornering_stiffness_front_npr,
                          cornering_stiffness_rear_npr=0.7 * PARAMS.cornering_stiffness_rear_npr,
                          yaw_inertia_kgm2=1.3 * PARAMS.yaw_inertia_kgm2)
    out = tmp_path_factory.mktemp("identify")
    return true, run_manoeuvres(SHORT, plant="bicycle", params=true, out_dir=out)


def test_bicycle_changed_by_30_percent_is_recovered_within_3_percent(changed_runs):
    true, runs = changed_runs
    records = [read_record(p) for p in runs["fit"]]
    fit = fit_lateral(records, params=PARAMS)
    # The roll-aware fit (fit_roll's default): the bicycle's traces record its roll, 0, so the roll
    # is not modelled and its parameters stay those of no roll.
    assert all(np.all(r.roll_rad == 0.0) for r in records) and not fit.rolls
    assert fit.values["roll_gradient_radpmps2"] == 0.0 and fit.values["roll_arm_m"] == 0.0
    for name in ("cornering_stiffness_front_npr", "cornering_stiffness_rear_npr", "yaw_inertia_kgm2"):
        expected = getattr(true, name) * MASS_RATIO
        # Acceptance is 3 %; the plant is the model (Euler at 0.03 s), so the fit is exact to
        # least_squares' tolerance (1e-12): 1e-6 leaves room for any machine's rounding.
        assert fit.values[name] == pytest.approx(expected, rel=1e-6), name
        assert fit.std[name] < 1e-3 * expected
    for name in ("steer_lag_front_s", "steer_lag_rear_s", "dead_time_front_s", "dead_time_rear_s",
                 "relaxation_length_m"):
        assert fit.values[name] == pytest.approx(0.0, abs=1e-6), name   # the bicycle has neither
    resistance = fit_resistance(records, params=PARAMS, lateral=fit)
    assert resistance.values["rolling_resistance_coeff"] == pytest.approx(true.rolling_resistance_coeff, rel=1e-6)
    assert resistance.values["drag_coefficient"] == pytest.approx(true.drag_coefficient * MASS_RATIO, rel=1e-6)


def test_the_two_stage_fit_recovers_the_changed_bicycle(changed_runs, tmp_path):
    """identify() as `--plant bicycle` runs it: Cf, Cr from the step steer alone, then the rest
    with them held (refine 1: the plant is the MPC's discrete model). Exact as the joint fit."""
    true, runs = changed_runs
    records = [read_record(p) for p in runs["fit"]]
    summary = identify(fit_records=records, check_records=[read_record(p) for p in runs["check"]], params=PARAMS,
                       out_dir=tmp_path / "m", command="test", refine=1,
                       quasi_steady_records=[r for r in records if r.name == "step"])
    lateral = summary["lateral"]
    for name in ("cornering_stiffness_front_npr", "cornering_stiffness_rear_npr", "yaw_inertia_kgm2"):
        # As above: the plant is the model, so exact to least_squares' tolerance.
        assert lateral.values[name] == pytest.approx(getattr(true, name) * MASS_RATIO, rel=1e-6), name
    assert lateral.values["cornering_stiffness_front_npr"] == summary["quasi_steady"].values[
        "cornering_stiffness_front_npr"]
    written = yaml.safe_load((tmp_path / "m" / "model.yaml").read_text())
    assert written["fit"]["stiffness_held_from_quasi_steady"] and written["fit"]["simulation_refine"] == 1


def test_the_other_sign_of_change_is_recovered(tmp_path):
    """Cf -30 %, Cr +30 %, Jz -30 %, with a 2WS-only fit (rear lag tied to the front's)."""
    true = PARAMS.replace(cornering_stiffness_front_npr=0.7 * PARAMS.cornering_stiffness_front_npr,
                          cornering_stiffness_rear_npr=1.3 * PARAMS.cornering_stiffness_rear_npr,
                          yaw_inertia_kgm2=0.7 * PARAMS.yaw_inertia_kgm2)
    runs = run_manoeuvres(SHORT[:2], plant="bicycle", params=true, out_dir=tmp_path)
    fit = fit_lateral([read_record(p) for p in runs["fit"]], params=PARAMS)
    assert fit.rear_tied
    for name in ("cornering_stiffness_front_npr", "cornering_stiffness_rear_npr", "yaw_inertia_kgm2"):
        assert fit.values[name] == pytest.approx(getattr(true, name) * MASS_RATIO, rel=1e-6), name


def test_a_car_log_goes_through_identify_in_one_command(changed_runs, tmp_path, capsys):
    """Runs exported to the log form without sideslip (the fit then uses r and ay) -> identify
    -> model.yaml that a scenario loads with --set mpc.model=."""
    _, runs = changed_runs
    logs = []
    for run in runs["fit"] + runs["check"]:
        path = tmp_path / f"{run.name}.csv"
        write_log_csv(read_record(run), path, sideslip=False)
        logs.append(str(path))
    out = tmp_path / "model"
    # --refine 1: this "car" is the bicycle plant, forward Euler at the control period, i.e. the
    # MPC's discrete model (a log of a continuous car takes the default).
    assert main(["identify", *logs[:-1], "--check", logs[-1], "--refine", "1", "--out", str(out)]) == 0
    model = load_vehicle_model(out / "model.yaml")
    assert (out / "report.md").is_file() and (out / "heldout.png").is_file()
    # Without vy, and with the bicycle's ay the Euler step's (one step off an accelerometer's),
    # the fit is close but not exact: within 10 % here.
    assert model.vehicle["cornering_stiffness_front_npr"] == pytest.approx(65000 * MASS_RATIO, rel=0.1)
    scenario = load_scenario("sturn", overrides=[f"mpc.model={out / 'model.yaml'}"])
    assert scenario.vehicle_model.vehicle == model.vehicle


def test_model_file_feeds_the_mpc_and_its_delay(tmp_path, changed_runs):
    _, runs = changed_runs
    out = tmp_path / "m"
    assert main(["identify", str(runs["fit"][0]), "--out", str(out)]) == 0   # one trace: split in time
    data = yaml.safe_load((out / "model.yaml").read_text())
    data["actuator"]["dead_time_front_s"] = 0.06
    (out / "model.yaml").write_text(yaml.safe_dump(data))
    scenario = load_scenario("sturn", overrides=[f"mpc.model={out / 'model.yaml'}", "mpc.delay_compensation=predict"])
    assert scenario.controller_config("dynamic-2ws").compensated_delay_s == pytest.approx(0.06)
    from rcvsim.loop.controllers import make_controller
    from rcvsim.loop.world import make_path

    controller = make_controller("dynamic-2ws", scenario=scenario, params=PARAMS, path=make_path(scenario, PARAMS))
    model = scenario.vehicle_model
    assert controller._model.params.cornering_stiffness_front_npr == model.vehicle["cornering_stiffness_front_npr"]


@pytest.mark.parametrize("content, message", [
    ("time_s,speed_mps\n0,1\n", "column 'yaw_rate_radps' missing"),
    ("time_s,speed_mps,yaw_rate_radps,lat_accel_mps2,steer_front_rad,steer_rear_rad,long_accel_mps2\n"
     + "".join(f"{k * 0.03},10,0,0,0,0,0\n" for k in range(60)).replace("0.03,10", "0.03,abc", 1),
     "row 3, column speed_mps: expected a number"),
    ("time_s,speed_mps,yaw_rate_radps,lat_accel_mps2,steer_front_rad,steer_rear_rad,long_accel_mps2\n"
     + "".join(f"{k * 0.03},10,0,0,{5 if k == 7 else 0},0,0\n" for k in range(60)),
     "row 9, column steer_front_rad: must be in [-1, 1]"),
    ("time_s,speed_mps,yaw_rate_radps,lat_accel_mps2,steer_front_rad,steer_rear_rad,long_accel_mps2\n"
     + "".join(f"{0.03 * (k if k != 5 else 3)},10,0,0,0,0,0\n" for k in range(60)),
     "time must increase strictly"),
    ("time_s,speed_mps,yaw_rate_radps,lat_accel_mps2,steer_front_rad,steer_rear_rad,long_accel_mps2\n0,1,0,0,0,0,0\n",
     "a fit needs at least 50"),
])
def test_bad_logs_are_one_line(tmp_path, capsys, content, message):
    path = tmp_path / "log.csv"
    path.write_text(content)
    assert main(["identify", str(path), "--out", str(tmp_path / "o")]) == 2
    err = capsys.readouterr().err
    assert message in err and err.count("\n") == 1, err
    assert not (tmp_path / "o").exists()


def test_refine_out_of_range_is_one_line(tmp_path, capsys):
    assert main(["identify", "--plant", "bicycle", "--refine", "0", "--out", str(tmp_path / "x")]) == 2
    err = capsys.readouterr().err
    assert "--refine" in err and "1..100" in err and err.count("\n") == 1


def test_continuous_refinement_converges_to_the_continuous_model():
    """refine 10 and 40 agree far better than 1 and 10: the refined simulation is the continuous
    model's (up to about a tenth of one Euler step's error), which the fit on a continuous car needs."""
    n = 400
    t = np.arange(n) * 0.03
    rec = Record(name="x", time_s=t, vx_mps=np.full(n, 10.0), yaw_rate_radps=np.zeros(n),
                 steer_front_rad=0.02 * np.sin(4.0 * t), steer_rear_rad=np.zeros(n), ax_mps2=np.zeros(n),
                 vy_mps=np.zeros(n))
    r = {k: simulate_lateral(rec, params=PARAMS, refine=k)[1] for k in (1, 10, 40)}
    assert np.max(np.abs(r[10] - r[40])) < 0.2 * np.max(np.abs(r[1] - r[40]))


def test_bad_manoeuvre_and_model_files_are_one_line(tmp_path, capsys):
    bad = tmp_path / "m.yaml"
    bad.write_text("manoeuvres:\n"
                   "  - {name: a, kind: zigzag, role: fit, speed_mps: 10, duration_s: 5, amplitude_rad: 0.01}\n")
    assert main(["identify", "--plant", "bicycle", "--manoeuvres", str(bad), "--out", str(tmp_path / "o")]) == 2
    assert "manoeuvres[0].kind: unknown 'zigzag'; accepted: step_steer" in capsys.readouterr().err
    model = tmp_path / "model.yaml"
    model.write_text("kind: rcvsim-vehicle-model\nversion: 1\nvehicle: {mass_kg: 600}\n")
    assert main(["run", "sturn", "--plant", "bicycle", "--set", f"mpc.model={model}"]) == 2
    err = capsys.readouterr().err
    assert "mpc.model" in err and "vehicle.cornering_stiffness_front_npr: missing" in err and err.count("\n") == 1


def test_the_default_manoeuvres_cover_the_issue_kinds():
    kinds = {m.kind for m in load_manoeuvres()}
    assert {"step_steer", "sine_sweep", "steer_ramp", "in_phase", "anti_phase"} <= kinds
    assert {m.role for m in load_manoeuvres()} == {"fit", "check"}


def tyre_reference_axle_stiffness_npr() -> tuple[float, float]:
    """The MuJoCo car's small-slip axle cornering stiffness at the static loads, from
    params.yaml alone: each wheel's C_alpha(Fz) = C0 sin(2 atan(Fz / (c2 Fz0))) / sin(2 atan(1 / c2))
    (rcvsim/plants/mujoco/tyre.py's docstring) with C0 = the axle's stiffness / 2 and Fz0 the
    wheel's static load m g (l_other / L) / 2, evaluated at Fz = Fz0, summed over the axle."""
    data = load_params_file()
    v, tyre = data["vehicle"], data["mujoco"]["tyre"]
    c2 = tyre["cornering_load_sensitivity"]
    out = []
    for stiffness, other in ((v["cornering_stiffness_front_npr"], v["lr_m"]),
                             (v["cornering_stiffness_rear_npr"], v["lf_m"])):
        fz0 = 0.5 * v["mass_kg"] * v["gravity_mps2"] * other / (v["lf_m"] + v["lr_m"])
        wheel = 0.5 * stiffness * math.sin(2 * math.atan(fz0 / (c2 * fz0))) / math.sin(2 * math.atan(1 / c2))
        out.append(2 * wheel)
    return out[0], out[1]


@pytest.fixture(scope="module")
def mujoco_identified(tmp_path_factory):
    """`identify --plant mujoco`'s output directory (run once for the slow tests)."""
    out = tmp_path_factory.mktemp("identify-mujoco") / "mj"
    assert main(["identify", "--plant", "mujoco", "--out", str(out)]) == 0
    return out


@pytest.mark.slow
def test_mujoco_identified_stiffness_matches_the_tyre_model(mujoco_identified):
    """Acceptance: the model file's Cf, Cr within 10 % of the tyre model's small-slip value at the
    static loads. They come from the fit's first stage (step steer and steering ramp: steady-state
    quantities); a joint fit over every manoeuvre put Cf ~20 % lower (docs/identify.md)."""
    data = yaml.safe_load((mujoco_identified / "model.yaml").read_text())
    vehicle, quasi = data["vehicle"], data["fit"]["quasi_steady"]
    front, rear = tyre_reference_axle_stiffness_npr()
    assert vehicle["cornering_stiffness_front_npr"] == pytest.approx(front, rel=0.10)
    assert vehicle["cornering_stiffness_rear_npr"] == pytest.approx(rear, rel=0.10)
    assert vehicle["cornering_stiffness_front_npr"] == quasi["cornering_stiffness_front_npr"]


# Acceptance: within 20 % (issue 27). Also asserted: the yaw-roll fit's Jz within 5 % of the
# MJCF's (the planar fit's is 17 % low; the yaw-roll fit's is within 1 % of it on the car as built
# and with its roll stiffened, docs/identify.md; 5 % leaves room for another machine's rounding).
LAG_TOLERANCE = 0.20
YAW_INERTIA_TOLERANCE = 0.05


@pytest.mark.slow
def test_mujoco_identified_steering_lag_matches_the_servo_and_relaxation(mujoco_identified):
    """Acceptance: the yaw-roll fit's steering lag at each fitted manoeuvre's speed, dead time d
    plus first-order lag tau plus the relaxation's sigma / vx (a delay d followed by a lag tau
    has the mean delay d + tau), within 20 % of the car's: its servo's time constant plus its
    tyre's relaxation length over the same speed (params.yaml's mujoco section). The planar fit's
    (roll_model.roll_less_equivalent) is not this: it also stands for the body's roll, +26 to
    +35 % (docs/identify.md)."""
    data = yaml.safe_load((mujoco_identified / "model.yaml").read_text())
    roll = data["roll_model"]["physical"]
    mujoco = load_params_file()["mujoco"]
    servo_s, sigma_m = mujoco["steer_servo_time_constant_s"], mujoco["tyre"]["lateral_relaxation_length_m"]
    for name in data["fit"]["fitted"]:
        record = read_record(mujoco_identified / "runs" / name)
        vx = float(np.mean(record.vx_mps[record.vx_mps >= FIT_SPEED_MIN_MPS]))
        identified = roll["dead_time_front_s"] + roll["steer_lag_front_s"] + roll["relaxation_length_m"] / vx
        assert identified == pytest.approx(servo_s + sigma_m / vx, rel=LAG_TOLERANCE), name
    assert roll["yaw_inertia_kgm2"] == pytest.approx(PARAMS.yaw_inertia_kgm2, rel=YAW_INERTIA_TOLERANCE)
