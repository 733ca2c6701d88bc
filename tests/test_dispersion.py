"""The dispersion engine: quadrature against closed forms, the nested form and high precision."""

import mpmath
import numpy as np
import pytest
from scipy.integrate import quad

from granudisp.physics import dispersion
from granudisp.physics.profiles import TableProfile, power_flux_deviation, power_velocity

#: The issue's accuracy target for the quadrature against the closed forms.
QUADRATURE_TOL = 1e-12

ALPHAS = np.concatenate([np.linspace(0.05, 3.95, 781), [1e-3, 0.01, 3.99, 3.999, 4 - 1e-6]])


def test_quadrature_matches_savage_dai_closed_form_everywhere():
    """Eq. (17), D ∝ |dv/dz|: 1e-12 over [0.05, 3.95] (issue target) and beyond, to 4 - 1e-6,
    where J grows like 1/(4 - alpha) and is carried by the exact leading surface term."""
    mean_ratio, J = dispersion.power_family_integrals(ALPHAS, 0.0, 1.0)
    np.testing.assert_allclose(mean_ratio, 1 / ALPHAS, rtol=QUADRATURE_TOL)
    np.testing.assert_allclose(J / mean_ratio, dispersion.enhancement_savage_dai(ALPHAS), rtol=QUADRATURE_TOL)


def test_quadrature_matches_constant_closed_form_everywhere():
    """Eq. (17), D constant: 1e-12 over the same grid."""
    mean_ratio, J = dispersion.power_family_integrals(ALPHAS, 1.0, 0.0)
    np.testing.assert_allclose(mean_ratio, 1.0, rtol=QUADRATURE_TOL)
    np.testing.assert_allclose(J / mean_ratio, dispersion.enhancement_constant(ALPHAS), rtol=QUADRATURE_TOL)


@pytest.mark.parametrize("alpha", [4.0, 4.5, 10.0])
def test_savage_dai_diverges_for_alpha_at_least_4(alpha):
    """V^2/D ~ s^(3 - alpha) is not integrable for alpha >= 4: inf, never NaN or a finite number."""
    assert np.isinf(dispersion.enhancement_savage_dai(alpha))
    _, J = dispersion.power_family_integrals(alpha, 0.0, 1.0)
    assert np.isinf(J) and J > 0


def _hwang_hogg_reference(alpha, q, digits=30):
    """J and mean(D/D0) for D/D0 = (1 + q s^(alpha-1))/(1 + q) by mpmath at ``digits`` digits,
    with breakpoints clustered at the surface where the integrand is a fractional power."""
    with mpmath.workdps(digits):
        a, q = mpmath.mpf(alpha), mpmath.mpf(q)
        c, b = 1 / (1 + q), q / (1 + q)
        Dt = lambda s: c + b * s ** (a - 1)
        Vt = lambda s: s * (1 - s**a) / a
        points = [0] + [mpmath.mpf(10) ** -k for k in range(12, 0, -1)] + [mpmath.mpf(k) / 10 for k in range(2, 10)] + [1]
        J = mpmath.quad(lambda s: Vt(s) ** 2 / Dt(s), points)
        return float(J)


@pytest.mark.parametrize("alpha, q", [(0.3, 2.0), (0.999, 3.0), (1.0, 1.0), (1.5, 0.5), (2.5, 1e-3),
                                      (3.0, 10.0), (3.9, 100.0), (0.05, 5.0)])
def test_hwang_hogg_quadrature_against_30_digit_reference(alpha, q):
    """No closed form for Hwang–Hogg: compare with mpmath at 30 digits to the issue's 1e-12."""
    c, b = 1 / (1 + q), q / (1 + q)
    mean_ratio, J = dispersion.power_family_integrals(alpha, c, b)
    assert float(J) == pytest.approx(_hwang_hogg_reference(alpha, q), rel=QUADRATURE_TOL)
    assert float(mean_ratio) == pytest.approx(c + b / alpha, rel=1e-14)  # exact mean, closed


def _nested_form_eq5(v, D, h):
    """Paper Eq. (5) [eq:d_eff] literally: D_mean - (1/h) int v' int 1/D int v' (three nested quad)."""
    v_mean = quad(v, 0, h, epsabs=0, epsrel=1e-12)[0] / h
    dev = lambda z: v(z) - v_mean
    inner = lambda z: quad(dev, 0, z, epsabs=1e-13, epsrel=1e-11)[0]  # V crosses zero: absolute floor
    middle = lambda z: quad(lambda y: inner(y) / D(y), 0, z, epsabs=0, epsrel=1e-11, limit=100)[0]
    outer = quad(lambda z: dev(z) * middle(z), 0, h, epsabs=0, epsrel=1e-10, limit=100)[0]
    D_mean = quad(D, 0, h, epsabs=0, epsrel=1e-12)[0] / h
    return D_mean - outer / h


@pytest.mark.parametrize("model", ["constant", "hwang-hogg"])
def test_single_integral_equals_the_papers_nested_form(model):
    """The single positive integral (*) is Eq. (5) integrated by parts: both must agree.
    Nested quad at 1e-10 per level gives ~1e-9 overall; we ask 1e-8."""
    h, v_mean, alpha = 1.0, 1.0, 1.5
    D_b, K = 0.05, (0.4 if model == "hwang-hogg" else 0.0)
    v = lambda z: float(power_velocity(z, h, v_mean, alpha))
    shear = lambda z: (1 + alpha) * v_mean / h * (1 - z / h) ** (alpha - 1)
    D = lambda z: D_b * (1 + K * shear(z))
    nested = _nested_form_eq5(v, D, h)
    q = K * (1 + alpha) * v_mean / h
    D0 = D_b * (1 + q)
    mean_ratio, J = dispersion.power_family_integrals(alpha, 1 / (1 + q), q / (1 + q))
    single = D0 * (mean_ratio + (v_mean * h / D0) ** 2 * J)
    assert single == pytest.approx(nested, rel=1e-8)


def test_single_integral_equals_nested_form_for_savage_dai():
    """Same for D ∝ |dv/dz| (D vanishes at the surface, 1/D singular there)."""
    h, v_mean, alpha, D0 = 1.0, 1.0, 1.5, 0.05
    v = lambda z: float(power_velocity(z, h, v_mean, alpha))
    D = lambda z: D0 * (1 - z / h) ** (alpha - 1)
    nested = _nested_form_eq5(v, D, h)
    closed = D0 / alpha * (1 + float(dispersion.enhancement_savage_dai(alpha)) * (v_mean * h / D0) ** 2)
    assert closed == pytest.approx(nested, rel=1e-8)


def _table(alpha, n, h=0.02, v_mean=0.2, D0=1e-6, with_D=True):
    z = np.linspace(0, h, n)
    v = power_velocity(z, h, v_mean, alpha)
    D = D0 * (1 - z / h) ** (alpha - 1) if with_D else None
    return TableProfile(z, v, D)


def test_table_integrals_are_exact_for_a_linear_profile():
    """Couette (alpha = 1) is linear, so a 3-point table is exact: constant D gives 1/30."""
    h, v_mean, D = 0.1, 1.0, 1e-4
    table = _table(1.0, 3, h=h, v_mean=v_mean, with_D=False)
    D_bed, D_mean, shear_part = dispersion.table_integrals(table.z, table.v, D_c=D, beta=0.0)
    Pe = v_mean * h / D
    # 8-point Gauss–Legendre is exact for the quartic V^2 on each interval: roundoff only
    assert float((shear_part / (D_mean * Pe**2))[0]) == pytest.approx(1 / 30, rel=1e-13)


@pytest.mark.parametrize("alpha", [1.5, 2.0, 3.0])
def test_table_converges_to_the_closed_form(alpha):
    """A sampled power profile with sampled D = D0 s^(alpha-1) tends to Eq. (17) as the table
    is refined. The order depends on how D meets the surface: measured here, about 4 for alpha = 2
    (v quadratic, D linear), 1 for alpha = 3 (D ~ s^2 is flattened by linear interpolation where
    V^2/D matters most), and irregular for Bagnold (errors of both signs cancel). So the test asks
    for what holds for all: convergence at order >= 0.9 from 81 to 321 points, and a finest
    error below 1e-2."""
    h, v_mean, D0 = 0.02, 0.2, 1e-6
    closed = D0 / alpha * (1 + float(dispersion.enhancement_savage_dai(alpha)) * (v_mean * h / D0) ** 2)
    errors = []
    for n in (81, 161, 321):
        table = _table(alpha, n, h, v_mean, D0)
        _, D_mean, shear_part = dispersion.table_integrals(table.z, table.v, D_table=table.D)
        errors.append(abs(float((D_mean + shear_part)[0]) / closed - 1))
    orders = np.log2(np.array(errors[:-1]) / np.array(errors[1:]))
    assert errors[-1] < 1e-2
    assert np.all(orders >= 0.9), orders


def test_flux_deviation_vanishes_at_both_ends():
    for alpha in (0.2, 1.5, 3.8):
        assert float(power_flux_deviation(0.0, 1.0, 1.0, alpha)) == 0.0
        assert float(power_flux_deviation(1.0, 1.0, 1.0, alpha)) == 0.0
