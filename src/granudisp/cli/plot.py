"""``granudisp plot``: the paper's Fig. 2, a scenario's profiles and runout, or its residence-time curve."""

from __future__ import annotations

import click

from .. import defaults
from .options import CommandError, library_errors, method_option, working_on

#: Times drawn for --rtd by default.
RTD_POINTS = 400


@click.command()
@click.argument("target", type=str)
@click.option("-o", "--output", required=True, metavar="FILE",
              help="Image file: .png, .svg or .pdf (the format follows the extension).")
@click.option("--dpi", type=click.IntRange(min=10, max=1200), default=defaults.DPI, show_default=True,
              help="Resolution of a PNG (pixels = figure size in inches x dpi).")
@method_option
@click.option("--particles", type=click.IntRange(min=100), default=None,
              help="Also track this many tracer particles to the runout and overlay their histogram (seconds).")
@click.option("--seed", type=click.IntRange(min=0), default=defaults.PLOT_SEED, show_default=True,
              help="Seed for --particles.")
@click.option("--rtd", is_flag=True,
              help="Draw the residence-time curve at the runout station instead: E(t), the net tracer flux "
                   "through x = length over time (unit area), and F(t) on a second axis, with the mean and the "
                   "5/50/95 % times marked (seconds).")
@click.option("--points", type=click.IntRange(min=10, max=100_000), default=None,
              help=f"Times drawn for --rtd (default {RTD_POINTS}).")
def plot(target, output, dpi, method, particles, seed, rtd, points):
    """Draw TARGET: `enhancement` (the paper's Fig. 2) or a SCENARIO file (profiles and runout).

    \b
    Examples:
      granudisp plot enhancement -o fig2.png
      granudisp plot scenarios/landslide.toml -o landslide.svg
      granudisp plot scenarios/chute.toml -o chute.png --particles 20000
      granudisp plot scenarios/chute.toml -o chute-rtd.pdf --rtd

    The runout panel draws the computed depth-averaged concentration at t_adv (bounded by
    the bed and surface travel); Taylor's Gaussian is dashed, for comparison only.

    Needs matplotlib: pip install 'granudisp[plot]'.
    """
    from ..plotting import PlotError, plot_enhancement, plot_scenario
    from ..safeio import check_target

    check_target(output, [target])  # before the figure is computed (seconds): a missing folder, a folder
    if points is not None and not rtd:
        raise click.BadParameter("only applies with --rtd", param_hint="--points")
    points = RTD_POINTS if points is None else points
    try:
        if target == "enhancement":
            for flag, given in (("--particles", particles), ("--rtd", rtd)):
                if given:
                    raise click.BadParameter("only applies to a scenario plot", param_hint=flag)
            plot_enhancement(output, dpi=dpi)
            return
        if rtd and particles:
            raise click.BadParameter("cannot be combined with --rtd", param_hint="--particles")
        notes = []
        with library_errors(target), working_on(f"plotting {target}"):
            plot_scenario(target, output, dpi=dpi, method=method, particles=particles, seed=seed, notes=notes,
                         rtd=rtd, points=points)
        for note in notes:
            click.echo(f"note: {target}: {note}", err=True)
    except PlotError as error:
        raise CommandError(str(error)) from None
