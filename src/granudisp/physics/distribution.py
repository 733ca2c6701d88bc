"""The distribution along the flow at any time, and the residence-time curve at a station.

For a line release ``c(x, z, 0) = delta(x) r(z)`` the full problem (paper Eq. 1 with axial
diffusion) ``c_t + v c_x = d/dz(D c_z) + D c_xx`` with no flux at the bed and the surface is
linear and homogeneous in x. Dimensionless as in :mod:`~granudisp.physics.moments`
(``s = 1 - z/h``, ``tau = t D0/h^2``, ``X = x/h`` in the frame moving with v_mean,
``Pe = v_mean h/D0``, ``w = v/v_mean - 1``, ``Dt = D/D0``), its Fourier transform
``chat(k, s, tau) = int c e^(-ikX) dX`` obeys one depth problem per wavenumber::

    chat_tau = d/ds(Dt chat_s) - (i k Pe w + k^2 Dt) chat,

and in the eigenbasis of the mixing operator (:class:`~granudisp.physics.mixing.Spectrum`,
``phi_0 = 1``), with the matrices of :class:`~granudisp.physics.moments.MomentModel`, the
depth-averaged transform is::

    cbar_hat(k, tau) = e0^T exp(-tau A(k)) g,     A(k) = diag(rates) + i k Pe W + k^2 Dm,

A complex symmetric with eigenvalues of non-negative real part (the physical operator is
accretive). Expanding it in k at k = 0 gives exactly the Aris hierarchy of the moments, so the
distribution and the moments come from the same basis.

Method (chosen by measurement, benchmarks/bench_distribution.py)
----------------------------------------------------------------
*Modal Fourier series* (``method = "modal"``). The support is bounded by the flow: in the moving
frame ``Pe tau w_min <= X <= Pe tau w_max`` plus axial-diffusion tails (9 widths
``sqrt(2 Dt tau)``), and the mass also lies within the mean +- 16 standard deviations (exact Aris
mean and variance), which is the tighter bound once mixing has acted. On the intersection
``[a, a + P]`` the density is a Fourier series with coefficients ``cbar_hat(2 pi j/P)``; each
wavenumber costs one complex eigendecomposition of A(k) (batched, one BLAS thread each, the
stack split over two threads), which then serves every time. J grows through :data:`TERMS`
until the estimated CDF truncation error ``sum_(j > J) |cbar_hat_j|/(pi j)`` (bounded by the
last octave) is below ``tol``, or, where only some positions are wanted (``at``, the pipeline's
x_p05..x_p95), until those have settled (:func:`_settled`: an algebraic fit to their last two
changes). The global bound is set by the sharp fronts (the surface layer where D vanishes, the
kinks of a table's profile) and overstates the error of a position away from them 100-1000
times (measured, scenarios/dem_profile.toml), so the local criterion stops at a half to a
quarter of the terms and states a truer error. Positions are first tried at 32 terms
(:data:`POSITION_TERMS`), the CDF at 48. The CDF is the series integrated term by term,
quantiles come from Newton steps on it (with the exact density, bracketed by bisection), and the
mean, variance and third moment are integrals of the series in closed form (not its derivatives
at k = 0, so the agreement with the Aris moments is a real check of the series). Two numerical
points: modes whose rates exceed 1e3 times every other rate in A(k) are eliminated
adiabatically (the Ritz basis carries rates up to ~1e12, which would put rounding of
eps * 1e12 into every eigenvalue; :data:`SLAVED_ABOVE`), and the eigendecomposition is checked
against ``scipy.linalg.expm`` (tests/test_distribution.py).

Why this: measured, the modal transform with 24-32 functions matches a 56-function basis to
1e-10 for a uniform release down to ``tau mu_1 = 1e-3`` at Pe = 100 (vertical diffusion smooths
the pure-shear singularities fast enough), so a finer z discretisation per wavenumber (not
tried: a 200-point problem would cost ~(200/33)^3 = 200 times more per eigendecomposition) is
not needed there; and one eigendecomposition per k gives every time at once, which the
residence-time curve needs (a Laplace-Talbot inversion, not tried, would need 16-32 solves per
k and per time).

*The slowest branch* (inside ``"modal"``). Once ``tau mu_1 >= 40`` (:data:`BRANCH_FROM`) every
mode but the slowest has decayed below e^-40 of its amplitude, so ``cbar_hat = amp0(k)
exp(-tau lam0(k))``. Both come as power series in k from an exact Rayleigh–Schrödinger
recursion in real arithmetic (:func:`_branch_coefficients`; their Taylor coefficients are the
long-time Aris cumulants to every order), evaluated wherever the series has converged (its
radius is where the branch meets the next, ``k Pe |W|`` or ``k^2 D`` ~ ``mu_1``) and the modal
eigendecompositions beyond. It matters far past mixing: the eigenvalue of a decomposition is
good to ``eps`` times the matrix, and ``tau`` multiplies that (at ``tau mu_1 = 1e9`` the modal
series' variance was 100 times too large); the series' is exact to rounding there (variance to
1e-14 of Aris's, quantiles to 1e-8 sd of Cornish–Fisher's, tests/test_distribution.py), and
costs no eigendecomposition. Where the needed wavenumbers reach its radius (large Pe at
``tau mu_1`` ~ 40-500) the modal terms take over and nothing is gained.

*Short-time kernel* (``method = "shear-kernel"``, uniform release on the power family). Each
tracer stays near its depth; its position is a Gaussian with mean ``Pe (tau w + tau^2/2 (Dt
w')')`` (Ito drift of w along the depth walk) and variance ``2 Dt tau + (2/3) Pe^2 Dt w'^2
tau^3`` (axial diffusion, and shear acting on the depth excursion; both taken over the depths a
tracer samples, :func:`_excursion`, so that they stay bounded where D or w' diverges at the
surface), so cbar is the pure-shear
distribution of ``Pe tau w(s)`` over the release smoothed by these kernels: ``F(X) = int_0^1
Phi((X - m(s))/sigma(s)) ds``, integrated on panels graded about the depth ``s*`` where
``Pe tau w(s*) = X``. It reproduces ``Pe^2 tau^2 <w^2> + 2 <Dt> tau`` but not the tau^3 term of
the exact variance: it ignores the reflection at the walls (its Ito drift integrates to
``[Dt w']`` at the ends instead of 0), an O(tau) effect. Measured against converged series
(:data:`KERNEL_ERROR_FACTOR`): CDF error 0.0 to 35 ``tau mu_1``, and it reports 50 ``tau mu_1``.
Sharp fronts are exact in it, so it gets better as Pe grows, where the series needs most terms.

Which treatment where (``concentration`` chooses; ``Distribution.method`` and ``.error`` say)
Measured in benchmarks/results/distribution.md (percentile errors in units of the patch length
``Pe tau (w_max - w_min)``, against a 48-function basis at tolerance 1e-12):
* uniform release, ``tau mu_1 < 1e-4`` (:data:`KERNEL_BELOW`): the kernel for the whole curve,
  CDF error <= 50 tau mu_1 (for positions, ``at``, the series first, the kernel where better);
* uniform release above: the series. At Pe = 100 it is converged from ``tau mu_1 = 1e-3`` on
  (percentiles to 1e-8 or better, moments to 1e-11); at Pe = 1e4 from ``tau mu_1 ~ 0.3``
  (1e-8 .. 1e-6). Below ``tau mu_1 = 0.3`` (:data:`CHECK_BELOW`) it is always compared with the
  finer check basis, because a too-coarse basis gives coefficients that decay but are wrong
  (Pe = 1e4, ``tau mu_1 = 1e-3``: 6e-3 off with a truncation estimate of 1e-7); where that
  error exceeds 1e-6 and ``tau mu_1 < 0.1`` the kernel replaces the series if its own estimate
  (50 tau mu_1) is smaller. So at large Pe and ``1e-3 < tau mu_1 < 0.1`` the answer is good to
  about 1e-3 .. 1e-1 of the patch, not 1e-6, and ``error`` says so; in the positions mode the
  depth basis is checked at every time (:func:`_checked_positions` before ``tau mu_1 = 40``, on
  the other core while the working series grows, :class:`_CheckAhead`;
  :func:`_moment_gap` after: up to 2e-3 sd off measured for Savage–Dai alpha = 0.5 at
  ``tau mu_1 = 0.3``, 1e-7 still at 10, where this rule checks nothing);
* a release at one height: the series only, on the Jacobi bases, and for positions on the graded
  flux-form basis where their estimate shows (above :data:`REFINE_ABOVE`, or above the warning
  level while the release is still rough, :func:`_rough`): a point is not smooth in any basis,
  and early on the Jacobi ones do not converge on it. Measured against the graded basis of
  degree 16 (bed and surface releases, four shapes, ``tau mu_1 = 1e-5 .. 1e-2``, Pe = 1e2 ..
  1e4, 84 scenes): every estimate at or above the actual error, which is 1e-11 .. 2.7e-5 sd;
  the whole CDF (no ``at``) stays on the Jacobi basis and at Pe = 1e4 fails below ``tau mu_1
  ~ 0.3``, saying so (``error`` of order 1 and more). From ``tau mu_1 = 0.3`` on it is
  converged at both Pe (1e-6 .. 1e-10);
* a release at one height where D diverges at the surface (power family, alpha < 1): the
  flux-form finite-element basis (:func:`_singular_point_layer`) instead of the Jacobi one,
  whose series' variance was off by 1e-2 to 1e19 there; variances to 1e-5 of the moments'
  graded mesh or better;
* Savage–Dai with alpha >~ 2: the surface front stays sharp (D vanishes there faster than the
  shear mixes it away), the series needs the full 1024 terms and reports 1e-5 .. 1e-4 until
  ``tau mu_1 ~ 10``;
* positions (``at``) on the power family whose estimate is above 1e-4 sd with these bases are
  found again on bases twice as fine (:data:`REFINED_SIZES`), which is what most of the cases
  above need (the numbers above are those of the default bases; the refined ones are in
  benchmarks/results/distribution.md, section 1). A table refines to degrees 5/6 from 3/4
  (:data:`TABLE_REFINED_DEGREES`), from the warning level on (:data:`TABLE_REFINE_ABOVE`:
  measured on scenarios/dem_profile.toml, 5/6 bring the positions from 7e-7 to 1e-9 sd for 2.8
  times the time), and the floored basis to elements of at most 1/4.
The moments of the series agree with the Aris moments to 1e-8 wherever it is converged (the
consistency of the two, cheap, is also folded into ``error``).

Residence time
--------------
At a station ``X_L = ell/h`` (lab frame ``X_lab = X + Pe tau``) the cumulative net flux through
the section equals the mass downstream of it (conservation): ``F(tau) = int_(X_lab > X_L) cbar``,
and ``E = dF/dtau`` (unit area when nothing flows back past the station at the end). Both come from
the same series in the lab frame, E by differentiating ``exp(-tau (lambda + i k Pe))`` exactly;
each piece of the arrival window grows its series until F (and E tau, where the curve is wanted)
at the station has settled at 33 times of the piece (the same local criterion as the positions).
The pieces' periods are rounded up to ``P_ref 2^rung`` so that their wavenumbers nest and each is
decomposed once for the window (:class:`_SharedModes`: 39 % fewer eigendecompositions on
scenarios/dem_profile.toml). The mean and spread of the arrival time are ``int (1 - F) dtau`` and
``2 int tau (1 - F) dtau`` over the window where F rises from 1e-10 to 1 - 1e-10, integrated
exactly term by term (:meth:`_LabSeries.rest_integrals`).

Everything is pure numpy; scipy (``special.ndtr``) only in the short-time kernel.
"""

from __future__ import annotations

import math
import os
import threading
from contextlib import contextmanager
from dataclasses import dataclass, field, replace
from functools import cache, cached_property, lru_cache, partial
from typing import NamedTuple

import numpy as np

from .mixing import FLOOR_FINER_WIDEST, Spectrum, moment_map_exponent, power_family_spectrum
from .moments import MomentModel, floor_moment_model, speed_deviation
from .quadrature import gauss_legendre_01
from .table_modes import table_spectrum as graded_table_spectrum

#: Half-width of the moment window in standard deviations: the mass outside mean +- 16 sd is
#: far below the CDF tolerance once the distribution is near-Gaussian, and the flow bounds
#: (intersected with it) hold whatever its shape.
WINDOW_SD = 16.0
#: Axial-diffusion tails added to the flow bounds, in units of sqrt(2 Dt_max tau) (Gaussian tail
#: mass beyond 9 of them: 1e-19).
TAIL_WIDTHS = 9.0
#: Fourier terms tried, in order.
TERMS = (48, 64, 96, 128, 192, 256, 384, 512, 768, 1024)
#: Fourier terms tried for positions (``at``): one smaller stage before :data:`TERMS`, because
#: their convergence is judged from the changes between stages (a smooth distribution stops at
#: 64 rather than 96 terms; one converged everywhere at 32, e.g. Couette at Pe <= 10). Measured
#: over the 128 scenes of bench_distribution section 1: eigendecomposition work median -11 %,
#: total -4 %, no scene costlier, the same errors.
POSITION_TERMS = (32,) + TERMS
#: Default CDF tolerance of the series truncation.
DEFAULT_TOL = 1e-9
#: Default tolerance of positions asked for (``concentration(..., at=q)``), in standard
#: deviations: ten times inside the 1e-6 at which the pipeline warns.
QUANTILE_TOL = 1e-7
#: The positions' root finding stops when its Newton step (or its bracket) is below this fraction
#: of the grid spacing it started from or four roundings of the position (where bisection got in
#: 50-60 halvings), or after QUANTILE_STEPS steps.
QUANTILE_WIDTH, QUANTILE_STEPS = 1e-15, 60
#: Outward steps (each twice the last, from the grid's span) that look for a position beyond the
#: grid (:meth:`Distribution._beyond_the_grid`): 2^40 spans.
BEYOND_STEPS = 40
EPS = float(np.finfo(float).eps)
#: Default tolerance of F for the residence-time curve (its window spans many spreads, so the
#: series needs more terms; 1e-7 keeps the arrival-time percentiles to ~1e-6 of the spread).
RTD_TOL = 1e-7
#: The arrival window is cut into pieces of at most this ratio of times, each with its own
#: Fourier period (the tracer's extent grows with time; one period for a long window would
#: need many more terms for the early, narrow distributions).
PIECE_RATIO = 1.5
#: The short-time kernel replaces the modal series for a uniform release below this tau mu_1.
KERNEL_BELOW = 1e-4
#: Where the series has not converged (estimated CDF error above FALLBACK_ERROR with the most
#: terms, the sharp fronts of large Pe at small times) and tau mu_1 < FALLBACK_BELOW, a uniform
#: release on the power family takes the short-time kernel if its error estimate is smaller.
FALLBACK_ERROR = 1e-6
FALLBACK_BELOW = 0.1
#: Below this tau mu_1 the series is always compared with the layer's finer check basis (its
#: difference is added to ``error``): there a too-coarse basis gives coefficients that decay but
#: are wrong (measured: Pe = 1e4, tau mu_1 = 1e-3, percentiles off by 6e-3 of the patch with a
#: truncation estimate of 1e-7).
CHECK_BELOW = 0.3
#: Basis sizes on the power family (working, check) for a uniform release and a release at one
#: height; degrees per interval on a table, likewise. A table's uniform release takes degrees 3
#: and 4 (measured on scenarios/dem_profile.toml at t_adv, 21 rows, Pe = 6e3, tau mu_1 = 0.16:
#: its 5/50/95 % positions agree with degree 4 to 3e-8 of the spread, degree 2 to 5e-6; degree 3
#: costs 2.2 times less than 4, the eigendecompositions being cubic in the 20 (p) modes).
POWER_SIZES = {"uniform": (24, 32), "point": (32, 40)}
#: The finer bases (working, check) of the power family that the positions mode moves to where
#: its estimate with :data:`POWER_SIZES` is above :data:`REFINE_ABOVE`. Measured against an
#: 80/88-function reference (Pe = 1e2 and 1e4, tau mu_1 = 1e-5 .. 0.3, five shapes): the position
#: errors fell 3 to 1000 times (e.g. a Hwang–Hogg surface release, Pe 1e4, tau mu_1 0.3: 3.8e-6 ->
#: 4.0e-9 sd; Bagnold uniform, Pe 1e4, tau mu_1 0.03: 1.5e-3 -> 1.2e-6 sd) for 1.4 to 3.6 times
#: the time; for a point release 56/64 did 2 to 10 times better than 48/56 for 1.3 times the time.
REFINED_SIZES = {"uniform": (48, 56), "point": (56, 64)}
#: The positions mode refines the depth basis (:attr:`Layer.finer`) where its estimated error is
#: above this (standard deviations): errors that can show in the four digits the table prints.
#: Measured side by side over the 128 scenes of bench_distribution section 1 (against an
#: 80/88-function reference), refining above 1e-6 / 1e-4 / never: positions off by more than
#: 1e-4 sd 17 / 17 / 22, by more than 1e-3 sd 13 / 13 / 19, by more than 1e-6 sd 25 / 27 / 32;
#: median CPU time 92 / 64 / 61 ms, total 82 / 67 / 23 s (before ROUGH_SAFETY, which makes
#: a few more early point releases refine). Between 1e-6 and 1e-4 refining only
#: removed warnings (the pipeline warns above 1e-6, model.DISTRIBUTION_WARN_ERROR), at 1.5 times
#: the median time and 2-4 times the scene's (scenarios/chute.toml: 5.7 -> 10 s for 1e-5 -> 1e-8).
REFINE_ABOVE = 1e-4
#: A rough release at one height (:func:`_rough`) whose positions' estimate is above this (the
#: pipeline's warning level, model.DISTRIBUTION_WARN_ERROR) takes the graded flux-form basis.
ROUGH_REFINE_ABOVE = 1e-6
TABLE_DEGREES = {"uniform": (3, 4), "point": (7, 8)}
#: The finer degrees of a table's basis (:attr:`Layer.finer`), taken by the positions where their
#: estimate is above :data:`TABLE_REFINE_ABOVE` and by the arrivals where their basis check is
#: above :data:`RTD_REFINE_ABOVE`. Measured on a two-row table (Couette flow with constant D, the
#: test_pipeline scene, against its closed-form twin): positions 9.5e-5 sd stated (1.3e-6 off) ->
#: 1.2e-7 stated (1e-7 off) for 0.2 s more; the arrivals' basis check 1.4e-4 -> 1.5e-7, F's stated
#: error 2.4e-7, for 2.9 s more. On scenarios/dem_profile.toml (positions 7e-7, basis check
#: 4.4e-7) nothing is refined.
TABLE_REFINED_DEGREES = {"uniform": (5, 6), "point": (9, 10)}
#: A table's positions refine from the pipeline's warning level on (model.DISTRIBUTION_WARN_ERROR),
#: not from :data:`REFINE_ABOVE`: a table's basis has 12 macro elements whatever its rows, so the
#: positions are a small part of its scene (scenarios/dem_profile.toml: 2 of 17 s, the rest the
#: residence time), and the power family's cost argument does not hold.
TABLE_REFINE_ABOVE = 1e-6
#: Macro elements of a table's basis for the distribution (table_modes.element_edges): at most
#: 1/12 wide, growing twice as fast from the ends as the moments' (grading 1, not 0.5). Measured on
#: the bench_tables Bagnold table (800 and 60 rows, Pe = 6e3): 75 modes instead of 177 (5.6x
#: faster, the eigendecompositions being cubic), percentiles within 2.4e-9 of the spread where
#: converged (tau mu_1 = 3) and within the reference's own 1.7e-6 at tau mu_1 = 0.16; the check
#: basis (one degree more) still states the error.
TABLE_ELEMENTS, TABLE_GRADING = 12, 1.0
#: Threads a stack of eigendecompositions is split over.
THREADS = 2
#: Stacks of fewer matrices are decomposed on one thread. From 8 on, the two halves pay for the
#: hand-over (measured over the 128 scenes of bench_distribution section 1, interleaved: median
#: wall time of the positions 65 -> 61 ms with 32; CPU time the same): the positions' stages
#: add 16 wavenumbers at a time.
PARALLEL_FROM = 8
#: Complex decay factors held at once when evaluating a transform at many times (2^22: 64 MB).
DECAY_ELEMENTS = 1 << 22
#: Wavenumbers whose matrices are built and decomposed at once.
EIG_BLOCK = 128
#: Matrix elements of the stack one matrix exponential takes at once (:func:`_fixed_time_terms`):
#: 16 matrices of 32 x 32 (256 kB a complex array) stay in the cache and in malloc's free lists;
#: measured in one run, 64 wavenumbers of 25, 32 and 39 modes, one thread: 16, 35 and 44 ms in
#: one stack, 13, 23 and 31 ms in stacks of 16 (32 for 25 modes), 14, 23 and 31 ms in stacks of 8.
EXPM_ELEMENTS = 1 << 14


# ------------------------------------------------------------------------------ layers
@dataclass(frozen=True)
class Layer:
    """One layer shape and one release, ready for the distribution.

    ``model`` the modal hierarchy used; ``check`` a finer one (for error estimates) or None;
    ``w_min, w_max`` the range of ``v/v_mean - 1``; ``Dt_tail`` the D/D0 used for the axial
    tails of the support; ``mu1`` the slowest mixing rate (units of D0/h^2); ``profile`` the
    depth functions of the short-time kernel (None: not available); ``release_s`` None for a
    uniform release or s0 in [0, 1]; ``finer`` None or a function giving the same layer on finer
    bases (the positions mode refines where its estimate is above :data:`REFINE_ABOVE`);
    ``basis_safety`` a factor on :data:`BASIS_SAFETY` for bases closer in size than those it was
    measured on (:func:`_safety_scale`); ``refine_above`` the positions' estimate above which
    ``finer`` is taken (:data:`REFINE_ABOVE`; a table's :data:`TABLE_REFINE_ABOVE`).
    """

    model: MomentModel
    check: MomentModel | None
    w_min: float
    w_max: float
    Dt_tail: float
    release_s: float | None = None
    profile: object = None
    finer: object = field(default=None, compare=False, repr=False)
    basis_safety: float = 1.0
    refine_above: float = REFINE_ABOVE
    #: None, or a function giving the same layer on the graded flux-form basis
    #: (:func:`_singular_point_layer`), taken where this one's variance is not positive
    #: (:func:`resolving_layer`)
    graded: object = field(default=None, compare=False, repr=False)
    #: None, or a function of tau giving the same layer on a mesh fine only where the tracer can
    #: be by then (:func:`_local_point_layer`), or None where it can be anywhere (taken by
    #: :func:`concentration`; ``LOCAL_REACH = inf`` switches it off)
    local: object = field(default=None, compare=False, repr=False)

    @property
    def mu1(self) -> float:
        return float(self.model.rates[1])


@dataclass(frozen=True)
class _PowerProfile:
    """Depth functions of the power family for the short-time kernel."""

    alpha: float
    c: float
    b: float

    def w(self, s):
        return 1.0 / self.alpha - (1.0 + self.alpha) / self.alpha * np.power(s, self.alpha)

    def dw(self, s):
        return -(1.0 + self.alpha) * np.power(s, self.alpha - 1.0)

    def Dt(self, s):
        return self.c + self.b * np.power(s, self.alpha - 1.0)

    def mean_Dt(self, lo, hi):
        """The average of Dt over [lo, hi] (0 <= lo < hi <= 1), in closed form; ``hi^a - lo^a`` as
        ``lo^a expm1(a log1p(width/lo))`` so that a narrow interval keeps its digits."""
        a, width = self.alpha, hi - lo
        with np.errstate(divide="ignore", invalid="ignore", over="ignore"):
            rise = np.where(lo > 0.0, np.power(lo, a) * np.expm1(a * np.log1p(width / lo)), np.power(hi, a))
            # an interval of no width (Dt(s) = 0 to rounding): the value at its point
            return self.c + self.b * np.where(width > 0.0, rise / (a * width), np.power(lo, a - 1.0))

    def drift(self, s):
        """``d/ds (Dt dw/ds)``."""
        a = self.alpha
        return -(1.0 + a) * (self.c * (a - 1.0) * np.power(s, a - 2.0) + self.b * (2.0 * a - 2.0) * np.power(s, 2.0 * a - 3.0))

    def depth_of(self, w):
        """The depth where ``w(s) = w`` (clipped to [0, 1]); w decreases with s."""
        base = np.clip((1.0 / self.alpha - w) * self.alpha / (1.0 + self.alpha), 0.0, 1.0)
        return np.power(base, 1.0 / self.alpha)


@lru_cache(maxsize=128)
def power_family_layer(alpha: float, c: float, b: float, release_s=None, sizes=None, check: bool = True) -> Layer:
    """The :class:`Layer` of the power family: ``v/v_mean = (1 + alpha)/alpha (1 - s^alpha)`` (paper
    Eq. 16), ``D/D0 = c + b s^(alpha - 1)``; ``release_s`` None (uniform) or s0 = 1 - z0/h.
    ``sizes`` (working, check) Jacobi basis sizes (default :data:`POWER_SIZES`); ``check`` build
    the check model too. Cached per arguments (~5-10 ms a spectrum), so a batch pays once per
    unique shape and release. A release at one height where D diverges at the surface (alpha <
    1, b > 0) takes the graded flux-form basis instead (:func:`_singular_point_layer`), unless
    ``sizes`` asks for the Jacobi one."""
    alpha, c, b = float(alpha), float(c), float(b)
    if release_s is not None and alpha < 1.0 and b > 0.0 and sizes is None:
        return _singular_point_layer(alpha, c, b, float(release_s), check=check)
    kind = "uniform" if release_s is None else "point"
    # the default bases can be refined (once, to REFINED_SIZES); sizes asked for cannot. A
    # partial of this module-level function, not a lambda: layers stay picklable
    finer = None if sizes is not None else partial(power_family_layer, alpha, c, b, release_s, REFINED_SIZES[kind])
    # a release at one height may move to the graded basis (resolving_layer, concentration): the
    # default bases only, as with finer
    graded = None if release_s is None or sizes is not None else partial(
        _singular_point_layer, alpha, c, b, float(release_s), check)
    sizes = POWER_SIZES[kind] if sizes is None else sizes

    def model(N):
        spectrum = power_family_spectrum(alpha, c, b, N, k=moment_map_exponent(alpha, c))
        return MomentModel.from_spectrum(spectrum, speed_deviation(alpha, spectrum.s), release_s)

    return Layer(model(sizes[0]), model(sizes[1]) if check else None, w_min=-1.0, w_max=1.0 / alpha,
                 Dt_tail=_power_Dt_tail(alpha, c, b), release_s=release_s, profile=_PowerProfile(alpha, c, b),
                 finer=finer if check else None, basis_safety=_safety_scale(sizes, POWER_SIZES[kind]),
                 graded=graded)


def resolving_layer(layer: Layer, Pe: float, tau) -> Layer:
    """``layer``, or its graded flux-form twin (:attr:`Layer.graded`) where the layer's basis
    variance is not positive at one of the times ``tau``: the Jacobi basis cannot carry a release
    at one height that early (S2 and m1^2 cancel). Found by a batch fuzz: a surface release with
    constant D at tau mu_1 = 5e-4, Pe = 4400 (and Hwang–Hogg, Savage–Dai alpha = 1.9) had no
    positions ("the depth basis's variance is not positive") and a residence time whose mean lay
    outside its own 5-95 % times, unflagged; on the graded basis the variance is the graded
    mesh's to 2e-8 .. 1.5e-5, for 1-8 s a scene."""
    if layer.graded is None:
        return layer
    with np.errstate(invalid="ignore"):
        resolved = np.all(layer.model.variance(np.atleast_1d(np.asarray(tau, dtype=float)), Pe) > 0.0)
    return layer if resolved else layer.graded()


#: Degrees per element (working, check) of the flux-form basis of a release at one height where
#: D diverges at the surface (:func:`_singular_point_layer`).
SINGULAR_DEGREES = (8, 10)


def _power_Dt_tail(alpha: float, c: float, b: float) -> float:
    """D/D0 for the axial tails of the power family: its largest value on [1e-3, 1] (D may
    diverge at the surface for alpha < 1, where a tracer spends a vanishing fraction of the time)."""
    return max(c + b, c + b * 1e-3 ** (alpha - 1.0))


def singular_point_edges(release_s: float) -> np.ndarray:
    """Element edges of :func:`_singular_point_layer`: geometric (ratio 1/4) from s = 1 down to
    4^-20 at the surface, where D diverges (:func:`~granudisp.physics.mixing.surface_graded_edges`,
    as the floored basis's), graded to where the release starts
    (:func:`~granudisp.physics.mixing.release_graded_edges`)."""
    from .mixing import release_graded_edges, surface_graded_edges

    return release_graded_edges(surface_graded_edges(1.0), release_s)


@lru_cache(maxsize=128)
def _singular_point_layer(alpha: float, c: float, b: float, release_s: float, check: bool = True,
                          degrees=SINGULAR_DEGREES) -> Layer:
    """The :class:`Layer` of a release at one height on the power family where D diverges at the
    surface (``D/D0 = c + b s^(alpha-1)``, alpha < 1): the flux-form finite-element basis
    (:func:`~granudisp.physics.mixing.flux_form_spectrum` on :func:`singular_point_edges`,
    degrees :data:`SINGULAR_DEGREES`), because there the Jacobi basis of
    :func:`power_family_layer` projects the release through ``int D phi_k``, which grows with k
    (D is not square-integrable for alpha <= 1/2): its variances were off by 1e-2 (a bed release,
    alpha = 0.9) to 1e19 (the surface, alpha = 0.1), against the moments' graded mesh. On this
    basis they agree with it to 1e-5 or better over alpha = 0.1 .. 0.9, tau mu_1 = 1e-3 .. 10,
    Pe = 10 .. 1e5 (tests/test_distribution.py), and the check basis's difference follows the
    error (within 11 times, or below 1e-8); being of a higher degree on the same mesh, it cannot
    see a defect of the mesh itself (as the sliver elements :func:`~granudisp.physics.mixing.
    merged_edges` now prevents). No short-time kernel (a point release takes the series only) and
    no refinement."""
    return _flux_form_layer(alpha, c, b, release_s, singular_point_edges(release_s), check, degrees,
                            local=partial(_local_for, alpha, c, b, release_s, check, degrees))


def _flux_form_layer(alpha: float, c: float, b: float, release_s: float, edges, check: bool, degrees,
                     local=None) -> Layer:
    """The :class:`Layer` of a release at ``release_s`` on the power family, on the flux-form
    basis of ``edges`` (degrees ``degrees``, the second the check basis where ``check``): what
    :func:`_singular_point_layer` and :func:`_local_point_layer` build on their meshes."""
    from .mixing import flux_form_spectrum

    edges = tuple(np.asarray(edges, dtype=float).tolist())

    def model(p):
        spectrum = flux_form_spectrum(alpha, c, b, 0.0, p, edges)
        return MomentModel.from_spectrum(spectrum, speed_deviation(alpha, spectrum.s), release_s)

    return Layer(model(degrees[0]), model(degrees[1]) if check else None, w_min=-1.0,
                 w_max=1.0 / alpha, Dt_tail=_power_Dt_tail(alpha, c, b), release_s=release_s, local=local)


#: A release at one height is on the local mesh (:func:`_local_point_layer`) while a side of it is
#: out of reach: ``(s0/2)^2`` towards the surface, ``((1 - s0)/2)^2`` towards the bed, at least
#: ``LOCAL_REACH * tau * max D/D0``; the tracer's chance of having diffused that far is then
#: below ``exp(-LOCAL_REACH/4)`` = 2e-22. Past it the coarse mesh is not the full one: measured
#: 2026-12-21, a release near the surface (s0 = 0.05; Bagnold and alpha = 2) at tau mu_1 = 0.01 to
#: 0.1 was 1e-6 to 2e-2 sd off the full mesh (its own estimate said up to 0.2), although mid-depth
#: and bed releases at tau mu_1 = 0.03 and 0.3 stayed within 2.3e-8 sd, inside their estimates.
LOCAL_REACH = 200.0
#: Elements of the local mesh graded by 1/4 towards the surface from s0/2 (the full mesh: 20
#: from 1). The discrete problem is not quite local (the mass matrix's inverse couples the
#: elements): with one element from the surface to s0/2 the exact mean of a Bagnold bed release
#: at tau mu_1 = 1e-5 moved by 6.8e-9 of itself; with 4, by 3e-14, as its variance and third
#: moment (tests/test_distribution.py). Where D diverges at the surface (alpha < 1, b > 0) even 4
#: moved it by 6e-7 (alpha = 0.8) and 2e-6 (0.5), and where only the shear does (alpha < 1, b =
#: 0: constant D on a convex profile) the third moment by 9e-6 (alpha = 0.8, tau mu_1 = 1e-3,
#: Pe = 1e4; the full mesh's check basis 9e-8): alpha < 1 keeps the full mesh.
LOCAL_SURFACE_LAYERS = 4
#: Elements of the local mesh graded by 1/4 towards the bed from (1 + s0)/2 where the bed is out
#: of reach (the full mesh: 4 from 1/2). Measured on four shapes (alpha 1 to 2.5) released at
#: s0 = 0.3, 0.6 and 0.8, tau mu_1 = 1e-5 and 1e-3, against the local mesh with the bed's grading:
#: with 0 such elements (one from (1 + s0)/2 to the bed) the mean, variance and third moment moved
#: by up to 3e-9 (2e-7 for the third moment of alpha = 2.5 at s0 = 0.3); with 1, by at most
#: 2e-12 (in standard deviations, relative, and sd^3), for 128 modes instead of 152 (s0 = 0.6).
#: Against the full mesh (s0 = 0.05 .. 0.95, tau mu_1 = 1e-6 .. 1e-3, Pe 1e2 and 1e4) the changes
#: are of the order of the full mesh's own against its check basis (rounding, growing with Pe).
LOCAL_BED_LAYERS = 1


@lru_cache(maxsize=128)
def _local_point_layer(alpha: float, c: float, b: float, release_s: float, check: bool = True,
                       degrees=SINGULAR_DEGREES, surface: bool = True, bed: bool = False) -> Layer:
    """:func:`_singular_point_layer` on a mesh that is fine only where the tracer can be by then:
    with ``surface``, above s0/2 :data:`LOCAL_SURFACE_LAYERS` elements graded towards the
    surface in place of 20; with ``bed``, below (1 + s0)/2 :data:`LOCAL_BED_LAYERS` + 1 in place
    of the bed's 4; the release's grading kept
    (:func:`~granudisp.physics.mixing.release_graded_edges`). Before the tracer can reach those
    sides (:data:`LOCAL_REACH`) the depth problem where it is is the same, and so are its
    positions (within 3e-9 sd over 70 scenes, bench_distribution section 10), on a basis 16-64 %
    smaller (the matrix exponentials cubic in it: up to 27 times less CPU time a scene)."""
    from .mixing import merged_edges, release_graded_edges

    if surface:
        top = 0.5 * release_s * 0.25 ** np.arange(LOCAL_SURFACE_LAYERS, -1, -1, dtype=float)
        edges = release_graded_edges(np.concatenate([[0.0], top, [1.0]]), release_s)
    else:
        edges = singular_point_edges(release_s)
    if bed:
        middle = 0.5 * (1.0 + release_s)
        bottom = 1.0 - (1.0 - middle) * 0.25 ** np.arange(LOCAL_BED_LAYERS, -1, -1, dtype=float)
        edges = merged_edges(np.concatenate([edges[edges < middle], bottom, [1.0]]))
    return _flux_form_layer(alpha, c, b, release_s, edges, check, degrees)


def _local_for(alpha: float, c: float, b: float, release_s: float, check: bool, degrees, tau: float) -> Layer | None:
    """The local layer of a release at ``release_s`` below the surface where the tracer cannot
    yet have diffused half way to the surface or to the bed (:data:`LOCAL_REACH`), for alpha >= 1
    (:data:`LOCAL_SURFACE_LAYERS`), else None. Not for a surface release: there the bed's
    coarsening moved the third moment of Bagnold (tau mu_1 = 1e-5 .. 1e-4, Pe = 1e4) by 2 to 4 times
    what the full mesh's own check basis does."""
    if alpha < 1.0 or not release_s > 0.0:
        return None
    reach = LOCAL_REACH * tau * max(c + b, c)  # D/D0 = c + b s^(alpha-1), monotone in s for alpha >= 1
    surface = (0.5 * release_s) ** 2 >= reach
    bed = release_s < 1.0 and (0.5 * (1.0 - release_s)) ** 2 >= reach
    if not (surface or bed):
        return None
    return _local_point_layer(alpha, c, b, release_s, check, degrees, surface, bed)


def _safety_scale(sizes, measured) -> float:
    """How much more than on the ``measured`` sizes (where :data:`BASIS_SAFETY` was measured) the
    difference of the two bases ``sizes`` understates the finer one's error, for N^-2
    convergence: ``(r0^2 - 1)/(r^2 - 1)``, r the ratio of the sizes (48/56 against 24/32: 2.15;
    56/64 against 32/40: 1.84); never below 1 (and 1 where the check basis is not the finer:
    its difference then tells nothing, which is the caller's choice)."""
    ratio, ratio0 = sizes[1] / sizes[0], measured[1] / measured[0]
    return max(1.0, (ratio0**2 - 1.0) / (ratio**2 - 1.0)) if ratio > 1.0 else 1.0


#: Degrees per element (working, check) of the floored Savage–Dai basis
#: (:func:`~granudisp.physics.mixing.floor_spectrum`).
FLOOR_DEGREES = {"uniform": (8, 10), "point": (8, 10)}


@lru_cache(maxsize=128)
def floor_layer(alpha: float, phi: float, release_s=None, degrees=None, check: bool = True,
                widest: float = 1.0) -> Layer:
    """The :class:`Layer` of Savage–Dai with a floor on the power family: ``v/v_mean = (1 +
    alpha)/alpha (1 - s^alpha)`` (paper Eq. 16), ``D/D0 = max(s^(alpha - 1), phi)`` (Fan et al.
    2015), on the piecewise-polynomial basis with an element edge at the kink
    (:func:`~granudisp.physics.moments.floor_moment_model`), no element wider than ``widest``.
    No short-time kernel. Cached.

    Its finer bases (:attr:`Layer.finer`, where the positions' or the arrivals' estimate is above
    :data:`REFINE_ABOVE`) split the elements wider than
    :data:`~granudisp.physics.mixing.FLOOR_FINER_WIDEST`: a floor near D0 leaves one element of
    8 functions over most of the depth, too few for the modes before mixing (measured, alpha = 1.5
    and 2.5, phi = 0.3 .. 0.99, tau mu_1 = 0.1, Pe = 4000: positions up to 1.4e-2 sd off on 16
    functions, 3e-9 .. 8e-8 on 40)."""
    alpha, phi = float(alpha), float(phi)
    kind = "uniform" if release_s is None else "point"
    degrees = FLOOR_DEGREES[kind] if degrees is None else tuple(degrees)
    model = floor_moment_model(alpha, phi, release_s, degrees[0], widest)
    fine = floor_moment_model(alpha, phi, release_s, degrees[1], widest) if check else None
    Dt_tail = max(phi, 1.0, 1e-3 ** (alpha - 1.0))  # D/D0's largest value on [1e-3, 1]
    finer = None
    if check and widest > FLOOR_FINER_WIDEST:  # a partial of this module-level function: picklable
        finer = partial(floor_layer, alpha, phi, release_s, degrees, check, FLOOR_FINER_WIDEST)
    return Layer(model, fine, w_min=-1.0, w_max=1.0 / alpha, Dt_tail=Dt_tail, release_s=release_s, finer=finer)


def table_layer(s_nodes, w_nodes, Dt_left, Dt_right, release_s=None, degrees=None, check: bool = True) -> Layer:
    """The :class:`Layer` of a profile table: nodes ``s_nodes`` (0 surface to 1 bed), ``w_nodes``
    (``v/v_mean - 1``, piecewise linear), D/D0 at the two ends of each interval. No short-time
    kernel (the modal series only)."""
    s_nodes = np.asarray(s_nodes, dtype=float)
    w_nodes = np.asarray(w_nodes, dtype=float)
    kind = "uniform" if release_s is None else "point"
    degrees = TABLE_DEGREES[kind] if degrees is None else degrees

    def model(p):
        spectrum: Spectrum = graded_table_spectrum(s_nodes, np.asarray(Dt_left, float), np.asarray(Dt_right, float), p,
                                                   elements=TABLE_ELEMENTS, grading=TABLE_GRADING)
        return MomentModel.from_spectrum(spectrum, np.interp(spectrum.s, s_nodes, w_nodes), release_s)

    Dt_tail = float(max(np.max(Dt_left), np.max(Dt_right)))
    # the default degrees can be refined (once, to TABLE_REFINED_DEGREES), as the power family's
    # sizes; built once per table and release (degrees 5/6 of a 21-row table take 0.8 s, 9/10 1.6 s)
    key = tuple(tuple(np.asarray(a, dtype=float).tolist()) for a in (s_nodes, w_nodes, Dt_left, Dt_right))
    finer = (partial(_refined_table_layer, *key, release_s)
             if check and degrees == TABLE_DEGREES[kind] else None)
    return Layer(model(degrees[0]), model(degrees[1]) if check else None, w_min=float(w_nodes.min()),
                 w_max=float(w_nodes.max()), Dt_tail=Dt_tail, release_s=release_s, finer=finer,
                 basis_safety=_safety_scale(degrees, TABLE_DEGREES[kind]), refine_above=TABLE_REFINE_ABOVE)


@lru_cache(maxsize=32)
def _refined_table_layer(s_nodes: tuple, w_nodes: tuple, Dt_left: tuple, Dt_right: tuple, release_s) -> Layer:
    """:func:`table_layer` on :data:`TABLE_REFINED_DEGREES` (a table's :attr:`Layer.finer`), cached."""
    kind = "uniform" if release_s is None else "point"
    return table_layer(np.array(s_nodes), np.array(w_nodes), np.array(Dt_left), np.array(Dt_right), release_s,
                       TABLE_REFINED_DEGREES[kind])


# ---------------------------------------------------------------------- modal transform
#: Modes faster than this many times the largest other rate in A(k) (oscillation k Pe |W|,
#: axial k^2 Dm, 1/tau, mu_1) are eliminated adiabatically: they are slaved to the slow ones
#: (error of order (coupling/rate)^2), and keeping them would put rounding of order
#: eps * (largest rate) into every eigenvalue (the Ritz basis carries rates up to ~1e12).
#: Not lower for the positions' matrix exponential, although the kept modes set its squarings
#: (measured 2026-12-21 over bench_distribution's 128 scenes, side by side): at 1e2 the median
#: scene took 17 % less CPU time, but a coefficient moved by 5e-9 against 30-digit mpmath.expm of
#: the whole matrix (8e-14 at 1e3; a Bagnold release at the bed, tau mu_1 = 1, Pe = 100: the
#: first-order slaving of the release's fast modes); eliminating the same modes exactly, on their
#: invariant subspace (a Riccati iteration, 4-6 steps), was back at 1e-13, but the iteration cost
#: about what the smaller exponentials saved (total -4 %, the median scene no faster).
SLAVED_ABOVE = 1e3


def _modal_terms(model: MomentModel, Pe: float, k, tau_min: float):
    """Eigenvalues ``lam`` (K, n) and amplitudes ``amp`` of ``e0^T exp(-tau A(k)) g`` for every
    ``tau >= tau_min`` (the matrices of :func:`_reduced_matrices`)."""
    return _eig_amplitudes(*_reduced_matrices(model, Pe, k, tau_min))


def _reduced_matrices(model: MomentModel, Pe: float, k, tau_min: float, k_max: float | None = None):
    """``A(k) = diag(rates) + k^2 Dm + i k Pe W`` (K, n, n) and the release ``g`` (K, n) on the
    modes that are not slaved.

    The modes with rates above ``R = SLAVED_ABOVE * max(k Pe max|W|, k^2 max Dm, 1/tau_min, mu_1)``
    are eliminated: ``A_eff = A_ss - A_sf diag(1/mu_f) A_fs`` and ``g_eff = g_s - A_sf g_f/mu_f``;
    k there is ``k_max`` (default: the largest of ``k``).
    """
    rates = model.rates
    k_max = float(np.max(k)) if k_max is None else k_max
    scale = max(k_max * Pe * float(np.max(np.abs(model.W))), k_max**2 * float(np.max(np.abs(np.diag(model.Dm)))),
                1.0 / tau_min, float(rates[1]))
    slow = rates <= SLAVED_ABOVE * scale
    n = int(np.count_nonzero(slow))  # rates ascend: the slow modes come first
    k2, kPe = (k**2)[:, None, None], (k * Pe)[:, None, None]

    def block(rows, cols):  # k^2 Dm + i k Pe W on those modes, real and imaginary parts apart
        out = np.empty((k.size, rows.stop - rows.start, cols.stop - cols.start), complex)
        out.real = k2 * model.Dm[rows, cols]
        out.imag = kPe * model.W[rows, cols]
        return out

    kept, slaved = slice(0, n), slice(n, rates.size)
    A = block(kept, kept)
    A.real += np.diag(rates[:n])
    g = np.broadcast_to(model.g[:n].astype(complex), (k.size, n)).copy()
    if n < rates.size:
        A_sf = block(kept, slaved) * (1.0 / rates[n:])
        A -= A_sf @ block(slaved, kept)
        g -= A_sf @ model.g[n:]
    return A, g


@cache
def _openblas_threads():
    """``(get, set)`` of the OpenBLAS bundled with numpy (None if not found). Many small
    eigendecompositions run 5-20 times slower with OpenBLAS's own threads (measured: 1.6 ms per
    49x49 matrix on one thread, 6-16 ms on two, on this 2-core machine), so they run with one
    BLAS thread each and this module spreads the stack over its own threads."""
    import ctypes
    import glob
    import os

    folder = os.path.join(os.path.dirname(np.__file__), os.pardir, "numpy.libs")
    for path in glob.glob(os.path.join(folder, "*openblas*")):
        try:
            lib = ctypes.CDLL(path)
        except OSError:
            continue
        for prefix in ("scipy_openblas_", "openblas_"):
            for suffix in ("64_", ""):
                get = getattr(lib, f"{prefix}get_num_threads{suffix}", None)
                put = getattr(lib, f"{prefix}set_num_threads{suffix}", None)
                if get is not None and put is not None:
                    return get, put
    return None


#: OpenBLAS's thread count belongs to the process, and batch computes chunks on several
#: threads: the first thread in saves it and sets 1, the last one out restores it.
_BLAS_LOCK = threading.Lock()
_blas_users = {"count": 0, "before": None}


@contextmanager
def _one_blas_thread():
    control = _openblas_threads()
    if control is None:
        yield
        return
    get, put = control
    with _BLAS_LOCK:
        if _blas_users["count"] == 0:
            _blas_users["before"] = get()
            put(1)
        _blas_users["count"] += 1
    try:
        yield
    finally:
        with _BLAS_LOCK:
            _blas_users["count"] -= 1
            if _blas_users["count"] == 0:
                put(_blas_users["before"])


def _eig_amplitudes(A, g, threads: int | None = None):
    """``lam, V[0] * (V^-1 g)`` for a stack of matrices, the stack split over ``threads`` threads
    (default :data:`THREADS`; numpy's LAPACK calls release the GIL)."""
    threads = THREADS if threads is None else threads

    def one(part):
        lam, V = np.linalg.eig(A[part])
        return lam, V[:, 0, :] * np.linalg.solve(V, g[part][..., None])[..., 0]

    with _one_blas_thread():
        if threads < 2 or A.shape[0] < PARALLEL_FROM:
            return one(slice(None))
        parts = np.array_split(np.arange(A.shape[0]), threads)
        results = list(_pool().map(one, parts))
    return np.concatenate([r[0] for r in results]), np.concatenate([r[1] for r in results])


_POOL: dict = {}
#: Held while the pool is made: batch computes chunks on several threads, and two of them
#: arriving first together each made a pool (one left with idle threads for ever).
_POOL_LOCK = threading.Lock()


def _pool():
    """One thread pool per process: starting threads per batch cost ~4 ms a call (measured:
    0.85 s of 9.5 s on scenarios/chute.toml, 208 batches). Keyed by the process id, because a
    forked worker (dask, multiprocessing) inherits the pool object but not its threads, and
    would wait on it for ever; for the same reason a forked child takes a fresh lock."""
    from concurrent.futures import ThreadPoolExecutor

    pid = os.getpid()
    pool = _POOL.get(pid)
    if pool is None:
        with _POOL_LOCK:
            pool = _POOL.get(pid)
            if pool is None:
                _POOL.clear()
                pool = _POOL[pid] = ThreadPoolExecutor(max_workers=THREADS, thread_name_prefix="granudisp-eig")
    return pool


def _fresh_pool_lock():  # in a forked child: the parent's lock may have been held at the fork
    global _POOL_LOCK
    _POOL_LOCK = threading.Lock()


os.register_at_fork(after_in_child=_fresh_pool_lock)


#: Coefficients of the [13/13] Pade approximant of exp, and the 1-norm theta_13 up to which it is
#: exact to double precision (Higham, SIAM J. Matrix Anal. Appl. 26, 1179, 2005).
PADE13 = (64764752532480000.0, 32382376266240000.0, 7771770303897600.0, 1187353796428800.0,
          129060195264000.0, 10559470521600.0, 670442572800.0, 33522128640.0, 1323241920.0,
          40840800.0, 960960.0, 16380.0, 182.0, 1.0)
PADE13_THETA = 5.371920351148152
#: Matrices needing more squarings than this take the eigendecomposition instead: the squarings
#: give the slowest modes a relative rounding of about 2^s eps (9e-10 at 22; at s = 62, reached
#: by the whole-range fuzz for Savage–Dai alpha = 0.25, it overflowed). Over 120 positions runs
#: (bench_distribution's shapes and releases) the squarings were 0 to 22, mostly 9 to 16.
EXPM_MOST_SQUARINGS = 22


def _exp_first_row(X, g, squarings: int):
    """``e0^T exp(X) g`` for a stack ``X`` (K, n, n), ``g`` (K, n): scaling and squaring with the
    [13/13] Pade approximant, ``X / 2^squarings`` having 1-norms at most :data:`PADE13_THETA`.

    Before the slaved modes are eliminated, ``-X = tau A(k)`` has the Hermitian part
    ``tau (diag(rates) + k^2 Dm) >= 0`` (``W``, ``Dm`` symmetric, D >= 0); after it, measured on
    the Bagnold, Hwang–Hogg, table and Savage–Dai alpha = 1/2 bases, ``||exp(X/2^s)||_2 <= 1``
    still. So the squarings do not make the rounding grow, beyond the relative ``2^s eps`` they
    give the slowest modes (about that: 1.8 times it at s = 20 at Pe = 1e12; s mostly 9..16;
    above :data:`EXPM_MOST_SQUARINGS` the caller takes the modes).
    Measured against 40-digit
    mpmath.expm of the same matrices: 4e-14 .. 4e-11, as the eigendecomposition's (5e-14 ..
    8e-11). The last squaring is two matrix-vector products (only row 0 and ``g`` are wanted)."""
    K, n = X.shape[0], X.shape[-1]
    if squarings:
        X = X * 0.5**squarings
    X2 = X @ X
    X4 = X2 @ X2
    X6 = X4 @ X2
    as_real = lambda Y: Y.view(np.float64)  # noqa: E731  (real coefficients: half the work of complex ones)

    def combination(c6, c4, c2, c0):
        """``c6 X6 + c4 X4 + c2 X2 + c0 I`` (complex, K x n x n)."""
        out = np.empty(X.shape, complex)  # C order, so that the diagonal below is a view
        np.multiply(as_real(X6), c6, out=as_real(out))
        for power, c in ((X4, c4), (X2, c2)):
            out_real = as_real(out)
            out_real += c * as_real(power)
        out.reshape(K, n * n)[:, ::n + 1] += c0
        return out

    b = PADE13
    U = X @ (X6 @ combination(b[13], b[11], b[9], 0.0) + combination(b[7], b[5], b[3], b[1]))
    V = X6 @ combination(b[12], b[10], b[8], 0.0) + combination(b[6], b[4], b[2], b[0])
    R = np.linalg.solve(V - U, V + U)
    spare = np.empty_like(R)  # squared into in turn: a fresh array a step cost as much as the product
    for _ in range(squarings - 1):
        np.matmul(R, R, out=spare)
        R, spare = spare, R
    if squarings:  # e0^T R R g
        return np.einsum("kj,kj->k", R[:, 0, :], np.einsum("kij,kj->ki", R, g))
    return np.einsum("kj,kj->k", R[:, 0, :], g)


def _decay_factors(lam, tau):
    """``exp(-tau lam)`` for modal rates ``lam`` and times ``tau`` (broadcast), the real part of
    the exponent floored at -700 so that decayed modes cost no underflow (their terms are below
    1e-300), and at 0 from above: the problem is dissipative (Re lam >= 0), so a real part a
    rounding error below zero must not grow over very long times (tau ~ 1e9 would overflow). A
    rate above 700 / min(tau) decays below e^-700 at every tau: capped there, the product with
    tau cannot overflow (padded modes carry 1e300) and the clip gives the same."""
    rate = np.minimum(lam.real, 700.0 / max(float(np.min(tau)), 1e-300))
    return np.exp(np.clip(-rate * tau, -700.0, 0.0) - 1j * (lam.imag * tau))


def _fixed_time_terms(model: MomentModel, Pe: float, k, tau: float, threads: int | None = None,
                      k_max: float | None = None):
    """``e0^T exp(-tau A(k)) g`` (K,) at the one time ``tau`` (the matrices of
    :func:`_reduced_matrices`), by :func:`_exp_first_row`: measured on this machine side by side,
    64 wavenumbers of 25, 32 and 39 modes (Bagnold, tau mu_1 = 1, Pe = 100), one thread: 19, 25
    and 45 ms against 52, 76 and 125 ms for :func:`_modal_terms`; unaffected by the
    ill-conditioned eigenvectors near exceptional points. The stack is shared evenly over
    ``threads`` threads (default :data:`THREADS`), like :func:`_eig_amplitudes`'s; 1 computes it
    in the calling thread (while another computation has the other core, :func:`_modal`).
    ``k_max`` sets the adiabatic elimination (:func:`_reduced_matrices`)."""
    threads = THREADS if threads is None else threads
    A, g = _reduced_matrices(model, Pe, k, tau, k_max)
    X = -tau * A
    # each matrix its own scaling, so that its value does not depend on the others in the stack
    # or on the threads; those of one scaling together, in stacks of EXPM_ELEMENTS elements
    norms = np.max(np.sum(np.abs(X), axis=-2), axis=-1)
    if not np.all(np.isfinite(norms)):
        raise np.linalg.LinAlgError("Array must not contain infs or NaNs")  # as np.linalg.eig says
    squarings = np.ceil(np.log2(np.maximum(norms, PADE13_THETA) / PADE13_THETA)).astype(int)
    out = np.empty(k.size, complex)
    stiff = squarings > EXPM_MOST_SQUARINGS
    if np.any(stiff):  # by their modes, as the curve's coefficients
        lam, amp = _eig_amplitudes(A[stiff], g[stiff], threads)
        out[stiff] = np.sum(amp * _decay_factors(lam, tau), axis=1)
    stack = max(1, EXPM_ELEMENTS // (X.shape[1] * X.shape[1]))
    jobs = []
    for count in np.unique(squarings[~stiff]):
        rows = np.flatnonzero(squarings == count)
        parts = -(-math.ceil(rows.size / stack) // threads) * threads  # a multiple of the threads: even shares
        jobs += [part for part in np.array_split(rows, parts) if part.size]

    def one(rows):
        out[rows] = _exp_first_row(X[rows], g[rows], int(squarings[rows[0]]))

    with _one_blas_thread():
        if threads < 2 or k.size < PARALLEL_FROM:
            for job in jobs:
                one(job)
        else:
            list(_pool().map(one, jobs))
    return out


class _SharedModes:
    """The modal terms of A(k) (:func:`_modal_terms`) shared by the pieces of one arrival window.

    Each piece needs its own Fourier period (the tracer's extent grows with time), so on periods
    of their own the pieces share no wavenumber: on scenarios/dem_profile.toml the seven pieces
    cost 5767 eigendecompositions of 60-mode matrices (3521 shared: benchmarks/bench_distribution.py
    section 5). Here the periods are rounded up to
    ``P_ref 2^rung``, so the wavenumbers ``2 pi j / (P_ref 2^rung)`` of one rung are every other
    one of the next: a wavenumber is decomposed once for every piece that needs it, keyed by
    ``(j, rung)`` with the factors of two of j taken into the rung. ``tau_min`` the earliest time
    of the pieces sharing it (the adiabatic elimination is then right for each; the window's
    pieces share within spans, :class:`_WindowModes`); ``P_ref`` the first piece asked for (in
    :func:`_arrival_pieces` the one holding t_adv, or the first where the window starts after
    it; the rungs are relative to it, so earlier pieces sit on rungs <= 0)."""

    def __init__(self, model: MomentModel, Pe: float, tau_min: float):
        self.model, self.Pe, self.tau_min = model, Pe, tau_min
        self.P_ref: float | None = None
        self.rows: dict = {}

    def rung(self, period: float) -> int:
        """The rung whose period ``P_ref 2^rung`` is the smallest at least ``period``."""
        if self.P_ref is None:
            self.P_ref = period
        rung = math.ceil(math.log2(period / self.P_ref))
        return rung + 1 if self.period(rung) < period else rung

    def period(self, rung: int) -> float:
        return self.P_ref * 2.0**rung  # exact scaling: every rung's wavenumbers are the same floats

    @staticmethod
    def _key(j: int, rung: int) -> tuple[int, int]:
        if j == 0:
            return 0, 0
        while j % 2 == 0:
            j, rung = j // 2, rung - 1
        return j, rung

    def terms(self, rung: int, j) -> tuple[np.ndarray, np.ndarray]:
        """``lam, amp`` (len(j), modes) of the wavenumbers ``2 pi j / (P_ref 2^rung)``, those not
        yet known decomposed together (padded with decayed terms where a block slaved more
        modes, as :meth:`_Transform._append` does)."""
        keys = [self._key(int(i), rung) for i in j]
        missing = [key for key in dict.fromkeys(keys) if key not in self.rows]
        for first in range(0, len(missing), EIG_BLOCK):
            block = missing[first:first + EIG_BLOCK]
            k = np.array([2.0 * np.pi * i / self.period(r) for i, r in block])
            lam, amp = _modal_terms(self.model, self.Pe, k, self.tau_min)
            self.rows.update(zip(block, zip(lam, amp)))
        width = max(self.rows[key][0].size for key in keys)
        lam, amp = np.full((len(keys), width), 1e300, complex), np.zeros((len(keys), width), complex)
        for row, key in enumerate(keys):
            known_lam, known_amp = self.rows[key]
            lam[row, :known_lam.size], amp[row, :known_amp.size] = known_lam, known_amp
        return lam, amp


#: The pieces of an arrival window share their modes (:class:`_SharedModes`) within spans of
#: this factor in start time, each span's adiabatic elimination set by its lower edge
#: (:class:`_WindowModes`). One set for the whole window, eliminated at its start, kept modes with
#: rates up to 1e3 / start (1e11 on a graded mesh whose window starts at tau = 6e-9), and an
#: eigenvalue is good only to eps times the matrix: late in the window tau times that error put
#: 1 - F at 1e-5 where it is 1e-12 (measured: Couette released at s0 = 0.6, Pe = 100, the station
#: at tau mu_1 = 1e-4; the arrival time's sd came out 1.16e-2, against 4.85e-4 +- 0.21e-4 from
#: 120,000 tracked particles and 5.13e-4 now). Within a span of 100, rounding times the fastest
#: mode kept and the time is at most 100 * 1.5 * 1e3 * eps = 3e-11 of a rate. 10 moved that scene
#: by 1e-7 of its sd from 100, but cost 8 % more eigendecompositions on the scenarios' windows
#: (chute.toml 3009 -> 3266, dem_profile.toml 2497 -> 2690), which span less than 100 and now
#: cost what they did, their rtd_* unchanged to 7e-9.
SHARE_SPAN = 100.0


class _WindowModes:
    """The :class:`_SharedModes` of the pieces of one arrival window: one per span of
    :data:`SHARE_SPAN` in the pieces' start times from ``tau_min`` (the window's start), its
    adiabatic elimination set by the span's lower edge ``tau_min SHARE_SPAN^k`` (at or before each
    piece's start), so no piece keeps modes faster than 1e3 / (its start / SHARE_SPAN)."""

    def __init__(self, model: MomentModel, Pe: float, tau_min: float):
        self.model, self.Pe, self.tau_min = model, Pe, tau_min
        self.spans: dict[int, _SharedModes] = {}

    def __call__(self, t0: float) -> _SharedModes:
        span = max(0, math.floor(math.log(t0 / self.tau_min) / math.log(SHARE_SPAN) + 1e-9))
        if span not in self.spans:
            self.spans[span] = _SharedModes(self.model, self.Pe, self.tau_min * SHARE_SPAN**span)
        return self.spans[span]


@dataclass
class _Transform:
    """``cbar_hat(k_j, tau) = sum_m amp[j, m] exp(-tau lam[j, m])`` for k_j = 2 pi j / P.
    ``shared`` (with ``period = shared.period(rung)``) takes the modal terms from a
    :class:`_SharedModes` instead of decomposing them here."""

    model: MomentModel
    Pe: float
    period: float
    tau_min: float
    lam: np.ndarray = field(default_factory=lambda: np.zeros((0, 0), complex))
    amp: np.ndarray = field(default_factory=lambda: np.zeros((0, 0), complex))
    shared: _SharedModes | None = None
    rung: int = 0

    def extend(self, J: int):
        """Compute the terms up to j = J (those not yet computed)."""
        start = self.lam.shape[0]
        if J + 1 <= start:
            return
        # in blocks of wavenumbers: the matrices of one block are (block, modes, modes) complex
        # (measured: 650 MB at once for 512 wavenumbers on a 100-mode table basis)
        for first in range(start, J + 1, EIG_BLOCK):
            j = np.arange(first, min(first + EIG_BLOCK, J + 1))
            if self.shared is not None:
                self._append(*self.shared.terms(self.rung, j))
            else:
                self._append(*_modal_terms(self.model, self.Pe, 2.0 * np.pi * j / self.period, self.tau_min))

    def _append(self, lam, amp):
        if self.lam.shape[0]:  # the number of slow modes may differ between stages: pad with decayed terms
            width = max(lam.shape[1], self.lam.shape[1])
            pad = lambda x, n, v: np.pad(x, ((0, 0), (0, n - x.shape[1])), constant_values=v)  # noqa: E731
            lam = np.concatenate([pad(self.lam, width, 1e300), pad(lam, width, 1e300)])
            amp = np.concatenate([pad(self.amp, width, 0.0), pad(amp, width, 0.0)])
        order = np.argsort(lam.real, axis=1)  # slowest first, so decayed modes can be cut off
        self.lam = np.take_along_axis(lam, order, axis=1)
        self.amp = np.take_along_axis(amp, order, axis=1)

    def _live(self, tau, J, first=0):
        """Number of leading modes still alive at the earliest of the times: the others have
        decayed below e^-60 of their amplitude (|amp| <= ~1 away from exceptional points)."""
        # compared as rates, not as products: a padded mode's 1e300 times tau would overflow
        alive = self.lam[first:J + 1].real < 60.0 / max(float(np.min(tau)), 1e-300)
        return max(1, int(np.max(np.sum(alive, axis=1))))

    def _decay(self, tau, J, first=0):
        """``exp(-tau lam)`` (J+1 - first, n, len(tau)) for the terms first..J, by
        :func:`_decay_factors`."""
        tau = np.atleast_1d(np.asarray(tau, dtype=float))
        n = self._live(tau, J, first)
        return _decay_factors(self.lam[first:J + 1, :n, None], tau[None, None, :]), n

    def at(self, tau, J: int, first: int = 0):
        """Coefficients (J+1 - first, len(tau)) of the terms first..J at times tau."""
        return self.with_rate(tau, J, rate=False, first=first)[0]

    def with_rate(self, tau, J: int, rate: bool = True, first: int = 0):
        """The coefficients of the terms first..J and their derivatives in tau, each
        (J+1 - first, len(tau)); the times in chunks so that the decay factors (terms, modes,
        chunk) stay below :data:`DECAY_ELEMENTS` (measured: 400 times at J = 1024 on a 75-mode
        table basis held 490 MB at once)."""
        tau = np.atleast_1d(np.asarray(tau, dtype=float))
        modes = self._live(tau, J, first)
        chunk = max(1, DECAY_ELEMENTS // ((J + 1 - first) * modes))
        amp, lam = self.amp[first:J + 1], self.lam[first:J + 1]
        values, rates = [], []
        for start in range(0, tau.size, chunk):
            e, n = self._decay(tau[start:start + chunk], J, first)
            values.append(np.matmul(amp[:, None, :n], e)[:, 0, :])
            if rate:
                rates.append(np.matmul((-amp[:, :n] * lam[:, :n])[:, None, :], e)[:, 0, :])
        return np.concatenate(values, axis=1), (np.concatenate(rates, axis=1) if rate else None)


# ------------------------------------------------------------------- the slowest branch
#: Once tau mu_1 >= BRANCH_FROM every mode but the slowest branch has decayed below e^-40 (4e-18)
#: of its amplitude, so the transform is that branch alone: ``amp0(k) exp(-tau lam0(k))``.
BRANCH_FROM = 40.0
#: Terms of the power series in k of lam0 and log amp0 (Rayleigh–Schrödinger, exact recursion).
BRANCH_ORDER = 96
#: A wavenumber's series is converged when its last terms are below this (absolute, in the
#: exponent: the coefficient's relative error), or when the coefficient it gives is far below any
#: tolerance (exponent below BRANCH_NEGLIGIBLE with the last terms counted ten times over).
BRANCH_TERM_TOL = 1e-13
BRANCH_NEGLIGIBLE = -46.0  # e^-46 = 1e-20
#: |k|/scale beyond which the series is not tried (its radius of convergence is near 1, and y^96
#: would overflow far beyond it).
BRANCH_REACH = 2.0


def _branch_coefficients(model: MomentModel, Pe: float, order: int = BRANCH_ORDER):
    """``(scale, lam, ell)``: the slowest eigenvalue of ``A(k) = diag(rates) + i k Pe W + k^2 Dm``
    and the log of its amplitude as power series in ``y = -i k / scale``:
    ``lam0 = sum lam[m] y^m``, ``log amp0 = sum ell[m] y^m``, so that the cumulant generating
    function of the distribution at tau (every other mode decayed) is ``ell(y) - tau lam(y)``:
    the cumulants are ``kappa_m = m! (ell[m] - tau lam[m]) / scale^m``, the Aris moments' long-time
    form to every order.

    Rayleigh–Schrödinger recursion about the rate-0 mode (simple, ``mu_1 > 0``), no
    eigendecomposition: with ``A = A0 + y A1 + y^2 A2`` (``A0 = diag(rates)``, ``A1 = -scale Pe W``,
    ``A2 = -scale^2 Dm``) and ``v = sum y^m v_m`` normalised by ``v[0] = 1``, order m gives
    ``lam[m] = (A1 v_(m-1) + A2 v_(m-2))[0]`` and ``v_m = (sum_j lam[j] v_(m-j) - A1 v_(m-1) -
    A2 v_(m-2)) / rates`` on the other modes. A is symmetric for every k, so the left eigenvector
    is v itself and ``amp0 = (v^T g)(e0^T v)/(v^T v)``. Everything is real. ``scale`` puts the
    radius of convergence near 1 (a first pass of 16 orders measures the growth of the
    coefficients), so they neither overflow nor underflow at Pe from 1e-8 to 1e12."""
    mu1 = float(model.rates[1])
    scale = mu1 / max(Pe * float(np.linalg.norm(model.W[0])), math.sqrt(mu1 * abs(float(model.Dm[0, 0]))))
    lam, _ = _branch_recursion(model, Pe, scale, 16)
    m = np.arange(8, 17)
    growth = np.max(np.abs(lam[8:17]) ** (1.0 / m))  # ~ 1 / (radius of convergence in y)
    if np.isfinite(growth) and growth > 0.0:
        scale /= growth
    lam, ell = _branch_recursion(model, Pe, scale, order)
    return scale, lam, ell


def _branch_recursion(model: MomentModel, Pe: float, scale: float, order: int):
    rates = model.rates
    A1 = -(scale * Pe) * model.W
    A2 = -(scale * scale) * model.Dm
    inverse = np.zeros(rates.size)
    inverse[1:] = 1.0 / rates[1:]
    v = np.zeros((order + 1, rates.size))
    v[0, 0] = 1.0
    lam = np.zeros(order + 1)
    for m in range(1, order + 1):
        r = A1 @ v[m - 1] + (A2 @ v[m - 2] if m >= 2 else 0.0)
        lam[m] = r[0]
        rhs = np.einsum("j,jn->n", lam[1:m + 1], v[m - 1::-1][:m]) - r
        v[m, 1:] = rhs[1:] * inverse[1:]
    p = v @ model.g  # v^T g, term by term
    q = np.array([np.dot(v[:m + 1, :].ravel(), v[m::-1, :].ravel()) for m in range(order + 1)])  # v^T v
    return lam, _series_log(p) - _series_log(q)


def _series_log(f):
    """Power-series coefficients of ``log f`` for ``f[0] = 1`` (from ``L' f = f'``)."""
    L = np.zeros(f.size)
    for m in range(1, f.size):
        L[m] = f[m] - np.dot(np.arange(1, m) * L[1:m], f[m - 1:0:-1]) / m
    return L


class _BranchTransform(_Transform):
    """The transform of the slowest branch alone (valid for tau >= BRANCH_FROM/mu_1), from the
    power series of :func:`_branch_coefficients`: one term per wavenumber, ``lam[j, 0]`` and
    ``amp[j, 0]``. ``converged`` turns False when a wavenumber is beyond what the series can give;
    the caller then takes the modal transform."""

    converged: bool = True

    @cached_property
    def _coefficients(self):
        """:func:`_branch_coefficients`, once per transform (its stages share them)."""
        return _branch_coefficients(self.model, self.Pe)

    def extend(self, J: int):
        """The branch's terms up to j = J; from the first wavenumber where its series has not
        converged on, the modal terms (the same function of k: mixing the two is exact)."""
        start = self.lam.shape[0]
        if J + 1 <= start:
            return
        if self.converged:
            scale, lam_c, ell_c = self._coefficients
            y = -1j * (2.0 * np.pi * np.arange(start, J + 1) / self.period) / scale
            if np.max(np.abs(y)) > BRANCH_REACH:  # past the radius of convergence: the modal terms
                self.converged = False
                super().extend(J)
                return
            powers = y[:, None] ** np.arange(lam_c.size)[None, :]
            # the exponent at tau_min, and the size of its last terms up to 2 tau_min (a piece of
            # the residence-time window spans at most PIECE_RATIO)
            exponent = powers @ (ell_c - self.tau_min * lam_c)
            last = np.max(np.abs(powers[:, -4:] * ell_c[-4:]), axis=1) \
                + 2.0 * self.tau_min * np.max(np.abs(powers[:, -4:] * lam_c[-4:]), axis=1)
            negligible = exponent.real + 10.0 * last < BRANCH_NEGLIGIBLE  # below 1e-20: 0
            if np.all((last <= BRANCH_TERM_TOL) | negligible):
                lam = np.where(negligible, 0.0, powers @ lam_c)[:, None]
                amp = np.where(negligible, 0.0, np.exp(powers @ ell_c))[:, None]
                self._append(lam, amp)
                return
            self.converged = False
        super().extend(J)


@dataclass
class _FixedTimeTransform:
    """``cbar_hat(k_j, tau)`` for k_j = 2 pi j / P at one time ``tau`` (what one distribution
    needs), by the matrix exponential (:func:`_fixed_time_terms`) instead of the modal terms of
    :class:`_Transform`, whose eigendecompositions pay for every other time."""

    model: MomentModel
    Pe: float
    period: float
    tau: float
    values: np.ndarray = field(default_factory=lambda: np.zeros(0, complex))
    #: threads its matrix exponentials are shared over (None: :data:`THREADS`)
    threads: int | None = None

    def extend(self, J: int):
        """Compute the coefficients up to j = J (those not yet computed), in the fixed blocks of
        :func:`_block_end`, each block's adiabatic elimination set by its last wavenumber whether
        or not the block is computed whole: a coefficient is then the same bits whichever calls
        computed it (the check basis grows in steps that depend on the threads' timing,
        :class:`_CheckAhead`)."""
        first = self.values.size
        while first <= J:
            end = _block_end(first)
            j = np.arange(first, min(end, J) + 1)
            block = _fixed_time_terms(self.model, self.Pe, 2.0 * np.pi * j / self.period, self.tau, self.threads,
                                      2.0 * np.pi * end / self.period)
            self.values = np.concatenate([self.values, block])
            first = int(j[-1]) + 1

    def at(self, tau, J: int, first: int = 0):
        """Coefficients (J+1 - first, 1) at ``tau``, which must be the transform's time."""
        if not np.all(np.asarray(tau) == self.tau):
            raise ValueError("a fixed-time transform is evaluated at its own time only")
        return self.values[first:J + 1, None]


def _transform_at(model: MomentModel, Pe: float, period: float, tau: float):
    """The transform for the one time ``tau``: the branch transform past :data:`BRANCH_FROM`
    mixing times, else :class:`_FixedTimeTransform`."""
    if tau * float(model.rates[1]) >= BRANCH_FROM:
        return _BranchTransform(model, Pe, period, tau)
    return _FixedTimeTransform(model, Pe, period, tau)


def _transform(model: MomentModel, Pe: float, period: float, tau_min: float, shared: _SharedModes | None = None,
               rung: int = 0) -> _Transform:
    """The branch transform where every time is past :data:`BRANCH_FROM` mixing times (cheap:
    no eigendecomposition while its series converges), else the modal one; ``shared``, ``rung``
    see :class:`_Transform`."""
    kind = _BranchTransform if tau_min * float(model.rates[1]) >= BRANCH_FROM else _Transform
    return kind(model, Pe, period, tau_min, shared=shared, rung=rung)


def _tail(coefficients):
    """CDF truncation error estimate: ``sum |c_j|/(pi j)`` over the last octave of terms
    (an upper bound of the rest when the coefficients decay), per column."""
    J = coefficients.shape[0] - 1
    j = np.arange(J // 2 + 1, J + 1)
    return np.sum(np.abs(coefficients[j]) / (np.pi * j)[:, None], axis=0)


# ------------------------------------------------------------------------ distribution
@dataclass(frozen=True)
class Distribution:
    """The depth-averaged concentration cbar(X) at one time (X in units of h, moving frame).

    ``X``, ``density`` on a uniform grid over the support; ``cdf`` there; ``method`` "modal" or
    "shear-kernel"; ``terms`` Fourier terms used (0 for the kernel); ``error`` the estimated
    error of the CDF (truncation, plus the coarse-versus-fine basis difference when checked, but
    not with ``at``, where the basis check goes into ``quantile_error``); ``quantile_error`` the
    estimated error of the positions asked for with ``concentration(..., at=q)``, in standard
    deviations (nan when none were asked for).
    :meth:`cdf_at` evaluates the CDF exactly anywhere, :meth:`quantile` inverts it.
    """

    tau: float
    Pe: float
    X: np.ndarray
    density: np.ndarray
    cdf: np.ndarray
    method: str
    terms: int
    error: float
    mean: float
    variance: float
    third: float
    _cdf: object = field(repr=False)
    quantile_error: float = math.nan
    #: the exact (Aris) variance at ``tau`` of the depth basis the answer stands on (the one that
    #: gave the series' mass-carrying coefficients; the kernel's: the layer's), units of h^2: what
    #: the caller compares with an independent sigma to see whether the basis carries the scene
    exact_variance: float = math.nan

    @property
    def skewness(self) -> float:
        """Skewness of the distribution; NaN where its variance is not positive (a series far
        from converged, e.g. Pe = 1e4 at tau mu_1 = 1e-3, whose density is not a density: its
        ``error`` says so), rather than a complex number."""
        return self.third / self.variance**1.5 if self.variance > 0.0 else math.nan

    def cdf_at(self, X) -> np.ndarray:
        """Fraction of the tracer at positions < X."""
        return self._cdf(np.atleast_1d(np.asarray(X, dtype=float)))

    def quantile(self, q) -> np.ndarray:
        """Positions X_q with ``F(X_q) = q`` (q in (0, 1)) on the exact CDF: bracketed by the grid
        (or outwards past it, :meth:`_beyond_the_grid`), then Newton steps with the exact density (4-6 evaluations of the series where bisection to
        rounding took 60, measured 15 % of a scene's time); a step that would leave the bracket,
        or meets a density <= 0 (a CDF that ripples), bisects instead."""
        q = np.atleast_1d(np.asarray(q, dtype=float))
        i = np.clip(np.searchsorted(self.cdf, q), 1, self.X.size - 1)
        # the grid CDF is exact at the nodes, so the root lies in [lo, hi] unless the CDF ripples
        lo, hi = self.X[i - 1].copy(), self.X[i].copy()
        F_lo, F_hi = self.cdf[i - 1].copy(), self.cdf[i].copy()
        self._beyond_the_grid(q, lo, hi, F_lo, F_hi)
        f_lo = F_lo - q
        with np.errstate(divide="ignore", invalid="ignore"):
            x = np.where(F_hi > F_lo, lo - f_lo * (hi - lo) / (F_hi - F_lo), 0.5 * (lo + hi))
        x = np.clip(x, lo, hi)
        resolution = np.maximum(QUANTILE_WIDTH * (hi - lo), 4.0 * EPS * np.abs(x))
        for _ in range(QUANTILE_STEPS):
            F, density = self._cdf(x, True)
            f = F - q
            lo, hi = np.where(f < 0.0, x, lo), np.where(f < 0.0, hi, x)
            with np.errstate(divide="ignore", invalid="ignore"):
                step = f / density
            newton = x - step
            ok = (density > 0.0) & (newton > lo) & (newton < hi)
            x_next = np.where(ok, newton, 0.5 * (lo + hi))
            # a Newton step below the resolution ends it whether or not x - step lands strictly
            # inside the bracket: at the root, x is the bracket's end and x - step rounds to it
            # (requiring it inside sent a converged position back to bisect from the bracket's
            # middle, 20-30 evaluations more, to the same position)
            done = (f == 0.0) | ((density > 0.0) & (np.abs(step) <= resolution)) | (hi - lo <= resolution)
            x = np.where(done, x, x_next)
            if np.all(done):
                break
        return x

    def _beyond_the_grid(self, q, lo, hi, F_lo, F_hi):
        """Brackets (in place) the positions whose q lies beyond the grid's CDF at either end:
        outwards in steps of the grid's span, doubling, on the exact CDF. The grid holds the flow's
        reach; the short-time kernel's Gaussians can reach past it (found: Savage–Dai alpha = 0.5,
        uniform, Pe = 1e4, tau mu_1 = 1e-3, where the grid's CDF ended at 0.9954 and positions
        above it came back as the grid's end, F - q = 4.6e-3, unsaid)."""
        span = float(self.X[-1] - self.X[0])
        for j in np.flatnonzero((q > self.cdf[-1]) | (q < self.cdf[0])):
            up = q[j] > self.cdf[-1]
            edge, F_edge = (self.X[-1], self.cdf[-1]) if up else (self.X[0], self.cdf[0])
            step = span
            for _ in range(BEYOND_STEPS):
                far = edge + step if up else edge - step
                F_far = float(self._cdf(np.array([far]))[0])
                if (F_far >= q[j]) if up else (F_far <= q[j]):
                    break
                edge, F_edge, step = far, F_far, 2.0 * step
            else:  # no bracket: left at the grid's end, as before
                continue
            lo[j], hi[j], F_lo[j], F_hi[j] = (edge, far, F_edge, F_far) if up else (far, edge, F_far, F_edge)


def flow_bounds(layer: Layer, Pe: float, tau: float):
    """Where the tracer can be at tau (moving frame): between the bed and surface displacements
    ``Pe tau w_min``, ``Pe tau w_max``, widened by the axial-diffusion tails."""
    tail = TAIL_WIDTHS * math.sqrt(2.0 * layer.Dt_tail * tau)
    return Pe * tau * layer.w_min - tail, Pe * tau * layer.w_max + tail


#: Why the positions are refused where a depth basis's variance is not positive.
UNRESOLVED_RELEASE = "the depth basis's variance is not positive (it does not resolve the release)"


def _window(layer: Layer, Pe: float, tau: float):
    """The support used for the series at tau (moving frame): the flow bounds intersected with
    the moment window, or the flow bounds alone where the basis's variance is not positive (see
    :func:`_lab_windows`)."""
    lo, hi = flow_bounds(layer, Pe, tau)
    m1, S2, Sd = layer.model.parts(np.array([tau]))
    mean = Pe * m1[0]
    variance = Pe**2 * (S2[0] - m1[0] ** 2) + Sd[0]
    if not variance > 0.0:
        return lo, hi
    sd = math.sqrt(variance)
    return max(lo, mean - WINDOW_SD * sd), min(hi, mean + WINDOW_SD * sd)


def _series_moments(psi, P):
    """Mean, second and third moment about the centre of [-P/2, P/2] of the density
    ``(1/P)(1 + 2 Re sum_j psi_j e^(i k_j u))``, integrated term by term in closed form."""
    j = np.arange(1, psi.size)
    k = 2.0 * np.pi * j / P
    sign = np.where(j % 2 == 0, 1.0, -1.0)
    p = psi[1:]
    m1 = (2.0 / P) * np.sum(np.real(p * (-1j * P * sign / k)))
    m2 = P**2 / 12.0 + (2.0 / P) * np.sum(np.real(p * (2.0 * P * sign / k**2)))
    m3 = (2.0 / P) * np.sum(np.real(p * (2j * sign * (-(P / 2.0) ** 3 / k + 3.0 * P / k**3))))
    return m1, m2, m3


def _series_distribution(psi, a, P, tau, Pe, points, error, method="modal"):
    centre = a + 0.5 * P
    J = psi.size - 1
    j = np.arange(1, J + 1)
    k = 2.0 * np.pi * j / P
    sign = np.where(j % 2 == 0, 1.0, -1.0)
    p = psi[1:]

    def cdf(X, with_density=False):
        u = np.asarray(X, dtype=float) - centre
        phase = np.exp(1j * np.outer(u, k))
        series = (phase - sign[None, :]) / (1j * k[None, :])
        value = (u + 0.5 * P) / P + (2.0 / P) * np.real(series @ p)
        # outside the period the series repeats itself; the tracer is not there
        inside = (u >= -0.5 * P) & (u <= 0.5 * P)
        value = np.where(u < -0.5 * P, 0.0, np.where(u > 0.5 * P, 1.0, value))
        if not with_density:
            return value
        return value, np.where(inside, (1.0 + 2.0 * np.real(phase @ p)) / P, 0.0)

    M = max(points, 2 * J + 2)
    X = a + P * np.arange(M + 1) / M
    u = X - centre
    # on the grid e^(i k_j u_m) = (-1)^j e^(2 pi i j m/M): both sums are inverse FFTs
    m_index = np.arange(M + 1) % M
    spectrum = np.zeros(M, complex)
    spectrum[1:J + 1] = p * sign
    density = (1.0 + 2.0 * np.real(M * np.fft.ifft(spectrum)[m_index])) / P
    spectrum[1:J + 1] = p * sign / (1j * k)
    constant = np.sum(p * sign / (1j * k))  # the terms of e^(i k_j a)
    F = (u + 0.5 * P) / P + (2.0 / P) * np.real(M * np.fft.ifft(spectrum)[m_index] - constant)
    m1, m2, m3 = _series_moments(psi, P)
    mean = centre + m1
    variance = m2 - m1**2
    third = m3 - 3.0 * m1 * m2 + 2.0 * m1**3
    return Distribution(tau=float(tau), Pe=float(Pe), X=X, density=density, cdf=F, method=method, terms=J,
                        error=float(error), mean=float(mean), variance=float(variance), third=float(third), _cdf=cdf)


def _modal(layer: Layer, Pe: float, tau: float, points: int, tol: float, check: bool, at=None):
    a, b = _window(layer, Pe, tau)
    P = b - a
    m1, S2, Sd = layer.model.parts(np.array([tau]))
    mean_aris, variance = Pe * m1[0], Pe**2 * (S2[0] - m1[0] ** 2) + Sd[0]
    if not variance > 0.0:  # S2 and m1^2 cancel: a point release this early is below the basis's reach
        raise ValueError(UNRESOLVED_RELEASE)
    sd = math.sqrt(variance)
    centring = lambda J: np.exp(1j * 2.0 * np.pi * np.arange(J + 1) / P * (a + 0.5 * P))  # noqa: E731

    def positions(phi):
        """The positions asked for and the density there (on the series' grid)."""
        series = _series_distribution(phi * centring(phi.size - 1), a, P, tau, Pe, 2, 0.0)
        found = series.quantile(at)
        return found, np.interp(found, series.X, series.density)

    # positions: the matrix exponential at tau (about half the cost; its rounding, about
    # 2^22 eps = 9e-10 of the slowest modes at most, is inside their 1e-7 sd: measured, within
    # 1.6e-10 sd of the modes' positions over bench_distribution's 128 scenes, 8e-10 over 39 others). The whole curve keeps the
    # eigendecompositions: its tolerance goes down to 1e-12 and its error includes the series'
    # agreement with the exact moments, which the squarings' rounding can spoil on a fine basis
    # (measured, an 80-function basis, 18 squarings: 3.5e-9, against 1.8e-11 by the modes)
    transform = _transform(layer.model, Pe, P, tau) if at is None else _transform_at(layer.model, Pe, P, tau)
    ahead = _CheckAhead.start(layer, Pe, P, tau) if at is not None else None
    changes, stages, previous, settled, J_mass, tail_mass = [], [], None, math.nan, None, math.nan
    try:
        for J in (TERMS if at is None else POSITION_TERMS):
            if ahead is not None:  # (then the working transform is a fixed-time one too: tau mu_1 < BRANCH_FROM)
                if J_mass is None:  # the check will mend at least up to here (J_mass >= J, or J is the last)
                    ahead.follow(J)
                transform.threads = 1 if ahead.busy() else None  # a core each while the check grows, else both
            transform.extend(J)
            phi = transform.at(tau, J)[:, 0]
            tail = float(_tail(phi[:, None])[0])
            if at is None:
                if tail < tol:
                    break
                continue
            stages.append(J)
            if J_mass is None and tail < CHECK_GATE and J >= TERMS[0]:
                J_mass, tail_mass = J, tail
            # the positions asked for, in standard deviations: they converge much faster than the
            # CDF bound over every position, which the sharp fronts set (see _LabSeries); that bound
            # moves a position by at most tail/density (where the density is not near 0), which
            # lets a series converged everywhere stop at once
            located, density = positions(phi)
            found = located / sd
            if previous is not None:
                changes.append(np.abs(found - previous))
            floor = float(np.min(density)) * sd
            previous, settled = found, _settled(changes, stages, tail / floor if floor > 1e-3 else math.inf)
            if tail < LOCAL_GATE and settled < tol:
                break
    except BaseException:
        if ahead is not None:  # not wanted any more: it stops after its current block
            ahead.stopped = True
        raise
    error = tail
    moments = layer.model
    if at is not None and layer.check is not None and tau * layer.mu1 >= BRANCH_FROM:
        # mixed: the distribution is its cumulants', so the two bases' first three moments tell
        # their difference (measured, see _moment_gap); no eigendecompositions of the check basis
        settled += _mixed_basis_error(layer, Pe, tau)
    elif at is not None and layer.check is not None:
        # the positions mode: the basis check goes into quantile_error, and the coefficients that
        # carry the mass are the check basis's (``error`` stays the truncation bound)
        phi, basis = _checked_positions(layer, Pe, P, tau, phi, J_mass or J, tail_mass, positions,
                                        located, density, None if ahead is None else ahead.finish())
        settled += basis / sd
        moments = layer.check
    elif check and layer.check is not None:
        fine = _transform(layer.check, Pe, P, tau)
        fine.extend(J)
        difference = np.abs(fine.at(tau, J)[:, 0] - phi)[1:]
        error += float(np.sum(difference / (np.pi * np.arange(1, J + 1))))
    out = _series_distribution(phi * centring(J), a, P, tau, Pe, points, error)
    # Consistency with the exact moments of the basis that gave the mass-carrying coefficients
    # (cheap): a series that has aliased or lost mass shows here even when its coefficients have
    # decayed.
    if moments is not layer.model:
        m1, S2, Sd = moments.parts(np.array([tau]))
        mean_aris, variance = Pe * m1[0], Pe**2 * (S2[0] - m1[0] ** 2) + Sd[0]
    mismatch = abs(out.mean - mean_aris) / sd + abs(out.variance / variance - 1.0)
    return replace(out, error=max(error, float(mismatch)),
                   quantile_error=max(settled, float(mismatch)) if at is not None else math.nan,
                   exact_variance=float(variance))


#: The basis check of the positions mode replaces the coefficients up to the first stage whose
#: CDF bound is below this (those that carry the mass) by the check basis's.
CHECK_GATE = 1e-4


class _CheckAhead:
    """The positions' check basis (:func:`_checked_positions`) grown on the other core while the
    working series grows on the calling thread, one thread each: it mends the coefficients up to
    ``J_mass``, which is at least every stage the working series has reached while it was not yet
    known (:meth:`follow`), so nothing computed ahead is wasted. The task goes back to the pool
    whenever it has caught up (it never waits in a worker, so the working series can take both
    threads meanwhile, :meth:`busy`), and :meth:`finish` stops it between blocks of
    :data:`AHEAD_BLOCK` wavenumbers and hands the rest to both threads. Only this task touches
    the transform until :meth:`finish` returns it. Measured side by side over
    bench_distribution's 128 scenes: benchmarks/results/distribution.md section 13."""

    def __init__(self, fine: _FixedTimeTransform):
        self.fine, self.target, self.stopped = fine, POSITION_TERMS[0], False
        fine.threads = 1
        self.task = _pool().submit(self._grow)

    @classmethod
    def start(cls, layer: Layer, Pe: float, P: float, tau: float):
        """The check started, or None where the positions have none before mixing or there is no
        second thread."""
        if layer.check is None or tau * layer.mu1 >= BRANCH_FROM or THREADS < 2:
            return None
        fine = _transform_at(layer.check, Pe, P, tau)
        return cls(fine) if isinstance(fine, _FixedTimeTransform) else None

    def _grow(self):
        while not self.stopped and self.fine.values.size <= self.target:
            self.fine.extend(min(self.target, self.fine.values.size - 1 + AHEAD_BLOCK))

    def follow(self, J: int):
        """The working series is at stage J: grow the check up to it (a task that read the old
        target as it ended leaves the rest to :meth:`finish`)."""
        self.target = max(self.target, J)
        if self.task.done():
            self.task.result()  # its error, if it failed, here
            self.task = _pool().submit(self._grow)

    def busy(self) -> bool:
        return not self.task.done()

    def finish(self) -> _FixedTimeTransform:
        self.stopped = True
        self.task.result()
        self.fine.threads = None
        return self.fine


#: Wavenumbers the check basis grows by at a time ahead of the working series (the stages add
#: 16 at first): :meth:`_CheckAhead.finish` waits for at most one such block.
AHEAD_BLOCK = 16


def _block_end(j: int) -> int:
    """The last wavenumber of the fixed block holding j (:meth:`_FixedTimeTransform.extend`): 0..32,
    then octaves up to 256 (33..64, 65..128, 129..256), then :data:`EIG_BLOCK` at a time (the
    matrices' memory), so that the positions' stages (32, 48, 64, 96, 128, 192, 256, 384, ...)
    take the calls they did before the blocks were fixed (one each up to 512), and no partial
    block's elimination is set by a wavenumber more than twice its own. (Blocks of 16 instead
    made the positions 1.2 times slower: a thread hand-over every 8 matrices.)"""
    j = int(j)
    if j <= POSITION_TERMS[0]:
        return POSITION_TERMS[0]
    if j <= 256:
        return 1 << (j - 1).bit_length()
    return -(-j // EIG_BLOCK) * EIG_BLOCK


def _checked_positions(layer: Layer, Pe: float, P: float, tau: float, phi, J_mass: int, tail_mass: float,
                       positions, before, density, fine=None):
    """The positions mode's basis check before mixing (the depth basis can be too coarse where
    the series has converged: measured, Hwang–Hogg (0.8, 0.2, 0.8) at Pe = 1e4, tau mu_1 = 0.3,
    the 24-function basis's 5 % position 3e-5 sd off, its series settled to 3e-8). The first
    ``J_mass`` coefficients, which carry the mass, come from the check basis (one block of
    eigendecompositions, not the whole series); the rest stay. Returns the coefficients so
    mended and the estimated basis error of the positions (units of h): how far the mending moved
    them, plus what the mended terms' relative change, applied to the rest of the series (whose
    CDF weight is at most ``tail_mass``), could still move them. ``positions`` the function giving
    the positions and the density there; ``before``, ``density`` its values for ``phi``; ``fine``
    the check basis's transform where some of it is known already (:class:`_CheckAhead`)."""
    fine = _transform_at(layer.check, Pe, P, tau) if fine is None else fine
    fine.extend(J_mass)
    low = fine.at(tau, J_mass)[:, 0]
    mended = phi.copy()
    mended[:J_mass + 1] = low
    after, _ = positions(mended)
    relative = float(np.sum(np.abs(low - phi[:J_mass + 1])) / max(np.sum(np.abs(phi[:J_mass + 1])), 1e-300))
    floor = float(np.min(density))
    rest = 0.0 if J_mass >= phi.size - 1 else (relative * tail_mass / floor if floor > 0.0 else math.inf)
    return mended, _mending_safety(layer, tau) * float(np.max(np.abs(after - before))) + rest


def _mending_safety(layer: Layer, tau: float) -> float:
    """The factor on what mending from the check basis moved (the positions' check and the
    arrivals'): :data:`BASIS_SAFETY`, and :data:`ROUGH_SAFETY` too for a release at one height not
    yet smoothed at the check basis's own scale (mode N/2 not decayed: the bases converge like
    N^-1 there, not N^-2)."""
    return BASIS_SAFETY * layer.basis_safety * (ROUGH_SAFETY if _rough(layer, tau) else 1.0)


def _rough(layer: Layer, tau: float) -> bool:
    """A release at one height not yet smoothed by depth diffusion at the check basis's own scale
    (its mode N/2 not decayed by tau)."""
    if layer.release_s is None or layer.check is None:
        return False
    return tau * float(layer.check.rates[layer.check.rates.size // 2]) < 1.0


def _mixed_basis_error(layer: Layer, Pe: float, tau: float) -> float:
    """Past :data:`BRANCH_FROM` mixing times, how far the bases' 5-95 % positions can be apart,
    in standard deviations, with the basis safety: twice :func:`_moment_gap` (the positions add
    it to their settled change; the arrivals' check scales it to F)."""
    return 2.0 * BASIS_SAFETY * layer.basis_safety * _moment_gap(layer, Pe, tau)


def _moment_gap(layer: Layer, Pe: float, tau: float) -> float:
    """How far the 5-95 % positions of the two bases can be apart once mixed (tau mu_1 >=
    BRANCH_FROM, near-Gaussian), in standard deviations, from their exact Aris moments:
    ``|d mean|/sd + 2 |d sd|/sd + |d skewness|`` (the Cornish–Fisher positions move by ``d mean/sd
    + z d sd/sd + (z^2 - 1)/6 d skewness``, z = 1.645). Measured against the mending check over 5
    shapes x 3 releases x Pe 1e2, 1e4 x tau mu_1 40 .. 1e6: where that check saw anything above its
    own 1e-10 noise (Savage–Dai alpha = 0.5, a point release: 6e-10 .. 7e-8) it was within twice
    this gap; elsewhere the gap is at rounding (1e-14)."""
    tau = np.array([tau])
    M1, var, third = layer.model.central_moments(tau, Pe)
    M1f, varf, thirdf = layer.check.central_moments(tau, Pe)
    if not (var[0] > 0.0 and varf[0] > 0.0):  # as in _modal: a basis that cannot carry the release
        raise ValueError(UNRESOLVED_RELEASE)
    sd, sdf = math.sqrt(var[0]), math.sqrt(varf[0])
    return float(abs(M1[0] - M1f[0]) / sd + 2.0 * abs(sdf / sd - 1.0) + abs(third[0] / sd**3 - thirdf[0] / sdf**3))


#: The check basis's own error is not known: where the basis converges algebraically (N^-p) the
#: difference of the two (24 and 32 functions) understates the finer one's error by
#: 1/((32/24)^p - 1), 1.3 for p = 2. Measured (benchmarks/results/distribution.md, 112 scenes):
#: without this factor 2 of the estimates fell short of the error against a 48-function
#: reference, by 1 and 17 % (a release at the bed, tau mu_1 = 1e-5).
BASIS_SAFETY = 2.0
#: Extra factor on it for a release at one height before depth diffusion has smoothed it at the
#: check basis's scale (``tau mu_(N/2) < 1``): the delta's coefficients do not decay with N, the
#: bases converge like N^-1, and 1/((40/32) - 1) = 4 against 1.8 for N^-2. Measured against an
#: 80/88-function reference at tau mu_1 = 1e-5, Pe = 100: the plain estimate fell short by up to
#: 3.3 times (Couette, surface release: 1.5e-5 against 5.0e-5 sd). With it, over four shapes x
#: tau mu_1 = 1e-5 .. 1e-2 x Pe = 1e2, 1e3 (surface releases, 32 scenes) two still fall short:
#: that one by 1.7 times (3.0e-5 against 5.0e-5) and Bagnold at 1e-4, Pe = 1e3, by 8 %; the
#: others are 1 to 13 times above the actual error.
ROUGH_SAFETY = 2.0


# ------------------------------------------------------------------------ short-time kernel
#: The kernel's CDF error in units of tau mu_1. Measured against converged series (48 functions,
#: tolerance 1e-12) over six power-family shapes, tau mu_1 from 1e-5 to 1e-2, Pe from 1e2 to 1e4
#: (benchmarks/results/distribution.md, section 9): 0.0 to 35 tau mu_1, the largest for Savage–Dai
#: alpha = 0.5 (D diverges at the surface) at large Pe, 24 for Bagnold at Pe = 100 (axial
#: diffusion), mostly 0.1 to 10 (before :func:`_excursion`, up to 46).
KERNEL_ERROR_FACTOR = 50.0
#: Graded panels about the split depth: ratio and count per side, Gauss–Legendre points each.
KERNEL_RATIO, KERNEL_PANELS, KERNEL_POINTS = 0.3, 18, 10
#: Depths closer to the surface than this are evaluated there (the kernel's drift may diverge
#: at s = 0; the layer above it carries 1e-12 of a uniform release).
KERNEL_SURFACE = 1e-12


def _excursion(profile, tau, s):
    """The depths a tracer from s samples over tau: ``s -+ sqrt(2 Dt(s) tau)``, clipped to [0, 1].
    Next to a surface where D diverges (alpha < 1) ``Dt(s)`` is unbounded, and so was the kernel
    that used it (Savage–Dai alpha = 0.5, Pe = 1e4, tau mu_1 = 1e-3: a variance of 358 h^2 against
    the exact 0.25, 0.5 % of its mass beyond the flow's reach); over the clipped interval the
    averages are finite. Solving ``delta^2 = 2 <Dt> tau`` self-consistently instead (1 to 8
    fixed-point steps) changed the kernel's CDF error by at most 3.3 tau mu_1 (of 0.1 .. 35; most
    by < 0.4) over 40 scenes of section 9 of benchmarks/results/distribution.md, for 1.2 to 3
    times the time."""
    delta = np.sqrt(2.0 * profile.Dt(s) * tau)
    return np.maximum(s - delta, 0.0), np.minimum(s + delta, 1.0)


def _kernel_parts(profile, Pe, tau, s):
    """Mean and standard deviation of a tracer's position after tau from depth s (moving frame),
    to second order in tau (see the module docstring), written with the depths the tracer samples
    (:func:`_excursion`) so that they stay bounded where the expansion stops holding (next to a
    surface where D vanishes or diverges): the axial diffusivity is Dt averaged over them, the
    shear's spread ``|w'| delta`` is half the range of w over them, and the Ito drift term is capped
    at that spread's displacement. In the interior these are the local expansion's to O(delta^2)."""
    lo, hi = _excursion(profile, tau, s)
    spread = 0.5 * (profile.w(lo) - profile.w(hi))  # w decreases with s
    drift = np.clip(0.5 * tau**2 * profile.drift(s), -tau * spread, tau * spread)
    mean = Pe * (tau * profile.w(s) + drift)
    # 2 Dt tau + (2/3) Pe^2 Dt w'^2 tau^3 in the interior, where spread = |w'| sqrt(2 Dt tau)
    var = 2.0 * profile.mean_Dt(lo, hi) * tau + (Pe * tau * spread) ** 2 / 3.0
    return mean, np.sqrt(var)


def _graded(split):
    """Nodes and weights on [0, 1] for each split depth (rows), graded towards the split."""
    xg, wg = gauss_legendre_01(KERNEL_POINTS)
    r = KERNEL_RATIO ** np.arange(KERNEL_PANELS + 1)  # 1 ... small: distances as fractions
    edges = np.concatenate([r, [0.0]])  # from 1 down to 0
    lo, hi = edges[1:], edges[:-1]  # panel [lo, hi] in fraction of the side length
    t = (lo[:, None] + (hi - lo)[:, None] * xg[None, :]).ravel()
    wt = ((hi - lo)[:, None] * wg[None, :]).ravel()
    split = split[:, None]
    left = split - split * t[None, :]
    right = split + (1.0 - split) * t[None, :]
    nodes = np.concatenate([left, right], axis=1)
    weights = np.concatenate([split * wt[None, :], (1.0 - split) * wt[None, :]], axis=1)
    return nodes, weights


def _kernel(layer: Layer, Pe: float, tau: float, points: int):
    from scipy.special import ndtr

    profile = layer.profile
    a, b = flow_bounds(layer, Pe, tau)
    X = np.linspace(a, b, points + 1)

    def evaluate(X, with_density=False):
        X = np.asarray(X, dtype=float)
        s, wts = _graded(profile.depth_of(X / (Pe * tau)))
        s = np.clip(s, KERNEL_SURFACE, 1.0)
        mean, sd = _kernel_parts(profile, Pe, tau, s)
        z = (X[:, None] - mean) / sd
        F = np.sum(wts * ndtr(z), axis=1)
        if not with_density:
            return F
        f = np.sum(wts * np.exp(-0.5 * z * z) / (math.sqrt(2.0 * math.pi) * sd), axis=1)
        return F, f

    F, density = evaluate(X, with_density=True)
    # moments of the Gaussian mixture, on a fixed graded rule in s (towards the surface)
    s, wts = _graded(np.array([0.0]))
    s, wts = np.clip(s[0], KERNEL_SURFACE, 1.0), wts[0]
    mean_s, sd_s = _kernel_parts(profile, Pe, tau, s)
    mean = np.sum(wts * mean_s)
    d = mean_s - mean
    variance = np.sum(wts * (d * d + sd_s**2))
    third = np.sum(wts * (d**3 + 3.0 * sd_s**2 * d))
    exact = exact_variance(layer, Pe, tau)
    error = max(KERNEL_ERROR_FACTOR * tau * layer.mu1, _kernel_spread_gap(exact, variance))
    return Distribution(tau=float(tau), Pe=float(Pe), X=X, density=density, cdf=F, method="shear-kernel", terms=0,
                        error=float(error), mean=float(mean), variance=float(variance), third=float(third),
                        _cdf=evaluate, exact_variance=exact)


def exact_variance(layer: Layer, Pe: float, tau: float) -> float:
    """The layer's exact (Aris) variance at tau (units of h^2; nan where it overflows)."""
    with np.errstate(invalid="ignore", over="ignore"):
        return float(layer.model.variance(np.array([tau]), Pe)[0])


def _kernel_spread_gap(exact: float, variance: float) -> float:
    """How far (relative) the kernel's standard deviation is from the layer's ``exact`` one: the
    kernel's error is at least this. Its stated ``50 tau mu_1`` assumes that mu_1 sets how far
    the tracer has moved across the depth, which a gapless spectrum breaks (Savage–Dai alpha > 3
    without a floor, where the basis's mu_1 is a discretisation's artefact, 1e-7 at alpha = 4):
    there the bulk had mixed and the kernel's positions were 6 standard deviations off, stated
    good to 5e-4. Where the kernel holds this is well below its stated error (0.001 .. 6 tau mu_1
    measured over alpha = 1 .. 2.5, tau mu_1 = 1e-5 .. 1e-2, Pe = 1e2 .. 1e4), but above it for
    alpha = 0.5 at tau mu_1 = 1e-5 (7e-3, where D diverges at the surface)."""
    if not (exact > 0.0 and variance > 0.0):
        return math.inf
    return abs(math.sqrt(variance / exact) - 1.0)


def concentration(layer: Layer, Pe: float, tau: float, points: int = 1024, tol: float | None = None,
                  check: bool = False, method: str | None = None, at=None) -> Distribution:
    """The depth-averaged concentration cbar(X, tau) of a line release (unit mass).

    Parameters: ``layer`` (:func:`power_family_layer`, :func:`table_layer`); ``Pe = v_mean h/D0``;
    ``tau = t D0/h^2`` (> 0); ``points`` grid intervals for ``density``/``cdf`` (at least 2J + 2);
    ``tol`` the CDF truncation tolerance of the series (default :data:`DEFAULT_TOL`); ``check``
    add the coarse-versus-fine basis difference to ``error``; ``method`` force "modal" or
    "shear-kernel" (default: the kernel for a uniform release below :data:`KERNEL_BELOW`
    ``/mu_1``, and the series there too where the kernel's spread is off the exact one,
    :func:`_kernel_spread_gap`, the smaller error kept; the modal series otherwise); ``at``
    probabilities whose positions are wanted: the series then grows until those positions have
    settled to ``tol`` standard deviations (default :data:`QUANTILE_TOL`; not until the CDF has
    everywhere), it is tried first at every time (the kernel only where it does better), and
    ``quantile_error`` says how well they have (for the kernel: its CDF error over the density at
    the positions times the standard deviation). Where that is above the layer's
    :attr:`Layer.refine_above` (:data:`REFINE_ABOVE`; a table's :data:`TABLE_REFINE_ABOVE`) and
    the layer has finer bases (:attr:`Layer.finer`), the positions are found again on them, and
    that series is returned (against the short-time kernel: if its estimate is the smaller).
    """
    if not tau > 0.0:
        raise ValueError("tau must be positive")
    layer = resolving_layer(layer, Pe, tau)
    if layer.local is not None:  # a release at one height, early: the mesh where the tracer can be
        layer = layer.local(tau) or layer
    at = None if at is None else np.atleast_1d(np.asarray(at, dtype=float))
    tol = (DEFAULT_TOL if at is None else QUANTILE_TOL) if tol is None else tol
    automatic = method is None
    kernel_possible = layer.release_s is None and layer.profile is not None
    if automatic:
        # for positions the series is always tried first (it may settle where the kernel is only
        # good to ~50 tau mu_1); for the whole curve the kernel is taken at the shortest times
        short = kernel_possible and tau * layer.mu1 < KERNEL_BELOW and at is None
        method = "shear-kernel" if short else "modal"
    if method == "shear-kernel":
        if not kernel_possible:
            raise ValueError("the short-time kernel needs a power-family layer and a uniform release")
        kernel = _with_kernel_error(_kernel(layer, Pe, tau, points), at, layer)
        if not (automatic and kernel.error > KERNEL_ERROR_FACTOR * tau * layer.mu1):
            return kernel
        # the kernel's spread is off the exact one (_kernel_spread_gap): the series, where better
        series = _modal(layer, Pe, tau, points, tol, True, None)
        return series if series.error < kernel.error else kernel
    # at small times the basis itself may be too coarse for the oscillations across the depth,
    # which the truncation estimate cannot see: compare with the check basis there
    check = check or tau * layer.mu1 < CHECK_BELOW
    best = _modal(layer, Pe, tau, points, tol, check, at)
    judged = best.error if at is None else best.quantile_error
    if automatic and kernel_possible and judged > FALLBACK_ERROR and tau * layer.mu1 < FALLBACK_BELOW:
        kernel = _with_kernel_error(_kernel(layer, Pe, tau, points), at, layer)
        kernel_judged = kernel.error if at is None else kernel.quantile_error
        if kernel_judged < judged:
            best, judged = kernel, kernel_judged
    # a rough release at one height (_rough) goes to the graded basis from the warning level on, and
    # without the finer Jacobi step: on a point the Jacobi bases do not converge that early, and
    # their difference is no estimate (Couette, a bed release, tau mu_1 = 1e-5, Pe = 100: 32 to 120
    # functions all 5e-5 .. 8.5e-5 sd off, the 32/40 estimate 3.0e-5; the graded basis 1.2e-8 off)
    def on(basis) -> Distribution | None:
        """The same positions on another basis (``layer.finer``, ``layer.graded``), or None where
        it cannot carry them."""
        try:
            return concentration(basis(), Pe, tau, points, tol, check, method, at)
        except (ValueError, ArithmeticError, np.linalg.LinAlgError):
            return None

    graded_first = (automatic and at is not None and layer.graded is not None and judged > ROUGH_REFINE_ABOVE
                    and _rough(layer, tau))
    if graded_first:
        # taken wherever its estimate is finite, as the finer bases are below (the Jacobi estimate it
        # would be judged against is no estimate here); where it fails, the finer step as before
        graded = on(layer.graded)
        if graded is not None and math.isfinite(graded.quantile_error):
            return graded
    if automatic and at is not None and judged > layer.refine_above and layer.finer is not None:
        # the positions may be off where it shows (REFINE_ABOVE): mostly the depth basis (large Pe
        # before mixing, a release at one height), so the same on finer bases. Their series is taken
        # (a finer basis is the better one even where its estimate is not smaller: measured, a
        # Bagnold surface release at tau mu_1 = 1e-5, Pe = 100, estimates 1.4e-4 and 1.5e-4, actual
        # errors 3.4e-4 and 1.1e-4); against the kernel, the smaller estimate. Where it fails
        # (None) the coarse answer stays, with its (large) estimate, and the graded
        # basis below is still tried (returning here had skipped it: a Bagnold surface release at
        # tau mu_1 = 1e-3, Pe = 1e4 came back 7.2 sd off, stated 780)
        refined = on(layer.finer)
        if refined is not None and ((best.method == "modal" and math.isfinite(refined.quantile_error))
                                    or refined.quantile_error < judged):
            best, judged = refined, refined.quantile_error
    if automatic and at is not None and judged > REFINE_ABOVE and layer.graded is not None and not graded_first:
        # a release at one height still off where it shows: the graded flux-form basis, taken
        # where its estimate is smaller. Measured on the 11 bed releases of bench_distribution
        # section 1 that stayed above REFINE_ABOVE (Bagnold, Couette, alpha = 2.5; tau mu_1 = 1e-5
        # .. 0.03; Pe = 1e2, 1e4): estimates 5.5e-4 .. 49 sd -> 6e-8 .. 4e-4, variances against
        # the graded mesh 3e-5 .. 2.4 -> 3e-10 .. 4e-6, for 1-17 s a scene
        graded = on(layer.graded)
        if graded is not None and graded.quantile_error < judged:
            return graded
    return best


def _with_kernel_error(kernel: Distribution, at, layer: Layer) -> Distribution:
    """The kernel with the error of the positions ``at`` (standard deviations, the exact one of
    the layer's moments, as the series' are: the kernel's own was 37 times too large at Savage–Dai
    alpha = 0.5 before :func:`_excursion`, which made its estimate that much too small): its CDF
    error over the density there (times the standard deviation)."""
    if at is None:
        return kernel
    found = kernel.quantile(at)
    variance = float(layer.model.variance(np.array([kernel.tau]), kernel.Pe)[0])
    # the exact density there (a position can lie beyond the grid, where interpolating held the
    # grid end's: 1.3-1.6 times too large at Savage–Dai alpha = 0.5)
    floor = float(np.min(kernel._cdf(found, True)[1])) * math.sqrt(max(variance, 0.0))
    return replace(kernel, quantile_error=kernel.error / floor if floor > 0.0 else math.inf)


def quantiles(layer: Layer, Pe: float, tau: float, q=(0.05, 0.5, 0.95), **options) -> np.ndarray:
    """Positions X_q (units of h, moving frame) of the release at tau: ``concentration(...).quantile(q)``."""
    return concentration(layer, Pe, tau, **options).quantile(q)


# ---------------------------------------------------------------------- residence time
@dataclass(frozen=True)
class ResidenceTime:
    """The residence-time curve at a station X_L (units of h, measured from the release).

    ``tau`` (N,) times (units of h^2/D0) covering the 0.1 %-99.9 % range of arrivals; ``E``
    the net tracer flux through the section over the released mass (1/tau units), ``F`` its
    integral (the fraction passed); ``mean``, ``sd`` of the arrival time; ``p05``, ``p50``,
    ``p95`` the times when 5/50/95 % has passed; ``tanks = mean^2/sd^2`` (tanks in series);
    ``bodenstein = Pe X_L/(D_eff/D0)`` when D_eff was given (nan otherwise); ``error`` the
    estimated error of F at the station: the series truncation plus ``basis_error``;
    ``flux_error`` that of E tau (nan without a curve; ``basis_error`` included, which is F's:
    E's own basis error can be larger at a steep front, measured 70 times on the floored basis,
    alpha 1.5, phi 0.9, tau mu_1 0.1, Pe 4000: 1.2e-4 against 1.7e-6; printed nowhere); ``terms``
    Fourier terms used (the most of any piece); ``basis_error`` the depth basis's estimated
    error of F (:func:`_station_basis_error`; 0 where the layer has no check basis). ``tau``,
    ``E``, ``F`` are empty when no curve was asked for (``points = 0``).
    """

    tau: np.ndarray
    E: np.ndarray
    F: np.ndarray
    mean: float
    sd: float
    p05: float
    p50: float
    p95: float
    tanks: float
    bodenstein: float
    error: float
    terms: int
    flux_error: float = math.nan
    basis_error: float = 0.0
    #: the exact (Aris) variance at t_adv (``X_L/Pe``) of the depth basis the arrivals were
    #: computed on, units of h^2 (as :attr:`Distribution.exact_variance`)
    exact_variance: float = math.nan


def bodenstein(Pe, X_L, D_eff_ratio):
    """Bodenstein number ``Bo = v_mean ell / D_eff = Pe X_L / (D_eff/D0)`` (dimensionless)."""
    return np.asarray(Pe, dtype=float) * np.asarray(X_L, dtype=float) / np.asarray(D_eff_ratio, dtype=float)


def _lab_windows(layer: Layer, Pe: float, tau):
    """Lower and upper edges (lab frame) of where the tracer can be at each tau: the flow
    bounds intersected with the moment window."""
    tau = np.asarray(tau, dtype=float)
    m1, S2, Sd = layer.model.parts(tau)
    mean = Pe * m1 + Pe * tau
    variance = Pe**2 * (S2 - m1**2) + Sd
    # a variance that is not positive is the basis failing to resolve a point release this early
    # (S2 and m1^2 cancel: seen on the floored basis before it was graded to the release,
    # Savage–Dai alpha = 2, a mid-depth release at tau mu_1 = 1e-3, Pe = 1e4): the window is the
    # flow bounds alone, not a point
    with np.errstate(invalid="ignore"):
        sd = np.where(variance > 0.0, np.sqrt(variance), np.inf)
    tail = TAIL_WIDTHS * np.sqrt(2.0 * layer.Dt_tail * tau)
    lo = np.maximum(Pe * tau * (1.0 + layer.w_min) - tail, mean - WINDOW_SD * sd)
    hi = np.minimum(Pe * tau * (1.0 + layer.w_max) + tail, mean + WINDOW_SD * sd)
    return lo, hi


def _crossing(edge, target, tau_lo, tau_hi, iterations=12, grid=64):
    """The tau in [tau_lo, tau_hi] where the increasing ``edge(tau)`` (vectorised in tau) reaches
    target: the bracket from one call on ``grid`` geometric points, then ``iterations`` geometric
    bisections in it (a 1e12 range: to 4e-4 relative, far inside the 16 moment spreads of margin
    the edges carry; each call of the edge costs a moment sum, ~1 ms)."""
    t = np.geomspace(tau_lo, tau_hi, grid + 1)
    above = np.flatnonzero(np.asarray(edge(t)) >= target)
    if above.size == 0:
        return float(tau_hi)
    if above[0] == 0:
        return float(tau_lo)
    lo, hi = float(t[above[0] - 1]), float(t[above[0]])
    for _ in range(iterations):
        mid = math.sqrt(lo * hi)
        if edge(np.array([mid]))[0] < target:
            lo = mid
        else:
            hi = mid
    return hi


#: Times per piece of the arrival window at which F's convergence is judged (geometric).
PIECE_PROBES = 33
#: The global CDF bound (:func:`_tail`) must be below this before a local estimate is believed:
#: a series whose coefficients have not started to decay is not trusted whatever it gives.
LOCAL_GATE = 1e-3


#: The fitted remainder of :func:`_settled` is doubled: measured (a sweep over 110 power-family
#: scenes), where the convergence wanders the fit to two changes fell 4-40 % short at a stage.
SETTLED_SAFETY = 2.0
#: Changes below this are the rounding of a sum of order one over a thousand terms, not a trend.
SETTLED_NOISE = 1e-13
#: A component whose changes grow (it wanders about its limit) is estimated at this many times
#: the larger of its last two changes.
WANDER_FACTOR = 4.0


def _settled(changes, terms, bound: float) -> float:
    """Error estimate of the last of a sequence of series partial sums from the sizes of their
    last two changes, per component (``changes[-2]``, an array or a number, between the stages of
    ``terms[-3]`` and ``terms[-2]`` terms, ``changes[-1]`` between ``terms[-2]`` and
    ``terms[-1]``): the error of each is modelled as ``C J^-p``, p and C fitted to its two
    changes, so its rest is ``d/((J2/J1)^p - 1)``, doubled (:data:`SETTLED_SAFETY`) and never
    less than the last change itself; the largest over the components. An algebraic model,
    because the fronts make the convergence algebraic where it is slow; where it is spectral the
    fitted p is large and the estimate over-estimates, which is safe. A component whose change
    grew is wandering about its limit: :data:`WANDER_FACTOR` times its larger change. ``bound``
    (the global truncation bound) caps it, and is the answer while there are fewer than two
    changes or every component wanders. Measured on scenarios/dem_profile.toml (table, Pe = 6e3,
    tau mu_1 = 0.16, 18 pieces of the residence-time window): above the error against 1024 terms
    at every stage, where the global bound was 100 to 1000 times above it."""
    if len(changes) < 2:
        return bound
    last = np.atleast_1d(np.asarray(changes[-1], dtype=float))
    before = np.atleast_1d(np.asarray(changes[-2], dtype=float))
    J0, J1, J2 = (float(j) for j in terms[-3:])
    a, b = J1 / J0, J2 / J1
    # a component whose changes are at the rounding of its sum has settled (to that rounding)
    noise = float(np.max(np.maximum(last, before), initial=0.0, where=np.maximum(last, before) <= SETTLED_NOISE))
    moving = np.maximum(last, before) > SETTLED_NOISE
    last, before = last[moving], before[moving]
    if last.size == 0:
        return min(bound, noise)
    with np.errstate(divide="ignore"):
        ratio = before / last  # inf where the last change was exactly zero: settled
    # a change that grew by more than p -> 0 allows is a wandering component, not a trend: its
    # error is of the order of its changes (one of 33 probes of F between two of its crossings of
    # the converged value, say); the worst of its last two, times WANDER_FACTOR
    wandering = ~(ratio > math.log(a) / math.log(b))

    def fitted(p):  # the ratio of successive changes for errors C J^-p
        return b**p * (a**p - 1.0) / (b**p - 1.0)

    lo, hi = np.full(ratio.shape, 1e-9), np.full(ratio.shape, 60.0)
    for _ in range(60):
        mid = 0.5 * (lo + hi)
        low = fitted(mid) < ratio
        lo, hi = np.where(low, mid, lo), np.where(low, hi, mid)
    rest = np.where(fitted(60.0) <= ratio, 0.0, SETTLED_SAFETY / (b**lo - 1.0))
    estimate = np.where(wandering, WANDER_FACTOR * np.maximum(last, before), last * np.maximum(1.0, rest))
    if np.all(wandering):  # nothing converges: only the bound is known
        return bound
    return min(bound, max(noise, float(np.max(estimate))))


class _LabSeries:
    """F and E at the station for the times of one piece [t0, t1] of the arrival window: the
    lab-frame Fourier series on the union of the tracer's extents over the piece.

    The series grows through :data:`TERMS` (with ``shared``, on the rung's longer period, through
    :func:`_stages_to` to the same wavenumbers: up to 2048 terms) until its global CDF bound is
    below ``tol``, or F at
    the station, at :data:`PIECE_PROBES` times of the piece, has settled to ``tol``
    (:func:`_settled` on its changes between stages; the global bound below :data:`LOCAL_GATE`),
    and with ``flux`` so has E times tau (E
    converges more slowly, and a curve of it is wanted: ``rtd``, ``fit``); without, F only (the
    summary: percentiles, mean and spread). The station is one point of the CDF, where the series
    converges much faster than its bound over every position (which is set by the sharp fronts:
    measured, 100-1000 times): ``error`` is that local estimate of F's error, ``flux_error`` the
    same of E tau (estimated whether judged or not)."""

    def __init__(self, layer: Layer, Pe: float, X_L: float, t0: float, t1: float, tol: float, flux: bool = True,
                 shared: _SharedModes | None = None, flux_tol: float | None = None):
        flux_tol = tol if flux_tol is None else flux_tol
        probe = np.geomspace(t0, t1, PIECE_PROBES)
        lo, hi = _lab_windows(layer, Pe, probe)
        a, b = float(np.min(lo)), float(np.max(hi))
        extent = b - a
        if shared is None:
            self.P, stages_tried = extent, TERMS
            self.transform = _transform(layer.model, Pe, self.P, t0)
        else:  # the period rounded up to the shared rung, with the stages scaled to the same wavenumbers
            rung = shared.rung(extent)
            self.P = shared.period(rung)
            stages_tried = _stages_to(TERMS[-1] * self.P / extent)
            self.transform = _transform(layer.model, Pe, self.P, t0, shared=shared, rung=rung)
        self.Pe, self.centre, self.u = Pe, a + 0.5 * extent, X_L - (a + 0.5 * extent)
        # the lab-frame coefficients (and those of E) at the probes, extended by the new terms of
        # each stage
        values, rates = np.zeros((2, 0, probe.size), complex)
        changes, stages, previous = [], [], None
        for J in stages_tried:
            stages.append(J)
            self._use_terms(J)
            first = values.shape[0]
            value, rate = self._lab_frame(probe, J, first)
            values, rates = np.concatenate([values, value]), np.concatenate([rates, rate])
            # F, and E times the time where the curve itself is wanted (E converges more slowly,
            # one power of k; E tau is of order one at the peak), each with its own estimate
            F = (2.0 / self.P) * np.real(self.weight @ values[1:])
            Et = (2.0 / self.P) * probe * np.real(self.weight @ rates[1:])
            if previous is not None:
                changes.append((np.abs(F - previous[0]), np.abs(Et - previous[1])))
            previous = F, Et
            bound = float(np.max(_tail(values)))
            self.error = _settled([c[0] for c in changes], stages, bound)
            self.flux_error = _settled([c[1] for c in changes], stages, float(np.max(_tail(rates * probe))))
            # the global bound below tol is enough (the rule the curves were validated with:
            # fit's chi and interval to 4 digits, benchmarks/bench_fit.py); else the local one
            if bound < tol or (bound < LOCAL_GATE and self.error < tol and (self.flux_error < flux_tol or not flux)):
                break
        # F is a fraction: a series leaving [0, 1] by more than its estimate has coefficients wrong in
        # a way the estimate cannot see (late pieces sharing modes from the window's start, before
        # _WindowModes, reached F = 1 + 2e-5 with estimates of 1e-8); residence_time states it
        F_probes = 1.0 - (self.u + 0.5 * self.P) / self.P - F  # (the loop's F is the series part of 1 - F's)
        self.outside = float(max(np.max(F_probes) - 1.0, -np.min(F_probes), 0.0))

    def _use_terms(self, J: int):
        self.transform.extend(J)
        self.terms = J
        k = 2.0 * np.pi * np.arange(1, J + 1) / self.P
        sign = np.where(np.arange(1, J + 1) % 2 == 0, 1.0, -1.0)
        self.weight = (np.exp(1j * k * self.u) - sign) * np.exp(1j * k * self.centre) / (1j * k)

    def _lab_frame(self, t, J: int, first: int = 0):
        """The coefficients of the terms first..J at times t and their derivatives in tau, in the
        lab frame (shifted by ``exp(-i k Pe tau)``), each (J+1 - first, len(t))."""
        k = 2.0 * np.pi * np.arange(first, J + 1) / self.P
        shift = np.exp(-1j * np.outer(k, self.Pe * t))
        value, rate = self.transform.with_rate(t, J, first=first)
        return value * shift, (rate - 1j * (k * self.Pe)[:, None] * value) * shift

    def __call__(self, t):
        P = self.P
        phi, dphi = self._lab_frame(t, self.terms, first=1)
        cdf = (self.u + 0.5 * P) / P + (2.0 / P) * np.real(self.weight @ phi)
        return 1.0 - cdf, -(2.0 / P) * np.real(self.weight @ dphi)

    def rest_integrals(self, t0: float, t1: float) -> tuple[float, float]:
        """``int (1 - F) dt`` and ``int t (1 - F) dt`` over [t0, t1], exactly for the series: each
        of its terms is ``amp exp(-t mu)`` with ``mu = lam + i k Pe`` (the lab frame), whose
        integrals are ``exp(-t0 mu) (Delta g1(x), t0 Delta g1(x) + Delta^2 g2(x))`` with
        ``x = Delta mu``, ``g1 = (1 - e^-x)/x``, ``g2 = (1 - (1 + x) e^-x)/x^2`` (:func:`_phi_functions`).
        Modes decayed below e^-60 at t0 are left out, as :meth:`_Transform._live` does, and so are
        those of a row below e^-700 (compared as rates: padded modes carry 1e300); a negative real
        part (rounding) counts as zero, as in :meth:`_Transform._decay`."""
        P, J, delta = self.P, self.terms, t1 - t0
        tr = self.transform
        n = tr._live(np.array([t0]), J, 1)
        k = 2.0 * np.pi * np.arange(1, J + 1) / P
        lam, amp = tr.lam[1:J + 1, :n], tr.amp[1:J + 1, :n]
        dead = lam.real > 700.0 / t0
        # a real part a rounding below zero is taken as zero, as _Transform._decay does
        mu = np.where(dead, 1.0, np.maximum(lam.real, 0.0) + 1j * lam.imag) + 1j * (k * self.Pe)[:, None]
        g1, g2 = _phi_functions(delta * mu)
        amp = np.where(dead, 0.0, amp) * np.exp(np.minimum(-t0 * mu.real, 0.0) - 1j * t0 * mu.imag)
        first = (2.0 / P) * np.real(self.weight @ np.sum(amp * (delta * g1), axis=1))
        second = (2.0 / P) * np.real(self.weight @ np.sum(amp * (t0 * delta * g1 + delta**2 * g2), axis=1))
        level = (self.u + 0.5 * P) / P
        return level * delta + float(first), level * 0.5 * (t1**2 - t0**2) + float(second)


#: Below this |x| the phi-functions are taken from their Taylor series, to PHI_SERIES_TERMS terms
#: (the first neglected, 1/(22! 23), is 4e-23); beyond, the direct forms lose a few eps/|x| to
#: cancellation, a few eps here (measured against mpmath: tests/test_distribution.py).
PHI_SERIES_BELOW, PHI_SERIES_TERMS = 1.0, 22


def _phi_functions(x):
    """``g1 = (1 - e^-x)/x`` and ``g2 = (1 - (1 + x) e^-x)/x^2`` for complex x with Re x >= 0
    (``int_0^D e^(-s mu) ds = D g1(D mu)``, ``int_0^D s e^(-s mu) ds = D^2 g2(D mu)``), stable for
    every x: their Taylor series ``sum (-x)^n / (n! (n + 1))`` and ``sum (-x)^n / (n! (n + 2))``
    near 0, ``expm1`` beyond, and ``1/x``, ``1/x^2`` where e^-x underflows."""
    small = np.abs(x) < PHI_SERIES_BELOW
    safe = np.where(small, 1.0, x)
    with np.errstate(over="ignore", under="ignore", invalid="ignore"):
        decay = np.exp(-np.minimum(safe.real, 745.0) - 1j * safe.imag)
        g1 = -np.expm1(-safe) / safe
        g2 = (g1 - decay) / safe
    minus = -np.where(small, x, 0.0)
    g1_series, g2_series = np.zeros_like(minus), np.zeros_like(minus)
    for n in range(PHI_SERIES_TERMS - 1, -1, -1):  # Horner, from the smallest term
        g1_series = 1.0 / (math.factorial(n) * (n + 1)) + minus * g1_series
        g2_series = 1.0 / (math.factorial(n) * (n + 2)) + minus * g2_series
    return np.where(small, g1_series, g1), np.where(small, g2_series, g2)


def _stages_to(most: float) -> tuple[int, ...]:
    """:data:`TERMS`, continued by the same ratios (x4/3, x3/2) up to the first stage of at least
    ``most`` terms."""
    stages = list(TERMS)
    while stages[-1] < most:
        stages.append(stages[-2] * 2)
    return tuple(J for J in stages if J < most) + (next(J for J in stages if J >= most),)


def _piece_bounds(start: float, end: float, ratio: float) -> np.ndarray:
    """Geometric pieces of [start, end], each at most ``ratio`` long in time."""
    pieces = max(1, math.ceil(math.log(end / start) / math.log(ratio)))
    return np.geomspace(start, end, pieces + 1)


def _piece_of(bounds, t) -> np.ndarray:
    """The index of the piece holding each time (the first or last piece beyond the ends)."""
    return np.clip(np.searchsorted(bounds, t, side="right") - 1, 0, bounds.size - 2)


def _series_holding(bounds, series, time: float):
    """The series (of ``series``, one per piece of ``bounds``) of the piece holding ``time``."""
    return series[int(_piece_of(bounds, np.array([time]))[0])]


def arrival_window(layer: Layer, Pe: float, X_L: float) -> tuple[float, float]:
    """``(start, end)``: from when the front of the tracer's extent (:func:`_lab_windows`) reaches
    the station ``X_L`` to when its rear has passed it (:func:`_crossing`). Raises ValueError
    where the rear never passes (no mixing time)."""
    tau_adv = X_L / Pe
    upper = lambda t: _lab_windows(layer, Pe, t)[1]  # noqa: E731
    lower = lambda t: _lab_windows(layer, Pe, t)[0]  # noqa: E731
    late = 2.0 ** np.arange(1, 41) * tau_adv  # up to 1e12 t_adv
    # the front may reach the station only after t_adv (a release at the bed, large Pe): searched
    # on up to there; the search had stopped at t_adv, which put the first pieces before the front,
    # with the station outside their Fourier window and F there off by one (the mean 3 % too late:
    # Bagnold released at the bed, Pe = 1e4, the station at 1e-3 t_mix)
    front_by = tau_adv
    if not upper(np.array([tau_adv]))[0] >= X_L:
        reached = np.flatnonzero(upper(late) >= X_L)
        front_by = float(late[reached[0]]) if reached.size else float(late[-1])
    start = _crossing(upper, X_L, tau_adv * 1e-12, front_by)
    passed = np.flatnonzero(lower(late) >= X_L)
    if passed.size == 0:
        raise ValueError("the tracer never passes the station (no mixing time?)")
    return start, _crossing(lower, X_L, tau_adv * 1e-3, float(late[passed[0]]))


def _arrival_layer(layer: Layer, Pe: float, X_L: float) -> Layer:
    """The layer whose basis carries the release over the arrivals at the station, the earliest
    included (:func:`resolving_layer`; the arrival window starts at least 1e-3 t_adv on the
    flow bounds: the surface's travel). Shared by :func:`residence_time` and
    :func:`station_flux`, so a fit's curve is the summary's."""
    return resolving_layer(layer, Pe, X_L / Pe * np.array([1e-3, 1e-2, 0.1, 1.0]))


def station_flux(layer: Layer, Pe: float, X_L: float, tau, tol: float = RTD_TOL,
                 piece_ratio: float = PIECE_RATIO) -> np.ndarray:
    """E(tau) = dF/dtau at the station ``X_L`` (units of h) for the times ``tau`` (units of
    h^2/D0): the same lab-frame series as :func:`residence_time`, evaluated at the given times
    only (no percentiles, mean or spread, which a curve fit does not need and which cost that
    function most of its time); each piece of the window is built only where there are times.
    0 outside the window of arrivals. The depth basis is checked as :func:`residence_time`
    checks it, at the given times nearest to where 0.1, 5, 50 and 95 % have passed, and the
    same better bases are tried where that check is above :data:`RTD_REFINE_ABOVE`."""
    tau = np.asarray(tau, dtype=float)
    return _on_the_best_basis(_arrival_layer(layer, Pe, X_L),
                              lambda on: _station_flux_on(on, Pe, X_L, tau, tol, piece_ratio), hand_over=False)


def _station_flux_on(layer: Layer, Pe: float, X_L: float, tau, tol: float, piece_ratio: float) -> _OnBasis:
    """:func:`station_flux` on this layer's basis, judged by its basis check (E's own truncation
    is judged per piece to tol); no ``predict`` where no time is inside the window."""
    start, end = arrival_window(layer, Pe, X_L)
    inside = (tau > start) & (tau < end)
    E = np.zeros(tau.shape)
    if not inside.any():
        return _OnBasis(E, 0.0, 0.0, None)
    t_in = tau[inside]
    bounds = _piece_bounds(start, end, piece_ratio)
    piece = _piece_of(bounds, t_in)
    F, values = np.empty(t_in.shape), np.empty(t_in.shape)
    shared = _WindowModes(layer.model, Pe, float(bounds[0]))
    series = {}
    for i in np.unique(piece):
        rows = piece == i
        series[int(i)] = _LabSeries(layer, Pe, X_L, bounds[i], bounds[i + 1], tol, shared=shared(float(bounds[i])))
        F[rows], values[rows] = series[int(i)](t_in[rows])
    E[inside] = values
    probes = t_in[np.unique([np.argmin(np.abs(F - q)) for q in (CURVE_FROM,) + BASIS_PROBES])]
    series_at = partial(_series_holding, bounds, series)
    basis = _station_basis_error(layer, Pe, series_at, probes)
    return _OnBasis(E, basis, basis, lambda other: _station_basis_error(other, Pe, series_at, probes, own=False))


#: Pieces of the arrival window are computed outwards from the one holding the advection time
#: (the first, where the front reaches the station only after it) and stop where the mass still
#: to pass (or already passed) at the piece's outer edge is below this, or below the piece's own
#: error estimate (more pieces could not tell it from none): the window from the flow bounds and
#: 16 moment spreads is far wider than the arrivals (measured on scenarios/chute.toml: 11 of 18
#: pieces had less than 1e-10 still to pass).
NEGLIGIBLE_MASS = 1e-12


#: A piece of the arrival window is converged to ``tol`` or to the largest error of the pieces
#: built before it, whichever is larger: the curve states the largest of its pieces' errors (and
#: the basis check's), so converging one piece further than another has been cannot make the
#: stated error smaller (measured: scenarios/dem_profile.toml, whose first piece stops at 3.3e-6
#: with every term the shared wavenumbers allow, while the next two went on to 1536 and 2048
#: terms for 1e-9).
PIECE_BUDGET = True


def _arrival_pieces(layer: Layer, Pe: float, X_L: float, bounds, tau_adv: float, tol: float, flux: bool):
    """The series of the pieces ``[bounds[i], bounds[i+1]]`` that the arrivals need: from the
    piece holding tau_adv (the first, where the window starts after it) outwards, earlier ones
    until F at a piece's start is below :data:`NEGLIGIBLE_MASS`, later ones until 1 - F at its end
    is (``flux``: judge E too, see :class:`_LabSeries`). Returns the bounds kept and their series."""
    series = {}
    shared = _WindowModes(layer.model, Pe, float(bounds[0]))

    def piece(i):
        if i not in series:  # each piece built once, on first use
            # converged no further than the worst piece already built: the curve's stated error
            # is the largest of its pieces' (PIECE_BUDGET)
            built = list(series.values()) if PIECE_BUDGET else []
            series[i] = _LabSeries(layer, Pe, X_L, bounds[i], bounds[i + 1], max([tol, *(s.error for s in built)]),
                                   flux, shared=shared(float(bounds[i])),
                                   flux_tol=max([tol, *(s.flux_error for s in built)]))
        return series[i]

    def passed(i, t):
        return float(piece(i)(np.array([t]))[0][0])

    def beyond(i, rest):  # more mass than the piece's own error can tell from none
        return abs(rest) > max(NEGLIGIBLE_MASS, piece(i).error)

    first = last = int(_piece_of(bounds, tau_adv))
    while first > 0 and beyond(first, passed(first, bounds[first])):
        first -= 1
    while last < bounds.size - 2 and beyond(last, 1.0 - passed(last, bounds[last + 1])):
        last += 1
    return bounds[first:last + 2], [piece(i) for i in range(first, last + 1)]


def _arrival_moments(series, bounds, Bo: float):
    """Mean and standard deviation of the arrival time: ``start + int (1 - F)`` and
    ``start^2 + 2 int t (1 - F)`` over the window [start, end] of the pieces (F ~ 0 before it, ~1
    after), each piece's integral exact for its series (:meth:`_LabSeries.rest_integrals`). It
    was Gauss–Legendre on 8 geometric panels of 16 points a piece (128 series evaluations), 1.3e-7
    sd off at Pe = 1e4 before mixing, where F(t) has sharp fronts; 128 panels agree with the
    closed form to 2e-16 (tests/test_distribution.py). ``Bo`` the Bodenstein number, for the
    message where the spread is not resolved (nan: not known)."""
    start = float(bounds[0])
    first = second = 0.0
    for i, piece in enumerate(series):
        a, b = piece.rest_integrals(float(bounds[i]), float(bounds[i + 1]))
        first, second = first + a, second + b
    mean = start + first
    second = start**2 + 2.0 * second
    if not second - mean**2 > 0.0:
        raise ValueError(f"the arrival times are not resolved (Bodenstein number {Bo:.2g}: axial "
                         "diffusion carries the tracer back and forth across the station)"
                         if math.isfinite(Bo) else "the arrival times are not resolved")
    return mean, math.sqrt(second - mean**2)


#: Relative step at which the arrival-time percentiles stop (far below their error from F's,
#: ~1e-7 of the spread).
WHEN_TOL = 1e-13


def residence_time(layer: Layer, Pe: float, X_L: float, points: int = 400, D_eff_ratio: float | None = None,
                   tol: float = RTD_TOL) -> ResidenceTime:
    """The residence-time curve of the release at the station ``X_L = ell/h`` (> 0).

    ``F(tau) = 1 - CDF_lab(X_L; tau)`` is the mass downstream of the station, equal to the net
    flux through it integrated in time (conservation), and ``E = dF/dtau`` (exact derivative of
    the series). ``points`` the number of times returned (uniform between the 0.1 % and 99.9 %
    arrival times; 0: none, the summary only); ``D_eff_ratio`` D_eff/D0 for the Bodenstein
    number. The summary comes from the series directly (safeguarded Newton on F for the
    percentiles; ``int (1 - F)`` and ``int tau (1 - F)`` over the window where F rises from ~0
    to ~1, exactly for the series of each piece, for the mean and spread: :func:`_arrival_moments`).

    The depth basis is checked at the 5/50/95 % times (and the 0.1 % one with a curve):
    :func:`_station_basis_error`. Where that is above :data:`RTD_REFINE_ABOVE` the curve is
    found again on the layer's better bases (:func:`_better_layers`) and the one with the
    smaller estimated error kept: a too-coarse basis gives a series that converges, to the
    wrong curve (measured: Bagnold released at the bed, tau mu_1 = 1e-3 at the station, Pe =
    1e4: the 32-function basis's 5 % time 3.3e-4 against 1.17e-3 on the graded basis, with a
    truncation estimate of 7e-8).
    """
    Pe, X_L = float(Pe), float(X_L)
    if not (X_L > 0.0 and Pe > 0.0):
        raise ValueError("the station and the Péclet number must be positive")
    Bo = float(bodenstein(Pe, X_L, D_eff_ratio)) if D_eff_ratio is not None else float("nan")
    return _on_the_best_basis(_arrival_layer(layer, Pe, X_L),
                              lambda on: _residence_time_on(on, Pe, X_L, points, Bo, tol), hand_over=True)


class _OnBasis(NamedTuple):
    """What the arrivals on one basis gave: ``value`` (what the caller returns), ``basis`` its
    basis check (:func:`_station_basis_error`), ``judged`` what two bases are compared on, and
    ``predict(other)`` another layer's basis check at the same times on this one's series
    (``own=False``), or None."""

    value: object
    basis: float
    judged: float
    predict: object


def _on_the_best_basis(layer: Layer, on, hand_over: bool):
    """``on(layer).value``, or that of the layer's better bases (:func:`_better_layers`) tried in
    turn while the basis check is above :data:`RTD_REFINE_ABOVE`, the one judged smaller kept
    (shared by :func:`residence_time` and :func:`station_flux`, so a fit's curve takes the
    summary's bases). ``hand_over``: a first basis that cannot resolve the arrivals (ValueError
    ...) hands over to the better ones, raising only if they fail too."""
    best = failure = None
    try:
        best = on(layer)
    except (ValueError, ArithmeticError, np.linalg.LinAlgError) as problem:
        if not hand_over:
            raise
        failure = problem  # a basis too coarse may leave the arrivals unresolved: the better ones may not
    for better in _better_layers(layer):
        if best is not None and best.basis <= RTD_REFINE_ABOVE:
            break
        try:
            candidate_layer = better()
            # the finer Jacobi basis is checked at the same times first (fixed-time transforms):
            # one no better there is not worth its curve (measured: Bagnold, uniform release,
            # station at tau mu_1 = 1e-3, Pe = 1e4: that curve took 40 s and was no better; now
            # 22 s in all). Not the graded one: it is what carries a release at one height, and
            # its transforms on the coarse series' many terms cost as much as its own curve
            # (Couette at mid-depth, Pe = 1e4: 15 -> 30 s)
            if (best is not None and best.predict is not None and better is layer.finer
                    and not best.predict(candidate_layer) < best.basis):
                continue
            candidate = on(candidate_layer)
        except (ValueError, ArithmeticError, np.linalg.LinAlgError):
            continue
        if best is None or candidate.judged < best.judged:
            best = candidate
    if best is None:
        raise failure
    return best.value


def _better_layers(layer: Layer) -> list:
    """The bases the arrivals are tried on where this one's check is above
    :data:`RTD_REFINE_ABOVE`, best first: the graded flux-form basis of a release at one height
    (:attr:`Layer.graded`; the finer Jacobi basis does not carry such a release early either:
    measured, the Bagnold bed release of :func:`residence_time`, 56 functions, 5 % time 1.14e-3
    and a curve with negative E), then the finer one (:attr:`Layer.finer`)."""
    return [make for make in (layer.graded, layer.finer) if make is not None]


def _residence_time_on(layer: Layer, Pe: float, X_L: float, points: int, Bo: float, tol: float) -> _OnBasis:
    """:func:`residence_time` on this layer's basis, with its basis check, judged by its whole
    stated error."""
    tau_adv = X_L / Pe
    start, end = arrival_window(layer, Pe, X_L)
    bounds, series = _arrival_pieces(layer, Pe, X_L, _piece_bounds(start, end, PIECE_RATIO), tau_adv, tol,
                                     flux=points > 0)
    start, end = float(bounds[0]), float(bounds[-1])

    def F_and_E(t):
        t = np.atleast_1d(np.asarray(t, dtype=float))
        piece = _piece_of(bounds, t)
        F, E = np.empty(t.shape), np.empty(t.shape)
        for i in np.unique(piece):
            rows = piece == i
            F[rows], E[rows] = series[i](t[rows])
        return F, E

    def when(q):
        """Times at which the fractions q have passed: Newton's method on F with its exact
        derivative E, kept inside a bracket that each step narrows (a geometric bisection step
        wherever Newton's would leave it: the bracket may span decades), until the steps are
        below WHEN_TOL of the time (each step costs a series evaluation; measured 13-44 of them
        for the five fractions together, against 60 for plain bisection)."""
        q = np.atleast_1d(np.asarray(q, dtype=float))
        lo_t, hi_t = np.full(q.shape, start), np.full(q.shape, end)
        t = np.sqrt(lo_t * hi_t)
        for _ in range(100):
            F, E = F_and_E(t)
            below = F < q
            lo_t, hi_t = np.where(below, t, lo_t), np.where(below, hi_t, t)
            with np.errstate(divide="ignore", invalid="ignore"):
                newton = t + (q - F) / E
            inside = (E > 0.0) & (newton >= lo_t) & (newton <= hi_t)  # an exact hit stays put
            step = np.where(inside, newton, np.sqrt(lo_t * hi_t)) - t
            t = t + step
            if np.all(np.abs(step) <= WHEN_TOL * t):
                break
        return t

    mean, sd = _arrival_moments(series, bounds, Bo)
    if points > 0:
        t_first, t_last, p05, p50, p95 = when([CURVE_FROM, 1.0 - CURVE_FROM, *BASIS_PROBES])
        t = np.linspace(t_first, t_last, points)
        F, E = F_and_E(t)
        probes = (t_first, p05, p50, p95)
    else:  # the summary only (the pipeline's columns): no curve to evaluate
        p05, p50, p95 = when(list(BASIS_PROBES))
        t = F = E = np.zeros(0)
        probes = (p05, p50, p95)
    series_at = partial(_series_holding, bounds, series)
    basis = _station_basis_error(layer, Pe, series_at, probes)
    # what the pieces' estimates cannot see, stated with them: F outside [0, 1] (each piece's
    # _LabSeries.outside), and F short of 0 before the window or of 1 after it by more than the
    # end pieces' estimates (they stop where the rest is below those); the moments' integrals take
    # such an error over the whole window; E tau = dF/dlog tau takes it over a piece at most
    # (log PIECE_RATIO = 0.41 in log tau: an F error growing to `ends` within a piece)
    ends = max(abs(F_and_E(start)[0][0]) - max(NEGLIGIBLE_MASS, series[0].error),
               abs(1.0 - F_and_E(end)[0][0]) - max(NEGLIGIBLE_MASS, series[-1].error),
               *(piece.outside - piece.error for piece in series), 0.0)
    result = ResidenceTime(tau=t, E=E, F=F, mean=mean, sd=sd, p05=float(p05), p50=float(p50), p95=float(p95),
                           tanks=mean**2 / sd**2, bodenstein=Bo, error=max(s.error for s in series) + basis + ends,
                           flux_error=(max(s.flux_error for s in series) + basis + ends / math.log(PIECE_RATIO)
                                       if points > 0 else math.nan),
                           terms=max(s.terms for s in series), basis_error=basis,
                           exact_variance=exact_variance(layer, Pe, tau_adv))
    return _OnBasis(result, basis, result.error,
                    lambda other: _station_basis_error(other, Pe, series_at, probes, own=False))


#: The curve of :func:`residence_time` runs from the time this fraction has passed to the time
#: all but it has.
CURVE_FROM = 1e-3
#: The fractions passed at whose times the depth basis of the arrivals is checked
#: (:func:`_station_basis_error`).
BASIS_PROBES = (0.05, 0.5, 0.95)
#: Above this estimated basis error of F at the station, the arrivals are found again on the
#: layer's better bases (:func:`_better_layers`).
RTD_REFINE_ABOVE = 1e-5


def _station_basis_error(layer: Layer, Pe: float, series_at, times, own: bool = True) -> float:
    """The depth basis's estimated error of F at the station, the largest over ``times``.

    At each time past :data:`BRANCH_FROM` mixing times the distribution is its cumulants', and
    the two bases' exact moments tell their difference (:func:`_moment_gap`, as the positions
    take it): positions moved by that many standard deviations move F anywhere by at most
    1/sqrt(2 pi) of it. Before, the coefficients that carry the mass (up to the first stage of
    :data:`TERMS` whose CDF bound is below :data:`CHECK_GATE`) are taken again from the check
    basis, by the matrix exponential, as the positions' check does (:func:`_checked_positions`).
    The estimate is the change of F they make, plus their relative change applied to the rest of
    the series (whose weight in F is at most that bound), times the basis safety
    (:data:`ROUGH_SAFETY` too for a release at one height not yet smoothed at the check basis's
    own scale; :func:`_mending_safety`). ``series_at(t)`` the :class:`_LabSeries` holding t. 0 where the layer has no
    check basis. ``own=False``: the series is another basis's (same window and terms), and this
    layer's coefficients come from its own fixed-time transform at each time: what its check
    would say, before its curve is built (:func:`residence_time` skips a better basis that
    would not be better there)."""
    if layer.check is None:
        return 0.0
    worst = 0.0
    for t in times:
        t = float(t)
        if not t * layer.mu1 < BRANCH_FROM:
            worst = max(worst, _mixed_basis_error(layer, Pe, t) / math.sqrt(2.0 * math.pi))
            continue
        series = series_at(t)
        J, P = series.terms, series.P
        if own:
            phi = series.transform.at(np.array([t]), J)[:, 0]
        else:
            mine = _transform_at(layer.model, Pe, P, t)
            mine.extend(J)
            phi = mine.at(np.array([t]), J)[:, 0]
        J_mass = next((j for j in TERMS if j <= J and _tail(phi[:j + 1, None])[0] < CHECK_GATE), J)
        tail_mass = float(_tail(phi[:J_mass + 1, None])[0])
        fine = _transform_at(layer.check, Pe, P, t)
        fine.extend(J_mass)
        # (times as an array: the check basis may take the branch transform near tau mu_1 = 40)
        difference = fine.at(np.array([t]), J_mass)[:, 0] - phi[:J_mass + 1]
        shift = np.exp(-1j * (2.0 * np.pi * np.arange(1, J_mass + 1) / P) * (Pe * t))  # to the lab frame
        change = abs((2.0 / P) * float(np.real(series.weight[:J_mass] @ (difference[1:] * shift))))
        relative = float(np.sum(np.abs(difference)) / max(np.sum(np.abs(phi[:J_mass + 1])), 1e-300))
        rest = 0.0 if J_mass >= J else relative * tail_mass
        worst = max(worst, _mending_safety(layer, t) * (change + rest))
    return worst
