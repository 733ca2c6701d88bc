"""report.py and display.py: the writers read the same Result fields; numbers keep every digit."""

from __future__ import annotations

import csv
import io
import json
import math
from granudisp import estimate
from granudisp.display import format_number, json_value, readable
from granudisp.model import Result
from granudisp.report import csv_text, json_text


def test_format_number_is_repr_and_round_trips():
    for x in (0.1, 1e-7, 123456789012345.6, -2.5e300, 5e-324):
        assert format_number(x) == repr(x) and float(format_number(x)) == x
    assert format_number(math.inf) == "inf" and format_number(None) == "" and format_number(math.nan) == ""


def test_json_value_and_readable():
    assert json_value(math.inf) == "inf" and json_value(-math.inf) == "-inf" and json_value(math.nan) is None
    assert readable(12500.0, "m") == "12.5 km" and readable(0.003, "m") == "3 mm"
    assert readable(None, "m") == "—" and readable(math.inf, "m^2/s") == "∞ (diverges)"


def test_csv_and_json_carry_the_same_numbers(landslide):
    result = estimate(landslide)
    rows = list(csv.reader(io.StringIO(csv_text([result]))))
    assert rows[0] == Result.columns()
    by_column = dict(zip(rows[0], rows[1]))
    data = json.loads(json_text([result]))
    assert float(by_column["D_eff [m^2/s]"]) == data["quantities"]["D_eff"]["value"] == result.D_eff
    assert data["quantities"]["D_eff"]["unit"] == "m^2/s" and data["regime"] == result.regime
