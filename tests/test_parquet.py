"""granudisp batch with Parquet rows and output (by extension): the CSV output's columns, the
same numbers exactly, the same CSV when the output is CSV."""

from __future__ import annotations

import numpy as np
import pyarrow as pa
import pyarrow.csv as pacsv
import pyarrow.parquet as pq
import pytest
from click.testing import CliRunner

from granudisp.batch import BatchError
from granudisp.cli import main
from granudisp.sweeps import run_batch


@pytest.fixture(scope="module")
def sweep_files(tmp_path_factory):
    folder = tmp_path_factory.mktemp("parquet")
    rng = np.random.default_rng(7)
    n = 300
    h = rng.uniform(0.3, 2.0, n)
    h[[5, 77]] = -1.0  # two bad rows keep their reason
    table = pa.table({"scenario": [f"r{i}" for i in range(n)], "flow.h [m]": h,
                      "material.d": pa.array([f"{float(x)!r} cm" for x in rng.uniform(1, 20, n)]),
                      "flow.length [km]": rng.uniform(5, 100, n)})
    pq.write_table(table, folder / "rows.parquet")
    pacsv.write_csv(table, folder / "rows.csv")
    return folder


def csv_text_table(path):
    names = path.read_text().splitlines()[0].split(",")
    return pacsv.read_csv(path, convert_options=pacsv.ConvertOptions(
        column_types={n: pa.string() for n in names}, strings_can_be_null=False))


def test_parquet_output_holds_the_csv_numbers(sweep_files, scenarios_dir):
    base = scenarios_dir / "landslide.toml"
    assert run_batch(base, sweep_files / "rows.csv", sweep_files / "out.csv").failed == 2
    assert run_batch(base, sweep_files / "rows.parquet", sweep_files / "out.parquet").failed == 2
    parquet, text = pq.read_table(sweep_files / "out.parquet"), csv_text_table(sweep_files / "out.csv")
    assert parquet.column_names == text.column_names
    for name in parquet.column_names:
        ours, theirs = parquet.column(name).to_pylist(), text.column(name).to_pylist()
        if pa.types.is_float64(parquet.schema.field(name).type) and name not in ("flow.h [m]", "flow.length [km]"):
            # repr digits round-trip: the float64 is exactly the CSV cell's number (no tolerance)
            assert ours == [None if t == "" else float(t) for t in theirs], name
        elif pa.types.is_string(parquet.schema.field(name).type):
            assert [o or "" for o in ours] == theirs, name
    assert parquet.column("error").to_pylist()[5].startswith("flow.h:")


def test_parquet_rows_to_csv_is_the_csv_run(sweep_files, scenarios_dir):
    base = scenarios_dir / "landslide.toml"
    run_batch(base, sweep_files / "rows.csv", sweep_files / "a.csv")
    run_batch(base, sweep_files / "rows.parquet", sweep_files / "b.csv")
    run_batch(base, sweep_files / "rows.csv", sweep_files / "c.parquet")
    run_batch(base, sweep_files / "rows.parquet", sweep_files / "d.parquet")
    csv_in, parquet_in = pq.read_table(sweep_files / "c.parquet"), pq.read_table(sweep_files / "d.parquet")
    # echoed numbers are text from a CSV, float64 from Parquet; every result column is the same
    assert csv_in.drop_columns(["flow.h [m]", "flow.length [km]"]).equals(
        parquet_in.drop_columns(["flow.h [m]", "flow.length [km]"]))


def test_cli_by_extension_and_a_file_that_is_not_parquet(sweep_files, scenarios_dir, tmp_path):
    base = str(scenarios_dir / "landslide.toml")
    out = tmp_path / "cli.parquet"
    result = CliRunner().invoke(main, ["batch", base, str(sweep_files / "rows.parquet"), "-o", str(out)])
    assert result.exit_code == 1 and "2 of 300 rows failed" in result.output  # the two bad rows
    assert pq.read_table(out).num_rows == 300
    fake = tmp_path / "fake.parquet"
    fake.write_text("scenario\nx\n")
    with pytest.raises(BatchError, match="not a Parquet file"):
        run_batch(base, fake, tmp_path / "x.parquet")
    result = CliRunner().invoke(main, ["batch", base, str(fake), "-o", str(tmp_path / "y.parquet")])
    assert result.exit_code == 2 and "not a Parquet file" in result.output


@pytest.mark.parametrize("cells, kind", [([[1.0], [2.0]], "list<element: double>"), ([{"a": 1}], "struct<a: int64>"),
                                         ([b"1"], "binary")])
def test_a_column_of_lists_structs_or_bytes_is_one_line_naming_it(scenarios_dir, tmp_path, cells, kind):
    """Cells that are neither numbers nor text: the cast to text failed inside a chunk, an
    internal error (exit 3). Now the file and the column, exit 2, before any row; the same
    from the Python API."""
    import granudisp

    rows = tmp_path / "rows.parquet"
    pq.write_table(pa.table({"flow.h [m]": cells}), rows)
    base = str(scenarios_dir / "landslide.toml")
    result = CliRunner().invoke(main, ["batch", base, str(rows), "-o", str(tmp_path / "out.csv")])
    assert result.exit_code == 2 and result.output == (f"error: {rows}: flow.h [m]: holds {kind} cells "
                                                       "(expected numbers or text)\n")
    assert not (tmp_path / "out.csv").exists()
    with pytest.raises(BatchError, match="expected numbers or text"):
        granudisp.sweep(base, pa.table({"flow.h [m]": cells}))


def test_a_string_view_column_is_text(scenarios_dir):
    # (newer Arrow producers, e.g. polars, hand text over as string_view)
    import granudisp

    base = str(scenarios_dir / "landslide.toml")
    out = granudisp.sweep(base, pa.table({"flow.h [m]": pa.array(["1", "2"], type=pa.string_view())}))
    plain = granudisp.sweep(base, pa.table({"flow.h [m]": ["1", "2"]}))
    assert out.column("error").to_pylist() == ["", ""]
    assert out.column("D_eff [m^2/s]").to_pylist() == plain.column("D_eff [m^2/s]").to_pylist()


def test_a_missing_parquet_file_is_not_found(scenarios_dir, tmp_path):
    result = CliRunner().invoke(main, ["batch", str(scenarios_dir / "landslide.toml"), str(tmp_path / "no.parquet"),
                                       "-o", str(tmp_path / "out.csv")])
    assert result.exit_code == 2 and result.output == f"error: {tmp_path / 'no.parquet'}: file not found\n"


def test_chunks_on_threads_come_back_in_order_and_equal_one_thread(sweep_files, scenarios_dir, tmp_path,
                                                                   monkeypatch):
    """Many chunks on several compute threads (each chunk's result table made on its thread):
    the same file as one thread, Parquet and CSV out, the two bad rows where they belong."""
    from granudisp import sweeps

    base = scenarios_dir / "landslide.toml"
    monkeypatch.setattr(sweeps, "CHUNK_ROWS", 23)  # 14 chunks of the 300 rows
    outputs = {}
    for threads in (1, 3):
        monkeypatch.setattr(sweeps, "COMPUTE_THREADS", threads)
        for suffix in ("parquet", "csv"):
            out = tmp_path / f"t{threads}.{suffix}"
            assert run_batch(base, sweep_files / "rows.parquet", out).failed == 2
            outputs[threads, suffix] = out
    assert pq.read_table(outputs[1, "parquet"]).equals(pq.read_table(outputs[3, "parquet"]))
    assert outputs[1, "csv"].read_bytes() == outputs[3, "csv"].read_bytes()
    labels = pq.read_table(outputs[3, "parquet"]).column("scenario").to_pylist()
    assert labels == [f"r{i}" for i in range(300)]
    errors = pq.read_table(outputs[3, "parquet"]).column("error").to_pylist()
    assert [i for i, e in enumerate(errors) if e] == [5, 77]


def test_a_failing_chunk_surfaces_and_leaves_no_output(sweep_files, scenarios_dir, tmp_path, monkeypatch):
    """An exception in one chunk on a compute thread reaches the caller (no hang), and the
    output file is not left half-written."""
    from granudisp import sweeps

    monkeypatch.setattr(sweeps, "CHUNK_ROWS", 23)
    monkeypatch.setattr(sweeps, "COMPUTE_THREADS", 3)
    real = sweeps.compute
    calls = {"n": 0}

    def failing(*args, **kwargs):
        calls["n"] += 1
        if calls["n"] == 4:
            raise RuntimeError("chunk four fails")
        return real(*args, **kwargs)

    monkeypatch.setattr(sweeps, "compute", failing)
    out = tmp_path / "broken.parquet"
    with pytest.raises(RuntimeError, match="chunk four fails"):
        run_batch(scenarios_dir / "landslide.toml", sweep_files / "rows.parquet", out)
    assert not out.exists() and not list(tmp_path.iterdir())


def test_a_release_column_of_numbers_and_of_words(scenarios_dir, tmp_path):
    # flow.release from Parquet: float64 heights in the header's unit (null: the base's), or
    # words; the same rows as the CSV's text cells
    base = scenarios_dir / "landslide.toml"
    heights = pa.table({"flow.release [cm]": pa.array([30.0, None, 0.0, 250.0])})
    words = pa.table({"flow.release": ["0.3 m", "", "bed", "2.5 m"]})
    pq.write_table(heights, tmp_path / "heights.parquet")
    pacsv.write_csv(words, tmp_path / "words.csv")
    assert run_batch(base, tmp_path / "heights.parquet", tmp_path / "a.parquet").failed == 1  # 2.5 m > h
    assert run_batch(base, tmp_path / "words.csv", tmp_path / "b.parquet").failed == 1
    a, b = pq.read_table(tmp_path / "a.parquet"), pq.read_table(tmp_path / "b.parquet")
    for name in ("sigma_moments [m]", "skewness", "error"):
        assert a.column(name).to_pylist() == b.column(name).to_pylist(), name
    sigma = a.column("sigma_moments [m]").to_pylist()
    assert sigma[0] != sigma[1] != sigma[2] and sigma[3] is None
    assert a.column("error").to_pylist()[3].startswith("flow.release: z0 = 2.5 m is outside the layer")


@pytest.mark.parametrize("cells", [["", "", ""], ["a", "", "σ(t_adv) = 3 km", ""], ["x", "y", ""], [], [""] * 9 + ["last"]])
def test_a_mostly_empty_text_column_is_the_plain_conversion(cells):
    """sweeps._mostly_empty_text converts the non-empty cells only and places them by an index:
    it must give exactly pa.array's column, whatever the share and place of the empty ones."""
    from granudisp.sweeps import _mostly_empty_text

    values = np.array(cells, dtype=object)
    assert _mostly_empty_text(values).equals(pa.array(values, type=pa.string()))
