"""The one pint registry, and the one strict reader of user quantities (scenario fields, batch
cells, CSV headers), turning them into SI floats.

Units live only at the edges: ``"36 km/h"`` or a header ``flow.h [ft]`` is parsed here once
and becomes a float in SI units; nothing downstream imports pint. The registry takes a
noticeable fraction of a second to build, so it is built lazily, on the first unit that needs
it, and cached on disk by pint's own cache.

What a quantity is (the same for a scenario file and a batch cell)::

    quantity = [spaces] number [spaces] [unit] [spaces]        at most MAX_LENGTH characters
    number   = [+-] digits [. [digits]] [e [+-] digits]  |  [+-] . digits [e [+-] digits]
             | [+-] inf | infinity | nan                        (then refused unless allowed)
    unit     = any pint unit expression of names, * / ^ ** ( ) and exponents: "m^2/s", "km/h"

Nothing else is read: no decimal comma (``"1,5 m"``), no arithmetic in the number (``"2^2 m"``,
``"10**2 cm"``: write ``"4 m"``, ``"100 cm"``), no sums (``"1 m + 20 cm"``), no trailing
garbage, no control or invisible characters, no unit without a number. A literal whose value
overflows to infinity or underflows below the smallest normal float (in SI units) is refused
too, since it cannot be represented as written. Every refusal is a :class:`UnitError` with a
``kind`` (one of :data:`KINDS`) and a one-line message saying what was expected.

:func:`to_si_many` reads a whole batch column at C speed (pyarrow regex and casts, each
distinct unit text looked up once) and gives exactly the verdict of the scalar reader,
:func:`parse_quantity`, for every cell.
"""

from __future__ import annotations

import math
import re
import sys
import threading
import warnings
from dataclasses import dataclass
from functools import cache, lru_cache


@dataclass(frozen=True)
class Dimension:
    """A physical dimension a field must have, and the SI unit its floats are stored in."""

    name: str  # "a length"
    pint_dimensionality: str  # "[length]"
    si_unit: str  # "m"
    example: str  # '"1 m"'


LENGTH = Dimension("a length", "[length]", "m", '"1 m"')
SPEED = Dimension("a speed", "[length] / [time]", "m/s", '"10 m/s"')
DIFFUSIVITY = Dimension("a diffusivity", "[length] ** 2 / [time]", "m^2/s", '"1e-6 m^2/s"')
TIME = Dimension("a time", "[time]", "s", '"0.01 s"')
ACCELERATION = Dimension("an acceleration", "[length] / [time] ** 2", "m/s^2", '"9.81 m/s^2"')
ANGLE = Dimension("an angle", "", "rad", '"28 deg"')
MASS_FLOW = Dimension("a mass flow rate", "[mass] / [time]", "kg/s", '"2 kg/s"')
DENSITY = Dimension("a density", "[mass] / [length] ** 3", "kg/m^3", '"2500 kg/m^3"')

#: The kinds of :class:`UnitError`, so callers never parse the message.
KINDS = ("empty", "too-long", "syntax", "arithmetic", "no-number", "no-unit", "unknown-unit", "dimension",
         "non-finite", "too-large", "too-small")

#: The longest quantity text read (a real one is a few tens of characters; this bounds the work
#: spent on garbage, e.g. a megabyte cell).
MAX_LENGTH = 200

#: Below this magnitude (in SI units) a float is subnormal and has lost digits.
SMALLEST_NORMAL = sys.float_info.min


class UnitError(ValueError):
    """A quantity that cannot be read exactly, or has the wrong dimension.

    ``kind`` is one of :data:`KINDS`; ``str()`` is the one-line message.
    """

    def __init__(self, kind: str, message: str, text: str | None = None, problem: str | None = None):
        # problem: what is wrong without the quoted input or the expected form ("has dimension
        # [time]"), for callers that quote the input their own way (a CSV header's [unit])
        self.kind, self.message, self.text, self.problem = kind, message, text, problem
        super().__init__(message)

    def __eq__(self, other):  # two verdicts are the same when kind and message are
        return isinstance(other, UnitError) and (self.kind, self.message) == (other.kind, other.message)

    __hash__ = ValueError.__hash__


@cache
def registry():
    """The project's pint UnitRegistry, built on first use and cached on disk when possible."""
    import pint

    try:
        return pint.UnitRegistry(cache_folder=":auto:")
    except Exception:  # no writable cache folder: build it in memory
        return pint.UnitRegistry()


# ---------------------------------------------------------------------------- grammar
_NUMBER = r"[+-]?(?:[0-9]+(?:\.[0-9]*)?|\.[0-9]+)(?:[eE][+-]?[0-9]+)?"
_QUANTITY = re.compile(rf"(?P<number>{_NUMBER})[ \t]*(?P<unit>.*)")
_NON_FINITE = re.compile(r"(?P<number>[+-]?(?:infinity|inf|nan))(?![A-Za-z0-9_])[ \t]*(?P<unit>.*)", re.IGNORECASE)
_ARITHMETIC = re.compile(rf"(?P<op>\*\*|\^|\*|/|\+|-)[ \t]*(?P<other>{_NUMBER})(?![0-9A-Za-z_.])[ \t]*(?P<rest>.*)")
_DECIMAL_COMMA = re.compile(r"(?P<sign>[+-]?)(?P<whole>[0-9]+),(?P<fraction>[0-9]+)(?P<rest>.*)")
#: Unit tokens: a name, an exponent number, an operator, a parenthesis, spaces.
_TOKEN = re.compile(r"(?P<name>[^\W\d]\w*)|(?P<number>[0-9]+(?:\.[0-9]+)?)|(?P<op>\*\*|\^|\*|/)|(?P<paren>[()])"
                    r"|(?P<sign>[+-])|(?P<space>[ \t]+)")
_MAX_NESTING = 8
#: Spellings pint does not know, mapped to ones it does.
_SPELLINGS = {"²": "^2", "³": "^3", "°": " degree "}


def _shown(text: str) -> str:
    """``repr(text)``, shortened for a long text so a message stays one readable line."""
    if len(text) <= 60:
        return repr(text)
    return f"{text[:40]!r}… ({len(text)} characters)"


def _example(dimension: Dimension | None) -> str:
    return "a plain number, e.g. 0.5" if dimension is None else f"{dimension.name}, e.g. {dimension.example}"


def _unprintable(text: str) -> str | None:
    """The first control or invisible character of ``text`` (tabs and spaces are fine)."""
    if text.replace("\t", " ").isprintable():
        return None
    return next(c for c in text if c != "\t" and not c.isprintable())


def _check_unit_syntax(unit: str) -> str | None:
    """Why ``unit`` is not a unit expression (None when it is one), without asking pint."""
    tokens, position = [], 0
    while position < len(unit):
        match = _TOKEN.match(unit, position)
        if not match:
            return f"{unit[position]!r} is not allowed in a unit"
        if match.lastgroup != "space":
            tokens.append((match.lastgroup, match.group()))
        position = match.end()
    state = {"i": 0, "depth": 0}

    def peek():
        return tokens[state["i"]] if state["i"] < len(tokens) else (None, "")

    def take():
        state["i"] += 1
        return tokens[state["i"] - 1]

    def number() -> bool:
        if peek()[0] != "number":
            return False
        take()
        return True

    def exponent() -> str | None:
        if peek() == ("paren", "("):  # m^(1/2), m^(-1)
            take()
            if peek()[0] == "sign":
                take()
            if not number():
                return "an exponent must be a number, e.g. m^2"
            if peek() == ("op", "/"):
                take()
                if not number():
                    return "an exponent must be a number, e.g. m^(1/2)"
            if peek() != ("paren", ")"):
                return "unbalanced parentheses"
            take()
            return None
        if peek()[0] == "sign":
            take()
        return None if number() else "an exponent must be a number, e.g. m^2"

    def term() -> str | None:
        kind, text = peek()
        if kind == "name":
            take()
        elif kind == "paren" and text == "(":
            take()
            state["depth"] += 1
            if state["depth"] > _MAX_NESTING:
                return "parentheses nested too deeply"
            problem = expression()
            if problem:
                return problem
            if peek() != ("paren", ")"):
                return "unbalanced parentheses"
            take()
            state["depth"] -= 1
        elif kind is None:
            return "a unit is missing after an operator"
        else:
            return f"unexpected {text!r}" + (" (a number belongs before the unit)" if kind == "number" else "")
        if peek()[0] == "op" and peek()[1] in ("^", "**"):
            take()
            return exponent()
        return None

    def expression() -> str | None:
        # "1/s", "1/(m s)": a reciprocal (the unit granudisp itself writes for a rate)
        if peek() == ("number", "1") and state["i"] + 1 < len(tokens) and tokens[state["i"] + 1] == ("op", "/"):
            take()
            take()
        problem = term()
        while not problem:
            kind, text = peek()
            if kind is None or (kind, text) == ("paren", ")"):
                return None
            if kind == "op" and text in ("*", "/"):
                take()
            elif kind == "op":
                return f"unexpected {text!r}"
            problem = term()  # a space between two units multiplies them, as in "N m"
        return problem

    problem = expression()
    if not problem and state["i"] < len(tokens):
        problem = "unbalanced parentheses" if tokens[state["i"]] == ("paren", ")") else \
            f"unexpected {tokens[state['i']][1]!r}"
    return problem


#: The units most files are written in, with their factors to the SI unit of each dimension
#: (keyed by ``(unit, si_unit)``) exactly as pint gives them: tests/test_units.py compares every
#: entry with pint's own factor, bit for bit. A scenario or a batch header in these units is
#: read without importing pint, whose import and registry were about 0.25 s of a command's
#: 0.6 s start-up (benchmarks/bench_startup.py). Any other unit, or one of these asked for as
#: another dimension, goes to pint as before, errors and all.
COMMON_FACTORS = {
    ("m", "m"): 1.0, ("cm", "m"): 0.01, ("mm", "m"): 0.001, ("um", "m"): 1e-06, ("µm", "m"): 1e-06,
    ("km", "m"): 1000.0,
    ("m/s", "m/s"): 1.0, ("cm/s", "m/s"): 0.01, ("mm/s", "m/s"): 0.001, ("km/h", "m/s"): 0.2777777777777778,
    ("m^2/s", "m^2/s"): 1.0, ("cm^2/s", "m^2/s"): 0.0001, ("mm^2/s", "m^2/s"): 1e-06,
    ("s", "s"): 1.0, ("ms", "s"): 0.001, ("min", "s"): 60.0, ("h", "s"): 3600.0,
    ("m/s^2", "m/s^2"): 1.0,
    ("deg", "rad"): 0.017453292519943295, ("degree", "rad"): 0.017453292519943295, ("rad", "rad"): 1.0,
    ("kg/s", "kg/s"): 1.0, ("kg/h", "kg/s"): 0.0002777777777777778, ("t/h", "kg/s"): 0.2777777777777778,
    ("kg/m^3", "kg/m^3"): 1.0, ("g/cm^3", "kg/m^3"): 999.9999999999999,  # pint's product of 1e-3 and 1e6
}


#: Held while a cell's unit is looked up in pint's registry and while the process-wide warning
#: filters are changed to read a cell: neither is thread-safe, and batch reads chunks on several
#: threads. (The one-scene paths, which run on one thread, do not take it.)
_SHARED_STATE_LOCK = threading.Lock()


@lru_cache(maxsize=4096)
def _unit_factor(unit: str, dimension: Dimension) -> float | tuple[str, str]:
    """The factor from ``unit`` to ``dimension.si_unit``, or ``(kind, problem)`` when the unit
    is not one of that dimension. Cached: a batch column looks each distinct unit up once."""
    bad = _unprintable(unit)
    if bad is not None:
        return "syntax", f"contains the invisible character U+{ord(bad):04X}"
    for spelling, meant in _SPELLINGS.items():
        unit = unit.replace(spelling, meant)
    unit = unit.strip(" \t")
    problem = _check_unit_syntax(unit)
    if problem:
        return "syntax", problem
    common = COMMON_FACTORS.get((unit, dimension.si_unit))
    if common is not None:
        return common
    return _pint_factor(unit, dimension)


#: Names of the composite dimensions a user is likely to meet, for the message that a unit has
#: the wrong one ("[current] * [time]" alone does not say it is a charge, pint's "e").
_COMPOSITE_DIMENSIONS = {
    frozenset({("[length]", 1), ("[time]", -1)}): "a speed",
    frozenset({("[length]", 1), ("[time]", -2)}): "an acceleration",
    frozenset({("[length]", 2), ("[time]", -1)}): "a diffusivity",
    frozenset({("[length]", 3), ("[time]", -1)}): "a volume flow rate",
    frozenset({("[mass]", 1), ("[time]", -1)}): "a mass flow rate",
    frozenset({("[mass]", 1), ("[length]", -3)}): "a density",
    frozenset({("[time]", -1)}): "a rate",
    frozenset({("[length]", 2)}): "an area",
    frozenset({("[length]", 3)}): "a volume",
    frozenset({("[current]", 1), ("[time]", 1)}): "a charge",
    frozenset({("[mass]", 1), ("[length]", 1), ("[time]", -2)}): "a force",
    frozenset({("[mass]", 1), ("[length]", -1), ("[time]", -2)}): "a pressure",
}


def _pint_factor(unit: str, dimension: Dimension) -> float | tuple[str, str]:
    """:func:`_unit_factor` of a unit whose syntax has been checked, from pint's registry."""
    import pint

    try:
        # one lookup at a time (cached: each distinct unit is looked up once)
        with _SHARED_STATE_LOCK, warnings.catch_warnings():
            ureg = registry()
            warnings.simplefilter("ignore")
            parsed = ureg.parse_units(unit)
            if dimension is ANGLE:
                root_factor, root = ureg.get_root_units(parsed)
                if dict(root._units) != {"radian": 1}:
                    return "dimension", "is not an angle"
            elif parsed.dimensionality != ureg.get_dimensionality(dimension.pint_dimensionality):
                named = _COMPOSITE_DIMENSIONS.get(frozenset(dict(parsed.dimensionality).items()))
                return "dimension", f"has dimension {parsed.dimensionality}" + (f", that of {named}" if named else "")
            factor = float(ureg.Quantity(1.0, parsed).to(dimension.si_unit).magnitude)
    except pint.errors.UndefinedUnitError as error:
        names = getattr(error, "unit_names", None) or ()
        names = [names] if isinstance(names, str) else list(names)
        return "unknown-unit", f"unknown unit {names[0]!r}" if names else "unknown unit"
    except (OverflowError, ZeroDivisionError):
        return "too-large", "has a conversion factor too large for a float"
    except Exception as error:  # pint's parser raises assorted errors for odd expressions
        return "syntax", f"cannot be read as a unit ({type(error).__name__})"
    if not math.isfinite(factor) or factor == 0.0:
        return "too-large", "has a conversion factor too large for a float"
    return factor


def _unit_error(kind: str, problem: str, text: str, dimension: Dimension, header: bool = False) -> UnitError:
    expected = f"(expected {_example(dimension)})"
    if kind == "dimension":
        return UnitError(kind, f"{_shown(text)} {problem} {expected}", text, problem)
    what = f"unit {_shown(text)}" if header else _shown(text)
    return UnitError(kind, f"cannot read {what}: {problem} {expected}", text, problem)


def _check_text(text: str, dimension: Dimension | None) -> str:
    """Length and characters of a quantity or unit text; return it without surrounding spaces."""
    if len(text) > MAX_LENGTH:
        raise UnitError("too-long", f"{_shown(text)} is too long (expected {_example(dimension)}, at most "
                        f"{MAX_LENGTH} characters)", text)
    bad = _unprintable(text)
    if bad is not None:
        raise UnitError("syntax", f"{_shown(text)} contains the invisible character U+{ord(bad):04X} "
                        f"(expected {_example(dimension)})", text)
    stripped = text.strip(" \t")
    if not stripped:
        raise UnitError("empty", f"is empty (expected {_example(dimension)})", text)
    return stripped


# ------------------------------------------------------------------------- the reader
def parse_quantity(text: str, dimension: Dimension | None, *, default_unit: str | None = None,
                   finite: bool = True) -> float:
    """Read ``text`` as a number with a unit of ``dimension`` and return it in SI units.

    ``dimension`` None: a plain number (a unit is an error). ``default_unit``: the unit of a
    bare number (a batch column's header unit); without it a bare number is an error, since
    the user must say what unit they mean. ``finite``: refuse ``inf`` (``nan`` is always
    refused). Raises :class:`UnitError`.

    >>> parse_quantity("36 km/h", SPEED)
    10.0
    >>> parse_quantity("2^2 m", LENGTH)
    Traceback (most recent call last):
    ...
    granudisp.units.UnitError: '2^2 m' has arithmetic in its number (expected one decimal number, e.g. "4 m")
    """
    stripped = _check_text(text, dimension)
    match = _QUANTITY.fullmatch(stripped) or _NON_FINITE.fullmatch(stripped)
    if not match:
        raise _no_number(text, stripped, dimension)
    number, unit = match["number"], match["unit"]
    if unit[:1] == "," and unit[1:2].isdigit() and "," not in unit[1:]:
        raise _decimal_comma(text, stripped, dimension)
    arithmetic = _ARITHMETIC.fullmatch(unit)
    if arithmetic:
        raise _arithmetic(text, number, arithmetic, dimension)
    if unit[:1] in ("e", "E") and unit[1:2] in ("", " ", "\t") and stripped[len(number):len(number) + 1] == unit[:1]:
        # "3e": pint reads e as the elementary charge; the user most likely left an exponent out
        raise UnitError("syntax", f"{_shown(text)} has an exponent without its digits (expected "
                        f"{_example(dimension)}; an exponent is written 3e2 for 300)", text)
    value = float(number)
    if math.isnan(value):
        raise UnitError("non-finite", f"{_shown(text)} is not a finite number", text)
    literal_infinity = math.isinf(value) and match.re is _NON_FINITE
    if literal_infinity and finite:
        raise UnitError("non-finite", f"{_shown(text)} is not a finite number", text)
    if not unit:
        if dimension is None:
            factor = 1.0
        elif default_unit is not None:
            factor = si_factor(default_unit, dimension)
        else:
            raise UnitError("no-unit", f"{_shown(text)} has no unit (expected {_example(dimension)})", text)
    elif dimension is None:
        raise UnitError("dimension", f"{_shown(text)} has a unit, but the field is a plain number "
                        f"(expected {_example(dimension)})", text)
    else:
        factor = _unit_factor(unit, dimension)
        if isinstance(factor, tuple):
            raise _unit_error(*factor, text, dimension)
    si = value * factor
    if literal_infinity:
        return si
    if math.isinf(si):
        raise UnitError("too-large", f"{_shown(text)} is too large for a float (expected {_example(dimension)}, "
                        f"below about 1.8e308 in SI units)", text)
    if abs(si) < SMALLEST_NORMAL and _MANTISSA_NONZERO.match(number):
        raise UnitError("too-small", f"{_shown(text)} is too small for a float to hold exactly (expected "
                        f"{_example(dimension)}, zero or at least about 2.2e-308 in SI units)", text)
    return si


_MANTISSA_NONZERO = re.compile(r"[^eE]*[1-9]")


def _no_number(text: str, stripped: str, dimension: Dimension | None) -> UnitError:
    if _DECIMAL_COMMA.fullmatch(stripped):
        return _decimal_comma(text, stripped, dimension)
    if dimension is not None and isinstance(_unit_factor(stripped, dimension), float):
        example = f'"1 {stripped}"'
        return UnitError("no-number", f"{_shown(text)} has no number (expected a number before the unit, e.g. "
                         f"{example})", text)
    return UnitError("syntax", f"cannot read {_shown(text)} (expected {_example(dimension)})", text)


def _decimal_comma(text: str, stripped: str, dimension: Dimension | None) -> UnitError:
    match = _DECIMAL_COMMA.fullmatch(stripped)
    example = f'"{match["sign"]}{match["whole"]}.{match["fraction"]}{match["rest"]}"' if match else \
        (dimension.example if dimension else "0.5")
    return UnitError("syntax", f"{_shown(text)} is not a number with a unit (expected a decimal point, "
                     f"e.g. {example})", text)


def _arithmetic(text: str, number: str, match: re.Match, dimension: Dimension | None) -> UnitError:
    """``2^2 m``: say what single number was meant, when it can be computed."""
    a, b, op = float(number), float(match["other"]), match["op"]
    try:
        with _SHARED_STATE_LOCK, warnings.catch_warnings():
            warnings.simplefilter("ignore")
            value = {"^": lambda: a ** b, "**": lambda: a ** b, "*": lambda: a * b, "/": lambda: a / b,
                     "+": lambda: a + b, "-": lambda: a - b}[op]()
        ok = isinstance(value, float) and math.isfinite(value)
    except (OverflowError, ZeroDivisionError, ValueError):
        ok = False
    rest = match["rest"]
    # the computed number is an example only where the rest is a unit ('2^2 m' -> "4 m"), not
    # more of the number ('2020-01-01', a date, read as 2020 - 01 and "-01")
    if ok and (not rest or not re.match(r"\s*[-+*/^\d.]", rest)):
        example = f'"{value:.15g}{" " + rest if rest else ""}"'
    else:
        example = dimension.example if dimension else "0.5"
    return UnitError("arithmetic", f"{_shown(text)} has arithmetic in its number (expected one decimal number, "
                     f"e.g. {example})", text)


def to_si(value, dimension: Dimension, *, finite: bool = True) -> float:
    """Convert a user quantity (a string with its unit) to a float in ``dimension.si_unit``.

    A bare number is refused (kind no-unit): the user must say what unit they mean; a boolean,
    an array, a table or a date/time (a TOML value that is no quantity) is refused as what it is
    (kind syntax). See :func:`parse_quantity` for what is read.

    >>> to_si("36 km/h", SPEED)
    10.0
    """
    if isinstance(value, bool):  # before the numbers: a bool is an int
        raise UnitError("syntax", f"{str(value).lower()} is a boolean, not a quantity (expected {_example(dimension)})")
    if isinstance(value, (int, float)):
        raise UnitError("no-unit", f"bare number {value!r} has no unit (expected {_example(dimension)})")
    if not isinstance(value, str):
        import datetime

        if isinstance(value, (datetime.date, datetime.time)):
            shown, what = value.isoformat(), "a date/time"
        else:
            shown = repr(value)
            shown = shown if len(shown) <= 40 else shown[:37] + "..."
            what = {"list": "an array", "tuple": "an array", "dict": "a table"}.get(type(value).__name__,
                                                                                     f"a {type(value).__name__}")
        raise UnitError("syntax", f"{shown} is {what}, not a quantity (expected {_example(dimension)})")
    return parse_quantity(value, dimension, finite=finite)


def plain_number(value, *, finite: bool = True) -> float:
    """A plain number given as a number (a TOML integer or float), as a float.

    Refused with a :class:`UnitError`: a bool or a string (``"is not a number"``, kind
    syntax), nan (and inf unless ``finite`` is False; kind non-finite), an integer too large
    for a float (kind too-large; a 400-digit TOML integer), a nonzero value below the smallest
    normal float (kind too-small).
    """
    if isinstance(value, bool) or not isinstance(value, (int, float)):
        kind_of = type(value).__name__
        shown = (_shown(value) if isinstance(value, str) else repr(value) if isinstance(value, bool) else
                 {"list": "an array", "dict": "a table"}.get(kind_of, f"a {kind_of}"))  # TOML's words
        raise UnitError("syntax", f"{shown} is not a number (expected a plain number, e.g. 0.5)")
    if isinstance(value, int):
        try:
            number = float(value)
        except OverflowError:
            digits = int(value.bit_length() * math.log10(2)) + 1
            raise UnitError("too-large", f"an integer of about {digits} digits is too large for a float "
                            "(expected a plain number below about 1.8e308)") from None
    else:
        number = value
    if math.isnan(number) or (math.isinf(number) and finite):
        raise UnitError("non-finite", f"{number!r} is not a finite number")
    if number != 0.0 and abs(number) < SMALLEST_NORMAL:
        raise UnitError("too-small", f"{number!r} is too small for a float to hold exactly (expected a plain "
                        "number, zero or at least about 2.2e-308)")
    return number


def si_factor(unit_text: str, dimension: Dimension) -> float:
    """Factor that converts numbers in ``unit_text`` to ``dimension.si_unit`` (e.g. "mm" -> 1e-3).

    Used for CSV headers, where one unit applies to a whole column and is parsed once.
    Raises :class:`UnitError` (kinds syntax, unknown-unit, dimension, too-large, empty).
    """
    stripped = _check_text(unit_text, dimension)
    factor = _unit_factor(stripped, dimension)
    if isinstance(factor, tuple):
        raise _unit_error(*factor, unit_text, dimension, header=True)
    return factor


# --------------------------------------------------------------------------- columns
#: The number of a cell on the vectorised path (the whole first word must be one).
_PLAIN_NUMBER = rf"^{_NUMBER}$"


def to_si_many(cells, dimension: Dimension | None, header_unit: str | None = None, *,
               finite: bool = True):
    """Read a column of quantity texts: ``(values, errors)``.

    ``values``: float64 array in SI units, nan where a cell is empty (not given) or wrong;
    ``errors``: ``{index: UnitError}`` for the wrong cells. For every non-empty cell the verdict
    (value, or error kind and message) is exactly that of
    ``parse_quantity(cell, dimension, default_unit=header_unit, finite=finite)``.

    ``cells``: a sequence of str (None counts as empty), a pyarrow string array (chunked or
    not), or a pyarrow float64 array (a Parquet or DataFrame column: each number is read as its
    shortest round-trip text would be, and null and NaN are empty cells). Plain numbers
    and ``number unit`` cells are read with pyarrow's regex and float cast; each distinct unit
    text is looked up once; the rare cells outside that form (and every wrong cell, for its
    message) go through :func:`parse_quantity`, once per distinct text. A header unit that
    cannot be read raises its :class:`UnitError` (the whole column is wrong, not one cell).
    """
    import numpy as np
    import pyarrow as pa
    import pyarrow.compute as pc

    if dimension is None and header_unit is not None:
        raise ValueError("a plain-number column has no header unit")
    header_factor = None if header_unit is None else si_factor(header_unit, dimension)
    if isinstance(cells, pa.ChunkedArray):
        cells = cells.combine_chunks()
    array = cells if isinstance(cells, pa.Array) else pa.array(cells, type=pa.string())
    if array.type == pa.float64():  # not float32: its shortest text is not its float64 value
        return _numbers_to_si(array, dimension, header_unit, header_factor, finite)
    if array.type != pa.string():
        array = array.cast(pa.string())
    n = len(array)
    values = np.full(n, np.nan)
    errors: dict[int, UnitError] = {}
    if n == 0:
        return values, errors

    def to_numpy_bool(a):
        return a.to_numpy(zero_copy_only=False).astype(bool, copy=False)

    # The common cells, "number" or "number unit" (one space after the number), are read here
    # with pyarrow; a cell is taken only when parse_quantity would give it the same value, and
    # every other cell (empty, other layouts, every error) is left to parse_quantity below.
    trimmed = pc.utf8_trim(array, " \t")
    parts = pc.split_pattern(trimmed, " ", max_splits=1)
    words = pc.list_flatten(parts)
    offsets = parts.offsets.to_numpy()
    starts = offsets[:-1] - offsets[0]  # positions in words (a sliced list array need not start at 0)
    counts = pc.fill_null(pc.list_value_length(parts), 0).to_numpy(zero_copy_only=False)
    first = words.take(pa.array(np.minimum(starts, max(len(words) - 1, 0)))) if len(words) else \
        pa.nulls(n, pa.string())
    fast = to_numpy_bool(pc.fill_null(pc.match_substring_regex(first, _PLAIN_NUMBER), False))
    fast &= to_numpy_bool(pc.fill_null(pc.less_equal(pc.utf8_length(array), MAX_LENGTH), False))
    fast &= counts >= 1
    done = np.zeros(n, dtype=bool)
    if fast.any():
        numbers = pc.cast(pc.if_else(pa.array(fast), first, "0"), pa.float64()).to_numpy(zero_copy_only=False)
        second = words.take(pa.array(np.where(counts == 2, starts + 1, 0))) if len(words) else first
        unit_text = pc.utf8_ltrim(pc.if_else(pa.array(counts == 2), second, ""), " \t")
        encoded = pc.dictionary_encode(unit_text)
        distinct = encoded.dictionary.to_pylist()
        codes = encoded.indices.to_numpy(zero_copy_only=False)
        factors = np.full(len(distinct), np.nan)  # nan: the unit needs parse_quantity (for its error)
        for code, unit in enumerate(distinct):
            if unit == "":
                factors[code] = 1.0 if dimension is None else (np.nan if header_factor is None else header_factor)
            elif dimension is not None and not _ARITHMETIC.fullmatch(unit) and unit[:1] != ",":
                factor = _unit_factor(unit, dimension)
                if isinstance(factor, float):
                    factors[code] = factor
        with np.errstate(invalid="ignore", over="ignore"):  # overflow and nan go to parse_quantity
            si = numbers * factors[codes]
            # zero and subnormal results go to parse_quantity, which tells 0 from an underflow
            good = fast & np.isfinite(si) & (np.abs(si) >= SMALLEST_NORMAL)
        values[good] = si[good]
        done |= good
    rest = np.flatnonzero(~done)
    if rest.size:
        verdicts: dict[str, float | UnitError] = {}
        for i, cell in zip(rest.tolist(), array.take(pa.array(rest)).to_pylist()):
            if cell is None or not cell.strip(" \t"):
                continue  # empty: not given
            verdict = verdicts.get(cell)
            if verdict is None:
                try:
                    verdict = parse_quantity(cell, dimension, default_unit=header_unit, finite=finite)
                except UnitError as error:
                    verdict = error
                verdicts[cell] = verdict
            if isinstance(verdict, UnitError):
                errors[i] = verdict
            else:
                values[i] = verdict
    return values, errors


def _numbers_to_si(array, dimension: Dimension | None, header_unit: str | None, header_factor: float | None,
                   finite: bool):
    """:func:`to_si_many` of a float64 pyarrow array (a Parquet or DataFrame column): the
    verdicts of the cells' shortest round-trip texts, which is what the text path reads. A
    finite normal result is the number times the header's factor, as the text path computes it
    (the text reads back as the same float); null and NaN are empty cells; every other cell
    (zero, a subnormal or infinite number or result, a bare number without a header unit) goes
    through the text path for its value or its message."""
    import numpy as np
    import pyarrow as pa

    numbers = array.to_numpy(zero_copy_only=False)  # null -> nan
    values = np.full(len(array), np.nan)
    factor = 1.0 if dimension is None else header_factor
    if factor is not None:
        with np.errstate(invalid="ignore", over="ignore"):
            si = numbers * factor
            good = np.isfinite(si) & (np.abs(si) >= SMALLEST_NORMAL)
        values[good] = si[good]
    else:
        good = np.zeros(len(array), dtype=bool)
    rest = np.flatnonzero(~good & ~np.isnan(numbers))
    errors: dict[int, UnitError] = {}
    if rest.size:
        text = array.take(pa.array(rest)).cast(pa.string())
        rest_values, rest_errors = to_si_many(text, dimension, header_unit, finite=finite)
        values[rest] = rest_values
        errors = {int(rest[i]): error for i, error in rest_errors.items()}
    return values, errors
