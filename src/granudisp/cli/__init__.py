"""The command-line interface: parse, call the library, print. Nothing else lives here.

``main`` is the click group (the ``granudisp`` entry point); each command is a thin module
beside this one, and :mod:`granudisp.cli.options` holds what they share. Whatever a command
lets escape goes through one handler (:func:`~granudisp.cli.options.run_guarded`): library
errors (:class:`~granudisp.model.ScenarioError`, an unwritable output, ...) become one line
on stderr, ``error: FILE: field: what is wrong (expected ...)``, and exit status 2; a bug
becomes one line and exit status 3 (the traceback with ``--debug``).
"""

from __future__ import annotations

import click

from .options import EXIT_BAD_INPUT, one_line_usage_error, run_guarded  # noqa: F401

__all__ = ["main"]


class _Guarded(click.Group):
    """The group whose every command runs inside the one error handler."""

    def invoke(self, ctx):
        return run_guarded(lambda: super(_Guarded, self).invoke(ctx), debug=bool(ctx.params.get("debug")))

    def parse_args(self, ctx, args):
        try:
            return super().parse_args(ctx, args)
        except click.exceptions.UsageError as error:  # the group's own options (granudisp --bogus)
            if isinstance(error, getattr(click.exceptions, "NoArgsIsHelpError", ())):
                raise  # plain `granudisp`: the help, as click shows it
            raise one_line_usage_error(error) from None


@click.group(cls=_Guarded, context_settings={"help_option_names": ["-h", "--help"]})
@click.version_option(package_name="granudisp")
@click.option("--debug", is_flag=True, help="On an internal error (exit status 3), show the traceback.")
def main(debug):
    """granudisp: Taylor–Aris shear dispersion of a tagged material in a dense granular flow.

    \b
    Examples:
      granudisp estimate scenarios/landslide.toml
      granudisp estimate scenarios/*.toml --format csv -o out.csv
      granudisp estimate scenarios/chute.toml --format json
      granudisp estimate s.toml --check
      granudisp batch scenarios/landslide.toml sweep.csv -o results.csv
      granudisp verify scenarios/chute.toml
      granudisp rtd scenarios/chute.toml --format csv -o rtd.csv
      granudisp fit scenarios/lab_chute.toml scenarios/data/lab_chute_rtd.csv --parameter material.chi
      granudisp design scenarios/lab_chute.toml --vary flow.length --target regime=taylor

    \b
    Exit status:
      0    done
      1    some batch rows failed (reason in the error column), or verify disagrees
      2    bad input: a scenario file, a rows header, an option, an output that cannot be written
      3    internal error (a bug: please report it; --debug shows the traceback)
      130  interrupted (Ctrl-C); 143 terminated (SIGTERM)
      141  standard output closed by its reader (e.g. | head)
    """


from . import batch, design, estimate, fit, init, plot, rtd, schema, table, verify  # noqa: E402  (each registers its command on main)

main.add_command(estimate.estimate)
main.add_command(batch.batch)
main.add_command(table.table)
main.add_command(plot.plot)
main.add_command(verify.verify)
main.add_command(rtd.rtd)
main.add_command(fit.fit)
main.add_command(design.design)
main.add_command(schema.schema)
main.add_command(init.init)
