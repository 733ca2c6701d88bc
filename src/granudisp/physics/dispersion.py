"""Taylor–Aris effective dispersivity: closed forms and quadrature.

The paper's effective dispersivity, Eq. (5) [``eq:d_eff``], integrated once by parts with
``V(0) = V(h) = 0``, is the single integral

    D_eff = D_mean + (1/h) int_0^h V(z)^2 / D(z) dz,   V(z) = int_0^z (v - v_mean) dz'   (*)

which is positive term by term. In units of the bed diffusivity D0 and with ``s = 1 - z/h``,
``V = v_mean h Vt(s)``, ``D = D0 Dt(s)``::

    D_eff = D0 [ mean(Dt) + Pe^2 J ],    J = int_0^1 Vt^2 / Dt ds,    Pe = v_mean h / D0,

so the enhancement factor of paper Eq. (17), ``D_eff = D_mean (1 + f Pe^2)``, is
``f = J / mean(Dt)``.

Closed forms, paper Eq. (17) [``eq:d_eff_gen_shear``], power family:

    D ∝ |dv/dz| (Savage–Dai):  D_mean = D0/alpha,  f = alpha / (2 (4 - alpha)(4 + alpha))
    D constant:                D_mean = D0,        f = 2 / (3 (9 + 9 alpha + 2 alpha^2))

Quadrature (power family, any of the affine models, ``Dt = c + b s**(alpha-1)``): with
``Vt = -s (1 - s**alpha)/alpha`` the integrand is

    Vt^2/Dt = s^2 e^2 / (alpha^2 (c + b s**(alpha-1))),   e = expm1(alpha log s),

evaluated from ``log s`` so that nothing cancels at the bed (s -> 1) or for alpha -> 0. It is
integrated by the tanh-sinh (double-exponential) rule, which converges exponentially for
algebraic endpoint behaviour whatever its exponent. Where D vanishes at the surface (``c = 0``)
the integrand is ``s**(3-alpha) (1 - s**alpha)^2 / (alpha^2 b)``; for alpha > 3 it is singular
there and tends to ``1/s`` as alpha -> 4, so its leading term ``s**(3-alpha)/(alpha^2 b)`` is
integrated exactly, ``1/((4-alpha) alpha^2 b)``, and the rule sees only the rest,
``-s^3 (2 - s**alpha)/(alpha^2 b)``, which has no cancellation. J then grows like
``1/(4 - alpha)`` without losing digits; for ``c = 0`` and ``alpha >= 4`` it diverges and
``inf`` is returned. The depth mean is exact, ``mean(Dt) = c + b/alpha``.

The step adapts to the diffusivity. When both terms of Dt are present (Hwang–Hogg) and D
changes from one to the other inside the layer, ``c + b s**(alpha-1)`` has complex zeros at
``log s = (ln(c/b) ± i pi)/(alpha - 1)``. The tanh-sinh variable t (``log s ~ -pi sinh t``
near the surface) sees them at a distance ``d = pi / hypot(pi (alpha-1), ln(b/c))`` from the
real axis, and the rule's error is about ``exp(-2 pi d / step)``; each row therefore takes the
coarsest step of a fixed ladder (1/8 to 1/256) with ``step <= 0.13 d`` (calibrated against
the 30-digit reference of benchmarks/data: the largest step that reaches 2e-15 is 0.148 d or
more on every row). Rows without such zeros (Savage–Dai, constant D, or a knee outside the
layer with alpha < 2) take the base step 1/8: 53 nodes; a knee outside the layer is bounded
by taking ``ln(b/c) = 0``, which is safe but refines more than needed for alpha > 2, q < 1.
Measured against the closed forms and the reference (benchmarks/bench_accuracy.py,
tests/test_stability.py): relative error below 1e-15 for alpha from 1e-3 to 4 - 1e-6 (and to
10 for Hwang–Hogg) with ``q = b/c`` from 1e-9 to 1e28. The cost per row is 53 nodes (two
exponentials each) for the closed models and q near 1, 300 to 400 nodes at q = 1e8 and 1231
at q = 1e28.

A single scene (arrays of size one) goes through the same arithmetic as a row of a batch, so
``estimate`` and a batch give the same float for the same scene.

A diffusivity floor (Savage–Dai with ``floor``, Fan, Umbanhowar, Ottino & Lueptow, PRL 115,
088001, 2015): ``Dt = max(s**(alpha-1), phi)``, ``phi = floor/D0``, is smooth on either side of
``s* = phi**(1/(alpha-1))`` (clipped to [0, 1]; the floor holds for s < s* when alpha > 1, for
s > s* when alpha < 1). :func:`power_family_floor_integrals` splits J there: the piece next to
the surface by the tanh-sinh rule in ``sigma = s/s*`` (from log s, nothing cancels), the piece
next to the bed in closed form where that is well conditioned (the power piece for alpha > 1,
``alpha^2 J = L(4-alpha) - 2 L(4) + L(4+alpha)``, ``L(p) = (1 - s*^p)/p``, loses at most
``16/alpha^2`` ulps for s* < 1/2), and by 20-point Gauss–Legendre on [s*, 1] for s* >= 1/2
(the nearest singularity, s = 0, is then 3 half-widths from the centre: error ~5.8^-40). With a
floor J is finite for every alpha. Measured against scipy's adaptive quadrature split at s*
(tests/test_floor.py): 1e-13 relative or better over alpha 0.2-8 and phi 1e-12 to 10.

Tables are piecewise linear (see :class:`~granudisp.physics.profiles.TableProfile`), so V is
piecewise quadratic and each interval is integrated by 8-point Gauss–Legendre.
"""

from __future__ import annotations

import bisect
import math
from functools import cache

import numpy as np

from .quadrature import gauss_legendre_01


# ---------------------------------------------------------------------------- closed forms
def enhancement_savage_dai(alpha):
    """Enhancement factor for ``D ∝ |dv/dz|`` on the power family, paper Eq. (17).

    ``f = alpha / (2 (4 - alpha)(4 + alpha))``; 1/30 at alpha = 1 (Couette), 3/55 at 3/2
    (Bagnold, paper Eq. 13). Infinite for ``alpha >= 4``, where ``V^2/D ~ s**(3 - alpha)``
    is not integrable at the surface.

    >>> float(enhancement_savage_dai(1.5)) == 3 / 55
    True
    """
    alpha = np.asarray(alpha, dtype=float)
    finite = alpha < 4.0
    safe = np.where(finite, alpha, 0.0)
    return np.where(finite, safe / (2.0 * (4.0 - safe) * (4.0 + safe)), np.inf)


def enhancement_constant(alpha):
    """Enhancement factor for constant D on the power family, paper Eq. (17).

    ``f = 2 / (3 (9 + 9 alpha + 2 alpha^2))``; 1/30 at alpha = 1 (Couette, paper Eq. 15),
    2/105 at alpha = 2 (plane Poiseuille, half gap), 2/81 at alpha = 3/2.

    >>> float(enhancement_constant(1.0)) == 1 / 30
    True
    """
    alpha = np.asarray(alpha, dtype=float)
    return 2.0 / (3.0 * (9.0 + 9.0 * alpha + 2.0 * alpha**2))


#: Closed enhancement factors by diffusivity model.
CLOSED_ENHANCEMENT = {"savage-dai": enhancement_savage_dai, "constant": enhancement_constant}


# ------------------------------------------------------------------------------ quadrature
#: Base tanh-sinh rule on [0, 1]: step and truncation in the DE variable t. t = -3.2 reaches
#: s ~ 2e-17 at the surface, below which the integrand (s^p with p >= 0, or after the exact
#: leading term, O(s^3)) carries less than 1e-16 of J; t = 3.2 reaches 1 - s ~ 2e-17 at the
#: bed, needed by the subtracted remainder of the c = 0, alpha > 3 case, which does not vanish
#: there. Step 1/8 (53 nodes) gives 1e-15 for both closed models over 0 < alpha < 4.
DEFAULT_STEP = 1.0 / 8.0
DEFAULT_T_RANGE = (-3.2, 3.2)
#: Finer steps (as 1/step) for rows whose diffusivity has a knee inside the layer.
STEP_LADDER = (8, 12, 16, 24, 32, 48, 64, 96, 128, 192, 256)
#: step <= STEP_PER_DISTANCE * d (module docstring); 2e-15 needs 0.148 d on the reference.
STEP_PER_DISTANCE = 0.13
#: Nodes with log s below this are dropped from a rule: their weights are below 1e-260 and
#: keeping them would only let s**alpha underflow.
_LOG_S_FLOOR = -200.0
#: Rows per block times nodes: keeps each temporary array near 2 MB however many rows.
_BLOCK_ELEMENTS = 1 << 18


@cache
def tanh_sinh_nodes(step: float = DEFAULT_STEP, t_min: float = DEFAULT_T_RANGE[0],
                    t_max: float = DEFAULT_T_RANGE[1]):
    """Nodes and weights of the tanh-sinh rule on [0, 1], all in log form.

    ``s(t) = 1 / (1 + exp(-pi sinh t))``; returns ``(log_s, log_w)`` where ``w = ds/dt * step``.
    ``log_s = -log(1 + exp(-u))`` keeps full relative precision at both ends: near the bed,
    where ``s`` itself rounds to 1 and ``s**alpha`` would lose ``1 - s**alpha``, and near the
    surface, where ``s`` is tiny.
    """
    k = np.arange(np.floor(t_min / step), np.ceil(t_max / step) + 1.0)
    t = k * step
    u = np.pi * np.sinh(t)
    log_s = -np.logaddexp(0.0, -u)
    log_one_minus_s = -np.logaddexp(0.0, u)
    # ds/dt = pi cosh(t) s (1 - s)
    log_w = np.log(step * np.pi * np.cosh(t)) + log_s + log_one_minus_s
    for array in (log_s, log_w):
        array.setflags(write=False)
    return log_s, log_w


def _prepare(log_s, log_w):
    """The arrays the integrand needs at the nodes: ``(log s, s, w s^2, w s^3)``."""
    keep = log_s >= _LOG_S_FLOOR
    log_s, log_w = log_s[keep], log_w[keep]
    return log_s, np.exp(log_s), np.exp(log_w + 2.0 * log_s), np.exp(log_w + 3.0 * log_s)


@cache
def _ladder_rule(index: int):
    return _prepare(*tanh_sinh_nodes(1.0 / STEP_LADDER[index], *DEFAULT_T_RANGE))


def _ladder_index(alpha, c, b):
    """Index into :data:`STEP_LADDER` of the coarsest step with ``step <= 0.13 d``, per row.

    ``d = pi / hypot(pi (alpha - 1), ln(b/c))`` (module docstring). Only a knee inside the
    layer counts, ``(alpha - 1) ln(b/c) > 0``; otherwise the zeros of ``c + b s**(alpha-1)``
    lie beyond the bed (``|s| > 1``) and ``ln(b/c)`` is taken as 0, a bound on their distance.
    Rows with ``c = 0`` or ``b = 0`` have no zeros: index 0, the base step.
    """
    alpha, c, b = np.broadcast_arrays(*(np.asarray(x, dtype=float) for x in (alpha, c, b)))
    both = (c > 0.0) & (b > 0.0)
    log_ratio = np.log(np.where(both, b, 1.0)) - np.log(np.where(both, c, 1.0))
    inside = (alpha - 1.0) * log_ratio > 0.0
    spread = np.hypot(np.pi * (alpha - 1.0), np.where(inside, log_ratio, 0.0))
    wanted = np.where(both, spread / (STEP_PER_DISTANCE * np.pi), 0.0)  # 1/step needed
    index = np.searchsorted(np.asarray(STEP_LADDER, dtype=float), wanted, side="left")
    return np.minimum(index, len(STEP_LADDER) - 1)


def _ladder_index_one(alpha: float, c: float, b: float) -> int:
    """:func:`_ladder_index` for one row in plain floats (a single scene: no array overhead).
    The same formula; math and numpy may differ in the last bit of log or hypot, which can
    change the step only for a row within an ulp of a ladder boundary (either step is then
    accurate to 1e-15)."""
    if not (c > 0.0 and b > 0.0):
        return 0
    log_ratio = math.log(b) - math.log(c)
    spread = math.hypot(math.pi * (alpha - 1.0), log_ratio if (alpha - 1.0) * log_ratio > 0.0 else 0.0)
    wanted = spread / (STEP_PER_DISTANCE * math.pi)
    return min(bisect.bisect_left(STEP_LADDER, wanted), len(STEP_LADDER) - 1)


def _J_block(a, c, b, rule):
    """``J`` of a block of rows, given as column arrays ``(m, 1)``, by the rule
    ``(log s, s, w s^2, w s^3)``; no subtraction. One scene and a batch of a million rows go
    through exactly these operations, so a row's result does not depend on the batch."""
    log_s, s, w2, _ = rule
    u = a * log_s
    den = np.exp(u)
    e = np.expm1(u, out=u)
    den /= s  # s**(alpha - 1) >= s**3 > 0 with s > 1e-87 and alpha < 4 (or c > 0)
    den *= b
    den += c
    e *= e
    e *= w2
    e /= den
    return e.sum(axis=-1) / (a[:, 0] * a[:, 0])


def _J_regular(alpha, c, b, rule):
    """:func:`_J_block` over rows (1-D arrays), in blocks of about 2 MB per temporary."""
    out = np.empty(alpha.shape)
    block = max(1, _BLOCK_ELEMENTS // rule[0].size)
    for start in range(0, alpha.size, block):
        rows = slice(start, start + block)
        out[rows] = _J_block(alpha[rows, None], c[rows, None], b[rows, None], rule)
    return out


def _J_vanishing_at_surface(alpha, b, rule):
    """``J`` of rows with ``c = 0`` and ``3 < alpha < 4``: exact leading surface term plus the
    rule on the rest, ``-s^3 (2 - s**alpha)``."""
    log_s, _, _, w3 = rule
    rest = np.sum(w3 * (2.0 - np.exp(alpha[:, None] * log_s)), axis=-1)
    return (1.0 / (4.0 - alpha) - rest) / (alpha * alpha * b)


def power_family_integrals(alpha, c, b, nodes=None, floor=0.0):
    """Quadrature of ``mean(Dt)`` and ``J`` for the power family with ``Dt = c + b s**(alpha-1)``.

    Parameters are arrays broadcastable to one shape (one entry per scene): ``alpha > 0``,
    ``c >= 0``, ``b >= 0``, ``c + b = 1``; ``floor`` the ratio ``phi = D_floor/D0`` (0: none),
    allowed with ``c == 0`` only (Savage–Dai): rows with ``phi > 0`` take
    ``Dt = max(s**(alpha-1), phi)`` (:func:`power_family_floor_integrals`). Returns
    ``(mean_ratio, J)`` as arrays of that shape; ``J`` is ``inf`` where the integral diverges
    (``c == 0``, no floor and ``alpha >= 4``).

    ``nodes=(log_s, log_w)`` (from :func:`tanh_sinh_nodes`) forces one rule for every row, as
    the accuracy benchmark does; by default each row gets the step its diffusivity needs
    (module docstring).
    """
    floor = np.asarray(floor, dtype=float)
    if np.any(floor > 0.0):
        alpha, c, b, floor = (np.asarray(x, dtype=float) for x in np.broadcast_arrays(alpha, c, b, floor))
        floored = floor > 0.0
        if np.any(c[floored] != 0.0):
            raise ValueError("a diffusivity floor needs D vanishing with the shear (c = 0, Savage–Dai)")
        mean_ratio, J = np.empty(alpha.shape), np.empty(alpha.shape)
        mean_ratio[floored], J[floored] = power_family_floor_integrals(alpha[floored], floor[floored])
        if (~floored).any():
            mean_ratio[~floored], J[~floored] = power_family_integrals(alpha[~floored], c[~floored], b[~floored],
                                                                       nodes)
        return mean_ratio, J
    alpha, c, b = (np.asarray(x, dtype=float) for x in np.broadcast_arrays(alpha, c, b))
    shape = alpha.shape
    if alpha.size == 1 and nodes is None:  # one scene: plain floats, no grouping
        a, cc, bb = float(alpha.flat[0]), float(c.flat[0]), float(b.flat[0])
        if cc == 0.0 and a >= 4.0:
            J1 = math.inf
        elif cc == 0.0 and a > 3.0:
            J1 = float(_J_vanishing_at_surface(alpha.ravel(), b.ravel(), _ladder_rule(0))[0])
        else:
            J1 = float(_J_block(alpha.reshape(1, 1), c.reshape(1, 1), b.reshape(1, 1),
                                _ladder_rule(_ladder_index_one(a, cc, bb)))[0])
        return np.full(shape, cc + bb / a), np.full(shape, J1)
    alpha, c, b = alpha.ravel(), c.ravel(), b.ravel()
    mean_ratio = c + b / alpha
    J = np.empty(alpha.shape)
    diverges = (c == 0.0) & (alpha >= 4.0)
    subtract = (c == 0.0) & (alpha > 3.0) & ~diverges
    regular = ~(diverges | subtract)
    J[diverges] = np.inf
    if nodes is not None:
        rules = [(_prepare(*nodes), regular, subtract)]
    else:
        index = np.where(regular, _ladder_index(alpha, c, b), 0)
        # rows that subtract (c = 0) have no knee: they go with the base rule, index 0
        rules = [(_ladder_rule(int(k)), regular & (index == k), subtract & (k == 0)) for k in np.unique(index)]
    for rule, rows, rows_subtract in rules:
        if rows.any():
            J[rows] = _J_regular(alpha[rows], c[rows], b[rows], rule)
        if rows_subtract.any():
            J[rows_subtract] = _J_vanishing_at_surface(alpha[rows_subtract], b[rows_subtract], rule)
    return mean_ratio.reshape(shape), J.reshape(shape)


# ------------------------------------------------------------------------ diffusivity floor
#: Gauss–Legendre points on [s*, 1] when s* >= 1/2 (module docstring: error ~5.8^-40).
FLOOR_BED_POINTS = 20


def floor_depth(alpha, floor):
    """``log s*`` where ``s**(alpha-1) = phi`` (``phi = D_floor/D0 > 0``), as an array:
    ``log(phi)/(alpha - 1)``, clipped to <= 0 (s* = 1: the floor holds over the whole depth
    for alpha > 1, nowhere for alpha < 1); 0 at alpha = 1, where ``Dt = max(1, phi)`` is constant.
    The floor holds for ``s < s*`` when alpha > 1 and for ``s > s*`` when alpha < 1."""
    alpha, floor = np.broadcast_arrays(np.asarray(alpha, dtype=float), np.asarray(floor, dtype=float))
    with np.errstate(divide="ignore", invalid="ignore"):
        log_s_star = np.log(floor) / (alpha - 1.0)
    return np.where(alpha == 1.0, 0.0, np.minimum(log_s_star, 0.0))


def _surface_piece(alpha, log_s_star, floor_here, phi):
    """``int_0^s* Vt^2/Dt ds`` by the tanh-sinh rule in ``sigma = s/s*``: ``Dt = phi`` where
    ``floor_here``, else ``s**(alpha-1)``. Arrays (m,)."""
    log_sigma, log_w = tanh_sinh_nodes()
    log_s = log_s_star[:, None] + log_sigma[None, :]
    e = np.expm1(alpha[:, None] * log_s)
    log_D = np.where(floor_here[:, None], np.log(phi)[:, None], (alpha[:, None] - 1.0) * log_s)
    # s* ds-weight: w s* = exp(log_w + log s*); integrand s^2 e^2 / (alpha^2 Dt)
    weight = np.exp(log_w[None, :] + log_s_star[:, None] + 2.0 * log_s - log_D)
    return np.sum(weight * e * e, axis=-1) / (alpha * alpha)


def _bed_piece_gauss(alpha, log_s_star, floor_here, phi):
    """``int_s*^1 Vt^2/Dt ds`` by Gauss–Legendre (for s* >= 1/2), from ``1 - s`` so that
    ``1 - s**alpha`` keeps its digits at the bed. Arrays (m,)."""
    x, w = gauss_legendre_01(FLOOR_BED_POINTS)
    width = -np.expm1(log_s_star)[:, None]  # 1 - s*
    log_s = np.log1p(-width * (1.0 - x)[None, :])
    e = np.expm1(alpha[:, None] * log_s)
    log_D = np.where(floor_here[:, None], np.log(phi)[:, None], (alpha[:, None] - 1.0) * log_s)
    return np.sum(w[None, :] * width * np.exp(2.0 * log_s - log_D) * e * e, axis=-1) / (alpha * alpha)


def _power_bed_piece_closed(alpha, log_s_star):
    """``int_s*^1 s^(3-alpha) (1 - s^alpha)^2 ds / alpha^2`` in closed form:
    ``(L(4-alpha) - 2 L(4) + L(4+alpha)) / alpha^2``, ``L(p) = (1 - s*^p)/p`` (``-log s*`` at p = 0)."""
    def L(p):
        with np.errstate(over="ignore"):  # alpha > 4 with a tiny floor: J beyond any float is inf
            ratio = -np.expm1(p * log_s_star) / np.where(p == 0.0, 1.0, p)
        return np.where(p == 0.0, -log_s_star, ratio)

    with np.errstate(invalid="ignore"):
        return (L(4.0 - alpha) - 2.0 * L(np.full_like(alpha, 4.0)) + L(4.0 + alpha)) / (alpha * alpha)


def _constant_J(alpha):
    """``int_0^1 Vt^2 ds = 2 / (3 (3 + alpha)(3 + 2 alpha))`` (J for Dt = 1, paper Eq. 17)."""
    return 2.0 / (3.0 * (3.0 + alpha) * (3.0 + 2.0 * alpha))


def power_family_floor_integrals(alpha, floor):
    """``(mean(Dt), J)`` for Savage–Dai with a floor on the power family, ``Dt = max(s**(alpha-1), phi)``.

    ``alpha > 0`` profile exponent, ``floor`` = ``phi = D_floor/D0 > 0`` (arrays of one shape).
    J is split at ``s*`` (:func:`floor_depth`; module docstring). Depth mean, exact:
    alpha > 1: ``phi s* + (1 - s*^alpha)/alpha``; alpha < 1: ``s*^alpha/alpha + phi (1 - s*)``;
    alpha = 1: ``max(1, phi)``. Finite for every alpha > 0 (the floor keeps D away from 0).
    Reference: Fan, Umbanhowar, Ottino & Lueptow, PRL 115, 088001 (2015) for the floor; paper
    Eq. (5) for J.
    """
    alpha, phi = (np.asarray(x, dtype=float) for x in np.broadcast_arrays(alpha, floor))
    shape = alpha.shape
    alpha, phi = alpha.ravel(), phi.ravel()
    log_s_star = floor_depth(alpha, phi)
    s_star = np.exp(log_s_star)
    one_minus_power = -np.expm1(alpha * log_s_star)  # 1 - s*^alpha
    mean = np.empty(alpha.shape)
    J = np.empty(alpha.shape)
    steep = alpha > 1.0  # the floor is next to the surface
    shallow = alpha < 1.0  # the floor is next to the bed
    flat = alpha == 1.0
    mean[steep] = phi[steep] * s_star[steep] + one_minus_power[steep] / alpha[steep]
    mean[shallow] = s_star[shallow] ** alpha[shallow] / alpha[shallow] + phi[shallow] * -np.expm1(log_s_star[shallow])
    mean[flat] = np.maximum(1.0, phi[flat])
    J[flat] = _constant_J(alpha[flat]) / mean[flat]
    near_bed = log_s_star >= -math.log(2.0)  # s* >= 1/2
    for rows, surface_is_floor in ((steep, True), (shallow, False)):
        if not rows.any():
            continue
        a, ls, p = alpha[rows], log_s_star[rows], phi[rows]
        surface = _surface_piece(a, ls, np.full(a.shape, surface_is_floor), p)
        bed = np.empty(a.shape)
        short = near_bed[rows]
        if short.any():
            bed[short] = _bed_piece_gauss(a[short], ls[short], np.full(short.sum(), not surface_is_floor), p[short])
        long = ~short
        if long.any():
            if surface_is_floor:  # the power law down to the bed
                bed[long] = _power_bed_piece_closed(a[long], ls[long])
            else:  # the floor down to the bed: all of int Vt^2 less the part above s*
                above = _surface_piece(a[long], ls[long], np.ones(long.sum(), dtype=bool), np.ones(long.sum()))
                bed[long] = (_constant_J(a[long]) - above) / p[long]
        J[rows] = surface + bed
    return mean.reshape(shape), J.reshape(shape)


# ------------------------------------------------------------------------------ tables
#: Gauss–Legendre points per table interval (the rule's own default before it moved to
#: :mod:`~granudisp.physics.quadrature`; the accuracy it gives is pinned in tests/test_dispersion.py).
TABLE_POINTS = 8


def table_integrals(z, v, D_c=None, beta=None, D_table=None):
    """Dispersion integrals of a piecewise-linear profile table, in SI units.

    Parameters
    ----------
    z, v : arrays (K,)       heights [m] from 0 to h and speeds [m/s]
    D_c, beta : arrays (n,)  affine model ``D = D_c + beta |dv/dz|`` (per scene), or
    D_table : array (K,)     measured D [m^2/s] at the heights z (linear between them)

    Returns ``(D_bed, D_mean, shear_integral)`` with ``shear_integral = (1/h) int V^2/D dz``
    [m^2/s], arrays of shape (n,) (or (1,) for a measured D). ``D_bed`` is D on the first
    interval at the bed.
    """
    z, v = np.asarray(z, dtype=float), np.asarray(v, dtype=float)
    h = z[-1]
    dz = np.diff(z)
    v_mean = np.sum(0.5 * (v[1:] + v[:-1]) * dz) / h
    slope = np.diff(v) / dz
    # V at the interval starts: exact integral of the linear pieces of v - v_mean.
    V_start = np.concatenate([[0.0], np.cumsum((0.5 * (v[1:] + v[:-1]) - v_mean) * dz)])[:-1]

    x, w = gauss_legendre_01(TABLE_POINTS)  # local coordinate on each interval
    zeta = x[None, :] * dz[:, None]  # (K-1, Q) distance from the interval start
    V = V_start[:, None] + (v[:-1, None] - v_mean) * zeta + 0.5 * slope[:, None] * zeta**2
    weights = (w[None, :] * dz[:, None]).ravel() / h
    V2 = (V**2).ravel()

    if D_table is not None:
        D_table = np.asarray(D_table, dtype=float)
        D_nodes = (D_table[:-1, None] + np.diff(D_table)[:, None] * x[None, :]).ravel()[None, :]
        D_mean = np.atleast_1d(np.sum(0.5 * (D_table[1:] + D_table[:-1]) * dz) / h)
        D_bed = np.atleast_1d(D_table[0])
    else:
        D_c = np.atleast_1d(np.asarray(D_c, dtype=float))[:, None]
        beta = np.atleast_1d(np.asarray(beta, dtype=float))[:, None]
        D_intervals = D_c + beta * np.abs(slope)[None, :]  # (n, K-1): constant on each interval
        D_nodes = np.repeat(D_intervals, x.size, axis=1)
        D_mean = np.sum(D_intervals * dz[None, :], axis=1) / h
        D_bed = D_intervals[:, 0]
    shear_integral = np.sum(weights * V2 / D_nodes, axis=-1)
    return D_bed, D_mean, shear_integral
