"""units: the one strict reader of quantities (scenario fields, batch cells, CSV headers).

What it reads, what it refuses (with which kind and which one-line message), and that the
vectorised column reader gives exactly the scalar reader's verdict for every cell.
Values are compared exactly (==): a quantity is one float multiplied by one conversion factor,
the same two operations on either path, so there is no rounding difference to allow for.
"""

from __future__ import annotations

import math
import warnings

import numpy as np
import pyarrow as pa
import pyarrow.compute as pc
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from granudisp import units
from granudisp.units import (ACCELERATION, ANGLE, DIFFUSIVITY, LENGTH, SPEED, TIME, UnitError, parse_quantity,
                             si_factor, to_si, to_si_many)


# ------------------------------------------------------------------------- accepted
@pytest.mark.parametrize("text, dimension, expected", [
    ("1 m", LENGTH, 1.0),
    ("36 km/h", SPEED, 36 * (1000 / 3600)),
    ("1 m^2/s", DIFFUSIVITY, 1.0),
    ("1 m**2 / s", DIFFUSIVITY, 1.0),
    ("1 m²/s", DIFFUSIVITY, 1.0),
    ("2 cm^2/s", DIFFUSIVITY, 2 * 1e-4),
    ("9.81 m/s^2", ACCELERATION, 9.81),
    ("9.81 m/s/s", ACCELERATION, 9.81),
    ("10 ms", TIME, 10 * 1e-3),
    ("0.5 rad", ANGLE, 0.5),
    ("180 deg", ANGLE, math.pi),
    ("180°", ANGLE, math.pi),
    (".5 mm", LENGTH, 0.5 * 1e-3),
    ("5. m", LENGTH, 5.0),
    ("+1.5e-3m", LENGTH, 1.5e-3),
    ("  1 m\t", LENGTH, 1.0),
    ("1   m", LENGTH, 1.0),
    ("2 in", LENGTH, 2 * 0.0254),
    ("3 µm", LENGTH, 3 * 1e-6),
    ("1 N m / N", LENGTH, 1.0),
    ("1 (m)", LENGTH, 1.0),
    ("1 m^(1/2) m^(1/2)", LENGTH, 1.0),
    ("0 m", LENGTH, 0.0),
    ("1e300 m", LENGTH, 1e300),
    ("3e-308 m", LENGTH, 3e-308),  # just above the smallest normal float
])
def test_quantities_that_are_read(text, dimension, expected):
    # expected is written as number * factor where the factor is not 1 (see the module docstring)
    assert parse_quantity(text, dimension) == pytest.approx(expected, rel=1e-15, abs=0)  # factor rounding only
    assert to_si(text, dimension) == parse_quantity(text, dimension)


def test_a_reciprocal_unit_is_read_as_granudisp_writes_it():
    """`1/s` is the SI unit granudisp writes for a rate (`rtd`'s `E [1/s]`); `1/(...)` is read as
    a reciprocal, while a number anywhere else in a unit stays an error."""
    from granudisp.fit import RATE

    assert units.to_si("2 1/s", RATE) == 2.0
    assert units.to_si("3 1/min", RATE) == pytest.approx(0.05, rel=1e-15)
    for text in ("2 2/s", "2 m/1", "2 s 1/s"):
        with pytest.raises(UnitError, match="a number belongs before the unit"):
            units.to_si(text, RATE)


def test_number_times_factor_exactly():
    """A quantity is its number times the unit's factor, bit for bit (batch multiplies a column
    of numbers by one header factor and must agree with a cell that carries the unit)."""
    for unit, dimension in [("km/h", SPEED), ("ft", LENGTH), ("mm", LENGTH), ("deg", ANGLE),
                            ("cm^2/s", DIFFUSIVITY), ("ms", TIME), ("um", LENGTH)]:
        factor = si_factor(unit, dimension)
        for x in (0.1, 1.0, 3.7, 1e-9, 123456.789):
            assert parse_quantity(f"{x!r} {unit}", dimension) == x * factor
            assert parse_quantity(repr(x), dimension, default_unit=unit) == x * factor


def test_negative_zero_keeps_its_sign_and_infinity_when_allowed():
    assert math.copysign(1.0, parse_quantity("-0 m", LENGTH)) == -1.0
    assert parse_quantity("inf m", LENGTH, finite=False) == math.inf
    assert parse_quantity("-Infinity km", LENGTH, finite=False) == -math.inf


def test_plain_numbers():
    assert parse_quantity("0.5", None) == 0.5
    assert parse_quantity(" -2e3 ", None) == -2000.0
    with pytest.raises(UnitError) as caught:
        parse_quantity("0.04 m", None)
    assert caught.value.kind == "dimension"
    assert str(caught.value) == "'0.04 m' has a unit, but the field is a plain number (expected a plain number, e.g. 0.5)"


@pytest.mark.parametrize("value, kind, message", [
    (True, "syntax", "True is not a number (expected a plain number, e.g. 0.5)"),
    ([[[1]]], "syntax", "an array is not a number (expected a plain number, e.g. 0.5)"),
    ({"a": 1}, "syntax", "a table is not a number (expected a plain number, e.g. 0.5)"),
    ("0.5", "syntax", "'0.5' is not a number (expected a plain number, e.g. 0.5)"),
    (10 ** 400, "too-large", "an integer of about 401 digits is too large for a float "
     "(expected a plain number below about 1.8e308)"),
    (float("nan"), "non-finite", "nan is not a finite number"),
    (float("inf"), "non-finite", "inf is not a finite number"),
    (1e-320, "too-small", "1e-320 is too small for a float to hold exactly (expected a plain number, zero or at "
     "least about 2.2e-308)"),
])
def test_plain_numbers_from_a_scenario_file_refused(value, kind, message):
    with pytest.raises(UnitError) as caught:
        units.plain_number(value)
    assert (caught.value.kind, str(caught.value)) == (kind, message)


def test_plain_numbers_from_a_scenario_file_read():
    assert units.plain_number(3) == 3.0 and isinstance(units.plain_number(3), float)
    assert units.plain_number(10 ** 300) == 1e300
    assert units.plain_number(-0.0) == 0.0 and units.plain_number(float("inf"), finite=False) == math.inf


def test_a_bare_number_takes_the_default_unit_or_is_refused():
    assert parse_quantity("5", LENGTH, default_unit="mm") == 5 * si_factor("mm", LENGTH)
    assert parse_quantity("5 m", LENGTH, default_unit="mm") == 5.0  # the cell's own unit wins
    with pytest.raises(UnitError) as caught:
        parse_quantity("5", LENGTH)
    assert caught.value.kind == "no-unit" and str(caught.value) == "'5' has no unit (expected a length, e.g. \"1 m\")"
    with pytest.raises(UnitError, match=r"^bare number 1\.0 has no unit \(expected a length") as caught:
        to_si(1.0, LENGTH)
    assert caught.value.kind == "no-unit"
    with pytest.raises(UnitError, match="^true is a boolean, not a quantity"):
        to_si(True, LENGTH)


# ------------------------------------------------------------------------- refused
REFUSED = [  # text, dimension, kind, message (exact)
    ("1,5 m", LENGTH, "syntax", "'1,5 m' is not a number with a unit (expected a decimal point, e.g. \"1.5 m\")"),
    ("-1,25", None, "syntax", "'-1,25' is not a number with a unit (expected a decimal point, e.g. \"-1.25\")"),
    ("2^2 m", LENGTH, "arithmetic", "'2^2 m' has arithmetic in its number (expected one decimal number, e.g. \"4 m\")"),
    # a date (a Parquet date column as text): not "2019 -01", computed from its first two parts
    ("2020-01-01", LENGTH, "arithmetic",
     "'2020-01-01' has arithmetic in its number (expected one decimal number, e.g. \"1 m\")"),
    ("4^0.5 m", LENGTH, "arithmetic",
     "'4^0.5 m' has arithmetic in its number (expected one decimal number, e.g. \"2 m\")"),
    ("10**2 cm", LENGTH, "arithmetic",
     "'10**2 cm' has arithmetic in its number (expected one decimal number, e.g. \"100 cm\")"),
    ("2 * 3 m", LENGTH, "arithmetic",
     "'2 * 3 m' has arithmetic in its number (expected one decimal number, e.g. \"6 m\")"),
    ("10**400 m", LENGTH, "arithmetic",
     "'10**400 m' has arithmetic in its number (expected one decimal number, e.g. \"1 m\")"),
    ("m", LENGTH, "no-number", "'m' has no number (expected a number before the unit, e.g. \"1 m\")"),
    ("km/h", SPEED, "no-number", "'km/h' has no number (expected a number before the unit, e.g. \"1 km/h\")"),
    ("deep", LENGTH, "syntax", "cannot read 'deep' (expected a length, e.g. \"1 m\")"),
    ("1 m\x00", LENGTH, "syntax", "'1 m\\x00' contains the invisible character U+0000 (expected a length, e.g. \"1 m\")"),
    ("1\u00a0m", LENGTH, "syntax", "'1\\xa0m' contains the invisible character U+00A0 (expected a length, e.g. \"1 m\")"),
    ("1 m\n", LENGTH, "syntax", "'1 m\\n' contains the invisible character U+000A (expected a length, e.g. \"1 m\")"),
    ("", LENGTH, "empty", "is empty (expected a length, e.g. \"1 m\")"),
    (" \t ", LENGTH, "empty", "is empty (expected a length, e.g. \"1 m\")"),
    ("1" + "0" * 399 + " m", LENGTH, "too-long",
     "'1000000000000000000000000000000000000000'… (402 characters) is too long (expected a length, e.g. \"1 m\", "
     "at most 200 characters)"),
    ("1e400 m", LENGTH, "too-large",
     "'1e400 m' is too large for a float (expected a length, e.g. \"1 m\", below about 1.8e308 in SI units)"),
    ("1e306 km", LENGTH, "too-large",  # finite as written, infinite in SI units
     "'1e306 km' is too large for a float (expected a length, e.g. \"1 m\", below about 1.8e308 in SI units)"),
    ("1e-320 m", LENGTH, "too-small",
     "'1e-320 m' is too small for a float to hold exactly (expected a length, e.g. \"1 m\", zero or at least "
     "about 2.2e-308 in SI units)"),
    ("1e-400 m", LENGTH, "too-small",
     "'1e-400 m' is too small for a float to hold exactly (expected a length, e.g. \"1 m\", zero or at least "
     "about 2.2e-308 in SI units)"),
    ("inf m", LENGTH, "non-finite", "'inf m' is not a finite number"),
    ("nan m", LENGTH, "non-finite", "'nan m' is not a finite number"),
    ("nan", None, "non-finite", "'nan' is not a finite number"),
    ("1 blorp", LENGTH, "unknown-unit", "cannot read '1 blorp': unknown unit 'blorp' (expected a length, e.g. \"1 m\")"),
    ("1 kg", LENGTH, "dimension", "'1 kg' has dimension [mass] (expected a length, e.g. \"1 m\")"),
    ("1 m^(1/2)", LENGTH, "dimension", "'1 m^(1/2)' has dimension [length] ** 0.5 (expected a length, e.g. \"1 m\")"),
    # a composite dimension is named: pint's e is the elementary charge, "[current] * [time]" alone
    ("3 e", LENGTH, "dimension",
     "'3 e' has dimension [current] * [time], that of a charge (expected a length, e.g. \"1 m\")"),
    ("3 m/s", LENGTH, "dimension",
     "'3 m/s' has dimension [length] / [time], that of a speed (expected a length, e.g. \"1 m\")"),
    # an exponent left without its digits is said so, not read as 3 elementary charges
    ("3e", LENGTH, "syntax",
     "'3e' has an exponent without its digits (expected a length, e.g. \"1 m\"; an exponent is written 3e2 for 300)"),
    ("-2.5E m", LENGTH, "syntax",
     "'-2.5E m' has an exponent without its digits (expected a length, e.g. \"1 m\"; an exponent is written 3e2 "
     "for 300)"),
    ("28 percent", ANGLE, "dimension", "'28 percent' is not an angle (expected an angle, e.g. \"28 deg\")"),
    ("28 dimensionless", ANGLE, "dimension",
     "'28 dimensionless' is not an angle (expected an angle, e.g. \"28 deg\")"),
    ("1 m + 20 cm", LENGTH, "syntax", "cannot read '1 m + 20 cm': unexpected '+' (expected a length, e.g. \"1 m\")"),
    ("1 m 2", LENGTH, "syntax",
     "cannot read '1 m 2': unexpected '2' (a number belongs before the unit) (expected a length, e.g. \"1 m\")"),
    ("1 (m", LENGTH, "syntax", "cannot read '1 (m': unbalanced parentheses (expected a length, e.g. \"1 m\")"),
    ("1 m)", LENGTH, "syntax", "cannot read '1 m)': unbalanced parentheses (expected a length, e.g. \"1 m\")"),
    ("1 m^", LENGTH, "syntax",
     "cannot read '1 m^': an exponent must be a number, e.g. m^2 (expected a length, e.g. \"1 m\")"),
    ("1 m^x", LENGTH, "syntax",
     "cannot read '1 m^x': an exponent must be a number, e.g. m^2 (expected a length, e.g. \"1 m\")"),
    ("1 m**", LENGTH, "syntax",
     "cannot read '1 m**': an exponent must be a number, e.g. m^2 (expected a length, e.g. \"1 m\")"),
    ("1 m/", LENGTH, "syntax",
     "cannot read '1 m/': a unit is missing after an operator (expected a length, e.g. \"1 m\")"),
    ("1 m;", LENGTH, "syntax", "cannot read '1 m;': ';' is not allowed in a unit (expected a length, e.g. \"1 m\")"),
    ("1 " + "(" * 9 + "m" + ")" * 9, LENGTH, "syntax",
     "cannot read '1 (((((((((m)))))))))': parentheses nested too deeply (expected a length, e.g. \"1 m\")"),
    ("0x10 m", LENGTH, "unknown-unit", "cannot read '0x10 m': unknown unit 'x10' (expected a length, e.g. \"1 m\")"),
    ("1_000 m", LENGTH, "unknown-unit", "cannot read '1_000 m': unknown unit '_000' (expected a length, e.g. \"1 m\")"),
    ("١ m", LENGTH, "syntax", "cannot read '١ m' (expected a length, e.g. \"1 m\")"),  # only ASCII digits
]


@pytest.mark.parametrize("text, dimension, kind, message", REFUSED)
def test_what_is_refused_and_why(text, dimension, kind, message):
    with pytest.raises(UnitError) as caught:
        parse_quantity(text, dimension)
    assert caught.value.kind in units.KINDS
    assert (caught.value.kind, str(caught.value)) == (kind, message)
    assert "\n" not in str(caught.value)


@pytest.mark.parametrize("unit, dimension, kind, message", [
    ("kg", LENGTH, "dimension", "'kg' has dimension [mass] (expected a length, e.g. \"1 m\")"),
    ("m", ANGLE, "dimension", "'m' is not an angle (expected an angle, e.g. \"28 deg\")"),
    ("blorp", LENGTH, "unknown-unit", "cannot read unit 'blorp': unknown unit 'blorp' (expected a length, e.g. \"1 m\")"),
    ("m + cm", LENGTH, "syntax", "cannot read unit 'm + cm': unexpected '+' (expected a length, e.g. \"1 m\")"),
    ("2 m", LENGTH, "syntax",
     "cannot read unit '2 m': unexpected '2' (a number belongs before the unit) (expected a length, e.g. \"1 m\")"),
    ("", LENGTH, "empty", "is empty (expected a length, e.g. \"1 m\")"),
    ("km^300/m^300", LENGTH, "dimension", "'km^300/m^300' has dimension dimensionless (expected a length, e.g. \"1 m\")"),
])
def test_header_units_refused(unit, dimension, kind, message):
    with pytest.raises(UnitError) as caught:
        si_factor(unit, dimension)
    assert (caught.value.kind, str(caught.value)) == (kind, message)


def test_header_units_read():
    assert si_factor("mm", LENGTH) == pytest.approx(1e-3, rel=1e-15)  # pint's factor, one rounding
    assert si_factor(" km/h ", SPEED) == pytest.approx(1 / 3.6, rel=1e-15)
    assert si_factor("km^300/km^299", LENGTH) == pytest.approx(1e3, rel=1e-12)  # pint cancels; 300 roundings at most


def test_dead_dimension_table_is_gone():
    assert not hasattr(units, "DIMENSIONS")  # nothing imported it


# ------------------------------------------------------------------------ columns
def scalar_verdict(cell, dimension, header_unit=None, finite=True):
    """What parse_quantity says of one cell, with an empty cell as "not given" (nan, no error)."""
    if cell is None or not cell.strip(" \t"):
        return None
    try:
        return parse_quantity(cell, dimension, default_unit=header_unit, finite=finite)
    except UnitError as error:
        return error


def assert_same_verdicts(cells, dimension, header_unit=None, finite=True):
    values, errors = to_si_many(cells, dimension, header_unit, finite=finite)
    assert values.shape == (len(cells),) and values.dtype == np.float64
    for i, cell in enumerate(cells):
        verdict = scalar_verdict(cell, dimension, header_unit, finite)
        if verdict is None:
            assert math.isnan(values[i]) and i not in errors, (cell, values[i], errors.get(i))
        elif isinstance(verdict, UnitError):
            assert i in errors and math.isnan(values[i]), (cell, values[i])
            assert (errors[i].kind, str(errors[i])) == (verdict.kind, str(verdict)), cell
        else:
            assert i not in errors, (cell, errors[i])
            # exact, sign of zero included: the same float operations on both paths
            assert values[i] == verdict and math.copysign(1, values[i]) == math.copysign(1, verdict), (cell, values[i])


EXAMPLE_CELLS = ([case[0] for case in REFUSED] +
                 ["1 m", "36 km/h", "3", "-0", "-0 m", "0", "1e-320", "1e-400", "5e-324 km", "1e308", "1e306",
                  "  7  ft ", "1\tm", "1 \tm", "1m", "", None, " ", "inf", "-inf", "nan", "2^2", "1 ,5 m", "1 m/s",
                  "1 deg", "1 kg", "1.5.2 m", "1e5", "1e5e5 m", "1 e5", "+", "-", ".", "e5", "1 m*", "1 mm mm"])


@pytest.mark.parametrize("header_unit", [None, "mm"])
@pytest.mark.parametrize("finite", [True, False])
def test_column_reader_agrees_with_the_scalar_reader_on_the_examples(header_unit, finite):
    assert_same_verdicts(EXAMPLE_CELLS, LENGTH, header_unit, finite)
    assert_same_verdicts([c for c in EXAMPLE_CELLS], ANGLE, None if header_unit is None else "deg", finite)


def test_column_reader_of_plain_numbers():
    assert_same_verdicts(EXAMPLE_CELLS, None)
    values, errors = to_si_many(["0.5", "1 m", "", "2e3"], None)
    assert values[0] == 0.5 and values[3] == 2000.0 and math.isnan(values[2]) and set(errors) == {1}
    with pytest.raises(ValueError):
        to_si_many(["1"], None, header_unit="m")


def test_column_reader_inputs():
    expected = to_si_many(["1 m", None, "2 mm"], LENGTH)[0]
    for cells in (pa.array(["1 m", None, "2 mm"]), pa.array(["1 m", None, "2 mm"], pa.large_string()),
                  np.array(["1 m", None, "2 mm"], dtype=object), pa.array(["x", "1 m", None, "2 mm"])[1:],
                  pa.chunked_array([["1 m"], [None, "2 mm"]])):
        values, errors = to_si_many(cells, LENGTH)
        np.testing.assert_array_equal(values, expected)  # exact: the same cells
        assert errors == {}
    values, errors = to_si_many([], LENGTH)
    assert values.shape == (0,) and errors == {}


def test_column_reader_refuses_a_bad_header_unit_for_the_whole_column():
    with pytest.raises(UnitError) as caught:
        to_si_many(["1"], LENGTH, header_unit="kg")
    assert caught.value.kind == "dimension"


def test_the_common_units_have_exactly_pints_factors():
    """COMMON_FACTORS reads the usual units without importing pint: each entry must be the
    factor pint gives for that unit and dimension, to the bit (a value read in them is then the
    same float either way), and an entry asked for as another dimension must still get pint's
    refusal."""
    by_si_unit = {d.si_unit: d for d in (units.LENGTH, units.SPEED, units.DIFFUSIVITY, units.TIME,
                                         units.ACCELERATION, units.ANGLE, units.MASS_FLOW, units.DENSITY)}
    assert {si for _, si in units.COMMON_FACTORS} <= set(by_si_unit)
    for (unit, si_unit), factor in units.COMMON_FACTORS.items():
        from_pint = units._pint_factor(unit, by_si_unit[si_unit])
        assert isinstance(from_pint, float) and from_pint == factor, (unit, si_unit, from_pint, factor)
    units._unit_factor.cache_clear()
    assert units._unit_factor("km/h", units.LENGTH) == units._pint_factor("km/h", units.LENGTH)
    assert units._unit_factor("km/h", units.LENGTH)[0] == "dimension"
    assert units._unit_factor("m²/s", units.DIFFUSIVITY) == 1.0 and units._unit_factor("°", units.ANGLE) == \
        units._pint_factor("degree", units.ANGLE)


def test_reading_the_common_units_does_not_import_pint():
    """The start-up saving itself: a scenario in the common units (here a shipped one), read and
    estimated in a fresh interpreter, leaves pint unimported."""
    import subprocess
    import sys
    from pathlib import Path

    scenario = Path(__file__).resolve().parents[1] / "scenarios" / "landslide.toml"
    code = ("import sys; from granudisp.scenario import load_scenario; from granudisp import pipeline; "
            f"pipeline.estimate(load_scenario({str(scenario)!r}), 'auto', False, distribution=False); "
            "print('pint' in sys.modules)")
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True)
    assert out.stdout.strip() == "False", out.stderr


def test_column_reader_looks_each_distinct_unit_up_once():
    units._unit_factor.cache_clear()
    cells = [f"{i} {unit}" for i in range(3000) for unit in ("m", "cm", "ft")]
    values, errors = to_si_many(cells, LENGTH, header_unit="mm")
    assert errors == {} and values[3] == 1.0 and values[5] == 1.0 * si_factor("ft", LENGTH)
    assert units._unit_factor.cache_info().misses == 4  # m, cm, ft and the header's mm


# ----------------------------------------------------------------- property tests
#: Pieces that quantity-like text is made of, so random text often comes close to valid.
PIECES = st.sampled_from(["1", "0", "2.5", "-", "+", ".", "e", "E", "5", "e-3", "1e400", "inf", "nan", " ", "\t",
                          "m", "mm", "km", "h", "s", "/", "*", "^", "**", "2", "(", ")", ",", "²", "°", "deg", "kg",
                          "µ", "\x00", "\n", "\r", "\u00a0", "\u200b", "blorp", "in", "ft", "_", "x", "0" * 30, "١"])
QUANTITY_LIKE = st.lists(PIECES, max_size=12).map("".join)
ANY_TEXT = st.text(max_size=300)


@settings(max_examples=300, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(st.lists(st.one_of(QUANTITY_LIKE, ANY_TEXT, st.none()), max_size=20),
       st.sampled_from([(LENGTH, None), (LENGTH, "mm"), (SPEED, "km/h"), (ANGLE, "deg"), (None, None)]),
       st.booleans())
def test_column_reader_agrees_with_the_scalar_reader_on_random_text(cells, dimension_and_header, finite):
    dimension, header_unit = dimension_and_header
    assert_same_verdicts(cells, dimension, header_unit, finite)


@settings(max_examples=500, deadline=None)
@given(st.one_of(QUANTITY_LIKE, ANY_TEXT, st.text(min_size=150, max_size=2000)),
       st.sampled_from([LENGTH, SPEED, DIFFUSIVITY, ANGLE, None]))
def test_fuzz_only_unit_errors_and_no_warnings(text, dimension):
    """Any text: a finite float or a UnitError with a known kind and a one-line message;
    never another exception, never a warning (pytest turns RuntimeWarning into an error, and
    every other warning is recorded here)."""
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        try:
            value = parse_quantity(text, dimension)
        except UnitError as error:
            assert error.kind in units.KINDS
            assert "\n" not in str(error) and len(str(error)) < 400
        else:
            assert math.isfinite(value)
        try:
            si_factor(text, LENGTH if dimension is None else dimension)
        except UnitError as error:
            assert error.kind in units.KINDS and "\n" not in str(error)
    assert caught == []


# ------------------------------------------------------------- numeric columns (Parquet, DataFrames)
NUMERIC_UNITS = [(units.LENGTH, "m"), (units.LENGTH, "km"), (units.LENGTH, "µm"), (units.LENGTH, None),
                 (units.SPEED, "km/h"), (units.ANGLE, "deg"), (None, None), (units.DIFFUSIVITY, "cm^2/s")]


@settings(max_examples=150, deadline=None)
@given(st.lists(st.floats(allow_nan=True, allow_infinity=True) | st.sampled_from(
    [0.0, -0.0, 5e-324, -5e-324, 2.2e-308, 1e-310, 1.7e308, -1.7e308, 1e300, 1e-300, 1.0]) | st.none(), max_size=40),
    st.sampled_from(NUMERIC_UNITS))
def test_numeric_cells_get_the_verdicts_of_their_texts(numbers, dimension_and_unit):
    """A float64 column is read as its cells' shortest round-trip texts would be (what the CSV
    of the same table holds): the same SI values bit for bit and the same messages, for zero,
    subnormals, overflow in the unit factor, infinities, NaN and null (empty cells)."""
    dimension, unit = dimension_and_unit
    column = pa.array(numbers, type=pa.float64())
    text = pc.if_else(pc.is_nan(column), pa.scalar(None, pa.float64()), column).cast(pa.string())
    values, errors = units.to_si_many(column, dimension, header_unit=unit)
    expected_values, expected_errors = units.to_si_many(text, dimension, header_unit=unit)
    np.testing.assert_array_equal(values, expected_values)  # nan where nan, otherwise identical bits
    assert np.array_equal(np.signbit(values), np.signbit(expected_values))
    assert {i: (e.kind, str(e)) for i, e in errors.items()} == \
        {i: (e.kind, str(e)) for i, e in expected_errors.items()}
