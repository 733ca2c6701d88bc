"""Moments of a uniform release in batch: rows per second and error against the direct solver.

Rows: alpha uniform in (0.05, 3.95), each row Savage–Dai (c = 0, b = 1) where alpha < 3 with
probability 1/2 and constant D (b = 0, c = 1) otherwise (a mixing time exists on every row),
tau log-uniform in (1e-4, 1e3), Pe log-uniform in (1e-2, 1e6). Timed:
:func:`granudisp.physics.uniform_moments.uniform_release_moments` on all rows at once (tables
loaded beforehand; the one-time load is printed). Error: against
:func:`granudisp.physics.moments.power_runout_moments` (graded-mesh solver, fine model) row by
row, relative in sigma and absolute in the skewness; and the digits of one row alone against
the same row in the batch.

    python benchmarks/bench_moments.py [--rows 20000] [--check 20000] [--out benchmarks/results/moments.md]
"""

from __future__ import annotations

import argparse
import time
from concurrent.futures import ProcessPoolExecutor

import numpy as np


def random_rows(n: int, seed: int = 2026):
    rng = np.random.default_rng(seed)
    alpha = rng.uniform(0.05, 3.95, n)
    savage_dai = (alpha < 3.0) & (rng.random(n) < 0.5)
    c = np.where(savage_dai, 0.0, 1.0)
    b = np.where(savage_dai, 1.0, 0.0)
    tau = 10.0 ** rng.uniform(-4.0, 3.0, n)
    Pe = 10.0 ** rng.uniform(-2.0, 6.0, n)
    return alpha, c, b, tau, Pe


def _direct(args):
    from granudisp.physics.moments import power_runout_moments

    alpha, c, b, tau, Pe = args
    r = power_runout_moments(alpha, c, b, None, [tau], Pe)
    return r.variance[0], r.third[0], r.sigma_error[0], r.skewness_error[0]


def main():
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--rows", type=int, default=20000)
    parser.add_argument("--check", type=int, default=20000, help="rows compared with the direct solver")
    parser.add_argument("--out", default=None)
    options = parser.parse_args()

    from granudisp.physics import uniform_moments as um

    start = time.perf_counter()
    for family in ("savage-dai", "constant"):
        um.tables(family)
    load = time.perf_counter() - start
    rows = random_rows(options.rows)
    um.uniform_release_moments(*(v[:100] for v in rows))  # warm-up
    timings = []
    for _ in range(5):
        start = time.perf_counter()
        variance, third, error = um.uniform_release_moments(*rows)
        timings.append(time.perf_counter() - start)
    best = min(timings)
    rate = options.rows / best

    same = True
    for i in range(0, options.rows, max(1, options.rows // 50)):
        v1, t1, _ = um.uniform_release_moments(*(v[i:i + 1] for v in rows))
        same &= bool(v1[0] == variance[i] and t1[0] == third[i])

    n = min(options.check, options.rows)
    start = time.perf_counter()
    with ProcessPoolExecutor(2) as pool:
        direct = np.array(list(pool.map(_direct, zip(*(v[:n].tolist() for v in rows)), chunksize=64)))
    direct_time = time.perf_counter() - start
    dv, dt, d_sigma_error, d_skew_error = direct.T
    sigma_error = np.abs(np.sqrt(variance[:n] / dv) - 1.0)
    skew_table = third[:n] / variance[:n] ** 1.5
    skew_direct = dt / dv**1.5
    skew_error = np.abs(skew_table - skew_direct)
    savage_dai = rows[1][:n] == 0.0
    lines = [
        "# Moments of a uniform release in batch (benchmarks/bench_moments.py)",
        "",
        f"Machine: 2 cores, shared and under load from other engineers' work while measured: timings are noisy.",
        "",
        f"- rows: {options.rows} (alpha uniform in (0.05, 3.95), Savage–Dai where alpha < 3 with probability 1/2,"
        " else constant D; tau log-uniform in (1e-4, 1e3); Pe log-uniform in (1e-2, 1e6))",
        f"- one-time table load: {load * 1e3:.1f} ms",
        f"- uniform_release_moments: best of 5 {best * 1e3:.1f} ms for all rows = **{rate:,.0f} rows/s**"
        f" (all five: {', '.join(f'{t * 1e3:.0f}' for t in timings)} ms)",
        f"- one row alone gives the same digits as in the batch: {same} (50 rows checked)",
        f"- against the direct graded-mesh solver on {n} rows ({direct_time:.0f} s on 2 processes):",
        f"  - sigma, relative: max {sigma_error.max():.2e} (Savage–Dai {sigma_error[savage_dai].max():.2e},"
        f" constant D {sigma_error[~savage_dai].max():.2e}); median {np.median(sigma_error):.1e}",
        f"  - skewness, absolute: max {skew_error.max():.2e} (Savage–Dai {skew_error[savage_dai].max():.2e},"
        f" constant D {skew_error[~savage_dai].max():.2e}); median {np.median(skew_error):.1e}",
        f"  - the direct solver's own coarse/fine estimate on these rows: sigma max {d_sigma_error.max():.1e},"
        f" skewness max {d_skew_error.max():.1e}",
        f"  - worst sigma row: alpha {rows[0][np.argmax(sigma_error)]:.6g}, tau {rows[3][np.argmax(sigma_error)]:.4g},"
        f" Pe {rows[4][np.argmax(sigma_error)]:.4g}; worst skewness row: alpha {rows[0][np.argmax(skew_error)]:.6g},"
        f" tau {rows[3][np.argmax(skew_error)]:.4g}, Pe {rows[4][np.argmax(skew_error)]:.4g}",
    ]
    text = "\n".join(lines) + "\n"
    print(text)
    if options.out:
        with open(options.out, "w", encoding="utf-8") as handle:
            handle.write(text)


if __name__ == "__main__":
    main()
