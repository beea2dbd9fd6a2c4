"""rcvsim.studies.identify.yaw_roll and the roll-aware fit: the compiled loop against a plain
Python reference, a yaw-roll "car" recovered by the fit (from its roll angle, and from a gyro's
roll rate), the physical roll values, and the roll's inputs' one-line errors (issue 27)."""

from __future__ import annotations

import math

import numpy as np
import pytest

from mpc.params import load_vehicle_params
from rcvsim.cli import main
from rcvsim.inputs.model_file import load_vehicle_model, write_vehicle_model
from rcvsim.studies.identify.fit import FIT_NAMES, fit_lateral, predicted
from rcvsim.studies.identify.records import Record
from rcvsim.studies.identify.yaw_roll import ROLL_STEP_MAX, physical_roll, simulate

PARAMS = load_vehicle_params()
# A rolling car: the MuJoCo car's planar values and roll as the yaw-roll fit found them, rounded.
TRUE = dict(zip(FIT_NAMES, (49000.0, 50000.0, 1181.0, 0.025, 0.028, 0.005, 0.0, 0.37,
                            0.5, 2.9, 0.19, 0.0034)))


def reference(t, vx, df, dr, *, m, cf, cr, lf, lr, jz, vy, r, sigma, refine, arm, omega, zeta, gradient):
    """The yaw_roll module docstring's equations by plain Python Euler, state by state; the same
    sub-step rule as the kernel (the planar count, and omega h <= ROLL_STEP_MAX)."""
    phi = p = 0.0
    a_f = math.atan2(vy + lf * r, vx[0]) - df[0]
    a_r = math.atan2(vy - lr * r, vx[0]) - dr[0]
    out = []
    for k in range(len(t)):
        out.append((vy, r, phi, p))
        if k == len(t) - 1:
            break
        dt = t[k + 1] - t[k]
        lateral_tau = min(m * vx[k] / (cf + cr), jz * vx[k] / (cf * lf ** 2 + cr * lr ** 2))
        n = max(max(math.ceil(dt / lateral_tau - 1e-9), 1) * refine, math.ceil(dt * omega / ROLL_STEP_MAX - 1e-9))
        h = dt / n
        for _ in range(n):
            k_f = math.atan2(vy + lf * r + arm * p, vx[k]) - df[k]
            k_r = math.atan2(vy - lr * r + arm * p, vx[k]) - dr[k]
            x = h * vx[k] / sigma
            mean, decay = (1 - math.exp(-x)) / x, math.exp(-x)
            f_f = -cf * (k_f + mean * (a_f - k_f))
            f_r = -cr * (k_r + mean * (a_r - k_r))
            a_f, a_r = k_f + decay * (a_f - k_f), k_r + decay * (a_r - k_r)
            ay = (f_f * math.cos(df[k]) + f_r * math.cos(dr[k])) / m
            r_dot = (lf * f_f * math.cos(df[k]) - lr * f_r * math.cos(dr[k])) / jz
            p_dot = omega ** 2 * (gradient * ay - phi) - 2 * zeta * omega * p
            vy, r, phi, p = vy + h * (ay - vx[k] * r), r + h * r_dot, phi + h * p, p + h * p_dot
    return np.array(out)


def test_the_compiled_loop_is_the_reference():
    """Rolling, relaxed, 4WS, 300 samples at refine 10. Tolerance: the two take atan2 and exp from
    different libraries (numba's, Python's math), which may differ in the last bit; over ~3000
    Euler sub-steps of a damped system that stays far below 1e-9 of each signal's largest value."""
    n = 300
    t = np.arange(n) * 0.03
    vx = 11.0 + np.sin(0.4 * t)
    df = 0.02 * np.sin(2.0 * t)
    dr = 0.01 * np.sin(3.1 * t)
    outs = [np.empty(n) for _ in range(5)]
    omega = 2 * math.pi * TRUE["roll_frequency_hz"]
    simulate(t, vx, df, dr, np.cos(df), np.cos(dr), PARAMS.mass_kg, 49000.0, 50000.0, PARAMS.lf_m, PARAMS.lr_m,
             1181.0, 0.0, 0.0, 0.37, 10, 0.5, omega, 0.19, 0.0034, 0.0, 0.0, *outs)
    ref = reference(t, vx, df, dr, m=PARAMS.mass_kg, cf=49000.0, cr=50000.0, lf=PARAMS.lf_m, lr=PARAMS.lr_m,
                    jz=1181.0, vy=0.0, r=0.0, sigma=0.37, refine=10, arm=0.5, omega=omega, zeta=0.19,
                    gradient=0.0034)
    for column, got in enumerate((outs[0], outs[1], outs[3], outs[4])):
        assert np.max(np.abs(got - ref[:, column])) <= 1e-9 * np.max(np.abs(ref[:, column]))
    assert np.max(np.abs(outs[3])) > 1e-3     # it did roll


def _rolling_car_records(*, roll_rate_only: bool = False) -> list[Record]:
    """Traces of the yaw-roll model itself at TRUE (refine 10, the fit's continuous model): a step
    steer, a 2WS sweep and a 4WS sweep, as identify's manoeuvres excite the car."""
    records = []
    for name, speed, front, rear in (
            ("step", 10.0, lambda t: 0.02 * (t > 1.0) - 0.02 * (t > 4.0), lambda t: 0.0 * t),
            ("sweep", 13.0, lambda t: 0.012 * np.sin(2 * np.pi * (0.2 * t + 0.1 * t ** 2)), lambda t: 0.0 * t),
            ("anti", 9.0, lambda t: 0.01 * np.sin(2 * np.pi * (0.3 * t + 0.08 * t ** 2)),
             lambda t: -0.01 * np.sin(2 * np.pi * (0.3 * t + 0.08 * t ** 2)))):
        t = np.arange(400) * 0.03
        n = len(t)
        bare = Record(name=name, time_s=t, vx_mps=np.full(n, speed), yaw_rate_radps=np.zeros(n),
                      steer_front_rad=front(t), steer_rear_rad=rear(t), ax_mps2=np.zeros(n), vy_mps=np.zeros(n),
                      ay_mps2=np.zeros(n), roll_rad=np.zeros(n))
        out = predicted(bare, params=PARAMS, theta=list(TRUE.values()), refine=10)
        roll = {"roll_rate_radps": out["roll_rate_radps"]} if roll_rate_only else {"roll_rad": out["roll_rad"]}
        records.append(Record(name=name, time_s=t, vx_mps=bare.vx_mps, yaw_rate_radps=out["yaw_rate_radps"],
                              steer_front_rad=bare.steer_front_rad, steer_rear_rad=bare.steer_rear_rad,
                              ax_mps2=bare.ax_mps2, vy_mps=out["vy_mps"], ay_mps2=out["ay_mps2"], **roll))
    return records


@pytest.mark.parametrize("roll_rate_only", [False, True])
def test_a_rolling_car_is_recovered(roll_rate_only):
    """Every parameter, roll included, from the car's own traces with Cf, Cr held as identify's
    stage 1 gives them. The car is the model, so the fit is exact to least_squares' tolerance;
    1e-4 leaves room for the rounding of ~10^5 residuals on any machine (acceptance is 3 %)."""
    records = _rolling_car_records(roll_rate_only=roll_rate_only)
    held = {n: TRUE[n] for n in FIT_NAMES[:2]}
    fit = fit_lateral(records, params=PARAMS, refine=10, held=held)
    assert fit.rolls
    for name, value in TRUE.items():
        if value == 0.0:
            assert fit.values[name] == pytest.approx(0.0, abs=1e-6), name
        else:
            assert fit.values[name] == pytest.approx(value, rel=1e-4), name
    planar = fit_lateral(records, params=PARAMS, refine=10, held=held, fit_roll=False)
    assert not planar.rolls and planar.values["roll_gradient_radpmps2"] == 0.0
    # Without roll the planar fit makes up for it with lag: what the yaw-roll model is for.
    assert planar.values["steer_lag_front_s"] + planar.values["dead_time_front_s"] > 0.035


def test_a_log_from_rest_with_a_noisy_gyro_stays_at_rest():
    """A car log starts at rest (vx 0) with a gyro's noise on the roll rate: the model starts
    without roll there (fit.predicted), else h p / vx would be a ±90° slip angle at once."""
    t = np.arange(400) * 0.03
    n = len(t)
    vx = np.minimum(1.5 * t, 10.0)
    rate = 1e-6 * np.random.default_rng(5).standard_normal(n)
    rec = Record(name="log", time_s=t, vx_mps=vx, yaw_rate_radps=np.zeros(n), steer_front_rad=0.02 * (t > 8.0),
                 steer_rear_rad=np.zeros(n), ax_mps2=np.zeros(n), ay_mps2=np.zeros(n), roll_rate_radps=rate)
    out = predicted(rec, params=PARAMS, theta=list(TRUE.values()), refine=10)
    assert np.all(out["vy_mps"][t <= 8.0] == 0.0) and np.all(out["roll_rad"][t <= 8.0] == 0.0)
    # After the 0.02 rad step at 10 m/s: the steady lateral acceleration is ~2 m/s^2, vy a few cm/s.
    assert np.max(np.abs(out["vy_mps"])) < 0.2 and 0.5 < np.max(out["ay_mps2"]) < 5.0


def test_physical_roll_inverts_the_ratios():
    """k, c, Jx of a car -> (f, zeta, G) by their definitions -> back."""
    m, g, h, k, c, jx = PARAMS.mass_kg, PARAMS.gravity_mps2, 0.45, 100000.0, 2000.0, 300.0
    net = k - m * g * h
    omega = math.sqrt(net / jx)
    got = physical_roll(roll_arm_m=h, roll_frequency_hz=omega / (2 * math.pi), roll_damping_ratio=c / (2 * omega * jx),
                        roll_gradient_radpmps2=m * h / net, mass_kg=m, gravity_mps2=g)
    assert got == pytest.approx({"roll_stiffness_nmprad": k, "roll_damping_nmsprad": c, "roll_inertia_kgm2": jx},
                                rel=1e-12)
    assert physical_roll(roll_arm_m=h, roll_frequency_hz=1.0, roll_damping_ratio=0.5, roll_gradient_radpmps2=0.0,
                         mass_kg=m, gravity_mps2=g) == {}


def test_a_bad_roll_rate_column_is_one_line(tmp_path, capsys):
    header = ("time_s,speed_mps,yaw_rate_radps,lat_accel_mps2,steer_front_rad,steer_rear_rad,long_accel_mps2,"
              "roll_rate_radps\n")
    path = tmp_path / "log.csv"
    path.write_text(header + "".join(f"{k * 0.03},10,0,0,0,0,0,{9 if k == 4 else 0}\n" for k in range(60)))
    assert main(["identify", str(path), "--out", str(tmp_path / "o")]) == 2
    err = capsys.readouterr().err
    assert "row 6, column roll_rate_radps: must be in [-5, 5]" in err and err.count("\n") == 1, err


def test_a_bad_roll_model_section_is_one_line(tmp_path, capsys):
    model = tmp_path / "model.yaml"
    model.write_text("kind: rcvsim-vehicle-model\nversion: 1\n"
                     "vehicle: {mass_kg: 600, cornering_stiffness_front_npr: 5e4, cornering_stiffness_rear_npr: 5e4,"
                     " yaw_inertia_kgm2: 1181}\n"
                     "actuator: {steer_lag_front_s: 0.05, steer_lag_rear_s: 0.05, dead_time_front_s: 0,"
                     " dead_time_rear_s: 0, relaxation_length_m: 0.4}\n"
                     "roll_model: {roll_camber: 1}\n")
    assert main(["run", "sturn", "--plant", "bicycle", "--set", f"mpc.model={model}"]) == 2
    err = capsys.readouterr().err
    assert "mpc.model" in err and "roll_model" in err and "roll_camber" in err and err.count("\n") == 1, err


def test_the_roll_model_section_round_trips_and_old_files_load(tmp_path):
    """write_vehicle_model's roll_model is what load_vehicle_model reads; a file without it (as
    written before it existed) loads with roll_model None."""
    sets = {"cornering_stiffness_front_npr": 49000.0, "cornering_stiffness_rear_npr": 50000.0,
            "yaw_inertia_kgm2": 1181.0, "steer_lag_front_s": 0.025, "steer_lag_rear_s": 0.028,
            "dead_time_front_s": 0.005, "dead_time_rear_s": 0.0, "relaxation_length_m": 0.37}
    section = {"mpc_values": "physical", "physical": sets, "roll_less_equivalent": {**sets, "yaw_inertia_kgm2": 986.0},
               "roll": {"roll_arm_m": 0.5, "roll_frequency_hz": 2.9, "roll_damping_ratio": 0.19,
                        "roll_gradient_radpmps2": 0.0034}}
    vehicle = {"mass_kg": 600.0, "cornering_stiffness_front_npr": 49000.0, "cornering_stiffness_rear_npr": 50000.0,
               "yaw_inertia_kgm2": 1181.0}
    actuator = {k: v for k, v in sets.items() if k not in vehicle}
    for name, roll in (("new", section), ("old", None)):
        path = tmp_path / f"{name}.yaml"
        write_vehicle_model(path, vehicle=vehicle, actuator=actuator, prediction_substeps=10, uncertainty={}, fit={},
                            roll_model=roll)
        model = load_vehicle_model(path)
        if roll is None:
            assert model.roll_model is None
        else:
            assert model.roll_model.mpc_values == "physical" and model.roll_model.roll == section["roll"]
            assert model.roll_model.roll_less_equivalent["yaw_inertia_kgm2"] == 986.0
