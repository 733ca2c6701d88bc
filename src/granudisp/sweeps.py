"""Sweeps as tables: a base scenario over the rows of a pandas DataFrame, a pyarrow Table or a
Parquet file, on this machine or partitioned over a dask.distributed cluster.

    >>> import pyarrow as pa, granudisp
    >>> rows = pa.table({"flow.h [m]": [0.5, 1.0, -1.0]})
    >>> out = granudisp.sweep("scenarios/landslide.toml", rows)
    >>> out.column("regime").to_pylist(), out.column("error").to_pylist()[2]
    (['taylor', 'taylor', ''], 'flow.h: -1.0 m is not positive (expected a positive depth)')

The rows follow :mod:`granudisp.batch`'s header convention (``flow.h [ft]``: the dotted
schema path, the unit of a bare number in brackets; a text cell may carry its own unit) and go
through the same steps (:func:`~granudisp.batch.build_rows`, :func:`~granudisp.pipeline.row_errors`,
:func:`~granudisp.pipeline.run`), so a row gives the same numbers here as in ``granudisp batch``:
the result table has the batch output's columns (:func:`~granudisp.batch.output_header`), numbers
as float64 (null where the CSV has an empty cell), text as strings.

A numeric input cell (float64, int) is read as the text of its shortest round-trip digits
(pyarrow's cast, exact), which is what the CSV reader would see for the same number.
"""

from __future__ import annotations

import collections
import os
from concurrent.futures import ThreadPoolExecutor
from dataclasses import fields
from pathlib import Path

import numpy as np
import pyarrow as pa
import pyarrow.compute as pc

from . import batch, csvio
from .model import ColumnResults, Result, Scene, the_one_text
from .physics import spreading
from .pipeline import one_line_errors, row_errors, run
from .report import warning_column
from .safeio import open_output
from .scenario import load_scenario

#: Rows computed at a time (and rows per task on a cluster): large enough that the per-chunk
#: overhead (Python, pyarrow calls) is small, small enough that memory stays flat.
CHUNK_ROWS = 50_000
#: Threads computing chunks at once in a local Parquet run: one per core, at most 4 (measured
#: on 2 cores only, benchmarks/bench_parquet.py; much of a chunk's work holds the GIL).
COMPUTE_THREADS = max(1, min(os.cpu_count() or 1, 4))
#: File suffixes read and written as Parquet (anything else is CSV).
PARQUET_SUFFIXES = (".parquet", ".pq")
#: How long to try to reach a dask scheduler before saying it cannot be reached.
CONNECT_TIMEOUT = "10s"


def is_parquet(path) -> bool:
    """Whether ``path`` names a Parquet file (by its suffix, :data:`PARQUET_SUFFIXES`)."""
    return isinstance(path, (str, Path)) and Path(str(path)).suffix.lower() in PARQUET_SUFFIXES


# ------------------------------------------------------------------------------ one chunk
def check_cell_types(schema: pa.Schema, source: str) -> None:
    """Refuse a column whose cells are neither numbers nor text (a list, a struct, a map, bytes):
    one :class:`~granudisp.batch.BatchError` line naming it, before any row (the cast to text
    failed inside a chunk, an internal error)."""
    for field in schema:
        kind = field.type
        if isinstance(kind, pa.DictionaryType):
            kind = kind.value_type
        flat = (pa.types.is_integer(kind) or pa.types.is_floating(kind) or pa.types.is_decimal(kind)
                or pa.types.is_string(kind) or pa.types.is_large_string(kind) or pa.types.is_string_view(kind)
                or pa.types.is_boolean(kind) or pa.types.is_null(kind) or pa.types.is_temporal(kind))
        if not flat:
            raise batch.BatchError(source, field.name, f"holds {field.type} cells (expected numbers or text)")


def input_cells(table: pa.Table, header: list[batch.Column]) -> list[pa.Array]:
    """The columns of ``table`` as the batch steps read them. A number column of float64 stays
    numbers: :func:`~granudisp.units.to_si_many` reads them as it would their shortest
    round-trip texts, without writing those. Every other column becomes text
    (:func:`string_cells`), integers and float32 too: the text the CSV would hold of them need
    not be their float64 value."""
    cells = []
    for column, array in zip(header, table.columns):
        array = array.combine_chunks() if isinstance(array, pa.ChunkedArray) else array
        keep = column.is_number and array.type == pa.float64()
        cells.append(array if keep else string_cells(pa.table([array], names=["c"]))[0])
    return cells


def string_cells(table: pa.Table) -> list[pa.Array]:
    """The columns of ``table`` as string arrays (what the batch reader sees): numbers as their
    shortest round-trip text, nulls and NaN as empty cells."""
    cells = []
    for column in table.columns:
        array = column.combine_chunks() if isinstance(column, pa.ChunkedArray) else column
        if pa.types.is_floating(array.type):  # NaN (pandas' missing value) is an empty cell, as null
            array = pc.if_else(pc.is_nan(array), pa.scalar(None, array.type), array)
        if array.type != pa.string():
            array = pc.cast(array, pa.string())
        cells.append(array)
    return cells


def compute(scene: Scene, header: list[batch.Column], cells: list[pa.Array], method: str = "auto",
            taylor_ratio: float = spreading.TAYLOR_RATIO, marginal_ratio: float = spreading.MARGINAL_RATIO,
            moments: bool = True, distribution: bool = False, problems: np.ndarray | None = None):
    """One chunk of rows (string cells in ``header``'s order) through the batch steps:
    ``(rows, out)`` (:class:`~granudisp.batch.Rows`, :class:`~granudisp.model.ColumnResults`)."""
    parsers = {c.path: batch.NumberColumn(c) for c in header if c.is_number}
    rows = batch.build_rows(cells, header, parsers, scene, problems)
    errors = row_errors(rows.columns, method)
    fill = (rows.errors == "") & (errors != "")
    rows.errors[fill] = errors[fill]
    extra = {"distribution": True} if distribution else {}  # only asked for: the engine's newest step
    out = run(rows.columns, method, taylor_ratio, marginal_ratio, rows.errors, moments=moments, **extra)
    return rows, out


def result_table(echo: list[pa.Array], header: list[batch.Column], rows: batch.Rows,
                 out: ColumnResults) -> pa.Table:
    """The batch output of one chunk as a table: the input columns ``echo`` as given (their own
    types; less ``scenario`` and ``kind``), the result columns, ``error``, ``warnings``. The
    same cells as :func:`~granudisp.batch.compose` writes, numbers as float64 (null for an empty cell)."""
    result_names = set(Result.columns())
    good = rows.errors == ""
    names, arrays = [], []
    for column, array in zip(header, echo):
        if column.path not in result_names:
            names.append(column.text)
            arrays.append(array)
    text_sources = {"scenario": rows.labels, "kind": rows.kinds, "profile": rows.columns.profile,
                    "diffusivity": rows.columns.diffusivity}
    known = {"profile": rows.columns.one_profile, "diffusivity": rows.columns.one_model}  # found once already
    for f in fields(Result):
        if not f.metadata.get("column"):
            continue
        names.append(f.metadata["column"])
        if f.metadata["unit"] is None:
            values = text_sources[f.name] if f.name in text_sources else getattr(out, f.name)
            arrays.append(_text_array(values, None if f.name in ("scenario", "kind") else good, known.get(f.name)))
        else:
            values = np.where(good, np.asarray(getattr(out, f.name), dtype=float), np.nan)
            arrays.append(pa.array(values, type=pa.float64(), mask=np.isnan(values)))
    names.append("error")
    arrays.append(_mostly_empty_text(one_line_errors(rows.errors)))
    values = {name: getattr(out, name) for name in batch._WARNING_INPUTS}
    values["d"] = rows.columns.numeric["d"]
    values["notes"] = getattr(out, "notes", None)  # the engine's own warnings, where it has them
    names.append("warnings")
    arrays.append(_mostly_empty_text(warning_column(values, good)))
    return pa.Table.from_arrays(arrays, names=names)


def _text_array(values, good: np.ndarray | None = None, one: str | None = None) -> pa.Array:
    """An object array of str as a string array, ``""`` where ``good`` is False. A column that
    holds one text on every row (a sweep's profile, model, method ...; ``one``, where known) is
    built without converting each cell."""
    values = np.asarray(values, dtype=object)
    blanked = good is not None and not good.all()
    if one is None:
        one = the_one_text(values[good] if blanked else values)  # the blanked rows' text does not count
    if one is not None:
        array = pa.repeat(pa.scalar(one, pa.string()), values.size)
    else:
        array = pa.array(values, type=pa.string())
    if blanked:
        array = pc.if_else(pa.array(good), array, "")
    return array


def _mostly_empty_text(values) -> pa.Array:
    """An object array of str, most of them ``""`` (the error and warnings columns), as a
    string array: only the non-empty cells converted (each conversion holds the GIL), then
    placed by an index taken in Arrow's C++."""
    values = np.asarray(values, dtype=object)
    filled = np.flatnonzero(values != "")
    if filled.size > values.size // 2:
        return pa.array(values, type=pa.string())
    place = np.zeros(values.size, dtype=np.int32)
    place[filled] = np.arange(1, filled.size + 1, dtype=np.int32)
    return pa.array(["", *values[filled].tolist()], type=pa.string()).take(pa.array(place))


def run_table(scene: Scene, table: pa.Table, source: str = "<table>", method: str = "auto",
              taylor_ratio: float = spreading.TAYLOR_RATIO, marginal_ratio: float = spreading.MARGINAL_RATIO,
              moments: bool = True, distribution: bool = False) -> pa.Table:
    """Every row of ``table`` (batch header convention) as ``scene`` with its fields replaced:
    the result table (:func:`result_table`), chunk by chunk. Raises
    :class:`~granudisp.batch.BatchError` for a header that cannot be run."""
    header = batch.parse_header(list(table.column_names), source)
    check_cell_types(table.schema, source)
    pieces = []
    for start in range(0, max(table.num_rows, 1), CHUNK_ROWS):
        part = table.slice(start, CHUNK_ROWS)
        rows, out = compute(scene, header, input_cells(part, header), method, taylor_ratio, marginal_ratio, moments,
                            distribution)
        pieces.append(result_table([c.combine_chunks() for c in part.columns], header, rows, out))
    return pa.concat_tables(pieces) if len(pieces) > 1 else pieces[0]


# ------------------------------------------------------------------------------ public API
def sweep(base, table, method: str = "auto", taylor_ratio: float = spreading.TAYLOR_RATIO,
          marginal_ratio: float = spreading.MARGINAL_RATIO, distribution: bool = False):
    """The base scenario over the rows of ``table``: the same type back with the result columns.

    ``base``: a scenario file or a :class:`~granudisp.model.Scene`; ``table``: a pandas
    DataFrame or a pyarrow Table of overrides in the batch header convention (``flow.h [m]``,
    ``material.d`` with cells such as ``"3 cm"``, ``diffusivity.model``, ``scenario`` ...).
    Returns the input columns, then ``estimate --format csv``'s columns, ``error`` (``""`` for
    a good row; a bad row keeps its reason and empty results) and ``warnings``, in SI units as
    the column names say. pandas is imported only for a DataFrame (``pip install granudisp[pandas]``).
    ``distribution`` adds the distribution at t_adv and the residence-time curve (~0.1-1 s a row).
    Raises :class:`~granudisp.batch.BatchError` for a column that cannot be run.
    """
    scene = base if isinstance(base, Scene) else load_scenario(base)
    if isinstance(table, pa.RecordBatch):
        table = pa.Table.from_batches([table])
    if isinstance(table, pa.Table):
        return run_table(scene, table, method=method, taylor_ratio=taylor_ratio, marginal_ratio=marginal_ratio,
                         distribution=distribution)
    if type(table).__module__.split(".")[0] != "pandas":
        raise TypeError(f"expected a pandas DataFrame or a pyarrow Table, not {type(table).__name__}")
    import pandas as pd

    if not isinstance(table, pd.DataFrame):
        raise TypeError(f"expected a pandas DataFrame or a pyarrow Table, not {type(table).__name__}")
    arrow = pa.Table.from_pandas(table, preserve_index=False)
    result = run_table(scene, arrow, "<DataFrame>", method, taylor_ratio, marginal_ratio, distribution=distribution)
    frame = result.to_pandas()
    frame.index = table.index
    return frame


# ------------------------------------------------------------------------ files and clusters
def _parquet_chunks(path: Path, source: str):
    """``(header cells, chunks)`` of a Parquet rows file: ``chunks(header)`` yields
    ``(echo, cells, None)`` (:func:`input_cells`)."""
    import pyarrow.parquet as pq

    try:
        csvio.check_regular(path)
        handle = pq.ParquetFile(path)
    except csvio.CsvError as error:
        raise batch.BatchError(source, None, error.message) from None
    except FileNotFoundError:  # as the CSV reader says it
        raise batch.BatchError(source, None, "file not found") from None
    except (OSError, pa.ArrowException) as error:
        raise batch.BatchError(source, None, f"is not a Parquet file ({' '.join(str(error).split())[:200]})") from None

    check_cell_types(handle.schema_arrow, source)

    def chunks(header):
        with handle:
            for record_batch in handle.iter_batches(batch_size=CHUNK_ROWS):
                part = pa.Table.from_batches([record_batch])
                yield [c.combine_chunks() for c in part.columns], input_cells(part, header), None

    return list(handle.schema_arrow.names), chunks


def _csv_chunks(path: Path, source: str):
    """``(header cells, chunks)`` of a CSV rows file (csvio's streaming reader, the csv module
    from the first row pyarrow cannot read): ``chunks(header)`` yields ``(echo, cells, problems)``."""
    header_cells = batch.read_header_cells(path, source)

    def chunks(header):
        state = {"rows": 0, "failed": 0, "bytes": 0}
        try:
            for cells in csvio._arrow_chunks(path, header_cells, state):
                state["rows"] += len(cells[0]) if cells else 0
                yield cells, cells, None
        except csvio._Fallback:
            try:
                for cells, problems in csvio._stdlib_chunks(path, len(header_cells), state["rows"], state):
                    yield cells, cells, problems
            except csvio.CsvError as error:
                raise batch.BatchError(source, None, error.message) from None

    return header_cells, chunks


def _parquet_part(header, echo, rows, out) -> pa.Table:
    """A computed chunk as the Parquet sink writes it (:func:`result_table`)."""
    return result_table(echo, header, rows, out)


def _csv_part(header, echo, rows, out) -> list[bytes]:
    """A computed chunk as the CSV sink writes it: the lines of :func:`~granudisp.batch.compose`."""
    cells = [pc.fill_null(c, "") for c in string_cells(pa.table(echo, names=[f"c{i}" for i in range(len(echo))]))]
    return list(batch.compose(cells, header, rows, out))


class _ParquetSink:
    """Result tables appended to one Parquet file (the schema of the first chunk)."""

    part = staticmethod(_parquet_part)

    def __init__(self, handle, header):
        self.handle, self.header, self.writer = handle, header, None

    def write(self, table: pa.Table):
        import pyarrow.parquet as pq

        if self.writer is None:
            # dictionary pages for the text columns of a few distinct words (regime, method,
            # warnings ...); on unique columns (floats, labels) trying one costs 3-4x the writer's time
            text = [field.name for field in table.schema if pa.types.is_string(field.type)
                    and pc.count_distinct(table.column(field.name)).as_py() <= max(table.num_rows // 4, 16)]
            self.writer = pq.ParquetWriter(self.handle, table.schema, use_dictionary=text)
        self.writer.write_table(table)

    def close(self):
        if self.writer is not None:
            self.writer.close()


class _CsvSink:
    """The lines of ``granudisp batch``'s CSV (:func:`~granudisp.batch.compose`)."""

    part = staticmethod(_csv_part)

    def __init__(self, handle, header):
        self.handle, self.header = handle, header
        handle.write(csvio._csv_line(batch.output_header(header)))

    def write(self, lines: list[bytes]):
        for buffer in lines:
            self.handle.write(buffer)

    def close(self):
        pass


def _chunk(scene, header, echo, cells, problems, options, part):
    """One chunk computed and made ready for its sink (``part``: :func:`_parquet_part` or
    :func:`_csv_part`): ``(rows, failed rows, part)``. Runs on a compute thread or a dask
    worker, so the writer only writes."""
    rows, out = compute(scene, header, cells, problems=problems, **options)
    return len(rows.errors), int(np.count_nonzero(rows.errors != "")), part(header, echo, rows, out)


def _in_order(items, submit, limit: int):
    """The results of ``submit(item)`` (a future) for each item, in order: chunks to compute
    threads or dask workers, computed chunks to the writer. At most ``limit`` + 1 items are in
    flight, so memory stays flat; when the caller stops early (an error, Ctrl-C), the items not
    yet started are cancelled. Compute threads give about 1.3x on 2 cores, not 2x: much of a
    chunk's work holds the GIL (text columns, the warnings of each row, fancy indexing)."""
    pending: collections.deque = collections.deque()
    try:
        for item in items:
            pending.append(submit(item))
            while len(pending) > limit:
                yield pending.popleft().result()
        while pending:
            yield pending.popleft().result()
    finally:
        for future in pending:
            future.cancel()


def _chunk_remote(scene, header_cells, echo, cells, problems, options, part):
    """:func:`_chunk` on a dask worker, the header parsed there."""
    return _chunk(scene, batch.parse_header(header_cells, "<rows>"), echo, cells, problems, options, part)


def _client(scheduler: str):
    """A dask.distributed client of ``scheduler`` (an address such as ``tcp://host:8786``), or of
    a LocalCluster started here for ``local`` (one single-threaded worker process per core)."""
    try:
        from dask.distributed import Client, LocalCluster
    except ImportError:
        raise batch.BatchError("--scheduler", None, "needs dask and distributed (expected pip install "
                               "'granudisp[dask]')") from None
    if scheduler == "local":
        cluster = LocalCluster(threads_per_worker=1, processes=True, dashboard_address=None)
        return Client(cluster), cluster
    try:
        return Client(scheduler, timeout=CONNECT_TIMEOUT), None
    except (OSError, TimeoutError, ValueError) as error:
        raise batch.BatchError("--scheduler", None, f"cannot reach {scheduler} ({' '.join(str(error).split())[:200]}; "
                               "expected the address of a running dask scheduler, e.g. tcp://127.0.0.1:8786, "
                               "or local)") from None


def run_batch(base, rows, output, method: str = "auto", taylor_ratio: float = spreading.TAYLOR_RATIO,
              marginal_ratio: float = spreading.MARGINAL_RATIO, progress: bool = False, moments: bool = True,
              distribution: bool = False, scheduler: str | None = None) -> batch.BatchSummary:
    """:func:`granudisp.batch.run_batch`, reading and writing Parquet by extension
    (:data:`PARQUET_SUFFIXES`; CSV otherwise), here or on a dask.distributed cluster.

    A Parquet output has the CSV output's columns, numbers as float64 (exactly the values whose
    repr the CSV holds; null for an empty cell), text as strings; a Parquet input may hold
    numbers (read as their shortest round-trip text, the CSV reader's view) or text cells with
    units. ``scheduler``: the address of a running dask scheduler (``tcp://host:port``) or
    ``"local"`` (a LocalCluster for this run): the rows go to the workers in chunks of
    :data:`CHUNK_ROWS` and come back in order, so the output is the same file, digit for digit,
    as a run here (needs ``granudisp[dask]``; every worker must import the same granudisp).
    """
    if scheduler is None and not is_parquet(rows) and not is_parquet(output):
        extra = {"distribution": True} if distribution else {}
        return batch.run_batch(base, rows, output, method=method, taylor_ratio=taylor_ratio,
                               marginal_ratio=marginal_ratio, progress=progress, moments=moments, **extra)
    scene = base if isinstance(base, Scene) else load_scenario(base)
    source, path = str(rows), Path(rows)
    header_cells, read_chunks = (_parquet_chunks if is_parquet(rows) else _csv_chunks)(path, source)
    header = batch.parse_header(header_cells, source)
    chunks = read_chunks(header)
    options = {"method": method, "taylor_ratio": taylor_ratio, "marginal_ratio": marginal_ratio,
               "moments": moments, "distribution": distribution}
    client = cluster = None
    if scheduler is not None:
        client, cluster = _client(scheduler)
    counts = {"rows": 0, "failed": 0}

    def results(part):
        """Each chunk's ``(rows, failed rows, part)`` (:func:`_chunk`), in order: on the cluster
        (two chunks per worker in flight), on COMPUTE_THREADS threads here, or, for the
        distribution, in this thread one at a time (that step is parallel inside, and Ctrl-C
        must stop a chunk of it at once: one can take hours)."""
        threads = 1 if distribution else COMPUTE_THREADS
        if client is not None:
            remote_scene = client.scatter(scene, broadcast=True)
            workers = max(len(client.scheduler_info().get("workers", {})), 1)
            yield from _in_order(chunks, lambda chunk: client.submit(
                _chunk_remote, remote_scene, header_cells, *chunk, options, part, pure=False), 2 * workers)
        elif threads == 1:
            for echo, cells, problems in chunks:
                yield _chunk(scene, header, echo, cells, problems, options, part)
        else:
            with ThreadPoolExecutor(max_workers=threads) as pool:
                yield from _in_order(chunks, lambda chunk: pool.submit(
                    _chunk, scene, header, *chunk, options, part), threads)

    def counted(sink):
        for rows_done, failed, part in results(sink.part):
            counts["rows"] += rows_done
            counts["failed"] += failed
            yield part

    def write_all(sink):
        # the writer thread writes a chunk while the next ones are computed (pyarrow's Parquet
        # writer releases the GIL); one chunk waits at most
        with ThreadPoolExecutor(max_workers=1) as writer:
            for _ in _in_order(counted(sink), lambda part: writer.submit(sink.write, part), 1):
                pass

    try:
        with open_output(str(output), "wb", inputs=batch.output_inputs(base, rows)) as handle:
            sink = (_ParquetSink if is_parquet(output) else _CsvSink)(handle, header)
            try:
                write_all(sink)
            finally:
                sink.close()
    finally:
        if client is not None:
            client.close()
        if cluster is not None:
            cluster.close()
    return batch.BatchSummary(counts["rows"], counts["failed"])
