"""The free-knot refit of a recorded road (rcvsim.paths.knot_fit, `refine: knots`): lines, arcs and
clothoids with few knots at free places."""

from __future__ import annotations

import numpy as np
import pytest
from path_errors import heading_error_rad

from rcvsim.paths.knot_fit import FreeKnots, douglas_peucker
from rcvsim.paths.path_fit import FitSettings, fit_recorded_path
from rcvsim.paths.track_generator import TrackSpec, recording

KNOTS = FitSettings(refinement="knots")
SPLINE = FitSettings(refinement="none")


def _profile(closed: bool, slope_weight: float = 0.0):
    grid = np.arange(0.0, 50.0, 0.5) if closed else np.arange(0.0, 50.01, 0.5)
    profile = FreeKnots(grid, closed, 0.0, 50.0, 0.25, 0.0, slope_weight)
    places = np.array([7.3, 15.1, 22.7, 30.2, 41.9])     # none on a grid point
    values = np.random.default_rng(1).normal(0.0, 0.1, 6 if closed else 7)
    return profile, np.concatenate([values, places])


def _numeric(f, params: np.ndarray) -> np.ndarray:
    """Central differences, step 1e-7: no knot crosses a grid point, so f is smooth there and
    the truncation error is ~1e-14; round-off on values ~0.1-1 is ~1e-16 / 1e-7 = 1e-9."""
    columns = []
    for k in range(len(params)):
        delta = np.zeros(len(params))
        delta[k] = 1e-7
        columns.append((f(params + delta) - f(params - delta)) / 2e-7)
    return np.stack(columns, axis=1)


@pytest.mark.parametrize("closed", [False, True])
def test_the_grid_values_and_the_prior_match_finite_differences(closed):
    profile, params = _profile(closed, slope_weight=3.0)
    np.testing.assert_allclose(profile.chain(params).toarray(), _numeric(profile.kappa, params), atol=1e-7)
    _, jac = profile.prior(params)
    np.testing.assert_allclose(jac.toarray(), _numeric(lambda p: profile.prior(p)[0], params), atol=1e-7)


def test_a_step_that_would_reorder_the_knots_is_refused_or_shortened():
    profile, params = _profile(False)
    m = 7
    # Moving the second knot 20 m on is clipped to 45 % of its gaps; the order holds.
    moved = profile.moved(params, np.concatenate([np.zeros(m), [0.0, 20.0, 0.0, 0.0, 0.0]]))
    assert moved is not None and np.all(np.diff(profile.split(moved)[0]) > 0.0)
    assert moved[m + 1] == pytest.approx(15.1 + 0.45 * (22.7 - 15.1))


def test_douglas_peucker_keeps_the_corners_of_a_piecewise_linear_profile():
    s = np.arange(0.0, 60.01, 0.5)
    kappa = np.interp(s, [0.0, 20.0, 25.0, 40.0, 45.0, 60.0], [0.0, 0.0, 0.1, 0.1, 0.0, 0.0])
    corners = douglas_peucker(s, kappa, 1e-6)
    np.testing.assert_array_equal(s[corners], [0.0, 20.0, 25.0, 40.0, 45.0, 60.0])


@pytest.mark.parametrize("spacing_m, noise_m", [(0.1, 0.03), (0.5, 0.1), (1.2, 0.04)])
def test_a_sinusoidal_road_is_no_worse_than_with_the_spline(spacing_m, noise_m):
    """A slalom whose curvature is a sinusoid (not few clothoids): the knots need many pieces
    and still follow it (measured 0.004-0.016 rad against the spline's 0.014-0.036)."""
    rec = recording(TrackSpec(shape="sine", seed=7, radius_m=15.0, sample_spacing_m=spacing_m, noise_m=noise_m,
                              fmt="xy"))
    spline, _ = fit_recorded_path(rec.xy, spacing_m=0.05, settings=SPLINE)
    knots, _ = fit_recorded_path(rec.xy, spacing_m=0.05, settings=KNOTS)
    assert heading_error_rad(knots, rec.truth) <= heading_error_rad(spline, rec.truth)


def test_the_spline_stays_where_the_knots_are_worse_by_their_own_criterion():
    """The slalom at 1.8 m / 8 cm: the free-knot fit's BIC is above the spline's (128.3 against
    118.9 measured, a margin far above round-off), so the spline's fit is used, unchanged."""
    rec = recording(TrackSpec(shape="sine", seed=7, radius_m=15.0, sample_spacing_m=1.8, noise_m=0.08, fmt="xy"))
    spline, _ = fit_recorded_path(rec.xy, spacing_m=0.05, settings=SPLINE)
    knots, report = fit_recorded_path(rec.xy, spacing_m=0.05, settings=KNOTS)
    assert report.refinement == "none"
    np.testing.assert_array_equal(knots.points_xy, spline.points_xy)
