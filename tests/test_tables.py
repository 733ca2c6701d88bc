"""`granudisp table enhancement`: f(alpha) of both models from the closed forms (paper Eq. 17)."""

import csv
import io
from fractions import Fraction

import pytest
from click.testing import CliRunner

from granudisp.cli import main
from granudisp.tables import AlphaSpecError, CSV_COLUMNS, enhancement_rows, parse_alpha_spec
from granudisp.physics.dispersion import enhancement_constant, enhancement_savage_dai


def invoke(*args):
    return CliRunner().invoke(main, ["table", "enhancement", *args], catch_exceptions=False)


def csv_rows(text):
    return list(csv.DictReader(io.StringIO(text)))


def test_csv_header_is_the_contract():
    result = invoke("--format", "csv")
    assert result.exit_code == 0, result.output
    assert result.stdout.splitlines()[0] == "alpha,enhancement_savage_dai,enhancement_constant,case"
    assert tuple(result.stdout.splitlines()[0].split(",")) == CSV_COLUMNS


def test_default_range_is_half_to_three_and_a_half_in_quarters():
    rows = csv_rows(invoke("--format", "csv").stdout)
    assert [float(r["alpha"]) for r in rows] == [0.5 + 0.25 * k for k in range(13)]


def test_numbers_are_the_closed_forms_to_the_last_digit():
    # repr round-trips a float exactly, so equality (no tolerance) is the right check.
    for row in csv_rows(invoke("--format", "csv").stdout):
        alpha = float(row["alpha"])
        assert float(row["enhancement_savage_dai"]) == float(enhancement_savage_dai(alpha))
        assert float(row["enhancement_constant"]) == float(enhancement_constant(alpha))


def test_cases_mark_couette_bagnold_poiseuille_with_the_paper_values():
    rows = {r["case"]: r for r in csv_rows(invoke("--format", "csv").stdout) if r["case"]}
    assert set(rows) == {"couette", "bagnold", "poiseuille"}
    assert float(rows["couette"]["alpha"]) == 1.0
    assert float(rows["bagnold"]["alpha"]) == 1.5
    assert float(rows["poiseuille"]["alpha"]) == 2.0
    # Paper Eq. (13)/(15)/(17): 1/30 both (Couette), 3/55 and 2/81 (Bagnold), 2/105 constant D
    # (Poiseuille, half gap). The closed forms are a few flops: the nearest float or one ulp off.
    exact = {("couette", "enhancement_savage_dai"): Fraction(1, 30), ("couette", "enhancement_constant"): Fraction(1, 30),
             ("bagnold", "enhancement_savage_dai"): Fraction(3, 55), ("bagnold", "enhancement_constant"): Fraction(2, 81),
             ("poiseuille", "enhancement_savage_dai"): Fraction(1, 12),
             ("poiseuille", "enhancement_constant"): Fraction(2, 105)}
    for (case, column), value in exact.items():
        assert float(rows[case][column]) == pytest.approx(float(value), rel=4e-16)
    others = [r for r in csv_rows(invoke("--format", "csv").stdout) if not r["case"]]
    assert len(others) == 10


def test_alpha_four_and_above_is_inf_for_savage_dai_only():
    rows = csv_rows(invoke("--alpha", "3.5:4.5:0.5", "--format", "csv").stdout)
    assert [r["enhancement_savage_dai"] for r in rows] == ["0.4666666666666667", "inf", "inf"]
    assert all(0 < float(r["enhancement_constant"]) < 0.011 for r in rows)


def test_decimal_steps_give_the_decimal_values():
    assert parse_alpha_spec("0.1:0.3:0.1").tolist() == [0.1, 0.2, 0.3]
    assert parse_alpha_spec("0.5:3.5:0.1")[-1] == 3.5
    assert len(parse_alpha_spec("0.5:3.5:0.1")) == 31
    rows = csv_rows(invoke("--alpha", "0.1:0.7:0.3", "--format", "csv").stdout)
    assert [r["alpha"] for r in rows] == ["0.1", "0.4", "0.7"]


def test_a_list_and_a_single_value():
    assert parse_alpha_spec("1, 1.5,2").tolist() == [1.0, 1.5, 2.0]
    assert parse_alpha_spec("3").tolist() == [3.0]
    assert [r.case for r in enhancement_rows([2.0, 2.5])] == ["poiseuille", ""]


@pytest.mark.parametrize("spec, words", [
    ("1:2", "is not a range"),
    ("1:2:3:4", "is not a range"),
    ("a:2:0.1", "'a' is not a number"),
    ("1:2:0", "step 0.0 must be positive"),
    ("1:2:-0.5", "must be positive"),
    ("2:1:0.1", "below start"),
    ("0:1:0.5", "alpha = 0.0 is not positive"),
    ("-1,2", "alpha = -1.0 is not positive"),
    ("1:nan:0.1", "not a finite number"),
    ("0.5:4:1e-9", "expected at most"),
    ("", "is empty"),
    ("1,,2", "is not a number"),
])
def test_malformed_alpha_is_one_line_and_exit_2(spec, words):
    result = invoke("--alpha", spec, "--format", "csv")
    assert result.exit_code == 2
    assert result.stdout == ""
    lines = result.stderr.strip().splitlines()
    assert len(lines) == 1 and lines[0].startswith("error: --alpha: ") and words in lines[0], result.stderr
    with pytest.raises(AlphaSpecError):
        parse_alpha_spec(spec)


def test_rich_table_shows_cases_fractions_and_divergence():
    result = invoke("--alpha", "1,1.5,2,4")
    assert result.exit_code == 0
    out = result.stdout
    assert "couette (1/30, 1/30)" in out and "bagnold (3/55, 2/81)" in out and "poiseuille (1/12, 2/105)" in out
    assert "∞ (diverges)" in out and "infinite" in out
    assert "0.05454545454545454" in out  # full precision, as the closed form gives it


def test_output_file(tmp_path):
    target = tmp_path / "f.csv"
    result = invoke("--format", "csv", "-o", str(target))
    assert result.exit_code == 0 and result.stdout == ""
    assert target.read_text().splitlines()[0] == ",".join(CSV_COLUMNS)
