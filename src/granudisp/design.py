"""Design an experiment: the value of one scene field that just meets a target.

    granudisp design scenario.toml --vary flow.length --target regime=taylor

Varied fields (:data:`VARIABLES`): ``flow.length``, ``flow.h``, ``flow.mean_speed``,
``flow.incline``, ``material.d``. Targets (:func:`parse_target`): ``regime=taylor`` (or
``marginal``: t_adv/t_mix at least the Taylor or the marginal ratio), ``NAME>=VALUE [unit]`` or
``NAME<=VALUE [unit]`` for any numeric ``estimate`` column named without its unit (e.g.
``time_ratio>=10``, ``sigma_moments>=5 mm``), and ``ratio>=0.9`` (σ(t_adv)/√(2𝒟t_adv), the
moments over Taylor's width).

Method: a vectorised scan of the field over its valid range (a log grid of :data:`GRID` values,
one :func:`~granudisp.pipeline.run` with the moments; an angle on a linear grid), then
``scipy.optimize.brentq`` on the engine (one row per evaluation) between the grid values where
the target changes from unmet to met. Where the met values lie above the change, the answer is
the smallest value that meets it; below, the largest. The answer's scene is then estimated in
full (:func:`~granudisp.pipeline.estimate`). Where no value in the range meets the target, a
:class:`DesignError` names the range searched and the best value found there.

This module is an application (layer 5): no click, no printing; the command is ``cli/design.py``.
"""

from __future__ import annotations

import dataclasses
import math
import re
from dataclasses import dataclass, fields

import numpy as np

from . import units
from .model import DISTRIBUTION_ARRAYS, SI_UNITS, Result, Scene, SceneColumns
from .physics import spreading
from .pipeline import estimate, problems_of, run

#: The fields that can be varied: schema path -> (Scene attribute, search range in SI, log grid).
#: Ranges: wide enough for any laboratory or geophysical flow; the engine's own rules (grains
#: deep, dense-flow range of the incline, ...) refuse what is outside its validity.
VARIABLES = {
    "flow.length": ("length", (1e-3, 1e7), True),
    "flow.h": ("h", (1e-4, 1e3), True),
    "flow.mean_speed": ("mean_speed", (1e-4, 1e3), True),
    "flow.incline": ("incline", (math.radians(0.1), math.radians(89.9)), False),
    "material.d": ("d", (1e-6, 1.0), True),
}
#: Values in the scan of the range (a factor ~1.5 apart over ten decades).
GRID = 61
#: Values in the scan when the target needs the distribution (~0.1-1 s a row).
GRID_DISTRIBUTION = 21
#: brentq's tolerance on ln(value) (1e-6: six digits of the answer).
XTOL = 1e-6

_TARGET = re.compile(r"^\s*(?P<name>[A-Za-z_][A-Za-z0-9_]*)\s*(?P<op>>=|<=|=)\s*(?P<value>.+?)\s*$")
#: Numeric estimate columns by base name (the CSV column without its unit) -> (Result field, unit).
COLUMNS = {f.metadata["column"].split(" [")[0]: (f.name, f.metadata["unit"]) for f in fields(Result)
           if f.metadata.get("column") and f.metadata.get("unit") is not None}


class DesignError(ValueError):
    """A design that cannot be done (bad target, no value meets it); one line."""


@dataclass(frozen=True)
class Target:
    """``text`` as given; ``field`` the ColumnResults array compared; ``op`` ">=" or "<=";
    ``threshold`` in SI; ``words`` how the answer's sentence names it; ``unit`` the field's SI
    unit ("" for a ratio)."""

    text: str
    field: str
    op: str
    threshold: float
    words: str
    unit: str = ""

    def margin(self, out) -> np.ndarray:
        """How far each row of ``out`` (ColumnResults) meets the target (>= 0 met; -inf where
        the quantity is missing, e.g. no mixing time)."""
        if self.field == "sigma_ratio":
            value = out.sigma_moments / out.sigma_runout
        else:
            value = np.asarray(out[self.field], dtype=float)
        margin = value - self.threshold if self.op == ">=" else self.threshold - value
        return np.where(np.isfinite(margin), margin, -np.inf)


def _dimension_of(unit: str):
    for value in vars(units).values():
        if isinstance(value, units.Dimension) and value.si_unit == unit:
            return value
    return None


def parse_target(text: str, taylor_ratio: float = spreading.TAYLOR_RATIO,
                 marginal_ratio: float = spreading.MARGINAL_RATIO) -> Target:
    """Read a target (see the module docstring). Raises :class:`DesignError`."""
    match = _TARGET.match(text)
    if not match:
        raise DesignError(f"--target {text!r}: not a target (expected regime=taylor, NAME>=VALUE or NAME<=VALUE, "
                          "e.g. 'time_ratio>=10' or 'sigma_moments>=5 mm')")
    name, op, value = match["name"], match["op"], match["value"]
    if name == "regime":
        ratios = {"taylor": taylor_ratio, "marginal": marginal_ratio}
        if op != "=" or value.strip().lower() not in ratios:
            raise DesignError(f"--target {text!r}: expected regime=taylor or regime=marginal")
        level = value.strip().lower()
        return Target(text, "mixing_ratio", ">=", ratios[level],
                      f"regime {level} (t_adv/t_mix ≥ {ratios[level]:g})")
    if op == "=":
        raise DesignError(f"--target {text!r}: a number target needs >= or <= (e.g. {name}>={value})")
    if name == "ratio":
        field_name, unit = "sigma_ratio", ""
    elif name in COLUMNS:
        field_name, unit = COLUMNS[name]
    else:
        raise DesignError(f"--target {text!r}: {name!r} is not an estimate column (expected regime, ratio or one of "
                          f"{', '.join(COLUMNS)})")
    dimension = _dimension_of(unit) if unit else None
    try:
        threshold = units.parse_quantity(value, dimension, default_unit=dimension.si_unit if dimension else None)
    except units.UnitError as error:
        raise DesignError(f"--target {text!r}: {error}") from None
    words = f"{name} {'≥' if op == '>=' else '≤'} {threshold:g}{' ' + unit if unit else ''}"
    return Target(text, field_name, op, threshold, words, unit)


@dataclass(frozen=True)
class DesignResult:
    """The answer: ``variable`` (schema path) = ``value`` [``unit``], the ``extreme`` it is
    ("smallest" or "largest" value meeting the target), the target, the range searched and the
    part of it where the scene is valid, the answer's ``scene`` and its full ``result``, notes."""

    variable: str
    value: float
    unit: str
    extreme: str
    target: Target
    searched: tuple[float, float]
    valid: tuple[float, float]
    scene: Scene
    result: Result
    evaluations: int
    notes: tuple[str, ...] = ()


def with_value(scene: Scene, variable: str, value: float) -> Scene:
    """The scene with ``variable`` set to ``value`` (SI). The incline makes the speed come from the
    mu(I) rheology (the scene's speed and throughput dropped), a mean speed drops the incline and
    the throughput, as a batch column does."""
    attribute = VARIABLES[variable][0]
    changes = {attribute: float(value)}
    if attribute == "incline":
        changes.update(mean_speed=None, mass_flow_rate=None)
    elif attribute == "mean_speed":
        changes.update(incline=None, mass_flow_rate=None)
    return dataclasses.replace(scene, **changes)


def _columns(scene: Scene, variable: str, values: np.ndarray) -> SceneColumns:
    base = SceneColumns.from_scenes([with_value(scene, variable, float(values[0]))])
    n = values.size
    numeric = {name: np.repeat(col, n) for name, col in base.numeric.items()}
    numeric[VARIABLES[variable][0]] = np.asarray(values, dtype=float)
    return SceneColumns(profile=np.repeat(base.profile, n), diffusivity=np.repeat(base.diffusivity, n),
                        numeric=numeric, table=base.table)


def design(scene: Scene, variable: str, target: Target, low: float | None = None, high: float | None = None,
           taylor_ratio: float = spreading.TAYLOR_RATIO, marginal_ratio: float = spreading.MARGINAL_RATIO,
           method: str = "auto", distribution: bool = True) -> DesignResult:
    """The smallest (or largest) value of ``variable`` in its range (or [low, high], SI) at which
    the scene meets ``target``. ``distribution=False`` leaves the answer's distribution and
    residence-time columns empty (they cost ~0.1-1 s, tens of seconds before mixing at large Pe).
    Raises :class:`DesignError` when none does."""
    from scipy.optimize import brentq

    if variable not in VARIABLES:
        raise DesignError(f"--vary {variable!r}: not a field that can be varied (expected one of "
                          f"{', '.join(VARIABLES)})")
    attribute, (lo, hi), log = VARIABLES[variable]
    if scene.profile == "table" and attribute in ("h", "mean_speed"):
        raise DesignError(f"--vary {variable}: the scenario's profile is a table, which fixes the depth and the speed")
    lo = lo if low is None else low
    hi = hi if high is None else high
    if not 0 < lo < hi:
        raise DesignError(f"--vary {variable}: the range must be positive with LOW < HIGH")
    if attribute != "length" and scene.length is None:
        raise DesignError("the scenario has no flow.length: the targets are taken at the runout")
    unit = SI_UNITS[attribute]
    scan_distribution = target.field in DISTRIBUTION_ARRAYS
    count = GRID_DISTRIBUTION if scan_distribution else GRID
    grid = np.geomspace(lo, hi, count) if log else np.linspace(lo, hi, count)
    options = dict(method=method, taylor_ratio=taylor_ratio, marginal_ratio=marginal_ratio, moments=True,
                   distribution=scan_distribution)
    out = run(_columns(scene, variable, grid), **options)
    valid = out.error == ""
    evaluations = count
    if not valid.any():
        raise DesignError(f"--vary {variable}: no value in {_span(lo, hi, unit)} gives a valid scene (for example: "
                          f"{'; '.join(problems_of(out.error[count // 2]))})")
    margin = np.where(valid, target.margin(out), -np.inf)
    met = margin >= 0
    searched, valid_span = (lo, hi), (float(grid[valid].min()), float(grid[valid].max()))
    if not met.any():
        best = int(np.argmax(np.where(valid, margin, -np.inf)))
        closest = "" if not np.isfinite(margin[best]) else (
            f"; closest at {variable} = {grid[best]:.4g}{' ' + unit if unit else ''}, "
            f"{_field_words(target)} = {_value_at(out, target, best):.4g}{' ' + target.unit if target.unit else ''}")
        raise DesignError(f"no {variable} in {_span(lo, hi, unit)} meets {target.words} (valid scenes from "
                          f"{_span(*valid_span, unit)}{closest})")
    notes = []
    index = np.flatnonzero(met)
    if met[-1] and not met[0] or (met[0] and met[-1]) or (not met[0] and not met[-1]):
        extreme = "smallest"
        i = int(index[0])  # first value meeting it; the root lies between i - 1 and i
        j = i - 1
    else:
        extreme = "largest"
        i = int(index[-1])
        j = i + 1
    if not met[-1] and not met[0]:
        notes.append(f"the target is met only between {grid[index[0]]:.4g} and {grid[index[-1]]:.4g}"
                     f"{' ' + unit if unit else ''} of the range searched: the smallest value is given")
    elif met[0] and met[-1] and not met.all():
        notes.append("the target is met at both ends of the range searched but not everywhere between: the smallest "
                     "value is given")
    if j < 0 or j >= count or not valid[j]:
        value = float(grid[i])
        if met.all() or j < 0 or j >= count:
            notes.append(f"every {variable} down to the end of the range searched meets the target: the value is the "
                         f"range's end ({_span(lo, hi, unit)})" if extreme == "smallest" else
                         f"every {variable} up to the end of the range searched meets the target: the value is the "
                         f"range's end ({_span(lo, hi, unit)})")
        else:
            notes.append("the target changes where the scene stops being valid: the value is the last valid one")
    else:
        counter = [0]

        def g(u):
            counter[0] += 1
            x = math.exp(u) if log else u
            one = run(_columns(scene, variable, np.array([x])), **options)
            if one.error[0]:
                return -1.0
            m = float(target.margin(one)[0])
            return m if np.isfinite(m) else -1.0

        a, b = (math.log(grid[j]), math.log(grid[i])) if log else (grid[j], grid[i])
        root = brentq(g, a, b, xtol=XTOL if log else XTOL * abs(b), rtol=1e-12)
        evaluations += counter[0]
        # the met side of the bracket: brentq's root may sit a rounding on the unmet side
        value = math.exp(root) if log else root
        step = (1.0 + 2 * XTOL) if extreme == "smallest" else (1.0 - 2 * XTOL)
        for _ in range(4):
            if g(math.log(value) if log else value) >= 0:
                break
            value *= step
    best_scene = with_value(scene, variable, value)
    result = estimate(best_scene, method=method, taylor_ratio=taylor_ratio, marginal_ratio=marginal_ratio,
                      distribution=distribution or scan_distribution)
    return DesignResult(variable, value, unit, extreme, target, searched, valid_span, best_scene, result,
                        evaluations, tuple(notes))


def _span(lo, hi, unit) -> str:
    u = f" {unit}" if unit else ""
    return f"[{lo:.4g}, {hi:.4g}]{u}"


def _field_words(target: Target) -> str:
    return {"mixing_ratio": "t_adv/t_mix", "sigma_ratio": "ratio"}.get(target.field, target.field)


def _value_at(out, target: Target, i: int) -> float:
    if target.field == "sigma_ratio":
        return float(out.sigma_moments[i] / out.sigma_runout[i])
    return float(out[target.field][i])


def as_dict(answer: DesignResult) -> dict:
    """JSON-ready form (the estimate itself from :func:`granudisp.report.as_dict`)."""
    from .report import as_dict as result_dict

    return {
        "vary": answer.variable, "value": answer.value, "unit": answer.unit or "1", "extreme": answer.extreme,
        "target": answer.target.text, "target_words": answer.target.words,
        "searched": list(answer.searched), "valid": list(answer.valid), "evaluations": answer.evaluations,
        "notes": list(answer.notes), "estimate": result_dict(answer.result),
    }
