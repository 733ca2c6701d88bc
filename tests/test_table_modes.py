"""Modes on profile tables (physics/table_modes.py): graded macro elements give the answer of
the table's own intervals, a fine table of the power family converges to its exact answers, and
the size of the problem stops growing with the rows."""

import numpy as np
import pytest

from granudisp.physics import mixing, moments, table_modes

ALPHA = 1.5  # Bagnold
PE = 200.0


def power_table(rows: int, alpha: float = ALPHA):
    """The power family with Savage–Dai D sampled at equally spaced heights, in the power
    family's own units (D/D0 = s^(alpha-1), D0 the bed value): nodes, D/D0 there, w there."""
    s = np.linspace(0.0, 1.0, rows)
    return s, s ** (alpha - 1.0), 1.0 / alpha - (1.0 + alpha) / alpha * s**alpha


def variance(s_nodes, Dt, w_nodes, p, release=None, tau=0.1, **options):
    spectrum = table_modes.table_spectrum(s_nodes, Dt[:-1], Dt[1:], p, **options)
    model = moments.MomentModel.from_spectrum(spectrum, np.interp(spectrum.s, s_nodes, w_nodes), release)
    return model.variance([tau], PE)[0]


def test_a_short_table_is_not_grouped():
    """Up to MAX_ELEMENTS intervals every table interval is its own element (the discretisation
    that served the shipped 21-row DEM table; its digits are unchanged)."""
    s = np.linspace(0.0, 1.0, table_modes.MAX_ELEMENTS + 1)
    assert np.array_equal(table_modes.element_edges(s), np.arange(s.size))


@pytest.mark.parametrize("focus", [None, 0.3])
def test_macro_elements_are_graded_towards_the_ends_and_the_release(focus):
    """Each element is whole table intervals, at most 1/MAX_ELEMENTS wide and at most GRADING
    times its distance to the nearer end (or to the focus), unless it is a single interval."""
    s = np.linspace(0.0, 1.0, 2001)
    cuts = table_modes.element_edges(s, focus=focus)
    assert cuts[0] == 0 and cuts[-1] == s.size - 1 and np.all(np.diff(cuts) >= 1)
    a, b = s[cuts[:-1]], s[cuts[1:]]
    distance = np.minimum(a, 1.0 - b)
    if focus is not None:
        distance = np.minimum(distance, np.maximum(np.maximum(a - focus, focus - b), 0.0))
    single = np.diff(cuts) == 1
    assert np.all(single | (b - a <= np.minimum(1.0 / table_modes.MAX_ELEMENTS, table_modes.GRADING * distance)
                            + 1e-15))
    assert single[0] and single[-1]  # the table's own intervals next to both ends
    assert cuts.size - 1 < 120  # against 2000 intervals


def test_grouped_elements_meet_the_tables_own_intervals():
    """A 120-row table: macro elements (degrees 5 uniform, 8 at a height with the focus there)
    against one element per table interval. Measured: mu_1 agrees to 6e-14, the variance to
    5e-14 (uniform), 1.2e-11 (a release at s0 = 0.02, next to the surface where D vanishes) and
    8e-13 (s0 = 0.3), at tau = 0.017 (short: the release is still a sharp peak); the tolerances
    allow 100x or more, still far below the 1e-8 the moments promise."""
    s, Dt, w = power_table(120)
    K = s.size - 1
    grouped = table_modes.first_rate(s, Dt[:-1], Dt[1:], 7)
    own = table_modes.first_rate(s, Dt[:-1], Dt[1:], 7, elements=K)
    assert grouped == pytest.approx(own, rel=1e-11)
    assert variance(s, Dt, w, 5, tau=0.017) == pytest.approx(variance(s, Dt, w, 5, tau=0.017, elements=K), rel=1e-10)
    for s0 in (0.02, 0.3):
        fine = variance(s, Dt, w, 8, s0, tau=0.017, elements=K)
        assert variance(s, Dt, w, 8, s0, tau=0.017, focus=s0) == pytest.approx(fine, rel=1e-9)


def test_a_refined_table_converges_to_the_power_family():
    """Sampled at N heights, the Bagnold profile with D = D0 s^(1/2) is the exact problem up to
    the piecewise-linear v and D between the heights, an error of order N^-2 (measured: mu_1
    -1.4e-5 at N = 200, -8.0e-7 at 800; the variance at tau = 0.1 -1.0e-5 and -6.5e-7).
    References independent of the table code: mu_1 from the Bessel zero (scipy), the variance
    from the power family's mapped Jacobi basis (size 64). Checked: the error at 800 is below
    2e-6 and falls by at least 3.5x per doubling of N (4x for N^-2; 3.5 allows for the
    higher-order terms seen, ratio 4.1-4.4 measured)."""
    from scipy.optimize import brentq
    from scipy.special import jv

    nu = 1.0 / (3.0 - ALPHA)
    mu_exact = ((3.0 - ALPHA) / 2.0) ** 2 * brentq(lambda x: jv(nu, x), 1.0, 6.0) ** 2
    var_exact = moments.power_moment_model(ALPHA, 0.0, 1.0, None, 64).variance([0.1], PE)[0]
    errors = []
    for rows in (200, 400, 800):
        s, Dt, w = power_table(rows)
        errors.append((mixing.table_mixing(s, Dt[:-1], Dt[1:]).mu / mu_exact - 1.0,
                       variance(s, Dt, w, 5) / var_exact - 1.0))
    errors = np.abs(np.array(errors))
    assert np.all(errors[-1] < 2e-6)
    assert np.all(errors[:-1] / errors[1:] > 3.5)


def test_the_problem_size_stops_growing_with_the_rows():
    """The cost driver is the number of modes (dense eigen-decomposition, and the moment
    matrices): from 800 to 5000 rows it grows only with the logarithmic grading at the ends
    (measured 299 -> 329 at degree 5), where the table's own intervals used to give 4 per row."""
    sizes = []
    for rows in (800, 5000):
        s, Dt, _ = power_table(rows)
        sizes.append(table_modes.table_spectrum(s, Dt[:-1], Dt[1:], 5).mu.size)
    assert sizes[0] < 400 and sizes[1] < 1.25 * sizes[0]


@pytest.mark.parametrize("rows, focus", [(30, None), (30, 0.4), (800, None), (800, 0.5), (5000, 0.3)])
def test_the_element_products_are_the_dense_sums_over_the_nodes(rows, focus):
    """The moment matrices int f phi_j phi_k (f = w and Dt; phi_0 = 1) of a table come from the
    element matrices, Y^T G Y, instead of the dense phi^T diag(weights f) phi over the nodes
    (0.23 s a model at 800 rows, 2.4 s at 5000). Same rule, same sums in another order: they
    agree to rounding, measured 2.3e-13 of the largest entry at 5000 rows (39,992 nodes) and
    below 5e-14 up to 800; 1e-12 allows the sums' rounding growth and nothing else (a sign or
    a missed element is of order 1)."""
    from dataclasses import replace

    s, Dt, w_nodes = power_table(rows)
    spectrum = table_modes.table_spectrum(s, Dt[:-1], Dt[1:], 8, focus=focus)
    dense = replace(spectrum, _products=None)
    for f in (np.interp(spectrum.s, s, w_nodes), spectrum.Dt):
        found, expected = spectrum.products(f), dense.products(f)
        assert found.shape == expected.shape == (spectrum.mu.size + 1,) * 2
        assert np.max(np.abs(found - expected)) <= 1e-12 * np.max(np.abs(expected))


def _sampled_bagnold(rows):
    """The same sampled Bagnold flow in SI units (h = 2 cm, v_mean = 0.2 m/s, D_bed = 1e-6 m^2/s),
    with the exact D_eff (paper Eq. 17, f = 3/55 on the bed scale) and lambda_1 (Bessel zero)."""
    from scipy.optimize import brentq
    from scipy.special import jv

    h, v_mean, D_bed = 0.02, 0.2, 1e-6
    z = np.linspace(0.0, h, rows)
    s = 1.0 - z / h
    v = (1 + ALPHA) / ALPHA * v_mean * (1 - s**ALPHA)
    nu = 1.0 / (3.0 - ALPHA)
    lam = ((3.0 - ALPHA) / 2.0) ** 2 * brentq(lambda x: jv(nu, x), 1.0, 6.0) ** 2 * D_bed / h**2
    D_eff = D_bed / ALPHA * (1.0 + 3.0 / 55.0 * (v_mean * h / D_bed) ** 2)
    return z, v, D_bed * s ** (ALPHA - 1.0), D_eff, lam


@pytest.mark.parametrize("rows", [21, 81])
def test_the_resolution_estimate_tracks_the_true_error_of_a_table(rows):
    """Richardson from the table and every other row: on the sampled Bagnold flow the estimate
    is within a factor 1.5 of the true error of the worse of D_eff and lambda_1, and not below
    it by more than 10 % (measured 2.17e-3 against 1.82e-3 at 21 rows, 1.05e-4 against 9.3e-5 at 81:
    the mixing rate is the worse one; the estimate errs on the safe side)."""
    z, v, D, D_eff, lam = _sampled_bagnold(rows)
    estimate = table_modes.table_resolution_error(z, v, D)
    d, l = table_modes._table_answers(z, v, D, 0.0, 0.0)
    true = max(abs(d / D_eff - 1.0), abs(l / lam - 1.0))
    assert 0.9 * true < estimate < 1.5 * true


def test_the_shipped_dem_table_is_fine_enough_for_the_warning_threshold():
    """The 21-row DEM table: estimated 2.2e-3 (measured; both for its measured D and for Savage–Dai
    on its shear), below the recommended warning level COARSE_TABLE = 1e-2; every fifth row
    (5 rows, 5 mm apart: estimated 5.3e-2) crosses it."""
    from pathlib import Path

    rows = np.loadtxt(Path(__file__).parents[1] / "scenarios/profiles/dem_bagnold.csv", delimiter=",", skiprows=1)
    z, v, D = rows[:, 0] * 1e-3, rows[:, 1], rows[:, 2]
    assert 1e-3 < table_modes.table_resolution_error(z, v, D) < table_modes.COARSE_TABLE
    assert table_modes.table_resolution_error(z, v, D_c=0.0, beta=0.04e-6) < table_modes.COARSE_TABLE
    assert table_modes.table_resolution_error(z[::5], v[::5], D[::5]) > table_modes.COARSE_TABLE
