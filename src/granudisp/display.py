"""How numbers are shown (full-precision CSV text, JSON values, readable units for people) and
the ``name [unit]`` convention of CSV headers (rows files and profile tables alike).

Domain-free (standard library only), so every layer may use it.
"""

from __future__ import annotations

import math
import re

#: A header cell: a name and an optional unit in brackets, e.g. ``flow.h [ft]`` or ``z [m]``.
HEADER = re.compile(r"^\s*(?P<name>[^\[\]]*?)\s*(?:\[(?P<unit>[^\[\]]*)\])?\s*$")


def format_number(value) -> str:
    """CSV text of a number: full precision (repr), ``inf`` for infinity, empty when absent."""
    if value is None:
        return ""
    value = float(value)
    if math.isnan(value):
        return ""
    return repr(value)


def json_value(value):
    """A number for JSON: None for absent or nan, "inf"/"-inf" for infinities (JSON has neither)."""
    if value is None or (isinstance(value, float) and math.isnan(value)):
        return None
    if isinstance(value, float) and math.isinf(value):
        return "inf" if value > 0 else "-inf"
    return value


# ------------------------------------------------------------------------ readable units
#: Display units per SI unit: (name, factor from SI), tried from the largest.
DISPLAY_UNITS = {
    "m": [("km", 1e3), ("m", 1.0), ("cm", 1e-2), ("mm", 1e-3), ("µm", 1e-6)],
    "m/s": [("m/s", 1.0), ("cm/s", 1e-2), ("mm/s", 1e-3)],
    "m^2/s": [("m²/s", 1.0), ("cm²/s", 1e-4), ("mm²/s", 1e-6)],
    "s": [("yr", 3.15576e7), ("d", 86400.0), ("h", 3600.0), ("min", 60.0), ("s", 1.0), ("ms", 1e-3)],
}


def readable_many(values, si_unit: str) -> list[str]:
    """:func:`readable` of every value of an array, the same texts, at about half the cost per
    value (the unit is chosen for all values at once; formatting each number is the rest): for
    batch warnings on many rows."""
    import numpy as np

    values = np.asarray(values, dtype=float).ravel()
    choices = DISPLAY_UNITS.get(si_unit)
    if not choices:
        return [readable(v, si_unit) for v in values.tolist()]
    factors = np.array([factor for _, factor in choices])
    names = [name for name, _ in choices]
    with np.errstate(invalid="ignore"):
        # the first unit (largest first) whose factor |value| reaches, else the smallest
        reached = np.abs(values)[:, None] >= factors[None, :]
    pick = np.where(reached.any(axis=1), reached.argmax(axis=1), len(choices) - 1)
    scaled = (values / factors[pick]).tolist()
    return [readable(v, si_unit) if not math.isfinite(v) else f"{x:.4g} {names[k]}"
            for v, x, k in zip(values.tolist(), scaled, pick.tolist())]


def readable(value, si_unit: str) -> str:
    """A number in the unit that keeps it near 1-1000, e.g. 12500 m -> '12.5 km'."""
    if value is None or (isinstance(value, float) and math.isnan(value)):
        return "—"
    if math.isinf(value):
        return "∞ (diverges)"
    choices = DISPLAY_UNITS.get(si_unit)
    if not choices:
        return f"{value:.4g}"
    for name, factor in choices:
        if abs(value) >= factor:
            return f"{value / factor:.4g} {name}"
    name, factor = choices[-1]
    return f"{value / factor:.4g} {name}"


def print_warnings(console, warnings) -> None:
    """Each warning as one ``warning:`` line on a rich ``console``, its text escaped: rich reads
    ``[words]`` as markup and drops them ("The [rheology] table is not used" printed as "The  table
    is not used"). rich is imported here, when something is printed, not with this module."""
    from rich.markup import escape

    for warning in warnings:
        console.print(f"[yellow]warning:[/yellow] {escape(warning)}")
