"""granudisp batch on a million rows: CSV in and out against Parquet in and out, in one run.

    python benchmarks/bench_parquet.py [ROWS] [--repeat N]   # N alternated runs each (default 3)
    python benchmarks/bench_parquet.py ROWS --dask     # the same Parquet sweep on 1 and 2 dask workers
    python benchmarks/bench_parquet.py ROWS --cli [--against SRC]   # `granudisp batch` processes

``--cli`` runs the console command itself, one fresh process per run (so each pays the start-up:
imports, the scenario, the first chunk), CSV and Parquet alternated; ``--against SRC`` runs the
same alternation with another checkout's ``src`` folder first on PYTHONPATH (e.g. a
``git worktree`` of the previous commit), side by side in the same run.

The same sweep (flow.h, material.d, flow.length varying, a bad row in every thousand) is
written as rows.csv and rows.parquet, run through ``granudisp.run_batch`` both ways, and the
outputs are checked to hold the same numbers (every float64 of the Parquet output equals the
number its CSV cell reads as). Prints wall and CPU time of each and their ratio. The machine may
be shared: CPU time (process, all threads) is the steadier figure; the load average is printed.
"""

from __future__ import annotations

import os
import sys
import tempfile
import time
from pathlib import Path

import numpy as np
import pyarrow as pa
import pyarrow.csv as pacsv
import pyarrow.parquet as pq

from granudisp.sweeps import run_batch

BASE = Path(__file__).resolve().parents[1] / "scenarios" / "landslide.toml"


def rows_table(n: int) -> pa.Table:
    rng = np.random.default_rng(20140601)
    h = rng.uniform(0.3, 2.0, n)
    h[7::1000] = -1.0  # a bad row in every thousand: its reason in the error column
    return pa.table({"scenario": pa.array([f"row{i}" for i in range(n)]), "flow.h [m]": h,
                     "material.d [cm]": rng.uniform(0.5, 5.0, n), "flow.length [km]": rng.uniform(5.0, 100.0, n)})


def timed(rows: Path, out: Path, moments: bool = True):
    wall, cpu = time.perf_counter(), time.process_time()
    summary = run_batch(BASE, rows, out, moments=moments)
    return time.perf_counter() - wall, time.process_time() - cpu, summary


def main(n: int, repeat: int = 3) -> None:
    folder = Path(tempfile.mkdtemp())
    table = rows_table(n)
    pacsv.write_csv(table, folder / "rows.csv")
    pq.write_table(table, folder / "rows.parquet")
    run_batch(BASE, folder / "rows.parquet", folder / "warm.parquet") if n > 1000 else None  # imports, tables
    # The host's speed drifts (up to ~2x between minutes), so the two are alternated `repeat`
    # times and each figure is the median of its runs; each ratio is of medians.
    kinds = (("CSV", "rows.csv", "out.csv"), ("Parquet", "rows.parquet", "out.parquet"))
    runs = {kind: [] for kind, _, _ in kinds}
    for _ in range(repeat):
        for kind, rows, out in kinds:
            runs[kind].append(timed(folder / rows, folder / out))
    results = {kind: (float(np.median([r[0] for r in rs])), float(np.median([r[1] for r in rs])), rs[0][2])
               for kind, rs in runs.items()}
    parquet = pq.read_table(folder / "out.parquet")
    names = parquet.column_names
    text = pacsv.read_csv(folder / "out.csv", convert_options=pacsv.ConvertOptions(
        column_types={name: pa.string() for name in names}, strings_can_be_null=False))
    floats = [name for name in names if pa.types.is_float64(parquet.schema.field(name).type)
              and name not in table.column_names]
    same = all(np.array_equal(parquet.column(name).to_numpy(zero_copy_only=False),
                              pc_float(text.column(name)), equal_nan=True) for name in floats)
    load = os.getloadavg()[0]
    print(f"{n:,} rows, {len(names)} columns ({len(floats)} float64 result columns); load average {load:.1f} "
          f"on {os.cpu_count()} cores (a shared machine: wall times are noisy); median of {repeat} alternated runs")
    print(f"{'':10} {'wall [s]':>9} {'CPU [s]':>9} {'rows/s (wall)':>14} {'output [MB]':>12}  wall of each run [s]")
    for kind, (wall, cpu, summary) in results.items():
        size = (folder / ("out.csv" if kind == "CSV" else "out.parquet")).stat().st_size / 1e6
        each = " ".join(f"{r[0]:.2f}" for r in runs[kind])
        print(f"{kind:10} {wall:9.2f} {cpu:9.2f} {summary.rows / wall:14,.0f} {size:12.1f}  {each}")
    (cw, cc, _), (pw, pcpu, _) = results["CSV"], results["Parquet"]
    print(f"Parquet is {cw / pw:.2f}x faster in wall time, {cc / pcpu:.2f}x in CPU time; "
          f"same numbers in every result column: {same}")
    # The engine's share (Aris's moments by table look-up) is the same both ways; without it
    # the reading and writing show more plainly.
    quick = {kind: [] for kind, _, _ in kinds}
    for _ in range(repeat):
        for kind, rows, out in kinds:
            quick[kind].append(timed(folder / rows, folder / out.replace("out", "quick"), moments=False))
    (cw, cc), (pw, pcpu) = ((float(np.median([r[0] for r in quick[k]])), float(np.median([r[1] for r in quick[k]])))
                            for k in ("CSV", "Parquet"))
    print(f"--no-moments: CSV {cw:.2f} s wall / {cc:.2f} s CPU, Parquet {pw:.2f} s wall / {pcpu:.2f} s CPU: "
          f"{cw / pw:.2f}x in wall time, {cc / pcpu:.2f}x in CPU time")


def cli_runs(n: int, repeat: int, against: str | None) -> None:
    import resource
    import statistics
    import subprocess

    folder = Path(tempfile.mkdtemp())
    table = rows_table(n)
    pacsv.write_csv(table, folder / "rows.csv")
    pq.write_table(table, folder / "rows.parquet")
    here = str(Path(__file__).resolve().parents[1] / "src")
    trees = {"this checkout": here, **({f"against {against}": against} if against else {})}
    times = {(tree, kind): [] for tree in trees for kind in ("csv", "parquet")}
    for _ in range(repeat):
        for tree, src in trees.items():
            env = dict(os.environ, PYTHONPATH=src)
            env.pop("PYTHONDONTWRITEBYTECODE", None)
            for kind in ("csv", "parquet"):
                before = resource.getrusage(resource.RUSAGE_CHILDREN)
                start = time.perf_counter()
                done = subprocess.run([sys.executable, "-m", "granudisp", "batch", str(BASE), str(folder / f"rows.{kind}"),
                                       "-o", str(folder / f"out.{kind}")], env=env, capture_output=True)
                wall = time.perf_counter() - start
                after = resource.getrusage(resource.RUSAGE_CHILDREN)
                if done.returncode not in (0, 1):  # 1: the bad rows, reported in the error column
                    raise SystemExit(done.stderr.decode()[-500:])
                times[tree, kind].append((wall, after.ru_utime + after.ru_stime - before.ru_utime - before.ru_stime))
    print(f"`granudisp batch` as separate processes, {n:,} rows, {repeat} alternated runs each, medians; load "
          f"average {os.getloadavg()[0]:.1f} on {os.cpu_count()} cores")
    for tree in trees:
        (cw, cc), (pw, pcpu) = ((statistics.median(w for w, _ in times[tree, k]), statistics.median(c for _, c in times[tree, k]))
                                for k in ("csv", "parquet"))
        each = lambda k: " ".join(f"{w:.2f}" for w, _ in times[tree, k])  # noqa: E731
        print(f"{tree}: CSV {cw:.2f} s wall / {cc:.2f} s CPU ({each('csv')}), Parquet {pw:.2f} s / {pcpu:.2f} s "
              f"({each('parquet')}): {cw / pw:.2f}x in wall time, {cc / pcpu:.2f}x in CPU time")


def pc_float(column) -> np.ndarray:
    import pyarrow.compute as pc

    return pc.cast(pc.if_else(pc.equal(column, ""), None, column), pa.float64()).to_numpy(zero_copy_only=False)


def dask_scaling(n: int) -> None:
    """The Parquet sweep on a LocalCluster of 1, then 2 single-threaded worker processes on the
    loopback (``--scheduler tcp://...``), against the run in this process."""
    from distributed import LocalCluster

    folder = Path(tempfile.mkdtemp())
    pq.write_table(rows_table(n), folder / "rows.parquet")
    here = timed(folder / "rows.parquet", folder / "here.parquet")
    print(f"{n:,} rows; load average {os.getloadavg()[0]:.1f} on {os.cpu_count()} cores (shared machine)")
    print(f"in this process: {here[0]:.2f} s wall, {n / here[0]:,.0f} rows/s")
    for workers in (1, 2):
        with LocalCluster(n_workers=workers, threads_per_worker=1, processes=True, host="127.0.0.1",
                          dashboard_address=None, silence_logs=40) as cluster:
            run_batch(BASE, folder / "rows.parquet", folder / "warm.parquet", scheduler=cluster.scheduler_address)
            wall = time.perf_counter()
            run_batch(BASE, folder / "rows.parquet", folder / f"dask{workers}.parquet",
                      scheduler=cluster.scheduler_address)
            wall = time.perf_counter() - wall
        same = pq.read_table(folder / f"dask{workers}.parquet").equals(pq.read_table(folder / "here.parquet"))
        print(f"{workers} worker{'s' if workers > 1 else ' '}: {wall:.2f} s wall, {n / wall:,.0f} rows/s; "
              f"same file as in this process: {same}")


if __name__ == "__main__":
    rows = int(sys.argv[1]) if len(sys.argv) > 1 and sys.argv[1].isdigit() else 1_000_000
    repeat = int(sys.argv[sys.argv.index("--repeat") + 1]) if "--repeat" in sys.argv else 3
    if "--cli" in sys.argv:
        cli_runs(rows, repeat, sys.argv[sys.argv.index("--against") + 1] if "--against" in sys.argv else None)
    else:
        dask_scaling(rows) if "--dask" in sys.argv else main(rows, repeat)
