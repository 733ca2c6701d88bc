"""Lagrangian tracers: a well-mixed tracer stays mixed (where a naive walk does not), walls
reflect, runs are reproducible, and the measured spread and 𝒟 agree with the moments and
the engine within their statistical errors. Small particle numbers; every tolerance is a
number of standard errors."""

import math
from pathlib import Path

import numpy as np
import pytest

from granudisp import estimate, load_scenario
from granudisp import transverse
from granudisp.physics import mixing, particles
from granudisp.pipeline import SceneColumns

SCENARIOS = Path(__file__).resolve().parents[1] / "scenarios"

#: 99.9 % quantile of chi-square with 9 degrees of freedom (10 bins): a correct scheme fails
#: the uniformity test once in a thousand seeds; the seeds here are fixed.
CHI2_9_999 = 27.877
#: Standard errors allowed between a measurement and the exact value: 4 (two-sided 6e-5).
SIGMAS = 4.0


def dem_model():
    scene = load_scenario(SCENARIOS / "dem_profile.toml")
    result = estimate(scene, distribution=False)  # the tracer model needs the scales only
    model, _ = transverse.tracer_model(scene, result)
    return model, result


def models():
    yield "savage-dai 0.5", particles.TracerModel.power_family(0.5, 0.0, 1.0), mixing.power_family_mixing(0.5, 0, 1).mu
    yield "savage-dai 1.5", particles.TracerModel.power_family(1.5, 0.0, 1.0), mixing.power_family_mixing(1.5, 0, 1).mu
    yield "savage-dai 2.5", particles.TracerModel.power_family(2.5, 0.0, 1.0), mixing.power_family_mixing(2.5, 0, 1).mu
    yield "hwang-hogg", particles.TracerModel.power_family(1.5, 0.5, 0.5), mixing.power_family_mixing(1.5, .5, .5).mu
    yield "constant", particles.TracerModel.power_family(2.0, 1.0, 0.0), math.pi**2
    model, result = dem_model()
    yield "table", model, result.h**2 / (result.D0 * result.t_mix)


def chi_square_uniform(s, bins=10):
    counts, _ = np.histogram(s, bins=bins, range=(0.0, 1.0))
    expected = s.size / bins
    return float(np.sum((counts - expected) ** 2 / expected))


@pytest.mark.parametrize("name, model, mu", list(models()), ids=lambda x: x if isinstance(x, str) else "")
def test_a_well_mixed_tracer_stays_well_mixed(name, model, mu):
    """20,000 tracers uniform over the depth, one mixing time of the default verify steps:
    still uniform (chi-square, 10 bins, below its 99.9 % quantile); all inside the layer."""
    rng = np.random.default_rng(5)
    steps = 25 if model.exact_depth else 100
    dtau = 1.0 / mu / steps
    s = model.initial(20_000, None, rng)
    for _ in range(steps):
        s = model.step(s, dtau, rng)
        assert s.min() >= 0.0 and s.max() <= 1.0
    assert chi_square_uniform(s) < CHI2_9_999


def test_the_uniformity_test_catches_a_naive_random_walk():
    """The same test on the walk the issue warns about (ds = sqrt(2 D) dW, no drift term) for
    Savage–Dai: tracers pile up at the surface, where D vanishes, and the test fails by far."""
    rng = np.random.default_rng(5)
    alpha = 1.5
    dtau = 1.0 / mixing.power_family_mixing(alpha, 0, 1).mu / 100
    s = rng.random(20_000)
    for _ in range(100):
        s = np.abs(s + np.sqrt(2.0 * s ** (alpha - 1) * dtau) * rng.standard_normal(s.size))
        s = np.where(s > 1.0, 2.0 - s, s)
    assert chi_square_uniform(s) > 10 * CHI2_9_999


def test_runs_are_reproducible_whatever_the_threads():
    model = particles.TracerModel.power_family(1.5, 0.0, 1.0)
    args = (model, 100.0, 5000, [0.05, 0.1], 0.005)
    a, times = particles.track(*args, seed=3, threads=1)
    b, _ = particles.track(*args, seed=3, threads=2)
    c, _ = particles.track(*args, seed=4, threads=2)
    assert np.array_equal(a, b) and not np.array_equal(a, c)
    assert np.allclose(times, [0.05, 0.1], rtol=0, atol=0)


def _within(measured, exact, standard_error):
    return abs(measured - exact) <= SIGMAS * standard_error


@pytest.mark.parametrize("shape, release, tau_over_tmix", [((1.5, 0.0, 1.0), None, 0.3), ((1.5, 0.0, 1.0), None, 3.0),
                                                           ((1.5, 0.0, 1.0), 0.3, 0.5), ((1.5, 0.0, 1.0), 0.0, 1.0),
                                                           ((2.0, 1.0, 0.0), 1.0, 1.0), ((1.5, 0.5, 0.5), None, 1.0)])
def test_the_spread_of_the_tracers_is_the_moment_methods(shape, release, tau_over_tmix):
    """8,192 tracers to one time: their variance against the exact moment variance within 4
    standard errors of a variance, sqrt((m4 - m2^2)/N) from the sample's own fourth moment."""
    Pe = 200.0
    mu = mixing.power_family_mixing(*shape).mu
    tau = tau_over_tmix / mu
    model = particles.TracerModel.power_family(*shape)
    steps = 25 if model.exact_depth else 100
    X, _ = particles.track(model, Pe, 8192, [tau], min(1 / mu / steps, tau / 50), seed=11, release_s=release)
    x = X[:, 0] - X[:, 0].mean()
    m2, m4 = np.mean(x**2), np.mean(x**4)
    exact = transverse.power_moment_model(*shape, release, 48).variance([tau], Pe)[0]
    assert _within(m2, exact, math.sqrt((m4 - m2**2) / x.size))


def test_the_spread_on_the_measured_table():
    """The DEM table (Lamperti steps with the exact Bessel end at the surface, where D -> 0)
    after one mixing time, against its moments (4 standard errors)."""
    model, result = dem_model()
    tau = result.t_mix * result.D0 / result.h**2
    X, _ = particles.track(model, result.Pe, 8192, [tau], tau / 100, seed=2)
    x = X[:, 0] - X[:, 0].mean()
    m2, m4 = np.mean(x**2), np.mean(x**4)
    scene = load_scenario(SCENARIOS / "dem_profile.toml")
    shape = transverse.table_shapes(SceneColumns.from_scenes([scene]), np.array([True]), np.array([result.D0]))[0]
    exact = transverse.table_moment_model(shape, None, 6).variance([tau], result.Pe)[0]
    assert _within(m2, exact, math.sqrt((m4 - m2**2) / x.size))


def test_the_dispersivity_estimate_and_its_interval_on_brownian_paths():
    """On exact Brownian paths with known D the estimator (difference of two lags, windows
    along each path, batches of particles) is unbiased and its 95 % interval holds D (seeded)
    and is about as wide as theory says: the batch spread of 20 batches, t_19 = 2.093."""
    rng = np.random.default_rng(9)
    D, dt, n, steps = 0.7, 0.1, 4000, 200
    X = np.cumsum(math.sqrt(2 * D * dt) * rng.standard_normal((n, steps)), axis=1)
    times = dt * np.arange(1, steps + 1)
    estimate_ = particles.dispersivity(X, times, start=1.0, lag=2.0)
    assert estimate_.contains(D)
    assert (estimate_.high - estimate_.low) / 2 < 0.05 * D
    for x in (estimate_.low, estimate_.value, estimate_.high):
        assert math.isfinite(x)


def test_reflection_is_exact_for_a_driftless_walk():
    """Reflecting a Gaussian step at a wall (bridge minimum) gives the law of |x + W|, whose
    mean is sigma sqrt(2/pi) e^(-x^2/2 sigma^2) + x (1 - 2 Phi(-x/sigma)); 4 standard errors."""
    rng = np.random.default_rng(1)
    start, dtau, n = 0.05, 0.01, 200_000
    end = start + math.sqrt(dtau) * rng.standard_normal(n)
    z = particles.reflect(np.full(n, start), end, dtau, rng)
    sigma = math.sqrt(dtau)
    phi = 0.5 * math.erfc(start / sigma / math.sqrt(2))
    mean = sigma * math.sqrt(2 / math.pi) * math.exp(-start**2 / (2 * sigma**2)) + start * (1 - 2 * phi)
    assert z.min() >= 0.0
    assert _within(z.mean(), mean, z.std() / math.sqrt(n))


def test_batch_intervals_use_students_t_for_the_number_of_batches():
    """The 95 % half-width is t_(0.975, n-1) sd/sqrt(n) for n batches: 2.776445 for 4 degrees
    of freedom and 2.093024 for 19 (Abramowitz & Stegun, Table 26.10, to its 6 digits)."""
    for per_batch, quantile in (([1.0, 2.0, 4.0, 3.0, 5.0], 2.776445), (np.arange(20.0), 2.093024)):
        estimate = particles._batch_interval(per_batch, 0.0)
        expected = quantile * np.std(per_batch, ddof=1) / math.sqrt(len(per_batch))
        assert estimate.high == pytest.approx(expected, rel=1e-6)


# ------------------------------------------------------------ D with infinite variance
@pytest.mark.parametrize("alpha, c, b, flagged", [(0.3, 0.0, 1.0, True), (0.5, 0.0, 1.0, True),
                                                  (0.3, 0.5, 0.5, True), (0.6, 0.0, 1.0, False),
                                                  (1.5, 0.0, 1.0, False), (2.0, 1.0, 0.0, False)])
def test_the_interval_caveat_marks_layers_where_d_squared_is_not_integrable(alpha, c, b, flagged):
    """mean(Dt) and mean(Dt^2) in closed form against 8-point Gauss–Legendre on 400 panels
    in log s down to s = 1e-40 (smooth in log s; the tail below adds at most
    1e-40^0.3/0.3 < 1e-11 for the mean, 1e-40^(2 alpha - 1)/(2 alpha - 1) = 5e-8 for the mean square
    at alpha = 0.6); the caveat exactly where
    int Dt^2 ds diverges (alpha <= 1/2 with b > 0)."""
    model = particles.TracerModel.power_family(alpha, c, b)
    assert bool(model.interval_caveat) is flagged
    x, wg = np.polynomial.legendre.leggauss(8)
    edges = np.linspace(-40.0 * math.log(10.0), 0.0, 401)
    log_s = (0.5 * (edges[:-1] + edges[1:])[:, None] + 0.5 * np.diff(edges)[:, None] * x).ravel()
    weight = (0.5 * np.diff(edges)[:, None] * wg).ravel() * np.exp(log_s)  # ds = s d(log s)
    Dt = c + b * np.exp((alpha - 1.0) * log_s)
    assert model.mean_Dt == pytest.approx(np.sum(Dt * weight), rel=1e-10)
    if not flagged:
        assert model.mean_square_Dt == pytest.approx(np.sum(Dt**2 * weight), rel=1e-7)  # tail 1e-40^0.2/0.2 = 1e-8 rel.
    else:
        assert math.isinf(model.mean_square_Dt)


def test_a_table_knows_its_mean_d_exactly():
    """Piecewise-linear Dt: mean and mean square by the exact interval formulas (checked on
    D = 2s, whose values are 1 and 4/3), and no caveat (D is bounded)."""
    model = particles.TracerModel.table([0.0, 0.5, 1.0], [1.0, 0.0, -1.0], [0.0, 1.0, 2.0])
    assert model.mean_Dt == pytest.approx(1.0, rel=1e-15)
    assert model.mean_square_Dt == pytest.approx(4.0 / 3.0, rel=1e-15)
    assert model.interval_caveat == ""


def test_the_split_estimate_is_exact_in_mean_d_and_narrower_where_d_diverges():
    """Savage–Dai at alpha = 0.3 (D^2 not integrable): the shear part of X alone, plus the exact
    mean(Dt), meets the closed-form 𝒟 (paper Eq. 17) within SIGMAS of its own standard error, with
    an interval narrower than the full estimate's (2.7x on average over 40 seeds: the axial noise,
    whose squared increments have infinite variance, is what widens it). Same paths: the
    positions with shear_part=True are those without."""
    alpha, Pe = 0.3, 10.0
    model = particles.TracerModel.power_family(alpha, 0.0, 1.0)
    t_mix = 1.0 / mixing.power_family_mixing(alpha, 0.0, 1.0).mu
    start, lag = 3.0 * t_mix, 3.0 * t_mix
    grid = start + (lag / 6.0) * np.arange(37)
    X, times, X_shear = particles.track(model, Pe, 4096, grid, t_mix / 25.0, 11, threads=1, shear_part=True)
    X_plain, _ = particles.track(model, Pe, 4096, grid, t_mix / 25.0, 11, threads=1)
    assert np.array_equal(X, X_plain)
    full = particles.dispersivity(X, times, start, lag, model=model)
    split = particles.split_dispersivity(X_shear, times, start, lag, model)
    exact = (1.0 + alpha / (2.0 * (4.0 - alpha) * (4.0 + alpha)) * Pe**2) / alpha
    standard_error = (split.high - split.low) / (2.0 * 2.093)  # t(0.975, 19 dof) = 2.093
    assert abs(split.value - exact) < SIGMAS * standard_error
    assert split.high - split.low < full.high - full.low
    assert full.caveat and not split.caveat


def test_a_skewness_carried_by_a_few_tracers_is_not_judged():
    """The batch interval of the skewness needs its third moment spread over many tracers: a
    Gaussian sample (the farthest 0.1 % carry ~3 % of sum |x - mean|^3) is judged; a lognormal
    one with sigma = 1.5 (skewness 33.5, ~70 % in the farthest 0.1 %; measured coverage of its
    nominal 95 % interval below 0.6) is not, and says why. The share is a plain sum: checked
    against a sort."""
    rng = np.random.default_rng(11)
    normal = rng.standard_normal(40960)
    heavy = rng.lognormal(0.0, 1.5, 40960)
    _, skew = particles.spread(normal)
    assert skew.judged and skew.caveat == ""
    _, skew = particles.spread(heavy)
    assert not skew.judged and "set by a few tracers" in skew.caveat and "of 40960" in skew.caveat
    for x in (normal, heavy):
        k, share = particles.tail_share(x)
        weight = np.sort(np.abs(x - x.mean()) ** 3)
        assert k == 41 and share == pytest.approx(weight[-k:].sum() / weight.sum(), rel=1e-12)
    assert particles.tail_share(normal)[1] < 0.1 < particles.TAIL_SHARE < particles.tail_share(heavy)[1]
    assert particles.spread(heavy)[1].scaled(2.0).judged is False  # kept through a change of units
