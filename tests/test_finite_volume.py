"""physics/finite_volume.py: Aris's moments of a release at one height by finite volumes, the
mender of the rows the high-order bases state badly (transverse.mend_by_finite_volumes).

References, all independent of this solver's mesh and code: the graded finite elements
(physics/resolvent.py) where they state themselves good to 1e-9; a fine finite-volume solve on
another mesh (s = u^4, 20000 cells; tests/test_moments.py); closed forms (pure diffusion with
no shear, the mean of a uniform layer). Tolerances: the solver's own stated error, which must
cover its actual error (it is the mender's whole basis for choosing), plus the reference's."""

import math

import numpy as np
import pytest

from granudisp import estimate, scenario_from_dict
from granudisp.physics import finite_volume, moments

PE = 1.0 / 3.5e-4  # the laboratory chute of 0.5 mm beads, 1 cm deep, at 1 m/s: v h / D0


@pytest.mark.parametrize("alpha, c, b, s0, tau", [
    (1.5, 0.0, 1.0, 1.0, 1e-4),   # Bagnold, bed release, just after
    (1.5, 0.0, 1.0, 0.3, 0.01),   # mid-depth
    (2.5, 0.0, 1.0, 0.3, 1.0),    # mixing
    (1.0, 1.0, 0.0, 0.6, 0.05),   # Couette, constant D
    (1.5, 0.5, 0.5, 0.0, 0.02),   # Hwang–Hogg-like: D = c + b s^(alpha-1), surface release
])
def test_within_its_stated_error_of_the_graded_elements_where_those_are_converged(alpha, c, b, s0, tau):
    reference = moments.power_runout_moments(alpha, c, b, s0, [tau], PE)
    assert reference.sigma_error[0] < 1e-7 and reference.skewness_error[0] < 1e-6  # a reference here
    found = finite_volume.point_release_moments(finite_volume.power_layer(alpha, c, b), s0, tau, PE)
    assert abs(math.sqrt(found.variance / reference.variance[0]) - 1.0) <= found.sigma_error + 1e-7
    assert abs(found.skewness - reference.skewness[0]) <= found.skewness_error + 1e-6
    assert found.sigma_error < 1e-4 and found.skewness_error < 1e-3  # and it is useful there
    # the mean (the engine keeps the elements' own; here second order) to 1e-5 of the spread
    assert abs(found.mean - reference.mean[0]) <= 1e-5 * math.sqrt(found.variance)


@pytest.mark.parametrize("tau, skewness", [(0.035, -0.0717269), (0.105, -26.6444), (0.35, -24.1397)])
def test_the_surface_release_the_elements_could_not_do(tau, skewness):
    """Savage–Dai alpha = 2.5 at the surface before mixing, against the u^4 finite-volume solve of
    tests/test_moments.py (its own error below 1e-5 in sigma, 3e-5 in the skewness)."""
    import sys
    from pathlib import Path

    sys.path.insert(0, str(Path(__file__).parent))
    from test_moments import _finite_volume_moments

    _, sd, expected = _finite_volume_moments(2.5, PE, tau)
    assert expected == pytest.approx(skewness, abs=1e-4)
    found = finite_volume.point_release_moments(finite_volume.power_layer(2.5, 0.0, 1.0), 0.0, tau, PE)
    assert abs(math.sqrt(found.variance) / sd - 1.0) <= found.sigma_error + 1e-5
    assert abs(found.skewness - expected) <= found.skewness_error + 3e-5


def test_pure_diffusion_is_two_d_t_and_a_uniform_layer_has_no_skewness():
    """Without shear (Pe = 0) and with constant D the variance is exactly 2 D t at every time and
    the skewness 0 (the axial noise is Gaussian). To 1e-7 (measured 4e-8 at tau = 0.3: rounding in
    the stiffest rows, whose rates reach STIFFEST/tau), far below the solver's stated errors."""
    layer = finite_volume.power_layer(1.0, 2.0, 0.0)  # D/D0 = 2 everywhere
    for s0, tau in ((0.0, 1e-3), (0.4, 0.3), (1.0, 5.0)):
        found = finite_volume.point_release_moments(layer, s0, tau, 0.0)
        assert found.variance == pytest.approx(4.0 * tau, rel=1e-7)
        assert abs(found.third) <= 1e-7 * found.variance**1.5


def test_the_floor_layer_is_the_power_layer_where_the_floor_does_not_bind():
    """max(s^(alpha-1), phi) with phi far below s^(alpha-1) on [0, 1] (alpha < 1: s^(alpha-1) >= 1)
    is the plain power law: the antiderivatives agree to rounding, on either side of alpha = 1."""
    s = np.linspace(0.0, 1.0, 101)
    plain = finite_volume.power_layer(0.7, 0.0, 1.0)
    floored = finite_volume.floor_layer(0.7, 0.5)
    np.testing.assert_allclose(floored.D_integral(s), plain.D_integral(s), rtol=1e-14, atol=1e-16)
    high = finite_volume.floor_layer(2.0, 1e-300)
    np.testing.assert_allclose(high.D_integral(s), finite_volume.power_layer(2.0, 0.0, 1.0).D_integral(s),
                               rtol=1e-14, atol=1e-300)
    # binding everywhere: alpha > 1 with phi >= 1 is the constant phi
    np.testing.assert_allclose(finite_volume.floor_layer(1.5, 2.0).D_integral(s), 2.0 * s, rtol=1e-15)


def test_the_mesh_is_graded_to_the_release_and_the_walls():
    """Edges increase from 0 to 1, s0 is one of them, neighbouring cells differ by at most the
    grading ratio (no sliver where two sequences meet, beyond a factor 2), and where D vanishes
    at the surface (Savage–Dai alpha = 2.5) the first cell is far below the diffusion length."""
    layer = finite_volume.power_layer(2.5, 0.0, 1.0)
    for s0 in (0.0, 0.3, 1.0):
        edges = finite_volume.graded_cells(layer.D_at, s0, 0.05)
        width = np.diff(edges)
        assert edges[0] == 0.0 and edges[-1] == 1.0 and np.all(width > 0.0) and s0 in edges
        ratio = width[1:] / width[:-1]
        assert np.all((ratio < 2.0) & (ratio > 0.5))
    surface = finite_volume.graded_cells(layer.D_at, 0.0, 0.05)
    assert np.diff(surface)[0] < 1e-3 * finite_volume.diffusion_length(layer.D_at, 0.0, 0.05)


FLOORED_SURFACE = {"name": "floored surface release", "kind": "chute", "material": {"d": "0.5 mm", "chi": 0.04},
                   "flow": {"h": "1 cm", "mean_speed": "1 m/s", "length": "1 m", "release": "surface",
                            "profile": {"shape": "power", "alpha": 2.5}},
                   "diffusivity": {"model": "savage-dai", "floor": "3.5e-11 m^2/s"}}


def test_the_engine_mends_a_floored_surface_release():
    """The floor D = max(chi d^2 |dv/dz|, 3.5e-11 m^2/s) (phi = 1e-5 of D0), released at the
    surface, 1 m of chute (tau = 0.035): the floored eigenbasis gave a skewness of -1.15 stated
    good to 5e-5 (its skewness had no estimate). An independent finite-volume solve on another
    mesh (u^2, 40000 cells, which agrees with 20000 cells to 2e-6) gives -0.15457; the engine must
    now be within its stated skewness error of that."""
    result = estimate(scenario_from_dict(FLOORED_SURFACE), distribution=False)
    assert abs(result.skewness - (-0.15457)) <= result.skewness_error + 1e-5
    assert result.skewness_error < 1e-2 and result.moment_error < 1e-3


SURFACE_RELEASE = {"name": "surface release", "kind": "chute", "material": {"d": "0.5 mm", "chi": 0.04},
                   "flow": {"h": "1 cm", "mean_speed": "1 m/s", "length": "1 m", "release": "surface",
                            "profile": {"shape": "power", "alpha": 2.5}},
                   "diffusivity": {"model": "savage-dai"}}


def test_the_engine_mends_the_surface_release_on_a_one_metre_chute():
    """The power-family path end to end: Savage–Dai alpha = 2.5 released at the surface, 1 m
    (tau = 0.035): the graded elements state the skewness only to 19 there; the engine reports the
    finite-volume answer, within its stated error of the u^4 reference (-0.0717269), and states
    sigma and the skewness apart (1e-3 and better here)."""
    import copy

    result = estimate(scenario_from_dict(SURFACE_RELEASE), distribution=False)
    assert abs(result.skewness - (-0.0717269)) <= result.skewness_error + 1e-5
    assert result.skewness_error < 1e-3 and result.moment_error < 1e-4


def test_a_check_that_does_not_converge_is_not_an_error_of_zero():
    """Savage–Dai alpha = 2.7 at the surface, 0.215 m (a second read's sweep): a check basis's
    variance came out negative, its nan was dropped by a maximum, and the engine printed a
    skewness of -7e6 stated good to 0, with no warning. Now the estimate is infinite, the mender
    runs, and the answer is the finite volumes' (the tracer has barely left the surface: a
    skewness ~0, stated to 1e-4 or better), or else a warning says the moments did not converge."""
    import copy

    data = copy.deepcopy(SURFACE_RELEASE)
    data["flow"].update(length="0.21547399 m", profile={"shape": "power", "alpha": 2.7})
    result = estimate(scenario_from_dict(data), distribution=False)
    assert result.moment_error < 1e-3 and result.skewness_error < 1e-3 and abs(result.skewness) < 1e-3
    coarse, fine = moments.power_third_moment_models(2.7, 0.0, 1.0, 0.0)
    tau = result.t_advection * result.D0 / result.h**2
    raw = moments.power_runout_moments(2.7, 0.0, 1.0, 0.0, [tau], result.Pe)
    assert not raw.skewness_error[0] <= 1e-3  # the elements alone do not claim it (nan or large)
