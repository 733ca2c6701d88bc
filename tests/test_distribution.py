"""The distribution along the flow and the residence-time curve, against independent references:
the pure-shear limit in closed form, Taylor's Gaussian, the Aris moments, particle tracking, the
release shift from the Poisson problem, and the residence time of plug flow with axial diffusion."""

import math
import threading

import numpy as np
import pytest
from scipy import integrate
from scipy.special import ndtr

from granudisp.physics import dispersion, distribution as dist, particles


def layer(shape, release=None, **options):
    return dist.power_family_layer(*shape, release_s=release, **options)


def tau_at(lay, tau_mu):
    return tau_mu / lay.mu1


# ------------------------------------------------------------------------ pure shear limit
def pure_shear_quantile(alpha, Pe, tau, q):
    """Uniform release, power family, no mixing: lab position x_q = v_s t (1 - (1 - q)^alpha),
    v_s = (1 + alpha)/alpha v_mean; in the moving frame X_q = Pe tau ((1+alpha)/alpha (1-(1-q)^alpha) - 1)."""
    return Pe * tau * ((1.0 + alpha) / alpha * (1.0 - (1.0 - q) ** alpha) - 1.0)


Q = np.array([0.05, 0.25, 0.5, 0.75, 0.95])


@pytest.mark.parametrize("shape", [(1.5, 0.0, 1.0), (1.0, 1.0, 0.0), (0.8, 0.2, 0.8)])
def test_short_time_kernel_tends_to_the_pure_shear_quantiles(shape):
    # tau mu_1 = 1e-5 and Pe = 1e8: vertical mixing moves the quantiles by O(tau mu_1) = 1e-5 of
    # the span and axial diffusion by sqrt(2 D tau)/(Pe tau) ~ 1e-5; 1e-4 of the span bounds both
    # with a factor of 5 to spare.
    lay = layer(shape, check=False)
    tau, Pe = tau_at(lay, 1e-5), 1e8
    D = dist.concentration(lay, Pe, tau)
    assert D.method == "shear-kernel"
    span = Pe * tau * (1.0 + shape[0]) / shape[0]
    error = np.abs(D.quantile(Q) - pure_shear_quantile(shape[0], Pe, tau, Q)) / span
    assert np.max(error) < 1e-4


@pytest.mark.parametrize("shape", [(1.5, 0.0, 1.0), (1.0, 1.0, 0.0), (0.8, 0.2, 0.8)])
def test_short_time_kernel_accuracy_against_the_series(shape):
    # Where both run (tau mu_1 = 1e-4) the kernel's CDF is within 3 tau mu_1 of the converged
    # series (measured 0.2 to 1.0 tau mu_1: the kernel misses the walls' reflection, an O(tau)
    # effect), which is the accuracy the module docstring states.
    lay = layer(shape, check=False)
    tau, Pe = tau_at(lay, 1e-4), 1000.0
    kernel = dist.concentration(lay, Pe, tau, method="shear-kernel")
    series = dist.concentration(lay, Pe, tau, method="modal")
    assert series.error < 1e-8
    X = np.linspace(*dist.flow_bounds(lay, Pe, tau), 301)
    assert np.max(np.abs(kernel.cdf_at(X) - series.cdf_at(X))) < 3e-4


# -------------------------------------------------------------------------- Taylor limit
@pytest.mark.parametrize("shape", [(1.5, 0.0, 1.0), (0.8, 0.2, 0.8)])
def test_long_times_approach_taylors_gaussian(shape):
    lay = layer(shape, check=False)
    tau_mu, Pe = 300.0, 100.0
    tau = tau_at(lay, tau_mu)
    mean_Dt, J = dispersion.power_family_integrals(*shape)
    D_eff = float(mean_Dt + Pe**2 * J)
    D = dist.concentration(lay, Pe, tau)
    # the variance is 2 D_eff tau plus a constant of order Pe^2 J / mu_1, i.e. a relative
    # offset of order 1/(tau mu_1) = 3e-3; 1e-2 allows a factor of 3.
    assert abs(D.variance / (2.0 * D_eff * tau) - 1.0) < 1e-2
    # the CDF differs from the Gaussian by the skewness term of the Edgeworth series,
    # |skew|/(6 sqrt(2 pi)) * max|He2 phi| < 0.07 |skew|, plus the variance offset (< 0.25 %)
    X = np.linspace(D.X[0], D.X[-1], 401)
    gauss = ndtr(X / math.sqrt(2.0 * D_eff * tau))
    assert np.max(np.abs(D.cdf_at(X) - gauss)) < 0.07 * abs(D.skewness) + 3e-3


# ------------------------------------------------------------------------ the transform
@pytest.mark.parametrize("shape, release", [((1.5, 0.0, 1.0), None), ((1.0, 1.0, 0.0), 0.0), ((0.8, 0.2, 0.8), 1.0)])
def test_eigendecomposition_transform_matches_expm(shape, release):
    # e0^T exp(-tau A(k)) g by eigenvectors (with the fast modes eliminated) against scipy's
    # Pade expm: 1e-8 absolute (|cbar_hat| <= 1). expm of the full matrix loses eps * |tau A|
    # ~ 1e-7 to the basis's rates of up to 1e12, so the reference keeps the modes with rates
    # below 1e7 (checked once against a 40-digit mpmath expm of the full matrix, HH bed release,
    # j = 1: the eigenvector result agreed to 3e-12, full-matrix scipy expm missed by 1.6e-7).
    from scipy.linalg import expm

    lay = layer(shape, release, check=False)
    m, Pe = lay.model, 100.0
    tau = tau_at(lay, 0.3)
    transform = dist._Transform(m, Pe, 30.0, tau)
    transform.extend(96)
    phi = transform.at(tau, 96)[:, 0]
    for j in (1, 3, 10, 30, 96):
        k = 2.0 * np.pi * j / 30.0
        keep = m.rates < 1e7
        full = np.diag(m.rates) + k**2 * m.Dm + 1j * k * Pe * m.W
        A = full[np.ix_(keep, keep)]
        # for a release at one height the dropped modes start with O(1) amplitudes g_f and feed
        # the kept ones by about |A_sf g_f|/mu_f before they decay: the reference's own error
        dropped = float(np.max(np.abs(full[np.ix_(keep, ~keep)] @ (m.g[~keep] / m.rates[~keep]))))
        assert abs(phi[j] - (expm(-tau * A) @ m.g[keep])[0]) < 1e-8 + dropped


# ------------------------------------------------------------------------ Aris moments
MOMENT_CASES = [
    ((1.5, 0.0, 1.0), None, 0.03), ((1.5, 0.0, 1.0), None, 1.0), ((1.5, 0.0, 1.0), None, 10.0),
    ((0.8, 0.2, 0.8), None, 1.0), ((1.0, 1.0, 0.0), None, 3.0),
    ((1.5, 0.0, 1.0), 1.0, 0.3), ((1.5, 0.0, 1.0), 1.0, 3.0), ((1.0, 1.0, 0.0), 0.3, 1.0),
]


@pytest.mark.parametrize("shape, release, tau_mu", MOMENT_CASES)
def test_mean_variance_and_skewness_equal_the_aris_moments(shape, release, tau_mu):
    # The series' moments are closed-form integrals of the truncated Fourier series (not its
    # derivatives at k = 0), so they test the series against the exact E-function / Talbot sums
    # of the same basis: agreement to 1e-8 (the target) in units of the spread.
    lay = layer(shape, release, check=False)
    tau, Pe = tau_at(lay, tau_mu), 100.0
    D = dist.concentration(lay, Pe, tau)
    M1, var, third = lay.model.central_moments(np.array([tau]), Pe)
    sd = math.sqrt(var[0])
    assert abs(D.mean - M1[0]) / sd < 1e-8
    assert abs(D.variance / var[0] - 1.0) < 1e-8
    assert abs(D.skewness - third[0] / var[0] ** 1.5) < 1e-8


def test_layers_pickle_with_their_refinement_whose_safety_is_scaled():
    # a default layer carries its refinement as a partial (picklable, for multiprocessing); the
    # refined layer's basis difference is scaled for its closer sizes (48/56 against 24/32)
    import pickle

    lay = layer((1.5, 0.0, 1.0))
    again = pickle.loads(pickle.dumps(lay))
    assert again.finer is not None and again.finer().finer is None
    assert lay.basis_safety == 1.0
    assert lay.finer().basis_safety == pytest.approx(((32 / 24) ** 2 - 1) / ((56 / 48) ** 2 - 1))
    assert layer((1.5, 0.0, 1.0), sizes=(24, 32)).finer is None


def test_a_series_far_from_converged_says_so_and_has_no_complex_skewness():
    # Couette release at the surface, Pe = 1e4, tau mu_1 = 1e-3, on the default bases without
    # their refinement: 64 terms leave a "density" with a negative variance (measured -0.05
    # against the exact 1.4e-4). Its skewness was complex, which broke every comparison
    # downstream; it is NaN now, and the error estimates are large.
    lay = layer((1.0, 1.0, 0.0), 1.0, sizes=dist.POWER_SIZES["point"])
    D = dist.concentration(lay, 1e4, tau_at(lay, 1e-3), at=(0.05, 0.5, 0.95))
    assert D.variance <= 0.0 and math.isnan(D.skewness)
    assert D.quantile_error > 1.0 and D.error > 1.0
    refined = dist.concentration(layer((1.0, 1.0, 0.0), 1.0), 1e4, tau_at(lay, 1e-3), at=(0.05, 0.5, 0.95))
    assert isinstance(refined.skewness, float) and math.isnan(refined.skewness) == (refined.variance <= 0.0)


def test_table_layer_moments():
    # A measured-looking table (Bagnold-like speeds, D rising to the bed) through the same check.
    s = np.linspace(0.0, 1.0, 21)
    w = 1.0 / 1.5 - (2.5 / 1.5) * s**1.5
    Dt = 0.2 + 0.8 * s
    lay = dist.table_layer(s, w, Dt[:-1], Dt[1:], check=False)
    tau, Pe = tau_at(lay, 1.0), 50.0
    D = dist.concentration(lay, Pe, tau)
    M1, var, third = lay.model.central_moments(np.array([tau]), Pe)
    assert abs(D.mean - M1[0]) / math.sqrt(var[0]) < 1e-8
    assert abs(D.variance / var[0] - 1.0) < 1e-8
    assert abs(D.skewness - third[0] / var[0] ** 1.5) < 1e-8


def test_density_is_non_negative_and_bounded_by_the_flow():
    # Bagnold with Savage–Dai, uniform release, at the mixing time: no mass upstream of the bed
    # displacement or downstream of the surface one beyond axial diffusion (the grid spans the
    # flow bounds intersected with mean +- 16 sd); ringing below 1e-9 of the peak (series tolerance).
    lay = layer((1.5, 0.0, 1.0), check=False)
    tau, Pe = tau_at(lay, 1.0), 100.0
    D = dist.concentration(lay, Pe, tau)
    lo, hi = dist.flow_bounds(lay, Pe, tau)
    assert lo <= D.X[0] and D.X[-1] <= hi
    assert np.min(D.density) > -1e-9 * np.max(D.density)
    assert D.cdf[0] == pytest.approx(0.0, abs=1e-9) and D.cdf[-1] == pytest.approx(1.0, abs=1e-9)
    assert np.all(np.diff(D.cdf) > -1e-9)


# ------------------------------------------------------------- two humps, particle tracking
def test_two_humps_at_the_mixing_time_match_particle_tracking():
    shape, Pe = (1.5, 0.0, 1.0), 100.0
    lay = layer(shape, check=False)
    tau = tau_at(lay, 0.3)
    D = dist.concentration(lay, Pe, tau)
    f = D.density
    peaks = np.flatnonzero((f[1:-1] > f[:-2]) & (f[1:-1] >= f[2:]) & (f[1:-1] > 0.2 * f.max()))
    assert peaks.size == 2  # the bed's slow hump and the surface's fast one
    n = 40960
    X, _ = particles.track(particles.TracerModel.power_family(*shape), Pe, n, [tau], tau / 400.0, seed=7)
    edges = np.linspace(D.quantile(0.001)[0], D.quantile(0.999)[0], 41)
    counts = np.histogram(X[:, 0], edges)[0]
    p = np.diff(D.cdf_at(edges))
    z = (counts - n * p) / np.sqrt(n * p * (1.0 - p))
    # 40 bins: P(any |z| > 4.5) ~ 40 * 6.8e-6 = 3e-4 under the null; the Bessel depth steps are
    # exact in law and the trapezoid along the flow is second order (bias ~ (dtau)^2, negligible)
    assert np.max(np.abs(z)) < 4.5
    # and the particles show the two humps too (the histogram's two largest local maxima lie in
    # the bins of the computed ones)
    centres = 0.5 * (edges[1:] + edges[:-1])
    for peak in D.X[peaks + 1]:
        nearby = np.abs(centres - peak) < 2.5 * (edges[1] - edges[0])
        assert counts[nearby].max() >= counts[np.abs(centres - peak) < 6 * (edges[1] - edges[0])].max()


# ------------------------------------------------------------------- release shift (Poisson)
def poisson_shift(alpha, c, b, s0):
    """Pe G(s0) with (Dt G')' = -w, no flux, zero depth mean (quad, independent of the modes):
    Dt G' = -int_0^s w = -s (1 - s^alpha)/alpha. Returns G(s0) (the shift is Pe G(s0))."""
    dG = lambda s: -s * (1.0 - s**alpha) / alpha / (c + b * s ** (alpha - 1.0))  # noqa: E731
    G = lambda s: integrate.quad(dG, 0.0, s, epsabs=1e-14, epsrel=1e-13, limit=200)[0]  # noqa: E731
    mean = integrate.quad(G, 0.0, 1.0, epsabs=1e-14, epsrel=1e-12, limit=200)[0]
    return G(s0) - mean


@pytest.mark.parametrize("shape", [(1.5, 0.0, 1.0), (0.8, 0.2, 0.8)])
@pytest.mark.parametrize("s0", [0.3, 1.0])
def test_release_shift_at_long_times_is_the_poisson_solution(shape, s0):
    if shape[1] == 0.0:  # Savage–Dai: closed form too, G = -(s^(3-a)/(3-a) - s^3/3)/a + const
        a = shape[0]
        closed = -(s0 ** (3 - a) / (3 - a) - s0**3 / 3) / a + (1 / ((3 - a) * (4 - a)) - 1 / 12) / a
        assert poisson_shift(*shape, s0) == pytest.approx(closed, rel=1e-10)
    lay = layer(shape, s0, check=False)
    Pe = 100.0
    D = dist.concentration(lay, Pe, tau_at(lay, 30.0))  # the transient has decayed by e^-30
    # the shift is O(Pe) = O(100) (units of h): relative agreement to 1e-8 (quad at 1e-13, the
    # series' mean to 1e-8 of the spread, which is ~5 times the shift here)
    assert D.mean == pytest.approx(Pe * poisson_shift(*shape, s0), rel=1e-8)


@pytest.mark.parametrize("shape", [(0.1, 0.0, 1.0), (0.8, 0.2, 0.8)])
@pytest.mark.parametrize("s0", [1e-9, 1e-7, 1e-3, 1.0 - 1e-6])
def test_the_moments_of_a_release_next_to_a_diverging_surface(shape, s0):
    # The moments' graded mesh (physics/resolvent.py, which gives the pipeline's sigma_moments,
    # skewness and release shift) graded to a release that sat where D diverges: elements of
    # 1e-7 with a stiffness D/h of 1e11 beside one of 5e-4. Its long-time mean was 0.8 % to 100 %
    # off the Poisson shift (Savage–Dai alpha = 0.22, s0 = 1e-7 .. 1e-9) and its variance up to
    # 2.7 times off the flux-form basis (alpha = 0.1, s0 = 1e-9), stated to 1e-9; the bases'
    # own difference cannot see a mesh defect. Such a release is not graded to now (its element
    # is crossed faster than the earliest time served) and its load is the shape functions there
    # (the hat of the nearest vertex instead, alpha = 0.1 at s0 = 1e-3: the variance 1.4e-3 off).
    # Measured after: the mean within 3e-9 of the Poisson shift (quad at 1e-13; the transient
    # decayed by e^-50), the variance within 9.4e-6 of the flux-form basis (its own worst against
    # the mesh, at the surface), mostly 1e-7 .. 1e-8.
    from granudisp.physics import moments

    lay = dist._singular_point_layer(*shape, s0, check=False)
    mixed = moments.power_runout_moments(*shape, s0, np.array([50.0 / lay.mu1]), 1.0)
    assert mixed.mean[0] == pytest.approx(poisson_shift(*shape, s0), rel=1e-7)
    for tau_mu in (1e-3, 0.1, 10.0):
        tau = np.array([tau_at(lay, tau_mu)])
        for Pe in (10.0, 1e3, 1e5):
            reference = lay.model.variance(tau, Pe)[0]
            assert moments.power_runout_moments(*shape, s0, tau, Pe).variance[0] == pytest.approx(reference, rel=2e-5)


@pytest.mark.parametrize("shape, s0, tau_mu, Pe", [((3.0, 1.0, 0.0), 0.0, 5e-4, 4400.0),
                                                   ((1.5, 0.0, 1.0), 1.0, 1e-3, 1e4)])
def test_an_early_point_release_the_jacobi_basis_cannot_carry_takes_the_graded_basis(shape, s0, tau_mu, Pe):
    # Constant D released at the surface (a batch fuzz row): the Jacobi basis's variance was
    # negative, so no positions, and a residence time whose mean (0.069 s) lay below its own 5 %
    # time (0.109 s), unflagged. Bagnold released at the bed (bench_distribution section 1): the
    # positions 24 sd off, stated so. The graded flux-form basis (Layer.graded) now takes over
    # where the Jacobi one's variance is not positive or its estimate stays above REFINE_ABOVE:
    # measured against the graded mesh, variance 2.2e-8 and 5.4e-7, stated 5.6e-9 and 1.7e-5.
    from granudisp.physics import moments

    lay = layer(shape, s0)
    tau = tau_at(lay, tau_mu)
    reference = moments.power_runout_moments(*shape, s0, np.array([tau]), Pe)
    found = dist.concentration(lay, Pe, tau, at=(0.05, 0.5, 0.95))
    assert found.quantile_error < 1e-4
    assert found.variance == pytest.approx(reference.variance[0], rel=1e-5)
    assert abs(found.mean - reference.mean[0]) < 1e-5 * math.sqrt(reference.variance[0])
    X_L = Pe * tau  # the station the mean flow reaches at tau
    rtd = dist.residence_time(lay, Pe, X_L, points=0)
    assert rtd.p05 < rtd.p50 < rtd.p95 and rtd.p05 <= rtd.mean <= rtd.p95 and rtd.error < 1e-4


def test_a_fits_curve_takes_the_graded_basis_where_the_residence_time_does():
    # station_flux (the E(t) a fit compares with data) and residence_time share the choice of
    # basis (distribution._arrival_layer): the constant-D surface release above, whose smooth
    # basis cannot carry it, gives the same curve both ways to 1e-5 of its peak (test_fit's
    # bound at RTD_TOL; measured 6e-11). station_flux stayed on the smooth basis before.
    lay = layer((3.0, 1.0, 0.0), 0.0)
    Pe = 4400.0
    tau = tau_at(lay, 5e-4)
    rtd = dist.residence_time(lay, Pe, Pe * tau, points=40)
    E = dist.station_flux(lay, Pe, Pe * tau, rtd.tau)
    assert np.max(np.abs(E - rtd.E)) < 1e-5 * np.max(rtd.E)


# ------------------------------------------------------------------------ residence time
def plug_flow_layer():
    """No shear (w = 0), constant D: pure advection and diffusion along the flow."""
    s = np.linspace(0.0, 1.0, 3)
    return dist.table_layer(s, np.zeros(3), np.ones(2), np.ones(2), check=False)


def test_residence_time_of_plug_flow_with_axial_diffusion():
    # F = Phi((Pe tau - X_L)/sqrt(2 tau)) exactly; its mean is the expected time spent upstream of
    # the station, int_(-inf)^L G(x) dx with the steady Green function, = (L/U)(1 + 1/Bo): the
    # net-flux curve. (Levenspiel's open-open (1 + 2/Bo) is for the concentration sampled at the
    # station, a different curve.)
    lay = plug_flow_layer()
    Pe, X_L = 10.0, 50.0
    R = dist.residence_time(lay, Pe, X_L, D_eff_ratio=1.0)
    Bo = Pe * X_L
    assert R.bodenstein == Bo
    exact_F = 1.0 - ndtr((X_L - Pe * R.tau) / np.sqrt(2.0 * R.tau))
    assert np.max(np.abs(R.F - exact_F)) < 1e-7  # the series tolerance for the RTD (RTD_TOL)
    t_adv = X_L / Pe
    assert R.mean == pytest.approx(t_adv * (1.0 + 1.0 / Bo), rel=1e-9)
    rest = lambda t: ndtr((X_L - Pe * t) / math.sqrt(2.0 * t))  # noqa: E731
    second = 2.0 * integrate.quad(lambda t: t * rest(t), 0.0, 3.0 * t_adv, epsabs=1e-13, limit=400, points=[t_adv])[0]
    assert R.sd == pytest.approx(math.sqrt(second - R.mean**2), rel=1e-6)
    assert R.tanks == pytest.approx(R.mean**2 / R.sd**2)


def test_residence_time_in_the_taylor_regime():
    shape, Pe = (1.5, 0.0, 1.0), 100.0
    lay = layer(shape, check=False)
    X_L = Pe * tau_at(lay, 1000.0)
    mean_Dt, J = dispersion.power_family_integrals(*shape)
    D_eff = float(mean_Dt + Pe**2 * J)
    R = dist.residence_time(lay, Pe, X_L, points=400, D_eff_ratio=D_eff)
    t_adv = X_L / Pe
    # unit area: E is the exact derivative of F (trapezoid over 400 points: error ~1e-6)
    assert np.trapezoid(R.E, R.tau) == pytest.approx(R.F[-1] - R.F[0], abs=1e-5)
    assert R.F[0] == pytest.approx(1e-3, abs=1e-9) and R.F[-1] == pytest.approx(1.0 - 1e-3, abs=1e-9)
    assert np.all(np.diff(R.F) > 0.0)
    # Taylor regime: Gaussian with variance 2 D_eff t, so the mean is (1 + 1/Bo) t_adv up to the
    # O(1/(t_adv mu_1)) offset of the variance times 1/Bo: 1e-6 relative is generous.
    assert R.mean == pytest.approx(t_adv * (1.0 + 1.0 / R.bodenstein), rel=1e-6)
    # the spread: sqrt(2/Bo + ...) t_adv; the next terms are O(1/Bo) relative (Bo ~ 4000): 1 %
    assert R.sd == pytest.approx(math.sqrt(2.0 / R.bodenstein) * t_adv, rel=1e-2)
    assert R.p05 < R.p50 < R.p95
    assert R.p50 == pytest.approx(t_adv, rel=3.0 / R.bodenstein)


# ------------------------------------------------------------------- the slowest branch
BRANCH_CASES = [(1.5, 0.0, 1.0, None), (0.5, 0.0, 1.0, None), (1.5, 1.0, 0.0, None), (2.5, 0.5, 0.5, 0.9),
                (1.5, 0.0, 1.0, 0.3)]


@pytest.mark.parametrize("alpha, c, b, s0", BRANCH_CASES)
@pytest.mark.parametrize("Pe", [1e-4, 1.0, 1e3, 1e6])
def test_branch_series_cumulants_are_the_aris_moments(alpha, c, b, s0, Pe):
    """kappa_1 and kappa_2 of the Rayleigh–Schrödinger series (no eigendecomposition) against
    the exact Aris mean and variance of the same basis at tau mu_1 = 40 and 1e6, where every
    other mode has decayed below e^-40: to 1e-12 (rounding of sums over ~25 modes)."""
    layer = dist.power_family_layer(alpha, c, b, s0)
    scale, lam, ell = dist._branch_coefficients(layer.model, Pe)
    for tau_mu1 in (40.0, 1e6):
        tau = tau_mu1 / layer.mu1
        m1, S2, Sd = layer.model.parts(np.array([tau]))
        mean, variance = Pe * m1[0], Pe**2 * (S2[0] - m1[0] ** 2) + Sd[0]
        assert (ell[1] - tau * lam[1]) / scale == pytest.approx(mean, rel=1e-12, abs=1e-12 * math.sqrt(variance))
        assert 2.0 * (ell[2] - tau * lam[2]) / scale**2 == pytest.approx(variance, rel=1e-12)


@pytest.mark.parametrize("alpha, c, b, s0", BRANCH_CASES)
def test_branch_and_modal_transforms_agree_after_mixing(alpha, c, b, s0):
    """At tau mu_1 = 60 both transforms apply: the branch (where its series converges; the modal
    terms beyond) and the eigendecompositions. Same percentiles to 1e-9 of the spread (both
    are good to ~1e-10 here)."""
    layer = dist.power_family_layer(alpha, c, b, s0)
    tau = 60.0 / layer.mu1
    for Pe in (1e-4, 1.0):
        branch = dist.concentration(layer, Pe, tau)
        modal = dist._series_distribution  # the modal transform alone, through the same series
        a, b_ = dist._window(layer, Pe, tau)
        transform = dist._Transform(layer.model, Pe, b_ - a, tau)
        transform.extend(branch.terms)
        phi = transform.at(tau, branch.terms)[:, 0]
        psi = phi * np.exp(1j * 2.0 * np.pi * np.arange(branch.terms + 1) / (b_ - a) * (a + 0.5 * (b_ - a)))
        reference = modal(psi, a, b_ - a, tau, Pe, 1024, 0.0)
        spread = reference.quantile([0.95])[0] - reference.quantile([0.05])[0]
        assert np.max(np.abs(branch.quantile(Q) - reference.quantile(Q))) < 1e-9 * spread


@pytest.mark.parametrize("alpha, c, b", [(1.5, 0.0, 1.0), (0.5, 0.0, 1.0), (2.9, 0.0, 1.0), (1.5, 1.0, 0.0)])
@pytest.mark.parametrize("Pe", [1e-4, 1e2, 1e6])
def test_far_past_mixing_the_distribution_is_cornish_fisher(alpha, c, b, Pe):
    """At tau mu_1 = 1e9 (a runout a billion mixing times long: eigenvalue rounding times tau
    ruined the modal series there) the distribution is Gaussian with the Aris variance and its
    small skewness: the Cornish–Fisher quantiles ``mean + sd (z + gamma_1 (z^2 - 1)/6)`` are
    right to O(gamma_1^2, gamma_2) ~ 1/(tau mu_1) = 1e-9 sd; checked to 1e-8 sd, the variance
    to 1e-10."""
    layer = dist.power_family_layer(alpha, c, b)
    tau = 1e9 / layer.mu1
    found = dist.concentration(layer, Pe, tau)
    variance = layer.model.variance(np.array([tau]), Pe)[0]
    assert found.variance == pytest.approx(variance, rel=1e-10) and found.error < 1e-9
    sd, skew = math.sqrt(variance), found.skewness
    assert abs(skew) < 1e-3
    z = np.array([-1.6448536269514729, -0.6744897501960817, 0.0, 0.6744897501960817, 1.6448536269514729])
    expected = found.mean + sd * (z + skew * (z**2 - 1.0) / 6.0)
    assert np.max(np.abs(found.quantile(Q) - expected)) < 1e-8 * sd


# ---------------------------------------------------- local error estimates (positions, F)
def test_settled_estimate_of_algebraic_and_geometric_sequences():
    # Errors C J^-p on the TERMS ladder: the estimate from the last two changes is the error
    # itself (to the bisection's rounding) times SETTLED_SAFETY for any p, or the last change
    # where that is larger; geometric (spectral) errors are over-estimated (safe), never below the
    # last change; with several components the worst one counts.
    terms = np.array(dist.TERMS, dtype=float)
    for p in (0.5, 1.0, 2.0, 4.0):
        errors = 3.0 / terms**p
        for n in range(3, terms.size + 1):
            changes = list(np.abs(np.diff(errors[:n])))
            expected = max(dist.SETTLED_SAFETY * errors[n - 1], changes[-1])
            assert dist._settled(changes, terms[:n], math.inf) == pytest.approx(expected, rel=1e-6)
    errors = 0.5 ** (terms / 16.0)
    for n in range(3, terms.size + 1):
        changes = list(np.abs(np.diff(errors[:n])))
        assert dist._settled(changes, terms[:n], math.inf) >= max(errors[n - 1], changes[-1])
    assert dist._settled([1e-3], terms[:2], 5e-4) == 5e-4  # one change: only the bound is known
    assert dist._settled([1e-3, 2e-3], terms[:3], 2e-3) == 2e-3  # growing changes: the bound
    assert dist._settled([1e-3, 1e-4], terms[:3], 1e-9) == 1e-9  # never above the bound
    slow, fast = 1.0 / terms[:3], 1.0 / terms[:3] ** 4
    pair = [np.array([abs(slow[i + 1] - slow[i]), abs(fast[i + 1] - fast[i])]) for i in range(2)]
    assert dist._settled(pair, terms[:3], math.inf) == dist._settled([c[0] for c in pair], terms[:3], math.inf)


POSITION_CASES = [((1.5, 0.0, 1.0), None, 1.0, 1e4, True), ((1.5, 0.0, 1.0), None, 0.03, 100.0, True),
                  ((1.0, 1.0, 0.0), None, 1e-3, 100.0, True), ((1.0, 1.0, 0.0), 1.0, 1.0, 100.0, True),
                  ((1.5, 0.0, 1.0), 0.5, 1.0, 1e3, True),
                  ((1.5, 0.0, 1.0), None, 1e3, 1e4, True),  # mixed: the bases compared by their moments
                  # the 24-function depth basis is 3e-5 sd off here although the series settles
                  # to 3e-8: only the basis check can tell (and it must)
                  ((0.8, 0.2, 0.8), None, 0.3, 1e4, False)]


@pytest.mark.parametrize("shape, release, tau_mu, Pe, converges", POSITION_CASES)
def test_positions_mode_error_estimate_bounds_the_error(shape, release, tau_mu, Pe, converges):
    # concentration(at=q) stops when the asked positions have settled (to 1e-7 sd), far earlier
    # than the CDF everywhere; its quantile_error must still bound the error against a larger
    # basis at tolerance 1e-12 (converged: its own CDF error below 1e-9), and be below the
    # pipeline's warning level 1e-6 where the working basis is fine enough. On the default bases
    # without their refinement (the next test), so that the estimate is tested where it is large.
    Q3 = np.array([0.05, 0.5, 0.95])
    lay = layer(shape, release, sizes=dist.POWER_SIZES["uniform" if release is None else "point"])
    assert lay.finer is None and layer(shape, release).finer is not None
    tau = tau_at(lay, tau_mu)
    found = dist.concentration(lay, Pe, tau, at=Q3)
    reference = dist.concentration(layer(shape, release, sizes=(48, 56), check=False), Pe, tau, tol=1e-12,
                                   method="modal")
    assert reference.error < 1e-9
    sd = math.sqrt(found.variance)
    actual = np.max(np.abs(found.quantile(Q3) - reference.quantile(Q3))) / sd
    assert actual <= found.quantile_error
    assert (found.quantile_error < 1e-6) == converges
    assert np.isnan(dist.concentration(lay, Pe, tau).quantile_error)  # not asked for: not estimated


# (alpha < 1 with a release at one height takes the flux-form basis, not the Jacobi one:
# _singular_point_layer; the Hwang–Hogg case was alpha = 0.8, where the 80/88 reference itself
# is 1.4e-6 sd off the graded mesh's moments)
REFINE_CASES = [((1.5, 0.0, 1.0), 1.0, 1e-3, 100.0, 1e-6), ((1.5, 0.2, 0.8), 1.0, 1e-3, 100.0, 1e-5)]


@pytest.mark.parametrize("shape, release, tau_mu, Pe, within", REFINE_CASES)
def test_positions_refine_the_depth_basis_where_it_is_too_coarse(shape, release, tau_mu, Pe, within, monkeypatch):
    # The finer Jacobi step on its own: both releases here are still rough (_rough), which now sends
    # them to the graded basis first (test_a_rough_point_release_takes_the_graded_basis_from_the_
    # warning_level); that rule is off in this test.
    monkeypatch.setattr(dist, "ROUGH_REFINE_ABOVE", math.inf)
    # Where the default bases' positions are estimated worse than REFINE_ABOVE (1e-4 sd), the
    # finer bases (REFINED_SIZES) are used. Measured against an 80/88-function reference, surface
    # releases at Pe = 100, tau mu_1 = 1e-3: Bagnold 2.2e-5 -> 6e-8 sd (estimates 3.1e-4 ->
    # 1.1e-6), Hwang–Hogg-like (alpha 1.5, D/D0 = 0.2 + 0.8 s^0.5) 3.4e-5 -> 1.9e-7 (4.3e-4 ->
    # 1.1e-6). The refined estimate still bounds the
    # actual error, and the positions are within ``within`` sd of the reference, which the coarse
    # bases' are not.
    Q3 = np.array([0.05, 0.5, 0.95])
    kind = "uniform" if release is None else "point"
    coarse_layer = layer(shape, release, sizes=dist.POWER_SIZES[kind])
    tau = tau_at(coarse_layer, tau_mu)
    reference = dist.concentration(layer(shape, release, sizes=(80, 88), check=False), Pe, tau, tol=1e-12,
                                   method="modal")
    assert reference.error < 1e-9
    sd = math.sqrt(reference.variance)
    coarse = dist.concentration(coarse_layer, Pe, tau, at=Q3)
    found = dist.concentration(layer(shape, release), Pe, tau, at=Q3)
    coarse_error = np.max(np.abs(coarse.quantile(Q3) - reference.quantile(Q3))) / sd
    actual = np.max(np.abs(found.quantile(Q3) - reference.quantile(Q3))) / sd
    assert coarse.quantile_error > dist.REFINE_ABOVE and coarse_error > within
    assert actual <= found.quantile_error and actual < within
    # what was returned is the refined bases' series, to the last digit
    direct = dist.concentration(layer(shape, release, sizes=dist.REFINED_SIZES[kind]), Pe, tau, at=Q3)
    assert np.array_equal(found.quantile(Q3), direct.quantile(Q3))


def test_residence_time_local_error_bounds_the_percentiles():
    # Bagnold Savage–Dai at Pe = 4000 before mixing (t_adv mu_1 = 0.16, scenarios/chute.toml): the
    # sharp surface front makes the CDF bound over every position 1e-5, while F at the station
    # settles to 1e-6 and better. The percentiles against a reference at tolerance 1e-10 move by at
    # most (error of F)/E, with E the flux there.
    lay = layer((1.5, 0.0, 1.0))
    Pe = 4000.0
    X_L = Pe * tau_at(lay, 0.16)
    found = dist.residence_time(lay, Pe, X_L, points=0)
    reference = dist.residence_time(lay, Pe, X_L, points=0, tol=1e-10)
    assert found.tau.size == 0 and reference.error <= found.error < 1e-5
    for name in ("p05", "p50", "p95"):
        t, t_ref = getattr(found, name), getattr(reference, name)
        E = dist.station_flux(lay, Pe, X_L, np.array([t_ref]))[0]
        assert abs(t - t_ref) * E <= found.error + reference.error
    # with a curve, E is judged too (it converges more slowly): more terms, a smaller error of F
    curve = dist.residence_time(lay, Pe, X_L, points=50)
    assert curve.tau.size == 50 and curve.terms >= found.terms
    for name in ("p05", "p50", "p95"):
        E = dist.station_flux(lay, Pe, X_L, np.array([getattr(curve, name)]))[0]
        assert abs(getattr(curve, name) - getattr(found, name)) * E <= found.error + curve.error


def test_the_arrival_window_starts_where_the_front_reaches_the_station_even_after_t_adv():
    # Bagnold released at the bed, Pe = 1e4, the station at 1e-3 t_mix: the front (the flow bound
    # cut by 16 moment spreads) reaches the station only at 2.6 t_adv. The search had stopped at
    # t_adv, so the first piece lay before the front, with the station outside its Fourier window:
    # F there was -1, and the mean arrival time came out 2.3515e-3 h^2/D0, 3.4 % late (40,000
    # tracked particles: 2.2684e-3 +- 0.0086e-3; now 2.2741e-3), with an error stated at 2e-6.
    lay = layer((1.5, 0.0, 1.0), 1.0).graded()
    Pe = 1e4
    X_L = Pe * tau_at(lay, 1e-3)
    start, end = dist.arrival_window(lay, Pe, X_L)
    upper = lambda t: dist._lab_windows(lay, Pe, np.array([t]))[1][0]  # noqa: E731
    assert start > 2.0 * X_L / Pe and upper(start) >= X_L > upper(0.999 * start)
    bounds = dist._piece_bounds(start, end, dist.PIECE_RATIO)
    first = dist._LabSeries(lay, Pe, X_L, bounds[0], bounds[1], dist.RTD_TOL, flux=False)
    assert np.max(np.abs(first(np.geomspace(bounds[0], bounds[1], 9))[0])) < 1e-5  # nothing has passed yet


def test_an_F_that_misses_its_ends_is_in_the_stated_error(monkeypatch):
    # Coefficients that converge to wrong values are invisible to the pieces' own estimates; F at
    # the window's end short of 1 (by more than the last piece's error) is what shows them (1 - F
    # at 1e-5 before _WindowModes, with estimates of 1e-8). Here F is made to miss 1 by 3e-6 after
    # the 95 % time and the spread: the stated error takes it; untouched, it stays below 1e-6.
    lay = layer((1.5, 0.0, 1.0))
    Pe = 100.0
    X_L = Pe * tau_at(lay, 3.0)
    plain = dist.residence_time(lay, Pe, X_L, points=0)
    assert plain.error < 1e-6
    real = dist._LabSeries.__call__

    def short(self, t):
        F, E = real(self, t)
        return np.where(np.asarray(t) > plain.p95 + plain.sd, F - 3e-6, F), E

    monkeypatch.setattr(dist._LabSeries, "__call__", short)
    found = dist.residence_time(lay, Pe, X_L, points=0)
    assert found.error >= 3e-6 - plain.error
    # and so does E's (the curve's): the F error builds up within a piece, log 1.5 in log tau
    curve = dist.residence_time(lay, Pe, X_L, points=50)
    assert curve.flux_error >= (3e-6 - plain.error) / math.log(dist.PIECE_RATIO)


def station_cdf_from_the_positions(lay, Pe, X_L, t, q):
    """F at the station at time t by another route: the positions' CDF at t (the fixed-time
    transform, with its own basis check and choice of basis), at the station's place in the
    moving frame."""
    found = dist.concentration(lay, Pe, t, at=np.array([1.0 - q]))
    return 1.0 - float(found.cdf_at(X_L - Pe * t)[0])


@pytest.mark.parametrize("shape, release, Pe, tau_mu, before", [
    ((1.0, 1.0, 0.0), 0.5, 1e4, 1e-3, 0.44),  # Couette, constant D, released at mid-depth
    ((1.0, 1.0, 0.0), None, 1e3, 0.1, 2.7e-4),  # the same flow, a uniform release
])
def test_the_arrivals_are_checked_on_the_depth_basis(shape, release, Pe, tau_mu, before):
    # The depth basis is checked at the 5/50/95 % times (_station_basis_error): on the working
    # Jacobi basis alone these series converged (truncation estimates 5e-8 and 1e-7) to the wrong
    # curve, F off by `before` at those times; residence_time moves to the graded basis (a release
    # at one height) or the finer one (uniform). F at its percentile times must be the positions'
    # CDF there to 1e-5: 10 times the largest measured difference (1.1e-6 on a Bagnold bed release,
    # 3e-8 here), and below RTD_REFINE_ABOVE, the level it refines above.
    lay = layer(shape, release)
    X_L = Pe * tau_at(lay, tau_mu)
    coarse = dist._residence_time_on(lay, Pe, X_L, 0, math.nan, dist.RTD_TOL).value
    found = dist.residence_time(lay, Pe, X_L, points=0)
    assert coarse.basis_error > 1e-4 > dist.RTD_REFINE_ABOVE >= found.basis_error
    assert found.error >= found.basis_error
    worst_coarse = 0.0
    for q in (0.05, 0.5, 0.95):
        t = getattr(found, f"p{round(100 * q):02d}")
        F = station_cdf_from_the_positions(lay, Pe, X_L, t, q)
        assert abs(F - q) < 1e-5
        t_coarse = getattr(coarse, f"p{round(100 * q):02d}")
        worst_coarse = max(worst_coarse, abs(station_cdf_from_the_positions(lay, Pe, X_L, t_coarse, q) - q))
    assert worst_coarse > 0.3 * before  # the coarse curve was wrong by about that, and its check saw it
    assert coarse.basis_error > 0.3 * worst_coarse
    # a fit's curve (station_flux) checks its basis the same way and lands on the same better one
    times = np.array([found.p05, found.p50, found.p95])
    better = (lay.graded or lay.finer)()
    on_better = dist._station_flux_on(better, Pe, X_L, times, dist.RTD_TOL, dist.PIECE_RATIO).value
    assert np.array_equal(dist.station_flux(lay, Pe, X_L, times), on_better)


def test_a_finer_basis_whose_check_is_no_better_is_not_built(monkeypatch):
    # residence_time checks the finer Jacobi basis at the coarse curve's times before building
    # its curve (fixed-time transforms); where that check is no better, the coarse curve stays.
    # The uniform Couette release above, with that prediction made to say "no better":
    lay = layer((1.0, 1.0, 0.0))
    Pe = 1e3
    X_L = Pe * tau_at(lay, 0.1)
    built, real_on, real_check = [], dist._residence_time_on, dist._station_basis_error

    def on(layer_, *args):
        built.append(layer_)
        return real_on(layer_, *args)

    def no_better(layer_, Pe_, series_at, times, own=True):
        return real_check(layer_, Pe_, series_at, times) if own else math.inf

    monkeypatch.setattr(dist, "_residence_time_on", on)
    monkeypatch.setattr(dist, "_station_basis_error", no_better)
    found = dist.residence_time(lay, Pe, X_L, points=0)
    assert built == [lay] and found.basis_error > dist.RTD_REFINE_ABOVE  # stated, not hidden
    monkeypatch.setattr(dist, "_station_basis_error", real_check)
    built.clear()
    refined = dist.residence_time(lay, Pe, X_L, points=0)
    assert len(built) == 2 and refined.basis_error < found.basis_error


def test_a_basis_that_cannot_resolve_the_arrivals_hands_over_to_the_graded_one():
    # Couette released at mid-depth, Pe = 1e3, the station at tau mu_1 = 1e-3: on the Jacobi basis
    # the arrival times' variance comes out negative ("not resolved"); the graded basis has them
    # (F at its percentile times the positions' to 1e-5, as above).
    lay = layer((1.0, 1.0, 0.0), 0.5)
    Pe = 1e3
    X_L = Pe * tau_at(lay, 1e-3)
    with pytest.raises(ValueError, match="not resolved"):
        dist._residence_time_on(lay, Pe, X_L, 0, math.nan, dist.RTD_TOL)
    found = dist.residence_time(lay, Pe, X_L, points=0)
    for q in (0.05, 0.5, 0.95):
        t = getattr(found, f"p{round(100 * q):02d}")
        assert abs(station_cdf_from_the_positions(lay, Pe, X_L, t, q) - q) < 1e-5


def test_shared_modes_decompose_each_wavenumber_once(monkeypatch):
    # The next rung's period is twice as long: its even wavenumbers are this rung's, so only its
    # odd ones are decomposed; each row is that of decomposing its wavenumber alone (to rounding:
    # the adiabatic elimination's scale depends on the block's largest k).
    lay = layer((1.5, 0.0, 1.0), check=False)
    Pe, tau_min = 1e3, tau_at(lay, 0.01)
    decomposed = []
    real = dist._modal_terms

    def counting(model, Pe, k, tau_min):
        decomposed.extend(k)
        return real(model, Pe, k, tau_min)

    monkeypatch.setattr(dist, "_modal_terms", counting)
    shared = dist._SharedModes(lay.model, Pe, tau_min)
    assert shared.rung(40.0) == 0 and shared.rung(41.0) == 1 and shared.rung(20.0) == -1 and shared.rung(19.0) == -1 and shared.rung(21.0) == 0
    coarse = shared.terms(0, np.arange(65))
    assert len(decomposed) == 65
    fine = shared.terms(1, np.arange(129))
    assert len(decomposed) == 65 + 64
    assert np.array_equal(fine[0][::2], coarse[0]) and np.array_equal(fine[1][::2], coarse[1])
    k = 2.0 * np.pi * np.arange(129) / 80.0
    lam, amp = real(lay.model, Pe, k, tau_min)
    for tau in (tau_min, 10.0 * tau_min):
        direct = np.sum(amp * np.exp(-tau * lam), axis=1)
        from_shared = np.sum(fine[1] * np.exp(-tau * np.minimum(fine[0], 1e30)), axis=1)
        assert np.max(np.abs(from_shared - direct)) < 1e-12


@pytest.mark.parametrize("span", [dist.SHARE_SPAN, math.inf])
def test_a_late_piece_keeps_no_modes_set_by_the_windows_start(monkeypatch, span):
    # Couette released at s0 = 0.6 on the graded mesh, Pe = 100, the station at tau mu_1 = 1e-4:
    # the window starts at tau = 6e-9, and modes shared from there kept rates up to 1e3/6e-9; an
    # eigenvalue is good to eps times the matrix, so at tau ~ 1 the piece's 1 - F came out 1e-6
    # (where it is 1e-12: every tracer has passed), 27 times its own estimate, and the arrival
    # time's sd 1.16e-2, 24 times a particle simulation's (120,000 particles: 4.85e-4 +- 0.21e-4, the
    # mean 1.7525e-4 +- 0.010e-4; now 5.13e-4 and 1.7512e-4, as on the Jacobi basis).
    # Sharing within spans of SHARE_SPAN (each eliminated from its own start) gives the piece's
    # series on its own transform; one span for the whole window (inf, the code before) does not.
    monkeypatch.setattr(dist, "SHARE_SPAN", span)
    lay = dist._singular_point_layer(1.0, 1.0, 0.0, 0.6, check=False)
    Pe = 100.0
    X_L = Pe * tau_at(lay, 1e-4)
    start, end = dist.arrival_window(lay, Pe, X_L)
    bounds = dist._piece_bounds(start, end, dist.PIECE_RATIO)
    assert start < 1e-8 and end > 1.0
    i = int(np.searchsorted(bounds, 1.0))
    modes = dist._WindowModes(lay.model, Pe, float(bounds[0]))
    shared = dist._LabSeries(lay, Pe, X_L, bounds[i], bounds[i + 1], dist.RTD_TOL, flux=False,
                             shared=modes(float(bounds[i])))
    own = dist._LabSeries(lay, Pe, X_L, bounds[i], bounds[i + 1], dist.RTD_TOL, flux=False)
    t = np.geomspace(bounds[i], bounds[i + 1], 7)
    assert np.max(np.abs(1.0 - own(t)[0])) < 1e-10
    off = float(np.max(np.abs(shared(t)[0] - own(t)[0])))
    # a later piece, where those wrong coefficients take F above 1: what residence_time states
    j = int(np.searchsorted(bounds, 8.0)) - 1
    later = dist._LabSeries(lay, Pe, X_L, bounds[j], bounds[j + 1], dist.RTD_TOL, flux=False,
                            shared=modes(float(bounds[j])))
    if math.isfinite(span):
        assert off <= shared.error + own.error
        assert later.outside <= later.error
    else:
        assert off > 10.0 * (shared.error + own.error)
        assert later.outside > 100.0 * later.error


def test_window_modes_share_within_a_span_and_eliminate_from_its_start():
    lay = layer((1.5, 0.0, 1.0), check=False)
    span = dist.SHARE_SPAN
    modes = dist._WindowModes(lay.model, 100.0, 1e-6)
    first = modes(1e-6)
    assert modes(0.99 * span * 1e-6) is first and first.tau_min == 1e-6
    assert modes(span * 1e-6) is not first and modes(span * 1e-6).tau_min == pytest.approx(1e-6 * span)
    assert modes(3.0 * span**3 * 1e-6).tau_min == pytest.approx(1e-6 * span**3)


@pytest.mark.parametrize("shape, release, Pe, tadv_mu", [((1.5, 0.0, 1.0), None, 1e4, 0.1),
                                                         ((0.8, 0.2, 0.8), 1.0, 1e3, 1.0)])
def test_pieces_on_shared_periods_agree_with_their_own(shape, release, Pe, tadv_mu):
    # Each piece of the arrival window on the shared rung's (longer) period against the same piece
    # on its own period: F at times across the piece within the sum of their error estimates.
    # As in _arrival_pieces, the piece holding t_adv comes first and sets P_ref; the pieces
    # before it then sit on rungs <= 0 with periods longer than their own.
    lay = layer(shape, release, check=False)
    X_L = Pe * tau_at(lay, tadv_mu)
    start, end = dist.arrival_window(lay, Pe, X_L)
    bounds = dist._piece_bounds(start, end, dist.PIECE_RATIO)
    shared = dist._SharedModes(lay.model, Pe, float(bounds[0]))
    first = int(dist._piece_of(bounds, X_L / Pe))
    longer = 0
    for i in [first] + [i for i in range(max(first - 3, 0), min(first + 3, bounds.size - 1)) if i != first]:
        t = np.geomspace(bounds[i], bounds[i + 1], 7)
        own = dist._LabSeries(lay, Pe, X_L, bounds[i], bounds[i + 1], dist.RTD_TOL, flux=False)
        on_rung = dist._LabSeries(lay, Pe, X_L, bounds[i], bounds[i + 1], dist.RTD_TOL, flux=False, shared=shared)
        assert on_rung.P >= own.P
        longer += on_rung.P > 1.01 * own.P
        assert np.max(np.abs(on_rung(t)[0] - own(t)[0])) <= own.error + on_rung.error
    assert longer >= 3  # pieces whose shared period is longer than their own were compared


def test_a_piece_is_converged_no_further_than_the_worst_piece_before_it(monkeypatch):
    # Bagnold, uniform release, Pe = 1e4, t_adv mu_1 = 0.1 (sharp fronts in F(t)): the piece
    # holding t_adv (built first) stops short of RTD_TOL with every term the shared wavenumbers
    # allow, so the pieces after it need not go below its error (PIECE_BUDGET). The curve's stated
    # error, the largest of its pieces', is no larger; fewer terms in all; F at times across each
    # piece within the two pieces' own estimates of each other.
    lay = layer((1.5, 0.0, 1.0), check=False)
    Pe = 1e4
    X_L = Pe * tau_at(lay, 0.1)
    start, end = dist.arrival_window(lay, Pe, X_L)
    built = {}
    for budget in (False, True):
        monkeypatch.setattr(dist, "PIECE_BUDGET", budget)
        built[budget] = dist._arrival_pieces(lay, Pe, X_L, dist._piece_bounds(start, end, dist.PIECE_RATIO),
                                             X_L / Pe, dist.RTD_TOL, False)
    (bounds, plain), (bounds_b, budgeted) = built[False], built[True]
    assert max(s.error for s in plain) > 10.0 * dist.RTD_TOL  # the scene has a piece beyond tol
    assert max(s.error for s in budgeted) <= max(s.error for s in plain)
    assert sum(s.terms for s in budgeted) < sum(s.terms for s in plain)
    assert np.array_equal(bounds, bounds_b)
    for i, (a, b) in enumerate(zip(plain, budgeted)):
        t = np.geomspace(bounds[i], bounds[i + 1], 9)
        assert np.max(np.abs(a(t)[0] - b(t)[0])) <= a.error + b.error


def test_phi_functions_against_mpmath():
    # g1 = (1 - e^-x)/x and g2 = (1 - (1 + x) e^-x)/x^2 at 40 digits: moduli on both sides of the
    # series/direct switch (|x| = 1) and where e^-x underflows (|x| > 745), phases from real to
    # imaginary (the lab frame's i k Pe), random and fixed. 2e-15 relative: a few roundings (the
    # series' sums stay below e^|x| <= e; the direct g2 = (g1 - e^-x)/x loses a few eps/|x| with
    # |x| >= 1); measured at most 8.7e-16 over 5000 random points.
    import mpmath

    mpmath.mp.dps = 40
    rng = np.random.default_rng(20141031)
    moduli = np.concatenate([np.geomspace(1e-9, 1e4, 40), [0.999, 1.001, 745.0, 800.0], 10 ** rng.uniform(-9, 4, 100),
                             rng.uniform(0.5, 2.0, 100)])
    phases = np.concatenate([np.tile([0.0, 0.5 * math.pi], 22), rng.uniform(0.0, 0.5 * math.pi, 200)])
    for r, phase in zip(moduli, phases):
        x = r * complex(math.cos(phase), math.sin(phase))
        g1, g2 = dist._phi_functions(np.array([x]))
        X = mpmath.mpc(x.real, x.imag)
        e = mpmath.exp(-X)
        exact1, exact2 = complex((1 - e) / X), complex((1 - (1 + X) * e) / X**2)
        assert abs(exact1 - g1[0]) <= 2e-15 * abs(exact1), (r, phase)
        assert abs(exact2 - g2[0]) <= 2e-15 * abs(exact2), (r, phase)


def test_arrival_moments_are_the_exact_integrals_of_the_series():
    # Bagnold at Pe = 1e4 before mixing (sharp fronts in F(t)): the closed-form integrals of each
    # piece's series against Gauss–Legendre on 128 geometric panels of 16 points a piece (converged
    # to 2e-16: 8 panels, the old rule, were 1.3e-7 sd off, 32 panels 6e-10): to 1e-12 sd.
    from granudisp.physics.quadrature import gauss_legendre_01

    lay = layer((1.5, 0.0, 1.0), check=False)
    Pe = 1e4
    X_L = Pe * tau_at(lay, 0.1)
    start, end = dist.arrival_window(lay, Pe, X_L)
    bounds, series = dist._arrival_pieces(lay, Pe, X_L, dist._piece_bounds(start, end, dist.PIECE_RATIO),
                                          X_L / Pe, dist.RTD_TOL, False)
    xg, wg = gauss_legendre_01(16)
    first = second = 0.0
    for i, piece in enumerate(series):
        edges = np.geomspace(bounds[i], bounds[i + 1], 129)
        t = (edges[:-1, None] + np.diff(edges)[:, None] * xg[None, :]).ravel()
        w = (np.diff(edges)[:, None] * wg[None, :]).ravel()
        rest = 1.0 - piece(t)[0]
        first, second = first + np.sum(w * rest), second + np.sum(w * t * rest)
    mean = bounds[0] + first
    sd = math.sqrt(bounds[0] ** 2 + 2.0 * second - mean**2)
    exact_mean, exact_sd = dist._arrival_moments(series, bounds, math.nan)
    assert abs(exact_mean - mean) <= 1e-12 * sd and abs(exact_sd - sd) <= 1e-12 * sd


@pytest.mark.parametrize("shape, Pe", [((0.8, 0.2, 0.8), 100.0), ((0.8, 0.2, 0.8), 1e3), ((1.5, 0.0, 1.0), 100.0)])
def test_kernel_position_error_is_in_standard_deviations_and_bounds_the_error(shape, Pe):
    # At tau mu_1 = 1e-5 the kernel's positions were 7e-4 to 1e-3 sd off (against a converged
    # 48-function series) while it reported its CDF error, 1e-5, as theirs. Its CDF error is now
    # 50 tau mu_1 (measured up to 35) and the positions' that over density x sd. For positions
    # the series is tried first, and here it settles, far better than the kernel.
    Q3 = np.array([0.05, 0.5, 0.95])
    lay = layer(shape)
    tau = tau_at(lay, 1e-5)
    reference = dist.concentration(layer(shape, sizes=(48, 56), check=False), Pe, tau, tol=1e-12, method="modal")
    assert reference.error < 1e-9
    sd = math.sqrt(reference.variance)
    kernel = dist.concentration(lay, Pe, tau, method="shear-kernel", at=Q3)
    assert np.max(np.abs(kernel.quantile(Q3) - reference.quantile(Q3))) / sd <= kernel.quantile_error
    chosen = dist.concentration(lay, Pe, tau, at=Q3)
    assert chosen.method == "modal" and chosen.quantile_error < kernel.quantile_error
    assert np.max(np.abs(chosen.quantile(Q3) - reference.quantile(Q3))) / sd <= chosen.quantile_error
    assert dist.concentration(lay, Pe, tau).method == "shear-kernel"  # the whole curve: still the kernel


def test_mixed_positions_compare_the_bases_by_their_moments(monkeypatch):
    # tau mu_1 >= 40: no eigendecompositions of the check basis (the mending check is not run); the
    # estimate still sees the bases' difference where there is one (alpha = 0.5 at a point).
    def refuse(*args, **kwargs):
        raise AssertionError("the mending check ran")

    monkeypatch.setattr(dist, "_checked_positions", refuse)
    lay = layer((0.5, 0.0, 1.0), 0.5)
    found = dist.concentration(lay, 100.0, tau_at(lay, 40.0), at=[0.05, 0.5, 0.95])
    assert 1e-9 < found.quantile_error < 1e-6
    with pytest.raises(AssertionError, match="mending"):
        dist.concentration(lay, 100.0, tau_at(lay, 10.0), at=[0.05, 0.5, 0.95])


def test_threads_arriving_together_share_one_pool(monkeypatch):
    # batch computes chunks on several threads; two that asked for the pool at once each made
    # one (the other left with idle threads). A slow constructor widens that window: without the
    # lock, 8 threads made up to 8 pools here.
    import concurrent.futures
    import threading
    import time

    made, real = [], concurrent.futures.ThreadPoolExecutor

    def slow(*args, **kwargs):
        time.sleep(0.05)
        made.append(real(*args, **kwargs))
        return made[-1]

    monkeypatch.setattr(dist, "_POOL", {})
    monkeypatch.setattr(concurrent.futures, "ThreadPoolExecutor", slow)
    start, got = threading.Barrier(8), []

    def ask():
        start.wait()
        got.append(dist._pool())

    threads = [threading.Thread(target=ask) for _ in range(8)]
    for thread in threads:
        thread.start()
    for thread in threads:
        thread.join()
    for pool in made:
        pool.shutdown()
    assert len(made) == 1 and all(pool is made[0] for pool in got)


def test_one_blas_thread_restores_the_count_when_threads_overlap():
    """OpenBLAS's thread count belongs to the process: batch threads entering and leaving the
    one-thread section in any overlap must leave it as it was (it stuck at 1 before)."""
    import threading

    from granudisp.physics import distribution

    control = distribution._openblas_threads()
    if control is None:
        pytest.skip("no OpenBLAS thread control in this numpy")
    get, put = control
    before = get()
    put(2)
    try:
        entered = threading.Barrier(4)
        seen = []

        def work(delay):
            with distribution._one_blas_thread():
                entered.wait()
                seen.append(get())
                threading.Event().wait(delay)

        threads = [threading.Thread(target=work, args=(0.01 * k,)) for k in range(4)]
        for t in threads:
            t.start()
        for t in threads:
            t.join()
        assert seen == [1, 1, 1, 1] and get() == 2
    finally:
        put(before)


# ------------------------------------------------------- the positions' matrix exponential
def _table_model():
    s = np.linspace(0.0, 1.0, 21)
    w = 1.0 / 1.5 - (2.5 / 1.5) * s**1.5
    Dt = 0.2 + 0.8 * s
    return dist.table_layer(s, w, Dt[:-1], Dt[1:], check=False)


EXPM_CASES = [((1.5, 0.0, 1.0), None, 1.0, 100.0), ((1.5, 0.0, 1.0), 1.0, 0.3, 1e4),
              ((0.8, 0.2, 0.8), 1.0, 1e-5, 1e4), ((2.5, 0.0, 1.0), None, 10.0, 100.0),
              ((1.0, 1.0, 0.0), 1.0, 1e-3, 100.0), ("table", None, 0.16, 6e3), ("floor", 0.5, 3.0, 300.0),
              # squarings varying over the wavenumbers: 0..13, and 18..28 (stiff and not in one call)
              ((1.5, 0.0, 1.0), None, 1e-5, 100.0), ((0.5, 0.0, 1.0), None, 1e-5, 100.0)]


def _modes_at(lay, Pe, k, tau):
    """The coefficients from the modes (the curve's way), decayed as _Transform._decay does."""
    lam, amp = dist._modal_terms(lay.model, Pe, k, tau)
    rate = np.minimum(lam.real, 700.0 / tau)
    return np.sum(amp * np.exp(np.clip(-rate * tau, -700.0, 0.0) - 1j * tau * lam.imag), axis=1)


@pytest.mark.parametrize("shape, release, tau_mu, Pe", EXPM_CASES)
def test_the_matrix_exponential_gives_the_modal_coefficients_at_one_time(shape, release, tau_mu, Pe):
    # The positions mode takes cbar_hat(k, tau) = e0^T exp(-tau A(k)) g by scaling and squaring
    # (_fixed_time_terms); the curve and the residence time by the eigendecomposition
    # (_modal_terms), on the same matrices. Their rounding is of the same size: the slowest modes
    # carry about 2^s eps after s = log2(||tau A|| / 5.37) squarings (4e-12 .. 2.3e-10 for
    # s = 14..20; measured against 40-digit mpmath.expm, both methods 1e-13 .. 8e-11 on such
    # scenes, and 1.2e-10 apart at s = 20), so each wavenumber's two agree to 4 * 2^s eps; past
    # EXPM_MOST_SQUARINGS it takes the modes (rounding only: 1e-13). 301 wavenumbers: stacks of
    # unequal sizes and scalings, on both threads.
    if shape == "table":
        lay = _table_model()
    elif shape == "floor":
        lay = dist.floor_layer(2.0, 0.05, release_s=release, check=False)
    else:
        lay = layer(shape, release, check=False)
    tau = tau_at(lay, tau_mu)
    a, b = dist._window(lay, Pe, tau)
    k = 2.0 * np.pi * np.arange(301) / (b - a)
    fixed = dist._fixed_time_terms(lay.model, Pe, k, tau)
    modal = _modes_at(lay, Pe, k, tau)
    A, _ = dist._reduced_matrices(lay.model, Pe, k, tau)
    norms = np.max(np.sum(np.abs(tau * A), axis=-2), axis=-1)
    squarings = np.ceil(np.log2(np.maximum(norms, dist.PADE13_THETA) / dist.PADE13_THETA))
    within = np.where(squarings > dist.EXPM_MOST_SQUARINGS, 1e-13, 4.0 * 2.0**squarings * np.finfo(float).eps)
    assert np.all(np.abs(fixed - modal) < within)
    assert abs(fixed[0] - 1.0) < within[0]  # the mass (k = 0)
    assert np.abs(fixed[-1]) < 1e-3  # the series has decayed over the range: its tail is covered too


def test_the_matrix_exponential_matches_a_high_precision_reference():
    # Independent of the eigendecomposition: 30-digit mpmath.expm of the same (slaved) matrices,
    # a Bagnold surface release at Pe = 1e4 before mixing (||tau A|| ~ 1e5: 15 squarings), at a
    # low, a middle and a high wavenumber. Tolerance 1e-11: the squarings' 2^15 eps = 4e-12
    # (measured 1e-12, 4e-13, 5e-17).
    mpmath = pytest.importorskip("mpmath")
    lay = layer((1.5, 0.0, 1.0), 1.0, check=False)
    Pe, tau = 1e4, tau_at(lay, 0.3)
    a, b = dist._window(lay, Pe, tau)
    k = 2.0 * np.pi * np.array([1.0, 16.0, 64.0]) / (b - a)
    A, g = dist._reduced_matrices(lay.model, Pe, k, tau)
    fixed = dist._fixed_time_terms(lay.model, Pe, k, tau)
    with mpmath.workdps(30):
        for i in range(k.size):
            E = mpmath.expm(mpmath.matrix((-tau * A[i]).tolist()))
            reference = complex(mpmath.fsum(E[0, m] * mpmath.mpc(g[i, m]) for m in range(g.shape[1])))
            assert abs(fixed[i] - reference) < 1e-11


@pytest.mark.parametrize("tau_mu", [0.03, 1e-5])
def test_the_matrix_exponential_of_a_wavenumber_does_not_depend_on_threads_or_stacks(monkeypatch, tau_mu):
    # Each matrix is scaled by its own norm, so its coefficient is the same bits whichever stack
    # and thread it is computed in (the same digits in batch and estimate). At tau mu_1 = 1e-5
    # the squarings vary from 0 to 13 over the wavenumbers.
    lay = layer((1.5, 0.0, 1.0), 1.0 if tau_mu > 1e-3 else None, check=False)
    Pe, tau = 100.0, tau_at(lay, tau_mu)
    a, b = dist._window(lay, Pe, tau)
    k = 2.0 * np.pi * np.arange(97) / (b - a)
    both = dist._fixed_time_terms(lay.model, Pe, k, tau)
    monkeypatch.setattr(dist, "THREADS", 1)
    one = dist._fixed_time_terms(lay.model, Pe, k, tau)
    monkeypatch.setattr(dist, "EXPM_ELEMENTS", 1 << 10)
    small = dist._fixed_time_terms(lay.model, Pe, k, tau)
    monkeypatch.setattr(dist, "EXPM_ELEMENTS", 1)
    alone = dist._fixed_time_terms(lay.model, Pe, k, tau)
    assert np.array_equal(both, one) and np.array_equal(both, small) and np.array_equal(both, alone)


def test_the_positions_take_the_matrix_exponential_and_the_curve_the_modes(monkeypatch):
    lay = layer((1.5, 0.0, 1.0), 1.0)
    calls = []
    real = dist._fixed_time_terms
    monkeypatch.setattr(dist, "_fixed_time_terms", lambda *args: calls.append(args[0]) or real(*args))
    tau = tau_at(lay, 1.0)
    dist.concentration(lay, 100.0, tau, at=(0.05, 0.5, 0.95))
    assert any(model is lay.model for model in calls) and any(model is lay.check for model in calls)
    calls.clear()
    dist.concentration(lay, 100.0, tau)
    assert calls == []
    transform = dist._transform_at(lay.model, 100.0, 3.0, tau)
    transform.extend(8)
    with pytest.raises(ValueError):
        transform.at(2.0 * tau, 8)


def test_the_matrix_exponential_refuses_a_non_finite_matrix():
    lay = layer((1.5, 0.0, 1.0), check=False)
    with pytest.raises(np.linalg.LinAlgError), np.errstate(invalid="ignore"):  # 0 * inf: the pipeline's errstate
        dist._fixed_time_terms(lay.model, math.inf, np.array([0.0, 1.0]), 1.0)


@pytest.mark.parametrize("shape, tau_mu", [((0.5, 0.0, 1.0), 0.03), ((0.25, 0.0, 1.0), 1.0)])
def test_matrices_too_stiff_for_squaring_take_their_modes(shape, tau_mu):
    # Savage–Dai alpha <= 1/2 (D unbounded at the surface) gives ||tau A|| up to 1e22: 26 and
    # 38..43 squarings, whose 2^s eps rounding is 1e-8 .. 2e-3 (at 62 it overflowed, found by the
    # whole-range fuzz). Past EXPM_MOST_SQUARINGS the coefficients are the modal ones (the same
    # formula: rounding only), finite, and without a numpy warning (errors here).
    lay = layer(shape, check=False)
    Pe, tau = 100.0, tau_at(lay, tau_mu)
    a, b = dist._window(lay, Pe, tau)
    k = 2.0 * np.pi * np.arange(129) / (b - a)
    A, _ = dist._reduced_matrices(lay.model, Pe, k, tau)
    assert np.min(np.max(np.sum(np.abs(tau * A), axis=-2), axis=-1)) > dist.PADE13_THETA * 2.0**dist.EXPM_MOST_SQUARINGS
    fixed = dist._fixed_time_terms(lay.model, Pe, k, tau)
    lam, amp = dist._modal_terms(lay.model, Pe, k, tau)
    modal = np.sum(amp * np.exp(np.clip(-tau * lam.real, -700.0, 0.0) - 1j * tau * lam.imag), axis=1)
    assert np.all(np.isfinite(fixed)) and np.max(np.abs(fixed - modal)) < 1e-13


# ---------------------------------------------- an early release at one height: the local mesh
@pytest.mark.parametrize("shape, release, tau_mu", [((1.5, 0.0, 1.0), 1.0, 1e-5), ((1.5, 0.0, 1.0), 1.0, 1e-3),
                                                    ((2.5, 0.0, 1.0), 0.6, 1e-5), ((1.0, 1.0, 0.0), 1.0, 1e-3),
                                                    ((2.0, 0.0, 1.0), 0.3, 1e-5), ((1.5, 0.0, 1.0), 0.6, 1e-3),
                                                    ((2.0, 0.0, 1.0), 0.8, 1e-5), ((1.0, 1.0, 0.0), 0.3, 1e-4),
                                                    ((2.5, 0.0, 1.0), 0.05, 1e-5)])
def test_an_early_release_at_one_height_has_the_same_moments_on_the_local_mesh(shape, release, tau_mu):
    # Before the tracer can have diffused half way to the surface or to the bed (LOCAL_REACH), the
    # graded basis takes a mesh with 4 elements graded towards the surface instead of 20, and 2
    # towards the bed instead of 4 (_local_point_layer): 3-45 % fewer modes. Its exact Aris moments
    # agree with the full mesh's to 1e-12, or to the full mesh's own difference from its check
    # basis where that is larger (measured 2.5e-14 at worst, and 3.1e-12 in the third moment of
    # alpha = 2.5 released at s0 = 0.05, where the check basis differs by 1.2e-11); with one element
    # from the surface to s0/2 instead, the mean was 6.8e-9 off (Bagnold, the bed), with one from
    # (1 + s0)/2 to the bed 1.1e-10 (Bagnold, s0 = 0.6, tau mu_1 = 1e-3).
    graded = layer(shape, release).graded()
    tau = np.array([tau_at(graded, tau_mu)])
    local = graded.local(float(tau[0]))
    assert local is not None and local.model.rates.size < graded.model.rates.size
    M1, var, third = (m[0] for m in graded.model.central_moments(tau, 100.0))
    M1_l, var_l, third_l = (m[0] for m in local.model.central_moments(tau, 100.0))
    M1_c, var_c, third_c = (m[0] for m in graded.check.central_moments(tau, 100.0))
    sd = math.sqrt(var)
    assert abs(M1_l - M1) / sd <= max(1e-12, abs(M1_c - M1) / sd)
    assert abs(var_l / var - 1.0) <= max(1e-12, abs(var_c / var - 1.0))
    assert abs(third_l - third) / sd**3 <= max(1e-12, abs(third_c - third) / sd**3)


def test_the_local_mesh_coarsens_each_side_the_tracer_cannot_reach():
    # Bagnold (D/D0 = s^(1/2) <= 1) released at s0 = 0.6: the bed is 0.2 away at half way, the
    # surface 0.3. While LOCAL_REACH tau < 0.04 both sides are coarse; up to 0.09 the surface side
    # only; beyond, neither (the full mesh). Released near the surface (s0 = 0.05), the bed side alone.
    graded = layer((1.5, 0.0, 1.0), 0.6).graded()
    both, surface = (graded.local(reach / dist.LOCAL_REACH) for reach in (0.03, 0.06))
    assert both.model.rates.size < surface.model.rates.size < graded.model.rates.size
    assert graded.local(0.1 / dist.LOCAL_REACH) is None
    near_top = layer((1.5, 0.0, 1.0), 0.05).graded()
    bed_only = near_top.local(0.1 / dist.LOCAL_REACH)
    assert bed_only is not None and bed_only.model.rates.size < near_top.model.rates.size


@pytest.mark.parametrize("shape, tau_mu, Pe", [((1.5, 0.0, 1.0), 1e-5, 100.0), ((1.0, 1.0, 0.0), 1e-3, 1e4)])
def test_an_early_release_at_the_bed_has_the_same_positions_on_the_local_mesh(monkeypatch, shape, tau_mu, Pe):
    # The positions the pipeline asks for (through the smooth basis to the graded one, there on the
    # local mesh) against those on the full graded mesh (LOCAL_REACH = inf): within 1e-8 sd
    # (measured at most 3e-9 sd over 70 scenes: 4 shapes, the bed, s0 = 0.6 and 0.8, tau mu_1 = 1e-5 ..
    # 1e-3, Pe = 1e2 and 1e4; mostly 1e-11), for up to 27 times less CPU time (bench_distribution
    # section 10).
    jacobi = layer(shape, 1.0)
    graded = jacobi.graded()
    tau = tau_at(graded, tau_mu)
    sizes, real = [], dist._modal
    monkeypatch.setattr(dist, "_modal", lambda lay, *args, **kw: sizes.append(lay.model.rates.size) or real(lay, *args, **kw))
    on_local = dist.concentration(jacobi, Pe, tau, at=(0.05, 0.5, 0.95))
    assert sizes[-1] == graded.local(tau).model.rates.size < graded.model.rates.size
    sizes.clear()
    monkeypatch.setattr(dist, "LOCAL_REACH", math.inf)
    full = dist.concentration(jacobi, Pe, tau, at=(0.05, 0.5, 0.95))
    assert sizes[-1] == graded.model.rates.size
    sd = math.sqrt(full.variance)
    assert np.max(np.abs(on_local.quantile([0.05, 0.5, 0.95]) - full.quantile([0.05, 0.5, 0.95]))) / sd < 1e-8
    assert on_local.quantile_error < 1e-5


def test_the_local_mesh_is_not_taken_where_d_diverges_at_the_surface_or_the_tracer_can_reach_half_depth():
    singular = layer((0.8, 0.2, 0.8), 1.0)  # D = 0.2 + 0.8 s^-0.2 diverges at the surface: the full mesh
    assert singular.local is not None and singular.local(tau_at(singular, 1e-5)) is None
    graded = layer((1.5, 0.0, 1.0), 1.0).graded()
    # Savage–Dai D/D0 = s^(1/2): at most 1 below s0/2 = 1/2, so the reach ends at tau = 0.25/LOCAL_REACH
    edge = 0.25 / dist.LOCAL_REACH
    assert graded.local(0.99 * edge) is not None and graded.local(1.01 * edge) is None
    assert layer((1.5, 0.0, 1.0), 0.0).graded().local(1e-9) is None  # a surface release: no room
    # alpha < 1 with constant D: the shear diverges at the surface, and the coarse surface moved
    # the third moment by 9e-6 (tau mu_1 = 1e-3, Pe = 1e4; the check basis 9e-8)
    convex = layer((0.8, 1.0, 0.0), 1.0).graded()
    assert convex.local is not None and convex.local(tau_at(convex, 1e-5)) is None


# ------------------------------------------- a point release where D diverges at the surface
SINGULAR_SHAPES = [(0.1, 0.0, 1.0), (0.25, 0.0, 1.0), (0.5, 0.0, 1.0), (0.9, 0.0, 1.0), (0.5, 0.5, 0.5)]


@pytest.mark.parametrize("shape", SINGULAR_SHAPES)
@pytest.mark.parametrize("release", [0.0, 0.6, 1.0])
def test_a_point_release_where_d_diverges_has_the_variance_of_the_graded_mesh(shape, release):
    # D/D0 = c + b s^(alpha - 1) with alpha < 1 is not square-integrable for alpha <= 1/2; the
    # Jacobi basis projected the point release through int D phi_k, which grows with k: its
    # variance was off by 1e-2 (alpha = 0.9, bed) to 1e19 (alpha = 0.1, surface), or negative
    # (the positions then raised). The flux-form basis agrees with the moments' graded mesh (an
    # independent discretisation: finite elements solved by Laplace inversion, no eigenbasis) to
    # 1e-5 at worst over this grid (measured 9.4e-6, alpha = 0.1 at the surface, tau mu_1 = 1e-3,
    # Pe = 1e5), and the check basis's difference follows its error (measured within a factor
    # of 11, or below 1e-8).
    from granudisp.physics import moments

    lay = layer(shape, release)
    worst = 0.0
    for tau_mu in (1e-3, 1e-2, 0.1, 1.0, 10.0):
        tau = np.array([tau_at(lay, tau_mu)])
        for Pe in (10.0, 1e3, 1e5):
            reference = moments.power_runout_moments(*shape, release, tau, Pe)
            variance = lay.model.variance(tau, Pe)[0]
            error = abs(variance / reference.variance[0] - 1.0)
            stated = abs(variance / lay.check.variance(tau, Pe)[0] - 1.0)
            # (sigma_error is relative in sigma: the variance's is twice it)
            assert error <= 12.0 * stated + 1e-8 + 6.0 * reference.sigma_error[0], (tau_mu, Pe)
            worst = max(worst, error)
    assert worst < 1e-5


@pytest.mark.parametrize("release", [0.0, 0.6, 1.0])
def test_positions_of_a_point_release_where_d_diverges(release):
    # Savage–Dai alpha = 1/4: the positions raised (an empty slaved basis from a window of width
    # 0, the variance having come out negative) at tau mu_1 = 0.03..1. Now finite, stated to
    # better than 1e-3 sd, and the series' own variance (closed-form integrals of the Fourier
    # series, not the basis's moments) is the graded mesh's to 1e-5 (measured <= 2e-7 here).
    from granudisp.physics import moments

    shape = (0.25, 0.0, 1.0)
    lay = layer(shape, release)
    for tau_mu in (0.03, 0.3, 3.0):
        tau = tau_at(lay, tau_mu)
        for Pe in (10.0, 1e3):
            found = dist.concentration(lay, Pe, tau, at=(0.05, 0.5, 0.95))
            x05, x50, x95 = found.quantile((0.05, 0.5, 0.95))
            reference = moments.power_runout_moments(*shape, release, np.array([tau]), Pe)
            assert x05 < x50 < x95 and found.quantile_error < 1e-3, (tau_mu, Pe)
            assert abs(found.variance / reference.variance[0] - 1.0) < 1e-5, (tau_mu, Pe)
            assert abs(found.mean - reference.mean[0]) < 1e-5 * math.sqrt(reference.variance[0])


@pytest.mark.parametrize("alpha, phi", [(0.25, 1.0), (0.25, 3.0), (0.5, 2.0), (0.9, 1.5)])
def test_the_flux_form_basis_integrates_the_singular_d_exactly(alpha, phi):
    # int_0^1 max(s^(alpha-1), phi) ds = s*^alpha/alpha + phi (1 - s*), s* = phi^(1/(alpha-1)) (1
    # where phi <= 1): the depth mean Dm[0, 0] of the floored basis. Gauss–Legendre on the first
    # element missed the s^(alpha-1) singularity by 1.5e-4 (alpha = 1/4); Gauss–Jacobi there
    # gives it to rounding.
    from granudisp.physics.moments import floor_moment_model

    s_star = min(1.0, phi ** (1.0 / (alpha - 1.0)))
    exact = s_star**alpha / alpha + phi * (1.0 - s_star)
    model = floor_moment_model(alpha, phi, None, 8)
    assert abs(model.Dm[0, 0] / exact - 1.0) < 1e-13


def test_a_basis_variance_that_is_not_positive_gives_the_flow_bounds_and_a_clear_refusal(monkeypatch):
    # S2 and m1^2 cancelling (a point release earlier than the basis resolves) once gave a
    # window of width 0, a period of 0 and a division by zero; now the window is the flow bounds
    # and the positions say why they cannot be given.
    from granudisp.physics.moments import MomentModel

    lay = layer((1.5, 0.0, 1.0), 0.5)
    Pe, tau = 1e3, tau_at(lay, 0.01)
    monkeypatch.setattr(MomentModel, "parts", lambda self, t: (np.zeros(np.size(t)), np.zeros(np.size(t)),
                                                               -np.ones(np.size(t))))
    assert dist._window(lay, Pe, tau) == dist.flow_bounds(lay, Pe, tau)
    lo, hi = dist._lab_windows(lay, Pe, np.array([tau]))
    assert (lo[0] - Pe * tau, hi[0] - Pe * tau) == pytest.approx(dist.flow_bounds(lay, Pe, tau), rel=1e-12)
    with pytest.raises(ValueError, match="does not resolve the release"):
        dist.concentration(lay, Pe, tau, at=(0.05, 0.5, 0.95))


def test_the_pipeline_gives_the_runout_positions_of_a_bed_release_with_savage_dai_alpha_one_quarter():
    # Before: "the distribution at the runout could not be computed (zero-size array to reduction
    # operation maximum which has no identity)" and empty x_p05..x_p95 (the Jacobi basis's
    # variance was negative). The positions straddle the moments' mean, the spread between the
    # 5 and 95 % positions is that of the moments' sigma (3.29 sd for a Gaussian; this skewed
    # patch, skewness 1.5: 3.06), and the residence-time curve is there.
    from granudisp import estimate, scenario_from_dict

    scene = scenario_from_dict({
        "name": "convex chute, bed release", "kind": "chute", "material": {"d": "1 mm", "chi": 0.04},
        "flow": {"h": "1 cm", "mean_speed": "0.1 m/s", "length": "20 cm", "release": "bed",
                 "profile": {"shape": "power", "alpha": 0.25}},
        "diffusivity": {"model": "savage-dai"}})
    result = estimate(scene)
    assert not any("could not be computed" in w for w in result.warnings)
    assert result.x_p05 < result.x_mean < result.x_p95 and result.x_p50 < result.x_mean  # skewed downstream
    assert 2.5 < (result.x_p95 - result.x_p05) / result.sigma_moments < 3.3
    assert result.distribution_error < 1e-3
    assert result.rtd_p05 < result.rtd_p50 < result.rtd_p95


@pytest.mark.parametrize("shape, release, tau_mu", [((0.25, 0.0, 1.0), 0.0, 0.3), ((0.25, 0.0, 1.0), 1.0, 0.3),
                                                     ((0.5, 0.0, 1.0), 0.6, 0.1)])
def test_a_point_release_where_d_diverges_matches_particle_tracking(shape, release, tau_mu):
    # The flux-form basis's curve against tracked tracers (exact squared-Bessel depth steps),
    # as the two-humps test: 40 bins, P(any |z| > 4.5) ~ 3e-4 under the null. Measured max |z|
    # 2.0, 2.6 and 3.7 (the Jacobi basis: nan, or a ValueError); the surface release's particles
    # were all nan before (D infinite at the first step's start, see particles.track).
    Pe, n = 100.0, 40960
    lay = layer(shape, release)
    tau = tau_at(lay, tau_mu)
    D = dist.concentration(lay, Pe, tau)
    X, _ = particles.track(particles.TracerModel.power_family(*shape), Pe, n, [tau], tau / 400.0, seed=7,
                           release_s=release)
    edges = np.linspace(D.quantile(0.001)[0], D.quantile(0.999)[0], 41)
    counts = np.histogram(X[:, 0], edges)[0]
    p = np.diff(D.cdf_at(edges))
    z = (counts - n * p) / np.sqrt(n * p * (1.0 - p))
    assert np.all(np.isfinite(X)) and np.max(np.abs(z)) < 4.5



@pytest.mark.parametrize("release", [np.nextafter(0.25, 1.0), np.nextafter(0.25, 0.0), 0.25 + 1e-13,
                                     0.5 + 2.2e-16, 1.0 - 0.075 / 0.1])
def test_a_release_a_rounding_away_from_an_element_edge(release):
    # The review's find: h = 10 cm, z0 = 7.5 cm gives s0 = 0.25 + 1 ulp, beside the surface
    # grading's 1/4; the release grading then left an element 1e-17 wide, the variance was off by
    # 0.5 .. 1.8 with the check basis agreeing (the same mesh), and the moments' graded mesh had
    # the same flaw (2 % at tau mu_1 = 0.01, stated 4e-9). Edges a rounding apart now merge
    # (mixing.merged_edges): both agree with the exact height's to 1e-6 (measured 1e-8 .. 1e-11
    # against each other).
    from granudisp.physics import mixing, moments, resolvent

    edges = dist.singular_point_edges(float(release))
    assert np.min(np.diff(edges) / edges[1:]) > mixing.EDGE_MERGE
    mesh = resolvent.graded_edges(lambda s: np.power(np.maximum(s, 1e-300), -0.75), float(release))
    assert np.min(np.diff(mesh) / mesh[1:]) > mixing.EDGE_MERGE
    shape, exact = (0.25, 0.0, 1.0), round(float(release), 6)
    lay, near = layer(shape, float(release)), layer(shape, exact)
    for tau_mu in (0.01, 0.1, 1.0):
        tau = np.array([tau_at(lay, tau_mu)])
        for Pe in (10.0, 1e3):
            reference = moments.power_runout_moments(*shape, exact, tau, Pe).variance[0]
            assert abs(moments.power_runout_moments(*shape, float(release), tau, Pe).variance[0] / reference - 1) < 1e-6
            assert abs(lay.model.variance(tau, Pe)[0] / near.model.variance(tau, Pe)[0] - 1.0) < 1e-6
            assert abs(lay.model.variance(tau, Pe)[0] / reference - 1.0) < 1e-5


def test_a_converged_position_is_not_sent_back_to_bisect(monkeypatch):
    """Distribution.quantile: at the root x is the bracket's end and x - step rounds onto it,
    so the Newton step is not strictly inside the bracket. The old rule then bisected from the
    bracket's middle, 20-30 more evaluations of the series to the same position (measured on
    this scene: 24 and 32 where 4-6 settle it). Each call must stay within 8 evaluations, and
    land on the root: F(X_q) = q to 1e-12 (the series' rounding is ~1e-16 per term)."""
    Q = np.array([0.05, 0.5, 0.95])
    lay = dist.power_family_layer(1.5, 0.0, 1.0, release_s=1.0)
    evaluations = []
    original = dist.Distribution.quantile

    def counting(self, q):
        cdf = self._cdf
        count = [0]

        def counted(*args, **kwargs):
            count[0] += 1
            return cdf(*args, **kwargs)

        object.__setattr__(self, "_cdf", counted)
        try:
            return original(self, q)
        finally:
            object.__setattr__(self, "_cdf", cdf)
            evaluations.append(count[0])

    monkeypatch.setattr(dist.Distribution, "quantile", counting)
    D = dist.concentration(lay, 100.0, 1.0 / lay.mu1, at=Q)
    assert len(evaluations) >= 3 and max(evaluations) <= 8, evaluations
    assert np.max(np.abs(D.cdf_at(D.quantile(Q)) - Q)) < 1e-12


@pytest.mark.parametrize("shape, tau_mu", [((0.5, 0.0, 1.0), 1e-4), ((0.5, 0.0, 1.0), 1e-3), ((0.3, 0.0, 1.0), 1e-3)])
def test_kernel_stays_bounded_where_D_diverges_at_the_surface(shape, tau_mu):
    """Savage–Dai alpha < 1: D and dv/dz diverge at the surface, and the kernel's Gaussians
    there had the local Dt(s) of a depth its tracers leave at once: a variance 140 to 3e9 times
    the exact one at these scenes (Pe = 1e4), mass past the flow's reach. With the depths a tracer
    samples (_excursion) its variance is within 0.89 .. 1.25 of the exact one over tau mu_1 = 1e-5
    .. 1e-3, Pe = 1e2 .. 1e4, alpha = 0.3 and 0.5 (the kernel misses the wall reflection and the
    tau^3 term): 0.75 .. 1.35 allows for that."""
    lay = layer(shape, check=False)
    Pe = 1e4
    tau = tau_at(lay, tau_mu)
    K = dist.concentration(lay, Pe, tau, method="shear-kernel")
    exact = float(lay.model.variance(np.array([tau]), Pe)[0])
    assert 0.75 < K.variance / exact < 1.35
    # the mass the flow cannot carry (past the surface speed by more than the axial tails) stays
    # within the kernel's stated CDF error
    assert 1.0 - K.cdf[-1] < K.error


def test_kernel_parts_are_the_local_expansion_in_the_interior():
    """Away from the walls the bounded widths (_excursion) are the local expansion's, ``2 Dt tau +
    (2/3) Pe^2 Dt w'^2 tau^3`` and the Ito drift, to O(delta^2) = O(tau): at tau = 1e-9 the
    relative difference is ~1e-8 (1e-6 allows for the drift's cap and the profile's curvature)."""
    profile = dist.power_family_layer(0.5, 0.2, 0.8, check=False).profile
    s, tau, Pe = np.array([0.2, 0.5, 0.8]), 1e-9, 1e6
    mean, sd = dist._kernel_parts(profile, Pe, tau, s)
    Dt, dw = profile.Dt(s), profile.dw(s)
    local_var = 2.0 * Dt * tau + (2.0 / 3.0) * Pe**2 * Dt * dw**2 * tau**3
    local_mean = Pe * (tau * profile.w(s) + 0.5 * tau**2 * profile.drift(s))
    np.testing.assert_allclose(sd**2, local_var, rtol=1e-6)
    np.testing.assert_allclose(mean, local_mean, rtol=1e-6)


def test_positions_beyond_the_grid_are_found_not_clipped_to_it():
    """The short-time kernel's Gaussians can reach past the flow bounds that make its grid (at
    Pe = 1e4, tau mu_1 = 0.01 the grid's CDF ends near 0.99 for alpha = 0.5). A position above
    the grid's last CDF value came back as the grid's end (F - q of 1e-3 .. 1e-2, unsaid); it is
    now bracketed outwards on the exact CDF: F(X_q) = q to 1e-12 at the top, and to 1e-6 relative at
    the bottom, where the grid's F is ~1e-21 and the grid's end would be twice q."""
    lay = layer((0.5, 0.0, 1.0), check=False)
    K = dist.concentration(lay, 1e4, tau_at(lay, 1e-2), method="shear-kernel")
    top = 0.5 * (K.cdf[-1] + 1.0)
    assert K.cdf[-1] < 1.0 - 1e-4  # the scene still shows it
    bottom = 0.5 * K.cdf[0]  # ~5e-22: its F must hold to relative accuracy, not to 1e-12
    assert bottom > 0.0
    q = np.array([bottom, 0.5, top])
    x = K.quantile(q)
    assert x[0] < K.X[0] and x[2] > K.X[-1]
    F = K.cdf_at(x)
    np.testing.assert_allclose(F[1:], q[1:], rtol=1e-12, atol=1e-12)
    assert abs(F[0] / q[0] - 1.0) < 1e-6  # the grid's end has F = 2 q there


def test_a_rough_point_release_takes_the_graded_basis_from_the_warning_level(monkeypatch):
    """Couette, released at the bed, tau mu_1 = 1e-5, Pe = 100: the Jacobi bases do not converge
    on the point that early (32 to 120 functions all 5e-5 .. 8.5e-5 sd off a degree-16 graded
    reference), and the 32/40 difference stated 3.0e-5 sd for an error of 8.5e-5. A rough release
    whose estimate is above the warning level now takes the graded basis: measured 1.2e-8 sd off,
    stated 1.7e-7. Asserted: the estimate bounds the error against the reference (degrees 12 and
    16 agree to 2e-9 sd here), and both are below the warning level (1e-6 sd)."""
    Q3 = np.array([0.05, 0.5, 0.95])
    lay = layer((1.0, 1.0, 0.0), release=1.0)
    Pe, tau = 100.0, tau_at(lay, 1e-5)
    assert dist._rough(lay, tau)
    found = dist.concentration(lay, Pe, tau, at=Q3)
    monkeypatch.setattr(dist, "LOCAL_REACH", math.inf)  # the reference on the full mesh
    reference = dist._singular_point_layer(1.0, 1.0, 0.0, 1.0, check=False, degrees=(16, 16))
    exact = dist.concentration(reference, Pe, tau, tol=1e-12, method="modal").quantile(Q3)
    sd = math.sqrt(float(reference.model.variance(np.array([tau]), Pe)[0]))
    actual = float(np.max(np.abs(found.quantile(Q3) - exact))) / sd
    assert actual <= found.quantile_error < dist.ROUGH_REFINE_ABOVE


def test_a_finer_basis_that_fails_still_hands_over_to_the_graded_one(monkeypatch):
    """Bagnold, released at the surface, tau mu_1 = 1e-3, Pe = 1e4: the default bases' estimate is
    780 sd, and the finer Jacobi bases cannot carry the release (their variance is not positive).
    That failure returned the coarse answer without trying the graded basis (7.2 sd off the
    degree-16 graded reference); the graded one states 2.4e-6 sd and is 2.3e-10 off. Tested with
    the rough rule off, which otherwise skips the finer step here."""
    monkeypatch.setattr(dist, "ROUGH_REFINE_ABOVE", math.inf)
    Q3 = np.array([0.05, 0.5, 0.95])
    lay = layer((1.5, 0.0, 1.0), release=0.0)
    tau = tau_at(lay, 1e-3)
    with pytest.raises(ValueError):
        dist.concentration(lay.finer(), 1e4, tau, at=Q3)
    found = dist.concentration(lay, 1e4, tau, at=Q3)
    assert found.quantile_error < dist.REFINE_ABOVE


def test_a_rough_release_keeps_the_graded_answer_where_its_estimate_is_not_smaller(monkeypatch):
    """Bagnold released at the bed, tau mu_1 = 1e-6, Pe = 1e4 (found by a second read): the coarse
    Jacobi basis states 3.6e-4 sd and is 1.9e-3 off a degree-16 graded reference; the finer one
    states 1.0e-3, 1.6e-3 off; the graded one states 8.3e-4 and is 2.5e-5 off. Judging the graded
    answer against the coarse estimate kept the coarse answer (its estimate 5 times below its
    error); on a rough release the graded answer is taken wherever its estimate is finite."""
    Q3 = np.array([0.05, 0.5, 0.95])
    lay = layer((1.5, 0.0, 1.0), release=1.0)
    Pe, tau = 1e4, tau_at(lay, 1e-6)
    found = dist.concentration(lay, Pe, tau, at=Q3)
    monkeypatch.setattr(dist, "LOCAL_REACH", math.inf)  # the reference on the full mesh
    reference = dist._singular_point_layer(1.5, 0.0, 1.0, 1.0, check=False, degrees=(16, 16))
    exact = dist.concentration(reference, Pe, tau, tol=1e-12, method="modal").quantile(Q3)
    sd = math.sqrt(float(reference.model.variance(np.array([tau]), Pe)[0]))
    assert float(np.max(np.abs(found.quantile(Q3) - exact))) / sd <= found.quantile_error


def test_the_rough_rule_refines_from_the_pipelines_warning_level():
    """ROUGH_REFINE_ABOVE is documented as the pipeline's warning level; physics cannot import
    model (a layer above it), so the two literals are tied here."""
    from granudisp import model

    assert dist.ROUGH_REFINE_ABOVE == model.DISTRIBUTION_WARN_ERROR


# ------------------------------------------------- the positions' check basis on the other core
AHEAD_SCENES = [((1.5, 0.0, 1.0), None, 0.3, 100.0), ((1.5, 0.0, 1.0), None, 1e-3, 1e4),
                ((1.0, 1.0, 0.0), 1.0, 1.0, 1e4), ((0.8, 0.2, 0.8), None, 0.03, 100.0)]


@pytest.mark.parametrize("shape, release, tau_mu, Pe", AHEAD_SCENES)
def test_the_check_basis_grown_ahead_gives_the_positions_of_the_check_grown_after(monkeypatch, shape, release,
                                                                                 tau_mu, Pe):
    # Grown on the other core in blocks of 16 while the working series grows, the check basis's
    # coefficients are the same matrices' exponentials in other stacks: the positions agree to
    # rounding (measured up to 7e-12 sd over bench_distribution's 128 scenes; the adiabatic
    # elimination is set per block by its largest wavenumber), and the mended coefficients are as
    # many (J_mass + 1): nothing beyond what the check mends is computed ahead.
    lay = layer(shape, release)
    tau = tau_at(lay, tau_mu)
    sd = float(lay.model.variance(np.array([tau]), Pe)[0]) ** 0.5
    sizes = []
    real = dist._checked_positions

    def counting(*args):
        fine = args[-1]
        sizes.append((None if fine is None else fine.values.size, args[5]))  # (computed ahead, J_mass)
        return real(*args)

    monkeypatch.setattr(dist, "_checked_positions", counting)
    ahead = dist.concentration(lay, Pe, tau, at=Q)
    monkeypatch.setattr(dist._CheckAhead, "start", classmethod(lambda cls, *args: None))
    after = dist.concentration(lay, Pe, tau, at=Q)
    assert np.max(np.abs(ahead.quantile(Q) - after.quantile(Q))) <= 1e-10 * sd
    assert ahead.quantile_error == pytest.approx(after.quantile_error, rel=1e-3, abs=1e-10)
    with_ahead = [size for size in sizes if size[0] is not None]
    assert with_ahead and all(computed <= J_mass + 1 for computed, J_mass in with_ahead)


def test_an_error_in_the_check_grown_ahead_is_raised_not_lost(monkeypatch):
    lay = layer((1.5, 0.0, 1.0))
    real = dist._fixed_time_terms

    def failing(model, *args):
        if model is lay.check and threading.current_thread() is not threading.main_thread():
            raise np.linalg.LinAlgError("the check basis failed")
        return real(model, *args)

    monkeypatch.setattr(dist, "_fixed_time_terms", failing)
    with pytest.raises(np.linalg.LinAlgError, match="the check basis failed"):
        dist._modal(lay, 100.0, tau_at(lay, 0.3), 2, dist.QUANTILE_TOL, False, np.array(Q))


@pytest.mark.parametrize("steps", [(100,), (5, 40, 100), (32, 48, 64, 96, 100), (0, 15, 16, 17, 100)])
def test_a_fixed_time_coefficient_is_the_same_bits_whichever_calls_computed_it(steps):
    # the check basis grows ahead in steps that depend on the threads' timing (_CheckAhead); its
    # coefficients must not depend on them (the adiabatic elimination is set per aligned block)
    lay = layer((1.5, 0.0, 1.0))
    Pe, tau = 1e4, tau_at(lay, 0.03)
    a, b = dist._window(lay, Pe, tau)
    whole = dist._FixedTimeTransform(lay.check, Pe, b - a, tau)
    whole.extend(100)
    stepped = dist._FixedTimeTransform(lay.check, Pe, b - a, tau, threads=1)
    for J in steps:
        stepped.extend(J)
    assert np.array_equal(whole.values, stepped.values)


def test_positions_from_several_threads_at_once_are_those_of_one_at_a_time():
    # the check tasks share the module's pool with the working series' stacks; none waits in a
    # worker, so callers on their own threads (a user's pool) neither deadlock nor mix results
    from concurrent.futures import ThreadPoolExecutor

    scenes = [(layer(shape, release), Pe, tau_mu) for shape, release, tau_mu, Pe in AHEAD_SCENES]
    alone = [dist.concentration(lay, Pe, tau_at(lay, tau_mu), at=Q).quantile(Q) for lay, Pe, tau_mu in scenes]
    with ThreadPoolExecutor(max_workers=4) as users:
        futures = [users.submit(lambda s=s: dist.concentration(s[0], s[1], tau_at(s[0], s[2]), at=Q).quantile(Q))
                   for s in scenes]
        together = [future.result(timeout=120) for future in futures]
    for one, other in zip(alone, together):
        assert np.array_equal(one, other)


def test_a_failing_working_series_stops_the_check_grown_ahead(monkeypatch):
    lay = layer((1.5, 0.0, 1.0))
    started = []
    real_init, real = dist._CheckAhead.__init__, dist._fixed_time_terms

    def recording(self, fine):
        real_init(self, fine)
        started.append(self)

    def failing(model, Pe, k, *args):
        if model is lay.model and started and started[0].target >= 64:  # at the stage of 64 terms
            raise np.linalg.LinAlgError("the working series failed")
        return real(model, Pe, k, *args)

    monkeypatch.setattr(dist._CheckAhead, "__init__", recording)
    monkeypatch.setattr(dist, "_fixed_time_terms", failing)
    with pytest.raises(np.linalg.LinAlgError, match="the working series failed"):
        dist._modal(lay, 100.0, tau_at(lay, 0.3), 2, dist.QUANTILE_TOL, False, np.array(Q))
    (ahead,) = started
    assert ahead.stopped
    ahead.task.result(timeout=60)  # it ends (at most its current block) ...
    assert ahead.fine.values.size <= ahead.target + 1  # ... having grown no further than asked


def test_the_kernel_is_not_taken_where_its_spread_is_off_the_exact_one():
    # Savage–Dai alpha = 4.05 without a floor: the spectrum has no gap, and the basis's mu_1
    # (1e-7) is a discretisation's artefact, so tau mu_1 = 1e-5 said "before mixing" where the
    # bulk had mixed; the kernel's sd came out 18 times the exact one, stated good to 5e-4 (the
    # positions 6 sd off). Its error now includes that gap, and the series is taken.
    lay = dist.power_family_layer(4.05, 0.0, 1.0)
    Pe, tau = 454.5, 44.0
    kernel = dist.concentration(lay, Pe, tau, method="shear-kernel")
    exact = float(lay.model.variance(np.array([tau]), Pe)[0])
    assert kernel.error >= abs(math.sqrt(kernel.variance / exact) - 1.0) > 1.0
    chosen = dist.concentration(lay, Pe, tau)
    # (the series is far from converged here, its sharp surface front, and says so honestly)
    assert chosen.method == "modal" and abs(chosen.variance / exact - 1.0) <= chosen.error < 0.1 < kernel.error
    positions = dist.concentration(lay, Pe, tau, at=(0.05, 0.5, 0.95))
    assert positions.method == "modal" and positions.quantile_error < 0.25
