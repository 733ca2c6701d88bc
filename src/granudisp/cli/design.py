"""``granudisp design``: the value of one field that just meets a target, and that scene's estimate."""

from __future__ import annotations

import click

from .options import CommandError, collector_paused, console_for, library_errors, method_option, output_option, \
    ratio_options, scenario_inputs, write_text

VARY_CHOICES = ("flow.length", "flow.h", "flow.mean_speed", "flow.incline", "material.d")


@click.command()
@click.argument("scenario")
@click.option("--vary", type=click.Choice(VARY_CHOICES), required=True, help="The field to vary.")
@click.option("--target", required=True, metavar="TARGET",
              help="regime=taylor (or marginal), NAME>=VALUE [unit] or NAME<=VALUE [unit] for an estimate column "
                   "without its unit (time_ratio>=10, 'sigma_moments>=5 mm'), or ratio>=0.9 "
                   "(σ(t_adv)/√(2𝒟t_adv)).")
@click.option("--format", "fmt", type=click.Choice(["table", "csv", "json"]), default="table", show_default=True,
              help="table: the answer and its estimate; csv: the answer scene's estimate row (the estimate "
                   "columns); json: both.")
@output_option
@click.option("--range", "search_range", default=None, metavar="LOW:HIGH",
              help="Search only this range of --vary, with units (e.g. '1 m:1 km'); default the field's whole "
                   "valid range. A target on x_p*/rtd_* computes the distribution at every scanned value: a "
                   "narrow range saves minutes.")
@click.option("--no-distribution", is_flag=True,
              help="Leave the answer's x_p*/rtd_* columns empty (they take seconds before mixing at large Pe).")
@method_option
@ratio_options
@collector_paused
def design(scenario, vary, target, fmt, output, search_range, no_distribution, method, taylor_ratio, marginal_ratio):
    """The smallest (or largest, as the target requires) value of --vary at which SCENARIO meets --target.

    \b
    A scan of the field over its valid range (one vectorised engine call), then root finding
    (brentq) on the engine; the answer's scene is estimated in full.

    \b
    Examples:
      granudisp design scenarios/lab_chute.toml --vary flow.length --target regime=taylor
      granudisp design scenarios/lab_chute.toml --vary flow.h --target "sigma_moments>=5 mm" --format csv
    """
    from .. import report
    from ..design import DesignError, as_dict, design as run_design, parse_target
    from ..safeio import check_target
    from ..scenario import load_scenario

    inputs = scenario_inputs(scenario)
    check_target(output, inputs)  # before the search: onto the scenario or its table, an empty path
    low = high = None
    if search_range is not None:
        low, high = _range(search_range, vary)
    with library_errors(scenario):
        scene = load_scenario(scenario)
        try:
            answer = run_design(scene, vary, parse_target(target, taylor_ratio, marginal_ratio), low, high,
                                method=method,
                                taylor_ratio=taylor_ratio, marginal_ratio=marginal_ratio,
                                distribution=not no_distribution)
        except DesignError as error:
            raise CommandError(f"{scenario}: {error}") from None
    if fmt == "csv":
        write_text(output, report.csv_text([answer.result]), inputs)
        return
    if fmt == "json":
        import json

        write_text(output, json.dumps(as_dict(answer), indent=2, ensure_ascii=False, allow_nan=False) + "\n",
                   inputs)
        return
    from ..display import readable

    value = readable(answer.value, answer.unit) if answer.unit else f"{answer.value:.6g}"
    if vary == "flow.incline":
        value = f"{answer.value * 180 / 3.141592653589793:.4g}°"
    from rich.markup import escape

    with console_for(output, inputs, highlight=False) as console:
        console.print(f"{answer.extreme} {vary} meeting {answer.target.words}: [bold]{value}[/bold] "
                      f"({answer.evaluations} engine rows)")
        for note in answer.notes:
            console.print(f"note: {escape(note)}")
        report.print_table(answer.result, console)


def _range(text: str, vary: str):
    """``LOW:HIGH`` with units -> SI floats (click.BadParameter on a mistake)."""
    from .. import units
    from ..design import VARIABLES
    from ..model import FIELD_DIMENSIONS

    dimension = FIELD_DIMENSIONS[VARIABLES[vary][0]]
    low_text, sep, high_text = text.partition(":")
    if not sep:
        raise click.BadParameter("expected LOW:HIGH, e.g. '1 m:1 km'", param_hint="--range")
    try:
        low, high = (units.to_si(part.strip(), dimension) for part in (low_text, high_text))
    except units.UnitError as error:
        raise click.BadParameter(str(error), param_hint="--range") from None
    if not 0 < low < high:
        raise click.BadParameter("expected 0 < LOW < HIGH", param_hint="--range")
    return low, high
