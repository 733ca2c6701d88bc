"""Edges of the input a fuzzing pass found: each one line and exit status 2, or accepted.

A fit's data with a unit on a relative c, or a FIFO; a verify time step that needs too many
steps; rtd --points beyond plot's cap; non-finite regime ratios; empty, trailing-slash and
own-input output paths; a UTF-8 byte-order mark; TOML values that are no quantity. Special
files are made in tmp_path only.
"""

from __future__ import annotations

import os
import re
import subprocess
import sys
from pathlib import Path

import pytest
from click.testing import CliRunner

from granudisp import fit as F
from granudisp.cli import main

ROOT = Path(__file__).resolve().parents[1]
SCENARIOS = ROOT / "scenarios"
LANDSLIDE = SCENARIOS / "landslide.toml"
LAB = SCENARIOS / "lab_chute.toml"
LAB_RTD = SCENARIOS / "data" / "lab_chute_rtd.csv"
BOM = b"\xef\xbb\xbf"


def invoke(*args):
    return CliRunner().invoke(main, [str(a) for a in args], catch_exceptions=False)


def one_error_line(result) -> str:
    """The one ``error:`` line on stderr (blank lines aside: rich's progress bar leaves one)."""
    lines = [line for line in result.stderr.splitlines() if line.strip()]
    assert len(lines) == 1 and lines[0].startswith("error: "), result.stderr
    assert "Traceback" not in result.output and "internal error" not in result.output, result.output
    return lines[0]


def with_header(tmp_path, header: str, name: str = "data.csv") -> Path:
    """The lab chute's breakthrough curve under another header."""
    path = tmp_path / name
    body = LAB_RTD.read_text(encoding="utf-8").split("\n", 1)[1]
    path.write_text(f"{header}\n{body}", encoding="utf-8")
    return path


# ------------------------------------------------------------------------ 1, 2: fit data
@pytest.mark.parametrize("unit", ["kg", "1/s"])
def test_a_breakthrough_curves_c_with_a_unit_is_one_line(tmp_path, unit):
    data = with_header(tmp_path, f"t [s],c [{unit}]", "uc.csv")
    result = invoke("fit", LAB, data, "--parameter", "material.chi")
    assert result.exit_code == 2
    line = one_error_line(result)
    assert line.startswith(f"error: {data}: column 'c': is a plain number (no unit)"), line
    assert "E [1/s]" in line and f"[{unit}]" in line, line


def test_a_fifo_as_fit_data_is_refused_at_once(tmp_path):
    fifo = tmp_path / "data.fifo"
    os.mkfifo(fifo)
    done = subprocess.run([sys.executable, "-m", "granudisp", "fit", str(LAB), str(fifo), "--parameter",
                           "material.chi"], capture_output=True, text=True, timeout=60)
    assert done.returncode == 2
    assert done.stderr.strip() == f"error: {fifo}: is a FIFO (named pipe), not a regular file (expected a CSV file)"


# ------------------------------------------------------------------- 3: verify's time step
def test_a_time_step_needing_too_many_steps_is_one_line():
    result = invoke("verify", "--time-step", "1e-300 s", "-n", "200", SCENARIOS / "powder_dryer.toml")
    assert result.exit_code == 2
    line = one_error_line(result)
    assert "--time-step 1e-300 s is too small for the run" in line and "steps" in line, line
    assert "at most 1e+07 steps" in line, line


# -------------------------------------------------------------------------- 4: rtd --points
def test_rtd_points_have_plots_cap():
    result = invoke("rtd", SCENARIOS / "powder_dryer.toml", "--points", "100000000", "--format", "csv")
    assert result.exit_code == 2
    assert "'--points': 100000000 is not in the range 2<=x<=100000" in result.stderr, result.stderr


# ------------------------------------------------------------------------ 5: regime ratios
@pytest.mark.parametrize("value", ["nan", "inf", "1e400", "0"])
@pytest.mark.parametrize("option", ["--taylor-ratio", "--marginal-ratio"])
@pytest.mark.parametrize("command", ["estimate", "batch"])
def test_a_ratio_must_be_finite_and_positive(tmp_path, command, option, value):
    rows = tmp_path / "rows.csv"
    rows.write_text("scenario,flow.h [m]\na,2\n")
    args = [LANDSLIDE, "--format", "csv"] if command == "estimate" else [LANDSLIDE, rows, "-o", tmp_path / "out.csv"]
    result = invoke(command, *args, option, value)
    assert result.exit_code == 2
    line = one_error_line(result)
    assert line.startswith(f"error: {option}: '{value}' is not"), line
    assert ("finite" if value != "0" else "positive") in line, line
    assert not (tmp_path / "out.csv").exists()


# ---------------------------------------------------------------------- 6: output paths
@pytest.mark.parametrize("command", [
    ("estimate", LANDSLIDE), ("estimate", LANDSLIDE, "--format", "csv"), ("init", "landslide"), ("init", "table"),
    ("table", "enhancement"), ("batch", LANDSLIDE, "ROWS"), ("plot", "enhancement"),
])
def test_an_empty_output_path_is_one_line(tmp_path, monkeypatch, command):
    monkeypatch.chdir(tmp_path)
    (tmp_path / "ROWS").write_text("scenario,flow.h [m]\na,2\n")
    result = invoke(*command, "-o", "")
    assert result.exit_code == 2
    assert one_error_line(result) == "error: '': empty output path (expected a file name)"
    assert result.stdout == ""
    assert sorted(p.name for p in tmp_path.iterdir()) == ["ROWS"]  # nothing written (init table: no profile)


@pytest.mark.parametrize("command", [("estimate", LANDSLIDE, "--format", "csv"), ("init", "table"),
                                     ("batch", LANDSLIDE, "ROWS")])
def test_an_output_path_ending_in_a_slash_is_one_line(tmp_path, monkeypatch, command):
    monkeypatch.chdir(tmp_path)
    (tmp_path / "ROWS").write_text("scenario,flow.h [m]\na,2\n")
    result = invoke(*command, "-o", "new.csv/")
    assert result.exit_code == 2
    assert one_error_line(result) == "error: new.csv/: cannot write: ends with '/' but is not a folder (expected " \
                                     "a file name)"
    assert sorted(p.name for p in tmp_path.iterdir()) == ["ROWS"]


def test_fits_curve_and_plot_paths_are_checked_before_the_fit(tmp_path):
    for option in ("--curve", "--plot"):
        result = invoke("fit", LAB, LAB_RTD, "--parameter", "material.chi", option, "")
        assert result.exit_code == 2
        assert one_error_line(result) == "error: '': empty output path (expected a file name)"


# -------------------------------------------------------------------- 7: onto its own input
def test_estimate_refuses_to_overwrite_its_scenario(tmp_path):
    scenario = tmp_path / "self.toml"
    scenario.write_text(LANDSLIDE.read_text(encoding="utf-8"), encoding="utf-8")
    link = tmp_path / "link.toml"
    link.symlink_to(scenario)
    for target in (scenario, link):
        result = invoke("estimate", scenario, "--format", "csv", "-o", target)
        assert result.exit_code == 2
        assert one_error_line(result) == f"error: {target}: would overwrite its own input {scenario} (expected " \
                                         "another file name for the output)"
    assert scenario.read_text(encoding="utf-8") == LANDSLIDE.read_text(encoding="utf-8")


@pytest.mark.parametrize("which", ["rows", "base"])
def test_batch_refuses_to_overwrite_its_rows_or_base(tmp_path, which):
    base, rows = tmp_path / "base.toml", tmp_path / "rows.csv"
    base.write_text(LANDSLIDE.read_text(encoding="utf-8"), encoding="utf-8")
    rows.write_text("scenario,flow.h [m]\na,2\n")
    target = rows if which == "rows" else base
    before = target.read_bytes()
    result = invoke("batch", base, rows, "-o", target)
    assert result.exit_code == 2
    assert "would overwrite its own input" in one_error_line(result)
    assert target.read_bytes() == before


def _table_scenario(tmp_path) -> tuple[Path, Path]:
    """scenarios/dem_profile.toml and its profile table, copied into tmp_path (the table in a
    subfolder, named relative to the scenario as there)."""
    scenario = tmp_path / "dem.toml"
    scenario.write_text((SCENARIOS / "dem_profile.toml").read_text(encoding="utf-8"), encoding="utf-8")
    (tmp_path / "profiles").mkdir()
    table = tmp_path / "profiles" / "dem_bagnold.csv"
    table.write_bytes((SCENARIOS / "profiles" / "dem_bagnold.csv").read_bytes())
    return scenario, table


@pytest.mark.parametrize("command", [
    ["estimate", "{scenario}", "--no-distribution", "--format", "csv"],
    ["estimate", "{scenario}", "--samples", "4", "--seed", "1", "--format", "csv"],
    ["rtd", "{scenario}", "--format", "csv"],
    ["verify", "{scenario}", "--particles", "200"],
    ["design", "{scenario}", "--vary", "flow.length", "--target", "regime=taylor", "--no-distribution"],
    ["batch", "{scenario}", "{rows}"],
    ["fit", "{scenario}", str(LAB_RTD), "--parameter", "material.chi"],
])
def test_no_command_writes_over_the_scenarios_profile_table(tmp_path, command):
    # -o onto the table a scenario reads had replaced it (and the scenario then failed to load)
    scenario, table = _table_scenario(tmp_path)
    rows = tmp_path / "rows.csv"
    rows.write_text("scenario,flow.length [m]\na,3\n")
    before = table.read_bytes()
    args = [part.format(scenario=scenario, rows=rows) for part in command]
    result = invoke(*args, "-o", table)
    assert result.exit_code == 2
    assert one_error_line(result) == f"error: {table}: would overwrite its own input {table} (expected another " \
                                     "file name for the output)"
    assert table.read_bytes() == before


def test_files_read_names_the_profile_table_and_nothing_for_what_it_cannot_read(tmp_path):
    from granudisp.scenario import files_read

    scenario, table = _table_scenario(tmp_path)
    assert [p.resolve() for p in files_read(scenario)] == [table.resolve()]
    assert files_read(LANDSLIDE) == []  # no table
    broken = tmp_path / "broken.toml"
    broken.write_text("[flow\n")
    assert files_read(broken) == [] and files_read(tmp_path / "missing.toml") == []
    fifo = tmp_path / "fifo.toml"
    os.mkfifo(fifo)
    assert files_read(fifo) == []  # refused, not waited on


def test_a_scenario_on_standard_input_does_not_lose_its_table_either(tmp_path, monkeypatch):
    # `-` reads the table relative to the current folder; standard input is read once, for both
    # the check and the load (the scenario is still estimated)
    scenario, table = _table_scenario(tmp_path)
    monkeypatch.chdir(tmp_path)
    before = table.read_bytes()
    runner = CliRunner()
    refused = runner.invoke(main, ["estimate", "-", "--no-distribution", "-o", "profiles/dem_bagnold.csv"],
                            input=scenario.read_text(encoding="utf-8"), catch_exceptions=False)
    assert refused.exit_code == 2 and "would overwrite its own input" in one_error_line(refused)
    assert table.read_bytes() == before
    done = runner.invoke(main, ["estimate", "-", "--no-distribution", "--format", "csv", "-o", "out.csv"],
                         input=scenario.read_text(encoding="utf-8"), catch_exceptions=False)
    assert done.exit_code == 0 and (tmp_path / "out.csv").read_text().count("\n") == 2


def test_a_nul_in_a_table_name_is_the_loads_error_not_the_checks(tmp_path):
    scenario = tmp_path / "s.toml"
    text = (SCENARIOS / "dem_profile.toml").read_text(encoding="utf-8")
    scenario.write_text(text.replace('file = "profiles/dem_bagnold.csv"', 'file = "a\\u0000b.csv"'), encoding="utf-8")
    (tmp_path / "out.csv").write_text("old")
    result = invoke("estimate", scenario, "--no-distribution", "-o", tmp_path / "out.csv")
    assert result.exit_code == 2 and "flow.profile.file" in one_error_line(result)


def test_a_fifo_output_is_still_written_through_whatever_the_inputs(tmp_path):
    from granudisp.safeio import check_target

    fifo = tmp_path / "out"
    os.mkfifo(fifo)
    check_target(str(fifo), [str(fifo)])  # nothing replaced: not refused


# ----------------------------------------------------------------------- 8: byte-order mark
def test_a_scenario_with_a_bom_reads_as_without(tmp_path):
    scenario = tmp_path / "bom.toml"
    scenario.write_bytes(BOM + LANDSLIDE.read_bytes())
    with_bom = invoke("estimate", scenario, "--format", "csv", "--no-distribution")
    plain = invoke("estimate", LANDSLIDE, "--format", "csv", "--no-distribution")
    assert with_bom.exit_code == 0, with_bom.stderr
    assert with_bom.stdout == plain.stdout
    scenario.write_bytes(BOM + b'name = "\xff"\n')  # bad UTF-8 after a BOM: the file's byte number
    assert one_error_line(invoke("estimate", scenario)) == \
        f"error: {scenario}: is not UTF-8 text (byte 11: b'\\xff'; expected a text file)"


def test_a_profile_table_with_a_bom_reads_as_without(tmp_path):
    from granudisp.scenario import load_scenario

    (tmp_path / "profiles").mkdir()
    table = SCENARIOS / "profiles" / "dem_bagnold.csv"
    (tmp_path / "profiles" / "dem_bagnold.csv").write_bytes(BOM + table.read_bytes())
    (tmp_path / "dem.toml").write_bytes((SCENARIOS / "dem_profile.toml").read_bytes())
    with_bom = load_scenario(tmp_path / "dem.toml")
    plain = load_scenario(SCENARIOS / "dem_profile.toml")
    assert with_bom.table.z.tolist() == plain.table.z.tolist()


def test_fit_data_with_a_bom_reads_as_without(tmp_path):
    data = tmp_path / "bom.csv"
    data.write_bytes(BOM + LAB_RTD.read_bytes())
    with_bom, plain = F.read_data(data), F.read_data(LAB_RTD)
    assert (with_bom.kind, with_bom.x_name, with_bom.y_name) == ("rtd", "t", "c")
    assert with_bom.x.tolist() == plain.x.tolist() and with_bom.y.tolist() == plain.y.tolist()


def test_fit_data_that_is_not_utf8_is_one_error(tmp_path):
    # Latin-1 bytes in the data file were a UnicodeDecodeError, an internal error (exit 3).
    data = tmp_path / "latin1.csv"
    data.write_bytes("t [s],c\n1,0.5 \u00b5\n".encode("latin-1"))
    with pytest.raises(F.FitError, match="latin1.csv: is not UTF-8 text"):
        F.read_data(data)


# ------------------------------------------------------------- 9: TOML values that are no quantity
@pytest.mark.parametrize("value, said", [
    ("true", "true is a boolean, not a quantity"),
    ("false", "false is a boolean, not a quantity"),
    ("[1]", "[1] is an array, not a quantity"),
    ("1979-05-27T07:32:00Z", "1979-05-27T07:32:00+00:00 is a date/time, not a quantity"),
    ("1979-05-27", "1979-05-27 is a date/time, not a quantity"),
    ("07:32:00", "07:32:00 is a date/time, not a quantity"),
])
def test_a_toml_value_that_is_no_quantity_says_what_it_is(tmp_path, value, said):
    text = LANDSLIDE.read_text(encoding="utf-8")
    lines = [f"h = {value}" if line.startswith("h = ") else line for line in text.splitlines()]
    scenario = tmp_path / "s.toml"
    scenario.write_text("\n".join(lines) + "\n", encoding="utf-8")
    result = invoke("estimate", scenario)
    assert result.exit_code == 2
    line = one_error_line(result)
    assert line == f'error: {scenario}: flow.h: {said} (expected a length, e.g. "1 m")', line


def test_fit_data_with_lone_cr_line_ends_is_read_and_a_quoted_cell_is_named_by_its_first_line():
    # lone CR line ends (an old Mac export) had raised csv.Error, uncaught
    data = F.read_data("t [s],c\r1,0.1\r2,0.5\r3,0.2\r", source="d.csv")
    assert data.x.tolist() == [1.0, 2.0, 3.0]
    with pytest.raises(F.FitError, match=re.escape("line 3, column 'c': '0.5\\nx'")):
        F.read_data('t [s],c\n1,0.1\n2,"0.5\nx"\n3,0.2\n', source="d.csv")


@pytest.mark.parametrize("text, said", [
    ("t [s],c\n1,0\n2,0\n3,0\n", "is zero in every row"),
    ("t [s],c\n-3,0.1\n-2,0.5\n-1,0.2\n", "line 2: t = -3 s is before the release"),
    ("x [m],sigma [m]\n1,0.1\n2,-0.2\n3,0.3\n", "line 3: x = 2, sigma = -0.2"),
    # the file's line, blank lines counted (counting kept rows had named the row before)
    ("x [m],sigma [m]\n\n1,0.1\n2,-0.2\n3,0.3\n", "line 4: x = 2, sigma = -0.2"),
    ("t [s],c\n1,0.1\n\n2,abc\n3,0.2\n", "line 4, column 'c': cannot read 'abc'"),
    ("t [s],c\n1,0.1\n,\n2,0.5\n-1,0.2\n", "line 5: t = -1 s is before the release"),
])
def test_fit_data_that_can_say_nothing_is_one_error(text, said):
    # An all-zero curve and times before the release were fitted (exit 0, amplitude 0, an interval
    # from nothing); a negative spread was refused without saying which row.
    with pytest.raises(F.FitError, match=re.escape(said)):
        F.read_data(text, source="d.csv")


@pytest.mark.parametrize("text, said", [
    ("x [m],sigma\n1,0.1\n2,0.2\n3,0.3\n", "column 'sigma' has no unit (expected e.g. 'sigma [m]')"),
    ("t [s],c,x\n1,0.1,0\n2,0.5,0\n3,0.2,0\n", "unknown column 'x' for a breakthrough curve"),
])
def test_fit_data_is_read_as_strictly_as_batch_rows(text, said):
    # A spread without a unit was taken as metres, and a column the fit does not read was ignored
    # (batch rows and profile tables refuse both).
    with pytest.raises(F.FitError, match=re.escape(said)):
        F.read_data(text, source="d.csv")


def test_a_file_with_several_values_out_of_range_lists_each_on_its_own_line(tmp_path):
    """The README: a file with several mistakes lists them all in one run, one line each. The
    value ranges kept only the first (d, chi and mean_speed appeared one per run as each earlier
    one was fixed). A batch row lists them in its error cell, joined by '; '."""
    path = tmp_path / "bad.toml"
    path.write_text('[material]\nd = "-5 cm"\nchi = 0\n[flow]\nh = "0 m"\nmean_speed = "-10 m/s"\nlength = "20 m"\n'
                    '[flow.profile]\nshape = "bagnold"\n[diffusivity]\nmodel = "savage-dai"\n')
    result = CliRunner().invoke(main, ["estimate", str(path)])
    assert result.exit_code == 2
    lines = result.output.splitlines()
    assert [line.split(": ")[2] for line in lines] == ["flow.h", "flow.mean_speed", "material.d", "material.chi"]
    assert all(line.startswith(f"error: {path}: ") and "(expected a positive" in line for line in lines)
    rows = tmp_path / "rows.csv"
    rows.write_text("scenario,flow.h [m],material.d [mm]\nbad,0,-1\ngood,1,1\n")
    out = tmp_path / "out.csv"
    landslide = Path(__file__).resolve().parents[1] / "scenarios" / "landslide.toml"
    assert CliRunner().invoke(main, ["batch", str(landslide), str(rows), "-o", str(out)]).exit_code == 1
    bad, good = out.read_text().splitlines()[1:]
    assert ("flow.h: 0.0 m is not positive (expected a positive depth); material.d: -0.001 m is not positive "
            "(expected a positive grain diameter)") in bad
    assert "not positive" not in good


def test_a_message_holding_a_semicolon_stays_one_line(tmp_path):
    """The incline's message has '; ' in it ('below, the layer stops; above, it accelerates'):
    it must not be taken for two problems (a second line 'above, it accelerates): ' came out
    while the problems of a row were joined by '; ')."""
    chute = Path(__file__).resolve().parents[1] / "scenarios" / "chute.toml"
    path = tmp_path / "steep.toml"
    path.write_text(re.sub(r'(?m)^incline = "24 deg".*$', 'incline = "40 deg"', chute.read_text(encoding="utf-8")))
    result = CliRunner().invoke(main, ["estimate", str(path)])
    assert result.exit_code == 2
    (line,) = result.output.splitlines()
    assert line.startswith(f"error: {path}: flow.incline: 40 deg is outside") and line.endswith("it accelerates)")


def test_a_value_out_of_range_does_not_hide_a_missing_input(tmp_path):
    """The inputs each scene needs are listed with the values out of range: a negative width
    hid the missing solids fraction that mass_flow_rate needs, until it was fixed."""
    path = tmp_path / "throughput.toml"
    path.write_text('[material]\nd = "1 mm"\nchi = 0.04\ndensity = "2500 kg/m^3"\n[flow]\nh = "1 cm"\n'
                    'mass_flow_rate = "1 kg/s"\nwidth = "-10 m"\nlength = "2 m"\n[flow.profile]\nshape = "bagnold"\n'
                    '[diffusivity]\nmodel = "savage-dai"\n')
    result = CliRunner().invoke(main, ["estimate", str(path)])
    assert result.exit_code == 2
    assert [line.split(": ")[2] for line in result.output.splitlines()] == ["flow.width", "material.phi"]
