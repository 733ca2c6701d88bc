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
    assert rows[0] == [*Result.columns(), "warnings"]
    by_column = dict(zip(rows[0], rows[1]))
    data = json.loads(json_text([result]))[0]
    assert float(by_column["D_eff [m^2/s]"]) == data["quantities"]["D_eff"]["value"] == result.D_eff
    assert data["quantities"]["D_eff"]["unit"] == "m^2/s" and data["regime"] == result.regime


def test_json_is_always_a_strict_list_with_null_and_a_reason_for_infinity(landslide):
    import dataclasses

    from granudisp import report

    assert report.json_value(math.inf) is None and report.json_value(math.nan) is None and report.json_value(2.0) == 2.0
    divergent = estimate(dataclasses.replace(landslide, profile="power", alpha=4.5))
    one = json.loads(json_text([divergent]))
    assert isinstance(one, list) and len(one) == 1
    assert one[0]["quantities"]["D_eff"]["value"] is None
    assert any("D_eff" in w and "written as null" in w for w in one[0]["warnings"])
    two = json.loads(json_text([divergent, estimate(landslide)]))
    assert len(two) == 2 and "Infinity" not in json_text([divergent])  # strict: allow_nan=False


def test_warnings_are_the_last_csv_column_and_check_comes_before_them(landslide):
    import dataclasses

    shallow = estimate(dataclasses.replace(landslide, d=0.5), check=True)  # h = 1 m: two grains deep
    header, row = list(csv.reader(io.StringIO(csv_text([shallow]))))
    assert header[-1] == "warnings" and header[-6:-1] == ["check_closed_enhancement", "check_closed_D_eff [m^2/s]",
                                                           "check_quadrature_enhancement",
                                                           "check_quadrature_D_eff [m^2/s]", "check_relative_difference"]
    cells = dict(zip(header, row))
    assert cells["warnings"].startswith("only 2 grains deep") and cells["regime"]
    assert float(cells["check_closed_D_eff [m^2/s]"]) == shallow.check["closed"]["D_eff"]


def test_the_warning_column_flags_overflow_and_underflow():
    import numpy as np

    from granudisp.report import warning_column

    values = {"h": np.array([1.0, 1.0]), "length": np.array([10.0, np.nan]), "D0": np.array([0.0, 1.0]),
              "D_eff": np.array([np.inf, 1.0]), "v_mean": np.array([1.0, np.inf]), "t_mix": np.array([1.0, 1.0])}
    column = warning_column(values, [True, True])
    assert "D0 is zero: a float overflowed or underflowed" in column[0]
    assert "v_mean is infinite" in column[1] and "t_advection" not in column[1]  # no length: not expected
    assert list(warning_column(values, [False, False])) == ["", ""]  # a row with an error has no warnings
