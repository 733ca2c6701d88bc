"""Pipeline step beyond Taylor's long-time limit: the true mixing time and Aris's moments at
the runout, over columns of scenes; and the one tracer model of a scene (verify and plotting).

This is the glue between :class:`~granudisp.model.SceneColumns` (scenes in SI units) and the
dimensionless physics in :mod:`~granudisp.physics.mixing`, :mod:`~granudisp.physics.moments`
and :mod:`~granudisp.physics.particles`. A row's layer is described by its *shape*: on the
power family ``(alpha, c, b)`` with ``D/D0 = c + b s^(alpha-1)`` (the same ``c, b`` the
dispersion step uses), on a table the piecewise-linear ``D/D0`` and ``v/v_mean - 1`` at the
table heights. Everything else scales out: ``t_mix = h^2/(D0 mu_1)``, ``tau = t D0/h^2``,
``Pe = v_mean h/D0``, ``sigma = h sigma_X``.

What it costs. The mixing rate is vectorised for constant D (pi^2) and Savage–Dai (a
Chebyshev interpolant), and solved once per unique shape otherwise (~1 ms). The moments need
a spectrum per unique (shape, release) (~5 ms) and then O(n) per row for a uniform release,
O(n^2) for a release at one height, plus the Talbot inversion for the skewness (~0.5 ms a row);
so :func:`granudisp.pipeline.run` computes them only when asked (``moments=True``, which
:func:`granudisp.pipeline.estimate` does).
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from functools import lru_cache

import numpy as np

from .model import SceneColumns, the_one_text
from .physics import finite_volume, mixing, moments as moment_method
from .physics.diffusivity import MODELS, power_family_scale

#: Basis sizes of the moment method on the power family, for a uniform release and for a
#: release at one height: the result uses the larger, the difference between the two is its
#: error estimate (tests/test_moments.py: ~1e-12 at alpha >= 1 once tau >= 0.01).
MOMENT_SIZES = {"uniform": (32, 48), "point": (40, 56)}
#: Polynomial degrees per table interval for the moments, likewise (the DEM table: 3e-12 for a
#: uniform release at degree 4, ~1e-10 for a release at one height at degree 8).
MOMENT_TABLE_DEGREES = {"uniform": (4, 5), "point": (7, 8)}
#: Degrees per element (coarse, fine) of the floored Savage–Dai moments; their difference is the
#: stated moment error (the Ritz values converge exponentially in the degree, mixing.FLOOR_DEGREES).
MOMENT_FLOOR_DEGREES = {"uniform": (8, 12), "point": (10, 14)}
#: What a finite-time solver raises for a row it cannot do: the row gets a note and empty cells.
_REFUSED = (ValueError, ArithmeticError, np.linalg.LinAlgError)
#: The positions of the distribution at the runout that the columns report (x_p05, x_p50, x_p95).
POSITION_PROBABILITIES = (0.05, 0.5, 0.95)


def release_s(release_z: float | None, h: float) -> float | None:
    """The release height as ``s0 = 1 - z0/h`` in [0, 1] (0 the surface, 1 the bed), or None
    for a release uniform over the depth. Clamped: ``z0`` may exceed h by rounding (the loader
    allows 1e-12 relative beyond it), and a surface release is ``z0 = inf``.

    >>> release_s(0.25, 1.0), release_s(None, 1.0), release_s(1.0 + 1e-13, 1.0), release_s(float("inf"), 2.0)
    (0.75, None, 0.0, 0.0)
    """
    if release_z is None:
        return None
    return min(max(1.0 - release_z / h, 0.0), 1.0)


# ------------------------------------------------------------------------------- shapes
def _affine(name, columns, rows):
    return MODELS[name].affine_coefficients(columns.model_parameters(rows))


def power_shapes(columns, rows, h, v_mean):
    """``(alpha, c, b)`` arrays for the power-family rows (boolean mask ``rows``), computed
    exactly as the dispersion step does (:func:`~granudisp.physics.diffusivity.power_family_scale`).
    A diffusivity floor that binds at every depth (:func:`floor_everywhere`) makes D the floor, a
    constant: ``(alpha, phi, 0)``, the power family's constant-D shape, exact on its bases (on the
    floored basis that layer is one element, 7 functions: E(t) came out 2e-3 of its peak off)."""
    from .physics.diffusivity import floor_ratio

    col = columns.numeric
    alpha = col["alpha"][rows]
    c = np.empty(alpha.shape)
    b = np.empty(alpha.shape)
    D0 = np.empty(alpha.shape)
    names = columns.diffusivity[rows]
    if not names.size:  # no rows: no model to ask (the one model of the others may have no power family)
        return alpha, c, b
    # a sweep usually keeps one model: then no sort of the strings (0.14 s per 200,000 rows)
    one = columns.one_model if columns.one_model is not None else the_one_text(names)
    for name in ([one] if one is not None else np.unique(names)):
        sub = np.ones(names.shape, dtype=bool) if one is not None else names == name
        index = np.flatnonzero(rows)[sub]
        mask = np.zeros(rows.shape, dtype=bool)
        mask[index] = True
        D_c, beta = _affine(name, columns, mask)
        D0[sub], c[sub], b[sub] = power_family_scale(D_c, beta, h[mask], v_mean[mask], col["alpha"][mask])
    phi = floor_ratio(col["D_floor"][rows], D0)
    everywhere = floor_everywhere(alpha, phi)
    c[everywhere], b[everywhere] = phi[everywhere], 0.0
    return alpha, c, b


def floor_everywhere(alpha, phi):
    """Where Savage–Dai's floor, ``D/D0 = max(s^(alpha-1), phi)``, binds at every depth: alpha >=
    1 and phi >= 1 (s^(alpha-1) <= 1, its largest value at the bed), so D is the floor."""
    alpha, phi = np.asarray(alpha), np.asarray(phi)
    return (alpha >= 1.0) & (phi >= 1.0)


@dataclass(frozen=True)
class TableShape:
    """A table's layer in s (0 surface, 1 bed): nodes, ``v/v_mean - 1`` at them, and D/D0 at
    the two ends of each interval."""

    s_nodes: tuple
    w_nodes: tuple
    Dt_left: tuple
    Dt_right: tuple


@dataclass(frozen=True)
class FloorShape:
    """Savage–Dai with a floor on the power family: ``D/D0 = max(s^(alpha-1), phi)``,
    ``phi = D_floor/D0`` (the profile of paper Eq. 16)."""

    alpha: float
    phi: float


def table_shape(table, name, D0, D_c=None, beta=None) -> TableShape:
    """The dimensionless shape of a profile table for diffusivity model ``name`` and scale D0."""
    s_nodes = (1.0 - table.z / table.h)[::-1]
    w_nodes = (table.v / table.v_mean - 1.0)[::-1]
    if name == "table":
        Dt = (table.D / D0)[::-1]
        left, right = Dt[:-1], Dt[1:]
    else:
        D_e = (D_c + beta * table.shear_rate)[::-1] / D0  # constant on each interval
        left = right = D_e
    s_nodes, w_nodes, left, right = _split_wide_intervals(s_nodes, w_nodes, left, right)
    as_tuple = lambda x: tuple(float(v) for v in np.asarray(x, dtype=float))  # noqa: E731 (hashable)
    return TableShape(as_tuple(s_nodes), as_tuple(w_nodes), as_tuple(left), as_tuple(right))


#: No interval of a table's shape wider than this (in s): the bases of the moments, the mixing
#: time and the distribution take the table's intervals as their elements (a few polynomial
#: degrees each), so a table of two rows had one element: sigma(t_adv) 7.8e-5 off with an
#: estimate of 0 (degrees 4 and 5 of a symmetric shape give the same odd modes), its positions
#: 0.3 sd off. Splitting changes nothing in the data: v and D are linear on each interval.
TABLE_WIDEST = 0.125


def _split_wide_intervals(s_nodes, w_nodes, left, right):
    """The table's nodes with every interval wider than :data:`TABLE_WIDEST` split evenly, v/v_mean
    - 1 and D/D0 interpolated linearly on it (D's two ends per interval kept apart: a jump at a
    table node stays one)."""
    s_nodes, w_nodes = np.asarray(s_nodes, dtype=float), np.asarray(w_nodes, dtype=float)
    left, right = np.asarray(left, dtype=float), np.asarray(right, dtype=float)
    new_s = mixing.split_wide(s_nodes, TABLE_WIDEST)  # the floored elements' rule; the nodes kept exactly
    if new_s.size == s_nodes.size:
        return s_nodes, w_nodes, left, right
    interval = np.searchsorted(s_nodes, new_s[:-1], side="right") - 1  # the table interval of each new one
    step = (new_s[:-1] - s_nodes[interval]) / np.diff(s_nodes)[interval]  # where it starts in it, 0 .. 1
    new_left = left[interval] + step * (right - left)[interval]
    last = np.append(np.flatnonzero(np.diff(interval)), interval.size - 1)  # each table interval's last one
    new_right = np.append(new_left[1:], 0.0)  # D continuous at a split node, to the bit
    new_right[last] = right  # and each table interval's own right end (a jump at a table node stays)
    return new_s, np.interp(new_s, s_nodes, w_nodes), new_left, new_right


def table_shapes(columns, rows, D0):
    """One :class:`TableShape` per table row (same order as ``np.flatnonzero(rows)``)."""
    col = columns.numeric
    shapes = []
    for i in np.flatnonzero(rows):
        name = columns.diffusivity[i]
        if name == "table":
            shapes.append(table_shape(columns.table, name, D0[i]))
        else:
            mask = np.zeros(rows.shape, dtype=bool)
            mask[i] = True
            D_c, beta = _affine(name, columns, mask)
            shapes.append(table_shape(columns.table, name, D0[i], float(D_c[0]), float(beta[0])))
    return shapes


@lru_cache(maxsize=1024)
def _table_rate(shape: TableShape) -> mixing.MixingRate:
    return mixing.table_mixing(np.array(shape.s_nodes), np.array(shape.Dt_left), np.array(shape.Dt_right))


# ------------------------------------------------------------------------ mixing time
def mixing_rates(out, columns, good, h):
    """``mu_1`` (units of D0/h^2) for every good row, 0.0 where no finite mixing time exists."""
    n = len(columns)
    mu = np.full(n, np.nan)
    power = good & ~columns.on_table
    if power.any():
        from .physics.diffusivity import floor_ratio

        alpha, c, b = power_shapes(columns, power, h, out.v_mean)
        mu[power] = mixing.mixing_rates(alpha, c, b, floor=floor_ratio(columns.numeric["D_floor"][power],
                                                                         out.D0[power]))
    on_table = good & columns.on_table
    if on_table.any():
        mu[on_table] = [_table_rate(shape).mu for shape in table_shapes(columns, on_table, out.D0)]
    return mu


# ----------------------------------------------------------------------------- moments
@lru_cache(maxsize=256)
def power_moment_model(alpha: float, c: float, b: float, release_s, size: int) -> moment_method.MomentModel:
    """The moment hierarchy for a power-family shape (cached)."""
    spectrum = mixing.power_family_spectrum(alpha, c, b, size, k=mixing.moment_map_exponent(alpha, c))
    w = moment_method.speed_deviation(alpha, spectrum.s)
    return moment_method.MomentModel.from_spectrum(spectrum, w, release_s)


@lru_cache(maxsize=256)
def table_moment_model(shape: TableShape, release_s, degree: int) -> moment_method.MomentModel:
    """The moment hierarchy of a table shape (cached); the elements are graded towards the
    release height (``focus``), where the moments have a kink at short times."""
    spectrum = mixing.table_spectrum(np.array(shape.s_nodes), np.array(shape.Dt_left), np.array(shape.Dt_right),
                                     degree, focus=release_s)
    w = np.interp(spectrum.s, shape.s_nodes, shape.w_nodes)
    return moment_method.MomentModel.from_spectrum(spectrum, w, release_s)


def moment_models(shape, release_s):
    """The (coarse, fine) pair of moment models for a shape: tuple ``(alpha, c, b)`` or a
    :class:`TableShape`; ``release_s`` None (uniform) or s0 in [0, 1]. On the power family the
    physics chooses the basis (:func:`~granudisp.physics.moments.power_moment_models`: the
    log-depth basis near alpha = 3, bounded in cost)."""
    kind = "uniform" if release_s is None else "point"
    if isinstance(shape, TableShape):
        return tuple(table_moment_model(shape, release_s, p) for p in MOMENT_TABLE_DEGREES[kind])
    if isinstance(shape, FloorShape):
        return tuple(moment_method.floor_moment_model(shape.alpha, shape.phi, release_s, p)
                     for p in MOMENT_FLOOR_DEGREES[kind])
    return moment_method.power_moment_models(*shape, release_s)


def _release_s_column(release_z, h):
    """``s0 = 1 - z0/h`` per row (nan: uniform), clamped as :func:`release_s` does."""
    with np.errstate(invalid="ignore", divide="ignore"):
        return np.where(np.isnan(release_z), np.nan, np.clip(1.0 - release_z / h, 0.0, 1.0))


def runout_moments(out, columns, rows, h, release_z):
    """Fill ``sigma_moments``, ``skewness``, ``mean_shift_moments``, ``sigma_ratio`` and
    ``moment_error`` at t_adv for the rows (mask) with a runout (Aris's moments, paper Eq. 1 in
    moments, from :mod:`~granudisp.physics.moments`).

    One function per kind of row, the same for one row and for a million, so ``estimate`` and
    ``batch`` give the same digits: a uniform release on the power family goes through
    :func:`~granudisp.physics.moments.uniform_release_moments` (vectorised, a table look-up for
    Savage–Dai and constant D); a release at one height through
    :func:`~granudisp.physics.moments.power_runout_moments` once per unique shape and height;
    a table, or Savage–Dai with a floor, through its moment models (E-function sums for sigma,
    Talbot for the third moment).
    The moments at a finite time exist without a mixing time too (Savage–Dai alpha > 3), so
    those rows are computed as well; their error estimates say how far to trust them. A row
    the solver refuses gets a note and empty moments.
    """
    tau_all = np.full(len(columns), np.nan)
    Pe_all = np.full(len(columns), np.nan)
    with np.errstate(invalid="ignore", divide="ignore"):
        tau_all[rows] = out.t_advection[rows] * out.D0[rows] / h[rows] ** 2
        Pe_all[rows] = out.v_mean[rows] * h[rows] / out.D0[rows]
    s0_all = _release_s_column(release_z, h)
    extreme = rows & ~_usable_scales(tau_all, Pe_all)
    if extreme.any():  # (a row's overflow must not take the others' moments with it: they are computed together)
        out.add_note(np.flatnonzero(extreme), f"the moments at the runout could not be computed ({TOO_EXTREME})")
        rows = rows & ~extreme
    model_rows = rows & (columns.on_table | floor_binds(out, columns, rows))  # their moment models
    power_rows = rows & ~model_rows
    if power_rows.any():
        _power_family_moments(out, columns, power_rows, h, tau_all, Pe_all, s0_all)
    if model_rows.any():
        _model_moments(out, columns, model_rows, h, tau_all, Pe_all, s0_all)
    with np.errstate(invalid="ignore", divide="ignore"):
        out.sigma_ratio[rows] = out.sigma_moments[rows] / out.sigma_runout[rows]


def _power_family_moments(out, columns, rows, h, tau_all, Pe_all, s0_all):
    """The power-family rows: a uniform release vectorised (a table look-up for Savage–Dai and
    constant D), a release at one height once per unique shape and height."""
    alpha, c, b = power_shapes(columns, rows, h, out.v_mean)
    index = np.flatnonzero(rows)
    uniform = np.isnan(s0_all[index])
    if uniform.any():
        i = index[uniform]
        _uniform_moments(out, i, h, alpha[uniform], c[uniform], b[uniform], tau_all[i], Pe_all[i])
    groups: dict = {}
    for j in np.flatnonzero(~uniform):
        key = (float(alpha[j]), float(c[j]), float(b[j]), float(s0_all[index[j]]))
        groups.setdefault(key, []).append(index[j])
    for (a, cc, bb, s0), members in groups.items():
        i = np.array(members)
        if stays_at_surface((a, cc, bb), s0):
            # no spread at all: X = Pe tau w(0), w(0) = 1/alpha (the surface speed's excess)
            zero = np.zeros(i.size)
            _store_moments(out, i, h[i], zero, zero, (zero, zero), h[i] * Pe_all[i] * tau_all[i] / a,
                           exact_zero=True)
            out.add_note(i, _surface_trap_note(a))
            continue
        try:
            r = moment_method.power_runout_moments(a, cc, bb, s0, tau_all[i], Pe_all[i])
        except _REFUSED as problem:
            out.add_note(i, f"the moments at the runout could not be computed ({problem})")
            continue
        variance, third = r.variance.copy(), r.third.copy()
        errors = (_unconverged(r.sigma_error), _unconverged(r.skewness_error))
        mend_by_finite_volumes(finite_volume.power_layer(a, cc, bb), s0, tau_all[i], Pe_all[i], variance, third,
                               errors)
        _store_moments(out, i, h[i], variance, third, errors, h[i] * r.mean)


def _unconverged(error):
    """An error estimate whose check came out not finite (a check basis's variance not positive)
    is infinite, not absent: kept as nan, a maximum over checks dropped it (np.fmax) and the row
    was stated converged (Savage–Dai alpha = 2.7 at the surface, skewness -2e7 "good to 0")."""
    error = np.array(error, dtype=float)
    error[np.isnan(error)] = np.inf
    return error


def mend_by_finite_volumes(layer, s0: float, tau, Pe, variance, third, errors) -> None:
    """Where the moments of a release at one height are stated worse than :data:`MEND_ABOVE`,
    solve them again by finite volumes (:func:`~granudisp.physics.finite_volume.point_release_moments`,
    a Markov-generator discretisation, robust where the patch is much narrower than its offset)
    and keep each of sigma and the skewness from whichever states it better (in place:
    ``variance``, ``third`` and ``errors = (sigma_error, skewness_error)``, arrays over the rows;
    a skewness taken alone is kept as a skewness, its third moment rescaled to the variance kept).
    Measured on Savage–Dai alpha = 2.5 released at the surface, Pe = 2857, against an independent
    fine finite-volume solve: at tau = 0.035 the skewness -0.0718 (error 1e-4, stated 3e-4) where
    the graded elements gave -2.6 (stated 19); at 0.105 -26.72 (0.075, stated 0.22) where they
    gave -26.29 (0.35, stated 0.82). 40-300 ms a row, only on the rows that need it."""
    sigma_error, skewness_error = errors
    for j in np.flatnonzero(~((sigma_error <= MEND_ABOVE) & (skewness_error <= MEND_ABOVE))):
        try:
            with np.errstate(all="ignore"):
                mended = finite_volume.point_release_moments(layer, s0, float(tau[j]), float(Pe[j]))
        except _REFUSED:
            continue
        if not (mended.variance > 0.0 and math.isfinite(mended.third)):
            continue
        skewness = third[j] / variance[j] ** 1.5 if variance[j] > 0.0 else math.nan
        if mended.skewness_error < skewness_error[j] or not math.isfinite(skewness):
            skewness, skewness_error[j] = mended.skewness, mended.skewness_error
        if mended.sigma_error < sigma_error[j] or not variance[j] > 0.0:
            variance[j], sigma_error[j] = mended.variance, mended.sigma_error
        third[j] = skewness * variance[j] ** 1.5


#: The mender runs where either moment is stated worse than this: the finite volumes are good to
#: 1e-5 .. 3e-4 (second order), so below it they hardly ever state better, and running them there
#: (40-300 ms a row) doubled a batch of surface releases for nothing (a second read measured it).
MEND_ABOVE = 1e-4


def _uniform_moments(out, i, h, alpha, c, b, tau, Pe):
    """The uniform-release rows ``i`` (all at once, vectorised); where that is refused, each half
    again, down to single rows, so that only the rows the solver refuses lose their moments (one
    extreme row in a sweep emptied every row's), at a few calls per refused row."""
    try:
        variance, third, error = moment_method.uniform_release_moments(alpha, c, b, tau, Pe)
        error = _unconverged(error)
    except _REFUSED as problem:
        if i.size == 1:
            out.add_note(i, f"the moments at the runout could not be computed ({problem})")
            return
        half = i.size // 2
        for part in (slice(0, half), slice(half, None)):
            _uniform_moments(out, i[part], h, alpha[part], c[part], b[part], tau[part], Pe[part])
        return
    _store_moments(out, i, h[i], variance, third, (error, error), None)  # one estimate for both (tables)


def _model_moments(out, columns, rows, h, tau_all, Pe_all, s0_all):
    """Table rows and floored rows, through their (coarse, fine) moment models once per unique
    shape and release: sigma from the fine model's E-function sums, its error the coarse one's
    difference, the mean and third moment by Talbot (one contour per time)."""
    groups: dict = {}
    for i, shape in row_shapes(out, columns, rows, h).items():
        s0 = None if np.isnan(s0_all[i]) else float(s0_all[i])
        groups.setdefault((shape, s0), []).append(i)
    for (shape, s0), members in groups.items():
        i = np.array(members)
        try:
            coarse, fine = moment_models(shape, s0)
            tau, Pe = tau_all[i], Pe_all[i]
            variance = fine.variance(tau, Pe)
            rough = coarse.variance(tau, Pe)
            mean, third, skewness_error = np.empty(i.size), np.empty(i.size), np.zeros(i.size)
            for j in range(i.size):
                M1, variance_j, third_j = fine.central_moments(tau[j:j + 1], Pe[j])
                mean[j], third[j] = M1[0], third_j[0]
                # the skewness's own error: the coarse basis, and for a release at one height the
                # finer contour (moments steep in time; as power_runout_moments). Without it a floor
                # released at the surface gave -1.15 stated good to 5e-5, where a finite-volume
                # solve gives -0.155 (tests/test_finite_volume.py)
                checks = [coarse.central_moments(tau[j:j + 1], Pe[j])]
                if s0 is not None:
                    checks.append(fine.central_moments(tau[j:j + 1], Pe[j], moment_method.TALBOT_CHECK_POINTS))
                skewness_error[j] = moment_method.check_errors(variance_j, third_j, checks)[1][0]
        except _REFUSED as problem:
            out.add_note(i, f"the moments at the runout could not be computed ({problem})")
            continue
        with np.errstate(invalid="ignore"):
            errors = (_unconverged(np.abs(np.sqrt(rough / variance) - 1.0)), _unconverged(skewness_error))
        if s0 is not None and isinstance(shape, FloorShape):
            mend_by_finite_volumes(finite_volume.floor_layer(shape.alpha, shape.phi), s0, tau, Pe, variance, third,
                                   errors)
        _store_moments(out, i, h[i], variance, third, errors, None if s0 is None else h[i] * mean)


def stays_at_surface(shape, s0) -> bool:
    """A tracer released exactly at the free surface that never leaves it: Savage–Dai without a
    floor (``D/D0 = b s^(alpha-1)``, c = 0) with alpha >= 3. Near the surface D ~ s^beta with
    beta = alpha - 1 >= 2, so the scale function ``int ds/D`` diverges faster than the depth can
    make up: s = 0 is a natural boundary (Feller), which a process started there never leaves
    (for 2 < alpha < 3 it is an entrance boundary: the tracer enters the layer at once). D and
    the axial diffusion vanish there too, so the patch stays a point moving at the surface speed.
    The moments engine, asked anyway, gave noise (variance 2e-16 h^2 with a skewness of -7e6)."""
    if s0 is None or s0 != 0.0 or isinstance(shape, (TableShape, FloorShape)):
        return False
    alpha, c, b = shape
    return c == 0.0 and b > 0.0 and alpha >= 3.0


def surface_speed(alpha: float, v_mean: float) -> float:
    """The power family's speed at the free surface, ``v_mean (1 + w(0))`` (paper Eq. 16)."""
    return float(v_mean) * (1.0 + float(moment_method.speed_deviation(alpha, 0.0)))


def _surface_trap_note(alpha: float) -> str:
    return (f"released exactly at the free surface with D ∝ |dv/dz| and α = {alpha:g} ≥ 3, the tracer never "
            "leaves it (D and its gradient vanish there faster than the tracer could diffuse away: the surface "
            "is a natural boundary), so the patch stays a point moving at the surface speed: σ(t_adv) = 0, "
            "the skewness is undefined, and x_p05 = x_p50 = x_p95 and every arrival time is ℓ/v_surface; a "
            "release any depth below the surface, or a diffusivity floor, spreads")


def _store_moments(out, index, h, variance, third, errors, mean_shift, exact_zero: bool = False):
    """Write the moments of the rows ``index`` (variance in h^2, third central moment in h^3).
    A variance that is not positive and finite (a release at one height far below the basis's
    reach, e.g. t_adv = 1e-12 h^2/D0 at Pe = 4e9, where S2 and m1^2 cancel) leaves the row's
    moments empty with a note, as a solver's refusal does; it was stored as nan and the row said
    only "σ(t_adv) could not be computed here (see the other warnings)", with no other warning.
    ``errors``: (relative error of sigma, absolute error of the skewness), arrays over the rows.
    ``exact_zero``: a variance of exactly 0 is the answer (:func:`stays_at_surface`)."""
    index, variance = np.asarray(index), np.asarray(variance, dtype=float)
    with np.errstate(invalid="ignore"):
        resolved = np.isfinite(variance) & ((variance > 0.0) | (exact_zero & (variance == 0.0)))
    if not resolved.all():
        out.add_note(index[~resolved], "the moments at the runout could not be computed (the solver's variance is "
                                       "not positive: t_adv is below what it resolves for this release)")
        index, h, variance = index[resolved], np.asarray(h)[resolved], variance[resolved]
        third = np.asarray(third)[resolved]
        errors = tuple(np.asarray(e)[resolved] for e in errors)
        mean_shift = None if mean_shift is None else np.asarray(mean_shift)[resolved]
    with np.errstate(invalid="ignore", divide="ignore"):
        out.sigma_moments[index] = h * np.sqrt(variance)
        out.skewness[index] = third / variance**1.5
    out.moment_error[index], out.skewness_error[index] = errors
    if mean_shift is not None:  # a uniform release stays centred on v_mean t
        out.mean_shift_moments[index] = mean_shift


# ------------------------------------------------------------------ distribution, RTD
def runout_distribution(out, columns, rows, h, release_z, warn_error: float):
    """Fill the distribution at t_adv (``x_mean``, ``x_p05``, ``x_p50``, ``x_p95``, measured from
    the release point in the lab frame) and the residence-time curve at the runout station
    (``rtd_*``, ``rtd_tanks``) for the rows (mask), with their error estimates, and note every
    row whose numbers are not good to ``warn_error``.

    From :func:`~granudisp.physics.distribution.concentration` and
    :func:`~granudisp.physics.distribution.residence_time`: ``x = ell + h X`` (X in the frame
    moving with v_mean, in units of h), times ``t = tau h^2/D0``. The distribution's error is the
    estimated error of its three positions (in standard deviations), or the disagreement of its
    variance with Aris's (``sigma_moments``) where that is larger (a cheap, independent check of
    the whole series); ``x_mean`` is the moments' mean where they ran. About 0.1-1 s a row, seconds
    at Pe >~ 1e4 (a layer per unique shape and release, cached).
    """
    shapes = row_shapes(out, columns, rows, h)
    s0_all = _release_s_column(release_z, h)
    for i, shape in shapes.items():
        s0 = None if np.isnan(s0_all[i]) else float(s0_all[i])
        if stays_at_surface(shape, s0):  # a point at the surface speed (see stays_at_surface)
            speed = surface_speed(shape[0], out.v_mean[i])
            arrival = float(out.length[i]) / speed
            out.x_mean[i] = out.x_p05[i] = out.x_p50[i] = out.x_p95[i] = speed * float(out.t_advection[i])
            out.rtd_mean[i] = out.rtd_p05[i] = out.rtd_p50[i] = out.rtd_p95[i] = arrival
            out.rtd_sd[i] = out.distribution_error[i] = out.rtd_error[i] = 0.0
            continue
        try:
            layer = distribution_layer(shape, s0)
        except _REFUSED as problem:
            out.add_note([i], f"the distribution at the runout could not be computed ({problem}): x_mean, "
                              "x_p05..x_p95 and rtd_* are empty")
            continue
        hi, D0 = float(h[i]), float(out.D0[i])
        tau, Pe = _dimensionless(out.t_advection[i], D0, hi, out.v_mean[i])
        if tau is None:
            out.add_note([i], f"the distribution at the runout could not be computed ({TOO_EXTREME}): x_mean, "
                              "x_p05..x_p95 and rtd_* are empty")
            continue
        _fill_positions(out, i, layer, Pe, tau, hi, warn_error)
        _fill_residence_time(out, i, layer, Pe, hi, D0, warn_error)


#: The depth basis an answer stands on must reproduce the moments' spread at t_adv: where its
#: exact variance (``exact_variance`` of the distribution or the residence time, the basis that
#: was used: graded, local or finer ones included) is farther than this (relative, in sigma) from
#: sigma_moments, which the moments' own solvers give, it cannot carry the scene, and those
#: answers are not given. Found: Savage–Dai alpha = 4.5 without a floor, whose Jacobi basis keeps
#: 2 of its 25 functions (its flux form needs the integral of V^2/D, infinite for alpha >= 4):
#: sigma 14 m against the moments' 1.75 km, and a residence time 400 times too narrow, stated
#: good to 5e-4. Elsewhere the two agree to 1e-5 or better, and to 1e-7 for alpha = 4.0 .. 4.1;
#: at 4.2 they are 7e-2 apart. (A first version judged the layer's default basis, which a release
#: at one height leaves for its graded one early: it blanked such scenes 0.02 to 2.5 "off".)
LAYER_AGREEMENT = 1e-2
_DOES_NOT_CARRY = ("the depth basis does not carry this scene: its spread at t_adv is {off:.1g} (relative) "
                   "off the moments' σ(t_adv)")


def spread_gap(h: float, variance: float, sigma: float) -> float:
    """How far (relative) a spread ``sqrt(variance)`` (units of h^2) is from the moments' ``sigma``
    [m]: ``|h sqrt(variance)/sigma - 1|``, 1 for a variance not positive (a series far from
    converged), 0 where ``sigma`` is not a positive number or the variance not known (nan)."""
    if not (np.isfinite(sigma) and sigma > 0.0) or np.isnan(variance):
        return 0.0
    return abs(h * math.sqrt(max(float(variance), 0.0)) / sigma - 1.0)


def basis_disagreement(h: float, exact_variance: float, sigma: float, sigma_error: float) -> float:
    """:func:`spread_gap` of the basis an answer stands on, judged only by moments good to a tenth
    of :data:`LAYER_AGREEMENT` (0 otherwise: a surface release before mixing whose moments say
    3e7 would judge the basis by them)."""
    return spread_gap(h, exact_variance, sigma) if sigma_error <= 0.1 * LAYER_AGREEMENT else 0.0


def _dimensionless(t_advection, D0, h, v_mean):
    """``(tau, Pe) = (t_adv D0/h^2, v_mean h/D0)``, or ``(None, None)`` where either is not a finite
    positive number: valid but extreme inputs (h = 1e-300 m, 1e200 m, a grain of 1e-300 m) overflow
    or underflow there, as Python floats raise and numpy's give inf or 0."""
    t_advection, D0, h, v_mean = (math.nan if x is None else np.float64(x) for x in (t_advection, D0, h, v_mean))
    with np.errstate(all="ignore"):
        tau = t_advection * D0 / h**2
        Pe = v_mean * h / D0
    if not _usable_scales(tau, Pe):
        return None, None
    return float(tau), float(Pe)


#: Why a row with usable inputs has no finite-time answers (:func:`_usable_scales`).
TOO_EXTREME = "t_adv D0/h^2 or v_mean h/D0 is not a finite positive number: the inputs are too extreme"


def _usable_scales(tau, Pe):
    """Where ``tau`` and ``Pe`` (scalars or arrays) are finite positive numbers."""
    with np.errstate(invalid="ignore"):
        return np.isfinite(tau) & np.isfinite(Pe) & (tau > 0.0) & (Pe > 0.0)


def _fill_positions(out, i, layer, Pe, tau, hi, warn_error):
    """Row i's x_mean, x_p05..x_p95 and distribution_error (see :func:`runout_distribution`)."""
    from .physics import distribution

    ell = float(out.length[i])
    try:
        found = distribution.concentration(layer, Pe, tau, at=POSITION_PROBABILITIES)
        x05, x50, x95 = found.quantile(POSITION_PROBABILITIES)
    except _REFUSED as problem:
        out.add_note([i], f"the distribution at the runout could not be computed ({problem}): x_mean and "
                          "x_p05..x_p95 are empty")
        return
    sigma = out.sigma_moments[i]
    # the mean from the moments where they ran (exact; a uniform release stays centred on
    # v_mean t), else the distribution's own
    shift = out.mean_shift_moments[i]
    moments_ran = np.isfinite(sigma)
    out.x_mean[i] = ell + (float(shift) if np.isfinite(shift) else 0.0 if moments_ran else hi * found.mean)
    try:
        check_basis(hi, found.exact_variance, sigma, out.moment_error[i])
    except ValueError as problem:
        out.add_note([i], f"the distribution at the runout could not be computed ({problem}): x_p05..x_p95 are empty")
        return
    # the series' own spread against the moments': a cheap, independent check of the whole series
    error = max(found.quantile_error, spread_gap(hi, found.variance, sigma))
    out.x_p05[i], out.x_p50[i], out.x_p95[i] = ell + hi * x05, ell + hi * x50, ell + hi * x95
    out.distribution_error[i] = error
    if not error <= warn_error:
        out.add_note([i], f"the distribution at the runout ({found.method}) is good only to about {error:.1g} "
                          "(standard deviations, or its spread against the moments'): read x_p05..x_p95 to "
                          "that accuracy")


def _fill_residence_time(out, i, layer, Pe, hi, D0, warn_error):
    """Row i's rtd_* columns and rtd_error (see :func:`runout_distribution`)."""
    from .physics import distribution

    try:
        rtd = distribution.residence_time(layer, Pe, float(out.length[i]) / hi, points=0,
                                          D_eff_ratio=float(out.D_eff[i]) / D0)
    except _REFUSED as problem:
        out.add_note([i], f"the residence-time curve at the runout could not be computed ({problem}): rtd_* are "
                          "empty")
        return
    try:
        check_basis(hi, rtd.exact_variance, out.sigma_moments[i], out.moment_error[i])
    except ValueError as problem:
        out.add_note([i], f"the residence-time curve at the runout could not be computed ({problem}): rtd_* are empty")
        return
    scale = hi**2 / D0
    out.rtd_mean[i], out.rtd_sd[i] = rtd.mean * scale, rtd.sd * scale
    out.rtd_p05[i], out.rtd_p50[i], out.rtd_p95[i] = rtd.p05 * scale, rtd.p50 * scale, rtd.p95 * scale
    out.rtd_tanks[i] = rtd.tanks
    out.rtd_error[i] = rtd.error
    if not rtd.error <= warn_error:
        out.add_note([i], f"the residence-time curve is good only to about {rtd.error:.1g} (of F): read rtd_* to "
                          "that accuracy")


def residence_curve(scene, result, points: int = 400):
    """The residence-time curve of one estimated scene at its runout station, in SI units:
    ``(t [s], E [1/s], F, ResidenceTime)`` (the last dimensionless, as
    :func:`~granudisp.physics.distribution.residence_time` returns it). Raises ValueError
    without a runout length or where the tracer never passes the station."""
    from .physics import distribution

    layer, Pe, _, X_L = scene_layer(scene, result)
    # no Bodenstein number without a finite 𝒟 (None where it overflowed)
    D_eff_ratio = result.D_eff / result.D0 if result.D_eff is not None and np.isfinite(result.D_eff) else None
    rtd = distribution.residence_time(layer, Pe, X_L, points=points, D_eff_ratio=D_eff_ratio)
    check_carried(result, rtd)
    scale = result.h**2 / result.D0
    return rtd.tau * scale, rtd.E / scale, rtd.F, rtd


# ------------------------------------------------------------------- table resolution
@lru_cache(maxsize=64)
def _table_resolution(table_key, name, D_c, beta):
    from .physics.table_modes import table_resolution_error

    z, v, D = table_key
    if name == "table":
        return table_resolution_error(np.array(z), np.array(v), D=np.array(D))
    return table_resolution_error(np.array(z), np.array(v), D_c=D_c, beta=beta)


def table_resolution(columns, rows):
    """Estimated relative error that the table's row spacing puts into 𝒟 and t_mix, per row
    (mask; nan elsewhere and for tables of fewer than 5 rows), from
    :func:`~granudisp.physics.table_modes.table_resolution_error` (cached per model)."""
    error = np.full(len(columns), np.nan)
    table = columns.table
    if table is None or table.z.size < 5:
        return error
    key = (tuple(table.z.tolist()), tuple(table.v.tolist()),
           None if table.D is None else tuple(np.asarray(table.D, dtype=float).tolist()))
    for i in np.flatnonzero(rows):
        name = columns.diffusivity[i]
        if name == "table":
            error[i] = _table_resolution(key, name, None, None)
        else:
            mask = np.zeros(len(columns), dtype=bool)
            mask[i] = True
            D_c, beta = _affine(name, columns, mask)
            error[i] = _table_resolution(key, name, float(D_c[0]), float(beta[0]))
    return error


# ------------------------------------------------------------------------------ tracers
class TracerUnsupported(NotImplementedError):
    """The particle tracker cannot run this scene (the reason is the message)."""


def tracer_model(scene, result):
    """The particle model of a scene, in the units of its D0: ``(TracerModel, shape)`` with
    ``shape`` the power family's ``(alpha, c, b)`` or a :class:`TableShape`. Raises
    :class:`TracerUnsupported` for a table with an affine diffusivity model (D constant on each
    interval, which the tracker, taking D linear between the table heights, does not support).
    Savage–Dai with a floor: :meth:`~granudisp.physics.particles.TracerModel.floored`."""
    from .physics import particles

    shape = scene_shape(scene, result)
    if isinstance(shape, FloorShape):
        return particles.TracerModel.floored(shape.alpha, shape.phi), shape
    columns = SceneColumns.from_scenes([scene])
    good = np.array([True])
    if scene.profile == "table":
        if scene.diffusivity != "table":
            raise TracerUnsupported("a profile table with an affine diffusivity model (D constant on each interval) "
                                "is not supported by the tracker, which takes D linear between the table heights "
                                "(expected model = 'table' with a D column)")
        shape = table_shapes(columns, good, np.array([result.D0]))[0]
        Dt = np.concatenate([[shape.Dt_left[0]], shape.Dt_right])
        return particles.TracerModel.table(shape.s_nodes, shape.w_nodes, Dt), shape
    alpha, c, b = power_shapes(columns, good, np.array([result.h]), np.array([result.v_mean]))
    key = (float(alpha[0]), float(c[0]), float(b[0]))
    return particles.TracerModel.power_family(*key), key


# ------------------------------------------------------------------------- distribution
@lru_cache(maxsize=256)
def _table_layer(shape: TableShape, release_s):
    from .physics import distribution

    return distribution.table_layer(np.array(shape.s_nodes), np.array(shape.w_nodes), np.array(shape.Dt_left),
                                    np.array(shape.Dt_right), release_s)


def distribution_layer(shape, release_s):
    """The :class:`~granudisp.physics.distribution.Layer` of a shape (the power family's
    ``(alpha, c, b)`` or a :class:`TableShape`) and a release (None uniform, or s0 in [0, 1]);
    cached per shape and release."""
    from .physics import distribution

    if isinstance(shape, TableShape):
        return _table_layer(shape, release_s)
    if isinstance(shape, FloorShape):
        return distribution.floor_layer(shape.alpha, shape.phi, release_s)
    return distribution.power_family_layer(*(float(v) for v in shape), release_s)


def floor_binds(out, columns, rows):
    """The power-family rows (mask) whose diffusivity floor binds somewhere in the layer. The
    floor is Savage–Dai's, ``D/D0 = max(s^(alpha-1), phi)``: for alpha <= 1 and phi <= 1 it binds
    nowhere (``s^(alpha-1) >= 1 >= phi``), and those rows are the unfloored shape, exactly; where
    it binds everywhere (:func:`floor_everywhere`) they are the constant-D shape
    (:func:`power_shapes`). Only the rows between take the floored basis."""
    from .physics.diffusivity import floor_ratio

    phi = floor_ratio(columns.numeric["D_floor"], out.D0)
    alpha = columns.numeric["alpha"]
    with np.errstate(invalid="ignore"):
        nowhere = (alpha <= 1.0) & (phi <= 1.0)
        return rows & ~columns.on_table & (phi > 0.0) & ~nowhere & ~floor_everywhere(alpha, phi)


def row_shapes(out, columns, rows, h) -> dict:
    """``{row index: shape}`` for the rows (mask) with a result: ``(alpha, c, b)`` on the power
    family (a :class:`FloorShape` with a diffusivity floor), a :class:`TableShape` on a table
    (the shapes the moments use)."""
    from .physics.diffusivity import floor_ratio

    shapes = {}
    table_rows = rows & columns.on_table
    power_rows = rows & ~table_rows
    if power_rows.any():
        alpha, c, b = power_shapes(columns, power_rows, h, out.v_mean)
        index = np.flatnonzero(power_rows)
        binds = floor_binds(out, columns, power_rows)[index]
        phi = floor_ratio(columns.numeric["D_floor"][index], out.D0[index])
        for i, key, floored, floor in zip(index, zip(alpha.tolist(), c.tolist(), b.tolist()), binds, phi.tolist()):
            shapes[int(i)] = FloorShape(key[0], floor) if floored else key
    if table_rows.any():
        for i, shape in zip(np.flatnonzero(table_rows), table_shapes(columns, table_rows, out.D0)):
            shapes[int(i)] = shape
    return shapes


def scene_shape(scene, result):
    """The shape (:func:`row_shapes`) of one estimated scene."""
    out = _OneRow(v_mean=np.array([result.v_mean]), D0=np.array([result.D0]))
    return row_shapes(out, SceneColumns.from_scenes([scene]), np.array([True]), np.array([result.h]))[0]


def scene_layer(scene, result):
    """The distribution layer of one estimated scene and its dimensionless runout:
    ``(layer, Pe, tau_adv, X_L)`` with ``tau_adv = t_adv D0/h^2`` and ``X_L = length/h``.
    Raises ValueError without a runout length, and where the tracer stays at the surface
    (:func:`stays_at_surface`: a point, no curve to draw)."""
    if result.length is None or result.t_advection is None:
        raise ValueError("no runout length (flow.length)")
    shape, s0 = scene_shape(scene, result), release_s(scene.release_z, result.h)
    if stays_at_surface(shape, s0):
        speed = surface_speed(shape[0], result.v_mean)
        raise ValueError(f"released exactly at the free surface with α = {shape[0]:g} ≥ 3 the tracer never leaves "
                         f"it: the patch is a point at x = {speed * result.t_advection:.4g} m at t_adv and "
                         f"every arrival is at ℓ/v_surface = {result.length / speed:.4g} s, not a curve")
    tau, Pe = _dimensionless(result.t_advection, result.D0, result.h, result.v_mean)
    with np.errstate(all="ignore"):
        X_L = np.float64(result.length) / np.float64(result.h) if tau is not None else math.nan
    if tau is None or not (np.isfinite(X_L) and X_L > 0.0):
        raise ValueError("the inputs are too extreme for the distribution at the runout (t_adv D0/h^2, v_mean h/D0 "
                         "or length/h is not a finite positive number)")
    return distribution_layer(shape, s0), Pe, tau, float(X_L)


def check_carried(result, found) -> None:
    """Raise ValueError where the basis of ``found`` (a distribution or a residence time of the
    scene of ``result``) does not carry the scene (:data:`LAYER_AGREEMENT`)."""
    sigma = np.nan if result.sigma_moments is None else float(result.sigma_moments)
    sigma_error = np.nan if result.moment_error is None else float(result.moment_error)
    check_basis(result.h, found.exact_variance, sigma, sigma_error)


def check_basis(h: float, exact_variance: float, sigma: float, sigma_error: float) -> None:
    """Raise ValueError where a basis of exact variance ``exact_variance`` (units of h^2) does not
    carry a scene whose moments give ``sigma`` [m], good to ``sigma_error`` (:func:`basis_disagreement`)."""
    off = basis_disagreement(h, exact_variance, sigma, sigma_error)
    if off > LAYER_AGREEMENT:
        raise ValueError(_DOES_NOT_CARRY.format(off=off))


@dataclass
class _OneRow:
    v_mean: np.ndarray
    D0: np.ndarray
