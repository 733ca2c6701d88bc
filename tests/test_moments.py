"""Aris's moments: the exact spread of the depth-averaged concentration at any time, its long-
and short-time limits, the skewness, and how the pipeline and the scenario files use them."""

import copy
import math
from pathlib import Path

import mpmath
import numpy as np
import pytest

from granudisp import ScenarioError, estimate, load_scenario, scenario_from_dict
from granudisp import transverse
from granudisp.physics import dispersion, mixing, moments
from granudisp.physics.moments import exp_divided_difference
from granudisp.pipeline import Result, SceneColumns

SCENARIOS = Path(__file__).resolve().parents[1] / "scenarios"

SHAPES = [(0.5, 0.0, 1.0), (1.0, 0.0, 1.0), (1.5, 0.0, 1.0), (2.5, 0.0, 1.0), (1.0, 1.0, 0.0), (2.0, 1.0, 0.0),
          (1.5, 0.5, 0.5), (0.7, 0.2, 0.8)]


def model(shape, release=None, size=48):
    return transverse.power_moment_model(*shape, release, size)


def power_w_moments(alpha):
    """Variance and third moment of w = v/v_mean - 1 over a uniform depth (closed form):
    w = 1/alpha - ((1 + alpha)/alpha) Y, Y = s^alpha, E[Y^k] = 1/(k alpha + 1)."""
    b = (1 + alpha) / alpha
    EY = [1 / (k * alpha + 1) for k in range(4)]
    var_Y = EY[2] - EY[1] ** 2
    third_Y = EY[3] - 3 * EY[1] * EY[2] + 2 * EY[1] ** 3
    return b**2 * var_Y, -(b**3) * third_Y


@pytest.mark.parametrize("shape", SHAPES)
@pytest.mark.parametrize("release", [None, 0.0, 1.0, 0.37])
def test_long_times_grow_as_two_D_eff_t_with_the_engines_D_eff(shape, release):
    """sigma^2 -> 2 𝒟 t + const: the slope between 40 and 80 mixing times (transients e^-40)
    against 𝒟/D0 = mean(D/D0) + Pe^2 J from the dispersion engine (tanh-sinh quadrature, an
    independent rule), to 1e-10: the issue asks 1e-8; the slope is exact in the discrete
    spectrum up to its quadrature, which is exact to rounding for these shapes."""
    Pe = 100.0
    mean_ratio, J = dispersion.power_family_integrals(*shape)
    t_mix = 1.0 / mixing.power_family_mixing(*shape).mu
    tau = np.array([40.0, 80.0]) * t_mix
    m = model(shape, release, 56 if release is not None else 48)
    variance = m.variance(tau, Pe)
    slope = (variance[1] - variance[0]) / (2.0 * (tau[1] - tau[0]))
    assert slope == pytest.approx(float(mean_ratio + Pe**2 * J), rel=1e-10)


def test_long_times_on_the_measured_table():
    """The same on the DEM table (piecewise linear v and D), against the table quadrature."""
    scene = load_scenario(SCENARIOS / "dem_profile.toml")
    result = estimate(scene, distribution=False)  # the scales and D_eff only
    shape = transverse.table_shapes(SceneColumns.from_scenes([scene]), np.array([True]), np.array([result.D0]))[0]
    t_mix = result.t_mix * result.D0 / result.h**2
    tau = np.array([40.0, 80.0]) * t_mix
    for release in (None, 0.0, 0.6):
        m = transverse.table_moment_model(shape, release, 7)
        variance = m.variance(tau, result.Pe)
        slope = (variance[1] - variance[0]) / (2.0 * (tau[1] - tau[0]))
        assert slope * result.D0 == pytest.approx(result.D_eff, rel=1e-10)


@pytest.mark.parametrize("shape", SHAPES)
def test_short_times_pure_shear_plus_axial_diffusion(shape):
    """A uniform release: sigma^2 = 2 mean(D) t + var(v) t^2 + O(t^3) (each layer moves at its
    own speed, nothing has mixed yet). At tau = 1e-5 the t^3 term is a relative correction of
    about tau <D w'^2>/(3 var w) < 1e-3 (the bound used); var(w) in closed form."""
    Pe, tau = 100.0, 1e-5
    alpha, c, b = shape
    var_w, _ = power_w_moments(alpha)
    mean_D = c + b / alpha
    m = model(shape)
    shear = (m.variance([tau], Pe)[0] - 2 * mean_D * tau) / (Pe**2 * var_w * tau**2)
    assert shear == pytest.approx(1.0, abs=1e-3)


@pytest.mark.parametrize("shape", SHAPES)
def test_pure_diffusion_without_shear_is_exactly_two_mean_D_t(shape):
    """Pe = 0 and a uniform release: only axial diffusion, sigma^2 = 2 mean(D) t at every t (1e-13)."""
    alpha, c, b = shape
    tau = np.array([1e-6, 1e-2, 1.0, 100.0])
    np.testing.assert_allclose(model(shape).variance(tau, 0.0), 2 * (c + b / alpha) * tau, rtol=1e-13)


def test_a_point_release_starts_with_the_local_diffusivity_and_shear():
    """Released at one height s0 (Bagnold, Savage–Dai): sigma^2 = 2 D(s0) t + (2/3) v'(s0)^2 D(s0)
    t^3 + O(t^2, Pe^2 t^4) (the classical shear-flow result, Pe = 1e3, tau = 1e-3, where the
    neglected terms are ~1e-3 of the total: tolerance 1e-2); and with no shear 2 D(s0) t."""
    alpha, s0, tau, Pe = 1.5, 0.37, 1e-3, 1e3
    shape = (alpha, 0.0, 1.0)
    D = s0 ** (alpha - 1)
    dw = -(1 + alpha) * s0 ** (alpha - 1)  # dw/ds
    m = model(shape, s0, 56)
    expected = 2 * D * tau + (2 / 3) * Pe**2 * dw**2 * D * tau**3
    assert m.variance([tau], Pe)[0] == pytest.approx(expected, rel=1e-2)
    assert m.variance([tau], 0.0)[0] == pytest.approx(2 * D * tau, rel=1e-2)


@pytest.mark.parametrize("shape", SHAPES[:4] + SHAPES[6:7])
@pytest.mark.parametrize("release", [None, 0.0, 0.37])
def test_the_talbot_inversion_agrees_with_the_exact_sums(shape, release):
    """Two independent evaluations of the same discrete hierarchy: exponential divided
    differences in time, and the Laplace transform inverted on a Talbot contour. The raw
    moments agree to 1e-11 (the contour's error is ~1e-13); sigma^2 = M2 - M1^2 to 1e-11 of M2:
    just after a release at the surface the mean shift dominates and the difference cancels
    digits in either evaluation."""
    m = model(shape, release)
    tau = np.array([0.01, 0.1, 1.0, 10.0])
    Pe = 300.0
    M1, M2, _ = m.raw_moments(tau, Pe)
    m1, S2, Sd = m.parts(tau)
    np.testing.assert_allclose(M2, Pe**2 * S2 + Sd, rtol=1e-11)
    np.testing.assert_allclose(M1, Pe * m1, rtol=1e-11, atol=1e-11 * np.sqrt(M2).max())
    _, variance, _ = m.central_moments(tau, Pe)
    assert np.all(np.abs(variance - m.variance(tau, Pe)) <= 1e-11 * M2)


@pytest.mark.parametrize("alpha", [1.0, 1.5, 2.0])
def test_skewness_starts_as_the_skewness_of_the_speed_and_decays_as_one_over_root_t(alpha):
    """Uniform release: at first the patch is the distribution of speeds over the depth
    (skewness of w in closed form). At tau = 1e-4, Pe = 1e5 the corrections are the onset of
    mixing, O(tau) (measured 3e-4 to 5e-4), and axial diffusion, 2 mean(D)/(Pe^2 var(w) tau)
    ~ 5e-6: tolerance 2e-3. At long times the skewness decays like t^(-1/2): ratio 1/2 over a
    factor 4 in time, from 2000 mixing times on, within 1 % (the next term is O(t_mix/t): 1.7 %
    at 200 t_mix, measured)."""
    shape = (alpha, 0.0, 1.0)
    var_w, third_w = power_w_moments(alpha)
    m = model(shape)
    assert m.skewness([1e-4], 1e5)[0] == pytest.approx(third_w / var_w**1.5, abs=2e-3)
    t_mix = 1 / mixing.power_family_mixing(*shape).mu
    late = m.skewness(np.array([2000.0, 8000.0]) * t_mix, 1e3)
    assert late[1] / late[0] == pytest.approx(0.5, rel=1e-2)


def test_exponential_divided_differences_against_mpmath():
    """E_n for n = 1, 2, 3 with nodes far apart, close together, repeated and zero, against
    divided differences in 100-digit arithmetic (1e-13)."""
    rng = np.random.default_rng(4)
    cases = [[0, 0], [0, 5], [3, 3.0000001], [0, 0, 0], [0, 2, 2], [1, 1 + 1e-9, 50], [0, 7, 300], [0, 0, 9, 9],
             [0, 1, 2, 3], [0, 4, 4 + 1e-7, 1000], [10, 10, 10, 10]]
    cases += [list(rng.uniform(0, 30, n)) for n in (2, 3, 4) for _ in range(5)]
    for nodes in cases:
        for tau in (1e-3, 0.1, 2.0):
            got = float(exp_divided_difference(np.array(nodes, dtype=float), tau))
            assert got == pytest.approx(_mp_divided_difference(nodes, tau), rel=1e-13, abs=1e-300), (nodes, tau)


def test_the_three_node_divided_difference_is_the_general_one():
    """E_2(0, a, b) written out for the variance of a point release (every pair of modes at every
    time) against 100-digit divided differences (1e-13, as the general routine) and against the
    general routine over 140,000 random pairs from 1e-3 to 1e6 (measured 1.5e-15 relative;
    5e-15 allowed), with repeated, zero and nearly equal nodes among them."""
    from granudisp.physics.moments import exp_divided_difference_2

    for a, b in [(0, 0), (0, 5), (5, 0), (3, 3.0000001), (2, 2), (0.4, 0.9), (1e-9, 1.0), (7, 300), (1e4, 1e4 + 1)]:
        for tau in (1e-3, 0.1, 2.0):
            got = float(exp_divided_difference_2(np.array([a], float), np.array([b], float), tau)[0])
            assert got == pytest.approx(_mp_divided_difference([0, a, b], tau), rel=1e-13, abs=1e-300), (a, b, tau)
    rng = np.random.default_rng(9)
    for scale in (1e-3, 0.3, 1.0, 3.0, 30.0, 1e3, 1e6):
        a, b = rng.uniform(0.0, scale, 20000), rng.uniform(0.0, scale, 20000)
        b[:100], a[100:200], b[200:300] = a[:100], 0.0, 0.0
        a[300:400] = b[300:400] * (1.0 + 1e-9)
        for tau in (1e-6, 1.0, 7.0):
            general = exp_divided_difference(np.stack(np.broadcast_arrays(0.0, a, b), axis=-1), tau)
            written = exp_divided_difference_2(a, b, tau)
            assert np.max(np.abs(written - general) / np.maximum(np.abs(general), 1e-300)) < 5e-15, (scale, tau)


def _mp_divided_difference(nodes, tau):
    """tau^n int_simplex exp(-tau sum l_i u_i) = (-1)^n f[l_0..l_n] with f(l) = exp(-tau l)
    (Hermite–Genocchi), by divided differences in 100 digits with coincident nodes moved apart
    by 1e-25 (the confluent limit is smooth, so this changes the value by ~1e-25; third
    differences cancel 75 digits)."""
    with mpmath.workdps(100):
        pts = [mpmath.mpf(x) * (1 + mpmath.mpf(i) * mpmath.mpf("1e-25")) + mpmath.mpf(i) * mpmath.mpf("1e-25")
               for i, x in enumerate(nodes)]
        n = len(pts) - 1
        f = lambda x: mpmath.exp(-tau * x)  # noqa: E731
        table = [f(x) for x in pts]
        for level in range(1, n + 1):
            table = [(table[i + 1] - table[i]) / (pts[i + level] - pts[i]) for i in range(len(table) - 1)]
        return float((-1) ** n * table[0])


# ------------------------------------------------------------------------ pipeline
BASE = {"material": {"d": "10 cm", "chi": 0.04},
        "flow": {"h": "1 m", "mean_speed": "10 m/s", "length": "2 km", "profile": {"shape": "bagnold"}},
        "diffusivity": {"model": "savage-dai"}}


def test_the_csv_contract_gains_columns_at_the_end_and_nothing_else_changes():
    """The original columns keep their order; the finite-time columns (t_mix, sigma_moments,
    skewness) and then issue 9's distribution and residence-time columns follow, in that order."""
    original = ("scenario,kind,profile,alpha,diffusivity,method,h [m],length [m],v_mean [m/s],D0 [m^2/s],"
                "D_mean [m^2/s],Pe,enhancement,D_eff [m^2/s],t_diffusion [s],t_advection [s],time_ratio,regime,"
                "sigma_runout [m],fwhm_runout [m]").split(",")
    finite_time = ["t_mix [s]", "sigma_moments [m]", "skewness"]
    distribution = ["x_mean [m]", "x_p05 [m]", "x_p50 [m]", "x_p95 [m]", "rtd_mean [s]", "rtd_sd [s]",
                    "rtd_p05 [s]", "rtd_p50 [s]", "rtd_p95 [s]", "bodenstein"]
    assert Result.columns() == original + finite_time + distribution


def test_taylor_regime_moments_approach_taylor_and_the_chute_does_not():
    """Landslide (t_adv = 128 t_mix): sigma from the moments within 1 % of Taylor's (the offset
    B/(2 𝒟 t) is -0.4 %). Chute (t_adv = 0.16 t_mix): far below Taylor's, close to the pure
    shear estimate std(v) t_adv (within 10 %: some mixing has happened)."""
    landslide = estimate(load_scenario(SCENARIOS / "landslide.toml"))
    assert landslide.sigma_ratio == pytest.approx(1.0, abs=1e-2) and landslide.sigma_ratio < 1.0
    chute = estimate(load_scenario(SCENARIOS / "chute.toml"))
    var_w, _ = power_w_moments(1.5)
    shear_only = math.sqrt(var_w) * chute.v_mean * chute.t_advection
    assert chute.sigma_moments < 0.5 * chute.sigma_runout
    assert chute.sigma_moments == pytest.approx(shear_only, rel=0.1)
    # Uniform releases on Savage–Dai now come from the stored tables, whose stated error bound is
    # uniform_moments.TABLE_ERROR (1e-8, the accuracy issue 9 asks of the moments; measured max
    # 2.5e-10 in sigma against the direct solver, benchmarks/results/moments.md).
    from granudisp.physics.uniform_moments import TABLE_ERROR
    assert chute.moment_error <= TABLE_ERROR['savage-dai'] and landslide.moment_error <= TABLE_ERROR['savage-dai']


@pytest.mark.parametrize("release, words, sign", [("surface", "at the free surface", 1), ("bed", "at the bed", -1),
                                                   ("0.2 m", "at z₀ = 0.2 m above the bed", -1),
                                                   ("20 cm", "at z₀ = 0.2 m above the bed", -1)])
def test_a_release_at_one_height_moves_the_centre_with_its_layer(release, words, sign):
    """Released at the surface the patch runs ahead of v_mean t (the surface is fastest), at the
    bed it lags; its spread still tends to Taylor's. Units are read as for any length."""
    data = copy.deepcopy(BASE)
    data["flow"]["release"] = release
    result = estimate(scenario_from_dict(data))
    assert result.release == words
    assert np.sign(result.mean_shift_moments) == sign
    assert result.sigma_moments == pytest.approx(result.sigma_runout, rel=0.1)


@pytest.mark.parametrize("release, message", [
    ("2 m", "flow.release: z0 = 2.0 m is outside the layer"),
    ("-1 cm", "flow.release: z0 = -0.01 m is outside the layer"),
    (0.3, "flow.release: 0.3 is not a release"),
    ("top", "flow.release: cannot read 'top'"),
    ("3 kg", "flow.release: '3 kg' has dimension"),
])
def test_bad_releases_name_the_field(release, message):
    data = copy.deepcopy(BASE)
    data["flow"]["release"] = release
    with pytest.raises(ScenarioError) as error:
        scenario_from_dict(data)
    assert message in str(error.value)


def test_uniform_is_the_default_and_rows_agree_with_single_scenes():
    """No release given: uniform. Columns of several scenes with moments give exactly (to the
    last digit) what each scene gives alone."""
    scenes = []
    for i, release in enumerate(["uniform", "surface", "0.5 m", "uniform"]):
        data = copy.deepcopy(BASE)
        data["flow"]["release"] = release
        data["flow"]["length"] = f"{1 + i} km"
        scenes.append(scenario_from_dict(data))
    assert scenario_from_dict(BASE).release_z is None
    from granudisp.pipeline import run

    out = run(SceneColumns.from_scenes(scenes), moments=True)
    for i, scene in enumerate(scenes):
        single = estimate(scene)
        for name in ("t_mix", "sigma_moments", "skewness", "sigma_ratio"):
            assert out[name][i] == getattr(single, name), (i, name)
    assert np.all(np.isnan(run(SceneColumns.from_scenes(scenes))["sigma_moments"]))  # opt-in in run


# -------------------------------------------------- Savage–Dai just below alpha = 3
def _chebyshev_points_and_derivative(n):
    """Chebyshev points x_j = cos(pi j/n) and the collocation derivative matrix (Trefethen,
    Spectral Methods in MATLAB, 2000, program cheb)."""
    x = np.cos(np.pi * np.arange(n + 1) / n)
    c = np.ones(n + 1)
    c[0] = c[-1] = 2.0
    c *= (-1.0) ** np.arange(n + 1)
    X = x[:, None] - x[None, :]
    D = np.outer(c, 1.0 / c) / (X + np.eye(n + 1))
    return x, D - np.diag(D.sum(axis=1))


def _clenshaw_curtis(n):
    """Clenshaw–Curtis weights on the points cos(pi j/n) of [-1, 1] (n even)."""
    theta = np.pi * np.arange(1, n) / n
    v = np.ones(n - 1)
    for k in range(1, n // 2):
        v -= 2.0 * np.cos(2 * k * theta) / (4 * k * k - 1)
    v -= np.cos(n * theta) / (n * n - 1)
    w = np.empty(n + 1)
    w[0] = w[-1] = 1.0 / (n * n - 1)
    w[1:-1] = 2.0 * v / n
    return w


def _savage_dai_variance_by_collocation(alpha, tau, Pe, n=160, depth=40.0, points=64):
    """An independent sigma^2 for a uniform release under D = D0 s^(alpha-1): the Laplace
    transform ``2 Pe^2 <w, (z - L)^-1 w>/z^2 + 2 mean(D)/z^2`` with the resolvent solved by
    Chebyshev collocation in t = -ln s (where L = e^((3-alpha)t)(d_tt + (2-alpha) d_t), no flux
    at the bed t = 0 and at the wall t = depth), inverted on a 64-point Talbot contour. Nothing
    is shared with the package's Galerkin spectrum but the contour's published constants."""
    x, Dx = _chebyshev_points_and_derivative(n)
    t = 0.5 * depth * (1.0 - x)
    Dt = -(2.0 / depth) * Dx
    L = np.exp((3.0 - alpha) * t)[:, None] * (Dt @ Dt + (2.0 - alpha) * Dt)
    ds = _clenshaw_curtis(n) * 0.5 * depth * np.exp(-t)
    mass = ds.sum()
    w = 1.0 / alpha - (1.0 + alpha) / alpha * np.exp(-alpha * t)
    w = w - ds @ w / mass
    mean_D = ds @ np.exp(-(alpha - 1.0) * t) / mass
    theta = (np.arange(points // 2) + 0.5) * 2.0 * np.pi / points
    out = []
    for T in tau:
        scale = points / T
        cot = 1.0 / np.tan(0.6407 * theta)
        z = scale * (-0.6122 + 0.5017 * theta * cot + 0.2645j * theta)
        dz = scale * (0.5017 * cot - 0.5017 * 0.6407 * theta / np.sin(0.6407 * theta) ** 2 + 0.2645j)
        F = np.empty(z.size, dtype=complex)
        for i, zi in enumerate(z):
            A = zi * np.eye(n + 1) - L
            rhs = w.astype(complex)
            A[0], A[-1] = Dt[0], Dt[-1]  # no flux: u_t = 0 at both ends
            rhs[0] = rhs[-1] = 0.0
            u = np.linalg.solve(A, rhs)
            F[i] = (2.0 * Pe**2 * (ds @ (w * u)) / mass + 2.0 * mean_D) / zi**2
        out.append((2.0 / points) * np.sum(np.imag(np.exp(z * T) * F * dz)))
    return np.array(out)


@pytest.mark.parametrize("alpha", [2.99, 2.9999, 2.999999, 3.0])
def test_savage_dai_near_three_against_collocation_in_log_depth(alpha):
    """Just below alpha = 3 the moment models are cheap (log-depth basis) and sigma^2 of a
    uniform release meets the collocation reference to 1e-9 (the issue asks 1e-8; the two
    measured 1e-11 to 6e-11 up to tau = 10: the reference itself loses digits at larger tau,
    where the slope test below takes over). Both resolutions of the pair agree likewise."""
    coarse, fine = moments.power_moment_models(alpha, 0.0, 1.0)
    tau = np.array([0.01, 0.1, 1.0, 10.0])
    Pe = 100.0
    reference = _savage_dai_variance_by_collocation(alpha, tau, Pe)
    np.testing.assert_allclose(fine.variance(tau, Pe), reference, rtol=1e-9)
    np.testing.assert_allclose(coarse.variance(tau, Pe), reference, rtol=1e-9)


@pytest.mark.parametrize("alpha", [2.95, 2.9999, 2.999999])
def test_savage_dai_near_three_grows_as_two_D_eff_t(alpha):
    """The long-time slope against 𝒟/D0 from the dispersion engine's quadrature (an independent
    rule), to 1e-9: the log-depth cut-off at s = e^-40 changes 𝒟 by O(e^-40)."""
    Pe = 100.0
    mean_ratio, J = dispersion.power_family_integrals(alpha, 0.0, 1.0)
    tau = np.array([400.0, 800.0])  # 1/mu_1 < 4 here: 100 mixing times and more
    variance = moments.power_moment_models(alpha, 0.0, 1.0)[1].variance(tau, Pe)
    slope = (variance[1] - variance[0]) / (2.0 * (tau[1] - tau[0]))
    assert slope == pytest.approx(float(mean_ratio + Pe**2 * J), rel=1e-9)


@pytest.mark.parametrize("alpha", [2.8, 2.9])
def test_the_log_depth_and_jacobi_bases_agree_where_both_work(alpha):
    """Where the mapped Jacobi basis is still converged (size 64), the two bases give the same
    variance and third moment for a uniform release to 1e-9 (measured 1e-10) from tau = 1e-2 on
    (at 1e-3 the bed's boundary layer, sqrt(tau) thick, leaves both bases 4e-8 apart)."""
    tau = np.array([1e-2, 0.1, 10.0])
    Pe = 300.0
    log_depth = moments.power_moment_models(alpha, 0.0, 1.0)[1]
    jacobi = moments.MomentModel.from_spectrum(
        *(lambda sp: (sp, moments.speed_deviation(alpha, sp.s)))(
            mixing.power_family_spectrum(alpha, 0.0, 1.0, 64, k=mixing.moment_map_exponent(alpha, 0.0))))
    np.testing.assert_allclose(log_depth.variance(tau, Pe), jacobi.variance(tau, Pe), rtol=1e-9)
    _, _, third_a = log_depth.central_moments(tau, Pe)
    _, _, third_b = jacobi.central_moments(tau, Pe)
    np.testing.assert_allclose(third_a, third_b, rtol=1e-8)


def test_the_moment_models_stay_small_for_every_alpha_up_to_three():
    """Bounded work: no basis or quadrature grows with 1/(3 - alpha) (the mapped basis asked
    for k = 1/(3 - alpha) nodes per panel, 1e6 at alpha = 2.999999)."""
    for alpha in (0.05, 1.0, 2.99, 2.9999, 2.999999, 3.0):
        for release in (None, 0.5, 0.0):
            for m in moments.power_moment_models(alpha, 0.0, 1.0, release):
                assert m.rates.size <= 81 and np.all(np.isfinite(m.W))
    assert mixing.moment_map_exponent(2.999999, 0.0) <= mixing.MAX_MAP_EXPONENT


# ------------------------------------------ the third moment for every alpha: graded mesh
def _monomial_integral(*factors):
    """int_0^1 of a product of sums of monomials, each factor a dict {exponent: coefficient}."""
    product = {0.0: 1.0}
    for factor in factors:
        new = {}
        for e1, c1 in product.items():
            for e2, c2 in factor.items():
                new[e1 + e2] = new.get(e1 + e2, 0.0) + c1 * c2
        product = new
    return sum(c / (e + 1.0) for e, c in product.items())


def _long_time_third_moment_slopes(alpha):
    """Savage–Dai (D/D0 = s^(alpha-1)), closed form: the third central moment grows as
    ``(Pe^3 A + Pe B) tau`` with ``A = 6 <w chi^2>``, ``B = 12 <Dt chi>`` and chi the mean-free
    solution of ``-(Dt chi')' = w``: ``Dt chi' = -int_0^s w = -(s - s^(1+alpha))/alpha``, so
    ``chi = -(s^(3-alpha)/(3-alpha) - s^3/3)/alpha - mean`` (from the Laplace transform of the
    hierarchy at z -> 0: ``M3(z) = 6 Pe^3 <Rw, w Rw>/z^2 + 12 Pe <Dt, Rw>/z^2``, R the resolvent)."""
    a = alpha
    chi = {3.0 - a: -1.0 / (a * (3.0 - a)), 3.0: 1.0 / (3.0 * a)}
    mean = _monomial_integral(chi)
    chi[0.0] = -mean
    w = {0.0: 1.0 / a, a: -(1.0 + a) / a}
    return 6.0 * _monomial_integral(w, chi, chi), 12.0 * _monomial_integral({a - 1.0: 1.0}, chi)


@pytest.mark.parametrize("alpha, release", [(0.05, None), (0.05, 0.3), (0.2, 1.0), (0.5, None), (1.5, 0.3),
                                            (2.5, None), (2.95, 1.0)])
def test_the_third_moment_grows_at_the_closed_form_rate_for_every_alpha(alpha, release):
    """Between 40 and 80 mixing times (transients e^-40) the third central moment's Pe^3 and Pe
    parts grow at the closed-form rates of :func:`_long_time_third_moment_slopes`, for any release
    (the long-time cumulants forget it). Tolerance 1e-6 relative: measured 1e-9 to 3e-7, the
    slope being the difference of two Talbot inversions whose values are ~100 times larger."""
    A, B = _long_time_third_moment_slopes(alpha)
    tau = np.array([40.0, 80.0]) / mixing.power_family_mixing(alpha, 0.0, 1.0).mu
    fine = moments.power_third_moment_models(alpha, 0.0, 1.0, release)[1]
    _, _, _, A3, B3 = fine.central_parts(tau)
    assert (A3[1] - A3[0]) / (tau[1] - tau[0]) == pytest.approx(A, rel=1e-6)
    assert (B3[1] - B3[0]) / (tau[1] - tau[0]) == pytest.approx(B, rel=1e-6)


@pytest.mark.parametrize("alpha", [0.2, 0.5, 1.5])
def test_the_skewness_tends_to_the_pure_shear_value_as_the_mixed_surface_layer_thins(alpha):
    """At t << t_mix only the layer mixed by then, ``s < tau^(1/(3-alpha))`` thick (D/D0 =
    s^(alpha-1)), differs from pure shear, so the skewness tends to that of w (closed form)
    at least as fast as that thickness: the deviation falls by 100^(1/(3-alpha)) or more per
    factor 100 in tau (measured 100^0.42 at alpha = 0.2, where it is still 2e-3 at tau = 1e-8;
    Pe tau held at 1e3 so axial diffusion stays below 1e-9 of the variance)."""
    var_w, third_w = power_w_moments(alpha)
    pure = third_w / var_w**1.5
    tau = np.array([1e-4, 1e-6, 1e-8])
    r = moments.power_runout_moments(alpha, 0.0, 1.0, None, tau, 1e3 / tau)
    deviation = np.abs(r.skewness - pure)
    assert np.all(deviation[:-1] / deviation[1:] >= 100.0 ** (1.0 / (3.0 - alpha)))
    assert np.all(r.skewness_error < 1e-8)


@pytest.mark.parametrize("alpha, release", [(0.5, None), (1.5, None), (2.5, None), (2.9, None), (1.5, 0.3),
                                            (2.5, 0.3), (2.9, 0.3), (1.5, 1.0), (2.5, 1.0), (2.9, 1.0)])
def test_the_graded_mesh_meets_the_eigenbasis_where_that_converges(alpha, release):
    """For alpha >= 0.5 the eigenbasis is converged at size 64 (at 48 it is still 3e-8 off at
    alpha = 0.5, where the graded mesh's degrees 8, 10, 12, 14 agree to 3e-11); the two methods
    share nothing but the Talbot contour. Skewness to 1e-8 absolute, variance 1e-9 relative
    (measured a few 1e-10) from tau = 1e-2 t_mix on for a uniform release, from 0.3 t_mix for a
    release at a height: before that the eigenbasis misses a release at one height (at 1e-2 t_mix,
    alpha = 0.5, s0 = 0.3 its variance moves by 2 % from size 48 to 80, while the mesh's degrees
    10-14 agree to 1e-12; and at alpha = 0.5 a release at a height converges only slowly in the
    eigenbasis: 1e-5 relative in the variance between sizes 48 and 100 even at 3 t_mix)."""
    t_mix = 1.0 / mixing.power_family_mixing(alpha, 0.0, 1.0).mu
    tau = np.array([1e-2 if release is None else 0.3, 0.3, 3.0]) * t_mix
    Pe = 200.0
    eigen = moments.power_moment_model(alpha, 0.0, 1.0, release, 64)
    graded = moments.power_runout_moments(alpha, 0.0, 1.0, release, tau, Pe)
    _, variance, third = eigen.central_moments(tau, Pe)
    np.testing.assert_allclose(graded.variance, variance, rtol=1e-9)
    np.testing.assert_allclose(graded.skewness, third / variance**1.5, rtol=0, atol=1e-8)


@pytest.mark.parametrize("alpha, release", [(0.1, None), (0.2, 0.5), (0.5, None)])
def test_the_skewness_at_small_alpha_is_the_particles(alpha, release):
    """8,192 tracers (physics/particles.py) at 0.3 t_mix, Pe = 1000: sigma and skewness inside
    the particles' 95 % intervals (20 batches). Pe large so shear dominates: at Pe ~ 30 the axial
    steps sqrt(2 D dt) with D = s^(alpha-1) (infinite variance over the depth for alpha <= 1/2)
    make the sample skewness heavy-tailed and its interval uninformative. The eigenbasis gave
    1.09 here at alpha = 0.2 against 1.16 (graded mesh, and the particles)."""
    from granudisp.physics import particles

    Pe = 1000.0
    tau = 0.3 / mixing.power_family_mixing(alpha, 0.0, 1.0).mu
    model = particles.TracerModel.power_family(alpha, 0.0, 1.0)
    X, _ = particles.track(model, Pe, 8192, [tau], tau / 100, seed=7, release_s=release)
    sigma, skewness = particles.spread(X[:, 0])
    r = moments.power_runout_moments(alpha, 0.0, 1.0, release, [tau], Pe)
    assert sigma.contains(math.sqrt(r.variance[0]))
    assert skewness.contains(r.skewness[0])


@pytest.mark.parametrize("alpha", [2.95, 2.9999, 3.0])
def test_the_graded_mesh_near_alpha_three_meets_the_log_depth_basis(alpha):
    """Near alpha = 3 the graded mesh (down to s = 1e-14) and the log-depth basis (cut at
    s = e^-40) agree on variance (1e-9) and third moment (1e-8 relative; measured ~1e-10) for a
    uniform release from tau = 1e-2 on."""
    tau = np.array([1e-2, 1.0, 100.0])
    Pe = 300.0
    _, variance, third = moments.power_moment_models(alpha, 0.0, 1.0)[1].central_moments(tau, Pe)
    r = moments.power_runout_moments(alpha, 0.0, 1.0, None, tau, Pe)
    np.testing.assert_allclose(r.variance, variance, rtol=1e-9)
    np.testing.assert_allclose(r.third, third, rtol=1e-8)


# ------------------------------------------------ uniform release in batch: the tables
UNIFORM_ROWS = [(0.07, 0.0, 1.0, 3e-4, 5e5), (0.4, 0.0, 1.0, 0.02, 30.0), (1.3, 0.0, 1.0, 2.0, 1e3),
                (2.7, 0.0, 1.0, 0.5, 1e4), (2.98, 0.0, 1.0, 300.0, 1.0), (0.06, 1.0, 0.0, 1e-3, 1e6),
                (1.0, 1.0, 0.0, 0.03, 100.0), (3.9, 1.0, 0.0, 10.0, 0.1)]


def test_the_uniform_tables_meet_the_direct_solver():
    """Rows spread over both tabulated families, short to long times: sigma to 1e-8 relative and
    skewness to 1e-8 absolute against the graded-mesh solver (the issue's 1e-8; the benchmark
    finds the largest differences over 20,000 random rows, benchmarks/results/moments.md)."""
    from granudisp.physics.uniform_moments import uniform_release_moments

    alpha, c, b, tau, Pe = (np.array(v) for v in zip(*UNIFORM_ROWS))
    variance, third, _ = uniform_release_moments(alpha, c, b, tau, Pe)
    for i, row in enumerate(UNIFORM_ROWS):
        r = moments.power_runout_moments(*row[:3], None, [row[3]], row[4])
        assert math.sqrt(variance[i] / r.variance[0]) == pytest.approx(1.0, abs=1e-8), row
        assert third[i] / variance[i] ** 1.5 == pytest.approx(r.skewness[0], abs=1e-8), row


def test_the_uniform_tables_give_the_same_digits_for_one_row_and_in_batch():
    """estimate (one row) and batch (many) call the same function: the same bits."""
    from granudisp.physics.uniform_moments import uniform_release_moments

    alpha, c, b, tau, Pe = (np.array(v) for v in zip(*UNIFORM_ROWS))
    variance, third, _ = uniform_release_moments(alpha, c, b, tau, Pe)
    for i in range(len(UNIFORM_ROWS)):
        v1, t1, _ = uniform_release_moments(alpha[i:i + 1], c[i:i + 1], b[i:i + 1], tau[i:i + 1], Pe[i:i + 1])
        assert (v1[0], t1[0]) == (variance[i], third[i])
    # a sweep repeats shapes (the alpha-only parts are computed once per distinct alpha): each
    # row still gets its own bits, in any order, beside other times and Peclet numbers
    long_rows = [(0.5, 0.0, 1.0, 100.0, 50.0), (1.7, 0.0, 1.0, 80.0, 10.0), (2.0, 1.0, 0.0, 20.0, 5.0)]
    close_rows = [(1.31, 0.0, 1.0, 2.0, 1e3), (1.32, 0.0, 1.0, 2.1, 500.0), (1.33, 0.0, 1.0, 1.9, 200.0)]
    # several shapes past theta = 40, and several in one (shape piece, time piece) block
    alpha, c, b, tau, Pe = (np.array(v) for v in zip(*UNIFORM_ROWS, *long_rows, *close_rows))
    order = np.random.default_rng(2).permutation(np.tile(np.arange(alpha.size), 5))
    spread = np.linspace(0.5, 2.0, order.size)
    v_many, t_many, _ = uniform_release_moments(alpha[order], c[order], b[order], tau[order] * spread, Pe[order])
    for j, i in enumerate(order):
        v1, t1, _ = uniform_release_moments(alpha[i:i + 1], c[i:i + 1], b[i:i + 1], tau[i:i + 1] * spread[j],
                                            Pe[i:i + 1])
        assert (v1[0], t1[0]) == (v_many[j], t_many[j])
    # alpha varying continuously (no repeat among the first 64 rows: each row its own shape),
    # both families, short and long times
    rng = np.random.default_rng(4)
    n = 150
    alpha = rng.uniform(0.1, 2.9, n)
    c = (np.arange(n) % 3 == 0).astype(float)
    b = 1.0 - c
    tau, Pe = 10 ** rng.uniform(-3, 2.5, n), 10 ** rng.uniform(0, 4, n)
    v_many, t_many, _ = uniform_release_moments(alpha, c, b, tau, Pe)
    for i in range(n):
        v1, t1, _ = uniform_release_moments(alpha[i:i + 1], c[i:i + 1], b[i:i + 1], tau[i:i + 1], Pe[i:i + 1])
        assert (v1[0], t1[0]) == (v_many[i], t_many[i]), i


def test_the_scale_of_D_is_a_change_of_time_and_other_shapes_are_solved_directly():
    """D -> k D gives the unit-scale moments at (k tau, Pe/k) (exact, so to rounding); a shape
    off the two families (c, b > 0) and a row below the table's shortest time fall back to the
    direct solver and still agree with it."""
    from granudisp.physics.uniform_moments import uniform_release_moments

    v_scaled, t_scaled, _ = uniform_release_moments([1.2], [0.0], [2.5], [0.1], [40.0])
    v_unit, t_unit, _ = uniform_release_moments([1.2], [0.0], [1.0], [0.25], [16.0])
    assert v_scaled[0] == pytest.approx(v_unit[0], rel=1e-13)
    assert t_scaled[0] == pytest.approx(t_unit[0], rel=1e-13)
    v, t, error = uniform_release_moments([1.5, 1.0], [0.5, 0.0], [0.5, 1.0], [0.2, 1e-7], [100.0, 1e6])
    for i, row in enumerate([(1.5, 0.5, 0.5, 0.2, 100.0), (1.0, 0.0, 1.0, 1e-7, 1e6)]):
        r = moments.power_runout_moments(*row[:3], None, [row[3]], row[4])
        assert (v[i], t[i]) == (r.variance[0], r.third[0])
        assert error[i] == max(r.sigma_error[0], r.skewness_error[0])


def test_tabulated_moments_of_one_shape_are_those_of_mixed_shapes_to_the_last_bit():
    """A block of rows at one alpha contracts the shape once (uniform_moments.tabulated_parts'
    shortcut); the same rows in a block that also holds another alpha (the general path) must
    give the same bits, so that a sweep's numbers do not depend on what else is in its chunk."""
    from granudisp.physics import uniform_moments

    rng = np.random.default_rng(7)
    for family in ("savage-dai", "constant"):
        alpha = np.full(400, 1.5)
        tau = np.exp(rng.uniform(np.log(1e-4), np.log(1e3), alpha.size)) / uniform_moments.mixing_rate(family, 1.5)
        one = uniform_moments.tabulated_parts(family, alpha, tau)
        # every block now holds two shapes (alpha and alpha + 1e-9 at every time)
        mixed = uniform_moments.tabulated_parts(family, np.append(alpha, alpha + 1e-9), np.append(tau, tau))
        assert np.array_equal(one, mixed[:, :alpha.size])
        assert not np.array_equal(mixed[:, alpha.size:], one)  # the other alpha is other rows


def test_power_shapes_of_no_rows_ask_no_model():
    """transverse.power_shapes on an empty mask returns empty shapes, whatever the columns' one
    model is (the table model has no power-family coefficients: asked, it raises)."""
    import dataclasses

    from granudisp.model import SceneColumns
    from granudisp.scenario import load_scenario
    from granudisp.transverse import power_shapes

    scene = dataclasses.replace(load_scenario(Path(__file__).parents[1] / "scenarios" / "landslide.toml"),
                                diffusivity="table")
    columns = SceneColumns.from_scenes([scene, scene])
    alpha, c, b = power_shapes(columns, np.zeros(2, dtype=bool), np.ones(2), np.ones(2))
    assert alpha.size == c.size == b.size == 0


def _finite_volume_moments(alpha, Pe, tau, cells=20000, grading=4.0, points=48):
    """Mean offset, sd and skewness of a surface release on Savage–Dai (``D/D0 = s^(alpha-1)``,
    power-family speed), independent of the engine's bases: second-order finite volumes on a mesh
    graded as ``s = u^grading`` towards the surface (a Markov generator: no oscillation, no
    negative variance), the hierarchy solved at each point of a Talbot contour with the speed
    taken relative to the surface speed (the patch starts there, so no moment cancels)."""
    from scipy.linalg import solve_banded

    edges = np.linspace(0.0, 1.0, cells + 1) ** grading
    width = np.diff(edges)
    centres = 0.5 * (edges[1:] + edges[:-1])
    # cell means of w - w(0) = -(1 + alpha)/alpha s^alpha and of D/D0 = s^(alpha-1), exactly
    w = -np.diff(edges ** (alpha + 1.0)) / alpha / width
    D = np.diff(edges**alpha) / alpha / width
    conductance = edges[1:-1] ** (alpha - 1.0) / np.diff(centres)
    band = np.zeros((3, cells))
    band[0, 1:] = -conductance / width[:-1]
    band[2, :-1] = -conductance / width[1:]
    band[1, :-1] += conductance / width[:-1]
    band[1, 1:] += conductance / width[1:]
    start = np.zeros(cells)
    start[0] = 1.0 / width[0]
    z, dz = moments.talbot_contour(tau, points)
    M = np.zeros(4)
    for zi, dzi in zip(z, dz):
        shifted = band.astype(complex)
        shifted[1] += zi
        c = [solve_banded((1, 1), shifted, start.astype(complex))]
        for p in (1, 2, 3):
            rhs = p * Pe * w * c[p - 1] + (p * (p - 1) * D * c[p - 2] if p >= 2 else 0.0)
            c.append(solve_banded((1, 1), shifted, rhs))
        M += (2.0 / points) * np.array([np.imag(np.exp(zi * tau) * np.sum(cp * width) * dzi) for cp in c])
    mean = M[1] / M[0]
    variance = M[2] / M[0] - mean**2
    third = M[3] / M[0] - 3.0 * mean * M[2] / M[0] + 2.0 * mean**3
    return mean, math.sqrt(variance), third / variance**1.5


@pytest.mark.parametrize("tau", [0.105, 0.35])  # at 0.035 the elements state 19: the engine mends it
def test_a_surface_release_before_mixing_against_an_independent_finite_volume_solve(tau):
    """Savage–Dai alpha = 2.5 released at the surface (the laboratory chute at 1, 3 and 10 m,
    Pe = 2857): the patch is 40 h ahead of v_mean t and 5e-4 h wide at tau = 0.035, so its
    central moments taken from raw ones in the mean-speed frame cancelled (skewness -78.5 where
    the truth is -0.07) and the stated error did not say so (at 0.035 the elements now state 19,
    and the engine's finite-volume mender answers: tests/test_finite_volume.py). Each value must be within its own
    stated error of the finite-volume reference (whose own error, from 20000 against 40000 cells,
    is below 1e-5 in sigma and 1e-3 in the skewness here), and sigma within 1e-4 regardless."""
    Pe = 1.0 / 3.5e-4
    r = moments.power_runout_moments(2.5, 0.0, 1.0, 0.0, [tau], Pe)
    _, sd, skewness = _finite_volume_moments(2.5, Pe, tau)
    assert abs(math.sqrt(r.variance[0]) / sd - 1.0) <= max(r.sigma_error[0], 1e-5) + 1e-5
    assert abs(math.sqrt(r.variance[0]) / sd - 1.0) <= 1e-4
    assert abs(r.skewness[0] - skewness) <= r.skewness_error[0] + 1e-3
