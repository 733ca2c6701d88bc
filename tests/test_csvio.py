"""csvio.py: the domain-free CSV plumbing — floats printed byte-identical to ``repr``, cells
quoted as ``csv.writer`` quotes them, and the header record read with one-line refusals.
(The chunked reading and its fallback are exercised through the sweep in tests/test_batch.py.)"""

from __future__ import annotations

import csv
import io
import os

import numpy as np
import pytest

from granudisp import csvio

#: Values at every layout boundary where pyarrow's shortest-digit text differs from repr.
EDGES = [0.0, -0.0, 1.0, 8.0, 9999999999.0, 1e10, 1.2e11, 123456789012345.6, 9.999999999999998e15, 1e16,
         1e-4, 9.99e-5, 1.23e-5, 1e-5, 1.23e-6, 1e-6, 1.2e-7, 1e-9, 5e-324, 1.7976931348623157e308, 0.1, 1 / 3,
         -1.5, -1e-7, -1.2e11, np.inf, -np.inf]


def test_floats_at_every_layout_boundary_print_as_repr():
    x = np.array(EDGES)
    assert csvio.format_floats(x).to_pylist() == [repr(float(v)) for v in x]


def test_random_floats_of_all_magnitudes_print_as_repr():
    rng = np.random.default_rng(3)
    # mantissas and exponents from 1e-30 to 1e30, both signs: every kind of layout, 20,000 values
    x = rng.uniform(1, 10, 20_000) * 10.0 ** rng.integers(-30, 31, 20_000) * rng.choice([-1.0, 1.0], 20_000)
    x[::7] = np.round(x[::7])  # integral values print with ".0"
    assert csvio.format_floats(x).to_pylist() == [repr(v) for v in x.tolist()]


def test_nan_is_an_empty_cell():
    assert csvio.format_floats(np.array([np.nan, 2.0])).to_pylist() == [None, "2.0"]


def test_text_is_quoted_as_csv_writer_quotes_it():
    values = ["plain", "a, b", 'say "hi"', "two\nlines", "cr\rhere", "", "ünï"]
    out = io.StringIO()
    csv.writer(out).writerow(values)  # the default dialect (its \r\n terminator makes \r a quoting reason too)
    assert ",".join(csvio.quote_text(values).to_pylist()) + "\r\n" == out.getvalue()


def test_the_header_is_the_first_non_empty_record(tmp_path):
    path = tmp_path / "rows.csv"
    path.write_text('\ufeff\n\n"scenario","flow.h [m]",material.d [mm]\n1,2,3\n', encoding="utf-8")
    assert csvio.read_header_cells(path) == ["scenario", "flow.h [m]", "material.d [mm]"]  # BOM dropped


@pytest.mark.parametrize("make, words", [
    (lambda p: None, "file not found"),
    (lambda p: p.mkdir(), "is a directory"),
    (lambda p: p.write_text(""), "is empty (expected a header"),
    (lambda p: p.write_bytes(b"a,\xff\xfe\n"), "is not UTF-8 text"),
    (lambda p: os.mkfifo(p), "is a FIFO (named pipe), not a regular file"),
])
def test_unreadable_headers_are_one_csv_error(tmp_path, make, words):
    path = tmp_path / "rows.csv"
    make(path)
    with pytest.raises(csvio.CsvError) as info:
        csvio.read_header_cells(path)
    assert words in info.value.message and "\n" not in info.value.message
