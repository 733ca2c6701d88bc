"""Scene -> Result: run the steps a scene needs, over whole columns of scenes at once.

One engine serves a single scenario and a sweep of a million rows: :func:`run` takes
:class:`SceneColumns` (numpy arrays in SI units, one entry per scene) and returns arrays of
results. :func:`estimate` wraps a single :class:`Scene` as columns of length one, so a scenario
file and the same scenario as a batch row go through exactly the same arithmetic.

The steps, and when each runs (the pipeline decides; ``Result.steps`` says what it did):

1. mean speed: given, or from the mu(I) rheology when only the incline is given, or from the
   profile table;
2. diffusivity scale D0, depth mean and enhancement factor: closed form (power family with
   Savage–Dai or constant D) or quadrature (Hwang–Hogg, tables, or when asked);
3. the true mixing time 1/lambda_1 (and, on a profile table, whether its rows are fine enough);
4. with a runout length: time scales, regime, Taylor's width, Aris's moments at the runout (on
   request: ``estimate`` and ``batch`` always ask), and on request the distribution at the
   runout and the residence-time curve at the runout station (``estimate`` always, ``batch``
   with ``--distribution``); and the warning where Taylor's width is more than the flow can
   reach.
"""

from __future__ import annotations

import dataclasses
import math
import os

import numpy as np

from . import transverse
from .checks import _given, doubtful, one_line_errors, problems_of, row_errors  # noqa: F401  (re-exported)
from .display import readable_many
from .model import (DISTRIBUTION_ARRAYS, DISTRIBUTION_WARN_ERROR, FINITE_TIME_ARRAYS, FIELD_DIMENSIONS,  # noqa: F401
                    MAX_ASPECT_RATIO, METHODS, MIN_GRAINS_DEEP, MOMENT_WARN_ERROR, NUMERIC_FIELDS, PROFILE_SHAPES,
                    RESULT_ARRAYS, SI_UNITS, STANDARD_GRAVITY, TABLE_AGREEMENT, ColumnResults, EstimateError, Method,
                    Result, Scene, SceneColumns, moment_loss)
from .physics import dispersion, rheology, spreading
from .physics.diffusivity import MODELS, floor_ratio, power_family_mean_ratio, power_family_scale

__all__ = ["run", "estimate", "row_errors", "ColumnResults", "Result", "Scene", "SceneColumns", "EstimateError",
           "NUMERIC_FIELDS", "FIELD_DIMENSIONS", "SI_UNITS", "METHODS", "PROFILE_SHAPES"]


def run(columns: SceneColumns, method: Method = "auto", taylor_ratio: float = spreading.TAYLOR_RATIO,
        marginal_ratio: float = spreading.MARGINAL_RATIO, errors: np.ndarray | None = None,
        moments: bool = False, distribution: bool = False) -> ColumnResults:
    """Estimate every valid row of ``columns``; rows with an error get nan results.

    Returns a :class:`~granudisp.model.ColumnResults`: SI float arrays, ``method``,
    ``regime`` (str, "" where there is no runout; from t_adv/t_mix) and ``error`` (str, ""
    for good rows), ``notes`` (the row's computed warnings). ``t_mix`` is nan where no finite
    mixing time exists. The moments at the runout (``sigma_moments``, ``skewness``, ...) are
    computed only with ``moments=True`` (a uniform release on the power family: a table look-up,
    ~20,000 rows/s and more; otherwise milliseconds per unique shape and release), the
    distribution and residence-time columns (``x_*``, ``rtd_*``) only with ``distribution=True``
    (~0.1-1 s a row): nan otherwise.
    """
    if method not in METHODS:
        raise EstimateError(f"method {method!r} is not one of {', '.join(METHODS)}")
    n = len(columns)
    col = columns.numeric
    if errors is None:
        errors = row_errors(columns, method)
    good = errors == ""
    out = ColumnResults.empty(n, errors)
    out.alpha = np.where(columns.on_table, np.nan, col["alpha"])
    out.length = col["length"]
    h = np.where(columns.on_table, np.nan, col["h"])

    # Valid but extreme inputs (a 1e306 m grain) can overflow a float in the closed forms, and
    # inf/inf follow. The row's warnings say so, not numpy: report.warning_column flags a
    # non-finite or zero v_mean, D0, D_mean, Pe, D_eff, time scale or Taylor σ, and the moment
    # and distribution steps note the rows they could not compute. (The physics modules' own
    # tests still run with numpy's warnings as errors.)
    with np.errstate(all="ignore"):
        v_mean = _mean_speed(out, columns, good, h)  # fills h for table rows
        _dispersion(out, columns, good, h, v_mean, method)
        _mixing_time(out, columns, good, h)
        _runout(out, columns, good, h, taylor_ratio, marginal_ratio, moments, distribution)
    out.h = h
    return out


def _mean_speed(out, columns, good, h):
    """Step 1: the mean speed, given, from the mu(I) rheology (paper Eq. 7, 9), from the
    throughput ``v_mean = Q/(rho phi W h)`` (mass flow rate Q [kg/s], grain density rho
    [kg/m^3], solids fraction phi, width W [m], depth h [m]), or from the profile table (which
    gives the depth too: ``h`` is filled for those rows)."""
    col = columns.numeric
    v_mean = col["mean_speed"].copy()
    from_throughput = good & np.isnan(v_mean) & _given(col["mass_flow_rate"])
    if from_throughput.any():
        r = {k: col[k][from_throughput] for k in ("mass_flow_rate", "density", "phi", "width", "h")}
        v_mean[from_throughput] = r["mass_flow_rate"] / (r["density"] * r["phi"] * r["width"] * r["h"])
    from_rheology = good & np.isnan(v_mean) & _given(col["incline"])
    if from_rheology.any():
        r = {k: col[k][from_rheology] for k in ("incline", "d", "phi", "I0", "theta0", "theta2")}
        g = np.where(np.isnan(col["g"][from_rheology]), STANDARD_GRAVITY, col["g"][from_rheology])
        v_mean[from_rheology] = rheology.mean_speed(col["h"][from_rheology], r["incline"], r["d"], r["phi"], g,
                                                    r["I0"], r["theta0"], r["theta2"])
        out.inertial_number[from_rheology] = rheology.inertial_number(r["incline"], r["I0"], r["theta0"],
                                                                      r["theta2"])
    on_table = good & columns.on_table
    if on_table.any():
        h[on_table], v_mean[on_table] = columns.table.h, columns.table.v_mean
    out.v_mean = np.where(good, v_mean, np.nan)
    return v_mean


def _dispersion(out, columns, good, h, v_mean, method):
    """Step 2: diffusivity scale, depth mean and enhancement, one model and profile kind at a
    time: closed form (paper Eq. 17) where one exists and is allowed, quadrature otherwise."""
    for name, model in MODELS.items():
        of_model = columns.rows_of_model.get(name)
        if of_model is None:
            continue
        for rows_are_table in (False, True):
            rows = good & of_model & (columns.on_table == rows_are_table)
            if not rows.any():
                continue
            use_closed = model.has_closed_form and not rows_are_table and method != "quadrature"
            out.method[rows] = "closed" if use_closed else "quadrature"
            if rows_are_table:
                _dispersion_on_table(out, rows, name, model, columns)
            else:
                _dispersion_on_power_family(out, rows, name, model, columns, h, v_mean, use_closed)


def _mixing_time(out, columns, good, h):
    """Step 3: the true mixing time 1/lambda_1 (nan where there is none)."""
    if good.any():
        mu = transverse.mixing_rates(out, columns, good, h)
        with np.errstate(divide="ignore"):
            out.t_mix = np.where(good & (mu > 0.0), h**2 / (out.D0 * mu), np.nan)
        on_table = good & columns.on_table
        if on_table.any():
            from .physics.table_modes import COARSE_TABLE

            error = transverse.table_resolution(columns, on_table)
            coarse = on_table & (error > COARSE_TABLE)
            out.add_note(coarse, lambda i: f"the profile table is coarse: its row spacing changes 𝒟 or t_mix by about "
                                           f"{error[i]:.1%}; give more rows (estimate)")


def _runout(out, columns, good, h, taylor_ratio, marginal_ratio, moments, distribution=False):
    """Step 4, rows with a runout length: time scales, regime (from t_adv/t_mix), Taylor's
    width, the Bodenstein number v̄ℓ/𝒟, with ``moments`` Aris's moments at the runout, with
    ``distribution`` the distribution at t_adv and the residence-time curve at the runout; and
    the warning where Taylor's width exceeds what the flow can reach."""
    col = columns.numeric
    with_runout = good & _given(col["length"])
    if not with_runout.any():
        return
    D0, L, v = out.D0[with_runout], col["length"][with_runout], out.v_mean[with_runout]
    t_diff = spreading.diffusion_time(h[with_runout], D0)
    t_adv = spreading.advection_time(L, v)
    out.t_diffusion[with_runout] = t_diff
    out.t_advection[with_runout] = t_adv
    out.time_ratio[with_runout] = t_adv / t_diff
    t_mix = out.t_mix[with_runout]
    mixing_ratio = np.where(np.isnan(t_mix), 0.0, t_adv / t_mix)  # no mixing time: never mixed
    out.mixing_ratio[with_runout] = np.where(np.isnan(t_mix), np.nan, mixing_ratio)
    out.regime[with_runout] = spreading.regime(mixing_ratio, taylor_ratio, marginal_ratio)
    sigma, fwhm = spreading.gaussian_width(out.D_eff[with_runout], t_adv)
    out.sigma_runout[with_runout], out.fwhm_runout[with_runout] = sigma, fwhm
    with np.errstate(divide="ignore", invalid="ignore"):
        out.bodenstein[with_runout] = np.where(np.isfinite(out.D_eff[with_runout]), v * L / out.D_eff[with_runout],
                                               np.nan)
    release_z = col.get("release_z", np.full(len(columns), np.nan))
    # the moments at a finite time exist without a mixing time too (Savage–Dai alpha > 3)
    # the finite-time methods take the floor on the power family (its own basis, transverse.FloorShape)
    supported = with_runout & ~((col["D_floor"] > 0.0) & columns.on_table)
    if moments:
        transverse.runout_moments(out, columns, supported, h, release_z)
    if distribution:
        transverse.runout_distribution(out, columns, supported, h, release_z, DISTRIBUTION_WARN_ERROR)
    _flow_reach_warning(out, columns, with_runout, moments)


def flow_reach(out, columns, rows):
    """``(v_max - v_min) t_adv`` [m] for the rows (mask; nan elsewhere): how far apart the
    fastest and the slowest tracer can be at the runout without axial diffusion. Power family:
    ``v_max = v_surface = v̄ (1 + α)/α``, ``v_min = v_bed = 0`` (paper Eq. 16); a table: its
    fastest and slowest speeds, wherever they are (a measured profile need not be monotone: its
    surface value, taken before, understated the reach where the fastest layer is below it)."""
    reach = np.full(len(columns), np.nan)
    on_table = rows & columns.on_table
    power = rows & ~on_table
    reach[power] = out.v_mean[power] * (1.0 + out.alpha[power]) / out.alpha[power] * out.t_advection[power]
    if on_table.any():
        reach[on_table] = float(np.ptp(columns.table.v)) * out.t_advection[on_table]
    return reach


def reach_formula(columns, rows) -> list[str]:
    """How :func:`flow_reach` is written in the rows' warnings: ``v_surface − v_bed`` where those
    are the fastest and slowest speeds (the power family, a table rising to the surface),
    ``v_bed − v_surface`` on a table falling towards the surface (the range is never negative),
    else ``v_max − v_min``."""
    table = columns.table
    on_table = np.asarray(columns.on_table)[rows]
    if table is None:
        return ["v_surface − v_bed"] * int(on_table.size)
    rise = float(table.v[-1] - table.v[0])  # the table runs from the bed to the surface
    ends_are_range = float(np.ptp(table.v)) == abs(rise)
    on_it = "v_max − v_min" if not ends_are_range else "v_surface − v_bed" if rise >= 0.0 else "v_bed − v_surface"
    return [on_it if there else "v_surface − v_bed" for there in on_table.tolist()]


def largest_spread(out, columns, rows):
    """The largest standard deviation the released tracer can have at the runout [m] for the
    rows (mask; nan elsewhere): :func:`~granudisp.physics.spreading.largest_spread` of
    :func:`flow_reach`, D_mean and t_adv."""
    return spreading.largest_spread(flow_reach(out, columns, rows), out.D_mean, out.t_advection)


def _flow_reach_warning(out, columns, rows, moments):
    """Note rows where Taylor's σ = √(2𝒟t_adv) exceeds :func:`largest_spread`: the Gaussian
    there puts tracer where no tracer can be, so its width is not the spread."""
    largest = largest_spread(out, columns, rows)
    with np.errstate(invalid="ignore"):
        impossible = rows & (out.sigma_runout > largest)
    where = np.flatnonzero(impossible)
    if not where.size:
        return
    # formatted for all the rows at once (a sweep can have this on most of its rows)
    sigma = out.sigma_moments[where]
    missing = ("σ(t_adv) could not be computed here (see the other warnings)" if moments else
               "the spread at the runout is σ(t_adv), computed by the moment method (not run here)")
    spreads = [f"the spread at the runout is σ(t_adv) = {text}" if finite else missing
               for text, finite in zip(readable_many(sigma, "m"), np.isfinite(sigma).tolist())]
    # an infinite 𝒟 (alpha >= 4) gives an infinite Taylor's σ: said in words, not "(∞ (diverges))"
    taylors = [f"Taylor's σ ({text})" if finite else "Taylor's σ (infinite: 𝒟 diverges)"
               for text, finite in zip(readable_many(out.sigma_runout[where], "m"),
                                       np.isfinite(out.sigma_runout[where]).tolist())]
    texts = [f"{taylor} exceeds what the flow can reach (√((({formula})·t_adv/2)² + 2D̄·t_adv) = {reach}); {spread}"
             for taylor, formula, reach, spread in zip(taylors, reach_formula(columns, where),
                                                       readable_many(largest[where], "m"), spreads)]
    out.add_note(where, texts)


def _dispersion_on_power_family(out, rows, name, model, columns, h, v_mean, use_closed):
    col = columns.numeric
    alpha, hr, vr = col["alpha"][rows], h[rows], v_mean[rows]
    D_c, beta = model.affine_coefficients(columns.model_parameters(rows))
    D0, c, b = power_family_scale(D_c, beta, hr, vr, alpha)
    if use_closed:
        mean_ratio = power_family_mean_ratio(alpha, c, b)
        enhancement = dispersion.CLOSED_ENHANCEMENT[name](alpha)
    else:
        mean_ratio, J = dispersion.power_family_integrals(alpha, c, b)
        enhancement = J / mean_ratio
    phi = floor_ratio(col["D_floor"][rows], D0)
    floored = phi > 0.0
    if floored.any():  # D = max(chi d^2 |dv/dz|, floor): the integral split at the kink
        mean_ratio = np.array(np.broadcast_to(mean_ratio, alpha.shape), dtype=float)
        enhancement = np.array(np.broadcast_to(enhancement, alpha.shape), dtype=float)
        mean_floored, J_floored = dispersion.power_family_floor_integrals(alpha[floored], phi[floored])
        mean_ratio[floored], enhancement[floored] = mean_floored, J_floored / mean_floored
        out.method[np.flatnonzero(rows)[floored]] = "quadrature"
        everywhere = floored & transverse.floor_everywhere(alpha, phi)
        if everywhere.any():  # D is the floor: the scale's numbers are not the layer's diffusivity
            floor, depth = col["D_floor"][rows][everywhere], hr[everywhere]
            out.add_note(np.flatnonzero(rows)[everywhere], [  # formatted for all the rows at once (a sweep)
                f"The diffusivity floor binds at every depth: D = {f} everywhere (constant D), and h²/D = {t} is "
                "the diffusion time across the layer; D₀ = χd²v̄/h, Pe, f and t_diffusion are on the Savage–Dai "
                "scale, not this D" for f, t in zip(readable_many(floor, "m^2/s"), readable_many(depth**2 / floor, "s"))])
    Pe = vr * hr / D0
    D_mean = D0 * mean_ratio
    out.D0[rows], out.D_mean[rows], out.Pe[rows] = D0, D_mean, Pe
    out.enhancement[rows] = enhancement
    out.D_eff[rows] = D_mean * (1.0 + enhancement * Pe**2)


def _dispersion_on_table(out, rows, name, model, columns):
    table = columns.table
    if name == "table":
        D_bed, D_mean, shear_part = dispersion.table_integrals(table.z, table.v, D_table=table.D)
        D0 = D_mean  # a measured D may vanish at the bed: its scale is the depth mean (DESIGN.md)
    else:
        D_c, beta = model.affine_coefficients(columns.model_parameters(rows))
        D_bed, D_mean, shear_part = dispersion.table_integrals(table.z, table.v, D_c=D_c, beta=beta)
        D0 = D_bed
    Pe = table.v_mean * table.h / D0
    out.D0[rows], out.D_mean[rows], out.Pe[rows] = D0, D_mean, Pe
    out.enhancement[rows] = shear_part / (D_mean * Pe**2)
    out.D_eff[rows] = D_mean + shear_part


def estimate(scene: Scene, method: Method = "auto", check: bool = False,
             taylor_ratio: float = spreading.TAYLOR_RATIO,
             marginal_ratio: float = spreading.MARGINAL_RATIO, distribution: bool = True) -> Result:
    """Estimate one scene. Raises :class:`EstimateError` if the scene cannot be estimated
    with ``method`` (e.g. ``closed`` for Hwang–Hogg). ``distribution=False`` skips the
    distribution and residence-time fields (``x_*``, ``rtd_*``; the slow part: ~0.1-1 s for most
    scenes, up to tens of seconds for a measured profile or a release at the bed before mixing)."""
    if not isinstance(scene, Scene):  # a path, say: one clear line, not an AttributeError deep inside
        hint = (" (read a file with granudisp.load_scenario(path))" if isinstance(scene, (str, os.PathLike)) else
                " (make one with granudisp.scenario_from_dict(...))" if isinstance(scene, dict) else "")
        raise TypeError(f"estimate takes a Scene, not {type(scene).__name__}{hint}")
    columns = SceneColumns.from_scenes([scene])
    errors = row_errors(columns, method)
    if errors[0]:  # one line per problem (several values out of range are listed together)
        raise EstimateError("\n".join(problems_of(errors[0])))
    out = run(columns, method, taylor_ratio, marginal_ratio, errors, moments=True, distribution=distribution)
    value = {f.name: out.value(f.name, 0) for f in dataclasses.fields(out)}

    d, length, h = scene.d, scene.length, value["h"]
    result = Result(
        scenario=scene.name, kind=scene.kind, profile=scene.profile, alpha=value["alpha"],
        diffusivity=scene.diffusivity, method=value["method"], h=h, length=length,
        **{k: value[k] for k in RESULT_ARRAYS}, regime=value["regime"],
        **{k: value[k] for k in FINITE_TIME_ARRAYS}, **{k: value[k] for k in DISTRIBUTION_ARRAYS},
        release=_release_words(scene, h),
        inertial_number=value["inertial_number"],
        grains_deep=None if d is None else h / d,
        aspect_ratio=None if length is None else h / length,
        steps=tuple(_steps(scene, value, method, check)), notes=tuple(value["notes"]),
    )
    result = _with_warnings(result, scene, value["notes"])
    if check:
        result = _with_check(result, columns)
    return result


def _steps(scene: Scene, value: dict, method: Method, check: bool = False):
    """One line per step for ``--verbose``: what ran, how, and what was skipped and why."""
    if scene.table is not None:
        yield f"mean speed and depth: from the profile table {scene.table.source} (μ(I) rheology skipped)"
    elif scene.mean_speed is not None:
        yield "mean speed: given in the scenario (μ(I) rheology skipped)"
    elif scene.mass_flow_rate is not None:
        yield "mean speed: from the throughput, v̄ = Q/(ρ φ W h) (μ(I) rheology skipped)"
    else:
        inertial = value.get("inertial_number")
        yield ("mean speed: from the μ(I) rheology (paper Eq. 7, 9)"
               + (f", inertial number I = {inertial:.3g}" if inertial is not None else ""))
    where = f"{scene.diffusivity} on the {scene.profile} profile" if scene.table is None else "a measured profile"
    if value["method"] == "closed":
        yield (f"effective dispersivity: closed form (paper Eq. 17) for {where}; "
               + ("quadrature run too, for --check" if check else "quadrature skipped (--method quadrature runs it)"))
    else:
        rule = "Gauss–Legendre on each interval of the table" if scene.table is not None else "tanh-sinh rule"
        closed_exists = scene.table is None and MODELS[scene.diffusivity].has_closed_form
        if method == "quadrature":
            why = "as asked (--method quadrature)" + (
                "" if not closed_exists else "; closed form run too, for --check" if check else "; closed form skipped")
        else:
            why = f"no closed form for {where}"
        yield f"effective dispersivity: quadrature of the single integral ({rule}), {why}"
    if value.get("t_mix") is None:
        yield "mixing time: none (no spectral gap: see the warning)"
    else:
        yield "mixing time 1/λ₁: " + ("closed form π²" if scene.diffusivity == "constant" and scene.table is None
                                      else "first eigenvalue of -d/dz(D d/dz), Ritz method in flux form")
    if scene.length is None:
        yield "time scales, regime, runout width and moments: skipped (no flow.length)"
    else:
        yield "time scales, regime (t_adv/t_mix) and Taylor's runout width: from flow.length"
        if value.get("sigma_moments") is None:
            yield "moments at the runout: not computed (see the warnings)"
        elif scene.table is not None:
            yield "moments at the runout: Aris's method, exact E-function sums (σ) and a Talbot contour (skewness)"
        elif scene.release_z is None:
            yield ("moments at the runout: Aris's method for a uniform release (tabulated in α and time for "
                   "Savage–Dai and constant D, else the graded-mesh Laplace solver)")
        else:
            yield "moments at the runout: Aris's method, the graded-mesh Laplace solver (mean, σ, skewness)"
        if value.get("x_p50") is not None:
            yield ("distribution at the runout and residence-time curve: Fourier series over the modes of transverse "
                   "mixing (short-time shear kernel where that is more accurate)")


def _with_warnings(result: Result, scene: Scene, computed: tuple[str, ...] = ()) -> Result:
    notes = list(scene.notes)
    flags = doubtful(result.h, scene.d, result.length, result.inertial_number, result.D_eff)
    if flags["shallow"]:
        notes.append(
            f"The layer is only {result.grains_deep:.3g} grains deep. A continuum description of the flow "
            f"and of the diffusivity needs many grains across the depth (at least about {MIN_GRAINS_DEEP:g}); "
            "read the numbers as an order of magnitude."
        )
    if flags["thick"]:
        notes.append(
            f"The layer is not thin compared with the runout (h/ℓ = {result.aspect_ratio:.3g}); Taylor's "
            "theory needs h ≪ ℓ."
        )
    if result.inertial_number is not None:
        low, high = rheology.DENSE_INERTIAL_RANGE
        if flags["not_dense"]:
            notes.append(
                f"The inertial number I = {result.inertial_number:.3g} is outside the dense-flow range "
                f"({low:g} to {high:g}) where the μ(I) law is calibrated; the computed speed is doubtful."
            )
        if scene.profile != "bagnold":
            notes.append(
                f"The μ(I) rheology gives a Bagnold profile, but the scenario uses shape = '{scene.profile}'; "
                "the speed comes from the rheology, the profile from the scenario."
            )
    if flags["infinite"] and result.alpha is not None and result.alpha >= 4.0:
        notes.append(
            f"𝒟 is infinite. With D ∝ |dv/dz| the diffusivity vanishes at the free surface as s^(α−1), so "
            f"V²/D grows like s^(3−α), which cannot be integrated for α ≥ 4 (here α = {result.alpha:g}). "
            "Tracer near the surface barely mixes across the depth, and Taylor–Aris dispersion does not apply."
        )
    elif flags["infinite"]:  # not the physics: a float overflowed (a profile table has no α)
        notes.append("𝒟 overflowed to infinity: the inputs are too extreme for floating-point numbers, and the "
                     "numbers computed from 𝒟 are empty or meaningless.")
    notes += _finite_time_warnings(result)
    if scene.D_floor and scene.profile == "table":
        notes.append("With a diffusivity floor on a profile table, the moments at the runout (σ(t_adv), skewness) "
                     "and the distribution are not computed: the table's methods take D without the floor.")
    notes += list(computed)
    return dataclasses.replace(result, warnings=tuple(notes))


def _release_words(scene: Scene, h) -> str:
    if scene.release_z is None:
        return "uniform over the depth"
    if math.isinf(scene.release_z) or (h is not None and scene.release_z >= h):
        return "at the free surface"
    if scene.release_z == 0.0:
        return "at the bed"
    return f"at z₀ = {scene.release_z:.4g} m above the bed"


def _finite_time_warnings(result: Result) -> list[str]:
    notes = []
    no_mixing_time = result.t_mix is None and result.D0 is not None
    if no_mixing_time and result.alpha is None:  # a profile table
        notes.append("No finite mixing time for this profile table: its spectrum of transverse mixing has no gap "
                     "(the diffusivity vanishes at the free surface too fast), or a number overflowed. The regime is "
                     "reported as pre-asymptotic and t_mix is left empty.")
    elif no_mixing_time and result.alpha <= 3.0:  # every such shape mixes: floating point, not the flow
        notes.append("No finite mixing time could be computed: the inputs are too extreme for floating-point "
                     "numbers (a time scale overflowed or underflowed), not a property of the flow.")
    elif no_mixing_time:
        notes.append(
            f"No finite mixing time. With D ∝ |dv/dz| and α = {result.alpha:g} > 3 the diffusivity vanishes at "
            "the free surface faster than the square of the distance to it, so in diffusion time the surface "
            "is infinitely far away: the spectrum of transverse mixing has no gap and depth differences decay "
            "slower than any exponential. The regime is reported as pre-asymptotic and t_mix is left empty; "
            "the spread at a finite time still exists: σ(t_adv), the skewness and the distribution come from "
            "the finite-time solvers, with the accuracy their error estimates give."
        )
    if result.sigma_moments is None and result.length is not None:
        notes.append("σ(t_adv) and the skewness could not be computed for this scene (see the other warnings).")
    loss = moment_loss(result.moment_error, result.skewness_error)
    if loss:
        notes.append(f"The moment method has converged only to {loss} for this release ({result.release}): read "
                     "them to that accuracy.")
    return notes


def _with_check(result: Result, columns: SceneColumns) -> Result:
    closed_ok = row_errors(columns, "closed")[0] == ""
    check = {"closed": None, "quadrature": None}
    for method in ("closed", "quadrature"):
        if method == "closed" and not closed_ok:
            continue
        out = run(columns, method)
        check[method] = {"enhancement": float(out.enhancement[0]), "D_eff": float(out.D_eff[0]),
                         "D_mean": float(out.D_mean[0])}
    if check["closed"] and check["quadrature"]:
        a, b = check["closed"]["D_eff"], check["quadrature"]["D_eff"]
        check["relative_difference"] = 0.0 if a == b else abs(b - a) / abs(a)
    return dataclasses.replace(result, check=check)
