"""defaults.py: the CLI-visible defaults live once, numpy-free, and the library and the CLI read them."""

from __future__ import annotations

import inspect
import subprocess
import sys

import click

from granudisp import defaults


def test_defaults_import_nothing_heavy():
    code = "import sys, granudisp.defaults\nprint(sorted({'numpy', 'pint', 'pydantic', 'scipy'} & set(sys.modules)))"
    done = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True)
    assert done.stdout.strip() == "[]"


def test_the_regime_thresholds_are_ordered_and_read_by_the_physics_and_the_engine():
    from granudisp.physics import spreading
    from granudisp.pipeline import run

    assert 0 < defaults.MARGINAL_RATIO < defaults.TAYLOR_RATIO
    assert (spreading.TAYLOR_RATIO, spreading.MARGINAL_RATIO) == (defaults.TAYLOR_RATIO, defaults.MARGINAL_RATIO)
    signature = inspect.signature(run).parameters
    assert signature["taylor_ratio"].default == defaults.TAYLOR_RATIO
    assert signature["marginal_ratio"].default == defaults.MARGINAL_RATIO
    assert inspect.signature(spreading.regime).parameters["taylor"].default == defaults.TAYLOR_RATIO


def test_library_functions_default_to_the_same_values():
    from granudisp.model import METHODS
    from granudisp.plotting import particle_overlay, save
    from granudisp.verify import verify

    assert METHODS == defaults.METHODS and METHODS[0] == "auto"
    parameters = inspect.signature(verify).parameters
    assert (parameters["seed"].default, parameters["threads"].default) == (defaults.VERIFY_SEED, defaults.VERIFY_THREADS)
    assert inspect.signature(save).parameters["dpi"].default == defaults.DPI
    assert inspect.signature(particle_overlay).parameters["seed"].default == defaults.PLOT_SEED


def _defaults_of(command: click.Command) -> dict:
    return {parameter.name: parameter.default for parameter in command.params}


def test_the_commands_show_the_library_defaults():
    from granudisp.cli import main

    context = click.Context(main)
    estimate = _defaults_of(main.get_command(context, "estimate"))
    assert estimate["method"] == defaults.METHODS[0]
    assert (estimate["taylor_ratio"], estimate["marginal_ratio"]) == (defaults.TAYLOR_RATIO, defaults.MARGINAL_RATIO)
    verify = _defaults_of(main.get_command(context, "verify"))
    assert (verify["seed"], verify["threads"]) == (defaults.VERIFY_SEED, defaults.VERIFY_THREADS)
    plot = _defaults_of(main.get_command(context, "plot"))
    assert (plot["dpi"], plot["seed"]) == (defaults.DPI, defaults.PLOT_SEED)
