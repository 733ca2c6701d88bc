"""Result -> CSV, JSON and a rich table. Every writer reads the same :class:`Result` fields.

CSV numbers are ``repr(float)``: the shortest string that reads back as the same float, so
nothing is lost between granudisp, a spreadsheet and a script. Infinite values (𝒟 for D ∝
|dv/dz| with alpha >= 4) are written ``inf``; a value that was not computed is empty.
"""

from __future__ import annotations

import csv
import io
import json
import math
from dataclasses import fields

from .display import DISPLAY_UNITS, format_number, json_value, readable  # noqa: F401
from .model import Result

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


def csv_text(results: list[Result], header: bool = True) -> str:
    buffer = io.StringIO()
    writer = csv.writer(buffer, lineterminator="\n")
    if header:
        writer.writerow(Result.columns())
    for result in results:
        writer.writerow([format_cell(v) for v in result.row()])
    return buffer.getvalue()


def as_dict(result: Result) -> dict:
    """Plain-data form of a result: each quantity as ``{"value", "unit"}`` (JSON-ready)."""
    quantities, labels = {}, {}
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
    data = {**labels, "quantities": quantities, "warnings": list(result.warnings), "steps": list(result.steps)}
    if result.check is not None:
        data["check"] = {key: ({k: json_value(v) for k, v in entry.items()} if isinstance(entry, dict)
                               else json_value(entry)) for key, entry in result.check.items()}
    return data


def json_text(results: list[Result]) -> str:
    data = [as_dict(r) for r in results]
    return json.dumps(data[0] if len(data) == 1 else data, indent=2, ensure_ascii=False, allow_nan=False) + "\n"


def print_table(result: Result, console, verbose: bool = False) -> None:
    """Print one result as a rich table, then the regime and warnings in words."""
    from rich.table import Table

    title = f"{result.scenario}" + (f"  ({result.kind})" if result.kind else "")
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
             "sigma_moments", "sigma_ratio", "skewness", "mean_shift_moments", "grains_deep", "aspect_ratio")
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
    for warning in result.warnings:
        console.print(f"[yellow]warning:[/yellow] {warning}")
    if verbose:
        for step in result.steps:
            console.print(f"[dim]step: {step}[/dim]")


# ------------------------------------------------------------------------------- verify
def print_verify(report, console) -> bool:
    """Print a :class:`~granudisp.verify.VerifyReport` as a rich table; return whether every
    engine value lies inside the particles' 95 % confidence interval."""
    from rich.table import Table

    table = Table(title=f"{report.scenario}: particle check", title_justify="left", header_style="bold")
    table.add_column("quantity")
    table.add_column("engine", justify="right")
    table.add_column("particles (95 % interval)", justify="right")
    table.add_column("agree", justify="center")
    verdicts = []

    def compare(label, engine, measured, unit, note=""):
        if engine is None or measured is None:
            return
        inside = measured.contains(engine)
        verdicts.append(inside)
        shown = (f"{readable(measured.value, unit)} [{readable(measured.low, unit)}, "
                 f"{readable(measured.high, unit)}]") if unit else (
                 f"{measured.value:.4g} [{measured.low:.4g}, {measured.high:.4g}]")
        table.add_row(label + note, readable(engine, unit) if unit else f"{engine:.4g}", shown,
                      "yes" if inside else "[red]no[/red]")

    compare("effective dispersivity 𝒟", report.D_eff, report.D_measured, "m^2/s")
    compare("spread at the runout σ(t_adv)", report.sigma_moments, report.sigma_measured, "m", " (moments)")
    if report.sigma_taylor is not None and report.sigma_measured is not None:
        table.add_row("  Taylor's √(2𝒟t_adv), for reference", readable(report.sigma_taylor, "m"), "", "")
    compare("skewness at the runout", report.skewness_moments, report.skewness_measured, "", " (moments)")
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
    agree = all(verdicts)
    console.print("[bold]The particles agree with the engine.[/bold]" if agree else
                  "[bold red]An engine value lies outside the particles' 95 % interval.[/bold red] "
                  "(Expected about once in 20 comparisons by chance; try another --seed or more --particles.)")
    return agree
