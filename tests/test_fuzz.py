"""Fuzzing (hypothesis) of the scenario loader and of batch cells: every input either works or
is a ScenarioError naming its file (and field) on one line per mistake; never a traceback of
another type, never a warning (RuntimeWarnings are errors in this suite, and the examples
run with every warning as an error), never a hang.

No deadline: the machine is shared and a wall-clock limit would fail for load, not for a bug;
a hang shows as the test not finishing. The example counts keep the file to a few seconds.
"""

import copy
import csv
import io
import tempfile
import tomllib
import warnings
from pathlib import Path

import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from granudisp import ScenarioError, estimate, load_scenario, scenario_from_dict
from granudisp.batch import run_batch

ROOT = Path(__file__).resolve().parents[1]
LANDSLIDE_FILE = str(ROOT / "scenarios" / "landslide.toml")
SOURCE = "fuzz.toml"

LANDSLIDE = {
    "name": "slide",
    "material": {"d": "10 cm", "chi": 0.04},
    "flow": {"h": "1 m", "mean_speed": "10 m/s", "length": "10 km", "profile": {"shape": "bagnold"}},
    "diffusivity": {"model": "savage-dai"},
}

#: Pieces that quantities are made of, so random texts come near the grammar's edges.
PIECES = ["1", "0", "2.5", "-", "+", ".", "e", "e-3", "1e400", "1e-320", "inf", "nan", " ", "\t", ",", "^", "**",
          "*", "/", "(", ")", "m", "cm", "km/h", "m/s", "s", "deg", "kg", "1_000", "\x00", "²", "parsec", "°"]
TEXTS = st.lists(st.sampled_from(PIECES), max_size=6).map("".join) | st.text(max_size=12)
LEAVES = (TEXTS | st.integers() | st.integers(min_value=10 ** 300, max_value=10 ** 400)
          | st.floats(allow_nan=True, allow_infinity=True) | st.booleans() | st.none())
VALUES = st.recursive(LEAVES, lambda inner: st.lists(inner, max_size=3) | st.dictionaries(TEXTS, inner, max_size=3),
                      max_leaves=8)
#: Every place a value can be put: the schema's fields, a range's keys, and some that do not exist.
PATHS = st.sampled_from([
    "name", "kind", "material.d", "material.chi", "material.phi", "flow.h", "flow.mean_speed", "flow.incline",
    "flow.length", "flow.release", "flow.profile.shape", "flow.profile.alpha", "flow.profile.file",
    "diffusivity.model", "diffusivity.value", "diffusivity.base", "diffusivity.K", "rheology.I0",
    "rheology.theta0", "flow.h.dist", "flow.h.low", "flow.h.high", "material.chi.gsd", "flow", "material",
    "flow.colour", "extra",
])
RANGES = st.fixed_dictionaries({"dist": st.sampled_from(["uniform", "loguniform", "normal", "lognormal"]) | VALUES},
                               optional={"low": VALUES, "high": VALUES, "mean": VALUES, "sd": VALUES,
                                         "median": VALUES, "gsd": VALUES})


def _put(data: dict, path: str, value) -> dict:
    data = copy.deepcopy(data)
    *parents, last = path.split(".")
    node = data
    for key in parents:
        if not isinstance(node.get(key), dict):
            node[key] = {}
        node = node[key]
    if value is _DELETE:
        node.pop(last, None)
    else:
        node[last] = value
    return data


_DELETE = object()
EDITS = st.lists(st.tuples(PATHS, VALUES | RANGES | st.just(_DELETE)), min_size=1, max_size=4)


def _check_failure(error: ScenarioError) -> None:
    lines = str(error).splitlines()
    assert lines, error
    for line in lines:
        assert line.startswith(f"{SOURCE}: ") and len(line) < 2000, line
        assert "np.float64" not in line and "Traceback" not in line, line


@settings(max_examples=100, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(EDITS)
def test_mutated_scenarios_load_or_fail_with_one_line_per_mistake(edits):
    data = LANDSLIDE
    for path, value in edits:
        data = _put(data, path, value)
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        try:
            scene = scenario_from_dict(data, source=SOURCE)
        except ScenarioError as error:
            _check_failure(error)
        else:
            assert scene.h is None or scene.h > 0


@settings(max_examples=60, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(st.binary(max_size=300) | st.lists(st.sampled_from(["[flow]", "h = ", '"1 m"', "[[", "]]", "{", "}",
                                                           "=", "\n", "a", "[" * 50, "1e999"]),
                                          max_size=30).map(lambda parts: "".join(parts).encode()))
def test_random_bytes_as_a_scenario_file_are_one_error(content):
    with tempfile.TemporaryDirectory() as folder:
        path = Path(folder) / SOURCE
        path.write_bytes(content)
        with warnings.catch_warnings():
            warnings.simplefilter("error")
            with pytest.raises(ScenarioError) as caught:
                load_scenario(path)
    for line in str(caught.value).splitlines():
        assert line.startswith(f"{path}: "), line


# --------------------------------------------------------------------------------- batch
CELL = TEXTS | st.sampled_from(["", "1", "2 m", "0.5", "30 cm", "savage-dai", "constant", "power", "1.5"])


@settings(max_examples=25, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(st.lists(st.tuples(CELL, CELL, CELL, CELL), min_size=1, max_size=6))
def test_random_batch_cells_give_one_row_each_and_the_verdict_of_a_scenario_file(cells):
    header = ["flow.h", "material.chi", "flow.profile.alpha", "flow.mean_speed [km/h]"]
    with tempfile.TemporaryDirectory() as folder:
        rows_path, out_path = Path(folder) / "rows.csv", Path(folder) / "out.csv"
        buffer = io.StringIO()
        # "\r\n" so that the writer quotes a cell holding a bare CR: with "\n" alone it leaves it
        # unquoted, and every CSV reader (the csv module too) then reads a line break there.
        writer = csv.writer(buffer, lineterminator="\r\n")
        writer.writerow(header)
        writer.writerows(cells)
        rows_path.write_text(buffer.getvalue(), encoding="utf-8")
        with warnings.catch_warnings():
            warnings.simplefilter("error")
            try:
                summary = run_batch(LANDSLIDE_FILE, rows_path, out_path)
            except ScenarioError as error:  # a whole-file problem (e.g. a NUL byte): one line
                assert "\n" not in str(error) and str(error).startswith(str(rows_path)), error
                return
        out = list(csv.DictReader(io.StringIO(out_path.read_text(encoding="utf-8"))))
    assert summary.rows == len(out) <= len(cells)  # blank lines are skipped, as pyarrow skips them
    for row in out:
        assert (row["error"] == "") == (row["regime"] != "" or row["D_eff [m^2/s]"] != ""), row
    # the same verdict as a scenario file for the first column alone
    h_text = cells[0][0]
    if not h_text.strip(" \t") or "\n" in h_text or "\r" in h_text or '"' in h_text:
        return
    with tempfile.TemporaryDirectory() as folder:
        rows_path, out_path = Path(folder) / "rows.csv", Path(folder) / "out.csv"
        buffer = io.StringIO()
        csv.writer(buffer, lineterminator="\n").writerows([["flow.h"], [h_text]])
        rows_path.write_text(buffer.getvalue(), encoding="utf-8")
        try:
            run_batch(LANDSLIDE_FILE, rows_path, out_path)
        except ScenarioError:
            return
        row = list(csv.DictReader(io.StringIO(out_path.read_text(encoding="utf-8"))))
    if not row:
        return
    try:
        scene = scenario_from_dict(_put(LANDSLIDE, "flow.h", h_text), source=SOURCE)
    except ScenarioError:
        assert row[0]["error"].startswith("flow.h: "), (h_text, row[0]["error"])
    else:
        assert row[0]["error"] == "" and float(row[0]["h [m]"]) == scene.h, (h_text, row[0])


RELEASE_CELL = (TEXTS | st.sampled_from(["uniform", "surface", "bed", " bed ", "Bed", "0.5 m", "50 cm", "1 m",
                                          "0 m", "-0.1 m", "2 m", "0.5", "inf m", "1e-9 m", "0.5 s"]))


@settings(max_examples=40, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(RELEASE_CELL)
def test_a_random_release_cell_gets_the_verdict_of_a_scenario_file(cell):
    # flow.release as a batch column reads a cell as the scenario file reads flow.release: the
    # same error (or none), and where none, the same moments as estimate on that scenario
    if not cell.strip(" \t") or any(c in cell for c in '\n\r"\x00'):
        return  # an empty cell is the base's release; the CSV layer's own cases are tested above
    with tempfile.TemporaryDirectory() as folder:
        rows_path, out_path = Path(folder) / "rows.csv", Path(folder) / "out.csv"
        buffer = io.StringIO()
        csv.writer(buffer, lineterminator="\n").writerows([["flow.release"], [cell]])
        rows_path.write_text(buffer.getvalue(), encoding="utf-8")
        with warnings.catch_warnings():
            warnings.simplefilter("error")
            try:
                run_batch(LANDSLIDE_FILE, rows_path, out_path)
            except ScenarioError as error:  # a whole-file problem: one line
                assert "\n" not in str(error), error
                return
        rows = list(csv.DictReader(io.StringIO(out_path.read_text(encoding="utf-8"))))
    if not rows:
        return
    row = rows[0]
    try:
        base = tomllib.loads(Path(LANDSLIDE_FILE).read_text(encoding="utf-8"))  # the batch's base
        scene = scenario_from_dict(_put(base, "flow.release", cell), source=SOURCE)
        result = estimate(scene, distribution=False)
    except ScenarioError as error:
        said = str(error).split("flow.release: ", 1)[1]
        assert row["error"].startswith("flow.release: "), (cell, row["error"], said)
        # the same words, but for a bare number, where a column also has the header's unit to offer
        assert said in row["error"] or ("has no unit" in said and "has no unit" in row["error"]), (cell, row["error"])
        return
    assert row["error"] == "", (cell, row["error"])
    assert row["sigma_moments [m]"] == ("" if result.sigma_moments is None else repr(result.sigma_moments)), cell


def test_a_bare_carriage_return_in_an_unquoted_cell_is_a_line_break_in_both_readers():
    # What the csv module itself reads: ",,,\r0" is two records, the second one value wide.
    text = "flow.h,material.chi,flow.profile.alpha,flow.mean_speed [km/h]\n,,,\n,,,\r0\n"
    assert len([r for r in csv.reader(io.StringIO(text, newline="")) if r]) == 4
    with tempfile.TemporaryDirectory() as folder:
        rows_path, out_path = Path(folder) / "rows.csv", Path(folder) / "out.csv"
        rows_path.write_bytes(text.encode())
        summary = run_batch(LANDSLIDE_FILE, rows_path, out_path)
        out = list(csv.DictReader(io.StringIO(out_path.read_text(encoding="utf-8"))))
    assert summary.rows == len(out) == 3
    assert "1 values, but the header has 4 columns" in out[-1]["error"], out[-1]["error"]
