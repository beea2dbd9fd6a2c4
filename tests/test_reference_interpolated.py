"""The interpolated reference (mpc.reference, reference_step "interpolated", issue 22 item 3).

The compiled generator is checked against a plain-numpy implementation of the same
definitions; then what it is for: no speed and no position makes the reference jump, and in a
ramp through 5 m/s on an R 20 m arc (0.05 m path) the 2WS MPCs' front steering moves smoothly,
where eq 4.7's zeta = ceil(vx Ts / spacing) made it step by the rate limit.
"""

from __future__ import annotations

import math

import numpy as np
import pytest

from mpc.controller import ConfigError, MpcConfig
from mpc.reference import ReferenceGenerator, ReferencePath, start_chord_m
from mpc.types import VehicleState
from rcvsim.api import load_scenario
from rcvsim.pipeline.session import simulate

TS_S = 0.03
WHEELBASE_M = 1.9
HORIZON = 12


def _winding_path(*, spacing_m: float, speed_profile: bool) -> ReferencePath:
    """A 60 m path whose curvature varies smoothly (|kappa| <= 0.08 1/m), with a speed profile."""
    s = np.arange(0.0, 60.0 + spacing_m / 2, spacing_m)
    kappa = 0.08 * np.sin(s / 7.0) * np.cos(s / 3.0)
    heading = np.concatenate([[0.0], np.cumsum(0.5 * (kappa[1:] + kappa[:-1]) * spacing_m)])
    points = np.stack([np.concatenate([[0.0], np.cumsum(np.cos(heading[:-1]) * spacing_m)]),
                       np.concatenate([[0.0], np.cumsum(np.sin(heading[:-1]) * spacing_m)])], axis=-1)
    speed = accel = None
    if speed_profile:
        speed = 4.0 + 2.0 * np.sin(s / 11.0)
        accel = speed * np.gradient(speed, spacing_m)
    return ReferencePath.from_points(points, spacing_m=spacing_m, speed_mps=speed, accel_mps2=accel)


def _numpy_reference(path: ReferencePath, state: VehicleState, *, closest: int, differences: str,
                     speed_mps: float) -> tuple[np.ndarray, np.ndarray]:
    """(states (hp + 1, 6), steering (hp,)) of the interpolated reference, in plain numpy.

    Fractional positions s count points. s0: the car projected onto the segment ahead of its
    closest point, else onto the one behind. Rows at s0 + k vx Ts / spacing. Positions: linear
    between points, straight on outside. Tangent: the segment headings, each at its segment's
    middle, linear between (np.interp), constant outside. "horizon" heading: the tangent's mean
    over the chord [s, s + c], integrated exactly (trapezoids on a grid holding every knot);
    "path" heading: the per-point headings interpolated. Curvature: heading change over
    h = max(step, 1) points.
    """
    pts, sp = path.points_xy, path.spacing_m
    n, p = closest, np.array([state.x_m, state.y_m])
    s0 = float(n)
    ahead_seg, behind_seg = pts[min(n + 1, len(pts) - 1)] - pts[n], pts[n] - pts[max(n - 1, 0)]
    t_ahead = np.dot(p - pts[n], ahead_seg) / np.dot(ahead_seg, ahead_seg) if n + 1 < len(pts) else -1.0
    if t_ahead >= 0.0:
        s0 = n + min(t_ahead, 1.0)
    elif n >= 1:
        s0 = n - 1 + np.clip(np.dot(p - pts[n - 1], behind_seg) / np.dot(behind_seg, behind_seg), 0.0, 1.0)
    step = max(state.vx_mps, 0.0) * TS_S / sp
    s = s0 + step * np.arange(HORIZON + 1)
    index = np.arange(len(pts), dtype=float)
    seg = np.unwrap(np.arctan2(np.diff(pts[:, 1]), np.diff(pts[:, 0])))
    last = len(pts) - 1
    xy = np.stack([np.interp(s, index, pts[:, 0]), np.interp(s, index, pts[:, 1])], axis=-1)
    for where, origin, direction in ((s > last, last, seg[-1]), (s < 0.0, 0, seg[0])):
        xy[where] = pts[origin] + ((s[where] - origin) * sp)[:, None] * np.array([math.cos(direction),
                                                                                   math.sin(direction)])
    knots = np.arange(len(seg)) + 0.5

    def mean_tangent(a: float, width: float) -> float:
        grid = np.concatenate([[a], knots[(knots > a) & (knots < a + width)], [a + width]])
        return float(np.trapezoid(np.interp(grid, knots, seg), grid)) / width

    ahead = max(step, 1.0)
    if differences == "horizon":
        chord = max(step, start_chord_m(state.vx_mps) / sp, 1.0)
        heading = np.array([mean_tangent(a, chord) for a in s])
        heading_ahead = np.array([mean_tangent(a + ahead, chord) for a in s])
    else:
        heading, heading_ahead = np.interp(s, index, path.heading_rad), np.interp(s + ahead, index, path.heading_rad)
    curvature = (heading_ahead - heading) / (ahead * sp)
    vx = np.full(len(s), speed_mps) if path.speed_mps is None else np.interp(s, index, path.speed_mps)
    heading = heading + 2.0 * math.pi * round((state.yaw_rad - heading[0]) / (2.0 * math.pi))
    states = np.stack([vx, heading, xy[:, 0], xy[:, 1], 0.0 * vx, curvature * vx], axis=-1)
    return states, np.arctan(WHEELBASE_M * curvature[:-1])


@pytest.mark.parametrize("spacing_m", [0.05, 0.2])
@pytest.mark.parametrize("profile", [False, True])
@pytest.mark.parametrize("differences", ["horizon", "path"])
def test_the_compiled_reference_is_the_numpy_definition(differences, profile, spacing_m, rng):
    path = _winding_path(spacing_m=spacing_m, speed_profile=profile)
    for _ in range(40):
        gen = ReferenceGenerator(path, wheelbase_m=WHEELBASE_M, ts_s=TS_S, horizon=HORIZON, speed_mps=6.0,
                                 dynamic=True, four_wheel_steering=False, differences=differences)
        # Anywhere, the ends included (the horizon runs past the last point), off the path by
        # up to 0.5 m, any speed from rest (the start chord) to 25 m/s.
        k = int(rng.integers(0, len(path)))
        offset = rng.uniform(-0.5, 0.5, size=2)
        x, y = path.points_xy[k] + offset
        vx = float(rng.choice([0.0, 0.4, 1.3, 1.9, rng.uniform(2.0, 25.0)]))
        state = VehicleState(x_m=float(x), y_m=float(y), yaw_rad=float(path.heading_rad[k] + rng.uniform(-7, 7)),
                             vx_mps=vx)
        ref = gen.generate(state)
        states, steering = _numpy_reference(path, state, closest=ref.closest_index, differences=differences,
                                            speed_mps=6.0)
        # Same definitions, different order of operations: equal to rounding (positions of
        # ~60 m, headings integrated over up to 1200 points).
        np.testing.assert_allclose(ref.states, states, rtol=0.0, atol=1e-9)
        np.testing.assert_allclose(ref.inputs[:, 1], steering, rtol=0.0, atol=1e-9)
        assert ref.step_points == pytest.approx(vx * TS_S / spacing_m) and ref.zeta == 0


def _arc(radius_m: float, spacing_m: float) -> ReferencePath:
    theta = np.arange(0.0, 3.0, spacing_m / radius_m)
    return ReferencePath.from_points(radius_m * np.stack([np.sin(theta), 1.0 - np.cos(theta)], axis=-1),
                                     spacing_m=spacing_m)


@pytest.mark.parametrize("dynamic", [False, True])
def test_no_speed_and_no_position_makes_the_reference_jump(dynamic):
    """Through 5 m/s on a 0.05 m path (thesis: zeta 3 -> 4) and along a spacing: the references
    change by what the change of speed or position explains, the thesis's by a whole point."""
    path = _arc(20.0, 0.05)
    gens = {step: ReferenceGenerator(path, wheelbase_m=WHEELBASE_M, ts_s=TS_S, horizon=24, speed_mps=5.0,
                                     dynamic=dynamic, four_wheel_steering=False, step=step)
            for step in ("thesis", "interpolated")}

    def reference(step, *, s_m, vx):
        theta = s_m / 20.0
        return gens[step].generate(VehicleState(x_m=20.0 * math.sin(theta), y_m=20.0 * (1 - math.cos(theta)),
                                                yaw_rad=theta, vx_mps=vx))

    speeds = np.linspace(4.9, 5.1, 41)                 # 5 mm/s apart
    for step in ("interpolated", "thesis"):
        last_xy = np.array([reference(step, s_m=10.0, vx=v).states[-1, 2:4] for v in speeds])
        moved_m = np.max(np.hypot(*np.diff(last_xy, axis=0).T))
        # Row 24 lies 24 vx Ts ahead: 5 mm/s moves it 3.6 mm (the chord of the arc a little
        # less); zeta's step moves it 24 spacings, 1.2 m.
        if step == "interpolated":
            assert moved_m <= 24 * 0.005 * TS_S * (1.0 + 1e-9)
        else:
            assert moved_m >= 1.0
    positions = np.linspace(10.0, 10.1, 41)            # 2.5 mm apart, across two spacings
    row0 = np.array([reference("interpolated", s_m=s, vx=5.0).states[0, 2:4] for s in positions])
    np.testing.assert_allclose(np.hypot(*np.diff(row0, axis=0).T), 0.1 / 40, rtol=1e-3)


def test_reference_step_is_validated():
    with pytest.raises(ConfigError,
                       match=r"^controller.reference_step: unknown 'ceil'; accepted: thesis, interpolated$"):
        MpcConfig(q=(1, 1, 1, 1), r=(1, 1), reference_step="ceil")


def _ramp_steering(controller: str, reference_step: str) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """time, vx, front steering command of a start from rest to 8 m/s on an R 20 m arc."""
    scenario = load_scenario({
        "name": "arc_ramp", "description": "2 -> 8 m/s on an R 20 m arc, 0.05 m path",
        "path": {"spacing_m": 0.05, "segments": [{"type": "arc", "radius_m": 20.0, "angle_rad": 6.0}]},
        # ax <= 1 m/s^2: vx passes 2 m/s at ~2.2 s, 5 m/s at ~5.2 s and 8 m/s at ~8.3 s.
        "speed_mps": 8.0, "duration_s": 10.0, "mpc": {"ax_max_mps2": 1.0, "reference_step": reference_step}},
        source_name="arc_ramp")
    trace = simulate(scenario=scenario, controller=controller, plant="bicycle").trace
    return trace.column("time_s"), trace.column("vx_mps"), trace.column("cmd_steer_front_rad")


@pytest.mark.parametrize("controller", ["kinematic-2ws", "dynamic-2ws"])
def test_a_ramp_through_5_mps_moves_the_front_steering_smoothly(controller):
    t, vx, steer = _ramp_steering(controller, "interpolated")
    after = t[1:] >= 3.0
    assert vx[-1] > 7.5
    # Issue 22's acceptance: no step over 10 mrad after 3 s (measured 0.98 mrad kinematic-2ws,
    # 0.46 mrad dynamic-2ws with the default steady side slip, 0.27 without; the thesis's zeta
    # gave 24 mrad, the rate limit, at the crossings).
    assert 1e3 * np.max(np.abs(np.diff(steer))[after]) <= 10.0


def test_the_thesis_step_still_jumps_where_zeta_changes():
    """reference_step thesis is eq 4.7 as before: dynamic-2ws steps its steering by the rate
    limit (0.8 rad/s x 0.03 s) where zeta goes 2 -> 3 (3.33 m/s) and 3 -> 4 (5 m/s)."""
    t, vx, steer = _ramp_steering("dynamic-2ws", "thesis")
    jumps = np.abs(np.diff(steer)) >= 0.02
    crossing_speeds = vx[1:][jumps & (t[1:] >= 3.0)]
    assert len(crossing_speeds) and np.all(np.min(np.abs(crossing_speeds[:, None] - [10 / 3, 5.0]), axis=1) < 0.15)
