"""``granudisp plot``: the paper's Fig. 2, or a scenario's profiles and runout."""

from __future__ import annotations

import click

from .. import defaults
from .options import CommandError, library_errors, method_option


@click.command()
@click.argument("target", type=str)
@click.option("-o", "--output", required=True, metavar="FILE",
              help="Image file: .png or .svg (the format follows the extension).")
@click.option("--dpi", type=click.IntRange(min=10, max=1200), default=defaults.DPI, show_default=True,
              help="Resolution of a PNG (pixels = figure size in inches x dpi).")
@method_option
@click.option("--particles", type=click.IntRange(min=100), default=None,
              help="Also track this many tracer particles to the runout and overlay their histogram (seconds).")
@click.option("--seed", type=click.IntRange(min=0), default=defaults.PLOT_SEED, show_default=True,
              help="Seed for --particles.")
def plot(target, output, dpi, method, particles, seed):
    """Draw TARGET: `enhancement` (the paper's Fig. 2) or a SCENARIO file (profiles and runout).

    \b
    Examples:
      granudisp plot enhancement -o fig2.png
      granudisp plot scenarios/landslide.toml -o landslide.svg
      granudisp plot scenarios/chute.toml -o chute.png --particles 20000

    Needs matplotlib: pip install 'granudisp[plot]'.
    """
    from ..plotting import PlotError, plot_enhancement, plot_scenario

    try:
        if target == "enhancement":
            if particles:
                raise click.BadParameter("only applies to a scenario plot", param_hint="--particles")
            plot_enhancement(output, dpi=dpi)
            return
        notes = []
        with library_errors(target):
            plot_scenario(target, output, dpi=dpi, method=method, particles=particles, seed=seed, notes=notes)
        for note in notes:
            click.echo(f"note: {target}: {note}", err=True)
    except PlotError as error:
        raise CommandError(str(error)) from None
