"""``granudisp batch``: a base scenario swept over the rows of a CSV or Parquet file, here or on a dask cluster."""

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
@click.option("--moments/--no-moments", default=True,
              help="sigma_moments and skewness are filled on every row by default (--moments is accepted for "
                   "old scripts and changes nothing). A uniform release on the power family with Savage-Dai "
                   "(alpha up to 2.999) or constant D is a table look-up (~20,000-40,000 rows/s); other rows "
                   "(Hwang-Hogg, alpha near or above 3, a release at one height, a profile table) are solved per "
                   "unique shape, milliseconds to a second each. --no-moments leaves the two columns empty.")
@click.option("--distribution", is_flag=True,
              help="Also fill x_mean, x_p05, x_p50, x_p95 (the tracer's positions at t_adv) and rtd_mean, rtd_sd, "
                   "rtd_p05, rtd_p50, rtd_p95 (the residence-time curve at the runout, net flux through x = length): "
                   "about 0.1-1 s per row (seconds at Pe above ~1e4), against ~20,000 rows/s without it.")
@click.option("--scheduler", metavar="ADDRESS", default=None,
              help="Run the rows on a dask.distributed cluster: the scheduler's address (tcp://HOST:PORT), or "
                   "local to start a LocalCluster (one worker per core). Needs granudisp[dask]; the output is the "
                   "same as a run here.")
def batch(base, rows, output, method, taylor_ratio, marginal_ratio, moments, distribution, scheduler):
    """Run the BASE scenario (TOML) once per row of ROWS (CSV), each row replacing some fields.

    \b
    The header names fields by their path in the scenario, with a unit in brackets:
      scenario,material.d [mm],material.chi,flow.h [m],flow.mean_speed [km/h],flow.profile.alpha
    A cell may carry its own unit ("3 cm"); an empty cell keeps the base value.
    The output has the input columns, the columns of `estimate --format csv`, and `error`.
    Aris's moments at the runout (sigma_moments, skewness) are on every row; the distribution
    and residence-time columns need --distribution.
    Exit status: 0 all rows ran, 1 some rows failed (see `error`), 2 bad command line, base
    scenario, header or output.

    ROWS and the output are Parquet by their extension (.parquet): the same columns, numbers as
    float64 (exact), several times faster than CSV on large sweeps.

    \b
    Examples:
      granudisp batch scenarios/landslide.toml sweep.csv -o results.csv
      granudisp batch scenarios/landslide.toml sweep.parquet -o results.parquet
      granudisp batch scenarios/landslide.toml sweep.parquet -o results.parquet --scheduler tcp://10.0.0.5:8786
      granudisp batch scenarios/landslide.toml sweep.parquet -o results.parquet --scheduler local
    """
    from ..sweeps import run_batch

    summary = run_batch(base, rows, output, method=method, taylor_ratio=taylor_ratio, marginal_ratio=marginal_ratio,
                        progress=sys.stderr.isatty(), moments=moments, distribution=distribution,
                        scheduler=scheduler)
    if summary.failed:
        echo_error(f"{rows}: {summary.failed} of {summary.rows} rows failed (their reason is in the error column)")
        sys.exit(EXIT_ROWS_FAILED)
