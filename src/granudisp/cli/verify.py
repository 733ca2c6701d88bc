"""``granudisp verify``: check a scenario by tracking tracer particles."""

from __future__ import annotations

import sys

import click

from .. import defaults
from .options import Quantity, library_errors

#: Exit status when an engine value lies outside its measured interval.
EXIT_DISAGREES = 1


@click.command()
@click.argument("scenario")
@click.option("-n", "--particles", type=click.IntRange(min=200), default=None,
              help="Number of tracer particles (default: as many as fit a budget of about 10-15 s, 4096-40960).")
@click.option("--seed", type=click.IntRange(min=0), default=defaults.VERIFY_SEED, show_default=True,
              help="Seed of the random numbers: the same seed gives the same particles.")
@click.option("--time-step", "time_step", type=Quantity("TIME"), default=None,
              help='Time step with its unit, e.g. "0.05 s" (default: t_mix/25 where the depth is stepped exactly, '
                   "t_mix/100 otherwise).")
@click.option("--threads", type=click.IntRange(min=1, max=64), default=defaults.VERIFY_THREADS, show_default=True,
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

    from .. import report
    from ..scenario import load_scenario
    from ..verify import verify as track_particles

    with library_errors(scenario):
        scene = load_scenario(scenario)
        console = Console(stderr=True)
        with Progress(TextColumn("tracking"), BarColumn(), TextColumn("{task.percentage:>3.0f} %"),
                      TimeRemainingColumn(), console=console, transient=True) as bar:
            task = bar.add_task("tracking", total=1)
            result = track_particles(
                scene, n_particles=particles, seed=seed, time_step=time_step, threads=threads,
                on_start=lambda total: bar.update(task, total=total),
                progress=lambda done: bar.advance(task, done))
    agree = report.print_verify(result, Console())
    sys.exit(0 if agree else EXIT_DISAGREES)
