"""What every command shares: options and parameter types, the one error type, output helpers.

Imports nothing numerical at module level (``granudisp --help`` stays light); library modules
are imported inside the functions that need them.
"""

from __future__ import annotations

import atexit
import contextlib
import functools
import gc
import math

import click

from .. import defaults

#: Exit statuses (README "Exit status"; ``granudisp --help``).
EXIT_OK = 0
#: Some rows of a batch failed (their reason is in the error column), or verify disagrees.
EXIT_SOME_FAILED = 1
#: Bad input: a scenario, a rows header, an option value, an output that cannot be written.
EXIT_BAD_INPUT = 2
#: An internal error (a bug): one line and a hint to report it; the traceback with --debug.
EXIT_INTERNAL = 3
#: Standard output's reader went away (``granudisp ... | head``), as a shell reports SIGPIPE.
EXIT_BROKEN_PIPE = 128 + 13
#: Interrupted by Ctrl-C (SIGINT), as a shell reports it.
EXIT_INTERRUPTED = 128 + 2

#: Where to report an internal error.
REPORT_HINT = "this is a bug in granudisp; please report it with the command and its input files " \
              "(run again with --debug for the traceback)"


class CommandError(click.ClickException):
    """A library error as the CLI reports it: one ``error: ...`` line on stderr, exit status 2."""

    exit_code = EXIT_BAD_INPUT

    def show(self, file=None) -> None:
        echo_error(self.message)


def echo_error(message: str) -> None:
    """``error: ...`` on stderr, one line per line of ``message`` (a file with several
    mistakes lists each), for a failure that does or does not end the command."""
    for line in message.splitlines() or [""]:
        click.echo(f"error: {line}", err=True)


def library_message(error: Exception, where: str | None = None) -> str | None:
    """The one-line message of a library error, or None when ``error`` is not one.

    A :class:`~granudisp.model.ScenarioError` and an :class:`~granudisp.safeio.OutputError`
    name their file themselves; the others are prefixed with ``where`` (the file being run)."""
    from ..model import EstimateError, ScenarioError
    from ..safeio import OutputError
    from ..transverse import TracerUnsupported
    from ..units import UnitError

    if isinstance(error, (ScenarioError, OutputError)):
        return str(error)
    if isinstance(error, UnitError):
        return f"{where}: {error}" if where else str(error)
    if isinstance(error, (EstimateError, TracerUnsupported)):  # a line each, each naming the file
        return "\n".join(f"{where}: {line}" for line in str(error).splitlines()) if where else str(error)
    return None


@contextlib.contextmanager
def library_errors(where: str | None = None):
    """Turn a library error raised inside the block into :class:`CommandError`."""
    try:
        yield
    except (ValueError, NotImplementedError) as error:
        message = library_message(error, where)
        if message is None:
            raise
        raise CommandError(message) from None


def each_scenario(paths, work):
    """``work(path)`` for every scenario file; each library failure becomes one error line and
    the others still run. Returns the results and the exit status so far: 0, or
    :data:`EXIT_BAD_INPUT` where a file failed. An unexpected error (a bug) in one of several
    files is one line naming it, the others still run and are written, and the status is
    :data:`EXIT_INTERNAL`; with one file, or with ``--debug``, it propagates (the one handler,
    :func:`run_guarded`, or the traceback)."""
    results, status = [], 0
    for path in paths:
        try:
            results.append(work(path))
        except (click.exceptions.ClickException, click.exceptions.Exit, click.exceptions.Abort, BrokenPipeError):
            raise  # the command's own answers, and standard output's reader gone: the one handler's
        except Exception as error:  # noqa: BLE001 (a library error, or a bug: _bug_in_one_of_several)
            message = library_message(error, path) if isinstance(error, (ValueError, NotImplementedError)) else None
            if message is None:
                status = max(status, _bug_in_one_of_several(paths, path, error))
                continue
            echo_error(message)
            status = max(status, EXIT_BAD_INPUT)
    return results, status


def _bug_in_one_of_several(paths, path, error) -> int:
    """Report a bug met on ``path`` as one line and return :data:`EXIT_INTERNAL`, so that the other
    files' results are not lost with it; re-raise it where there is no other file or ``--debug``
    asks for the traceback (called inside the ``except``)."""
    context = click.get_current_context(silent=True)
    debug = bool(context is not None and context.find_root().params.get("debug"))
    if len(paths) < 2 or debug:
        raise error
    echo_error(f"{path}: {_internal_error_line(error)}")
    return EXIT_INTERNAL


def _internal_error_line(error) -> str:
    """``internal error: Type: what it said`` (on one line, at most 300 characters of it) with the
    hint to report it: how :func:`run_guarded` and :func:`each_scenario` show a bug."""
    detail = " ".join(str(error).split())[:300]
    return f"internal error: {type(error).__name__}{': ' + detail if detail else ''} ({REPORT_HINT})"


def collector_paused(command):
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


# ----------------------------------------------------------------------------- options
method_option = click.option(
    "--method", type=click.Choice(list(defaults.METHODS)), default=defaults.METHODS[0], show_default=True,
    help="How to compute 𝒟: closed form where one exists (auto), or force one.")


def ratio_options(command):
    """``--taylor-ratio`` and ``--marginal-ratio`` (the regime thresholds on t_adv/t_mix), checked
    as a pair before the command runs: the marginal ratio must not exceed the Taylor ratio."""

    @functools.wraps(command)
    def checked(*args, **kwargs):
        if kwargs["marginal_ratio"] > kwargs["taylor_ratio"]:
            raise click.BadParameter("must not exceed --taylor-ratio", param_hint="--marginal-ratio")
        return command(*args, **kwargs)

    positive = PositiveRatio()
    checked = click.option(
        "--marginal-ratio", type=positive, default=defaults.MARGINAL_RATIO, show_default=True,
        help="Regime 'marginal' from this ratio up to --taylor-ratio; 'pre-asymptotic' below.")(checked)
    return click.option(
        "--taylor-ratio", type=positive, default=defaults.TAYLOR_RATIO, show_default=True,
        help="Regime 'taylor' when t_adv/t_mix (runout over true mixing time) is at least this.")(checked)


class PositiveRatio(click.FloatRange):
    """A regime threshold: a finite number above 0 (``nan``, ``inf``, ``1e400`` refused); a wrong
    value is one error line. A FloatRange still, so ``--help`` shows ``FLOAT RANGE [x>0]``."""

    def __init__(self):
        super().__init__(min=0, min_open=True)

    def convert(self, value, param, ctx):
        hint = param.opts[0] if param is not None and param.opts else "value"
        try:
            number = float(value)
        except (TypeError, ValueError):
            number = None
        problem = ("is not a number" if number is None else "is not a finite number" if not math.isfinite(number)
                   else "is not positive" if not number > 0 else None)
        if problem:
            raise CommandError(f"{hint}: {value!r} {problem} (expected a positive ratio, e.g. 10)")
        return number


# A plain string, not click.Path: open_output says what is wrong with a target in one line, and
# click's own checks would refuse a FIFO and print usage text for a missing folder.
output_option = click.option("-o", "--output", metavar="FILE", default=None,
                             help="Write to this file (replaced whole, atomically; a device or FIFO is written "
                                  "through) instead of standard output; - for standard output.")


class Quantity(click.ParamType):
    """A value with its unit, e.g. ``"0.05 s"``, converted to SI (positive)."""

    name = "quantity"

    def __init__(self, dimension_name: str):
        self.dimension_name = dimension_name

    def convert(self, value, param, ctx):
        if not isinstance(value, str):
            return value
        from .. import units

        try:
            si = units.to_si(value, getattr(units, self.dimension_name))
        except units.UnitError as error:
            raise click.BadParameter(str(error), ctx, param_hint=self._hint(param)) from None
        if not si > 0.0:
            raise click.BadParameter(f"{value!r} is not positive", ctx, param_hint=self._hint(param))
        return si

    @staticmethod
    def _hint(param):
        return param.opts[0] if param is not None and param.opts else None


class AlphaSpec(click.ParamType):
    """Profile exponents: ``start:stop:step`` (stop included), a list ``1,1.5,2``, or one value."""

    name = "alpha"

    def convert(self, value, param, ctx):
        from ..tables import AlphaSpecError, parse_alpha_spec

        try:
            return parse_alpha_spec(value)
        except AlphaSpecError as error:
            raise CommandError(f"--alpha: {error}") from None


# ------------------------------------------------------------------------------ output
def scenario_inputs(*scenarios) -> list:
    """The scenario paths given and the files they read (their profile tables,
    :func:`~granudisp.scenario.files_read`): the ``inputs`` an output must not replace."""
    from ..scenario import files_read

    return [*scenarios, *(table for path in scenarios for table in files_read(path))]


def distinct_outputs(targets: dict) -> None:
    """Refuse two of a command's outputs (``{option: path or None}``) that are the same file, or
    both standard output (None or ``-``): the second would replace the first (``fit --curve
    x.csv -o x.csv`` kept only the table). Raises :class:`CommandError`."""
    import os

    seen = {}
    for option, target in targets.items():
        key = "standard output" if target is None or target == "-" else os.path.realpath(os.fspath(target))
        if key in seen:
            where = key if key == "standard output" else f"the same file, {os.fspath(target)!r}"
            raise CommandError(f"{seen[key]} and {option} both write to {where} (expected a different file for each)")
        seen[key] = option


def write_text(output: str | None, text: str, inputs=()) -> None:
    """``text`` to the file ``output`` (UTF-8, through :func:`~granudisp.safeio.open_output`), or
    to standard output (None or ``-``); never onto one of the command's ``inputs``. Raises
    :class:`~granudisp.safeio.OutputError` (an empty ``output`` too)."""
    from ..safeio import open_output

    with open_output("-" if output is None else output, inputs=inputs) as out:
        out.write(text)


@contextlib.contextmanager
def console_for(output: str | None, inputs=(), **options):
    """A rich console on the file ``output`` (110 columns wide) or on standard output, written
    through :func:`~granudisp.safeio.open_output` (never onto one of the command's ``inputs``)."""
    from rich.console import Console

    from ..safeio import open_output

    to_file = bool(output) and output != "-"
    with open_output("-" if output is None else output, inputs=inputs) as out:
        # emoji=False: ":fire:" in a scenario's name is text, not an emoji (its [words] are escaped
        # where printed)
        yield Console(file=out, **({"width": 110} if to_file else {}), **{"emoji": False, **options})


def working_on(what: str):
    """A spinner with ``what`` on standard error while a scenario runs, where standard error is a
    terminal (the distribution and the residence-time curve can take tens of seconds before
    mixing, silently otherwise); nothing where it is a file or a pipe, so logs stay clean."""
    import sys

    stream = sys.stderr
    if not (hasattr(stream, "isatty") and stream.isatty()):
        return contextlib.nullcontext()
    from rich.console import Console
    from rich.live import Live
    from rich.spinner import Spinner
    from rich.text import Text

    # transient: the line goes away when the work is done, before the command writes its answer;
    # no redirection of the streams (rich's status would send standard output's writes to the terminal)
    return Live(Spinner("dots", Text(what)), console=Console(file=stream), transient=True, redirect_stdout=False,
                redirect_stderr=False, refresh_per_second=12.5)


def one_line_usage_error(error: click.exceptions.UsageError) -> CommandError:
    """A usage error as one ``error: ...`` line naming the command's help (click prints its usage,
    a hint and the error on four lines)."""
    where = f" (see '{error.ctx.command_path} --help')" if error.ctx is not None else ""
    # (click lists the choices of a missing option one per line: one line, as every other error)
    return CommandError(f"{' '.join(error.format_message().split()).rstrip('.')}{where}")


# ---------------------------------------------------------------------- the one handler
def run_guarded(invoke, debug: bool = False):
    """Run ``invoke()`` (the whole command) and map what escapes it to an exit status.

    A library error (:func:`library_message`) and an unwritable output: ``error: ...`` and exit
    status 2; standard output's reader gone: quietly, 141; Ctrl-C: 130; anything else is a bug:
    one line with a hint to report it, exit status 3 (with ``debug``: the traceback instead).
    A usage error of a command (a bad option value, an option that does not apply) becomes one
    ``error: ...`` line naming the command's help, exit status 2, where click printed its usage,
    a hint and the error on four lines; click's other exceptions (``sys.exit``, ``--help``) pass
    through. Python RuntimeWarnings (numpy's floating-point warnings) are not shown unless
    ``debug``.
    """
    import sys
    import warnings

    try:
        with warnings.catch_warnings():
            if not debug:  # floating-point warnings are not for the user: a result that overflowed,
                # underflowed or is not finite says so in its warnings column (report.warning_column)
                warnings.simplefilter("ignore", RuntimeWarning)
            return invoke()
    except click.exceptions.UsageError as error:
        if isinstance(error, getattr(click.exceptions, "NoArgsIsHelpError", ())):
            raise  # a command with no arguments that shows its help
        raise one_line_usage_error(error) from None
    except (click.exceptions.ClickException, click.exceptions.Exit, click.exceptions.Abort):
        raise
    except KeyboardInterrupt:
        click.echo("interrupted", err=True)
        sys.exit(EXIT_INTERRUPTED)
    except Exception as error:
        from ..safeio import OutputError, silence_stdout

        if isinstance(error, OutputError) and error.broken_pipe or isinstance(error, BrokenPipeError):
            silence_stdout()
            sys.exit(EXIT_BROKEN_PIPE)
        message = library_message(error)
        if message is not None:
            raise CommandError(message) from None
        if debug:
            raise
        echo_error(_internal_error_line(error))
        sys.exit(EXIT_INTERNAL)
