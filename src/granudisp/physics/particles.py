"""Lagrangian tracer particles: an independent check of 𝒟 and of the spread at the runout.

Each tracer moves by the stochastic form of paper Eq. (1) (Itô), in the frame moving with the
mean speed::

    dx = v'(z) dt + sqrt(2 D(z)) dW_x,        dz = D'(z) dt + sqrt(2 D(z)) dW_z,

reflected at the bed and the surface. The drift ``D'`` is what keeps a well-mixed tracer well
mixed; a random walk without it gathers particles where D is small (the surface, for
Savage–Dai). Dimensionless as in :mod:`~granudisp.physics.moments`: ``s = 1 - z/h``,
``tau = t D0/h^2``, ``X = x/h``, so ``dX = Pe w(s) dtau + sqrt(2 Dt) dW`` and ``ds`` has the
generator ``d/ds(Dt d/ds)``.

The depth coordinate is moved in the Lamperti variable ``rho = int_0^s ds'/sqrt(2 Dt)``, where
the noise is additive: ``drho = b(rho) dtau + dW`` with ``b = Dt'(s)/(2 sqrt(2 Dt))``.

* Savage–Dai on the power family, ``Dt = s^(alpha-1)`` (alpha < 3): rho is exactly a Bessel
  process of dimension ``delta = 2/(3 - alpha)``, with the surface at rho = 0 (hit and left
  again for delta < 2) and the bed at ``rho_b = 1/(q sqrt 2)``, ``q = (3 - alpha)/2``. Its
  square has an exact transition law, a scaled noncentral chi-square with delta degrees of
  freedom, so the surface, where D vanishes, is stepped exactly whatever the time step; the
  bed, where D is regular, reflects by :func:`reflect` (exact for a Brownian motion with
  constant drift; folding the step back instead leaves a bias of order drift * sqrt(dtau)).
* Any other shape (Hwang–Hogg, constant D, tables): ``rho(s)`` and the drift are tabulated. Where D
  vanishes at an end like ``s^m`` the drift has a Bessel part ``(delta - 1)/(2 rho)``, taken
  drift-implicitly (``rho' = (a + sqrt(a^2 + 2 (delta - 1) dtau))/2``, which stays positive:
  Alfonsi 2005); the bounded rest is taken explicitly (Euler–Maruyama, the drift step capped at
  three noise widths where D' is singular but integrable) and the ends reflect
  (:func:`reflect`). For constant D this is a reflected Gaussian walk, exact up to double
  reflections.
* Along the flow: ``X += Pe (w(s_n) + w(s_(n+1)))/2 dtau + sqrt((Dt_n + Dt_(n+1)) dtau) xi``
  (trapezoid: second order in dtau for the shear part).

Intervals: 95 % from independent batches of particles (Student's t). Where D^2 is not
integrable over the depth (D ~ s^(alpha-1), alpha <= 1/2) the squared increments have infinite
variance and these intervals are not guaranteed (:attr:`TracerModel.interval_caveat`, set on the
estimates); :func:`split_dispersivity` then gives 𝒟 with honest intervals (the axial part
exactly, the bounded shear part from the particles).

Vectorised over particles; chunks of particles have their own seeds spawned from one
``numpy.random.SeedSequence``, so a run is reproducible for a given seed whatever the number of
threads (two by default; numpy releases the GIL in the heavy array work).
"""

from __future__ import annotations

import math
from concurrent.futures import ThreadPoolExecutor
from dataclasses import dataclass, replace

import numpy as np

from .moments import speed_deviation
from .quadrature import gauss_legendre_01

#: Batches of particles for the confidence intervals (independent groups).
BATCHES = 20
#: Particles per independently seeded chunk (the unit of work of a thread).
CHUNK = 4096
#: The skewness's batch interval needs its third moment spread over many tracers. Where the
#: farthest TAIL_FRACTION of them carry more than TAIL_SHARE of ``sum |x - mean|^3``, it is not
#: judged. The share is itself measured on the sample, so the samples judged are those whose tail
#: happened to come out light, and there the interval is too narrow: the threshold must keep heavy
#: tails out almost always. Coverage of the nominal 95 % interval among the samples judged
#: (20 batches; fraction judged in brackets; 200 repeats at 40960 draws, 400 at 4096):
#:   40960: normal 0.96 (1.00), exponential 0.93 (1.00), gamma(0.5) 0.94 (0.99), lognormal(0.5)
#:          0.91 (0.99); gamma(0.1), lognormal(0.75), lognormal(1), Weibull(0.5): judged 0-1 %;
#:   4096:  normal 0.95 (1.00), exponential 0.88 (0.97), gamma(0.5) 0.83 (0.78), lognormal(0.5)
#:          0.85 (0.93), lognormal(0.75) 0.08 (0.28), gamma(0.1) 0.00 (0.02), lognormal(1) and
#:          Weibull(0.5) judged 1 %.
#: So with fewer particles a moderately heavy tail still passes with an interval that is too
#: narrow (the README says so). 0.4 had judged lognormal(1) at 4096 29 % of the time with coverage
#: 0; 0.2 left gamma(0.5) unjudged half the time. A surface release on Savage–Dai alpha = 2.5
#: before mixing (lag ~ t^6, a stretched-exponential tail): 0.95 in the farthest 41 of 40960,
#: skewness -10.7 [-13.1, -8.4] where an independent finite-volume solve gives -26.6.
TAIL_FRACTION = 1e-3
TAIL_SHARE = 0.25


# ------------------------------------------------------------------------------ models
@dataclass(frozen=True)
class TracerModel:
    """Dimensionless tracer dynamics in one layer: the speed deviation ``w(s)``, the
    diffusivity shape ``Dt(s)``, and how the depth coordinate is stepped."""

    kind: str  # "bessel" or "lamperti"
    w: object  # callable s -> w
    Dt: object  # callable s -> D/D0
    alpha: float = float("nan")  # bessel
    rho_grid: np.ndarray | None = None  # lamperti: rho at s_grid, increasing
    s_grid: np.ndarray | None = None  # lamperti: the grid in s
    drift_grid: np.ndarray | None = None  # lamperti: the regular part of the drift at rho_grid
    beta_surface: float = 0.0  # delta - 1 of the Bessel part at the surface (0: regular end)
    beta_bed: float = 0.0
    #: ``int_0^1 Dt ds`` and ``int_0^1 Dt^2 ds`` (inf where it diverges) over the layer.
    mean_Dt: float = float("nan")
    mean_square_Dt: float = float("nan")

    @property
    def interval_caveat(self) -> str:
        """Why the batch intervals of this model's estimates may not be honest ("" if none known).

        Each step adds ``sqrt((Dt_n + Dt_(n+1)) dtau) xi`` to X; over a well-mixed layer the
        variance of its square involves the mean of Dt^2, infinite when D diverges at the surface
        like ``s^(alpha-1)`` with alpha <= 1/2 (Savage–Dai, Hwang–Hogg on a convex profile). The
        batch means of squared displacements then have no finite variance (a heavy tail), and
        Student's t intervals from 20 batches rest on nothing. Measured with verify's settings
        (lags 6 t_mix, window 36 t_mix, t_mix/25 steps, 4096 particles, Pe = 10, 40 seeds): the
        exact 𝒟 inside the nominal 95 % interval 39/40 times at alpha = 0.3, 37/40 at 0.5, and
        39/40 at alpha = 1.5 (control), all within the binomial error (±3.4 points); but at 0.3
        the scatter between seeds is 1.2x what the intervals imply, the mark of the heavy tail.
        So the intervals are not guaranteed there; :func:`split_dispersivity`'s are (same
        coverage, 38/40 and 37/40, and 2.7x and 1.8x narrower at alpha = 0.3 and 0.5).
        """
        if math.isinf(self.mean_square_Dt):
            return ("D diverges at the free surface too fast for its square to be integrable (D ~ s^(alpha-1), "
                    "alpha <= 1/2): the particle increments have infinite variance, so the 95 % batch intervals "
                    "are not guaranteed (measured coverage 37-39 in 40 at alpha 0.3-0.5, but with a heavy tail)")
        return ""

    # ------------------------------------------------------------------ constructors
    @classmethod
    def power_family(cls, alpha: float, c: float, b: float) -> "TracerModel":
        """Power-family profile with ``D/D0 = c + b s^(alpha-1)`` (exact Bessel stepping for
        Savage–Dai, c = 0, alpha < 3)."""
        alpha, c, b = float(alpha), float(c), float(b)

        def w(s):
            return speed_deviation(alpha, s)

        if c == 0.0:
            if not alpha < 3.0:
                # (beyond 3 there is no mixing time; at 3 exactly there is one, but not the stepping)
                raise ValueError(f"Savage–Dai's exact depth stepping needs alpha < 3 (here {alpha:g}: D vanishes "
                                 "at the free surface as s^2 or faster)")

            def Dt(s):
                with np.errstate(divide="ignore"):
                    return b * np.power(s, alpha - 1.0)

            return cls("bessel", w, Dt, alpha=alpha, mean_Dt=b / alpha, mean_square_Dt=_mean_square(alpha, 0.0, b))

        def Dt(s):
            with np.errstate(divide="ignore"):
                return c + b * np.power(s, alpha - 1.0)

        def dDt(s):
            with np.errstate(divide="ignore", invalid="ignore"):
                return b * (alpha - 1.0) * np.power(s, alpha - 2.0)

        m_surface = min(alpha - 1.0, 0.0) if b > 0.0 else 0.0  # D ~ s^m at the surface
        model = cls._lamperti(w, Dt, dDt, m_surface, 0.0)
        return _with_means(model, c + b / alpha, _mean_square(alpha, c, b))

    @classmethod
    def floored(cls, alpha: float, phi: float) -> "TracerModel":
        """Savage–Dai with a floor on the power family: ``D/D0 = max(s^(alpha-1), phi)`` (Fan et
        al. 2015). D stays positive at the surface for alpha > 1 (the floor), so the depth steps
        are the Lamperti scheme with regular ends and a grid node at the kink s*, where the drift
        ``dDt/ds`` jumps (to 0 on the floor's side)."""
        alpha, phi = float(alpha), float(phi)
        s_star = phi ** (1.0 / (alpha - 1.0)) if alpha != 1.0 else (0.0 if phi <= 1.0 else 1.0)
        shear_side = (lambda s: s > s_star) if alpha > 1.0 else (lambda s: s < s_star)  # noqa: E731

        def w(s):
            return speed_deviation(alpha, s)

        def Dt(s):
            with np.errstate(divide="ignore"):
                return np.maximum(np.power(s, alpha - 1.0), phi)

        def dDt(s):
            with np.errstate(divide="ignore", invalid="ignore"):
                return np.where(shear_side(s), (alpha - 1.0) * np.power(s, alpha - 2.0), 0.0)

        m_surface = min(alpha - 1.0, 0.0)  # D ~ s^m at the surface (diverging for alpha < 1)
        breaks = [s_star] if 0.0 < s_star < 1.0 else None
        model = cls._lamperti(w, Dt, dDt, m_surface, 0.0, breaks=breaks)
        return _with_means(model, *_floored_means(alpha, phi, min(max(s_star, 0.0), 1.0)))

    @classmethod
    def table(cls, s_nodes, w_nodes, Dt_nodes) -> "TracerModel":
        """Piecewise-linear ``w`` and ``Dt`` on table nodes ``s_nodes`` (increasing from 0 to 1).
        D may vanish at the surface or the bed (linearly: a Bessel part of dimension 2)."""
        s_nodes = np.asarray(s_nodes, dtype=float)
        w_nodes = np.asarray(w_nodes, dtype=float)
        Dt_nodes = np.asarray(Dt_nodes, dtype=float)
        slopes = np.diff(Dt_nodes) / np.diff(s_nodes)

        def w(s):
            return np.interp(s, s_nodes, w_nodes)

        def Dt(s):
            return np.interp(s, s_nodes, Dt_nodes)

        def dDt(s):
            i = np.clip(np.searchsorted(s_nodes, s, side="right") - 1, 0, slopes.size - 1)
            return slopes[i]

        m_surface = 1.0 if Dt_nodes[0] == 0.0 else 0.0
        m_bed = 1.0 if Dt_nodes[-1] == 0.0 else 0.0
        model = cls._lamperti(w, Dt, dDt, m_surface, m_bed, breaks=s_nodes)
        # exact for the piecewise-linear Dt: (a^2 + a b + b^2)/3 on each interval
        left, right = Dt_nodes[:-1], Dt_nodes[1:]
        return _with_means(model, float(np.sum(np.diff(s_nodes) * (left + right) / 2.0)),
                           float(np.sum(np.diff(s_nodes) * (left**2 + left * right + right**2) / 3.0)))

    @classmethod
    def _lamperti(cls, w, Dt, dDt, m_surface, m_bed, breaks=None, n_grid: int = 6000):
        # A grid in s, graded towards both ends, through the table's nodes.
        u = np.linspace(0.0, 1.0, n_grid)
        graded = 0.5 * (1.0 - np.cos(np.pi * u))  # Chebyshev-like clustering at 0 and 1
        fine = np.concatenate([10.0 ** np.linspace(-14, -3, 200), 1.0 - 10.0 ** np.linspace(-3, -14, 200)])
        s = np.unique(np.concatenate([graded, fine] + ([np.asarray(breaks)] if breaks is not None else [])))
        s = s[(s >= 0.0) & (s <= 1.0)]
        # rho = int ds / sqrt(2 Dt): Gauss-Legendre on each grid interval (the first and last
        # intervals, where Dt may vanish like s^m, by the exact power-law integral).
        xg, wg = gauss_legendre_01(6)
        a, b = s[:-1], s[1:]
        nodes = a[:, None] + (b - a)[:, None] * xg[None, :]
        increments = (b - a) * np.sum(wg[None, :] / np.sqrt(2.0 * Dt(nodes)), axis=1)
        for end, m in ((0, m_surface), (-1, m_bed)):
            if m > 0.0:
                length = b[end] - a[end]
                tip = b[end] if end == 0 else a[end]
                coefficient = Dt(np.array([tip]))[0] / length**m  # Dt ~ coefficient * distance^m
                increments[end] = length ** (1.0 - m / 2.0) / ((1.0 - m / 2.0) * math.sqrt(2.0 * coefficient))
        rho = np.concatenate([[0.0], np.cumsum(increments)])
        rho_bed = rho[-1]
        beta_s = m_surface / (2.0 - m_surface) if m_surface > 0.0 else 0.0
        beta_b = m_bed / (2.0 - m_bed) if m_bed > 0.0 else 0.0
        with np.errstate(divide="ignore", invalid="ignore"):
            drift = dDt(s) / (2.0 * np.sqrt(2.0 * Dt(s)))
            drift = drift - beta_s / (2.0 * rho) + beta_b / (2.0 * (rho_bed - rho))
        drift[~np.isfinite(drift)] = 0.0
        for array in (rho, s, drift):
            array.setflags(write=False)
        return cls("lamperti", w, Dt, rho_grid=rho, s_grid=s, drift_grid=drift,
                   beta_surface=beta_s, beta_bed=beta_b)

    @property
    def exact_depth(self) -> bool:
        """Whether the depth steps are exact in law whatever the time step (up to the bed's
        reflection): the Bessel process of Savage–Dai, or no drift at all (constant D)."""
        if self.kind == "bessel":
            return True
        return self.beta_surface == 0.0 and self.beta_bed == 0.0 and not np.any(self.drift_grid)

    # ------------------------------------------------------------------- stepping
    def initial(self, n: int, release_s, rng) -> np.ndarray:
        """Depths s of n tracers: uniform over the depth (``release_s`` None) or all at s0."""
        if release_s is None:
            return rng.random(n)
        return np.full(n, float(release_s))

    def step(self, s, dtau: float, rng) -> np.ndarray:
        """Advance the depths s by dtau."""
        if self.kind == "bessel":
            return self._bessel_step(s, dtau, rng)
        return self._lamperti_step(s, dtau, rng)

    def _bessel_step(self, s, dtau, rng):
        q = (3.0 - self.alpha) / 2.0
        delta = 2.0 / (3.0 - self.alpha)
        scale = q * math.sqrt(2.0)
        rho = np.power(s, q) / scale
        bed = 1.0 / scale
        moved = np.sqrt(dtau * rng.noncentral_chisquare(delta, rho * rho / dtau))
        distance = reflect(bed - rho, bed - moved, dtau, rng)
        return np.clip(np.power(scale * (bed - distance), 1.0 / q), 0.0, 1.0)

    def _lamperti_step(self, s, dtau, rng):
        rho = np.interp(s, self.s_grid, self.rho_grid)
        bed = self.rho_grid[-1]
        drift = np.interp(rho, self.rho_grid, self.drift_grid)
        root = math.sqrt(dtau)
        drift = np.clip(drift * dtau, -3.0 * root, 3.0 * root)  # a singular (integrable) drift
        upper = rho <= 0.5 * bed  # the half next to the surface
        # Each half takes the Bessel part of the far end explicitly (bounded there).
        if self.beta_bed > 0.0 or self.beta_surface > 0.0:
            with np.errstate(divide="ignore", invalid="ignore"):
                far = np.where(upper, -self.beta_bed / (2.0 * (bed - rho)), self.beta_surface / (2.0 * rho))
            drift = drift + np.where(np.isfinite(far), far, 0.0) * dtau
        new = np.empty_like(rho)
        # Next to an end where D vanishes like s^m the Bessel part is stepped exactly: the
        # regular drift shifts the start, then a squared-Bessel transition of dimension
        # delta = 1 + beta adds the noise (exact where the regular drift is zero, as on a
        # table's end interval where D is linear). Elsewhere an Euler step and a reflection.
        for side, beta, distance in ((upper, self.beta_surface, rho + drift),
                                     (~upper, self.beta_bed, bed - rho - drift)):
            if not side.any():
                continue
            d = distance[side]
            if beta > 0.0:
                d = np.abs(d)
                d = np.sqrt(dtau * rng.noncentral_chisquare(1.0 + beta, d * d / dtau))
            else:
                start = (rho if side is upper else bed - rho)[side]
                d = reflect(start, d + root * rng.standard_normal(d.size), dtau, rng)
            new[side] = d if side is upper else bed - d
        # the far end of each half: reflect there too (rarely reached in one step)
        rho = np.where(upper, bed - np.abs(bed - new), np.abs(new))
        return np.interp(np.clip(rho, 0.0, bed), self.rho_grid, self.s_grid)


def _mean_square(alpha: float, c: float, b: float) -> float:
    """``int_0^1 (c + b s^(alpha-1))^2 ds``: inf when b > 0 and alpha <= 1/2."""
    if b == 0.0:
        return c * c
    if alpha <= 0.5:
        return math.inf
    return c * c + 2.0 * c * b / alpha + b * b / (2.0 * alpha - 1.0)


def _floored_means(alpha: float, phi: float, s_star: float) -> tuple[float, float]:
    """``int_0^1 Dt ds`` and ``int_0^1 Dt^2 ds`` for ``Dt = max(s^(alpha-1), phi)``, split at s*:
    the floor on [0, s*] for alpha > 1 (on [s*, 1] for alpha < 1), the power law on the rest
    (its square not integrable at the surface for alpha <= 1/2)."""
    def power(k, a, b):  # int_a^b s^k ds
        return math.log(b / a) if k == -1.0 else (b ** (k + 1.0) - a ** (k + 1.0)) / (k + 1.0)

    if alpha > 1.0:
        return (phi * s_star + power(alpha - 1.0, s_star, 1.0) if s_star < 1.0 else phi,
                phi * phi * s_star + power(2.0 * alpha - 2.0, s_star, 1.0) if s_star < 1.0 else phi * phi)
    mean = (1.0 / alpha if s_star >= 1.0 else s_star**alpha / alpha + phi * (1.0 - s_star))
    square = math.inf if alpha <= 0.5 else (s_star ** (2.0 * alpha - 1.0) / (2.0 * alpha - 1.0)
                                             + phi * phi * (1.0 - min(s_star, 1.0)))
    return mean, square


def _with_means(model: TracerModel, mean: float, mean_square: float) -> TracerModel:
    from dataclasses import replace

    return replace(model, mean_Dt=mean, mean_square_Dt=mean_square)


def reflect(start, end, dtau, rng):
    """Distances to a reflecting wall after a step, from the distance at the start and the
    unreflected end (which may be negative): the Skorokhod reflection ``end - min(0, m)`` with
    m the minimum of the Brownian bridge between them, sampled exactly
    (``m = (a + b - sqrt((a - b)^2 - 2 dtau ln U))/2``). Exact for a Brownian motion with a
    constant drift (a bridge does not depend on the drift), where folding ``|end|`` is exact
    only without drift; near a wall the drift of these processes varies little over a step.
    """
    start = np.maximum(start, 0.0)
    minimum = 0.5 * (start + end - np.sqrt((start - end) ** 2 - 2.0 * dtau * np.log1p(-rng.random(end.size))))
    return end - np.minimum(minimum, 0.0)


# ------------------------------------------------------------------------- tracking
def _steps_between(record_times, max_step: float, fine_until: float, fine_step: float | None):
    """The record times with 0 (sorted, unique) and the number of steps between each two of them
    (floats: a mistaken step can ask for more than any array holds) for :func:`time_grid`."""
    times = np.unique(np.concatenate([[0.0], np.asarray(record_times, dtype=float)]))
    ends = times[1:]
    step = np.full(ends.shape, max_step) if fine_step is None else np.where(ends <= fine_until, fine_step, max_step)
    with np.errstate(divide="ignore", over="ignore", invalid="ignore"):
        return times, np.maximum(1.0, np.ceil(np.diff(times) / step - 1e-9))


def step_count(record_times, max_step: float, fine_until: float = 0.0, fine_step: float | None = None) -> float:
    """How many steps :func:`time_grid` makes (its steps' size minus one), without making them."""
    return float(np.sum(_steps_between(record_times, max_step, fine_until, fine_step)[1]))


def time_grid(record_times, max_step: float, fine_until: float = 0.0, fine_step: float | None = None):
    """Step boundaries through every record time with steps no longer than ``max_step``
    (``fine_step`` up to ``fine_until``). Returns ``(steps, records)``, both starting after 0."""
    record_times, counts = _steps_between(record_times, max_step, fine_until, fine_step)
    pieces = []
    for a, b, n in zip(record_times[:-1], record_times[1:], counts):
        n = int(n)
        piece = a + (b - a) * np.arange(1, n + 1) / n
        piece[-1] = b
        pieces.append(piece)
    return np.concatenate([[0.0]] + pieces), record_times[1:]


def track(model: TracerModel, Pe: float, n_particles: int, record_times, max_step: float, seed: int,
          release_s=None, threads: int = 2, progress=None, fine_until: float = 0.0, fine_step=None,
          shear_part: bool = False):
    """Track n_particles tracers and return their positions X (units of h) at ``record_times``.

    Returns ``(X, times)`` with X of shape (n_particles, len(times)); particles are in
    independently seeded chunks of :data:`CHUNK` (reproducible for a seed whatever ``threads``).
    Steps are at most ``max_step`` (``fine_step`` up to ``fine_until``). ``progress``, if given,
    is called with the number of particle steps done since its last call. ``shear_part``: also
    return the advective part of X alone, ``Pe int w dtau`` (same paths), as a third array, for
    :func:`split_dispersivity`.
    """
    steps, records = time_grid(record_times, max_step, fine_until, fine_step)
    record_at = set(np.searchsorted(steps, records).tolist())
    sizes = [min(CHUNK, n_particles - i) for i in range(0, n_particles, CHUNK)]
    seeds = np.random.SeedSequence(seed).spawn(len(sizes))
    out = np.empty((n_particles, records.size))
    out_shear = np.empty((n_particles, records.size)) if shear_part else None
    offsets = np.concatenate([[0], np.cumsum(sizes)])

    def run(chunk: int):
        rng = np.random.Generator(np.random.PCG64(seeds[chunk]))
        n = sizes[chunk]
        s = model.initial(n, release_s, rng)
        X = np.zeros(n)
        X_shear = np.zeros(n)
        w_old, D_old = model.w(s), model.Dt(s)
        column = 0
        for i in range(1, steps.size):
            dtau = steps[i] - steps[i - 1]
            s = model.step(s, dtau, rng)
            w_new, D_new = model.w(s), model.Dt(s)
            if i == 1:
                # a release where D diverges (the surface, alpha < 1): the trapezoid's first end
                # is infinite, while D's integral over the step is finite (the tracer leaves at
                # once); the step's other end stands in for it (was: every position nan)
                D_old = np.where(np.isfinite(D_old), D_old, D_new)
            advance = Pe * 0.5 * (w_old + w_new) * dtau
            X += advance + np.sqrt((D_old + D_new) * dtau) * rng.standard_normal(n)
            if shear_part:
                X_shear += advance
            w_old, D_old = w_new, D_new
            if i in record_at:
                out[offsets[chunk]:offsets[chunk + 1], column] = X
                if shear_part:
                    out_shear[offsets[chunk]:offsets[chunk + 1], column] = X_shear
                column += 1
            if progress is not None and i % 64 == 0:
                progress(64 * n)
        if progress is not None:
            progress(((steps.size - 1) % 64) * n)

    if threads > 1 and len(sizes) > 1:
        with ThreadPoolExecutor(max_workers=threads) as pool:
            list(pool.map(run, range(len(sizes))))
    else:
        for chunk in range(len(sizes)):
            run(chunk)
    if shear_part:
        return out, records, out_shear
    return out, records


# ------------------------------------------------------------------------- estimates
@dataclass(frozen=True)
class Estimate:
    """A measured quantity: the value from all particles and its 95 % confidence interval from
    :data:`BATCHES` independent batches of particles (batch means, Student's t)."""

    value: float
    low: float
    high: float
    batches: np.ndarray
    #: Why the interval may not be honest ("" when no reason is known; see
    #: :attr:`TracerModel.interval_caveat`).
    caveat: str = ""
    #: False where the interval is too unreliable to judge an engine value by (the caveat says why).
    judged: bool = True

    def contains(self, x: float) -> bool:
        return self.low <= x <= self.high

    def scaled(self, factor: float) -> "Estimate":
        """The same estimate in other units (value, interval and batches times ``factor`` > 0)."""
        return Estimate(factor * self.value, factor * self.low, factor * self.high, factor * self.batches,
                        self.caveat, self.judged)


def _batch_interval(per_batch, value, caveat: str = ""):
    per_batch = np.asarray(per_batch, dtype=float)
    from scipy.stats import t as student_t  # lazy: only a particle run pays for it

    quantile = float(student_t.ppf(0.975, per_batch.size - 1))  # 95 % two-sided, batches - 1 dof
    half = quantile * np.std(per_batch, ddof=1) / math.sqrt(per_batch.size)
    return Estimate(float(value), float(value - half), float(value + half), per_batch, caveat)


def _batches(n: int):
    return np.array_split(np.arange(n), BATCHES)


def dispersivity(X, times, start: float, lag: float, model: TracerModel | None = None) -> Estimate:
    """``𝒟/D0`` from the mean squared displacement of the tracers after ``start`` (when they are
    mixed over the depth): with ``m(l)`` the squared increment over a lag l, averaged over
    particles and over all windows in ``[start, end]``, ``𝒟/D0 = (m(2 lag) - m(lag)) / (2 lag)``.

    The difference of two lags removes the constant of the long-time law ``m = 2 𝒟 l + B`` (B
    is the offset of a depth-uniform release); averaging over windows along each trajectory
    uses every particle several times. The windows of one particle are correlated, the particles
    are not, so the interval comes from independent batches of particles. ``model``, if given,
    sets the estimate's :attr:`Estimate.caveat` (:attr:`TracerModel.interval_caveat`).
    """
    times = np.asarray(times, dtype=float)
    first = int(np.searchsorted(times, start - 1e-12 * times[-1]))
    dt = times[1] - times[0]
    k1 = int(round(lag / dt))
    if not np.allclose(np.diff(times[first:]), dt, rtol=1e-9):
        raise ValueError("the record times after start must be evenly spaced")
    if first + 2 * k1 >= times.size:
        raise ValueError("the run is too short for two lags after the start")
    Y = X[:, first:]
    lag = k1 * dt

    def estimate(rows):
        d1 = Y[rows, k1:] - Y[rows, :-k1]
        d2 = Y[rows, 2 * k1:] - Y[rows, :-2 * k1]
        return (np.mean(d2 * d2) - np.mean(d1 * d1)) / (2.0 * lag)

    per_batch = [estimate(rows) for rows in _batches(X.shape[0])]
    return _batch_interval(per_batch, float(np.mean(per_batch)), "" if model is None else model.interval_caveat)


def split_dispersivity(X_shear, times, start: float, lag: float, model: TracerModel) -> Estimate:
    """``𝒟/D0 = mean(Dt) + 𝒟_shear/D0``: the axial diffusion's part exactly, the shear part from
    the mean squared displacement of the advective motion alone (``X_shear`` from
    :func:`track` with ``shear_part=True``), as in :func:`dispersivity`.

    Why: the axial noise ``W_x`` is independent of the depth path, so it adds exactly
    ``2 mean(Dt) l`` to the mean squared displacement over a lag l of a well-mixed tracer (Itô
    isometry, stationary depth distribution uniform in s) and nothing to the cross terms. The
    advective displacement is bounded (``Pe max|w| l``), so its batch means have finite variance
    for every D, and the intervals keep their coverage where :attr:`TracerModel.interval_caveat`
    says the full estimate's do not (D^2 not integrable over the depth). The particles then
    check the shear part (the interesting one) and not ``mean(D)``, which is a plain integral.
    """
    shear = dispersivity(X_shear, times, start, lag)
    base = model.mean_Dt
    return Estimate(base + shear.value, base + shear.low, base + shear.high, base + shear.batches)


def tail_share(x) -> tuple[int, float]:
    """How much of the third moment's weight the farthest tracers carry: ``(k, share)`` with ``k``
    the farthest :data:`TAIL_FRACTION` of the particles (at least one) and ``share`` their part of
    ``sum |x - mean|^3``."""
    weight = np.abs(x - x.mean()) ** 3
    k = max(1, math.ceil(TAIL_FRACTION * x.size))
    total = float(np.sum(weight))
    return k, (float(np.sum(np.partition(weight, weight.size - k)[-k:])) / total if total > 0.0 else 0.0)


def spread(X_at_time, model: TracerModel | None = None) -> tuple[Estimate, Estimate]:
    """Standard deviation and skewness of the tracer positions at one time, with 95 % intervals
    from independent batches (the value itself from all particles); ``model`` as in
    :func:`dispersivity`. Where a few tracers carry the third moment (:func:`tail_share` above
    :data:`TAIL_SHARE`), the skewness is marked not to be judged by (``judged=False``)."""
    x = np.asarray(X_at_time, dtype=float)

    def moments(v):
        c = v - v.mean()
        var = np.mean(c * c)
        return math.sqrt(var), np.mean(c**3) / var**1.5

    sigma, skew = moments(x)
    per = np.array([moments(x[rows]) for rows in _batches(x.size)])
    caveat = "" if model is None else model.interval_caveat
    skewness = _batch_interval(per[:, 1], skew, caveat)
    k, share = tail_share(x)
    if share > TAIL_SHARE:
        skewness = replace(skewness, judged=False, caveat=(
            f"the skewness is set by a few tracers (the farthest {k} of {x.size} carry {share:.0%} of its "
            "weight, sum |x - mean|^3), so its interval is not reliable and it is not judged: a tail this "
            "heavy needs far more particles"))
    return _batch_interval(per[:, 0], sigma, caveat), skewness
