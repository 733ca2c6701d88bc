"""``granudisp rtd``: the residence-time curve of a scenario at its runout station."""

from __future__ import annotations

import math

import click

from .options import CommandError, collector_paused, console_for, library_errors, method_option, output_option, \
    scenario_inputs, working_on, write_text

#: What the curve is, in words (the summary, the JSON and ``--help`` say it).
CURVE_WORDS = ("E(t) is the net tracer flux through the section x = length (the runout station) over the released "
               "mass: what a sensor at the end of a chute, dryer or runout path records, against the time since "
               "the release; F(t) is its integral, the fraction that has passed. In the Taylor regime its mean is "
               "(1 + 1/Bo) t_adv; Levenspiel's open-open 1 + 2/Bo is another curve (the concentration sampled at "
               "the station), not this one.")

#: The summary's quantities: name -> (label, SI unit).
SUMMARY = {
    "mean": ("mean arrival time t̄", "s"),
    "sd": ("standard deviation of the arrival time σ_t", "s"),
    "p05": ("5 % has passed at t₅", "s"),
    "p50": ("50 % has passed at t₅₀", "s"),
    "p95": ("95 % has passed at t₉₅", "s"),
    "t_advection": ("advection time ℓ/v̄, for reference", "s"),
    "bodenstein": ("Bodenstein number Bo = v̄ℓ/𝒟", ""),
    "tanks": ("tanks in series N = t̄²/σ_t²", ""),
    "error": ("estimated error of F", ""),
}


@click.command()
@click.argument("scenario")
@click.option("--format", "fmt", type=click.Choice(["table", "csv", "json"]), default="table", show_default=True,
              help="table: the summary in readable units; csv: the curve, columns t [s],E [1/s],F; json: summary "
                   "and curve.")
@output_option
@click.option("--points", type=click.IntRange(min=2, max=100_000), default=400, show_default=True,
              help="Times on the curve (uniform between the 0.1 % and 99.9 % arrivals).")
@method_option
@collector_paused
def rtd(scenario, fmt, output, points, method):
    """The residence-time curve of SCENARIO (TOML) at its runout station x = flow.length.

    \b
    E(t): the net tracer flux through the section x = length over the released mass (what a
    sensor at the station records), F(t) its integral. Summary: mean and standard deviation of
    the arrival time, the times when 5/50/95 % has passed, the Bodenstein number Bo = v̄ℓ/𝒟 and
    the equivalent number of tanks in series N = mean²/variance. In the Taylor regime the mean
    is (1 + 1/Bo) t_adv (Levenspiel's open-open 1 + 2/Bo is the concentration sampled at the
    station, a different curve). The release is the scenario's (flow.release).

    \b
    Examples:
      granudisp rtd scenarios/chute.toml
      granudisp rtd scenarios/chute.toml --format csv -o chute_rtd.csv --points 200
    """
    from ..pipeline import estimate
    from ..safeio import check_target
    from ..scenario import load_scenario
    from ..transverse import residence_curve

    inputs = scenario_inputs(scenario)
    check_target(output, inputs)  # before the curve: onto the scenario or its table, an empty path
    with library_errors(scenario):
        scene = load_scenario(scenario)
        if scene.length is None:
            raise CommandError(f"{scenario}: flow.length: not given (expected the runout length: the station of "
                               "the residence-time curve is at x = length)")
        with working_on(f"the residence-time curve of {scenario}"):
            result = estimate(scene, method=method, distribution=False)
            try:
                t, E, F, curve = residence_curve(scene, result, points=points)
            except ValueError as error:
                raise CommandError(f"{scenario}: the residence-time curve cannot be computed: {error}") from None
    scale = result.h**2 / result.D0
    summary = {"mean": curve.mean * scale, "sd": curve.sd * scale, "p05": curve.p05 * scale,
               "p50": curve.p50 * scale, "p95": curve.p95 * scale, "t_advection": result.t_advection,
               "bodenstein": math.inf if result.bodenstein is None else result.bodenstein,  # (None: 𝒟 infinite)
               "tanks": curve.tanks, "error": curve.error}
    warnings = _warnings(result, curve)
    if fmt == "csv":
        write_text(output, _curve_csv(t, E, F), inputs)
    elif fmt == "json":
        write_text(output, _json(result, summary, warnings, t, E, F), inputs)
    else:
        _print(result, summary, warnings, output, inputs)


def _warnings(result, curve) -> list[str]:
    from ..model import DISTRIBUTION_WARN_ERROR

    notes = [w for w in result.warnings if not w.startswith("Taylor's σ")]
    if not curve.error <= DISTRIBUTION_WARN_ERROR:
        notes.append(f"the residence-time curve is good only to about {curve.error:.1g} (of F): read it to that "
                     "accuracy")
    return notes


def _curve_csv(t, E, F) -> str:
    from ..display import format_number

    lines = ["t [s],E [1/s],F"]
    lines += [f"{format_number(a)},{format_number(b)},{format_number(c)}" for a, b, c in zip(t, E, F)]
    return "\n".join(lines) + "\n"


def _json(result, summary, warnings, t, E, F) -> str:
    import json

    from ..report import json_value

    data = {
        "scenario": result.scenario,
        "curve": CURVE_WORDS,
        "station": {"value": json_value(result.length), "unit": "m"},
        "summary": {name: {"value": json_value(float(summary[name])), "unit": unit or "1", "label": label}
                    for name, (label, unit) in SUMMARY.items()},
        "t": {"unit": "s", "values": [json_value(float(x)) for x in t]},
        "E": {"unit": "1/s", "values": [json_value(float(x)) for x in E]},
        "F": {"unit": "1", "values": [json_value(float(x)) for x in F]},
        "warnings": warnings,
    }
    return json.dumps(data, indent=2, ensure_ascii=False, allow_nan=False) + "\n"


def _print(result, summary, warnings, output, inputs=()) -> None:
    from rich.markup import escape
    from rich.table import Table

    from ..display import print_warnings, readable

    table = Table(title=escape(f"{result.scenario}: residence-time curve at x = {readable(result.length, 'm')}"),
                  title_justify="left", header_style="bold")
    table.add_column("quantity")
    table.add_column("value", justify="right")
    for name, (label, unit) in SUMMARY.items():
        value = float(summary[name])
        if not math.isfinite(value):  # the Bodenstein number where 𝒟 is infinite (the warnings say why)
            table.add_row(label, "not defined")
            continue
        table.add_row(label, readable(value, unit) if unit else (f"{value:.1g}" if name == "error" else f"{value:.4g}"))
    with console_for(output, inputs, highlight=False) as console:
        console.print(table)
        console.print(CURVE_WORDS)
        print_warnings(console, warnings)
