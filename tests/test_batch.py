"""granudisp batch: header units, per-cell units, row errors in place, order, atomic output,
and results identical (to the last printed digit) to `granudisp estimate --format csv`."""

import csv
import dataclasses
import io
import os
import typing
from pathlib import Path
from typing import Annotated

import numpy as np
import pyarrow as pa
import pyarrow.compute as pc
import pytest
from click.testing import CliRunner
from pydantic import BaseModel, TypeAdapter, ValidationError

from granudisp import batch, csvio, estimate, load_scenario, scenario_from_dict, units
from granudisp.cli import main
from granudisp.pipeline import NUMERIC_FIELDS, Result
from granudisp.scenario import ScenarioFile

ROOT = Path(__file__).resolve().parents[1]
SCENARIOS = ROOT / "scenarios"
LANDSLIDE = str(SCENARIOS / "landslide.toml")
CHUTE = str(SCENARIOS / "chute.toml")
HWANG_HOGG = str(SCENARIOS / "chute_hwang_hogg.toml")
DEM = str(SCENARIOS / "dem_profile.toml")
RESULT = Result.columns()
#: The columns batch fills only with --distribution (estimate always does).
DISTRIBUTION_COLUMNS = ("x_mean [m]", "x_p05 [m]", "x_p50 [m]", "x_p95 [m]", "rtd_mean [s]", "rtd_sd [s]",
                        "rtd_p05 [s]", "rtd_p50 [s]", "rtd_p95 [s]")
#: The warnings about those columns, which batch gives only with --distribution.
DISTRIBUTION_WARNINGS = ("the distribution at the runout", "the residence-time curve")


def without_distribution(row: dict) -> dict:
    """A result row less the distribution columns and their warnings (what batch fills only
    with --distribution)."""
    row = {k: v for k, v in row.items() if k not in DISTRIBUTION_COLUMNS}
    if "warnings" in row:
        row["warnings"] = "; ".join(w for w in row["warnings"].split("; ") if not w.startswith(DISTRIBUTION_WARNINGS))
    return row


def invoke(*args):
    return CliRunner().invoke(main, [str(a) for a in args], catch_exceptions=False)


def write(path: Path, text: str) -> Path:
    path.write_text(text, encoding="utf-8")
    return path


def table(text: str) -> list[dict]:
    return list(csv.DictReader(io.StringIO(text)))


def estimate_rows(*paths, distribution: bool = False) -> list[dict]:
    """`granudisp estimate --format csv` on the paths, as dicts of the printed text (less the
    distribution columns, unless ``distribution``)."""
    # --no-distribution where the distribution is not compared: it would be computed and dropped
    # (tests/test_cli.py shows the option changes no other column)
    result = invoke("estimate", *paths, "--format", "csv", *(() if distribution else ("--no-distribution",)))
    assert result.exit_code == 0, result.output
    return [row if distribution else without_distribution(row) for row in table(result.stdout)]


def run(tmp_path, base, text, *options, name="rows.csv"):
    """Batch ``text`` (a rows file) over ``base``; returns (CliRunner result, output rows)."""
    rows = write(tmp_path / name, text)
    out = tmp_path / "out.csv"
    result = invoke("batch", base, rows, "-o", out, *options)
    return result, (table(out.read_text(encoding="utf-8")) if out.exists() else None)


def results_of(row: dict, distribution: bool = False) -> dict:
    """The result columns and the warnings, which batch and estimate --format csv share (less
    the distribution columns, unless ``distribution``)."""
    row = {k: row[k] for k in [*RESULT, "warnings"]}
    return row if distribution else without_distribution(row)


# ------------------------------------------------------------------------------- schema
def _field_info(path: str):
    model: type[BaseModel] = ScenarioFile
    *parents, key = path.split(".")
    for part in parents:
        annotation = model.model_fields[part].annotation
        model = next(a for a in typing.get_args(annotation) or (annotation,) if isinstance(a, type)
                     and issubclass(a, BaseModel))
    return model.model_fields[key]


@pytest.mark.parametrize("attribute", list(NUMERIC_FIELDS))
def test_field_units_are_the_schemas(attribute):
    """batch.FIELD_DIMENSIONS must say what the scenario schema enforces: a field with a unit
    refuses a bare number and names its dimension; a plain-number field takes one."""
    info = _field_info(NUMERIC_FIELDS[attribute])
    adapter = TypeAdapter(Annotated[info.annotation, *info.metadata] if info.metadata else info.annotation)
    dimension = batch.FIELD_DIMENSIONS[attribute]
    if dimension is None:
        assert adapter.validate_python(0.5) == 0.5
    else:
        with pytest.raises(ValidationError, match=f"expected {dimension.name}"):
            adapter.validate_python(0.5)
        assert adapter.validate_python(f"1 {dimension.si_unit}") == 1.0


def test_a_number_times_the_unit_factor_is_what_pint_gives():
    """Header (and cell) units are parsed once, as a factor; pint computes "x unit" as
    x * factor, so a value with a unit reads exactly as in a scenario file."""
    rng = np.random.default_rng(0)
    for unit, dimension in [("km/h", units.SPEED), ("ft", units.LENGTH), ("mm", units.LENGTH), ("deg", units.ANGLE),
                            ("cm^2/s", units.DIFFUSIVITY), ("ms", units.TIME), ("um", units.LENGTH)]:
        factor = units.si_factor(unit, dimension)
        for x in rng.uniform(0.01, 100, 50).tolist():
            assert units.to_si(f"{x!r} {unit}", dimension) == x * factor


# ------------------------------------------------------------------------------ numbers
def _values_of_every_kind():
    rng = np.random.default_rng(42)
    bits = rng.integers(0, 2**63 - 1, 40_000, dtype=np.int64).view(np.float64)
    decades = rng.uniform(1, 10, 60_000) * 10.0 ** rng.integers(-12, 20, 60_000)
    rounded = np.round(rng.uniform(1, 10, 20_000), 2) * 10.0 ** rng.integers(-12, 20, 20_000)
    edges = [0.0, -0.0, np.inf, -np.inf, np.nan, 1e-4, 1e-5, 1e-6, 1e-9, 1e10, 1e15, 1e16, 9.999999999999999e-05,
             9999999999.999998, 9999999999999998.0, 123456789012345.6, 5e-324, 2.2250738585072014e-308,
             1.7976931348623157e308, 8.0, 1e9, 0.1, 1 / 3]
    x = np.concatenate([bits[np.isfinite(bits)], decades, rounded, edges])
    return np.concatenate([x, -x])


def test_floats_print_exactly_as_repr(monkeypatch):
    """The vectorised layout fixes alone (the run-time fallback to repr switched off) give
    repr's text for random bit patterns, every decade from 1e-12 to 1e20 and the edges."""
    monkeypatch.setattr(csvio, "_looks_like_repr", lambda *args, **kwargs: True)
    x = _values_of_every_kind()
    got = batch.format_floats(x).to_pylist()
    want = [None if v != v else repr(v) for v in x.tolist()]
    assert got == want


def test_a_formatter_that_strays_from_repr_falls_back_to_it(monkeypatch):
    x = np.array([1e-7, 2.5, 3e-5, 1e12])
    monkeypatch.setattr(batch.pc, "replace_substring", lambda array, *args, **kwargs: array)  # break a fix
    assert batch.format_floats(x).to_pylist() == [repr(v) for v in x.tolist()]


def test_plain_numbers_read_as_python_reads_them():
    """pyarrow's text-to-float cast is correctly rounded, as float() is: equal bit for bit."""
    rng = np.random.default_rng(7)
    bits = rng.integers(0, 2**63 - 1, 20_000, dtype=np.int64).view(np.float64)
    texts = [repr(v) for v in bits[np.isfinite(bits)].tolist()]
    texts += [f"{v:.25e}" for v in bits[np.isfinite(bits)][:5000].tolist()]
    texts += ["2.2250738585072011e-308", "4.9406564584124654e-324", "9007199254740993", "0.1e1", ".5", "5.", "+1"]
    got = pc.cast(pa.array(texts), pa.float64()).to_numpy()
    assert np.array_equal(got, np.array([float(t) for t in texts]))


# ------------------------------------------------------------------------- equal to estimate
@pytest.mark.parametrize("path", sorted(SCENARIOS.glob("*.toml")), ids=lambda p: p.stem)
def test_a_row_that_changes_nothing_is_the_scenario_itself(tmp_path, path):
    """Every shipped scenario, run as a batch row with all cells empty, prints exactly the
    result columns of `estimate --format csv` (text equality: the same digits), the
    distribution and residence-time columns included (--distribution)."""
    result, rows = run(tmp_path, path, "kind,flow.h [m]\n,\n", "--distribution")
    assert result.exit_code == 0, result.output
    assert results_of(rows[0], distribution=True) == estimate_rows(path, distribution=True)[0]
    assert rows[0]["sigma_moments [m]"] != "" or "sigma_moments" in rows[0]["warnings"]
    assert rows[0]["error"] == ""


def _landslide_released(folder: Path, release: str, h: str = "1 m") -> Path:
    """The landslide scenario with ``flow.release = release`` (and depth ``h``), as a file."""
    text = Path(LANDSLIDE).read_text(encoding="utf-8").replace('h = "1 m"', f'h = "{h}"')
    text = text.replace("[flow]\n", f'[flow]\nrelease = "{release}"\n', 1)
    path = folder / f"released_{release.replace(' ', '_')}_{h.replace(' ', '_')}.toml"
    path.write_text(text, encoding="utf-8")
    return path


@pytest.mark.parametrize("release", ["surface", "bed", "0.3 m"])
def test_the_base_release_is_every_rows_release(tmp_path, release):
    """The rows were built without the base's flow.release: every row ran as a uniform release
    (a surface release in the base gave sigma_moments 0.150 m where estimate gives 0.079 m on a
    1 cm chute). A row that changes nothing is the scenario itself, the distribution columns
    included; a row that changes the depth keeps a surface release at its own surface (z0 = inf)
    and a height where it was."""
    base = _landslide_released(tmp_path, release)
    result, rows = run(tmp_path, base, "flow.h [m],flow.length [km]\n,\n0.5,\n", "--distribution")
    assert result.exit_code == 0, result.output
    assert results_of(rows[0], distribution=True) == estimate_rows(base, distribution=True)[0]
    deeper = _landslide_released(tmp_path, release, h="0.5 m")
    got, want = results_of(rows[1], distribution=True), estimate_rows(deeper, distribution=True)[0]
    got.pop("scenario"), want.pop("scenario")
    assert got == want
    uniform = estimate_rows(LANDSLIDE)[0]
    assert results_of(rows[0])["sigma_moments [m]"] != uniform["sigma_moments [m]"]


def test_a_base_release_height_above_a_rows_depth_fails_that_row_only(tmp_path):
    base = _landslide_released(tmp_path, "0.8 m")
    result, rows = run(tmp_path, base, "scenario,flow.h [m]\ndeep,1\nshallow,0.5\n")
    assert result.exit_code == 1, result.output
    assert rows[0]["error"] == "" and rows[0]["sigma_moments [m]"] != ""
    assert rows[1]["error"].startswith("flow.release: z0 = 0.8 m is outside the layer")


def test_a_row_whose_scales_overflow_leaves_the_other_rows_moments(tmp_path):
    """d = 1e300 mm makes D0 infinite: that row's moments cannot be computed, and say so. They
    were computed with the others in one vectorised call, which refused them all: every row of
    the sweep came out with empty sigma_moments and skewness (and the same note)."""
    result, rows = run(tmp_path, LANDSLIDE, "scenario,material.d [mm]\nfine,100\nhuge,1e300\nfine2,50\n")
    _, alone = run(tmp_path, LANDSLIDE, "scenario,material.d [mm]\nfine,100\nfine2,50\n")
    assert rows[0]["sigma_moments [m]"] != "" and rows[2]["skewness"] != ""
    for name in ("sigma_moments [m]", "skewness"):
        assert (rows[0][name], rows[2][name]) == (alone[0][name], alone[1][name])
    assert rows[1]["sigma_moments [m]"] == ""
    assert "the moments at the runout could not be computed" in rows[1]["warnings"]
    assert "could not be computed" not in rows[0]["warnings"] + rows[2]["warnings"]


def test_a_row_the_moments_refuse_leaves_the_other_rows_moments(tmp_path, monkeypatch):
    """The uniform-release moments of a chunk are one vectorised call: where it is refused (here
    made to refuse any call holding the row with d = 77 mm), the rows are redone in halves, so
    only that row loses its moments, with the solver's reason."""
    from granudisp.physics import moments

    _, alone = run(tmp_path, LANDSLIDE, "scenario,material.d [mm]\n" + "".join(f"r{k},{50 + k}\n" for k in range(9)))
    real = moments.uniform_release_moments
    marked = {}

    def refusing(alpha, c, b, tau, Pe):
        if np.any(tau == marked["tau"]):
            raise ArithmeticError("made to refuse")
        return real(alpha, c, b, tau, Pe)

    scene = load_scenario(LANDSLIDE)
    one = estimate(dataclasses.replace(scene, d=0.077), distribution=False)
    marked["tau"] = one.t_advection * one.D0 / one.h**2
    monkeypatch.setattr(moments, "uniform_release_moments", refusing)
    text = "scenario,material.d [mm]\n" + "".join(f"r{k},{50 + k}\n" for k in range(9)) + "bad,77\n"
    _, rows = run(tmp_path, LANDSLIDE, text)
    for k in range(9):
        assert rows[k]["sigma_moments [m]"] == alone[k]["sigma_moments [m]"] != ""
    assert rows[9]["sigma_moments [m]"] == "" and "(made to refuse)" in rows[9]["warnings"]


def test_a_release_column_sets_each_rows_release(tmp_path):
    """flow.release per row: a word or a height (in the cell, or bare in the header's unit), an
    empty cell the base's; each row is estimate's scenario with that release (the distribution
    columns included). Fails without the column: it was an unknown one."""
    base = _landslide_released(tmp_path, "bed")
    result, rows = run(tmp_path, base, "scenario,flow.release [cm]\nsurface,surface\nheight,30\nunit,0.3 m\n"
                                       "base,\nuniform,uniform\n", "--distribution")
    assert result.exit_code == 0, result.output
    for row, release in zip(rows, ("surface", "0.3 m", "0.3 m", "bed", "uniform")):
        want = estimate_rows(_landslide_released(tmp_path, release), distribution=True)[0]
        got = results_of(row, distribution=True)
        got.pop("scenario"), want.pop("scenario")
        assert got == want, release
    sigmas = {row["sigma_moments [m]"] for row in rows}
    assert len(sigmas) == 4  # four releases (the two 0.3 m rows the same)


@pytest.mark.parametrize("cell, message", [
    ("xyz", "flow.release: cannot read 'xyz' (expected a length, e.g. \"1 m\"); or one of \"uniform\", "
            "\"surface\", \"bed\""),
    ("0.3", "flow.release: bare number '0.3' has no unit (expected a height with its unit, e.g. \"0.3 m\", a "
            "unit in the header, flow.release [m], or one of \"uniform\", \"surface\", \"bed\")"),
    ("3 s", "flow.release: '3 s' has dimension [time]"),
    ("Surface", "flow.release: cannot read 'Surface'"),  # the words as the scenario file spells them
    ("2 m", "flow.release: z0 = 2.0 m is outside the layer"),
    ("-1 cm", "flow.release: z0 = -0.01 m is outside the layer"),
])
def test_a_bad_release_cell_fails_its_row_only(tmp_path, cell, message):
    result, rows = run(tmp_path, LANDSLIDE, f"scenario,flow.release\ngood,bed\nbad,{cell}\n")
    assert result.exit_code == 1, result.output
    assert rows[0]["error"] == "" and rows[0]["sigma_moments [m]"] != ""
    assert rows[1]["error"].startswith(message), rows[1]["error"]
    # the same words as estimate gives for the scenario file's flow.release, where a file can say it
    if cell in ("xyz", "3 s"):
        out = invoke("estimate", _landslide_released(tmp_path, cell), "--no-distribution")
        assert out.exit_code != 0 and message.split(": ", 1)[1] in out.output


def test_a_release_header_unit_must_be_a_length(tmp_path):
    result, rows = run(tmp_path, LANDSLIDE, "flow.release [s]\n3\n")
    assert result.exit_code != 0 and rows is None
    assert "flow.release" in result.output and "length" in result.output


def _reproduce(base_rows: str, target: str, tmp_path):
    result, rows = run(tmp_path, LANDSLIDE, base_rows)
    assert result.exit_code == 0, result.output
    got, want = results_of(rows[0]), estimate_rows(target)[0]
    for label in ("scenario", "kind", "profile"):
        got.pop(label), want.pop(label)
    return got, want


def test_rows_that_rebuild_other_scenarios_from_the_landslide_match_estimate_on_them(tmp_path):
    """Columns switch the model, the profile and the source of the speed; values in the units
    of the scenario files. The physics must agree to the last digit."""
    # the powder dryer: constant D, poiseuille profile
    got, want = _reproduce("material.d [um],flow.h [cm],flow.mean_speed [cm/s],flow.length [m],flow.profile.shape,"
                           "diffusivity.model,diffusivity.value [m^2/s],material.chi\n"
                           "200,2,5,6,poiseuille,constant,5e-6,\n", str(SCENARIOS / "powder_dryer.toml"), tmp_path)
    assert got == want
    # the chute: the incline replaces the landslide's mean speed; the mu(I) rheology gives it
    got, want = _reproduce("material.d [mm],material.chi,material.phi,flow.h [cm],flow.incline [deg],flow.length,"
                           "rheology.I0,rheology.theta0 [deg],rheology.theta2\n"
                           "0.5,0.04,0.6,1,24,1 m,0.279,20.9,32.76 deg\n", CHUTE, tmp_path)
    assert got == want
    # Hwang–Hogg: quadrature rows
    got, want = _reproduce("material.d [mm],flow.h [cm],flow.mean_speed [m/s],flow.length [m],diffusivity.model,"
                           "diffusivity.base [m^2/s],diffusivity.K [ms]\n"
                           "0.5,1,1,1,hwang-hogg,1e-6,4\n", HWANG_HOGG, tmp_path)
    assert got == want and got["method"] == "quadrature"


def test_units_in_the_header_and_in_cells_give_the_same_numbers(tmp_path):
    """The landslide's depth and speed in feet, km/h, cm, and as cells with their own unit
    (which override the header's): rows equal to the row in SI wherever the values are
    exactly the same floats (1 m = 100 cm exactly; 36 km/h = 10.000000000000002 m/s is not
    10 m/s, and the results must show that faithfully, as estimate does)."""
    text = ("scenario,flow.h [cm],flow.mean_speed [km/h]\n"
            "si,1 m,10 m/s\n"
            "header,100,36\n"
            "cells,1000 mm,36 km/h\n"
            "feet,3.2808398950131235 ft,\n")
    result, rows = run(tmp_path, LANDSLIDE, text)
    assert result.exit_code == 0, result.output
    si, header, cells, feet = rows
    assert results_of(si) | {"scenario": ""} == estimate_rows(LANDSLIDE)[0] | {"scenario": ""}
    assert header["h [m]"] == cells["h [m]"] == si["h [m]"] == "1.0"
    assert header["v_mean [m/s]"] == cells["v_mean [m/s]"] == repr(36 * (1000 / 3600))
    assert results_of(header) | {"scenario": ""} == results_of(cells) | {"scenario": ""}
    assert float(feet["h [m]"]) == pytest.approx(1.0, rel=1e-15)  # one rounding of ft -> m


# --------------------------------------------------------------------------- the header
@pytest.mark.parametrize("header, column, words", [
    ("flow.depth [m]", "flow.depth", "unknown column"),
    ("flow.h [s]", "flow.h", "header unit [s] has dimension [time]"),
    ("flow.h [furlongs per fortnight]", "flow.h", "header unit"),
    ("flow.incline [m]", "flow.incline", "is not an angle"),
    ("material.chi [1]", "material.chi", "plain number"),
    ("diffusivity.model [m]", "diffusivity.model", "is text"),
    ("flow.h [m],flow.h [cm]", "flow.h", "appears twice"),
    ("flow.profile.file", "flow.profile.file", "share the base scenario's profile table"),
    ("scenario,name", "name", "both scenario and name"),
    ("flow.h []", "flow.h", "empty unit"),
])
def test_a_bad_header_is_one_line_and_exit_2_before_any_row(tmp_path, header, column, words):
    old = tmp_path / "out.csv"
    old.write_text("old results\n")
    result, _ = run(tmp_path, LANDSLIDE, header + "\n" + ",".join(["1"] * (header.count(",") + 1)) + "\n")
    assert result.exit_code == 2
    line = result.stderr.strip()
    assert "\n" not in line and "Traceback" not in result.output
    assert line.startswith(f"error: {tmp_path / 'rows.csv'}: {column}: ") and words in line, line
    assert "expected" in line
    assert old.read_text() == "old results\n"  # untouched: nothing ran
    assert sorted(p.name for p in tmp_path.iterdir()) == ["out.csv", "rows.csv"]


def test_missing_or_empty_rows_file_and_bad_base_are_exit_2(tmp_path):
    result = invoke("batch", LANDSLIDE, tmp_path / "nope.csv", "-o", tmp_path / "out.csv")
    assert result.exit_code == 2 and result.stderr == f"error: {tmp_path / 'nope.csv'}: file not found\n"
    write(tmp_path / "empty.csv", "\n\n")
    result = invoke("batch", LANDSLIDE, tmp_path / "empty.csv", "-o", tmp_path / "out.csv")
    assert result.exit_code == 2 and "is empty (expected a header" in result.stderr
    result = invoke("batch", tmp_path / "base.toml", write(tmp_path / "r.csv", "flow.h [m]\n1\n"), "-o", "-")
    assert result.exit_code == 2 and result.stderr == f"error: {tmp_path / 'base.toml'}: file not found\n"
    assert not (tmp_path / "out.csv").exists()


def test_header_only_gives_header_only_output(tmp_path):
    result, rows = run(tmp_path, LANDSLIDE, "scenario,material.d [mm],flow.h [m]\n")
    assert result.exit_code == 0 and rows == []
    assert (tmp_path / "out.csv").read_text() == ",".join(["material.d [mm]", "flow.h [m]", *RESULT, "error", "warnings"]) + "\n"


# --------------------------------------------------------------------------- the output
def test_output_is_the_input_columns_then_the_result_columns_then_error(tmp_path):
    text = "material.d [mm] , scenario,kind,flow.h [m]\n100,a,slide,1\n"
    result, _ = run(tmp_path, LANDSLIDE, text)
    header = (tmp_path / "out.csv").read_text().splitlines()[0].split(",")
    # scenario and kind fill the result columns of the same name instead of appearing twice
    assert header == ["material.d [mm] ", "flow.h [m]", *RESULT, "error", "warnings"]
    row = table((tmp_path / "out.csv").read_text())[0]
    assert row["scenario"] == "a" and row["kind"] == "slide"


def test_dash_writes_to_standard_output(tmp_path):
    rows = write(tmp_path / "rows.csv", "scenario,flow.h [m]\none,1\ntwo,2\n")
    result = invoke("batch", LANDSLIDE, rows, "-o", "-")
    assert result.exit_code == 0 and result.stderr == ""
    out = table(result.stdout)
    assert [r["scenario"] for r in out] == ["one", "two"] and out[1]["h [m]"] == "2.0"
    assert list(tmp_path.iterdir()) == [rows]


def test_labels_with_commas_quotes_and_line_breaks_survive(tmp_path):
    text = 'scenario,flow.h [m]\n"a, b",1\n"say ""hi""",1\n"two\nlines",1\n'
    result, rows = run(tmp_path, LANDSLIDE, text)
    assert result.exit_code == 0
    assert [r["scenario"] for r in rows] == ["a, b", 'say "hi"', "two\nlines"]


# ---------------------------------------------------------------------------- row errors
def test_bad_rows_get_their_reason_and_the_good_rows_are_untouched(tmp_path):
    good = "1,36"
    cases = {  # label -> (cells, words expected in the error)
        "negative depth": ("-1,36", "flow.h: -1.0 m is not positive"),
        "nan": ("nan,36", "flow.h: 'nan' is not a finite number"),
        "no number": ("deep,36", "flow.h: cannot read 'deep'"),
        "wrong unit": ("3 kg,36", "flow.h: '3 kg' has dimension [mass] (expected a length"),
        "unknown unit": ("3 parsecz,36", "flow.h: cannot read '3 parsecz': unknown unit 'parsecz'"),
        "zero speed": ("1,0", "flow.mean_speed: 0.0 m/s is not positive"),
    }
    text = "scenario,flow.h [m],flow.mean_speed [km/h]\n" + f"first,{good}\n"
    text += "".join(f"{label},{cells}\n" for label, (cells, _) in cases.items()) + f"last,{good}\n"
    result, rows = run(tmp_path, LANDSLIDE, text)
    assert result.exit_code == 1
    assert result.stderr == f"error: {tmp_path / 'rows.csv'}: {len(cases)} of {len(cases) + 2} rows failed (their " \
                            "reason is in the error column)\n"
    assert [r["scenario"] for r in rows] == ["first", *cases, "last"]
    for row in rows[1:-1]:
        assert cases[row["scenario"]][1] in row["error"], row["error"]
        assert all(row[c] == "" for c in RESULT if c not in ("scenario", "kind")), row
    alone = run(tmp_path, LANDSLIDE, "scenario,flow.h [m],flow.mean_speed [km/h]\n" + f"first,{good}\n",
                name="alone.csv")[1][0]
    assert rows[0] == alone and results_of(rows[-1]) | {"scenario": "first"} == results_of(alone)


def test_cells_in_plain_number_columns_and_bare_numbers_in_unit_columns(tmp_path):
    text = "material.chi,flow.h,flow.length\n0.04 m,1 m,20 km\n0.04,1,\n0.04,inf m,\n0.04, 1 m + 20 cm ,\n"
    result, rows = run(tmp_path, LANDSLIDE, text)
    assert result.exit_code == 1
    assert rows[0]["error"].startswith("material.chi: '0.04 m' has a unit, but the field is a plain number")
    assert rows[1]["error"].startswith("flow.h: bare number '1' has no unit (expected a length: a unit in the "
                                       "header, e.g. flow.h [m], or in the cell")
    assert rows[2]["error"] == "flow.h: 'inf m' is not a finite number"
    # the one strict reader of scenario fields: a sum is refused, not evaluated
    assert rows[3]["error"] == "flow.h: cannot read ' 1 m + 20 cm ': unexpected '+' (expected a length, e.g. \"1 m\")"


def test_every_unreadable_cell_of_a_row_is_listed(tmp_path):
    # one problem per cell, in the header's order, joined by "; " in the error cell (the scenario
    # file lists them one per line); a row with one bad cell says only that one
    text = "scenario,flow.h [m],flow.mean_speed,flow.release\nthree,3e,2 kg,9 s\none,1,2 furlongs,\n"
    result, rows = run(tmp_path, LANDSLIDE, text)
    assert result.exit_code == 1
    assert rows[0]["error"] == "; ".join([
        "flow.h: '3e' has an exponent without its digits (expected a length, e.g. \"1 m\"; an exponent is "
        "written 3e2 for 300)",
        "flow.mean_speed: '2 kg' has dimension [mass] (expected a speed, e.g. \"10 m/s\")",
        "flow.release: '9 s' has dimension [time] (expected a length, e.g. \"1 m\"); or one of \"uniform\", "
        "\"surface\", \"bed\""])
    assert rows[1]["error"] == ("flow.mean_speed: '2 furlongs' has dimension [length] (expected a speed, "
                                "e.g. \"10 m/s\")")


def test_incline_outside_the_steady_range_and_unknown_model(tmp_path):
    text = "scenario,flow.incline [deg],diffusivity.model\nsteep,40,\nok,24,\nbad model,24,savage-day\n"
    result, rows = run(tmp_path, CHUTE, text)
    assert result.exit_code == 1
    assert "flow.incline: 40 deg is outside the steady-flow range" in rows[0]["error"]
    assert rows[1]["error"] == "" and results_of(rows[1]) == estimate_rows(CHUTE)[0] | {"scenario": "ok"}
    assert rows[2]["error"].startswith("diffusivity.model: 'savage-day' is not one of")


def test_rows_with_the_wrong_number_of_values_keep_their_place(tmp_path, monkeypatch):
    """pyarrow refuses a ragged row; the csv module takes over from there (in small chunks
    here, so that the hand-over lands mid-file) and the row gets its reason in place."""
    monkeypatch.setattr(csvio, "BLOCK_BYTES", 1 << 10)
    lines = [f"r{i},{1 + i / 1000}" for i in range(300)]
    lines[150] = "short"
    lines[220] = "long,1,2"
    result, rows = run(tmp_path, LANDSLIDE, "scenario,flow.h [m]\n" + "\n".join(lines) + "\n")
    assert result.exit_code == 1
    assert [r["scenario"] for r in rows] == [f"r{i}" if i not in (150, 220) else ("short" if i == 150 else "long")
                                             for i in range(300)]
    assert rows[150]["error"] == "row: 1 values, but the header has 2 columns (expected one value per column)"
    assert rows[220]["error"].startswith("row: 3 values")
    clean = [line for i, line in enumerate(lines) if i not in (150, 220)]
    _, expected = run(tmp_path, LANDSLIDE, "scenario,flow.h [m]\n" + "\n".join(clean) + "\n", name="clean.csv")
    assert [r for i, r in enumerate(rows) if i not in (150, 220)] == expected


def test_order_is_kept_across_many_chunks(tmp_path, monkeypatch):
    monkeypatch.setattr(csvio, "BLOCK_BYTES", 1 << 10)  # ~60 rows a chunk
    n = 2000
    text = "scenario,flow.h [m]\n" + "".join(f"{i},{-1 if i % 97 == 0 else 1 + i / n}\n" for i in range(n))
    result, rows = run(tmp_path, LANDSLIDE, text)
    assert result.exit_code == 1
    assert [r["scenario"] for r in rows] == [str(i) for i in range(n)]
    assert [r["error"] != "" for r in rows] == [i % 97 == 0 for i in range(n)]
    assert [r["h [m]"] for r in rows if r["error"] == ""] == [repr(1 + i / n) for i in range(n) if i % 97]


# --------------------------------------------------------- fields that replace each other
def test_switching_the_model_per_row(tmp_path):
    """The base uses Savage–Dai; a model column switches rows to constant D with a value
    column. A value in a row whose model does not read it is an error, not ignored."""
    text = ("scenario,diffusivity.model,diffusivity.value [m^2/s],material.chi\n"
            "constant,constant,0.01,\n"
            "savage,,,0.04\n"
            "forgot the model,,0.01,\n"
            "chi for constant,constant,0.01,0.04\n"
            "constant without value,constant,,\n")
    result, rows = run(tmp_path, LANDSLIDE, text)
    assert result.exit_code == 1
    constant = scenario_from_dict({
        "material": {"d": "10 cm"}, "diffusivity": {"model": "constant", "value": "0.01 m^2/s"},
        "flow": {"h": "1 m", "mean_speed": "10 m/s", "length": "20 km", "profile": {"shape": "bagnold"}}})
    assert rows[0]["D_eff [m^2/s]"] == repr(estimate(constant).D_eff) and rows[0]["diffusivity"] == "constant"
    assert results_of(rows[1]) == estimate_rows(LANDSLIDE)[0] | {"scenario": "savage"}
    assert rows[2]["error"] == ("diffusivity.value: given, but diffusivity model savage-dai does not use it "
                                "(expected diffusivity.model = constant, in this row or in the base scenario)")
    assert rows[3]["error"].startswith("material.chi: given, but diffusivity model constant does not use it")
    assert rows[4]["error"] == "diffusivity.value: missing (diffusivity model constant needs it)"


def test_alpha_and_named_shapes(tmp_path):
    text = ("scenario,flow.profile.shape,flow.profile.alpha\n"
            "alpha alone,,1.5\n"
            "couette,couette,\n"
            "both,bagnold,1.2\n"
            "power without alpha,power,\n")
    result, rows = run(tmp_path, LANDSLIDE, text)
    assert result.exit_code == 1
    assert rows[0]["profile"] == "power" and rows[0]["alpha"] == "1.5"
    landslide = estimate_rows(LANDSLIDE)[0]
    assert {k: rows[0][k] for k in ("D_eff [m^2/s]", "enhancement")} == \
        {k: landslide[k] for k in ("D_eff [m^2/s]", "enhancement")}  # alpha 1.5 is Bagnold: the same numbers
    assert rows[1]["alpha"] == "1.0" and rows[1]["enhancement"] == repr(1 / 30)
    assert rows[2]["error"].startswith("flow.profile.alpha: given with shape = 'bagnold', which fixes alpha = 1.5")
    assert rows[3]["error"].startswith("flow.profile.alpha: missing (shape = 'power' needs alpha")


def test_speed_and_rheology_columns(tmp_path):
    text = ("scenario,flow.mean_speed [m/s],rheology.theta0 [deg]\n"
            "speed,0.5,\n"
            "rheology unused,0.5,21\n"
            "steeper marginal angle,,21\n")
    result, rows = run(tmp_path, CHUTE, text)
    assert result.exit_code == 1
    assert rows[0]["v_mean [m/s]"] == "0.5" and rows[0]["error"] == ""  # replaces the chute's incline
    assert rows[1]["error"].startswith("rheology.theta0: given, but the mean speed does not come from the mu(I) "
                                       "rheology in this row")
    assert rows[2]["error"] == "" and float(rows[2]["v_mean [m/s]"]) < float(estimate_rows(CHUTE)[0]["v_mean [m/s]"])


def test_a_table_base_checks_depth_and_refuses_alpha(tmp_path):
    """The measured profile fixes depth and speed: agreeing within 1 % is fine (as in a
    scenario file); more is an error; alpha needs a shape column."""
    text = "scenario,flow.h [cm],flow.profile.alpha,flow.length [m]\nsame,2,,\noff,2.5,,\nalpha,,1.5,\nlonger,,,4\n"
    result, rows = run(tmp_path, DEM, text)
    assert result.exit_code == 1
    assert results_of(rows[0]) == estimate_rows(DEM)[0] | {"scenario": "same"}
    assert rows[1]["error"].startswith("flow.h: 0.025 (SI) disagrees with the profile table's 0.02 by more than 1 %")
    assert rows[2]["error"].startswith("flow.profile.alpha: given, but the base scenario's profile is a table")
    assert rows[3]["error"] == "" and rows[3]["length [m]"] == "4.0"


def test_method_closed_refuses_hwang_hogg_rows_and_quadrature_is_asked_for(tmp_path):
    result, rows = run(tmp_path, HWANG_HOGG, "flow.h [cm]\n1\n", "--method", "closed")
    assert result.exit_code == 1 and rows[0]["error"].startswith("diffusivity.model: no closed form for hwang-hogg")
    result, rows = run(tmp_path, LANDSLIDE, "flow.h [m]\n1\n", "--method", "quadrature")
    landslide = estimate_rows(LANDSLIDE)[0]
    assert result.exit_code == 0 and rows[0]["method"] == "quadrature"
    # quadrature against the closed form: 1e-13 relative (the engine's tested accuracy is 2e-15)
    assert float(rows[0]["D_eff [m^2/s]"]) == pytest.approx(float(landslide["D_eff [m^2/s]"]), rel=1e-13)


# ------------------------------------------------------------------------ atomic output
def test_a_failure_mid_run_leaves_the_old_results_intact(tmp_path, monkeypatch):
    """Chunks are written to a temporary file beside the target; a crash after some of them
    removes it and the old target stays as it was."""
    monkeypatch.setattr(csvio, "BLOCK_BYTES", 1 << 10)
    target = tmp_path / "out.csv"
    target.write_text("previous results\n")
    rows = write(tmp_path / "rows.csv", "flow.h [m]\n" + "".join(f"{1 + i / 3000!r}\n" for i in range(3000)))
    real, calls = batch.compose, []

    def crash_on_the_fifth_chunk(*args, **kwargs):
        calls.append(1)
        if len(calls) == 5:
            raise KeyboardInterrupt
        return real(*args, **kwargs)

    monkeypatch.setattr(batch, "compose", crash_on_the_fifth_chunk)
    with pytest.raises(KeyboardInterrupt):
        batch.run_batch(LANDSLIDE, rows, target)
    assert len(calls) >= 5  # the writer runs one chunk behind: a sixth may have started
    assert target.read_text() == "previous results\n"
    assert sorted(p.name for p in tmp_path.iterdir()) == ["out.csv", "rows.csv"]


def test_bad_quoting_found_mid_file_is_exit_2_and_leaves_the_target(tmp_path, monkeypatch):
    monkeypatch.setattr(csvio, "BLOCK_BYTES", 1 << 10)
    target = tmp_path / "out.csv"
    target.write_text("previous results\n")
    text = "scenario,flow.h [m]\n" + "".join(f"r{i},1\n" for i in range(300)) + '"unterminated,1\n'
    result, _ = run(tmp_path, LANDSLIDE, text)
    assert result.exit_code == 2 and "is not valid CSV" in result.stderr
    assert target.read_text() == "previous results\n"
    assert sorted(p.name for p in tmp_path.iterdir()) == ["out.csv", "rows.csv"]


def test_a_new_file_gets_ordinary_permissions(tmp_path):
    umask = os.umask(0o022)
    os.umask(umask)
    result, _ = run(tmp_path, LANDSLIDE, "flow.h [m]\n1\n")
    assert result.exit_code == 0
    assert (tmp_path / "out.csv").stat().st_mode & 0o777 == 0o666 & ~umask


def test_the_library_call_returns_a_summary(tmp_path):
    rows = write(tmp_path / "rows.csv", "scenario,flow.h [m]\ndeep,2\nbad,-1\n")
    buffer = io.BytesIO()
    summary = batch.run_batch(load_scenario(LANDSLIDE), rows, buffer)
    assert summary == batch.BatchSummary(rows=2, failed=1)
    assert buffer.getvalue().decode().count("\n") == 3


def test_a_name_column_labels_the_rows_and_is_echoed(tmp_path):
    result, rows = run(tmp_path, LANDSLIDE, "name,flow.h [m]\n  first run ,1\n,2\n")
    assert result.exit_code == 0
    assert [r["name"] for r in rows] == ["  first run ", ""]  # as given
    assert [r["scenario"] for r in rows] == ["first run", "Debris avalanche, fine debris"]  # empty: the base's


# ------------------------------------------------------------------------------ warnings
def test_warnings_column_is_last_and_says_what_estimate_says(tmp_path):
    """A row two grains deep is not silently labelled taylor: its warnings say so, in the words
    of `estimate --format csv` for the same scenario."""
    text = "scenario,material.d [m],flow.h [m]\nshallow,0.5,1\nfine,,1\nbad,,-1\n"
    result, rows = run(tmp_path, LANDSLIDE, text)
    assert result.exit_code == 1
    header = (tmp_path / "out.csv").read_text().splitlines()[0].split(",")
    assert header[-2:] == ["error", "warnings"]
    shallow, fine, bad = rows
    assert shallow["warnings"].startswith("only 2 grains deep") and shallow["regime"] == "taylor"
    assert fine["warnings"] == "" and bad["warnings"] == "" and bad["error"]
    scenario = tmp_path / "shallow.toml"
    scenario.write_text(Path(LANDSLIDE).read_text().replace('d = "10 cm"', 'd = "0.5 m"'))
    assert 'd = "0.5 m"' in scenario.read_text()
    assert estimate_rows(scenario)[0]["warnings"] == shallow["warnings"]


@pytest.mark.parametrize("size", [200 << 10, 3 * csvio.BLOCK_BYTES])
def test_a_cell_of_any_size_is_one_row_error(tmp_path, size):
    """A cell over the csv module's 128 KiB default, or over pyarrow's block (the csv module
    takes over there), is that row's error; the other rows run."""
    huge = "1" * size
    result, rows = run(tmp_path, LANDSLIDE, f"scenario,flow.h [m]\nbefore,1\nhuge,{huge}\nafter,2\n")
    assert result.exit_code == 1, result.output
    assert [r["scenario"] for r in rows] == ["before", "huge", "after"]
    assert rows[0]["error"] == rows[2]["error"] == "" and "is too long" in rows[1]["error"]


def test_progress_moves_within_a_chunk_of_distribution_rows(tmp_path, monkeypatch):
    """600 --distribution rows fit one chunk; the bar is updated after every piece of rows
    (the distribution itself is replaced by a no-op: only the pieces are tested here)."""
    from granudisp import transverse

    calls = []
    monkeypatch.setattr(batch._Progress, "update", lambda self, done, rows: calls.append((done, rows)))
    monkeypatch.setattr(transverse, "runout_distribution", lambda *args: None)
    rows = write(tmp_path / "rows.csv", "flow.h [m]\n" + "".join(f"{1 + i / 1000}\n" for i in range(600)))
    summary = batch.run_batch(LANDSLIDE, rows, tmp_path / "out.csv", distribution=True, progress=True)
    assert summary.rows == 600 and summary.failed == 0
    pieces = -(-600 // batch._DISTRIBUTION_PIECE_ROWS)
    assert [r for _, r in calls] == [min(600, (i + 1) * batch._DISTRIBUTION_PIECE_ROWS) for i in range(pieces)]
    assert all(a[0] < b[0] for a, b in zip(calls, calls[1:]))  # the bytes move forward each time


def test_the_readmes_sweep_example_runs_without_an_error(tmp_path):
    """The README's example rows file (the indented block that starts with its header) runs
    over the landslide with no failed row: its last row set a constant D with chi given and no
    value (material.chi given but not used; diffusivity.value missing), exit 1."""
    lines = (ROOT / "README.md").read_text(encoding="utf-8").splitlines()
    start = next(i for i, line in enumerate(lines) if line.startswith("    scenario,material.d [mm]"))
    block = []
    for line in lines[start:]:
        if not line.startswith("    "):
            break
        block.append(line.strip())
    result, rows = run(tmp_path, LANDSLIDE, "\n".join(block) + "\n")
    assert result.exit_code == 0, result.output
    assert len(rows) == len(block) - 1 and all(row["error"] == "" for row in rows)
