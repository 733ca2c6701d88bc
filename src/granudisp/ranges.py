"""Ranges of scenario fields: the distributions a numeric field may be given as, and the
uncertain scene (a central scene plus the distributions) the scenario loader returns.

The dist table and its parameters are in :mod:`granudisp.uncertainty`'s docstring and the
README ("Uncertain inputs"); sampling and bands are there too.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field, replace

import numpy as np

from .display import DISPLAY_UNITS, readable

DISTRIBUTIONS: dict[str, tuple[str, str]] = {
    "uniform": ("low", "high"),
    "loguniform": ("low", "high"),
    "normal": ("mean", "sd"),
    "lognormal": ("median", "gsd"),
}
#: Parameters that carry the field's unit (gsd is a plain factor).
_DIMENSIONAL = {"low", "high", "mean", "sd", "median"}
_ALL_KEYS = ("dist", "low", "high", "mean", "sd", "median", "gsd")
_DIST_WORDS = " | ".join(DISTRIBUTIONS)


class RangeError(ValueError):
    """A malformed range; ``field`` is its schema path (with the key), ``message`` says why."""

    def __init__(self, field: str, message: str):
        self.field, self.message = field, message
        super().__init__(f"{field}: {message}")


# -------------------------------------------------------------------------- distributions
@dataclass(frozen=True)
class Distribution:
    """The distribution of one scene field, parameters in SI units.

    ``first``/``second`` are (low, high), (mean, sd) or (median, gsd) as ``dist`` says;
    ``given`` keeps the user's values for reports, e.g. ``(("low", "1 cm"), ("high", "10 cm"))``.
    """

    field: str  # schema path, e.g. "material.d"
    dist: str
    first: float
    second: float
    given: tuple[tuple[str, object], ...] = ()
    unit: str = ""  # SI unit of the field ("" when dimensionless)

    @property
    def median(self) -> float:
        """The median (the central value the single estimate uses), SI units."""
        a, b = self.first, self.second
        if self.dist == "uniform":
            return 0.5 * (a + b)
        if self.dist == "loguniform":
            return math.exp(0.5 * (math.log(a) + math.log(b)))
        return a  # normal: mean; lognormal: median

    def sample(self, rng: np.random.Generator, n: int) -> np.ndarray:
        """``n`` independent draws (SI units)."""
        a, b = self.first, self.second
        if self.dist == "uniform":
            return rng.uniform(a, b, n)
        if self.dist == "loguniform":
            return np.exp(rng.uniform(math.log(a), math.log(b), n))
        if self.dist == "normal":
            return rng.normal(a, b, n)
        return a * np.exp(math.log(b) * rng.standard_normal(n))

    def median_text(self) -> str:
        """The median with its SI unit (angles in degrees), e.g. ``0.03162 m``."""
        if self.unit == "rad":
            return f"{math.degrees(self.median):.4g} deg"
        if self.unit in DISPLAY_UNITS:
            return readable(self.median, self.unit)
        return f"{self.median:.4g} {self.unit}".rstrip()

    def describe(self) -> str:
        """``loguniform (low = 1 cm, high = 10 cm)``, in the user's words."""
        return f"{self.dist} ({', '.join(f'{k} = {_text(v)}' for k, v in self.given)})"


def _text(value) -> str:
    return value if isinstance(value, str) else repr(value)


def parse_range(path: str, spec: dict, convert) -> Distribution:
    """Check a range table of the field at ``path`` and convert it to SI.

    ``convert(value) -> float`` is the field's own converter (units checked, finite), raising
    ValueError with a one-line reason. Raises :class:`RangeError`.
    """
    unknown = [key for key in spec if key not in _ALL_KEYS]
    if unknown:
        raise RangeError(f"{path}.{unknown[0]}", "unknown key in a range (expected dist with low, high "
                         "(uniform, loguniform), mean, sd (normal) or median, gsd (lognormal))")
    if "dist" not in spec:
        raise RangeError(f"{path}.dist", f"missing (a range needs dist = {_DIST_WORDS}, e.g. "
                         '{ dist = "loguniform", low = "1 cm", high = "10 cm" })')
    dist = spec["dist"]
    if dist not in DISTRIBUTIONS:
        raise RangeError(f"{path}.dist", f"{dist!r} is not allowed (expected {_DIST_WORDS})")
    needed = DISTRIBUTIONS[dist]
    for key in spec:
        if key != "dist" and key not in needed:
            raise RangeError(f"{path}.{key}", f"not used by dist = {dist!r} (expected {needed[0]} and {needed[1]})")
    values = {}
    for key in needed:
        if key not in spec:
            raise RangeError(f"{path}.{key}", f"missing (dist = {dist!r} needs {needed[0]} and {needed[1]})")
        raw = spec[key]
        try:
            if key in _DIMENSIONAL:
                values[key] = convert(raw)
            else:
                if isinstance(raw, bool) or not isinstance(raw, (int, float)) or not math.isfinite(raw):
                    raise ValueError(f"{raw!r} is not a finite number (expected a factor > 1, e.g. 2)")
                values[key] = float(raw)
        except ValueError as error:
            raise RangeError(f"{path}.{key}", str(error)) from None
    first, second = (values[k] for k in needed)
    if dist in ("uniform", "loguniform") and not first < second:
        raise RangeError(f"{path}.high", f"{_text(spec['high'])} is not above low = {_text(spec['low'])} "
                         "(expected low < high)")
    if dist == "loguniform" and not first > 0:
        raise RangeError(f"{path}.low", f"{_text(spec['low'])} is not positive (expected low > 0 for "
                         "loguniform; use uniform for a range that reaches zero)")
    if dist == "normal" and not second > 0:
        raise RangeError(f"{path}.sd", f"{_text(spec['sd'])} is not positive (expected sd > 0)")
    if dist == "lognormal":
        if not first > 0:
            raise RangeError(f"{path}.median", f"{_text(spec['median'])} is not positive (expected median > 0)")
        if not second > 1:
            raise RangeError(f"{path}.gsd", f"{second!r} is not above 1 (expected the geometric standard "
                             "deviation, a factor > 1, e.g. 2)")
    given = tuple((k, spec[k]) for k in needed)
    return Distribution(path, dist, first, second, given)


@dataclass(frozen=True)
class UncertainScene:
    """A scene with some fields uncertain.

    ``scene`` is the central scene: every uncertain field at the median of its distribution;
    ``ranges`` maps Scene attribute names (``d``, ``chi``, ...) to their distributions.
    """

    scene: object  # granudisp.pipeline.Scene
    ranges: dict[str, Distribution] = field(default_factory=dict)

    def at_median(self):
        """The central scene, with a note per uncertain field saying the single estimate uses
        its median (the plain ``granudisp estimate`` of a scenario with ranges)."""
        if not self.ranges:
            return self.scene
        medians = ", ".join(f"{dist.field} = {dist.median_text()}" for dist in self.ranges.values())
        note = (f"Some inputs are ranges; this single estimate takes each at its median ({medians}). "
                "Add --samples 10000 for the median and 5–95 % band of the results.")
        return replace(self.scene, notes=self.scene.notes + (note,))


