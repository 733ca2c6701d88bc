"""``granudisp fit``: scene parameters from a tracer measurement, with 95 % intervals."""

from __future__ import annotations

import click

from .options import (CommandError, collector_paused, console_for, distinct_outputs, library_errors, output_option,
                      scenario_inputs, write_text)


@click.command()
@click.argument("scenario")
@click.argument("data")
@click.option("--parameter", "parameters", multiple=True, required=True, metavar="PATH[=LOW:HIGH]",
              help="A parameter to fit, by schema path: material.chi, diffusivity.value, diffusivity.K, "
                   "diffusivity.floor, flow.profile.alpha; optional search range (default: the scenario's "
                   "value ×/÷ 1000; alpha 0.05..3.9). Repeat for several.")
@click.option("--time", "time", default=None, metavar="QUANTITY",
              help="The time of a profile (x, c) since the release, e.g. '12 s'.")
@click.option("--format", "fmt", type=click.Choice(["table", "csv", "json"]), default="table", show_default=True,
              help="table: readable; csv: parameter,value,ci_low,ci_high,unit (SI); json: everything.")
@output_option
@click.option("--curve", "curve_path", default=None, metavar="FILE",
              help="Write the data against the fitted curve as CSV.")
@click.option("--plot", "plot_path", default=None, metavar="FILE",
              help="Draw the data and the fitted curve (needs the plot extra, matplotlib).")
@collector_paused
def fit(scenario, data, parameters, time, fmt, output, curve_path, plot_path):
    """Fit parameters of SCENARIO (TOML) to the measurement DATA (CSV with 'name [unit]' headers).

    \b
    DATA is one of:
      t [unit], E [unit] (or c)   a breakthrough curve at the runout station x = flow.length
      x [unit], c                 a concentration profile along the flow at --time
      x [unit], sigma [unit]      spreads at stations (Aris's sigma at t = x/v̄)
    Curves may have any scale (a free amplitude is fitted). The interval is 95 %: by profile
    likelihood for one parameter, from the Jacobian covariance for several (the output says
    which). Warnings say when the data cannot identify a parameter.

    \b
    Examples:
      granudisp fit scenarios/lab_chute.toml scenarios/data/lab_chute_rtd.csv --parameter material.chi
      granudisp fit s.toml spreads.csv --parameter material.chi --parameter flow.profile.alpha --format csv
    """
    from .. import units
    from ..fit import FitError, as_dict, curve_csv, fit as run_fit, parameters_csv, plot, read_data
    from ..safeio import check_target
    from ..scenario import load_scenario

    inputs = (*scenario_inputs(scenario), data)
    for target in (output, curve_path, plot_path):  # before the fit: an empty path, 'name/', an input
        check_target(target, inputs)
    extra = {option: path for option, path in (("--curve", curve_path), ("--plot", plot_path)) if path is not None}
    distinct_outputs({"-o": output, **extra})  # (-o absent is standard output)

    seconds = None
    if time is not None:
        try:
            seconds = units.to_si(time, units.TIME)
        except units.UnitError as error:
            raise click.BadParameter(str(error), param_hint="--time") from None
        if not seconds > 0:
            raise click.BadParameter(f"{time!r} is not positive", param_hint="--time")
    with library_errors(scenario):
        scene = load_scenario(scenario)
        try:
            measured = read_data(data)
            result = run_fit(scene, measured, parameters, time=seconds)
        except FitError as error:
            raise CommandError(str(error)) from None
    if curve_path is not None:
        write_text(curve_path, curve_csv(result), inputs)
    if plot_path is not None:
        try:
            plot(result, plot_path)
        except ImportError:
            raise CommandError("--plot needs matplotlib (pip install 'granudisp[plot]')") from None
    if fmt == "csv":
        write_text(output, parameters_csv(result), inputs)
    elif fmt == "json":
        import json

        write_text(output, json.dumps(as_dict(result), indent=2, ensure_ascii=False, allow_nan=False) + "\n", inputs)
    else:
        _print(result, output, inputs)


def _print(result, output, inputs=()) -> None:
    from rich.markup import escape
    from rich.table import Table

    from ..display import print_warnings, readable

    d = result.data
    table = Table(title=escape(f"{result.scene.name}: fit to {d.source} ({d.kind}, {result.points} points)"),
                  title_justify="left", header_style="bold")
    for name, justify in (("parameter", "left"), ("value", "right"), ("95 % interval", "right")):
        table.add_column(name, justify=justify)
    for p in result.parameters:
        show = (lambda v: readable(v, p.unit)) if p.unit else (lambda v: f"{v:.4g}")
        table.add_row(p.parameter, show(p.value), f"{show(p.ci_low)} .. {show(p.ci_high)}")
    with console_for(output, inputs, highlight=False) as console:
        console.print(table)
        unit = f" {d.y_unit}" if d.y_unit else ""
        console.print(f"interval: {result.interval_method}")
        console.print(f"residual norm {result.residual_norm:.4g}{unit} (rms {result.rms:.3g}{unit}); "
                      + (f"amplitude {result.amplitude:.4g}; " if d.kind != "sigma" else "")
                      + f"regime of the fitted scene: {result.regime or '-'}"
                      + (f" (t_adv/t_mix = {result.mixing_ratio:.3g})" if result.mixing_ratio else "")
                      + f"; {result.evaluations} engine evaluations")
        print_warnings(console, result.warnings)
