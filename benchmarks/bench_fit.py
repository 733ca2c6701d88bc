"""Benchmark: a one-parameter fit (material.chi) of a 200-point breakthrough curve.

Target (issue): <= 2 s per fit. The data: the engine's residence-time curve of
scenarios/lab_chute.toml (10 m, Pe = 4000, marginal regime) and of the same chute with 2 mm
grains (Pe = 250), 200 times, 2 % noise, fitted from a start 50 % off. Prints wall and CPU time
per fit, the engine evaluations, the cost per evaluation, the spread fit (10 stations, vectorised
moments) for comparison, and the machine's load (the machine is shared: read the figures with it).

    python benchmarks/bench_fit.py
"""

from __future__ import annotations

import dataclasses
import os
import time
from pathlib import Path

import numpy as np

from granudisp import fit as F
from granudisp.pipeline import estimate
from granudisp.scenario import load_scenario
from granudisp.transverse import residence_curve

ROOT = Path(__file__).resolve().parents[1]


def timed(work):
    wall, cpu = time.perf_counter(), time.process_time()
    value = work()
    return value, time.perf_counter() - wall, time.process_time() - cpu


def main() -> None:
    print(f"load average: {' '.join(f'{x:.1f}' for x in os.getloadavg())} on {os.cpu_count()} cores")
    lab = load_scenario(ROOT / "scenarios" / "lab_chute.toml")
    F.fit(lab, F.Data("sigma", np.array([1.0, 2.0, 3.0]), np.array([0.1, 0.2, 0.3]), "x", "sigma", "m"),
          ["material.chi"])  # warm-up: imports (scipy.optimize, scipy.stats), tables
    for label, scene in (("lab chute, Pe 4000", lab), ("2 mm grains, Pe 250", dataclasses.replace(lab, d=2e-3))):
        result = estimate(scene, distribution=False)
        t, E, _, _ = residence_curve(scene, result, points=200)
        rng = np.random.default_rng(1)
        data = F.Data("rtd", t, E + 0.02 * E.max() * rng.standard_normal(E.size), "t", "E", "1/s")
        fitted, wall, cpu = timed(lambda: F.fit(dataclasses.replace(scene, chi=0.06), data, ["material.chi"]))
        p = fitted.parameters[0]
        print(f"rtd fit, {label}: {wall:.2f} s wall, {cpu:.2f} s CPU, {fitted.evaluations} evaluations "
              f"({cpu / fitted.evaluations:.3f} s CPU each); chi = {p.value:.5f} ({p.ci_low:.5f} .. {p.ci_high:.5f}), "
              f"target <= 2 s: {'met' if wall <= 2 else 'NOT met'}")
    stations = np.linspace(2.0, 60.0, 10)
    truth = F.sigma_model(lab, [F.Parameter("material.chi", "chi", 4e-5, 40.0)], [[0.04]], stations)[0]
    data = F.Data("sigma", stations, truth * (1 + 0.02 * np.random.default_rng(2).standard_normal(10)), "x",
                  "sigma", "m")
    fitted, wall, cpu = timed(lambda: F.fit(lab, data, ["material.chi"]))
    print(f"spread fit, 10 stations: {wall:.3f} s wall, {cpu:.3f} s CPU, {fitted.evaluations} evaluations")
    floor_fit(lab)


def floor_fit(lab) -> None:
    """The floor (diffusivity.floor) fitted to the lab chute's curve, the fit's layer two ways
    side by side: *coarse* (the floored basis with its check basis, as at 2f7281f) and *now* (no
    check basis, elements no wider than 1/4, mixing.FLOOR_FINER_WIDEST). E(t) against elements
    of 1/8 at floors across the search range up to 0.96 D0 (D0 = 2.5e-6 m^2/s), one evaluation's
    wall time, and the whole fit."""
    from dataclasses import replace

    from granudisp.physics import distribution
    from granudisp.physics.mixing import FLOOR_FINER_WIDEST

    real = distribution.floor_layer
    data = F.read_data(ROOT / "scenarios" / "data" / "lab_chute_rtd.csv")
    spec = "diffusivity.floor=1e-9 m^2/s:1e-5 m^2/s"
    parameters = [F.parse_parameter(spec, lab)]

    def coarse(alpha, phi, s0, check=True, widest=1.0):  # the fit's layer at 2f7281f
        return replace(real(alpha, phi, s0), finer=None)

    def reference(alpha, phi, s0, check=False, widest=1.0):
        return real(alpha, phi, s0, degrees=(8, 10), check=False, widest=0.125)

    def now(alpha, phi, s0, check=False, widest=FLOOR_FINER_WIDEST):
        return real(alpha, phi, s0, check=check, widest=widest)

    print("floor fit, lab chute: E(t) against elements of 1/8, one evaluation's wall time")
    for floor in (1e-9, 1e-8, 1e-7, 4.4e-7, 9e-7, 1.5e-6, 2.4e-6):
        curves, walls = {}, {}
        for name, layer_of in (("coarse", coarse), ("now", now), ("reference", reference)):
            distribution.floor_layer = layer_of
            try:
                F.rtd_model(lab, parameters, [floor], data.x)  # the layers built and cached
                curves[name], walls[name], _ = timed(lambda: F.rtd_model(lab, parameters, [floor], data.x))
            finally:
                distribution.floor_layer = real
        peak = curves["reference"].max()
        off = {name: float(np.max(np.abs(curves[name] - curves["reference"]))) / peak for name in ("coarse", "now")}
        print(f"  floor {floor:.1e} m^2/s: coarse {walls['coarse']:.2f} s, {off['coarse']:.1e} of the peak; "
              f"now {walls['now']:.2f} s, {off['now']:.1e}")
    for name, layer_of in (("coarse", coarse), ("now", now)):
        distribution.floor_layer = layer_of
        try:
            fitted, wall, cpu = timed(lambda: F.fit(lab, data, [spec]))
        finally:
            distribution.floor_layer = real
        p = fitted.parameters[0]
        print(f"  whole fit, {name}: {wall:.1f} s wall, {cpu:.1f} s CPU, {fitted.evaluations} evaluations; "
              f"floor = {p.value:.4g} ({p.ci_low:.3g} .. {p.ci_high:.3g}) m^2/s")


if __name__ == "__main__":
    main()
