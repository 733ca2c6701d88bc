"""Scene -> Result: run the steps a scene needs, over whole columns of scenes at once.

One engine serves a single scenario and a sweep of a million rows: :func:`run` takes
:class:`SceneColumns` (numpy arrays in SI units, one entry per scene) and returns arrays of
results. :func:`estimate` wraps a single :class:`Scene` as columns of length one, so a scenario
file and the same scenario as a batch row go through exactly the same arithmetic.

The steps, and when each runs (the pipeline decides; ``Result.steps`` says what it did):

1. mean speed: given, or from the mu(I) rheology when only the incline is given, or from the
   profile table;
2. diffusivity scale D0, depth mean and enhancement factor: closed form (power family with
   Savage–Dai or constant D) or quadrature (Hwang–Hogg, tables, or when asked);
3. time scales, regime and the width at the runout: only with a runout length.
"""

from __future__ import annotations

from dataclasses import dataclass, field, fields
from typing import Literal

import numpy as np

from . import units
from .physics import dispersion, rheology, spreading
from .physics.diffusivity import MODELS, power_family_mean_ratio, power_family_scale
from .physics.profiles import TableProfile

Method = Literal["auto", "closed", "quadrature"]
METHODS = ("auto", "closed", "quadrature")
PROFILE_SHAPES = ("bagnold", "couette", "poiseuille", "power", "table")

#: Below this many grains across the depth the continuum picture is doubtful.
MIN_GRAINS_DEEP = 10.0
#: Above this depth-to-runout ratio the layer is not thin (Taylor needs h << length).
MAX_ASPECT_RATIO = 0.05
#: Above this estimated relative error of the moment method's sigma, a warning says so.
MOMENT_WARN_ERROR = 1e-6

#: Numeric scene fields: attribute name -> path in the scenario schema.
NUMERIC_FIELDS: dict[str, str] = {
    "d": "material.d",
    "chi": "material.chi",
    "phi": "material.phi",
    "h": "flow.h",
    "mean_speed": "flow.mean_speed",
    "incline": "flow.incline",
    "length": "flow.length",
    "alpha": "flow.profile.alpha",
    "D_value": "diffusivity.value",
    "D_base": "diffusivity.base",
    "K": "diffusivity.K",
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
    "theta2": units.ANGLE, "g": units.ACCELERATION,
}

#: SI unit of each numeric field, for messages ("" for dimensionless).
SI_UNITS: dict[str, str] = {name: "" if d is None else d.si_unit for name, d in FIELD_DIMENSIONS.items()}

STANDARD_GRAVITY = 9.80665  # m/s^2


def _shown(name: str, value: float) -> str:
    """A value as a message shows it: SI float with its unit."""
    unit = SI_UNITS[name]
    return f"{float(value)!r} {unit}".rstrip()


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
    length: float | None = None
    alpha: float | None = None
    D_value: float | None = None
    D_base: float | None = None
    K: float | None = None
    I0: float | None = None
    theta0: float | None = None
    theta2: float | None = None
    g: float | None = None
    release_z: float | None = None  # release height above the bed [m]; None: uniform over the depth
    notes: tuple[str, ...] = ()  # warnings found while loading (unused fields, ...)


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


# --------------------------------------------------------------------------- row checks
def _given(x):
    return ~np.isnan(x)


def row_errors(columns: SceneColumns, method: Method = "auto") -> np.ndarray:
    """What is wrong with each row, as ``"field: what is wrong (expected ...)"``, or ``""``.

    These checks are the one place where values are judged: scenario files (one row) and
    batch rows alike. Rows are judged by the first failing rule.
    """
    n = len(columns)
    col = columns.numeric
    errors = np.full(n, "", dtype=object)
    profile, model = columns.profile, columns.diffusivity
    is_table = profile == "table"
    power = ~is_table

    failed = np.zeros(n, dtype=bool)  # errors != "", kept as a mask: cheap for a million rows

    def fail(mask, message):
        """Record ``message`` (a str, or a function of the row index) for new failures."""
        new = np.flatnonzero(mask & ~failed)
        failed[new] = True
        for i in new:
            errors[i] = message(i) if callable(message) else message

    def positive(name, what):
        x = col[name]
        fail(_given(x) & ~((x > 0) & np.isfinite(x)),
             lambda i: f"{NUMERIC_FIELDS[name]}: {_shown(name, x[i])} is not positive (expected {what})")

    fail(~np.isin(profile, PROFILE_SHAPES),
         lambda i: f"flow.profile.shape: {profile[i]!r} is not one of {', '.join(PROFILE_SHAPES)}")
    fail(~np.isin(model, list(MODELS)),
         lambda i: f"diffusivity.model: {model[i]!r} is not one of {', '.join(MODELS)}")
    fail(is_table & (columns.table is None), "flow.profile.file: shape = 'table' needs a profile table file")

    positive("h", "a positive depth")
    positive("mean_speed", "a positive speed")
    positive("length", "a positive runout length")
    positive("d", "a positive grain diameter")
    positive("chi", "a positive Savage–Dai coefficient")
    positive("alpha", "a positive profile exponent, e.g. 1.5")
    positive("D_value", "a positive diffusivity")
    positive("D_base", "a positive base diffusivity")
    positive("I0", "a positive I0, e.g. 0.279")
    positive("g", "a positive gravity")
    K = col["K"]
    fail(_given(K) & ~((K >= 0) & np.isfinite(K)),
         lambda i: f"diffusivity.K: {_shown('K', K[i])} is negative (expected a time >= 0)")
    phi = col["phi"]
    fail(_given(phi) & ~((phi > 0) & (phi <= 1)),
         lambda i: f"material.phi: {float(phi[i])!r} is not a solids fraction (expected 0 < phi <= 1, e.g. 0.55)")

    # What each row needs.
    fail(power & ~_given(col["h"]), "flow.h: missing (expected the depth of the flowing layer, e.g. \"1 m\")")
    fail(power & ~_given(col["alpha"]), "flow.profile.alpha: missing (shape = 'power' needs alpha, e.g. 1.5)")
    no_speed = ~_given(col["mean_speed"]) & ~_given(col["incline"])
    fail(power & no_speed,
         "flow.mean_speed: missing (expected mean_speed, or incline with a [rheology] table)")
    both = _given(col["mean_speed"]) & _given(col["incline"])
    fail(both, "flow.incline: give either mean_speed or incline, not both")
    fail(is_table & _given(col["incline"]), "flow.incline: not used with a profile table, which gives the speed")
    if columns.table is not None:  # a depth or speed given beside a table must agree with it (batch rows)
        for name, from_table in (("h", columns.table.h), ("mean_speed", columns.table.v_mean)):
            x = col[name]
            fail(is_table & _given(x) & ~(np.abs(x - from_table) <= 0.01 * abs(from_table)),
                 lambda i, x=x, from_table=from_table, name=name: f"{NUMERIC_FIELDS[name]}: {float(x[i])!r} (SI) "
                 f"disagrees with the profile table's {from_table!r} by more than 1 % (expected the table's value, "
                 "or leave the field out)")
    from_rheology = power & ~_given(col["mean_speed"]) & _given(col["incline"])
    for name, what in (("I0", "I0"), ("theta0", "theta0"), ("theta2", "theta2")):
        fail(from_rheology & ~_given(col[name]),
             f"rheology.{name}: missing (the mean speed comes from the mu(I) rheology, which needs {what})")
    fail(from_rheology & ~_given(col["phi"]), "material.phi: missing (the mu(I) rheology needs the solids fraction)")
    fail(from_rheology & ~_given(col["d"]), "material.d: missing (the mu(I) rheology needs the grain diameter)")

    for name, entry in MODELS.items():
        rows = model == name
        for path in entry.needs:
            attribute = next(a for a, p in NUMERIC_FIELDS.items() if p == path)
            fail(rows & ~_given(col[attribute]), f"{path}: missing (diffusivity model {name} needs it)")
    if columns.table is not None:
        unsheared = np.flatnonzero(columns.table.shear_rate == 0.0)
        if unsheared.size:
            i = int(unsheared[0])
            fail(is_table & (model == "savage-dai"),
                 f"flow.profile.file: v is the same on table rows {i + 2} and {i + 3}, so D = chi d^2 |dv/dz| "
                 "vanishes inside the layer (expected a sheared profile, or another diffusivity model)")
    has_D_column = columns.table is not None and columns.table.D is not None
    fail((model == "table") & ~(is_table & has_D_column),
         "diffusivity.model: 'table' needs a profile table (shape = 'table') with a D column")

    # Angles: the steady-flow range of the mu(I) law.
    theta0, theta2, incline = col["theta0"], col["theta2"], col["incline"]
    right_angle = np.pi / 2
    fail(_given(theta0) & ~((theta0 > 0) & (theta0 < right_angle)),
         lambda i: f"rheology.theta0: {np.degrees(theta0[i]):.6g} deg is not between 0 and 90 deg")
    fail(_given(theta2) & _given(theta0) & ~((theta2 > theta0) & (theta2 < right_angle)),
         lambda i: f"rheology.theta2: {np.degrees(theta2[i]):.6g} deg must lie between theta0 "
                   f"({np.degrees(theta0[i]):.6g} deg) and 90 deg")
    fail(from_rheology & ~rheology.steady_flow_possible(incline, theta0, theta2),
         lambda i: f"flow.incline: {np.degrees(incline[i]):.6g} deg is outside the steady-flow range "
                   f"({np.degrees(theta0[i]):.6g} deg, {np.degrees(theta2[i]):.6g} deg) of the mu(I) law "
                   "(expected theta0 < incline < theta2: below, the layer stops; above, it accelerates)")

    # Release height (flow.release): inside the layer, 0 <= z0 <= h.
    if "release_z" in col:
        z0 = col["release_z"]
        depth = np.where(is_table, columns.table.h if columns.table is not None else np.nan, col["h"])
        fail(_given(z0) & ~((z0 >= 0.0) & (z0 <= depth * (1.0 + 1e-12))),
             lambda i: f"flow.release: z0 = {float(z0[i])!r} m is outside the layer (expected a height above the "
                       f"bed from 0 m to h = {float(depth[i])!r} m, or \"uniform\", \"surface\", \"bed\")")

    if method == "closed":
        closed = power & np.isin(model, [m for m, e in MODELS.items() if e.has_closed_form])
        fail(~closed, lambda i: f"diffusivity.model: no closed form for {model[i]} with a "
                                f"{profile[i]} profile (expected --method auto or quadrature)")
    return errors


# ---------------------------------------------------------------------------------- run
#: Result columns of :func:`run`, in the order of the output contract (after the labels).
RESULT_ARRAYS = (
    "v_mean", "D0", "D_mean", "Pe", "enhancement", "D_eff",
    "t_diffusion", "t_advection", "time_ratio", "sigma_runout", "fwhm_runout",
)
#: Finite-time results (issue 5, :mod:`~granudisp.finite_time`): the CSV columns after the
#: existing ones, then quantities shown in the table and the JSON only. ``t_mix`` is computed
#: for every good row; the moments only with ``run(..., moments=True)``.
FINITE_TIME_ARRAYS = ("t_mix", "sigma_moments", "skewness", "mixing_ratio", "sigma_ratio", "mean_shift_moments",
                      "moment_error")


def run(columns: SceneColumns, method: Method = "auto", taylor_ratio: float = spreading.TAYLOR_RATIO,
        marginal_ratio: float = spreading.MARGINAL_RATIO, errors: np.ndarray | None = None,
        moments: bool = False) -> dict:
    """Estimate every valid row of ``columns``; rows with an error get nan results.

    Returns a dict of arrays: :data:`RESULT_ARRAYS` and :data:`FINITE_TIME_ARRAYS` (SI floats),
    ``alpha``, ``method``, ``regime`` (str, "" where there is no runout; from t_adv/t_mix),
    ``inertial_number`` (nan unless the speed came from the rheology) and ``error`` (str, ""
    for good rows). ``t_mix`` is nan where no finite mixing time exists. The moments at the
    runout (``sigma_moments``, ``skewness``, ...) are computed only with ``moments=True``
    (about 5 ms per unique profile shape and release, then O(n) per row): nan otherwise.
    """
    if method not in METHODS:
        raise EstimateError(f"method {method!r} is not one of {', '.join(METHODS)}")
    n = len(columns)
    col = columns.numeric
    if errors is None:
        errors = row_errors(columns, method)
    good = errors == ""
    out = {name: np.full(n, np.nan) for name in RESULT_ARRAYS + FINITE_TIME_ARRAYS}
    out["inertial_number"] = np.full(n, np.nan)
    out["alpha"] = np.where(columns.profile == "table", np.nan, col["alpha"])
    out["method"] = np.full(n, "", dtype=object)
    out["regime"] = np.full(n, "", dtype=object)
    out["error"] = errors
    h = np.where(columns.profile == "table", np.nan, col["h"])

    # 1. mean speed (and depth, for tables)
    v_mean = col["mean_speed"].copy()
    from_rheology = good & np.isnan(v_mean) & _given(col["incline"])
    if from_rheology.any():
        r = {k: col[k][from_rheology] for k in ("incline", "d", "phi", "I0", "theta0", "theta2")}
        g = np.where(np.isnan(col["g"][from_rheology]), STANDARD_GRAVITY, col["g"][from_rheology])
        v_mean[from_rheology] = rheology.mean_speed(col["h"][from_rheology], r["incline"], r["d"], r["phi"], g,
                                                    r["I0"], r["theta0"], r["theta2"])
        out["inertial_number"][from_rheology] = rheology.inertial_number(r["incline"], r["I0"], r["theta0"],
                                                                         r["theta2"])
    on_table = good & (columns.profile == "table")
    if on_table.any():
        h[on_table], v_mean[on_table] = columns.table.h, columns.table.v_mean
    out["v_mean"] = np.where(good, v_mean, np.nan)

    # 2. diffusivity and dispersion, one model at a time
    for name, model in MODELS.items():
        for rows_are_table in (False, True):
            rows = good & (columns.diffusivity == name) & ((columns.profile == "table") == rows_are_table)
            if not rows.any():
                continue
            use_closed = model.has_closed_form and not rows_are_table and method != "quadrature"
            out["method"][rows] = "closed" if use_closed else "quadrature"
            if rows_are_table:
                _dispersion_on_table(out, rows, name, model, columns)
            else:
                _dispersion_on_power_family(out, rows, name, model, col, h, v_mean, use_closed)

    # 3. the true mixing time 1/lambda_1 (nan: none), then spreading at the runout
    if good.any():
        from . import finite_time

        mu = finite_time.mixing_rates(out, columns, good, h)
        with np.errstate(divide="ignore"):
            out["t_mix"] = np.where(good & (mu > 0.0), h**2 / (out["D0"] * mu), np.nan)
    with_runout = good & _given(col["length"])
    if with_runout.any():
        D0, L, v = out["D0"][with_runout], col["length"][with_runout], out["v_mean"][with_runout]
        t_diff = spreading.diffusion_time(h[with_runout], D0)
        t_adv = spreading.advection_time(L, v)
        out["t_diffusion"][with_runout] = t_diff
        out["t_advection"][with_runout] = t_adv
        out["time_ratio"][with_runout] = t_adv / t_diff
        t_mix = out["t_mix"][with_runout]
        mixing_ratio = np.where(np.isnan(t_mix), 0.0, t_adv / t_mix)  # no mixing time: never mixed
        out["mixing_ratio"][with_runout] = np.where(np.isnan(t_mix), np.nan, mixing_ratio)
        out["regime"][with_runout] = spreading.regime(mixing_ratio, taylor_ratio, marginal_ratio)
        sigma, fwhm = spreading.gaussian_width(out["D_eff"][with_runout], t_adv)
        out["sigma_runout"][with_runout], out["fwhm_runout"][with_runout] = sigma, fwhm
        with_moments = with_runout & _given(out["t_mix"]) & np.isfinite(out["D_eff"])
        if moments and with_moments.any():
            release_z = col.get("release_z", np.full(n, np.nan))
            finite_time.runout_moments(out, columns, with_moments, h, release_z)
    out["h"] = h
    return out


def _dispersion_on_power_family(out, rows, name, model, col, h, v_mean, use_closed):
    alpha, hr, vr = col["alpha"][rows], h[rows], v_mean[rows]
    D_c, beta = model.affine_coefficients(chi=col["chi"][rows], d=col["d"][rows], value=col["D_value"][rows],
                                          base=col["D_base"][rows], K=col["K"][rows])
    D0, c, b = power_family_scale(D_c, beta, hr, vr, alpha)
    if use_closed:
        mean_ratio = power_family_mean_ratio(alpha, c, b)
        enhancement = dispersion.CLOSED_ENHANCEMENT[name](alpha)
    else:
        mean_ratio, J = dispersion.power_family_integrals(alpha, c, b)
        enhancement = J / mean_ratio
    Pe = vr * hr / D0
    D_mean = D0 * mean_ratio
    out["D0"][rows], out["D_mean"][rows], out["Pe"][rows] = D0, D_mean, Pe
    out["enhancement"][rows] = enhancement
    out["D_eff"][rows] = D_mean * (1.0 + enhancement * Pe**2)


def _dispersion_on_table(out, rows, name, model, columns):
    table, col = columns.table, columns.numeric
    if name == "table":
        D_bed, D_mean, shear_part = dispersion.table_integrals(table.z, table.v, D_table=table.D)
        D0 = D_mean  # a measured D may vanish at the bed: its scale is the depth mean (DESIGN.md)
    else:
        D_c, beta = model.affine_coefficients(chi=col["chi"][rows], d=col["d"][rows], value=col["D_value"][rows],
                                              base=col["D_base"][rows], K=col["K"][rows])
        D_bed, D_mean, shear_part = dispersion.table_integrals(table.z, table.v, D_c=D_c, beta=beta)
        D0 = D_bed
    Pe = table.v_mean * table.h / D0
    out["D0"][rows], out["D_mean"][rows], out["Pe"][rows] = D0, D_mean, Pe
    out["enhancement"][rows] = shear_part / (D_mean * Pe**2)
    out["D_eff"][rows] = D_mean + shear_part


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
    # finite time (issue 5): CSV columns after the original contract
    t_mix: float | None = _q("s", "1/λ₁", "true transverse mixing time", "t_mix [s]")
    sigma_moments: float | None = _q("m", "σ(t_adv)", "spread at the runout, moments", "sigma_moments [m]")
    skewness: float | None = _q("", "γ₁", "skewness at the runout (moments)", "skewness")
    # not in the CSV contract
    inertial_number: float | None = _q("", "I", "inertial number")
    grains_deep: float | None = _q("", "h/d", "grains across the depth")
    aspect_ratio: float | None = _q("", "h/ℓ", "depth over runout")
    mixing_ratio: float | None = _q("", "t_adv/t_mix", "mixing ratio (sets the regime)")
    sigma_ratio: float | None = _q("", "σ/√(2𝒟t)", "moments over Taylor")
    mean_shift_moments: float | None = _q("m", "Δx̄", "centre ahead of v̄ t_adv (moments)")
    moment_error: float | None = _q("", "ε_σ", "estimated relative error of σ(t_adv)")
    release: str = _text("release across the depth")
    warnings: tuple[str, ...] = ()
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


def _none_if_nan(x):
    x = float(x)
    return None if np.isnan(x) else x


def estimate(scene: Scene, method: Method = "auto", check: bool = False,
             taylor_ratio: float = spreading.TAYLOR_RATIO,
             marginal_ratio: float = spreading.MARGINAL_RATIO) -> Result:
    """Estimate one scene. Raises :class:`EstimateError` if the scene cannot be estimated
    with ``method`` (e.g. ``closed`` for Hwang–Hogg)."""
    columns = SceneColumns.from_scenes([scene])
    errors = row_errors(columns, method)
    if errors[0]:
        raise EstimateError(errors[0])
    out = run(columns, method, taylor_ratio, marginal_ratio, errors, moments=True)
    value = {k: (v[0] if v.dtype == object else _none_if_nan(v[0])) for k, v in out.items()}

    d, length, h = scene.d, scene.length, value["h"]
    result = Result(
        scenario=scene.name, kind=scene.kind, profile=scene.profile, alpha=value["alpha"],
        diffusivity=scene.diffusivity, method=value["method"], h=h, length=length,
        **{k: value[k] for k in RESULT_ARRAYS}, regime=value["regime"],
        **{k: value[k] for k in FINITE_TIME_ARRAYS}, release=_release_words(scene, h),
        inertial_number=value["inertial_number"],
        grains_deep=None if d is None else h / d,
        aspect_ratio=None if length is None else h / length,
        steps=tuple(_steps(scene, value, method, check)),
    )
    result = _with_warnings(result, scene)
    if check:
        result = _with_check(result, columns)
    return result


def _steps(scene: Scene, value: dict, method: Method, check: bool = False):
    """One line per step for ``--verbose``: what ran, how, and what was skipped and why."""
    if scene.table is not None:
        yield f"mean speed and depth: from the profile table {scene.table.source} (μ(I) rheology skipped)"
    elif scene.mean_speed is not None:
        yield "mean speed: given in the scenario (μ(I) rheology skipped)"
    else:
        inertial = value.get("inertial_number")
        yield ("mean speed: from the μ(I) rheology (paper Eq. 7, 9)"
               + (f", inertial number I = {inertial:.3g}" if inertial is not None else ""))
    where = f"{scene.diffusivity} on the {scene.profile} profile" if scene.table is None else "a measured profile"
    if value["method"] == "closed":
        yield (f"effective dispersivity: closed form (paper Eq. 17) for {where}; "
               + ("quadrature run too, for --check" if check else "quadrature skipped (--method quadrature runs it)"))
    else:
        rule = "Gauss–Legendre on each interval of the table" if scene.table is not None else "tanh-sinh rule"
        closed_exists = scene.table is None and MODELS[scene.diffusivity].has_closed_form
        if method == "quadrature":
            why = "as asked (--method quadrature)" + (
                "" if not closed_exists else "; closed form run too, for --check" if check else "; closed form skipped")
        else:
            why = f"no closed form for {where}"
        yield f"effective dispersivity: quadrature of the single integral ({rule}), {why}"
    if value.get("t_mix") is None:
        yield "mixing time: none (no spectral gap: see the warning)"
    else:
        yield "mixing time 1/λ₁: " + ("closed form π²" if scene.diffusivity == "constant" and scene.table is None
                                      else "first eigenvalue of -d/dz(D d/dz), Ritz method in flux form")
    if scene.length is None:
        yield "time scales, regime, runout width and moments: skipped (no flow.length)"
    else:
        yield "time scales, regime (t_adv/t_mix) and Taylor's runout width: from flow.length"
        if value.get("sigma_moments") is None:
            yield "moments at the runout: skipped (no finite mixing time or infinite 𝒟)"
        else:
            yield "moments at the runout: Aris's method, exact E-function sums (σ) and a Talbot contour (skewness)"


def _with_warnings(result: Result, scene: Scene) -> Result:
    import dataclasses

    notes = list(scene.notes)
    if result.grains_deep is not None and result.grains_deep < MIN_GRAINS_DEEP:
        notes.append(
            f"The layer is only {result.grains_deep:.3g} grains deep. A continuum description of the flow "
            f"and of the diffusivity needs many grains across the depth (at least about {MIN_GRAINS_DEEP:g}); "
            "read the numbers as an order of magnitude."
        )
    if result.aspect_ratio is not None and result.aspect_ratio > MAX_ASPECT_RATIO:
        notes.append(
            f"The layer is not thin compared with the runout (h/ℓ = {result.aspect_ratio:.3g}); Taylor's "
            "theory needs h ≪ ℓ."
        )
    if result.inertial_number is not None:
        low, high = rheology.DENSE_INERTIAL_RANGE
        if not low <= result.inertial_number <= high:
            notes.append(
                f"The inertial number I = {result.inertial_number:.3g} is outside the dense-flow range "
                f"({low:g} to {high:g}) where the μ(I) law is calibrated; the computed speed is doubtful."
            )
        if scene.profile != "bagnold":
            notes.append(
                f"The μ(I) rheology gives a Bagnold profile, but the scenario uses shape = '{scene.profile}'; "
                "the speed comes from the rheology, the profile from the scenario."
            )
    if result.enhancement is not None and np.isinf(result.enhancement):
        notes.append(
            f"𝒟 is infinite. With D ∝ |dv/dz| the diffusivity vanishes at the free surface as s^(α−1), so "
            f"V²/D grows like s^(3−α), which cannot be integrated for α ≥ 4 (here α = {result.alpha:g}). "
            "Tracer near the surface barely mixes across the depth, and Taylor–Aris dispersion does not apply."
        )
    notes += _finite_time_warnings(result)
    return dataclasses.replace(result, warnings=tuple(notes))


def _release_words(scene: Scene, h) -> str:
    if scene.release_z is None:
        return "uniform over the depth"
    if h is not None and scene.release_z >= h:
        return "at the free surface"
    if scene.release_z == 0.0:
        return "at the bed"
    return f"at z₀ = {scene.release_z:.4g} m above the bed"


def _finite_time_warnings(result: Result) -> list[str]:
    notes = []
    if result.t_mix is None and result.D0 is not None:
        notes.append(
            f"No finite mixing time. With D ∝ |dv/dz| and α = {result.alpha:g} > 3 the diffusivity vanishes at "
            "the free surface faster than the square of the distance to it, so in diffusion time the surface "
            "is infinitely far away: the spectrum of transverse mixing has no gap and depth differences decay "
            "slower than any exponential. The regime is reported as pre-asymptotic, and the moment method "
            "(which needs the gap) is not run: t_mix and σ(t_adv) are left empty."
        )
    if result.moment_error is not None and result.moment_error > MOMENT_WARN_ERROR:
        notes.append(
            f"The moment method has converged only to about {result.moment_error:.1g} (relative) for this "
            f"release ({result.release}); read σ(t_adv) and the skewness to that accuracy."
        )
    return notes


def _with_check(result: Result, columns: SceneColumns) -> Result:
    import dataclasses

    closed_ok = row_errors(columns, "closed")[0] == ""
    check = {"closed": None, "quadrature": None}
    for method in ("closed", "quadrature"):
        if method == "closed" and not closed_ok:
            continue
        out = run(columns, method)
        check[method] = {"enhancement": float(out["enhancement"][0]), "D_eff": float(out["D_eff"][0]),
                         "D_mean": float(out["D_mean"][0])}
    if check["closed"] and check["quadrature"]:
        a, b = check["closed"]["D_eff"], check["quadrature"]["D_eff"]
        check["relative_difference"] = 0.0 if a == b else abs(b - a) / abs(a)
    return dataclasses.replace(result, check=check)
