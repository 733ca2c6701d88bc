"""Ranges of scenario fields: the distributions a numeric field may be given as, and the
uncertain scene (a central scene plus the distributions) the scenario loader returns.

A range is a TOML table tagged by ``dist``; each distribution is one pydantic model (a tagged
union on ``dist``) with its parameters and its scipy.stats counterpart:

=============  =================  ============================================================
dist           parameters         scipy.stats, SI units
=============  =================  ============================================================
uniform        low < high         ``uniform(loc=low, scale=high - low)``
loguniform     0 < low < high     ``loguniform(low, high)``
normal         mean, sd > 0       ``norm(loc=mean, scale=sd)``
lognormal      median > 0, gsd>1  ``lognorm(s=ln gsd, scale=median)``
=============  =================  ============================================================

``low``, ``high``, ``mean``, ``sd`` and ``median`` carry the field's unit; ``gsd`` is a plain
factor. Sampling and bands are in :mod:`granudisp.uncertainty`; the README ("Uncertain
inputs") shows the TOML.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field, replace
from typing import Annotated, Any, ClassVar, Literal, Union

import numpy as np
from pydantic import BaseModel, BeforeValidator, ConfigDict, Field, TypeAdapter, ValidationError, ValidationInfo
from pydantic import model_validator

from .display import DISPLAY_UNITS, readable


class RangeError(ValueError):
    """A malformed range; ``field`` is its schema path (with the key), ``message`` says why."""

    def __init__(self, field: str, message: str):
        self.field, self.message = field, message
        super().__init__(f"{field}: {message}")


class _KeyProblem(ValueError):
    """Raised inside validation to name the range key a cross-parameter rule blames."""

    def __init__(self, key: str, message: str):
        self.key = key
        super().__init__(message)


def _text(value) -> str:
    return value if isinstance(value, str) else repr(value)


# ------------------------------------------------------------------------- range models
def _in_field_unit(value: Any, info: ValidationInfo) -> float:
    """A parameter in the field's unit, converted by the field's own converter (from the
    validation context): units checked, finite, SI."""
    return info.context["convert"](value)


def _factor(value: Any) -> float:
    """A plain finite number (the geometric standard deviation)."""
    if isinstance(value, bool) or not isinstance(value, (int, float)) or not math.isfinite(value):
        raise ValueError(f"{value!r} is not a finite number (expected a factor > 1, e.g. 2)")
    return float(value)


InFieldUnit = Annotated[float, BeforeValidator(_in_field_unit)]
Factor = Annotated[float, BeforeValidator(_factor)]


class _Range(BaseModel):
    """Common part of the range models: no other keys, parameters in SI once validated."""

    model_config = ConfigDict(extra="forbid", frozen=True)
    #: the two parameter names, in the order a :class:`Distribution` keeps them
    PARAMETERS: ClassVar[tuple[str, str]]

    @property
    def parameters(self) -> tuple[float, float]:
        return tuple(getattr(self, key) for key in self.PARAMETERS)

    @staticmethod
    def scipy(first: float, second: float):
        """The frozen scipy.stats distribution (SI units); scipy.stats imported here."""
        raise NotImplementedError


class UniformRange(_Range):
    """Uniform on [low, high]; median (low + high) / 2."""

    dist: Literal["uniform"]
    low: InFieldUnit
    high: InFieldUnit
    PARAMETERS: ClassVar = ("low", "high")

    @staticmethod
    def median(low: float, high: float) -> float:
        return 0.5 * (low + high)

    @staticmethod
    def scipy(low: float, high: float):
        from scipy import stats

        return stats.uniform(loc=low, scale=high - low)

    @model_validator(mode="after")
    def _ordered(self, info: ValidationInfo):
        if not self.low < self.high:
            given = info.context["given"]
            raise _KeyProblem("high", f"{_text(given['high'])} is not above low = {_text(given['low'])} "
                              "(expected low < high)")
        return self


class LogUniformRange(UniformRange):
    """ln x uniform on [ln low, ln high] (0 < low); median sqrt(low high)."""

    dist: Literal["loguniform"]

    @staticmethod
    def median(low: float, high: float) -> float:
        return math.exp(0.5 * (math.log(low) + math.log(high)))

    @staticmethod
    def scipy(low: float, high: float):
        from scipy import stats

        return stats.loguniform(low, high)

    @model_validator(mode="after")
    def _positive(self, info: ValidationInfo):
        if not self.low > 0:
            raise _KeyProblem("low", f"{_text(info.context['given']['low'])} is not positive (expected low > 0 "
                              "for loguniform; use uniform for a range that reaches zero)")
        return self


class NormalRange(_Range):
    """Normal with mean and standard deviation sd > 0; median = mean."""

    dist: Literal["normal"]
    mean: InFieldUnit
    sd: InFieldUnit
    PARAMETERS: ClassVar = ("mean", "sd")

    @staticmethod
    def median(mean: float, sd: float) -> float:
        return mean

    @staticmethod
    def scipy(mean: float, sd: float):
        from scipy import stats

        return stats.norm(loc=mean, scale=sd)

    @model_validator(mode="after")
    def _spread(self, info: ValidationInfo):
        if not self.sd > 0:
            raise _KeyProblem("sd", f"{_text(info.context['given']['sd'])} is not positive (expected sd > 0)")
        return self


class LogNormalRange(_Range):
    """ln x normal with mean ln median and standard deviation ln gsd (median > 0, gsd > 1)."""

    dist: Literal["lognormal"]
    median_: InFieldUnit = Field(alias="median")
    gsd: Factor
    PARAMETERS: ClassVar = ("median_", "gsd")

    @staticmethod
    def median(median: float, gsd: float) -> float:
        return median

    @staticmethod
    def scipy(median: float, gsd: float):
        from scipy import stats

        return stats.lognorm(s=math.log(gsd), scale=median)

    @model_validator(mode="after")
    def _shape(self, info: ValidationInfo):
        if not self.median_ > 0:
            raise _KeyProblem("median", f"{_text(info.context['given']['median'])} is not positive "
                              "(expected median > 0)")
        if not self.gsd > 1:
            raise _KeyProblem("gsd", f"{self.gsd!r} is not above 1 (expected the geometric standard deviation, "
                              "a factor > 1, e.g. 2)")
        return self


#: dist name -> its model (the tagged union's members, in the order messages list them)
RANGE_MODELS: dict[str, type[_Range]] = {
    "uniform": UniformRange, "loguniform": LogUniformRange, "normal": NormalRange, "lognormal": LogNormalRange}
#: dist name -> its two parameter names as written in TOML
DISTRIBUTIONS: dict[str, tuple[str, str]] = {
    name: tuple(model.model_fields[key].alias or key for key in model.PARAMETERS)
    for name, model in RANGE_MODELS.items()}
_ALL_KEYS = {"dist", *(key for pair in DISTRIBUTIONS.values() for key in pair)}
_DIST_WORDS = " | ".join(DISTRIBUTIONS)
_RANGE = TypeAdapter(Annotated[Union[tuple(RANGE_MODELS.values())], Field(discriminator="dist")])


def _one_line(path: str, spec: dict, error: ValidationError) -> RangeError:
    """The first problem pydantic found, as ``RangeError(path.key, message)`` (a key the
    distribution does not use first, as a reader would fix it first)."""
    details = error.errors(include_url=False)
    detail = min(details, key=lambda d: d["type"] != "extra_forbidden")
    kind, loc = detail["type"], detail["loc"]
    if kind == "union_tag_not_found":
        return RangeError(f"{path}.dist", f"missing (a range needs dist = {_DIST_WORDS}, e.g. "
                          '{ dist = "loguniform", low = "1 cm", high = "10 cm" })')
    if kind == "union_tag_invalid":
        return RangeError(f"{path}.dist", f"{spec['dist']!r} is not allowed (expected {_DIST_WORDS})")
    dist, key = spec["dist"], str(loc[-1]) if len(loc) > 1 else ""
    needed = DISTRIBUTIONS[dist]
    if kind == "extra_forbidden" and key not in _ALL_KEYS:
        return RangeError(f"{path}.{key}", "unknown key in a range (expected dist with low, high (uniform, "
                          "loguniform), mean, sd (normal) or median, gsd (lognormal))")
    if kind == "extra_forbidden":
        return RangeError(f"{path}.{key}", f"not used by dist = {dist!r} (expected {needed[0]} and {needed[1]})")
    if kind == "missing":
        return RangeError(f"{path}.{key}", f"missing (dist = {dist!r} needs {needed[0]} and {needed[1]})")
    cause = detail.get("ctx", {}).get("error")
    if isinstance(cause, _KeyProblem):
        key = cause.key
    return RangeError(f"{path}.{key}" if key else path, str(cause) if cause is not None else detail["msg"])


# -------------------------------------------------------------------------- distributions
@dataclass(frozen=True)
class Distribution:
    """The distribution of one scene field, parameters in SI units.

    ``first``/``second`` are (low, high), (mean, sd) or (median, gsd) as ``dist`` says;
    ``given`` keeps the user's values for reports, e.g. ``(("low", "1 cm"), ("high", "10 cm"))``.

    >>> d = Distribution("material.d", "loguniform", 0.01, 0.1)
    >>> round(d.median, 6)
    0.031623
    """

    field: str  # schema path, e.g. "material.d"
    dist: str
    first: float
    second: float
    given: tuple[tuple[str, object], ...] = ()
    unit: str = ""  # SI unit of the field ("" when dimensionless)

    @property
    def median(self) -> float:
        """The median (the central value the single estimate uses), SI units; closed form, so
        a single estimate never imports scipy.stats."""
        return RANGE_MODELS[self.dist].median(self.first, self.second)

    def frozen(self):
        """The scipy.stats distribution (SI units)."""
        return RANGE_MODELS[self.dist].scipy(self.first, self.second)

    def sample(self, rng: np.random.Generator, n: int) -> np.ndarray:
        """``n`` independent draws (SI units) from :meth:`frozen`, drawn with ``rng``."""
        return np.asarray(self.frozen().rvs(size=n, random_state=rng), dtype=float)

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


def parse_range(path: str, spec: dict, convert) -> Distribution:
    """Validate a range table of the field at ``path`` (the tagged union on ``dist``) and
    convert it to SI.

    ``convert(value) -> float`` is the field's own converter (units checked, finite), raising
    ValueError with a one-line reason. Raises :class:`RangeError` naming the key.
    """
    try:
        parsed = _RANGE.validate_python(spec, context={"convert": convert, "given": spec})
    except ValidationError as error:
        raise _one_line(path, spec, error) from None
    first, second = parsed.parameters
    return Distribution(path, parsed.dist, first, second, tuple((k, spec[k]) for k in DISTRIBUTIONS[parsed.dist]))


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


