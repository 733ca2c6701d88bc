"""Moments of a depth-uniform release on the power family at the cost of a table look-up.

For a uniform release the moments of :mod:`~granudisp.physics.moments` split into Pe-free
functions of the shape and the time (dimensionless as there: ``tau = t D0/h^2``,
``Pe = v_mean h/D0``, lengths in h)::

    variance      = Pe^2 S2(alpha, tau) + 2 mean(D/D0) tau
    third central = Pe^3 A3(alpha, tau) + Pe B3(alpha, tau)

For the two one-parameter families of the power family (paper Eq. 16), Savage–Dai
``D/D0 = b s^(alpha-1)`` (c = 0) and constant D (b = 0), S2, A3, B3 are tabulated once, by the
graded-mesh solver (:mod:`~granudisp.physics.resolvent`), as 2-D Chebyshev series in
(a shape variable, ``x = ln theta``) with ``theta = mu_1 tau`` the time in mixing times, on
pieces; each is divided first by ``theta^2/(1 + theta)`` (S2, B3) or ``theta^3/(1 + theta^2)``
(A3), which carry the short-time powers and the long-time growth, so what is tabulated is
smooth and of order one. Beyond ``theta = THETA_LONG`` (40 mixing times: the transients are
e^-40) the long-time laws ``S2 = 2 J tau + S2c`` and likewise ``A tau + A3c``, ``B tau + B3c``
hold, with J, A, B in closed form and the constants tabulated in alpha. Below ``THETA_SHORT``
and outside the tabulated alpha, rows go to the direct solver.

A scale ``b != 1`` (Savage–Dai) or ``c != 1`` (constant D) is exact by a change of time:
``D -> k D`` gives the moments at ``(k tau, Pe/k)``.
"""

from __future__ import annotations

import math
from functools import cache

import numpy as np

#: Time pieces in x = ln(theta), theta = mu_1 tau: edges, and Chebyshev degree per piece.
THETA_SHORT = 1e-5
THETA_LONG = 40.0
X_EDGES = (math.log(THETA_SHORT), -6.0, -2.5, 0.5, math.log(THETA_LONG))
X_DEGREE = 28
#: Shape pieces: Savage–Dai in ``a = (3 - alpha)^(2/3)`` (the alpha -> 3 limit is a series in
#: it, as for mu_1 in :mod:`~granudisp.physics.mixing`), constant D in ``ln alpha``. The
#: Savage–Dai pieces shrink towards a = 0 (alpha = 3), where the moments are not analytic in a:
#: one piece over [0, 0.35] left 1e-7 to 2e-6 in its last Chebyshev coefficients.
#: Savage–Dai rows above 2.999 go to the direct solver: the table's last piece meets it to
#: ~1e-9 up to there, 3e-8 at 2.9999 and 3e-7 at alpha = 3 (non-analytic end point).
ALPHA_RANGE = {"savage-dai": (0.05, 2.999), "constant": (0.05, 4.0)}
SHAPE_EDGES = {"savage-dai": (0.0, 0.04, 0.15, 0.35, 0.9, 1.5, (3.0 - 0.05) ** (2.0 / 3.0)),
               "constant": (math.log(0.05), math.log(0.3), math.log(1.5), math.log(4.0))}
SHAPE_DEGREE = 24
#: File of the stored tables (built by :func:`build_tables`, ``python -m
#: granudisp.physics.uniform_moments``), package data.
TABLE_FILE = "uniform_moments.npz"


def shape_variable(family: str, alpha):
    alpha = np.asarray(alpha, dtype=float)
    if family == "savage-dai":
        return np.power(np.maximum(3.0 - alpha, 0.0), 2.0 / 3.0)
    return np.log(alpha)


def alpha_of(family: str, variable):
    if family == "savage-dai":
        return 3.0 - np.power(variable, 1.5)
    return np.exp(variable)


def mixing_rate(family: str, alpha):
    """mu_1 (units D0/h^2) of the unit-scale family: Savage–Dai interpolant, or pi^2."""
    from .mixing import savage_dai_mixing

    if family == "savage-dai":
        return savage_dai_mixing(alpha)
    return np.full(np.shape(alpha), math.pi**2)


# ----------------------------------------------------------------- closed-form long times
def _monomial_integral(*factors):
    """int_0^1 of a product of sums of monomials (each a list of (coefficient, exponent) arrays)."""
    terms = [(1.0, 0.0)]
    for factor in factors:
        terms = [(c1 * c2, e1 + e2) for c1, e1 in terms for c2, e2 in factor]
    return sum(c / (e + 1.0) for c, e in terms)


def long_time_rates(family: str, alpha):
    """``(mean_D, J, A, B)`` of the unit-scale family: the variance grows as ``2 (mean_D + Pe^2 J)
    tau`` and the third central moment as ``(Pe^3 A + Pe B) tau``, with ``J = <w chi>``,
    ``A = 6 <w chi^2>``, ``B = 12 <Dt chi>`` and ``-(Dt chi')' = w`` (mean-free chi), in closed
    form: ``Dt chi' = -(s - s^(1+alpha))/alpha``."""
    a = np.asarray(alpha, dtype=float)
    w = [(1.0 / a, 0.0), (-(1.0 + a) / a, a)]
    if family == "savage-dai":  # chi' = -(s^(2-a) - s^2)/a
        chi = [(-1.0 / (a * (3.0 - a)), 3.0 - a), (1.0 / (3.0 * a), 3.0)]
        D = [(1.0, a - 1.0)]
        mean_D = 1.0 / a
    else:  # chi' = -(s - s^(1+a))/a
        chi = [(-1.0 / (2.0 * a), 2.0), (1.0 / (a * (2.0 + a)), 2.0 + a)]
        D = [(1.0, 0.0)]
        mean_D = np.ones_like(a)
    chi = chi + [(-_monomial_integral(chi), 0.0)]
    return mean_D, _monomial_integral(w, chi), 6.0 * _monomial_integral(w, chi, chi), 12.0 * _monomial_integral(D, chi)


def _normalisers(theta):
    return theta**2 / (1.0 + theta), theta**3 / (1.0 + theta**2)


def _b3_weight(family, alpha):
    """B3 of Savage–Dai grows like 1/alpha^2 as alpha -> 0 (mean(D) w ~ (1 - alpha)/(2 alpha^2)),
    a pole just beyond the table's last piece: alpha^2 B3 is what is tabulated."""
    alpha = np.asarray(alpha, dtype=float)
    return alpha**2 if family == "savage-dai" else np.ones_like(alpha)


# ------------------------------------------------------------------------ building
def _chebyshev_nodes(n):
    return np.cos(np.pi * (np.arange(n) + 0.5) / n)


def _direct_parts(family, alpha, tau):
    """S2, A3, B3 from the fine graded-mesh model of the unit-scale family."""
    from .moments import power_third_moment_models

    c, b = (0.0, 1.0) if family == "savage-dai" else (1.0, 0.0)
    fine = power_third_moment_models(float(alpha), c, b, None)[1]
    _, S2, _, A3, B3 = fine.central_parts(tau)
    return S2, A3, B3


def _build_column(family, alpha):
    """For one alpha: normalised S2, A3, B3 at the Chebyshev nodes of every time piece, and the
    long-time constants (from theta = THETA_LONG)."""
    mu = float(mixing_rate(family, np.array([alpha]))[0])
    nodes = _chebyshev_nodes(X_DEGREE + 1)
    x = np.concatenate([lo + (hi - lo) * (nodes + 1.0) / 2.0 for lo, hi in zip(X_EDGES[:-1], X_EDGES[1:])])
    theta = np.append(np.exp(x), THETA_LONG)
    S2, A3, B3 = _direct_parts(family, alpha, theta / mu)
    N2, N3 = _normalisers(theta)
    _, J, A, B = long_time_rates(family, alpha)
    tau_long = THETA_LONG / mu
    weight = float(_b3_weight(family, alpha))
    constants = np.array([S2[-1] - 2.0 * J * tau_long, A3[-1] - A * tau_long, weight * (B3[-1] - B * tau_long)])
    values = np.stack([S2[:-1] / N2[:-1], A3[:-1] / N3[:-1], weight * B3[:-1] / N2[:-1]])  # (3, pieces*(deg+1))
    return values.reshape(3, len(X_EDGES) - 1, X_DEGREE + 1), constants


def build_tables(family: str, workers: int = 2, edges=None):
    """Chebyshev coefficients for ``family``: ``table`` (3, shape pieces, time pieces, SHAPE_DEGREE+1,
    X_DEGREE+1) and ``constants`` (3, shape pieces, SHAPE_DEGREE+1), on ``edges`` (default
    :data:`SHAPE_EDGES`). Minutes of work (every node
    is a graded-mesh solve): run once by ``python -m granudisp.physics.uniform_moments``."""
    from concurrent.futures import ProcessPoolExecutor

    edges = SHAPE_EDGES[family] if edges is None else edges
    nodes = _chebyshev_nodes(SHAPE_DEGREE + 1)
    variables = [lo + (hi - lo) * (nodes + 1.0) / 2.0 for lo, hi in zip(edges[:-1], edges[1:])]
    alphas = [float(a) for v in variables for a in alpha_of(family, v)]
    with ProcessPoolExecutor(workers) as pool:
        columns = list(pool.map(_build_column, [family] * len(alphas), alphas))
    values = np.array([c[0] for c in columns]).reshape(len(edges) - 1, SHAPE_DEGREE + 1, 3, len(X_EDGES) - 1,
                                                       X_DEGREE + 1)
    constants = np.array([c[1] for c in columns]).reshape(len(edges) - 1, SHAPE_DEGREE + 1, 3)
    C = np.polynomial.chebyshev
    V_shape = C.chebvander(nodes, SHAPE_DEGREE)
    V_time = C.chebvander(_chebyshev_nodes(X_DEGREE + 1), X_DEGREE)
    # values[piece, i_shape, f, time piece, j_time] = sum_kl coef[f, piece, tp, k, l] T_k(u_i) T_l(v_j)
    inv_shape, inv_time = np.linalg.inv(V_shape), np.linalg.inv(V_time)
    table = np.einsum("ki,pifqj,lj->fpqkl", inv_shape, values, inv_time)
    const = np.einsum("ki,pif->fpk", inv_shape, constants)
    return table, const


@cache
def tables(family: str):
    """The stored tables (package data), or built now if the file is missing (minutes)."""
    from importlib import resources

    try:
        with resources.files("granudisp.physics").joinpath("data", TABLE_FILE).open("rb") as handle:
            data = np.load(handle)
            return data[f"{family}_table"], data[f"{family}_constants"]
    except FileNotFoundError:
        return build_tables(family)


# ---------------------------------------------------------------------- evaluation
def _piece(value, edges):
    """Index of the piece of ``edges`` holding each value, and the local variable in [-1, 1]."""
    edges = np.asarray(edges)
    k = np.clip(np.searchsorted(edges, value, side="right") - 1, 0, len(edges) - 2)
    lo, hi = edges[k], edges[k + 1]
    return k, (2.0 * value - lo - hi) / (hi - lo)


def _chebyshev_rows(u, degree):
    """T_0..T_degree at each u, (len(u), degree + 1), by the recurrence."""
    return _chebyshev_columns(u, degree).T


def _chebyshev_columns(u, degree):
    """T_0..T_degree at each u, (degree + 1, len(u)), by the recurrence: each T_k one
    contiguous array (built and read a whole polynomial at a time, 3-4x faster than by rows)."""
    u = np.asarray(u, dtype=float)
    T = np.empty((degree + 1, u.size))
    T[0] = 1.0
    if degree:
        T[1] = u
    two_u = 2.0 * u
    for k in range(2, degree + 1):
        T[k] = two_u * T[k - 1] - T[k - 2]
    return T


def _chebyshev_sum(coefficients, T, pick=None):
    """sum_l coefficients[l] T[l], highest degree first (the small terms added first), each
    row's own arithmetic whatever the number of rows (elementwise operations only): the
    coefficients are ``(degree + 1, k)``, of row r ``coefficients[:, pick[r]]`` (one shape,
    k = 1: the same numbers, as scalars; ``pick`` None: row r its own column)."""
    total = np.zeros(T.shape[1])
    for l in range(T.shape[0] - 1, -1, -1):
        c = coefficients[l]
        if pick is not None:
            c = c[0] if c.size == 1 else c[pick]
        total += c * T[l]
    return total


def _distinct(values):
    """``(distinct, index)`` with ``values == distinct[index]`` when a sample of the first 64
    repeats a value (a sweep over a few shapes); else ``(values, None)``, each value its own
    (alpha varying continuously, where sorting and indexing would cost more than they save)."""
    values = np.asarray(values)
    sample = values[:64]
    if values.size > sample.size and np.unique(sample).size == sample.size:
        return values, None
    distinct, index = np.unique(values, return_inverse=True)
    return distinct, index.reshape(values.shape)


def _of_rows(per_shape, index, rows=slice(None)):
    """``per_shape`` (last axis over the distinct shapes) at ``rows`` of the rows: through
    ``index`` (:func:`_distinct`), or directly where each row is its own shape (``index`` None)."""
    return per_shape[..., rows] if index is None else per_shape[..., index[rows]]


def tabulated_parts(family: str, alpha, tau):
    """``(S2, A3, B3)`` of the unit-scale family at rows (alpha, tau) inside the table
    (``THETA_SHORT <= mu_1 tau``, alpha in :data:`ALPHA_RANGE`); row by row the same arithmetic
    whatever the number of rows or their order (einsum loops and elementwise sums, no BLAS blocking).

    What depends on alpha alone (mu_1, the shape's Chebyshev row, its contraction with each
    coefficient block, the long-time rates) is computed once per distinct alpha: a sweep
    usually repeats a few shapes and varies the rest. Each row still gets the arithmetic it
    would get alone (elementwise or row-wise operations, then an index)."""
    table, constants = tables(family)
    alpha = np.asarray(alpha, dtype=float)
    tau = np.asarray(tau, dtype=float)
    shapes, shape_of = _distinct(alpha)
    theta = _of_rows(mixing_rate(family, shapes), shape_of) * tau
    shape_piece, u = _piece(shape_variable(family, shapes), SHAPE_EDGES[family])
    Tu = _chebyshev_rows(u, SHAPE_DEGREE)  # one row per shape
    out = np.empty((3, alpha.size))
    long = theta >= THETA_LONG
    if long.any():
        # the shapes of the long rows only, and each long row's place among them
        wanted, place = (long, None) if shape_of is None else np.unique(shape_of[long], return_inverse=True)
        _, J, A, B = long_time_rates(family, shapes[wanted])
        c = np.einsum("rk,frk->fr", Tu[wanted], constants[:, shape_piece[wanted], :])
        c[2] /= _b3_weight(family, shapes[wanted])
        out[:, long] = _of_rows(np.stack([2.0 * J, A, B]), place) * tau[long] + _of_rows(c, place)
    inside = ~long
    if inside.any():
        time_piece, v = _piece(np.log(theta[inside]), X_EDGES)
        shape_inside = np.flatnonzero(inside) if shape_of is None else shape_of[inside]
        n_time = len(X_EDGES) - 1
        key = shape_piece[shape_inside] * n_time + time_piece
        # the rows sorted by coefficient block (shape piece, time piece), so that each block's
        # rows are one slice of the Chebyshev polynomials: no gathers of them
        order = np.argsort(key, kind="stable")
        key, shape_sorted = key[order], shape_inside[order]
        Tv = _chebyshev_columns(v[order], X_DEGREE)
        f = np.empty((3, order.size))
        keys, starts = np.unique(key, return_index=True)
        for k, start, stop in zip(keys.tolist(), starts.tolist(), [*starts[1:].tolist(), order.size]):
            rows = slice(start, stop)
            here, local = _distinct(shape_sorted[rows])
            for i in range(3):
                block = table[i, k // n_time, k % n_time]
                partial = np.einsum("rk,kl->rl", Tu[here], block)  # 25 x 29 once per shape
                f[i, rows] = _chebyshev_sum(partial.T, Tv[:, rows], local)
        f[:, order] = f.copy()  # back to the rows' own order
        N2, N3 = _normalisers(theta[inside])
        out[:, inside] = f * np.stack([N2, N3, N2 / _b3_weight(family, shapes)[shape_inside]])
    return out


def uniform_release_moments(alpha, c, b, tau, Pe):
    """Variance and third central moment of the depth-averaged concentration for a release
    uniform over the depth, with an error estimate, for many rows at once.

    ``variance = Pe^2 S2 + 2 mean(D/D0) tau`` and ``third = Pe^3 A3 + Pe B3`` (units h^2, h^3;
    skewness ``third / variance^1.5``), with S2, A3, B3 the Pe-free parts of the Aris moments
    (:mod:`~granudisp.physics.moments`) for the power family ``D/D0 = c + b s^(alpha-1)``, speed
    ``w = v/v_mean - 1`` of paper Eq. 16; ``tau = t D0/h^2``, ``Pe = v_mean h/D0``.

    Parameters (arrays, broadcast together): ``alpha`` profile exponent; ``c, b`` the shape
    (Savage–Dai c = 0, constant D b = 0 are tabulated; anything else is solved directly, per row);
    ``tau`` > 0; ``Pe`` >= 0. Returns ``(variance, third, error)``, ``error`` the estimated
    relative error of sigma and absolute error of the skewness (the larger): the table's measured
    agreement with the direct solver (:data:`TABLE_ERROR`) and, for rows solved directly, the
    solver's own coarse/fine difference. Valid where a mixing time exists (Savage–Dai
    alpha <= 3). Rows outside the table (Savage–Dai alpha < 0.05, constant D alpha outside
    [0.05, 4], ``mu_1 tau < 1e-5``, other shapes) use
    :func:`~granudisp.physics.moments.power_runout_moments` one by one (milliseconds each).

    >>> v, t3, e = uniform_release_moments([1.0], [0.0], [1.0], [1e3], [10.0])
    >>> bool(abs(v[0] / (2e3 * (1.0 + 100.0 / 30.0)) - 1.0) < 1e-3)  # Taylor: D_eff = D0 (1 + Pe^2/30)
    True

    Reference: Aris (1956), Proc. R. Soc. A 235:67; the table and its accuracy:
    benchmarks/results/moments.md.
    """
    alpha, c, b, tau, Pe = (np.asarray(v, dtype=float) for v in np.broadcast_arrays(alpha, c, b, tau, Pe))
    shape = alpha.shape
    alpha, c, b, tau, Pe = (v.ravel() for v in (alpha, c, b, tau, Pe))
    variance = np.full(alpha.size, np.nan)
    third = np.full(alpha.size, np.nan)
    error = np.full(alpha.size, np.nan)
    done = np.zeros(alpha.size, dtype=bool)
    shapes, shape_of = _distinct(alpha)  # alpha-only parts once per shape
    for family, scale, rows in (("savage-dai", b, (c == 0.0) & (b > 0.0)), ("constant", c, (b == 0.0) & (c > 0.0))):
        lo, hi = ALPHA_RANGE[family]
        rows = rows & (alpha >= lo) & (alpha <= hi) & (tau > 0.0)
        # D -> k D: the unit-scale moments at (k tau, Pe/k)
        t, P = scale * tau, Pe / np.where(scale > 0.0, scale, 1.0)
        rows &= _of_rows(mixing_rate(family, shapes), shape_of) * t >= THETA_SHORT
        if not rows.any():
            continue
        S2, A3, B3 = tabulated_parts(family, alpha[rows], t[rows])
        if shape_of is None:
            mean_D = long_time_rates(family, alpha[rows])[0]
        else:  # the rates of the shapes inside the table only (they diverge outside)
            used = np.unique(shape_of[rows])
            mean_D = np.empty(shapes.size)
            mean_D[used] = long_time_rates(family, shapes[used])[0]
            mean_D = mean_D[shape_of[rows]]
        variance[rows] = P[rows] ** 2 * S2 + 2.0 * mean_D * t[rows]
        third[rows] = P[rows] ** 3 * A3 + P[rows] * B3
        error[rows] = TABLE_ERROR[family]
        done |= rows
    from .moments import power_runout_moments

    for i in np.flatnonzero(~done & np.isfinite(alpha) & (tau > 0.0)):
        r = power_runout_moments(alpha[i], c[i], b[i], None, [tau[i]], Pe[i])
        variance[i], third[i] = r.variance[0], r.third[0]
        error[i] = max(r.sigma_error[0], r.skewness_error[0])
    return variance.reshape(shape), third.reshape(shape), error.reshape(shape)


#: Largest difference of the table from the direct solver found by benchmarks/bench_moments.py
#: (relative in sigma, absolute in skewness; the larger), rounded up.
TABLE_ERROR = {"savage-dai": 1e-8, "constant": 1e-8}


def main():  # pragma: no cover - the build script
    from pathlib import Path

    out = {}
    for family in ("savage-dai", "constant"):
        table, constants = build_tables(family)
        out[f"{family}_table"], out[f"{family}_constants"] = table, constants
    path = Path(__file__).with_name("data") / TABLE_FILE
    path.parent.mkdir(exist_ok=True)
    np.savez_compressed(path, **out)
    print(f"wrote {path}")


if __name__ == "__main__":  # pragma: no cover
    main()
