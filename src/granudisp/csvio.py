"""CSV plumbing with no granular physics in it: the ``name [unit]`` header convention, reading a
large file in chunks, numbers as text byte-identical to ``repr``, quoting as ``csv.writer``
does, and the progress bar (the output file itself is :func:`granudisp.safeio.open_output`).

Why pyarrow: for a million closed-form rows the physics takes about a second; reading the
cells and printing ~15 million floats at full precision is the rest. On the project's machine
the standard library needs about 3 s to read and transpose the cells of a million rows and
0.6-0.7 us per ``repr(float)`` (about 10 s for the output alone), and numpy's float-to-text
cast is no faster. pyarrow's streaming CSV reader and its vectorised casts (text to float and
back) do the same work several times faster, in C++, releasing the GIL, so chunks are
formatted on two threads. pyarrow prints the shortest round-trip digits, as ``repr`` does,
but lays some of them out differently (``1e-7``, ``8``, ``1.5e+11``); :func:`format_floats`
rewrites exactly those to repr's layout (checked on samples of every kind at run time, and
against repr on millions of values in tests/test_batch.py). polars formats floats faster
still, but its CSV reader silently fills a short row with empty cells; pyarrow reports such rows.
"""

from __future__ import annotations

import csv
import io
import os
import re
import stat
import sys
import time
from pathlib import Path
from typing import Iterator

import numpy as np
import pyarrow as pa
import pyarrow.compute as pc
import pyarrow.csv as pa_csv

from .display import HEADER  # noqa: F401  (the name [unit] convention, shared with profile tables)


class CsvError(ValueError):
    """A file that cannot be read as CSV; ``message`` says why (without the file name)."""

    def __init__(self, message: str):
        self.message = message
        super().__init__(message)


#: The reader cuts the file into blocks of this many bytes: one chunk of rows each (about
#: 11,000 rows of five numbers). Larger blocks gain nothing measurable and cost memory
#: (1 MiB: 270 MB peak for a million rows against 225 MB at 512 KiB).
BLOCK_BYTES = 1 << 19

# The csv module refuses a field over 128 KiB by default; a cell of any size must be read (and
# judged, as that row's error) rather than failing the whole file after rows already ran.
csv.field_size_limit(sys.maxsize)
#: Rows per chunk when the csv module reads (files pyarrow cannot read, e.g. ragged rows).
FALLBACK_CHUNK_ROWS = 20_000
#: A run projected to take longer than this (seconds) shows a progress bar on a terminal.
PROGRESS_AFTER_SECONDS = 2.0

_NEEDS_QUOTES = r'[,"\r\n]'


def _filled(value: str, n: int) -> np.ndarray:
    """``np.full(n, value, dtype=object)``, ten times faster."""
    return np.repeat(np.array([value], dtype=object), n)


def _to_numpy_bool(array) -> np.ndarray:
    return array.to_numpy(zero_copy_only=False).astype(bool, copy=False)


# ------------------------------------------------------------------------------- numbers
def format_floats(x: np.ndarray) -> pa.Array:
    """Floats as CSV text, byte-identical to ``repr`` (the shortest round-trip digits);
    nan -> null (an empty cell), inf -> ``inf``.

    pyarrow's cast gives the same digits as repr but its own layout: positional from 1e-6 to
    below 1e10 without a trailing ``.0``, otherwise ``1.5e+11`` / ``1e-7``. repr is positional
    from 1e-4 to below 1e16, always with a point, and pads the exponent to two digits. The
    places where the two differ are found from the values (exactly: a float below 10^k prints
    with a decimal exponent below k) and rewritten, on the magnitudes; the sign goes on last.
    A sample of every kind is checked against repr, and a mismatch (a pyarrow with another
    layout) falls back to repr for the array.
    """
    x = np.ascontiguousarray(x, dtype=float)
    a = np.abs(x)
    text = pc.cast(pa.array(a), pa.string())
    kinds = {
        "integral": ((a >= 1.0) & (a < 1e10) & (np.floor(a) == a)) | (a == 0.0),  # "8" -> "8.0"
        "e-5": (a >= 1e-5) & (a < 1e-4),  # "0.0000123" -> "1.23e-05"
        "e-6": (a >= 1e-6) & (a < 1e-5),  # "0.00000123" -> "1.23e-06"
        "e-9..-7": (a >= 1e-9) & (a < 1e-6),  # "1.2e-7" -> "1.2e-07"
        "e+10..15": (a >= 1e10) & (a < 1e16),  # "1.2e+11" -> "120000000000.0"
        "negative": np.signbit(x) & ~np.isnan(x),  # "1.5" -> "-1.5", last
    }
    for kind, mask in kinds.items():
        if not mask.any():
            continue
        selected = pa.array(mask)
        part = text.filter(selected)
        if kind == "integral":
            part = pc.binary_join_element_wise(part, ".0", "")
        elif kind in ("e-5", "e-6"):  # the first significant digit sits at a fixed place
            first = 6 if kind == "e-5" else 7
            part = pc.binary_join_element_wise(pc.utf8_slice_codeunits(part, first, first + 1), ".",
                                               pc.utf8_slice_codeunits(part, first + 1), kind.replace("e-", "e-0"), "")
            part = pc.replace_substring(part, ".e", "e")  # a single digit: "1e-05"
        elif kind == "e-9..-7":
            part = pc.replace_substring(part, "e-", "e-0")
        elif kind == "e+10..15":
            part = _positional_from_exponent(part)
        else:
            part = pc.binary_join_element_wise("-", part, "")
        text = pc.replace_with_mask(text, selected, part)
    nan = np.isnan(x)
    if nan.any():
        text = pc.if_else(pa.array(nan), pa.scalar(None, pa.string()), text)
    if not _looks_like_repr(x, text, kinds.values()):
        text = pa.array([None if v != v else repr(v) for v in x.tolist()], type=pa.string())
    return text


def _positional_from_exponent(part: pa.Array) -> pa.Array:
    """``d.ddde+E`` -> repr's positional form, for 10 <= E <= 15 (|x| in [1e10, 1e16))."""
    # All digits and 16 zeros, then per exponent a point after E + 1 digits, padding dropped:
    # "1.2e+11" -> "12" + zeros -> "120000000000" "." "" -> "120000000000.0".
    digits = pc.replace_substring_regex(part, r"^(\d)(?:\.(\d*))?e\+\d+$", r"\1\2" + "0" * 16)
    result = part
    for E in range(10, 16):
        has = pc.ends_with(part, f"e+{E}")
        if not pc.any(has).as_py():
            continue
        moved = pc.replace_substring_regex(digits.filter(has), rf"^(\d{{{E + 1}}})(\d*?)0*$", r"\1.\2")
        moved = pc.replace_substring_regex(moved, r"\.$", ".0")
        result = pc.replace_with_mask(result, has, moved)
    return result


def _looks_like_repr(x: np.ndarray, text: pa.Array, masks, per_kind: int = 3) -> bool:
    """True when a few values of every kind, and a few others, read exactly as repr prints them."""
    picks = [np.flatnonzero(mask)[:per_kind] for mask in masks]
    picks.append(np.linspace(0, x.size - 1, num=min(x.size, 8)).astype(int))
    index = np.unique(np.concatenate(picks))
    got = text.take(pa.array(index, type=pa.int64())).to_pylist()
    want = [None if v != v else repr(v) for v in x[index].tolist()]
    return got == want


def quote_text(values) -> pa.Array:
    """Text cells quoted as ``csv.writer`` quotes them by default (a cell holding a comma,
    quote or line break is put in quotes, its quotes doubled); None -> an empty cell."""
    if isinstance(values, np.ndarray) and values.dtype == object and values.size and _all_same(values):
        constant = _quote_one(values[0])
        return pc.fill_null(pa.nulls(values.size, pa.string()), constant) if constant else \
            pa.nulls(values.size, pa.string())
    array = values if isinstance(values, pa.Array) else pa.array(values, type=pa.string())
    if not _has_special(array):
        return array
    needs = pc.match_substring_regex(array, _NEEDS_QUOTES)
    if pc.any(needs).as_py():
        quoted = pc.binary_join_element_wise('"', pc.replace_substring(array.filter(needs), '"', '""'), '"', "")
        array = pc.replace_with_mask(array, needs, quoted)
    return array


def _all_same(values: np.ndarray) -> bool:
    first = values[0]
    return bool((values == first).all()) if isinstance(first, str) else False


def _has_special(array: pa.Array) -> bool:
    """Whether any value may need quotes: a fast scan of the raw bytes before any regex."""
    data = array.buffers()[2]
    if data is None:
        return False
    raw = data.to_pybytes()
    return any(mark in raw for mark in (b",", b'"', b"\r", b"\n"))


def _quote_one(value: str) -> str:
    if any(mark in value for mark in ',"\r\n'):
        return '"' + value.replace('"', '""') + '"'
    return value


def _string_data(array: pa.Array) -> memoryview:
    """The concatenated values of a string array, straight from its buffers (no copy)."""
    offsets = np.frombuffer(array.buffers()[1], dtype=np.int32, count=len(array) + 1, offset=array.offset * 4)
    data = array.buffers()[2]
    if data is None:
        return memoryview(b"")
    return memoryview(data)[int(offsets[0]):int(offsets[-1])]


def _csv_line(cells: list[str]) -> bytes:
    buffer = io.StringIO()
    csv.writer(buffer, lineterminator="\n").writerow(cells)
    return buffer.getvalue().encode("utf-8")


class _Fallback(Exception):
    """pyarrow cannot go on with this file (a ragged row, bad quoting, bad UTF-8): the csv
    module reads the rest."""


def check_regular(path: Path) -> None:
    """Refuse a FIFO, a device or a socket before reading it (a FIFO with no writer would block
    and a device such as /dev/zero never ends): opened without blocking, judged by ``fstat``."""
    try:
        fd = os.open(path, os.O_RDONLY | os.O_NONBLOCK)
    except OSError:
        return  # open() below says what is wrong
    try:
        mode = os.fstat(fd).st_mode
    finally:
        os.close(fd)
    if not stat.S_ISREG(mode) and not stat.S_ISDIR(mode):
        what = "a FIFO (named pipe)" if stat.S_ISFIFO(mode) else "a device" if (
            stat.S_ISCHR(mode) or stat.S_ISBLK(mode)) else "not a regular file"
        raise CsvError(f"is {what}, not a regular file (expected a CSV file)")


def read_header_cells(path: Path) -> list[str]:
    """The first non-empty record of ``path``, read by the csv module. Raises :class:`CsvError`."""
    check_regular(path)
    try:
        with open(path, newline="", encoding="utf-8-sig") as handle:
            for record in csv.reader(handle):
                if record:
                    return record
    except FileNotFoundError:
        raise CsvError("file not found") from None
    except IsADirectoryError:
        raise CsvError("is a directory, not a CSV file") from None
    except UnicodeDecodeError as error:
        raise CsvError(f"is not UTF-8 text ({error.reason} at byte {error.start})") from None
    except (OSError, csv.Error) as error:
        raise CsvError(f"cannot be read ({error})") from None
    raise CsvError("is empty (expected a header naming the columns, e.g. "
                     "`scenario,material.d [mm],flow.h [m]`, then one row per run)")


def _arrow_chunks(path: Path, header_cells: list[str], state: dict) -> Iterator[list[pa.Array]]:
    """Chunks of cells (one string array per column) from pyarrow's streaming reader.

    Raises :class:`_Fallback` at a row pyarrow cannot read (a row with the wrong number of
    values, bad quoting or encoding); the chunks before it have been yielded whole, so the
    csv module can take over at row ``state["rows"]``.
    """
    width = len(header_cells)
    names = [f"c{i}" for i in range(width)]
    try:
        reader = pa_csv.open_csv(
            path,
            read_options=pa_csv.ReadOptions(block_size=BLOCK_BYTES, column_names=names),
            parse_options=pa_csv.ParseOptions(newlines_in_values=True, invalid_row_handler=lambda row: "error"),
            convert_options=pa_csv.ConvertOptions(column_types={n: pa.string() for n in names},
                                                  strings_can_be_null=False, quoted_strings_can_be_null=False))
        # Closed on every way out: a reader left to the interpreter's shutdown can abort the
        # process from its read-ahead thread (apache/arrow#34314).
        with reader:
            first = True
            for batch in reader:
                columns = list(batch.columns)
                if first:  # the header, read as a row: it must be what the csv module saw
                    first = False
                    if batch.num_rows == 0 or [c[0].as_py() for c in columns] != header_cells:
                        raise _Fallback()
                    columns = [c.slice(1) for c in columns]
                state["bytes"] += BLOCK_BYTES
                yield columns
    except pa.ArrowException as error:
        raise _Fallback() from error


def _ragged_message(values: int, width: int) -> str:
    return f"row: {values} values, but the header has {width} columns (expected one value per column)"


def _stdlib_chunks(path: Path, width: int, skip: int, state: dict,
                   chunk_rows: int = FALLBACK_CHUNK_ROWS) -> Iterator[tuple[list[pa.Array], np.ndarray | None]]:
    """Chunks of cells from the csv module, after the header and ``skip`` data rows (blank
    lines skipped, as pyarrow skips them). A row with the wrong number of values keeps its
    place: padded or cut to the header, with its problem."""
    try:
        with open(path, newline="", encoding="utf-8-sig") as handle:
            def lines():
                for line in handle:
                    state["bytes"] += len(line)
                    yield line

            records = (record for record in csv.reader(lines(), strict=True) if record)
            next(records, None)  # the header
            for _ in range(skip):
                next(records, None)
            while True:
                block, problems = [], []
                for record in records:
                    if len(record) != width:
                        problems.append(_ragged_message(len(record), width))
                        record = (record + [""] * width)[:width]
                    else:
                        problems.append("")
                    block.append(record)
                    if len(block) >= chunk_rows:
                        break
                if not block:
                    return
                columns = [pa.array(list(column), pa.string()) for column in zip(*block)]
                yield columns, (np.array(problems, dtype=object) if any(problems) else None)
    except UnicodeDecodeError as error:
        raise CsvError(f"is not UTF-8 text ({error.reason})") from None
    except csv.Error as error:
        raise CsvError(f"is not valid CSV ({error})") from None


class _Progress:
    """A rich progress bar on stderr, shown only when asked (a terminal) and once the run is
    projected to take longer than :data:`PROGRESS_AFTER_SECONDS`."""

    def __init__(self, path: Path, enabled: bool):
        self.enabled = enabled
        self.started = time.perf_counter()
        self.bar = None
        self.total = max(1, path.stat().st_size) if enabled else 1

    def update(self, bytes_done: int, rows_done: int) -> None:
        if not self.enabled:
            return
        done = min(max(bytes_done, 1), self.total)
        if self.bar is None:
            elapsed = time.perf_counter() - self.started
            if done >= self.total or elapsed * self.total / done < PROGRESS_AFTER_SECONDS:
                return
            from rich.console import Console
            from rich.progress import Progress

            self.bar = Progress(console=Console(stderr=True), transient=True)
            self.bar.start()
            self.task = self.bar.add_task("rows", total=self.total)
        self.bar.update(self.task, completed=done, description=f"{rows_done:,} rows")

    def close(self) -> None:
        if self.bar is not None:
            self.bar.stop()
