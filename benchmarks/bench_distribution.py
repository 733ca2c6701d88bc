"""The distribution along the flow and the residence-time curve: cost and error against resolution.

    python benchmarks/bench_distribution.py            # ~10 min; prints, writes benchmarks/results/distribution.md
    python benchmarks/bench_distribution.py 5          # only the sections named; prints, writes nothing

Measured:

1. Cost per scene of :func:`granudisp.physics.distribution.concentration` (layer built once per
   shape, as a batch does per unique shape) over shapes x releases x tau mu_1 x Pe: the method
   chosen, Fourier terms, estimated CDF error, the percentiles' error against a reference
   (larger basis, tolerance 1e-12) in units of the patch length Pe tau (w_max - w_min); the
   moments' agreement with MomentModel. Target: <= 50 ms a scene, percentiles to 1e-6.
2. Error against resolution: basis size and number of Fourier terms (the grid does not matter:
   the CDF and the percentiles come from the series itself, not from the grid).
3. The same scene by the moments alone (variance + Talbot skewness) and by particle tracking
   (cost per particle step, and the particles it would need for percentiles to 1e-6 of the
   patch length: the standard error of a q-quantile is sqrt(q(1-q)/n)/f(x_q)).
4. The residence-time curve: cost, terms, mean against (1 + 1/Bo) t_adv in the Taylor regime.
5. The residence time's pieces on shared periods (rounded up to P_ref 2^rung, so that they share
   wavenumbers) against each piece on its own period: eigendecompositions and CPU time, on
   scenarios/dem_profile.toml and a power-family scene.
6. The positions' coefficients at t_adv by the matrix exponential against the eigendecompositions
   (the code before), side by side over the scenes of section 1.
7. Releases at one height on the graded flux-form bases (D diverging at the surface, alpha < 1;
   Savage–Dai with a floor) against the bases before, side by side: cost, and the variance
   against the moments' graded mesh.
8. The residence time's depth-basis check: the working basis against the better one.
9. The short-time kernel against converged series: CDF error in units of tau mu_1, variance
   against the exact one, the grid's CDF at the flow's reach.
10. Early releases at one height on the local mesh (fine only where the tracer can be) against
    the full graded mesh, side by side: cost, estimates, how far the positions move.
11. The residence time's pieces converged no further than the worst piece before them
    (``PIECE_BUDGET``) against every piece to ``RTD_TOL``, side by side: counts, CPU time, the
    stated error, how far the arrival times move.
12. The residence time's arrival moments and times against tracked particles, with the pieces'
    modes shared within spans of ``SHARE_SPAN`` in start time (now) and over the whole window
    (before), side by side.
13. The positions' check basis grown on the other core while the working series grows
    (``_CheckAhead``) against the check computed after it, and the fixed blocks of wavenumbers
    against the blocks before, side by side over the scenes of section 1.
14. Savage–Dai with a floor: the floored basis alone against the same with its finer basis
    (no element wider than 1/4) taken where the positions' estimate is above REFINE_ABOVE.

The machine is shared: wall times are medians of repeats, with the load average printed.
"""

from __future__ import annotations

import math
import os
import statistics
import time
from pathlib import Path

import numpy as np

from granudisp.physics import distribution as dist
from granudisp.physics import dispersion, particles

ROOT = Path(__file__).resolve().parents[1]
RESULTS = ROOT / "benchmarks" / "results"
Q = np.array([0.05, 0.5, 0.95])
#: The scenes of section 1 (and 6): Bagnold Savage–Dai, Couette constant D, Hwang–Hogg, convex
#: Savage–Dai; a uniform release and one at the bed; tau mu_1; Pe.
SHAPES = [(1.5, 0.0, 1.0), (1.0, 1.0, 0.0), (0.8, 0.2, 0.8), (2.5, 0.0, 1.0)]
RELEASES = (None, 1.0)
TAU_MU = (1e-5, 1e-3, 0.03, 0.3, 1.0, 10.0, 100.0, 1e6)
PECLET = (100.0, 1e4)


def timed_both(f, repeats=3):
    """Median CPU seconds and median wall seconds over repeats, and the last result. CPU time
    (process, all threads) is closer to the cost than wall time under load on this shared
    machine; the eigendecompositions use two threads, so wall time on an idle machine is about
    half of it. The wall time is what a user waits; the load is printed with it."""
    cpu, wall, out = [], [], None
    for _ in range(repeats):
        t, w = time.process_time(), time.perf_counter()
        out = f()
        cpu.append(time.process_time() - t)
        wall.append(time.perf_counter() - w)
    return statistics.median(cpu), statistics.median(wall), out


def timed(f, repeats=3):
    """Median CPU seconds over repeats, and the last result (:func:`timed_both` without the wall time)."""
    seconds, _, out = timed_both(f, repeats)
    return seconds, out


def section_cost(lines):
    lines.append("## 1. Cost per scene and accuracy\n")
    lines.append("Two modes side by side: *positions* is what the pipeline runs for x_p05..x_p95 "
                 "(`concentration(..., at=(0.05, 0.5, 0.95))`: the series grows until those positions have "
                 "settled to 1e-7 standard deviations); *CDF* grows it until the CDF is within 1e-9 everywhere "
                 "(what a plot of the curve needs). The errors are those of the positions mode.\n")
    lines.append("| shape (alpha, c, b) | release s0 | tau mu1 | Pe | method | J | CPU ms positions | CPU ms CDF | "
                 "est. position error / sd | actual / sd | actual / patch | moments (max rel.) |")
    lines.append("|---|---|---|---|---|---|---|---|---|---|---|---|")
    times, walls, times_cdf, under, target = [], [], [], [], []
    for shape in SHAPES:
        for release in RELEASES:
            lay = dist.power_family_layer(*shape, release_s=release)  # as a caller gets it (with check basis)
            if release is not None:  # the graded flux-form basis, finer: a Jacobi basis converges
                # slowly on a point (80 and 120 functions differed by up to 2.4 sd at tau mu_1 = 1e-3,
                # Pe = 1e4, where degrees 12 and 16 agree to 7e-8)
                ref = dist._singular_point_layer(*shape, release, check=False, degrees=(12, 12))
            else:
                ref = dist.power_family_layer(*shape, release_s=release, sizes=(80, 88), check=False)
            for tau_mu in TAU_MU:
                for Pe in PECLET:
                    tau = tau_mu / lay.mu1
                    seconds, wall, D = timed_both(lambda: dist.concentration(lay, Pe, tau, at=Q))
                    seconds_cdf, _ = timed(lambda: dist.concentration(lay, Pe, tau))
                    patch = Pe * tau * (lay.w_max - lay.w_min)
                    M1, var, third = _exact_moments(lay, shape, release, tau, Pe)
                    sd = var[0] ** 0.5  # the exact sd, the unit of quantile_error (a series far from
                    # converged can have a variance <= 0)
                    if D.method == "modal":
                        reach, dist.LOCAL_REACH = dist.LOCAL_REACH, math.inf  # the reference on its full mesh
                        try:
                            R = dist.concentration(ref, Pe, tau, tol=1e-12, method="modal")
                        finally:
                            dist.LOCAL_REACH = reach
                        actual = float(np.max(np.abs(D.quantile(Q) - R.quantile(Q))))
                        q_error = f"{actual / sd:.1e} | {actual / patch:.1e}"
                        of_patch = actual / patch if R.error < 1e-9 else math.nan  # judged on a converged reference
                        if R.error < 1e-9 and actual / sd > D.quantile_error:  # a converged reference disagrees
                            under.append((shape, release, tau_mu, Pe, float(f"{actual / sd:.2e}"),
                                          float(f"{D.quantile_error:.2e}")))
                    else:  # tested against the series at tau mu1 = 1e-4 and pure shear at 1e-5
                        q_error = "(kernel) | (kernel)"
                        of_patch = math.nan
                    moment_error = max(abs(D.mean - M1[0]) / var[0] ** 0.5, abs(D.variance / var[0] - 1.0),
                                       abs(D.skewness - third[0] / var[0] ** 1.5))
                    times.append(seconds)
                    walls.append(wall)
                    target.append((_scene_class(shape, release, tau_mu, Pe), wall, of_patch))
                    times_cdf.append(seconds_cdf)
                    lines.append(f"| {shape} | {release} | {tau_mu:g} | {Pe:g} | {D.method} | {D.terms} | "
                                 f"{seconds * 1e3:.0f} | {seconds_cdf * 1e3:.0f} | {D.quantile_error:.1e} | {q_error} | "
                                 f"{moment_error:.1e} |")
    lines.append("\nThe actual error is against a reference at tolerance 1e-12: for a uniform release an "
                 "80-function basis (finer than the 48/56 the positions refine to), where it does not converge "
                 "either (Pe = 1e4, tau mu1 <= 0.03) a lower bound; for a release at the bed the graded "
                 "flux-form basis of degree 12 (the positions' is 8), which agrees with degree 16 to 1e-9 .. "
                 "1e-5 sd (2e-6 .. 1e-5 at Pe = 1e4, tau mu1 = 0.03; measured at every row). Until 2026-12-21 "
                 "the bed rows were measured against an 80-function Jacobi basis, which does not converge on a "
                 "point: it put 'actual' errors of 2.4 and 0.3 sd on rows now 2e-6 and 1.4e-7 off.")
    load = os.getloadavg()[0]
    lines.append(f"\nPositions: median {statistics.median(times) * 1e3:.0f} ms CPU a scene, 90th percentile "
                 f"{np.percentile(times, 90) * 1e3:.0f} ms, max {max(times) * 1e3:.0f} ms; wall time (two threads, "
                 f"load average {load:.1f} at the end of the section) median {statistics.median(walls) * 1e3:.0f} ms, "
                 f"90th percentile {np.percentile(walls, 90) * 1e3:.0f} ms. CDF: median "
                 f"{statistics.median(times_cdf) * 1e3:.0f} ms, 90th percentile {np.percentile(times_cdf, 90) * 1e3:.0f} ms, "
                 f"max {max(times_cdf) * 1e3:.0f} ms (same run). Rows where a converged reference (CDF error < 1e-9) "
                 f"is farther than the estimate: {len(under)} {under if under else ''}. "
                 "Moments of the kernel rows are those of its Gaussian mixture, not exact.\n")
    lines.append("Against the issue's target (at most 50 ms a scene for percentiles to 1e-6 of the patch length), "
                 "by kind of scene (wall time as above; 'accurate' is the actual error against a converged "
                 "reference, CDF error < 1e-9: a row whose reference has not converged, or that the short-time "
                 "kernel answered, is not counted as accurate):\n")
    lines.append("| scenes | count | median wall ms | max wall ms | within 50 ms | accurate to 1e-6 of the patch "
                 "| both |")
    lines.append("|---|---|---|---|---|---|---|")
    for name in dict.fromkeys(c for c, _, _ in target):
        wall = np.array([w for c, w, _ in target if c == name])
        accurate = np.array([a <= 1e-6 for c, _, a in target if c == name])  # the kernel (nan, not measured): no
        fast = wall <= 0.05
        lines.append(f"| {name} | {wall.size} | {np.median(wall) * 1e3:.0f} | {wall.max() * 1e3:.0f} | "
                     f"{int(fast.sum())} | {int(accurate.sum())} | {int((fast & accurate).sum())} |")
    lines.append("")


def _exact_moments(lay, shape, release, tau, Pe):
    """Mean, variance and third central moment the rows are judged by: for a release at one height
    the graded-mesh moments (physics/moments.power_runout_moments: stated to 1e-7 and better on
    these rows), not the layer's Jacobi eigenbasis, which does not converge on a point (until
    2026-12-22 it was the reference here and put 'moments (max rel.)' at up to 0.47 on rows whose
    distribution agrees with the graded mesh to 2e-6); a uniform release: the layer's own model."""
    if release is None:
        return lay.model.central_moments(np.array([tau]), Pe)
    from granudisp.physics.moments import power_runout_moments

    r = power_runout_moments(*shape, release, [tau], Pe)
    return r.mean, r.variance, r.third


def _scene_class(shape, release, tau_mu, Pe) -> str:
    """The kinds of scene whose cost differs (section 1's summary against the target)."""
    if tau_mu >= 10.0:
        return "mixed (tau mu1 >= 10)"
    if release is None:
        return ("Savage–Dai alpha = 2.5, uniform, before mixing (the sharp surface front)" if shape[0] > 2.0 else
                f"uniform release before mixing, Pe = {Pe:g}")
    return ("Hwang–Hogg at the bed before mixing (the flux-form basis)" if shape[0] < 1.0 else
            "other releases at the bed before mixing")


def section_resolution(lines):
    lines.append("## 2. Error against resolution (Bagnold, Savage–Dai, uniform release, Pe = 100)\n")
    lines.append("Percentile error / patch length against a 56-function basis with tolerance 1e-12.\n")
    lines.append("| tau mu1 | basis N | J | CPU ms | percentile error / patch |")
    lines.append("|---|---|---|---|---|")
    shape, Pe = (1.5, 0.0, 1.0), 100.0
    ref_layer = dist.power_family_layer(*shape, sizes=(56, 64), check=False)
    for tau_mu in (0.03, 1.0):
        tau = tau_mu / ref_layer.mu1
        ref = dist.concentration(ref_layer, Pe, tau, tol=1e-12)
        patch = Pe * tau * (1.0 + 1.0 / 1.5)
        for N in (12, 16, 24, 32):
            lay = dist.power_family_layer(*shape, sizes=(N, N), check=False)
            for tol in (1e-5, 1e-9):
                seconds, D = timed(lambda: dist.concentration(lay, Pe, tau, tol=tol))
                err = float(np.max(np.abs(D.quantile(Q) - ref.quantile(Q))) / patch)
                lines.append(f"| {tau_mu:g} | {N} | {D.terms} (tol {tol:g}) | {seconds * 1e3:.0f} | {err:.1e} |")
    lines.append("")


def section_alternatives(lines):
    lines.append("## 3. The same scene by the moments and by particles (Bagnold, Savage–Dai, uniform, "
                 "tau mu1 = 1, Pe = 100)\n")
    shape, Pe = (1.5, 0.0, 1.0), 100.0
    lay = dist.power_family_layer(*shape, check=False)
    tau = 1.0 / lay.mu1
    seconds_d, D = timed(lambda: dist.concentration(lay, Pe, tau))
    seconds_m, _ = timed(lambda: (lay.model.variance(np.array([tau]), Pe), lay.model.central_moments(np.array([tau]), Pe)))
    n, steps = 8192, 200
    model = particles.TracerModel.power_family(*shape)
    seconds_p, (X, _) = timed(lambda: particles.track(model, Pe, n, [tau], tau / steps, seed=1), repeats=1)
    per_step = seconds_p / (n * steps)
    patch = Pe * tau * (1.0 + 1.0 / 1.5)
    x = D.quantile(Q)
    f = np.interp(x, D.X, D.density)
    needed = np.max(Q * (1 - Q) / (f * 1e-6 * patch) ** 2)
    q_particles = np.quantile(X[:, 0], Q)
    lines.append(f"- distribution (series, J = {D.terms}): {seconds_d * 1e3:.0f} ms CPU; percentiles "
                 f"{np.array2string(x, precision=4)} (units of h)")
    lines.append(f"- moments only (exact variance + Talbot skewness): {seconds_m * 1e3:.1f} ms; no percentiles")
    lines.append(f"- particles: {per_step * 1e9:.0f} ns per particle step ({n} particles x {steps} steps in "
                 f"{seconds_p:.1f} s; their percentiles {np.array2string(q_particles, precision=4)}); percentiles "
                 f"to 1e-6 of the patch would need ~{needed:.1e} particles, i.e. ~{needed * steps * per_step / 3600:.1e} "
                 f"core-hours at {steps} steps\n")


def section_rtd(lines):
    lines.append("## 4. Residence-time curve (Bagnold, Savage–Dai, uniform release, Pe = 100)\n")
    lines.append("| t_adv mu1 | CPU ms | J | est. F error | mean / t_adv | (1 + 1/Bo) | sd / t_adv | tanks N |")
    lines.append("|---|---|---|---|---|---|---|---|")
    shape, Pe = (1.5, 0.0, 1.0), 100.0
    lay = dist.power_family_layer(*shape, check=False)
    mean_Dt, J = dispersion.power_family_integrals(*shape)
    D_eff = float(mean_Dt + Pe**2 * J)
    for tadv_mu in (3.0, 10.0, 100.0, 1000.0):
        X_L = Pe * tadv_mu / lay.mu1
        seconds, R = timed(lambda: dist.residence_time(lay, Pe, X_L, D_eff_ratio=D_eff), repeats=1)
        t_adv = X_L / Pe
        lines.append(f"| {tadv_mu:g} | {seconds * 1e3:.0f} | {R.terms} | {R.error:.1e} | {R.mean / t_adv:.8f} | "
                     f"{1 + 1 / R.bodenstein:.8f} | {R.sd / t_adv:.5f} | {R.tanks:.1f} |")
    lines.append("")


def section_shared_periods(lines):
    lines.append("## 5. Residence time: pieces on shared periods against each on its own\n")
    lines.append("`residence_time(points=0)` (what `estimate` runs) with the pieces' periods rounded up to "
                 "`P_ref 2^rung`, so that they share wavenumbers (`_SharedModes`), against every piece on its own "
                 "period (the code before), side by side in this run. Eigendecompositions are a deterministic count "
                 "(in 24-mode equivalents: cubic in the modes left after the adiabatic elimination, which the "
                 "shared transform does for the window's earliest time); CPU time is process time, one run each.\n")
    lines.append("| scene | periods | eigendecompositions | 24-mode equivalents | CPU s | est. F error | t05, t50, t95 |")
    lines.append("|---|---|---|---|---|---|---|")
    from granudisp import pipeline
    from granudisp.scenario import load_scenario
    from granudisp.transverse import scene_layer

    scene = load_scenario(ROOT / "scenarios" / "dem_profile.toml")
    table = scene_layer(scene, pipeline.estimate(scene, "auto", False, distribution=False))
    bagnold = dist.power_family_layer(1.5, 0.0, 1.0, check=False)
    cases = [("dem_profile.toml (table, 60 modes)", table[0], table[1], table[3]),
             ("Bagnold uniform, Pe 1e4, t_adv mu1 0.1", bagnold, 1e4, 1e4 * 0.1 / bagnold.mu1)]
    real_shared, real_modal = dist._SharedModes, dist._modal_terms
    counts = {}

    def counting(model, Pe, k, tau_min):
        lam, amp = real_modal(model, Pe, k, tau_min)
        counts["eig"] += k.size
        counts["work"] += k.size * lam.shape[1] ** 3 / 24**3  # the modes decomposed (after slaving)
        return lam, amp

    for name, lay, Pe, X_L in cases:
        for label, factory in (("own", lambda *args: None), ("shared", real_shared)):
            counts.update(eig=0, work=0.0)
            dist._SharedModes, dist._modal_terms = factory, counting
            try:
                seconds, R = timed(lambda: dist.residence_time(lay, Pe, X_L, points=0), repeats=1)
            finally:
                dist._SharedModes, dist._modal_terms = real_shared, real_modal
            lines.append(f"| {name} | {label} | {counts['eig']} | {counts['work']:.0f} | {seconds:.1f} | {R.error:.1e} | "
                         f"{R.p05:.9g}, {R.p50:.9g}, {R.p95:.9g} |")
    lines.append("")


def section_fixed_time(lines):
    lines.append("## 6. Positions: the matrix exponential at t_adv against the eigendecompositions\n")
    lines.append("The positions mode (x_p05..x_p95) needs the coefficients at one time only, and takes them by "
                 "scaling and squaring (`_FixedTimeTransform`); before, by the eigendecompositions that the "
                 "curve and the residence time still use (`_Transform`). The 128 scenes of section 1, each "
                 "way in turn in this run (alternated, 2 rounds, medians). Position change in standard "
                 "deviations.\n")
    scenes = [(dist.power_family_layer(*shape, release_s=release), tau_mu, Pe) for shape in SHAPES
              for release in RELEASES for tau_mu in TAU_MU for Pe in PECLET]
    real = dist._transform_at
    eig = lambda model, Pe, period, tau: dist._transform(model, Pe, period, tau)  # noqa: E731
    cpu, wall, found, terms = {"exponential": [], "eigen": []}, {"exponential": [], "eigen": []}, {}, {}
    for _ in range(2):
        for label, factory in (("exponential", real), ("eigen", eig)):
            dist._transform_at = factory
            try:
                c, w = [], []
                for i, (lay, tau_mu, Pe) in enumerate(scenes):
                    t, t_wall = time.process_time(), time.perf_counter()
                    D = dist.concentration(lay, Pe, tau_mu / lay.mu1, at=Q)
                    c.append(time.process_time() - t)
                    w.append(time.perf_counter() - t_wall)
                    sd = math.sqrt(lay.model.central_moments(np.array([tau_mu / lay.mu1]), Pe)[1][0])  # exact: an
                    # unconverged series can have a variance <= 0
                    found[label, i], terms[label, i] = (D.quantile(Q), sd, D.quantile_error), D.terms
            finally:
                dist._transform_at = real
            cpu[label].append(c)
            wall[label].append(w)
    median = lambda runs: statistics.median(np.median(np.array(runs), axis=0))  # noqa: E731
    moved = max(float(np.max(np.abs(found["exponential", i][0] - found["eigen", i][0]))) / found["eigen", i][1]
                for i in range(len(scenes)))
    ratio = [found["exponential", i][2] / found["eigen", i][2] for i in range(len(scenes)) if found["eigen", i][2] > 0]
    same_terms = sum(terms["exponential", i] == terms["eigen", i] for i in range(len(scenes)))
    lines.append("| coefficients by | median CPU ms a scene | median wall ms | total CPU s |")
    lines.append("|---|---|---|---|")
    for label in ("exponential", "eigen"):
        total = statistics.median(np.sum(np.array(cpu[label]), axis=1))
        lines.append(f"| {label} | {median(cpu[label]) * 1e3:.0f} | {median(wall[label]) * 1e3:.0f} | {total:.1f} |")
    lines.append(f"\nLargest change of a position: {moved:.1e} sd; the same Fourier terms in {same_terms} of "
                 f"{len(scenes)} scenes; estimated position errors new/old {min(ratio):.2f} .. {max(ratio):.2f}. "
                 f"Load average at the end: {os.getloadavg()[0]:.1f}.\n")


def _floor_edges_layer(alpha, phi, release_s, degrees=(10, 12)):
    """Savage–Dai with a floor on the floor's own element edges (not graded to the release) and
    its point degrees: the floored layer of the code before section 7's change."""
    from granudisp.physics import mixing
    from granudisp.physics.moments import MomentModel, speed_deviation

    edges = tuple(mixing.floor_element_edges(alpha, phi).tolist())

    def model(p):
        spectrum = mixing.flux_form_spectrum(alpha, 0.0, 1.0, phi, p, edges)
        return MomentModel.from_spectrum(spectrum, speed_deviation(alpha, spectrum.s), release_s)

    return dist.Layer(model(degrees[0]), model(degrees[1]), w_min=-1.0, w_max=1.0 / alpha,
                      Dt_tail=max(phi, 1.0, 1e-3 ** (alpha - 1.0)), release_s=release_s)


def _graded_mesh_variance(kind, shape, release_s, tau, Pe):
    """The variance of the moments' graded finite-element mesh (Laplace inversion, no eigenbasis):
    the reference of section 7."""
    from granudisp.physics import moments, resolvent

    if kind == "power":
        return float(moments.power_runout_moments(*shape, release_s, np.array([tau]), Pe).variance[0])
    model = resolvent.floor_resolvent_model(*shape, release_s)
    return float(model.central_moments(np.array([tau]), Pe)[1][0])


def section_point_bases(lines):
    lines.append("## 7. Releases at one height: the graded flux-form bases against the bases before\n")
    lines.append("Positions at t_adv (`concentration(..., at=q)`) of a release at the surface, at s = 0.6 and "
                 "at the bed, tau mu_1 = 0.01, 0.1, 1, Pe = 1e2 and 1e4 (18 scenes a shape), on the basis "
                 "`estimate` now takes and on the one it took before, side by side in one run: where D "
                 "diverges at the surface (alpha < 1; before: the Jacobi basis, 32/40 functions, without its "
                 "refinement), and Savage–Dai with a floor (before: the floor's own edges, degrees 10/12). "
                 "*variance error*: the series' own variance against the moments' graded mesh (an "
                 "independent discretisation), worst over the scenes; *stated*: the largest estimated "
                 "position error (sd); *failed*: scenes that raised.\n")
    lines.append("| shape | basis | modes | median CPU ms | median wall ms | worst variance error | "
                 "worst stated | failed |")
    lines.append("|---|---|---|---|---|---|---|---|")
    cases = [("power", (0.25, 0.0, 1.0)), ("power", (0.5, 0.0, 1.0)), ("power", (0.8, 0.2, 0.8)),
             ("floor", (2.0, 0.05)), ("floor", (1.5, 0.05)), ("floor", (0.5, 2.0))]
    for kind, shape in cases:
        for label in ("now", "before"):
            cpu, wall, errors, stated, failed, modes = [], [], [], [], 0, set()
            for release in (0.0, 0.6, 1.0):
                if kind == "power":
                    lay = (dist.power_family_layer(*shape, release_s=release) if label == "now" else
                           dist.power_family_layer(*shape, release_s=release, sizes=dist.POWER_SIZES["point"]))
                else:
                    lay = (dist.floor_layer(*shape, release_s=release) if label == "now" else
                           _floor_edges_layer(*shape, release))
                modes.add(lay.model.rates.size)
                for tau_mu in (0.01, 0.1, 1.0):
                    for Pe in (100.0, 1e4):
                        tau = tau_mu / lay.mu1
                        t, t_wall = time.process_time(), time.perf_counter()
                        try:
                            D = dist.concentration(lay, Pe, tau, at=Q)
                        except (ValueError, np.linalg.LinAlgError, IndexError, ZeroDivisionError):
                            failed += 1
                            continue
                        finally:
                            cpu.append(time.process_time() - t)
                            wall.append(time.perf_counter() - t_wall)
                        reference = _graded_mesh_variance(kind, shape, release, tau, Pe)
                        errors.append(abs(D.variance / reference - 1.0))
                        stated.append(D.quantile_error)
            name = (f"alpha {shape[0]:g}, D/D0 = {shape[1]:g} + {shape[2]:g} s^(alpha-1)" if kind == "power" else
                    f"alpha {shape[0]:g}, floor phi = {shape[1]:g}")
            worst = f"{max(errors):.1e}" if errors else "—"
            lines.append(f"| {name} | {label} | {min(modes)}-{max(modes)} | {statistics.median(cpu) * 1e3:.0f} | "
                         f"{statistics.median(wall) * 1e3:.0f} | {worst} | "
                         f"{max(stated) if stated else float('nan'):.1e} | {failed} |")
    lines.append(f"\nLoad average at the end: {os.getloadavg()[0]:.1f}.\n")


def main(only=()):
    if only:
        lines = []
        for number in only:
            SECTIONS[int(number) - 1](lines)
        print("\n".join(lines))
        return
    load = os.getloadavg()
    lines = ["# Distribution and residence-time curve (benchmarks/bench_distribution.py)\n",
             f"Load average at the start: {load[0]:.1f} / {load[1]:.1f} / {load[2]:.1f} on {os.cpu_count()} cores "
             "(shared machine: timings are noisy; medians of 3 repeats).\n"]
    for section in SECTIONS:
        section(lines)
        print("\n".join(lines[-3:]), flush=True)
    load = os.getloadavg()
    lines.append(f"Load average at the end: {load[0]:.1f} / {load[1]:.1f} / {load[2]:.1f}.")
    text = "\n".join(lines) + "\n"
    RESULTS.mkdir(parents=True, exist_ok=True)
    (RESULTS / "distribution.md").write_text(text)
    print(text)


def section_rtd_basis(lines):
    lines.append("## 8. Residence time: the depth-basis check\n")
    lines.append("`residence_time(points=0)` checks its depth basis at the 5/50/95 % times (the mass-carrying "
                 "coefficients again from the check basis, `_station_basis_error`) and moves to the graded basis "
                 "(a release at one height) or the finer one (uniform) above 1e-5 of F. *Working*: the first basis "
                 "alone (`_residence_time_on`), its truncation estimate and its basis check; *actual*: its F at the "
                 "reference's 5/50/95 % times minus 0.05/0.5/0.95 (largest), the reference being the better basis "
                 "(graded or finer) with its own stated error. *Chosen*: what `residence_time` returns. CPU time, "
                 "one run each.\n")
    lines.append("| scene | working: truncation est. | basis est. | actual F error | est. / actual | CPU s | "
                 "chosen: basis | stated error | CPU s | reference error |")
    lines.append("|---|---|---|---|---|---|---|---|---|---|")
    scenes = [("Couette, mid-depth", (1.0, 1.0, 0.0), 0.5, 1e4, 1e-3),
              ("Bagnold, bed", (1.5, 0.0, 1.0), 1.0, 1e4, 1e-3),
              ("Bagnold, bed", (1.5, 0.0, 1.0), 1.0, 1e4, 0.1),
              ("Bagnold, surface", (1.5, 0.0, 1.0), 0.0, 1e2, 1e-2),
              ("Couette, bed", (1.0, 1.0, 0.0), 1.0, 1e2, 0.1),
              ("Couette, uniform", (1.0, 1.0, 0.0), None, 1e3, 0.1),
              ("Couette, uniform", (1.0, 1.0, 0.0), None, 1e3, 0.01),
              ("Hwang–Hogg, uniform", (0.8, 0.2, 0.8), None, 1e3, 0.01),
              ("Bagnold, uniform (chute.toml)", (1.5, 0.0, 1.0), None, 4e3, 0.16),
              ("Bagnold, uniform", (1.5, 0.0, 1.0), None, 1e2, 1.0)]
    for name, shape, release, Pe, tau_mu in scenes:
        lay = dist.power_family_layer(*shape, release_s=release)
        X_L = Pe * tau_mu / lay.mu1
        first = dist._arrival_layer(lay, Pe, X_L)
        seconds, working = timed(lambda: dist._residence_time_on(first, Pe, X_L, 0, math.nan, dist.RTD_TOL).value,
                           repeats=1)
        better = (lay.graded or lay.finer)()
        reference = dist._residence_time_on(better, Pe, X_L, 0, math.nan, dist.RTD_TOL).value
        start, end = dist.arrival_window(first, Pe, X_L)
        bounds, series = dist._arrival_pieces(first, Pe, X_L, dist._piece_bounds(start, end, dist.PIECE_RATIO),
                                              X_L / Pe, dist.RTD_TOL, False)
        actual = 0.0
        for q, t in zip((0.05, 0.5, 0.95), (reference.p05, reference.p50, reference.p95)):
            piece = series[int(dist._piece_of(bounds, np.array([t]))[0])]
            actual = max(actual, abs(float(piece(np.array([t]))[0][0]) - q))
        chosen_seconds, chosen = timed(lambda: dist.residence_time(lay, Pe, X_L, points=0), repeats=1)
        basis = "graded" if chosen.p05 == reference.p05 and lay.graded else (
            "finer" if chosen.p05 == reference.p05 else "working")
        lines.append(f"| {name}, Pe {Pe:g}, tau mu1 {tau_mu:g} | {working.error - working.basis_error:.1e} | "
                     f"{working.basis_error:.1e} | {actual:.1e} | {working.basis_error / max(actual, 1e-300):.2g} | "
                     f"{seconds:.1f} | {basis} | {chosen.error:.1e} | {chosen_seconds:.1f} | {reference.error:.1e} |")
    lines.append("\nWhere the actual error is far below the truncation estimate, it is the two series' truncation, "
                 "not the basis, that sets the difference (the ratio means little there).\n")


def section_kernel(lines):
    lines.append("## 9. The short-time kernel against converged series (uniform release)\n")
    lines.append("`concentration(..., method=\"shear-kernel\")` against a 48-function basis at tolerance 1e-12 "
                 "(where that reference's own CDF error is below 0.05 tau mu1): the largest CDF difference on 401 "
                 "points over the flow bounds, in units of tau mu1 (the kernel states 50 tau mu1, "
                 "`KERNEL_ERROR_FACTOR`); its variance over the exact one; its grid's CDF at the flow's reach "
                 "(what lies beyond it, the quantiles find by bracketing outwards).\n")
    lines.append("| shape (alpha, c, b) | tau mu1 | Pe | reference CDF error | kernel CDF error / tau mu1 | "
                 "variance / exact | grid-end F | CPU ms |")
    lines.append("|---|---|---|---|---|---|---|---|")
    worst = []
    for shape in [(1.5, 0.0, 1.0), (1.0, 1.0, 0.0), (0.8, 0.2, 0.8), (2.5, 0.0, 1.0), (0.5, 0.0, 1.0), (0.3, 0.0, 1.0)]:
        lay = dist.power_family_layer(*shape, check=False)
        ref_layer = dist.power_family_layer(*shape, sizes=(48, 56), check=False)
        for tau_mu in (1e-5, 1e-4, 1e-3, 1e-2):
            for Pe in (100.0, 1e3, 1e4):
                tau = tau_mu / lay.mu1
                X = np.linspace(*dist.flow_bounds(lay, Pe, tau), 401)
                seconds, K = timed(lambda: dist.concentration(lay, Pe, tau, method="shear-kernel"), repeats=1)
                R = dist.concentration(ref_layer, Pe, tau, tol=1e-12, method="modal")
                exact = float(lay.model.variance(np.array([tau]), Pe)[0])
                if R.error < 0.05 * tau_mu:
                    error = float(np.max(np.abs(K.cdf_at(X) - R.cdf_at(X)))) / tau_mu
                    worst.append(error)
                    shown = f"{error:.2f}"
                else:
                    shown = "(reference unconverged)"
                lines.append(f"| {shape} | {tau_mu:g} | {Pe:g} | {R.error:.0e} | {shown} | {K.variance / exact:.3g} | "
                             f"{K.cdf[-1]:.6f} | {seconds * 1e3:.0f} |")
    lines.append(f"\nLargest CDF error where the reference converged: {max(worst):.1f} tau mu1 over {len(worst)} "
                 "scenes. Before the kernel took the depths its tracers sample (2026-12-21, the same scenes, the code "
                 "before run against the same references): the largest error was 46 tau mu1 (Savage–Dai alpha = 0.5, "
                 "tau mu1 = 1e-5, Pe = 1e4, now 34); over the 53 scenes the errors moved by -12.7 .. +1.3 tau mu1 "
                 "(alpha = 0.3 at 1e-3, Pe = 1e4: 21.8 -> 23.1); variances were up to 3.5e10 times the exact one "
                 "for alpha = 0.3 and 1.4e4 for 0.5 (now 0.9 .. 1.8), and the grid-end F down to 0.974.\n")


def section_local_mesh(lines):
    lines.append("## 10. Early releases at one height: the local mesh against the full graded mesh\n")
    lines.append("Positions at t_adv (`concentration(..., at=q)`, the pipeline's path) of a release at the bed, "
                 "at s = 0.6 and at s = 0.8 while the tracer cannot have diffused half way to the surface or to the "
                 "bed (`LOCAL_REACH`): on the local mesh (`_local_point_layer`: 4 elements graded towards the surface "
                 "instead of 20 where the surface is out of reach, 2 towards the bed instead of 4 where the bed is), "
                 "and with it switched off (`LOCAL_REACH = inf`: the full graded mesh), side by side in one run "
                 "(alternated, minimum of 2). alpha >= 1 only: where D diverges at the surface (alpha = 0.8 and 0.5, "
                 "a bed release, tau mu1 = 1e-5) the local mesh moved the exact mean by 6e-7 and 2e-6 of itself (the "
                 "surface's singular D reaches the bed through the mass matrix), and with constant D on a convex "
                 "profile (alpha = 0.8) the third moment by 9e-6, so those keep the full mesh.\n")
    lines.append("| shape (alpha, c, b) | release s0 | tau mu1 | Pe | modes full / local | CPU ms full | CPU ms local | "
                 "est. full | est. local | position change / sd |")
    lines.append("|---|---|---|---|---|---|---|---|---|---|")
    reach = dist.LOCAL_REACH
    full_ms, local_ms, changes = [], [], []
    for shape in [(1.5, 0.0, 1.0), (1.0, 1.0, 0.0), (2.0, 0.0, 1.0), (2.5, 0.0, 1.0)]:
        for release in (1.0, 0.6, 0.8):
            lay = dist.power_family_layer(*shape, release_s=release)
            graded = lay.graded()
            for tau_mu in (1e-5, 1e-4, 1e-3):
                tau = tau_mu / lay.mu1
                local = graded.local(tau)
                if local is None:
                    continue
                for Pe in PECLET:
                    best = {}
                    for _ in range(2):
                        for name, value in (("full", math.inf), ("local", reach)):
                            dist.LOCAL_REACH = value
                            try:
                                seconds, D = timed(lambda: dist.concentration(lay, Pe, tau, at=Q), repeats=1)
                            finally:
                                dist.LOCAL_REACH = reach
                            if name not in best or seconds < best[name][0]:
                                best[name] = (seconds, D)
                    (t_full, D_full), (t_local, D_local) = best["full"], best["local"]
                    sd = math.sqrt(float(lay.model.variance(np.array([tau]), Pe)[0]))
                    change = float(np.max(np.abs(D_local.quantile(Q) - D_full.quantile(Q)))) / sd
                    full_ms.append(t_full * 1e3)
                    local_ms.append(t_local * 1e3)
                    changes.append(change)
                    lines.append(f"| {shape} | {release} | {tau_mu:g} | {Pe:g} | {graded.model.rates.size} / "
                                 f"{local.model.rates.size} | {t_full * 1e3:.0f} | {t_local * 1e3:.0f} | "
                                 f"{D_full.quantile_error:.1e} | {D_local.quantile_error:.1e} | {change:.1e} |")
    ratio = np.array(full_ms) / np.array(local_ms)
    lines.append(f"\n{len(changes)} scenes: CPU time median {statistics.median(full_ms):.0f} -> "
                 f"{statistics.median(local_ms):.0f} ms, total {sum(full_ms) / 1e3:.1f} -> {sum(local_ms) / 1e3:.1f} s "
                 f"(ratio per scene {ratio.min():.1f} .. {ratio.max():.1f}); positions moved by at most "
                 f"{max(changes):.1e} sd. The estimates on the local mesh are up to twice the full mesh's: its smaller "
                 "check basis counts as not yet smoothed (`_rough`, ROUGH_SAFETY) longer.\n")


def section_piece_budget(lines):
    lines.append("## 11. Residence time: each piece converged no further than the worst piece before it\n")
    lines.append("`residence_time(points=0)` (what `estimate` runs) with `PIECE_BUDGET` (a piece of the arrival "
                 "window stops at `RTD_TOL` or at the largest error of the pieces built before it, whichever is "
                 "larger: the stated error is the largest of the pieces') and without (every piece to `RTD_TOL`), "
                 "side by side in this run. Eigendecompositions and Fourier terms are deterministic counts; CPU "
                 "time is process time, one run each; arrival times relative to the curve's spread.\n")
    lines.append("| scene | budget | eigendecompositions | terms, all pieces | CPU s | stated F error | "
                 "t05, t50, t95 | largest change / sd_t |")
    lines.append("|---|---|---|---|---|---|---|---|")
    from granudisp import pipeline
    from granudisp.scenario import load_scenario
    from granudisp.transverse import scene_layer

    cases = []
    for name in ("dem_profile", "chute"):
        scene = load_scenario(ROOT / "scenarios" / f"{name}.toml")
        lay, Pe, _, X_L = scene_layer(scene, pipeline.estimate(scene, "auto", False, distribution=False))[:4]
        cases.append((f"{name}.toml", lay, Pe, X_L))
    bagnold = dist.power_family_layer(1.5, 0.0, 1.0)
    couette = dist.power_family_layer(1.0, 1.0, 0.0)
    cases += [("Bagnold uniform, Pe 1e4, t_adv mu1 0.1", bagnold, 1e4, 1e4 * 0.1 / bagnold.mu1),
              ("Couette uniform, Pe 1e3, t_adv mu1 0.03", couette, 1e3, 1e3 * 0.03 / couette.mu1)]
    real_modal, real_init, budget = dist._modal_terms, dist._LabSeries.__init__, dist.PIECE_BUDGET
    counts = {}

    def counting(model, Pe, k, tau_min):
        counts["eig"] += k.size
        return real_modal(model, Pe, k, tau_min)

    def init(self, *args, **kwargs):
        real_init(self, *args, **kwargs)
        counts["terms"] += self.terms

    for name, lay, Pe, X_L in cases:
        found = {}
        for flag in (False, True):
            counts.update(eig=0, terms=0)
            dist._modal_terms, dist._LabSeries.__init__, dist.PIECE_BUDGET = counting, init, flag
            try:
                seconds, R = timed(lambda: dist.residence_time(lay, Pe, X_L, points=0), repeats=1)
            finally:
                dist._modal_terms, dist._LabSeries.__init__, dist.PIECE_BUDGET = real_modal, real_init, budget
            found[flag] = R
            change = ""
            if flag:
                old = found[False]
                change = f"{max(abs(getattr(R, f) - getattr(old, f)) for f in ('p05', 'p50', 'p95', 'mean', 'sd')) / old.sd:.1e}"
            lines.append(f"| {name} | {'on' if flag else 'off'} | {counts['eig']} | {counts['terms']} | {seconds:.1f} | "
                         f"{R.error:.1e} | {R.p05:.9g}, {R.p50:.9g}, {R.p95:.9g} | {change} |")
    lines.append("")


def _particle_arrivals(shape, release, Pe, X_L, t_end, n=20000, seed=3):
    """Mean, sd and 5/50/95 % arrival times at the station X_L from tracked particles (the
    independent reference of section 12), each with the half-width of its 95 % interval from
    20 independent batches (Student's t): F(t) is the fraction of particles past the station at
    each of 1500 log-spaced times, the moments ``int (1 - F)`` and ``int 2 t (1 - F)`` by the
    trapezoid rule on them (``F = 0`` before the first)."""
    from scipy import stats

    model = particles.TracerModel.power_family(*shape)
    tau_adv = X_L / Pe
    times = np.geomspace(1e-3 * tau_adv, t_end, 1500)
    X, times = particles.track(model, Pe, n, times, max_step=t_end / 3000, seed=seed, release_s=release,
                               fine_until=3.0 * tau_adv, fine_step=tau_adv / 100)
    past = (X + Pe * times[None, :]) > X_L

    def summary(rows):
        F = np.mean(past[rows], axis=0)
        rest = 1.0 - F
        mean = times[0] + np.trapezoid(rest, times)
        second = times[0] ** 2 + np.trapezoid(2.0 * times * rest, times)
        cuts = [float(np.interp(q, np.maximum.accumulate(F), times)) for q in (0.05, 0.5, 0.95)]
        return np.array([mean, math.sqrt(max(second - mean**2, 0.0)), *cuts])

    whole = summary(slice(None))
    batches = np.array([summary(rows) for rows in np.array_split(np.arange(n), 20)])
    half = stats.t.ppf(0.975, 19) * batches.std(axis=0, ddof=1) / math.sqrt(20)
    return whole, half, float(np.mean(past[:, -1]))


def section_rtd_particles(lines):
    lines.append("## 12. Residence time against tracked particles; the span of shared modes\n")
    lines.append("`residence_time(points=0)` on the basis named (the graded mesh of a release at one height, as "
                 "`residence_time` takes it where the Jacobi basis's check fails), with the pieces sharing their "
                 f"modes within spans of {dist.SHARE_SPAN:g} in start time, each eliminated from its own start "
                 f"(`SHARE_SPAN = {dist.SHARE_SPAN:g}`, now), and with one set eliminated at the window's start (`inf`, the code before), side by side; "
                 "against 20,000 tracked particles (`particles.track`, 95 % intervals from 20 batches; F sampled "
                 "at 1500 log-spaced times, so the particles' moments carry a quadrature error of order 1e-3 "
                 "too). Times in units of h^2/D0. Both rows take the arrival window from where the front reaches "
                 "the station (before 2026-12-21 the search for it stopped at t_adv: the Pe = 1e4 bed release's "
                 "first piece lay before the front, F = -1 there, and its mean came out 2.3515e-3, 3.4 % late).\n")
    lines.append("| scene | basis | SHARE_SPAN | CPU s | stated F error | mean | sd | t05 | t50 | t95 |")
    lines.append("|---|---|---|---|---|---|---|---|---|---|")
    cases = [("Couette, s0 = 0.6, Pe 100, t_adv mu1 1e-4", (1.0, 1.0, 0.0), 0.6, 100.0, 1e-4, "graded"),
             ("Bagnold, bed, Pe 100, t_adv mu1 1e-3", (1.5, 0.0, 1.0), 1.0, 100.0, 1e-3, "graded"),
             ("Bagnold, bed, Pe 1e4, t_adv mu1 1e-3", (1.5, 0.0, 1.0), 1.0, 1e4, 1e-3, "graded"),
             ("Bagnold, uniform, Pe 1e3, t_adv mu1 0.1", (1.5, 0.0, 1.0), None, 1e3, 0.1, "Jacobi"),
             ("Hwang–Hogg (0.8, 0.2, 0.8), bed, Pe 100, t_adv mu1 0.1", (0.8, 0.2, 0.8), 1.0, 100.0, 0.1, "graded")]
    span = dist.SHARE_SPAN
    for name, shape, release, Pe, tadv_mu, basis in cases:
        lay = dist.power_family_layer(*shape, release_s=release)
        X_L = Pe * tadv_mu / lay.mu1
        on = dist._arrival_layer(lay, Pe, X_L)
        if basis == "graded" and on.graded is not None:  # (alpha < 1: the layer is the graded one already)
            on = on.graded()
        found = {}
        for share in (span, math.inf):
            dist.SHARE_SPAN = share
            try:
                seconds, R = timed(lambda: dist.residence_time(on, Pe, X_L, points=0), repeats=1)
            finally:
                dist.SHARE_SPAN = span
            found[share] = R
            lines.append(f"| {name} | {basis} ({on.model.rates.size} modes) | {share:g} | {seconds:.1f} | {R.error:.1e} | "
                         f"{R.mean:.6g} | {R.sd:.6g} | {R.p05:.6g} | {R.p50:.6g} | {R.p95:.6g} |")
        R = found[span]
        t_end = max(50.0 * R.p95, 5.0 / lay.mu1)
        started = time.process_time()
        value, half, passed = _particle_arrivals(shape, release, Pe, X_L, t_end)
        seconds = time.process_time() - started
        cells = " | ".join(f"{v:.4g} ± {h:.2g}" for v, h in zip(value, half))
        lines.append(f"| {name} | particles (20,000; {passed:.4%} past at the end) | | {seconds:.1f} | | {cells} |")
    lines.append("")


def _extend_before(self, J: int):
    """:meth:`dist._FixedTimeTransform.extend` as it was before the fixed blocks (section 13): blocks
    of EIG_BLOCK from the first coefficient not yet computed, the elimination set by each call's
    largest wavenumber."""
    start = self.values.size
    for first in range(start, J + 1, dist.EIG_BLOCK):
        j = np.arange(first, min(first + dist.EIG_BLOCK, J + 1))
        block = dist._fixed_time_terms(self.model, self.Pe, 2.0 * np.pi * j / self.period, self.tau, self.threads)
        self.values = np.concatenate([self.values, block])


def section_check_ahead(lines):
    lines.append("## 13. Positions: the check basis grown on the other core while the working series grows\n")
    lines.append("The 128 scenes of section 1, positions mode, three ways interleaved scene by scene (each 4 times, "
                 "medians): *before* (the code before this change: the check basis computed after the working "
                 "series, each on both threads, in blocks starting where the last call stopped); *fixed blocks* (the "
                 "coefficients computed in fixed blocks of wavenumbers, `_block_end`, so that they are the same bits "
                 "whichever calls computed them); *ahead* (fixed blocks, and `_CheckAhead`: the check basis's "
                 "coefficients that it will mend grown on one thread while the working series grows on the "
                 "other). CPU is process time (both threads), wall what a caller waits.\n")
    real_extend, real_start = dist._FixedTimeTransform.extend, dist._CheckAhead.start
    off = classmethod(lambda cls, *args: None)
    variants = {"before": (_extend_before, off), "fixed blocks": (real_extend, off),
                "ahead": (real_extend, real_start)}
    cpu = {name: [] for name in variants}
    wall = {name: [] for name in variants}
    moved, moved_blocks = 0.0, 0.0
    try:
        for shape in SHAPES:
            for release in RELEASES:
                lay = dist.power_family_layer(*shape, release_s=release)
                for tau_mu in TAU_MU:
                    for Pe in PECLET:
                        tau = tau_mu / lay.mu1
                        sd = float(lay.model.variance(np.array([tau]), Pe)[0]) ** 0.5
                        samples = {name: ([], []) for name in variants}
                        found = {}
                        for repeat in range(4):
                            order = list(variants) if repeat % 2 == 0 else list(variants)[::-1]
                            for name in order:
                                dist._FixedTimeTransform.extend, dist._CheckAhead.start = variants[name]
                                t, w = time.process_time(), time.perf_counter()
                                D = dist.concentration(lay, Pe, tau, at=Q)
                                samples[name][0].append(time.process_time() - t)
                                samples[name][1].append(time.perf_counter() - w)
                                found[name] = D.quantile(Q)
                        for name in variants:
                            cpu[name].append(statistics.median(samples[name][0]))
                            wall[name].append(statistics.median(samples[name][1]))
                        moved = max(moved, float(np.max(np.abs(found["ahead"] - found["fixed blocks"]))) / sd)
                        blocks_moved = float(np.max(np.abs(found["fixed blocks"] - found["before"]))) / sd
                        moved_blocks = max(moved_blocks, blocks_moved)
    finally:
        dist._FixedTimeTransform.extend, dist._CheckAhead.start = real_extend, real_start
    lines.append("| variant | CPU median ms | CPU 90th pct ms | CPU total s | wall median ms | wall 90th pct ms | "
                 "wall total s | scenes above 50 ms wall |")
    lines.append("|---|---|---|---|---|---|---|---|")
    for name in variants:
        c, w = np.array(cpu[name]) * 1e3, np.array(wall[name]) * 1e3
        lines.append(f"| {name} | {np.median(c):.0f} | {np.percentile(c, 90):.0f} | {c.sum() / 1e3:.1f} | "
                     f"{np.median(w):.0f} | {np.percentile(w, 90):.0f} | {w.sum() / 1e3:.1f} | {int(np.sum(w > 50))} |")
    paired = np.array(wall["ahead"]) / np.array(wall["fixed blocks"])
    early = np.array(wall["before"]) / np.array(wall["fixed blocks"])
    lines.append(f"\nScene by scene, wall time: ahead over fixed blocks median {np.median(paired):.3f} (quartiles "
                 f"{np.percentile(paired, 25):.3f}, {np.percentile(paired, 75):.3f}; {np.min(paired):.2f} .. "
                 f"{np.max(paired):.2f}); before over fixed blocks median {np.median(early):.3f} (quartiles "
                 f"{np.percentile(early, 25):.3f}, {np.percentile(early, 75):.3f}).")
    load = os.getloadavg()[0]
    lines.append(f"\nPositions, ahead against fixed blocks: largest difference {moved:.1e} sd (expected 0: the same "
                 f"coefficients); fixed blocks against before: {moved_blocks:.1e} sd (the adiabatic elimination of a "
                 f"block is set by its fixed last wavenumber now). Load average at the end {load:.1f}.\n")


def section_floor_finer(lines):
    lines.append("## 14. Savage–Dai with a floor: the finer floored basis (no element wider than 1/4) where the "
                 "positions' estimate is above REFINE_ABOVE\n")
    lines.append("Uniform release, positions mode. *before*: the floored basis alone (`Layer.finer` None, as before "
                 "this change); *now*: with its finer basis (`mixing.FLOOR_FINER_WIDEST`). Actual errors against "
                 "elements no wider than 1/8 (degree 8, tolerance 1e-9), in standard deviations. Wall ms, one run "
                 "each, interleaved.\n")
    lines.append("| alpha | phi | tau mu1 | Pe | functions | before: stated | before: actual | before ms | "
                 "now: stated | now: actual | now ms |")
    lines.append("|---|---|---|---|---|---|---|---|---|---|---|")
    from dataclasses import replace
    under = 0
    for alpha in (1.5, 2.5):
        for phi in (0.3, 0.7, 0.9, 0.99):
            layer = dist.floor_layer(alpha, phi)
            before_layer = replace(layer, finer=None)
            reference_layer = dist.floor_layer(alpha, phi, degrees=(8, 10), check=False, widest=0.125)
            for tau_mu in (0.1, 1.0, 10.0):
                for Pe in (100.0, 4000.0):
                    tau = tau_mu / layer.mu1
                    reference = dist.concentration(reference_layer, Pe, tau, at=Q, tol=1e-9).quantile(Q)
                    sd = float(reference_layer.model.variance(np.array([tau]), Pe)[0]) ** 0.5
                    row = []
                    for which in (before_layer, layer):
                        w = time.perf_counter()
                        D = dist.concentration(which, Pe, tau, at=Q)
                        wall = time.perf_counter() - w
                        actual = float(np.max(np.abs(D.quantile(Q) - reference))) / sd
                        under += which is layer and actual > D.quantile_error
                        row += [f"{D.quantile_error:.1e}", f"{actual:.1e}", f"{wall * 1e3:.0f}"]
                    lines.append(f"| {alpha} | {phi} | {tau_mu:g} | {Pe:g} | {layer.model.rates.size} | "
                                 + " | ".join(row) + " |")
    lines.append(f"\nRows where *now* states less than its actual error: {under}. Load average at the end "
                 f"{os.getloadavg()[0]:.1f}.\n")


SECTIONS = (section_cost, section_resolution, section_alternatives, section_rtd, section_shared_periods,
            section_fixed_time, section_point_bases, section_rtd_basis, section_kernel, section_local_mesh,
            section_piece_budget, section_rtd_particles, section_check_ahead, section_floor_finer)

if __name__ == "__main__":
    import sys

    main(sys.argv[1:])
