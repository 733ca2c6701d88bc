"""granudisp fit: synthetic measurements from the engine with a known parameter and noise.

Coverage: a 95 % interval must contain the true value in about 95 % of repeated noisy data
sets. With n seeds the count covered is Binomial(n, 0.95) if the interval is right; we accept
at least 34 of 40 on spread data (P(X <= 33) = 0.34 % for a correct interval, so a false
alarm is rare, while an interval of 80 % coverage fails it with probability 0.93) and at least
8 of 10 on profile data (P(X <= 7) = 1.2 %). A breakthrough curve costs ~0.3-1 s an engine
evaluation, so its recovery is checked on fixed seeds.
"""

from __future__ import annotations

import dataclasses
import json

import numpy as np
import pytest
from click.testing import CliRunner

from granudisp import estimate, fit as F
from granudisp.cli import main
from granudisp.scenario import load_scenario, scenario_from_dict

CHI = 0.04


@pytest.fixture(scope="module")
def lab(scenarios_dir):
    """The 10 m laboratory chute (Savage–Dai, Bagnold, Pe = 4000, marginal at the runout)."""
    return load_scenario(scenarios_dir / "lab_chute.toml")


@pytest.fixture(scope="module")
def coarse(lab):
    """The same chute with 2 mm grains: Pe = 250, a cheaper series for curve fits."""
    return dataclasses.replace(lab, d=2e-3)


def _chi():
    return [F.Parameter("material.chi", "chi", CHI / 1e3, CHI * 1e3)]


def _sigma_data(scene, seed, stations=np.linspace(2.0, 60.0, 10), noise=0.02):
    truth = F.sigma_model(scene, _chi(), [[CHI]], stations)[0]
    rng = np.random.default_rng(seed)
    y = truth + noise * truth.max() * rng.standard_normal(truth.size)
    return F.Data("sigma", stations, y, "x", "sigma", "m")


def test_spread_coverage_40_seeds(lab):
    start = dataclasses.replace(lab, chi=0.1)  # a start 2.5x off: the scan must find the basin
    covered = 0
    for seed in range(40):
        result = F.fit(start, _sigma_data(lab, seed), ["material.chi"])
        p = result.parameters[0]
        assert p.ci_low < p.value < p.ci_high
        covered += p.ci_low <= CHI <= p.ci_high
    assert 34 <= covered <= 40, covered


def test_profile_coverage_10_seeds(coarse):
    time = 5.0  # s: half the advection time, t_adv/t_mix ~ 0.8 there
    x = np.linspace(3.0, 8.0, 80)
    truth = F.profile_model(coarse, _chi(), [CHI], x, time)
    assert truth.max() > 0
    covered = 0
    for seed in range(10):
        rng = np.random.default_rng(100 + seed)
        y = 7.0 * truth + 0.03 * 7.0 * truth.max() * rng.standard_normal(x.size)  # any scale: amplitude 7
        result = F.fit(coarse, F.Data("profile", x, y, "x", "c", ""), ["material.chi"], time=time)
        p = result.parameters[0]
        # the amplitude is fitted too: 3 % noise on 80 points pins it to ~1 %; 5 % is generous
        assert result.amplitude == pytest.approx(7.0, rel=0.05)
        covered += p.ci_low <= CHI <= p.ci_high
    assert covered >= 8, covered


def test_rtd_curve_recovered_within_interval(coarse):
    from granudisp.pipeline import estimate
    from granudisp.transverse import residence_curve

    result = estimate(coarse, distribution=False)
    t, E, _, _ = residence_curve(coarse, result, points=200)
    # station_flux is the same series as residence_time at given times: at the residence-time
    # curve's tolerance (RTD_TOL, 1e-7 of F) the same curve to 1e-5 of its peak; at the fit's
    # CURVE_TOL (1e-4 of F) to 1e-3 of it (E is F's derivative: a window of ~1/10 of the curve
    # turns an F error into ten times that of E's peak), a tenth of the 2 % noise below
    sc = F._scales(coarse, _chi(), [CHI])
    scale = sc.h**2 / sc.D0
    from granudisp.physics import distribution

    E_same = distribution.station_flux(sc.layer, sc.Pe, coarse.length / sc.h, t / scale) / scale
    assert np.max(np.abs(E_same - E)) < 1e-5 * E.max()
    E_fit = F.station_flux(sc.layer, sc.Pe, coarse.length / sc.h, t / scale) / scale
    assert np.max(np.abs(E_fit - E)) < 1e-3 * E.max()
    rng = np.random.default_rng(3)
    y = 50.0 * (E + 0.02 * E.max() * rng.standard_normal(E.size))
    fitted = F.fit(dataclasses.replace(coarse, chi=0.06), F.Data("rtd", t, y, "t", "c", ""), ["material.chi"])
    p = fitted.parameters[0]
    assert p.ci_low <= CHI <= p.ci_high
    assert p.ci_high / p.ci_low < 1.2  # 2 % noise on 200 points: the interval is a few per cent wide
    assert "profile likelihood" in fitted.interval_method
    assert fitted.warnings == ()


def test_pure_shear_spreads_warn_that_chi_does_not_matter(lab):
    # stations at t = 0.02-0.2 s, t_mix = 6.2 s: the spread is v(z) t across the depth
    data = _sigma_data(lab, 0, stations=np.linspace(0.02, 0.2, 8), noise=0.01)
    result = F.fit(lab, data, ["material.chi"])
    text = " ".join(result.warnings)
    assert "barely depend" in text and "pre-asymptotic" in text
    assert "flat" in text  # and the interval runs to a bound of the search range


def test_two_parameters_by_jacobian(lab):
    stations = np.linspace(2.0, 60.0, 16)
    parameters = [F.Parameter("material.chi", "chi", 1e-3, 1.0), F.Parameter("flow.profile.alpha", "alpha", 0.3, 3.0)]
    truth = F.sigma_model(lab, parameters, [[CHI, 1.5]], stations)[0]
    y = truth * (1 + 0.005 * np.random.default_rng(5).standard_normal(truth.size))
    result = F.fit(lab, F.Data("sigma", stations, y, "x", "sigma", "m"),
                   ["material.chi=1e-3:1", "flow.profile.alpha=0.3:3"])
    assert "Jacobian" in result.interval_method
    for p, true in zip(result.parameters, (CHI, 1.5)):
        assert p.ci_low <= true <= p.ci_high, (p, true)
    assert result.scene.profile == "power"


def test_parameter_and_data_errors(lab, tmp_path):
    with pytest.raises(F.FitError, match="does not use it"):
        F.parse_parameter("diffusivity.value", lab)
    with pytest.raises(F.FitError, match="not a fittable"):
        F.parse_parameter("flow.h", lab)
    with pytest.raises(F.FitError, match="LOW < HIGH"):
        F.parse_parameter("material.chi=1:0.1", lab)
    bad = tmp_path / "bad.csv"
    bad.write_text("time [s],E [1/s]\n1,2\n2,3\n3,4\n")
    with pytest.raises(F.FitError, match="none of the data kinds"):
        F.read_data(bad)
    bad.write_text("t [m],E [1/s]\n1,2\n2,3\n3,4\n")
    with pytest.raises(F.FitError, match="column 't'"):
        F.read_data(bad)
    good = tmp_path / "p.csv"
    good.write_text("x [cm],c\n1,2\n2,3\n3,4\n")
    data = F.read_data(good)
    assert data.kind == "profile" and data.x.tolist() == [0.01, 0.02, 0.03]
    with pytest.raises(F.FitError, match="--time"):
        F.fit(lab, data, ["material.chi"])


def test_cli_formats(lab, tmp_path, scenarios_dir):
    data = _sigma_data(lab, 1)
    path = tmp_path / "spreads.csv"
    rows = "".join(f"{a!r},{b * 1e3!r}\n" for a, b in zip(data.x.tolist(), data.y.tolist()))
    path.write_text("x [m],sigma [mm]\n" + rows)
    scenario = str(scenarios_dir / "lab_chute.toml")
    runner = CliRunner()
    csv_run = runner.invoke(main, ["fit", scenario, str(path), "--parameter", "material.chi", "--format", "csv",
                                   "--curve", str(tmp_path / "curve.csv")], catch_exceptions=False)
    assert csv_run.exit_code == 0, csv_run.output
    lines = csv_run.output.splitlines()
    assert lines[0] == "parameter,value,ci_low,ci_high,unit"
    name, value, low, high, unit = lines[1].split(",")
    assert name == "material.chi" and unit == "" and float(low) <= CHI <= float(high)
    curve = (tmp_path / "curve.csv").read_text().splitlines()
    assert curve[0] == "x [m],sigma [m],fitted [m],residual [m]" and len(curve) == 11
    js = runner.invoke(main, ["fit", scenario, str(path), "--parameter", "material.chi", "--format", "json"])
    assert js.exit_code == 0
    assert json.loads(js.output)["parameters"][0]["parameter"] == "material.chi"
    table = runner.invoke(main, ["fit", scenario, str(path), "--parameter", "material.chi"])
    assert table.exit_code == 0 and "95 % interval" in table.output
    wrong = runner.invoke(main, ["fit", scenario, str(path), "--parameter", "diffusivity.K"])
    assert wrong.exit_code == 2 and wrong.output.startswith("error: ") and len(wrong.output.splitlines()) == 1


@pytest.mark.parametrize("targets", [["--curve", "same.csv", "-o", "same.csv"], ["--curve", "-"],
                                     ["--curve", "c.csv", "--plot", "./c.csv"]])
def test_two_outputs_to_one_file_are_refused_before_the_fit(tmp_path, scenarios_dir, monkeypatch, targets):
    """--curve x.csv -o x.csv wrote the table over the curve (exit 0, the curve lost); two to
    standard output would interleave. One line, exit 2, nothing written."""
    monkeypatch.chdir(tmp_path)
    path = tmp_path / "spreads.csv"
    path.write_text("x [m],sigma [mm]\n1,2\n2,3\n")
    result = CliRunner().invoke(main, ["fit", str(scenarios_dir / "lab_chute.toml"), str(path), "--parameter",
                                       "material.chi", *targets])
    assert result.exit_code == 2 and len(result.output.splitlines()) == 1
    assert "both write to" in result.output and "expected a different file for each" in result.output
    assert sorted(p.name for p in tmp_path.iterdir()) == ["spreads.csv"]


def test_a_floor_has_every_forward_model(lab):
    """Savage–Dai with a floor (issue 9): the moments and the curves take it on the power family.
    sigma(x) at stations is the pipeline's sigma_moments there (same engine, 1e-12)."""
    floored = dataclasses.replace(lab, D_floor=1e-5)
    stations = np.array([2.0, 5.0, 10.0])
    sigma = np.ravel(F.sigma_model(floored, [], [], stations))
    for x, s in zip(stations, sigma):
        assert s == pytest.approx(estimate(dataclasses.replace(floored, length=float(x)),
                                           distribution=False).sigma_moments, rel=1e-12)
    # the curves take the floor on the power family (issue 9's floor in the distribution): a
    # residence-time model exists, finite, zero before the front, a unit-area flux after
    result = estimate(floored, distribution=False)
    times = np.linspace(0.02, 6.0, 600) * result.t_advection
    E = F.rtd_model(floored, [], [], times)
    assert np.all(np.isfinite(E)) and E[0] == 0.0
    assert np.sum(E) * (times[1] - times[0]) == pytest.approx(1.0, abs=1e-3)


def test_the_quadratic_edge_is_the_profile_edge_to_its_stated_accuracy():
    """The profile interval's edge from at most two evaluations: exact for an RSS quadratic in
    ln theta (one evaluation), within 2 % of w for a mildly non-quadratic one (the same accuracy
    as brentq's xtol), and None where the trial leaves the bounds (the caller brackets)."""
    import math

    rss_min, excess_rss, w = 1.0, 0.5, 0.1
    calls = []

    def quadratic(u):
        calls.append(u)
        return rss_min + excess_rss * (u / w) ** 2 - (rss_min + excess_rss)

    assert F._quadratic_edge(quadratic, 0.0, w, 10.0, excess_rss, 0.04 * excess_rss) == pytest.approx(w, rel=1e-12)
    assert len(calls) == 1
    # RSS = rss_min + e (x^2 + 0.3 x^3), x = u/w: the true edge solves x^2 + 0.3 x^3 = 1
    true_x = next(x for x in np.linspace(0.5, 1.0, 500001) if x**2 + 0.3 * x**3 >= 1.0)
    cubic = lambda u: rss_min + excess_rss * ((u / w) ** 2 + 0.3 * (u / w) ** 3) - (rss_min + excess_rss)  # noqa: E731
    edge = F._quadratic_edge(cubic, 0.0, w, 10.0, excess_rss, 0.04 * excess_rss)
    assert edge is not None and abs(edge / w - true_x) < 0.02
    assert F._quadratic_edge(quadratic, 0.0, w, 0.5 * w, excess_rss, 0.04 * excess_rss) is None


def test_the_rtd_commands_own_csv_is_fit_data(tmp_path, scenarios_dir):
    """`granudisp rtd --format csv` writes `t [s],E [1/s],F`; `fit` reads that file as it is (the
    unit 1/s included) and recovers the scenario's own chi from the noiseless curve (to 1e-3:
    the curves' tolerance, CURVE_TOL, sets how flat the RSS is at its minimum)."""
    scenario = str(scenarios_dir / "lab_chute.toml")
    runner = CliRunner()
    curve = tmp_path / "rtd.csv"
    made = runner.invoke(main, ["rtd", scenario, "--format", "csv", "-o", str(curve), "--points", "120"])
    assert made.exit_code == 0, made.output
    assert curve.read_text().splitlines()[0] == "t [s],E [1/s],F"
    data = F.read_data(curve)
    assert data.kind == "rtd"
    scene = load_scenario(scenario)
    fitted = F.fit(dataclasses.replace(scene, chi=0.06), data, ["material.chi"])
    assert fitted.parameters[0].value == pytest.approx(scene.chi, rel=1e-3)


def test_the_curve_is_refused_where_its_basis_does_not_carry_the_scene():
    # Savage–Dai alpha = 4.5 without a floor: the fit's one basis keeps 2 of its functions and its
    # arrivals were 400 times too narrow; as the engine, the fit now has no curve there (a
    # ValueError, which the objective takes as no value), and alpha = 4.05 still has one
    import granudisp.fit as fit_module

    def scene(alpha):
        return scenario_from_dict({"material": {"d": "10 cm", "chi": 0.04},
                                   "flow": {"h": "1 m", "mean_speed": "10 m/s", "length": "20 km",
                                            "profile": {"shape": "power", "alpha": alpha}},
                                   "diffusivity": {"model": "savage-dai"}})

    times = np.linspace(1500.0, 2600.0, 5)
    with pytest.raises(ValueError, match="does not carry this scene"):
        fit_module.rtd_model(scene(4.5), [fit_module.parse_parameter("material.chi", scene(4.5))], [0.04], times)
    E = fit_module.rtd_model(scene(4.05), [fit_module.parse_parameter("material.chi", scene(4.05))], [0.04], times)
    assert np.all(np.isfinite(E)) and E.max() > 1e-3
