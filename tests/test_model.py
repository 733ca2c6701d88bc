"""model.py: the types every layer shares — scenes, their columns, results and their field
tables — and the contracts between them (names, units, order of the CSV columns)."""

from __future__ import annotations

import dataclasses
import math

import numpy as np
import pytest

from granudisp import units
from granudisp.model import (FIELD_DIMENSIONS, NUMERIC_FIELDS, PROFILE_SHAPES, RESULT_ARRAYS, SI_UNITS, TEXT_ARRAYS,
                             ColumnResults, EstimateError, Result, ScenarioError, Scene, SceneColumns)
from granudisp.physics.profiles import SHAPES, TableProfile

SCENE = Scene(name="slide", profile="bagnold", diffusivity="hwang-hogg", alpha=1.5, d=0.1, h=1.0, mean_speed=10.0,
              length=2e4, D_base=1e-6, K=0.01, release_z=0.3)


def test_every_numeric_field_is_a_scene_attribute_with_a_dimension_and_a_unit():
    attributes = {f.name for f in dataclasses.fields(Scene)}
    assert set(NUMERIC_FIELDS) <= attributes
    assert set(FIELD_DIMENSIONS) == set(NUMERIC_FIELDS) == set(SI_UNITS)
    for name, dimension in FIELD_DIMENSIONS.items():
        assert SI_UNITS[name] == ("" if dimension is None else dimension.si_unit)
    # schema paths are unique and sectioned
    paths = list(NUMERIC_FIELDS.values())
    assert len(set(paths)) == len(paths) and all(path.count(".") >= 1 for path in paths)
    assert FIELD_DIMENSIONS["h"] is units.LENGTH and FIELD_DIMENSIONS["chi"] is None


def test_the_profile_shapes_are_the_registrys():
    assert PROFILE_SHAPES == tuple(SHAPES)


def test_columns_hold_the_scenes_numbers_with_nan_for_absent_fields():
    other = dataclasses.replace(SCENE, name="other", h=2.0, K=None, release_z=None, profile="power", alpha=0.7)
    columns = SceneColumns.from_scenes([SCENE, other])
    assert len(columns) == 2 and columns.table is None
    assert list(columns.profile) == ["bagnold", "power"] and list(columns.diffusivity) == ["hwang-hogg"] * 2
    assert set(columns.numeric) == set(NUMERIC_FIELDS) | {"release_z"}
    assert columns.numeric["h"].tolist() == [1.0, 2.0] and columns.numeric["alpha"].tolist() == [1.5, 0.7]
    assert columns.numeric["K"][0] == 0.01 and math.isnan(columns.numeric["K"][1])
    assert columns.numeric["release_z"][0] == 0.3 and math.isnan(columns.numeric["release_z"][1])
    assert all(math.isnan(x) for x in columns.numeric["chi"])


def test_model_parameters_of_a_scene_and_of_its_column_row_agree():
    one = SCENE.model_parameters()
    row = SceneColumns.from_scenes([SCENE]).model_parameters(np.array([True]))
    for name in ("chi", "d", "value", "base", "K"):
        a, b = getattr(one, name), float(getattr(row, name)[0])
        assert (math.isnan(a) and math.isnan(b)) or a == b, name
    assert (one.base, one.K, one.d) == (1e-6, 0.01, 0.1) and math.isnan(one.chi)


def test_scenes_share_one_table_or_are_refused():
    table = TableProfile([0.0, 0.5, 1.0], [0.0, 1.0, 1.5])
    a = dataclasses.replace(SCENE, profile="table", table=table)
    assert SceneColumns.from_scenes([a, dataclasses.replace(a, name="again")]).table is table
    other = dataclasses.replace(a, table=TableProfile([0.0, 1.0], [0.0, 1.0]))
    with pytest.raises(EstimateError, match="different profile tables"):
        SceneColumns.from_scenes([a, other])


def test_scenario_error_is_one_line_naming_file_and_field():
    error = ScenarioError("s.toml", "flow.h", "missing")
    assert str(error) == "s.toml: flow.h: missing" and (error.source, error.field, error.message) == (
        "s.toml", "flow.h", "missing")
    assert str(ScenarioError("s.toml", None, "not TOML")) == "s.toml: not TOML"
    assert isinstance(error, ValueError) and issubclass(EstimateError, ValueError)


def test_the_csv_contract_is_the_result_fields_with_a_column_in_order():
    columns = Result.columns()
    with_column = [f for f in dataclasses.fields(Result) if f.metadata.get("column")]
    assert columns == [f.metadata["column"] for f in with_column] and len(set(columns)) == len(columns)
    result = Result(**{f.name: f.name for f in dataclasses.fields(Result) if f.name in ("scenario", "kind")})
    assert len(result.row()) == len(columns)
    # the quantities carry a unit (possibly dimensionless ""), a symbol and words
    for f in dataclasses.fields(Result):
        if f.name in RESULT_ARRAYS:
            assert f.metadata["unit"] is not None and f.metadata["label"], f.name


def test_column_results_name_their_arrays_as_the_result_does():
    result_fields = {f.name for f in dataclasses.fields(Result)}
    names = [f.name for f in dataclasses.fields(ColumnResults)]
    assert set(RESULT_ARRAYS) <= set(names)
    assert set(names) - set(TEXT_ARRAYS) <= result_fields | {"inertial_number", "alpha", "h", "length"}
    out = ColumnResults.empty(3, np.array(["", "flow.h: missing", ""], dtype=object))
    assert len(out) == 3 and np.isnan(out["D_eff"]).all() and out.error[1] == "flow.h: missing"
    assert out.value("D_eff", 0) is None and out.value("error", 1) == "flow.h: missing"
    out.D_eff[2] = 4.5
    assert out.value("D_eff", 2) == 4.5 and isinstance(out.value("D_eff", 2), float)
    with pytest.raises(KeyError):
        out["not_a_field"]
