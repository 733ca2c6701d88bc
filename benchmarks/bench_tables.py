"""Cost of a profile table against its rows: `estimate` on a synthetic Bagnold table.

The table is the power family alpha = 3/2 (v_mean = 0.2 m/s, h = 2 cm) with the Savage–Dai
D = 0.04 d^2 |dv/dz| (d = 1 mm) sampled at N equally spaced heights, as a DEM run would report
it. Each size runs in a fresh interpreter (peak memory is its maximum resident set), through
the whole pipeline with the moments (`granudisp estimate --no-distribution`; the distribution and
the residence-time curve on a table take seconds to tens of seconds before mixing, on a basis of
at most ~100 modes whatever the rows, README), once with a uniform
release and once released at mid-depth. Also printed: mu_1 against the exact Bessel value of
the continuous profile (the table's own discretisation error, piecewise-linear v and D).

    python benchmarks/bench_tables.py [N ...] [--against SRC] [--repeat R]   (default 800 1600 5000)

``--against SRC`` runs every case also with another checkout's ``src`` first on PYTHONPATH (a
``git worktree`` of an earlier commit), interleaved case by case, so the two columns are
measured side by side; times are medians of ``R`` runs (default 1; 3 with --against). The
table goes to benchmarks/results/tables.md as well.
"""

from __future__ import annotations

import json
import resource
import subprocess
import sys
import tempfile
import time
from pathlib import Path

ALPHA, H, V_MEAN, D_GRAIN, CHI = 1.5, 0.02, 0.2, 1e-3, 0.04


def write_table(folder: Path, rows: int, release: str | None) -> Path:
    import numpy as np

    z = np.linspace(0.0, H, rows)
    s = 1.0 - z / H
    v = (1 + ALPHA) / ALPHA * V_MEAN * (1 - s**ALPHA)
    D = CHI * D_GRAIN**2 * (1 + ALPHA) * V_MEAN / H * s ** (ALPHA - 1)
    table = folder / f"bagnold{rows}.csv"
    table.write_text("z [mm],v [m/s],D [m^2/s]\n" + "".join(
        f"{float(a)!r},{float(b)!r},{float(c)!r}\n" for a, b, c in zip(z * 1e3, v, D)))
    scenario = folder / f"bagnold{rows}.toml"
    release_line = f'release = "{release}"\n' if release else ""
    scenario.write_text(f'name = "Bagnold table {rows}"\nkind = "chute"\n[material]\nd = "1 mm"\n'
                        f'[flow]\nlength = "2 m"\n{release_line}[flow.profile]\nshape = "table"\n'
                        f'file = "{table.name}"\n[diffusivity]\nmodel = "table"\n')
    return scenario


def one(rows: int, release: str | None) -> dict:
    from granudisp import pipeline
    from granudisp.scenario import load_scenario

    with tempfile.TemporaryDirectory() as folder:
        scene = load_scenario(write_table(Path(folder), rows, release))
        start = time.perf_counter()
        result = pipeline.estimate(scene, "auto", False, distribution=False)
        seconds = time.perf_counter() - start
    from scipy.optimize import brentq
    from scipy.special import jv

    nu = 1.0 / (3.0 - ALPHA)  # mu_1 = ((3 - alpha)/2)^2 j_(nu,1)^2 for D = D0 s^(alpha-1)
    # in units of the bed value; a table's D0 is the depth mean, D_bed/alpha
    mu_exact = ALPHA * ((3.0 - ALPHA) / 2.0) ** 2 * brentq(lambda x: jv(nu, x), 1.0, 6.0) ** 2
    mu_table = result.h**2 / (result.D0 * result.t_mix)
    return {"rows": rows, "release": release or "uniform", "seconds": seconds,
            "peak_MB": resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024.0,
            "mu_1 rel. to continuous": mu_table / mu_exact - 1.0,
            "sigma_moments [m]": result.sigma_moments, "moment_error": result.moment_error,
            "skewness": result.skewness}


def main(argv):
    if argv[:1] == ["--one"]:
        print(json.dumps(one(int(argv[1]), argv[2] if argv[2] != "uniform" else None)))
        return
    import os
    import statistics

    against = argv[argv.index("--against") + 1] if "--against" in argv else None
    repeat = int(argv[argv.index("--repeat") + 1]) if "--repeat" in argv else (3 if against else 1)
    flags = {"--against", "--repeat"}
    values = [a for i, a in enumerate(argv) if a not in flags and (i == 0 or argv[i - 1] not in flags)]
    sizes = [int(a) for a in values] or [800, 1600, 5000]
    here = str(Path(__file__).resolve().parents[1] / "src")
    trees = {"this": here, **({"against": against} if against else {})}

    def run(tree, rows, release):
        env = dict(os.environ, PYTHONPATH=trees[tree])
        out = subprocess.run([sys.executable, __file__, "--one", str(rows), release], capture_output=True,
                             text=True, check=True, env=env)
        return json.loads(out.stdout.strip().splitlines()[-1])

    commit = subprocess.run(["git", "describe", "--always", "--dirty"], cwd=Path(__file__).resolve().parents[1],
                            capture_output=True, text=True).stdout.strip() or "unknown"
    lines = [f"synthetic Bagnold table (alpha = 1.5 sampled at N heights), the whole estimate with the moments, "
             f"at {commit}{f' against {against}' if against else ''}; median of {repeat} run(s), each in a fresh "
             f"interpreter; shared machine (timings noisy); OPENBLAS_NUM_THREADS="
             f"{os.environ.get('OPENBLAS_NUM_THREADS', 'unset')}", "",
             "| rows | release | " + " | ".join(f"time [s] ({tree})" for tree in trees) + " | "
             + " | ".join(f"peak [MB] ({tree})" for tree in trees)
             + " | mu_1/exact - 1 | sigma_moments [m] | moment_error |" + (" sigma rel. diff. |" if against else ""),
             "|" + "--:|" * (5 + 2 * len(trees) + (1 if against else 0))]
    print(lines[0])
    for rows in sizes:
        for release in ("uniform", "5 mm"):
            runs = {tree: [] for tree in trees}
            for _ in range(repeat):
                for tree in trees:  # interleaved: load on the machine hits both alike
                    runs[tree].append(run(tree, rows, release))
            seconds = {tree: statistics.median(r["seconds"] for r in rs) for tree, rs in runs.items()}
            peak = {tree: statistics.median(r["peak_MB"] for r in rs) for tree, rs in runs.items()}
            r = runs["this"][-1]
            line = (f"| {rows} | {r['release']} | " + " | ".join(f"{seconds[t]:.2f}" for t in trees) + " | "
                    + " | ".join(f"{peak[t]:.0f}" for t in trees)
                    + f" | {r['mu_1 rel. to continuous']:.2e} | {r['sigma_moments [m]']!r} | {r['moment_error']:.1e} |")
            if against:
                line += f" {abs(r['sigma_moments [m]'] / runs['against'][-1]['sigma_moments [m]'] - 1.0):.1e} |"
            lines.append(line)
            print(line, flush=True)
    (Path(__file__).resolve().parent / "results" / "tables.md").write_text("\n".join(lines) + "\n")


if __name__ == "__main__":
    main(sys.argv[1:])
