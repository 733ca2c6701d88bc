"""Fit a scene's parameters to a tracer measurement: the best value and a 95 % interval.

    granudisp fit scenario.toml data.csv --parameter material.chi

The data (a CSV with ``name [unit]`` headers, :data:`granudisp.display.HEADER`; cells through
:func:`granudisp.units.to_si_many`) is one of three kinds, told by its header:

* ``rtd``: a breakthrough curve at the runout station ``x = flow.length``: ``t [unit]`` and
  ``E [unit]`` (a rate, e.g. ``1/s``) or ``c`` (a relative concentration), any scale;
* ``profile``: a concentration profile along the flow at one time (``--time``): ``x [unit]``
  (measured from the release point) and ``c`` (or ``c [1/m]``), any scale;
* ``sigma``: spreads at stations: ``x [unit]`` and ``sigma [unit]``.

Forward models, all on the project's engine (:func:`granudisp.pipeline.run` for the scales):

* curves: the residence-time curve E(t) at the station
  (:func:`~granudisp.physics.distribution.residence_time`) or the depth-averaged concentration
  cbar(x, t) (:func:`~granudisp.physics.distribution.concentration`), one per evaluation,
  interpolated onto the data's abscissae, times a free amplitude (curves of any scale). The
  amplitude enters linearly and is solved in closed form for every trial parameter
  (variable projection: ``A = <y, m>/<m, m>``), so the optimiser only sees the physical ones;
* spreads: Aris's sigma at ``t = x/v_mean`` (the patch's centre reaching the station), many
  parameter values and all stations in one vectorised :func:`~granudisp.pipeline.run`.

Estimation: ``scipy.optimize.least_squares`` (trust region, bounded) in ``ln(parameter)`` (every
fitted parameter is positive). Interval (95 %), Gaussian noise of unknown size: with one
parameter by profile likelihood, the set where ``RSS(theta) <= RSS_min (1 + F_0.95(1, n - p)/(n -
p))`` (p parameters including the amplitude; exact for a model linear in ln theta); with several,
``ln theta +- t_0.975(n - p) * se`` from the Jacobian covariance ``s^2 (J^T J)^-1``. Warnings: the
interval reaches a search bound (flat likelihood), the best value is at a bound, and the data
barely depend on the parameter (the regime where it does not matter: pure shear before mixing,
where the spread is v(z) t whatever D is, or a Taylor regime where 𝒟 = D̄(1 + f Pe^2) is near its
minimum in D0).

This module is an application (layer 5): no click, no printing; the command is ``cli/fit.py``.
"""

from __future__ import annotations

import dataclasses
import math
from dataclasses import dataclass, field

import numpy as np

from . import csvio, transverse, units
from .display import HEADER
from .model import FIELD_DIMENSIONS, NUMERIC_FIELDS, SI_UNITS, EstimateError, Scene, SceneColumns
from .physics.diffusivity import users_of
from .pipeline import run
from .scenario import rows_with_lines

#: Parameters that can be fitted: schema path -> Scene attribute.
FITTABLE = {path: name for name, path in NUMERIC_FIELDS.items()
            if path in ("material.chi", "diffusivity.value", "diffusivity.K", "diffusivity.floor",
                        "flow.profile.alpha")}
#: Default search range: the scenario's value times or over this factor (a parameter known to
#: within three decades is the least an experiment starts from; narrower with ``path=LOW:HIGH``).
DEFAULT_SPAN = 1e3
#: The profile exponent's default search range (the power family's useful span; alpha > 3 with
#: D ∝ |dv/dz| has no mixing time without a floor, which the engine still handles).
ALPHA_RANGE = (0.05, 3.9)
#: Confidence level of the intervals.
LEVEL = 0.95
#: Below this RMS relative change of the forward model per unit change of ln(parameter) (a
#: factor e), the data barely depend on the parameter: 1 % per factor e is below any tracer
#: measurement's noise.
SENSITIVITY_FLOOR = 0.01
#: A best value within this distance of a bound, in ln(parameter), is "at the bound".
AT_BOUND = 1e-3
#: Basis of the curves' depth problem for a uniform release on the power family (working, check):
#: 16 functions instead of the distribution's 24. Measured on the lab chute (Pe = 4000, before
#: mixing): E(t) within 3.6e-5 of its peak of the 24-function curve, a thirtieth of the series'
#: own tolerance and far below any curve's noise, at half the cost (benchmarks/bench_fit.py).
FIT_BASIS = (16, 24)
#: Tolerance of the residence-time series for fitting, a fraction of F: a tenth of the smallest
#: noise a measured tracer curve has (1e-3 of F). Measured (benchmarks/bench_fit.py, the Pe = 4000
#: lab chute): the fit takes half the time of 1e-5 and gives the same chi and interval to 4 digits.
CURVE_TOL = 1e-4

#: A rate (the unit of E).
RATE = units.Dimension("a rate", "1 / [time]", "1/s", '"1 1/s"')
#: A concentration per length (the unit of a profile's c, if given).
PER_LENGTH = units.Dimension("a concentration per length", "1 / [length]", "1/m", '"1 1/m"')

#: The data kinds and their columns: kind -> (abscissa name, dimension), (ordinate names -> dimension).
KINDS = {
    "rtd": (("t", units.TIME), {"E": RATE, "c": None}),
    "profile": (("x", units.LENGTH), {"c": PER_LENGTH}),
    "sigma": (("x", units.LENGTH), {"sigma": units.LENGTH}),
}


class FitError(ValueError):
    """A fit that cannot run (bad data file, parameter the scene does not use); one line."""


# ------------------------------------------------------------------------------- data
@dataclass(frozen=True)
class Data:
    """Measured data in SI: ``kind`` (rtd, profile, sigma), abscissa ``x`` (t [s] or x [m]),
    ordinate ``y``, their column names and the SI unit of ``y`` ("" when relative)."""

    kind: str
    x: np.ndarray
    y: np.ndarray
    x_name: str
    y_name: str
    y_unit: str
    source: str = "<data>"


def read_data(path_or_text, source: str | None = None) -> Data:
    """Read a data CSV (a path, or its text with ``source`` naming it). The kind follows from the
    header: ``t`` with ``E``/``c`` an RTD curve, ``x`` with ``c`` a profile, ``x`` with ``sigma``
    spreads. Raises :class:`FitError` (one line naming the file and the problem)."""
    if source is None:
        source = str(path_or_text)
        try:
            csvio.check_regular(path_or_text)  # a FIFO or a device: refused before it can block
            with open(path_or_text, newline="", encoding="utf-8-sig") as handle:  # -sig: a leading BOM dropped
                text = handle.read(8 << 20)
        except csvio.CsvError as error:
            raise FitError(f"{source}: {error.message}") from None
        except UnicodeDecodeError as error:
            raise FitError(f"{source}: is not UTF-8 text (byte {error.start}; expected a text file)") from None
        except OSError as error:
            raise FitError(f"{source}: cannot read ({error.strerror or error})") from None
    else:
        text = path_or_text
    kept = rows_with_lines(text)
    lines, rows = [line for line, _ in kept[1:]], [row for _, row in kept]
    if len(rows) < 2:
        raise FitError(f"{source}: no data rows (expected a header such as 't [s],E [1/s]' and rows)")
    header = []
    for cell in rows[0]:
        match = HEADER.match(cell)
        header.append((match["name"], match["unit"]) if match else (cell.strip(), None))
    names = [name for name, _ in header]
    for kind, ((x_name, x_dim), ordinates) in KINDS.items():
        y_name = next((name for name in ordinates if name in names), None)
        if x_name in names and y_name is not None:
            break
    else:
        raise FitError(f"{source}: header {','.join(rows[0])!r} is none of the data kinds (expected 't [s]' with "
                       "'E [1/s]' or 'c' for a breakthrough curve, 'x [m]' with 'c' for a profile at one time, or "
                       "'x [m]' with 'sigma [m]' for spreads at stations)")
    # as batch and the profile tables do, a column the fit cannot read is a mistake; the kind's other
    # columns pass (F of `granudisp rtd --format csv`: that file is fit data as it is)
    known = {x_name, *ordinates, *(("F",) if kind == "rtd" else ())}
    extra = [cell.strip() for cell, name in zip(rows[0], names) if name not in known]
    if extra:
        what = {"rtd": "a breakthrough curve", "profile": "a profile", "sigma": "spreads at stations"}[kind]
        raise FitError(f"{source}: unknown column {extra[0]!r} for {what} (expected {x_name!r} and {y_name!r})")
    y_dim = ordinates[y_name]
    y_unit_text = header[names.index(y_name)][1]
    if y_unit_text is None and y_name != "sigma":  # a curve's scale is fitted: relative values will do
        y_dim = None
    columns = []
    for name, dimension in ((x_name, x_dim), (y_name, y_dim)):
        unit = header[names.index(name)][1]
        if dimension is not None and unit is None:
            raise FitError(f"{source}: column {name!r} has no unit (expected e.g. '{name} [{dimension.si_unit}]')")
        if dimension is None and unit is not None:  # a breakthrough curve's c: relative, any scale
            raise FitError(f"{source}: column {name!r}: is a plain number (no unit), not [{unit}] (expected "
                           f"'{name}' without a unit, or 'E [1/s]' for a flux)")
        index = names.index(name)
        cells = [row[index] if index < len(row) else "" for row in rows[1:]]
        try:
            values, errors = units.to_si_many(cells, dimension, unit)
        except units.UnitError as error:
            raise FitError(f"{source}: column {name!r}: {error}") from None
        if errors:
            i, error = next(iter(errors.items()))
            raise FitError(f"{source}: line {lines[i]}, column {name!r}: {error}")
        columns.append(values)
    x, y = columns
    keep = ~(np.isnan(x) | np.isnan(y))
    x, y = x[keep], y[keep]
    if x.size < 3:
        raise FitError(f"{source}: fewer than 3 complete rows (expected a curve of several points)")
    def row(bad):  # the file's line of the kept value ``bad``
        return lines[int(np.flatnonzero(keep)[bad])]

    if kind == "sigma" and not (np.all(x > 0) and np.all(y > 0)):
        bad = int(np.flatnonzero(~((x > 0) & (y > 0)))[0])
        raise FitError(f"{source}: stations and spreads must be positive (line {row(bad)}: "
                       f"{x_name} = {x[bad]:g}, {y_name} = {y[bad]:g})")
    if kind == "rtd" and not np.all(x >= 0):  # times since the release
        bad = int(np.flatnonzero(~(x >= 0))[0])
        raise FitError(f"{source}: line {row(bad)}: {x_name} = {x[bad]:g} s is before the release (expected times "
                       "since the release, >= 0)")
    if kind != "sigma" and not np.any(y != 0):
        raise FitError(f"{source}: column {y_name!r} is zero in every row (expected a measured curve: a fit to "
                       "no tracer says nothing)")
    order = np.argsort(x, kind="stable")
    return Data(kind, x[order], y[order], x_name, y_name, "" if y_dim is None else y_dim.si_unit, source)


# ------------------------------------------------------------------------- parameters
@dataclass(frozen=True)
class Parameter:
    """A fitted parameter: schema ``path``, Scene ``attribute``, search bounds (SI, positive)."""

    path: str
    attribute: str
    low: float
    high: float

    @property
    def unit(self) -> str:
        return SI_UNITS[self.attribute]


def parse_parameter(spec: str, scene: Scene) -> Parameter:
    """``path`` or ``path=LOW:HIGH`` (bounds with units where the field has one, e.g.
    ``diffusivity.value=1e-8 m^2/s:1e-4 m^2/s``) -> :class:`Parameter`, checked against the scene."""
    path, _, bounds = spec.partition("=")
    path = path.strip()
    if path not in FITTABLE:
        raise FitError(f"--parameter {path!r}: not a fittable parameter (expected one of {', '.join(FITTABLE)})")
    attribute = FITTABLE[path]
    if path == "flow.profile.alpha":
        if scene.profile == "table":
            raise FitError("--parameter flow.profile.alpha: the scenario's profile is a table (expected a power or "
                           "named profile shape)")
    elif scene.diffusivity not in users_of(path):
        raise FitError(f"--parameter {path}: diffusivity model {scene.diffusivity} does not use it (expected "
                       f"diffusivity.model = {' or '.join(users_of(path))})")
    current = getattr(scene, attribute)
    if bounds:
        low_text, sep, high_text = bounds.partition(":")
        if not sep:
            raise FitError(f"--parameter {spec!r}: bounds must be LOW:HIGH")
        try:
            low, high = (_quantity(text, attribute) for text in (low_text, high_text))
        except units.UnitError as error:
            raise FitError(f"--parameter {spec!r}: {error}") from None
    elif path == "flow.profile.alpha":
        low, high = ALPHA_RANGE
    else:
        if current is None or not current > 0:
            raise FitError(f"--parameter {path}: the scenario gives no value to start from (expected it in the "
                           f"scenario, or bounds as {path}=LOW:HIGH)")
        low, high = current / DEFAULT_SPAN, current * DEFAULT_SPAN
    if not 0 < low < high < math.inf:
        raise FitError(f"--parameter {spec!r}: bounds must be positive and LOW < HIGH")
    return Parameter(path, attribute, float(low), float(high))


def _quantity(text: str, attribute: str) -> float:
    dimension = FIELD_DIMENSIONS[attribute]
    text = text.strip()
    if dimension is None:
        return units.parse_quantity(text, None)
    return units.parse_quantity(text, dimension)


def with_values(scene: Scene, parameters, values) -> Scene:
    """The scene with the parameters set to ``values`` (SI); a profile exponent makes the
    profile the power family."""
    changes = {p.attribute: float(v) for p, v in zip(parameters, values)}
    if "alpha" in changes and scene.profile != "power":
        changes["profile"] = "power"
    return dataclasses.replace(scene, **changes)


# ---------------------------------------------------------------------- forward models
def _columns_for(scene: Scene, parameters, values: np.ndarray, lengths: np.ndarray | None = None) -> SceneColumns:
    """Scene columns of ``values`` (m, p) rows, each repeated for every length (m * n rows)."""
    base = SceneColumns.from_scenes([with_values(scene, parameters, values[0])])
    m = values.shape[0]
    n = 1 if lengths is None else lengths.size
    numeric = {name: np.repeat(col, m * n) for name, col in base.numeric.items()}
    for j, p in enumerate(parameters):
        numeric[p.attribute] = np.repeat(values[:, j], n)
    if lengths is not None:
        numeric["length"] = np.tile(lengths, m)
    return SceneColumns(profile=np.repeat(base.profile, m * n), diffusivity=np.repeat(base.diffusivity, m * n),
                        numeric=numeric, table=base.table)


def sigma_model(scene: Scene, parameters, values, stations) -> np.ndarray:
    """Aris's spread sigma(t = x/v_mean) [m] at every station (n,) for every row of parameter
    ``values`` (m, p): an (m, n) array, nan where the engine refuses the scene. One call of
    :func:`~granudisp.pipeline.run` with ``moments=True`` for all m n rows."""
    values = np.atleast_2d(np.asarray(values, dtype=float))
    stations = np.asarray(stations, dtype=float)
    columns = _columns_for(scene, parameters, values, stations)
    out = run(columns, moments=True)
    return out.sigma_moments.reshape(values.shape[0], stations.size)


@dataclass
class _Scales:
    layer: object
    Pe: float
    h: float
    D0: float
    v_mean: float
    D_eff: float


def _scales(scene: Scene, parameters, values) -> _Scales:
    """The engine's scales and distribution layer of the scene at ``values``."""
    columns = _columns_for(scene, parameters, np.atleast_2d(np.asarray(values, dtype=float)))
    out = run(columns)
    if out.error[0]:
        raise EstimateError(out.error[0])
    h = out.h
    shape = transverse.row_shapes(out, columns, np.array([True]), h)[0]
    s0 = transverse.release_s(scene.release_z, float(h[0]))
    from .physics import distribution

    if isinstance(shape, tuple) and s0 is None:  # the power family, a uniform release
        layer = distribution.power_family_layer(*shape, None, sizes=FIT_BASIS, check=False)
        # the one basis the curve stands on (no refinement): refused where it does not carry the
        # scene, as the engine refuses it (Savage–Dai alpha >~ 4.2 without a floor: arrivals 400
        # times too narrow), so the fit leaves such values out (a ValueError: no curve there)
        # (its moments: table look-ups up to alpha = 3, the graded solver beyond)
        transverse.runout_moments(out, columns, np.array([True]), h, np.full(1, np.nan))
        tau = float(out.t_advection[0]) * float(out.D0[0]) / float(h[0]) ** 2
        transverse.check_basis(float(h[0]), distribution.exact_variance(layer, float(out.Pe[0]), tau),
                               float(out.sigma_moments[0]), float(out.moment_error[0]))
    elif isinstance(shape, transverse.FloorShape) and s0 is None:
        # the floored basis without its check basis, as the power family's above, on the finer
        # elements (none wider than 1/4) that the estimate refines to: the fit has no refinement,
        # and a floor near D0 leaves one element over most of the depth on the coarse ones (E(t)
        # off by a third of its peak before mixing at alpha 1.5, phi 0.9). Measured on the lab
        # chute (benchmarks/bench_fit.py, floor section, floors 1e-9 .. 0.96 D0): E(t) within 8e-8
        # of its peak of elements of 1/8 (the coarse basis with its check: up to 3.4e-3), the whole
        # fit 58 s against 54 s
        layer = distribution.floor_layer(shape.alpha, shape.phi, None, check=False,
                                         widest=distribution.FLOOR_FINER_WIDEST)
    else:
        layer = transverse.distribution_layer(shape, s0)
    return _Scales(layer, float(out.Pe[0]), float(h[0]), float(out.D0[0]), float(out.v_mean[0]), float(out.D_eff[0]))


def rtd_model(scene: Scene, parameters, values, times) -> np.ndarray:
    """The residence-time curve E(t) [1/s] at the runout station, at ``times`` [s] (0 before the
    front can reach the station): :func:`station_flux` on the scene's layer."""
    if scene.length is None:
        raise FitError("the scenario has no flow.length: a breakthrough curve is recorded at x = length")
    sc = _scales(scene, parameters, values)
    scale = sc.h**2 / sc.D0
    return station_flux(sc.layer, sc.Pe, scene.length / sc.h, np.asarray(times, dtype=float) / scale) / scale


def station_flux(layer, Pe: float, X_L: float, tau: np.ndarray, tol: float = CURVE_TOL) -> np.ndarray:
    """E(tau) at the station for the fit's tolerance :data:`CURVE_TOL`:
    :func:`granudisp.physics.distribution.station_flux`."""
    from .physics import distribution

    return distribution.station_flux(layer, Pe, X_L, tau, tol=tol)


def profile_model(scene: Scene, parameters, values, positions, time: float) -> np.ndarray:
    """The depth-averaged concentration cbar(x, t) [1/m] of a unit release at ``positions`` [m]
    from the release point, at ``time`` [s] (0 outside the tracer's support; interpolated from
    the distribution's grid of 2048 intervals)."""
    from .physics import distribution

    sc = _scales(scene, parameters, values)
    tau = time * sc.D0 / sc.h**2
    found = distribution.concentration(sc.layer, sc.Pe, tau, points=2048)
    x_lab = sc.v_mean * time + sc.h * found.X
    return np.interp(positions, x_lab, found.density / sc.h, left=0.0, right=0.0)


# ------------------------------------------------------------------------------ result
@dataclass(frozen=True)
class ParameterFit:
    """One fitted parameter: ``value`` and the 95 % interval ``ci_low``..``ci_high`` (SI)."""

    parameter: str
    value: float
    ci_low: float
    ci_high: float
    unit: str
    low: float
    high: float


@dataclass(frozen=True)
class FitResult:
    """The outcome of :func:`fit`: parameters, how the interval was found (``interval_method``),
    ``residual_norm`` (sqrt of the residual sum of squares, in the data's unit),
    ``rms`` (residual_norm/sqrt(n)), ``amplitude`` (the fitted scale of a curve; 1 for spreads),
    ``warnings``, the data and the fitted curve at its abscissae, the fitted scene, its regime."""

    parameters: tuple[ParameterFit, ...]
    interval_method: str
    residual_norm: float
    rms: float
    points: int
    amplitude: float
    data: Data
    fitted: np.ndarray
    scene: Scene
    regime: str
    mixing_ratio: float | None
    evaluations: int
    warnings: tuple[str, ...] = field(default=())


class _Objective:
    """Residuals of the data against the forward model at u = ln(theta), with the amplitude of a
    curve solved in closed form; counts evaluations and caches them."""

    def __init__(self, scene, parameters, data: Data, time: float | None):
        self.scene, self.parameters, self.data, self.time = scene, parameters, data, time
        self.cache: dict[tuple, tuple[np.ndarray, float]] = {}
        self.evaluations = 0
        self.free_amplitude = data.kind != "sigma"

    def model(self, values: np.ndarray) -> np.ndarray:
        """The forward model (m, n) for parameter rows ``values`` (m, p)."""
        d = self.data
        if d.kind == "sigma":
            return sigma_model(self.scene, self.parameters, values, d.x)
        rows = []
        for row in values:
            try:
                if d.kind == "rtd":
                    rows.append(rtd_model(self.scene, self.parameters, row, d.x))
                else:
                    rows.append(profile_model(self.scene, self.parameters, row, d.x, self.time))
            except (ValueError, ArithmeticError, np.linalg.LinAlgError):
                rows.append(np.full(d.x.size, np.nan))
        return np.array(rows)

    def residuals_many(self, U: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Residuals (m, n) and amplitudes (m,) at the rows of ``U`` (ln theta, (m, p))."""
        U = np.atleast_2d(U)
        keys = [tuple(np.round(u, 14)) for u in U]
        todo = [i for i, key in enumerate(keys) if key not in self.cache]
        if todo:
            models = self.model(np.exp(U[todo]))
            self.evaluations += len(todo)
            for i, m in zip(todo, models):
                self.cache[keys[i]] = self._project(m)
        residuals = np.array([self.cache[k][0] for k in keys])
        amplitudes = np.array([self.cache[k][1] for k in keys])
        return residuals, amplitudes

    def _project(self, m: np.ndarray) -> tuple[np.ndarray, float]:
        y = self.data.y
        if not np.all(np.isfinite(m)):
            # a scene the engine refuses: a residual far above any fit, so the optimiser turns back
            return np.full(y.size, 1e3 * (np.abs(y).max() + 1.0)), math.nan
        if not self.free_amplitude:
            return y - m, 1.0
        mm = float(m @ m)
        amplitude = float(y @ m) / mm if mm > 0 else 0.0
        return y - amplitude * m, amplitude

    def __call__(self, u: np.ndarray) -> np.ndarray:
        return self.residuals_many(np.asarray(u, dtype=float)[None, :])[0][0]

    def rss(self, U) -> np.ndarray:
        r, _ = self.residuals_many(np.atleast_2d(U))
        return np.sum(r * r, axis=1)


def fit(scene: Scene, data: Data, parameter_specs, time: float | None = None) -> FitResult:
    """Fit the parameters (schema paths, optionally ``path=LOW:HIGH``) of ``scene`` to ``data``.

    ``time`` [s]: the time of a profile (data kind ``profile``; required there, refused
    otherwise). Returns a :class:`FitResult`. Raises :class:`FitError` for a problem with the
    inputs, :class:`~granudisp.model.EstimateError` when the engine refuses the starting scene.
    """
    from scipy.optimize import least_squares

    specs = list(parameter_specs)
    if not specs:
        raise FitError("no --parameter given (expected e.g. --parameter material.chi)")
    parameters = [parse_parameter(spec, scene) for spec in specs]
    if len({p.path for p in parameters}) < len(parameters):
        raise FitError("a parameter is given twice")
    if data.kind == "profile" and time is None:
        raise FitError(f"{data.source}: a profile (x, c) is taken at one time: give it with --time")
    if data.kind != "profile" and time is not None:
        raise FitError(f"--time: only for a profile (x, c); {data.source} is {data.kind} data")
    if data.kind == "rtd" and scene.length is None:
        raise FitError("the scenario has no flow.length: a breakthrough curve is recorded at x = length")
    floor = scene.D_floor is not None or any(p.attribute == "D_floor" for p in parameters)
    if floor and data.kind != "sigma" and scene.profile == "table":
        raise FitError("with a diffusivity floor on a profile table the engine's distribution and residence-time "
                       "curve take D without the floor, so a curve cannot be fitted (expected spreads at stations, "
                       "x and sigma)")
    objective = _Objective(scene, parameters, data, time)
    lower = np.log([p.low for p in parameters])
    upper = np.log([p.high for p in parameters])
    u0 = _start(objective, scene, parameters, lower, upper)
    if not np.isfinite(objective.residuals_many(u0[None, :])[1][0]):  # the amplitude is nan without a model
        raise FitError(f"the engine gives no {data.kind} model for this scene at the starting values "
                       f"({_why_not(with_values(scene, parameters, np.exp(u0)))})")
    # xtol 1e-5: ln theta to about 1e-5 (far inside any interval); diff_step 1e-3: the engine's
    # curves are good to ~1e-5 of their size, so a finite difference needs a step well above that
    solution = least_squares(objective, u0, bounds=(lower, upper), method="trf", diff_step=1e-3, x_scale=1.0,
                             xtol=1e-5, ftol=1e-8, max_nfev=40 * len(parameters))
    u_best = solution.x
    rss_min = float(objective.rss(u_best)[0])
    n = data.y.size
    p_all = len(parameters) + (1 if objective.free_amplitude else 0)
    dof = max(n - p_all, 1)
    warnings: list[str] = []
    if len(parameters) == 1:
        curvature = float(solution.jac[:, 0] @ solution.jac[:, 0])
        intervals, flat = _profile_interval(objective, u_best[0], lower[0], upper[0], rss_min, dof, curvature)
        intervals = [intervals]
        method = (f"profile likelihood: RSS(θ) ≤ RSS_min (1 + F₀.₉₅(1, {dof})/{dof}), Gaussian noise of unknown size"
                  + (", the amplitude re-fitted at every θ" if objective.free_amplitude else ""))
        flats = [flat]
    else:
        intervals, flats = _jacobian_intervals(objective, u_best, lower, upper, rss_min, dof)
        method = (f"Jacobian covariance s²(JᵀJ)⁻¹ in ln θ, ± t₀.₉₇₅({dof}) standard errors (a linearisation: "
                  "for one parameter at a time the profile likelihood is more exact)")
    fits = []
    for p, u, (lo, hi), flat in zip(parameters, u_best, intervals, flats):
        value = float(math.exp(u))
        low, high = float(math.exp(lo)), float(math.exp(hi))
        fits.append(ParameterFit(p.path, value, low, high, p.unit, p.low, p.high))
        if min(u - math.log(p.low), math.log(p.high) - u) < AT_BOUND:
            warnings.append(f"{p.path} = {value:.4g} is at a bound of its search range [{p.low:.4g}, {p.high:.4g}] "
                            "(the data ask for a value beyond it, or cannot tell: widen the range with "
                            f"--parameter {p.path}=LOW:HIGH)")
        if flat:
            warnings.append(f"{p.path}: the likelihood is flat: its 95 % interval reaches the search range's bound "
                            f"({math.exp(lo):.4g} .. {math.exp(hi):.4g}), so the data cannot identify it")
    residuals, amplitudes = objective.residuals_many(u_best[None, :])
    fitted = data.y - residuals[0]
    best_scene = with_values(scene, parameters, np.exp(u_best))
    regime, mixing_ratio = _regime(best_scene, data)
    warnings += _sensitivity_warnings(solution.jac, parameters, fitted, regime, mixing_ratio)
    norm = math.sqrt(rss_min)
    return FitResult(tuple(fits), method, norm, norm / math.sqrt(n), n, float(amplitudes[0]), data, fitted,
                     best_scene, regime, mixing_ratio, objective.evaluations, tuple(warnings))


def _why_not(scene: Scene) -> str:
    """The engine's own words for a scene whose spread or curve it does not compute."""
    from .pipeline import estimate

    try:
        result = estimate(scene, distribution=False)
    except (ValueError, ArithmeticError) as error:
        return str(error)
    notes = [w for w in result.warnings if "not computed" in w or "could not be computed" in w]
    return " ".join(notes) or "see granudisp estimate"


def _start(objective: _Objective, scene, parameters, lower, upper) -> np.ndarray:
    """The starting point: the scenario's values (clipped into the bounds, the range's geometric
    centre where not given); for spreads with one parameter the best of a vectorised scan of the
    whole range (41 values in ln theta, one engine call), so a far-off start cannot mislead."""
    u0 = []
    for p, lo, hi in zip(parameters, lower, upper):
        current = getattr(scene, p.attribute)
        u = math.log(current) if current is not None and current > 0 else 0.5 * (lo + hi)
        u0.append(min(max(u, lo + 1e-9), hi - 1e-9))
    u0 = np.array(u0)
    if objective.data.kind == "sigma" and len(parameters) == 1:
        grid = np.linspace(lower[0], upper[0], 41)[:, None]
        rss = objective.rss(grid)
        if np.isfinite(rss).any():
            u0 = grid[int(np.nanargmin(rss))].copy()
            u0[0] = min(max(u0[0], lower[0] + 1e-9), upper[0] - 1e-9)
    return u0


def _profile_interval(objective: _Objective, u_best, lower, upper, rss_min, dof, curvature):
    """The profile-likelihood interval in ln theta of one parameter and whether it is open (reaches
    a bound). ``curvature``: J^T J at the best value (from the optimiser's Jacobian), which gives
    the half-width w of a model linear in ln theta; each edge is bracketed from there (steps of
    1.5 w outward) and found by brentq to 2 % of w, so a curve fit spends ~4 evaluations a side."""
    from scipy.optimize import brentq
    from scipy.stats import f as f_dist

    excess_rss = rss_min * float(f_dist.ppf(LEVEL, 1, dof)) / dof
    threshold = rss_min + excess_rss
    w = math.sqrt(excess_rss / curvature) if curvature > 0 else 0.1 * (upper - lower)
    w = min(max(w, 1e-6), upper - lower)

    def excess(u):
        return float(objective.rss(np.array([[u]]))[0]) - threshold

    # an edge is accepted where the RSS is within this of the threshold: for an RSS quadratic in
    # ln theta, 2 % of w in ln theta (brentq's xtol below)
    close = 0.04 * excess_rss
    edges, flat = [], False
    for bound, sign in ((lower, -1.0), (upper, 1.0)):
        # first the edge of the quadratic through the minimum with the curvature measured there,
        # then once more with the curvature of that trial (two evaluations where the RSS is near
        # quadratic, as it is around a well-determined minimum); else bracket and brentq
        edge = _quadratic_edge(excess, u_best, sign * w, bound, excess_rss, close)
        if edge is not None:
            edges.append(edge)
            continue
        inner, step, found = u_best, w, None
        while True:
            trial = u_best + sign * step
            if sign * (trial - bound) >= 0:
                trial = bound
            if excess(trial) > 0:
                found = trial
                break
            inner = trial
            if trial == bound:
                break
            step *= 1.5
        if found is None:
            edges.append(bound)
            flat = True
        else:
            edges.append(brentq(excess, inner, found, xtol=0.02 * w))
    return (edges[0], edges[1]), flat


def _quadratic_edge(excess, u_best, delta, bound, excess_rss, close):
    """The profile interval's edge from at most two evaluations, or None: ``excess`` (RSS minus
    the threshold) at ``u_best + delta``; if not within ``close`` of zero, the curvature of the
    quadratic through the minimum and that point gives a second trial. Trials past ``bound`` or
    an RSS that is not convex there give None (the caller brackets)."""
    for _ in range(2):
        trial = u_best + delta
        if (trial - bound) * delta >= 0.0:
            return None
        value = excess(trial)
        if abs(value) <= close:
            return trial
        rise = value + excess_rss  # RSS(trial) - RSS_min
        if not rise > 0.0:
            return None
        delta *= math.sqrt(excess_rss / rise)
    return None


def _jacobian_intervals(objective: _Objective, u_best, lower, upper, rss_min, dof):
    """``ln theta +- t_0.975(dof) se`` from ``s^2 (J^T J)^-1`` (central differences, step 0.01 in
    ln theta), clipped to the bounds; a singular or open interval is flat."""
    from scipy.stats import t as t_dist

    p = u_best.size
    step = 1e-2
    columns = []
    for j in range(p):
        up, down = u_best.copy(), u_best.copy()
        up[j] = min(u_best[j] + step, upper[j])
        down[j] = max(u_best[j] - step, lower[j])
        r_up, r_down = objective.residuals_many(np.array([up, down]))[0]
        columns.append(-(r_up - r_down) / (up[j] - down[j]))
    J = np.array(columns).T
    s2 = rss_min / dof
    quantile = float(t_dist.ppf(0.5 + LEVEL / 2, dof))
    try:
        covariance = s2 * np.linalg.inv(J.T @ J)
        se = np.sqrt(np.maximum(np.diag(covariance), 0.0))
    except np.linalg.LinAlgError:
        se = np.full(p, np.inf)
    intervals, flats = [], []
    for j in range(p):
        lo, hi = u_best[j] - quantile * se[j], u_best[j] + quantile * se[j]
        flats.append(not (lo > lower[j] and hi < upper[j]))
        intervals.append((max(lo, lower[j]), min(hi, upper[j])))
    return intervals, flats


def _regime(scene: Scene, data: Data):
    """The regime (and t_adv/t_mix) of the fitted scene where the data are taken: at the runout
    for a curve at the station, at the farthest station for spreads, at ``--time`` for a profile
    (through the equivalent length v_mean t)."""
    length = scene.length
    if data.kind == "sigma":
        length = float(data.x.max())
    columns = SceneColumns.from_scenes([dataclasses.replace(scene, length=length)])
    if length is None:
        return "", None
    out = run(columns)
    ratio = out.value("mixing_ratio", 0)
    return out.regime[0], ratio


def _sensitivity_warnings(jacobian, parameters, fitted, regime, mixing_ratio) -> list[str]:
    """Warn where the model barely changes with a parameter: RMS change of the fitted curve per
    unit of ln theta (the optimiser's Jacobian at the best value), relative to the curve's RMS,
    below :data:`SENSITIVITY_FLOOR`."""
    notes = []
    scale = float(np.sqrt(np.mean(fitted**2)))
    if not scale > 0:
        return notes
    for j, p in enumerate(parameters):
        sensitivity = float(np.sqrt(np.mean(jacobian[:, j] ** 2))) / scale
        if sensitivity < SENSITIVITY_FLOOR:
            ratio = "" if mixing_ratio is None else f", t_adv/t_mix = {mixing_ratio:.3g}"
            why = {"pre-asymptotic": "before transverse mixing the spread is the pure shear v(z)·t across the "
                                     "depth, whatever the diffusivity",
                   "taylor": "in the Taylor regime the data follow 𝒟 = D̄(1 + f Pe²), which barely changes with "
                             "this parameter here",
                   "marginal": "between pure shear and Taylor's limit the data barely change with it here"}
            notes.append(f"{p.path}: the data barely depend on it (a factor e changes the curve by "
                         f"{100 * sensitivity:.2g} % of its size): the scene is {regime or 'without a runout'}"
                         f"{ratio}; {why.get(regime, 'the model does not respond to it')}")
    return notes


def curve_csv(result: FitResult) -> str:
    """The data against the fitted curve: ``x [unit],data [unit],fitted [unit],residual [unit]``."""
    d = result.data
    x_unit = "s" if d.kind == "rtd" else "m"
    y_unit = f" [{d.y_unit}]" if d.y_unit else ""
    lines = [f"{d.x_name} [{x_unit}],{d.y_name}{y_unit},fitted{y_unit},residual{y_unit}"]
    lines += [f"{x!r},{y!r},{f!r},{y - f!r}" for x, y, f in zip(d.x.tolist(), d.y.tolist(), result.fitted.tolist())]
    return "\n".join(lines) + "\n"


def parameters_csv(result: FitResult) -> str:
    """``parameter,value,ci_low,ci_high,unit`` (SI), one row per parameter."""
    lines = ["parameter,value,ci_low,ci_high,unit"]
    lines += [f"{p.parameter},{p.value!r},{p.ci_low!r},{p.ci_high!r},{p.unit}" for p in result.parameters]
    return "\n".join(lines) + "\n"


def as_dict(result: FitResult) -> dict:
    """JSON-ready form of a fit (strict JSON: a nan or infinite number is null)."""
    from .display import json_value

    return _strict({
        "data": {"source": result.data.source, "kind": result.data.kind, "points": result.points},
        "parameters": [{"parameter": p.parameter, "value": p.value, "ci_low": p.ci_low, "ci_high": p.ci_high,
                        "unit": p.unit or "1", "search_range": [p.low, p.high]} for p in result.parameters],
        "interval": {"level": LEVEL, "method": result.interval_method},
        "residual_norm": {"value": result.residual_norm, "unit": result.data.y_unit or "1"},
        "rms_residual": {"value": result.rms, "unit": result.data.y_unit or "1"},
        "amplitude": result.amplitude,
        "regime": result.regime,
        "mixing_ratio": result.mixing_ratio,
        "evaluations": result.evaluations,
        "warnings": list(result.warnings),
    }, json_value)


def _strict(data, json_value):
    if isinstance(data, dict):
        return {key: _strict(value, json_value) for key, value in data.items()}
    if isinstance(data, list):
        return [_strict(value, json_value) for value in data]
    return json_value(data) if isinstance(data, float) else data


def plot(result: FitResult, path) -> None:
    """Data and fitted curve to an image file (matplotlib, the plot extra; imported here)."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    d = result.data
    fig, ax = plt.subplots(figsize=(6.4, 4.0))
    ax.plot(d.x, d.y, "o", ms=3, label="data")
    ax.plot(d.x, result.fitted, "-", label="fitted")
    ax.set_xlabel(f"{d.x_name} [{'s' if d.kind == 'rtd' else 'm'}]")
    ax.set_ylabel(f"{d.y_name}" + (f" [{d.y_unit}]" if d.y_unit else ""))
    text = ", ".join(f"{p.parameter} = {p.value:.4g} ({p.ci_low:.3g} .. {p.ci_high:.3g})" for p in result.parameters)
    ax.set_title(text, fontsize=9)
    ax.legend()
    fig.tight_layout()
    fig.savefig(path)
    plt.close(fig)
