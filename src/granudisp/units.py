"""The one pint registry, and the conversion of user quantities to SI floats.

Units live only at the edges: a scenario field such as ``"36 km/h"`` or a CSV header such as
``flow.h [ft]`` is parsed here once and turned into a float in SI units; nothing downstream
imports pint. The registry takes a noticeable fraction of a second to build, so it is built
lazily, on the first quantity that needs it, and cached on disk by pint's own cache.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from functools import cache


@dataclass(frozen=True)
class Dimension:
    """A physical dimension a field must have, and the SI unit its floats are stored in."""

    name: str  # "a length"
    pint_dimensionality: str  # "[length]"
    si_unit: str  # "m"
    example: str  # "1 m"


LENGTH = Dimension("a length", "[length]", "m", '"1 m"')
SPEED = Dimension("a speed", "[length] / [time]", "m/s", '"10 m/s"')
DIFFUSIVITY = Dimension("a diffusivity", "[length] ** 2 / [time]", "m^2/s", '"1e-6 m^2/s"')
TIME = Dimension("a time", "[time]", "s", '"0.01 s"')
ACCELERATION = Dimension("an acceleration", "[length] / [time] ** 2", "m/s^2", '"9.81 m/s^2"')
ANGLE = Dimension("an angle", "", "rad", '"28 deg"')

DIMENSIONS = {d.si_unit: d for d in (LENGTH, SPEED, DIFFUSIVITY, TIME, ACCELERATION, ANGLE)}


class UnitError(ValueError):
    """A quantity that cannot be read, or has the wrong dimension; the message says why."""


@cache
def registry():
    """The project's pint UnitRegistry, built on first use and cached on disk when possible."""
    import pint

    try:
        return pint.UnitRegistry(cache_folder=":auto:")
    except Exception:  # no writable cache folder: build it in memory
        return pint.UnitRegistry()


def _parse(text: str):
    import pint

    if not text.strip():
        raise UnitError("is empty (expected a number with its unit)")
    ureg = registry()
    try:
        return ureg.Quantity(text.replace("²", "^2").replace("³", "^3"))
    except (pint.errors.UndefinedUnitError, pint.errors.DefinitionSyntaxError) as error:
        raise UnitError(f"cannot read {text!r}: {error}") from None
    except Exception as error:  # pint raises assorted errors for malformed strings
        raise UnitError(f"cannot read {text!r} as a quantity ({type(error).__name__})") from None


def _check_dimension(quantity, text: str, dimension: Dimension):
    if quantity.unitless:
        raise UnitError(f"{text!r} has no unit (expected {dimension.name}, e.g. {dimension.example})")
    if dimension is ANGLE:
        if not quantity.dimensionless:
            raise UnitError(f"{text!r} is not an angle (expected {dimension.name}, e.g. {dimension.example})")
        return
    if quantity.dimensionality != registry().get_dimensionality(dimension.pint_dimensionality):
        raise UnitError(
            f"{text!r} has dimension {quantity.dimensionality} (expected {dimension.name}, e.g. {dimension.example})"
        )


def to_si(value, dimension: Dimension) -> float:
    """Convert a user quantity (a string with its unit) to a finite float in ``dimension.si_unit``.

    A bare number is refused: the user must say what unit they mean.

    >>> to_si("36 km/h", SPEED)
    10.0
    """
    if isinstance(value, bool) or not isinstance(value, str):
        raise UnitError(f"bare number {value!r} has no unit (expected {dimension.name}, e.g. {dimension.example})")
    quantity = _parse(value)
    _check_dimension(quantity, value, dimension)
    magnitude = float(quantity.to(dimension.si_unit).magnitude)
    if not math.isfinite(magnitude):
        raise UnitError(f"{value!r} is not a finite number")
    return magnitude


def si_factor(unit_text: str, dimension: Dimension) -> float:
    """Factor that converts numbers in ``unit_text`` to ``dimension.si_unit`` (e.g. "mm" -> 1e-3).

    Used for CSV headers, where one unit applies to a whole column and is parsed once.
    """
    quantity = _parse(f"1 {unit_text}")
    _check_dimension(quantity, unit_text, dimension)
    return float(quantity.to(dimension.si_unit).magnitude)
