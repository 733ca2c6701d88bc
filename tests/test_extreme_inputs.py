"""Valid but extreme inputs (a depth of 1e-300 m or 1e200 m, a grain of 1e-300 m, a table's speeds
of 1e298 m/s): a float overflows or underflows somewhere. The tool must still answer what it can,
say why the rest is empty, and never blame the physics for floating point. Found by fuzzing the
command line (each case here was an internal error, exit 3, or a wrong explanation before)."""

import csv
import tomllib
from pathlib import Path

from click.testing import CliRunner

import granudisp
from granudisp.cli import main

ROOT = Path(__file__).resolve().parents[1]
LANDSLIDE = ROOT / "scenarios" / "landslide.toml"


def landslide(**changes):
    """scenarios/landslide.toml as a dict, with ``section.field`` values replaced."""
    data = tomllib.loads(LANDSLIDE.read_text())
    for key, value in changes.items():
        section, field = key.split(".")
        data[section][field] = value
    return data


def invoke(*args):
    return CliRunner().invoke(main, [str(a) for a in args], catch_exceptions=False)


def test_a_depth_beyond_floating_point_gives_the_rest_and_says_why_the_distribution_is_empty():
    # tau = t_adv D0/h^2 underflowed (h = 1e-300 m: ZeroDivisionError) or overflowed (1e200 m:
    # OverflowError) in the distribution step, an internal error that lost the whole result.
    for depth in ("1e-300 m", "1e200 m"):
        result = granudisp.estimate(granudisp.scenario_from_dict(landslide(**{"flow.h": depth})))
        assert result.x_p05 is None and result.rtd_p50 is None
        assert any("distribution at the runout could not be computed" in w and "too extreme" in w
                   for w in result.warnings), result.warnings


def test_batch_with_the_distribution_keeps_the_good_rows_beside_extreme_ones(tmp_path):
    # One row of h = 1e200 m (or 1e-300 m) aborted `batch --distribution` with exit 3: the valid
    # row between them was never written.
    rows = tmp_path / "rows.csv"
    rows.write_text("flow.h [m]\n1e200\n1\n1e-300\n")
    out = tmp_path / "out.csv"
    result = invoke("batch", LANDSLIDE, rows, "-o", out, "--distribution")
    assert result.exit_code == 0, result.output
    table = list(csv.DictReader(out.open()))
    assert [row["flow.h [m]"] for row in table] == ["1e200", "1", "1e-300"]
    assert table[1]["x_p50 [m]"] != "" and table[0]["x_p50 [m]"] == table[2]["x_p50 [m]"] == ""
    assert "too extreme" in table[0]["warnings"] and "too extreme" in table[2]["warnings"]


def test_rtd_of_a_scene_beyond_floating_point_is_one_error_line(tmp_path):
    # d = 1e-300 m: D0 underflows, D_eff is None; `rtd` raised a TypeError from isfinite(None).
    scene = tmp_path / "tiny_grain.toml"
    text = LANDSLIDE.read_text().replace('d = "10 cm"', 'd = "1e-300 m"')
    assert text != LANDSLIDE.read_text()
    scene.write_text(text)
    result = CliRunner().invoke(main, ["rtd", str(scene)])
    assert result.exit_code == 2, result.output
    lines = result.stderr.splitlines()
    assert len(lines) == 1 and lines[0].startswith("error: ") and "too extreme" in lines[0]


def test_an_overflow_is_not_explained_by_the_physics_of_alpha():
    # A grain of 1e-300 m on Bagnold (alpha = 1.5): "No finite mixing time. With D ∝ |dv/dz| and
    # α = 1.5 > 3 ..." was printed, and "cannot be integrated for α ≥ 4 (here α = 1.5)" for a 𝒟
    # that overflowed (chi = 1e-300). Those are floating point, and say so.
    tiny_grain = granudisp.estimate(granudisp.scenario_from_dict(landslide(**{"material.d": "1e-300 m"})),
                                    distribution=False)
    assert tiny_grain.t_mix is None
    assert not any("> 3" in w for w in tiny_grain.warnings)
    assert any("No finite mixing time could be computed" in w and "too extreme" in w for w in tiny_grain.warnings)
    tiny_chi = granudisp.estimate(granudisp.scenario_from_dict(landslide(**{"material.chi": 1e-300})),
                                  distribution=False)
    assert not any("α ≥ 4" in w for w in tiny_chi.warnings)
    assert any("𝒟 overflowed" in w for w in tiny_chi.warnings), tiny_chi.warnings


def test_a_profile_table_whose_d_eff_overflows_is_a_warning_not_an_internal_error(tmp_path):
    # Speeds of 1e298 m/s in a table: the "𝒟 is infinite ... α = {alpha}" note formatted a table's
    # alpha, None (TypeError, exit 3, in every output format).
    source = (ROOT / "scenarios" / "profiles" / "dem_bagnold.csv").read_text().splitlines()
    rows = [source[0]] + [f"{z},{float(v) * 1e300:.6g},{D}" for z, v, D in (line.split(",") for line in source[1:])]
    (tmp_path / "fast.csv").write_text("\n".join(rows) + "\n")
    scene = (ROOT / "scenarios" / "dem_profile.toml").read_text().replace("profiles/dem_bagnold.csv", "fast.csv")
    (tmp_path / "fast.toml").write_text(scene)
    result = invoke("estimate", tmp_path / "fast.toml", "--no-distribution", "--format", "csv")
    assert result.exit_code == 0, result.output
    assert "overflowed" in result.output
