"""How long `granudisp estimate --samples` takes: 10,000 samples of a closed-form scene (target < 1 s).

    python benchmarks/bench_uncertainty.py [--samples 10000] [--repeat 7]

Measures, on scenarios/uncertain/landslide.toml (Savage–Dai, Bagnold: closed form; five ranges):
1. the library call `run_uncertainty` (sampling, row checks, the vectorised engine, bands,
   shares, Spearman drivers), best and median of --repeat runs, the scenario already loaded;
2. the same for 10x the samples, to show the cost per sample;
3. the whole command line in a fresh process (interpreter, imports, pint registry, output),
   against `python -c "import granudisp.cli"` in the same run.
Prints the load average too: timings on a shared machine are noisy.
"""

from __future__ import annotations

import argparse
import os
import statistics
import subprocess
import sys
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
SCENARIO = ROOT / "scenarios" / "uncertain" / "landslide.toml"
TARGET_SECONDS = 1.0


def timed(function, repeat):
    times = []
    for _ in range(repeat):
        start = time.perf_counter()
        function()
        times.append(time.perf_counter() - start)
    return min(times), statistics.median(times)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--samples", type=int, default=10_000)
    parser.add_argument("--repeat", type=int, default=7)
    args = parser.parse_args()

    from granudisp.scenario import load_uncertain_scenario
    from granudisp.uncertainty import run_uncertainty

    load_start = time.perf_counter()
    uncertain = load_uncertain_scenario(SCENARIO)
    load_seconds = time.perf_counter() - load_start
    n = args.samples
    run_uncertainty(uncertain, n, seed=1)  # warm up (first-use imports)
    best, median = timed(lambda: run_uncertainty(uncertain, n, seed=1), args.repeat)
    big_best, big_median = timed(lambda: run_uncertainty(uncertain, 10 * n, seed=1), max(2, args.repeat // 2))

    command = [sys.executable, "-m", "granudisp", "estimate", str(SCENARIO), "--samples", str(n), "--seed", "1",
               "--format", "csv"]
    cli_best, cli_median = timed(lambda: subprocess.run(command, check=True, capture_output=True), 3)
    import_best, _ = timed(lambda: subprocess.run([sys.executable, "-c", "import granudisp.cli"], check=True), 3)

    load = os.getloadavg() if hasattr(os, "getloadavg") else (float("nan"),) * 3
    print(f"bench_uncertainty: {SCENARIO.relative_to(ROOT)} ({len(uncertain.ranges)} ranges, closed form)")
    print(f"machine: {os.cpu_count()} cores, load average {load[0]:.2f} {load[1]:.2f} {load[2]:.2f} "
          "(a shared machine makes these numbers noisy)")
    print(f"scenario loading (pint registry, schema):   {load_seconds * 1e3:8.1f} ms (once)")
    print(f"run_uncertainty, {n:>7} samples:          best {best * 1e3:8.1f} ms, median {median * 1e3:8.1f} ms "
          f"-> {'meets' if best < TARGET_SECONDS else 'MISSES'} the target < {TARGET_SECONDS:g} s")
    print(f"run_uncertainty, {10 * n:>7} samples:          best {big_best * 1e3:8.1f} ms, median "
          f"{big_median * 1e3:8.1f} ms ({big_best / (10 * n) * 1e6:.2f} µs per sample)")
    print(f"command line, {n} samples, fresh process: best {cli_best * 1e3:8.1f} ms, median {cli_median * 1e3:8.1f} ms "
          f"(of which `import granudisp.cli` alone: {import_best * 1e3:.1f} ms)")


if __name__ == "__main__":
    main()
