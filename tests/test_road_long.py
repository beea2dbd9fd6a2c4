"""Long roads on MuJoCo (issue 10): adaptive wheel-surface sections, budgets, one-line errors.

* Wheel surface: sections as close as the surface's bending and twisting need (estimate
  0.03 mm); measured by ray casts over the whole test road at seven lateral offsets, within
  0.05 mm (the tolerance tests/test_road_mesh.py holds on the ramp); every profile knot is a
  section; a straight constant-grade road gets one section every 5 m.
* Budgets: a road beyond them is refused with one line saying what to change, before its
  arrays are built.
* A 20.6 km 3D road (22 superelevated curves, rolling grades) builds and runs on MuJoCo under
  1.5 GB peak memory (slow).
"""

from __future__ import annotations

import math
import resource
import subprocess
import sys
from pathlib import Path

import mujoco
import numpy as np
import pytest
import yaml

import rcvsim.road.budget as budget
from rcvsim.inputs.scenario import load_scenario
from rcvsim.paths.path import Arc, Clothoid, Straight, build_path
from rcvsim.pipeline.session import build_world
from rcvsim.road import PathProfileSurface, Road
from rcvsim.road.budget import RoadBudgetError
from rcvsim.road.collision import build_collision
from rcvsim.road.mjcf import (
    WHEEL_SURFACE_MAX_STATION_M,
    add_road_to_spec,
    visual_stations,
    wheel_surface_geomgroup,
    wheel_surface_offsets,
    wheel_surface_stations,
)

ROOT = Path(__file__).resolve().parent.parent
S_CURVE = [Straight(60.0), Clothoid(40.0, 1.0 / 60.0), Arc(60.0, 0.8), Clothoid(40.0, 0.0),
           Clothoid(40.0, -1.0 / 60.0), Arc(60.0, -0.8), Clothoid(40.0, 0.0), Straight(60.0)]
GRADE = [(0.0, 0.0), (60.0, 0.04), (200.0, -0.03), (330.0, 0.0)]
CROSS = [(0.0, 0.0), (60.0, 0.0), (100.0, 0.04), (148.0, 0.04), (228.0, -0.04), (276.0, -0.04), (316.0, 0.0)]


def _road(segments, grade, cross, spacing_m=0.05) -> Road:
    path = build_path(segments, spacing_m=spacing_m)
    return Road(path, PathProfileSurface(path=path, grade_profile=grade, cross_slope_profile=cross))


@pytest.fixture(scope="module")
def s_curve_road() -> Road:
    return _road(S_CURVE, GRADE, CROSS)


def _ray_errors(model, road, s_m, lateral_m) -> np.ndarray:
    data = mujoco.MjData(model)
    mujoco.mj_kinematics(model, data)
    path = road.centreline
    heading = np.asarray(path.heading_at(s_m)).reshape(-1)
    xy = np.asarray(path.point_at(s_m)).reshape(-1, 2) + lateral_m * np.stack([-np.sin(heading), np.cos(heading)], -1)
    truth = np.asarray(road.surface.height_m(xy[:, 0], xy[:, 1])).reshape(-1)
    top = 10.0 + float(np.max(truth))
    errors = np.full(len(s_m), np.nan)
    for k, (x, y) in enumerate(xy):
        distance = mujoco.mj_ray(model, data, np.array([x, y, top]), np.array([0.0, 0.0, -1.0]),
                                 wheel_surface_geomgroup(), 1, -1, None)
        if distance >= 0.0:
            errors[k] = top - distance - truth[k]
    return errors


def test_adaptive_wheel_surface_is_within_0_05_mm_everywhere(s_curve_road):
    spec = mujoco.MjSpec()
    add_road_to_spec(spec, s_curve_road, visual=False, wheel_surface=True)
    model = spec.compile()
    s_m = np.arange(0.0, s_curve_road.centreline.length_m, 0.013)
    worst = 0.0
    for lateral_m in (-4.9, -3.0, -1.1, 0.3, 0.75, 3.4, 4.9):
        errors = _ray_errors(model, s_curve_road, s_m, lateral_m)
        assert np.mean(np.isnan(errors)) < 0.01, lateral_m          # rays that fall on an edge
        worst = max(worst, float(np.nanmax(np.abs(errors))))
    assert worst < 5e-5
    # Fewer sections than the uniform 0.1 m the mesh had (3761 on this road).
    stations = wheel_surface_stations(s_curve_road)
    assert len(stations) < 0.5 * (s_curve_road.centreline.length_m + 9.0) / 0.1


def test_sections_follow_the_surface_not_the_length(s_curve_road):
    stations = wheel_surface_stations(s_curve_road)
    step = np.diff(stations)
    mid = 0.5 * (stations[1:] + stations[:-1])
    # Every profile knot is a section (a kink of the height off the centre line).
    for knot in s_curve_road.surface.breakpoints_s_m():
        assert np.min(np.abs(stations - knot)) < 1e-9
    # Cross-slope ramp (60-100 m, 0.001 1/m), twist-limited: the 1 m coarse steps split in 5
    # to 8; the constant cross slope on the arc (100-148 m) needs far fewer sections.
    ramp = step[(mid > 61.0) & (mid < 99.0)]
    assert 0.1 < np.min(ramp) and np.max(ramp) <= 0.2 + 1e-9
    assert np.median(step[(mid > 102.0) & (mid < 146.0)]) > 2 * np.median(ramp)
    # A straight road on a constant grade: one section every WHEEL_SURFACE_MAX_STATION_M.
    flat = _road([Straight(1000.0)], [(0.0, 0.03)], [(0.0, 0.02)], spacing_m=0.1)
    long_steps = np.diff(wheel_surface_stations(flat))
    assert np.max(long_steps) == pytest.approx(WHEEL_SURFACE_MAX_STATION_M)
    assert len(long_steps) < 1.1 * 1009.0 / WHEEL_SURFACE_MAX_STATION_M
    assert len(wheel_surface_offsets(flat)) == 13                   # 10 m across, <= 0.875 m apart


def test_visual_sections_follow_curves_in_plan(s_curve_road):
    stations = visual_stations(s_curve_road)
    step = np.diff(stations)
    mid = 0.5 * (stations[1:] + stations[:-1])
    # On the 60 m arcs a 2 cm chord sagitta allows sqrt(8 x 0.02 x 60) ~ 3.1 m, less the
    # widened outer edge; never finer than the 0.5 m the visual mesh had.
    arc = step[(mid > 102.0) & (mid < 145.0)]
    assert 0.5 <= np.min(step) and np.max(arc) < math.sqrt(8 * 0.02 * 60.0)


def test_budgets_refuse_with_one_line(s_curve_road, monkeypatch):
    monkeypatch.setattr(budget, "MAX_MESH_VERTICES", 10_000)
    import rcvsim.road.mjcf as mjcf
    monkeypatch.setattr(mjcf, "MAX_MESH_VERTICES", 10_000)
    n = len(wheel_surface_stations(s_curve_road))
    with pytest.raises(RoadBudgetError) as info:
        add_road_to_spec(mujoco.MjSpec(), s_curve_road, visual=False, wheel_surface=True)
    assert str(info.value) == (
        f"the road needs {13 * n:,} wheel-surface mesh vertices ({n:,} sections x 13 columns), above the "
        f"budget of 10,000; shorten the path, make its surface profile smoother (cross-slope ramps need "
        f"sections ~0.1 m apart) or use the bicycle plant")
    import rcvsim.road.collision as collision
    monkeypatch.setattr(collision, "MAX_PRISMS", 100)
    with pytest.raises(RoadBudgetError, match=r"^the road needs [\d,]+ collision prisms \([\d,]+ sections x 2 "
                                              r"strips\), above the budget of 100; shorten the path"):
        build_collision(s_curve_road)
    monkeypatch.setattr(collision, "MAX_COLLISION_CANDIDATES", 100)
    with pytest.raises(RoadBudgetError, match=r"^the road needs 386 prism-chain candidate sections "
                                              r"\(0\.4 km at 1 m\), above the budget of 100;"):
        build_collision(s_curve_road)


def test_a_scenario_beyond_a_budget_is_one_scenario_error(monkeypatch):
    import rcvsim.road.mjcf as mjcf
    monkeypatch.setattr(mjcf, "MAX_MESH_VERTICES", 1_000)
    from rcvsim.util.config import ScenarioError
    scenario = load_scenario("banked_sturn", overrides=["plant.mujoco.visual_road=false"])
    with pytest.raises(ScenarioError, match=r"^banked_sturn\.yaml: road: the road needs [\d,]+ wheel-surface mesh "
                                            r"vertices .*; shorten the path, .* or use the bicycle plant$"):
        build_world(scenario=scenario, controller="dynamic-4ws", plant="mujoco")


def test_a_road_wider_than_its_turns_is_one_scenario_error():
    from rcvsim.util.config import ScenarioError
    scenario = load_scenario("uturn", overrides=["road.width_m=40"])
    with pytest.raises(ScenarioError) as info:
        build_world(scenario=scenario, controller="dynamic-4ws", plant="mujoco")
    # The paved width is checked (and a too-wide shoulder narrowed) before any mesh is built;
    # the turn is one the car can drive, so the message says which width fits (issue 21).
    assert str(info.value) == (
        "--set road.width_m=40: road.width_m: half the paved width (20 m) must be less than the tightest turn "
        "radius of the path (18.45 m) minus 0.5 m; a paved width below 35.89 m fits")


def long_road_scenario(length_m: float) -> dict:
    """A 3D road of about length_m: straights (400-700 m) with 3 % crests, then clothoid-arc-
    clothoid curves (R 250-600 m, 0.6 rad) left and right, superelevated 5 % toward their
    centres, ramped from a 2 % cross fall over the clothoids."""
    segments, grade, cross = [], [[0.0, 0.0]], [[0.0, 0.02]]
    s, k = 0.0, 0
    radii = (300.0, 450.0, 250.0, 600.0, 350.0)
    while s < length_m:
        straight = 400.0 + 150.0 * (k % 3)
        segments.append({"type": "straight", "length_m": straight})
        rise = 0.03 if k % 2 == 0 else -0.03
        grade += [[s + 50.0, 0.0], [s + 150.0, rise], [s + straight - 100.0, rise], [s + straight, 0.0]]
        s += straight
        radius, sign, clothoid = radii[k % len(radii)], 1.0 if k % 2 == 0 else -1.0, 80.0
        arc = radius * 0.6
        cross += [[s - 10.0, 0.02 * sign], [s + clothoid, 0.05 * sign], [s + clothoid + arc, 0.05 * sign]]
        segments += [{"type": "clothoid", "length_m": clothoid, "curvature_end_1pm": sign / radius},
                     {"type": "arc", "radius_m": radius, "angle_rad": sign * 0.6},
                     {"type": "clothoid", "length_m": clothoid, "curvature_end_1pm": 0.0}]
        s += 2 * clothoid + arc
        cross += [[s + 10.0, -0.02 * sign]]
        k += 1
    return {"name": "long_road", "path": {"spacing_m": 0.01, "segments": segments},
            "surface": {"type": "profile", "grade": grade, "cross_slope": cross},
            "speed_mps": 13.89, "duration_s": 2.0,
            "controllers": {"dynamic-4ws": {"q": [1, 100, 100, 100, 10, 0.1], "r": [1, 1, 1],
                                            "steer_rate_max_radps": 0.12}}}


_MEASURE = """
import json, resource, sys
from rcvsim.inputs.scenario import load_scenario
from rcvsim.pipeline.session import build_world
world = build_world(scenario=load_scenario(sys.argv[1]), controller="dynamic-4ws", plant="mujoco")
model = world.plant._model
result = world.run()
print(json.dumps({"status": result.status, "steps": result.metrics["steps"],
                  "length_m": world.path.length_m, "mesh_vertices": int(model.nmeshvert),
                  "geoms": int(model.ngeom),
                  "peak_rss_mb": resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024}))
"""


@pytest.mark.slow
def test_a_20_km_3d_road_builds_and_runs_on_mujoco_under_1_5_gb(tmp_path):
    import json

    scenario = tmp_path / "long_road.yaml"
    scenario.write_text(yaml.safe_dump(long_road_scenario(20_000.0)))
    out = subprocess.run([sys.executable, "-c", _MEASURE, str(scenario)], cwd=ROOT, capture_output=True,
                         text=True, timeout=600, env={"OMP_NUM_THREADS": "1", "PATH": "/usr/bin:/bin"})
    assert out.returncode == 0, out.stderr[-2000:]
    measured = json.loads(out.stdout.strip().splitlines()[-1])
    assert measured["length_m"] > 20_000.0
    assert measured["status"] == "timeout" and measured["steps"] == 67
    assert measured["peak_rss_mb"] < 1500.0, measured
    assert resource.getrusage(resource.RUSAGE_CHILDREN).ru_maxrss / 1024 < 1500.0
