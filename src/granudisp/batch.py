"""Batch runs: a base scenario swept over the rows of a CSV file.

    granudisp batch base.toml rows.csv -o results.csv

Each row of ``rows.csv`` is the base scenario with some fields replaced. The header names the
fields by their dotted path in the scenario schema, with the unit in brackets where the field
has one (``flow.h [ft]``, parsed once per column); a cell may carry its own unit (``3 cm``),
which overrides the header; an empty cell keeps the base value. The output is the input
columns as given, then the result columns of ``estimate --format csv``
(:meth:`~granudisp.pipeline.Result.columns`, read from the dataclass, so new result columns
flow through), then ``error``, then ``warnings`` (last; the column of ``estimate --format
csv``, from :func:`granudisp.report.warning_column`).

The rows go through the same engine as a single scenario, chunk by chunk: cells become SI
float columns (:class:`~granudisp.pipeline.SceneColumns`), judged by
:func:`~granudisp.pipeline.row_errors` and computed by :func:`~granudisp.pipeline.run`.

The CSV plumbing (chunked reading, repr-identical numbers, quoting, the atomic file, the
progress bar) is :mod:`granudisp.csvio`; this module is the sweep itself.

Structural problems (unknown column, a unit of the wrong dimension in the header, ...) raise
:class:`BatchError` before any row runs; a bad row gets its reason in ``error`` and empty
results, and the other rows are computed.
"""

from __future__ import annotations

import collections
import math
from concurrent.futures import ThreadPoolExecutor
from dataclasses import dataclass, fields
from pathlib import Path
from typing import BinaryIO

import numpy as np
import pyarrow as pa
import pyarrow.compute as pc

from . import units
from .csvio import (HEADER, CsvError, _arrow_chunks, _csv_line, _Fallback, _filled,  # noqa: F401
                    _Progress, _stdlib_chunks, _string_data, _to_numpy_bool, format_floats, quote_text)
from .csvio import read_header_cells as _read_header_cells
from .physics import spreading
from .physics.diffusivity import MODEL_ONLY_PARAMETERS, MODELS, unused_parameter, users_of
from .physics.profiles import NAMED_SHAPES
from .model import (FIELD_DIMENSIONS, NUMERIC_FIELDS, PROFILE_SHAPES, RELEASES, RELEASES_SAID, ColumnResults, Result,
                    ScenarioError, Scene, SceneColumns, is_one_of)
from .checks import PROBLEM_SEPARATOR
from .pipeline import one_line_errors, row_errors, run
from .report import warning_column
from .safeio import open_output
from .scenario import files_read, load_scenario, release_height

#: Text columns besides the choices: ``scenario`` (or ``name``) labels the rows, ``kind``.
LABEL_COLUMNS = ("scenario", "name", "kind")
CHOICE_COLUMNS = {"flow.profile.shape": PROFILE_SHAPES, "diffusivity.model": tuple(MODELS)}

#: The release across the depth (the scenario's flow.release): a word of
#: :data:`~granudisp.model.RELEASES` or a height above the bed (a length: in the cell, or a bare
#: number in the header's unit), as release_z (the scenario's own reading of the words; nan for
#: uniform).
RELEASE_COLUMN = "flow.release"
RELEASE_WORDS = {word: math.nan if z0 is None else z0 for word in RELEASES for z0 in [release_height(word, None)]}

#: Fields that only the mu(I) rheology reads.
RHEOLOGY_PARAMETERS = ("material.phi", "rheology.I0", "rheology.theta0", "rheology.theta2", "rheology.g")



class BatchError(ScenarioError):
    """A rows file that cannot be run at all (bad header, unreadable file); ``str()`` is one
    line ``FILE: column: what is wrong (expected ...)``."""


@dataclass(frozen=True)
class BatchSummary:
    """What a batch run did: rows written, and rows that failed (their reason is in ``error``)."""

    rows: int
    failed: int


# -------------------------------------------------------------------------------- header
@dataclass(frozen=True)
class Column:
    """One input column: the header cell as given and what it sets."""

    text: str  # the header cell as given
    path: str  # dotted schema path, or scenario / name / kind
    attribute: str | None = None  # Scene attribute of a numeric field
    dimension: units.Dimension | None = None
    unit: str | None = None  # the header's unit text (checked), the unit of a bare number; None: none given

    @property
    def is_number(self) -> bool:
        return self.attribute is not None


def known_columns() -> list[str]:
    """Every column name a rows file may use."""
    return [*LABEL_COLUMNS, *CHOICE_COLUMNS, *NUMERIC_FIELDS.values(), RELEASE_COLUMN]


def parse_header(cells: list[str], source: str) -> list[Column]:
    """Check a header and parse each column's unit, once. Raises :class:`BatchError`."""
    by_path = {path: attribute for attribute, path in NUMERIC_FIELDS.items()}
    columns: list[Column] = []
    for text in cells:
        match = HEADER.match(text)
        name = match["name"] if match else text.strip()
        unit = match["unit"] if match else None
        if not match or not name:
            raise BatchError(source, repr(text), "not a column name (expected a field path with an optional "
                             f"[unit], e.g. flow.h [m]; one of: {', '.join(known_columns())})")
        if name in (c.path for c in columns):
            raise BatchError(source, name, "column appears twice (expected each field once)")
        if name == "flow.profile.file":
            raise BatchError(source, name, "cannot change per row: all rows share the base scenario's profile "
                             "table (expected one base scenario per table)")
        if name in by_path or name == RELEASE_COLUMN:
            # a release column holds words or heights: a unit in its header is that of bare heights
            attribute = by_path.get(name)
            dimension = FIELD_DIMENSIONS[attribute] if attribute is not None else units.LENGTH
            if unit is not None:
                if dimension is None:
                    raise BatchError(source, name, f"has a unit [{unit}] in the header, but the field is a plain "
                                     f"number (expected {name} without a unit)")
                if not unit.strip():
                    raise BatchError(source, name, f"empty unit [] in the header (expected {dimension.name}, "
                                     f"e.g. {name} [{dimension.si_unit}])")
                try:
                    units.si_factor(unit, dimension)
                except units.UnitError as error:
                    raise BatchError(source, name, _header_unit_problem(error, unit, name, dimension)) from None
            columns.append(Column(text, name, attribute, dimension, unit))
        elif name in LABEL_COLUMNS or name in CHOICE_COLUMNS:
            if unit is not None:
                raise BatchError(source, name, f"has a unit [{unit}] in the header, but the field is text "
                                 f"(expected {name} without a unit)")
            columns.append(Column(text, name))
        else:
            raise BatchError(source, name, f"unknown column (expected one of: {', '.join(known_columns())}; "
                             "a unit goes in brackets, e.g. flow.h [m])")
    if {"scenario", "name"} <= {c.path for c in columns}:
        raise BatchError(source, "name", "both scenario and name label the rows (expected one of them)")
    return columns


def _header_unit_problem(error: units.UnitError, unit: str, name: str, dimension: units.Dimension) -> str:
    """A header unit's :class:`~granudisp.units.UnitError` as ``header unit [UNIT] ...``."""
    if error.problem is None:  # too long, or an invisible character: the message quotes it
        return f"header unit {error}"
    what = error.problem if error.kind == "dimension" else f"cannot be read: {error.problem}"
    return f"header unit [{unit}] {what} (expected {dimension.name}, e.g. {name} [{dimension.si_unit}])"


# --------------------------------------------------------------------------- cell values
class NumberColumn:
    """Turns the cells of one numeric column into SI floats with :func:`granudisp.units.to_si_many`
    (the reader of scenario fields, so a cell and a scenario field get the same verdict).

    A bare number takes the header's unit; a cell with its own unit overrides it; an empty
    cell is "not given".
    """

    def __init__(self, column: Column):
        self.column = column

    def _expected(self) -> str:
        column, dim = self.column, self.column.dimension
        if dim is None:
            return "a plain number, e.g. 0.5"
        return (f"{dim.name}: a unit in the header, e.g. {column.path} [{dim.si_unit}], or in the cell, "
                f"e.g. {dim.example}")

    def parse(self, cells: pa.Array) -> tuple[np.ndarray, np.ndarray, dict[int, str]]:
        """Return ``(values, given, errors)``: SI floats (nan where not given or bad), the mask
        of non-empty cells, and ``{row: "field: what is wrong (expected ...)"}``."""
        path = self.column.path
        if pa.types.is_string(cells.type):
            given = ~_to_numpy_bool(pc.fill_null(pc.equal(pc.utf8_trim(cells, " \t"), ""), True))
        else:  # float64 (a Parquet or DataFrame column): null and NaN are empty cells
            given = ~np.isnan(cells.to_numpy(zero_copy_only=False))
        values, unit_errors = units.to_si_many(cells, self.column.dimension, header_unit=self.column.unit)
        errors: dict[int, str] = {}
        for i, error in unit_errors.items():
            if error.kind == "no-unit":  # say where the unit of a bare number can go
                number = error.text.strip(" \t")
                errors[i] = f"{path}: bare number {number!r} has no unit (expected {self._expected()})"
            else:
                errors[i] = f"{path}: {error}"
        return values, given, errors


# ------------------------------------------------------------------------- rows -> columns
@dataclass
class Rows:
    """One chunk of rows as scene columns, with their labels and the errors found so far
    (``""`` for a good row)."""

    columns: SceneColumns
    labels: np.ndarray
    kinds: np.ndarray
    errors: np.ndarray


def build_rows(cells: list[pa.Array], header: list[Column], parsers: dict[str, NumberColumn], base: Scene,
               problems: np.ndarray | None = None) -> Rows:
    """Turn one chunk of cells (one string array per column) into scene columns.

    Each row starts as the base scene; a non-empty cell replaces its field. A field given in
    a row also replaces the base's alternatives to it, as a user sweeping it expects:
    ``flow.incline`` replaces the base's mean speed (so the speed comes from the mu(I)
    rheology) and ``flow.mean_speed`` the base's incline, and each of the two and
    ``flow.mass_flow_rate`` replaces the base's others; ``flow.profile.alpha`` makes the
    profile the power family; a named shape (bagnold, couette, poiseuille) fixes alpha, and
    ``power`` takes alpha from the row (or from a base that is itself ``power``). A field given
    in a row that the row does not use is an error rather than silently ignored, e.g.
    ``diffusivity.value`` in a row whose model is savage-dai, or ``rheology.theta0`` when the
    mean speed is given. The values themselves are judged by
    :func:`~granudisp.pipeline.row_errors`.
    """
    n = len(cells[0]) if cells else 0
    verdict = _RowVerdicts(_filled("", n) if problems is None else problems.copy())
    numeric = {a: np.full(n, np.nan if getattr(base, a) is None else float(getattr(base, a))) for a in NUMERIC_FIELDS}
    labels, kinds = _filled(base.name, n), _filled(base.kind, n)
    profile, model = _filled(base.profile, n), _filled(base.diffusivity, n)
    targets = {"scenario": labels, "name": labels, "kind": kinds, "flow.profile.shape": profile,
               "diffusivity.model": model}
    # the base's release (a row cannot set it): a height, the bed, or the surface (inf: at each
    # row's own depth). It was left out, so every row ran as a uniform release.
    numeric["release_z"] = np.full(n, np.nan if base.release_z is None else float(base.release_z))
    given = _read_cells(cells, header, parsers, numeric, targets, verdict)
    _speed_sources(numeric, given)
    _profile_overrides(numeric["alpha"], profile, base, given, verdict)
    _unused_inputs(numeric, profile, model, base, given, verdict)
    columns = SceneColumns(profile=profile, diffusivity=model, numeric=numeric, table=base.table)
    return Rows(columns, labels, kinds, verdict.errors)


class _Given(dict):
    """Schema path -> mask of the rows whose cell gave it (all False for a path not in the header)."""

    def __init__(self, n: int):
        super().__init__()
        self.none = np.zeros(n, dtype=bool)

    def of(self, path: str) -> np.ndarray:
        return self.get(path, self.none)


class _RowVerdicts:
    """The rows' errors ("" for a good row): the problems of all a row's unreadable cells
    (:meth:`fail_cell`), else the first message that judged it (:meth:`fail`). The value rules
    list a row's several problems likewise (:class:`~granudisp.checks._Rows`)."""

    def __init__(self, errors: np.ndarray):
        self.errors, self.bad = errors, errors != ""
        self.by_cells = np.zeros(self.bad.shape, dtype=bool)

    def fail_cell(self, i: int, message: str) -> None:
        """A cell's problem, listed after those of the row's other cells (one line each, as
        :func:`~granudisp.pipeline.row_errors` lists the values), unless the row failed before its
        cells were read (a ragged row, whose cells may not be where the header says)."""
        if not self.bad[i]:
            self.errors[i], self.bad[i], self.by_cells[i] = message, True, True
        elif self.by_cells[i]:
            self.errors[i] += PROBLEM_SEPARATOR + message

    def fail(self, mask, message) -> None:
        """``message`` (a str, or a callable of the row index) for the rows in ``mask`` not yet bad."""
        new = np.flatnonzero(mask & ~self.bad)
        for i in new:
            self.errors[i] = message(i) if callable(message) else message
        self.bad[new] = True


def _read_cells(cells, header, parsers, numeric, targets, verdict: _RowVerdicts) -> _Given:
    """Non-empty cells into the numeric columns (through their unit parsers) and the text
    columns ``targets``; each unreadable cell's problem is listed in its row's error. Returns
    where each was given."""
    given = _Given(len(cells[0]) if cells else 0)
    for column, array in zip(header, cells):
        if column.is_number:
            values, mask, cell_errors = parsers[column.path].parse(array)
            numeric[column.attribute][mask] = values[mask]
            for i, message in cell_errors.items():
                verdict.fail_cell(i, message)
        elif column.path == RELEASE_COLUMN:
            mask = _read_releases(array, column, numeric["release_z"], verdict)
        else:
            text = pc.utf8_trim_whitespace(array)
            mask = ~_to_numpy_bool(pc.equal(text, ""))
            if mask.any():
                targets[column.path][mask] = text.filter(pa.array(mask)).to_numpy(zero_copy_only=False)
        given[column.path] = mask
    return given


def _read_releases(array, column: Column, release_z: np.ndarray, verdict: _RowVerdicts) -> np.ndarray:
    """A ``flow.release`` column into ``release_z`` (:data:`RELEASE_WORDS`, or heights read as
    the scenario reads flow.release: :func:`~granudisp.units.to_si_many`, a bare number in the
    header's unit). Returns the mask of the cells given; a cell that is neither fails its row."""
    # as the scenario reads flow.release: a word once stripped of white space, else the cell
    # itself as a length (whose reader judges its spaces and invisible characters); empty when
    # only spaces and tabs, as a number column's cell (NumberColumn)
    cells = pc.fill_null(array if array.type == pa.string() else array.cast(pa.string()), "")
    mask = ~_to_numpy_bool(pc.equal(pc.utf8_trim(cells, " \t"), ""))
    stripped = pc.utf8_trim_whitespace(cells)
    words = np.zeros(mask.size, dtype=bool)
    for word, z0 in RELEASE_WORDS.items():
        rows = _to_numpy_bool(pc.equal(stripped, word))
        release_z[rows], words = z0, words | rows
    heights = pc.if_else(pa.array(words | ~mask), "", cells)  # the words read, the rest as lengths
    values, errors = units.to_si_many(heights, units.LENGTH, header_unit=column.unit)
    taken = mask & ~words & np.isfinite(values)
    release_z[taken] = values[taken]
    for i, error in errors.items():
        if error.kind == "no-unit":
            verdict.fail_cell(i, f"{RELEASE_COLUMN}: bare number {error.text.strip()!r} has no unit (expected a "
                                f'height with its unit, e.g. "0.3 m", a unit in the header, {RELEASE_COLUMN} [m], '
                                f"or one of {RELEASES_SAID})")
        else:  # as the scenario file's flow.release says it
            verdict.fail_cell(i, f"{RELEASE_COLUMN}: {error}; or one of {RELEASES_SAID}")
    return mask


def _speed_sources(numeric, given: _Given) -> None:
    """A row's source of the speed (mean speed, incline or throughput) replaces the base's others."""
    sources = {name: given.of(NUMERIC_FIELDS[name]) for name in ("mean_speed", "incline", "mass_flow_rate")}
    for name, here in sources.items():
        elsewhere = np.logical_or.reduce([g for other, g in sources.items() if other != name])
        numeric[name][elsewhere & ~here] = np.nan


def _profile_overrides(alpha, profile, base: Scene, given: _Given, verdict: _RowVerdicts) -> None:
    """A named shape fixes alpha; ``power`` takes alpha from the row or a power base; alpha
    alone makes the profile the power family (not over a table base)."""
    alpha_given, shape_given = given.of("flow.profile.alpha"), given.of("flow.profile.shape")
    fail = verdict.fail
    if shape_given.any():
        for shape, value in NAMED_SHAPES.items():
            rows = shape_given & (profile == shape)
            fail(rows & alpha_given, f"flow.profile.alpha: given with shape = '{shape}', which fixes alpha = "
                 f"{value:g} (expected shape = 'power' to set alpha, or no alpha)")
            alpha[rows] = value
        base_power_alpha = base.alpha if base.profile == "power" and base.alpha is not None else np.nan
        alpha[shape_given & (profile == "power") & ~alpha_given] = base_power_alpha
        table_rows = shape_given & (profile == "table")
        fail(table_rows & alpha_given, "flow.profile.alpha: not used with shape = 'table' (expected no alpha)")
        alpha[table_rows] = np.nan
    if alpha_given.any():
        switch = alpha_given & ~shape_given
        if base.profile == "table":
            fail(switch, "flow.profile.alpha: given, but the base scenario's profile is a table (expected a "
                 "flow.profile.shape column set to power)")
        else:
            profile[switch] = "power"


def _unused_inputs(numeric, profile, model, base: Scene, given: _Given, verdict: _RowVerdicts) -> None:
    """Given, but not read by this row's diffusivity model or speed: an error, not silently ignored."""
    varies = given.of("diffusivity.model").any()
    for path in sorted(set(MODEL_ONLY_PARAMETERS) & given.keys()):
        if not given[path].any():
            continue
        users = users_of(path)
        if varies:
            known = is_one_of(model, MODELS)
            unused = given[path] & known & ~is_one_of(model, users)
        elif base.diffusivity in users:
            continue
        else:
            unused = given[path]
        verdict.fail(unused, lambda i, path=path: unused_parameter(path, model[i])
                     + ", in this row or in the base scenario)")
    rheology_given = [path for path in RHEOLOGY_PARAMETERS if path in given and given[path].any()]
    if rheology_given:
        no_rheology = ~np.isnan(numeric["mean_speed"]) | (profile == "table") | np.isnan(numeric["incline"])
        # the solids fraction is read by the throughput too
        throughput = ~np.isnan(numeric["mass_flow_rate"]) & (profile != "table")
        for path in rheology_given:
            verdict.fail(given[path] & no_rheology & ~(throughput if path == "material.phi" else False),
                         f"{path}: given, but the mean speed does not come from the mu(I) rheology in this row "
                         "(expected flow.incline, in this row or in the base scenario, and no flow.mean_speed)")


# ------------------------------------------------------------------------------ output
def output_header(header: list[Column]) -> list[str]:
    """The output header: the input columns as given (less ``scenario`` and ``kind``, which
    fill the result columns of the same name), the result columns, ``error``, ``warnings``
    (last, as in ``estimate --format csv``)."""
    result = Result.columns()
    return [c.text for c in header if c.path not in result] + result + ["error", "warnings"]


def compose(cells: list[pa.Array], header: list[Column], rows: Rows, out: ColumnResults,
            executor: ThreadPoolExecutor | None = None) -> list[pa.Buffer | bytes]:
    """CSV text of one chunk (as buffers to write in order): the echoed input cells, the
    result columns (from ``out`` by field name, or from the scene columns), the error."""
    result_names = set(Result.columns())
    good = rows.errors == ""
    all_good = bool(good.all())
    echoed = [array for column, array in zip(header, cells) if column.path not in result_names]
    text_sources = {"scenario": rows.labels, "kind": rows.kinds, "profile": rows.columns.profile,
                    "diffusivity": rows.columns.diffusivity}
    plan = []  # per result column: ("text", values) or ("number", float array)
    for f in fields(Result):
        if not f.metadata.get("column"):
            continue
        if f.metadata["unit"] is None:  # a text field
            values = text_sources[f.name] if f.name in text_sources else _from_run(out, rows, f.name)
            values = np.asarray(values, dtype=object)
            if f.name not in ("scenario", "kind") and not all_good:
                values = np.where(good, values, "")
            plan.append(("text", values))
        else:
            values = np.asarray(_from_run(out, rows, f.name), dtype=float)
            plan.append(("number", values if all_good else np.where(good, values, np.nan)))
    numbers = [values for kind, values in plan if kind == "number"]
    mapper = executor.map if executor is not None else map
    formatted = iter(list(mapper(format_floats, numbers)))
    parts = [quote_text(array) for array in echoed]
    parts += [next(formatted) if kind == "number" else quote_text(values) for kind, values in plan]
    parts.append(quote_text(one_line_errors(rows.errors)))
    values = {name: getattr(out, name) for name in _WARNING_INPUTS}
    values["d"] = rows.columns.numeric["d"]
    values["notes"] = out.notes
    warnings = quote_text(warning_column(values, good))
    parts.append(pc.binary_join_element_wise(pc.fill_null(warnings, ""), "\n", ""))  # the line ends here
    line = pc.binary_join_element_wise(*parts, ",", null_handling="replace", null_replacement="")
    return [_string_data(line)]


#: The :class:`~granudisp.model.ColumnResults` arrays the warnings column reads.
_WARNING_INPUTS = ("h", "length", "alpha", "inertial_number", "v_mean", "D0", "D_mean", "Pe", "enhancement", "D_eff",
                   "t_diffusion", "t_advection", "time_ratio", "sigma_runout", "t_mix", "moment_error",
                   "skewness_error")


def _from_run(out: ColumnResults, rows: Rows, name: str):
    """A result column's values: every :class:`~granudisp.model.Result` column that is not a
    label is a :class:`~granudisp.model.ColumnResults` field of the same name."""
    return getattr(out, name)


# ------------------------------------------------------------------------------ reading
def output_inputs(base, rows) -> list:
    """The paths an output of a run over ``rows`` on ``base`` must not replace: the rows file, the
    base scenario (where it is a path) and the files it reads (its profile table)."""
    paths = [p for p in (base, rows) if isinstance(p, (str, Path))]
    return paths + (files_read(base) if isinstance(base, (str, Path)) else [])


def read_header_cells(path: Path, source: str) -> list[str]:
    """The header record of the rows file. Raises :class:`BatchError`."""
    try:
        return _read_header_cells(path)
    except CsvError as error:
        raise BatchError(source, None, error.message) from None


# ---------------------------------------------------------------------------------- run
def run_batch(base: str | Path | Scene, rows: str | Path, output: str | Path | BinaryIO, method: str = "auto",
              taylor_ratio: float = spreading.TAYLOR_RATIO, marginal_ratio: float = spreading.MARGINAL_RATIO,
              progress: bool = False, moments: bool = True, distribution: bool = False) -> BatchSummary:
    """Run every row of ``rows`` (CSV) as the ``base`` scenario with the row's fields replaced.

    ``output`` is a path or ``"-"`` (standard output), written through
    :func:`granudisp.safeio.open_output` (a regular file is replaced atomically at the end, so
    an interrupted run leaves any previous file intact; a device or FIFO is written through),
    or a binary file object. Before any row runs, raises :class:`BatchError` for an unusable
    rows file or header, and :class:`~granudisp.scenario.ScenarioError` for the base file; an
    output that cannot be written raises :class:`~granudisp.safeio.OutputError`.
    ``progress`` shows a progress bar on stderr once the run is projected to be long.
    ``sigma_moments`` and ``skewness`` (Aris's moments at the runout) are filled on every row
    (a uniform release on the power family: a table look-up, tens of thousands of rows/s with
    alpha varying; otherwise milliseconds per unique shape and release); ``moments=False``
    leaves them empty (a parameter kept for old callers). ``distribution`` adds the distribution
    at t_adv and the residence-time curve (``x_*``, ``rtd_*``), ~0.1-1 s per row.

    >>> import tempfile, pathlib
    >>> folder = pathlib.Path(tempfile.mkdtemp())
    >>> _ = (folder / "rows.csv").write_text("scenario,flow.h [m]\\ndeep,2\\nbad,-1\\n")
    >>> run_batch("scenarios/landslide.toml", folder / "rows.csv", folder / "out.csv")
    BatchSummary(rows=2, failed=1)
    """
    scene = base if isinstance(base, Scene) else load_scenario(base)
    rows_path = Path(rows)
    source = str(rows)
    header_cells = read_header_cells(rows_path, source)
    header = parse_header(header_cells, source)
    if not isinstance(output, (str, Path)):
        return _run(scene, rows_path, source, header_cells, header, output, method, taylor_ratio, marginal_ratio,
                    progress, moments, distribution)
    try:
        with open_output(str(output), "wb", inputs=output_inputs(base, rows)) as handle:
            return _run(scene, rows_path, source, header_cells, header, handle, method, taylor_ratio,
                        marginal_ratio, progress, moments, distribution)
    except OSError as error:  # reading the rows file failed mid-way (writes fail as OutputError)
        raise BatchError(source, None, f"cannot be read ({error.strerror or error})") from None


def _run(scene, rows_path, source, header_cells, header, handle, method, taylor_ratio, marginal_ratio,
         progress, moments=True, distribution=False) -> BatchSummary:
    """Read, compute and write chunk by chunk. The physics of one chunk runs while a writer
    thread formats and writes the one before (pyarrow releases the GIL); at most
    ``_IN_FLIGHT`` chunks wait, so memory stays flat."""
    parsers = {c.path: NumberColumn(c) for c in header if c.is_number}
    handle.write(_csv_line(output_header(header)))
    state = {"rows": 0, "failed": 0, "bytes": 0}
    bar = _Progress(rows_path, progress)
    waiting: collections.deque = collections.deque()

    with ThreadPoolExecutor(max_workers=2) as formatters, ThreadPoolExecutor(max_workers=1) as writer:
        def write(cells, rows, out):
            for buffer in compose(cells, header, rows, out, formatters):
                handle.write(buffer)

        shown = {"bytes": 0}  # bytes the progress bar has reached

        def emit(cells, problems=None):
            n = len(cells[0])
            # The distribution costs ~0.1-1 s a row: compute a chunk in pieces, so the progress
            # bar moves within it (the moments of a uniform release are a table look-up: whole chunks).
            step = _DISTRIBUTION_PIECE_ROWS if distribution else max(n, 1)
            before, after = shown["bytes"], state["bytes"]
            for start in range(0, n, step):
                piece = [array.slice(start, step) for array in cells]
                rows = build_rows(piece, header, parsers, scene,
                                  None if problems is None else problems[start:start + step])
                errors = row_errors(rows.columns, method)
                fill = (rows.errors == "") & (errors != "")
                rows.errors[fill] = errors[fill]
                out = run(rows.columns, method, taylor_ratio, marginal_ratio, rows.errors, moments=moments,
                          distribution=distribution)
                waiting.append(writer.submit(write, piece, rows, out))
                while len(waiting) > _IN_FLIGHT:
                    waiting.popleft().result()
                state["rows"] += len(rows.errors)
                state["failed"] += int(np.count_nonzero(rows.errors != ""))
                shown["bytes"] = before + (after - before) * min(start + step, n) // n
                bar.update(shown["bytes"], state["rows"])

        try:
            try:
                for cells in _arrow_chunks(rows_path, header_cells, state):
                    emit(cells)
            except _Fallback:
                try:
                    for cells, problems in _stdlib_chunks(rows_path, len(header), state["rows"], state):
                        emit(cells, problems)
                except CsvError as error:
                    raise BatchError(source, None, error.message) from None
            while waiting:
                waiting.popleft().result()
        finally:
            for future in waiting:
                future.cancel()
            bar.close()
    return BatchSummary(state["rows"], state["failed"])


#: Chunks computed but not yet written, at most (memory stays at a few chunks).
_IN_FLIGHT = 1

#: Rows computed at a time with --distribution (about 0.1-1 s a row), so progress shows within a
#: chunk of thousands of rows; the per-shape work is cached across pieces.
_DISTRIBUTION_PIECE_ROWS = 16
