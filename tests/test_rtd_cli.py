"""granudisp rtd: the residence-time curve at the runout station, its summary and its files."""

import csv
import io
import json

import pytest
from click.testing import CliRunner

from granudisp.cli import main


def invoke(*args):
    return CliRunner().invoke(main, ["rtd", *[str(a) for a in args]], catch_exceptions=False)


@pytest.fixture(scope="module")
def landslide_json(scenarios_dir):
    result = invoke(scenarios_dir / "landslide.toml", "--format", "json", "--points", "50")
    assert result.exit_code == 0, result.output
    return json.loads(result.stdout)


def test_the_csv_is_the_curve_with_the_exact_header(scenarios_dir, tmp_path):
    target = tmp_path / "rtd.csv"
    result = invoke(scenarios_dir / "landslide.toml", "--format", "csv", "--points", "25", "-o", target)
    assert result.exit_code == 0, result.output
    assert result.stdout == ""
    text = target.read_text(encoding="utf-8")
    assert text.splitlines()[0] == "t [s],E [1/s],F"
    rows = list(csv.reader(io.StringIO(text)))[1:]
    assert len(rows) == 25
    t, E, F = ([float(r[k]) for r in rows] for k in range(3))
    assert t == sorted(t) and all(e >= -1e-9 for e in E)  # E is a flux density (rounding-level dips only)
    # the curve spans the 0.1 % to 99.9 % arrivals (bisection on F: to ~1e-12)
    assert F[0] == pytest.approx(1e-3, abs=1e-9) and F[-1] == pytest.approx(1.0 - 1e-3, abs=1e-9)


def test_the_summary_is_what_process_engineers_compare(landslide_json):
    """Mean, sd, 5/50/95 % times, Bo, tanks in series; the landslide is in the Taylor regime, so
    the flux curve's mean is (1 + 1/Bo) t_adv (to 1e-4, as in tests/test_pipeline.py)."""
    summary = {k: v["value"] for k, v in landslide_json["summary"].items()}
    assert summary["mean"] == pytest.approx((1 + 1 / summary["bodenstein"]) * summary["t_advection"], rel=1e-4)
    assert summary["tanks"] == pytest.approx(summary["mean"] ** 2 / summary["sd"] ** 2, rel=1e-12)
    assert summary["p05"] < summary["p50"] < summary["p95"]
    assert landslide_json["summary"]["mean"]["unit"] == "s"
    assert "net tracer flux" in landslide_json["curve"]
    assert len(landslide_json["t"]["values"]) == len(landslide_json["E"]["values"]) == 50


def test_the_table_names_the_curve_and_its_numbers(scenarios_dir):
    result = invoke(scenarios_dir / "landslide.toml", "--points", "10")
    assert result.exit_code == 0, result.output
    for words in ("mean arrival time", "Bodenstein number", "tanks in series", "net tracer flux", "1 + 1/Bo"):
        assert words in result.stdout.replace("\n", " ") or words in result.stdout, words


def test_without_a_runout_length_it_says_what_is_missing(tmp_path, scenarios_dir):
    text = (scenarios_dir / "landslide.toml").read_text().replace('length = "20 km"', "")
    (tmp_path / "s.toml").write_text(text)
    result = invoke(tmp_path / "s.toml")
    assert result.exit_code == 2
    assert "flow.length: not given" in result.stderr


def _savage_dai_power(tmp_path, alpha):
    path = tmp_path / f"alpha{alpha}.toml"
    path.write_text(f'''name = "alpha {alpha}"
[material]
d = "10 cm"
chi = 0.04
[flow]
h = "1 m"
mean_speed = "10 m/s"
length = "20 km"
[flow.profile]
shape = "power"
alpha = {alpha}
[diffusivity]
model = "savage-dai"
''')
    return path


def test_an_infinite_dispersivity_has_no_bodenstein_number_and_no_crash(tmp_path):
    # alpha = 4.05 without a floor: 𝒟 is infinite, the curve exists (its basis carries the scene:
    # its spread at t_adv is the moments' to 1e-7). It was an internal error (float(None), exit 3).
    path = _savage_dai_power(tmp_path, 4.05)
    table = invoke(path)
    assert table.exit_code == 0, table.output
    assert "not defined" in next(line for line in table.stdout.splitlines() if "Bodenstein" in line)
    data = json.loads(invoke(path, "--format", "json").stdout)
    assert data["summary"]["bodenstein"]["value"] is None
    # broad, as sigma_x / v_mean says (~170 s): not the 0.44 s of a basis that lost its modes
    assert 100.0 < data["summary"]["sd"]["value"] < 250.0


def test_a_basis_that_does_not_carry_the_scene_is_refused_in_one_line(tmp_path):
    # alpha = 4.5: the Jacobi basis keeps 2 of its 25 functions (the flux form needs the integral
    # of V^2/D, infinite for alpha >= 4); its curve was 400 times too narrow, stated good to 5e-4
    result = invoke(_savage_dai_power(tmp_path, 4.5))
    assert result.exit_code == 2
    assert result.stderr.count("\n") == 1 and "the depth basis does not carry this scene" in result.stderr
