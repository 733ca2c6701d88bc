"""granudisp.sweep: DataFrames and Arrow tables through the batch steps, the same digits as
`granudisp batch`; Result.to_dict / _repr_html_; the package's public names."""

from __future__ import annotations

import re
import subprocess
import sys

import numpy as np
import pyarrow as pa
import pyarrow.csv as pacsv
import pytest

import granudisp
from granudisp.batch import BatchError, run_batch
from granudisp.sweeps import string_cells

ROWS = {
    "scenario": ["shallow", "deep", "bad", "fine"],
    "flow.h [m]": [0.5, 2.0, -1.0, 1.0],
    "material.d": ["10 cm", "3 cm", "1 cm", "0.3 mm"],
    "flow.length [km]": [10.0, 100.0, 20.0, None],
}


def csv_batch(landslide_path, rows: dict, tmp_path) -> pa.Table:
    """The rows through `run_batch` (CSV in, CSV out), every output cell read back as text."""
    text = ",".join(rows) + "\n" + "".join(
        ",".join("" if v is None else (repr(v) if isinstance(v, float) else v) for v in row) + "\n"
        for row in zip(*rows.values()))
    (tmp_path / "rows.csv").write_text(text)
    run_batch(landslide_path, tmp_path / "rows.csv", tmp_path / "out.csv")
    names = (tmp_path / "out.csv").read_text().splitlines()[0].split(",")
    return pacsv.read_csv(tmp_path / "out.csv", convert_options=pacsv.ConvertOptions(
        column_types={n: pa.string() for n in names}, strings_can_be_null=False))


def assert_same_cells(table: pa.Table, csv: pa.Table) -> None:
    """Every result cell equal: a float64 exactly the number its CSV text reads as (repr
    digits round-trip, so equality is exact; no tolerance), null where the CSV cell is empty."""
    assert table.column_names[-30:] == csv.column_names[-30:]
    for name in csv.column_names:
        if name not in table.column_names:
            continue
        ours, theirs = table.column(name).to_pylist(), csv.column(name).to_pylist()
        if pa.types.is_floating(table.schema.field(name).type):
            assert [None if t == "" else float(t) for t in theirs] == ours, name
        elif name not in ("flow.h [m]", "flow.length [km]"):  # echoed numbers keep their own type
            assert [t or "" for t in theirs] == [o or "" for o in ours], name


def test_arrow_table_gives_the_batch_digits(scenarios_dir, tmp_path):
    landslide = scenarios_dir / "landslide.toml"
    out = granudisp.sweep(landslide, pa.table(ROWS))
    assert isinstance(out, pa.Table) and out.num_rows == 4
    assert_same_cells(out, csv_batch(landslide, ROWS, tmp_path))
    errors = out.column("error").to_pylist()
    assert errors[2].startswith("flow.h:") and errors[0] == errors[1] == errors[3] == ""
    assert out.column("D_eff [m^2/s]").to_pylist()[2] is None  # a bad row keeps empty results


def test_dataframe_in_dataframe_out(scenarios_dir, tmp_path):
    pd = pytest.importorskip("pandas")
    landslide = scenarios_dir / "landslide.toml"
    frame = pd.DataFrame(ROWS, index=[10, 11, 12, 13])
    out = granudisp.sweep(landslide, frame)
    assert isinstance(out, pd.DataFrame) and list(out.index) == [10, 11, 12, 13]
    assert out["scenario"].tolist() == ROWS["scenario"]
    assert out["D_eff [m^2/s]"].dtype == np.float64
    reference = granudisp.sweep(landslide, pa.table(ROWS))
    # the same float64 cells as the Arrow path (NaN in pandas where Arrow has null)
    np.testing.assert_array_equal(out["D_eff [m^2/s]"].to_numpy(),
                                  reference.column("D_eff [m^2/s]").to_numpy(zero_copy_only=False))


def test_a_scene_as_base_and_a_bad_header(landslide):
    out = granudisp.sweep(landslide, pa.table({"flow.h [m]": [1.0]}))
    assert out.column("regime").to_pylist() == [granudisp.estimate(landslide).regime]
    with pytest.raises(BatchError, match="unknown column"):
        granudisp.sweep(landslide, pa.table({"flow.hh [m]": [1.0]}))
    with pytest.raises(TypeError, match="DataFrame or a pyarrow Table"):
        granudisp.sweep(landslide, {"flow.h [m]": [1.0]})


def test_arrow_sweep_needs_no_pandas(scenarios_dir):
    # pandas made unimportable (pyarrow itself would load it lazily if present): the Arrow path runs
    code = ("import sys\nclass NoPandas:\n    def find_spec(self, name, *rest):\n"
            "        if name.split('.')[0] == 'pandas': raise ImportError(name)\n"
            "sys.meta_path.insert(0, NoPandas())\nimport pyarrow as pa, granudisp\n"
            f"out = granudisp.sweep({str(scenarios_dir / 'landslide.toml')!r}, pa.table({{'flow.h [m]': [1.0]}}))\n"
            "print(out.column('regime')[0], 'pandas' in sys.modules)")
    assert subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True).stdout == "taylor False\n"


def test_result_to_dict_and_html(landslide):
    result = granudisp.estimate(landslide)
    data = result.to_dict()
    assert data["D_eff"] == result.D_eff and data["regime"] == "taylor"
    assert isinstance(data["warnings"], list)
    page = result._repr_html_()
    assert page.startswith("<table>") and "effective dispersivity" in page and repr(result.D_eff) in page


def test_estimate_given_a_path_or_a_dict_says_what_it_takes(scenarios_dir):
    # (it was an AttributeError from deep inside: 'str' object has no attribute 'table')
    path = scenarios_dir / "landslide.toml"
    for given, hint in ((str(path), "granudisp.load_scenario(path)"), (path, "granudisp.load_scenario(path)"),
                        ({"flow": {}}, "granudisp.scenario_from_dict(...)")):
        with pytest.raises(TypeError, match=rf"^estimate takes a Scene, not \w+ \(.*{re.escape(hint)}\)$"):
            granudisp.estimate(given)
    assert granudisp.estimate(granudisp.load_scenario(path)).regime == "taylor"


def test_public_names():
    assert {"sweep", "estimate", "load_scenario", "run_batch", "Result", "json_schema"} <= set(granudisp.__all__)
    assert set(granudisp.__all__) <= set(dir(granudisp))
    for name in granudisp.__all__:
        assert getattr(granudisp, name) is not None


def test_number_columns_give_the_results_of_their_texts(scenarios_dir):
    """float64 columns are read without writing their texts (the Parquet fast path); every
    result and message must be what the same cells as text give, edge values included:
    zero, -0, subnormal, overflow through the unit, infinities, NaN and null (not given)."""
    edges = [0.5, 0.0, -0.0, 5e-324, 1e308, np.inf, -np.inf, np.nan, None, -2.0, 2.0, 1e-300]
    rng = np.random.default_rng(8)
    ordinary = 10 ** rng.uniform(-1, 0.3, 20)  # good rows: their numbers must agree too
    edges += ordinary.tolist()
    n = len(edges)
    table = pa.table({
        "flow.h [m]": pa.array(edges, type=pa.float64()),
        "material.d [cm]": pa.array(edges[:12][::-1] + (ordinary * 3).tolist(), type=pa.float64()),
        "flow.length [km]": pa.array([10.0, 1e306] + edges[2:], type=pa.float64()),
        "material.chi": pa.array([0.04] * (n - 2) + [np.nan, -1.0], type=pa.float64()),
        "flow.mean_speed": pa.array([3.0] + [None] * (n - 1), type=pa.float64()),  # no unit: an error
        "flow.profile.alpha": pa.array([1.5] * n, type=pa.float32()),  # float32 goes as its text
    })
    landslide = scenarios_dir / "landslide.toml"
    as_numbers = granudisp.sweep(landslide, table)
    # the texts the batch steps read for number cells before (NaN, pandas' missing value, as empty)
    as_text = granudisp.sweep(landslide, pa.table(string_cells(table), names=table.column_names))
    assert as_numbers.num_rows == n
    for name in as_numbers.column_names[len(table.column_names):]:
        assert as_numbers.column(name).to_pylist() == as_text.column(name).to_pylist(), name
    errors = as_numbers.column("error").to_pylist()
    assert "bare number" in errors[0]  # mean speed without a unit
    assert sum(e == "" for e in errors) >= 18  # the ordinary rows are good rows
