"""The command-line interface: parse, call the library, print. Nothing else lives here.

``main`` is the click group (the ``granudisp`` entry point); each command is a thin module
beside this one, and :mod:`granudisp.cli.options` holds what they share. Library errors
(:class:`~granudisp.model.ScenarioError`, ...) become one line on stderr,
``error: FILE: field: what is wrong (expected ...)``, and exit status 2.
"""

from __future__ import annotations

import click

from .options import EXIT_BAD_INPUT  # noqa: F401

__all__ = ["main"]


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


from . import batch, estimate, plot, table, verify  # noqa: E402  (each registers its command on main)

main.add_command(estimate.estimate)
main.add_command(batch.batch)
main.add_command(table.table)
main.add_command(plot.plot)
main.add_command(verify.verify)
