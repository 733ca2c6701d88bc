"""Beyond Taylor's long-time limit, per scene: the true mixing time, Aris's moments at the
runout, and the particle check behind ``granudisp verify``.

This is the glue between :mod:`~granudisp.pipeline` (columns of scenes in SI units) and the
dimensionless physics in :mod:`~granudisp.physics.mixing`, :mod:`~granudisp.physics.moments`
and :mod:`~granudisp.physics.particles`. A row's layer is described by its *shape*: on the
power family ``(alpha, c, b)`` with ``D/D0 = c + b s^(alpha-1)`` (the same ``c, b`` the
dispersion step uses), on a table the piecewise-linear ``D/D0`` and ``v/v_mean - 1`` at the
table heights. Everything else scales out: ``t_mix = h^2/(D0 mu_1)``, ``tau = t D0/h^2``,
``Pe = v_mean h/D0``, ``sigma = h sigma_X``.

What it costs. The mixing rate is vectorised for constant D (pi^2) and Savage–Dai (a
Chebyshev interpolant), and solved once per unique shape otherwise (~1 ms). The moments need
a spectrum per unique (shape, release) (~5 ms) and then O(n) per row for a uniform release,
O(n^2) for a release at one height, plus the Talbot inversion for the skewness (~0.5 ms a row);
so :func:`granudisp.pipeline.run` computes them only when asked (``moments=True``, which
:func:`granudisp.pipeline.estimate` does).
"""

from __future__ import annotations

from dataclasses import dataclass
from functools import lru_cache

import numpy as np

from .physics import mixing, moments as moment_method
from .physics.diffusivity import MODELS, power_family_scale

#: Basis sizes of the moment method on the power family, for a uniform release and for a
#: release at one height: the result uses the larger, the difference between the two is its
#: error estimate (tests/test_moments.py: ~1e-12 at alpha >= 1 once tau >= 0.01).
MOMENT_SIZES = {"uniform": (32, 48), "point": (40, 56)}
#: Polynomial degrees per table interval for the moments, likewise (the DEM table: 3e-12 for a
#: uniform release at degree 4, ~1e-10 for a release at one height at degree 8).
MOMENT_TABLE_DEGREES = {"uniform": (4, 5), "point": (7, 8)}


# ------------------------------------------------------------------------------- shapes
def _affine(name, col, rows):
    return MODELS[name].affine_coefficients(chi=col["chi"][rows], d=col["d"][rows], value=col["D_value"][rows],
                                            base=col["D_base"][rows], K=col["K"][rows])


def power_shapes(columns, rows, h, v_mean):
    """``(alpha, c, b)`` arrays for the power-family rows (boolean mask ``rows``), computed
    exactly as the dispersion step does (:func:`~granudisp.physics.diffusivity.power_family_scale`)."""
    col = columns.numeric
    alpha = col["alpha"][rows]
    c = np.empty(alpha.shape)
    b = np.empty(alpha.shape)
    names = columns.diffusivity[rows]
    for name in np.unique(names):
        sub = names == name
        index = np.flatnonzero(rows)[sub]
        mask = np.zeros(rows.shape, dtype=bool)
        mask[index] = True
        D_c, beta = _affine(name, col, mask)
        _, c[sub], b[sub] = power_family_scale(D_c, beta, h[mask], v_mean[mask], col["alpha"][mask])
    return alpha, c, b


@dataclass(frozen=True)
class TableShape:
    """A table's layer in s (0 surface, 1 bed): nodes, ``v/v_mean - 1`` at them, and D/D0 at
    the two ends of each interval."""

    s_nodes: tuple
    w_nodes: tuple
    Dt_left: tuple
    Dt_right: tuple


def table_shape(table, name, D0, D_c=None, beta=None) -> TableShape:
    """The dimensionless shape of a profile table for diffusivity model ``name`` and scale D0."""
    s_nodes = (1.0 - table.z / table.h)[::-1]
    w_nodes = (table.v / table.v_mean - 1.0)[::-1]
    if name == "table":
        Dt = (table.D / D0)[::-1]
        left, right = Dt[:-1], Dt[1:]
    else:
        D_e = (D_c + beta * table.shear_rate)[::-1] / D0  # constant on each interval
        left = right = D_e
    as_tuple = lambda x: tuple(float(v) for v in np.asarray(x, dtype=float))  # noqa: E731 (hashable)
    return TableShape(as_tuple(s_nodes), as_tuple(w_nodes), as_tuple(left), as_tuple(right))


def table_shapes(columns, rows, D0):
    """One :class:`TableShape` per table row (same order as ``np.flatnonzero(rows)``)."""
    col = columns.numeric
    shapes = []
    for i in np.flatnonzero(rows):
        name = columns.diffusivity[i]
        if name == "table":
            shapes.append(table_shape(columns.table, name, D0[i]))
        else:
            mask = np.zeros(rows.shape, dtype=bool)
            mask[i] = True
            D_c, beta = _affine(name, col, mask)
            shapes.append(table_shape(columns.table, name, D0[i], float(D_c[0]), float(beta[0])))
    return shapes


@lru_cache(maxsize=1024)
def _table_rate(shape: TableShape) -> mixing.MixingRate:
    return mixing.table_mixing(np.array(shape.s_nodes), np.array(shape.Dt_left), np.array(shape.Dt_right))


# ------------------------------------------------------------------------ mixing time
def mixing_rates(out, columns, good, h):
    """``mu_1`` (units of D0/h^2) for every good row, 0.0 where no finite mixing time exists."""
    n = len(columns)
    mu = np.full(n, np.nan)
    power = good & (columns.profile != "table")
    if power.any():
        alpha, c, b = power_shapes(columns, power, h, out["v_mean"])
        mu[power] = mixing.mixing_rates(alpha, c, b)
    on_table = good & (columns.profile == "table")
    if on_table.any():
        mu[on_table] = [_table_rate(shape).mu for shape in table_shapes(columns, on_table, out["D0"])]
    return mu


# ----------------------------------------------------------------------------- moments
@lru_cache(maxsize=256)
def power_moment_model(alpha: float, c: float, b: float, release_s, size: int) -> moment_method.MomentModel:
    """The moment hierarchy for a power-family shape (cached)."""
    spectrum = mixing.power_family_spectrum(alpha, c, b, size, k=mixing.moment_map_exponent(alpha, c))
    w = 1.0 / alpha - (1.0 + alpha) / alpha * np.power(spectrum.s, alpha)
    return moment_method.MomentModel.from_spectrum(spectrum, w, release_s)


@lru_cache(maxsize=256)
def table_moment_model(shape: TableShape, release_s, degree: int) -> moment_method.MomentModel:
    spectrum = mixing.table_spectrum(np.array(shape.s_nodes), np.array(shape.Dt_left), np.array(shape.Dt_right),
                                     degree)
    w = np.interp(spectrum.s, shape.s_nodes, shape.w_nodes)
    return moment_method.MomentModel.from_spectrum(spectrum, w, release_s)


def moment_models(shape, release_s):
    """The (coarse, fine) pair of moment models for a shape: tuple ``(alpha, c, b)`` or a
    :class:`TableShape`; ``release_s`` None (uniform) or s0 in [0, 1]."""
    kind = "uniform" if release_s is None else "point"
    if isinstance(shape, TableShape):
        return tuple(table_moment_model(shape, release_s, p) for p in MOMENT_TABLE_DEGREES[kind])
    return tuple(power_moment_model(*shape, release_s, N) for N in MOMENT_SIZES[kind])


def runout_moments(out, columns, rows, h, release_z):
    """Fill ``sigma_moments``, ``skewness``, ``mean_shift_moments``, ``sigma_ratio`` and
    ``moment_error`` for the rows (mask) that have a runout and a finite mixing time."""
    table_rows = rows & (columns.profile == "table")
    power_rows = rows & ~table_rows
    shapes = {}
    if power_rows.any():
        alpha, c, b = power_shapes(columns, power_rows, h, out["v_mean"])
        for i, key in zip(np.flatnonzero(power_rows), zip(alpha.tolist(), c.tolist(), b.tolist())):
            shapes[i] = key
    if table_rows.any():
        for i, shape in zip(np.flatnonzero(table_rows), table_shapes(columns, table_rows, out["D0"])):
            shapes[i] = shape
    groups: dict = {}
    for i, shape in shapes.items():
        z0 = release_z[i]
        s0 = None if np.isnan(z0) else float(min(max(1.0 - z0 / h[i], 0.0), 1.0))
        groups.setdefault((shape, s0), []).append(i)
    for (shape, s0), index in groups.items():
        index = np.array(index)
        coarse, fine = moment_models(shape, s0)
        D0, v = out["D0"][index], out["v_mean"][index]
        tau = out["t_advection"][index] * D0 / h[index] ** 2
        Pe = v * h[index] / D0
        variance = fine.variance(tau, Pe)
        rough = coarse.variance(tau, Pe)
        sigma = h[index] * np.sqrt(variance)
        out["sigma_moments"][index] = sigma
        out["moment_error"][index] = np.abs(np.sqrt(rough / variance) - 1.0)
        for j, i in enumerate(index):
            M1, var_t, third = fine.central_moments(tau[j:j + 1], Pe[j])
            out["skewness"][i] = float(third[0] / var_t[0] ** 1.5)
            if s0 is not None:  # a uniform release stays centred on v_mean t
                out["mean_shift_moments"][i] = float(h[i] * M1[0])
    out["sigma_ratio"][rows] = out["sigma_moments"][rows] / out["sigma_runout"][rows]


# ------------------------------------------------------------------------------ verify
#: Defaults of the particle check, in units of the mixing time t_mix: burn-in before the
#: dispersivity is measured (e^-6 of the initial depth profile left), the shorter of the two
#: lags (the longer is twice it), and the measured window after the burn-in.
VERIFY_BURN_IN = 6.0
VERIFY_LAG = 6.0
VERIFY_WINDOW = 36.0
#: Default time steps per mixing time and work budgets (particle steps; about 10-15 s on the
#: project's two cores under load), for depth steps exact in law (Savage–Dai, constant D) and
#: for Euler steps (Hwang–Hogg, tables). Measured biases at these steps (benchmarks/bench_verify.py,
#: several seeds): below 0.5 % of 𝒟, inside the statistical intervals of about 1-2 %.
VERIFY_STEPS_PER_MIX = {"exact": 25.0, "euler": 100.0}
VERIFY_BUDGET = {"exact": 1.2e8, "euler": 6.0e7}
#: The range of the default particle number.
VERIFY_PARTICLES = (4096, 40960)


@dataclass(frozen=True)
class VerifyReport:
    """What ``granudisp verify`` measured, beside the engine's numbers (SI units)."""

    scenario: str
    particles: int
    seed: int
    time_step: float  # s
    steps: int
    scheme: str
    D_eff: float  # engine
    D_measured: object  # particles.Estimate, m^2/s
    sigma_moments: float | None  # m, engine (moments) at the runout
    sigma_taylor: float | None
    sigma_measured: object  # particles.Estimate or None
    skewness_moments: float | None
    skewness_measured: object
    t_mix: float
    t_advection: float | None
    regime: str
    seconds: float = 0.0


def tracer_model_for(scene, result):
    """The particle model of a scene (power family or table), in the units of its D0."""
    from .physics import particles
    from .pipeline import SceneColumns

    columns = SceneColumns.from_scenes([scene])
    good = np.array([True])
    if scene.profile == "table":
        shape = table_shapes(columns, good, np.array([result.D0]))[0]
        Dt = np.concatenate([[shape.Dt_left[0]], shape.Dt_right]) if scene.diffusivity == "table" else None
        if Dt is None:
            raise NotImplementedError("verify supports a table profile with a measured D column (model = 'table')")
        return particles.TracerModel.table(shape.s_nodes, shape.w_nodes, Dt), shape
    h = np.array([result.h])
    alpha, c, b = power_shapes(columns, good, h, np.array([result.v_mean]))
    key = (float(alpha[0]), float(c[0]), float(b[0]))
    return particles.TracerModel.power_family(*key), key


def verify(scene, n_particles: int | None = None, seed: int = 20140601, time_step: float | None = None,
           threads: int = 2, progress=None, on_start=None) -> VerifyReport:
    """Track tracer particles through the scene and measure 𝒟 and the spread at the runout.

    ``time_step`` in seconds (default :data:`VERIFY_STEPS_PER_MIX`: t_mix/25 where the depth
    steps are exact in law, t_mix/100 otherwise); ``n_particles`` default: as many as fit
    :data:`VERIFY_BUDGET` particle steps, within :data:`VERIFY_PARTICLES`. ``on_start(total_work)`` and ``progress(work_done)`` drive a
    progress bar. Raises :class:`~granudisp.pipeline.EstimateError` where there is nothing to
    verify (no finite mixing time, infinite 𝒟).
    """
    import time

    from .physics import particles
    from .pipeline import EstimateError, estimate

    result = estimate(scene)
    if result.t_mix is None:
        raise EstimateError("no finite mixing time: the tracers never mix over the depth, there is no 𝒟 to measure")
    model, shape = tracer_model_for(scene, result)
    h, D0 = result.h, result.D0
    T = h * h / D0  # the time unit
    Pe = result.v_mean * h / D0
    t_mix = result.t_mix / T  # dimensionless
    kind = "exact" if model.exact_depth else "euler"
    dtau = (time_step / T) if time_step else t_mix / VERIFY_STEPS_PER_MIX[kind]
    lag = VERIFY_LAG * t_mix
    start = VERIFY_BURN_IN * t_mix
    end = start + VERIFY_WINDOW * t_mix
    spacing = lag / 6.0
    grid = start + spacing * np.arange(int(round((end - start) / spacing)) + 1)
    tau_adv = None if result.t_advection is None else result.t_advection / T
    records = np.unique(np.concatenate([grid, [tau_adv] if tau_adv else []]))
    early = dtau if tau_adv is None else min(dtau, tau_adv / 50.0)  # at least 50 steps to an early runout
    n_steps = particles.time_grid(records, dtau, tau_adv or 0.0, early)[0].size - 1
    if n_particles is None:
        n_particles = int(np.clip(VERIFY_BUDGET[kind] / n_steps, *VERIFY_PARTICLES))
        n_particles = particles.CHUNK * max(1, round(n_particles / particles.CHUNK))
    release_s = None if scene.release_z is None else min(max(1.0 - scene.release_z / h, 0.0), 1.0)
    if on_start is not None:
        on_start(n_particles * n_steps)
    began = time.perf_counter()
    X, times = particles.track(model, Pe, n_particles, records, dtau, seed, release_s, threads, progress,
                               fine_until=tau_adv or 0.0, fine_step=early)
    seconds = time.perf_counter() - began

    uniform_grid = np.isin(times, grid)
    D_hat = particles.dispersivity(X[:, uniform_grid], times[uniform_grid], start, lag)
    D_measured = particles.Estimate(D0 * D_hat.value, D0 * D_hat.low, D0 * D_hat.high, D0 * D_hat.batches)
    sigma_measured = skew_measured = None
    if tau_adv is not None:
        column = int(np.flatnonzero(np.isclose(times, tau_adv, rtol=1e-12, atol=0.0))[0])
        sigma_x, skew_measured = particles.spread(X[:, column])
        sigma_measured = particles.Estimate(h * sigma_x.value, h * sigma_x.low, h * sigma_x.high, h * sigma_x.batches)
    return VerifyReport(
        scenario=scene.name, particles=n_particles, seed=seed, time_step=dtau * T, steps=n_steps,
        scheme={"bessel": "exact squared-Bessel depth steps", "lamperti": "Lamperti depth steps, " + (
            "exact (no drift)" if model.exact_depth else "Euler with exact Bessel ends")}[model.kind],
        D_eff=result.D_eff, D_measured=D_measured, sigma_moments=result.sigma_moments,
        sigma_taylor=result.sigma_runout, sigma_measured=sigma_measured, skewness_moments=result.skewness,
        skewness_measured=skew_measured, t_mix=result.t_mix, t_advection=result.t_advection,
        regime=result.regime, seconds=seconds,
    )
