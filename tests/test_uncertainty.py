"""Ranges in scenarios, Monte Carlo over the vectorised engine, bands, shares and drivers."""

import copy
import csv
import dataclasses
import io
import json
import math
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest
from click.testing import CliRunner

import granudisp.pipeline as pipeline
import granudisp.uncertainty as uncertainty_module
from granudisp import estimate, scenario_from_dict
from granudisp.cli import main
from granudisp.scenario import ScenarioError, load_scenario, load_uncertain_scenario, uncertain_scenario_from_dict
from granudisp.uncertainty import CSV_COLUMNS, Distribution, quantiles, run_uncertainty, sample_columns, spearman

ROOT = Path(__file__).resolve().parents[1]
UNCERTAIN_LANDSLIDE = ROOT / "scenarios" / "uncertain" / "landslide.toml"

BASE = {
    "name": "test slide",
    "material": {"d": "10 cm", "chi": 0.04},
    "flow": {"h": "1 m", "mean_speed": "10 m/s", "length": "20 km", "profile": {"shape": "bagnold"}},
    "diffusivity": {"model": "savage-dai"},
}
Z05 = -1.6448536269514722  # standard normal 5 % quantile


def with_fields(**paths):
    """BASE with fields replaced, by dotted path: with_fields(**{"material.d": {...}})."""
    data = copy.deepcopy(BASE)
    for path, value in paths.items():
        *parents, key = path.split(".")
        node = data
        for part in parents:
            node = node.setdefault(part, {})
        if value is None:
            node.pop(key, None)
        else:
            node[key] = value
    return data


def uncertain(**paths):
    return uncertain_scenario_from_dict(with_fields(**paths))


LOG_D = {"dist": "loguniform", "low": "1 cm", "high": "10 cm"}


@pytest.fixture(autouse=True)
def few_position_samples(monkeypatch):
    """The 5/95 % positions cost up to seconds a sample (the distribution before mixing at large
    Pe); the tests that are about them ask for their subsample explicitly, the others (and the
    CLI tests, through the default) use a handful."""
    monkeypatch.setattr(uncertainty_module, "POSITION_SAMPLES", 6)


# ------------------------------------------------------------------------------ schema
def test_each_distribution_gives_its_median_as_the_central_value():
    cases = {
        "material.d": (LOG_D, math.sqrt(0.01 * 0.1)),
        "material.chi": ({"dist": "uniform", "low": 0.02, "high": 0.06}, 0.04),
        "flow.h": ({"dist": "normal", "mean": "2 ft", "sd": "1 in"}, 0.6096),
        "flow.length": ({"dist": "lognormal", "median": "20 km", "gsd": 2}, 20000.0),
    }
    u = uncertain(**{path: spec for path, (spec, _) in cases.items()})
    assert set(u.ranges) == {"d", "chi", "h", "length"}
    for (path, (_, median)), attribute in zip(cases.items(), ("d", "chi", "h", "length")):
        # medians in closed form; sqrt and unit factors cost an ulp or two
        assert getattr(u.scene, attribute) == pytest.approx(median, rel=1e-15)
        assert u.ranges[attribute].field == path


def test_plain_load_uses_the_median_and_says_so():
    scene = scenario_from_dict(with_fields(**{"material.d": LOG_D}))
    assert scene.d == pytest.approx(math.sqrt(1e-3), rel=1e-15)
    assert any("ranges" in note and "median" in note and "material.d = 3.162 cm" in note for note in scene.notes)
    # the estimate is exactly the estimate of the same scene with the value at the median
    fixed = scenario_from_dict(with_fields(**{"material.d": f"{scene.d!r} m"}))
    assert estimate(scene).D_eff == estimate(fixed).D_eff
    assert load_scenario(UNCERTAIN_LANDSLIDE).notes


def test_scenario_without_ranges_is_unchanged():
    u = uncertain()
    assert u.ranges == {} and u.at_median() is u.scene
    assert u.scene == scenario_from_dict(BASE)


def test_ranges_for_dimensionless_and_angle_fields():
    data = with_fields(**{
        "flow.mean_speed": None, "flow.incline": {"dist": "normal", "mean": "24 deg", "sd": "0.5 deg"},
        "material.phi": {"dist": "uniform", "low": 0.55, "high": 0.62}, "material.d": "0.5 mm",
        "flow.h": "1 cm", "flow.length": "1 m",
        "rheology": {"I0": {"dist": "lognormal", "median": 0.279, "gsd": 1.2}, "theta0": "20.9 deg",
                     "theta2": "32.76 deg"}})
    u = uncertain_scenario_from_dict(data)
    assert set(u.ranges) == {"incline", "phi", "I0"}
    assert u.scene.incline == pytest.approx(math.radians(24), rel=1e-15)
    assert u.ranges["incline"].median_text() == "24 deg"
    result = run_uncertainty(u, 2000, seed=3)
    # 24 deg ± 0.5 deg stays inside (20.9, 32.76) deg for all but ~1e-9 of the samples
    assert result.invalid == 0
    assert result.band("D_eff").p05 < result.band("D_eff").median < result.band("D_eff").p95


def test_a_surface_release_stays_at_the_surface_of_every_sampled_depth():
    # The surface release was the central depth's height (z0 = h_median): the samples shallower
    # than it fell "outside the layer" (49 % of them left out as invalid, the band biased) and
    # the deeper ones were released below their surface. z0 = inf now: at each sample's surface.
    u = uncertain(**{"flow.h": {"dist": "uniform", "low": "0.5 m", "high": "1 m"}, "flow.release": "surface"})
    result = run_uncertainty(u, 200, seed=1)
    assert result.invalid == 0
    columns = sample_columns(u, 200, 1)
    assert np.all(np.isposinf(columns.numeric["release_z"]))
    one = float(columns.numeric["h"][0])
    at_surface = estimate(scenario_from_dict(with_fields(**{"flow.h": f"{one!r} m", "flow.release": "surface"})),
                          distribution=False)
    at_height = estimate(scenario_from_dict(with_fields(**{"flow.h": f"{one!r} m", "flow.release": f"{one!r} m"})),
                         distribution=False)
    assert at_surface.sigma_moments == at_height.sigma_moments


@pytest.mark.parametrize("spec, field, words", [
    ({"low": "1 cm", "high": "2 cm"}, "material.d.dist", "missing"),
    ({"dist": "beta", "low": "1 cm"}, "material.d.dist", "'beta' is not allowed"),
    ({"dist": "uniform", "low": "1 cm", "hihg": "2 cm"}, "material.d.hihg", "unknown key"),
    ({"dist": "uniform", "low": "1 cm"}, "material.d.high", "missing"),
    ({"dist": "uniform", "low": "1 cm", "high": "2 cm", "sd": "1 cm"}, "material.d.sd", "not used by dist"),
    ({"dist": "uniform", "low": "1", "high": "2 cm"}, "material.d.low", "has no unit"),
    ({"dist": "uniform", "low": "1 cm", "high": "2 s"}, "material.d.high", "expected a length"),
    ({"dist": "uniform", "low": "3 cm", "high": "2 cm"}, "material.d.high", "expected low < high"),
    ({"dist": "loguniform", "low": "0 cm", "high": "2 cm"}, "material.d.low", "not positive"),
    ({"dist": "normal", "mean": "1 cm", "sd": "-1 cm"}, "material.d.sd", "not positive"),
    ({"dist": "lognormal", "median": "1 cm", "gsd": 1}, "material.d.gsd", "not above 1"),
    ({"dist": "lognormal", "median": "1 cm", "gsd": "2"}, "material.d.gsd", "not a finite number"),
    ({"dist": "uniform", "low": "-3 cm", "high": "1 cm"}, "material.d", "at the median of its range"),
])
def test_bad_ranges_are_one_line_naming_the_key(spec, field, words):
    with pytest.raises(ScenarioError) as info:
        uncertain(**{"material.d": spec})
    assert info.value.field == field and words in info.value.message, str(info.value)
    assert "\n" not in str(info.value)


def test_dimensionless_range_refuses_a_unit_string():
    with pytest.raises(ScenarioError) as info:
        uncertain(**{"material.chi": {"dist": "uniform", "low": "0.01 m", "high": 0.05}})
    assert info.value.field == "material.chi.low" and "has a unit, but the field is a plain number" in info.value.message


def test_range_on_a_table_profile_depth_is_refused():
    data = {"material": {"d": "1 mm"}, "flow": {"h": {"dist": "uniform", "low": "1 cm", "high": "3 cm"},
                                                "length": "2 m",
                                                "profile": {"shape": "table", "file": "profiles/dem_bagnold.csv"}},
            "diffusivity": {"model": "table"}}
    with pytest.raises(ScenarioError) as info:
        uncertain_scenario_from_dict(data, base_dir=ROOT / "scenarios")
    assert info.value.field == "flow.h" and "profile table" in info.value.message


def test_alpha_range_needs_shape_power():
    with pytest.raises(ScenarioError) as info:
        uncertain(**{"flow.profile.alpha": {"dist": "uniform", "low": 1.0, "high": 2.0}})
    assert info.value.field == "flow.profile.alpha"
    u = uncertain(**{"flow.profile": {"shape": "power", "alpha": {"dist": "uniform", "low": 1.0, "high": 2.0}}})
    assert u.scene.alpha == 1.5


def test_the_callers_dict_is_not_modified():
    data = with_fields(**{"material.d": LOG_D})
    before = copy.deepcopy(data)
    uncertain_scenario_from_dict(data)
    assert data == before


# ----------------------------------------------------------------------- distributions
@pytest.mark.parametrize("dist, quantile", [
    (Distribution("x", "uniform", 2.0, 5.0), lambda q: 2.0 + 3.0 * q),
    (Distribution("x", "loguniform", 1e-3, 1e1), lambda q: 1e-3 * 1e4**q),
    (Distribution("x", "normal", 3.0, 0.5), lambda q: 3.0 + 0.5 * {0.05: Z05, 0.5: 0.0, 0.95: -Z05}[q]),
    (Distribution("x", "lognormal", 2.0, 3.0), lambda q: 2.0 * 3.0 ** {0.05: Z05, 0.5: 0.0, 0.95: -Z05}[q]),
])
def test_samples_follow_their_distribution(dist, quantile):
    n = 40_000
    x = dist.sample(np.random.default_rng(12), n)
    for q in (0.05, 0.5, 0.95):
        # The empirical CDF at the exact quantile is binomial(n, q)/n: 5 standard deviations
        # (a false alarm about once in 3 million runs; fixed seed, so deterministic anyway).
        assert abs(np.mean(x <= quantile(q)) - q) < 5 * math.sqrt(q * (1 - q) / n)
    assert dist.median == pytest.approx(quantile(0.5), rel=1e-15)


def test_quantiles_match_numpy_and_handle_infinity():
    x = np.random.default_rng(0).lognormal(size=1000)  # positions 49.95, 499.5, 949.05: interpolated
    # same interpolation rule as numpy's default; numpy's lerp differs in the last bit at most
    assert quantiles(x, (0.05, 0.5, 0.95)) == pytest.approx(np.quantile(x, (0.05, 0.5, 0.95)), rel=1e-15)
    y = np.r_[np.arange(10.0), np.full(10, np.inf)]
    low, mid, high = quantiles(y, (0.05, 0.5, 0.95))
    assert low == pytest.approx(0.95, rel=1e-15)  # position 0.05 * 19 = 0.95 between 0 and 1
    assert mid == high == math.inf  # positions 9.5 and 18.05 reach the infinite values: inf, not nan
    assert np.isnan(quantiles(np.array([]), 0.5)).all()


def test_spearman_is_none_for_a_sample_that_does_not_vary():
    rng = np.random.default_rng(5)
    x = rng.integers(0, 20, 500).astype(float)  # many ties
    y = x**2 + rng.normal(size=500) * 30
    assert spearman(x, np.ones(500)) is None and spearman(np.ones(500), y) is None and spearman(x[:1], y[:1]) is None
    # a monotone transform keeps the ranks: rho = 1 exactly up to rounding of the rank sums
    assert spearman(x, np.exp(x)) == pytest.approx(1.0, abs=1e-14)
    assert 0.5 < spearman(x, y) < 1.0


# -------------------------------------------------------------------------- monte carlo
def test_a_single_monotone_input_gives_its_order_statistics_exactly():
    # D_eff = D_mean (1 + f Pe^2) falls with d here (Pe^2 f >> 1). With n = 10001 the 5, 50 and 95 %
    # positions (500, 5000, 9500) are whole, so the bands are order statistics: exactly the
    # estimate at the matching d (the columns are the same arithmetic as a single scene).
    u = uncertain(**{"material.d": LOG_D})
    result = run_uncertainty(u, 10_001, seed=7)
    d = np.sort(result.draws["inputs"]["material.d"])
    for band_value, d_value in ((result.band("D_eff").median, d[5000]), (result.band("D_eff").p05, d[9500]),
                                (result.band("D_eff").p95, d[500])):
        scene = dataclasses.replace(u.scene, d=float(d_value))
        assert band_value == estimate(scene).D_eff
    assert result.sensitivity["D_eff"]["material.d"] == pytest.approx(-1.0, abs=1e-12)
    assert result.sensitivity["time_ratio"]["material.d"] == pytest.approx(1.0, abs=1e-12)
    assert result.drivers("D_eff") == [("material.d", result.sensitivity["D_eff"]["material.d"])]


def test_same_seed_same_numbers_and_each_field_has_its_own_stream():
    u = uncertain(**{"material.d": LOG_D})
    a, b = run_uncertainty(u, 500, seed=11), run_uncertainty(u, 500, seed=11)
    assert a.bands == b.bands and a.regime_shares == b.regime_shares
    assert run_uncertainty(u, 500, seed=12).bands != a.bands
    both = uncertain(**{"material.d": LOG_D, "material.chi": {"dist": "uniform", "low": 0.01, "high": 0.05}})
    c = run_uncertainty(both, 500, seed=11)
    assert np.array_equal(c.draws["inputs"]["material.d"], a.draws["inputs"]["material.d"])


def test_the_input_that_spreads_most_drives_most():
    # d over a decade enters D_eff as ~d^-2; chi over +-10 % as ~chi^-1: d must lead.
    u = uncertain(**{"material.d": LOG_D, "material.chi": {"dist": "uniform", "low": 0.036, "high": 0.044}})
    result = run_uncertainty(u, 4000, seed=2)
    drivers = result.drivers("D_eff")
    assert [f for f, _ in drivers] == ["material.d", "material.chi"]
    assert drivers[0][1] < -0.95 and -0.3 < drivers[1][1] < 0


def test_regime_shares_add_up_and_match_the_draws():
    # t_adv/t_diff goes as d^2: from ~2e-3 (d = 1 mm) to ~2e3 (d = 1 m), so all three regimes
    # appear whether the regime is judged on h^2/D0 or on the true mixing time (a few times shorter)
    u = uncertain(**{"material.d": {"dist": "loguniform", "low": "1 mm", "high": "1 m"}})
    result = run_uncertainty(u, 3000, seed=4)
    shares = result.regime_shares
    assert sum(shares.values()) == pytest.approx(1.0, abs=1e-15)
    regime = result.draws["outputs"]["regime"]
    for name in ("taylor", "marginal", "pre-asymptotic"):
        assert shares[name] == np.count_nonzero(regime == name) / 3000
    assert all(shares[name] > 0 for name in ("taylor", "marginal", "pre-asymptotic"))


def test_invalid_samples_are_counted_not_dropped_silently_or_clipped():
    u = uncertain(**{"flow.h": {"dist": "normal", "mean": "0.3 m", "sd": "0.2 m"}})
    n = 5000
    result = run_uncertainty(u, n, seed=9)
    h = result.draws["inputs"]["flow.h"]
    negative = int(np.count_nonzero(h <= 0))
    # P(h <= 0) = Phi(-1.5) = 6.7 %: a few hundred of 5000
    assert 200 < negative < 470
    assert result.invalid == negative and result.invalid_reasons == {"flow.h": negative}
    assert "not positive" in result.invalid_examples["flow.h"]
    assert result.regime_shares["invalid"] == negative / n
    assert any(f"{negative} of {n} samples" in w for w in result.warnings)
    # the band is over the valid samples only, and the draws are kept as drawn (no clipping)
    valid = result.draws["valid"]
    assert np.array_equal(valid, h > 0)
    assert result.band("D_eff").median == quantiles(result.draws["outputs"]["D_eff"][valid], 0.5)[0]
    assert h.min() < 0


def test_infinite_dispersivity_samples_stay_infinite():
    u = uncertain(**{"flow.profile": {"shape": "power", "alpha": {"dist": "uniform", "low": 3.0, "high": 5.0}}})
    result = run_uncertainty(u, 2000, seed=1)
    infinite = np.count_nonzero(result.draws["inputs"]["flow.profile.alpha"] >= 4)
    assert 800 < infinite < 1200  # half of the alphas, binomial sd 22
    assert result.band("D_eff").p95 == math.inf and math.isfinite(result.band("D_eff").p05)
    assert any("infinite" in w for w in result.warnings)
    assert result.sensitivity["D_eff"]["flow.profile.alpha"] > 0.9


def test_without_a_length_there_are_no_runout_bands_or_shares():
    u = uncertain(**{"flow.length": None, "material.d": LOG_D})
    result = run_uncertainty(u, 200, seed=1)
    assert result.band("sigma_runout").median is None and result.band("time_ratio").p95 is None
    assert result.regime_shares == {"taylor": None, "marginal": None, "pre-asymptotic": None, "invalid": 0.0}
    assert "sigma_runout" not in result.sensitivity


def test_method_errors_are_raised_before_sampling():
    u = uncertain(**{"material.chi": None, "diffusivity": {"model": "hwang-hogg", "base": "1e-6 m^2/s",
                                                           "K": {"dist": "uniform", "low": "1 ms", "high": "5 ms"}}})
    with pytest.raises(pipeline.EstimateError):
        run_uncertainty(u, 100, seed=1, method="closed")
    result = run_uncertainty(u, 100, seed=1)  # quadrature rows, vectorised too
    assert result.invalid == 0 and result.band("D_eff").median > 0


def test_one_vectorised_run_not_a_loop_over_scenes(monkeypatch):
    calls = []
    real_run = pipeline.run
    monkeypatch.setattr(pipeline, "run", lambda columns, *a, **k: calls.append(len(columns)) or real_run(columns, *a, **k))
    monkeypatch.setattr(pipeline, "estimate", lambda *a, **k: pytest.fail("estimate() called per sample"))
    run_uncertainty(uncertain(**{"material.d": LOG_D}), 3000, seed=1)
    assert calls == [3000]


def test_sample_columns_repeat_the_central_scene():
    u = uncertain(**{"material.d": LOG_D})
    columns = sample_columns(u, 10, seed=0)
    assert len(columns) == 10 and (columns.numeric["h"] == 1.0).all() and (columns.profile == "bagnold").all()
    assert len(np.unique(columns.numeric["d"])) == 10


# --------------------------------------------------------------------------------- CLI
def invoke(*args):
    return CliRunner().invoke(main, list(args), catch_exceptions=False)


def test_cli_csv_layout():
    result = invoke("estimate", str(UNCERTAIN_LANDSLIDE), "--samples", "2000", "--seed", "1", "--format", "csv")
    assert result.exit_code == 0, result.output
    rows = list(csv.reader(io.StringIO(result.stdout)))
    assert tuple(rows[0]) == CSV_COLUMNS
    assert [r[0] for r in rows[1:]] == ["D_eff", "sigma_runout", "time_ratio", "sigma_moments", "x_p05", "x_p95",
                                        "share:taylor", "share:marginal", "share:pre-asymptotic", "share:invalid"]
    assert [r[1] for r in rows[1:7]] == ["m^2/s", "m", "1", "m", "m", "m"]
    for r in rows[1:7]:
        assert float(r[3]) < float(r[2]) < float(r[4])
    shares = [float(r[2]) for r in rows[7:]]
    assert sum(shares) == pytest.approx(1.0, abs=1e-12) and all(r[3] == r[4] == "" for r in rows[7:])
    again = invoke("estimate", str(UNCERTAIN_LANDSLIDE), "--samples", "2000", "--seed", "1", "--format", "csv")
    assert again.stdout == result.stdout
    # the CSV has no place for the warnings: they go to standard error, one line each, as the JSON's
    data = json.loads(invoke("estimate", str(UNCERTAIN_LANDSLIDE), "--samples", "2000", "--seed", "1",
                             "--format", "json").stdout)[0]
    assert data["warnings"] and result.stderr.splitlines() == [
        f"warning: {UNCERTAIN_LANDSLIDE}: {w}" for w in data["warnings"]]


def test_cli_json_and_table():
    result = invoke("estimate", str(UNCERTAIN_LANDSLIDE), "--samples", "1000", "--seed", "3", "--format", "json")
    listed = json.loads(result.stdout)
    assert isinstance(listed, list) and len(listed) == 1  # always a list, as without samples
    (data,) = listed
    assert data["samples"] == 1000 and data["seed"] == 3
    assert list(data["quantities"]) == ["D_eff", "sigma_runout", "time_ratio", "sigma_moments", "x_p05", "x_p95"]
    assert data["quantities"]["x_p05"]["subsample"] == 6  # the fixture's subsample
    low, high = data["quantities"]["x_p95"]["p95_interval"]
    assert low <= data["quantities"]["x_p95"]["p95"] <= high
    assert 0.0 <= data["quantities"]["sigma_runout"]["impossible_share"] <= 1.0
    assert data["inputs"]["material.d"] == {"dist": "loguniform", "low": "1 cm", "high": "30 cm",
                                            "median_si": pytest.approx(math.sqrt(0.01 * 0.3), rel=1e-15)}
    assert data["inputs"]["material.chi"]["low"] == 0.01  # a dimensionless parameter stays a number
    assert data["sensitivity"]["D_eff"]["material.d"] < -0.8
    table = invoke("estimate", str(UNCERTAIN_LANDSLIDE), "--samples", "1000", "--seed", "3")
    assert table.exit_code == 0
    for words in ("1000 samples, seed 3", "Regime of the samples", "What drives the spread", "material.d"):
        assert words in table.stdout


def test_cli_plain_estimate_of_ranges_uses_medians_and_notes_it():
    result = invoke("estimate", str(UNCERTAIN_LANDSLIDE), "--format", "csv")
    assert result.exit_code == 0
    assert "estimated at their medians" in result.stderr and "--samples" in result.stderr
    assert len(result.stdout.splitlines()) == 2


def test_cli_seed_is_reported_when_not_given():
    result = invoke("estimate", str(UNCERTAIN_LANDSLIDE), "--samples", "100", "--format", "json")
    seed = json.loads(result.stdout)[0]["seed"]
    again = invoke("estimate", str(UNCERTAIN_LANDSLIDE), "--samples", "100", "--format", "json", "--seed", str(seed))
    assert json.loads(again.stdout)[0]["quantities"] == json.loads(result.stdout)[0]["quantities"]


@pytest.mark.parametrize("args, words", [
    (["--seed", "1"], "--samples"),
    (["--samples", "100", "--check"], "--check"),
    (["--samples", "1"], "--samples"),
    (["--samples", "100", "--format", "csv", str(UNCERTAIN_LANDSLIDE)], "one scenario file"),
])
def test_cli_option_errors_exit_2(args, words):
    result = invoke("estimate", str(UNCERTAIN_LANDSLIDE), *args)
    assert result.exit_code == 2 and words in result.output


def test_cli_bad_range_is_one_line(tmp_path):
    path = tmp_path / "bad.toml"
    path.write_text(UNCERTAIN_LANDSLIDE.read_text().replace('dist = "loguniform", low = "1 cm"',
                                                            'dist = "loguniform", low = "1"'))
    result = invoke("estimate", str(path), "--samples", "100")
    assert result.exit_code == 2 and result.stdout == ""
    assert result.stderr.strip() == f"error: {path}: material.d.low: '1' has no unit (expected a length, e.g. \"1 m\")"


def test_cli_no_valid_sample_is_an_error(tmp_path):
    # h ~ Normal(-1 m, 0.1 m) has its median invalid: refused at loading, before any sampling.
    path = tmp_path / "neg.toml"
    path.write_text(UNCERTAIN_LANDSLIDE.read_text().replace('h = { dist = "uniform", low = "0.5 m", high = "1 m" }',
                                                            'h = { dist = "normal", mean = "-1 m", sd = "0.1 m" }'))
    result = invoke("estimate", str(path), "--samples", "100")
    assert result.exit_code == 2 and "flow.h" in result.stderr and "median of its range" in result.stderr
    # a valid median whose samples all fail: few samples, a wide normal, a seed where both fail
    path.write_text(UNCERTAIN_LANDSLIDE.read_text().replace('h = { dist = "uniform", low = "0.5 m", high = "1 m" }',
                                                            'h = { dist = "normal", mean = "0.01 m", sd = "10 m" }'))
    u = load_uncertain_scenario(path)
    seed = next(s for s in range(1000) if (sample_columns(u, 2, s).numeric["h"] <= 0).all())
    result = invoke("estimate", str(path), "--samples", "2", "--seed", str(seed), "--format", "csv")
    assert result.exit_code == 2 and "none of the 2 samples is valid" in result.stderr


def test_sampling_imports_scipy_stats_only_when_run_and_never_matplotlib():
    """--samples is an application: it may import scipy.stats (distributions, spearmanr), lazily;
    loading the scenario (the median estimate) must not (tests/test_imports.py), nor matplotlib."""
    code = ("import sys\n"
            "from granudisp.cli import main\n"
            "import granudisp.uncertainty\n"
            "print('BEFORE', 'scipy.stats' in sys.modules)\n"
            f"try:\n    main(['estimate', {str(UNCERTAIN_LANDSLIDE)!r}, '--samples', '500', '--seed', '1'])\n"
            "except SystemExit as stop:\n    assert stop.code == 0, stop.code\n"
            "print('IMPORTED', sorted(m for m in sys.modules if m.split('.')[0] == 'matplotlib'))\n")
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True).stdout
    assert "BEFORE False" in out
    assert out.strip().splitlines()[-1] == "IMPORTED []"


# ------------------------------------------------- the spread at the runout, true at every time
ROCK_AVALANCHE = {"material.d": {"dist": "loguniform", "low": "5 cm", "high": "50 cm"},
                  "flow.h": "5 m", "flow.mean_speed": "30 m/s", "flow.length": "8 km"}


def test_sigma_moments_band_is_the_engines_moments_and_never_exceeds_what_the_flow_can_reach():
    # A rock avalanche 5 m deep at 30 m/s over 8 km (the case of the issue): Taylor's width is far
    # beyond what a Bagnold flow can spread in t_adv for the coarse grains, the moments' is not.
    u = uncertain(**ROCK_AVALANCHE)
    result = run_uncertainty(u, 400, seed=3, position_samples=0)
    out, valid = result.draws["outputs"], result.draws["valid"]
    band = result.band("sigma_moments")
    assert (band.median, band.p05, band.p95) == tuple(quantiles(out.sigma_moments[valid], (0.5, 0.05, 0.95))[[0, 1, 2]])
    # one sample against a single estimate of the same scene (the same engine, one row)
    i = int(np.flatnonzero(valid)[0])
    single = estimate(dataclasses.replace(u.scene, d=float(result.draws["inputs"]["material.d"][i])))
    assert out.sigma_moments[i] == pytest.approx(single.sigma_moments, rel=1e-12)
    # the tracer lies between the bed (x = 0) and the surface travel 5/3 l (paper Eq. 16), so its
    # standard deviation is at most half of that reach; axial diffusion adds sqrt(2 D t) ~ 0.1 % here
    reach = 5.0 / 3.0 * 8000.0
    assert band.p95 < 0.5 * reach * 1.01
    taylor = result.band("sigma_runout")
    assert taylor.p95 > 0.5 * reach  # Taylor's band reaches the impossible
    largest = np.sqrt((0.5 * reach) ** 2 + 2.0 * out.D_mean[valid] * out.t_advection[valid])  # + axial diffusion
    impossible = np.count_nonzero(out.sigma_runout[valid] > largest)
    assert impossible > 0 and taylor.impossible_share == impossible / np.count_nonzero(valid)
    assert any("exceeds what the flow can reach" in w and f"in {impossible} of" in w for w in result.warnings)


def test_positions_in_the_taylor_regime_are_the_moments_gaussian_with_its_skew():
    # A 20 km slide with h in 0.5-1.5 m: t_adv/t_mix from ~40 to ~400, so the distribution is
    # Gaussian up to its skewness g: x_q = l + sigma (z_q + g (z_q^2 - 1)/6) (Cornish-Fisher) to
    # the excess-kurtosis term kappa (z^3 - 3 z)/24 ~ 0.02 kappa sigma with kappa ~ t_mix/t_adv:
    # 1e-2 sigma is loose for that and for the CDF tolerance (1e-3 of the mass ~ 3e-3 sigma).
    u = uncertain(**{"flow.h": {"dist": "uniform", "low": "0.5 m", "high": "1.5 m"}})
    result = run_uncertainty(u, 300, seed=4, position_samples=12)
    out, positions, subsample = result.draws["outputs"], result.draws["positions"], result.draws["subsample"]
    assert subsample.size == 12 and np.all(np.isfinite(positions["x_p05"][subsample]))
    off = np.setdiff1d(np.arange(300), subsample)
    assert np.all(np.isnan(positions["x_p05"][off]))  # nothing computed off the subsample
    z = -Z05
    sigma, g, ell = out.sigma_moments[subsample], out.skewness[subsample], out.length[subsample]
    assert np.all(out.mixing_ratio[subsample] > 30)
    for name, zq in (("x_p05", -z), ("x_p95", z)):
        expected = ell + sigma * (zq + g * (zq**2 - 1.0) / 6.0)
        assert np.max(np.abs(positions[name][subsample] - expected) / sigma) < 1e-2
    band = result.band("x_p05")
    assert band.subsample == 12
    assert band.median == quantiles(positions["x_p05"][subsample], 0.5)[0]
    assert band.p05_interval[0] <= band.p05 <= band.p05_interval[1]
    assert any("random subsample of 12 of the 300" in w for w in result.warnings)
    again = run_uncertainty(u, 300, seed=4, position_samples=12)  # the subsample follows the seed
    assert np.array_equal(again.draws["subsample"], subsample) and again.bands == result.bands


def test_positions_before_mixing_lie_between_the_bed_and_the_surface_travel():
    # the laboratory chute of the issue (h = 1 cm, l = 1 m, Pe ~ 4000 for d = 0.5 mm): tracers are
    # carried at their own speed, so the 5/95 % positions are inside [0, 5/3 l], give or take
    # the axial diffusion sqrt(2 D0 t) < 1 mm; Taylor's width there is impossible (the headline case)
    chute = {"material.d": {"dist": "uniform", "low": "0.4 mm", "high": "0.6 mm"}, "flow.h": "1 cm",
             "flow.mean_speed": "16 cm/s", "flow.length": "1 m"}
    result = run_uncertainty(uncertain(**chute), 50, seed=8, position_samples=3)
    positions, subsample = result.draws["positions"], result.draws["subsample"]
    low, high = positions["x_p05"][subsample], positions["x_p95"][subsample]
    assert np.all(low > -1e-3) and np.all(high < 5.0 / 3.0 + 1e-3) and np.all(high - low > 1.0)
    assert result.band("sigma_runout").impossible_share == 1.0
    assert result.band("sigma_moments").p95 < 0.5 * 5.0 / 3.0


def test_positions_can_be_skipped_and_the_rows_stay():
    result = run_uncertainty(uncertain(**{"material.d": LOG_D}), 50, seed=1, position_samples=0)
    assert result.band("x_p05").median is None and result.band("x_p95").p95 is None
    text = uncertainty_module.csv_text(result)
    assert "\nx_p05,m,,,\nx_p95,m,,,\n" in text
    cli = invoke("estimate", str(UNCERTAIN_LANDSLIDE), "--position-samples", "3")
    assert cli.exit_code == 2 and "only applies with --samples" in cli.stderr


def test_the_impossible_widths_on_a_peaked_table_write_its_reach_as_v_max_minus_v_min(peaked_table):
    # the fastest layer at 0.7 h, the surface at 60 % of it (tests/test_pipeline.py): the reach is
    # the table's range, and the report's formula says so, as the rows' warnings do
    table, _, _ = peaked_table
    data = {"material": {"d": "1 mm"},
            "flow": {"length": {"dist": "uniform", "low": "2 cm", "high": "4 cm"},
                     "profile": {"shape": "table", "file": str(table)}},
            "diffusivity": {"model": "table"}}
    result = run_uncertainty(uncertain_scenario_from_dict(data), 40, seed=1, position_samples=0)
    (warning,) = [w for w in result.warnings if "exceeds what the flow can reach" in w]
    assert "(√(((v_max − v_min)·t_adv/2)² + 2D̄·t_adv))" in warning


def test_positions_a_sample_cannot_carry_stay_out_of_the_bands():
    # alpha from 2.5 to 4.5 without a floor: for alpha >~ 4.2 the distribution's basis does not
    # carry the scene, and x_p05 came out near -10 km for a 20 km runout (the bed travels 0) with
    # stated errors of 5e-18 .. 2e-3. Now such samples count as not computed and say so.
    scene = uncertain_scenario_from_dict({
        "material": {"d": "10 cm", "chi": 0.04},
        "flow": {"h": "1 m", "mean_speed": "10 m/s", "length": "20 km",
                 "profile": {"shape": "power", "alpha": {"dist": "uniform", "low": 2.5, "high": 4.5}}},
        "diffusivity": {"model": "savage-dai"}})
    result = run_uncertainty(scene, 200, 5, position_samples=20)
    band = {b.name: b for b in result.bands}
    assert 15000.0 < band["x_p05"].p05 < band["x_p05"].median < 20000.0
    assert any("or not to 0.25 or better" in w for w in result.warnings)
