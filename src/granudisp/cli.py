"""The command-line interface: parse, call the library, print. Nothing else lives here.

Library errors (:class:`~granudisp.scenario.ScenarioError`, ...) become one line on stderr,
``error: FILE: field: what is wrong (expected ...)``, and exit status 2.
"""

from __future__ import annotations

import sys

import click

EXIT_BAD_INPUT = 2


def _error(message: str) -> None:
    click.echo(f"error: {message}", err=True)


method_option = click.option(
    "--method", type=click.Choice(["auto", "closed", "quadrature"]), default="auto", show_default=True,
    help="How to compute 𝒟: closed form where one exists (auto), or force one.")


@click.group(context_settings={"help_option_names": ["-h", "--help"]})
@click.version_option(package_name="granudisp")
def main():
    """granudisp: Taylor–Aris shear dispersion of a tagged material in a dense granular flow.

    \b
    Examples:
      granudisp estimate scenarios/landslide.toml
      granudisp estimate scenarios/*.toml --format csv -o out.csv
      granudisp estimate scenarios/chute.toml --format json
      granudisp estimate s.toml --check
    """


@main.command()
@click.argument("scenarios", nargs=-1, required=True, type=click.Path(dir_okay=False, path_type=str))
@click.option("--format", "fmt", type=click.Choice(["table", "csv", "json"]), default="table", show_default=True,
              help="table: readable units and words; csv: one row per scenario in SI; json: value and unit.")
@click.option("-o", "--output", type=click.Path(dir_okay=False, writable=True), default=None,
              help="Write to this file instead of standard output.")
@method_option
@click.option("--check", is_flag=True, help="Compute 𝒟 by closed form and by quadrature, side by side.")
@click.option("--taylor-ratio", type=click.FloatRange(min=0, min_open=True), default=10.0, show_default=True,
              help="Regime 'taylor' when t_adv/t_diff is at least this.")
@click.option("--marginal-ratio", type=click.FloatRange(min=0, min_open=True), default=1.0, show_default=True,
              help="Regime 'marginal' from this ratio up to --taylor-ratio; 'pre-asymptotic' below.")
@click.option("-v", "--verbose", is_flag=True, help="Say which steps ran and which were skipped.")
def estimate(scenarios, fmt, output, method, check, taylor_ratio, marginal_ratio, verbose):
    """Estimate the effective dispersivity of each SCENARIO file (TOML).

    Files that fail give one error line each; the others are still estimated, and the exit
    status is 2 if any failed.
    """
    from .pipeline import EstimateError, estimate as run_estimate
    from .scenario import ScenarioError, load_scenario

    if marginal_ratio > taylor_ratio:
        raise click.BadParameter("must not exceed --taylor-ratio", param_hint="--marginal-ratio")
    results, failed = [], False
    for path in scenarios:
        try:
            scene = load_scenario(path)
            results.append(run_estimate(scene, method=method, check=check, taylor_ratio=taylor_ratio,
                                        marginal_ratio=marginal_ratio))
        except ScenarioError as error:
            _error(str(error))
            failed = True
        except EstimateError as error:
            _error(f"{path}: {error}")
            failed = True
    if results:
        _write(results, fmt, output, verbose)
    sys.exit(EXIT_BAD_INPUT if failed else 0)


def _write(results, fmt, output, verbose):
    from . import report

    if fmt == "table":
        from rich.console import Console

        if output:
            with open(output, "w", encoding="utf-8") as handle:
                console = Console(file=handle, width=110)
                for result in results:
                    report.print_table(result, console, verbose)
        else:
            console = Console()
            for result in results:
                report.print_table(result, console, verbose)
        return
    text = report.csv_text(results) if fmt == "csv" else report.json_text(results)
    if output:
        with open(output, "w", encoding="utf-8", newline="") as handle:
            handle.write(text)
    else:
        click.echo(text, nl=False)
    if verbose:
        for result in results:
            for step in result.steps:
                click.echo(f"{result.scenario}: step: {step}", err=True)
