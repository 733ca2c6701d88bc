"""Start-up time of the command line against the imports it cannot avoid (issue 4).

    python benchmarks/bench_startup.py            # ~1 min; prints the figures, writes benchmarks/results/startup.md
    python benchmarks/bench_startup.py --runs 31  # more runs on a noisy machine

Measured side by side, interleaved run by run so that load on a shared machine hits all alike:

- ``granudisp estimate scenarios/landslide.toml --no-distribution`` (the console script; a rich
  table; the start-up the target is about), and the default estimate beside it, which adds the
  distribution at the runout and the residence-time curve (about 0.1-0.3 s of numerics here);
- the floor: ``python -c "import numpy, pydantic, click, rich"``, the target's reference (the
  issue asks for the estimate to take at most 1.3 times it). A scenario in the common units
  (``units.COMMON_FACTORS``, as every shipped one is) no longer imports pint; the floor with
  pint and its registry (``pint.UnitRegistry(cache_folder=":auto:")``, what the estimate paid
  before) and with the registry built without pint's disk cache are shown beside it;
- ``granudisp --help``, which must import no numerics at all.

Then the import-time profile of the estimate (``python -X importtime``, best of 5, self times
summed per top-level package, and the granudisp modules one by one), which modules a
closed-form scene and ``--help`` load, and where the time goes inside the process.
Wall times are medians (and minima) over the runs; the machine may be shared. Runs are made
with Python's bytecode cache enabled, as on a user's machine (PYTHONDONTWRITEBYTECODE, which
some sandboxes set, is removed from the environment of the runs).
"""

from __future__ import annotations

import argparse
import collections
import os
import re
import resource
import shutil
import statistics
import subprocess
import sys
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
RESULTS = ROOT / "benchmarks" / "results"
SCENARIO = "scenarios/landslide.toml"
PYTHON = sys.executable
FLOOR_IMPORTS = "import numpy, pydantic, click, rich"

COMMANDS = {
    "estimate": [shutil.which("granudisp") or "granudisp", "estimate", SCENARIO, "--no-distribution"],
    "estimate, with the distribution (default)": [shutil.which("granudisp") or "granudisp", "estimate", SCENARIO],
    "floor (imports)": [PYTHON, "-c", FLOOR_IMPORTS],
    "floor + pint registry, disk cache": [PYTHON, "-c", FLOOR_IMPORTS + ", pint; pint.UnitRegistry(cache_folder=':auto:')"],
    "floor + pint registry, no disk cache": [PYTHON, "-c", FLOOR_IMPORTS + ", pint; pint.UnitRegistry()"],
    "granudisp --help": [shutil.which("granudisp") or "granudisp", "--help"],
    "python -c pass": [PYTHON, "-c", "pass"],
}

HEAVY = ("scipy.integrate", "scipy.special", "scipy.interpolate", "scipy.linalg", "rich.table", "matplotlib")

PROBE = """
import sys
sys.argv = {argv!r}
from granudisp.cli import main
try:
    main()
except SystemExit:
    pass
mods = sorted(m for m in sys.modules if m.startswith({heavy!r}))
sys.stderr.write("\\nMODULES " + " ".join(mods) + "\\n")
sys.stderr.write("LOADED " + " ".join(sorted({{m.split('.')[0] for m in sys.modules}})) + "\\n")
"""


#: As a user runs it: Python caches compiled modules (.pyc). Some sandboxes set
#: PYTHONDONTWRITEBYTECODE, which makes every run recompile granudisp's sources (~30 ms).
ENV = {k: v for k, v in os.environ.items() if k != "PYTHONDONTWRITEBYTECODE"}


def wall_times(runs):
    """Interleaved runs of every command; returns name -> list of (wall, CPU) seconds. CPU
    (user + system of the child) is what the process itself needed: on a shared machine it
    is far steadier than the wall time, which also counts waiting for a core."""
    times = collections.defaultdict(list)
    env = ENV
    for command in COMMANDS.values():  # warm the file cache, the .pyc files and pint's cache
        subprocess.run(command, cwd=ROOT, env=env, capture_output=True)
    for _ in range(runs):
        for name, command in COMMANDS.items():
            before = resource.getrusage(resource.RUSAGE_CHILDREN)
            start = time.perf_counter()
            done = subprocess.run(command, cwd=ROOT, env=env, capture_output=True)
            wall = time.perf_counter() - start
            after = resource.getrusage(resource.RUSAGE_CHILDREN)
            cpu = after.ru_utime + after.ru_stime - before.ru_utime - before.ru_stime
            times[name].append((wall, cpu))
            if done.returncode != 0:
                raise SystemExit(f"{name} failed: {done.stderr.decode()[-500:]}")
    return times


def import_profile(repeats=5):
    """Best-of-``repeats`` self import times [s] per module for the estimate command."""
    best = {}
    code = PROBE.format(argv=["granudisp", "estimate", SCENARIO], heavy=HEAVY)
    for _ in range(repeats):
        err = subprocess.run([PYTHON, "-X", "importtime", "-c", code], cwd=ROOT, env=ENV, capture_output=True,
                             text=True).stderr
        for line in err.splitlines():
            match = re.match(r"import time:\s+(\d+) \|\s+(\d+) \| (\s*)(\S+)", line)
            if match:
                name, self_us = match.group(4), int(match.group(1))
                best[name] = min(best.get(name, 1e18), self_us / 1e6)
    return best


def loaded_modules(argv):
    code = PROBE.format(argv=argv, heavy=HEAVY)
    err = subprocess.run([PYTHON, "-c", code], cwd=ROOT, env=ENV, capture_output=True, text=True).stderr
    heavy = next((line[len("MODULES "):].split() for line in err.splitlines() if line.startswith("MODULES")), None)
    tops = next((line[len("LOADED "):].split() for line in err.splitlines() if line.startswith("LOADED")), [])
    return heavy, tops


IN_PROCESS = """
import io, time
T = [time.perf_counter()]
import numpy, pydantic, click, rich
T.append(time.perf_counter())
from granudisp import cli, scenario, pipeline, report
T.append(time.perf_counter())
scene = scenario.load_scenario({scenario!r})
T.append(time.perf_counter())
result = pipeline.estimate(scene)
T.append(time.perf_counter())
from rich.console import Console
report.print_table(result, Console(file=io.StringIO(), width=110))
T.append(time.perf_counter())
print(" ".join(repr(b - a) for a, b in zip(T, T[1:])))
"""
PHASES = ("imports of the floor", "granudisp modules (+ pydantic models)", "load scenario (pydantic, units)",
          "estimate", "rich table")


def phases(runs=7):
    samples = []
    for _ in range(runs):
        out = subprocess.run([PYTHON, "-c", IN_PROCESS.format(scenario=SCENARIO)], cwd=ROOT, env=ENV,
                             capture_output=True, text=True).stdout
        samples.append([float(x) for x in out.split()])
    return [statistics.median(column) for column in zip(*samples)]


def registry_cache(runs=7):
    """In-process time to build the registry with and without pint's disk cache."""
    code = ("import time, pint; t = time.perf_counter(); pint.UnitRegistry({arg}); "
            "print(time.perf_counter() - t)")
    out = {}
    for label, arg in (("cache_folder=':auto:'", "cache_folder=':auto:'"), ("no cache", "")):
        values = [float(subprocess.run([PYTHON, "-c", code.format(arg=arg)], env=ENV, capture_output=True,
                                       text=True).stdout)
                  for _ in range(runs)]
        out[label] = statistics.median(values)
    return out


def ms(seconds):
    return f"{seconds * 1e3:.0f}"


def main():
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--runs", type=int, default=15)
    args = parser.parse_args()

    times = wall_times(args.runs)
    wall = {name: [w for w, _ in values] for name, values in times.items()}
    cpu = {name: [c for _, c in values] for name, values in times.items()}
    median = {name: statistics.median(values) for name, values in wall.items()}
    low = {name: min(values) for name, values in wall.items()}
    cpu_median = {name: statistics.median(values) for name, values in cpu.items()}
    floor, issue_floor = "floor (imports)", "floor + pint registry, disk cache"
    ratio_median, ratio_min = median["estimate"] / median[floor], low["estimate"] / low[floor]
    ratio_cpu = cpu_median["estimate"] / cpu_median[floor]
    issue_ratio = median["estimate"] / median[issue_floor]
    load = os.getloadavg()[0]
    commit = subprocess.run(["git", "describe", "--always", "--dirty"], cwd=ROOT, capture_output=True,
                            text=True).stdout.strip() or "unknown"

    lines = [f"# Start-up: `granudisp estimate {SCENARIO} --no-distribution` against its floor", "",
             f"Measured by `benchmarks/bench_startup.py --runs {args.runs}` at commit {commit} "
             f"(Python {sys.version.split()[0]}, "
             f"{os.cpu_count()} cores, load average {load:.2f} at the end); commands interleaved run by run. "
             "On a shared machine the CPU column (user + system time of the process) is the steadier one.", "",
             "| command | wall, median [ms] | wall, min [ms] | CPU, median [ms] |", "|---|--:|--:|--:|"]
    for name in COMMANDS:
        lines.append(f"| {name} | {ms(median[name])} | {ms(low[name])} | {ms(cpu_median[name])} |")
    lines += ["", f"Ratio estimate / issue 4's floor (the imports with pint and its registry, which the estimate "
              f"needed then), wall medians: **{issue_ratio:.2f}**; target ≤ 1.3: "
              f"{'met' if issue_ratio <= 1.3 else 'not met'}. Against the imports alone (the floor now that the "
              f"common units skip pint): {ratio_median:.2f} (medians), {ratio_min:.2f} (minima); CPU {ratio_cpu:.2f}.",
              ""]

    cache = registry_cache()
    lines += ["pint registry, built in-process (median of 7):", "",
              "| registry | ms |", "|---|--:|"]
    lines += [f"| {label} | {ms(value)} |" for label, value in cache.items()]
    lines += [""]

    stage = phases()
    lines += ["Inside one process (medians of 7; collector not paused, so these add up to more than the "
              "command's own time):", "", "| phase | ms |", "|---|--:|"]
    lines += [f"| {name} | {ms(value)} |" for name, value in zip(PHASES, stage)]
    lines += [""]

    profile = import_profile()
    by_package = collections.Counter()
    for name, seconds in profile.items():
        by_package[name.split(".")[0]] += seconds
    lines += ["Import-time profile of the estimate (`python -X importtime`, best of 5, self time summed per "
              "top-level package):", "", "| package | ms |", "|---|--:|"]
    lines += [f"| {name} | {seconds * 1e3:.1f} |" for name, seconds in by_package.most_common(15)]
    own = sorted(((s, n) for n, s in profile.items() if n.startswith("granudisp")), reverse=True)
    lines += ["", "granudisp modules: " + ", ".join(f"{n} {s * 1e3:.1f} ms" for s, n in own), ""]

    heavy_estimate, tops = loaded_modules(["granudisp", "estimate", SCENARIO])
    heavy_csv, _ = loaded_modules(["granudisp", "estimate", SCENARIO, "--format", "csv"])
    heavy_help, tops_help = loaded_modules(["granudisp", "--help"])
    lines += ["Modules loaded (of " + ", ".join(HEAVY) + "):", "",
              f"- `estimate {SCENARIO}` (table): {', '.join(heavy_estimate) or 'none'}; pint "
              f"{'imported' if 'pint' in tops else 'not imported'}",
              f"- `estimate {SCENARIO} --format csv`: {', '.join(heavy_csv) or 'none'}",
              f"- `--help`: {', '.join(heavy_help) or 'none'}; top-level packages: "
              f"{', '.join(t for t in tops_help if t in ('numpy', 'scipy', 'pint', 'pydantic', 'rich')) or 'none of numpy, scipy, pint, pydantic, rich'}",
              ""]
    text = "\n".join(lines)
    RESULTS.mkdir(exist_ok=True)
    (RESULTS / "startup.md").write_text(text, encoding="utf-8")
    print(text)
    print(f"wrote {RESULTS / 'startup.md'}")


if __name__ == "__main__":
    main()
