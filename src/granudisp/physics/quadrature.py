"""Quadrature rules shared by the physics modules.

Gauss–Legendre on [0, 1] (numpy's nodes on [-1, 1], mapped): an n-point rule is exact for
polynomials of degree 2n - 1, which is what integrating a piecewise-linear profile table per
interval needs.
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
