"""``granudisp verify``: check a scenario by tracking tracer particles."""

from __future__ import annotations

import sys

import click

from .. import defaults
from .options import Quantity, console_for, library_errors, output_option, scenario_inputs, write_text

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
@click.option("--format", "fmt", type=click.Choice(["table", "json"]), default="table", show_default=True,
              help="table: readable; json: every engine value beside the particles' value and 95 % interval.")
@output_option
def verify(scenario, particles, seed, time_step, threads, fmt, output):
    """Check SCENARIO independently by tracking tracer particles (a stochastic form of paper Eq. 1).

    Prints the measured effective dispersivity 𝒟 and the spread at the runout, each with a 95 %
    confidence interval, beside the engine's 𝒟 and the moment method's σ(t_adv). An interval too
    unreliable to judge by (a skewness carried by a few tracers) is shown and not judged. Exit
    status 0 when every judged engine value lies inside its interval, 1 when one does not, 2 for
    bad input.

    \b
    Examples:
      granudisp verify scenarios/landslide.toml
      granudisp verify scenarios/chute.toml --particles 40000 --seed 7
      granudisp verify scenarios/landslide.toml --format json -o check.json
    """
    from rich.console import Console
    from rich.progress import BarColumn, Progress, TextColumn, TimeRemainingColumn

    from .. import report
    from ..safeio import check_target
    from ..scenario import load_scenario
    from ..verify import verify as track_particles

    inputs = scenario_inputs(scenario)
    check_target(output, inputs)  # before the tracking: onto the scenario or its table, an empty path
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
    if fmt == "json":
        import json

        record = verify_record(result)
        write_text(output, json.dumps(record, indent=2, ensure_ascii=False, allow_nan=False) + "\n", inputs)
        agree = record["agree"]
    else:
        with console_for(output, inputs) as out:
            agree = report.print_verify(result, out)
    sys.exit(0 if agree else EXIT_DISAGREES)


def verify_record(result) -> dict:
    """A :class:`~granudisp.verify.VerifyReport` as JSON: the run, then per quantity the engine's
    value, the particles' value and 95 % interval, and whether the interval holds the engine's
    (``agree``: all of them do, of those ``judged``; ``caveat`` says why an interval may not be
    honest, or why it is not judged). SI units, named in each entry; null where not computed."""
    from ..display import json_value

    checks = []
    for quantity, unit, engine, measured in (
            ("D_eff", "m^2/s", result.D_eff, result.D_measured),
            ("sigma_moments", "m", result.sigma_moments, result.sigma_measured),
            ("skewness", "", result.skewness_moments, result.skewness_measured)):
        if engine is None or measured is None:
            continue
        checks.append({"quantity": quantity, "unit": unit, "engine": json_value(float(engine)),
                       "particles": json_value(float(measured.value)), "low": json_value(float(measured.low)),
                       "high": json_value(float(measured.high)), "agree": bool(measured.contains(engine)),
                       "judged": measured.judged, "caveat": measured.caveat or None})
    return {"scenario": result.scenario, "particles": result.particles, "seed": result.seed,
            "time_step [s]": json_value(result.time_step), "steps": result.steps, "scheme": result.scheme,
            "t_mix [s]": json_value(result.t_mix), "t_advection [s]": json_value(result.t_advection),
            "sigma_taylor [m]": json_value(result.sigma_taylor), "regime": result.regime,
            "agree": all(check["agree"] for check in checks if check["judged"]), "checks": checks}
