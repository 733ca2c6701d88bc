"""granudisp schema: the JSON Schema of the scenario format, and the copy shipped beside the scenarios."""

from __future__ import annotations

import json
import tomllib
from pathlib import Path

import pytest
from click.testing import CliRunner

from granudisp.cli import main
from granudisp.model import NUMERIC_FIELDS
from granudisp.scenario import json_schema

ROOT = Path(__file__).resolve().parents[1]
SHIPPED = ROOT / "scenarios" / "granudisp.schema.json"


def _property(schema: dict, path: str) -> dict:
    node = schema
    for part in path.split("."):
        node = node["properties"][part]
    return node


def test_shipped_schema_is_the_generated_one():
    # `granudisp schema -o scenarios/granudisp.schema.json` regenerates it after a schema change
    assert json.loads(SHIPPED.read_text(encoding="utf-8")) == json_schema()


def test_command_prints_the_schema():
    result = CliRunner().invoke(main, ["schema"])
    assert result.exit_code == 0, result.output
    assert json.loads(result.output) == json_schema()


def test_every_numeric_field_has_dimension_unit_and_description():
    schema = json_schema()
    for attribute, path in NUMERIC_FIELDS.items():
        node = _property(schema, path)
        assert node["dimension"] and "unit" in node and node["description"], path
    assert _property(schema, "flow.h")["unit"] == "m" and _property(schema, "flow.h")["dimension"] == "length"
    assert _property(schema, "material.chi")["dimension"] == "dimensionless"
    assert _property(schema, "rheology.g")["default"] == "9.80665 m/s^2"
    assert "bagnold" in _property(schema, "flow.profile.shape")["enum"]
    assert "savage-dai" in _property(schema, "diffusivity.model")["enum"]


jsonschema = pytest.importorskip("jsonschema")


@pytest.mark.parametrize("path", sorted((ROOT / "scenarios").rglob("*.toml")), ids=lambda p: p.name)
def test_shipped_scenarios_validate_and_name_the_schema(path):
    text = path.read_text(encoding="utf-8")
    first = text.splitlines()[0]
    assert first.startswith("#:schema ") and (path.parent / first.split(" ", 1)[1]).resolve() == SHIPPED
    jsonschema.validate(tomllib.loads(text), json_schema())


@pytest.mark.parametrize("mistake", [
    {"flow": {"h": 1.0}},                       # a bare number where a length is needed
    {"flow": {"hh": "1 m"}},                    # an unknown key
    {"flow": {"profile": {"shape": "bagnol"}}},  # not an allowed shape
    {"material": {"d": {"dist": "uniform", "low": "1 cm"}}},  # a range without its high
])
def test_schema_refuses_what_the_loader_refuses(mistake):
    data = tomllib.loads((ROOT / "scenarios" / "landslide.toml").read_text(encoding="utf-8"))
    for section, values in mistake.items():
        for key, value in values.items():
            if isinstance(value, dict) and isinstance(data[section].get(key), dict) and "dist" not in value:
                data[section][key] = {**data[section][key], **value}
            else:
                data[section][key] = value
    with pytest.raises(jsonschema.ValidationError):
        jsonschema.validate(data, json_schema())
