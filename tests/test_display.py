"""display.py: numbers as CSV and JSON text, readable units for people, the header convention."""

from __future__ import annotations

import json
import math

import numpy as np
import pytest

from granudisp.display import DISPLAY_UNITS, HEADER, format_number, json_value, readable, readable_many


@pytest.mark.parametrize("value", [0.1, 1e-7, 1.5e11, 123456789012345678.0, 5e-324, -0.0, 2.0, 1 / 3])
def test_format_number_round_trips_every_float(value):
    text = format_number(value)
    assert text == repr(value) and float(text) == value


def test_format_number_of_absent_values_and_infinity():
    assert format_number(None) == "" and format_number(math.nan) == ""
    assert format_number(math.inf) == "inf" and format_number(-math.inf) == "-inf"
    assert format_number(3) == "3.0"  # numbers are floats in the CSV


def test_json_value_is_valid_json_for_every_number():
    values = [None, math.nan, math.inf, -math.inf, 1.25, 7, "text"]
    shown = [json_value(v) for v in values]
    assert shown == [None, None, "inf", "-inf", 1.25, 7, "text"]
    assert json.loads(json.dumps(shown, allow_nan=False)) == shown


@pytest.mark.parametrize("value, unit, text", [
    (12500.0, "m", "12.5 km"), (0.0316227766, "m", "3.162 cm"), (2e-7, "m", "0.2 µm"),
    (0.05, "m/s", "5 cm/s"), (1e-6, "m^2/s", "1 mm²/s"), (7200.0, "s", "2 h"), (3.15576e7 * 2, "s", "2 yr"),
    (0.5, "", "0.5"), (1234.5678, "kg", "1235"), (None, "m", "—"), (math.nan, "s", "—"),
    (math.inf, "s", "∞ (diverges)"), (-12500.0, "m", "-12.5 km"),
])
def test_readable_keeps_numbers_near_one_to_a_thousand(value, unit, text):
    assert readable(value, unit) == text


def test_display_units_are_ordered_from_the_largest():
    for choices in DISPLAY_UNITS.values():
        factors = [factor for _, factor in choices]
        assert factors == sorted(factors, reverse=True) and 1.0 in factors  # the SI unit itself is a choice


@pytest.mark.parametrize("cell, name, unit", [
    ("flow.h [ft]", "flow.h", "ft"), ("  z [m]  ", "z", "m"), ("name", "name", None), ("v [m/s]", "v", "m/s"),
    ("D [ m^2/s ]", "D", " m^2/s "), ("x []", "x", ""),
])
def test_header_splits_name_and_unit(cell, name, unit):
    match = HEADER.match(cell)
    assert match and (match["name"], match["unit"]) == (name, unit)


@pytest.mark.parametrize("cell", ["a [m] [s]", "a [m", "a ]m[", "[m] a"])
def test_header_refuses_misplaced_brackets(cell):
    assert HEADER.match(cell) is None


def test_readable_many_is_readable_of_each_value():
    """The batch warnings format many values at once: the same texts as one at a time, over
    twenty-four decades, both signs, zero, nan, the infinities and each unit's boundaries."""
    rng = np.random.default_rng(3)
    values = np.concatenate([10 ** rng.uniform(-12, 12, 5000) * rng.choice([-1, 1], 5000),
                             [0.0, -0.0, np.nan, np.inf, -np.inf, 5e-324, 1.7e308],
                             [f * k for unit in DISPLAY_UNITS.values() for _, f in unit for k in (1, np.nextafter(1, 0))]])
    for unit in (*DISPLAY_UNITS, "1"):
        assert readable_many(values, unit) == [readable(float(v), unit) for v in values], unit
