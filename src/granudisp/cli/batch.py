"""``granudisp batch``: a base scenario swept over the rows of a CSV file."""

from __future__ import annotations

import sys

import click

from .options import EXIT_SOME_FAILED, echo_error, method_option, ratio_options

#: Exit status when some rows failed (their reason is in the error column).
EXIT_ROWS_FAILED = EXIT_SOME_FAILED


@click.command()
@click.argument("base")
@click.argument("rows")
@click.option("-o", "--output", required=True, metavar="FILE",
              help="Results CSV (written beside the target and renamed at the end; a device or FIFO is written "
                   "through); - for standard output.")
@method_option
@ratio_options
@click.option("--moments", is_flag=True,
              help="Fill sigma_moments and skewness (Aris's moments at the runout): ~5-10 ms per distinct "
                   "profile shape and release, ~0.5 ms per row. Without it those columns are empty.")
@click.option("--scheduler", metavar="ADDRESS", default=None,
              help="Run the rows on a dask.distributed cluster: the scheduler's address (tcp://HOST:PORT), or "
                   "local to start a LocalCluster (one worker per core). Needs granudisp[dask]; the output is the "
                   "same as a run here.")
def batch(base, rows, output, method, taylor_ratio, marginal_ratio, moments, scheduler):
    """Run the BASE scenario (TOML) once per row of ROWS (CSV), each row replacing some fields.

    \b
    The header names fields by their path in the scenario, with a unit in brackets:
      scenario,material.d [mm],material.chi,flow.h [m],flow.mean_speed [km/h],flow.profile.alpha
    A cell may carry its own unit ("3 cm"); an empty cell keeps the base value.
    The output has the input columns, the columns of `estimate --format csv`, and `error`.
    Exit status: 0 all rows ran, 1 some rows failed (see `error`), 2 bad command line, base
    scenario, header or output.

    ROWS and the output are Parquet by their extension (.parquet): the same columns, numbers as
    float64 (exact).

    \b
    Examples:
      granudisp batch scenarios/landslide.toml sweep.csv -o results.csv
      granudisp batch scenarios/landslide.toml sweep.parquet -o results.parquet
      granudisp batch scenarios/landslide.toml sweep.parquet -o results.parquet --scheduler tcp://10.0.0.5:8786
      granudisp batch scenarios/landslide.toml sweep.parquet -o results.parquet --scheduler local
    """
    from ..sweeps import run_batch

    summary = run_batch(base, rows, output, method=method, taylor_ratio=taylor_ratio, marginal_ratio=marginal_ratio,
                        progress=sys.stderr.isatty(), moments=moments, scheduler=scheduler)
    if summary.failed:
        echo_error(f"{rows}: {summary.failed} of {summary.rows} rows failed (their reason is in the error column)")
        sys.exit(EXIT_ROWS_FAILED)
