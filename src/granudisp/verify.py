"""``granudisp verify``: an independent check of a scene by tracking tracer particles.

The particles follow a stochastic form of the advection-diffusion equation (paper Eq. 1) in the
scene's layer (:func:`~granudisp.transverse.tracer_model`), and their spread measures the
effective dispersivity and the width at the runout, each with a 95 % interval, beside the
engine's numbers (:func:`~granudisp.pipeline.estimate`).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from .defaults import VERIFY_SEED, VERIFY_THREADS
from .model import EstimateError
from .pipeline import estimate
from .transverse import TracerUnsupported, release_s, tracer_model

__all__ = ["VerifyReport", "TrackingPlan", "tracking_plan", "verify", "TracerUnsupported"]

#: Defaults of the particle check, in units of the mixing time t_mix: burn-in before the
#: dispersivity is measured (e^-6 of the initial depth profile left), the shorter of the two
#: lags (the longer is twice it), and the measured window after the burn-in.
VERIFY_BURN_IN = 6.0
VERIFY_LAG = 6.0
VERIFY_WINDOW = 36.0
#: Default time steps per mixing time and work budgets (particle steps; about 10-15 s on the
#: project's two cores under load), for depth steps exact in law (Savage–Dai, constant D) and
#: for Euler steps (Hwang–Hogg, tables). Measured biases at these steps (benchmarks/bench_finite_time.py --seeds,
#: several seeds): below 0.5 % of 𝒟, inside the statistical intervals of about 1-2 %.
VERIFY_STEPS_PER_MIX = {"exact": 25.0, "euler": 100.0}
VERIFY_BUDGET = {"exact": 1.2e8, "euler": 6.0e7}
#: The range of the default particle number.
VERIFY_PARTICLES = (4096, 40960)
#: The most time steps a check takes: 1e7 steps hold 80 MB of step times and, with the fewest
#: particles the command allows (200), 2e9 particle steps, some minutes of tracking; a time step
#: that needs more is a mistake (a unit off by orders of magnitude), refused before any array is made.
VERIFY_MAX_STEPS = 10_000_000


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


@dataclass(frozen=True)
class TrackingPlan:
    """The times and sizes of one particle check, dimensionless (time unit ``T = h^2/D0``)."""

    T: float  # s, the time unit
    Pe: float  # v_mean h / D0
    kind: str  # "exact" (depth steps exact in law) or "euler"
    dtau: float  # time step
    start: float  # end of the burn-in: first time of the measured window
    lag: float  # the shorter of the two lags of the dispersivity estimate
    grid: np.ndarray  # the measured window's evenly spaced record times
    tau_adv: float | None  # the runout time, when the scene has a length
    records: np.ndarray  # every recorded time (grid and runout)
    early: float  # the finer step up to an early runout
    n_steps: int
    n_particles: int


def tracking_plan(result, exact_depth: bool, n_particles: int | None = None,
                  time_step: float | None = None) -> TrackingPlan:
    """Time step, record times and particle number for the engine's ``result`` of a scene.

    The window is :data:`VERIFY_BURN_IN` mixing times of burn-in, then :data:`VERIFY_WINDOW`
    mixing times recorded every ``VERIFY_LAG / 6`` mixing times, plus the runout time; the
    step is ``t_mix / VERIFY_STEPS_PER_MIX`` (or ``time_step`` seconds) and at least 50 steps
    reach an early runout; the default particle number fills :data:`VERIFY_BUDGET`, rounded
    to whole chunks, within :data:`VERIFY_PARTICLES`.
    """
    from .physics import particles

    h, D0 = result.h, result.D0
    T = h * h / D0
    t_mix = result.t_mix / T
    kind = "exact" if exact_depth else "euler"
    dtau = (time_step / T) if time_step else t_mix / VERIFY_STEPS_PER_MIX[kind]
    lag = VERIFY_LAG * t_mix
    start = VERIFY_BURN_IN * t_mix
    end = start + VERIFY_WINDOW * t_mix
    spacing = lag / 6.0
    grid = start + spacing * np.arange(int(round((end - start) / spacing)) + 1)
    tau_adv = None if result.t_advection is None else result.t_advection / T
    records = np.unique(np.concatenate([grid, [tau_adv] if tau_adv else []]))
    early = dtau if tau_adv is None else min(dtau, tau_adv / 50.0)  # at least 50 steps to an early runout
    n_steps = particles.step_count(records, dtau, tau_adv or 0.0, early)
    if time_step and dtau > spacing:  # the window's records would fall between steps: no 𝒟 to measure
        raise EstimateError(f"--time-step {time_step:.4g} s is too large to measure 𝒟: the window's records are "
                            f"{spacing * T:.2g} s apart (expected a time step of at most that; the default is "
                            f"{t_mix * T / VERIFY_STEPS_PER_MIX[kind]:.2g} s)")
    if time_step and not n_steps <= VERIFY_MAX_STEPS:
        raise EstimateError(f"--time-step {time_step:.4g} s is too small for the run: it would take {n_steps:.3g} "
                            f"steps (expected at most {VERIFY_MAX_STEPS:.0e} steps: a time step of at least about "
                            f"{records[-1] * T / VERIFY_MAX_STEPS:.2g} s)")
    n_steps = int(n_steps)
    if n_particles is None:
        n_particles = int(np.clip(VERIFY_BUDGET[kind] / n_steps, *VERIFY_PARTICLES))
        n_particles = particles.CHUNK * max(1, round(n_particles / particles.CHUNK))
    return TrackingPlan(T, result.v_mean * h / D0, kind, dtau, start, lag, grid, tau_adv, records, early, n_steps,
                        n_particles)


def verify(scene, n_particles: int | None = None, seed: int = VERIFY_SEED, time_step: float | None = None,
           threads: int = VERIFY_THREADS, progress=None, on_start=None) -> VerifyReport:
    """Track tracer particles through the scene and measure 𝒟 and the spread at the runout.

    ``time_step`` in seconds (default :data:`VERIFY_STEPS_PER_MIX`: t_mix/25 where the depth
    steps are exact in law, t_mix/100 otherwise); ``n_particles`` default: as many as fit
    :data:`VERIFY_BUDGET` particle steps, within :data:`VERIFY_PARTICLES` (see
    :func:`tracking_plan`). ``on_start(total_work)`` and ``progress(work_done)`` drive a
    progress bar. Raises :class:`~granudisp.model.EstimateError` where there is nothing to
    verify (no finite mixing time, infinite 𝒟).
    """
    import time

    from .physics import particles

    result = estimate(scene, distribution=False)  # the check compares D_eff, sigma and skewness
    if result.t_mix is None:
        raise EstimateError("no finite mixing time: the tracers never mix over the depth, there is no 𝒟 to measure")
    try:
        model, _ = tracer_model(scene, result)
    except ValueError as error:  # Savage–Dai at alpha = 3 exactly has a mixing time, but no exact stepping
        raise EstimateError(f"the particle check cannot track this scene: {error}") from None
    plan = tracking_plan(result, model.exact_depth, n_particles, time_step)
    if on_start is not None:
        on_start(plan.n_particles * plan.n_steps)
    began = time.perf_counter()
    # where D^2 is not integrable over the depth the full displacements' batch intervals are not
    # honest; the advective part alone is bounded, and 𝒟 is measured from it (split_dispersivity)
    split = bool(model.interval_caveat)
    tracked = particles.track(model, plan.Pe, plan.n_particles, plan.records, plan.dtau, seed,
                              release_s(scene.release_z, result.h), threads, progress,
                              fine_until=plan.tau_adv or 0.0, fine_step=plan.early, shear_part=split)
    seconds = time.perf_counter() - began
    X, times = tracked[0], tracked[1]
    D_measured, sigma_measured, skew_measured = _measured(plan, X, times, result.h, result.D0, model,
                                                          tracked[2] if split else None)
    if time_step and not np.isfinite(D_measured.value):  # measured: bed release, t_mix 6.2 s, 4 s steps
        raise EstimateError(f"--time-step {time_step:.4g} s is too large to measure 𝒟 (the tracked displacements "
                            f"are not finite): expected a time step well below t_mix = {result.t_mix:.3g} s (the "
                            f"default is {result.t_mix / VERIFY_STEPS_PER_MIX[plan.kind]:.2g} s)")
    return VerifyReport(
        scenario=scene.name, particles=plan.n_particles, seed=seed, time_step=plan.dtau * plan.T, steps=plan.n_steps,
        scheme={"bessel": "exact squared-Bessel depth steps", "lamperti": "Lamperti depth steps, " + (
            "exact (no drift)" if model.exact_depth else "Euler with exact Bessel ends")}[model.kind],
        D_eff=result.D_eff, D_measured=D_measured, sigma_moments=result.sigma_moments,
        sigma_taylor=result.sigma_runout, sigma_measured=sigma_measured, skewness_moments=result.skewness,
        skewness_measured=skew_measured, t_mix=result.t_mix, t_advection=result.t_advection,
        regime=result.regime, seconds=seconds,
    )


def _measured(plan: TrackingPlan, X, times, h: float, D0: float, model, X_shear=None):
    """𝒟 [m^2/s] from the measured window, and the width [m] and skewness at the runout (None
    without one), each a :class:`~granudisp.physics.particles.Estimate` with its interval and the
    model's caveat; with ``X_shear`` (the advective part alone) 𝒟 is its split form
    (:func:`~granudisp.physics.particles.split_dispersivity`), whose interval is honest there."""
    from .physics import particles

    uniform_grid = np.isin(times, plan.grid)
    if X_shear is None:
        D_hat = particles.dispersivity(X[:, uniform_grid], times[uniform_grid], plan.start, plan.lag, model)
    else:
        D_hat = particles.split_dispersivity(X_shear[:, uniform_grid], times[uniform_grid], plan.start, plan.lag,
                                             model)
    D_measured = D_hat.scaled(D0)
    if plan.tau_adv is None:
        return D_measured, None, None
    column = int(np.flatnonzero(np.isclose(times, plan.tau_adv, rtol=1e-12, atol=0.0))[0])
    sigma_x, skew_measured = particles.spread(X[:, column], model)
    return D_measured, sigma_x.scaled(h), skew_measured
