"""The paper's equations, each checked by an independent computation.

Christov & Stone, Granular Matter (2014); equation numbers counted from the LaTeX source
(../shared/seed), label in brackets. Tolerances: closed forms are a few flops, so they agree
with exact rationals to a few ulp (1e-15 relative); quadratures against closed forms are held
to the issue's 1e-12.
"""

from fractions import Fraction

import numpy as np
import pytest
from scipy.integrate import quad

from granudisp.physics import dispersion, profiles, rheology
from granudisp.physics.diffusivity import power_family_scale

ULP_TOL = 1e-15


@pytest.mark.parametrize(
    "alpha, f_savage_dai, f_constant",
    [
        (1, Fraction(1, 30), Fraction(1, 30)),  # plane Couette: Eq. (15) [eq:mte_couette]
        (Fraction(3, 2), Fraction(3, 55), Fraction(2, 81)),  # Bagnold: Eq. (13) [eq:mte_gran]
        (2, Fraction(2, 2 * 2 * 6), Fraction(2, 105)),  # alpha = 2: Poiseuille (half gap) for constant D
    ],
)
def test_enhancement_factors_at_the_named_profiles(alpha, f_savage_dai, f_constant):
    """Paper Eq. (17) [eq:d_eff_gen_shear] at alpha = 1, 3/2, 2 against exact rationals."""
    a = float(alpha)
    assert float(dispersion.enhancement_savage_dai(a)) == pytest.approx(float(f_savage_dai), rel=ULP_TOL)
    assert float(dispersion.enhancement_constant(a)) == pytest.approx(float(f_constant), rel=ULP_TOL)


def test_bagnold_effective_dispersivity_eq11():
    """Eq. (11) [eq:effective_d]: D_eff = (5/3)(v/h) chi d^2 + (4/275) h^3 v /(chi d^2)
    = D0 [2/3 + (8/1375) (h^2/(chi d^2))^2], with D0 = (5/2) chi d^2 v/h, Eq. (10)."""
    chi, d, h, v = 0.04, 0.1, 1.0, 10.0
    D0, c, b = power_family_scale(0.0, chi * d**2, h, v, 1.5)
    assert D0 == pytest.approx(2.5 * chi * d**2 * v / h, rel=ULP_TOL)  # Eq. (10)
    assert (c, b) == (0.0, 1.0)
    D_mean = D0 / 1.5
    Pe = v * h / D0
    D_eff = D_mean * (1 + float(dispersion.enhancement_savage_dai(1.5)) * Pe**2)
    first_form = 5 / 3 * v / h * chi * d**2 + 4 / 275 * h**3 * v / (chi * d**2)
    second_form = D0 * (2 / 3 + 8 / 1375 * (h**2 / (chi * d**2)) ** 2)
    assert D_eff == pytest.approx(first_form, rel=1e-14)
    assert D_eff == pytest.approx(second_form, rel=1e-14)
    # Pe = 2 h^2 / (5 chi d^2) (paper, after Eq. 11): Pe does not depend on the speed
    assert Pe == pytest.approx(2 * h**2 / (5 * chi * d**2), rel=1e-14)


def test_power_family_velocity_and_flux_eq16():
    """Eq. (16) [eq:gen_shear]: no slip at the bed, depth mean v_mean, zero shear at the
    surface for alpha > 1; V(z) closed form equals the integral of v - v_mean (quad, 1e-12)."""
    h, v_mean = 0.7, 3.0
    for alpha in (0.4, 1.0, 1.5, 2.0, 3.3):
        assert float(profiles.power_velocity(0.0, h, v_mean, alpha)) == 0.0
        mean, _ = quad(lambda z: profiles.power_velocity(z, h, v_mean, alpha), 0, h, epsabs=0, epsrel=1e-13)
        assert mean / h == pytest.approx(v_mean, rel=1e-12)
        for z in (0.1 * h, 0.5 * h, 0.93 * h):
            # v - v_mean changes sign, so quad is asked for an absolute 1e-13 (V is O(1) here)
            V, _ = quad(lambda y: profiles.power_velocity(y, h, v_mean, alpha) - v_mean, 0, z, epsabs=1e-13, epsrel=1e-11)
            assert float(profiles.power_flux_deviation(z, h, v_mean, alpha)) == pytest.approx(V, rel=1e-10, abs=1e-12)


def test_savage_dai_on_the_power_family_eq8_eq16():
    """Eq. (8) [eq:d_gd] D = chi d^2 |dv/dz| on Eq. (16) gives D = D0 s^(alpha-1) with
    D0 = (1 + alpha) chi d^2 v_mean / h: compare the shear rate with a central difference."""
    h, v_mean, alpha = 0.5, 2.0, 2.7
    z = np.array([0.1, 0.25, 0.4])
    step = 1e-6
    numeric = (profiles.power_velocity(z + step, h, v_mean, alpha) - profiles.power_velocity(z - step, h, v_mean, alpha)) / (2 * step)
    exact = profiles.power_shear_rate(z, h, v_mean, alpha)
    # central difference error ~ step^2 v''' ~ 1e-12 relative; roundoff ~ eps/step ~ 1e-10
    np.testing.assert_allclose(numeric, exact, rtol=1e-8)
    D0 = (1 + alpha) * v_mean / h
    np.testing.assert_allclose(exact, D0 * (1 - z / h) ** (alpha - 1), rtol=1e-14)


def test_bagnold_from_mu_of_I_eq7_eq9():
    """Eq. (7) [eq:Bagnold]: v(z) = (2/3) A (h^1.5 - (h - z)^1.5); its depth mean is (2/5) A h^1.5,
    Eq. (9) [eq:Bagnold2]. Independent check by quadrature of Eq. (7)."""
    incline, d, phi, g = np.radians(24.0), 5e-4, 0.6, 9.81
    I0, theta0, theta2 = 0.279, np.radians(20.9), np.radians(32.76)
    h = 0.01
    A = rheology.bagnold_coefficient(incline, d, phi, g, I0, theta0, theta2)
    mean, _ = quad(lambda z: 2 / 3 * A * (h**1.5 - (h - z) ** 1.5), 0, h, epsabs=0, epsrel=1e-13)
    assert rheology.mean_speed(h, incline, d, phi, g, I0, theta0, theta2) == pytest.approx(mean / h, rel=1e-12)
    expected_A = I0 / d * (np.tan(incline) - np.tan(theta0)) / (np.tan(theta2) - np.tan(incline)) * np.sqrt(phi * g * np.cos(incline))
    assert A == pytest.approx(expected_A, rel=ULP_TOL)


def test_classical_taylor_aris_plane_couette_with_constant_D():
    """Classical result (Brenner & Edwards 1993): plane Couette flow with constant D has
    D_eff = D (1 + Pe^2/30) with Pe = v_mean h / D; checked by the quadrature path."""
    mean_ratio, J = dispersion.power_family_integrals(1.0, 1.0, 0.0)
    assert float(mean_ratio) == pytest.approx(1.0, rel=1e-14)
    assert float(J / mean_ratio) == pytest.approx(1 / 30, rel=1e-13)


def test_classical_taylor_pipe_is_not_what_we_compute_but_poiseuille_is():
    """Plane Poiseuille flow between plates 2h apart, constant D: D_eff = D (1 + (2/105) Pe^2)
    with Pe on the half gap (Wooding 1960; Brenner & Edwards 1993). Our alpha = 2 film is half
    of that channel, so the factor must be 2/105 by quadrature as well as closed form."""
    mean_ratio, J = dispersion.power_family_integrals(2.0, 1.0, 0.0)
    assert float(J / mean_ratio) == pytest.approx(2 / 105, rel=1e-13)
