"""Throughput and memory of `granudisp batch` against the issue's targets (issue 3).

    python benchmarks/bench_batch.py                 # ~1 min; prints the figures, writes benchmarks/results/batch.md
    python benchmarks/bench_batch.py --rows 200000   # quicker

Measured side by side in one run, each in a fresh process (wall time and peak resident
memory of that process, from os.wait4 in a small launcher):

1. closed form, ``--rows`` rows (default 1,000,000): d, chi, h, v_mean and alpha varying over
   the landslide scenario, end to end (interpreter start, reading, physics, writing);
2. the same for the first tenth of those rows, to show memory does not grow with the count;
3. Hwang–Hogg rows (quadrature), ``--quadrature-rows`` of them;
   (1-3 with ``--no-moments``: the Taylor columns alone, as these targets were set for them;)
5. the default batch, Aris's moments on every row (``sigma_moments``, ``skewness``), with alpha
   varying continuously over the tabulated range (0.3 to 2.99, Savage–Dai, uniform release),
   ``--moments-rows`` of them: rows/s against the target of 20,000;
4. the single-scenario API in a Python loop over the first ``--loop-rows`` rows of (1): read
   with the csv module, ``dataclasses.replace`` on the base scene, ``granudisp.estimate``,
   each row printed with ``report.format_cell``. Its per-row time counts the loop only (not
   the interpreter start), which flatters the loop; the batch's counts everything.

Then where the time goes in one process, stage by stage (serially, no threads), and a check
that the loop's printed results equal the batch's digit for digit. The machine may be shared:
the figures say what was measured, with the load average beside them.
"""

from __future__ import annotations

import argparse
import csv
import os
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
RESULTS = ROOT / "benchmarks" / "results"
LANDSLIDE = ROOT / "scenarios" / "landslide.toml"
HWANG_HOGG = ROOT / "scenarios" / "chute_hwang_hogg.toml"

CLOSED_HEADER = "material.d [mm],material.chi,flow.h [m],flow.mean_speed [m/s],flow.profile.alpha"
QUADRATURE_HEADER = "diffusivity.K [ms],diffusivity.base [mm^2/s],flow.h [cm],flow.mean_speed [m/s],flow.profile.alpha"

TARGETS = {"closed_seconds": 10.0, "peak_mb": 400.0, "flat": 0.20, "speedup": 50.0, "quadrature_rows_per_s": 20_000,
           "moments_rows_per_s": 20_000}


def write_rows(path: Path, header: str, columns: list[np.ndarray]) -> None:
    """A rows file with six significant digits per value, as a sweep script would write it."""
    with open(path, "w", encoding="utf-8") as handle:
        handle.write(header + "\n")
        text = [np.char.mod("%.6g", c).tolist() for c in columns]
        for start in range(0, len(text[0]), 100_000):
            handle.write("\n".join(",".join(cells) for cells in zip(*(t[start:start + 100_000] for t in text))) + "\n")


def closed_rows(n: int, rng) -> list[np.ndarray]:
    return [rng.uniform(1, 100, n), rng.uniform(0.01, 0.05, n), rng.uniform(0.5, 2, n), rng.uniform(1, 20, n),
            rng.uniform(0.5, 3.5, n)]


def moment_rows(n: int, rng) -> list[np.ndarray]:
    """Like :func:`closed_rows`, alpha over the range the moment tables cover (Savage–Dai up to 2.999)."""
    return [rng.uniform(1, 100, n), rng.uniform(0.01, 0.05, n), rng.uniform(0.5, 2, n), rng.uniform(1, 20, n),
            rng.uniform(0.3, 2.99, n)]


def quadrature_rows(n: int, rng) -> list[np.ndarray]:
    return [rng.uniform(1, 20, n), rng.uniform(0.5, 5, n), rng.uniform(0.5, 2, n), rng.uniform(0.5, 2, n),
            rng.uniform(0.5, 3.5, n)]


#: Runs ``argv`` and prints its wall time and peak RSS. A small launcher is needed: a child's
#: ru_maxrss counts the pages it shared with its parent before exec, and this script holds the
#: generated rows (hundreds of MB), which would be reported as the batch's own memory.
LAUNCHER = r"""
import os, subprocess, sys, time
start = time.perf_counter()
child = subprocess.Popen(sys.argv[1:], stdout=subprocess.DEVNULL, stderr=subprocess.PIPE)
_, status, usage = os.wait4(child.pid, 0)
print(time.perf_counter() - start, usage.ru_maxrss, os.waitstatus_to_exitcode(status))
sys.stderr.write(child.stderr.read().decode())
"""


def measure(command: list[str]) -> dict:
    """Run ``command`` in a fresh process: wall seconds, peak RSS (MB), exit status."""
    done = subprocess.run([sys.executable, "-c", LAUNCHER, *command], capture_output=True, text=True)
    seconds, peak_kb, status = done.stdout.split()
    if int(status) not in (0, 1):
        raise SystemExit(f"{' '.join(command)} failed ({status}): {done.stderr}")
    return {"seconds": float(seconds), "peak_mb": int(peak_kb) / 1024, "status": int(status), "stderr": done.stderr}


def batch(base: Path, rows: Path, out: Path, *options: str) -> dict:
    return measure([sys.executable, "-m", "granudisp", "batch", str(base), str(rows), "-o", str(out), *options])


LOOP = r'''
import csv, dataclasses, sys, time
from granudisp import estimate, load_scenario, units
from granudisp.report import format_cell
base = load_scenario(sys.argv[1])
m = float(units.si_factor("mm", units.LENGTH))
rows, limit = open(sys.argv[2], newline=""), int(sys.argv[3])
reader = csv.reader(rows)
next(reader)
start = time.perf_counter()
with open(sys.argv[4], "w", newline="") as out:
    writer = csv.writer(out, lineterminator="\n")
    for i, (d, chi, h, v, alpha) in enumerate(reader):
        if i == limit:
            break
        scene = dataclasses.replace(base, d=float(d) * m, chi=float(chi), h=float(h), mean_speed=float(v),
                                    alpha=float(alpha), profile="power")
        writer.writerow([format_cell(value) for value in estimate(scene, distribution=False).row()])
print(time.perf_counter() - start)
'''


def loop(base: Path, rows: Path, limit: int, out: Path) -> dict:
    done = subprocess.run([sys.executable, "-c", LOOP, str(base), str(rows), str(limit), str(out)],
                          capture_output=True, text=True, check=True)
    return {"seconds": float(done.stdout.strip()), "rows": limit}


def stages(base: Path, rows: Path) -> dict:
    """Seconds per stage for the whole file in this process, serially (no writer thread)."""
    from pathlib import Path as P

    from granudisp import batch as B
    from granudisp.pipeline import row_errors, run
    from granudisp.scenario import load_scenario

    scene = load_scenario(base)
    cells_header = B.read_header_cells(P(rows), str(rows))
    header = B.parse_header(cells_header, str(rows))
    parsers = {c.path: B.NumberColumn(c) for c in header if c.is_number}
    spent = dict.fromkeys(["read", "cells to SI columns", "row_errors", "run (physics)", "format and join",
                           "write"], 0.0)
    state = {"rows": 0, "bytes": 0}
    chunks = iter(B._arrow_chunks(P(rows), cells_header, state))
    with tempfile.TemporaryFile() as sink:
        while True:
            t0 = time.perf_counter()
            cells = next(chunks, None)
            t1 = time.perf_counter()
            spent["read"] += t1 - t0
            if cells is None:
                break
            built = B.build_rows(cells, header, parsers, scene)
            t2 = time.perf_counter()
            errors = row_errors(built.columns)
            t3 = time.perf_counter()
            out = run(built.columns, errors=errors)
            t4 = time.perf_counter()
            buffers = B.compose(cells, header, built, out)
            t5 = time.perf_counter()
            for buffer in buffers:
                sink.write(buffer)
            t6 = time.perf_counter()
            for key, seconds in zip(list(spent)[1:], (t2 - t1, t3 - t2, t4 - t3, t5 - t4, t6 - t5)):
                spent[key] += seconds
    return spent


def same_digits(loop_out: Path, batch_out: Path, limit: int) -> bool:
    with open(loop_out, newline="") as a, open(batch_out, newline="") as b:
        mine = list(csv.reader(a))
        reader = csv.reader(b)
        header = next(reader)
        first = header.index("scenario")
        theirs = [row[first:first + len(mine[0])] for _, row in zip(range(limit), reader)]
    return mine == theirs


def main():
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--rows", type=int, default=1_000_000, help="closed-form rows (default 1,000,000)")
    parser.add_argument("--quadrature-rows", type=int, default=200_000, help="Hwang–Hogg rows (default 200,000)")
    parser.add_argument("--loop-rows", type=int, default=500, help="rows for the Python loop (default 500)")
    parser.add_argument("--moments-rows", type=int, default=200_000,
                        help="rows of the default batch with the moments (default 200,000)")
    parser.add_argument("--no-write", action="store_true", help="do not write benchmarks/results/batch.md")
    args = parser.parse_args()
    rng = np.random.default_rng(20261212)
    load = os.getloadavg()
    with tempfile.TemporaryDirectory() as folder:
        folder = Path(folder)
        big, small, quad = folder / "closed.csv", folder / "closed_tenth.csv", folder / "hwang_hogg.csv"
        columns = closed_rows(args.rows, rng)
        write_rows(big, CLOSED_HEADER, columns)
        write_rows(small, CLOSED_HEADER, [c[: args.rows // 10] for c in columns])
        write_rows(quad, QUADRATURE_HEADER, quadrature_rows(args.quadrature_rows, rng))
        moments_file = folder / "moments.csv"
        write_rows(moments_file, CLOSED_HEADER, moment_rows(args.moments_rows, rng))

        print(f"load average before: {load[0]:.2f} {load[1]:.2f} {load[2]:.2f} (2 cores; the machine may be shared)")
        closed = batch(LANDSLIDE, big, folder / "closed_out.csv", "--no-moments")
        tenth = batch(LANDSLIDE, small, folder / "tenth_out.csv", "--no-moments")
        quadrature = batch(HWANG_HOGG, quad, folder / "hh_out.csv", "--no-moments")
        default = batch(LANDSLIDE, moments_file, folder / "moments_out.csv")
        python_loop = loop(LANDSLIDE, big, args.loop_rows, folder / "loop_out.csv")
        # estimate fills the moment columns, as the default batch does (the loop's rows include
        # alpha up to 3.5, above the tables: those rows are solved one by one, in both), so the
        # digits are compared on a default run over the loop's rows, its speed beside the loop's.
        first = folder / "first.csv"
        write_rows(first, CLOSED_HEADER, [c[: args.loop_rows] for c in columns])
        with_moments = batch(LANDSLIDE, first, folder / "first_out.csv")
        identical = same_digits(folder / "loop_out.csv", folder / "first_out.csv", args.loop_rows)
        spent = stages(LANDSLIDE, big)
        load_after = os.getloadavg()

    per_row_batch = closed["seconds"] / args.rows
    per_row_loop = python_loop["seconds"] / python_loop["rows"]
    figures = {
        "closed_seconds": closed["seconds"],
        "peak_mb": closed["peak_mb"],
        "flat": abs(closed["peak_mb"] - tenth["peak_mb"]) / closed["peak_mb"],
        "speedup": per_row_loop / per_row_batch,
        "quadrature_rows_per_s": args.quadrature_rows / quadrature["seconds"],
        "moments_rows_per_s": args.moments_rows / default["seconds"],
    }
    ok = {
        "closed_seconds": figures["closed_seconds"] <= TARGETS["closed_seconds"],
        "peak_mb": figures["peak_mb"] <= TARGETS["peak_mb"],
        "flat": figures["flat"] <= TARGETS["flat"],
        "speedup": figures["speedup"] >= TARGETS["speedup"],
        "quadrature_rows_per_s": figures["quadrature_rows_per_s"] >= TARGETS["quadrature_rows_per_s"],
        "moments_rows_per_s": figures["moments_rows_per_s"] >= TARGETS["moments_rows_per_s"],
    }
    mark = {True: "met", False: "MISSED"}
    lines = [
        "# granudisp batch: measured figures",
        "",
        f"Machine: {os.cpu_count()} cores, load average {load[0]:.2f} before and {load_after[0]:.2f} after the "
        "runs (shared with other work while measured). Each batch run is a fresh `python -m granudisp batch` "
        "process; times are end to end.",
        "",
        "| measurement | figure | target | |",
        "|---|---|---|---|",
        f"| {args.rows:,} closed-form rows, wall time | {closed['seconds']:.2f} s "
        f"({args.rows / closed['seconds']:,.0f} "
        f"rows/s) | ≤ {TARGETS['closed_seconds']:.0f} s | {mark[ok['closed_seconds']]} |",
        f"| same, peak resident memory | {closed['peak_mb']:.0f} MB | ≤ {TARGETS['peak_mb']:.0f} MB | "
        f"{mark[ok['peak_mb']]} |",
        f"| {args.rows // 10:,} rows, peak memory | {tenth['peak_mb']:.0f} MB ({tenth['seconds']:.2f} s); "
        f"differs by {figures['flat']:.0%} | within {TARGETS['flat']:.0%} | {mark[ok['flat']]} |",
        f"| Python loop over `granudisp.estimate`, {args.loop_rows:,} rows | {per_row_loop * 1e6:.0f} µs/row "
        f"(batch: {per_row_batch * 1e6:.2f} µs/row) | | |",
        f"| batch speed-up per row | {figures['speedup']:.0f}× | ≥ {TARGETS['speedup']:.0f}× | {mark[ok['speedup']]} |",
        f"| default batch (moments on every row), {args.moments_rows:,} rows, alpha varying in 0.3-2.99 | "
        f"{figures['moments_rows_per_s']:,.0f} rows/s ({default['seconds']:.2f} s end to end, "
        f"{default['peak_mb']:.0f} MB) | ≥ {TARGETS['moments_rows_per_s']:,} rows/s | "
        f"{mark[ok['moments_rows_per_s']]} |",
        f"| default batch, the loop's {args.loop_rows:,} rows (alpha to 3.5: above 2.999 solved row by row) | "
        f"{with_moments['seconds'] / args.loop_rows * 1e6:.0f} µs/row, "
        f"{per_row_loop / (with_moments['seconds'] / args.loop_rows):.1f}× the loop (start-up included) | | |",
        f"| {args.quadrature_rows:,} Hwang–Hogg rows (quadrature) | {figures['quadrature_rows_per_s']:,.0f} rows/s "
        f"({quadrature['seconds']:.2f} s, {quadrature['peak_mb']:.0f} MB) | ≥ "
        f"{TARGETS['quadrature_rows_per_s']:,} rows/s | {mark[ok['quadrature_rows_per_s']]} |",
        f"| loop and the default batch print the same digits, every column ({args.loop_rows:,} rows) | {'yes' if identical else 'NO'} | "
        "identical | " + mark[identical] + " |",
        "",
        f"Where the time goes for the {args.rows:,} closed-form rows in one process, serially (the command "
        "overlaps formatting and writing with the physics on a second thread, and formats on two):",
        "",
        "| stage | seconds | share |",
        "|---|---|---|",
    ]
    total = sum(spent.values())
    lines += [f"| {stage} | {seconds:.2f} | {seconds / total:.0%} |" for stage, seconds in spent.items()]
    lines += [f"| total | {total:.2f} | |", ""]
    text = "\n".join(lines)
    print(text)
    if not args.no_write:
        RESULTS.mkdir(parents=True, exist_ok=True)
        (RESULTS / "batch.md").write_text(text, encoding="utf-8")
        print(f"written: {RESULTS / 'batch.md'}")
    return 0 if all(ok.values()) and identical else 1


if __name__ == "__main__":
    sys.exit(main())
