"""The pipeline: the same arithmetic for one scene and for columns of many, and its warnings."""

import copy
import math
import tomllib
from pathlib import Path

import numpy as np
import pytest

from granudisp import estimate, load_scenario, scenario_from_dict
from granudisp.physics.dispersion import enhancement_savage_dai
from granudisp.model import DISTRIBUTION_WARN_ERROR
from granudisp.pipeline import SceneColumns, row_errors, run

SCENARIOS = Path(__file__).resolve().parents[1] / "scenarios"

BASE = {
    "material": {"d": "1 cm", "chi": 0.04},
    "flow": {"h": "1 m", "mean_speed": "10 m/s", "length": "10 km", "profile": {"shape": "bagnold"}},
    "diffusivity": {"model": "savage-dai"},
}


def test_columns_of_many_give_exactly_what_single_scenes_give():
    """Batch and single estimates share arithmetic: equality is exact, not approximate."""
    scenes = []
    for i, (alpha, model) in enumerate([(0.5, "savage-dai"), (1.5, "constant"), (2.5, "hwang-hogg"), (3.5, "savage-dai")]):
        data = copy.deepcopy(BASE)
        data["flow"]["profile"] = {"shape": "power", "alpha": alpha}
        parameters = {"savage-dai": {}, "constant": {"value": "0.01 m^2/s"},
                      "hwang-hogg": {"base": "0.01 m^2/s", "K": "0.1 s"}}[model]
        data["diffusivity"] = {"model": model, **parameters}  # a parameter the model does not read is an error
        if model != "savage-dai":
            del data["material"]["chi"]
        data["flow"]["h"] = f"{1 + i} m"
        scenes.append(scenario_from_dict(data))
    out = run(SceneColumns.from_scenes(scenes))
    for i, scene in enumerate(scenes):
        single = estimate(scene, distribution=False)  # the dispersion columns are compared
        for name in ("D0", "D_mean", "Pe", "enhancement", "D_eff", "sigma_runout"):
            assert out[name][i] == getattr(single, name), (i, name)


def test_rows_with_errors_do_not_stop_the_others():
    good = scenario_from_dict(BASE)
    columns = SceneColumns.from_scenes([good, good])
    columns.numeric["h"][1] = -1.0
    errors = row_errors(columns)
    assert errors[0] == "" and errors[1].startswith("flow.h: -1.0 m is not positive")
    out = run(columns, errors=errors)
    assert np.isfinite(out["D_eff"][0]) and np.isnan(out["D_eff"][1])


def test_measured_table_reproduces_the_bagnold_closed_form():
    """scenarios/dem_profile.toml samples Bagnold with Savage–Dai D at 21 heights (4 digits):
    the table path must land within 0.1 % of Eq. (11) for the same flow (measured: 0.02 %)."""
    table = estimate(load_scenario(SCENARIOS / "dem_profile.toml"), distribution=False)  # 𝒟 is under test
    h, v, d, chi = 0.02, 0.2, 1e-3, 0.04
    D0 = 2.5 * chi * d**2 * v / h
    closed = D0 / 1.5 * (1 + float(enhancement_savage_dai(1.5)) * (v * h / D0) ** 2)
    assert table.D_eff == pytest.approx(closed, rel=1e-3)
    assert table.method == "quadrature" and table.alpha is None


def test_savage_dai_computed_from_a_table_profile(tmp_path):
    """Savage–Dai on the table's own shear rate: the 21-point Bagnold table again, within 1 %."""
    text = (SCENARIOS / "dem_profile.toml").read_text().replace('model = "table"', 'model = "savage-dai"')
    text = text.replace('[material]\nd = "1 mm"', '[material]\nd = "1 mm"\nchi = 0.04')
    text = text.replace('file = "profiles/dem_bagnold.csv"', f'file = "{SCENARIOS / "profiles/dem_bagnold.csv"}"')
    (tmp_path / "s.toml").write_text(text)
    result = estimate(load_scenario(tmp_path / "s.toml"), distribution=False)  # 𝒟 is under test
    assert any("D column is not used" in w for w in result.warnings)
    D0 = 2.5 * 0.04 * 1e-6 * 0.2 / 0.02
    closed = D0 / 1.5 * (1 + 3 / 55 * (0.2 * 0.02 / D0) ** 2)
    assert result.D_eff == pytest.approx(closed, rel=1e-2)


def test_warnings_for_a_thin_layer_and_a_short_runout():
    data = copy.deepcopy(BASE)
    data["material"]["d"] = "20 cm"  # 5 grains deep
    data["flow"]["length"] = "5 m"  # h/l = 0.2
    result = estimate(scenario_from_dict(data))
    text = " ".join(result.warnings)
    assert "only 5 grains deep" in text and "not thin compared with the runout" in text


def test_speed_from_rheology_skips_nothing_it_needs_and_says_so():
    chute = estimate(load_scenario(SCENARIOS / "chute.toml"))
    assert chute.steps[0].startswith("mean speed: from the μ(I) rheology")
    landslide = estimate(load_scenario(SCENARIOS / "landslide.toml"))
    assert "rheology skipped" in landslide.steps[0]
    assert "quadrature skipped" in landslide.steps[1]


def test_unused_rheology_is_noted():
    data = copy.deepcopy(BASE)
    data["rheology"] = {"I0": 0.279, "theta0": "20.9 deg", "theta2": "32.76 deg"}
    assert any("[rheology] table is not used" in w for w in estimate(scenario_from_dict(data)).warnings)


def test_paper_landslide_magnitudes():
    """Sect. 1 of the paper: v ~ 10 m/s, h ~ 1 m, d ~ 10 cm give a shear-augmented part
    v^2 h^2 / D0 ~ 1e3 m^2/s for D0 ~ 0.1 m^2/s; with chi = 0.04, D0 = 0.01 m^2/s and 𝒟 is a few
    hundred m^2/s: several orders of magnitude above D0, as the paper concludes."""
    result = estimate(load_scenario(SCENARIOS / "landslide.toml"))
    assert result.D0 == pytest.approx(2.5 * 0.04 * 0.1**2 * 10 / 1, rel=1e-14)
    assert 1e2 < result.D_eff < 1e4
    assert result.D_eff / result.D0 > 1e4


def test_a_throughput_row_runs_as_its_mean_speed():
    # v_mean = Q/(rho phi W h) = 3 / (2500 * 0.6 * 0.2 * 0.01) = 1 m/s; the arithmetic is four
    # roundings, so the row agrees with the same scene given v_mean = 1 m/s to 1e-15 relative,
    # and everything downstream of the speed to a few ulps (1e-14).
    data = copy.deepcopy(BASE)
    data["material"].update(phi=0.6, density="2500 kg/m^3")
    data["flow"].update(h="1 cm", mean_speed="1 m/s", length="2 m")
    speed = scenario_from_dict(data)
    del data["flow"]["mean_speed"]
    data["flow"].update(mass_flow_rate="3 kg/s", width="20 cm")
    throughput = scenario_from_dict(data)
    out = run(SceneColumns.from_scenes([throughput, speed]))
    assert out.error.tolist() == ["", ""]
    assert abs(out.v_mean[0] - 1.0) <= 1e-15 and abs(out.D_eff[0] / out.D_eff[1] - 1.0) <= 1e-14


# ------------------------------------------------------- the distribution, the RTD, warnings
#: The issue's rock avalanche: 5 m deep at 30 m/s over 8 km, Savage–Dai on Bagnold. d = 10 cm,
#: chi = 0.04 give D0 = 2.5 chi d^2 v/h = 6e-3 m^2/s, Taylor's sigma 8.53 km, the moments 3.69 km.
ROCK_AVALANCHE = {
    "material": {"d": "10 cm", "chi": 0.04},
    "flow": {"h": "5 m", "mean_speed": "30 m/s", "length": "8 km", "profile": {"shape": "bagnold"}},
    "diffusivity": {"model": "savage-dai"},
}
DISTRIBUTION_COLUMNS = ["x_mean [m]", "x_p05 [m]", "x_p50 [m]", "x_p95 [m]", "rtd_mean [s]", "rtd_sd [s]",
                        "rtd_p05 [s]", "rtd_p50 [s]", "rtd_p95 [s]", "bodenstein"]


def test_the_new_columns_follow_the_skewness_in_the_order_of_the_contract():
    from granudisp.pipeline import Result

    columns = Result.columns()
    start = columns.index("skewness") + 1
    assert columns[start:start + len(DISTRIBUTION_COLUMNS)] == DISTRIBUTION_COLUMNS


def test_taylors_width_beyond_the_flows_reach_is_a_warning_with_the_true_spread():
    """The issue's example: Taylor's sigma 8.5 km, more than what the flow can reach: the shear
    part (v_surface - v_bed) t_adv / 2 = (5/3) 8 km / 2 = 6.667 km, with axial diffusion
    sqrt(2 D_mean t_adv) in quadrature (6.670 km); the moments give 3.7 km."""
    columns = SceneColumns.from_scenes([scenario_from_dict(ROCK_AVALANCHE)])
    out = run(columns, moments=True)
    assert out.sigma_runout[0] == pytest.approx(8528.0, rel=1e-3)  # 2 D_eff t_adv in closed form, rounded
    assert out.sigma_moments[0] == pytest.approx(3685.3, rel=1e-4)  # the moments, rounded to 5 digits
    (note,) = [n for n in out.notes[0] if n.startswith("Taylor's σ")]
    largest = math.hypot(5.0 / 3.0 * 8000.0 / 2.0, math.sqrt(2.0 * out.D_mean[0] * out.t_advection[0]))
    assert note == ("Taylor's σ (8.528 km) exceeds what the flow can reach (√(((v_surface − v_bed)·t_adv/2)² + "
                    f"2D̄·t_adv) = {largest / 1000:.4g} km); the spread at the runout is σ(t_adv) = 3.685 km")


def test_the_flows_reach_on_a_table_is_its_fastest_minus_its_slowest_speed(tmp_path, peaked_table):
    """A measured profile need not be monotone: here the fastest layer is at 0.7 h and the surface
    is at 60 % of it. The tracer can be (v_max - v_min) t_adv apart, not (v_surface - v_bed) t_adv
    (what the reach was before, 0.6 of it, which called Taylor's width impossible too early)."""
    table, z, v = peaked_table
    text = (SCENARIOS / "dem_profile.toml").read_text().replace("profiles/dem_bagnold.csv", str(table))
    text = text.replace('length = "2 m"', 'length = "3 cm"')
    (tmp_path / "s.toml").write_text(text)
    columns = SceneColumns.from_scenes([load_scenario(tmp_path / "s.toml")])
    out = run(columns, moments=True)
    t = out.t_advection[0]
    largest = math.hypot(float(v.max() - v.min()) * t / 2.0, math.sqrt(2.0 * out.D_mean[0] * t))
    assert v.max() - v.min() > 1.5 * (v[-1] - v[0])  # the surface is not the fastest layer
    (note,) = [n for n in out.notes[0] if n.startswith("Taylor's σ")]
    assert "(√(((v_max − v_min)·t_adv/2)² + 2D̄·t_adv) = " in note
    reach_text = note.split(" = ")[1].split(")")[0]
    assert reach_text == f"{largest * 100:.4g} cm"
    assert out.sigma_moments[0] <= largest  # a bound: the surface's value (1.48 cm) was below sigma (1.70 cm)


def test_the_reach_on_a_table_falling_towards_the_surface_is_written_as_a_positive_range(tmp_path):
    """A table whose speed falls from the bed to the surface (a belt under a slower layer) is
    monotone, so its range is the ends' difference; the warning writes it v_bed − v_surface, not
    v_surface − v_bed, which is negative there (the number was right, the formula was not)."""
    z = np.linspace(0.0, 0.01, 41)
    v = 0.3 - 0.2 * (z / 0.01) ** 2
    table = tmp_path / "falling.csv"
    rows = "".join(f"{a!r},{b!r},1e-7\n" for a, b in zip(z.tolist(), v.tolist()))
    table.write_text("z [m],v [m/s],D [m^2/s]\n" + rows)
    text = (SCENARIOS / "dem_profile.toml").read_text().replace("profiles/dem_bagnold.csv", str(table))
    (tmp_path / "s.toml").write_text(text.replace('length = "2 m"', 'length = "3 cm"'))
    out = run(SceneColumns.from_scenes([load_scenario(tmp_path / "s.toml")]), moments=True)
    (note,) = [n for n in out.notes[0] if n.startswith("Taylor's σ")]
    assert "(√(((v_bed − v_surface)·t_adv/2)² + 2D̄·t_adv) = " in note
    largest = math.hypot(0.2 * out.t_advection[0] / 2.0, math.sqrt(2.0 * out.D_mean[0] * out.t_advection[0]))
    assert note.split(" = ")[1].split(")")[0] == f"{largest * 100:.4g} cm"


def test_splitting_a_tables_wide_intervals_keeps_its_functions():
    """transverse._split_wide_intervals on 500 random tables: the nodes kept exactly, no interval
    wider than 1/8, and v and D (linear on each table interval, D's ends apart) the same functions
    to rounding (1e-13) at 200 random depths each; D continuous at a split node to the bit."""
    from granudisp.transverse import TABLE_WIDEST, _split_wide_intervals

    rng = np.random.default_rng(1)
    for _ in range(500):
        n = int(rng.integers(2, 8))
        s = np.sort(np.concatenate([[0.0, 1.0], rng.uniform(0.0, 1.0, n - 2)]))
        w, left, right = rng.normal(size=n), rng.uniform(0.1, 2.0, n - 1), rng.uniform(0.1, 2.0, n - 1)
        S, W, L, R = _split_wide_intervals(s, w, left, right)
        assert set(s.tolist()) <= set(S.tolist()) and np.all(np.diff(S) > 0.0)
        assert np.all(np.diff(S) <= TABLE_WIDEST * (1.0 + 1e-12))
        x = rng.uniform(0.0, 1.0, 200)
        assert np.allclose(np.interp(x, S, W), np.interp(x, s, w), atol=1e-13, rtol=0.0)

        def D(nodes, lo, hi):
            k = np.clip(np.searchsorted(nodes, x, side="right") - 1, 0, nodes.size - 2)
            t = (x - nodes[k]) / (nodes[k + 1] - nodes[k])
            return lo[k] + t * (hi[k] - lo[k])

        assert np.allclose(D(S, L, R), D(s, left, right), atol=1e-13, rtol=0.0)
        split = ~np.isin(S[1:-1], s)  # the new nodes: D has no jump there
        assert np.array_equal(R[:-1][split], L[1:][split])


def test_a_profile_table_of_two_rows_is_the_couette_flow_it_describes(tmp_path):
    """Two rows (v linear from 0 to 0.33 m/s over 2 cm, D = 1e-6 m^2/s) are Couette flow with
    constant D: the same finite-time answers as shape = "couette", model = "constant". The table's
    bases took its one interval as one element: sigma(t_adv) came out 7.8e-5 off with a stated
    error of 0 (degrees 4 and 5 of a shape symmetric about mid-depth have the same odd modes),
    the positions 0.3 sd off. Now sigma to 1e-9 (the two paths' own accuracy) within its stated
    error, the positions within theirs; and the positions and the arrivals, on the table's finer
    degrees (TABLE_REFINED_DEGREES), below the warning level (they were stated to 9.5e-5 and 1.4e-4,
    warned, before tables had finer bases)."""
    table = tmp_path / "two.csv"
    table.write_text("z [mm],v [m/s],D [m^2/s]\n0,0,1e-6\n20,0.33,1e-6\n")
    text = (SCENARIOS / "dem_profile.toml").read_text().replace("profiles/dem_bagnold.csv", str(table))
    (tmp_path / "s.toml").write_text(text)
    two_rows = estimate(load_scenario(tmp_path / "s.toml"))
    couette = estimate(scenario_from_dict({
        "material": {"d": "1 mm"},
        "flow": {"h": "2 cm", "mean_speed": "0.165 m/s", "length": "2 m", "profile": {"shape": "couette"}},
        "diffusivity": {"model": "constant", "value": "1e-6 m^2/s"}}))
    actual = abs(two_rows.sigma_moments / couette.sigma_moments - 1.0)
    assert actual < 1e-9 and actual <= max(two_rows.moment_error, 1e-12)
    for name in ("x_p05", "x_p50", "x_p95"):
        off = abs(getattr(two_rows, name) - getattr(couette, name)) / couette.sigma_moments
        assert off <= two_rows.distribution_error + couette.distribution_error, name
    assert two_rows.distribution_error < DISTRIBUTION_WARN_ERROR and two_rows.rtd_error < DISTRIBUTION_WARN_ERROR
    assert not any("good only to" in note for note in two_rows.warnings)
    # the two F errors (2.4e-7 and 6.2e-7 measured) move a time by their sum over E there, and E t
    # is about 0.3 at these times (Bo = 0.9, a broad curve): ~3e-6 relative, inside 1e-5
    for name in ("rtd_mean", "rtd_p05", "rtd_p50", "rtd_p95"):
        off = abs(getattr(two_rows, name) / getattr(couette, name) - 1.0)
        assert off < 1e-5, name


def test_taylors_width_from_axial_diffusion_alone_is_not_called_impossible():
    """At Pe << 1 the spread is axial diffusion, sqrt(2 D_mean t), which no shear bound limits:
    Taylor's width is right there (it equals the moments'), so no 'impossible' warning."""
    data = {"flow": {"h": "1 m", "mean_speed": "1 m/s", "length": "1 m", "profile": {"shape": "power", "alpha": 0.015625}},
            "diffusivity": {"model": "hwang-hogg", "base": "1 m^2/s", "K": "100 s"}}
    out = run(SceneColumns.from_scenes([scenario_from_dict(data)]), moments=True)
    assert out.sigma_runout[0] > 0.5 * 65.0 * 1.0  # beyond the shear reach (v_surface = 65 m/s) ...
    assert out.sigma_moments[0] == pytest.approx(out.sigma_runout[0], rel=1e-6)  # ... and right
    assert not any(n.startswith("Taylor's σ") for n in out.notes[0])


def test_no_warning_where_taylors_width_is_within_reach(landslide):
    out = run(SceneColumns.from_scenes([landslide]), moments=True)  # sigma 1.2 km, reach/2 = 16.7 km
    assert not any(n.startswith("Taylor's σ") for n in out.notes[0])


def test_the_distribution_and_rtd_in_the_taylor_regime(landslide):
    """128 mixing times at the runout: the positions are Gaussian about l (skewness 0.004, so the
    5/95 % points sit at 1.645 sigma to 0.5 %), the uniform release is centred on l exactly, and
    the flux curve's mean is (1 + 1/Bo) t_adv (Taylor's open-open flux, to 1e-4: transients of
    e^-128 and the skewness's share of the mean are far below that)."""
    result = estimate(landslide)
    sigma, length = result.sigma_moments, result.length
    assert result.x_mean == length
    assert (length - result.x_p05) / sigma == pytest.approx(1.6449, rel=5e-3)
    assert (result.x_p95 - length) / sigma == pytest.approx(1.6449, rel=5e-3)
    assert result.rtd_mean == pytest.approx((1.0 + 1.0 / result.bodenstein) * result.t_advection, rel=1e-4)
    assert result.bodenstein == pytest.approx(result.v_mean * length / result.D_eff, rel=1e-15)
    assert result.rtd_p05 < result.rtd_p50 < result.rtd_p95
    assert result.rtd_tanks == pytest.approx(result.rtd_mean**2 / result.rtd_sd**2, rel=1e-12)
    assert result.distribution_error < 1e-6 and result.rtd_error < 1e-6
    assert not [w for w in result.warnings if "good only to" in w]


def test_the_positions_stay_where_the_flow_can_carry_them():
    """Pre-asymptotic (t_adv/t_mix = 0.41): the 5-95 % positions lie between the bed (no travel)
    and the surface (travel (1 + alpha)/alpha l), and differ from a Gaussian's."""
    result = estimate(scenario_from_dict(ROCK_AVALANCHE), distribution=True)
    reach = result.length * (1.0 + 1.5) / 1.5
    assert 0.0 < result.x_p05 < result.x_p50 < result.x_p95 < reach
    # skewed (moments: -0.21): the median sits 0.11 sigma ahead of the mean (a Gaussian's: 0)
    assert result.x_p50 - result.x_mean > 0.05 * result.sigma_moments


def test_no_mixing_time_still_gives_the_finite_time_spread():
    """Savage–Dai with alpha = 3.5 has no mixing time, but the moments at t_adv exist: they are
    computed and the warning says what they are rather than leaving blanks."""
    data = copy.deepcopy(BASE)
    data["flow"]["profile"] = {"shape": "power", "alpha": 3.5}
    result = estimate(scenario_from_dict(data), distribution=False)
    assert result.t_mix is None and result.sigma_moments > 0.0 and result.skewness is not None
    assert any("the spread at a finite time still exists" in w for w in result.warnings)


def test_one_row_and_many_give_the_same_moments_with_alpha_varying():
    """batch and estimate call the same function, so a row alone and among others agree exactly."""
    scenes = []
    for alpha in (0.3, 1.1, 2.2, 2.9995, 3.4):
        data = copy.deepcopy(BASE)
        data["flow"]["profile"] = {"shape": "power", "alpha": alpha}
        scenes.append(scenario_from_dict(data))
    together = run(SceneColumns.from_scenes(scenes), moments=True)
    for i, scene in enumerate(scenes):
        alone = run(SceneColumns.from_scenes([scene]), moments=True)
        for name in ("sigma_moments", "skewness", "moment_error"):
            assert together[name][i] == alone[name][0], (scene.alpha, name)


def test_a_coarse_profile_table_is_a_warning(tmp_path):
    """Bagnold sampled at 6 heights: the spacing changes D_eff or t_mix by more than 1 %."""
    z = np.linspace(0.0, 0.02, 6)
    v = 0.2 * 2.5 / 1.5 * (1.0 - (1.0 - z / 0.02) ** 1.5)
    D = 0.04 * 1e-6 * np.abs(np.gradient(v, z)) + 1e-8
    table = tmp_path / "coarse.csv"
    rows = zip(z.tolist(), v.tolist(), D.tolist())
    table.write_text("z [m],v [m/s],D [m^2/s]\n" + "".join(f"{a!r},{b!r},{c!r}\n" for a, b, c in rows))
    text = (SCENARIOS / "dem_profile.toml").read_text().replace("profiles/dem_bagnold.csv", str(table))
    (tmp_path / "s.toml").write_text(text)
    result = estimate(load_scenario(tmp_path / "s.toml"), distribution=False)
    (note,) = [w for w in result.warnings if w.startswith("the profile table is coarse")]
    assert "give more rows" in note


# ------------------------------------------------- a surface release that never leaves the surface
TRAP_SCENE = {"material": {"d": "1 mm", "chi": 0.04},
              "flow": {"h": "1 cm", "mean_speed": "0.1 m/s", "length": "20 cm", "release": "surface",
                       "profile": {"shape": "power", "alpha": 3.5}},
              "diffusivity": {"model": "savage-dai"}}


@pytest.mark.parametrize("alpha", [3.0, 3.5, 4.5])
def test_a_surface_release_with_alpha_at_least_3_stays_a_point_at_the_surface(alpha):
    # D = chi d^2 |dv/dz| ~ s^(alpha-1) and its gradient vanish at the surface: for alpha >= 3
    # the scale function int ds/D diverges too fast there (a natural boundary), so a tracer
    # released exactly there never leaves it. The moments engine, asked anyway, printed
    # sigma_moments = 2e-8 m with a skewness of -7.5e6 and no warning, and the distribution was
    # "not computed". Now: a point at the surface speed, said so.
    data = copy.deepcopy(TRAP_SCENE)
    data["flow"]["profile"]["alpha"] = alpha
    found = estimate(scenario_from_dict(data))
    surface_speed = 0.1 * (1.0 + 1.0 / alpha)  # paper Eq. (16) at the surface
    assert found.sigma_moments == 0.0 and found.skewness is None and found.moment_error == 0.0
    assert found.x_mean == found.x_p05 == found.x_p50 == found.x_p95 == pytest.approx(surface_speed * 2.0, rel=1e-15)
    assert found.rtd_mean == found.rtd_p05 == found.rtd_p95 == pytest.approx(0.2 / surface_speed, rel=1e-15)
    assert found.rtd_sd == 0.0
    assert any("never leaves it" in w for w in found.warnings)


@pytest.mark.parametrize("release, alpha", [("surface", 2.9), ("9.999 mm", 3.5)])
def test_just_below_the_trap_the_tracer_spreads(release, alpha):
    # alpha < 3 (an entrance boundary: the tracer enters the layer at once), or a release below
    # the surface: the ordinary finite-time answers, no trap
    data = copy.deepcopy(TRAP_SCENE)
    data["flow"]["profile"]["alpha"], data["flow"]["release"] = alpha, release
    found = estimate(scenario_from_dict(data), distribution=False)
    assert found.sigma_moments > 0.0 and not any("never leaves it" in w for w in found.warnings)


def test_a_variance_the_bases_cannot_resolve_is_mended_and_one_nobody_can_says_why():
    # Savage–Dai alpha = 4.43 with a floor 1e-4 of D0, released at the surface, t_adv = 0.004
    # h^2/D0 at Pe = 1.8e5 (a batch fuzz row): the floored basis's variance is negative there, and
    # the row's moments were left empty with a note. The finite-volume mender now answers: the
    # tracer has reached sqrt(phi tau) = 6e-4 h below the surface, where the speed deviates from
    # the surface's by ~s^4.4 ~ 1e-14, so the spread is the floor's axial diffusion alone,
    # sqrt(2 D_floor t_adv), and symmetric (to the mender's stated 2e-9 and rounding).
    data = {"material": {"d": "0.7647086447558324 mm", "chi": 0.04},
            "flow": {"h": "0.1531789840909625 m", "mean_speed": "0.06178077555907335 m/s",
                     "length": "111.29605084076154 m", "release": "surface",
                     "profile": {"shape": "power", "alpha": 4.425335}},
            "diffusivity": {"model": "savage-dai", "floor": "5.223327315328317e-12 m^2/s"}}
    found = estimate(scenario_from_dict(data), distribution=False)
    assert found.sigma_moments == pytest.approx(math.sqrt(2.0 * 5.223327315328317e-12 * found.t_advection), rel=1e-8)
    assert abs(found.skewness) < 1e-9 and found.moment_error < 1e-8
    assert not any("could not be computed" in w for w in found.warnings)
    # where no solver resolves it the moments stay empty, with the note saying why
    from granudisp import transverse
    from granudisp.model import ColumnResults

    out = ColumnResults.empty(1, np.array([""], dtype=object))
    transverse._store_moments(out, np.array([0]), np.array([1.0]), np.array([-1e-20]), np.array([0.0]),
                              (np.array([0.0]), np.array([0.0])), None)
    assert np.isnan(out.sigma_moments[0]) and np.isnan(out.skewness[0])
    assert any("the solver's variance is not positive" in note for note in out.notes[0])


def test_a_scene_the_distribution_basis_does_not_carry_gets_no_positions_but_says_why():
    """Savage–Dai alpha = 4.5 without a floor: the distribution's basis has lost its modes (its
    spread at t_adv 14 m against the moments' 1.75 km). Its x_p05 was -9.5 km (warned at 6 sd) and
    its arrivals 400 times too narrow (silent); now x_p05..x_p95 and rtd_* are empty with a note,
    and x_mean is the moments' (exact)."""
    scene = scenario_from_dict({"material": {"d": "10 cm", "chi": 0.04},
                                "flow": {"h": "1 m", "mean_speed": "10 m/s", "length": "20 km",
                                         "profile": {"shape": "power", "alpha": 4.5}},
                                "diffusivity": {"model": "savage-dai"}})
    result = estimate(scene)
    assert result.sigma_moments == pytest.approx(1748.3, rel=1e-3)
    assert result.x_mean == 20000.0
    for name in ("x_p05", "x_p50", "x_p95", "rtd_mean", "rtd_sd", "rtd_p05", "rtd_p50", "rtd_p95"):
        assert getattr(result, name) is None, name
    assert any("the depth basis does not carry this scene" in w for w in result.warnings)
    # (its Taylor's width is infinite: said in words, where it read "Taylor's σ (∞ (diverges))")
    assert any(w.startswith("Taylor's σ (infinite: 𝒟 diverges) exceeds") for w in result.warnings)


def test_the_basis_judged_is_the_one_the_answer_stands_on():
    """A release at one height leaves its default (Jacobi) basis for the graded one early; judging
    the default basis against the moments blanked the lab chute released at the surface over
    0.1 m (22 % "off", where the graded basis it runs on is 3e-6 from the moments): its positions
    and arrivals are there, and the bases they stand on agree with the moments."""
    text = (SCENARIOS / "lab_chute.toml").read_text()
    text = text.replace('length = "10 m"', 'length = "0.1 m"\nrelease = "surface"')
    result = estimate(scenario_from_dict(tomllib.loads(text)))
    assert result.x_p05 is not None and result.x_p95 is not None and result.rtd_p50 is not None
    assert not any("does not carry" in w for w in result.warnings)


def test_the_basis_is_judged_only_by_moments_that_are_good():
    # a surface release before mixing whose moments say they are good only to 3e7 (sigma 4e-8 m)
    # would judge its basis by them; moments not good to 1e-3 judge nothing
    from granudisp import transverse

    h, variance = 0.01, 4.0
    sigma = h * math.sqrt(variance)
    assert transverse.basis_disagreement(h, variance, sigma, 1e-9) == 0.0
    assert transverse.basis_disagreement(h, variance, 1e-3 * sigma, 1e-9) == pytest.approx(999.0)
    assert transverse.basis_disagreement(h, variance, 1e-3 * sigma, 3e7) == 0.0
    assert transverse.basis_disagreement(h, math.nan, sigma, 0.0) == 0.0  # not known: not judged
    assert transverse.basis_disagreement(h, -1.0, sigma, 0.0) == 1.0  # not positive: carries nothing
    assert transverse.spread_gap(h, variance, math.nan) == 0.0
