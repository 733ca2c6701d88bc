"""The pipeline: the same arithmetic for one scene and for columns of many, and its warnings."""

import copy
from pathlib import Path

import numpy as np
import pytest

from granudisp import estimate, load_scenario, scenario_from_dict
from granudisp.physics.dispersion import enhancement_savage_dai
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
        single = estimate(scene)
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
    table = estimate(load_scenario(SCENARIOS / "dem_profile.toml"))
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
    result = estimate(load_scenario(tmp_path / "s.toml"))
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
