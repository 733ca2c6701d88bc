"""Aris's moments of a release at one height by finite volumes: the robust solver before mixing.

The hierarchy of :mod:`~granudisp.physics.moments` (dimensionless: ``s = 1 - z/h``,
``tau = t D0/h^2``, ``X = x/h``, ``w = v/v_mean - 1``, ``Dt = D/D0``, ``Pe = v_mean h/D0``)::

    dc_p/dtau = L c_p + p Pe w c_(p-1) + p (p - 1) Dt c_(p-2),    L = d/ds(Dt d/ds), no flux at s = 0, 1

on cells graded geometrically away from the release height and the walls (:func:`graded_cells`),
with two-point fluxes between cell centres and the cell means of ``w`` and ``Dt`` taken from
their antiderivatives. This L is a Markov generator (a chain of cells with positive rates), so
every discrete moment is the moment of a real random walk: a variance cannot come out negative
and the third moment does not oscillate, however concentrated the patch. That is what the
high-order bases lack just after a release where D is small (Savage–Dai released at the free
surface, with or without a floor): there the patch is 1e-5 of its offset wide and its skewness
is carried by the few tracers that leave the surface. The graded finite elements gave a
skewness of -78 where this solver gives -0.072 (alpha = 2.5, tau = 0.035, Pe = 2857); with a
floor of 1e-5 D0, the floored elements +230 and the floored eigenbasis -17 where it gives -0.155
(tau = 0.035) and -0.0009 (tau = 0.01) (tests/test_moments.py, tests/test_finite_volume.py). It
is second order, so it is not the default: it mends the rows whose stated error is large
(:func:`~granudisp.transverse.mend_by_finite_volumes`).

Each Laplace point of a Talbot contour costs four tridiagonal solves (LAPACK ``zgttrf/zgttrs``).
Each time is solved in the frame moving with the tracer's mean over it (found from ``c_0`` first),
so the raw moments are the central ones and nothing cancels. The result is on a finer mesh and a
48-point contour; the error estimate is the larger of the differences to a coarser mesh and to
a 64-point contour.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from .moments import TALBOT_CHECK_POINTS, talbot_contour, talbot_sum

#: The mesh (:func:`graded_cells`): geometric grading away from the release height and the
#: walls, each cell RATIO times the last, up to WIDEST; the first cell there the diffusion length
#: of ``tau/STIFFEST``, so that no row's rate ``D/size^2`` exceeds STIFFEST/tau (the contour's z
#: is ~N/tau: a stiffer row loses z to rounding; cells graded as u^4 to 1e-19 beside a floor, whose
#: D does not vanish at the surface, put rates of 1e33 in the first rows and 20 % into sigma).
#: Where D vanishes (Savage–Dai at the surface) that first cell is tiny, as the self-similar
#: boundary layer needs (a first cell of 1e-3 of the plain diffusion length gave sigma 23 % off).
#: About 800-1500 cells; the finer mesh of the error estimate has sqrt(RATIO), WIDEST/2 and first
#: cells a quarter the size.
STIFFEST = 1e6
#: A first cell smaller than this at the release height is refused (ValueError): D vanishing there
#: about as fast as the square of the distance (Savage–Dai alpha -> 3, released at the surface)
#: makes the boundary layer ``tau^(1/(3 - alpha))`` thinner than any mesh (alpha = 2.99: 1e-800),
#: which the solver cannot resolve and its error estimate would not see. At a wall away from the
#: release the grading stops there instead (it refused every release at alpha >~ 2.8 before). 1e-30 keeps alpha = 2.5 down to tau ~ 2e-9 (its
#: layer is (tau/STIFFEST)^2) at ~1600 graded cells more.
SMALLEST_CELL = 1e-30
RATIO = 1.04
WIDEST = 1.0 / 800.0
#: Contours: the result on the first (48 points: enough for moments steep in time, where 32 were
#: not), the second as its check (64: more rounding, ~1e-9 against ~1e-10, but a finer contour).
POINTS = (TALBOT_CHECK_POINTS, 64)


@dataclass(frozen=True)
class Layer:
    """A layer for the finite-volume solver, by antiderivatives (exact cell means) and values:
    ``w_integral(s) = int_0^s w``, ``D_integral(s) = int_0^s Dt``, ``D_at(s)`` at the faces."""

    w_integral: object
    D_integral: object
    D_at: object


def power_layer(alpha: float, c: float, b: float) -> Layer:
    """The power family (paper Eq. 16): ``w = 1/alpha - (1 + alpha)/alpha s^alpha``,
    ``Dt = c + b s^(alpha-1)``."""
    return Layer(
        w_integral=lambda s: (s - s ** (alpha + 1.0)) / alpha,
        D_integral=lambda s: c * s + b * s**alpha / alpha,
        D_at=lambda s: c + b * s ** (alpha - 1.0),
    )


def floor_layer(alpha: float, phi: float) -> Layer:
    """Savage–Dai with a floor on the power family: ``Dt = max(s^(alpha-1), phi)`` (Fan et al.
    2015); the floor holds above the kink s* for alpha > 1, below it for alpha < 1."""
    power = power_layer(alpha, 0.0, 1.0)
    if alpha == 1.0:
        top = max(1.0, phi)
        return Layer(power.w_integral, lambda s: top * s, lambda s: np.full_like(s, top))
    s_star = min(phi ** (1.0 / (alpha - 1.0)), 1.0)

    def D_integral(s):
        s = np.asarray(s, dtype=float)
        if alpha > 1.0:  # floored for s < s*
            return np.where(s <= s_star, phi * s, phi * s_star + (s**alpha - s_star**alpha) / alpha)
        return np.where(s <= s_star, s**alpha / alpha, s_star**alpha / alpha + phi * (s - s_star))

    return Layer(power.w_integral, D_integral, lambda s: np.maximum(s ** (alpha - 1.0), phi))


def diffusion_length(D_at, s0: float, tau: float, limit: float = 1.0, direction: float | None = None) -> float:
    """How far a tracer released at ``s0`` has diffused by ``tau``: the ``l`` with
    ``l^2 = Dt(s0 + direction l) tau`` (``direction`` +1 or -1; None: into the layer from a
    wall, the larger of the two sides inside it), found by bisection in log l, at most ``limit``
    (D is not looked at beyond it, so a probe towards one segment never sees D diverge at the
    other end of the layer). Where D vanishes at s0 like ``|s - s0|^beta`` (beta < 2) that is
    ``tau^(1/(2 - beta))``: the surface's entrance boundary, Savage–Dai alpha < 3."""
    if direction is not None:
        sides = np.array([float(direction)])
    elif 0.0 < s0 < 1.0:
        sides = np.array([-1.0, 1.0])
    else:
        sides = np.array([1.0 if s0 <= 0.0 else -1.0])

    def D_near(l):
        return float(np.max(D_at(np.clip(s0 + sides * l, 0.0, 1.0))))

    low, high = 1e-300, float(limit)
    if D_near(high) * tau >= high * high:
        return high
    for _ in range(200):  # the geometric midpoint: l spans hundreds of decades
        mid = np.sqrt(low * high)
        low, high = (mid, high) if mid * mid < D_near(mid) * tau else (low, mid)
        if high <= low * (1.0 + 1e-6):
            break
    return float(high)


def _distances(first: float, length: float, ratio: float, widest: float) -> np.ndarray:
    """Distances from an anchor of the edges of cells growing from ``first`` by ``ratio`` up to
    ``widest``, then even, up to ``length`` (the last edge is dropped: the next anchor's
    cells meet these there)."""
    sizes, total = [first], first
    while sizes[-1] < widest and total < length:
        sizes.append(min(sizes[-1] * ratio, widest))
        total += sizes[-1]
    steps = np.cumsum(sizes)
    if steps[-1] < length:
        steps = np.concatenate([steps, steps[-1] + widest * np.arange(1, int(np.ceil((length - steps[-1]) / widest)))])
    sizes = np.diff(np.concatenate([[0.0], steps]))
    return steps[steps < length - 0.5 * sizes]  # no sliver against the meeting point


def graded_cells(D_at, s0: float, tau: float, ratio: float = RATIO, widest: float = WIDEST,
                 first_scale: float = 1.0) -> np.ndarray:
    """Cell edges on [0, 1], graded geometrically (each cell ``ratio`` times the last, up to
    ``widest``) away from the release height and from the surface and the bed, each sequence
    running to halfway to the next. The first cell at each is the diffusion length of
    ``tau / STIFFEST``: its rate ``D/size^2`` is at most STIFFEST times ``1/tau``, the scale of the
    contour's z (a stiffer row loses z to rounding); where D vanishes (Savage–Dai at the surface)
    that is tiny, as the self-similar boundary layer there needs (refused below
    :data:`SMALLEST_CELL`). ``first_scale`` shrinks the first
    cells (the finer mesh of the error estimate: a release at a wall sits at its first cell's
    centre, an error of first order in its size)."""
    anchors = sorted({0.0, float(s0), 1.0})
    edges = list(anchors)
    segments = list(zip(anchors[:-1], anchors[1:]))
    firsts: dict = {}  # per anchor the smaller over its sides: equal cells either side of a release
    for left, right in segments:
        half = 0.5 * (right - left)
        for anchor, direction in ((left, 1.0), (right, -1.0)):
            length = first_scale * diffusion_length(D_at, anchor, tau / STIFFEST, half, direction)
            firsts[anchor] = min(firsts.get(anchor, length), length)
    for left, right in segments:
        half = 0.5 * (right - left)
        for anchor, direction in ((left, 1.0), (right, -1.0)):
            first = min(firsts[anchor], half)
            if first < SMALLEST_CELL:
                if anchor == s0:  # the tracer starts in a layer no mesh resolves
                    raise ValueError(f"the boundary layer at the release (s = {anchor:g}) is thinner than "
                                     f"{SMALLEST_CELL:g} of the depth (D vanishes there about as fast as the square of "
                                     "the distance)")
                first = SMALLEST_CELL  # a wall the tracer reaches later, by then smoothly: graded as far as useful
            edges.extend(anchor + direction * _distances(first, half, ratio, widest))
        edges.append(left + half)
    edges = np.unique(np.clip(np.array(edges), 0.0, 1.0))
    return edges


def _solve_at(layer: Layer, edges, s0: float, tau: float, Pe: float, points: int):
    """Mean, variance and third central moment at ``tau`` on one mesh and one contour."""
    from scipy.linalg.lapack import zgttrf, zgttrs

    width = np.diff(edges)
    centres = 0.5 * (edges[1:] + edges[:-1])
    w_cells = np.diff(layer.w_integral(edges)) / width
    D_cells = np.diff(layer.D_integral(edges)) / width
    w_cells = w_cells - np.sum(w_cells * width)  # the frame of the discrete mean speed
    rate = layer.D_at(edges[1:-1]) / np.diff(centres)  # face conductances
    lower = -rate / width[1:]  # row i+1, column i
    upper = -rate / width[:-1]  # row i, column i+1
    diagonal = np.zeros(width.size)
    diagonal[:-1] += rate / width[:-1]
    diagonal[1:] += rate / width[1:]
    start = np.zeros(width.size, dtype=complex)
    right = min(int(np.searchsorted(edges, s0, side="right")) - 1, width.size - 1)  # the cell starting at s0
    cells = [right] if s0 <= 0.0 or s0 >= 1.0 else [right - 1, right]  # inside: half either side, centred on s0
    for cell in cells:
        start[cell] = 1.0 / (len(cells) * width[cell])
    z, dz = talbot_contour(tau, points)

    def invert(values):  # the Talbot sum of one transform's values on the contour
        return float(talbot_sum(values, z, dz, tau))

    def solve(f, zi, rhs):  # (z - L)^-1 rhs (no correction of its integral: where the patch sits in
        # cells 1e-12 wide, setting the integral to <1, rhs>/z through a constant put 1e3 into the skewness)
        return zgttrs(*f[:5], rhs)[0]

    factors, zeroth = [], []
    for zi in z:
        f = zgttrf(lower.astype(complex), diagonal + zi, upper.astype(complex))
        if f[5] != 0:
            raise np.linalg.LinAlgError(f"singular finite-volume matrix at z = {zi}")
        factors.append(f)
        zeroth.append(solve(f, zi, start))
    # the frame moving with the tracer's mean over [0, tau]: w less m1(tau)/tau
    shift = invert(np.array([np.sum(w_cells * c0 * width) for c0 in zeroth]) / z) / tau  # (z - L) c1 = w c0, 1^T L = 0
    w = w_cells - shift
    transforms = np.empty((4, z.size), dtype=complex)
    for k, (f, zi, c0) in enumerate(zip(factors, z, zeroth)):
        c1 = solve(f, zi, Pe * w * c0)
        c2 = solve(f, zi, 2.0 * Pe * w * c1 + 2.0 * D_cells * c0)
        c3 = solve(f, zi, 3.0 * Pe * w * c2 + 6.0 * D_cells * c1)
        transforms[:, k] = [np.sum(c * width) for c in (c0, c1, c2, c3)]
    M0, M1, M2, M3 = (invert(t) for t in transforms)
    M1, M2, M3 = M1 / M0, M2 / M0, M3 / M0
    return Pe * shift * tau + M1, M2 - M1**2, M3 - 3.0 * M1 * M2 + 2.0 * M1**3


@dataclass(frozen=True)
class Moments:
    """Mean (units of h), variance (h^2), third central moment (h^3) at one time, with the
    estimated relative error of sigma and absolute error of the skewness."""

    mean: float
    variance: float
    third: float
    sigma_error: float
    skewness_error: float

    @property
    def skewness(self) -> float:
        return self.third / self.variance**1.5


def point_release_moments(layer: Layer, s0: float, tau: float, Pe: float) -> Moments:
    """The moments of a release at ``s0`` (0 surface, 1 bed) at time ``tau`` for Péclet number
    ``Pe``: on the mesh of :func:`graded_cells` with half its grading steps, half its widest cell
    and first cells a quarter the size (about twice the cells) and the first contour of
    :data:`POINTS`, with the differences to the plain mesh and to the second contour as the
    errors (second order: the plain-fine difference is about three times the fine mesh's error).
    ~40-250 ms."""
    fine_edges = graded_cells(layer.D_at, s0, tau, np.sqrt(RATIO), WIDEST / 2.0, first_scale=0.25)
    mean, variance, third = _solve_at(layer, fine_edges, s0, tau, Pe, POINTS[0])
    checks = (_solve_at(layer, graded_cells(layer.D_at, s0, tau), s0, tau, Pe, POINTS[0]),
              _solve_at(layer, fine_edges, s0, tau, Pe, POINTS[1]))
    skewness = third / variance**1.5
    with np.errstate(invalid="ignore"):  # np.max keeps a nan (a check whose variance is not positive)
        sigma_error = np.max([abs(np.sqrt(v / variance) - 1.0) for _, v, _ in checks])
        skewness_error = np.max([abs(t / v**1.5 - skewness) for _, v, t in checks])
    return Moments(mean, variance, third, float(sigma_error), float(skewness_error))
