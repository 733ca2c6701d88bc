"""``granudisp batch``: a base scenario swept over the rows of a CSV file."""

from __future__ import annotations

import sys

import click

from .options import EXIT_BAD_INPUT, echo_error, library_message, method_option, ratio_options

#: Exit status when some rows failed (their reason is in the error column).
EXIT_ROWS_FAILED = 1


@click.command()
@click.argument("base", type=click.Path(dir_okay=False, path_type=str))
@click.argument("rows", type=click.Path(dir_okay=False, path_type=str))
@click.option("-o", "--output", required=True, type=click.Path(dir_okay=False, allow_dash=True),
              help="Results CSV (written beside the target and renamed at the end); - for standard output.")
@method_option
@ratio_options
@click.option("--moments", is_flag=True,
              help="Fill sigma_moments and skewness (Aris's moments at the runout): ~5-10 ms per distinct "
                   "profile shape and release, ~0.5 ms per row. Without it those columns are empty.")
def batch(base, rows, output, method, taylor_ratio, marginal_ratio, moments):
    """Run the BASE scenario (TOML) once per row of ROWS (CSV), each row replacing some fields.

    \b
    The header names fields by their path in the scenario, with a unit in brackets:
      scenario,material.d [mm],material.chi,flow.h [m],flow.mean_speed [km/h],flow.profile.alpha
    A cell may carry its own unit ("3 cm"); an empty cell keeps the base value.
    The output has the input columns, the columns of `estimate --format csv`, and `error`.
    Exit status: 0 all rows ran, 1 some rows failed (see `error`), 2 bad command line or header.

    \b
    Example:
      granudisp batch scenarios/landslide.toml sweep.csv -o results.csv
    """
    from ..batch import run_batch
    from ..model import ScenarioError

    progress = sys.stderr.isatty()
    target = sys.stdout.buffer if output == "-" else output
    try:
        summary = run_batch(base, rows, target, method=method, taylor_ratio=taylor_ratio,
                            marginal_ratio=marginal_ratio, progress=progress, moments=moments)
        if output == "-":
            target.flush()
    except ScenarioError as error:
        echo_error(library_message(error))
        sys.exit(EXIT_BAD_INPUT)
    except BrokenPipeError:  # `-o - | head`: the reader has all it wants
        import os

        os.dup2(os.open(os.devnull, os.O_WRONLY), sys.stdout.fileno())
        sys.exit(141)  # as a shell reports a process ended by SIGPIPE
    if summary.failed:
        echo_error(f"{rows}: {summary.failed} of {summary.rows} rows failed (their reason is in the error column)")
        sys.exit(EXIT_ROWS_FAILED)
