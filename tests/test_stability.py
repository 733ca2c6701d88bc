"""Numerical stability over the whole input range (issue 4), through the physics and the pipeline.

Ranges: alpha from 1e-3 to 4 - 1e-6, Pe from 1e-8 to 1e12, h/d from 1 to 1e6, and every
dimensional value from 1e-9 to 1e9 in the unit it is written in. Every test here runs with all
warnings turned into errors (not only RuntimeWarning, as pytest's configuration does), so "no
warning" is checked wherever anything is computed.

Tolerances:
- QUAD_TOL = 1e-14 for the quadrature against the closed forms and the 30-digit reference:
  the issue's target is 1e-12, and benchmarks/bench_accuracy.py measures below 1e-15 for every
  alpha and q on the reference grid. 1e-14 fails on a tenfold regression long before the
  target is at risk, and leaves room for a few ulp of libm differences between platforms.
- UNIT_TOL = 1e-13 for the same scenario written in other units: each conversion is a rounding
  or two (1e-16), and results are products of at most fourth powers of the inputs (Pe^2 ~ h^4/d^4).
- Series in the limits alpha -> 0, alpha -> 4 and Pe -> 0 are carried to enough terms that their
  truncation is below 1e-16 at the points tested, so they are held to the same tolerances.
"""

from __future__ import annotations

import csv
import json
import math
import warnings
from pathlib import Path

import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from granudisp import estimate, scenario_from_dict
from granudisp.physics import dispersion
from granudisp.report import csv_text, json_text

QUAD_TOL = 1e-14
UNIT_TOL = 1e-13
ALPHA_MIN, ALPHA_MAX = 1e-3, 4 - 1e-6
REFERENCE = Path(__file__).resolve().parents[1] / "benchmarks" / "data" / "hwang_hogg_reference.csv"

#: alpha over the issue's range: uniform in the middle, geometric towards both ends.
ALPHAS = np.unique(np.concatenate([
    np.linspace(0.05, 3.95, 391),
    np.geomspace(ALPHA_MIN, 0.05, 40),
    4 - np.geomspace(1e-6, 0.05, 40),
    [1.0, 1.5, 2.0, 3.0, 3.0 - 1e-12, 3.0 + 1e-12, ALPHA_MAX],
]))

NUMBERS = ("v_mean", "D0", "D_mean", "Pe", "enhancement", "D_eff", "t_diffusion", "t_advection",
           "time_ratio", "sigma_runout", "fwhm_runout", "h", "length", "grains_deep", "aspect_ratio")

SETTINGS = settings(max_examples=100, deadline=None, derandomize=True,
                    suppress_health_check=[HealthCheck.too_slow])


@pytest.fixture(autouse=True)
def no_warnings():
    """Any warning at all (numpy's RuntimeWarning, scipy's IntegrationWarning, ...) fails."""
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        yield


def hwang_hogg(q):
    """``(c, b)`` of D/D0 = c + b s^(alpha-1) for Hwang–Hogg with q = K * shear rate at the bed."""
    q = np.asarray(q, dtype=float)
    return 1.0 / (1.0 + q), q / (1.0 + q)


def f_quadrature(alpha, c, b):
    mean, J = dispersion.power_family_integrals(alpha, c, b)
    return J / mean


# ---------------------------------------------------------------- quadrature = closed forms
def test_quadrature_equals_closed_forms_over_the_whole_range():
    """Paper Eq. (17), both models, on 480 alphas from 1e-3 to 4 - 1e-6, vectorised and one by one."""
    for c, b, closed in ((0.0, 1.0, dispersion.enhancement_savage_dai), (1.0, 0.0, dispersion.enhancement_constant)):
        np.testing.assert_allclose(f_quadrature(ALPHAS, c, b), closed(ALPHAS), rtol=QUAD_TOL, atol=0)
        single = np.array([float(f_quadrature(a, c, b)) for a in ALPHAS[::7]])
        np.testing.assert_allclose(single, closed(ALPHAS[::7]), rtol=QUAD_TOL, atol=0)


def test_quadrature_equals_the_30_digit_reference_for_hwang_hogg():
    """No closed form: benchmarks/data/hwang_hogg_reference.csv (mpmath, 30 digits, made by
    benchmarks/data/make_reference.py) over alpha from 1e-3 to 10 and q = K shear from 1e-9 to 1e28."""
    with open(REFERENCE, encoding="utf-8") as handle:
        rows = list(csv.DictReader(line for line in handle if not line.startswith("#")))
    alpha = np.array([float(r["alpha"]) for r in rows])
    q = np.array([float(r["q"]) for r in rows])
    J_ref = np.array([float(r["J"]) for r in rows])
    f_ref = np.array([float(r["f"]) for r in rows])
    c, b = hwang_hogg(q)
    mean, J = dispersion.power_family_integrals(alpha, c, b)
    np.testing.assert_allclose(J, J_ref, rtol=QUAD_TOL, atol=0)
    np.testing.assert_allclose(J / mean, f_ref, rtol=QUAD_TOL, atol=0)
    assert len(rows) > 1000 and q.max() >= 1e28 and q.min() <= 1e-9


def test_quadrature_is_the_same_whatever_the_batch():
    """A row's value does not depend on the other rows or on the batch size: one scene
    (``estimate``) and a batch row give the same float, bit for bit (issue 3 asks the batch to
    equal ``estimate`` to the last digit printed). Random alpha, models and q = K shear."""
    rng = np.random.default_rng(4)
    alpha = np.concatenate([rng.uniform(ALPHA_MIN, 4.0, 600), rng.uniform(4.0, 10.0, 60)])
    model = rng.integers(0, 3, alpha.size)
    c_hh, b_hh = hwang_hogg(10.0 ** rng.uniform(-9, 28, alpha.size))
    c = np.where(model == 0, 0.0, np.where(model == 1, 1.0, c_hh))
    b = np.where(model == 0, 1.0, np.where(model == 1, 0.0, b_hh))
    mean, J = dispersion.power_family_integrals(alpha, c, b)
    for i in range(0, alpha.size, 3):
        mean_i, J_i = dispersion.power_family_integrals(alpha[i], c[i], b[i])
        assert (float(mean_i), float(J_i)) == (mean[i], J[i]), (alpha[i], c[i], b[i])


# ------------------------------------------------------------------ limits, by their series
def test_alpha_to_zero_against_the_series():
    """alpha -> 0 (nearly plug flow with a thin sheared layer at the bed).
    D ∝ shear: f = alpha/(2 (16 - alpha^2)) = (alpha/32)(1 + alpha^2/16 + alpha^4/256 + ...);
    D constant: f = (2/27) / (1 + alpha + 2 alpha^2/9) = (2/27)(1 - alpha + 7/9 alpha^2
    - 5/9 alpha^3 + 31/81 alpha^4 - ...). Five terms: truncation below 1e-15 at alpha = 1e-3."""
    alpha = np.array([1e-3, 1e-4, 1e-6, 1e-9])
    series_sd = alpha / 32 * (1 + alpha**2 / 16 + alpha**4 / 256)
    series_const = 2 / 27 * (1 - alpha + 7 / 9 * alpha**2 - 5 / 9 * alpha**3 + 31 / 81 * alpha**4)
    for f in (dispersion.enhancement_savage_dai(alpha), f_quadrature(alpha, 0.0, 1.0)):
        np.testing.assert_allclose(f, series_sd, rtol=QUAD_TOL, atol=0)
    for f in (dispersion.enhancement_constant(alpha), f_quadrature(alpha, 1.0, 0.0)):
        np.testing.assert_allclose(f, series_const, rtol=QUAD_TOL, atol=0)


def test_alpha_to_four_against_the_series():
    """D ∝ shear, alpha = 4 - eps: f = 1/(4 eps) - 1/(4 (8 - eps)) = 1/(4 eps) - 1/32 - eps/256
    - eps^2/2048 - ... (partial fractions of Eq. 17). The divergent part 1/(4 eps) is carried
    exactly by the quadrature's exact leading surface term; three terms leave 1e-21 at eps = 1e-6."""
    alpha = 4 - np.array([1e-3, 1e-6, 1e-9, 1e-12])
    eps = 4 - alpha  # exact (Sterbenz): the eps the code sees
    series = 1 / (4 * eps) - 1 / 32 - eps / 256 - eps**2 / 2048
    np.testing.assert_allclose(dispersion.enhancement_savage_dai(alpha), series, rtol=QUAD_TOL, atol=0)
    np.testing.assert_allclose(f_quadrature(alpha, 0.0, 1.0), series, rtol=QUAD_TOL, atol=0)


def test_hwang_hogg_tends_to_its_two_limits():
    """q -> 0 is constant D and q -> inf is D ∝ shear (for alpha < 2, where the correction
    of the surface layer below the knee is O(1/q)): J(q) -> J_const + O(q) and J_SD + O(q^(-1))
    on the series J = J_0 (1 + k q) fitted from two small q values."""
    alpha = np.array([0.3, 1.0, 1.5, 1.9])
    J_const = dispersion.enhancement_constant(alpha)
    J_sd = dispersion.enhancement_savage_dai(alpha) / alpha
    for q in (1e-9, 1e-12):
        _, J = dispersion.power_family_integrals(alpha, *hwang_hogg(q))
        np.testing.assert_allclose(J, J_const, rtol=20 * q + QUAD_TOL)  # |dJ/dq| / J <= 20 here
    for q in (1e9, 1e12):
        _, J = dispersion.power_family_integrals(alpha, *hwang_hogg(q))
        np.testing.assert_allclose(J, J_sd, rtol=20 / q + QUAD_TOL)


# ------------------------------------------------------------- continuity and monotonicity
def test_enhancement_is_monotone_in_alpha():
    """Eq. (17): f_SD increases on (0, 4) (d/dalpha [alpha/(16 - alpha^2)] > 0) and f_const
    decreases (its denominator increases), both by closed form and by quadrature."""
    for f in (dispersion.enhancement_savage_dai(ALPHAS), f_quadrature(ALPHAS, 0.0, 1.0)):
        assert np.all(np.diff(f) > 0)
    for f in (dispersion.enhancement_constant(ALPHAS), f_quadrature(ALPHAS, 1.0, 0.0)):
        assert np.all(np.diff(f) < 0)


def test_hwang_hogg_lies_between_the_two_closed_models_and_is_monotone_in_q():
    """With r = s^(alpha-1): for alpha >= 1, r <= 1, so r <= c + b r <= 1 and J_const <= J <= J_SD,
    and J grows with q (D shrinks); for alpha <= 1 all of it is reversed. Tolerance: QUAD_TOL
    for ties at alpha = 1, where all three coincide."""
    alpha = ALPHAS[::4]
    J_const = dispersion.enhancement_constant(alpha)
    J_sd = dispersion.enhancement_savage_dai(alpha) / alpha
    low, high = np.minimum(J_const, J_sd), np.maximum(J_const, J_sd)
    previous = None
    for q in np.geomspace(1e-6, 1e9, 31):
        _, J = dispersion.power_family_integrals(alpha, *hwang_hogg(q))
        assert np.all(J >= low * (1 - QUAD_TOL)) and np.all(J <= high * (1 + QUAD_TOL))
        if previous is not None:
            above, below = alpha > 1 + 1e-9, alpha < 1 - 1e-9
            assert np.all(J[above] >= previous[above] * (1 - QUAD_TOL))
            assert np.all(J[below] <= previous[below] * (1 + QUAD_TOL))
        previous = J


def _switches(c, b):
    """The alphas where the quadrature changes how it integrates: the exact surface term for
    D ∝ shear from alpha > 3, and each change of the adaptive step (found on a grid, then by
    bisection to the last bit)."""
    if c == 0.0:
        return [np.nextafter(3.0, 4.0)]
    grid = np.linspace(ALPHA_MIN, 10.0, 5001)
    index = dispersion._ladder_index(grid, c, b)
    points = []
    for i in np.flatnonzero(np.diff(index)):
        low, high = grid[i], grid[i + 1]
        while np.nextafter(low, high) < high:
            middle = 0.5 * (low + high)
            if middle in (low, high):
                break
            low, high = (middle, high) if dispersion._ladder_index(middle, c, b) == index[i] else (low, middle)
        points.append(high)
    return points


@pytest.mark.parametrize("q", [np.inf, 1e-3, 0.5, 2.0, 1e2, 1e6, 1e20])
def test_quadrature_is_continuous_across_its_switches(q):
    """f(alpha) is smooth, and the quadrature must not add a jump where it switches method
    (q = inf is D ∝ shear). Around each switch, f at 7 points 1e-9 apart: a jump would show as a
    second difference of its size, while the smooth second difference is f'' 1e-18 ~ 1e-18."""
    c, b = (0.0, 1.0) if np.isinf(q) else map(float, hwang_hogg(q))
    points = _switches(c, b)
    assert points, "no switch found: the test would check nothing"
    for edge in points:
        alpha = edge + 1e-9 * np.arange(-3, 4)
        f = f_quadrature(alpha, c, b)
        assert np.all(np.abs(np.diff(f, 2)) <= 4 * QUAD_TOL * np.abs(f[1:-1])), (edge, np.diff(f, 2) / f[1:-1])


# ---------------------------------------------------------------------- through the pipeline
UNITS = {
    "length": [("m", 1.0), ("mm", 1e-3), ("km", 1e3), ("ft", 0.3048)],
    "speed": [("m/s", 1.0), ("mm/s", 1e-3), ("km/h", 1 / 3.6)],
    "diffusivity": [("m^2/s", 1.0), ("cm^2/s", 1e-4), ("mm^2/s", 1e-6)],
    "time": [("s", 1.0), ("ms", 1e-3), ("h", 3600.0)],
}


def quantity(kind, value, index):
    """``value`` in SI written as a string in the ``index``-th unit of ``kind``."""
    unit, factor = UNITS[kind][index % len(UNITS[kind])]
    return f"{value / factor!r} {unit}"


def scene(model, alpha, h, v, length, d=None, chi=None, value=None, base=None, K=None, units=0):
    data = {"flow": {"h": quantity("length", h, units), "mean_speed": quantity("speed", v, units),
                     "length": quantity("length", length, units + 1),
                     "profile": {"shape": "power", "alpha": alpha}},
            "diffusivity": {"model": model}}
    if model == "savage-dai":
        data["material"] = {"d": quantity("length", d, units + 2), "chi": chi}
    elif model == "constant":
        data["diffusivity"]["value"] = quantity("diffusivity", value, units)
    else:
        data["diffusivity"] |= {"base": quantity("diffusivity", base, units), "K": quantity("time", K, units)}
    return data


def check_sane(result):
    """Every number present (h/d only with a grain size), finite, positive and not NaN;
    D_eff >= D_mean > 0."""
    names = [n for n in NUMBERS if not (n == "grains_deep" and result.diffusivity != "savage-dai")]
    for name in names:
        value = getattr(result, name)
        assert value is not None and math.isfinite(value) and value > 0, (name, value)
    assert result.D_eff >= result.D_mean > 0


log_uniform = lambda low, high: st.floats(math.log10(low), math.log10(high)).map(lambda x: 10.0**x)
alphas = st.one_of(st.floats(ALPHA_MIN, ALPHA_MAX), log_uniform(ALPHA_MIN, 0.1),
                   st.floats(1e-6, 0.1).map(lambda e: 4 - e))


@SETTINGS
@given(alpha=alphas, grains=log_uniform(1, 1e6), Pe=log_uniform(1e-8, 1e12), d=log_uniform(1e-9, 1e9),
       v=log_uniform(1e-9, 1e9), length=log_uniform(1e-9, 1e9), units=st.integers(0, 11))
def test_savage_dai_pipeline_over_the_whole_range(alpha, grains, Pe, d, v, length, units):
    """D ∝ shear: Pe = (h/d)^2 / ((1 + alpha) chi) (paper, after Eq. 11), so chi is chosen to
    give the drawn Pe at the drawn h/d. Closed form and quadrature through the whole pipeline."""
    h = grains * d
    chi = grains**2 / ((1 + alpha) * Pe)
    data = scene("savage-dai", alpha, h, v, length, d=d, chi=chi, units=units)
    # distribution=False: the dispersivity pipeline is under test here (the distribution over the
    # same range: test_the_distribution_over_the_whole_range_is_ordered_and_inside_the_flow)
    closed = estimate(scenario_from_dict(data), distribution=False)
    quadrature = estimate(scenario_from_dict(data), method="quadrature", distribution=False)
    for result in (closed, quadrature):
        check_sane(result)
        assert result.Pe == pytest.approx(Pe, rel=UNIT_TOL)
        assert result.grains_deep == pytest.approx(grains, rel=UNIT_TOL)
        assert result.D_mean == pytest.approx(result.D0 / alpha, rel=UNIT_TOL)
    assert closed.method == "closed" and quadrature.method == "quadrature"
    assert quadrature.enhancement == pytest.approx(closed.enhancement, rel=QUAD_TOL)
    # 1 + f Pe^2 has no cancellation: the two D_eff agree as well as f does
    assert quadrature.D_eff == pytest.approx(closed.D_eff, rel=QUAD_TOL)


@SETTINGS
@given(alpha=st.one_of(alphas, st.floats(4.0, 10.0)), h=log_uniform(1e-9, 1e9), v=log_uniform(1e-9, 1e9),
       base=log_uniform(1e-9, 1e9), K=log_uniform(1e-9, 1e9), length=log_uniform(1e-9, 1e9),
       units=st.integers(0, 11))
def test_hwang_hogg_pipeline_over_the_whole_range(alpha, h, v, base, K, length, units):
    """D = D_b (1 + K |dv/dz|) with every value from 1e-9 to 1e9 in its unit, so q = K shear at
    the bed spans ~1e-27 to ~1e28: finite, D_eff >= D_mean, and f between the two closed models
    (see test_hwang_hogg_lies_between_the_two_closed_models_and_is_monotone_in_q)."""
    result = estimate(scenario_from_dict(scene("hwang-hogg", alpha, h, v, length, base=base, K=K, units=units)),
                      distribution=False)
    check_sane(result)
    assert result.method == "quadrature"
    J = result.enhancement * result.D_mean / result.D0
    J_const = float(dispersion.enhancement_constant(alpha))
    J_sd = float(dispersion.enhancement_savage_dai(alpha)) / alpha
    assert min(J_const, J_sd) * (1 - QUAD_TOL) <= J <= max(J_const, J_sd) * (1 + QUAD_TOL)


@SETTINGS
@given(alpha=alphas, Pe=log_uniform(1e-8, 1e12), h=log_uniform(1e-9, 1e9), length=log_uniform(1e-9, 1e9),
       units=st.integers(0, 11))
def test_constant_pipeline_over_the_whole_range(alpha, Pe, h, length, units):
    """Constant D with Pe = v h / D: D is chosen from the drawn Pe (and kept in 1e-9..1e9 m^2/s
    by taking v from it when needed)."""
    value = min(max(h / Pe, 1e-9), 1e9)
    v = Pe * value / h
    data = scene("constant", alpha, h, v, length, value=value, units=units)
    closed = estimate(scenario_from_dict(data), distribution=False)
    quadrature = estimate(scenario_from_dict(data), method="quadrature", distribution=False)
    for result in (closed, quadrature):
        check_sane(result)
        assert result.Pe == pytest.approx(Pe, rel=UNIT_TOL)
        assert result.D_mean == result.D0
    assert quadrature.enhancement == pytest.approx(closed.enhancement, rel=QUAD_TOL)


@settings(max_examples=15, deadline=None, derandomize=True, suppress_health_check=[HealthCheck.too_slow])
@given(model=st.sampled_from(["savage-dai", "constant", "hwang-hogg"]), alpha=st.floats(0.05, 3.5),
       h=log_uniform(1e-3, 1e3), v=log_uniform(1e-3, 1e3), length=log_uniform(1e-2, 1e5),
       D=log_uniform(1e-9, 1e1), units=st.integers(0, 11))
def test_the_distribution_over_the_whole_range_is_ordered_and_inside_the_flow(model, alpha, h, v, length, D, units):
    """Where the distribution is computed at its stated accuracy (no note), its 5/50/95 % positions
    are ordered and lie where tracer can be: between the bed's and the surface's travel, widened
    by 9 axial-diffusion widths (the support bound of physics/distribution.flow_bounds); the
    residence-time percentiles are ordered and positive. Elsewhere a note says why."""
    if model == "savage-dai":
        data = scene(model, alpha, h, v, length, d=h / 100.0, chi=D / (h / 100.0) ** 2 * h / v, units=units)
    elif model == "constant":
        data = scene(model, alpha, h, v, length, value=D, units=units)
    else:
        data = scene(model, alpha, h, v, length, base=D, K=h / v, units=units)
    result = estimate(scenario_from_dict(data))
    notes = " ".join(result.notes)
    if result.x_p05 is None:
        assert "distribution at the runout could not be computed" in notes or "moments" in notes, notes
    elif result.distribution_error <= 1e-6:
        assert result.x_p05 <= result.x_p50 <= result.x_p95
        D_top = max(result.D_mean, result.D0) * 1e3  # D/D0 up to 1e3 near a surface where it diverges
        tail = 9.0 * math.sqrt(2.0 * D_top * result.t_advection)
        surface = result.v_mean * (1.0 + alpha) / alpha * result.t_advection
        assert -tail <= result.x_p05 and result.x_p95 <= surface + tail
    else:
        assert "distribution at the runout" in notes and "good only to about" in notes, notes
    if result.rtd_p50 is not None and (result.rtd_error or 0.0) <= 1e-6:
        assert 0.0 < result.rtd_p05 <= result.rtd_p50 <= result.rtd_p95


def test_small_peclet_is_the_first_term_of_the_series():
    """Pe -> 0: D_eff/D_mean - 1 = f Pe^2 exactly (Eq. 17 is a polynomial in Pe), so the shear
    part must be what the series says to rounding, never a cancellation of D_eff - D_mean;
    at Pe = 1e-8 it is below rounding and D_eff == D_mean."""
    for Pe in (1e-2, 1e-4, 1e-6):
        result = estimate(scenario_from_dict(scene("constant", 1.5, 1.0, Pe, 1e3, value=1.0)))
        shear_part = result.D_eff - result.D_mean  # exact in floating point for D_eff/D_mean < 2 (Sterbenz)
        assert shear_part == pytest.approx(result.D_mean * result.enhancement * Pe**2, rel=1e-15 / (2 / 81 * Pe**2))
    tiny = estimate(scenario_from_dict(scene("constant", 1.5, 1.0, 1e-8, 1e3, value=1.0)))
    assert tiny.D_eff == tiny.D_mean and tiny.enhancement == pytest.approx(2 / 81, rel=1e-15)


@pytest.mark.parametrize("alpha", [4.0, 4.0 + 1e-9, 5.0, 12.0])
@pytest.mark.parametrize("method", ["auto", "closed", "quadrature"])
def test_savage_dai_divergence_is_reported_as_infinite(alpha, method):
    """alpha >= 4 with D ∝ shear: V^2/D ~ s^(3 - alpha) at the surface is not integrable, so
    D_eff, sigma and FWHM are inf (never NaN, never a finite number), with the reason in the
    warnings, 'inf' in CSV, null in JSON."""
    data = scene("savage-dai", alpha, 1.0, 10.0, 2e4, d=0.1, chi=0.04)
    result = estimate(scenario_from_dict(data), method=method)
    assert math.isinf(result.enhancement) and math.isinf(result.D_eff)
    assert math.isinf(result.sigma_runout) and math.isinf(result.fwhm_runout)
    for name in ("D0", "D_mean", "Pe", "t_diffusion", "t_advection", "time_ratio"):
        assert math.isfinite(getattr(result, name)), name
    assert any("infinite" in w for w in result.warnings)
    row = dict(zip(csv_text([result]).splitlines()[0].split(","), csv_text([result]).splitlines()[1].split(",")))
    assert row["D_eff [m^2/s]"] == "inf" and "nan" not in csv_text([result]).lower()
    entry = json.loads(json_text([result]))[0]  # strict JSON: null, and the reason in the warnings
    assert entry["quantities"]["D_eff"]["value"] is None and any("written as null" in w for w in entry["warnings"])


def test_extreme_corners_give_no_nan_no_overflow_no_warning():
    """Every corner of the box: values 1e-9 and 1e9 in mm, km, mm/s, km/s, cm^2/s, ms, ...,
    alpha at both ends, all three models, both methods."""
    count = 0
    for alpha in (ALPHA_MIN, 1.5, ALPHA_MAX):
        for h, v, length in ((1e-12, 1e-12, 1e-12), (1e12, 1e12, 1e12), (1e-12, 1e12, 1e12), (1e12, 1e-12, 1e-12)):
            for data in (
                scene("savage-dai", alpha, h, v, length, d=h, chi=1e9),  # h/d = 1
                scene("savage-dai", alpha, h, v, length, d=h * 1e-6, chi=1e-9),  # h/d = 1e6
                scene("constant", alpha, h, v, length, value=1e-13),
                scene("constant", alpha, h, v, length, value=1e9),
                scene("hwang-hogg", alpha, h, v, length, base=1e-13, K=1e9),
                scene("hwang-hogg", alpha, h, v, length, base=1e9, K=1e-12),
            ):
                for method in ("auto", "quadrature"):
                    # the distribution once per corner (it does not depend on how D_eff is computed)
                    check_sane(estimate(scenario_from_dict(data), method=method, distribution=method == "auto"))
                    count += 1
    assert count == 3 * 4 * 6 * 2


# ------------------------------------------------------------------------- unit invariance
@pytest.mark.parametrize("model", ["savage-dai", "constant", "hwang-hogg"])
@pytest.mark.parametrize("magnitude", [1e-9, 1.0, 1e9])
def test_results_do_not_depend_on_the_units_written(model, magnitude):
    """The same scenario in m, mm, km, ft (and m/s, mm/s, km/h; m^2/s, cm^2/s, mm^2/s; s, ms, h),
    with every value near 1e-9, 1 or 1e9 in SI: every numeric result agrees to UNIT_TOL."""
    h, v, length = 0.7 * magnitude, 3.0 * magnitude, 900.0 * magnitude
    kwargs = {"savage-dai": {"d": h / 50, "chi": 0.04}, "constant": {"value": 2e-3 * magnitude},
              "hwang-hogg": {"base": 2e-3 * magnitude, "K": 0.05}}[model]
    results = [estimate(scenario_from_dict(scene(model, 1.5, h, v, length, units=u, **kwargs)), distribution=False)
               for u in range(12)]  # the distribution reads the same dimensionless numbers
    for other in results[1:]:
        for name in NUMBERS:
            if getattr(results[0], name) is not None:
                assert getattr(other, name) == pytest.approx(getattr(results[0], name), rel=UNIT_TOL), name


def test_rheology_speed_in_other_units():
    """The mu(I) path (incline, angles in deg or rad, g in ft/s^2) gives the same result."""
    def data(d, h, g, incline, theta0, theta2, length):
        return {"material": {"d": d, "chi": 0.04, "phi": 0.55},
                "flow": {"h": h, "incline": incline, "length": length, "profile": {"shape": "bagnold"}},
                "diffusivity": {"model": "savage-dai"},
                "rheology": {"I0": 0.279, "theta0": theta0, "theta2": theta2, "g": g}}
    si = estimate(scenario_from_dict(data("0.5 mm", "0.01 m", "9.81 m/s^2", "0.4363323129985824 rad",
                                          "20.9 deg", "32.76 deg", "1 m")), distribution=False)
    other = estimate(scenario_from_dict(data("500 µm", "10 mm", f"{9.81 / 0.3048!r} ft/s^2", "25 deg",
                                             f"{math.radians(20.9)!r} rad", "32.76 deg", "100 cm")), distribution=False)
    check_sane(si)
    for name in NUMBERS + ("inertial_number",):
        assert getattr(other, name) == pytest.approx(getattr(si, name), rel=UNIT_TOL), name


@pytest.mark.parametrize("incline", ["20.900000001 deg", "21 deg", "32.7 deg", "32.759999999 deg"])
def test_rheology_at_the_edges_of_the_steady_range(incline):
    """Just inside (theta0, theta2) the inertial number tends to 0 or to infinity (paper Eq. 7:
    tan(theta) - tan(theta0) -> 0, or tan(theta2) - tan(theta) -> 0): the speed stays finite and
    positive, and a speed outside the dense range is flagged in words, never as NaN."""
    data = {"material": {"d": "0.5 mm", "chi": 0.04, "phi": 0.55},
            "flow": {"h": "1 cm", "incline": incline, "length": "1 m", "profile": {"shape": "bagnold"}},
            "diffusivity": {"model": "savage-dai"},
            "rheology": {"I0": 0.279, "theta0": "20.9 deg", "theta2": "32.76 deg"}}
    result = estimate(scenario_from_dict(data), distribution=False)  # the speed is under test
    check_sane(result)
    assert math.isfinite(result.inertial_number) and result.inertial_number > 0
    if not 1e-3 <= result.inertial_number <= 1e-1:
        assert any("dense-flow range" in w for w in result.warnings)
