"""The types every layer above shares: scenes in, results out, the field tables and the errors.

Nothing here computes physics. :class:`Scene` is one scenario in SI floats; :class:`SceneColumns`
is many scenes as numpy columns (the engine's input); :class:`ColumnResults` is the engine's
output, one array per quantity; :class:`Result` is one scene's result with the unit, symbol,
label and CSV column of every field in its metadata (the fields with a column, in order, are the
CSV contract). The field tables (:data:`NUMERIC_FIELDS`, :data:`FIELD_DIMENSIONS`,
:data:`SI_UNITS`) say what a scene's numbers are called in the scenario schema and in which
unit they come; the thresholds the engine's warnings and checks use live here with their reasons.
"""

from __future__ import annotations

import math

from dataclasses import dataclass, field, fields
from functools import cached_property
from typing import Literal

import numpy as np

from . import units
from .defaults import METHODS  # noqa: F401
from .physics.diffusivity import ModelParameters
from .physics.profiles import SHAPES, TableProfile

Method = Literal["auto", "closed", "quadrature"]
#: The profile shape names, from the registry physics.profiles.SHAPES.
PROFILE_SHAPES = tuple(SHAPES)
#: Named releases across the depth (flow.release); a length is a release height z0 above the bed.
RELEASES = ("uniform", "surface", "bed")
#: The named releases as the messages list them.
RELEASES_SAID = ", ".join(f'"{word}"' for word in RELEASES)

# ------------------------------------------------------------------------------ thresholds
#: Below this many grains across the depth the continuum picture is doubtful (the mu(I) law and
#: the Savage–Dai closure average over many grains); an order-of-magnitude choice, not a sharp
#: limit, so it only warns.
MIN_GRAINS_DEEP = 10.0
#: Above this depth-to-runout ratio the layer is not thin: Taylor's theory needs h << length
#: (paper Sect. 2); the paper gives no sharper bound, 1/20 is a conventional "thin", so it only warns.
MAX_ASPECT_RATIO = 0.05
#: Above this estimated relative error of the moment method's sigma, a warning says so (the
#: method reaches ~1e-12 on the power family, tests/test_moments.py; 1e-6 is far below any
#: use of sigma and far above its usual error, so the warning marks a real loss).
MOMENT_WARN_ERROR = 1e-6
#: Above this estimated error of the positions x_p05..x_p95 (in standard deviations of the
#: distribution, which is at most half the patch) or of the residence-time curve's F at the
#: station, a warning says so: the methods reach 1e-8 and better where converged
#: (benchmarks/results/distribution.md), the issue's accuracy target is 1e-6 of the patch.
DISTRIBUTION_WARN_ERROR = 1e-6
#: A depth or mean speed given beside a profile table may differ from the table's by this
#: relative amount (a value rounded to two or three digits in a scenario file still agrees).
TABLE_AGREEMENT = 0.01

#: Numeric scene fields: attribute name -> path in the scenario schema.
NUMERIC_FIELDS: dict[str, str] = {
    "d": "material.d",
    "chi": "material.chi",
    "phi": "material.phi",
    "h": "flow.h",
    "mean_speed": "flow.mean_speed",
    "incline": "flow.incline",
    "mass_flow_rate": "flow.mass_flow_rate",
    "width": "flow.width",
    "density": "material.density",
    "length": "flow.length",
    "alpha": "flow.profile.alpha",
    "D_value": "diffusivity.value",
    "D_base": "diffusivity.base",
    "K": "diffusivity.K",
    "D_floor": "diffusivity.floor",
    "I0": "rheology.I0",
    "theta0": "rheology.theta0",
    "theta2": "rheology.theta2",
    "g": "rheology.g",
}

#: Dimension of each numeric field (None: a plain number), as the scenario schema enforces it
#: (tests/test_batch.py pins the two together). Batch headers and messages read it here.
FIELD_DIMENSIONS: dict[str, units.Dimension | None] = {
    "d": units.LENGTH, "chi": None, "phi": None, "h": units.LENGTH, "mean_speed": units.SPEED,
    "incline": units.ANGLE, "length": units.LENGTH, "alpha": None, "D_value": units.DIFFUSIVITY,
    "D_base": units.DIFFUSIVITY, "K": units.TIME, "I0": None, "theta0": units.ANGLE,
    "theta2": units.ANGLE, "g": units.ACCELERATION, "mass_flow_rate": units.MASS_FLOW, "width": units.LENGTH,
    "density": units.DENSITY, "D_floor": units.DIFFUSIVITY,
}

#: SI unit of each numeric field, for messages ("" for dimensionless).
SI_UNITS: dict[str, str] = {name: "" if d is None else d.si_unit for name, d in FIELD_DIMENSIONS.items()}

STANDARD_GRAVITY = 9.80665  # m/s^2


class EstimateError(ValueError):
    """A scene the engine cannot estimate, e.g. ``--method closed`` without a closed form."""


# ------------------------------------------------------------------------------- scenes
@dataclass(frozen=True)
class Scene:
    """One scenario in plain SI floats (None where a field is not given).

    Built by :func:`granudisp.scenario.load_scenario`; a table profile carries its
    :class:`~granudisp.physics.profiles.TableProfile`, and then ``h`` and ``mean_speed``
    come from it.
    """

    name: str
    profile: str
    diffusivity: str
    kind: str = ""
    source: str = "<scene>"
    table: TableProfile | None = None
    d: float | None = None
    chi: float | None = None
    phi: float | None = None
    h: float | None = None
    mean_speed: float | None = None
    incline: float | None = None
    mass_flow_rate: float | None = None  # throughput [kg/s]: v_mean = Q/(density phi width h)
    width: float | None = None
    density: float | None = None  # grain (solid) density [kg/m^3]
    length: float | None = None
    alpha: float | None = None
    D_value: float | None = None
    D_base: float | None = None
    K: float | None = None
    D_floor: float | None = None  # diffusivity floor [m^2/s] (savage-dai: D = max(chi d^2 |dv/dz|, floor))
    I0: float | None = None
    theta0: float | None = None
    theta2: float | None = None
    g: float | None = None
    # release height above the bed [m]; None: uniform over the depth; inf: at the free surface
    # (a row, sample or design step that changes h keeps it there)
    release_z: float | None = None
    notes: tuple[str, ...] = ()  # warnings found while loading (unused fields, ...)

    def model_parameters(self) -> ModelParameters:
        """The diffusivity model's inputs (nan where not given)."""
        def number(x):
            return np.nan if x is None else float(x)

        return ModelParameters(chi=number(self.chi), d=number(self.d), value=number(self.D_value),
                               base=number(self.D_base), K=number(self.K), floor=number(self.D_floor))


@dataclass
class SceneColumns:
    """Many scenes as columns: numeric fields as float arrays (nan = not given), the profile
    shape and diffusivity model as str arrays. All rows with a table profile share ``table``."""

    profile: np.ndarray
    diffusivity: np.ndarray
    numeric: dict[str, np.ndarray]
    table: TableProfile | None = None

    def __len__(self) -> int:
        return len(self.profile)

    # The steps ask these of the same two text columns many times; each comparison of a
    # million-row object array holds the GIL, so each is made once (the arrays are not changed
    # after the columns are built).
    @cached_property
    def one_profile(self) -> str | None:
        """The profile shape of every row, or None where they differ (:func:`the_one_text`)."""
        return the_one_text(self.profile)

    @cached_property
    def one_model(self) -> str | None:
        """The diffusivity model of every row (a sweep's usual case), or None where they differ."""
        return the_one_text(self.diffusivity)

    @cached_property
    def on_table(self) -> np.ndarray:
        """The rows whose profile is a table (a mask; computed once, as many steps ask)."""
        return self.profile_is_one_of(["table"])

    @cached_property
    def rows_of_model(self) -> dict[str, np.ndarray]:
        """``{model name: mask of its rows}`` for the models the rows use (computed once)."""
        names = self.diffusivity
        if self.one_model is not None:
            return {self.one_model: np.ones(names.shape, dtype=bool)}
        return {name: np.asarray(names == name, dtype=bool) for name in sorted(set(names.tolist()))}

    def profile_is_one_of(self, choices) -> np.ndarray:
        """Per row, whether its profile shape is one of ``choices``."""
        return _is_one_of(self.profile, self.one_profile, choices)

    def model_is_one_of(self, choices) -> np.ndarray:
        """Per row, whether its diffusivity model is one of ``choices``."""
        return _is_one_of(self.diffusivity, self.one_model, choices)

    def model_parameters(self, rows) -> ModelParameters:
        """The diffusivity models' inputs of the rows ``rows`` (a mask or an index)."""
        col = self.numeric
        return ModelParameters(chi=col["chi"][rows], d=col["d"][rows], value=col["D_value"][rows],
                               base=col["D_base"][rows], K=col["K"][rows], floor=col["D_floor"][rows])

    @classmethod
    def from_scenes(cls, scenes: list[Scene]) -> "SceneColumns":
        tables = {id(s.table): s.table for s in scenes if s.table is not None}
        if len(tables) > 1:
            raise EstimateError("scenes with different profile tables cannot share one batch")
        numeric = {
            name: np.array([np.nan if getattr(s, name) is None else getattr(s, name) for s in scenes], dtype=float)
            for name in NUMERIC_FIELDS
        }
        # Release height (flow.release): kept beside the schema fields, absent means uniform.
        numeric["release_z"] = np.array([np.nan if s.release_z is None else s.release_z for s in scenes], dtype=float)
        return cls(
            profile=np.array([s.profile for s in scenes], dtype=object),
            diffusivity=np.array([s.diffusivity for s in scenes], dtype=object),
            numeric=numeric,
            table=next(iter(tables.values()), None),
        )




class ScenarioError(ValueError):
    """A scenario that cannot be used; ``str()`` is one line naming file, field and problem."""

    def __init__(self, source: str, field: str | None, message: str):
        self.source, self.field, self.message = source, field, message
        super().__init__(f"{source}: {field}: {message}" if field else f"{source}: {message}")


#: Result arrays of :func:`~granudisp.pipeline.run`, in the order of the output contract (after the labels).
RESULT_ARRAYS = (
    "v_mean", "D0", "D_mean", "Pe", "enhancement", "D_eff",
    "t_diffusion", "t_advection", "time_ratio", "sigma_runout", "fwhm_runout",
)
#: Finite-time results (:mod:`~granudisp.transverse`): the CSV columns after the Taylor
#: ones, then quantities shown in the table and the JSON only. ``t_mix`` is computed
#: for every good row; the moments only with ``run(..., moments=True)``.
FINITE_TIME_ARRAYS = ("t_mix", "sigma_moments", "skewness", "mixing_ratio", "sigma_ratio", "mean_shift_moments",
                      "moment_error", "skewness_error")
#: The distribution at the runout and the residence-time curve at the runout station
#: (:func:`~granudisp.transverse.runout_distribution`): CSV columns after ``skewness``, then the
#: error estimates (table and JSON only). Computed with ``run(..., distribution=True)``, which
#: :func:`~granudisp.pipeline.estimate` does; ``bodenstein`` is closed form and always filled.
DISTRIBUTION_ARRAYS = ("x_mean", "x_p05", "x_p50", "x_p95", "rtd_mean", "rtd_sd", "rtd_p05", "rtd_p50", "rtd_p95",
                       "bodenstein", "rtd_tanks", "distribution_error", "rtd_error")


# ------------------------------------------------------------------------------- result
def _q(unit: str, symbol: str, label: str, column: str | None = None):
    """A result field that is a physical quantity: its unit, symbol, words and CSV column."""
    return field(default=None, metadata={"unit": unit, "symbol": symbol, "label": label, "column": column})


def _text(label: str, column: str | None = None):
    return field(default="", metadata={"unit": None, "symbol": "", "label": label, "column": column})


@dataclass(frozen=True)
class Result:
    """The estimate for one scene. Numeric fields are SI floats (None where not computed);
    each field's metadata gives its ``unit``, ``symbol``, ``label`` and CSV ``column``.

    The order of the fields with a ``column`` is the CSV output contract.
    """

    scenario: str = _text("scenario", "scenario")
    kind: str = _text("kind", "kind")
    profile: str = _text("velocity profile", "profile")
    alpha: float | None = _q("", "α", "profile exponent", "alpha")
    diffusivity: str = _text("diffusivity model", "diffusivity")
    method: str = _text("method for 𝒟", "method")
    h: float | None = _q("m", "h", "depth of the flowing layer", "h [m]")
    length: float | None = _q("m", "ℓ", "runout length", "length [m]")
    v_mean: float | None = _q("m/s", "v̄", "mean speed", "v_mean [m/s]")
    D0: float | None = _q("m^2/s", "D₀", "diffusivity scale", "D0 [m^2/s]")
    D_mean: float | None = _q("m^2/s", "D̄", "depth-averaged diffusivity", "D_mean [m^2/s]")
    Pe: float | None = _q("", "Pe", "Péclet number v̄h/D₀", "Pe")
    enhancement: float | None = _q("", "f", "enhancement factor, 𝒟 = D̄(1 + f Pe²)", "enhancement")
    D_eff: float | None = _q("m^2/s", "𝒟", "effective dispersivity", "D_eff [m^2/s]")
    t_diffusion: float | None = _q("s", "h²/D₀", "transverse diffusion time", "t_diffusion [s]")
    t_advection: float | None = _q("s", "ℓ/v̄", "advection time to the runout", "t_advection [s]")
    time_ratio: float | None = _q("", "t_adv/t_diff", "time-scale ratio", "time_ratio")
    regime: str = _text("regime", "regime")
    sigma_runout: float | None = _q("m", "√(2𝒟t_adv)", "spread at the runout, Taylor", "sigma_runout [m]")
    fwhm_runout: float | None = _q("m", "FWHM", "full width at half maximum (Taylor)", "fwhm_runout [m]")
    # finite time: CSV columns after the Taylor ones
    t_mix: float | None = _q("s", "1/λ₁", "true transverse mixing time", "t_mix [s]")
    sigma_moments: float | None = _q("m", "σ(t_adv)", "spread at the runout, moments", "sigma_moments [m]")
    skewness: float | None = _q("", "γ₁", "skewness at the runout (moments)", "skewness")
    # the distribution at t_adv (positions from the release point) and the residence-time curve
    # at the runout station (net tracer flux through x = ℓ against time)
    x_mean: float | None = _q("m", "x̄(t_adv)", "mean position at t_adv, from the release", "x_mean [m]")
    x_p05: float | None = _q("m", "x₅(t_adv)", "5 % position at t_adv", "x_p05 [m]")
    x_p50: float | None = _q("m", "x₅₀(t_adv)", "median position at t_adv", "x_p50 [m]")
    x_p95: float | None = _q("m", "x₉₅(t_adv)", "95 % position at t_adv", "x_p95 [m]")
    rtd_mean: float | None = _q("s", "t̄", "mean arrival time at ℓ (flux)", "rtd_mean [s]")
    rtd_sd: float | None = _q("s", "σ_t", "spread of the arrival time", "rtd_sd [s]")
    rtd_p05: float | None = _q("s", "t₅", "time when 5 % has passed ℓ", "rtd_p05 [s]")
    rtd_p50: float | None = _q("s", "t₅₀", "time when 50 % has passed ℓ", "rtd_p50 [s]")
    rtd_p95: float | None = _q("s", "t₉₅", "time when 95 % has passed ℓ", "rtd_p95 [s]")
    bodenstein: float | None = _q("", "Bo", "Bodenstein number v̄ℓ/𝒟", "bodenstein")
    # not in the CSV contract
    inertial_number: float | None = _q("", "I", "inertial number")
    grains_deep: float | None = _q("", "h/d", "grains across the depth")
    aspect_ratio: float | None = _q("", "h/ℓ", "depth over runout")
    mixing_ratio: float | None = _q("", "t_adv/t_mix", "mixing ratio (sets the regime)")
    sigma_ratio: float | None = _q("", "σ/√(2𝒟t)", "moments over Taylor")
    mean_shift_moments: float | None = _q("m", "Δx̄", "centre ahead of v̄ t_adv (moments)")
    moment_error: float | None = _q("", "ε_σ", "estimated relative error of σ(t_adv)")
    skewness_error: float | None = _q("", "ε_γ", "estimated error of the skewness (absolute)")
    rtd_tanks: float | None = _q("", "N", "tanks in series, t̄²/σ_t²")
    distribution_error: float | None = _q("", "ε_x", "estimated error of x_p05..x_p95, in standard deviations")
    rtd_error: float | None = _q("", "ε_t", "estimated error of the residence-time curve F")
    release: str = _text("release across the depth")
    warnings: tuple[str, ...] = ()
    notes: tuple[str, ...] = ()  # the computed warnings (also in ``warnings``), as the CSV column words them
    steps: tuple[str, ...] = ()
    check: dict | None = None  # closed form and quadrature side by side (estimate(check=True))

    @classmethod
    def columns(cls) -> list[str]:
        """The CSV header of the output contract, in order."""
        return [f.metadata["column"] for f in fields(cls) if f.metadata.get("column")]

    def row(self) -> list:
        """This result's values in the order of :meth:`columns`."""
        return [getattr(self, f.name) for f in fields(self) if f.metadata.get("column")]

    def quantity(self, name: str):
        """The field ``name`` as a pint Quantity in its unit (dimensionless where it has none)."""
        from .units import registry

        unit = next(f.metadata["unit"] for f in fields(self) if f.name == name)
        value = getattr(self, name)
        return registry().Quantity(np.nan if value is None else value, unit or "dimensionless")

    def to_dict(self) -> dict:
        """Every field by name: SI floats (None where not computed), text, lists for the
        warnings, notes and steps (a plain dict, e.g. for ``json.dumps`` or a DataFrame row).

        >>> from granudisp import Result
        >>> Result(scenario="s", h=1.0).to_dict()["h"]
        1.0
        """
        return {f.name: list(value) if isinstance(value := getattr(self, f.name), tuple) else
                dict(value) if isinstance(value, dict) else value for f in fields(self)}

    def _repr_html_(self) -> str:
        """A notebook's view: one table row per computed quantity (symbol, words, value in a
        readable unit, SI value), then the warnings."""
        import html

        from .display import readable

        lines = [f"<table><caption>{html.escape(self.scenario)} — {html.escape(self.regime or 'no regime')}"
                 "</caption><tr><th>symbol</th><th>quantity</th><th>value</th><th>SI</th></tr>"]
        for f in fields(self):
            value, meta = getattr(self, f.name), f.metadata
            if "label" not in meta or value is None or value == "":
                continue
            if meta["unit"] is None:
                shown, si = html.escape(str(value)), ""
            else:
                shown = html.escape(readable(value, meta["unit"]))
                si = html.escape(f"{value!r} {meta['unit']}".strip())
            lines.append(f"<tr><td>{html.escape(meta['symbol'])}</td><td>{html.escape(meta['label'])}</td>"
                         f"<td>{shown}</td><td>{si}</td></tr>")
        lines.append("</table>")
        if self.warnings:
            lines.append("<ul>" + "".join(f"<li>{html.escape(w)}</li>" for w in self.warnings) + "</ul>")
        return "".join(lines)


#: Joins the engine's warnings of one row in :attr:`ColumnResults.notes` (the CSV ``warnings``
#: column's separator).
NOTE_SEPARATOR = "; "

#: Text arrays of :class:`ColumnResults` (object arrays of str).
TEXT_ARRAYS = ("method", "regime", "error", "notes")


@dataclass
class ColumnResults:
    """What :func:`~granudisp.pipeline.run` computed for every row: one array per quantity.

    Float arrays (SI units, nan where not computed): :data:`RESULT_ARRAYS`,
    :data:`FINITE_TIME_ARRAYS`, :data:`DISTRIBUTION_ARRAYS`, ``inertial_number`` (nan unless the speed came from the
    rheology), ``alpha`` (nan for a table), ``h`` and ``length`` (as given). Text arrays: ``method`` (closed or
    quadrature), ``regime`` ("" where there is no runout), ``error`` ("" for a good row) and
    ``notes`` (per row a tuple of the engine's warnings that only the computation can tell,
    such as an impossible Taylor width or an unconverged distribution; :meth:`note_column`
    joins them by :data:`NOTE_SEPARATOR` for the CSV ``warnings`` column).
    The float fields carry the same names as :class:`Result`'s, which is how one scene's
    :class:`Result` and a batch row read the same numbers.
    """

    v_mean: np.ndarray
    D0: np.ndarray
    D_mean: np.ndarray
    Pe: np.ndarray
    enhancement: np.ndarray
    D_eff: np.ndarray
    t_diffusion: np.ndarray
    t_advection: np.ndarray
    time_ratio: np.ndarray
    sigma_runout: np.ndarray
    fwhm_runout: np.ndarray
    t_mix: np.ndarray
    sigma_moments: np.ndarray
    skewness: np.ndarray
    mixing_ratio: np.ndarray
    sigma_ratio: np.ndarray
    mean_shift_moments: np.ndarray
    moment_error: np.ndarray
    skewness_error: np.ndarray
    x_mean: np.ndarray
    x_p05: np.ndarray
    x_p50: np.ndarray
    x_p95: np.ndarray
    rtd_mean: np.ndarray
    rtd_sd: np.ndarray
    rtd_p05: np.ndarray
    rtd_p50: np.ndarray
    rtd_p95: np.ndarray
    bodenstein: np.ndarray
    rtd_tanks: np.ndarray
    distribution_error: np.ndarray
    rtd_error: np.ndarray
    inertial_number: np.ndarray
    alpha: np.ndarray
    h: np.ndarray
    length: np.ndarray
    method: np.ndarray
    regime: np.ndarray
    error: np.ndarray
    notes: np.ndarray | None = None

    def __post_init__(self):
        if self.notes is None:
            self.notes = _no_notes(len(self.error))

    def add_note(self, rows, text) -> None:
        """Add a warning to the ``notes`` of ``rows`` (a mask or indices); ``text`` a str, a
        callable of the row index giving it, or a list of texts, one per row of ``rows``."""
        rows = np.asarray(rows)
        indices = (np.flatnonzero(rows) if rows.dtype == bool else rows.astype(int).ravel()).tolist()
        if isinstance(text, list):
            if len(text) != len(indices):
                raise ValueError(f"{len(text)} texts for {len(indices)} rows")
            texts = text
        else:
            texts = [text(i) for i in indices] if callable(text) else [text] * len(indices)
        notes = self.notes
        for i, note in zip(indices, texts):
            notes[i] = (*notes[i], note)

    def note_column(self) -> np.ndarray:
        """``notes`` as text: each row's warnings joined by :data:`NOTE_SEPARATOR` ("" for none)."""
        return np.array([NOTE_SEPARATOR.join(row) for row in self.notes], dtype=object)

    @classmethod
    def empty(cls, n: int, errors: np.ndarray) -> "ColumnResults":
        """nan everywhere, "" for the text, ``errors`` as the error column."""
        numbers = {f.name: np.full(n, np.nan) for f in fields(cls) if f.name not in TEXT_ARRAYS}
        return cls(**numbers, method=np.full(n, "", dtype=object), regime=np.full(n, "", dtype=object),
                   error=errors, notes=_no_notes(n))

    def __len__(self) -> int:
        return len(self.error)

    def __getitem__(self, name: str) -> np.ndarray:
        """The array of field ``name`` (``out["D_eff"]`` reads as ``out.D_eff``)."""
        if name not in _COLUMN_RESULT_NAMES:
            raise KeyError(name)
        return getattr(self, name)

    def value(self, name: str, i: int):
        """Row ``i`` of array ``name`` as one :class:`Result` holds it: a float or None (nan), or a str."""
        x = getattr(self, name)[i]
        if isinstance(x, (str, tuple)):
            return x
        x = float(x)
        return None if np.isnan(x) else x


def the_one_text(texts: np.ndarray) -> str | None:
    """The text every row of an object array of str holds (a sweep's profile, model, method
    ...), or None when they differ or there is no row: the rows need no text-by-text work then."""
    texts = np.asarray(texts)
    return texts.flat[0] if texts.size and (texts == texts.flat[0]).all() else None


def is_one_of(texts: np.ndarray, choices) -> np.ndarray:
    """``np.isin(texts, choices)`` for an object array of str (a profile or model name per row),
    at a few times less cost where all rows hold the same text (:func:`the_one_text`)."""
    texts = np.asarray(texts)
    return _is_one_of(texts, the_one_text(texts), choices)


def _is_one_of(texts: np.ndarray, one: str | None, choices) -> np.ndarray:
    """:func:`is_one_of` with ``one`` = ``the_one_text(texts)`` already known."""
    if one is not None:
        return np.full(texts.shape, one in list(choices))
    return np.isin(texts, list(choices))


def _no_notes(n: int) -> np.ndarray:
    notes = np.empty(n, dtype=object)
    notes.fill(())  # the empty tuple in every row (25x cheaper than assigning a list of them)
    return notes


_COLUMN_RESULT_NAMES = frozenset(f.name for f in fields(ColumnResults))


def moment_loss(sigma_error, skewness_error) -> str:
    """What the moments' error estimates say where they pass MOMENT_WARN_ERROR ("" where neither
    does): "about 2e-04 in σ(t_adv) (relative) and 0.3 in the skewness (absolute)". An estimate
    that is not finite (a check that came out not positive) says "not converged"."""
    parts = []
    for error, what in ((sigma_error, "σ(t_adv) (relative)"), (skewness_error, "the skewness (absolute)")):
        if error is None or not error > MOMENT_WARN_ERROR:
            continue
        parts.append(f"about {error:.1g} in {what}" if math.isfinite(error) else f"nothing in {what} (its check "
                     "did not converge)")
    return " and ".join(parts)
