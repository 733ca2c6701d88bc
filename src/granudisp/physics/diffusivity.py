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
from typing import Callable

import numpy as np


@dataclass(frozen=True)
class ModelParameters:
    """The inputs of the diffusivity models, as floats or arrays (nan where not given):
    ``chi`` [-] Savage–Dai coefficient, ``d`` [m] grain diameter, ``value`` [m^2/s] constant D,
    ``base`` [m^2/s] Hwang–Hogg D_b, ``K`` [s] Hwang–Hogg shear coefficient, ``floor``
    [m^2/s] the Savage–Dai floor (nan or 0: none)."""

    chi: object = np.nan
    d: object = np.nan
    value: object = np.nan
    base: object = np.nan
    K: object = np.nan
    floor: object = np.nan


def _savage_dai(p: ModelParameters):
    beta = p.chi * p.d**2
    return np.zeros_like(np.asarray(beta, dtype=float)), beta


def _constant(p: ModelParameters):
    return p.value, np.zeros_like(np.asarray(p.value, dtype=float))


def _hwang_hogg(p: ModelParameters):
    return p.base, p.base * p.K


@dataclass(frozen=True)
class DiffusivityModel:
    """One entry of the model registry: what it reads, in which units, where it holds, how it
    maps to ``D = D_c + beta |dv/dz|``, and where it comes from.

    ``needs`` are scene fields by their schema path, ``units`` their SI units (same order);
    ``optional`` the fields the model reads when given (here the Savage–Dai floor), in
    ``optional_units``;
    ``coefficients(ModelParameters) -> (D_c [m^2/s], beta [m^2])`` is None for a measured D."""

    name: str
    needs: tuple[str, ...]
    units: tuple[str, ...]
    has_closed_form: bool  # closed enhancement factor on the power family (paper Eq. 17)
    description: str
    source: str
    validity: str
    coefficients: Callable[[ModelParameters], tuple] | None = None
    optional: tuple[str, ...] = ()
    optional_units: tuple[str, ...] = ()

    @property
    def inputs(self) -> tuple[str, ...]:
        """Every field the model reads: the required ones, then the optional ones."""
        return self.needs + self.optional

    def affine_coefficients(self, parameters: ModelParameters):
        """Return ``(D_c [m^2/s], beta [m^2])`` for ``D = D_c + beta |dv/dz|``.

        >>> MODELS["hwang-hogg"].affine_coefficients(ModelParameters(base=2e-6, K=0.5))
        (2e-06, 1e-06)
        """
        if self.coefficients is None:
            raise ValueError(f"{self.name} is not an affine model")
        return self.coefficients(parameters)


MODELS: dict[str, DiffusivityModel] = {
    model.name: model
    for model in (
        DiffusivityModel("savage-dai", ("material.chi", "material.d"), ("", "m"), True,
                         "D = chi d^2 |dv/dz| (Savage & Dai)", "paper Eq. (8)",
                         "dense sheared flow; D vanishes where the shear does (optional floor: "
                         "D = max(chi d^2 |dv/dz|, floor), Fan et al. 2015)", _savage_dai,
                         optional=("diffusivity.floor",), optional_units=("m^2/s",)),
        DiffusivityModel("constant", ("diffusivity.value",), ("m^2/s",), True, "D = constant",
                         "classical Taylor–Aris", "any profile", _constant),
        DiffusivityModel("hwang-hogg", ("diffusivity.base", "diffusivity.K"), ("m^2/s", "s"), False,
                         "D = D_b (1 + K |dv/dz|) (Hwang & Hogg, shear-induced)", "paper Sect. 3, ref. [hh80]",
                         "dense flow with a base diffusivity at zero shear", _hwang_hogg),
        DiffusivityModel("table", (), (), False, "D(z) measured, from the profile table's D column",
                         "measurement (experiment, DEM)", "a profile table with a D column"),
    )
}

#: The model parameters (schema paths) that only the diffusivity models read (material.d is
#: also read by the mu(I) rheology, so it is never "unused").
MODEL_ONLY_PARAMETERS = tuple(sorted({p for m in MODELS.values() for p in m.inputs} - {"material.d"}))


def users_of(path: str) -> list[str]:
    """The models that read the parameter at schema path ``path``."""
    return [name for name, entry in MODELS.items() if path in entry.inputs]


def unused_parameter(path: str, model: str) -> str:
    """The message for a parameter given to a model that does not read it (one rule for a
    scenario file and a batch row: an error)."""
    return (f"{path}: given, but diffusivity model {model} does not use it (expected diffusivity.model = "
            f"{' or '.join(users_of(path))}")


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


def floor_ratio(floor, D0):
    """``phi = D_floor/D0`` of the Savage–Dai floor (0 where no floor is given: nan or 0)."""
    floor, D0 = np.broadcast_arrays(np.asarray(floor, dtype=float), np.asarray(D0, dtype=float))
    with np.errstate(invalid="ignore", divide="ignore"):
        return np.where(floor > 0.0, floor / D0, 0.0)
