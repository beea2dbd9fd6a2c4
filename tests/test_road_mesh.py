"""Road meshes: visual ribbon on the surface, MuJoCo collision geometry and the MjSpec hook-up.

References and tolerances:
* visual vertices are evaluated with surface.height_m itself: on the surface within 1e-9 m;
* prism-chain collision vs the true surface, by mj_ray from above at random road points:
  within 3 mm (the adaptive build targets 2 mm); a tilted plane is exact (1e-9 m);
* a 4-footed body resting on the road: each sphere foot's centre at h(x, y) + r / n_z within
  3 mm (contact penetration ~1 mm + collision error), its up axis along the surface normal
  within 5 mrad.
"""

from __future__ import annotations

import math
import time

import mujoco
import numpy as np
import pytest
import trimesh

from rcvsim.paths.path import Arc, Clothoid, Straight, build_path
from rcvsim.road import FlatSurface, InclinedPlane, PathProfileSurface, Road
from rcvsim.road.collision import (
    PlaneCollision,
    PrismChainCollision,
    RoadCollisionError,
    build_collision,
)
from rcvsim.road.mesh import RoadMeshError, build_road_mesh, export_road_mesh, run_off_m
from rcvsim.road.mjcf import (
    ROAD_COLLISION_GROUP,
    ROAD_VISUAL_GROUP,
    ROAD_WHEEL_SURFACE_GROUP,
    RoadSpecError,
    add_road_to_spec,
    collision_geomgroup,
    measure_collision_error,
    wheel_surface_geomgroup,
)

# s-curve: straight, clothoid into a left arc, reversing clothoids, right arc, out, straight.
S_CURVE = [
    Straight(60.0),
    Clothoid(40.0, 1.0 / 60.0),
    Arc(60.0, 0.8),
    Clothoid(40.0, 0.0),
    Clothoid(40.0, -1.0 / 60.0),
    Arc(60.0, -0.8),
    Clothoid(40.0, 0.0),
    Straight(60.0),
]
GRADE = [(0.0, 0.0), (60.0, 0.04), (200.0, -0.03), (330.0, 0.0)]
# Superelevation: positive (falls left) in the left curve, negative in the right one.
CROSS = [(0.0, 0.0), (60.0, 0.0), (100.0, 0.04), (148.0, 0.04), (228.0, -0.04), (276.0, -0.04), (316.0, 0.0)]


def _profile_road(segments=S_CURVE, *, grade=GRADE, cross=CROSS) -> Road:
    path = build_path(segments, spacing_m=0.05)
    surface = PathProfileSurface(path=path, grade_profile=grade, cross_slope_profile=cross)
    return Road(path, surface)


@pytest.fixture(scope="module")
def profile_road() -> Road:
    return _profile_road()


@pytest.fixture(scope="module")
def incline_road() -> Road:
    path = build_path([Straight(30.0), Arc(18.45, math.pi), Straight(30.0)], spacing_m=0.05)
    return Road(path, InclinedPlane(grade=0.10, downhill_heading_rad=0.3))


def _compiled(road: Road, **kwargs) -> mujoco.MjModel:
    spec = mujoco.MjSpec()
    add_road_to_spec(spec, road, **kwargs)
    return spec.compile()


# ---- visual mesh --------------------------------------------------------------------------


@pytest.mark.parametrize("road_name", ["profile_road", "incline_road"])
def test_visual_vertices_lie_on_surface(road_name, request):
    road = request.getfixturevalue(road_name)
    mesh = build_road_mesh(road)
    v = mesh.vertices
    assert np.max(np.abs(v[:, 2] - road.surface.height_m(v[:, 0], v[:, 1]))) <= 1e-9
    # Faces wound counter-clockwise seen from above, none degenerate.
    assert np.all(mesh.face_normals[:, 2] > 0.9)
    assert mesh.visual.vertex_colors.shape == (v.shape[0], 4)
    assert len({tuple(c) for c in mesh.visual.vertex_colors[:, :3]}) == 3  # asphalt, paint, shoulder


def test_visual_mesh_spans_paved_width_and_shoulders(profile_road):
    road = profile_road
    for include, half in ((True, 3.5 + 1.5), (False, 3.5)):
        mesh = build_road_mesh(road, station_m=1.0, include_shoulders=include)
        s, lateral = road.centreline.frenet_many(mesh.vertices[:, :2])
        # Curvilinear coordinates vs interpolated heading differ by well under a millimetre.
        assert np.max(np.abs(lateral)) == pytest.approx(half, abs=1e-3)
        # The surface continues straight past both ends by the run-off (shoulder + overhang).
        assert s.min() == pytest.approx(-run_off_m(road), abs=1e-6)
        assert s.max() == pytest.approx(road.centreline.length_m + run_off_m(road), abs=1e-6)


def test_two_km_road_mesh_builds_fast():
    path = build_path([Straight(500.0), Arc(100.0, math.pi), Straight(500.0), Arc(200.0, -1.0), Straight(500.0)])
    road = Road(path, FlatSurface())
    start = time.perf_counter()
    mesh = build_road_mesh(road)
    elapsed_s = time.perf_counter() - start
    assert path.length_m > 2000.0
    assert mesh.faces.shape[0] > 100_000
    assert elapsed_s < 2.0  # measured ~0.02 s; the surface evaluation dominates on profiles


@pytest.mark.parametrize("suffix", [".obj", ".ply", ".stl", ".glb"])
def test_export_round_trip(profile_road, tmp_path, suffix):
    mesh = build_road_mesh(profile_road, station_m=2.0)
    written = export_road_mesh(mesh, tmp_path / "sub" / f"road{suffix}")
    assert written.exists() and not list(written.parent.glob(".*.tmp"))
    loaded = trimesh.load(written, force="mesh")
    assert loaded.faces.shape[0] == mesh.faces.shape[0]
    # stl and glb store float32 coordinates.
    np.testing.assert_allclose(loaded.bounds, mesh.bounds, atol=1e-4)
    if suffix != ".stl":  # the others keep the asphalt, paint and shoulder colours
        assert len(np.unique(loaded.visual.vertex_colors[:, :3], axis=0)) == 3


def test_export_rejects_unknown_suffix(profile_road, tmp_path):
    mesh = build_road_mesh(profile_road, station_m=5.0)
    with pytest.raises(RoadMeshError) as err:
        export_road_mesh(mesh, tmp_path / "road.dae")
    assert str(err.value) == "export path suffix must be one of .obj, .ply, .stl, .glb, got 'road.dae'"


def test_mesh_bad_input_messages(profile_road):
    with pytest.raises(RoadMeshError) as err:
        build_road_mesh(profile_road, lateral_samples=1)
    assert str(err.value) == "lateral_samples: must be an integer >= 2, got 1"
    with pytest.raises(RoadMeshError) as err:
        build_road_mesh(profile_road, station_m=0.0)
    assert str(err.value) == "station_m: must be > 0, got 0.0"
    tight = Road(build_path([Arc(4.0, 1.0)], spacing_m=0.05), FlatSurface())
    with pytest.raises(RoadMeshError) as err:
        build_road_mesh(tight)
    assert str(err.value) == (
        "road half width 5.000 m (paved + shoulder) must be smaller than the tightest turn "
        "radius 4.000 m of the centre line"
    )


# ---- collision ----------------------------------------------------------------------------


def test_planar_surface_gives_exact_plane(incline_road):
    collision = build_collision(incline_road)
    assert isinstance(collision, PlaneCollision)
    expected = incline_road.surface.normal(0.0, 0.0)
    np.testing.assert_allclose(collision.normal, expected, atol=1e-12)
    model = _compiled(incline_road, collision=collision, visual=False)
    errors = measure_collision_error(model, incline_road, rng=np.random.default_rng(1), n_points=500)
    assert not np.any(np.isnan(errors))
    assert np.max(np.abs(errors)) <= 1e-9


def test_prism_chain_matches_surface(profile_road):
    collision = build_collision(profile_road)
    assert isinstance(collision, PrismChainCollision)
    assert collision.max_error_estimate_m <= 0.002 + 1e-9
    model = _compiled(profile_road, collision=collision, visual=False)
    rng = np.random.default_rng(7)
    paved = measure_collision_error(model, profile_road, rng=rng, n_points=3000)
    assert not np.any(np.isnan(paved))
    assert np.max(np.abs(paved)) <= 0.003
    # Shoulders too: the chain covers the full width without cracks.
    full = measure_collision_error(model, profile_road, rng=rng, n_points=1000, include_shoulders=True)
    assert not np.any(np.isnan(full))
    assert np.max(np.abs(full)) <= 0.003


def test_error_estimate_tracks_measurement():
    # Grade on a curve twists the surface (helicoid); fixed 4 m prisms show it clearly.
    road = _profile_road([Arc(40.0, 1.5)], grade=[(0.0, 0.06)], cross=[(0.0, 0.03)])
    collision = build_collision(road, station_m=4.0, adaptive=False)
    model = _compiled(road, collision=collision, visual=False)
    errors = measure_collision_error(model, road, rng=np.random.default_rng(3), n_points=3000)
    measured_m = float(np.max(np.abs(errors)))
    assert measured_m > 0.005  # big enough to be a meaningful comparison
    assert measured_m == pytest.approx(collision.max_error_estimate_m, rel=0.25)


class _ValleySurface:
    """z = k y^2: every cross-section of a road along +x sags, which hulls cannot follow."""

    is_planar = False

    def __init__(self, k: float) -> None:
        self.k = k

    def height_m(self, x_m, y_m):
        x, y = np.broadcast_arrays(np.asarray(x_m, dtype=float), np.asarray(y_m, dtype=float))
        return self.k * y * y

    def normal(self, x_m, y_m):
        x, y = np.broadcast_arrays(np.asarray(x_m, dtype=float), np.asarray(y_m, dtype=float))
        n = np.stack([np.zeros(x.shape), -2.0 * self.k * y, np.ones(x.shape)], axis=-1)
        return n / np.linalg.norm(n, axis=-1, keepdims=True)


def test_sagging_cross_section_is_reported_not_hidden():
    road = Road(build_path([Straight(20.0)], spacing_m=0.05), _ValleySurface(0.002))
    collision = build_collision(road, lateral_strips=1, lateral_samples=3)
    # Upper hull of 3 samples over +-5.05 m is their chord: 0.002 * 5.05^2 above the centre.
    assert collision.max_error_estimate_m == pytest.approx(0.002 * 5.05**2, rel=1e-6)
    # The error does not shrink with length: no refinement, only the 25 m maximum splits the
    # 20 m road plus its run-off at both ends (4.5 m each) in two.
    assert collision.n_prisms == 2
    model = _compiled(road, collision=collision, visual=False)
    errors = measure_collision_error(model, road, rng=np.random.default_rng(5), n_points=500)
    assert np.nanmax(errors) == pytest.approx(0.002 * 5.05**2, rel=0.05)
    # More samples do not help: the upper hull of a sagging section is still the end chord.
    finer = build_collision(road, lateral_strips=1, lateral_samples=21)
    assert finer.max_error_estimate_m == pytest.approx(collision.max_error_estimate_m, rel=1e-9)
    # Strips do: each spans half the width, a quarter of the sag.
    split = build_collision(road, lateral_strips=2, lateral_samples=3)
    assert split.max_error_estimate_m == pytest.approx(0.002 * 2.525**2, rel=1e-6)
    assert split.n_prisms == 4 and split.n_strips == 2


def test_strips_lengthen_prisms_where_the_cross_slope_changes():
    # Superelevation run-in on a straight: the twist limits the prism length.
    road = _profile_road([Straight(40.0)], grade=[(0.0, 0.0)], cross=[(0.0, 0.0), (40.0, 0.04)])
    lengths = {}
    for strips in (1, 2, 4):
        collision = build_collision(road, lateral_strips=strips)
        assert collision.n_prisms == strips * (collision.station_s_m.shape[0] - 1)
        lengths[strips] = float(np.mean(np.diff(collision.station_s_m)))
        model = _compiled(road, collision=collision, visual=False)
        errors = measure_collision_error(model, road, rng=np.random.default_rng(2), n_points=1000,
                                         include_shoulders=True)
        assert not np.any(np.isnan(errors)) and np.max(np.abs(errors)) <= 0.003
    # twist rate 1e-3 1/m: at most 4 * 2 mm / (1e-3 * 10.1 m / strips) = 0.79 m * strips.
    # The greedy merge of 1 m candidates (refined where one is too long) lands below that.
    for strips in (1, 2, 4):
        assert 0.6 * 0.79 * strips <= lengths[strips] <= 0.79 * strips
    assert lengths[1] < lengths[2] < lengths[4]


def test_adaptive_prisms_are_long_on_straights_and_short_in_curves():
    # Constant grade: planar on the straights, twisted in the curve.
    road = _profile_road([Straight(200.0), Arc(50.0, 1.0), Straight(100.0)], grade=[(0.0, 0.05)], cross=[(0.0, 0.0)])
    collision = build_collision(road)
    lengths = np.diff(collision.station_s_m)
    mid = 0.5 * (collision.station_s_m[1:] + collision.station_s_m[:-1])
    assert np.all(lengths[mid < 190.0] == pytest.approx(25.0))
    # ... up to the end of the run-off, which takes what is left of the last 25 m.
    assert np.all(lengths[mid > 275.0][:-1] == pytest.approx(25.0)) and lengths[-1] <= 25.0
    # Twist g / R = 1e-3 1/m over the 10 m width allows ~0.8 m for 2 mm.
    assert np.max(lengths[(mid > 205.0) & (mid < 245.0)]) <= 1.0


def test_collision_bad_input_messages(profile_road):
    with pytest.raises(RoadCollisionError) as err:
        build_collision(profile_road, thickness_m=0.0)
    assert str(err.value) == "thickness_m: must be > 0, got 0.0"
    with pytest.raises(RoadCollisionError) as err:
        build_collision(profile_road, lateral_samples=1)
    assert str(err.value) == "lateral_samples: must be an integer >= 2, got 1"
    with pytest.raises(RoadCollisionError) as err:
        build_collision(profile_road, lateral_strips=0)
    assert str(err.value) == "lateral_strips: must be an integer >= 1, got 0"
    with pytest.raises(RoadCollisionError) as err:
        build_collision(profile_road, max_error_m="2 mm")
    assert str(err.value) == "max_error_m: expected a number, got '2 mm'"
    with pytest.raises(RoadCollisionError) as err:
        build_collision(profile_road, station_m=2.0, max_station_m=1.0)
    assert str(err.value) == "max_station_m: must be >= station_m (2.0 m), got 1.0"


# ---- MjSpec -------------------------------------------------------------------------------


def test_spec_classes_groups_and_friction(profile_road):
    collision = build_collision(profile_road, max_error_m=0.01)
    model = _compiled(profile_road, collision=collision)
    road_ids = [i for i in range(model.ngeom) if model.geom(i).name.startswith("road_prism_")]
    visual_ids = [i for i in range(model.ngeom) if model.geom(i).name.startswith("road_visual_")]
    assert len(road_ids) == collision.n_prisms
    assert np.all(model.geom_contype[road_ids] == 1) and np.all(model.geom_conaffinity[road_ids] == 1)
    assert np.all(model.geom_group[road_ids] == ROAD_COLLISION_GROUP)
    np.testing.assert_allclose(model.geom_friction[road_ids], [[0.9, 0.005, 0.0001]] * len(road_ids))
    # One visual geom per colour (asphalt, paint, shoulder), none colliding.
    assert len(visual_ids) == 3 and len(road_ids) + 3 == model.ngeom
    assert np.all(model.geom_contype[visual_ids] == 0) and np.all(model.geom_conaffinity[visual_ids] == 0)
    assert np.all(model.geom_group[visual_ids] == ROAD_VISUAL_GROUP)
    grey = _compiled(profile_road, collision=collision, rgba=(0.3, 0.3, 0.3, 1.0))
    np.testing.assert_allclose(grey.geom_rgba[grey.geom("road_visual").id], [0.3, 0.3, 0.3, 1.0], atol=1e-6)

    custom = _compiled(profile_road, collision=collision, visual=False, friction=(0.05, 0.0, 0.0), condim=1)
    ids = [i for i in range(custom.ngeom) if custom.geom(i).name.startswith("road_prism_")]
    np.testing.assert_allclose(custom.geom_friction[ids], [[0.05, 0.0, 0.0]] * len(ids))
    assert np.all(custom.geom_condim[ids] == 1)


def _ray_heights(model: mujoco.MjModel, road: Road, groups: np.ndarray, s_m: np.ndarray,
                 lateral_m: float) -> np.ndarray:
    """Heights (S,) where vertical rays at (s_m, lateral_m) hit geoms of `groups`, NaN on a miss."""
    data = mujoco.MjData(model)
    mujoco.mj_kinematics(model, data)
    path = road.centreline
    centre = np.asarray(path.point_at(s_m), dtype=float).reshape(-1, 2)
    heading = np.asarray(path.heading_at(s_m), dtype=float).reshape(-1)
    xy = centre + lateral_m * np.stack([-np.sin(heading), np.cos(heading)], axis=-1)
    top = 10.0 + float(np.max(road.surface.height_m(xy[:, 0], xy[:, 1])))
    geom = np.zeros(1, dtype=np.int32)
    heights = np.full(len(s_m), np.nan)
    for k, (x, y) in enumerate(xy):
        distance = mujoco.mj_ray(model, data, np.array([x, y, top]), np.array([0.0, 0.0, -1.0]), groups, 1, -1, geom)
        if distance >= 0.0:
            heights[k] = top - distance
    return heights


def test_wheel_surface_follows_the_surface_continuously(profile_road):
    # Both sides of the centre line over the superelevation ramp into the left curve, every 5 mm.
    model = _compiled(profile_road, visual=False, wheel_surface=True)
    surface_geom = model.geom("road_wheel_surface")
    assert surface_geom.group[0] == ROAD_WHEEL_SURFACE_GROUP
    assert surface_geom.contype[0] == 0 and surface_geom.conaffinity[0] == 0
    path = profile_road.centreline
    s_m = np.arange(60.0, 100.0, 0.005)
    for lateral_m in (-3.0, 0.75):
        xy = np.asarray(path.point_at(s_m)).reshape(-1, 2)
        heading = np.asarray(path.heading_at(s_m)).reshape(-1)
        xy = xy + lateral_m * np.stack([-np.sin(heading), np.cos(heading)], axis=-1)
        truth = np.asarray(profile_road.surface.height_m(xy[:, 0], xy[:, 1])).reshape(-1)
        error = _ray_heights(model, profile_road, wheel_surface_geomgroup(), s_m, lateral_m) - truth
        # Within 0.05 mm of the true surface, with no step above 0.02 mm between rays 5 mm
        # apart (the prism hulls are off by up to ~3 mm and rays can fall through their seams).
        assert np.max(np.abs(error)) < 5e-5
        assert np.max(np.abs(np.diff(error))) < 2e-5


def test_wheel_surface_of_a_planar_road_is_its_plane(incline_road):
    model = _compiled(incline_road, visual=False, wheel_surface=True)
    assert model.geom("road_wheel_surface").type[0] == mujoco.mjtGeom.mjGEOM_PLANE
    s_m = np.linspace(1.0, incline_road.centreline.length_m - 1.0, 50)
    heights = _ray_heights(model, incline_road, wheel_surface_geomgroup(), s_m, 1.0)
    path = incline_road.centreline
    xy = np.asarray(path.point_at(s_m)).reshape(-1, 2)
    heading = np.asarray(path.heading_at(s_m)).reshape(-1)
    xy = xy + 1.0 * np.stack([-np.sin(heading), np.cos(heading)], axis=-1)
    np.testing.assert_allclose(heights, np.asarray(incline_road.surface.height_m(xy[:, 0], xy[:, 1])).reshape(-1),
                               atol=1e-9)


def test_spec_bad_input_messages(profile_road):
    collision = build_collision(profile_road, max_error_m=0.01)
    with pytest.raises(RoadSpecError) as err:
        add_road_to_spec(mujoco.MjSpec(), profile_road, collision=collision, condim=2)
    assert str(err.value) == "condim: must be one of 1, 3, 4, 6, got 2"
    with pytest.raises(RoadSpecError) as err:
        add_road_to_spec(mujoco.MjSpec(), profile_road, collision=collision, friction=(1.0, 0.0))
    assert str(err.value) == (
        "friction: must be three finite non-negative numbers (sliding, torsional, rolling), got (1.0, 0.0)"
    )
    spec = mujoco.MjSpec()
    add_road_to_spec(spec, profile_road, collision=collision, visual=False)
    with pytest.raises(RoadSpecError) as err:
        add_road_to_spec(spec, profile_road, collision=collision, visual=False)
    assert str(err.value) == "spec already has a default class 'road'; add one road per spec"


_FOOT_RADIUS_M = 0.1
_FEET_XY_M = ((0.6, 0.4), (0.6, -0.4), (-0.6, 0.4), (-0.6, -0.4))


def _rest_table(road: Road, *, s_m: float, lateral_m: float, seconds: float = 2.0):
    """Drop a rigid 4-footed body (sphere feet, like wheels) onto the road and let it settle.

    Returns the feet centres (4, 3) and the body's up axis (3,) at the end. (A box is not used:
    box-on-mesh contacts are single points, so a box rocks on a tilted prism face.)
    """
    spec = mujoco.MjSpec()
    spec.option.timestep = 0.002
    spec.option.cone = mujoco.mjtCone.mjCONE_ELLIPTIC
    add_road_to_spec(spec, road, visual=False)
    path = road.centreline
    heading = float(path.heading_at(s_m))
    xy = path.point_at(s_m) + lateral_m * np.array([-math.sin(heading), math.cos(heading)])
    z = float(road.surface.height_m(xy[0], xy[1]))
    quat = np.zeros(4)
    mujoco.mju_axisAngle2Quat(quat, np.array([0.0, 0.0, 1.0]), heading)
    body = spec.worldbody.add_body(name="table", pos=[xy[0], xy[1], z + 0.3], quat=quat.tolist())
    body.add_freejoint()
    body.add_geom(type=mujoco.mjtGeom.mjGEOM_BOX, size=[0.6, 0.4, 0.05], mass=50.0, contype=0, conaffinity=0)
    for k, (fx, fy) in enumerate(_FEET_XY_M):
        body.add_geom(name=f"foot{k}", type=mujoco.mjtGeom.mjGEOM_SPHERE, size=[_FOOT_RADIUS_M, 0.0, 0.0],
                      pos=[fx, fy, -0.15], mass=5.0)
    model = spec.compile()
    data = mujoco.MjData(model)
    mujoco.mj_step(model, data, int(seconds / model.opt.timestep))
    assert not any(w.number for w in data.warning)
    assert np.linalg.norm(data.qvel) < 1e-3  # at rest
    feet = np.array([data.geom(f"foot{k}").xpos for k in range(len(_FEET_XY_M))])
    up = data.xmat[model.body("table").id].reshape(3, 3)[:, 2]
    return feet, up


@pytest.mark.parametrize(
    ("road_name", "s_m", "lateral_m"),
    [
        ("profile_road", 120.0, 1.5),  # left arc, 4 % superelevation, grade ~3 %
        ("profile_road", 250.0, -2.0),  # right arc, -4 % superelevation
        ("incline_road", 45.0, 0.0),  # 10 % inclined plane, in the u-turn
    ],
)
def test_body_comes_to_rest_on_surface(road_name, s_m, lateral_m, request):
    road = request.getfixturevalue(road_name)
    feet, up = _rest_table(road, s_m=s_m, lateral_m=lateral_m)
    normals = road.surface.normal(feet[:, 0], feet[:, 1])
    # A sphere on a locally planar surface: centre r along the normal, r / n_z above it.
    expected_z = road.surface.height_m(feet[:, 0], feet[:, 1]) + _FOOT_RADIUS_M / normals[:, 2]
    np.testing.assert_allclose(feet[:, 2], expected_z, atol=0.003)
    assert math.acos(min(1.0, float(np.dot(up, normals.mean(axis=0))))) < 0.005


def test_long_s_curve_compiles_cleanly_and_steps(capfd):
    road = _profile_road(
        [Straight(200.0)] + S_CURVE[1:-1] + [Straight(200.0)] + S_CURVE[1:-1] + [Straight(100.0)],
        grade=[(0.0, 0.0), (200.0, 0.04), (500.0, -0.04), (800.0, 0.0)],
        cross=CROSS,
    )
    assert road.centreline.length_m > 1000.0
    start = time.perf_counter()
    collision = build_collision(road)
    spec = mujoco.MjSpec()
    spec.option.cone = mujoco.mjtCone.mjCONE_ELLIPTIC
    add_road_to_spec(spec, road, collision=collision)
    body = spec.worldbody.add_body(name="car", pos=[5.0, 0.0, 0.6])
    body.add_freejoint()
    body.add_geom(type=mujoco.mjtGeom.mjGEOM_BOX, size=[1.2, 0.6, 0.15], mass=500.0, contype=0, conaffinity=0)
    for x, y in ((1.0, 0.7), (1.0, -0.7), (-1.0, 0.7), (-1.0, -0.7)):
        body.add_geom(type=mujoco.mjtGeom.mjGEOM_SPHERE, size=[0.3, 0.0, 0.0], pos=[x, y, -0.2], mass=20.0)
    model = spec.compile()
    build_s = time.perf_counter() - start
    data = mujoco.MjData(model)
    data.qvel[0] = 5.0
    n_steps = 2000
    start = time.perf_counter()
    mujoco.mj_step(model, data, n_steps)
    steps_per_s = n_steps / (time.perf_counter() - start)
    out, err = capfd.readouterr()
    assert "warning" not in (out + err).lower()
    assert not any(w.number for w in data.warning)
    assert data.ncon >= 4 and data.qpos[2] > 0.4  # the wheels stand on the road
    print(
        f"\n1 km s-curve: {collision.n_prisms} prisms, error estimate "
        f"{1e3 * collision.max_error_estimate_m:.2f} mm, build+compile {build_s:.2f} s, "
        f"{steps_per_s:.0f} steps/s with a 4-sphere body"
    )


def test_car_at_the_path_start_has_road_under_all_wheels(profile_road):
    """The rear axle of a car placed at s = 0 sits ~0.9 m before the path: the prism chain
    continues straight past both ends, so a ray from above hits the road there too."""
    collision = build_collision(profile_road)
    assert collision.station_s_m[0] <= -run_off_m(profile_road) + 1e-9
    assert collision.station_s_m[-1] >= profile_road.centreline.length_m + run_off_m(profile_road) - 1e-9
    model = _compiled(profile_road, collision=collision, visual=False)
    data = mujoco.MjData(model)
    mujoco.mj_forward(model, data)
    path = profile_road.centreline
    for end, beyond_m in ((0, -2.0), (-1, 2.0)):
        tangent = np.array([math.cos(path.heading_rad[end]), math.sin(path.heading_rad[end])])
        left = np.array([-tangent[1], tangent[0]])
        xy = path.points_xy[end] + beyond_m * tangent + 0.75 * left   # a left wheel's track
        z_true = float(profile_road.surface.height_m(xy[0], xy[1]))
        geomid = np.array([-1], dtype=np.int32)
        distance = mujoco.mj_ray(model, data, np.array([xy[0], xy[1], z_true + 1.0]), np.array([0.0, 0.0, -1.0]),
                                 collision_geomgroup(), 1, -1, geomid)
        assert geomid[0] >= 0
        assert z_true + 1.0 - distance == pytest.approx(z_true, abs=0.005)
