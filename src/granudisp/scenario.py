"""Scenario files (TOML) -> validated :class:`~granudisp.model.Scene` in SI floats.

The schema is the contract of README.md ("Scenario reference"). pydantic checks structure,
types and units (unknown keys are errors, so typos never pass silently); the values
themselves (positive depth, incline inside the steady range, ...) are judged by
:func:`granudisp.pipeline.row_errors`, the same checks that judge batch rows.

Every problem becomes a :class:`ScenarioError` whose text is one line:
``FILE: field: what is wrong (expected ...)``; the problems pydantic finds together (and those
of the ranges) are raised together as :class:`ScenarioProblems`, one line each, so a file
with five mistakes needs one run, not five.

What is read: a regular file (a folder, a FIFO, a device is refused before any byte is read,
so nothing blocks), or ``-`` for standard input; at most :data:`MAX_FILE_BYTES`; arrays and
tables nested at most :data:`MAX_NESTING` deep; integers that fit a float.
"""

from __future__ import annotations

import copy
import csv
import dataclasses
import io
import json
import math
import os
import re
import stat
import sys
import tomllib
import typing
from pathlib import Path
from typing import Annotated, Any, Literal

from pydantic import BaseModel, BeforeValidator, ConfigDict, Field, TypeAdapter, ValidationError

from . import units
from .checks import problems_of, row_errors
from .display import HEADER
from .model import NUMERIC_FIELDS, RELEASES, RELEASES_SAID, Scene, SceneColumns, ScenarioError
from .physics.diffusivity import MODEL_ONLY_PARAMETERS, MODELS, unused_parameter
from .physics.profiles import NAMED_SHAPES, SHAPES, TableProfile
from .ranges import Distribution, RangeError, UncertainScene, parse_range


def _quantity(dimension: units.Dimension):
    def convert(value):
        try:
            return units.to_si(value, dimension)
        except units.UnitError as error:
            raise ValueError(str(error)) from None

    # The dimension rides along as metadata (pydantic ignores it) so ranges can find it.
    return Annotated[float, BeforeValidator(convert), dimension]


def _plain(value):
    """A plain-number field: a TOML number, or a string holding one (``chi = "0.04"``, read as
    the batch cell ``0.04`` is, so both get the same verdict)."""
    try:
        if isinstance(value, str):
            return units.parse_quantity(value, None)
        return units.plain_number(value)
    except units.UnitError as error:
        raise ValueError(str(error)) from None


Number = Annotated[float, BeforeValidator(_plain)]
Length = _quantity(units.LENGTH)
Speed = _quantity(units.SPEED)
Diffusivity = _quantity(units.DIFFUSIVITY)
Time = _quantity(units.TIME)
Acceleration = _quantity(units.ACCELERATION)
Angle = _quantity(units.ANGLE)
MassFlow = _quantity(units.MASS_FLOW)
Density = _quantity(units.DENSITY)


class _Strict(BaseModel):
    model_config = ConfigDict(extra="forbid", frozen=True)


class MaterialSection(_Strict):
    d: Length | None = Field(None, description='grain diameter, e.g. "10 cm"')
    chi: Number | None = Field(None, description="Savage–Dai coefficient χ, e.g. 0.04")
    phi: Number | None = Field(None, description="solids fraction, e.g. 0.55")
    density: Density | None = Field(None, description='grain (solid) density, e.g. "2500 kg/m^3"')


#: The schema's choices, from the registries (physics.profiles.SHAPES, physics.diffusivity.MODELS).
ShapeName = Literal[tuple(SHAPES)]
ModelName = Literal[tuple(MODELS)]


class ProfileSection(_Strict):
    shape: ShapeName = Field(description=" | ".join(SHAPES))
    alpha: Number | None = Field(None, description="profile exponent, e.g. 1.5")
    file: str | None = Field(None, description='profile table, e.g. "profile.csv"')




def _release(value):
    if isinstance(value, str) and value.strip() in RELEASES:
        return value.strip()
    if isinstance(value, str):
        try:
            return units.to_si(value, units.LENGTH)
        except units.UnitError as error:
            raise ValueError(f"{error}; or one of {RELEASES_SAID}") from None
    raise ValueError(f"{value!r} is not a release (expected {RELEASES_SAID} or a height above "
                     "the bed with its unit, e.g. \"0.3 m\")")


Release = Annotated[str | float, BeforeValidator(_release)]


class FlowSection(_Strict):
    h: Length | None = Field(None, description='depth of the flowing layer, e.g. "1 m"')
    mean_speed: Speed | None = Field(None, description='mean speed, e.g. "10 m/s"')
    incline: Angle | None = Field(None, description='incline angle, e.g. "28 deg"')
    mass_flow_rate: MassFlow | None = Field(None, description='throughput (with width and material.density), '
                                                              'e.g. "2 kg/s"')
    width: Length | None = Field(None, description='width of the flow (for mass_flow_rate), e.g. "0.5 m"')
    length: Length | None = Field(None, description='runout length, e.g. "10 km"')
    profile: ProfileSection = Field(description='a [flow.profile] table with shape = "bagnold" (or another)')
    release: Release = Field("uniform", description='"uniform", "surface", "bed" or a height z0 above the bed, '
                                                    'e.g. "0.3 m"')


class DiffusivitySection(_Strict):
    model: ModelName = Field(description=" | ".join(MODELS))
    value: Diffusivity | None = Field(None, description='constant diffusivity, e.g. "1e-6 m^2/s"')
    base: Diffusivity | None = Field(None, description='base diffusivity D_b, e.g. "1e-6 m^2/s"')
    K: Time | None = Field(None, description='shear coefficient K, e.g. "0.01 s"')
    floor: Diffusivity | None = Field(None, description='savage-dai floor, D = max(chi d^2 |dv/dz|, floor), '
                                                        'e.g. "1e-7 m^2/s"')


class RheologySection(_Strict):
    I0: Number = Field(description="I0 of the μ(I) law, e.g. 0.279")
    theta0: Angle = Field(description='marginal angle θ0, e.g. "20.9 deg"')
    theta2: Angle = Field(description='maximum steady angle θ2, e.g. "32.76 deg"')
    g: Acceleration = Field(9.80665, description='gravity, e.g. "9.81 m/s^2"')


class ScenarioFile(_Strict):
    name: str | None = Field(None, description="a name for the scenario")
    kind: str = Field("", description="a free label")
    material: MaterialSection = Field(MaterialSection(), description="a [material] table")
    flow: FlowSection = Field(description="a [flow] table")
    diffusivity: DiffusivitySection = Field(description='a [diffusivity] table with model = "savage-dai" (or another)')
    rheology: RheologySection | None = Field(None, description="a [rheology] table")


# ---------------------------------------------------------------------- error wording
_BARE_KEY = re.compile(r"[A-Za-z0-9_-]+")


def _key(key: str) -> str:
    """A TOML key as written in a message: bare when it can be, else quoted with escapes (so a
    key holding a line break or a control character cannot break the one-line message)."""
    return key if _BARE_KEY.fullmatch(key) else json.dumps(key)


def _model_at(loc: tuple) -> type[BaseModel] | None:
    """The pydantic model class that holds the field at ``loc`` (None if not a model)."""
    model: Any = ScenarioFile
    for part in loc[:-1]:
        info = model.model_fields.get(part) if isinstance(part, str) else None
        if info is None:
            return None
        annotation = info.annotation
        candidates = [a for a in getattr(annotation, "__args__", (annotation,)) if isinstance(a, type)]
        model = next((a for a in candidates if issubclass(a, BaseModel)), None)
        if model is None:
            return None
    return model


def _describe(error: dict) -> tuple[str, str]:
    loc = tuple(p for p in error["loc"] if not (isinstance(p, str) and p in ("function-before",)))
    field = ".".join(_key(p) if isinstance(p, str) else str(p) for p in loc) or "(top level)"
    kind, given = error["type"], error.get("input")
    owner = _model_at(loc)
    info = owner.model_fields.get(loc[-1]) if owner is not None and loc else None
    expected = info.description if info is not None else None
    if kind == "extra_forbidden":
        allowed = ", ".join(owner.model_fields) if owner is not None else "no other keys"
        return field, f"unknown key (expected one of: {allowed})"
    if kind == "missing":
        return field, f"missing (expected {expected})" if expected else "missing"
    if kind == "literal_error":
        return field, f"{given!r} is not allowed (expected {expected})"
    if kind == "value_error":
        return field, str(error["ctx"]["error"])
    if kind in ("model_type", "model_attributes_type", "dict_type"):
        return field, f"{given!r} should be a table (expected {expected})" if expected else f"{given!r} should be a table"
    if kind in ("string_type",):
        return field, f"{given!r} should be a string (expected {expected})"
    return field, f"{error['msg']} (got {given!r})"


# ----------------------------------------------------------------------------- reading
#: The largest scenario or profile table read. A real scenario is well under a kilobyte and a
#: profile table of thousands of rows a few hundred kilobytes; this bounds the memory and time
#: spent on a wrong file (a log, a device that never ends).
MAX_FILE_BYTES = 8 << 20

#: How deeply arrays and tables may nest. A scenario needs 3 (``flow.profile``, a range
#: table); the bound keeps a pathological file from exhausting the parser's stack.
MAX_NESTING = 16

#: At most this many problems of one file are listed (then how many more).
MAX_PROBLEMS = 20

#: The name that reads a scenario from standard input.
STDIN = "-"

_KINDS = ((stat.S_ISDIR, "a folder"), (stat.S_ISFIFO, "a FIFO (named pipe)"), (stat.S_ISCHR, "a character device"),
          (stat.S_ISBLK, "a block device"), (stat.S_ISSOCK, "a socket"))


class ScenarioProblems(ScenarioError):
    """Several problems of one file: ``problems`` (each a :class:`ScenarioError`); ``str()`` is
    one line per problem. ``source``, ``field`` and ``message`` are the first problem's."""

    def __init__(self, problems: list[ScenarioError]):
        self.problems = list(problems)
        first = self.problems[0]
        super().__init__(first.source, first.field, first.message)

    def __str__(self) -> str:
        return "\n".join(ScenarioError.__str__(p) for p in self.problems)


def _raise_all(problems: list[ScenarioError]) -> None:
    if len(problems) > MAX_PROBLEMS:
        more = len(problems) - MAX_PROBLEMS
        problems = problems[:MAX_PROBLEMS] + [ScenarioError(problems[0].source, None, f"{more} more problems "
                                                            "not listed (expected fewer mistakes per file)")]
    if len(problems) == 1:
        raise problems[0]
    if problems:
        raise ScenarioProblems(problems)


#: Standard input as read, with the stream it came from: read once per stream, so that
#: :func:`files_read` can find the profile table of a scenario given as ``-`` before the load
#: reads the same bytes.
_STDIN_READ: dict = {}


def read_limited(path: str | Path) -> bytes:
    """The bytes of a regular file (or of standard input for ``-``), at most :data:`MAX_FILE_BYTES`.

    Raises ValueError with a one-line reason (no file name): not found, a folder, a FIFO or a
    device (refused from ``fstat`` after a non-blocking open, so a FIFO with no writer or an
    endless device never blocks or fills memory), too large, unreadable.
    """
    if str(path) == STDIN:
        stream = sys.stdin.buffer if sys.stdin is not None and hasattr(sys.stdin, "buffer") else None
        if stream is None:
            raise ValueError("standard input is closed (expected a scenario on standard input for -)")
        if _STDIN_READ.get("stream") is not stream:  # read once: files_read and the load both want it
            _STDIN_READ.update(stream=stream, data=stream.read(MAX_FILE_BYTES + 1))
        data = _STDIN_READ["data"]
    else:
        try:
            fd = os.open(path, os.O_RDONLY | os.O_NONBLOCK | getattr(os, "O_CLOEXEC", 0))
        except FileNotFoundError:
            raise ValueError("file not found") from None
        except IsADirectoryError:
            raise ValueError("is a folder, not a scenario file") from None
        except OSError as error:
            raise ValueError(f"cannot be read ({error.strerror or error})") from None
        try:
            mode = os.fstat(fd).st_mode
            if not stat.S_ISREG(mode):
                what = next((words for test, words in _KINDS if test(mode)), "not a regular file")
                raise ValueError(f"is {what}, not a regular file (expected a file; {STDIN} reads standard input)")
            os.set_blocking(fd, True)
            with io.FileIO(fd, "rb", closefd=False) as handle:
                data = handle.read(MAX_FILE_BYTES + 1)
        except OSError as error:
            raise ValueError(f"cannot be read ({error.strerror or error})") from None
        finally:
            os.close(fd)
    if len(data) > MAX_FILE_BYTES:
        size = next(f"{MAX_FILE_BYTES / 2 ** p:g} {unit}" for p, unit in ((20, "MiB"), (10, "KiB"), (0, "bytes"))
                    if MAX_FILE_BYTES >= 2 ** p)
        raise ValueError(f"is larger than {size} (expected a scenario file or profile table; is this the right "
                         "file?)")
    return data


def _decode(data: bytes) -> str:
    """UTF-8 text; a leading byte-order mark (an editor's UTF-8 "with BOM") is dropped."""
    bom = 3 if data.startswith(b"\xef\xbb\xbf") else 0  # byte numbers below stay the file's
    try:
        return data[bom:].decode("utf-8")
    except UnicodeDecodeError as error:
        start = bom + error.start
        raise ValueError(f"is not UTF-8 text (byte {start}: {data[start:start + 1]!r}; "
                         "expected a text file)") from None


def _structure_problems(data, source: str) -> list[ScenarioError]:
    """Nesting deeper than :data:`MAX_NESTING` and integers too large for a float, anywhere in
    the parsed TOML (walked without recursion)."""
    problems: list[ScenarioError] = []
    stack = [(data, "", 0)]
    while stack:
        node, where, depth = stack.pop()
        if isinstance(node, (dict, list)):
            if depth >= MAX_NESTING:
                problems.append(ScenarioError(source, where or None, f"arrays or tables nested more than "
                                              f"{MAX_NESTING} deep (expected a value, e.g. h = \"1 m\")"))
                continue
            if isinstance(node, dict):
                children = [(v, f"{where}.{_key(k)}" if where else _key(k), depth + 1) for k, v in node.items()]
            else:
                children = [(v, f"{where}[{i}]", depth + 1) for i, v in enumerate(node)]
            stack.extend(reversed(children))
        elif isinstance(node, int) and not isinstance(node, bool):
            try:
                units.plain_number(node)
            except units.UnitError as error:
                if error.kind == "too-large":
                    problems.append(ScenarioError(source, where or None, str(error)))
    return problems


def files_read(path: str | Path) -> list[Path]:
    """The files a scenario file reads besides itself (its profile table, ``flow.profile.file``,
    resolved against the scenario's folder as :func:`load_uncertain_scenario` resolves it): what a
    command's output must not replace (``-o`` onto the table had overwritten it, and the
    scenario was then unreadable); for standard input (``-``, read once for both) relative to the
    current folder, as the load takes it. [] for a file that cannot be read or parsed (its load
    says why)."""
    stdin = str(path) == STDIN
    try:
        data = tomllib.loads(_decode(read_limited(STDIN if stdin else Path(path))))
    except (ValueError, RecursionError):  # TOMLDecodeError is a ValueError
        return []
    flow = data.get("flow")
    profile = flow.get("profile") if isinstance(flow, dict) else None
    table = profile.get("file") if isinstance(profile, dict) else None
    return [(Path(".") if stdin else Path(path).parent) / table] if isinstance(table, str) and table else []


# ----------------------------------------------------------------------------- loading
def load_scenario(path: str | Path) -> Scene:
    """Read, check and convert a scenario file. Raises :class:`ScenarioError`.

    A field given as a range is set to the median of its range (with a note saying so); use
    :func:`load_uncertain_scenario` for the ranges themselves.
    """
    return load_uncertain_scenario(path).at_median()


def load_uncertain_scenario(path: str | Path) -> UncertainScene:
    """Like :func:`load_scenario`, keeping the ranges: the central scene (every range at its
    median) and the distributions. Raises :class:`ScenarioError`."""
    stdin = str(path) == STDIN
    source = "<stdin>" if stdin else str(path)
    path = Path(path)
    try:
        text = _decode(read_limited(STDIN if stdin else path))
    except ValueError as error:
        raise ScenarioError(source, None, str(error)) from None
    try:
        data = tomllib.loads(text)
    except tomllib.TOMLDecodeError as error:
        raise ScenarioError(source, "TOML syntax", str(error)) from None
    except RecursionError:
        raise ScenarioError(source, "TOML syntax", f"arrays or tables nested too deeply (expected at most "
                            f"{MAX_NESTING} levels)") from None
    base_dir, name = (Path("."), "stdin") if stdin else (path.parent, path.stem)
    return uncertain_scenario_from_dict(data, source=source, base_dir=base_dir, default_name=name)


def scenario_from_dict(data: dict, source: str = "<dict>", base_dir: str | Path = ".",
                       default_name: str = "scenario") -> Scene:
    """Check and convert a scenario given as a dict (the parsed TOML). Raises :class:`ScenarioError`."""
    return uncertain_scenario_from_dict(data, source, base_dir, default_name).at_median()


def uncertain_scenario_from_dict(data: dict, source: str = "<dict>", base_dir: str | Path = ".",
                                 default_name: str = "scenario") -> UncertainScene:
    """Like :func:`scenario_from_dict`, keeping the ranges (see :func:`load_uncertain_scenario`)."""
    _raise_all(_structure_problems(data, source))
    data, ranges, problems = _split_ranges(data, source)
    try:
        parsed = ScenarioFile.model_validate(data)
    except ValidationError as error:
        flow = data.get("flow") if isinstance(data.get("flow"), dict) else {}
        unused_rheology = "mean_speed" in flow and "incline" not in flow
        for detail in error.errors(include_url=False):
            field, message = _describe(detail)
            if unused_rheology and detail["type"] == "missing" and field.startswith("rheology."):
                message += ", or leave out the [rheology] table: the mean speed is given, so it is not used"
            problems.append(ScenarioError(source, field, message))
    _raise_all(problems)
    scene = _to_scene(parsed, source, Path(base_dir), default_name)
    if ranges:
        if scene.table is not None:
            for attribute in ("h", "mean_speed"):
                if attribute in ranges:
                    raise ScenarioError(source, NUMERIC_FIELDS[attribute], "a range is not allowed with a profile "
                                        "table, which fixes it (expected a single value, or leave it out)")
        scene = dataclasses.replace(scene, **{attribute: dist.median for attribute, dist in ranges.items()})
    found = []
    for problem in problems_of(row_errors(SceneColumns.from_scenes([scene]))[0]):
        field, _, message = problem.partition(": ")
        if any(dist.field == field for dist in ranges.values()):
            message += " (at the median of its range; expected a range centred on a valid value)"
        found.append(ScenarioError(source, field, message))
    _raise_all(found)
    if scene.table is not None:
        scene = dataclasses.replace(scene, h=scene.table.h, mean_speed=scene.table.v_mean)
    return UncertainScene(scene, ranges)


# ------------------------------------------------------------------------------ ranges
def _field_type(path: str):
    """The pydantic type of the numeric field at ``path`` and its dimension (None if dimensionless)."""
    loc = tuple(path.split("."))
    info = _model_at(loc).model_fields[loc[-1]]
    metadata = list(info.metadata)
    if not metadata:  # `X | None`: the metadata sits on the Annotated member of the union
        member = next(a for a in typing.get_args(info.annotation) if a is not type(None))
        metadata = list(getattr(member, "__metadata__", ()))
    dimension = next((m for m in metadata if isinstance(m, units.Dimension)), None)
    return Annotated[float, *metadata], dimension


def _split_ranges(data, source: str):
    """Take the ranges (tables such as ``{ dist = "loguniform", low = "1 cm", high = "10 cm" }``)
    out of the numeric fields of ``data``: returns a copy of ``data`` with each range replaced
    by its median, the distributions by Scene attribute, and the problems of the ranges (a
    wrong range is replaced by a placeholder of the right type, so the schema does not report
    it a second time)."""
    if not isinstance(data, dict):
        return data, {}, []
    data = copy.deepcopy(data)
    ranges: dict[str, Distribution] = {}
    problems: list[ScenarioError] = []
    for attribute, path in NUMERIC_FIELDS.items():
        *parents, key = path.split(".")
        node = data
        for part in parents:
            node = node.get(part) if isinstance(node, dict) else None
        if not isinstance(node, dict) or not isinstance(node.get(key), dict):
            continue
        annotated, dimension = _field_type(path)
        adapter = TypeAdapter(annotated)

        def convert(value, adapter=adapter):
            try:
                return adapter.validate_python(value)
            except ValidationError as error:
                detail = error.errors(include_url=False)[0]
                raise ValueError(str(detail["ctx"]["error"]) if detail["type"] == "value_error"
                                 else detail["msg"]) from None

        placeholder = f"1 {dimension.si_unit}" if dimension is not None else 1.0
        dist_name = node[key].get("dist")
        if "dist" in node[key] and not isinstance(dist_name, str):
            shown = {"list": "an array", "dict": "a table"}.get(type(dist_name).__name__, repr(dist_name))
            problems.append(ScenarioError(source, f"{path}.dist", f"{shown} is not a distribution name (expected "
                                          'a string, e.g. dist = "loguniform")'))
            node[key] = placeholder
            continue
        try:
            dist = parse_range(path, node[key], convert)
        except RangeError as error:
            problems.append(ScenarioError(source, error.field, error.message))
            node[key] = placeholder
            continue
        # A placeholder of the right type for the schema; the exact median replaces it later.
        if dimension is not None:
            dist = dataclasses.replace(dist, unit=dimension.si_unit)
        node[key] = f"{dist.median!r} {dist.unit}" if dimension is not None else dist.median
        ranges[attribute] = dist
    return data, ranges, problems


def _to_scene(parsed: ScenarioFile, source: str, base_dir: Path, default_name: str) -> Scene:
    flow, profile, model = parsed.flow, parsed.flow.profile, parsed.diffusivity
    notes: list[str] = []

    def error(field, message):
        return ScenarioError(source, field, message)

    alpha = profile.alpha
    if profile.shape in NAMED_SHAPES:
        if alpha is not None:
            raise error("flow.profile.alpha", f"given with shape = '{profile.shape}', which fixes alpha = "
                        f"{NAMED_SHAPES[profile.shape]:g} (expected shape = 'power' to set alpha)")
        alpha = NAMED_SHAPES[profile.shape]
    elif profile.shape == "table" and alpha is not None:
        raise error("flow.profile.alpha", "not used with shape = 'table' (expected no alpha)")
    if profile.shape != "table" and profile.file is not None:
        raise error("flow.profile.file", f"given with shape = '{profile.shape}' (expected shape = 'table')")

    table = None
    h, mean_speed = flow.h, flow.mean_speed
    if profile.shape == "table":
        if profile.file is None:
            raise error("flow.profile.file", 'missing (shape = "table" needs a file, e.g. "profile.csv")')
        table = read_profile_table(base_dir / profile.file, source)
        # h and mean_speed stay as given: row_errors checks them against the table (1 %), and
        # the loader then takes the table's values.
        if model.model != "table" and table.D is not None:
            notes.append(f"The profile table's D column is not used: diffusivity.model is '{model.model}'.")

    # One rule with batch rows: a parameter the model does not read is an error, not a note.
    for path in MODEL_ONLY_PARAMETERS:
        section, key = path.split(".")
        given = getattr(parsed.material if section == "material" else model, key)
        if given is not None and path not in MODELS[model.model].inputs:
            field, _, message = unused_parameter(path, model.model).partition(": ")
            raise error(field, message + ")")
    rheo = parsed.rheology
    if rheo is not None and flow.incline is None:
        notes.append("The [rheology] table is not used: the mean speed is given.")
    unused_throughput = [path for path, value in (("flow.width", flow.width), ("material.density", parsed.material.density))
                         if value is not None]
    if unused_throughput and flow.mass_flow_rate is None:
        notes.append(f"{' and '.join(unused_throughput)} {'is' if len(unused_throughput) == 1 else 'are'} not used: "
                     "only flow.mass_flow_rate reads them.")

    return Scene(
        name=parsed.name or default_name, kind=parsed.kind, source=source, profile=profile.shape,
        diffusivity=model.model, table=table, alpha=alpha, h=h, mean_speed=mean_speed,
        incline=flow.incline, mass_flow_rate=flow.mass_flow_rate, width=flow.width,
        density=parsed.material.density, length=flow.length, d=parsed.material.d, chi=parsed.material.chi,
        phi=parsed.material.phi, D_value=model.value, D_base=model.base, K=model.K, D_floor=model.floor,
        I0=rheo.I0 if rheo else None, theta0=rheo.theta0 if rheo else None,
        theta2=rheo.theta2 if rheo else None, g=rheo.g if rheo else None, notes=tuple(notes),
        release_z=release_height(flow.release, h),
    )


def release_height(release, h):
    """flow.release as a height above the bed [m] (None: uniform over the depth; inf: at the
    free surface, whatever the depth of a row, a sample or a design step)."""
    if release == "uniform":
        return None
    if release == "bed":
        return 0.0
    if release == "surface":
        return math.inf
    return float(release)


_TABLE_COLUMNS = {"z": units.LENGTH, "v": units.SPEED, "D": units.DIFFUSIVITY}


def rows_with_lines(text: str, comments: bool = False) -> list[tuple[int, list[str]]]:
    """The CSV records of ``text`` that hold a value, each with the file line it starts on (what
    an editor shows): blank records, and with ``comments`` those whose first cell starts with
    ``#``, are skipped but counted (counting kept rows had named a row past the bad one), and a
    quoted cell may span lines; lone CR line ends split lines too. Raises csv.Error. Shared by
    the profile tables and fit's data."""
    reader = csv.reader(io.StringIO(text, newline=""))
    kept, last = [], 0
    for row in reader:
        if row and any(cell.strip() for cell in row) and not (comments and row[0].lstrip().startswith("#")):
            kept.append((last + 1, row))
        last = reader.line_num
    return kept


def read_profile_table(path: Path, source: str) -> TableProfile:
    """Read a profile table: CSV with columns ``z [unit]``, ``v [unit]`` and optionally ``D [unit]``."""
    field = "flow.profile.file"

    def error(message):
        return ScenarioError(source, field, f"{path.name}: {message}")

    try:
        kept = rows_with_lines(_decode(read_limited(path)), comments=True)
    except ValueError as exc:
        hint = " (paths are relative to the scenario file)" if str(exc) == "file not found" else ""
        raise error(f"{exc}{hint}") from None
    except csv.Error as exc:
        raise error(f"is not valid CSV ({exc})") from None
    if not kept:
        raise error("is empty (expected a header `z [m], v [m/s]` and rows)")
    lines, rows = [line for line, _ in kept[1:]], [row for _, row in kept]
    names, factors = _table_header(rows[0], error)
    for line, row in zip(lines, rows[1:]):
        if len(row) != len(names):
            raise error(f"line {line} has {len(row)} values (expected {len(names)})")
    values = _table_values(rows[1:], lines, names, factors, error)
    table = TableProfile(values["z"], values["v"], values.get("D"), source=path.name, lines=lines)
    problem = table.check()
    if problem:
        problem = re.sub(r"np\.float64\(([^()]*)\)", r"\1", problem)  # the number, not numpy's repr
        if problem.startswith("must start at the bed"):
            problem += ("; a table of bin centres (e.g. from a DEM) needs a row at the bed: add a first row "
                        "with z = 0 and v = 0 (no slip)" + (" and the bed's D" if "D" in names else ""))
        raise error(problem)
    return table


def _table_header(cells: list[str], error) -> tuple[list[str], dict[str, str]]:
    """The profile table's columns in order and each one's header unit (z and v required, D
    optional, every unit of the right dimension); ``error(message)`` makes the exception."""
    factors: dict[str, str] = {}  # column name -> its header unit
    for cell in cells:
        match = HEADER.match(cell)
        if not match or match["name"] not in _TABLE_COLUMNS:
            raise error(f"unknown column {cell.strip()!r} (expected z [unit], v [unit] and optionally D [unit])")
        name, unit = match["name"], match["unit"]
        if name in factors:
            raise error(f"column {name} appears twice")
        if not unit:
            raise error(f"column {name} has no unit (expected e.g. `{name} [{_TABLE_COLUMNS[name].si_unit}]`)")
        try:
            units.si_factor(unit, _TABLE_COLUMNS[name])
        except units.UnitError as exc:
            raise error(f"column {name}: {exc}") from None
        factors[name] = unit
    for needed in ("z", "v"):
        if needed not in factors:
            raise error(f"no {needed} column (expected a header `z [m], v [m/s]`, optionally `D [m^2/s]`)")
    return list(factors), factors


def _table_values(rows: list[list[str]], lines: list[int], names: list[str], factors: dict[str, str],
                  error) -> dict[str, list[float]]:
    """Each column's cells in SI through the reader of scenario fields and batch cells (a bare
    number takes the header's unit); the first bad or empty cell is the error, named by the
    file ``lines`` of the rows."""
    values: dict[str, list[float]] = {}
    for position, name in enumerate(names):
        cells = [row[position] for row in rows]
        column, problems = units.to_si_many(cells, _TABLE_COLUMNS[name], header_unit=factors[name])
        empty = next((i for i, cell in enumerate(cells) if not cell.strip(" \t")), None)
        if problems or empty is not None:
            first = min([*problems, *([empty] if empty is not None else [])])
            reason = problems[first] if first in problems else "is empty (expected a number)"
            raise error(f"line {lines[first]}: column {name}: {reason}")
        values[name] = column.tolist()
    return values



# ------------------------------------------------------------------------- JSON Schema
#: The JSON Schema dialect: draft-07, the newest one every TOML editor (Taplo, Even Better
#: TOML) validates fully.
SCHEMA_DIALECT = "http://json-schema.org/draft-07/schema#"
#: A quantity as the reader takes it: a plain decimal number, then its unit (units.parse_quantity
#: judges the unit; the pattern only catches a missing number while typing).
_QUANTITY_PATTERN = r"^\s*[+-]?([0-9]+(\.[0-9]*)?|\.[0-9]+)([eE][+-]?[0-9]+)?\s*\S"
#: A plain number quoted as a string (chi = "0.04" is read as 0.04); a pattern applies to strings only.
_PLAIN_PATTERN = r"^\s*[+-]?([0-9]+(\.[0-9]*)?|\.[0-9]+)([eE][+-]?[0-9]+)?\s*$"


def _dimension_word(dimension: units.Dimension) -> str:
    """"length" for units.LENGTH (its name without the article)."""
    return dimension.name.split(" ", 1)[1]


def _field_schema(model: type[BaseModel], key: str, path: str) -> dict:
    """The JSON Schema of one field of ``model``: its type, dimension and SI unit, allowed values,
    default and description; a numeric field also takes a range table."""
    info = model.model_fields[key]
    annotation = info.annotation
    members = [a for a in typing.get_args(annotation) if a is not type(None)] or [annotation]
    member = members[0] if len(members) == 1 else annotation
    nested = next((m for m in members if isinstance(m, type) and issubclass(m, BaseModel)), None)
    if nested is not None:
        schema = _model_schema(nested, path)
    elif typing.get_origin(member) is Literal:
        schema = {"type": "string", "enum": list(typing.get_args(member))}
    elif path == "flow.release":
        schema = {"anyOf": [{"type": "string", "enum": list(RELEASES)},
                            {"type": "string", "pattern": _QUANTITY_PATTERN, "dimension": "length",
                             "unit": units.LENGTH.si_unit}]}
    elif path in NUMERIC_FIELDS.values():
        _, dimension = _field_type(path)
        value = ({"type": "string", "pattern": _QUANTITY_PATTERN, "dimension": _dimension_word(dimension),
                  "unit": dimension.si_unit, "examples": [dimension.example.strip('"')]} if dimension is not None
                 else {"type": ["number", "string"], "pattern": _PLAIN_PATTERN, "dimension": "dimensionless",
                       "unit": ""})
        schema = {"anyOf": [value, {"$ref": "#/definitions/range"}], "dimension": value["dimension"],
                  "unit": value["unit"]}
    else:
        schema = {"type": "string"}
    schema["description"] = info.description or key
    if not info.is_required() and info.default is not None and nested is None:
        default = info.default
        _, dimension = _field_type(path) if path in NUMERIC_FIELDS.values() else (None, None)
        schema["default"] = f"{default!r} {dimension.si_unit}" if dimension is not None else default
    return schema


def _model_schema(model: type[BaseModel], path: str = "") -> dict:
    properties = {key: _field_schema(model, key, f"{path}.{key}" if path else key) for key in model.model_fields}
    required = [key for key, info in model.model_fields.items() if info.is_required()]
    schema = {"type": "object", "additionalProperties": False, "properties": properties}
    if required:
        schema["required"] = required
    return schema


def _range_schema() -> dict:
    """A range table (ranges.RANGE_MODELS): dist and its two parameters, in the field's unit."""
    from .ranges import DISTRIBUTIONS

    parameter = {"type": ["string", "number"], "description": "in the field's unit (a string with a unit for a "
                 "quantity, a number for a plain field)"}
    choices = []
    for dist, keys in DISTRIBUTIONS.items():
        properties = {"dist": {"const": dist}, **{key: dict(parameter) for key in keys}}
        if dist == "lognormal":
            properties["gsd"] = {"type": "number", "exclusiveMinimum": 1, "description": "geometric standard "
                                 "deviation, a factor > 1"}
        choices.append({"type": "object", "additionalProperties": False, "properties": properties,
                        "required": ["dist", *keys]})
    return {"description": "a range instead of a value (estimate --samples draws from it; otherwise its median "
            "is used), e.g. { dist = \"loguniform\", low = \"1 cm\", high = \"10 cm\" }", "oneOf": choices}


def json_schema() -> dict:
    """The JSON Schema of the scenario format, generated from the pydantic models above: every
    field with its type, dimension and SI unit (``dimension``, ``unit``), default, description
    and allowed values; numeric fields also accept a range table (``definitions.range``).
    Editors with TOML schema support read it through a first line ``#:schema FILE``."""
    schema = {"$schema": SCHEMA_DIALECT, "$id": "https://granudisp.invalid/granudisp.schema.json",
              "title": "granudisp scenario", "description": "A scenario file of granudisp (TOML): the material, "
              "the flow, the diffusivity model and optionally the rheology. Quantities are strings with their "
              "unit, e.g. h = \"1 m\"."}
    schema.update(_model_schema(ScenarioFile))
    schema["definitions"] = {"range": _range_schema()}
    return schema

__all__ = ["ScenarioError", "load_scenario", "scenario_from_dict", "load_uncertain_scenario",
           "uncertain_scenario_from_dict", "read_profile_table", "files_read", "json_schema", "NUMERIC_FIELDS",
           "MODELS"]
