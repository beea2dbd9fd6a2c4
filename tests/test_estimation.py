"""The EKF of issue 15 (rcvsim.estimation): model Jacobians against finite differences, the
car's channels, latency by re-propagation, exactness without noise, dead reckoning through a
GNSS outage, the scenario keys and the consistency figures."""

from __future__ import annotations

import dataclasses
import math

import numpy as np
import pytest

from mpc.types import VehicleState
from rcvsim.estimation import model
from rcvsim.estimation.channels import CarSensors
from rcvsim.estimation.config import ChannelSpec, GnssSpec
from rcvsim.estimation.consistency import nees_band
from rcvsim.estimation.ekf import Ekf
from rcvsim.inputs.scenario import load_scenario
from rcvsim.loop.estimation import ESTIMATION_COLUMNS
from rcvsim.loop.trace import COLUMNS, read_trace_csv
from rcvsim.pipeline.session import simulate
from rcvsim.plants.mujoco.params import load_mujoco_params
from rcvsim.studies import noise_off
from rcvsim.util.config import ScenarioError

TS_S = 0.03
WHEELS = model.wheel_positions_m(lf_m=1.1, lr_m=0.9, track_width_m=1.5)
OUT_NAMES = model.STATE_NAMES[:6]
# Central differences with step 1e-6 on functions with O(1) second derivatives: ~1e-10 truncation.
JACOBIAN_TOLERANCE = 1e-7


def _state(seed: int = 3) -> np.ndarray:
    rng = np.random.default_rng(seed)
    s = rng.normal(0.0, 1.0, model.STATE_SIZE)
    s[model.VX] = 12.0 + s[model.VX]
    s[model.PSI] = 2.5                    # far from 0: sin and cos both matter
    s[model.K_W] = 0.01 * s[model.K_W]
    return s


def _numeric_jacobian(f, s: np.ndarray, *, step: float = 1e-6) -> np.ndarray:
    columns = []
    for i in range(len(s)):
        up, down = s.copy(), s.copy()
        up[i] += step
        down[i] -= step
        columns.append((np.atleast_1d(f(up)) - np.atleast_1d(f(down))) / (2.0 * step))
    return np.array(columns).T


@pytest.mark.parametrize("options", [{}, {"horizontal": (0.995, 0.998)},
                                     {"horizontal": (0.99, 0.997), "gyro_end_radps": 0.37},
                                     {"horizontal": (0.99, 0.997), "gyro_end_radps": 0.37, "midpoint": False},
                                     {"horizontal": (0.99, 0.997), "lead_s": 0.0025},
                                     {"horizontal": (0.99, 0.997), "gyro_end_radps": 0.37, "lead_s": 0.0025}])
def test_propagation_jacobian_matches_finite_differences(options):
    s = _state()
    kwargs = dict(ax_mps2=1.3, ay_mps2=-2.1, dt_s=0.05, **options)
    analytic = model.propagate_jacobian(s, **kwargs)
    numeric = _numeric_jacobian(lambda z: model.propagate(z, **kwargs), s)
    np.testing.assert_allclose(analytic, numeric, rtol=0.0, atol=JACOBIAN_TOLERANCE)


def test_input_jacobian_matches_finite_differences():
    s = _state(5)
    numeric = _numeric_jacobian(lambda u: model.propagate(s, ax_mps2=u[0], ay_mps2=u[1], dt_s=0.05),
                                np.array([0.7, -0.4]))
    np.testing.assert_allclose(model.input_jacobian(s, dt_s=0.05), numeric, rtol=0.0, atol=JACOBIAN_TOLERANCE)


@pytest.mark.parametrize("lead_s", [0.0, 0.0025])
def test_gyro_input_jacobian_matches_finite_differences(lead_s):
    s = _state(6)
    kwargs = dict(ax_mps2=0.7, ay_mps2=-0.4, dt_s=0.05, horizontal=(0.99, 0.98), lead_s=lead_s)
    numeric = _numeric_jacobian(lambda u: model.propagate(s, gyro_end_radps=u[0], **kwargs), np.array([0.21]))
    analytic = model.propagate_with_jacobians(s, gyro_end_radps=0.21, **kwargs)[2][:, 2:]
    np.testing.assert_allclose(analytic, numeric, rtol=0.0, atol=JACOBIAN_TOLERANCE)


def test_accelerometer_input_jacobian_with_the_integrator_lead_matches_finite_differences():
    s = _state(7)
    kwargs = dict(dt_s=0.05, horizontal=(0.99, 0.98), gyro_end_radps=0.21, lead_s=0.0025)
    numeric = _numeric_jacobian(lambda u: model.propagate(s, ax_mps2=u[0], ay_mps2=u[1], **kwargs),
                                np.array([0.7, -0.4]))
    analytic = model.propagate_with_jacobians(s, ax_mps2=0.7, ay_mps2=-0.4, **kwargs)[2][:, :2]
    np.testing.assert_allclose(analytic, numeric, rtol=0.0, atol=JACOBIAN_TOLERANCE)


def test_the_integrator_lead_gives_a_semi_implicit_euler_plant_s_pose():
    """A plant stepped by semi-implicit Euler sub-steps of h (each moves the pose with its end
    velocity and yaw rate: MuJoCo's) along a straight line with constant acceleration, and
    turning with constant yaw acceleration: the period's pose is the trapezoid plus h/2 times the
    change of the rates, exactly. propagate with lead_s = h/2 gives it to rounding (1e-12 on
    O(1) numbers); without the lead it is off by h/2 a T in x and h/2 alpha T in psi."""
    h, n = 0.005, 6
    period = n * h
    a, alpha = 2.0, 0.8
    psi, v, r = 0.0, 10.0, 0.1
    for _ in range(n):
        v, r = v + h * a, r + h * alpha
        psi += h * r
    s = np.zeros(model.STATE_SIZE)
    s[model.VX], s[model.R] = 10.0, 0.1
    lead = model.propagate(s, ax_mps2=a, ay_mps2=0.0, dt_s=period, gyro_end_radps=r, lead_s=0.5 * h)
    assert lead[model.PSI] == pytest.approx(psi, abs=1e-12)
    assert lead[model.VX] == pytest.approx(v, abs=1e-12)
    straight = s.copy()
    straight[model.R] = 0.0
    line = model.propagate(straight, ax_mps2=a, ay_mps2=0.0, dt_s=period, gyro_end_radps=0.0, lead_s=0.5 * h)
    x_line = sum(h * (10.0 + (i + 1) * h * a) for i in range(n))
    assert line[model.X] == pytest.approx(x_line, abs=1e-12)
    plain = model.propagate(straight, ax_mps2=a, ay_mps2=0.0, dt_s=period, gyro_end_radps=0.0)
    assert x_line - plain[model.X] == pytest.approx(0.5 * h * a * period, abs=1e-12)


@pytest.mark.parametrize("name", ["position", "heading", "world_velocity", "sloped_velocity", "gyro", "wheel"])
def test_measurement_jacobians_match_finite_differences(name):
    s = _state(11)
    if name == "wheel":
        def h_of(z):
            return model.wheel_speed(z, x_m=1.1, y_m=-0.75, steer_rad=0.2)
    elif name == "sloped_velocity":
        def h_of(z):
            return model.world_velocity(z, horizontal=(0.99, 0.995))
    else:
        h_of = getattr(model, name)
    analytic = h_of(s)[1]
    numeric = _numeric_jacobian(lambda z: h_of(z)[0], s)
    np.testing.assert_allclose(analytic, numeric, rtol=0.0, atol=JACOBIAN_TOLERANCE)


def test_the_model_propagates_a_steady_turn_along_its_circle():
    """A steady turn (constant speed and yaw rate, the accelerometer reading the centripetal
    r vx) stays on its circle: the midpoint rule's error is O(dt^3) per step, so over 100 steps
    of 0.03 s at 10 m/s and R 20 m the position is right within 1 mm."""
    vx, r = 10.0, 0.5
    s = np.zeros(model.STATE_SIZE)
    s[model.VX], s[model.R] = vx, r
    for _ in range(100):
        s = model.propagate(s, ax_mps2=0.0, ay_mps2=r * vx, dt_s=TS_S)
    psi = r * 100 * TS_S
    radius = vx / r
    assert s[model.PSI] == pytest.approx(psi, abs=1e-12)
    assert s[model.VX] == pytest.approx(vx, abs=1e-12) and s[model.VY] == pytest.approx(0.0, abs=1e-12)
    assert math.hypot(s[model.X] - radius * math.sin(psi), s[model.Y] - radius * (1 - math.cos(psi))) < 1e-3


def _truth(n: int) -> list[VehicleState]:
    """A car accelerating into a turn: every channel changes from step to step."""
    out = []
    x = y = psi = 0.0
    for k in range(n):
        t = k * TS_S
        vx, vy, r = 5.0 + 0.5 * t, 0.05 * math.sin(t), 0.2 * math.sin(0.5 * t)
        out.append(VehicleState(x_m=x, y_m=y, yaw_rad=psi, vx_mps=vx, vy_mps=vy, yaw_rate_radps=r))
        x += TS_S * (vx * math.cos(psi) - vy * math.sin(psi))
        y += TS_S * (vx * math.sin(psi) + vy * math.cos(psi))
        psi += TS_S * r
    return out


def _readings(channels: ChannelSpec, truth: list[VehicleState], *, seed: int = 4):
    sensors = CarSensors(channels, rng=np.random.default_rng(seed), ts_s=TS_S, wheel_positions_m=WHEELS,
                         wheel_radius_m=0.3)
    return sensors, [sensors.read(s, steer_front_rad=0.02, steer_rear_rad=0.0) for s in truth]


def test_channels_are_seeded_and_gnss_comes_at_its_rate_and_latency():
    channels = ChannelSpec(enabled=True, gnss=GnssSpec(rate_hz=10.0, latency_s=0.1))
    truth = _truth(100)
    sensors, first = _readings(channels, truth)
    _, again = _readings(channels, truth)
    _, other = _readings(channels, truth, seed=5)
    assert first == again and first != other
    assert sensors.latency_steps == 4                     # 0.1 s at 0.03 s: the fourth step after
    samples = [f.sample_step for r in first for f in r.fixes]
    delivered = [r.step for r in first for f in r.fixes]
    assert samples[0] == 0 and delivered[0] == 0          # the standing start's fix at once
    assert [d - s for s, d in zip(samples[1:], delivered[1:])] == [4] * (len(samples) - 1)
    # 10 Hz on a 0.03 s grid: epochs at the first step at or after each 0.1 s tick.
    assert samples[:6] == [0, 4, 7, 10, 14, 17]


def test_a_late_fix_gives_the_estimate_the_filter_would_have_had_on_time():
    """Buffer and re-propagate: a filter whose fixes arrive 3 steps late equals, once a fix has
    arrived and no newer one is pending, the filter that got every fix at its sample step."""
    truth = _truth(120)
    on_time = ChannelSpec(enabled=True, gnss=GnssSpec(latency_s=0.0))
    late = dataclasses.replace(on_time, gnss=GnssSpec(latency_s=3 * TS_S))
    sensors_a, readings_a = _readings(on_time, truth)
    sensors_b, readings_b = _readings(late, truth)
    ekf_a = Ekf(on_time, ts_s=TS_S, wheel_positions_m=WHEELS, latency_steps=sensors_a.latency_steps)
    ekf_b = Ekf(late, ts_s=TS_S, wheel_positions_m=WHEELS, latency_steps=sensors_b.latency_steps)
    samples = {f.sample_step for r in readings_a for f in r.fixes}
    compared = 0
    for ra, rb in zip(readings_a, readings_b):
        a, b = ekf_a.step(ra), ekf_b.step(rb)
        if not any(k in samples for k in range(ra.step - 2, ra.step + 1)):   # nothing in flight
            np.testing.assert_allclose(b.full_state, a.full_state, rtol=0.0, atol=1e-9)
            np.testing.assert_allclose(b.full_covariance, a.full_covariance, rtol=0.0, atol=1e-12)
            compared += 1
    assert compared >= 10 and ekf_b.stale_fixes == 0


def _run(overrides: list[str], *, duration_s: float):
    scenario = load_scenario("sturn_noisy", overrides=["estimator=ekf", f"duration_s={duration_s}", *overrides])
    return simulate(scenario=scenario, controller="dynamic-2ws", plant="bicycle")


def test_without_noise_the_estimate_is_the_truth():
    """Noise off, GNSS at every step without latency: each step's updates with exact channels
    (R floored at 1e-14) take the measurements whole, so the estimate equals the true state; the
    filter still predicts and updates every step."""
    result = _run(["noise.enabled=false", "noise.gnss.rate_hz=100", "noise.gnss.latency_s=0"], duration_s=8.0)
    trace = result.trace
    assert len(trace) == int(round(8.0 / TS_S))
    assert np.max(trace.column("vx_mps")) > 5.0           # the car is moving, not standing
    for name in OUT_NAMES:
        error = np.abs(trace.column(name) - trace.column(f"est_{name}"))
        assert np.max(error) < 1e-6, name


# One run's ε on MuJoCo spreads with the loop's chaos (rcvsim.studies.noise_off): over 32 runs
# with speed_mps perturbed by k 3e-14, 0.053-0.066 m without the EKF and 0.053-0.066 m with it, so
# one run against one run may differ by up to 0.066 / 0.053 = 1.25x whatever the filter does.
SINGLE_RUN_SPREAD = 1.3


@pytest.mark.parametrize("plant,overrides,ratio", [
    ("bicycle", (), 1.1),                                     # not chaotic: the 10 %
    ("mujoco", ("mpc.actuator_model=lag",), 1.1),             # not chaotic (every k the same ε)
    ("mujoco", (), SINGLE_RUN_SPREAD),                        # chaotic: the 10 % is the slow test's
])
def test_with_noise_off_and_the_default_gnss_the_filter_follows_the_car(plant, overrides, ratio):
    """Noise off, GNSS at its default 10 Hz with 0.1 s latency: the channels are exact but their
    models are not (one slip for four wheels), and a filter that took them as exact lost the car
    on MuJoCo (vx error rms 583 m/s, off the road at 9 s). Between fixes the filter dead-reckons
    4-7 steps; it moves the pose as the plant does (issue 23): the bicycle by one forward Euler
    step a period (before, a midpoint filter against the plant's Euler: ε 0.0026 -> 0.0081 m),
    the MuJoCo car by the trapezoid of its rates plus its integrator's lead (half a physics
    sub-step times the period's change of velocity and yaw rate; before, ε +12 % with the lag
    model, heading error rms 1.45e-4 rad and position 0.6 mm without it). Measured over these
    20 s: bicycle ε 0.002585 -> 0.002588 m (errors <= 5e-6 m/s, 3e-7 m); MuJoCo with the lag
    model 0.011369 -> 0.011490 m (+1.1 %; position error rms 6e-5 m, heading 2.2e-6 rad),
    without it heading 3.8e-5 rad, position 8.5e-5 m, vx 2.6e-4 m/s. The error bounds are 2.6x
    (heading) and 3.5x (position) above these and below what the filter gave without the lead."""
    runs = {}
    for estimator in ("none", "ekf"):
        scenario = load_scenario("sturn", overrides=[f"estimator={estimator}", "noise.enabled=false", "duration_s=20",
                                                     *overrides])
        runs[estimator] = simulate(scenario=scenario, controller="dynamic-4ws", plant=plant)
    ekf = runs["ekf"].metrics
    assert runs["ekf"].status == runs["none"].status == "timeout"      # on the road at 20 s, both
    assert ekf["est_rms_error_vx_mps"] < 0.001 and ekf["est_rms_error_vy_mps"] < 0.001
    assert ekf["est_rms_error_yaw_rad"] < 1e-4
    assert ekf["est_rms_error_x_m"] < 3e-4 and ekf["est_rms_error_y_m"] < 3e-4
    assert ekf["max_deviation_m"] <= ratio * runs["none"].metrics["max_deviation_m"]


def test_the_integrator_lead_is_what_the_mujoco_car_s_pose_does_over_a_period():
    """From the true state, one period of the filter's model against MuJoCo's next true state
    (noise off, the lag model's run, exact readings): measured 1.1e-4 / 1.0e-4 m and 5.3e-6 rad
    rms without the lead, 1.1e-5 / 5.8e-6 m and 7.6e-7 rad with the plant's (docs/estimation.md).
    Bounds: a factor ~3 from each side."""
    lead_s = 0.5 * load_mujoco_params().timestep_s          # MujocoPlant.integrator_lead_s
    without = noise_off.one_step_pose_errors(plant="mujoco", lead_s=0.0, overrides=("mpc.actuator_model=lag",))
    with_lead = noise_off.one_step_pose_errors(plant="mujoco", lead_s=lead_s, overrides=("mpc.actuator_model=lag",))
    assert min(without[:2]) > 3e-5 and without[2] > 2e-6
    assert max(with_lead[:2]) < 3e-5 and with_lead[2] < 2e-6


@pytest.mark.slow
def test_with_noise_off_the_ekf_s_mean_deviation_on_mujoco_is_within_ten_percent():
    """Issue 23: with noise off, ε with the EKF within 10 % of the run without it. On MuJoCo one
    run is a draw of the loop's chaos (SINGLE_RUN_SPREAD), so the means of 8 runs each, speed_mps
    perturbed by k 3e-14 (rcvsim.studies.noise_off), are compared. Measured (`python
    tools/noise_off_gap.py --runs 32`): without the EKF 0.0605 m mean, sd 0.0044; with it 0.0599,
    sd 0.0045; ratio 0.99 (before the integrator lead 1.06, the whole s-turn 1.10). The bound is
    the issue's 10 %: the ratio of two 8-run means spreads by ~4 % (one pair's ratio ~10 %), so a
    machine whose rounding draws other runs stays below it but for a ~3-sigma draw."""
    none = np.mean(noise_off.max_deviations(plant="mujoco", estimator="none", runs=8))
    with_ekf = np.mean(noise_off.max_deviations(plant="mujoco", estimator="ekf", runs=8))
    assert with_ekf <= 1.1 * none, (with_ekf, none)


def test_through_a_two_second_gnss_outage_the_filter_dead_reckons_and_its_covariance_grows(tmp_path):
    start, end = 4.0, 6.0
    result = _run([f"noise.gnss.outage={{start_s: {start}, duration_s: {end - start}}}"], duration_s=8.0)
    trace = result.trace
    assert result.status == "timeout" and len(trace) == int(round(8.0 / TS_S))   # the run went on
    t = trace.column("time_s")
    sample_t = trace.column("gnss_sample_time_s")
    assert not np.any((sample_t >= start) & (sample_t < end))
    sd_x = trace.column("est_sd_x_m")
    delivered = np.flatnonzero(np.isfinite(sample_t))
    last_before = delivered[sample_t[delivered] < start][-1]
    first_after = delivered[sample_t[delivered] >= end][0]
    blind = sd_x[last_before:first_after]                 # from the last fix to the next one
    assert np.all(np.diff(blind) > 0.0)                    # dead reckoning: P grows every step
    assert blind[-1] > 3.0 * blind[0]
    assert sd_x[first_after + 30] < 0.5 * blind[-1]        # and shrinks once fixes come back
    inside = (t >= start) & (t < end + 0.2)
    error = np.hypot(trace.column("x_m") - trace.column("est_x_m"), trace.column("y_m") - trace.column("est_y_m"))
    assert np.max(error[inside]) < 0.3
    assert result.metrics["max_deviation_m"] < 0.3
    # The estimator's columns travel with trace.csv.
    trace.write_csv(tmp_path / "trace.csv")
    back = read_trace_csv(tmp_path / "trace.csv")
    assert set(ESTIMATION_COLUMNS) <= set(back)
    np.testing.assert_allclose(back["est_sd_x_m"], sd_x, rtol=1e-8)


def test_without_an_estimator_the_trace_and_metrics_are_the_thesis_ones():
    scenario = load_scenario("sturn_noisy", overrides=["duration_s=1"])
    assert scenario.estimator == "none"
    result = simulate(scenario=scenario, controller="dynamic-2ws", plant="bicycle")
    assert result.trace.columns == COLUMNS
    assert "nees_mean" not in result.metrics


def test_estimation_metrics_of_a_noisy_run():
    result = _run([], duration_s=8.0)
    m = result.metrics
    assert m["estimator"] == "ekf" and m["nees_dof"] == 6
    assert m["nees_step_band"] == pytest.approx([1.2373, 14.4494], abs=1e-4)
    assert 0.0 < m["est_rms_error_yaw_rad"] < m["est_max_error_yaw_rad"]
    assert m["raw_heading_rms_error_rad"] == pytest.approx(0.018, rel=0.3)   # Table 4.1's sigma, ~80 fixes


def test_nees_band_is_the_chi_square_interval_of_the_mean():
    # chi2(0.025; 120) = 91.573, chi2(0.975; 120) = 152.211 (tables), over 20 samples of 6 dof.
    low, high = nees_band(dof=6, samples=20)
    assert low == pytest.approx(91.573 / 20, abs=1e-3) and high == pytest.approx(152.211 / 20, abs=1e-3)


@pytest.mark.parametrize("override,message", [
    ("estimator=kalman", "--set estimator=kalman: estimator: unknown 'kalman'; accepted: none, ekf"),
    ("noise.gnss.rate_hz=0", "--set noise.gnss.rate_hz=0: noise.gnss.rate_hz: must be > 0, got 0"),
    ("noise.gnss.latency_s=2", "--set noise.gnss.latency_s=2: noise.gnss.latency_s: must be <= 1 (a receiver's fix is "
                               "20-200 ms old; beyond 1 s a typo), got 2"),
    ("noise.imu.accel_sigma_mps2=-1", "--set noise.imu.accel_sigma_mps2=-1: noise.imu.accel_sigma_mps2: must be >= 0, "
                                      "got -1"),
    ("noise.gnss.outage=3", "--set noise.gnss.outage=3: noise.gnss.outage: expected {start_s, duration_s} or a list "
                            "of them"),
    ("noise.gnss.outage=[{start_s: 1}]", "--set noise.gnss.outage=[{start_s: 1}]: noise.gnss.outage[0].duration_s: "
                                         "missing"),
    ("noise.gnss.outage={start_s: 0, duration_s: 0.2}", "--set noise.gnss.outage={start_s: 0, duration_s: 0.2}: "
     "noise.gnss.outage.start_s: must be > 0: the filter starts from the first fix, at t = 0 (an outage from the "
     "start leaves it none), got 0"),
    ("noise.latency_s=0.1", "--set noise.latency_s=0.1: noise.latency_s: not used with estimator: ekf (its GNSS has "
                            "noise.gnss.latency_s); leave it 0"),
    ("noise.imu.gyro=1", "--set noise.imu.gyro=1: noise.imu.gyro: unknown key; accepted: model, "
                         "yaw_rate_sigma_radps, accel_sigma_mps2, yaw_rate_bias_sigma_radps, accel_bias_sigma_mps2, "
                         "yaw_rate_bias_walk_radps_per_sqrt_s, accel_bias_walk_mps2_per_sqrt_s, lever_arm_m"),
    ("noise.imu.model=exact", "--set noise.imu.model=exact: noise.imu.model: unknown 'exact'; accepted: ideal, real"),
])
def test_bad_estimation_settings_are_one_line_errors(override, message):
    with pytest.raises(ScenarioError) as info:
        load_scenario("sturn_noisy", overrides=["estimator=ekf", override])
    assert str(info.value) == message


def test_outage_windows_parse_as_one_or_a_list():
    one = load_scenario("sturn_noisy", overrides=["noise.gnss.outage={start_s: 3, duration_s: 2}"])
    two = load_scenario("sturn_noisy", overrides=["noise.gnss.outage=[{start_s: 3, duration_s: 2}, "
                                                  "{start_s: 10, duration_s: 0.5}]"])
    assert one.noise.channels.gnss.outages_s == ((3.0, 5.0),)
    assert two.noise.channels.gnss.outages_s == ((3.0, 5.0), (10.0, 10.5))
    assert two.noise.channels.gnss.in_outage(10.2) and not two.noise.channels.gnss.in_outage(5.0)


def test_ellipse_outline_is_the_covariance_contour():
    """Every outline point p satisfies p' P^-1 p = scale^2 (the contour of that Mahalanobis distance)."""
    from rcvsim.review.recording import covariance_ellipse_xy

    sd_x, sd_y, corr = 0.02, 0.05, -0.6
    outline = covariance_ellipse_xy(centre_xy=(3.0, -1.0), sd_x=sd_x, sd_y=sd_y, corr_xy=corr, scale=2.0)
    cov = np.array([[sd_x ** 2, corr * sd_x * sd_y], [corr * sd_x * sd_y, sd_y ** 2]])
    offsets = outline - np.array([3.0, -1.0])
    distances = np.einsum("ij,jk,ik->i", offsets, np.linalg.inv(cov), offsets)
    np.testing.assert_allclose(distances, 4.0, rtol=1e-9)
    np.testing.assert_allclose(outline[0], outline[-1], atol=1e-12)    # closed


def test_rerun_recording_carries_the_estimate_and_its_ellipse(tmp_path):
    rerun_chunk = pytest.importorskip("rerun.chunk")
    from mpc.params import load_vehicle_params
    from rcvsim.loop.world import make_path, make_road
    from rcvsim.review.recording import RerunRecorder, estimation_series_paths

    scenario = load_scenario("sturn_noisy", overrides=["estimator=ekf", "duration_s=2"])
    params = load_vehicle_params()
    road = make_road(scenario, make_path(scenario, params))
    recorder = RerunRecorder(road=road, params=params, path=tmp_path / "run.rrd", scenario_text="x",
                             estimation=True)
    result = simulate(scenario=scenario, controller="dynamic-2ws", plant="bicycle", observers=[recorder])
    written = recorder.finish(trace=result.trace, metrics=result.metrics)
    reader = rerun_chunk.RrdReader(str(written))
    entities = {chunk.entity_path for chunk in reader.stream()}
    expected = {"/world/estimate/position", "/world/estimate/covariance", "/world/gnss/fix",
                *(f"/{e}" for e in estimation_series_paths())}
    assert expected <= entities
    views = set()
    for chunk in reader.stream(store=reader.blueprints()[0]):
        batch = chunk.to_record_batch()
        if "ViewBlueprint:space_origin" in batch.schema.names:
            views.add(batch.column("ViewBlueprint:space_origin").to_pylist()[0][0])
    assert {"plots/estimation/yaw_rad", "plots/estimation/nees"} <= views


@pytest.mark.slow
def test_the_ekf_keeps_the_dynamic_mpc_on_the_noisy_s_turn_on_mujoco():
    """Seed 7 of sturn_noisy on the MuJoCo car with the lag-aware dynamic-2ws: raw measurements
    take it off the road, the EKF's estimate keeps it within 0.1 m, consistently (docs/estimation.md)."""
    runs = {}
    for estimator in ("none", "ekf"):
        scenario = load_scenario("sturn_noisy", overrides=[f"estimator={estimator}", "mpc.actuator_model=lag"])
        runs[estimator] = simulate(scenario=scenario, controller="dynamic-2ws", plant="mujoco", seed=7)
    assert runs["none"].status == "off_road"
    ekf = runs["ekf"].metrics
    assert runs["ekf"].status == "completed" and ekf["max_deviation_m"] < 0.1
    low, high = nees_band(dof=6, samples=1)
    assert low < ekf["nees_mean"] < high and ekf["nees_fraction_in_band"] > 0.85
    assert ekf["heading_error_ratio"] > 3.0


def test_a_gnss_faster_than_the_control_rate_is_said_not_silently_slowed():
    from rcvsim.inputs.scenario import load_scenario
    from rcvsim.pipeline.session import build_world

    def warnings(rate_hz: float, estimator: str = "ekf") -> list[str]:
        scenario = load_scenario("sturn_noisy", overrides=[f"estimator={estimator}", f"noise.gnss.rate_hz={rate_hz}"])
        return [w for w in build_world(scenario=scenario, controller="dynamic-4ws", plant="bicycle").warnings
                if "gnss" in w]

    assert warnings(50) == ["noise.gnss.rate_hz: 50 Hz is above the control rate (33.33 Hz); "
                            "the EKF fuses one fix a control period"]
    assert warnings(100 / 3) == [] and warnings(10) == []
    assert warnings(50, estimator="none") == []      # no EKF, no GNSS channel
