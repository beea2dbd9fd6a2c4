"""The input contract: the strict YAML reader, regular-file checks, CSV numbers, plant options
of every plant, and the budgets checked before work (exact messages)."""

from __future__ import annotations

import os

import numpy as np
import pytest

from mpc.condensed import QP_BYTES_MAX, build_qp, condensed_qp_bytes
from mpc.params import ParameterError, load_vehicle_params
from mpc.strict_yaml import MAX_DEPTH, MAX_EXPANDED_NODES, YamlError, load_yaml_text, read_yaml_file
from rcvsim.inputs.scenario import SCENARIO_DIR, load_scenario
from rcvsim.loop.budgets import CONTROL_STEPS_MAX
from rcvsim.paths.path import PATH_POINTS_MAX, PathError, Straight, build_path
from rcvsim.paths.path_csv import CsvPathError, load_path_csv
from rcvsim.pipeline.session import build_world
from rcvsim.util.config import ScenarioError
from rcvsim.util.numbers import SHOWN_CHARS_MAX, shown

UTURN = (SCENARIO_DIR / "uturn.yaml").read_text()


def _scenario_error(*args, **kwargs) -> str:
    with pytest.raises(ScenarioError) as info:
        load_scenario(*args, **kwargs)
    return str(info.value)


def _yaml_error(text: str) -> str:
    with pytest.raises(YamlError) as info:
        load_yaml_text(text, where="f.yaml")
    return str(info.value)


def test_yaml_1_2_exponent_floats_are_numbers_and_1_1_forms_stay():
    assert load_yaml_text("a: [1e1, 8e0, 3e-2, 1.0e5, -2E+3, .5e1, 1.5, 7, 1.e3]", where="f") == {
        "a": [10.0, 8.0, 0.03, 1e5, -2000.0, 5.0, 1.5, 7, 1000.0]}
    assert load_yaml_text("a: ['1e1', 1e, e1, 0x10]", where="f") == {"a": ["1e1", "1e", "e1", 16]}


def test_1e1_is_a_number_in_files_and_in_set(tmp_path):
    assert load_scenario("uturn", overrides=["speed_mps=1e1", "mpc.ts_s=3e-2"]).speed_mps == 10.0
    path = tmp_path / "exp.yaml"
    path.write_text(UTURN.replace("speed_mps: 13.89", "speed_mps: 8e0"))
    assert load_scenario(str(path)).speed_mps == 8.0


def test_duplicate_keys_are_refused_with_key_and_line(tmp_path):
    assert _yaml_error("a: 1\nb: {c: 1, c: 2}\n") == "f.yaml: duplicate key 'c' at line 2"
    path = tmp_path / "dup.yaml"
    path.write_text(UTURN + "speed_mps: 5\n")
    line = len(UTURN.splitlines()) + 1
    assert _scenario_error(str(path)) == f"dup.yaml: duplicate key 'speed_mps' at line {line}"
    assert _scenario_error("uturn", overrides=["road={a: 1, a: 2}"]) == \
        "--set road={a: 1, a: 2}: value refused: duplicate key 'a' at line 1"


def test_anchors_aliases_and_merge_keys_are_read_as_yaml_defines_them(tmp_path):
    """Issue 24: a merge key `<<` was refused although valid YAML."""
    assert load_yaml_text("a: &x 1\nb: *x\n", where="f") == {"a": 1, "b": 1}
    data = load_yaml_text("base: &b {speed_mps: 5, duration_s: 3}\nrun: {<<: *b, duration_s: 4}\n", where="f")
    assert data == {"base": {"speed_mps": 5, "duration_s": 3}, "run": {"speed_mps": 5, "duration_s": 4}}
    shared = load_yaml_text("a: &t {q: [1, 2]}\nb: *t\n", where="f")
    shared["a"]["q"].append(3)          # each alias is its own copy: a --set on one leaves the other
    assert shared["b"] == {"q": [1, 2]}
    path = tmp_path / "merged.yaml"
    path.write_text("path:\n  segments:\n    - &straight {type: straight, length_m: 40}\n    - *straight\n"
                    "speed_mps: 5\n")
    assert load_scenario(str(path)).path.segments == ({"type": "straight", "length_m": 40},) * 2


def test_alias_bombs_and_recursive_aliases_are_refused_before_any_expansion(tmp_path):
    assert _yaml_error("b: *x\n") == "f.yaml: not valid YAML at line 1, column 4: found undefined alias 'x'"
    assert _yaml_error("a: &a [*a]\n") == "f.yaml: a recursive alias (a node that contains itself) at line 1"
    bomb = ["a0: &a0 [x, x, x, x, x, x, x, x, x, x]"]
    bomb += [f"a{i}: &a{i} [{', '.join([f'*a{i - 1}'] * 10)}]" for i in range(1, 10)]
    path = tmp_path / "bomb.yaml"
    path.write_text("\n".join(bomb) + "\ndescription: *a9\n")   # 10^10 strings if expanded
    assert _scenario_error(str(path)) == (f"bomb.yaml: aliases expand it to more than {MAX_EXPANDED_NODES} values "
                                          "at line 5")
    chain = ["a0: &a0 " + "[" * 40 + "]" * 40] + [f"a{i}: &a{i} [[*a{i - 1}]]" for i in range(1, 20)]
    assert _yaml_error("\n".join(chain) + "\n") == f"f.yaml: aliases nest it deeper than {MAX_DEPTH} levels at line 14"


def test_nesting_is_capped_instead_of_a_recursion_error():
    assert _yaml_error("a: " + "[" * MAX_DEPTH + "]" * MAX_DEPTH) == \
        f"f.yaml: nested deeper than {MAX_DEPTH} levels at line 1"
    assert _yaml_error("a: " + "[" * 5000 + "]" * 5000) == f"f.yaml: nested deeper than {MAX_DEPTH} levels at line 1"
    assert load_yaml_text("a: " + "[" * (MAX_DEPTH - 1) + "]" * (MAX_DEPTH - 1), where="f") is not None


def test_unbuildable_scalars_are_one_line():
    assert _yaml_error("a: 2001-13-45") == "f.yaml: not valid YAML (ValueError: month must be in 1..12)"
    assert _yaml_error("a: " + "9" * 5000).startswith("f.yaml: not valid YAML (ValueError: Exceeds the limit")


def test_files_must_be_regular_utf8_and_small(tmp_path):
    (tmp_path / "d.yaml").mkdir()
    fifo = tmp_path / "p.yaml"
    os.mkfifo(fifo)
    for target in (tmp_path / "d.yaml", fifo, "/dev/null"):
        assert _scenario_error(str(target)) == f"{target}: not a regular file (a scenario is a .yaml file)"
    bad = tmp_path / "latin.yaml"
    bad.write_bytes(b"name: caf\xe9\n")
    assert _scenario_error(str(bad)) == "latin.yaml: not UTF-8 text (byte 9)"
    big = tmp_path / "big.yaml"
    big.write_bytes(b"#" * (2 << 20))
    assert _scenario_error(str(big)) == f"big.yaml: {2 << 20} bytes; at most {1 << 20} are read"
    with pytest.raises(YamlError, match=r"^x: not a regular file$"):
        read_yaml_file(tmp_path / "d.yaml", where="x")


def test_vehicle_params_use_the_same_reader(tmp_path):
    path = tmp_path / "params.yaml"
    path.write_text("vehicle: {mass_kg: 600, mass_kg: 700}\n")
    with pytest.raises(ParameterError, match=rf"^{path}: duplicate key 'mass_kg' at line 1$"):
        load_vehicle_params(path)


def test_echoed_values_are_cut():
    assert shown("x" * 500) == "'" + "x" * (SHOWN_CHARS_MAX - 1) + "…"
    message = _scenario_error("uturn", overrides=[f"speed_mps={'a' * 5000}"])
    assert message == (f"--set speed_mps={'a' * (SHOWN_CHARS_MAX - 10)}…: speed_mps: expected a number, "
                       f"got '{'a' * (SHOWN_CHARS_MAX - 1)}…")
    assert _scenario_error("uturn", overrides=["duration_s=" + "9" * 400]).startswith(
        "--set duration_s=" + "9" * 49 + "…: duration_s: must be finite, got 9999")


def test_csv_rejects_underscores_and_reports_poles_in_one_line(tmp_path):
    path = tmp_path / "p.csv"
    path.write_text("x,y\n0,0\n2_6,1\n")
    with pytest.raises(CsvPathError) as info:
        load_path_csv(path, columns="xy", spacing_m=0.1)
    assert str(info.value) == (f"{path}: row 3: column x is not a decimal number (a value of 3 characters, not shown)"
                                "; accepted: numbers such as 12.5, -3 or 4.1e-2")
    path.write_text("lat,lon\n90,18\n89.9,18\n")
    with pytest.raises(CsvPathError) as info:
        load_path_csv(path, columns="latlon", spacing_m=0.1)
    assert str(info.value) == f"{path}: latitude must lie in (-90, 90) and longitude in [-180, 180] degrees"
    path.write_text("x,y\n0,0\n1e7,0\n")     # 1e9 points at 1 cm: refused before resampling
    with pytest.raises(CsvPathError) as info:
        load_path_csv(path, columns="xy", spacing_m=0.01)
    assert str(info.value) == (f"{path}: spacing_m: 1e+07 m of path at 0.01 m spacing is 1e+09 points, over "
                               f"the budget of 5e+06; raise spacing_m or shorten the path")


def test_csv_size_is_capped_before_reading(tmp_path, monkeypatch):
    import rcvsim.paths.path_csv

    path = tmp_path / "p.csv"
    path.write_text("x,y\n0,0\n1,0\n")
    monkeypatch.setattr(rcvsim.paths.path_csv, "CSV_BYTES_MAX", 8)
    with pytest.raises(CsvPathError) as info:
        load_path_csv(path, columns="xy", spacing_m=0.1)
    assert str(info.value) == f"{path}: 12 bytes, over the budget of 8 bytes; thin the recording (fewer rows)"


def test_csv_target_that_is_not_a_regular_file(tmp_path):
    (tmp_path / "d.csv").mkdir()
    path = tmp_path / "s.yaml"
    path.write_text(UTURN.replace("  uturn: {steer_fraction: 0.45, lead_in_m: 150.0, lead_out_m: 60.0}\n",
                                  "  csv: {file: d.csv}\n"))
    assert _scenario_error(str(path)) == "s.yaml: path.csv.file: d.csv is not a regular file"


def test_every_plants_options_are_checked_on_any_plant():
    for plant in ("bicycle", "mujoco"):
        scenario = load_scenario("uturn", overrides=["plant.mujoco.tyres=1"])
        with pytest.raises(ScenarioError) as info:
            build_world(scenario=scenario, controller="dynamic-4ws", plant=plant)
        assert str(info.value) == ("--set plant.mujoco.tyres=1: plant.mujoco.tyres: unknown key; "
                                   "accepted: timestep_s, friction, visual_road")


@pytest.mark.parametrize(("override", "expected"), [
    ("plant.mujoco.timestep_s=1e-9", "--set plant.mujoco.timestep_s=1e-9: plant.mujoco.timestep_s: must be >= 0.0001, "
                                     "got 1e-09"),
    ("plant.bicycle.step_s=1e-9", "--set plant.bicycle.step_s=1e-9: plant.bicycle.step_s: must be >= 0.0001, "
                                  "got 1e-09"),
    ("plant.bicycle.step_s=0.05",
     "--set plant.bicycle.step_s=0.05: plant.bicycle.step_s: must be <= the control period ts_s = 0.03 s, got 0.05"),
    ("duration_s=1e308", "uturn.yaml: duration_s / ts_s = 1e+308 s / 0.03 s is inf control steps, over the "
                         "budget of 2e+05; lower duration_s or raise the controller's ts_s"),
    ("duration_s=1e7", "uturn.yaml: duration_s / ts_s = 1e+07 s / 0.03 s is 3.33e+08 control steps, over the "
                       "budget of 2e+05; lower duration_s or raise the controller's ts_s"),
    ("path.spacing_m=1e-9", "--set path.spacing_m=1e-9: path: spacing_m: 150 m of path at 1e-09 m spacing is "
                            "1.5e+11 points, over the budget of 5e+06; raise spacing_m or shorten the path"),
    ("noise.rtk_m=1e308", "--set noise.rtk_m=1e308: noise.rtk_m: must be <= 1000, got 1e+308"),
])
def test_budgets_are_refused_before_work(override, expected):
    plant = "mujoco" if "mujoco" in override else "bicycle"
    with pytest.raises(ScenarioError) as info:
        build_world(scenario=load_scenario("uturn", overrides=[override]), controller="dynamic-4ws", plant=plant)
    assert str(info.value) == expected
    assert CONTROL_STEPS_MAX == 200_000 and PATH_POINTS_MAX == 5_000_000 and QP_BYTES_MAX == 512 << 20


def test_condensed_qp_beyond_its_budget_is_refused_before_allocation(monkeypatch):
    """The thesis's hp 24, hc 19 against a budget lowered to 64 KiB (a horizon range may refuse
    a huge hp first; the memory check holds whatever that range is)."""
    import mpc.controller

    monkeypatch.setattr(mpc.controller, "QP_BYTES_MAX", 64 << 10)
    monkeypatch.setattr(mpc.controller, "QpBuilder", None)   # never reached: it allocates the buffers
    with pytest.raises(ScenarioError) as info:
        build_world(scenario=load_scenario("uturn"), controller="dynamic-4ws", plant="bicycle")
    assert str(info.value) == ("uturn.yaml: controllers.dynamic-4ws.hp: the condensed QP of hp 24, hc 19 needs "
                               "~0.1684 MiB, over the budget of 0.0625 MiB; lower hp or hc")
    assert condensed_qp_bytes(hp=10**6, hc=19, nz=6, nu=3) > QP_BYTES_MAX   # the issue's mpc.hp=1000000


def test_huge_segments_are_refused_before_allocation(tmp_path):
    with pytest.raises(PathError, match=r"^spacing_m: 1e\+30 m of path at 0.01 m spacing is 1e\+32 points"):
        build_path([Straight(length_m=1e30)], spacing_m=0.01)
    path = tmp_path / "uturn.yaml"
    path.write_text(UTURN.replace("  uturn: {steer_fraction: 0.45, lead_in_m: 150.0, lead_out_m: 60.0}\n",
                                  "  segments: [{type: clothoid, length_m: 100, curvature_end_1pm: 1e30}]\n"))
    scenario = load_scenario(str(path))
    with pytest.raises(ScenarioError) as info:
        build_world(scenario=scenario, controller="dynamic-4ws", plant="bicycle")
    assert str(info.value) == ("uturn.yaml: path: segments[0].clothoid: 100 m turning to curvature 1e+30 1/m "
                               "needs 1.6e+34 quadrature nodes, over the budget of 2e+07; shorten it or lower "
                               "|curvature_end_1pm|")


def test_condensed_qp_estimate_bounds_the_arrays_it_allocates(rng):
    """The budget's estimate is no smaller than the bytes of Phi, Gamma and H actually built
    (and within a factor 4 of them) for a dynamic 4WS model at thesis and at large horizons."""
    nz, nu = 6, 3
    for hp, hc in ((24, 19), (200, 200), (400, 50)):
        a = np.tile(np.eye(nz), (hp, 1, 1)) + 0.01 * rng.standard_normal((hp, nz, nz))
        b = rng.standard_normal((hp, nz, nu))
        qp = build_qp(a=a, b=b, z0_error=np.ones(nz), hc=hc, q_diag=np.ones(nz), p_diag=np.ones(nz),
                      r_diag=np.ones(nu), u_ref=np.zeros((hp, nu)), u_prev=np.zeros(nu),
                      u_min=-np.ones(nu), u_max=np.ones(nu), rate_min_per_step=-np.ones(nu),
                      rate_max_per_step=np.ones(nu))
        built = qp.phi.nbytes + qp.gamma.nbytes + qp.hessian.nbytes
        estimate = condensed_qp_bytes(hp=hp, hc=hc, nz=nz, nu=nu)
        assert built <= estimate <= 4 * built


def test_a_symbolic_link_loop_is_one_line_for_a_scenario_and_its_data_file(tmp_path):
    """pathlib raises RuntimeError on a link that leads back to itself (issue 24: a traceback)."""
    from rcvsim.inputs.scenario import load_scenario

    loop = tmp_path / "loop.yaml"
    loop.symlink_to(loop)
    with pytest.raises(ScenarioError) as info:
        load_scenario(str(loop))
    assert str(info.value) == f"{loop}: cannot read scenario file (a symbolic link that loops back on itself)"
    scenario = tmp_path / "uses_loop.yaml"
    scenario.write_text("name: t\nspeed_mps: 5\npath:\n  csv: {file: loop.yaml}\n")
    with pytest.raises(ScenarioError) as info:
        load_scenario(str(scenario))
    assert str(info.value) == ("uses_loop.yaml: path.csv.file: loop.yaml: cannot be opened "
                               "(a symbolic link that loops back on itself)")
