"""Skip what a scene does not need (issue 4): which modules a command loads, in a fresh interpreter.

A closed-form scene must not import scipy's numerical modules (pint imports the bare scipy
package when it is installed, which is fine); the quadrature is numpy only, so no scene needs
them. ``granudisp --help`` must load none of them, nor rich's tables, nor numpy, pint or
pydantic. The pint registry is built lazily, once, with pint's disk cache. Each check runs a
new ``python`` process and reads ``sys.modules`` at the end, so nothing imported by the test
session itself can hide a regression.
"""

from __future__ import annotations

import json
import subprocess
import sys
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
SCIPY_NUMERICS = ("scipy.integrate", "scipy.special", "scipy.interpolate", "scipy.linalg", "scipy.optimize",
                  "scipy.stats")
HEAVY = SCIPY_NUMERICS + ("rich.table", "matplotlib")

PROBE = """
import contextlib, io, json, sys
from granudisp.cli import main
with contextlib.redirect_stdout(io.StringIO()), contextlib.redirect_stderr(io.StringIO()):
    try:
        main({argv!r}, standalone_mode=False)
    except SystemExit:
        pass
print(json.dumps(sorted(sys.modules)))
"""


def modules_after(argv):
    """The names in ``sys.modules`` after ``granudisp <argv>`` in a fresh interpreter."""
    done = subprocess.run([sys.executable, "-c", PROBE.format(argv=argv)], cwd=ROOT, capture_output=True,
                          text=True, check=True)
    return set(json.loads(done.stdout.splitlines()[-1]))


def loaded(modules, prefixes):
    return sorted(m for m in modules if m.startswith(prefixes))


@pytest.mark.parametrize("argv", [
    ["estimate", "scenarios/landslide.toml"],
    ["estimate", "scenarios/landslide.toml", "--format", "csv"],
    ["estimate", "scenarios/landslide.toml", "--format", "json", "--check"],  # runs the quadrature too
    # quadrature only for 𝒟; its finite-time moments (no tables for Hwang–Hogg's shape) come from
    # the graded-mesh Laplace solver (scipy.linalg) and its distribution may take the short-time
    # kernel (scipy.special.ndtr): those two, nothing else
    ["estimate", "scenarios/chute_hwang_hogg.toml", "--format", "csv"],
    ["estimate", "scenarios/chute.toml", "--format", "csv"],  # speed from the mu(I) rheology
    # ranges read by pydantic, the median estimate in closed form (sampling is --samples' business)
    ["estimate", "scenarios/uncertain/landslide.toml", "--format", "csv"],
])
def test_estimates_import_no_scipy_numerics(argv):
    modules = modules_after(argv)
    assert "granudisp.pipeline" in modules  # the probe really ran an estimate
    allowed = ("scipy.linalg", "scipy.special") if "chute_hwang_hogg" in argv[1] else ()
    assert [m for m in loaded(modules, SCIPY_NUMERICS) if not m.startswith(allowed)] == []
    if "--format" in argv:  # rich tables only for the table format
        assert loaded(modules, ("rich.table",)) == []


@pytest.mark.parametrize("argv", [["--help"], ["estimate", "--help"]])
def test_help_imports_no_numerics_and_no_rich_tables(argv):
    modules = modules_after(argv)
    assert loaded(modules, HEAVY) == []
    assert {"numpy", "pint", "pydantic", "scipy"} & modules == set()


REGISTRY_PROBE = """
import json, sys
import granudisp, granudisp.pipeline, granudisp.scenario
lazy = "pint" not in sys.modules
from granudisp import estimate, load_scenario, units
from granudisp.units import registry
for name in ("landslide", "chute", "chute_hwang_hogg"):
    estimate(load_scenario(f"scenarios/{name}.toml"))
common = {"pint": "pint" in sys.modules, "misses": registry.cache_info().misses}
for text, dimension in (("3 ft", units.LENGTH), ("10 mph", units.SPEED), ("2 yd", units.LENGTH)):
    units.to_si(text, dimension)
info = registry.cache_info()
print(json.dumps({"lazy": lazy, "common": common, "misses": info.misses, "hits": info.hits,
                  "disk_cache": getattr(registry(), "_diskcache", None) is not None}))
"""


def test_pint_registry_is_built_lazily_and_once_with_the_disk_cache():
    """Importing the library does not import pint, nor do three scenarios in the common units
    (units.COMMON_FACTORS); the first other unit builds one registry, which uses pint's disk
    cache (about 20 ms instead of 150 ms; benchmarks/bench_startup.py), and the next ones reuse it."""
    done = subprocess.run([sys.executable, "-c", REGISTRY_PROBE], cwd=ROOT, capture_output=True, text=True, check=True)
    info = json.loads(done.stdout.splitlines()[-1])
    assert info["lazy"], "importing granudisp imported pint"
    assert info["common"] == {"pint": False, "misses": 0}
    assert info["misses"] == 1 and info["hits"] >= 2
    assert info["disk_cache"]


def test_estimate_resumes_the_garbage_collector():
    """The CLI pauses the cyclic collector while a command runs (start-up); it must be back on
    afterwards, e.g. for a library user or a test that runs the CLI in-process."""
    code = ("import contextlib, gc, io\nfrom granudisp.cli import main\n"
            "with contextlib.redirect_stdout(io.StringIO()):\n"
            "    try:\n        main(['estimate', 'scenarios/landslide.toml'], standalone_mode=False)\n"
            "    except SystemExit:\n        pass\nprint(gc.isenabled())")
    done = subprocess.run([sys.executable, "-c", code], cwd=ROOT, capture_output=True, text=True, check=True)
    assert done.stdout.split()[-1] == "True"
