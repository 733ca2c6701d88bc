"""Finite time: accuracy and cost of the mixing time, the moments and `verify`.

    python benchmarks/bench_finite_time.py             # ~2-3 min; prints, writes benchmarks/results/finite_time.md
    python benchmarks/bench_finite_time.py --seeds 4   # also the bias of verify over several seeds (slower)

Measured:

1. The moments of one scenario (both basis sizes, the skewness), per shipped scenario, caches
   cleared (target 20 ms), and the whole `pipeline.run` with and without them.
2. t_mix for many rows: 1,000,000 Savage–Dai rows with alpha varying (the batch target's
   closed-form rows) and 200,000 Hwang–Hogg rows (alpha and K varying).
3. mu_1 for Savage–Dai (the Chebyshev interpolant and the Ritz solver) against scipy's Bessel
   zeros on 300 alphas in (0, 3) (target 1e-8); the no-gap verdict beyond alpha = 3.
4. `granudisp verify` on each shipped scenario at its defaults: wall time (target 30 s on two
   cores) and whether the engine lies inside the 95 % intervals; with --seeds, the mean
   deviation over seeds (the bias of the default time step) beside the mean half-width.

The machine may be shared: wall times are medians over repeats and say the load average.
"""

from __future__ import annotations

import argparse
import os
import statistics
import subprocess
import sys
import time
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
RESULTS = ROOT / "benchmarks" / "results"
SCENARIOS = sorted((ROOT / "scenarios").glob("*.toml"))


def bessel_mu(alpha):
    from scipy import optimize, special

    nu = 1.0 / (3.0 - alpha)
    x = np.arange(max(nu, 0.1), nu + 3 * nu ** (1 / 3) + 5, 0.1)
    v = special.jv(nu, x)
    i = int(np.flatnonzero(np.sign(v[:-1]) != np.sign(v[1:]))[0])
    j = optimize.brentq(lambda t: special.jv(nu, t), x[i], x[i + 1], xtol=1e-15, rtol=1e-15)
    return ((3 - alpha) / 2) ** 2 * j**2


def accuracy(lines):
    from granudisp.physics import mixing

    alphas = np.concatenate([np.linspace(0.05, 2.95, 280), [2.96, 2.97, 2.98, 2.985, 2.99, 2.995, 2.998, 2.999,
                                                            2.9995, 2.9999, 2.99999, 2.999999]])
    exact = np.array([bessel_mu(a) for a in alphas])
    interpolated = mixing.savage_dai_mixing(alphas)
    solver = np.array([mixing.power_family_mixing(a, 0.0, 1.0).mu for a in alphas[::7]])
    e_int = np.abs(interpolated / exact - 1)
    e_sol = np.abs(solver / exact[::7] - 1)
    lines += ["## 3. Mixing rate, Savage–Dai, against scipy's Bessel zeros", "",
              "| | max relative error | at alpha | target |", "|---|---|---|---|",
              f"| interpolant + Bessel expansion (what the pipeline uses), {alphas.size} alphas in [0.05, 3) | "
              f"{e_int.max():.1e} | {alphas[e_int.argmax()]:g} | 1e-8 |",
              f"| Ritz solver alone, {solver.size} alphas | {e_sol.max():.1e} | {alphas[::7][e_sol.argmax()]:g} | 1e-8 |",
              f"| alpha in [0.05, 2.99] only (interpolant) | {e_int[alphas <= 2.99].max():.1e} | | |", ""]
    seq = {a: mixing.refinement_sequence(a, 0.0, 1.0) for a in (2.9, 3.0, 3.2, 4.0)}
    lines += ["Refinement (basis 8, 16, 32, 64, 128, map s = x^2): mu_1 settles where a gap exists and falls "
              "towards 0 where it does not (alpha > 3):", "", "| alpha | mu_1 at N = 8 ... 128 |", "|---|---|"]
    lines += [f"| {a:g} | " + ", ".join(f"{m:.4g}" for m in s) + " |" for a, s in seq.items()] + [""]


def throughput(lines):
    from granudisp.physics import mixing

    rng = np.random.default_rng(1)
    alpha = rng.uniform(0.05, 3.95, 1_000_000)
    t = time.perf_counter()
    mixing.mixing_rates(alpha, 0.0, 1.0)
    sd = time.perf_counter() - t
    n = 200_000
    alpha = rng.uniform(0.3, 3.9, n)
    q = 10 ** rng.uniform(-2, 2, n)
    t = time.perf_counter()
    mixing.mixing_rates(alpha, 1 / (1 + q), q / (1 + q))
    hh = time.perf_counter() - t
    lines += ["## 2. t_mix for many rows", "", "| rows | seconds | rows/s |", "|---|---|---|",
              f"| 1,000,000 Savage–Dai, alpha varying (interpolant) | {sd:.2f} | {1e6 / sd:,.0f} |",
              f"| 200,000 Hwang–Hogg, alpha and K varying (vectorised Ritz) | {hh:.2f} | {n / hh:,.0f} |", ""]


def moments(lines, repeats=9):
    from granudisp import load_scenario, transverse
    from granudisp.pipeline import SceneColumns, run

    lines += ["## 1. Moments per scenario (caches cleared)", "",
              "| scenario | moments, median ms | min ms | run with moments, ms | run without, ms | target |",
              "|---|---|---|---|---|---|"]
    for path in SCENARIOS:
        columns = SceneColumns.from_scenes([load_scenario(path)])
        run(columns, moments=True)
        with_m, without = [], []
        for _ in range(repeats):
            transverse.power_moment_model.cache_clear()
            transverse.table_moment_model.cache_clear()
            t = time.perf_counter()
            run(columns, moments=True)
            with_m.append(time.perf_counter() - t)
            t = time.perf_counter()
            run(columns)
            without.append(time.perf_counter() - t)
        cost = [a - b for a, b in zip(with_m, without)]
        lines.append(f"| {path.stem} | {1e3 * statistics.median(cost):.1f} | {1e3 * min(cost):.1f} | "
                     f"{1e3 * statistics.median(with_m):.1f} | {1e3 * statistics.median(without):.1f} | 20 ms |")
    lines.append("")


def verify(lines, seeds: int):
    lines += ["## 4. `granudisp verify` at its defaults", "",
              "| scenario | wall s | particles | steps | 𝒟 inside | σ(t_adv) inside | skewness inside |",
              "|---|---|---|---|---|---|---|"]
    for path in SCENARIOS:
        t = time.perf_counter()
        done = subprocess.run([sys.executable, "-m", "granudisp", "verify", str(path)], capture_output=True,
                              text=True, env={**os.environ, "COLUMNS": "200"})
        wall = time.perf_counter() - t
        text = done.stdout
        rows = [line for line in text.splitlines() if line.startswith("│")]
        verdicts = [("yes" if "yes" in r else "no") for r in rows if ("yes" in r or " no " in r)]
        info = next((line for line in text.splitlines() if "particles, seed" in line), "")
        particles_, steps = info.split(" particles")[0], info.split("(")[1].split(" steps")[0] if "(" in info else ""
        lines.append(f"| {path.stem} | {wall:.1f} | {particles_} | {steps} | " + " | ".join(verdicts) + " |")
    lines.append("")
    if seeds:
        from granudisp import estimate, load_scenario
        from granudisp.verify import verify as verify_scene

        lines += [f"Bias of the default time step: deviation of the particles from the engine, mean over {seeds} "
                  "seeds (relative), beside the mean 95 % half-width of one run.", "",
                  "| scenario | 𝒟: mean deviation | half-width | σ(t_adv): mean deviation | half-width |",
                  "|---|---|---|---|---|"]
        for path in SCENARIOS:
            scene = load_scenario(path)
            result = estimate(scene)
            d, hd, s, hs = [], [], [], []
            for seed in range(1, seeds + 1):
                r = verify_scene(scene, seed=seed)
                d.append(r.D_measured.value / result.D_eff - 1)
                hd.append((r.D_measured.high - r.D_measured.value) / result.D_eff)
                s.append(r.sigma_measured.value / result.sigma_moments - 1)
                hs.append((r.sigma_measured.high - r.sigma_measured.value) / result.sigma_moments)
            lines.append(f"| {path.stem} | {np.mean(d):+.4f} | {np.mean(hd):.4f} | {np.mean(s):+.4f} | "
                         f"{np.mean(hs):.4f} |")
        lines.append("")


def main():
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--seeds", type=int, default=0, help="also measure the bias of verify over this many seeds")
    args = parser.parse_args()
    load = os.getloadavg()[0]
    lines = ["# Finite time (issue 5): measured figures", "",
             f"Machine: {os.cpu_count()} cores, load average {load:.2f} at the start (shared with other work "
             "while measured; the timings are noisy).", ""]
    for step in (moments, throughput, accuracy):  # moments first: least disturbed by the big arrays
        step(lines)
        print("\n".join(lines[-12:]), flush=True)
    verify(lines, args.seeds)
    lines[2] += f" Load average {os.getloadavg()[0]:.2f} at the end."
    text = "\n".join(lines) + "\n"
    print(text)
    RESULTS.mkdir(parents=True, exist_ok=True)
    (RESULTS / "finite_time.md").write_text(text)


if __name__ == "__main__":
    main()
