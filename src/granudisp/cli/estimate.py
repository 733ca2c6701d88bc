"""``granudisp estimate``: one estimate per scenario file, or Monte Carlo over its ranges."""

from __future__ import annotations

import sys

import click

from .. import defaults
from .options import (EXIT_BAD_INPUT, collector_paused, console_for, each_scenario, echo_error, method_option,
                      output_option, ratio_options, scenario_inputs, working_on, write_text)


@click.command()
@click.argument("scenarios", nargs=-1, required=True)
@click.option("--format", "fmt", type=click.Choice(["table", "csv", "json"]), default="table", show_default=True,
              help="table: readable units and words; csv: one row per scenario in SI; json: value and unit.")
@output_option
@method_option
@click.option("--check", is_flag=True, help="Compute 𝒟 by closed form and by quadrature, side by side.")
@ratio_options
@click.option("-v", "--verbose", is_flag=True, help="Say which steps ran and which were skipped.")
@click.option("--distribution/--no-distribution", default=True, show_default=True,
              help="The distribution at the runout and the residence-time curve (x_mean, x_p*, rtd_*; the "
                   "other columns are the same without): the slow part, seconds a scenario before mixing at large Pe.")
@click.option("--samples", type=click.IntRange(min=2), default=None,
              help="Sample the scenario's ranges this many times: median, 5–95 % band, regime shares, drivers.")
@click.option("--seed", type=click.IntRange(min=0), default=None,
              help="Seed for --samples (default: fresh, and reported so the run can be repeated).")
@click.option("--position-samples", type=click.IntRange(min=0), default=None, metavar="N",
              help="With --samples: compute the 5 %/95 % positions at the runout on a random subsample of N "
                   f"samples (default {defaults.POSITION_SAMPLES}; 0 skips them; up to ~1 s a sample before mixing "
                   "at large Pe).")
@collector_paused
def estimate(scenarios, fmt, output, method, check, taylor_ratio, marginal_ratio, verbose, distribution, samples,
             seed, position_samples):
    """Estimate the effective dispersivity of each SCENARIO file (TOML).

    Files that fail give one error line per mistake; the others are still estimated, and the
    exit status is 2 if any failed (3 if one met a bug). - reads a scenario from standard input. A field given as a range, e.g.
    d = { dist = "loguniform", low = "1 cm", high = "10 cm" }, is estimated at its median
    unless --samples is given.

    \b
    Examples:
      granudisp estimate scenarios/landslide.toml
      granudisp estimate scenarios/*.toml --format csv -o estimates.csv
      granudisp estimate scenarios/chute.toml --format json --check
      granudisp estimate scenarios/*.toml --no-distribution --format csv
      granudisp estimate scenarios/uncertain/landslide.toml --samples 10000 --seed 1
      granudisp init landslide | granudisp estimate -
    """
    from ..pipeline import estimate as run_estimate
    from ..safeio import check_target
    from ..scenario import load_uncertain_scenario

    inputs = scenario_inputs(*scenarios)
    check_target(output, inputs)  # before any estimate: onto a scenario or its table, an empty path

    if samples is not None:
        if not distribution:
            raise click.BadParameter("does not apply with --samples (use --position-samples 0)",
                                     param_hint="--no-distribution")
        sys.exit(_estimate_samples(scenarios, fmt, output, method, check, samples, seed, taylor_ratio,
                                   marginal_ratio, verbose, position_samples, inputs))
    for name, given in (("--seed", seed), ("--position-samples", position_samples)):
        if given is not None:
            raise click.BadParameter("only applies with --samples", param_hint=name)

    def estimate_one(path):
        uncertain = load_uncertain_scenario(path)
        if uncertain.ranges and fmt == "csv":
            click.echo(f"note: {path}: {', '.join(d.field for d in uncertain.ranges.values())} given as "
                       "ranges; estimated at their medians (add --samples 10000 for bands)", err=True)
        with working_on(f"estimating {path}"):
            return run_estimate(uncertain.at_median(), method=method, check=check, taylor_ratio=taylor_ratio,
                                marginal_ratio=marginal_ratio, distribution=distribution)

    results, status = each_scenario(scenarios, estimate_one)
    if results:
        _write(results, fmt, output, verbose, inputs)
    sys.exit(status)


def _write(results, fmt, output, verbose, inputs=()):
    from .. import report

    if fmt == "table":
        # highlight=False: rich's automatic highlighting of numbers in the verdict and warnings
        # compiles a large regex on first use (~5 ms of a 0.3 s run) and adds nothing here
        with console_for(output, inputs, highlight=False) as console:
            for result in results:
                report.print_table(result, console, verbose)
        return
    write_text(output, report.csv_text(results) if fmt == "csv" else report.json_text(results), inputs)
    if verbose:
        for result in results:
            for step in result.steps:
                click.echo(f"{result.scenario}: step: {step}", err=True)


def _estimate_samples(scenarios, fmt, output, method, check, samples, seed, taylor_ratio, marginal_ratio,
                      verbose, position_samples=None, inputs=()) -> int:
    """``estimate --samples``: Monte Carlo over each scenario's ranges (``inputs``: what the output
    must not replace, :func:`~granudisp.cli.options.scenario_inputs`). Returns the exit status."""
    from ..scenario import load_uncertain_scenario
    from ..uncertainty import run_uncertainty

    if check:
        raise click.BadParameter("cannot be combined with --samples", param_hint="--check")
    if fmt == "csv" and len(scenarios) > 1:
        raise click.BadParameter("with --format csv, --samples takes one scenario file (the CSV has one row "
                                 "per quantity, not per scenario; use --format json for several)",
                                 param_hint="--samples")

    def sample_one(path):
        uncertain = load_uncertain_scenario(path)
        if not uncertain.ranges:
            click.echo(f"note: {path}: no field is given as a range, so every sample is the same scene", err=True)
        with working_on(f"sampling {path} {samples} times"):
            return run_uncertainty(uncertain, samples, seed, method, taylor_ratio, marginal_ratio,
                                   position_samples=position_samples)

    results, status = each_scenario(scenarios, sample_one)
    for result in results:
        if result.invalid == result.samples:
            reasons = "; ".join(result.invalid_examples.values())
            echo_error(f"{result.source}: none of the {result.samples} samples is valid ({reasons})")
            status = max(status, EXIT_BAD_INPUT)
        if verbose:
            click.echo(f"{result.scenario}: seed {result.seed}", err=True)
    if results:
        from .. import uncertainty

        if fmt == "table":
            with console_for(output, inputs) as console:
                for result in results:
                    uncertainty.print_table(result, console)
        elif fmt == "csv":
            write_text(output, uncertainty.csv_text(results[0]), inputs)
            # the CSV has one row per quantity and no place for them (JSON and the table carry them)
            for warning in results[0].warnings:
                click.echo(f"warning: {results[0].source}: {warning}", err=True)
        else:
            write_text(output, uncertainty.json_text(results), inputs)
    return status
