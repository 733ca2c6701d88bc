"""The enhancement factor f(alpha) of both closed models, as a table (paper Eq. 17, Fig. 2).

``D_eff = D_mean (1 + f Pe^2)`` on the power family ``v ∝ 1 - s**alpha`` (paper Eq. 16):

    D ∝ |dv/dz| (Savage–Dai):  f = alpha / (2 (4 - alpha)(4 + alpha))   (infinite for alpha >= 4)
    D constant:                f = 2 / (3 (9 + 9 alpha + 2 alpha^2))

The numbers come straight from :func:`granudisp.physics.dispersion.enhancement_savage_dai` and
:func:`~granudisp.physics.dispersion.enhancement_constant`; nothing is rounded here.

>>> rows = enhancement_rows(parse_alpha_spec("1:2:0.5"))
>>> [(r.alpha, r.case) for r in rows]
[(1.0, 'couette'), (1.5, 'bagnold'), (2.0, 'poiseuille')]
>>> rows[1].savage_dai == 3 / 55
True
"""

from __future__ import annotations

import csv
import io
import math
from dataclasses import dataclass

import numpy as np

from .physics.dispersion import enhancement_constant, enhancement_savage_dai
from .physics.profiles import NAMED_SHAPES

#: More rows than this is almost certainly a typo in the step (and would flood the terminal).
MAX_ROWS = 100_000
#: CSV header of ``granudisp table enhancement --format csv`` (the contract).
CSV_COLUMNS = ("alpha", "enhancement_savage_dai", "enhancement_constant", "case")
#: The named power-family shapes by exponent: alpha -> case label.
CASES = {alpha: name for name, alpha in NAMED_SHAPES.items()}
#: Exact values at the named shapes, for the readable table (both models, as fractions).
EXACT = {1.0: ("1/30", "1/30"), 1.5: ("3/55", "2/81"), 2.0: ("1/12", "2/105")}


class AlphaSpecError(ValueError):
    """A malformed ``--alpha`` value; ``str()`` is one line saying what was expected."""


@dataclass(frozen=True)
class EnhancementRow:
    alpha: float
    savage_dai: float  # f for D ∝ |dv/dz|; inf for alpha >= 4
    constant: float  # f for constant D
    case: str  # "couette", "bagnold", "poiseuille" or ""


def _number(text: str, spec: str) -> float:
    try:
        value = float(text)
    except ValueError:
        raise AlphaSpecError(f"{spec!r}: {text.strip()!r} is not a number (expected start:stop:step, "
                             "e.g. 0.5:3.5:0.25, or a list, e.g. 1,1.5,2)") from None
    if not math.isfinite(value):
        raise AlphaSpecError(f"{spec!r}: {text.strip()!r} is not a finite number")
    return value


def _tidy(x: float) -> float:
    """``start + k step`` with the binary noise of the multiplication removed (0.7000000000000001
    -> 0.7): the float nearest the decimal value the user meant, at 12 significant digits."""
    return float(f"{x:.12g}")


def parse_alpha_spec(spec: str) -> np.ndarray:
    """Exponents from ``start:stop:step`` (stop included when it lies on the grid), a comma
    list ``1,1.5,2`` or a single value. Every alpha must be positive. Raises
    :class:`AlphaSpecError` with a one-line reason.

    >>> parse_alpha_spec("0.5:1.5:0.25").tolist()
    [0.5, 0.75, 1.0, 1.25, 1.5]
    >>> parse_alpha_spec("0.1:0.3:0.1").tolist()
    [0.1, 0.2, 0.3]
    """
    text = spec.strip()
    if not text:
        raise AlphaSpecError("'' is empty (expected start:stop:step, e.g. 0.5:3.5:0.25)")
    if ":" in text:
        parts = text.split(":")
        if len(parts) != 3:
            raise AlphaSpecError(f"{spec!r} is not a range (expected start:stop:step, e.g. 0.5:3.5:0.25)")
        start, stop, step = (_number(p, spec) for p in parts)
        if step <= 0:
            raise AlphaSpecError(f"{spec!r}: the step {step!r} must be positive")
        if stop < start:
            raise AlphaSpecError(f"{spec!r}: stop {stop!r} is below start {start!r} (expected start <= stop)")
        # Count the grid points with a relative slack, so 0.5:3.5:0.1 includes 3.5.
        count = math.floor((stop - start) / step * (1 + 1e-12) + 1e-9) + 1
        if count > MAX_ROWS:
            shown = f"about {count:.2g}" if count > 1e6 else str(count)  # (the count's slack shows in 18 digits)
            raise AlphaSpecError(f"{spec!r} gives {shown} values (expected at most {MAX_ROWS}; is the step right?)")
        values = [_tidy(start + k * step) for k in range(count)]
    else:
        values = [_number(p, spec) for p in text.split(",")]
    alpha = np.array(values, dtype=float)
    bad = alpha[alpha <= 0]
    if bad.size:
        raise AlphaSpecError(f"{spec!r}: alpha = {float(bad[0])!r} is not positive (expected alpha > 0, "
                             "e.g. 0.5:3.5:0.25)")
    return alpha


def enhancement_rows(alpha) -> list[EnhancementRow]:
    """One row per exponent: f for both models, exactly as the closed forms give them."""
    alpha = np.asarray(alpha, dtype=float)
    sd, const = enhancement_savage_dai(alpha), enhancement_constant(alpha)
    return [EnhancementRow(float(a), float(s), float(c), CASES.get(float(a), ""))
            for a, s, c in zip(alpha, sd, const)]


def csv_text(rows: list[EnhancementRow]) -> str:
    """CSV with the columns :data:`CSV_COLUMNS`; numbers in full precision (repr), ``inf``
    where f diverges."""
    from .report import format_number

    buffer = io.StringIO()
    writer = csv.writer(buffer, lineterminator="\n")
    writer.writerow(CSV_COLUMNS)
    for row in rows:
        writer.writerow([format_number(row.alpha), format_number(row.savage_dai),
                         format_number(row.constant), row.case])
    return buffer.getvalue()


def print_table(rows: list[EnhancementRow], console) -> None:
    """A rich table of the rows, full precision, with the exact fractions at the named shapes."""
    from rich.table import Table

    table = Table(title="Enhancement factor f(α), 𝒟 = D̄ (1 + f Pe²)  (Christov & Stone 2014, Eq. 17)",
                  title_justify="left", header_style="bold")
    table.add_column("α", justify="right")
    table.add_column("f, D ∝ γ̇ (Savage–Dai)", justify="right")
    table.add_column("f, D constant", justify="right")
    table.add_column("case", no_wrap=True)
    for row in rows:
        sd = "∞ (diverges)" if math.isinf(row.savage_dai) else repr(row.savage_dai)
        case = row.case
        if row.alpha in EXACT:
            case = f"{case} ({EXACT[row.alpha][0]}, {EXACT[row.alpha][1]})"
        table.add_row(repr(row.alpha), sd, repr(row.constant), case)
    console.print(table)
    if any(math.isinf(row.savage_dai) for row in rows):
        console.print("For D ∝ γ̇ and α ≥ 4 the diffusivity vanishes at the free surface so fast that V²/D "
                      "cannot be integrated: 𝒟 is infinite and Taylor–Aris dispersion does not apply.")
