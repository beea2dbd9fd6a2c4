"""OpenDRIVE roads in the testbed (issue 14): lanes, chains, the surface, scenarios, errors.

* Lane centres at the file's offsets (laneOffset, widths), the default lane and lane 0.
* A chain of two roads, the second driven against its s: continuous pose, profiles and lane.
* The OpenDRIVE surface: heights elevation + t tan(superelevation), gradients against finite
  differences, the signs rcvsim's grade and bank use, the same from the path's (s, n) and from
  world (x, y).
* Scenarios: the surface and width come from the file unless overridden; what is not read is
  said once; bad input is one pinned line (exit 2 from the CLI).
"""

import math
import pathlib

import numpy as np
import pytest
import yaml
from tool_modules import load_tool

from mpc.params import load_vehicle_params
from rcvsim.cli import main
from rcvsim.inputs.scenario import load_scenario, scenario_from_mapping
from rcvsim.loop.world import make_path, make_road
from rcvsim.opendrive import ChainError, OpenDriveError, OpenDriveSurface, load_opendrive_path
from rcvsim.opendrive.geometry import Record
from rcvsim.opendrive.parse import read_opendrive
from rcvsim.opendrive.records import Arc, Lane, LaneSection, Line, Link, RoadRecord
from rcvsim.opendrive.write import constant, opendrive_xml, plan_view, vertical_curves
from rcvsim.pipeline.session import build_world
from rcvsim.road.centreline import COLUMNS
from rcvsim.util.config import ScenarioError

ROOT = pathlib.Path(__file__).resolve().parent.parent
DATA = ROOT / "scenarios" / "data"
HILL = DATA / "opendrive_hill.xodr"
GEOMETRY = DATA / "opendrive_geometry.xodr"


def _lanes():
    return (LaneSection(s_m=0.0, lanes=(Lane(-1, "driving", (constant(0.0, 3.0),)),
                                        Lane(1, "driving", (constant(0.0, 3.0),)))),)


def _hill_path(lane=None, spacing_m=0.05):
    return load_opendrive_path(HILL, road_ids=("1",), lane=lane, spacing_m=spacing_m)


def test_default_lane_is_the_first_right_hand_driving_lane():
    path = _hill_path()
    assert path.fit.lane_id == -1
    # On the first straight (heading 0) the lane centre is 1.75 m right of the reference line.
    assert path.points_xy[:100, 1] == pytest.approx(-1.75, abs=1e-12)
    # Lane -1 of 3.5 m, shoulder -2 of 1 m: the nearer edge is 2.75 m away on the right.
    assert path.fit.paved_width_m == pytest.approx(5.5)


def test_lane_offsets_follow_lane_offset_and_widths():
    for lane, t in ((-1, 0.25 - 1.75), (0, 0.25), (1, 0.25 + 1.75), (-2, 0.25 - 3.5 - 0.5)):
        path = load_opendrive_path(GEOMETRY, road_ids=("7",), lane=lane, spacing_m=0.05)
        assert path.points_xy[0] == pytest.approx([0.0, t], abs=1e-12)
    # Lane -2's width grows by a cubic from 1 to 2 m over s 100-150 (on the plan view's spiral).
    path = load_opendrive_path(GEOMETRY, road_ids=("7",), lane=-2, spacing_m=0.05)
    chain = path.fit.chain
    s = np.array([100.0, 125.0, 150.0])
    t, dt, _ = chain.lane_t(s)
    assert t == pytest.approx(0.25 - 3.5 - 0.5 * np.array([1.0, 1.5, 2.0]), abs=1e-12)
    assert dt[1] == pytest.approx(-0.5 * 1.5 / 50.0, abs=1e-12)


def test_lane_path_is_uniform_and_its_curvature_is_the_heading_rate():
    path = load_opendrive_path(GEOMETRY, road_ids=("7",), lane=-1, spacing_m=0.01)
    steps = np.hypot(*np.diff(path.points_xy, axis=0).T)
    assert np.max(np.abs(steps - path.spacing_m)) < 1e-7
    # Away from the record joins (where the curvature jumps, and a chord spans the corner) the
    # chords point along the heading and the heading turns at the curvature.
    smooth = np.abs(np.diff(path.curvature_1pm)) < 1e-5
    assert np.count_nonzero(~smooth) < 10
    chords = np.arctan2(*np.diff(path.points_xy, axis=0).T[::-1])
    mid = 0.5 * (path.heading_rad[1:] + path.heading_rad[:-1])
    assert np.max(np.abs(np.angle(np.exp(1j * (chords - mid))))[smooth]) < 1e-7
    rate = np.diff(path.heading_rad) / path.spacing_m
    mid_k = 0.5 * (path.curvature_1pm[1:] + path.curvature_1pm[:-1])
    assert np.max(np.abs(rate - mid_k)[smooth]) < 1e-6


def test_reference_line_length_equals_the_road_length():
    path = load_opendrive_path(HILL, road_ids=("1",), lane=0, spacing_m=0.01)
    assert path.length_m == pytest.approx(340.0, rel=1e-6)
    assert path.fit.chain.length_m == 340.0


def _chain_file(tmp_path, *, link_second=True, shift_m=0.0):
    first = RoadRecord(id="10", length_m=50.0, geometries=plan_view([(Line(), 50.0)]),
                       elevation=vertical_curves([(50.0, 0.0, 0.02)]), superelevation=(constant(0.0, 0.03),),
                       lane_offsets=(), lane_sections=_lanes(),
                       successor=Link("road", "20", "end") if link_second else Link("junction", "5", None))
    # Road 20 runs from the far end back to road 10's end: it is driven against its s.
    geoms = plan_view([(Arc(-1.0 / 40.0), 40.0)], x_m=50.0 + 40.0 * math.sin(1.0) + shift_m,
                      y_m=40.0 * (1 - math.cos(1.0)), hdg_rad=math.pi + 1.0)
    end = [float(v[0]) for v in Record(geoms[0]).evaluate(np.array([40.0]))]
    assert math.hypot(end[0] - 50.0 - shift_m, end[1]) < 1e-9
    z_end = 0.5 * 0.02 * 50.0
    second = RoadRecord(id="20", length_m=40.0, geometries=geoms,
                        elevation=vertical_curves([(40.0, -0.02, -0.02)], z_m=z_end + 0.02 * 40.0),
                        superelevation=(constant(0.0, -0.03),), lane_offsets=(), lane_sections=_lanes(),
                        successor=Link("road", "10", "end"))
    path = tmp_path / "chain.xodr"
    path.write_text(opendrive_xml([first, second]))
    return path


def test_a_chain_follows_the_links_and_turns_a_backward_road(tmp_path):
    path = load_opendrive_path(_chain_file(tmp_path), road_ids=("10", "20"), lane=None, spacing_m=0.01)
    chain = path.fit.chain
    assert [p.backward for p in chain.pieces] == [False, True]
    # Road 20 is driven backward, so the lane on the right of travel is its lane +1.
    assert [p.lane_id for p in chain.pieces] == [-1, 1]
    s = np.array([50.0 - 1e-9, 50.0 + 1e-9])
    for values in (*chain.pose(s)[:3], *chain.lane_t(s)[:2], *chain.elevation(s), chain.superelevation(s)[0]):
        assert values[0] == pytest.approx(values[1], abs=1e-7)
    # The arc driven backward turns left (+1/40) at a grade of +2 %, superelevation +0.03 the travel way.
    assert chain.pose(np.array([70.0]))[3][0] == pytest.approx(1.0 / 40.0)
    assert chain.elevation(np.array([70.0]))[1][0] == pytest.approx(0.02)
    assert chain.superelevation(np.array([70.0]))[0][0] == pytest.approx(0.03)
    assert path.length_m == pytest.approx(50.0 + 40.0 * (1.0 + 1.5 / 40.0), rel=1e-6)


def test_the_surface_heights_gradients_and_signs():
    path = _hill_path(lane=-1)
    surface = OpenDriveSurface(path=path)
    chain = path.fit.chain
    # In the curve (superelevation -0.06: falls to the left) the left is lower by n tan(0.06).
    s_path = np.interp(215.0, path.fit.s_ref_m, path.s_m)
    h0, h1 = surface.height_on_path_m(np.array([s_path, s_path]), np.array([0.0, 1.0]))
    assert h1 - h0 == pytest.approx(-math.tan(0.06), abs=1e-9)
    feel = surface.feel(x_m=float(path.point_at(s_path)[0]), y_m=float(path.point_at(s_path)[1]),
                        yaw_rad=float(path.heading_at(s_path)))
    assert feel.bank_rad == pytest.approx(0.06, abs=1e-9)       # falls to the left: bank > 0
    assert feel.grade_rad == pytest.approx(0.0, abs=1e-12)
    # On the 6 % rise (s 45-60, lane parallel to the reference line).
    feel = surface.feel(x_m=50.0, y_m=-1.75, yaw_rad=0.0)
    assert feel.grade_rad == pytest.approx(math.atan(0.06), abs=1e-12)
    assert (surface.height_m(np.array([50.0]), np.array([-1.75]))[0]
            == pytest.approx(chain.elevation(np.array([50.0]))[0][0]))
    # Heights from the path's (s, n) equal those at the same world points; gradients are exact.
    rng = np.random.default_rng(3)
    s = rng.uniform(0.0, path.length_m, 200)
    n = rng.uniform(-4.0, 4.0, 200)
    xy = path.point_at(s) + n[:, None] * np.stack([-np.sin(path.heading_at(s)), np.cos(path.heading_at(s))], axis=1)
    assert np.max(np.abs(surface.height_on_path_m(s, n) - surface.height_m(xy[:, 0], xy[:, 1]))) < 1e-9
    gx, gy = surface.gradient_on_path(s, n)
    e = 1e-5
    fx = (surface.height_m(xy[:, 0] + e, xy[:, 1]) - surface.height_m(xy[:, 0] - e, xy[:, 1])) / (2 * e)
    fy = (surface.height_m(xy[:, 0], xy[:, 1] + e) - surface.height_m(xy[:, 0], xy[:, 1] - e)) / (2 * e)
    assert np.max(np.abs(gx - fx)) < 1e-6 and np.max(np.abs(gy - fy)) < 1e-6


def test_scenario_takes_surface_and_width_from_the_file_unless_overridden():
    params = load_vehicle_params()
    scenario = load_scenario("opendrive_hill")
    path = make_path(scenario, params)
    road = make_road(scenario, path)
    assert isinstance(road.surface, OpenDriveSurface) and road.width_m == pytest.approx(5.5)
    flat = load_scenario("opendrive_hill", overrides=["surface={type: flat}", "road.width_m=4"])
    road = make_road(flat, make_path(flat, params))
    assert road.surface.is_planar and road.width_m == 4.0


def test_what_is_not_read_is_said_once():
    constant_speed = ["speed_profile.kind=constant"]
    world = build_world(scenario=load_scenario("opendrive_geometry", overrides=constant_speed),
                        controller="dynamic-2ws", plant="bicycle")
    assert world.warnings == ("opendrive_geometry.xodr: not read: objects (1), signals (1), lane/roadMark (2), "
                              "controller (1)",)
    assert build_world(scenario=load_scenario("opendrive_hill", overrides=constant_speed), controller="dynamic-2ws",
                       plant="bicycle").warnings == ()


def _scenario(tmp_path, opendrive, **extra):
    for name in ("opendrive_hill.xodr", "opendrive_geometry.xodr"):
        (tmp_path / name).write_bytes((DATA / name).read_bytes())
    source = tmp_path / "s.yaml"
    source.write_text(yaml.safe_dump({"path": {"opendrive": opendrive}, "speed_mps": 10.0, **extra}))
    return load_scenario(str(source))


def _replace_in(tmp_path, old, new, name="opendrive_geometry.xodr"):
    text = (DATA / name).read_text()
    assert old in text
    (tmp_path / "bad.xodr").write_text(text.replace(old, new, 1))
    return {"file": "bad.xodr", "road": 7}


@pytest.mark.parametrize("make,expected", [
    (lambda tmp: {"file": "none.xodr", "road": 1},
     "s.yaml: path.opendrive.file: none.xodr not found (relative to {tmp})"),
    (lambda tmp: {"file": "opendrive_hill.xodr", "road": 3},
     "s.yaml: path.opendrive: opendrive_hill.xodr: no road 3; roads in the file: 1"),
    (lambda tmp: {"file": "opendrive_hill.xodr", "road": 1, "lane": -3},
     "s.yaml: path.opendrive: opendrive_hill.xodr: road 1: lanes/laneSection[0] (s 0): no lane -3; "
     "lanes: -2, -1, 0, 1, 2"),
    (lambda tmp: _replace_in(tmp, '<arc curvature=', '<arc curv='),
     "s.yaml: path.opendrive: bad.xodr: road 7: planView/geometry[2]/arc: missing attribute 'curvature'"),
    (lambda tmp: _replace_in(tmp, ' x="95.27326464488333"', ' x="95.3"'),
     "s.yaml: path.opendrive: bad.xodr: road 7: planView/geometry[3]: starts 0.027 m from where geometry[2] "
     "(arc) ends (x 95.273, y 25.865); the tolerance is 0.01 m"),
    (lambda tmp: _replace_in(tmp, 'hdg="1.1111111111111112"', 'hdg="1.12"'),
     "s.yaml: path.opendrive: bad.xodr: road 7: planView/geometry[3]: starts at heading 1.120000 rad, "
     "geometry[2] (arc) ends at 1.111111 rad; the tolerance is 0.001 rad"),
    (lambda tmp: _replace_in(tmp, '<laneSection s="0.0">', '<laneSection s="zero">'),
     "s.yaml: path.opendrive: bad.xodr: road 7: lanes/laneSection[0]: attribute 's' is not a number (a value of "
     "4 characters, not shown)"),
    (lambda tmp: {"file": "opendrive_hill.xodr", "road": [1, 7]},
     "s.yaml: path.opendrive: opendrive_hill.xodr: no road 7; roads in the file: 1"),
    (lambda tmp: {"file": "opendrive_hill.xodr", "road": 1, "lane": 1.5},
     "s.yaml: path.opendrive.lane: expected an integer, got 1.5"),
    # Numbers that overflowed or allocated without bound (issue 24).
    (lambda tmp: _replace_in(tmp, 'curvEnd="0.022222222222222223"', 'curvEnd="1e300"'),
     "s.yaml: path.opendrive: bad.xodr: road 7: planView/geometry[1]/spiral: attribute 'curvEnd' must be within "
     "+-10, got '1e300'"),
    (lambda tmp: _replace_in(tmp, '<geometry s="0.0" x="0.0"', '<geometry s="0.0" x="1e9"'),
     "s.yaml: path.opendrive: bad.xodr: road 7: planView/geometry[0]: attribute 'x' must be within +-1e+06, "
     "got '1e9'"),
    # A paramPoly3 that does not move, or stops: no heading (issue 24: a NaN traceback).
    (lambda tmp: _replace_in(tmp, 'bU="35.0" cU="-0.8780449496582605" dU="-0.12195505034173948" aV="0.0" bV="0.0" '
                                  'cV="5.998576739059203" dV="0.0014232609407969221"',
                             'bU="0.0" cU="0.0" dU="0.0" aV="0.0" bV="0.0" cV="0.0" dV="0.0"'),
     "s.yaml: path.opendrive: bad.xodr: road 7: planView/geometry[6]/paramPoly3: its curve has no length (every "
     "coefficient but a is zero)"),
    (lambda tmp: _replace_in(tmp, 'bU="35.0" cU="-0.8780449496582605" dU="-0.12195505034173948" aV="0.0" bV="0.0" '
                                  'cV="5.998576739059203" dV="0.0014232609407969221"',
                             'bU="0.0" cU="34.0" dU="0.0" aV="0.0" bV="0.0" cV="0.0" dV="1.0"'),
     "s.yaml: path.opendrive: bad.xodr: road 7: planView/geometry[6]/paramPoly3: its curve stands still at p = 0 "
     "(du/dp = dv/dp = 0): no heading there"),
    # Profiles whose numbers are small but whose cubics are no road (issue 24).
    (lambda tmp: _replace_in(tmp, '<width sOffset="0.0" a="3.5" b="0.0" c="0.0" d="0.0"/>',
                             '<width sOffset="0.0" a="3.5" b="0.0" c="0.0" d="1e-4"/>'),
     "s.yaml: path.opendrive: bad.xodr: road 7: lanes/laneSection[0]/lane[id=1]/width[0]: lane width reaches "
     "{width} over s 0 to {length}; allowed -0.001 to 20 (a 5 m lane is wide; 20 m is no lane)"),
    (lambda tmp: _replace_in(tmp, '<laneOffset s="0.0" a="0.25"', '<laneOffset s="0.0" a="1e6"'),
     "s.yaml: path.opendrive: bad.xodr: road 7: lanes/laneOffset[0]: laneOffset reaches 1e+06 over s 0 to "
     "{length}; allowed -100 to 100 (the lanes' shift from the reference line)"),
    (lambda tmp: _replace_in(tmp, '<elevation s="60.0" a="0.44999999999999996" b="0.03"',
                             '<elevation s="60.0" a="0.44999999999999996" b="100"'),
     "s.yaml: path.opendrive: bad.xodr: road 7: elevationProfile/elevation[2]: elevation slope (grade) reaches 100 "
     "over s 60 to 120; allowed -0.5 to 0.5 (the steepest public roads are ~40 %)"),
    (lambda tmp: _replace_in(tmp, '<superelevation s="70.0" a="-0.04"', '<superelevation s="70.0" a="-1.5"'),
     "s.yaml: path.opendrive: bad.xodr: road 7: lateralProfile/superelevation[2]: superelevation reaches -1.5 over "
     "s 70 to 105; allowed -0.6 to 0.6 (banked race tracks reach 0.58 rad (33 deg))"),
])
def test_bad_input_is_one_pinned_line(tmp_path, make, expected):
    with pytest.raises(ScenarioError) as info:
        make_path(_scenario(tmp_path, make(tmp_path)), load_vehicle_params())
    length = read_opendrive(DATA / "opendrive_geometry.xodr").roads["7"].length_m
    assert str(info.value) == expected.format(tmp=tmp_path, length=f"{length:g}",
                                              width=f"{3.5 + 1e-4 * length ** 3:.6g}")


def test_bad_scenario_keys_are_one_pinned_line(tmp_path):
    with pytest.raises(ScenarioError, match=r"^s.yaml: path.start: not used with path.opendrive \(the file places "
                                            r"the road\)$"):
        scenario_from_mapping({"path": {"opendrive": {"file": "x", "road": 1}, "start": {"x_m": 1}}, "speed_mps": 1},
                              source_name="s.yaml")
    with pytest.raises(ScenarioError, match=r"^s.yaml: surface.type: opendrive needs path.opendrive \(the surface "
                                            r"comes from the file\)$"):
        scenario_from_mapping({"path": {"uturn": {"steer_fraction": 0.5, "lead_in_m": 5, "lead_out_m": 5}},
                               "surface": {"type": "opendrive"}, "speed_mps": 1}, source_name="s.yaml")


def test_a_gap_between_chained_roads_is_one_line(tmp_path):
    chain = _chain_file(tmp_path, shift_m=0.2)
    with pytest.raises(ChainError) as info:
        load_opendrive_path(chain, road_ids=("10", "20"), lane=None, spacing_m=0.1)
    assert str(info.value) == ("chain.xodr: road 20 starts 0.200 m and 0 rad from where road 10 ends; the tolerance "
                               "is 0.01 m, 0.001 rad")


def test_unlinked_roads_and_junctions_are_one_line(tmp_path):
    chain = _chain_file(tmp_path, link_second=False)
    with pytest.raises(ChainError) as info:
        load_opendrive_path(chain, road_ids=("10", "20"), lane=None, spacing_m=0.1)
    assert str(info.value) == ("chain.xodr: road 10 does not link to road 20 (its successor: junction 5, its "
                               "predecessor: none); junctions are not read: chain roads that link to each other "
                               "directly")
    (tmp_path / "broken.xodr").write_text("<OpenDRIVE><road id='1'")
    with pytest.raises(OpenDriveError, match=r"^broken.xodr: not well-formed XML"):
        load_opendrive_path(tmp_path / "broken.xodr", road_ids=("1",), lane=None, spacing_m=0.1)


def test_cli_exits_2_on_a_bad_road_id(tmp_path, capsys):
    argv = ["road", "opendrive_hill", "--set", "path.opendrive.road=5", "--centreline", str(tmp_path / "c.csv")]
    assert main(argv) == 2
    assert capsys.readouterr().err == ("error: --set path.opendrive.road=5: path.opendrive: opendrive_hill.xodr: "
                                       "no road 5; roads in the file: 1\n")
    assert not (tmp_path / "c.csv").exists()


def test_cli_writes_the_centre_line_of_any_scenario(tmp_path, capsys):
    out = tmp_path / "hill.csv"
    assert main(["road", "opendrive_hill", "--set", "path.spacing_m=0.5", "--centreline", str(out)]) == 0
    table = np.genfromtxt(out, delimiter=",", names=True)
    assert table.dtype.names == COLUMNS
    assert 0.499 < table["s_m"][1] <= 0.5
    # The crest: +6 % on s 45-60, -6 % on s 110-125 (lane parallel to the reference line there).
    rise = (table["s_m"] > 46) & (table["s_m"] < 59)
    assert np.tan(table["grade_rad"][rise]) == pytest.approx(0.06, abs=1e-8)
    # At s 85, the crest's middle: 0.75 m up the first curve, 0.9 m at 6 %, 0.75 m more.
    assert np.interp(85.0, table["s_m"], table["z_m"]) == pytest.approx(0.75 + 0.9 + 0.75, abs=1e-4)
    curve = (table["s_m"] > 195) & (table["s_m"] < 235)
    assert table["bank_rad"][curve] == pytest.approx(0.06, abs=1e-7)
    # A procedural scenario: the banked s-turn's profile surface.
    out2 = tmp_path / "bs.csv"
    assert main(["road", "banked_sturn", "--set", "path.spacing_m=0.5", "--centreline", str(out2)]) == 0
    table = np.genfromtxt(out2, delimiter=",", names=True)
    at = np.argmin(np.abs(table["s_m"] - 160.0))
    assert np.tan(table["grade_rad"][at]) == pytest.approx(0.04, abs=1e-6)
    assert np.tan(table["bank_rad"][at]) == pytest.approx(-0.06, abs=1e-6)


def test_example_files_are_what_the_generator_writes(tmp_path):
    tool = load_tool("make_opendrive_examples")
    assert tool.main(["--data", str(tmp_path)]) == 0
    assert tool.main(["--long", "0.6", "--out", str(tmp_path / "long.xodr")]) == 0
    for name in ("opendrive_hill.xodr", "opendrive_geometry.xodr"):
        assert (tmp_path / name).read_bytes() == (DATA / name).read_bytes()
    long_path = load_opendrive_path(tmp_path / "long.xodr", road_ids=("1",), lane=0, spacing_m=0.1)
    assert long_path.length_m == pytest.approx(600.0, rel=1e-6)


def test_speed_profile_feel_on_path_is_feel_at_the_path_points():
    path = load_opendrive_path(GEOMETRY, road_ids=("7",), lane=-1, spacing_m=0.05)
    surface = OpenDriveSurface(path=path)
    s = np.linspace(0.0, path.length_m, 37)
    grade, bank = surface.feel_on_path(s)
    for k in range(len(s)):
        x, y = path.point_at(s[k])
        feel = surface.feel(x_m=float(x), y_m=float(y), yaw_rad=float(path.heading_at(s[k])))
        assert (grade[k], bank[k]) == pytest.approx((feel.grade_rad, feel.bank_rad), abs=1e-9)


def test_mujoco_wheel_surface_follows_the_file_within_0_05_mm():
    import mujoco

    from rcvsim.road.mjcf import add_road_to_spec, wheel_surface_geomgroup

    scenario = load_scenario("opendrive_hill", overrides=["path.spacing_m=0.05"])
    road = make_road(scenario, make_path(scenario, load_vehicle_params()))
    spec = mujoco.MjSpec()
    add_road_to_spec(spec, road, visual=False, wheel_surface=True)
    model = spec.compile()
    data = mujoco.MjData(model)
    mujoco.mj_kinematics(model, data)
    rng = np.random.default_rng(14)
    path = road.centreline
    s = rng.uniform(0.0, path.length_m, 400)
    n = rng.uniform(-0.5 * road.width_m, 0.5 * road.width_m, 400)
    heading = path.heading_at(s)
    xy = path.point_at(s) + n[:, None] * np.stack([-np.sin(heading), np.cos(heading)], axis=1)
    truth = road.surface.height_m(xy[:, 0], xy[:, 1])
    errors = []
    for (x, y), z in zip(xy, truth):
        distance = mujoco.mj_ray(model, data, np.array([x, y, z + 5.0]), np.array([0.0, 0.0, -1.0]),
                                 wheel_surface_geomgroup(), 1, -1, None)
        errors.append(5.0 - distance)
    assert np.max(np.abs(errors)) < 5e-5


def test_road_command_says_once_what_the_file_has_that_is_not_read(tmp_path, capsys):
    argv = ["road", "opendrive_geometry", "--set", "path.spacing_m=0.5", "--centreline", str(tmp_path / "g.csv")]
    assert main(argv) == 0
    assert capsys.readouterr().err == ("warning: opendrive_geometry.xodr: not read: objects (1), signals (1), "
                                       "lane/roadMark (2), controller (1)\n")


def test_a_file_is_parsed_in_one_feed(tmp_path, monkeypatch):
    """Expat rescans a token that spans its input blocks: ET.parse's 64 KiB blocks made a 60 MB
    comment cost 47 s (issue 24 campaign); the whole file in one feed is linear."""
    import xml.etree.ElementTree as ET

    from rcvsim.opendrive.parse import read_opendrive

    feeds = []

    class Counting(ET.XMLParser):
        def feed(self, data):
            feeds.append(len(data))
            return super().feed(data)

    text = HILL.read_text()
    path = tmp_path / "commented.xodr"
    path.write_text(text.replace("<lanes>", "<lanes><!--" + "x" * (1 << 20) + "-->", 1))
    monkeypatch.setattr(ET, "XMLParser", Counting)
    assert list(read_opendrive(path).roads) == ["1"]
    assert feeds == [path.stat().st_size]
