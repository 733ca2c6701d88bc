"""Quadrature rules shared by the physics modules.

Gauss–Legendre on [0, 1] (numpy's nodes on [-1, 1], mapped): an n-point rule is exact for
polynomials of degree 2n - 1, which is what integrating a piecewise-linear profile table per
interval needs. Gauss–Jacobi on [0, 1] for a weight ``x**exponent``: the first element at a
surface where D ~ s^(alpha - 1) diverges or vanishes.
"""

from __future__ import annotations

from functools import cache

import numpy as np


@cache
def gauss_legendre_01(n: int) -> tuple[np.ndarray, np.ndarray]:
    """Nodes and weights of the ``n``-point Gauss–Legendre rule on [0, 1] (cached; do not modify).

    >>> x, w = gauss_legendre_01(3)
    >>> bool(abs(float(w.sum()) - 1.0) < 1e-15), bool(abs(float(w @ x**5) - 1 / 6) < 1e-15)
    (True, True)
    """
    nodes, weights = np.polynomial.legendre.leggauss(n)
    return 0.5 * (nodes + 1.0), 0.5 * weights


@cache
def gauss_jacobi_01(n: int, exponent: float) -> tuple[np.ndarray, np.ndarray]:
    """Nodes and weights of the ``n``-point Gauss–Jacobi rule on [0, 1] for the weight
    ``x**exponent`` (exponent > -1; cached; do not modify).

    >>> x, w = gauss_jacobi_01(4, -0.75)
    >>> bool(abs(float(w.sum()) - 4.0) < 1e-13), bool(abs(float(w @ x**3) - 1 / 3.25) < 1e-13)
    (True, True)
    """
    from scipy.special import roots_jacobi

    y, wy = roots_jacobi(n, 0.0, exponent)
    return 0.5 * (y + 1.0), wy * 0.5 ** (exponent + 1.0)
