"""Run time against error for the effective-dispersivity integral (issue 4).

    python benchmarks/bench_accuracy.py            # ~2 min; writes benchmarks/results/accuracy.{md,png}
    python benchmarks/bench_accuracy.py --quick    # fewer scipy tplquad points, ~20 s

What is measured: the enhancement factor f (D_eff = D_mean (1 + f Pe^2)) on the power family
v ~ 1 - s^alpha, for three diffusivities, D/D0 = c + b s^(alpha-1):

- D ∝ shear rate (Savage–Dai, c = 0, b = 1) and constant D (c = 1, b = 0): the reference is
  paper Eq. (17) evaluated in mpmath at 30 digits;
- Hwang–Hogg D = D_b (1 + K |dv/dz|) with q = K * shear rate at the bed (c = 1/(1+q), b = q/(1+q)):
  the reference is benchmarks/data/hwang_hogg_reference.csv (mpmath, 30 digits; made by
  benchmarks/data/make_reference.py, which says how).

Errors are relative, |f/f_ref - 1|, computed in mpmath so that a result exact to rounding shows
as ~1e-16. The alpha grid is the reference's: every alpha in [0.05, 3.95] (step 0.05, plus 1/3
and 2/3) for the "max" columns, and alpha = 1e-3 and 4 - 1e-3 for the edge columns. The
nested triple form is too slow for the whole grid: it runs on alpha = 0.05, 0.5, ..., 3.5, 3.95
(and the two edges).

Methods:
- closed forms (paper Eq. 17; Savage–Dai and constant only): numpy, one call and vectorised;
- granudisp's quadrature, ``power_family_integrals``: the default (adaptive step) and fixed
  tanh-sinh rules of several node counts, forced with ``nodes=`` (the error-vs-cost curve);
- what a user would otherwise write: ``scipy.integrate.quad`` on the single positive integral
  J = int_0^1 Vt^2/Dt ds, and ``scipy.integrate.tplquad`` on the paper's nested triple form,
  Eq. (5). Both integrands are written as a careful user would (``expm1``/``log`` for
  1 - s^alpha, so that alpha -> 0 loses no digits to the formula itself); scipy's
  IntegrationWarnings are counted, not shown.

Costs are wall-clock per evaluation of f for one alpha: the best of three repeats of a loop
(one call per alpha) or of one vectorised call over the grid repeated 50 times. The machine
may be shared: the figures printed are what this run measured.
"""

from __future__ import annotations

import argparse
import csv
import math
import platform
import time
import warnings
from pathlib import Path

import mpmath as mp
import numpy as np

from granudisp.physics import dispersion

HERE = Path(__file__).resolve().parent
REFERENCE = HERE / "data" / "hwang_hogg_reference.csv"
RESULTS = HERE / "results"

EDGES = (1e-3, 4 - 1e-3)
INTERVAL = (0.05, 3.95)
HH_Q = 1.0  # the main table's Hwang–Hogg case: K |dv/dz| = 1 at the bed (scenarios/chute_hwang_hogg.toml)
TRIPLE_ALPHAS = (0.05, 0.5, 1.0, 1.5, 2.0, 2.5, 3.0, 3.5, 3.95)
FIXED_STEPS = (2, 3, 4, 6, 8, 12, 16, 24)  # 1/step of the forced rules
MODEL_LABELS = {"savage-dai": "D ∝ γ̇ (Savage–Dai)", "constant": "D constant", "hwang-hogg": f"Hwang–Hogg, q = {HH_Q:g}"}
FLOOR = 1e-17  # errors of exactly 0 are plotted here


# ------------------------------------------------------------------------------ reference
def read_reference():
    """{(alpha, q): (J, f)} as mpmath numbers, from the 30-digit CSV."""
    table = {}
    with open(REFERENCE, encoding="utf-8") as handle:
        rows = csv.DictReader(line for line in handle if not line.startswith("#"))
        for row in rows:
            table[(float(row["alpha"]), float(row["q"]))] = (mp.mpf(row["J"]), mp.mpf(row["f"]))
    return table


def coefficients(model, q=HH_Q):
    if model == "savage-dai":
        return 0.0, 1.0
    if model == "constant":
        return 1.0, 0.0
    return 1.0 / (1.0 + q), q / (1.0 + q)


def closed_reference(model, alpha):
    with mp.workdps(40):
        a = mp.mpf(alpha)
        if model == "savage-dai":
            return a / (2 * (4 - a) * (4 + a))
        return mp.mpf(2) / (3 * (9 + 9 * a + 2 * a**2))


def relative_error(value, reference):
    with mp.workdps(40):
        if math.isinf(value) or math.isnan(value):
            return math.inf
        return float(abs(mp.mpf(value) / reference - 1))


# ------------------------------------------------------------------------------- methods
def f_closed(model, alpha):
    return (dispersion.enhancement_savage_dai if model == "savage-dai" else dispersion.enhancement_constant)(alpha)


def f_granudisp(model, alpha, nodes=None, q=HH_Q):
    c, b = coefficients(model, q)
    mean, J = dispersion.power_family_integrals(alpha, c, b, nodes=nodes)
    return J / mean


def _integrands(model, alpha, q=HH_Q):
    """The integrands a careful user would write, in s = 1 - z/h (quad never evaluates the
    end points; s is kept away from 0 only because 1 - z rounds to 0 within 1e-17 of the top)."""
    c, b = coefficients(model, q)

    def one_minus_power(s):  # (1 - s^alpha)/alpha without cancellation
        return -math.expm1(alpha * math.log(s)) / alpha

    def Dt(s):
        return c + b * s ** (alpha - 1.0)

    def single(s):
        return (s * one_minus_power(s)) ** 2 / Dt(s)

    def v_dev(z):  # v/v_mean - 1 at height z/h
        return (1.0 + alpha) * one_minus_power(max(1.0 - z, 1e-300)) - 1.0

    def inv_D(z):
        return 1.0 / Dt(max(1.0 - z, 1e-300))

    return single, v_dev, inv_D, c + b / alpha


def f_scipy_quad(model, alpha, epsrel, q=HH_Q):
    from scipy.integrate import quad

    single, _, _, mean = _integrands(model, alpha, q)
    return quad(single, 0.0, 1.0, epsabs=0.0, epsrel=epsrel, limit=200)[0] / mean


def f_scipy_tplquad(model, alpha, epsrel):
    """Paper Eq. (5): D_eff/D0 = mean - int_0^1 v'(x) int_0^x (1/D(y)) int_0^y v'(w) dw dy dx
    (z in units of h, v' in units of v_mean, D in units of D0), so f = (that triple)/mean."""
    from scipy.integrate import tplquad

    _, v_dev, inv_D, mean = _integrands(model, alpha)
    value, _ = tplquad(lambda w, y, x: v_dev(x) * inv_D(y) * v_dev(w), 0.0, 1.0, 0.0, lambda x: x,
                       0.0, lambda x, y: y, epsabs=0.0, epsrel=epsrel)
    return -value / mean


# -------------------------------------------------------------------------------- timing
def best_per_call(loop, calls, repeats=3):
    """Best (least disturbed) wall time per call of ``loop()``, which makes ``calls`` calls."""
    best = math.inf
    for _ in range(repeats):
        start = time.perf_counter()
        loop()
        best = min(best, (time.perf_counter() - start) / calls)
    return best


# ----------------------------------------------------------------------------- measuring
class Row:
    def __init__(self, method, setting, one_call=None, vectorised=None, nodes=None):
        self.method, self.setting, self.nodes = method, setting, nodes
        self.one_call, self.vectorised = one_call, vectorised  # seconds per evaluation
        self.errors = {}  # model -> (max over interval, error at each edge)
        self.warnings = 0

    def worst(self, model):
        entry = self.errors.get(model)
        return None if entry is None else max(entry[0], *entry[1])


def measure(quick=False):
    reference = read_reference()
    grid = sorted(a for (a, q) in reference if q == HH_Q and INTERVAL[0] <= a <= INTERVAL[1])
    triple_grid = TRIPLE_ALPHAS if not quick else (0.5, 1.5, 3.5)
    models = ("savage-dai", "constant", "hwang-hogg")

    def ref(model, alpha):
        return reference[(alpha, HH_Q)][1] if model == "hwang-hogg" else closed_reference(model, alpha)

    def errors_of(fn, model, alphas):
        inside = [relative_error(float(fn(model, a)), ref(model, a)) for a in alphas]
        edges = tuple(relative_error(float(fn(model, a)), ref(model, a)) for a in EDGES)
        return max(inside), edges

    all_alphas = np.array(grid + list(EDGES))
    repeated = np.tile(all_alphas, 50)
    rows = []

    # closed forms
    row = Row("closed form (paper Eq. 17)", "numpy")
    for model in ("savage-dai", "constant"):
        row.errors[model] = errors_of(f_closed, model, grid)
    row.one_call = np.mean([best_per_call(lambda: [f_closed(m, a) for a in all_alphas], all_alphas.size)
                            for m in ("savage-dai", "constant")])
    row.vectorised = np.mean([best_per_call(lambda: f_closed(m, repeated), repeated.size)
                              for m in ("savage-dai", "constant")])
    rows.append(row)

    # granudisp default (adaptive step)
    row = Row("granudisp quadrature", "default (adaptive step)")
    for model in models:
        row.errors[model] = errors_of(f_granudisp, model, grid)
    row.one_call = np.mean([best_per_call(lambda: [f_granudisp(m, a) for a in all_alphas], all_alphas.size)
                            for m in models])
    row.vectorised = np.mean([best_per_call(lambda: f_granudisp(m, repeated), repeated.size) for m in models])
    rows.append(row)
    default = row

    # granudisp, one fixed rule for every row: the error-vs-cost curve
    for step in FIXED_STEPS:
        nodes = dispersion.tanh_sinh_nodes(1.0 / step, *dispersion.DEFAULT_T_RANGE)
        row = Row("granudisp quadrature", f"fixed step 1/{step}", nodes=nodes[0].size)
        fn = lambda model, a, nodes=nodes: f_granudisp(model, a, nodes=nodes)
        for model in models:
            row.errors[model] = errors_of(fn, model, grid)
        row.vectorised = np.mean([best_per_call(lambda: fn(m, repeated), repeated.size) for m in models])
        row.one_call = np.mean([best_per_call(lambda: [fn(m, a) for a in all_alphas], all_alphas.size, repeats=2)
                                for m in models])
        rows.append(row)

    from scipy.integrate import IntegrationWarning

    # scipy quad on the single integral
    for epsrel in (1.49e-8, 1e-10, 1e-13):
        row = Row("scipy.integrate.quad, single integral", f"epsrel = {epsrel:g}")
        fn = lambda model, a, epsrel=epsrel: f_scipy_quad(model, a, epsrel)
        with warnings.catch_warnings(record=True) as caught:
            warnings.simplefilter("always", IntegrationWarning)
            for model in models:
                row.errors[model] = errors_of(fn, model, grid)
            row.one_call = np.mean([best_per_call(lambda: [fn(m, a) for a in all_alphas], all_alphas.size, repeats=2)
                                    for m in models])
        row.warnings = sum(issubclass(w.category, IntegrationWarning) for w in caught)
        rows.append(row)

    # scipy tplquad on the nested triple form, paper Eq. (5)
    for epsrel in ((1e-6, 1e-8, 1e-10) if not quick else (1e-8,)):
        row = Row("scipy.integrate.tplquad, triple form Eq. (5)", f"epsrel = {epsrel:g}")
        fn = lambda model, a, epsrel=epsrel: f_scipy_tplquad(model, a, epsrel)
        seconds, calls = 0.0, 0
        with warnings.catch_warnings(record=True) as caught:
            warnings.simplefilter("always", IntegrationWarning)
            for model in models:
                inside, edges = [], []
                for a in list(triple_grid) + list(EDGES):
                    start = time.perf_counter()
                    value = fn(model, a)
                    elapsed = time.perf_counter() - start
                    error = relative_error(float(value), ref(model, a))
                    (edges if a in EDGES else inside).append(error)
                    if a not in EDGES:
                        seconds, calls = seconds + elapsed, calls + 1
                row.errors[model] = (max(inside), tuple(edges))
        row.one_call = seconds / calls
        row.warnings = sum(issubclass(w.category, IntegrationWarning) for w in caught)
        rows.append(row)

    hh = hwang_hogg_over_q(reference)
    return rows, default, hh, grid, triple_grid


def hwang_hogg_over_q(reference):
    """Max error over every reference alpha (1e-3 to 10) per q, for the default rule, two fixed
    rules and scipy quad; and the default's vectorised cost at that q."""
    from scipy.integrate import IntegrationWarning

    qs = sorted({q for (_, q) in reference})
    fixed = {step: dispersion.tanh_sinh_nodes(1.0 / step, *dispersion.DEFAULT_T_RANGE) for step in (8, 16)}
    out = []
    for q in qs:
        alphas = np.array(sorted(a for (a, qq) in reference if qq == q))
        c, b = coefficients("hwang-hogg", q)
        refs = [reference[(a, q)][1] for a in alphas]

        def worst(values):
            return max(relative_error(float(v), r) for v, r in zip(values, refs))

        mean, J = dispersion.power_family_integrals(alphas, c, b)
        entry = {"q": q, "default": worst(J / mean)}
        repeated = np.tile(alphas, 50)
        entry["default_cost"] = best_per_call(lambda: dispersion.power_family_integrals(repeated, c, b), repeated.size)
        for step, nodes in fixed.items():
            mean, J = dispersion.power_family_integrals(alphas, c, b, nodes=nodes)
            entry[f"fixed {step}"] = worst(J / mean)
        with warnings.catch_warnings():
            warnings.simplefilter("ignore", IntegrationWarning)
            entry["quad"] = worst([f_scipy_quad("hwang-hogg", a, 1e-13, q) for a in alphas])
        out.append(entry)
    return out


# ------------------------------------------------------------------------------- output
def ladder_nodes():
    sizes = [dispersion.tanh_sinh_nodes(1.0 / k, *dispersion.DEFAULT_T_RANGE)[0].size
             for k in (dispersion.STEP_LADDER[0], dispersion.STEP_LADDER[-1])]
    return f"{sizes[0]}–{sizes[1]}"


def us(seconds):
    if seconds is None:
        return "—"
    value = seconds * 1e6
    return f"{value:.3g}" if value < 1000 else f"{value:,.0f}"


def err(value):
    if value is None:
        return "—"
    if math.isinf(value):
        return "inf"
    return "0" if value == 0 else f"{value:.1e}"


def markdown(rows, default, hh, grid, triple_grid, ratios, quick):
    lines = [
        "# Run time against error: the enhancement factor f",
        "",
        f"Measured by `benchmarks/bench_accuracy.py{' --quick' if quick else ''}` on {platform.machine()} "
        f"({platform.python_version()}, numpy {np.__version__}); the machine was shared, so costs are "
        "indicative. Relative error |f/f_ref − 1| against paper Eq. (17) in mpmath (D ∝ γ̇, D constant) "
        f"and the 30-digit mpmath reference in `benchmarks/data/` (Hwang–Hogg, q = K γ̇_bed = {HH_Q:g}). "
        f"\"max\" is over the {len(grid)} reference α in [0.05, 3.95]; tplquad ran on α = "
        f"{', '.join(f'{a:g}' for a in triple_grid)} only. Cost per evaluation of f at one α: one call per α, "
        "or one vectorised call over many α (per α).",
        "",
        "| method | setting | nodes | one call [µs] | vectorised [µs/α] | D ∝ γ̇: max | α = 1e-3 | α = 4−1e-3 "
        "| D const: max | α = 1e-3 | α = 4−1e-3 | Hwang–Hogg: max | α = 1e-3 | α = 4−1e-3 |",
        "|---|---|--:|--:|--:|--:|--:|--:|--:|--:|--:|--:|--:|--:|",
    ]
    for row in rows:
        cells = [row.method, row.setting + (f" ({row.warnings} IntegrationWarnings)" if row.warnings else ""),
                 str(row.nodes) if row.nodes else (ladder_nodes() if row is default else "—"),
                 us(row.one_call), us(row.vectorised)]
        for model in ("savage-dai", "constant", "hwang-hogg"):
            entry = row.errors.get(model)
            cells += [err(None)] * 3 if entry is None else [err(entry[0]), err(entry[1][0]), err(entry[1][1])]
        lines.append("| " + " | ".join(cells) + " |")
    lines += [
        "",
        "Hwang–Hogg across the strength of the shear term, q = K γ̇ at the bed: max relative error over every "
        "reference α (1e-3 to 4 − 1e-6, and 4, 4.5, 6, 10). The default refines the step where D changes "
        "from its constant to its shear-driven part inside the layer (see `granudisp.physics.dispersion`).",
        "",
        "| q | default | default cost [µs/α, vectorised] | fixed step 1/8 | fixed step 1/16 | scipy quad, epsrel 1e-13 |",
        "|--:|--:|--:|--:|--:|--:|",
    ]
    for e in hh:
        lines.append(f"| {e['q']:g} | {err(e['default'])} | {us(e['default_cost'])} | {err(e['fixed 8'])} | "
                     f"{err(e['fixed 16'])} | {err(e['quad'])} |")
    lines += ["", "Targets (issue 4), measured in the same run:", "",
              "| target | measured | met |", "|---|---|---|"]
    for target, measured, met in ratios:
        lines.append(f"| {target} | {measured} | {'—' if met is None else 'yes' if met else 'no'} |")
    lines += ["", "![error against cost](accuracy.png)", ""]
    return "\n".join(lines)


def targets(rows, default, hh):
    triple = [r for r in rows if r.method.startswith("scipy.integrate.tplquad")]
    quad = [r for r in rows if r.method.startswith("scipy.integrate.quad")]
    models = ("savage-dai", "constant", "hwang-hogg")
    worst_inside = max(default.errors[m][0] for m in models)
    worst_all = max(default.worst(m) for m in models)
    out = [
        ("default: relative error ≤ 1e-12 for every α in [0.05, 3.95] (all three models)", err(worst_inside),
         worst_inside <= 1e-12),
        ("default: also at α = 1e-3 and 4 − 1e-3", err(worst_all), worst_all <= 1e-12),
        ("default: ≤ 100 µs per evaluation (one call)", f"{us(default.one_call)} µs", default.one_call <= 100e-6),
        ("default: ≤ 5 µs per evaluation vectorised", f"{us(default.vectorised)} µs", default.vectorised <= 5e-6),
    ]
    # the nested form at each tolerance: granudisp must be at least as accurate as it, and 1000x faster
    for r in triple:
        r_error = max(r.worst(m) for m in models)
        ratio_one, ratio_vec = r.one_call / default.one_call, r.one_call / default.vectorised
        out.append((f"≥ 1000× faster than tplquad on Eq. (5), {r.setting} (worst error {err(r_error)}, "
                    f"{us(r.one_call)} µs per α), at equal or better accuracy (granudisp worst {err(worst_all)})",
                    f"{ratio_one:,.0f}× (one call), {ratio_vec:,.0f}× (vectorised)",
                    ratio_one >= 1000 and worst_all <= r_error))
    hardest = max(hh, key=lambda e: e["default_cost"])
    out.append((f"for information: the default's vectorised cost for Hwang–Hogg rises with q, where the step "
                f"is refined (worst error over all q {err(max(e['default'] for e in hh))})",
                f"{us(hardest['default_cost'])} µs per α at q = {hardest['q']:g}", None))
    best_quad = min(quad, key=lambda r: max(r.worst(m) for m in models))
    out.append((f"for comparison: scipy quad on the single integral ({best_quad.setting}: worst error "
                f"{err(max(best_quad.worst(m) for m in models))}, {us(best_quad.one_call)} µs)",
                f"{best_quad.one_call / default.one_call:,.1f}× (one call), "
                f"{best_quad.one_call / default.vectorised:,.0f}× (vectorised)", None))
    return out


def plot(rows, default, hh, path):
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, axes = plt.subplots(1, 4, figsize=(18, 5.0))
    models = ("savage-dai", "constant", "hwang-hogg")
    for ax, model in zip(axes, models):
        fixed = [r for r in rows if r.setting.startswith("fixed")]
        ax.plot([r.vectorised * 1e6 for r in fixed], [max(r.worst(model), FLOOR) for r in fixed], "o-", color="C0",
                label="granudisp, fixed rules (vectorised)")
        for r in fixed:
            if r.worst(model) > 1e-14:  # below, the points crowd at the rounding floor
                ax.annotate(f"{r.nodes} nodes", (r.vectorised * 1e6, r.worst(model)), fontsize=7,
                            textcoords="offset points", xytext=(4, 0))
        ax.plot([default.vectorised * 1e6, default.one_call * 1e6], [max(default.worst(model), FLOOR)] * 2, "*",
                color="C3", markersize=13, label="granudisp default (vectorised, one call)")
        closed = rows[0]
        if model in closed.errors:
            ax.plot([closed.vectorised * 1e6, closed.one_call * 1e6], [max(closed.worst(model), FLOOR)] * 2, "D",
                    color="k", label="closed form (vectorised, one call)")
        for marker, prefix, color, label in (("s", "scipy.integrate.quad", "C2", "scipy quad, single integral"),
                                             ("^", "scipy.integrate.tplquad", "C1", "scipy tplquad, Eq. (5)")):
            pts = [r for r in rows if r.method.startswith(prefix)]
            ax.plot([r.one_call * 1e6 for r in pts], [max(r.worst(model), FLOOR) for r in pts], marker + "--",
                    color=color, label=label)
        ax.axhline(1e-12, color="grey", lw=0.8, ls=":")
        ax.set_xscale("log")
        ax.set_yscale("log")
        ax.set_xlabel("cost per evaluation [µs]")
        ax.set_title(MODEL_LABELS[model])
        ax.grid(True, which="major", alpha=0.3)
    axes[0].set_ylabel("max relative error in f\n(α in [0.05, 3.95], 1e-3 and 4 − 1e-3)")
    handles, labels = axes[0].get_legend_handles_labels()
    fig.legend(handles, labels, loc="lower center", ncol=5, fontsize=8, frameon=False)
    ax = axes[3]
    qs = [e["q"] for e in hh]
    ax.plot(qs, [max(e["default"], FLOOR) for e in hh], "*-", color="C3", label="granudisp default")
    ax.plot(qs, [max(e["fixed 8"], FLOOR) for e in hh], "o:", color="C0", label="fixed step 1/8 (53 nodes)")
    ax.plot(qs, [max(e["fixed 16"], FLOOR) for e in hh], "o--", color="C0", label="fixed step 1/16 (105 nodes)")
    ax.plot(qs, [max(e["quad"], FLOOR) for e in hh], "s--", color="C2", label="scipy quad, epsrel 1e-13")
    ax.axhline(1e-12, color="grey", lw=0.8, ls=":")
    ax.set_xscale("log")
    ax.set_yscale("log")
    ax.set_xlabel("q = K γ̇ at the bed")
    ax.set_title("Hwang–Hogg: max error over α in [1e-3, 10]")
    ax.legend(fontsize=7)
    ax.grid(True, which="major", alpha=0.3)
    fig.tight_layout(rect=(0, 0.07, 1, 1))
    fig.savefig(path, dpi=110)


def main():
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--quick", action="store_true", help="fewer tplquad evaluations")
    parser.add_argument("--no-plot", action="store_true", help="skip the PNG (no matplotlib needed)")
    args = parser.parse_args()
    rows, default, hh, grid, triple_grid = measure(args.quick)
    ratios = targets(rows, default, hh)
    RESULTS.mkdir(exist_ok=True)
    text = markdown(rows, default, hh, grid, triple_grid, ratios, args.quick)
    (RESULTS / "accuracy.md").write_text(text, encoding="utf-8")
    if not args.no_plot:
        plot(rows, default, hh, RESULTS / "accuracy.png")
    print(text)
    print(f"wrote {RESULTS / 'accuracy.md'}" + ("" if args.no_plot else f" and {RESULTS / 'accuracy.png'}"))


if __name__ == "__main__":
    main()
