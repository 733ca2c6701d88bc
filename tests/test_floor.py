"""The Savage–Dai diffusivity floor, D = max(chi d^2 |dv/dz|, floor) (Fan, Umbanhowar, Ottino &
Lueptow, PRL 115, 088001, 2015): dispersion, mixing time and moments against independent
references, and the pipeline's verdicts with and without it."""

import copy
import math
import warnings

import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from granudisp import estimate, scenario_from_dict
from granudisp.physics import mixing, resolvent
from granudisp.physics.dispersion import floor_depth, power_family_floor_integrals, power_family_integrals
from granudisp.physics.moments import MomentModel

#: (alpha, phi = floor/D0): the floor at the surface (alpha > 1) or at the bed (alpha < 1), a
#: kink deep in the layer or near either end, alpha beyond 4 (no finite D_eff without a floor),
#: a floor above D0 everywhere, and one that never binds.
CASES = [(0.3, 5.0), (0.5, 1.5), (0.5, 0.5), (1.0, 2.0), (1.5, 1e-9), (1.5, 0.3), (2.0, 0.9), (3.0, 1e-3),
         (3.5, 1e-2), (3.99, 1e-6), (4.0, 1e-3), (5.0, 0.05), (8.0, 1e-4), (2.5, 4.0)]


def _reference(alpha, phi):
    """mean(Dt) and J by scipy's adaptive quadrature on each side of s*, from the plain formula
    (nothing shared with the code under test but the definition of the shape)."""
    from scipy.integrate import quad

    s_star = min(phi ** (1.0 / (alpha - 1.0)), 1.0) if alpha != 1.0 else 1.0
    D = lambda s: max(s ** (alpha - 1.0), phi)  # noqa: E731
    V2 = lambda s: (s * (1.0 - s**alpha) / alpha) ** 2  # noqa: E731
    mean = J = 0.0
    for a, b in ((0.0, s_star), (s_star, 1.0)):
        if b <= a:
            continue
        mid = 0.5 * (a + b)
        power_here = mid ** (alpha - 1.0) > phi
        if power_here and a == 0.0 and alpha < 1.0:  # s^(alpha-1) is integrably singular at 0
            mean += quad(lambda s: 1.0, a, b, weight="alg", wvar=(alpha - 1.0, 0.0), epsabs=0, epsrel=5e-14)[0]
        else:
            mean += quad(D, a, b, epsabs=0, epsrel=5e-14, limit=200)[0]
        J += quad(lambda s: V2(s) / D(s), a, b, epsabs=0, epsrel=5e-14, limit=200)[0]
    return mean, J


@pytest.mark.parametrize("alpha, phi", CASES)
def test_floor_integrals_against_adaptive_quadrature_split_at_the_kink(alpha, phi):
    # The issue asks 1e-12. scipy's quad at epsrel 5e-14 (its floor is 50 ulps) on each smooth
    # piece reaches ~1e-15; the code measured 2e-15 at worst on a 165-point grid (alpha 0.2-8, phi 1e-12-10) against
    # 30-digit mpmath: 1e-12 leaves room for the reference's own error.
    mean, J = power_family_floor_integrals(np.array([alpha]), np.array([phi]))
    mean_ref, J_ref = _reference(alpha, phi)
    assert mean[0] == pytest.approx(mean_ref, rel=1e-12)
    assert J[0] == pytest.approx(J_ref, rel=1e-12)


def test_a_floor_far_below_d0_changes_nothing_and_one_row_equals_many():
    # phi = 1e-14 at alpha = 1.5 floors only s < 1e-28, whose share of J is ~1e-84 and of the
    # mean 1e-42: the unfloored closed form to rounding (1e-14).
    alpha = np.array([1.5, 2.0, 0.5])
    mean, J = power_family_floor_integrals(alpha, np.full(3, 1e-14))
    mean0, J0 = power_family_integrals(alpha, 0.0, 1.0)
    np.testing.assert_allclose(mean, mean0, rtol=1e-14)
    np.testing.assert_allclose(J, J0, rtol=1e-14)
    one = power_family_floor_integrals(np.array([3.5]), np.array([1e-2]))
    many = power_family_integrals(np.array([3.5, 1.5]), 0.0, 1.0, floor=np.array([1e-2, 0.0]))
    assert (one[0][0], one[1][0]) == (many[0][0], many[1][0])  # the same arithmetic for a row
    assert float(floor_depth(3.5, 1e-2)) == pytest.approx(math.log(1e-2) / 2.5, rel=1e-15)


def _shooting_mu1(alpha, phi, guess):
    """mu_1 by shooting: (D phi')' = -mu phi from the bed (phi = 1, D phi' = 0) to the surface,
    the kink crossed by stopping there, and mu the root of the surface flux near ``guess``."""
    from scipy.integrate import solve_ivp
    from scipy.optimize import brentq

    s_star = min(phi ** (1.0 / (alpha - 1.0)), 1.0)
    lowest = 1e-300 if alpha < 1.0 else 0.0  # D -> inf at s = 0 for alpha < 1: start just above

    def surface_flux(mu):
        state = [1.0, 0.0]  # phi, q = D phi'
        for a, b in ((1.0, s_star), (s_star, lowest)):
            if a == b:
                continue
            def rhs(s, y):
                D = max(s ** (alpha - 1.0), phi) if s > 0 else phi
                return [y[1] / D, -mu * y[0]]
            state = solve_ivp(rhs, (a, b), state, method="DOP853", rtol=1e-13, atol=1e-15).y[:, -1]
        return state[1]

    return brentq(surface_flux, 0.8 * guess, 1.2 * guess, xtol=1e-14, rtol=1e-13)


@pytest.mark.parametrize("alpha, phi", [(1.5, 1e-2), (3.5, 1e-2), (5.0, 0.05), (0.5, 3.0)])
def test_mixing_rate_with_a_floor_against_shooting(alpha, phi):
    # The Ritz values converge exponentially in the degree (elements split at the kink); the
    # shooting reference at rtol 1e-13 is good to ~1e-10: agreement to 1e-8 relative, the
    # accuracy the issue asks of the finite-time numbers.
    rate = mixing.floor_mixing(alpha, phi)
    assert rate.error <= 1e-10 * rate.mu
    assert rate.mu == pytest.approx(_shooting_mu1(alpha, phi, rate.mu), rel=1e-8)


def test_without_a_floor_alpha_above_3_has_no_gap_and_with_one_it_has():
    assert mixing.mixing_rates(3.5, 0.0, 1.0)[()] == 0.0
    with_floor = mixing.mixing_rates(np.array([3.5, 3.5]), 0.0, 1.0, floor=np.array([1e-2, 0.0]))
    assert with_floor[0] == mixing.floor_mixing(3.5, 1e-2).mu > 0.0 and with_floor[1] == 0.0
    # a floor far below D0 leaves mu_1 where it is for alpha < 3 (Ritz agreement, 1e-10)
    assert mixing.floor_mixing(1.5, 1e-9).mu == pytest.approx(mixing.power_family_mixing(1.5, 0.0, 1.0).mu,
                                                              rel=1e-10)


def test_moments_long_time_slope_is_the_floored_dispersivity():
    # Aris: d var(X)/d tau -> 2 (mean(Dt) + Pe^2 J) once tau >> 1/mu_1 (units of D0 and h). On
    # the floored spectrum, the slope between tau = 60 and 80 (mu_1 tau > 30: transients below
    # e^-30) must equal the quadrature's 2 D_eff/D0. The truncation of the mode sum and the
    # spectrum's own accuracy give ~1e-10; 1e-8 is the finite-time accuracy.
    alpha, phi, Pe = 3.5, 1e-2, 50.0
    spectrum = mixing.floor_spectrum(alpha, phi, 16)
    w = 1.0 / alpha - (1.0 + alpha) / alpha * spectrum.s**alpha  # v/v_mean - 1 (paper Eq. 16)
    model = MomentModel.from_spectrum(spectrum, w, None)
    tau = np.array([60.0, 80.0])
    variance = model.variance(tau, Pe)
    mean, J = power_family_floor_integrals(np.array([alpha]), np.array([phi]))
    slope = (variance[1] - variance[0]) / (tau[1] - tau[0])
    assert slope == pytest.approx(2.0 * (mean[0] + Pe**2 * J[0]), rel=1e-8)


SCENE = {"material": {"d": "1 mm", "chi": 0.04},
         "flow": {"h": "1 cm", "mean_speed": "1 m/s", "length": "20 m", "profile": {"shape": "power", "alpha": 4.5}},
         "diffusivity": {"model": "savage-dai"}}


def test_the_pipeline_with_a_floor_and_todays_verdicts_without():
    without = estimate(scenario_from_dict(SCENE))
    assert math.isinf(without.D_eff) and without.t_mix is None  # alpha >= 4: no finite D_eff, no gap
    data = copy.deepcopy(SCENE)
    data["diffusivity"]["floor"] = "1e-7 m^2/s"
    floored = estimate(scenario_from_dict(data))
    phi = 1e-7 / floored.D0  # D0 = (1 + alpha) chi d^2 v/h = 2.2e-5 m^2/s
    mean, J = power_family_floor_integrals(np.array([4.5]), np.array([phi]))
    # the pipeline's arithmetic is the same function's plus D0 (Pe^2 J) products: 1e-13
    assert floored.D_eff == pytest.approx(floored.D0 * (mean[0] + floored.Pe**2 * J[0]), rel=1e-13)
    assert floored.method == "quadrature"
    assert floored.t_mix == pytest.approx(0.01**2 / (floored.D0 * mixing.floor_mixing(4.5, phi).mu), rel=1e-13)
    # the finite-time answers take the floor too: sigma(t_adv) against the floored hierarchy on a
    # finer basis (degree 16, as in the slope test above; the pipeline's 8/12 pair states
    # ~1e-12), and the distribution is there, ordered, with its accuracy stated
    spectrum = mixing.floor_spectrum(4.5, phi, 16)
    model = MomentModel.from_spectrum(spectrum, 1.0 / 4.5 - 5.5 / 4.5 * spectrum.s**4.5, None)
    tau = floored.t_advection * floored.D0 / 0.01**2
    exact = 0.01 * math.sqrt(model.variance(np.array([tau]), floored.Pe)[0])
    assert floored.sigma_moments == pytest.approx(exact, rel=1e-9) and floored.moment_error < 1e-9
    assert floored.x_p05 < floored.x_p50 < floored.x_p95 and floored.distribution_error is not None
    assert floored.rtd_p05 < floored.rtd_p50 < floored.rtd_p95
    assert not any("With a diffusivity floor" in w for w in floored.warnings)
    data["diffusivity"]["model"] = "constant"
    data["diffusivity"]["value"] = "1e-6 m^2/s"
    with pytest.raises(Exception, match="diffusivity.floor: given, but diffusivity model constant does not use it"):
        scenario_from_dict(data)


@pytest.mark.parametrize("alpha, phi, same_as", [(1.0037, 0.05, (1.0037, 0.0, 1.0)), (0.9963, 20.0, (0.9963, 20.0, 0.0))])
def test_a_floor_whose_kink_underflows(alpha, phi, same_as):
    # s* = phi^(1/(alpha - 1)) is 1e-352 here: it underflowed to 0, the floored basis's edges did
    # not increase, and estimate stopped with "internal error: ValueError: the element edges must
    # increase from 0 to 1" (exit 3), with or without a release. The floor binds (alpha > 1) or
    # yields (alpha < 1) only on a layer of 1e-352 there, so the answers are the unfloored
    # shape's or those of constant D = phi: mu_1 (measured 4e-11 and 4e-16 apart) and the
    # variance of a bed release against the graded mesh of that shape (measured within 8.6e-7).
    from granudisp.physics import distribution, moments

    floored = distribution.floor_layer(alpha, phi, 1.0)
    assert floored.mu1 == pytest.approx(distribution.power_family_layer(*same_as, check=False).mu1, rel=1e-9)
    for tau_mu in (1e-2, 0.3, 3.0):
        tau = np.array([tau_mu / floored.mu1])
        for Pe in (10.0, 1e3):
            reference = moments.power_runout_moments(*same_as, 1.0, tau, Pe).variance[0]
            assert floored.model.variance(tau, Pe)[0] == pytest.approx(reference, rel=2e-6)
    data = copy.deepcopy(SCENE)
    data["flow"]["profile"]["alpha"] = alpha
    data["flow"]["release"] = "bed"
    D0 = (1.0 + alpha) * 0.04 * 1e-6 * 1.0 / 0.01  # (1 + alpha) chi d^2 v/h
    data["diffusivity"]["floor"] = f"{phi * D0!r} m^2/s"
    found = estimate(scenario_from_dict(data))
    assert found.D_eff > 0.0 and found.sigma_moments > 0.0 and found.x_p05 < found.x_p50 < found.x_p95


@pytest.mark.parametrize("alpha, phi, same_as", [(1.018242, 2.03e-3, (1.018242, 0.0, 1.0)),
                                                 (1.084067, 8.29e-5, (1.084067, 0.0, 1.0)),
                                                 (0.97175, 1.27e4, (0.97175, 1.27e4, 0.0))])
def test_a_surface_release_beside_a_kink_far_above_the_surface(alpha, phi, same_as):
    # s* = 1e-150, 1e-49, 1e-145 (found by a batch fuzz): the floored basis's first element was
    # [0, s*], and a surface release takes phi_k(0) = -Q_k'(0)/sqrt(mu_k) there, whose rounding
    # grows like 1/width: projections of 1e55, variances of -1e106 (the row's moments empty with
    # no word why). No edge lies above 4^-20 now. The floor binds (or yields) only on that
    # layer, so the answers are those of the unfloored shape or of constant D = phi, from the
    # graded mesh: measured within 8.7e-10 .. 2.8e-6 (the last a surface release where D -> 0,
    # alpha = 1.08, at tau mu_1 = 1e-3 and Pe = 1e4).
    from granudisp import transverse
    from granudisp.physics import moments

    _, fine = transverse.moment_models(transverse.FloorShape(alpha, phi), 0.0)
    for tau_mu in (1e-3, 0.1, 10.0):
        tau = np.array([tau_mu / fine.rates[1]])
        for Pe in (10.0, 1e4):
            reference = moments.power_runout_moments(*same_as, 0.0, tau, Pe).variance[0]
            assert fine.variance(tau, Pe)[0] == pytest.approx(reference, rel=1e-5)


def test_a_floor_that_never_binds_gives_the_unfloored_finite_time_answers():
    """Bagnold (alpha = 1.5) with a floor 1e-12 of D0: it binds only where s < 1e-24, so the
    moments and the distribution on the floored basis (piecewise polynomials with an edge at the
    kink) equal those of the power-family basis (Jacobi functions) to their stated accuracies:
    sigma(t_adv) to 1e-8, the 5/50/95 % positions to 1e-6 of the spread (the issue's targets)."""
    data = copy.deepcopy(SCENE)
    data["flow"]["profile"]["alpha"] = 1.5
    data["flow"]["length"] = "5 m"
    plain = estimate(scenario_from_dict(data))
    data["diffusivity"]["floor"] = f"{1e-12 * plain.D0!r} m^2/s"
    floored = estimate(scenario_from_dict(data))
    assert floored.sigma_moments == pytest.approx(plain.sigma_moments, rel=1e-8)
    assert floored.skewness == pytest.approx(plain.skewness, rel=1e-6)
    spread = plain.x_p95 - plain.x_p05
    for name in ("x_p05", "x_p50", "x_p95"):
        assert abs(getattr(floored, name) - getattr(plain, name)) < 1e-6 * spread, name


@settings(max_examples=15, deadline=None, derandomize=True, suppress_health_check=[HealthCheck.too_slow])
@given(alpha=st.floats(0.3, 6.0), log_phi=st.floats(-6.0, 1.0), log_Pe=st.floats(0.0, 4.0),
       log_tau_mu1=st.floats(-1.0, 3.0))
def test_the_floored_distribution_over_its_range_is_sane(alpha, log_phi, log_Pe, log_tau_mu1):
    """distribution.floor_layer wherever a floor can be (alpha 0.3-6, phi 1e-6-10): no warning, a
    CDF from 0 to 1, percentiles ordered, and the series' variance equal to the Aris variance of
    the same basis to its own stated error (or the error says it is not)."""
    from granudisp.physics import distribution

    phi, Pe = 10.0**log_phi, 10.0**log_Pe
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        layer = distribution.floor_layer(alpha, phi)
        tau = 10.0**log_tau_mu1 / layer.mu1
        found = distribution.concentration(layer, Pe, tau)
        q = found.quantile([0.05, 0.5, 0.95])
    assert q[0] <= q[1] <= q[2]
    assert found.cdf_at([found.X[0] - 1.0])[0] == 0.0 and found.cdf_at([found.X[-1] + 1.0])[0] == 1.0
    variance = layer.model.variance(np.array([tau]), Pe)[0]
    assert abs(found.variance / variance - 1.0) <= max(found.error, 1e-8)


def test_a_floor_below_a_convex_profiles_diffusivity_is_the_unfloored_scene_exactly():
    """alpha <= 1: D/D0 = s^(alpha-1) >= 1 everywhere, so a floor up to D0 binds nowhere and the
    finite-time answers are the unfloored ones to the last digit (the same power-family path)."""
    data = copy.deepcopy(SCENE)
    data["flow"]["profile"]["alpha"] = 0.7
    data["flow"]["length"] = "5 m"
    plain = estimate(scenario_from_dict(data), distribution=False)
    data["diffusivity"]["floor"] = f"{0.9 * plain.D0!r} m^2/s"
    floored = estimate(scenario_from_dict(data), distribution=False)
    assert (floored.sigma_moments, floored.skewness) == (plain.sigma_moments, plain.skewness)
    assert floored.D_eff == pytest.approx(plain.D_eff, rel=1e-13)


@pytest.mark.parametrize("alpha, release", [(1.5, None), (1.0, None), (2.5, "3 mm")])
def test_a_floor_above_the_shear_diffusivity_everywhere_is_the_constant_d_scene(alpha, release):
    """alpha >= 1: D/D0 = s^(alpha-1) <= 1, so a floor of 1.2 D0 binds at every depth and D is the
    floor, a constant: every finite-time answer is that of diffusivity.model = "constant" with
    that value (another path through the code: closed forms, the Jacobi basis). The floored
    basis had one element there (7 functions): the distribution 2.6e-5 sd off, the residence
    time's F 2.4e-5, and the mixing rate pi^2 instead of 1.2 pi^2. Tolerances: 1e-9, far below
    those and above the two paths' own errors (1e-12 .. 3e-9 stated)."""
    data = copy.deepcopy(SCENE)
    data["flow"]["profile"]["alpha"] = alpha
    data["flow"]["length"] = "5 m"
    if release is not None:
        data["flow"]["release"] = release
    D0 = estimate(scenario_from_dict(data), distribution=False).D0
    floor = f"{1.2 * D0!r} m^2/s"
    data["diffusivity"]["floor"] = floor
    floored = estimate(scenario_from_dict(data))
    constant = copy.deepcopy(data)
    constant["diffusivity"] = {"model": "constant", "value": floor}
    del constant["material"]["chi"]
    plain = estimate(scenario_from_dict(constant))
    assert floored.t_mix == pytest.approx(plain.t_mix, rel=1e-12)
    assert floored.D_eff == pytest.approx(plain.D_eff, rel=1e-9)
    for name in ("sigma_moments", "x_p05", "x_p50", "x_p95", "rtd_mean", "rtd_sd", "rtd_p05", "rtd_p50", "rtd_p95"):
        assert getattr(floored, name) == pytest.approx(getattr(plain, name), rel=1e-9), name
    assert floored.distribution_error < 1e-6 and floored.rtd_error < 1e-6


def test_the_mixing_rate_of_a_constant_d_scales_with_it():
    # D/D0 = c: -(c psi')' = mu psi with no flux at both ends, mu_1 = c pi^2
    assert mixing.mixing_rates(np.array([1.5, 2.0]), np.array([1.0, 1.2]), 0.0).tolist() == [math.pi**2,
                                                                                           1.2 * math.pi**2]
    assert mixing.power_family_mixing(1.5, 3.0, 0.0).mu == 3.0 * math.pi**2


@pytest.mark.parametrize("alpha, phi", [(0.5, 2.0), (1.5, 0.05), (2.0, 0.05)])
@pytest.mark.parametrize("release", [0.0, 0.5, 1.0])
def test_a_floored_release_at_one_height_has_the_variance_of_the_graded_mesh(alpha, phi, release):
    # The floored basis is graded to where a point release starts (bed, release height, the
    # surface: mixing.release_graded_edges). On the floor's own edges the variance of a bed or
    # mid-depth release was off by 14 % to 3x before tau mu_1 = 0.01 (a spike of width
    # sqrt(2 D t) on elements of 1/4 .. 3/4), and the positions of floor_layer(2, 0.05, 0.5) at
    # tau mu_1 = 1e-3 had a window of width 0 (a negative variance). Against the graded mesh:
    # the distribution's basis (degree 8) to 2e-5 (measured 1.1e-5, alpha = 2 at the surface,
    # where the mesh itself moves by 7e-6 from degree 8 to 10), the moments' (degree 14) sigma to
    # 1e-5 from tau mu_1 = 0.01 (measured 6e-6, the same case).
    from granudisp.physics import distribution
    from granudisp.transverse import FloorShape, moment_models

    reference = resolvent.floor_resolvent_model(alpha, phi, release)
    lay = distribution.floor_layer(alpha, phi, release_s=release)
    _, fine = moment_models(FloorShape(alpha, phi), release)
    for tau_mu in (1e-3, 1e-2, 0.1, 1.0, 10.0):
        tau = np.array([tau_mu / lay.mu1])
        for Pe in (10.0, 1e3, 1e5):
            exact = reference.central_moments(tau, Pe)[1][0]
            assert abs(lay.model.variance(tau, Pe)[0] / exact - 1.0) < 2e-5, (tau_mu, Pe)
            if tau_mu >= 1e-2:
                assert abs(math.sqrt(fine.variance(tau, Pe)[0] / exact) - 1.0) < 1e-5, (tau_mu, Pe)



@pytest.mark.parametrize("release", [0.5 + 2.2e-16, np.nextafter(0.875, 0.0)])
def test_a_floored_release_a_rounding_away_from_an_element_edge(release):
    # Next to the bed grading's 1/2 and 7/8, an unmerged release left an element 1e-16 wide:
    # variances 0.17 .. 12 off (review of the grading). Merged, they are the exact height's.
    from granudisp.physics import distribution

    exact = round(float(release), 6)
    lay = distribution.floor_layer(2.0, 0.05, release_s=float(release))
    near = distribution.floor_layer(2.0, 0.05, release_s=exact)
    for tau_mu in (0.01, 0.1, 1.0):
        tau = np.array([tau_mu / near.mu1])
        for Pe in (10.0, 1e3):
            assert abs(lay.model.variance(tau, Pe)[0] / near.model.variance(tau, Pe)[0] - 1.0) < 1e-6


def test_a_floor_near_d0_before_mixing_takes_the_finer_floored_basis():
    """phi = 0.9 at alpha = 1.5 puts the kink at s* = 0.81: the floored basis has one element of
    8 functions over 81 % of the depth, too few for the modes before mixing. At Pe = 4000, tau
    mu_1 = 0.1 its positions were 9e-3 sd off (stated 4e-2, so warned). The layer's finer basis
    (no element wider than 1/4, 40 functions) is taken: against elements of 1/8 (72 functions,
    tolerance 1e-9), within its own stated error and below the pipeline's warning level (1e-6)."""
    from granudisp.physics import distribution

    q = np.array([0.05, 0.5, 0.95])
    layer = distribution.floor_layer(1.5, 0.9)
    tau, Pe = 0.1 / layer.mu1, 4000.0
    found = distribution.concentration(layer, Pe, tau, at=q)
    reference_layer = distribution.floor_layer(1.5, 0.9, degrees=(8, 10), check=False, widest=0.125)
    reference = distribution.concentration(reference_layer, Pe, tau, at=q, tol=1e-9)
    sd = float(reference_layer.model.variance(np.array([tau]), Pe)[0]) ** 0.5
    actual = float(np.max(np.abs(found.quantile(q) - reference.quantile(q)))) / sd
    assert actual <= found.quantile_error < 1e-6


def test_a_floor_binding_everywhere_says_its_diffusion_time():
    # Bagnold with a floor of 1 m^2/s (D0 = chi d^2 v/h = 0.01 m^2/s): D is the floor everywhere,
    # but D0, Pe, f and t_diffusion (100 s) are on the Savage–Dai scale; the note gives h^2/D = 1 s
    def scene(floor):
        return scenario_from_dict({"material": {"d": "10 cm", "chi": 0.04},
                                   "flow": {"h": "1 m", "mean_speed": "25 m/s", "length": "1 km",
                                            "profile": {"shape": "bagnold"}},
                                   "diffusivity": {"model": "savage-dai", "floor": floor}})

    everywhere = estimate(scene("1 m^2/s"), distribution=False)
    assert everywhere.D_mean == pytest.approx(1.0, rel=1e-12)
    assert any("binds at every depth" in w and "h²/D = 1 s" in w for w in everywhere.warnings)
    partly = estimate(scene("1e-9 m^2/s"), distribution=False)
    assert not any("binds at every depth" in w for w in partly.warnings)
