"""Result -> CSV, JSON and a rich table. Every writer reads the same :class:`Result` fields.

CSV numbers are ``repr(float)``: the shortest string that reads back as the same float, so
nothing is lost between granudisp, a spreadsheet and a script. Infinite values (𝒟 for D ∝
|dv/dz| with alpha >= 4) are written ``inf``; a value that was not computed is empty. The
last CSV column, ``warnings``, says why a row's numbers are doubtful or missing (the same
column, from the same function, in ``estimate --format csv`` and ``batch``); with ``--check``
the check columns come just before it.

JSON is strict (``allow_nan=False``) and always a list, one object per scenario file: a
non-finite value is ``null`` and its reason is in that object's ``warnings``.
"""

from __future__ import annotations

import csv
import io
import json
import math
from dataclasses import fields

import numpy as np

from .checks import doubtful
from .display import DISPLAY_UNITS, format_number, print_warnings, readable  # noqa: F401
from .model import MIN_GRAINS_DEEP, MOMENT_WARN_ERROR, Result, moment_loss
from .physics import rheology

#: Separates the warnings of one row in the CSV ``warnings`` column.
WARNING_SEPARATOR = "; "

#: Results every valid row has, and those it has when a runout length is given: a non-finite
#: or zero value there means a float overflowed or underflowed, which the row must say.
_ALWAYS = ("v_mean", "D0", "D_mean", "Pe", "enhancement", "D_eff")
_WITH_LENGTH = ("t_diffusion", "t_advection", "time_ratio", "sigma_runout")
_POSITIVE = ("v_mean", "D0", "D_mean", "D_eff", "t_diffusion", "t_advection", "sigma_runout")


def _grains(count: float) -> str:
    """``"3.33 grains"``, ``"1 grain"``: the depth in grains as a warning writes it."""
    shown = f"{count:.3g}"
    return f"{shown} grain" if shown == "1" else f"{shown} grains"


def json_value(value):
    """A number for strict JSON: None for absent, nan or an infinity (JSON has none of them;
    the reason is in the warnings), else the value."""
    if value is None or (isinstance(value, float) and not math.isfinite(value)):
        return None
    return value


def warning_column(values: dict, good) -> np.ndarray:
    """The ``warnings`` CSV column: per row, why its numbers are doubtful or missing, joined by
    :data:`WARNING_SEPARATOR` (``""`` for none, and for a row with an error).

    ``values``: arrays by :class:`~granudisp.model.ColumnResults` name (``h``, ``length``,
    ``D_eff``, ``t_mix``, ...) plus ``d`` (grain diameter, nan when not given); ``good``: the
    rows without an error. The rules are :func:`granudisp.checks.doubtful`'s (what a single
    estimate warns about), plus a missing mixing time, a loose moment method and any result
    that overflowed or underflowed.
    """
    good = np.asarray(good, dtype=bool)
    n = good.size

    def col(name):
        value = values.get(name)
        return np.full(n, np.nan) if value is None else np.asarray(value, dtype=float).reshape(n)

    h, d, length, D_eff, alpha = col("h"), col("d"), col("length"), col("D_eff"), col("alpha")
    inertial = col("inertial_number")
    flags = doubtful(h, d, length, inertial, D_eff)
    low, high = rheology.DENSE_INERTIAL_RANGE
    texts: dict[int, list[str]] = {}  # only the rows with a warning (most rows have none)
    moment_error, skewness_error = col("moment_error"), col("skewness_error")
    with np.errstate(all="ignore"):
        rules = [
            (flags["shallow"], lambda i: f"only {_grains(h[i] / d[i])} deep (a continuum needs at least about "
                                         f"{MIN_GRAINS_DEEP:g}; numbers are an order of magnitude)"),
            (flags["thick"], lambda i: f"h/length = {h[i] / length[i]:.3g}: the layer is not thin compared with the "
                                       "runout (Taylor's theory needs h << length)"),
            (flags["not_dense"], lambda i: f"inertial number I = {inertial[i]:.3g} outside the dense-flow range "
                                           f"{low:g} to {high:g} (the mu(I) speed is doubtful)"),
            (flags["infinite"], lambda i: f"D_eff is infinite (D proportional to |dv/dz| with alpha = {alpha[i]:g} "
                                          ">= 4: Taylor-Aris dispersion does not apply)" if alpha[i] >= 4.0 else
                                          "D_eff overflowed to infinity (inputs too extreme)"),
            (np.isnan(col("t_mix")) & np.isfinite(col("D0")),
             lambda i: "no finite mixing time (no spectral gap): t_mix is empty and the regime pre-asymptotic; the "
                       "moments and the distribution at t_adv are finite-time results (their errors are checked)"),
            ((moment_error > MOMENT_WARN_ERROR) | (skewness_error > MOMENT_WARN_ERROR),
             lambda i: f"the moment method converged only to {moment_loss(moment_error[i], skewness_error[i])}"),
        ]
        has_length = np.isfinite(length)
        for name in (*_ALWAYS, *_WITH_LENGTH):
            value = col(name)
            expected = np.ones(n, dtype=bool) if name in _ALWAYS else has_length
            bad = expected & ~np.isfinite(value) & ~flags["infinite"]
            if name in _POSITIVE:
                bad |= expected & (value == 0.0)
            rules.append((bad, lambda i, name=name, value=value: f"{name} is {_what(value[i])}: a float overflowed "
                                                                   "or underflowed (inputs too extreme)"))
        for mask, text in rules:
            for i in np.flatnonzero(np.asarray(mask, dtype=bool) & good).tolist():
                texts.setdefault(i, []).append(text(i))
    column = np.full(n, "", dtype=object)
    computed = values.get("notes")  # the engine's own warnings (ColumnResults.notes: a tuple per row)
    if computed is not None:
        noted = good & np.fromiter(map(len, computed), dtype=np.intp, count=n).astype(bool)
        for i in np.flatnonzero(noted).tolist():
            if i in texts:
                texts[i].extend(computed[i])
            else:  # most noted rows have no other warning
                column[i] = WARNING_SEPARATOR.join(computed[i])
    for i, row in texts.items():
        column[i] = WARNING_SEPARATOR.join(row)
    return column


def _what(value: float) -> str:
    return "infinite" if np.isinf(value) else "not a number" if np.isnan(value) else "zero"


def result_warnings(result: Result, d=None) -> str:
    """The ``warnings`` cell of one result (see :func:`warning_column`)."""
    values = {f.name: getattr(result, f.name) for f in fields(result) if "unit" in f.metadata}
    values = {k: (np.nan if v is None else v) for k, v in values.items() if not isinstance(v, str) or v is None}
    values["d"] = np.nan if d is None else d
    values = {k: np.array([v], dtype=float) for k, v in values.items()}
    values["notes"] = [result.notes]
    return str(warning_column(values, [True])[0])

REGIME_WORDS = {
    "taylor": "Taylor regime: the runout comes after many mixing times t_mix, so the layer has mixed "
              "across its depth and the patch spreads as a Gaussian with the effective dispersivity 𝒟.",
    "marginal": "Marginal: the runout comes after only a few mixing times t_mix. Taylor's Gaussian width "
                "is an estimate; the moment method's σ(t_adv) is the spread at the runout, and the patch "
                "may still be skewed.",
    "pre-asymptotic": "Pre-asymptotic: the material reaches the runout before it has mixed across the "
                      "depth (t_adv is short of the mixing time t_mix, or there is none). Taylor's 𝒟 does "
                      "not apply yet: the patch is stretched by the shear, and the moment method's "
                      "σ(t_adv) and skewness describe it, not Taylor's width.",
}


def format_cell(value) -> str:
    return value if isinstance(value, str) else format_number(value)


#: The ``--check`` columns of ``estimate --format csv`` (before ``warnings``): name, (method, key).
CHECK_COLUMNS = {
    "check_closed_enhancement": ("closed", "enhancement"), "check_closed_D_eff [m^2/s]": ("closed", "D_eff"),
    "check_quadrature_enhancement": ("quadrature", "enhancement"),
    "check_quadrature_D_eff [m^2/s]": ("quadrature", "D_eff"), "check_relative_difference": ("relative_difference", None),
}


def _check_cells(check: dict | None) -> list[str]:
    cells = []
    for method, key in CHECK_COLUMNS.values():
        entry = None if check is None else check.get(method)
        value = entry.get(key) if isinstance(entry, dict) else entry if key is None else None
        cells.append(format_cell(value))
    return cells


def csv_text(results: list[Result], header: bool = True) -> str:
    """The CSV of ``results``: :meth:`Result.columns`, the check columns when any result has a
    check (``--check``), then ``warnings`` (last)."""
    buffer = io.StringIO()
    writer = csv.writer(buffer, lineterminator="\n")
    checked = any(r.check is not None for r in results)
    if header:
        writer.writerow([*Result.columns(), *(CHECK_COLUMNS if checked else ()), "warnings"])
    for result in results:
        d = result.h / result.grains_deep if result.grains_deep else None  # the Result keeps h/d
        writer.writerow([format_cell(v) for v in result.row()] + (_check_cells(result.check) if checked else [])
                        + [result_warnings(result, d)])
    return buffer.getvalue()


def as_dict(result: Result) -> dict:
    """Plain-data form of a result: each quantity as ``{"value", "unit"}`` (JSON-ready)."""
    quantities, labels, infinite = {}, {}, []
    for f in fields(result):
        meta = f.metadata
        if "unit" not in meta:
            continue
        value = getattr(result, f.name)
        if meta["unit"] is None:
            labels[f.name] = value
        else:
            quantities[f.name] = {"value": json_value(value), "unit": meta["unit"] or "1",
                                  "symbol": meta["symbol"], "label": meta["label"]}
            if isinstance(value, float) and math.isinf(value):
                infinite.append(f.name)
    warnings = list(result.warnings)
    if infinite:
        warnings.append(f"{', '.join(infinite)} {'is' if len(infinite) == 1 else 'are'} infinite, written as null "
                        "(JSON has no infinity; the reason is above)")
    data = {**labels, "quantities": quantities, "warnings": warnings, "steps": list(result.steps)}
    if result.check is not None:
        data["check"] = {key: ({k: json_value(v) for k, v in entry.items()} if isinstance(entry, dict)
                               else json_value(entry)) for key, entry in result.check.items()}
    return data


def json_text(results: list[Result]) -> str:
    """Strict JSON, always a list (one object per result, whatever their number)."""
    return json.dumps([as_dict(r) for r in results], indent=2, ensure_ascii=False, allow_nan=False) + "\n"


def print_table(result: Result, console, verbose: bool = False) -> None:
    """Print one result as a rich table, then the regime and warnings in words."""
    from rich.markup import escape
    from rich.table import Table

    title = escape(f"{result.scenario}" + (f"  ({result.kind})" if result.kind else ""))
    table = Table(title=title, title_justify="left", show_header=True, header_style="bold")
    table.add_column("quantity")
    table.add_column("symbol", justify="center")
    table.add_column("value", justify="right")
    alpha = "measured" if result.alpha is None else f"α = {result.alpha:g}"
    table.add_row("velocity profile", "", f"{result.profile} ({alpha})")
    table.add_row("diffusivity model", "", result.diffusivity)
    table.add_row("method for 𝒟", "", result.method)
    if result.length is not None and result.release:
        table.add_row("release across the depth", "", result.release)
    shown = ("h", "length", "v_mean", "inertial_number", "D0", "D_mean", "Pe", "enhancement", "D_eff",
             "t_diffusion", "t_mix", "t_advection", "time_ratio", "mixing_ratio", "sigma_runout", "fwhm_runout",
             "sigma_moments", "sigma_ratio", "skewness", "mean_shift_moments", "x_mean", "x_p05", "x_p50", "x_p95",
             "rtd_mean", "rtd_sd", "rtd_p05", "rtd_p50", "rtd_p95", "rtd_tanks", "bodenstein", "grains_deep",
             "aspect_ratio")
    meta = {f.name: f.metadata for f in fields(result)}
    for name in shown:
        value = getattr(result, name)
        if value is None:
            continue
        table.add_row(meta[name]["label"], meta[name]["symbol"], readable(value, meta[name]["unit"]))
    if result.check is not None:
        for method in ("closed", "quadrature"):
            entry = result.check.get(method)
            text = "no closed form" if entry is None else (
                f"f = {entry['enhancement']:.15g}, 𝒟 = {readable(entry['D_eff'], 'm^2/s')}")
            table.add_row(f"check: {method}", "", text)
        if "relative_difference" in result.check:
            table.add_row("check: relative difference in 𝒟", "", f"{result.check['relative_difference']:.2e}")
    console.print(table)
    if result.regime:
        console.print(f"[bold]{REGIME_WORDS[result.regime]}[/bold]")
    else:
        console.print("No runout length given (flow.length): no time scales, regime or width at the runout.")
    print_warnings(console, result.warnings)
    if verbose:
        for step in result.steps:
            console.print(f"[dim]step: {escape(step)}[/dim]")


# ------------------------------------------------------------------------------- verify
def print_verify(report, console) -> bool:
    """Print a :class:`~granudisp.verify.VerifyReport` as a rich table; return whether every
    engine value lies inside the particles' 95 % confidence interval."""
    from rich.markup import escape
    from rich.table import Table

    table = Table(title=escape(f"{report.scenario}: particle check"), title_justify="left", header_style="bold")
    table.add_column("quantity")
    table.add_column("engine", justify="right")
    table.add_column("particles (95 % interval)", justify="right")
    table.add_column("agree", justify="center")
    verdicts = []
    caveats: dict[str, list[str]] = {}  # a caveat (one model's, shared by its estimates) -> what it concerns

    def compare(label, engine, measured, unit, note="", short=""):
        if engine is None or measured is None:
            return
        inside = measured.contains(engine)
        if measured.judged:
            verdicts.append(inside)
        if measured.caveat:
            caveats.setdefault(measured.caveat, []).append(short)
        shown = (f"{readable(measured.value, unit)} [{readable(measured.low, unit)}, "
                 f"{readable(measured.high, unit)}]") if unit else (
                 f"{measured.value:.4g} [{measured.low:.4g}, {measured.high:.4g}]")
        verdict = ("yes" if inside else "[red]no[/red]") if measured.judged else "not judged"
        table.add_row(label + note, readable(engine, unit) if unit else f"{engine:.4g}", shown,
                      verdict + ("*" if measured.caveat and measured.judged else ""))

    compare("effective dispersivity 𝒟", report.D_eff, report.D_measured, "m^2/s", short="𝒟")
    compare("spread at the runout σ(t_adv)", report.sigma_moments, report.sigma_measured, "m", " (moments)",
            short="σ(t_adv)")
    if report.sigma_taylor is not None and report.sigma_measured is not None:
        table.add_row("  Taylor's √(2𝒟t_adv), for reference", readable(report.sigma_taylor, "m"), "", "")
    compare("skewness at the runout", report.skewness_moments, report.skewness_measured, "", " (moments)",
            short="skewness")
    console.print(table)
    console.print(
        f"{report.particles} particles, seed {report.seed}, time step {readable(report.time_step, 's')} "
        f"({report.steps} steps; {report.scheme}), t_mix = {readable(report.t_mix, 's')}, "
        f"{report.seconds:.1f} s."
    )
    from .physics.particles import BATCHES
    from .verify import VERIFY_BURN_IN, VERIFY_LAG

    console.print(
        "𝒟 is measured from the mean squared displacement of the tracers once they are mixed over the depth "
        f"(after {VERIFY_BURN_IN:g} t_mix): the growth between lags of {VERIFY_LAG:g} and {2 * VERIFY_LAG:g} "
        "t_mix, averaged over all windows along each path. Each interval is the spread of "
        f"{BATCHES} independent batches of particles (batch means, Student's t with {BATCHES - 1} degrees of "
        "freedom); it covers the statistical error only, not the bias of the time step."
    )
    for caveat, concerns in caveats.items():
        console.print(f"[yellow]note[/yellow] ({', '.join(concerns)}): {escape(caveat)}")
    agree = all(verdicts)
    console.print("[bold]The particles agree with the engine.[/bold]" if agree else
                  "[bold red]An engine value lies outside the particles' 95 % interval.[/bold red] "
                  "(Expected about once in 20 comparisons by chance; try another --seed or more --particles.)")
    return agree
