"""The transverse mixing rate lambda_1 of -d/dz(D d/dz): closed forms, the Bessel solution,
convergence, no mixing time beyond alpha = 3, tables, and the pipeline's t_mix and regime."""

import json
import math
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest
from scipy import optimize, special
from scipy.integrate import solve_ivp

from granudisp import estimate, load_scenario, scenario_from_dict
from granudisp.physics import dispersion, mixing
from granudisp.physics.profiles import TableProfile

SCENARIOS = Path(__file__).resolve().parents[1] / "scenarios"

#: The issue's accuracy target for lambda_1.
TARGET = 1e-8


def bessel_zero(nu: float) -> float:
    """First positive zero of J_nu by scipy (the independent reference): bracketed by a scan
    from nu (below the zero) with steps of a tenth, then Brent's method to 1e-15."""
    f = lambda x: special.jv(nu, x)  # noqa: E731
    x = np.arange(max(nu, 0.1), nu + 3.0 * nu ** (1 / 3) + 5.0, 0.1)
    v = f(x)
    i = int(np.flatnonzero(np.sign(v[:-1]) != np.sign(v[1:]))[0])
    return optimize.brentq(f, x[i], x[i + 1], xtol=1e-15, rtol=1e-15)


def bessel_mu(alpha: float) -> float:
    """mu_1 for D = D0 s^(alpha-1), alpha < 3: ((3 - alpha)/2)^2 j_(nu,1)^2, nu = 1/(3 - alpha)."""
    return ((3.0 - alpha) / 2.0) ** 2 * bessel_zero(1.0 / (3.0 - alpha)) ** 2


ALPHAS = [0.05, 0.2, 0.5, 0.8, 1.0, 1.25, 1.5, 2.0, 2.4, 2.75, 2.9, 2.95, 2.98]


@pytest.mark.parametrize("alpha", ALPHAS)
def test_savage_dai_solver_matches_the_bessel_solution(alpha):
    """The Ritz solver (no Bessel functions inside) against scipy's J_nu zero. Tolerance 1e-11:
    the solver stops when two basis sizes agree to 1e-11 and converges exponentially, so its
    error is far below that; the issue asks for 1e-8."""
    rate = mixing.power_family_mixing(alpha, 0.0, 1.0)
    assert rate.method == "ritz" and rate.finite
    assert rate.mu == pytest.approx(bessel_mu(alpha), rel=1e-11)


@pytest.mark.parametrize("alpha", [0.5, 1.5, 2.5, 2.9])
def test_ritz_values_converge_from_above_exponentially(alpha):
    """Convergence test: Ritz values are upper bounds that fall monotonically to mu_1, and the
    error shrinks at least a thousandfold from 4 to 12 basis functions (exponential
    convergence; an algebraic rate would need far more), down to rounding (1e-13) by 16-24."""
    exact = bessel_mu(alpha)
    values = np.array([mixing.power_family_spectrum(alpha, 0.0, 1.0, N).mu[0] for N in (4, 8, 12, 16, 24)])
    errors = values / exact - 1.0
    assert np.all(errors > -1e-13)  # upper bounds (rounding aside)
    assert np.all(np.diff(values) <= 1e-13 * exact)  # monotone
    assert abs(errors[2]) < 1e-3 * abs(errors[0])
    assert abs(errors[-1]) < 1e-13


@pytest.mark.parametrize("alpha, c", [(0.3, 0.2), (1.5, 0.5), (2.2, 0.01), (3.5, 0.1), (5.0, 0.9), (1.5, 1e-3)])
def test_affine_shapes_against_an_independent_shooting_solution(alpha, c):
    """Hwang–Hogg-like shapes D/D0 = c + (1 - c) s^(alpha-1), which have no closed form, against
    shooting with scipy's DOP853 (rtol 1e-13) and Brent on the flux at the bed. Tolerance 1e-9:
    the shooting reference itself is good to ~1e-11 (the integrand is only C^0 at the
    surface for alpha < 2, smoothed by integrating in x = s^(1/4))."""
    b = 1.0 - c

    def rhs(x, y, mu):
        s = x**4
        D = c + b * s ** (alpha - 1.0) if s > 0 else (c if alpha > 1 else np.inf)
        return [y[1] / D * 4 * x**3, -mu * y[0] * 4 * x**3]

    def flux_at_bed(mu):
        return solve_ivp(rhs, [0, 1], [1.0, 0.0], args=(mu,), method="DOP853", rtol=1e-13, atol=1e-15).y[1, -1]

    rate = mixing.power_family_mixing(alpha, c, b)
    reference = optimize.brentq(flux_at_bed, 0.9 * rate.mu, 1.1 * rate.mu, xtol=1e-14, rtol=1e-14)
    assert rate.mu == pytest.approx(reference, rel=1e-9)


def test_closed_forms_constant_and_couette():
    """Constant D: pi^2 exactly (cosines). Savage–Dai at alpha = 1 is constant D too (D ∝ shear,
    the shear is uniform in Couette flow): the solver must give pi^2 (to 1e-14, rounding)."""
    assert mixing.power_family_mixing(2.0, 1.0, 0.0).mu == math.pi**2
    assert mixing.power_family_mixing(1.0, 0.0, 1.0).mu == pytest.approx(math.pi**2, rel=1e-14)
    assert mixing.power_family_mixing(1.0, 0.3, 0.7).mu == pytest.approx(math.pi**2, rel=1e-14)


@pytest.mark.parametrize("alpha", [3.2, 3.5, 4.0, 5.0])
def test_no_mixing_time_beyond_alpha_3_lambda_falls_to_zero_under_refinement(alpha):
    """D = D0 s^(alpha-1) with alpha > 3: the surface is infinitely far in diffusion time, there
    is no spectral gap. The verdict is analytic (mu = 0); the Ritz values under refinement
    confirm it: they fall at every doubling of the basis, by a factor at least 1.5 each time
    (roughly like N^(-2(alpha-3))), and are down fourfold or more from N = 8 to 128."""
    rate = mixing.power_family_mixing(alpha, 0.0, 1.0)
    assert rate.mu == 0.0 and not rate.finite
    sequence = mixing.refinement_sequence(alpha, 0.0, 1.0)
    assert np.all(sequence[1:] < sequence[:-1] / 1.5)
    assert sequence[-1] < sequence[0] / 4.0


@pytest.mark.parametrize("alpha, c", [(2.5, 0.0), (3.5, 0.1), (5.0, 0.01)])
def test_a_gap_stays_away_from_zero_under_refinement(alpha, c):
    """Where a gap exists (alpha < 3, or any alpha with D bounded below) the same refinement
    settles: the last two values agree to 1e-8 and the limit is the solver's mu_1."""
    sequence = mixing.refinement_sequence(alpha, c, 1.0 - c, sizes=(16, 32, 64, 96))
    assert abs(sequence[-1] / sequence[-2] - 1.0) < 1e-8
    assert sequence[-1] == pytest.approx(mixing.power_family_mixing(alpha, c, 1.0 - c).mu, rel=1e-8)


def test_alpha_3_is_the_limit_quarter_and_the_bessel_expansion_near_it():
    """At alpha = 3, mu = 1/4 (the bottom of the continuous spectrum, the limit from below).
    Just below 3 (order nu > 100) the large-order expansion of the Bessel zero is used: against
    scipy within 2e-10 at nu = 100 (the truncation error of the series) and 1e-12 from nu = 1000."""
    assert mixing.power_family_mixing(3.0, 0.0, 1.0).mu == 0.25
    for nu, tolerance in ((100.0, 2e-10), (300.0, 2e-11), (1000.0, 1e-12), (5000.0, 1e-12)):
        assert mixing.bessel_zero_large_order(nu) == pytest.approx(bessel_zero(nu), rel=tolerance / 2)
    alpha = 3.0 - 1e-3
    assert mixing.power_family_mixing(alpha, 0.0, 1.0).mu == pytest.approx(bessel_mu(alpha), rel=1e-12)
    # continuity across the switch at 3 - 1e-2: the solver and the expansion agree there
    assert mixing._ritz_mixing(2.99, 0.0, 1.0, 1e-11).mu == pytest.approx(float(mixing.savage_dai_closed(2.99)),
                                                                          rel=2e-10)


def test_the_stored_chebyshev_interpolant_is_what_the_solver_gives():
    """The Savage–Dai interpolant (stored coefficients) rebuilt from the solver, and checked on a
    300-point grid against the solver and scipy's Bessel zeros. Tolerances: coefficients 1e-12
    absolute (they are O(1)..1e-15; rebuilding repeats the same arithmetic), values 1e-11
    relative (measured 4e-14)."""
    rebuilt = mixing.build_savage_dai_interpolant()
    np.testing.assert_allclose(rebuilt, mixing.SAVAGE_DAI_CHEBYSHEV, rtol=0, atol=1e-12)
    alphas = np.linspace(0.01, 2.99, 300)
    values = mixing.savage_dai_mixing(alphas)
    exact = np.array([bessel_mu(a) for a in alphas[::10]])
    np.testing.assert_allclose(values[::10], exact, rtol=1e-11)
    beyond = mixing.savage_dai_mixing(np.array([2.995, 3.0, 3.5]))
    assert beyond[0] == pytest.approx(bessel_mu(2.995), rel=1e-10) and beyond[1] == 0.25 and beyond[2] == 0.0


def test_many_shapes_at_once_agree_with_one_at_a_time():
    """The vectorised solver used for large batches against the scalar adaptive one on random
    Hwang–Hogg shapes (K shear from 1e-2 to 1e2). Tolerance 1e-10 (both ~1e-12 from exact)."""
    rng = np.random.default_rng(11)
    alpha = rng.uniform(0.3, 3.9, 200)
    q = 10 ** rng.uniform(-2, 2, 200)
    c, b = 1 / (1 + q), q / (1 + q)
    many = mixing.power_family_mixing_many(alpha, c, b)
    one = np.array([mixing.power_family_mixing(*row).mu for row in zip(alpha[:40], c[:40], b[:40])])
    np.testing.assert_allclose(many[:40], one, rtol=1e-10)
    vectorised = mixing.mixing_rates(alpha, c, b)  # > VECTORISE_ABOVE unique shapes
    np.testing.assert_allclose(vectorised, many, rtol=0, atol=0)


def test_a_one_interval_table_is_the_linear_power_profile():
    """A table with one interval and D linear in s is the power family at alpha = 2: two
    different discretisations (piecewise polynomials on the table, mapped Jacobi) agree to 1e-10
    (each stops once two refinements agree to 1e-11; measured 2e-12)."""
    c = 0.2
    table = mixing.table_mixing([0.0, 1.0], [c], [1.0])
    assert table.mu == pytest.approx(mixing.power_family_mixing(2.0, c, 1.0 - c).mu, rel=1e-10)
    flat = mixing.table_mixing(np.linspace(0, 1, 7), np.ones(6), np.ones(6))
    assert flat.mu == pytest.approx(math.pi**2, rel=1e-13)


def test_a_table_with_d_vanishing_at_the_surface_converges_and_approaches_bagnold():
    """The shipped DEM table (D falls linearly to 0 at the surface): degrees 3..12 per interval
    converge to 1e-12; its mu_1 lies within 0.5 % of the Savage–Dai Bagnold value it samples
    (21 heights cannot follow D ~ s^(1/2) near the surface exactly)."""
    scene = load_scenario(SCENARIOS / "dem_profile.toml")
    t = scene.table
    s = (1 - t.z / t.h)[::-1]
    D0 = float(np.sum(0.5 * (t.D[1:] + t.D[:-1]) * np.diff(t.z)) / t.h)
    Dt = (t.D / D0)[::-1]
    values = [mixing.table_spectrum(s, Dt[:-1], Dt[1:], p).mu[0] for p in (3, 6, 9, 12)]
    assert abs(values[-1] / values[-2] - 1) < 1e-12
    bagnold = mixing.power_family_mixing(1.5, 0.0, 1.0).mu * 1.5  # D_bed / D_mean = alpha for Savage–Dai
    assert values[-1] == pytest.approx(bagnold, rel=5e-3)


def test_eigenfunctions_are_orthonormal_and_mean_free():
    """What the moment method relies on: phi_k orthonormal under the node weights and of zero
    mean, to 1e-12 (rounding in the mass matrix)."""
    for spectrum in (mixing.power_family_spectrum(1.5, 0.0, 1.0, 24, k=2.0),
                     mixing.power_family_spectrum(2.5, 0.3, 0.7, 24),
                     mixing.table_spectrum(np.linspace(0, 1, 6), [0.0, 1, 2, 3, 4], [1.0, 2, 3, 4, 5], 5)):
        phi = spectrum.eigenfunctions_at_nodes()
        gram = (phi * spectrum.weights[:, None]).T @ phi
        np.testing.assert_allclose(gram, np.eye(gram.shape[0]), atol=1e-12)
        np.testing.assert_allclose(spectrum.weights @ phi, 0.0, atol=1e-12)


@pytest.mark.parametrize("alpha, c", [(1.5, 0.0), (0.7, 0.0), (2.5, 0.4), (1.0, 1.0)])
def test_taylor_integral_is_bounded_by_the_mixing_rate(alpha, c):
    """A consistency check between the two engines: J = <v', L^-1 v'> <= var(w)/mu_1 (the
    Rayleigh bound), with var(w) of the power family (1 + alpha)^2/(alpha^2) (1/(2 alpha + 1)
    - 1/(alpha + 1)^2) in closed form."""
    mean, J = dispersion.power_family_integrals(alpha, c, 1.0 - c)
    var_w = (1 + alpha) ** 2 / alpha**2 * (1 / (2 * alpha + 1) - 1 / (alpha + 1) ** 2)
    assert float(J) <= var_w / mixing.power_family_mixing(alpha, c, 1.0 - c).mu


# --------------------------------------------------------------------------- pipeline
BASE = {"material": {"d": "10 cm", "chi": 0.04},
        "flow": {"h": "1 m", "mean_speed": "10 m/s", "length": "20 km", "profile": {"shape": "bagnold"}},
        "diffusivity": {"model": "savage-dai"}}


def test_t_mix_and_the_regime_in_the_landslide():
    """t_mix = h^2/(D0 mu_1) with mu_1 the Bessel value; the regime follows t_adv/t_mix while
    t_diffusion and time_ratio keep the paper's h^2/D0."""
    result = estimate(load_scenario(SCENARIOS / "landslide.toml"))
    assert result.t_mix == pytest.approx(result.h**2 / (result.D0 * bessel_mu(1.5)), rel=1e-12)
    assert result.t_diffusion == pytest.approx(result.h**2 / result.D0, rel=1e-15)
    assert result.time_ratio == pytest.approx(result.t_advection / result.t_diffusion, rel=1e-15)
    assert result.mixing_ratio == pytest.approx(result.t_advection / result.t_mix, rel=1e-15)
    assert result.regime == "taylor"


def test_the_dryer_becomes_taylor_once_the_true_mixing_time_is_used():
    """Constant D, Poiseuille: t_adv/t_diff = 1.5 (marginal by h^2/D0) but t_mix = h^2/(pi^2 D0),
    so t_adv/t_mix = 1.5 pi^2 = 14.8: Taylor."""
    result = estimate(load_scenario(SCENARIOS / "powder_dryer.toml"))
    assert result.mixing_ratio == pytest.approx(1.5 * math.pi**2, rel=1e-12)
    assert result.regime == "taylor"


def test_no_finite_mixing_time_is_said_and_the_finite_time_answers_still_given():
    """Savage–Dai with alpha = 3.5: 𝒟 is finite, but there is no mixing time: warning, empty
    t_mix, regime pre-asymptotic; the moments at the runout exist at every finite time (issue 9:
    "keep today's verdicts and still give the finite-time answers"), so sigma_moments is given."""
    import copy

    from granudisp import report

    data = copy.deepcopy(BASE)
    data["flow"]["profile"] = {"shape": "power", "alpha": 3.5}
    result = estimate(scenario_from_dict(data))
    assert np.isfinite(result.D_eff)
    assert result.t_mix is None
    assert result.regime == "pre-asymptotic"
    assert any("No finite mixing time" in w for w in result.warnings)
    # The patch cannot be wider than the flow reaches: sigma <= (v_surface - v_bed) t_adv / 2.
    reach = (1.0 + 3.5) / 3.5 * result.v_mean * result.t_advection / 2.0
    assert 0.0 < result.sigma_moments <= reach
    row = dict(zip(result.columns(), report.csv_text([result]).splitlines()[1].split(",")))
    assert row["t_mix [s]"] == "" and float(row["sigma_moments [m]"]) == result.sigma_moments
    document = json.loads(report.json_text([result]))
    document = document[0] if isinstance(document, list) else document
    assert document["quantities"]["t_mix"]["value"] is None


def test_a_closed_form_scene_with_mixing_time_and_moments_imports_no_scipy_numerics():
    """The landslide (closed form) now also computes t_mix and the moments: still no
    scipy.integrate/.special/.interpolate/.linalg (numpy only)."""
    code = ("import sys, granudisp; r = granudisp.estimate(granudisp.load_scenario(sys.argv[1])); "
            "assert r.t_mix and r.sigma_moments; "
            "print(sorted(m for m in sys.modules if m.startswith(('scipy.integrate', 'scipy.special', "
            "'scipy.interpolate', 'scipy.linalg'))))")
    out = subprocess.run([sys.executable, "-c", code, str(SCENARIOS / "landslide.toml")], capture_output=True,
                         text=True, check=True).stdout
    assert out.strip() == "[]"


def test_table_rows_share_the_table_spectrum():
    """An affine model on a table (Savage–Dai on the table's own shear) gets a mixing time
    too (D constant on each interval), within 2 % of the power-family Bagnold value."""
    z = np.linspace(0, 0.02, 41)
    v = 0.2 * (5 / 3) * (1 - (1 - z / 0.02) ** 1.5)
    table = TableProfile(z, v)
    rate = mixing.table_mixing(*_table_args(table))
    assert rate.mu == pytest.approx(mixing.power_family_mixing(1.5, 0.0, 1.0).mu, rel=2e-2)


def _table_args(table):
    shear = table.shear_rate[::-1]
    Dt = shear / shear[-1]  # scale: the bed interval
    return (1 - table.z / table.h)[::-1], Dt, Dt
