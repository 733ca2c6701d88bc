"""The value rules: what is wrong with each scene of a column, one message per row.

These checks are the one place where values are judged: scenario files (one row, through
:mod:`granudisp.scenario`), batch rows and uncertainty samples alike.
"""

from __future__ import annotations

import numpy as np

from .model import (MAX_ASPECT_RATIO, MIN_GRAINS_DEEP, NUMERIC_FIELDS, PROFILE_SHAPES, RELEASES_SAID, SI_UNITS,
                    TABLE_AGREEMENT, Method, SceneColumns)
from .physics import rheology
from .physics.diffusivity import MODELS

__all__ = ["row_errors", "problems_of", "one_line_errors", "doubtful"]


def _shown(name: str, value: float) -> str:
    """A value as a message shows it: SI float with its unit."""
    unit = SI_UNITS[name]
    return f"{float(value)!r} {unit}".rstrip()


def _given(x):
    return ~np.isnan(x)


class _Rows:
    """The rows being judged and their verdicts so far: a row keeps its first failure, except
    that while ``listing`` is set (a mask of the rows that had failed before), each row lists
    every problem found since, one per field (:meth:`fail`)."""

    def __init__(self, columns: SceneColumns):
        n = len(columns)
        self.columns, self.col = columns, columns.numeric
        self.profile, self.model = columns.profile, columns.diffusivity
        self.is_table = columns.on_table
        self.power = ~self.is_table
        self.errors = np.full(n, "", dtype=object)
        self.failed = np.zeros(n, dtype=bool)  # errors != "", kept as a mask: cheap for a million rows
        self.from_rheology = self.power & ~_given(self.col["mean_speed"]) & _given(self.col["incline"])
        self.listing = None

    def fail(self, mask, message) -> None:
        """Record ``message`` (a str, or a function of the row index) for new failures; while
        :attr:`listing`, also for the rows that failed since, after :data:`PROBLEM_SEPARATOR`,
        unless that field has its problem already (a depth out of range is not also one that
        disagrees with the table)."""
        if self.listing is not None:
            for i in np.flatnonzero(mask & self.failed & ~self.listing):
                text = message(i) if callable(message) else message
                if text.partition(": ")[0] not in [p.partition(": ")[0] for p in problems_of(self.errors[i])]:
                    self.errors[i] += PROBLEM_SEPARATOR + text
        new = np.flatnonzero(mask & ~self.failed)
        self.failed[new] = True
        for i in new:
            self.errors[i] = message(i) if callable(message) else message


#: Between the problems of one row found together (:meth:`_Rows.fail`, :func:`row_errors`):
#: a line break, which no message holds (a message quotes a user's text with repr), so that
#: :func:`problems_of` splits them again ("; " did not do: the incline's message has one);
#: a batch cell writes them joined by "; " (:func:`one_line_errors`).
PROBLEM_SEPARATOR = "\n"


def problems_of(error: str) -> list[str]:
    """The problems of one row's error (:func:`row_errors`), each ``"field: what is wrong (expected ...)"``."""
    return error.split(PROBLEM_SEPARATOR) if error else []


def one_line_errors(errors) -> np.ndarray:
    """The rows' errors as a batch's error cells write them: a row's problems joined by "; "
    (only the failed rows are touched: most rows have none)."""
    errors = np.asarray(errors, dtype=object)
    failed = np.flatnonzero(errors != "")
    if failed.size:
        errors = errors.copy()
        errors[failed] = ["; ".join(problems_of(error)) for error in errors[failed]]
    return errors


def row_errors(columns: SceneColumns, method: Method = "auto") -> np.ndarray:
    """What is wrong with each row, as ``"field: what is wrong (expected ...)"``, or ``""``.

    These checks are the one place where values are judged: scenario files (one row) and
    batch rows alike, in this order: the choices, the values, what each row needs, the
    rheology's inputs, the diffusivity model's, the angles, the release height, and (with
    ``method = "closed"``) whether a closed form exists. A row is judged by the first rule it
    fails, except that the values' ranges, the inputs each row needs and the diffusivity
    model's (independent of one another) are all listed, one per field, joined by
    :data:`PROBLEM_SEPARATOR`.
    """
    r = _Rows(columns)
    _choices(r)
    listing = r.failed.copy()
    for rule in (_values, _needed, _rheology_inputs, _model_inputs):
        # (the rheology's inputs are wanted only where the speed comes from it: not listed beside
        # a speed source that is itself in question, e.g. incline and mass_flow_rate both given)
        r.listing = None if rule is _rheology_inputs else listing
        rule(r)
    r.listing = None
    for rule in (_angles, _release):
        rule(r)
    if method == "closed":
        _closed_form(r)
    return r.errors


def _choices(r: "_Rows") -> None:
    """The profile shape and the model are known ones; a table shape has its table."""
    profile, model, is_table, fail = r.profile, r.model, r.is_table, r.fail
    columns = r.columns
    fail(~columns.profile_is_one_of(PROFILE_SHAPES),
         lambda i: f"flow.profile.shape: {profile[i]!r} is not one of {', '.join(PROFILE_SHAPES)}")
    fail(~columns.model_is_one_of(MODELS),
         lambda i: f"diffusivity.model: {model[i]!r} is not one of {', '.join(MODELS)}")
    fail(is_table & (columns.table is None), "flow.profile.file: shape = 'table' needs a profile table file")


def _values(r: "_Rows") -> None:
    """Each given number is in its range (positive, a fraction, ...)."""
    col, profile, fail = r.col, r.profile, r.fail
    def positive(name, what):
        x = col[name]
        fail(_given(x) & ~((x > 0) & np.isfinite(x)),
             lambda i: f"{NUMERIC_FIELDS[name]}: {_shown(name, x[i])} is not positive (expected {what})")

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
    positive("mass_flow_rate", "a positive throughput")
    positive("width", "a positive width of the flow")
    positive("density", "a positive grain density")
    floor = col["D_floor"]
    fail(_given(floor) & ~((floor >= 0) & np.isfinite(floor)),
         lambda i: f"diffusivity.floor: {_shown('D_floor', floor[i])} is negative (expected a diffusivity >= 0)")
    K = col["K"]
    fail(_given(K) & ~((K >= 0) & np.isfinite(K)),
         lambda i: f"diffusivity.K: {_shown('K', K[i])} is negative (expected a time >= 0)")
    phi = col["phi"]
    fail(_given(phi) & ~((phi > 0) & (phi <= 1)),
         lambda i: f"material.phi: {float(phi[i])!r} is not a solids fraction (expected 0 < phi <= 1, e.g. 0.55)")


def _needed(r: "_Rows") -> None:
    """Depth, exponent and speed where the row needs them; a depth or speed beside a table agrees with it."""
    col, profile, is_table, power, fail = r.col, r.profile, r.is_table, r.power, r.fail
    columns = r.columns
    fail(power & ~_given(col["h"]), "flow.h: missing (expected the depth of the flowing layer, e.g. \"1 m\")")
    fail(power & ~_given(col["alpha"]), "flow.profile.alpha: missing (shape = 'power' needs alpha, e.g. 1.5)")
    speed, incline, throughput = (_given(col[name]) for name in ("mean_speed", "incline", "mass_flow_rate"))
    fail(power & ~speed & ~incline & ~throughput,
         "flow.mean_speed: missing (expected mean_speed, or incline with a [rheology] table, or mass_flow_rate "
         "with flow.width and material.density)")
    fail(speed & incline, "flow.incline: give either mean_speed or incline, not both")
    fail(throughput & (speed | incline), lambda i: "flow.mass_flow_rate: give one speed source, not "
         f"{'mean_speed' if speed[i] else 'incline'} and mass_flow_rate (expected one of mean_speed, incline, "
         "mass_flow_rate)")
    fail(is_table & incline, "flow.incline: not used with a profile table, which gives the speed")
    fail(is_table & throughput, "flow.mass_flow_rate: not used with a profile table, which gives the speed")
    from_throughput = power & throughput
    fail(from_throughput & ~_given(col["width"]),
         "flow.width: missing (flow.mass_flow_rate needs the width of the flow, e.g. \"0.5 m\")")
    fail(from_throughput & ~_given(col["density"]),
         "material.density: missing (flow.mass_flow_rate needs the grain density, e.g. \"2500 kg/m^3\")")
    fail(from_throughput & ~_given(col["phi"]),
         "material.phi: missing (flow.mass_flow_rate needs the solids fraction, e.g. 0.55)")
    if columns.table is not None:  # a depth or speed given beside a table must agree with it (batch rows)
        for name, from_table in (("h", columns.table.h), ("mean_speed", columns.table.v_mean)):
            x = col[name]
            fail(is_table & _given(x) & ~(np.abs(x - from_table) <= TABLE_AGREEMENT * abs(from_table)),
                 lambda i, x=x, from_table=from_table, name=name: f"{NUMERIC_FIELDS[name]}: {float(x[i])!r} (SI) "
                 f"disagrees with the profile table's {from_table!r} by more than {TABLE_AGREEMENT * 100:g} % (expected the table's value, "
                 "or leave the field out)")


def _rheology_inputs(r: "_Rows") -> None:
    """The mu(I) law's constants where the speed comes from it."""
    col, fail = r.col, r.fail
    from_rheology = r.from_rheology
    for name, what in (("I0", "I0"), ("theta0", "theta0"), ("theta2", "theta2")):
        fail(from_rheology & ~_given(col[name]),
             f"rheology.{name}: missing (the mean speed comes from the mu(I) rheology, which needs {what})")
    fail(from_rheology & ~_given(col["phi"]), "material.phi: missing (the mu(I) rheology needs the solids fraction)")
    fail(from_rheology & ~_given(col["d"]), "material.d: missing (the mu(I) rheology needs the grain diameter)")


def _model_inputs(r: "_Rows") -> None:
    """Each diffusivity model's inputs (the registry's ``needs``); a table model has its D column."""
    col, is_table, fail = r.col, r.is_table, r.fail
    columns = r.columns
    for name, rows in columns.rows_of_model.items():
        entry = MODELS.get(name)
        for path in entry.needs if entry is not None else ():  # an unknown model: _choices said so
            attribute = next(a for a, p in NUMERIC_FIELDS.items() if p == path)
            fail(rows & ~_given(col[attribute]), f"{path}: missing (diffusivity model {name} needs it)")
    if columns.table is not None:
        unsheared = np.flatnonzero(columns.table.shear_rate == 0.0)
        if unsheared.size:
            i = int(unsheared[0])
            first, second = columns.table.row_name(i), columns.table.row_name(i + 1)
            fail(is_table & columns.model_is_one_of(["savage-dai"]),
                 f"flow.profile.file: v is the same on table {first} and {second}, so D = chi d^2 |dv/dz| "
                 "vanishes inside the layer (expected a sheared profile, or another diffusivity model)")
    has_D_column = columns.table is not None and columns.table.D is not None
    fail(columns.model_is_one_of(["table"]) & ~(is_table & has_D_column),
         "diffusivity.model: 'table' needs a profile table (shape = 'table') with a D column")


def _angles(r: "_Rows") -> None:
    """The steady-flow range of the mu(I) law."""
    col, fail = r.col, r.fail
    from_rheology = r.from_rheology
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


def _release(r: "_Rows") -> None:
    """The release height (flow.release) lies inside the layer, 0 <= z0 <= h."""
    col, is_table, fail = r.col, r.is_table, r.fail
    columns = r.columns
    if "release_z" in col:
        z0 = col["release_z"]
        depth = np.where(is_table, columns.table.h if columns.table is not None else np.nan, col["h"])
        fail(_given(z0) & ~((z0 >= 0.0) & ((z0 <= depth * (1.0 + 1e-12)) | np.isposinf(z0))),
             lambda i: f"flow.release: z0 = {float(z0[i])!r} m is outside the layer (expected a height above the "
                       f"bed from 0 m to h = {float(depth[i])!r} m, or {RELEASES_SAID})")


def _closed_form(r: "_Rows") -> None:
    """With ``--method closed``: a closed form exists for the row."""
    profile, model, power, fail = r.profile, r.model, r.power, r.fail
    closed = power & r.columns.model_is_one_of([m for m, e in MODELS.items() if e.has_closed_form])
    fail(~closed, lambda i: f"diffusivity.model: no closed form for {model[i]} with a "
                            f"{profile[i]} profile (expected --method auto or quadrature)")
    floor = r.col["D_floor"]
    fail(floor > 0.0, "diffusivity.floor: no closed form for savage-dai with a floor (expected --method auto or "
                      "quadrature)")


def doubtful(h, d, length, inertial_number, D_eff) -> dict[str, np.ndarray]:
    """Where a valid row's numbers are doubtful, by reason (boolean arrays; None or nan = unknown,
    never doubtful): ``shallow`` fewer than :data:`~granudisp.model.MIN_GRAINS_DEEP` grains deep,
    ``thick`` h/length above :data:`~granudisp.model.MAX_ASPECT_RATIO`, ``not_dense`` an
    inertial number outside :data:`~granudisp.physics.rheology.DENSE_INERTIAL_RANGE`,
    ``infinite`` an infinite 𝒟. The one place these rules live: single estimates warn per
    scene, uncertainty counts the samples.

    >>> flags = doubtful(1.0, 0.2, 10.0, None, float("inf"))
    >>> {name: bool(mask) for name, mask in flags.items()}
    {'shallow': True, 'thick': True, 'not_dense': False, 'infinite': True}
    """
    def array(x):
        return np.asarray(np.nan if x is None else x, dtype=float)

    h, d, length, rate, D_eff = (array(x) for x in (h, d, length, inertial_number, D_eff))
    low, high = rheology.DENSE_INERTIAL_RANGE
    # an overflowing ratio is inf, which the comparisons read right (rows with an error have any values)
    with np.errstate(invalid="ignore", divide="ignore", over="ignore"):
        return {"shallow": h / d < MIN_GRAINS_DEEP, "thick": h / length > MAX_ASPECT_RATIO,
                "not_dense": (rate < low) | (rate > high), "infinite": np.isinf(D_eff)}
