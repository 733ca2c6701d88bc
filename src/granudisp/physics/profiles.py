"""Velocity profiles across a flowing layer ``0 <= z <= h``.

Notation (Christov & Stone 2014, Sect. 5): ``s = 1 - z/h`` is the distance from the free
surface in units of the depth, so ``s = 1`` at the bed and ``s = 0`` at the surface.

Power family, paper Eq. (16) [``eq:gen_shear``]::

    v(z) = ((1 + alpha)/alpha) * v_mean * (1 - s**alpha)

which has no slip at the bed, zero shear at the surface and depth mean ``v_mean``.
``alpha = 1`` is plane Couette flow, ``alpha = 3/2`` the Bagnold profile of a granular
incline (paper Eq. (9) [``eq:Bagnold2``]), ``alpha = 2`` a free-surface film (half of plane
Poiseuille flow); ``alpha < 1`` is convex, as measured in segregating mixtures.

The integrated velocity deviation ``V(z) = int_0^z (v - v_mean) dz'`` vanishes at the bed and
at the surface; on the power family it is exactly ``V = -(v_mean h / alpha) s (1 - s**alpha)``.

Everything here is plain numpy over arrays, in SI units (m, m/s, 1/s).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np


@dataclass(frozen=True)
class ProfileShape:
    """One value of ``flow.profile.shape``: the exponent it fixes and where it comes from.

    ``alpha`` is the power-family exponent the name fixes, or None when it fixes none
    (``power`` reads ``flow.profile.alpha``; ``table`` a measured profile, no exponent);
    ``needs`` is the one extra input (schema path) the shape reads, or None.
    """

    name: str
    alpha: float | None
    needs: str | None
    description: str
    source: str


#: The profile shapes, in the order messages and the README list them: one table that the
#: loader, batch, ``row_errors``, the schema and the README read.
SHAPES: dict[str, ProfileShape] = {shape.name: shape for shape in (
    ProfileShape("bagnold", 1.5, None, "Bagnold profile of a dense granular incline",
                 "Christov & Stone 2014, Eq. (9); Bagnold 1954"),
    ProfileShape("couette", 1.0, None, "plane Couette flow (linear shear)", "Christov & Stone 2014, Eq. (16)"),
    ProfileShape("poiseuille", 2.0, None, "free-surface film (half of plane Poiseuille flow)",
                 "Christov & Stone 2014, Eq. (16)"),
    ProfileShape("power", None, "flow.profile.alpha", "power family with a given exponent alpha > 0",
                 "Christov & Stone 2014, Eq. (16)"),
    ProfileShape("table", None, "flow.profile.file", "measured profile v(z) from a CSV table",
                 "measured points, piecewise linear in z (TableProfile)"),
)}
#: Named shapes of the power family and their exponent alpha (the rows of SHAPES that fix one).
NAMED_SHAPES: dict[str, float] = {name: shape.alpha for name, shape in SHAPES.items() if shape.alpha is not None}


def one_minus_power(log_s, alpha):
    """``(1 - s**alpha) / alpha`` from ``log s``, accurate at both ends and for alpha -> 0.

    Parameters
    ----------
    log_s : array   natural log of s = 1 - z/h  [-]; give it accurately near the bed
                    (``log1p(-z/h)``) where s -> 1
    alpha : array   profile exponent (> 0)  [-]

    ``-expm1(alpha log s)`` has no cancellation anywhere, and divided by alpha it tends to
    ``-log s`` as alpha -> 0, so no series is needed in that limit.
    """
    return -np.expm1(alpha * np.asarray(log_s, dtype=float)) / alpha


def _log_s(z, h):
    """``log(1 - z/h)``, accurate near the bed (log1p) and ``-inf`` at the surface."""
    with np.errstate(divide="ignore"):
        return np.log1p(-np.asarray(z, dtype=float) / h)


def power_velocity(z, h, v_mean, alpha):
    """Velocity ``v(z)`` of the power family [m/s], paper Eq. (16), exact as alpha -> 0.

    Parameters: ``z`` height above the bed [m], ``h`` depth [m], ``v_mean`` depth-averaged
    speed [m/s], ``alpha`` exponent [-] (> 0).
    """
    return (1.0 + alpha) * v_mean * one_minus_power(_log_s(z, h), alpha)


def power_shear_rate(z, h, v_mean, alpha):
    """Shear rate ``dv/dz = (1 + alpha) (v_mean/h) s**(alpha - 1)`` [1/s], from paper Eq. (16).

    Infinite at the surface for alpha < 1 (the convex profiles), zero there for alpha > 1.
    """
    s = 1.0 - np.asarray(z, dtype=float) / h
    with np.errstate(divide="ignore"):
        return (1.0 + alpha) * v_mean / h * s ** (alpha - 1.0)


def power_flux_deviation(z, h, v_mean, alpha):
    """``V(z) = -(v_mean h / alpha) s (1 - s**alpha)`` [m^2/s], exact for the power family."""
    log_s = _log_s(z, h)
    return -v_mean * h * np.exp(log_s) * one_minus_power(log_s, alpha)


class TableProfile:
    """A measured profile: ``z`` [m] from the bed (0) to the surface (h), ``v`` [m/s], and
    optionally ``D`` [m^2/s] at the same heights.

    The table is read as piecewise linear in z, which keeps the velocity and the diffusivity
    between the measured values (no overshoot) and makes ``V(z)`` piecewise quadratic, so the
    dispersion integral over each interval is integrated exactly up to the rational factor 1/D
    (see :func:`granudisp.physics.dispersion.table_integrals`).
    """

    def __init__(self, z, v, D=None, source: str = "table", lines=None):
        self.z = np.asarray(z, dtype=float)
        self.v = np.asarray(v, dtype=float)
        self.D = None if D is None else np.asarray(D, dtype=float)
        self.source = source
        self.lines = None if lines is None else tuple(int(n) for n in lines)  # the file line of each row

    @property
    def h(self) -> float:
        """Depth of the layer [m]: the last height in the table."""
        return float(self.z[-1])

    @property
    def v_mean(self) -> float:
        """Depth-averaged speed [m/s] of the piecewise-linear profile (trapezoid rule, exact)."""
        return float(np.sum(0.5 * (self.v[1:] + self.v[:-1]) * np.diff(self.z)) / self.h)

    @property
    def shear_rate(self) -> np.ndarray:
        """``|dv/dz|`` on each interval [1/s] (piecewise constant)."""
        return np.abs(np.diff(self.v) / np.diff(self.z))

    def row_name(self, i: int) -> str:
        """Data row i (from 0) as a message names it: ``line N`` of the file where the reader gave
        ``lines`` (an editor's numbering; comment lines are skipped), else ``row i + 2`` (the
        header is row 1)."""
        return f"line {self.lines[i]}" if self.lines is not None else f"row {i + 2}"

    def check(self) -> str | None:
        """Return what is wrong with the table, or None when it is usable (rows named by
        :meth:`row_name`)."""
        z, v = self.z, self.v
        if z.ndim != 1 or z.size < 2 or v.shape != z.shape:
            return "needs at least two rows with one z and one v each"
        if self.D is not None and self.D.shape != z.shape:
            return "the D column must have a value on every row"
        values = [z, v] + ([self.D] if self.D is not None else [])
        if not all(np.all(np.isfinite(col)) for col in values):
            return "contains a non-finite number (nan or inf)"
        if z[0] != 0.0:
            return f"must start at the bed, z = 0 (first z is {z[0]!r} m)"
        if np.any(np.diff(z) <= 0.0):
            bad = int(np.argmax(np.diff(z) <= 0.0)) + 1
            return f"z must be strictly increasing ({self.row_name(bad)} has z = {z[bad]!r} m after {z[bad - 1]!r} m)"
        if self.v_mean <= 0.0:
            return "the depth-averaged speed must be positive"
        if self.D is not None:
            D = self.D
            if np.any(D < 0.0):
                bad = int(np.argmax(D < 0.0))
                return f"D must not be negative ({self.row_name(bad)} has D = {D[bad]!r} m^2/s)"
            # D may vanish at the bed or the surface, never on an interval.
            inside = np.zeros(D.size, dtype=bool)
            inside[1:-1] = D[1:-1] == 0.0
            if np.any(inside):
                return (f"D must be positive inside the layer ({self.row_name(int(np.argmax(inside)))} has D = 0; it "
                        "may vanish only at the bed or the surface)")
            if D.size == 2 and np.all(D == 0.0):
                return "D must be positive inside the layer (it is 0 at both rows; it may vanish only at one end)"
        return None
