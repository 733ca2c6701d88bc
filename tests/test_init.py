"""granudisp init: each template is written, and `estimate` accepts it as it is."""

from __future__ import annotations

import pytest
from click.testing import CliRunner

from granudisp import load_scenario
from granudisp.cli import main
from granudisp.cli.init import KINDS


@pytest.mark.parametrize("kind", list(KINDS))
def test_each_template_estimates(kind, tmp_path):
    target = tmp_path / f"my_{kind}.toml"
    result = CliRunner().invoke(main, ["init", kind, "-o", str(target)])
    assert result.exit_code == 0, result.output
    assert target.read_text(encoding="utf-8").startswith("# granudisp scenario template")
    load_scenario(target)  # the loader's verdict on every field
    result = CliRunner().invoke(main, ["estimate", str(target), "--format", "json"])
    assert result.exit_code == 0, result.output


def test_table_template_writes_its_profile_beside_it(tmp_path):
    target = tmp_path / "dem.toml"
    assert CliRunner().invoke(main, ["init", "table", "-o", str(target)]).exit_code == 0
    assert (tmp_path / "dem.profile.csv").read_text().startswith("z [mm],v [m/s],D [m^2/s]")
    assert 'file = "dem.profile.csv"' in target.read_text()


def test_existing_file_is_kept_without_force(tmp_path):
    target = tmp_path / "slide.toml"
    target.write_text("mine")
    result = CliRunner().invoke(main, ["init", "landslide", "-o", str(target)])
    assert result.exit_code == 2 and "already exists" in result.output and target.read_text() == "mine"
    assert CliRunner().invoke(main, ["init", "landslide", "-o", str(target), "--force"]).exit_code == 0
    assert target.read_text() != "mine"


def test_template_to_standard_output():
    result = CliRunner().invoke(main, ["init", "chute"])
    assert result.exit_code == 0 and "[rheology]" in result.output
