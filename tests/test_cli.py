"""The command line, through click's CliRunner: formats, options, and errors as one line."""

import csv
import io
import json
import subprocess
import sys
from pathlib import Path

import pytest
from click.testing import CliRunner

from granudisp import estimate, load_scenario
from granudisp.cli import main
from granudisp.pipeline import Result

ROOT = Path(__file__).resolve().parents[1]
SCENARIOS = ROOT / "scenarios"
LANDSLIDE = str(SCENARIOS / "landslide.toml")

CONTRACT = ("scenario,kind,profile,alpha,diffusivity,method,h [m],length [m],v_mean [m/s],D0 [m^2/s],"
            "D_mean [m^2/s],Pe,enhancement,D_eff [m^2/s],t_diffusion [s],t_advection [s],time_ratio,regime,"
            "sigma_runout [m],fwhm_runout [m]").split(",")


def invoke(*args):
    return CliRunner().invoke(main, list(args), catch_exceptions=False)


def rows(text):
    return list(csv.DictReader(io.StringIO(text)))


def test_csv_header_starts_with_the_contract_in_order():
    result = invoke("estimate", LANDSLIDE, "--format", "csv")
    assert result.exit_code == 0
    header = result.stdout.splitlines()[0].split(",")
    assert header[: len(CONTRACT)] == CONTRACT
    assert Result.columns()[: len(CONTRACT)] == CONTRACT


def test_csv_numbers_are_full_precision_and_match_the_library():
    expected = estimate(load_scenario(LANDSLIDE))
    row = rows(invoke("estimate", LANDSLIDE, "--format", "csv").stdout)[0]
    assert row["scenario"] == "Debris avalanche, fine debris"
    assert row["D_eff [m^2/s]"] == repr(expected.D_eff)
    assert float(row["enhancement"]) == 3 / 55 == expected.enhancement
    assert row["method"] == "closed" and row["regime"] == expected.regime
    assert row["alpha"] == "1.5"


def test_one_row_per_scenario_and_output_file(tmp_path):
    paths = sorted(str(p) for p in SCENARIOS.glob("*.toml"))
    out = tmp_path / "out.csv"
    # --no-distribution: this is about rows and the output file (the DEM table's distribution alone
    # takes tens of seconds); the next test shows the option changes nothing else
    result = invoke("estimate", *paths, "--format", "csv", "-o", str(out), "--no-distribution")
    assert result.exit_code == 0 and result.stdout == ""
    table = rows(out.read_text())
    assert len(table) == len(paths)
    dem = next(r for r in table if r["profile"] == "table")
    assert dem["alpha"] == "" and dem["method"] == "quadrature"


def test_no_distribution_leaves_exactly_the_distribution_columns_empty():
    full = rows(invoke("estimate", LANDSLIDE, "--format", "csv").stdout)[0]
    quick = rows(invoke("estimate", LANDSLIDE, "--format", "csv", "--no-distribution").stdout)[0]
    assert list(quick) == list(full)
    skipped = {name for name in full if name.startswith(("x_", "rtd_"))}
    assert len(skipped) == 9 and all(full[name] != "" for name in skipped)
    assert all(quick[name] == "" for name in skipped)
    assert {n: v for n, v in quick.items() if n not in skipped | {"warnings"}} == \
        {n: v for n, v in full.items() if n not in skipped | {"warnings"}}


def test_no_length_leaves_runout_columns_empty(tmp_path):
    text = (SCENARIOS / "landslide.toml").read_text().replace('length = "20 km"', "")
    (tmp_path / "s.toml").write_text(text)
    row = rows(invoke("estimate", str(tmp_path / "s.toml"), "--format", "csv").stdout)[0]
    for column in ("length [m]", "t_diffusion [s]", "t_advection [s]", "time_ratio", "regime",
                   "sigma_runout [m]", "fwhm_runout [m]"):
        assert row[column] == "", column
    assert float(row["D_eff [m^2/s]"]) > 0


def test_json_carries_value_and_unit():
    data = json.loads(invoke("estimate", str(SCENARIOS / "chute.toml"), "--format", "json").stdout)[0]
    q = data["quantities"]
    assert q["D_eff"]["unit"] == "m^2/s" and q["D_eff"]["value"] > 0
    assert q["t_advection"]["unit"] == "s"
    assert data["regime"] == "pre-asymptotic"
    assert 0.001 < q["inertial_number"]["value"] < 0.1


def test_table_output_shows_readable_units_and_the_verdict():
    result = invoke("estimate", LANDSLIDE)
    assert result.exit_code == 0
    text = result.stdout
    assert "effective dispersivity" in text and "m²/s" in text and "km" in text
    assert "Taylor regime" in text


def test_method_quadrature_and_check_agree():
    quad_row = rows(invoke("estimate", LANDSLIDE, "--format", "csv", "--method", "quadrature").stdout)[0]
    closed_row = rows(invoke("estimate", LANDSLIDE, "--format", "csv").stdout)[0]
    assert quad_row["method"] == "quadrature"
    # quadrature agrees with the closed form to 1e-12 (tests/test_dispersion.py)
    assert float(quad_row["D_eff [m^2/s]"]) == pytest.approx(float(closed_row["D_eff [m^2/s]"]), rel=1e-12)
    data = json.loads(invoke("estimate", LANDSLIDE, "--format", "json", "--check").stdout)[0]
    assert data["check"]["relative_difference"] < 1e-12
    shown = invoke("estimate", LANDSLIDE, "--check").stdout
    assert "check: closed" in shown and "check: quadrature" in shown


def test_closed_method_without_a_closed_form_is_an_error():
    result = invoke("estimate", str(SCENARIOS / "chute_hwang_hogg.toml"), "--method", "closed")
    assert result.exit_code == 2
    assert result.stderr.startswith("error: ") and "no closed form for hwang-hogg" in result.stderr
    assert len(result.stderr.strip().splitlines()) == 1


def test_divergent_alpha_prints_inf_and_a_reason(tmp_path):
    text = (SCENARIOS / "landslide.toml").read_text().replace('shape = "bagnold"', 'shape = "power"\nalpha = 4.5')
    (tmp_path / "s.toml").write_text(text)
    row = rows(invoke("estimate", str(tmp_path / "s.toml"), "--format", "csv").stdout)[0]
    assert row["D_eff [m^2/s]"] == "inf" and row["enhancement"] == "inf" and row["sigma_runout [m]"] == "inf"
    shown = invoke("estimate", str(tmp_path / "s.toml")).stdout
    assert "infinite" in shown and "nan" not in shown.lower()
    data = json.loads(invoke("estimate", str(tmp_path / "s.toml"), "--format", "json").stdout)[0]
    assert data["quantities"]["D_eff"]["value"] is None and any("written as null" in w for w in data["warnings"])


def test_regime_thresholds_are_settable():
    default = rows(invoke("estimate", LANDSLIDE, "--format", "csv").stdout)[0]
    assert default["regime"] == "taylor"  # t_adv/t_mix = 128 (the regime follows t_mix since issue 5)
    stricter = rows(invoke("estimate", LANDSLIDE, "--format", "csv", "--taylor-ratio", "200").stdout)[0]
    assert stricter["regime"] == "marginal"


def test_bad_files_give_one_line_each_and_good_files_still_run(tmp_path):
    (tmp_path / "typo.toml").write_text((SCENARIOS / "landslide.toml").read_text().replace("mean_speed", "mean_sped"))
    result = invoke("estimate", str(tmp_path / "missing.toml"), LANDSLIDE, str(tmp_path / "typo.toml"),
                    "--format", "csv")
    assert result.exit_code == 2
    errors = result.stderr.strip().splitlines()
    assert len(errors) == 2
    assert errors[0] == f"error: {tmp_path / 'missing.toml'}: file not found"
    assert errors[1].startswith(f"error: {tmp_path / 'typo.toml'}: flow.mean_sped: unknown key")
    assert "Traceback" not in result.output
    assert len(rows(result.stdout)) == 1


def test_verbose_says_which_steps_ran():
    result = invoke("estimate", LANDSLIDE, "--verbose")
    assert "μ(I) rheology skipped" in result.stdout and "closed form" in result.stdout


def test_python_dash_m_and_help_in_a_fresh_interpreter():
    done = subprocess.run([sys.executable, "-m", "granudisp", "estimate", "--help"], capture_output=True, text=True)
    assert done.returncode == 0 and "SCENARIOS" in done.stdout
    done = subprocess.run([sys.executable, "-m", "granudisp", "estimate", "/nonexistent.toml"],
                          capture_output=True, text=True)
    assert done.returncode == 2
    assert done.stderr == "error: /nonexistent.toml: file not found\n"


def test_text_from_the_scenario_and_the_warnings_is_printed_as_written(tmp_path):
    """rich reads [words] in what it prints as markup and drops them: the warning 'The [rheology]
    table is not used' came out as 'The  table is not used', and a scenario named 'Chute [run 3]'
    as 'Chute ', and ':fire:' became an emoji. Text that is not ours to style is escaped (names,
    warnings, notes), and the console makes no emoji."""
    text = (SCENARIOS / "chute.toml").read_text()
    text = text.replace('name = "Laboratory chute, glass beads"', 'name = "Chute [run 3] :fire:"')
    text = text.replace('incline = "24 deg"', 'mean_speed = "0.5 m/s"')
    scene = tmp_path / "bracketed.toml"
    scene.write_text(text)
    table = invoke("estimate", str(scene), "--no-distribution")
    assert table.exit_code == 0
    assert "Chute [run 3] :fire:" in table.stdout
    assert "The [rheology] table is not used" in " ".join(table.stdout.split())
    uncertain = invoke("estimate", str(scene), "--samples", "8", "--seed", "1", "--position-samples", "0")
    assert uncertain.exit_code == 0 and "Chute [run 3]" in uncertain.stdout
    curve = invoke("rtd", str(scene))
    assert curve.exit_code == 0 and "Chute [run 3]" in curve.stdout


@pytest.mark.parametrize("command", [["estimate"], ["rtd"]])
def test_a_spinner_on_a_terminal_and_nothing_on_a_pipe(command):
    # standard error a terminal (a pseudo-terminal here): the spinner says what runs, and goes
    # away before the answer; standard error a pipe: not a byte (logs stay clean). Standard
    # output is a pipe in both, and gets the answer only.
    pty = pytest.importorskip("pty")
    import os

    args = [sys.executable, "-m", "granudisp", *command, str(SCENARIOS / "lab_chute.toml"), "--format", "csv"]
    import threading

    leader, follower = pty.openpty()
    chunks = []

    def drain():  # read as the child writes, so that a full terminal buffer never blocks it
        while True:
            try:
                chunk = os.read(leader, 65536)
            except OSError:  # the terminal's other end is closed: all read
                return
            if not chunk:
                return
            chunks.append(chunk)

    reader = threading.Thread(target=drain, daemon=True)
    reader.start()
    try:
        run = subprocess.run(args, stdout=subprocess.PIPE, stderr=follower, timeout=300)
    finally:
        os.close(follower)
        reader.join(timeout=30)
        os.close(leader)
    seen = b"".join(chunks)
    assert run.returncode == 0
    assert b"lab_chute.toml" in seen and b"\x1b[2K" in seen  # the spinner's line, cleared
    assert b"\x1b" not in run.stdout and b"lab_chute" not in run.stdout.split(b"\n")[0]
    piped = subprocess.run(args, capture_output=True, timeout=300)
    assert piped.returncode == 0 and piped.stderr == b"" and piped.stdout == run.stdout
