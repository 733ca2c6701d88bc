"""Exit statuses and outputs of every command: one error line, never a traceback, nothing lost.

0 ok, 1 some rows failed, 2 bad input (an unwritable output too), 3 internal error (traceback
only with --debug), 130 Ctrl-C, 141 standard output's reader gone. Special-file targets are
made in tmp_path, never the system's.
"""

import os
import subprocess
import sys
import threading
from pathlib import Path

import pytest
from click.testing import CliRunner

from granudisp.cli import main

ROOT = Path(__file__).resolve().parents[1]
LANDSLIDE = str(ROOT / "scenarios" / "landslide.toml")


def invoke(*args, catch=False):
    return CliRunner().invoke(main, [str(a) for a in args], catch_exceptions=catch)


def one_error_line(result):
    lines = result.stderr.splitlines()
    assert len(lines) == 1 and lines[0].startswith("error: "), result.stderr
    assert "Traceback" not in result.output
    return lines[0]


# ---------------------------------------------------------------------------- outputs
@pytest.mark.parametrize("command", [
    ("estimate", LANDSLIDE), ("estimate", LANDSLIDE, "--format", "csv"), ("estimate", LANDSLIDE, "--format", "json"),
    ("table", "enhancement"), ("table", "enhancement", "--format", "csv"),
])
def test_an_output_in_a_missing_folder_is_one_line_and_exit_2(tmp_path, command):
    target = tmp_path / "missing" / "out.txt"
    result = invoke(*command, "-o", target)
    assert result.exit_code == 2
    line = one_error_line(result)
    assert line.startswith(f"error: {target}: cannot write") and "does not exist" in line, line


def test_a_folder_as_output_is_one_line_and_the_previous_file_survives_a_failure(tmp_path):
    result = invoke("estimate", LANDSLIDE, "-o", tmp_path)
    assert result.exit_code == 2 and "is a folder" in one_error_line(result)
    old = tmp_path / "out.csv"
    old.write_text("previous\n")
    result = invoke("estimate", LANDSLIDE, tmp_path / "nope.toml", "--format", "csv", "-o", old)
    assert result.exit_code == 2  # the good file is written, the bad one named
    assert old.read_text().startswith("scenario,")
    assert [p.name for p in tmp_path.iterdir()] == ["out.csv"]  # no temporary file left


def test_a_fifo_target_gets_the_data_and_a_symlink_stays_a_link(tmp_path):
    fifo = tmp_path / "fifo"
    os.mkfifo(fifo)
    received = []
    reader = threading.Thread(target=lambda: received.append(fifo.read_text()))
    reader.start()
    result = invoke("estimate", LANDSLIDE, "--format", "csv", "-o", fifo)
    reader.join(timeout=60)
    assert result.exit_code == 0 and received and received[0].startswith("scenario,")
    assert fifo.is_fifo()
    real, link = tmp_path / "real.csv", tmp_path / "link.csv"
    real.write_text("old\n")
    link.symlink_to(real)
    result = invoke("table", "enhancement", "--format", "csv", "-o", link)
    assert result.exit_code == 0 and link.is_symlink() and real.read_text().startswith("alpha,")


def test_batch_output_through_the_same_writer(tmp_path):
    rows = tmp_path / "rows.csv"
    rows.write_text("flow.h [m]\n1\n")
    result = invoke("batch", LANDSLIDE, rows, "-o", tmp_path / "missing" / "out.csv")
    assert result.exit_code == 2 and "cannot write" in one_error_line(result)
    result = invoke("batch", LANDSLIDE, rows, "-o", tmp_path)
    assert result.exit_code == 2 and "is a folder" in one_error_line(result)


# -------------------------------------------------------------------------- statuses
def test_an_internal_error_is_one_line_exit_3_and_the_traceback_only_with_debug(monkeypatch):
    from granudisp import pipeline

    def broken(*args, **kwargs):
        raise TypeError("something\nunexpected")

    monkeypatch.setattr(pipeline, "estimate", broken)
    result = invoke("estimate", LANDSLIDE)
    assert result.exit_code == 3
    line = one_error_line(result)
    assert line.startswith("error: internal error: TypeError: something unexpected") and "report" in line
    assert "--debug" in line
    result = invoke("--debug", "estimate", LANDSLIDE, catch=True)
    assert isinstance(result.exception, TypeError)


def test_ctrl_c_is_exit_130(monkeypatch):
    from granudisp import pipeline

    def interrupted(*args, **kwargs):
        raise KeyboardInterrupt

    monkeypatch.setattr(pipeline, "estimate", interrupted)
    result = invoke("estimate", LANDSLIDE)
    assert result.exit_code == 130 and "Traceback" not in result.output


def test_help_documents_the_exit_statuses():
    text = invoke("--help").stdout
    assert "Exit status:" in text and "--debug" in text
    for status in ("0 ", "1 ", "2 ", "3 ", "130", "141"):
        assert f"  {status}" in text


# ----------------------------------------------------------------- real processes
def granudisp(*args, **kwargs):
    return subprocess.Popen([sys.executable, "-m", "granudisp", *map(str, args)], **kwargs)


def test_a_reader_that_goes_away_ends_the_batch_quietly_with_141(tmp_path):
    rows = tmp_path / "rows.csv"
    # enough rows that the output outgrows a pipe's buffer (64 KiB) many times over
    rows.write_text("flow.h [m]\n" + "".join(f"{1 + i / 1e5}\n" for i in range(100_000)))
    process = granudisp("batch", LANDSLIDE, rows, "-o", "-", stdout=subprocess.PIPE, stderr=subprocess.PIPE)
    process.stdout.readline()
    process.stdout.close()
    _, stderr = process.communicate(timeout=120)
    assert process.returncode == 141 and stderr == b""


def test_a_closed_standard_output_is_one_line_and_exit_2():
    process = subprocess.run(f'"{sys.executable}" -m granudisp estimate "{LANDSLIDE}" >&-', shell=True,
                             capture_output=False, stderr=subprocess.PIPE, timeout=120)
    assert process.returncode == 2
    assert process.stderr.decode().splitlines() == ["error: <stdout>: cannot write: standard output is closed"]


def test_a_bug_in_one_of_several_scenarios_loses_none_of_the_others(tmp_path, monkeypatch):
    # An internal error (here a planted one) in one of three scenario files made the command exit 3
    # with no output at all, and the line did not say which file. Now: one line naming the file,
    # the two good scenarios written, exit status 3; with one file, or --debug, as before.
    import granudisp.pipeline as pipeline

    real = pipeline.estimate
    planted = str(ROOT / "scenarios" / "chute.toml")

    def estimate(scene, *args, **kwargs):
        if "chute" in str(scene.name).lower() or "chute" in str(getattr(scene, "kind", "")):
            raise RuntimeError("planted")
        return real(scene, *args, **kwargs)

    monkeypatch.setattr(pipeline, "estimate", estimate)
    out = tmp_path / "out.csv"
    powder = str(ROOT / "scenarios" / "powder_dryer.toml")
    result = invoke("estimate", LANDSLIDE, planted, powder, "--no-distribution", "--format", "csv", "-o", out)
    assert result.exit_code == 3
    line = one_error_line(result)
    assert planted in line and "internal error: RuntimeError: planted" in line
    assert len(out.read_text().splitlines()) == 3  # the header and the two good scenarios
    alone = invoke("estimate", planted, "--no-distribution", catch=True)
    assert alone.exit_code == 3 and planted not in alone.stderr and "RuntimeError: planted" in alone.stderr
    debug = invoke("--debug", "estimate", LANDSLIDE, planted, "--no-distribution", catch=True)
    assert isinstance(debug.exception, RuntimeError)


@pytest.mark.parametrize("args, words", [
    (["rtd", "scenarios/landslide.toml", "--points", "abc"],
     "error: Invalid value for '--points': 'abc' is not a valid integer range (see 'granudisp rtd --help')"),
    (["estimate"], "error: Missing argument 'SCENARIOS...' (see 'granudisp estimate --help')"),
    (["estimate", "scenarios/landslide.toml", "--format", "xml"],
     "error: Invalid value for '--format': 'xml' is not one of 'table', 'csv', 'json' (see 'granudisp estimate "
     "--help')"),
    (["--bogus"], "error: No such option '--bogus' (see 'granudisp --help')"),
    (["bogus"], "error: No such command 'bogus' (see 'granudisp --help')"),
    # click lists a missing option's choices one per line: one line still
    (["design", "scenarios/lab_chute.toml", "--target", "regime=taylor"],
     "error: Missing option '--vary'. Choose from: flow.length, flow.h, flow.mean_speed, flow.incline, material.d "
     "(see 'granudisp design --help')"),
])
def test_a_usage_error_is_one_line_naming_the_help(args, words):
    # click printed its usage, a hint and "Error: ..." on four lines; the exit status stays 2
    result = CliRunner().invoke(main, args, prog_name="granudisp", catch_exceptions=False)
    assert result.exit_code == 2
    assert result.stderr == words + "\n"


def test_no_arguments_still_shows_the_help():
    result = CliRunner().invoke(main, [], prog_name="granudisp", catch_exceptions=False)
    assert "Usage: granudisp" in result.output and "error:" not in result.output
