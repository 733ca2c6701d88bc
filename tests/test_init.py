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
    # the table template's distribution takes tens of seconds (tests/test_scenario.py runs the
    # shipped DEM scenario's in full); here the template's verdict is under test
    quick = ["--no-distribution"] if kind == "table" else []
    result = CliRunner().invoke(main, ["estimate", str(target), "--format", "json", *quick])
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


# ------------------------------------------------------------- every command's help and formats
def _commands(group=None, prefix=()):
    group = group or main
    for name, command in sorted(group.commands.items()):
        if hasattr(command, "commands"):
            yield from _commands(command, prefix + (name,))
        else:
            yield prefix + (name,)


@pytest.mark.parametrize("argv", list(_commands()), ids=" ".join)
def test_every_command_has_examples_and_an_output_option(argv):
    text = CliRunner().invoke(main, [*argv, "--help"], terminal_width=120).output
    assert "Example" in text, argv
    assert "-o, --output" in text, argv


def test_table_as_json():
    import json

    result = CliRunner().invoke(main, ["table", "enhancement", "--alpha", "1.5,4", "--format", "json"])
    rows = json.loads(result.output)
    assert rows[0]["case"] == "bagnold" and rows[1]["enhancement_savage_dai"] == "inf"


def test_verify_record_from_a_report():
    import json
    from types import SimpleNamespace

    from granudisp.cli.verify import verify_record

    import numpy as np

    from granudisp.physics.particles import Estimate

    def interval(value, low, high, **kw):
        return Estimate(value, low, high, np.array([value]), **kw)

    report = SimpleNamespace(scenario="s", particles=400, seed=1, time_step=0.5, steps=10, scheme="euler",
                             t_mix=2.0, t_advection=None, sigma_taylor=None, regime="taylor", D_eff=1.0,
                             D_measured=interval(1.1, 0.9, 1.3), sigma_moments=2.0,
                             sigma_measured=interval(2.5, 2.2, 2.8), skewness_moments=None, skewness_measured=None)
    record = json.loads(json.dumps(verify_record(report), allow_nan=False))
    assert [c["quantity"] for c in record["checks"]] == ["D_eff", "sigma_moments"]
    assert record["checks"][0]["agree"] and not record["checks"][1]["agree"] and record["agree"] is False
    assert record["t_advection [s]"] is None
    assert record["checks"][0]["judged"] and record["checks"][0]["caveat"] is None
    # an estimate that is not judged is shown with its reason and does not decide the agreement
    report.sigma_measured = interval(2.5, 2.2, 2.8, caveat="set by a few tracers", judged=False)
    record = json.loads(json.dumps(verify_record(report), allow_nan=False))
    assert record["agree"] is True and record["checks"][1]["judged"] is False
    assert record["checks"][1]["caveat"] == "set by a few tracers" and record["checks"][1]["agree"] is False


def test_documented_completion_command_prints_a_script():
    import os
    import shutil
    import subprocess

    program = shutil.which("granudisp")
    if program is None:
        pytest.skip("the granudisp entry point is not installed")
    done = subprocess.run([program], env={**os.environ, "_GRANUDISP_COMPLETE": "bash_source"}, capture_output=True,
                          text=True, timeout=60)
    assert done.returncode == 0 and "complete -o nosort -F" in done.stdout and "_granudisp_completion" in done.stdout
