"""Tracer diffusivity models across the layer.

The three closed models are all affine in the local shear rate,

    D(z) = D_c + beta * |dv/dz|                                         [m^2/s]

which lets one dispersion engine serve them all:

=============  ===========================  ==========  =================================
model          source                       D_c         beta
=============  ===========================  ==========  =================================
savage-dai     paper Eq. (8) [eq:d_gd]      0           chi d^2            (chi [-], d [m])
constant       classical Taylor–Aris        value       0                  (value [m^2/s])
hwang-hogg     paper Sect. 3, ref. [hh80]   base        base K             (base [m^2/s], K [s])
=============  ===========================  ==========  =================================

plus ``table``: D(z) measured at the heights of a profile table.

On the power family the shear rate is ``(1 + alpha) (v_mean/h) s**(alpha - 1)``, so in units
of the bed value ``D0 = D(z=0)`` the profile is

    D(s)/D0 = c + b s**(alpha - 1),     c = D_c/D0,  b = 1 - c,

which for Savage–Dai is paper Eq. (16): ``D = D0 s**(alpha-1)``, ``D0 = (1+alpha) chi d^2 v_mean/h``.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np


@dataclass(frozen=True)
class DiffusivityModel:
    """One entry of the model registry: what it reads and how it maps to (D_c, beta)."""

    name: str
    needs: tuple[str, ...]  # scene fields the model reads, by their schema path
    has_closed_form: bool  # closed enhancement factor on the power family (paper Eq. 17)
    description: str

    def affine_coefficients(self, chi=None, d=None, value=None, base=None, K=None):
        """Return ``(D_c [m^2/s], beta [m^2])`` for ``D = D_c + beta |dv/dz|``."""
        if self.name == "savage-dai":
            return np.zeros_like(np.asarray(chi * d**2, dtype=float)), chi * d**2
        if self.name == "constant":
            return value, np.zeros_like(np.asarray(value, dtype=float))
        if self.name == "hwang-hogg":
            return base, base * K
        raise ValueError(f"{self.name} is not an affine model")


MODELS: dict[str, DiffusivityModel] = {
    model.name: model
    for model in (
        DiffusivityModel(
            "savage-dai", ("material.chi", "material.d"), True, "D = chi d^2 |dv/dz| (Savage & Dai)"
        ),
        DiffusivityModel("constant", ("diffusivity.value",), True, "D = constant"),
        DiffusivityModel(
            "hwang-hogg",
            ("diffusivity.base", "diffusivity.K"),
            False,
            "D = D_b (1 + K |dv/dz|) (Hwang & Hogg, shear-induced)",
        ),
        DiffusivityModel("table", (), False, "D(z) measured, from the profile table's D column"),
    )
}


def power_bed_shear_rate(h, v_mean, alpha):
    """Shear rate at the bed on the power family, ``(1 + alpha) v_mean / h`` [1/s] (Eq. 16)."""
    return (1.0 + alpha) * v_mean / h


def power_family_scale(D_c, beta, h, v_mean, alpha):
    """Bed diffusivity ``D0`` [m^2/s] and the shape coefficients ``(c, b)`` of
    ``D/D0 = c + b s**(alpha-1)`` on the power family.

    ``b`` is computed as ``beta * shear / D0`` so that it is exactly 1 for Savage–Dai and
    exactly 0 for constant D; the closed forms rely on neither, but the tests compare them.
    """
    bed_shear_part = beta * power_bed_shear_rate(h, v_mean, alpha)
    D0 = D_c + bed_shear_part
    return D0, D_c / D0, bed_shear_part / D0


def power_family_mean_ratio(alpha, c, b):
    """Depth mean ``D_mean / D0 = c + b/alpha`` of ``c + b s**(alpha-1)`` (exact)."""
    return c + b / alpha
