"""The command-line interface: parse, call the library, print. Nothing else lives here.

Library errors (:class:`~granudisp.scenario.ScenarioError`, ...) become one line on stderr,
``error: FILE: field: what is wrong (expected ...)``, and exit status 2.
"""

from __future__ import annotations

import atexit
import functools
import gc
import sys

import click

EXIT_BAD_INPUT = 2


def _error(message: str) -> None:
    click.echo(f"error: {message}", err=True)


def _each_scenario(paths, work):
    """``work(path)`` for every scenario file; each failure becomes one error line and the
    others still run. Returns the results and whether any file failed."""
    from .pipeline import EstimateError
    from .scenario import ScenarioError

    results, failed = [], False
    for path in paths:
        try:
            results.append(work(path))
        except ScenarioError as error:
            _error(str(error))
            failed = True
        except EstimateError as error:
            _error(f"{path}: {error}")
            failed = True
    return results, failed


def _collector_paused(command):
    """Run ``command`` with Python's cyclic garbage collector paused, then resume it.

    A short command spends most of its time importing numpy, pint, pydantic and rich: about a
    million long-lived objects and next to no garbage, which the collector scans again and
    again while they load, and once more at exit only to find them all alive (together about a
    sixth of ``granudisp estimate``'s CPU time; benchmarks/bench_startup.py). So the collector
    is paused while the command runs (reference counting still frees everything that is not in
    a reference cycle), and at exit what is left is frozen out of its sight (``gc.freeze``)
    before Python's last collection.
    """

    @functools.wraps(command)
    def run(*args, **kwargs):
        gc.disable()
        try:
            return command(*args, **kwargs)
        finally:
            gc.enable()
            atexit.unregister(gc.freeze)  # once, however often the command runs in one process
            atexit.register(gc.freeze)

    return run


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
      granudisp batch scenarios/landslide.toml sweep.csv -o results.csv
      granudisp verify scenarios/chute.toml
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
              help="Regime 'taylor' when t_adv/t_mix (runout over true mixing time) is at least this.")
@click.option("--marginal-ratio", type=click.FloatRange(min=0, min_open=True), default=1.0, show_default=True,
              help="Regime 'marginal' from this ratio up to --taylor-ratio; 'pre-asymptotic' below.")
@click.option("-v", "--verbose", is_flag=True, help="Say which steps ran and which were skipped.")
@click.option("--samples", type=click.IntRange(min=2), default=None,
              help="Sample the scenario's ranges this many times: median, 5–95 % band, regime shares, drivers.")
@click.option("--seed", type=click.IntRange(min=0), default=None,
              help="Seed for --samples (default: fresh, and reported so the run can be repeated).")
@_collector_paused
def estimate(scenarios, fmt, output, method, check, taylor_ratio, marginal_ratio, verbose, samples, seed):
    """Estimate the effective dispersivity of each SCENARIO file (TOML).

    Files that fail give one error line each; the others are still estimated, and the exit
    status is 2 if any failed. A field given as a range, e.g.
    d = { dist = "loguniform", low = "1 cm", high = "10 cm" }, is estimated at its median
    unless --samples is given.
    """
    from .pipeline import estimate as run_estimate
    from .scenario import load_uncertain_scenario

    if marginal_ratio > taylor_ratio:
        raise click.BadParameter("must not exceed --taylor-ratio", param_hint="--marginal-ratio")
    if samples is not None:
        sys.exit(_estimate_samples(scenarios, fmt, output, method, check, samples, seed, taylor_ratio,
                                   marginal_ratio, verbose))
    if seed is not None:
        raise click.BadParameter("only applies with --samples", param_hint="--seed")
    def estimate_one(path):
        uncertain = load_uncertain_scenario(path)
        if uncertain.ranges and fmt == "csv":
            click.echo(f"note: {path}: {', '.join(d.field for d in uncertain.ranges.values())} given as "
                       "ranges; estimated at their medians (add --samples 10000 for bands)", err=True)
        return run_estimate(uncertain.at_median(), method=method, check=check, taylor_ratio=taylor_ratio,
                            marginal_ratio=marginal_ratio)

    results, failed = _each_scenario(scenarios, estimate_one)
    if results:
        _write(results, fmt, output, verbose)
    sys.exit(EXIT_BAD_INPUT if failed else 0)


def _write(results, fmt, output, verbose):
    from . import report

    if fmt == "table":
        from rich.console import Console

        # highlight=False: rich's automatic highlighting of numbers in the verdict and warnings
        # compiles a large regex on first use (~5 ms of a 0.3 s run) and adds nothing here
        if output:
            with open(output, "w", encoding="utf-8") as handle:
                console = Console(file=handle, width=110, highlight=False)
                for result in results:
                    report.print_table(result, console, verbose)
        else:
            console = Console(highlight=False)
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


# ------------------------------------------------------------------------------ batch
EXIT_ROWS_FAILED = 1


@main.command()
@click.argument("base", type=click.Path(dir_okay=False, path_type=str))
@click.argument("rows", type=click.Path(dir_okay=False, path_type=str))
@click.option("-o", "--output", required=True, type=click.Path(dir_okay=False, allow_dash=True),
              help="Results CSV (written beside the target and renamed at the end); - for standard output.")
@method_option
@click.option("--taylor-ratio", type=click.FloatRange(min=0, min_open=True), default=10.0, show_default=True,
              help="Regime 'taylor' when t_adv/t_mix (runout over true mixing time) is at least this.")
@click.option("--marginal-ratio", type=click.FloatRange(min=0, min_open=True), default=1.0, show_default=True,
              help="Regime 'marginal' from this ratio up to --taylor-ratio; 'pre-asymptotic' below.")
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
    from .batch import run_batch
    from .scenario import ScenarioError

    if marginal_ratio > taylor_ratio:
        raise click.BadParameter("must not exceed --taylor-ratio", param_hint="--marginal-ratio")
    progress = sys.stderr.isatty()
    target = sys.stdout.buffer if output == "-" else output
    try:
        summary = run_batch(base, rows, target, method=method, taylor_ratio=taylor_ratio,
                            marginal_ratio=marginal_ratio, progress=progress, moments=moments)
        if output == "-":
            target.flush()
    except ScenarioError as error:
        _error(str(error))
        sys.exit(EXIT_BAD_INPUT)
    except BrokenPipeError:  # `-o - | head`: the reader has all it wants
        import os

        os.dup2(os.open(os.devnull, os.O_WRONLY), sys.stdout.fileno())
        sys.exit(141)  # as a shell reports a process ended by SIGPIPE
    if summary.failed:
        _error(f"{rows}: {summary.failed} of {summary.rows} rows failed (their reason is in the error column)")
        sys.exit(EXIT_ROWS_FAILED)


# ------------------------------------------------------------------------ uncertainty
def _estimate_samples(scenarios, fmt, output, method, check, samples, seed, taylor_ratio, marginal_ratio,
                      verbose) -> int:
    """``estimate --samples``: Monte Carlo over each scenario's ranges. Returns the exit status."""
    from .scenario import load_uncertain_scenario
    from .uncertainty import run_uncertainty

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
        return run_uncertainty(uncertain, samples, seed, method, taylor_ratio, marginal_ratio)

    results, failed = _each_scenario(scenarios, sample_one)
    for result in results:
        if result.invalid == result.samples:
            reasons = "; ".join(result.invalid_examples.values())
            _error(f"{result.source}: none of the {result.samples} samples is valid ({reasons})")
            failed = True
        if verbose:
            click.echo(f"{result.scenario}: seed {result.seed}", err=True)
    if results:
        from . import uncertainty

        if fmt == "table":
            from rich.console import Console

            handle = open(output, "w", encoding="utf-8") if output else None
            try:
                console = Console(file=handle, width=110) if handle else Console()
                for result in results:
                    uncertainty.print_table(result, console)
            finally:
                if handle:
                    handle.close()
        else:
            text = uncertainty.csv_text(results[0]) if fmt == "csv" else uncertainty.json_text(results)
            if output:
                with open(output, "w", encoding="utf-8", newline="") as handle:
                    handle.write(text)
            else:
                click.echo(text, nl=False)
    return EXIT_BAD_INPUT if failed else 0


# ----------------------------------------------------------------------------- tables
@main.group()
def table():
    """Reference tables from the closed forms.

    \b
    Examples:
      granudisp table enhancement
      granudisp table enhancement --alpha 1,1.5,2 --format csv
    """


@table.command("enhancement")
@click.option("--alpha", "alpha_spec", default="0.5:3.5:0.25", show_default=True,
              help="Exponents: start:stop:step (stop included), a list 1,1.5,2, or one value.")
@click.option("--format", "fmt", type=click.Choice(["table", "csv"]), default="table", show_default=True,
              help="table: readable; csv: alpha,enhancement_savage_dai,enhancement_constant,case.")
@click.option("-o", "--output", type=click.Path(dir_okay=False, writable=True), default=None,
              help="Write to this file instead of standard output.")
def table_enhancement(alpha_spec, fmt, output):
    """The enhancement factor f(α) for D ∝ γ̇ and constant D (paper Eq. 17), 𝒟 = D̄ (1 + f Pe²).

    The case column marks Couette (α = 1), Bagnold (3/2) and Poiseuille (2). For D ∝ γ̇,
    f is infinite (inf) for α ≥ 4.
    """
    from .enhancement import AlphaSpecError, csv_text, enhancement_rows, parse_alpha_spec, print_table

    try:
        rows = enhancement_rows(parse_alpha_spec(alpha_spec))
    except AlphaSpecError as error:
        _error(f"--alpha: {error}")
        sys.exit(EXIT_BAD_INPUT)
    if fmt == "csv":
        text = csv_text(rows)
        if output:
            with open(output, "w", encoding="utf-8", newline="") as handle:
                handle.write(text)
        else:
            click.echo(text, nl=False)
        return
    from rich.console import Console

    if output:
        with open(output, "w", encoding="utf-8") as handle:
            print_table(rows, Console(file=handle, width=110))
    else:
        print_table(rows, Console())


# ------------------------------------------------------------------------------ plots
@main.command()
@click.argument("target", type=str)
@click.option("-o", "--output", required=True, type=click.Path(dir_okay=False, writable=True),
              help="Image file: .png or .svg (the format follows the extension).")
@click.option("--dpi", type=click.IntRange(min=10, max=1200), default=150, show_default=True,
              help="Resolution of a PNG (pixels = figure size in inches x dpi).")
@method_option
@click.option("--particles", type=click.IntRange(min=100), default=None,
              help="Also track this many tracer particles to the runout and overlay their histogram (seconds).")
@click.option("--seed", type=click.IntRange(min=0), default=1, show_default=True, help="Seed for --particles.")
def plot(target, output, dpi, method, particles, seed):
    """Draw TARGET: `enhancement` (the paper's Fig. 2) or a SCENARIO file (profiles and runout).

    \b
    Examples:
      granudisp plot enhancement -o fig2.png
      granudisp plot scenarios/landslide.toml -o landslide.svg
      granudisp plot scenarios/chute.toml -o chute.png --particles 20000

    Needs matplotlib: pip install 'granudisp[plot]'.
    """
    from .plotting import PlotError, plot_enhancement, plot_scenario

    try:
        if target == "enhancement":
            if particles:
                raise click.BadParameter("only applies to a scenario plot", param_hint="--particles")
            plot_enhancement(output, dpi=dpi)
        else:
            from .pipeline import EstimateError
            from .scenario import ScenarioError

            try:
                notes = []
                plot_scenario(target, output, dpi=dpi, method=method, particles=particles, seed=seed, notes=notes)
                for note in notes:
                    click.echo(f"note: {target}: {note}", err=True)
            except ScenarioError as error:
                _error(str(error))
                sys.exit(EXIT_BAD_INPUT)
            except EstimateError as error:
                _error(f"{target}: {error}")
                sys.exit(EXIT_BAD_INPUT)
    except PlotError as error:
        _error(str(error))
        sys.exit(EXIT_BAD_INPUT)


# ------------------------------------------------------------------------------ verify
EXIT_DISAGREES = 1


@main.command()
@click.argument("scenario", type=click.Path(dir_okay=False, path_type=str))
@click.option("-n", "--particles", type=click.IntRange(min=200), default=None,
              help="Number of tracer particles (default: as many as fit a budget of about 10-15 s, 4096-40960).")
@click.option("--seed", type=click.IntRange(min=0), default=20140601, show_default=True,
              help="Seed of the random numbers: the same seed gives the same particles.")
@click.option("--time-step", "time_step", type=str, default=None,
              help='Time step with its unit, e.g. "0.05 s" (default: t_mix/25 where the depth is stepped exactly, '
                   "t_mix/100 otherwise).")
@click.option("--threads", type=click.IntRange(min=1, max=64), default=2, show_default=True,
              help="Threads tracking particles (the result does not depend on it).")
def verify(scenario, particles, seed, time_step, threads):
    """Check SCENARIO independently by tracking tracer particles (a stochastic form of paper Eq. 1).

    Prints the measured effective dispersivity 𝒟 and the spread at the runout, each with a 95 %
    confidence interval, beside the engine's 𝒟 and the moment method's σ(t_adv). Exit status 0
    when every engine value lies inside its interval, 1 when one does not, 2 for bad input.

    \b
    Examples:
      granudisp verify scenarios/landslide.toml
      granudisp verify scenarios/chute.toml --particles 40000 --seed 7
    """
    from rich.console import Console
    from rich.progress import BarColumn, Progress, TextColumn, TimeRemainingColumn

    from . import report
    from .verify import verify as track_particles
    from .pipeline import EstimateError
    from .scenario import ScenarioError, load_scenario
    from .units import TIME, UnitError, to_si

    try:
        step = None if time_step is None else to_si(time_step, TIME)
        if step is not None and not step > 0.0:
            raise UnitError(f"{time_step!r} is not positive")
    except UnitError as error:
        raise click.BadParameter(str(error), param_hint="--time-step") from None
    try:
        scene = load_scenario(scenario)
        console = Console(stderr=True)
        with Progress(TextColumn("tracking"), BarColumn(), TextColumn("{task.percentage:>3.0f} %"),
                      TimeRemainingColumn(), console=console, transient=True) as bar:
            task = bar.add_task("tracking", total=1)
            result = track_particles(
                scene, n_particles=particles, seed=seed, time_step=step, threads=threads,
                on_start=lambda total: bar.update(task, total=total),
                progress=lambda done: bar.advance(task, done))
    except ScenarioError as error:
        _error(str(error))
        sys.exit(EXIT_BAD_INPUT)
    except (EstimateError, NotImplementedError) as error:
        _error(f"{scenario}: {error}")
        sys.exit(EXIT_BAD_INPUT)
    agree = report.print_verify(result, Console())
    sys.exit(0 if agree else EXIT_DISAGREES)
