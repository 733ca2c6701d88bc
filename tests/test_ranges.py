"""ranges.py: the tagged union on ``dist`` (one pydantic model per distribution), its one-line
errors naming the key, the SI distributions and their scipy.stats counterparts.

The scenario-level behaviour (units of the field, the median scene, the loader's messages) is
in tests/test_uncertainty.py; here the module is driven directly with a stand-in converter.
"""

from __future__ import annotations

import math

import numpy as np
import pytest

from granudisp.ranges import DISTRIBUTIONS, RANGE_MODELS, Distribution, RangeError, parse_range

Z95 = 1.6448536269514722  # standard normal 95 % quantile


def centimetres(value):
    """A stand-in for a field's converter: "<number> cm" -> metres, anything else refused."""
    if not (isinstance(value, str) and value.endswith(" cm")):
        raise ValueError(f"{value!r} is not in cm (expected e.g. \"3 cm\")")
    return float(value[:-3]) / 100.0


def test_the_table_of_parameters_is_read_from_the_models():
    assert DISTRIBUTIONS == {"uniform": ("low", "high"), "loguniform": ("low", "high"),
                             "normal": ("mean", "sd"), "lognormal": ("median", "gsd")}
    assert list(RANGE_MODELS) == list(DISTRIBUTIONS)


@pytest.mark.parametrize("spec, first, second", [
    ({"dist": "uniform", "low": "1 cm", "high": "3 cm"}, 0.01, 0.03),
    ({"dist": "loguniform", "low": "1 cm", "high": "10 cm"}, 0.01, 0.1),
    ({"dist": "normal", "mean": "2 cm", "sd": "0.5 cm"}, 0.02, 0.005),
    ({"dist": "lognormal", "median": "2 cm", "gsd": 2}, 0.02, 2.0),  # gsd is a factor: not converted
])
def test_each_distribution_converts_its_parameters_and_keeps_the_users_words(spec, first, second):
    dist = parse_range("material.d", spec, centimetres)
    assert (dist.field, dist.dist) == ("material.d", spec["dist"])
    # one division by 100 each: a correctly rounded quotient, equal to the literal
    assert (dist.first, dist.second) == (first, second)
    assert dict(dist.given) == {k: v for k, v in spec.items() if k != "dist"}
    assert dist.describe().startswith(f"{spec['dist']} (") and all(str(v) in dist.describe() for v in spec.values())


@pytest.mark.parametrize("spec, field, words", [
    ({"low": "1 cm", "high": "2 cm"}, "x.dist", "missing (a range needs dist = uniform | loguniform"),
    ({"dist": "beta", "low": "1 cm"}, "x.dist", "'beta' is not allowed (expected uniform | loguniform"),
    # a key no distribution has, and one of another distribution, are told apart; a wrong key
    # is reported before the missing one it probably meant (sd here)
    ({"dist": "normal", "mean": "1 cm", "sdev": "1 cm"}, "x.sdev", "unknown key in a range"),
    ({"dist": "normal", "mean": "1 cm", "sd": "1 cm", "gsd": 2}, "x.gsd",
     "not used by dist = 'normal' (expected mean and sd)"),
    ({"dist": "normal", "mean": "1 cm"}, "x.sd", "missing (dist = 'normal' needs mean and sd)"),
    ({"dist": "uniform", "low": "1 m", "high": "2 cm"}, "x.low", "'1 m' is not in cm"),  # the converter's words
    ({"dist": "uniform", "low": "3 cm", "high": "2 cm"}, "x.high", "2 cm is not above low = 3 cm (expected low < high)"),
    ({"dist": "uniform", "low": "2 cm", "high": "2 cm"}, "x.high", "expected low < high"),
    ({"dist": "loguniform", "low": "-1 cm", "high": "2 cm"}, "x.low", "-1 cm is not positive (expected low > 0"),
    ({"dist": "normal", "mean": "1 cm", "sd": "0 cm"}, "x.sd", "0 cm is not positive (expected sd > 0)"),
    ({"dist": "lognormal", "median": "0 cm", "gsd": 2}, "x.median", "0 cm is not positive (expected median > 0)"),
    ({"dist": "lognormal", "median": "1 cm", "gsd": 0.5}, "x.gsd", "0.5 is not above 1"),
    ({"dist": "lognormal", "median": "1 cm", "gsd": True}, "x.gsd", "True is not a finite number"),
    ({"dist": "lognormal", "median": "1 cm", "gsd": math.inf}, "x.gsd", "inf is not a finite number"),
])
def test_a_bad_range_is_one_range_error_naming_its_key(spec, field, words):
    with pytest.raises(RangeError) as info:
        parse_range("x", spec, centimetres)
    assert info.value.field == field and words in info.value.message, str(info.value)
    assert str(info.value) == f"{field}: {info.value.message}" and "\n" not in str(info.value)
    assert isinstance(info.value, ValueError)


@pytest.mark.parametrize("dist, quantile", [
    (Distribution("x", "uniform", 2.0, 5.0), lambda z, q: 2.0 + 3.0 * q),
    (Distribution("x", "loguniform", 1e-3, 1e1), lambda z, q: 1e-3 * 1e4**q),
    (Distribution("x", "normal", 3.0, 0.5), lambda z, q: 3.0 + 0.5 * z),
    (Distribution("x", "lognormal", 2.0, 3.0), lambda z, q: 2.0 * 3.0**z),
])
def test_the_scipy_distribution_has_the_documented_parameterisation(dist, quantile):
    frozen = dist.frozen()
    for q, z in ((0.05, -Z95), (0.5, 0.0), (0.95, Z95)):
        # closed-form quantiles against scipy's ppf: a few roundings of exp/log apart
        assert frozen.ppf(q) == pytest.approx(quantile(z, q), rel=1e-13)
    # the median the single estimate uses is closed form, equal to scipy's
    assert dist.median == pytest.approx(float(frozen.median()), rel=1e-14)


def test_draws_come_from_the_callers_generator():
    dist = Distribution("x", "lognormal", 2.0, 3.0)
    a = dist.sample(np.random.default_rng(7), 1000)
    assert a.dtype == float and a.shape == (1000,) and (a > 0).all()
    assert np.array_equal(a, dist.sample(np.random.default_rng(7), 1000))
    assert not np.array_equal(a, dist.sample(np.random.default_rng(8), 1000))


def test_median_text_uses_readable_units_and_degrees():
    assert Distribution("material.d", "loguniform", 0.01, 0.1, unit="m").median_text() == "3.162 cm"
    assert Distribution("flow.incline", "normal", math.radians(24), 0.01, unit="rad").median_text() == "24 deg"
    assert Distribution("material.chi", "uniform", 0.02, 0.06).median_text() == "0.04"
