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

from dataclasses import dataclass
from functools import lru_cache

import numpy as np

from .model import SceneColumns
from .physics import mixing, moments as moment_method
from .physics.diffusivity import MODELS, power_family_scale

#: Basis sizes of the moment method on the power family, for a uniform release and for a
#: release at one height: the result uses the larger, the difference between the two is its
#: error estimate (tests/test_moments.py: ~1e-12 at alpha >= 1 once tau >= 0.01).
MOMENT_SIZES = {"uniform": (32, 48), "point": (40, 56)}
#: Polynomial degrees per table interval for the moments, likewise (the DEM table: 3e-12 for a
#: uniform release at degree 4, ~1e-10 for a release at one height at degree 8).
MOMENT_TABLE_DEGREES = {"uniform": (4, 5), "point": (7, 8)}


def release_s(release_z: float | None, h: float) -> float | None:
    """The release height as ``s0 = 1 - z0/h`` in [0, 1] (0 the surface, 1 the bed), or None
    for a release uniform over the depth. Clamped: ``z0`` may exceed h by rounding (the loader
    sets a surface release to ``h`` itself and allows 1e-12 relative beyond it).

    >>> release_s(0.25, 1.0), release_s(None, 1.0), release_s(1.0 + 1e-13, 1.0)
    (0.75, None, 0.0)
    """
    if release_z is None:
        return None
    return min(max(1.0 - release_z / h, 0.0), 1.0)


# ------------------------------------------------------------------------------- shapes
def _affine(name, columns, rows):
    return MODELS[name].affine_coefficients(columns.model_parameters(rows))


def power_shapes(columns, rows, h, v_mean):
    """``(alpha, c, b)`` arrays for the power-family rows (boolean mask ``rows``), computed
    exactly as the dispersion step does (:func:`~granudisp.physics.diffusivity.power_family_scale`)."""
    col = columns.numeric
    alpha = col["alpha"][rows]
    c = np.empty(alpha.shape)
    b = np.empty(alpha.shape)
    names = columns.diffusivity[rows]
    for name in np.unique(names):
        sub = names == name
        index = np.flatnonzero(rows)[sub]
        mask = np.zeros(rows.shape, dtype=bool)
        mask[index] = True
        D_c, beta = _affine(name, columns, mask)
        _, c[sub], b[sub] = power_family_scale(D_c, beta, h[mask], v_mean[mask], col["alpha"][mask])
    return alpha, c, b


@dataclass(frozen=True)
class TableShape:
    """A table's layer in s (0 surface, 1 bed): nodes, ``v/v_mean - 1`` at them, and D/D0 at
    the two ends of each interval."""

    s_nodes: tuple
    w_nodes: tuple
    Dt_left: tuple
    Dt_right: tuple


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
    as_tuple = lambda x: tuple(float(v) for v in np.asarray(x, dtype=float))  # noqa: E731 (hashable)
    return TableShape(as_tuple(s_nodes), as_tuple(w_nodes), as_tuple(left), as_tuple(right))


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
    power = good & (columns.profile != "table")
    if power.any():
        alpha, c, b = power_shapes(columns, power, h, out.v_mean)
        mu[power] = mixing.mixing_rates(alpha, c, b)
    on_table = good & (columns.profile == "table")
    if on_table.any():
        mu[on_table] = [_table_rate(shape).mu for shape in table_shapes(columns, on_table, out.D0)]
    return mu


# ----------------------------------------------------------------------------- moments
@lru_cache(maxsize=256)
def power_moment_model(alpha: float, c: float, b: float, release_s, size: int) -> moment_method.MomentModel:
    """The moment hierarchy for a power-family shape (cached)."""
    spectrum = mixing.power_family_spectrum(alpha, c, b, size, k=mixing.moment_map_exponent(alpha, c))
    w = 1.0 / alpha - (1.0 + alpha) / alpha * np.power(spectrum.s, alpha)
    return moment_method.MomentModel.from_spectrum(spectrum, w, release_s)


@lru_cache(maxsize=256)
def table_moment_model(shape: TableShape, release_s, degree: int) -> moment_method.MomentModel:
    spectrum = mixing.table_spectrum(np.array(shape.s_nodes), np.array(shape.Dt_left), np.array(shape.Dt_right),
                                     degree)
    w = np.interp(spectrum.s, shape.s_nodes, shape.w_nodes)
    return moment_method.MomentModel.from_spectrum(spectrum, w, release_s)


def moment_models(shape, release_s):
    """The (coarse, fine) pair of moment models for a shape: tuple ``(alpha, c, b)`` or a
    :class:`TableShape`; ``release_s`` None (uniform) or s0 in [0, 1]."""
    kind = "uniform" if release_s is None else "point"
    if isinstance(shape, TableShape):
        return tuple(table_moment_model(shape, release_s, p) for p in MOMENT_TABLE_DEGREES[kind])
    return tuple(power_moment_model(*shape, release_s, N) for N in MOMENT_SIZES[kind])


def runout_moments(out, columns, rows, h, release_z):
    """Fill ``sigma_moments``, ``skewness``, ``mean_shift_moments``, ``sigma_ratio`` and
    ``moment_error`` for the rows (mask) that have a runout and a finite mixing time."""
    table_rows = rows & (columns.profile == "table")
    power_rows = rows & ~table_rows
    shapes = {}
    if power_rows.any():
        alpha, c, b = power_shapes(columns, power_rows, h, out.v_mean)
        for i, key in zip(np.flatnonzero(power_rows), zip(alpha.tolist(), c.tolist(), b.tolist())):
            shapes[i] = key
    if table_rows.any():
        for i, shape in zip(np.flatnonzero(table_rows), table_shapes(columns, table_rows, out.D0)):
            shapes[i] = shape
    groups: dict = {}
    for i, shape in shapes.items():
        z0 = release_z[i]
        s0 = None if np.isnan(z0) else release_s(float(z0), float(h[i]))
        groups.setdefault((shape, s0), []).append(i)
    for (shape, s0), index in groups.items():
        index = np.array(index)
        coarse, fine = moment_models(shape, s0)
        D0, v = out.D0[index], out.v_mean[index]
        tau = out.t_advection[index] * D0 / h[index] ** 2
        Pe = v * h[index] / D0
        variance = fine.variance(tau, Pe)
        rough = coarse.variance(tau, Pe)
        sigma = h[index] * np.sqrt(variance)
        out.sigma_moments[index] = sigma
        out.moment_error[index] = np.abs(np.sqrt(rough / variance) - 1.0)
        for j, i in enumerate(index):
            M1, var_t, third = fine.central_moments(tau[j:j + 1], Pe[j])
            out.skewness[i] = float(third[0] / var_t[0] ** 1.5)
            if s0 is not None:  # a uniform release stays centred on v_mean t
                out.mean_shift_moments[i] = float(h[i] * M1[0])
    out.sigma_ratio[rows] = out.sigma_moments[rows] / out.sigma_runout[rows]


# ------------------------------------------------------------------------------ tracers
class TracerUnsupported(NotImplementedError):
    """The particle tracker cannot run this scene (the reason is the message)."""


def tracer_model(scene, result):
    """The particle model of a scene, in the units of its D0: ``(TracerModel, shape)`` with
    ``shape`` the power family's ``(alpha, c, b)`` or a :class:`TableShape`. Raises
    :class:`TracerUnsupported` for a table with an affine diffusivity model (D constant on each
    interval, which the tracker, taking D linear between the table heights, does not support)."""
    from .physics import particles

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
