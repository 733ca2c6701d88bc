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

Quadrature (power family, any of the affine models, ``Dt = c + b s**(alpha-1)``): near the
free surface ``Vt ~ -s/alpha`` and ``Dt ~ s**m`` with ``m = alpha - 1`` when ``c = 0`` (D
vanishes there), ``m = min(alpha - 1, 0)`` otherwise. So the integrand is ``s**p g(s)`` with
``p = 2 - m`` and ``g`` regular at ``s = 0``. The leading term ``g(0) s**p`` is integrated
exactly, ``g(0)/(p + 1)``, and the remainder ``s**p (g(s) - g(0))``, which vanishes faster, by
tanh-sinh (double-exponential) quadrature, which converges exponentially for the remaining
algebraic endpoint behaviour whatever its exponent. This keeps the relative error near 1e-15
over ``0 < alpha < 4`` (tests/test_dispersion.py), including alpha -> 4 where J diverges like
``1/(4 - alpha)`` and the exact leading term carries it. For ``c = 0`` and ``alpha >= 4``
the integral diverges (``p <= -1``) and ``inf`` is returned.

Tables are piecewise linear (see :class:`~granudisp.physics.profiles.TableProfile`), so V is
piecewise quadratic and each interval is integrated by 8-point Gauss–Legendre.
"""

from __future__ import annotations

from functools import cache

import numpy as np

from .profiles import one_minus_power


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
#: Default tanh-sinh rule on [0, 1]: step and truncation in the DE variable t (121 nodes).
#: t = -4.2 reaches s ~ 1e-48 at the surface, where what is left of the integrand (after the
#: exact leading term) is below s**2; t = 3.2 reaches 1 - s ~ 1e-17 at the bed, needed
#: because the subtracted remainder does not vanish there. Step 1/16 rather than 1/8: the
#: Hwang–Hogg denominator c + b s**(alpha-1) has complex zeros near [0, 1] when D varies
#: strongly over the depth, and 1/8 gives only 1e-8 at K*shear = 1e3 (measured against
#: scipy quad at 1e-13: max error 2.5e-13 up to K*shear = 1e3, 1.1e-15 for the closed models).
DEFAULT_STEP = 1.0 / 16.0
DEFAULT_T_RANGE = (-4.2, 3.2)


@cache
def tanh_sinh_nodes(step: float = DEFAULT_STEP, t_min: float = DEFAULT_T_RANGE[0],
                    t_max: float = DEFAULT_T_RANGE[1]):
    """Nodes and weights of the tanh-sinh rule on [0, 1], all in log form.

    ``s(t) = 1 / (1 + exp(-pi sinh t))``; returns ``(log_s, log_w)`` where ``w = ds/dt * step``.
    Working with logs keeps nodes down to s ~ 1e-304 usable: ``s**p`` for p near -1 and
    ``s**3`` both stay representable when formed as ``exp(log_w + p log_s)``.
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


def surface_power_integral(p, g_nodes, g_surface, nodes=None):
    """``int_0^1 s**p g(s) ds`` for ``p > -1`` and g regular at the surface s = 0.

    Parameters
    ----------
    p : array (n, 1)          exponent of the leading surface behaviour
    g_nodes : array (n, N)    g at the tanh-sinh nodes
    g_surface : array (n, 1)  g(0)
    nodes : (log_s, log_w)    the rule; the default :func:`tanh_sinh_nodes`

    Where the weight is singular (``p < 0``) the leading term is integrated exactly,
    ``g(0)/(p+1)``, and the rule sees only the remainder ``s**p (g - g(0))``: as ``p -> -1``
    the integral grows like ``1/(p+1)`` and that part is carried without error. Where
    ``p >= 0`` the rule integrates ``s**p g`` directly: subtracting there would cancel
    digits when ``g(0)/(p+1)`` is much larger than the integral (small alpha).
    """
    log_s, log_w = nodes if nodes is not None else tanh_sinh_nodes()
    weights = np.exp(log_w + p * log_s)
    subtract = p < 0.0
    leading = np.where(subtract, g_surface, 0.0)
    exact_part = np.where(subtract, g_surface / (p + 1.0), 0.0)[..., 0]
    return exact_part + np.sum(weights * (g_nodes - leading), axis=-1)


def _power(log_s, exponent):
    """``s**exponent`` at nodes given by ``log s`` (finite), as exp(exponent log s)."""
    return np.exp(exponent * log_s)


def power_family_integrals(alpha, c, b, nodes=None):
    """Quadrature of ``mean(Dt)`` and ``J`` for the power family with ``Dt = c + b s**(alpha-1)``.

    Parameters are arrays broadcastable to one shape (one entry per scene): ``alpha > 0``,
    ``c >= 0``, ``b >= 0``, ``c + b = 1``. Returns ``(mean_ratio, J)`` as arrays of that shape;
    ``J`` is ``inf`` where the integral diverges (``c == 0`` and ``alpha >= 4``).
    """
    alpha, c, b = (np.asarray(x, dtype=float) for x in np.broadcast_arrays(alpha, c, b))
    shape = alpha.shape
    alpha, c, b = (x.reshape(-1, 1) for x in (alpha, c, b))
    log_s = (nodes if nodes is not None else tanh_sinh_nodes())[0]

    # Surface exponent of Dt and its regular part Dt1 = s**(-m) Dt = c s**(-m) + b s**(alpha-1-m).
    m = np.where(c == 0.0, alpha - 1.0, np.where(b == 0.0, 0.0, np.minimum(alpha - 1.0, 0.0)))
    diffusive_exponent = np.where(b == 0.0, 0.0, alpha - 1.0 - m)  # >= 0; absent when b == 0
    base_exponent = np.where(c == 0.0, 0.0, -m)  # >= 0; the term is absent when c == 0
    Dt1 = c * _power(log_s, base_exponent) + b * _power(log_s, diffusive_exponent)
    Dt1_surface = c * (base_exponent == 0.0) + b * (diffusive_exponent == 0.0)

    mean_ratio = surface_power_integral(m, Dt1, Dt1_surface, nodes)

    # Vt = -s Vt1 with Vt1 = (1 - s**alpha)/alpha -> 1/alpha at the surface.
    p = 2.0 - m
    converges = p > -1.0
    p_safe = np.where(converges, p, 0.0)
    Vt1 = one_minus_power(log_s, alpha)
    J = surface_power_integral(p_safe, Vt1**2 / Dt1, 1.0 / (alpha**2 * Dt1_surface), nodes)
    J = np.where(converges[:, 0], J, np.inf)
    return mean_ratio.reshape(shape), J.reshape(shape)


# ------------------------------------------------------------------------------ tables
@cache
def _gauss_legendre(n: int = 8):
    nodes, weights = np.polynomial.legendre.leggauss(n)
    return 0.5 * (nodes + 1.0), 0.5 * weights  # on [0, 1]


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

    x, w = _gauss_legendre()  # local coordinate on each interval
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
