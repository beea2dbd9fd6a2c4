"""The refinement of a recorded road as a curvature profile against arc length
(rcvsim.paths.curvature_fit, `refine: curvature`)."""

from __future__ import annotations

import math

import numpy as np
import pytest
from path_errors import heading_error_rad

from rcvsim.cli import main
from rcvsim.paths import curvature_fit
from rcvsim.paths.path import Arc, Clothoid, Straight, build_path
from rcvsim.paths.path_fit import FitSettings, fit_recorded_path

CURVATURE = FitSettings(refinement="curvature")
SPLINE = FitSettings(refinement="none")


@pytest.mark.parametrize("offset_m", [0.0, 0.7])
@pytest.mark.parametrize("refinement, heading_max_rad", [("curvature", 0.037), ("knots", 0.03)])
def test_the_refinements_lower_the_heading_bias_of_a_clothoid_arc_turn(offset_m, refinement, heading_max_rad):
    """Noise-free fixes every 2 m on an R 10 m turn with 5 m clothoids, smoothed for a stated
    5 cm: what is left is the fit's bias. The spline rounds the corners of the curvature profile
    (measured 0.039-0.040 rad), the curvature refinement less (0.035-0.036 rad), the free knots
    do not (0.023-0.026 rad, what is left being their prior's share on the clothoids).
    Deterministic fits: the margins (0.002-0.004 rad) are far above round-off."""
    truth = build_path([Straight(30.0), Clothoid(5.0, 0.1), Arc(10.0, 1.5), Clothoid(5.0, 0.0), Straight(30.0)],
                       spacing_m=0.01)
    xy = truth.point_at(np.arange(offset_m, truth.length_m, 2.0))
    spline, _ = fit_recorded_path(xy, spacing_m=0.05, noise_m=0.05, settings=SPLINE)
    refined, report = fit_recorded_path(xy, spacing_m=0.05, noise_m=0.05,
                                        settings=FitSettings(refinement=refinement))
    assert report.refinement == refinement and report.as_metrics()["path_fit_refinement"] == refinement
    assert heading_error_rad(spline, truth) > 0.038
    assert heading_error_rad(refined, truth) < heading_max_rad
    assert report.max_abs_curvature_1pm == pytest.approx(0.1, abs=0.01)


def test_a_noise_free_circle_is_recovered_and_the_loop_closes():
    """A circle is exact in the model (constant curvature, no corners to round): fixes every
    0.5 m, a stated 1 cm. Tolerances: the spline start is off by ~1e-4 1/m and Gauss-Newton
    stops at a relative gain of 1e-5; the integration's own error is ~1e-7 m per cell."""
    radius = 20.0
    angle = np.arange(0.0, 2.0 * math.pi, 0.5 / radius)
    xy = radius * np.stack([np.cos(angle), np.sin(angle)], axis=1)
    path, report = fit_recorded_path(xy, spacing_m=0.05, noise_m=0.01, settings=CURVATURE)
    assert report.closed
    np.testing.assert_allclose(path.curvature_1pm, 1.0 / radius, atol=2e-4)
    assert np.max(np.abs(np.hypot(*path.points_xy.T) - radius)) < 2e-3
    assert report.residual_rms_m < 1e-3
    # Closed: one step past the last point is the first, turned by a whole turn.
    step = path.s_m[1]
    last_to_first = np.hypot(*(path.points_xy[0] - path.points_xy[-1]))
    assert last_to_first == pytest.approx(step, rel=1e-3)
    assert path.heading_rad[-1] + step / radius - path.heading_rad[0] == pytest.approx(2.0 * math.pi, abs=1e-3)


@pytest.mark.parametrize("refinement, heading_max_rad", [("curvature", 0.03), ("knots", 0.015)])
def test_a_noisy_loop_of_lines_arcs_and_clothoids_closes(refinement, heading_max_rad):
    """Measured heading error: the free knots 0.0105 rad (the spline 0.019)."""
    rng = np.random.default_rng(4)
    oval = [Straight(40.0), Clothoid(6.0, 1 / 12.0), Arc(12.0, math.pi - 0.5), Clothoid(6.0, 0.0)] * 2
    truth = build_path(oval, spacing_m=0.01)
    xy = truth.point_at(np.arange(0.0, truth.length_m - 0.5, 1.0)) + rng.normal(0.0, 0.03, (int(truth.length_m), 2))
    path, report = fit_recorded_path(xy, spacing_m=0.05, settings=FitSettings(refinement=refinement))
    assert report.closed and report.refinement == refinement
    step = path.s_m[1]
    # The seam is as smooth as anywhere: position and heading continue across it.
    assert np.hypot(*(path.points_xy[0] - path.points_xy[-1])) == pytest.approx(step, rel=0.01)
    seam_turn = path.heading_rad[0] + 2.0 * math.pi - path.heading_rad[-1]
    assert abs(seam_turn - step * path.curvature_1pm[-1]) < 1e-3
    assert heading_error_rad(path, truth) < heading_max_rad


def test_the_jacobian_matches_finite_differences():
    """The analytic Jacobian against central differences of the residuals, at the fixes' feet
    (where the distance's change along the curve vanishes, which the Jacobian leaves out).
    Tolerance 1e-6 of each row's largest entry: steps of 1e-6 on residuals up to ~1e3 leave
    ~1e-10 / 1e-6 of round-off and ~1e-12 of truncation (measured: 3e-9)."""
    rng = np.random.default_rng(0)
    for closed in (False, True):
        layout = curvature_fit._layout(s_lo=0.0 if closed else -2.0, s_hi=62.0, closed=closed, knot_step_m=0.5)
        kappa = rng.normal(0.0, 0.05, layout.knots)
        state = curvature_fit._State(kappa, rng.normal(0.0, 0.3, layout.segments),
                                     rng.normal(0.0, 1.0, (layout.segments, 2)), kappa)
        s = np.sort(rng.uniform(0.0, 60.0, 50))
        shot = curvature_fit._shoot(layout, state, with_jacobian=True)
        _, _, on_curve, _ = curvature_fit._evaluate(layout, shot, curvature_fit._place(layout, s))
        pts = on_curve + rng.normal(0.0, 0.2, on_curve.shape)
        for _ in range(10):
            s = curvature_fit._project(layout, shot, pts, s, layout.s0, 62.0)
        problem = curvature_fit._Problem(layout, pts, rng.uniform(0.5, 2.0, 50), 0.1, 10.0, 1, layout.s0, 62.0)
        jac = curvature_fit._jacobian(problem, state, shot, s).toarray()
        numeric = np.zeros_like(jac)
        for k in range(jac.shape[1]):
            delta = np.zeros(jac.shape[1])
            delta[k] = 1e-6
            values = curvature_fit.KnotValues()
            ahead, behind = (curvature_fit._step(state, delta, sign, values) for sign in (1.0, -1.0))
            numeric[:, k] = (curvature_fit._residuals(problem, ahead, curvature_fit._shoot(layout, ahead,
                                                                                           with_jacobian=False), s)
                             - curvature_fit._residuals(problem, behind, curvature_fit._shoot(layout, behind,
                                                                                              with_jacobian=False),
                                                        s)) / 2e-6
        scale = np.max(np.abs(jac), axis=1, keepdims=True)
        assert np.max(np.abs(numeric - jac) / scale) < 1e-6


def test_a_bad_refine_value_is_one_line(tmp_path, capsys):
    body = "x,y\n" + "\n".join(f"{0.5 * i},0" for i in range(40)) + "\n"
    (tmp_path / "a.csv").write_text(body)
    source = tmp_path / "s.yaml"
    source.write_text("path: {csv: {file: a.csv, columns: xy, refine: sharp}}\nspeed_mps: 5\n")
    code = main(["run", str(source), "--plant", "bicycle", "--controller", "pure-pursuit",
                 "--out", str(tmp_path / "run"), "--quiet"])
    err = capsys.readouterr().err.strip()
    assert code == 2 and "\n" not in err
    assert err == "error: s.yaml: path.csv.refine: unknown 'sharp'; accepted: none, curvature, knots"


def test_refine_is_only_for_the_spline_and_the_setting_is_checked(tmp_path, capsys):
    (tmp_path / "a.csv").write_text("x,y\n" + "\n".join(f"{0.5 * i},0" for i in range(40)) + "\n")
    source = tmp_path / "s.yaml"
    source.write_text("path: {csv: {file: a.csv, columns: xy, conditioning: thesis, refine: curvature}}\n"
                      "speed_mps: 5\n")
    code = main(["run", str(source), "--plant", "bicycle", "--controller", "pure-pursuit",
                 "--out", str(tmp_path / "run"), "--quiet"])
    assert code == 2
    assert capsys.readouterr().err.strip().endswith("path.csv.refine: only used with conditioning: spline")
    with pytest.raises(ValueError, match="refinement: must be one of none, curvature, knots, got 'sharp'"):
        FitSettings(refinement="sharp")
