"""Aris's moment hierarchy solved in the Laplace domain on a graded finite-element mesh.

The hierarchy of :mod:`~granudisp.physics.moments` (dimensionless: ``s = 1 - z/h``,
``tau = t D0/h^2``, ``X = x/h``, ``w = v/v_mean - 1``, ``Dt = D/D0``, ``Pe = v_mean h/D0``)::

    dc_p/dtau = L c_p + p Pe w c_(p-1) + p (p - 1) Dt c_(p-2),    L = d/ds(Dt d/ds), no flux at s = 0, 1

becomes, after a Laplace transform in tau, a chain of resolvent solves
``(z - L) a_p = p Pe w a_(p-1) + p (p-1) Dt a_(p-2) + [p = 0] c_0``. In an eigenbasis of L these
are diagonal, but where D is very singular at the free surface (``D = D0 s^(alpha-1)``,
alpha <~ 0.3) the eigenvalues span more than 1e12 and a truncated eigenbasis cannot represent
the products ``w a_p`` the third moment needs. Here the solves are done directly, with no
eigen-decomposition: continuous piecewise polynomials of degree p (hats and integrated-Legendre
bubbles) on a mesh graded geometrically towards the surface (down to s ~ 1e-13), the bed
(~1e-6) and a release height, so the singular ``D``, the non-smooth ``w ~ s^alpha`` and the
boundary layers ``sqrt(D tau)`` of short times are all resolved (hp-FEM: exponential
convergence in the number of graded layers and in p). With mass ``M``, stiffness ``K``
(``int Dt phi_i' phi_j' ds``) and the weighted masses ``M_w``, ``M_D``, each Laplace point ``z``
costs five banded solves of ``(z M + K)``::

    a0 = 1/z (uniform) or (zM + K)^-1 phi(s0);  b1 = A^-1 M_w a0
    b2 = A^-1 2 M_w b1;  d2 = A^-1 2 M_D a0;  b3 = A^-1 3 M_w b2;  e3 = A^-1 (3 M_w d2 + 6 M_D b1)

and ``M1 = Pe <1, b1>``, ``M2 = Pe^2 <1, b2> + <1, d2>``, ``M3 = Pe^3 <1, b3> + Pe <1, e3>``, each
depth average taken as ``<1, rhs>/z`` (exact, since ``K 1 = 0``):
the Pe-free parts, so one inversion serves every Pe. The time domain comes from the Talbot
contour of :func:`~granudisp.physics.moments.talbot_contour` (~1e-13).

Checks (tests/test_moments.py): the pure-shear limit (skewness of w in closed form) at short
times, the long-time slope of the third moment ``6 <w chi^2> Pe^3 + 12 <Dt chi> Pe`` with
``-(Dt chi')' = w`` in closed form, the eigenbasis where that converges, and the particles.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from functools import cache, lru_cache

import numpy as np

from .mixing import EDGE_MERGE, merged_edges
from .moments import TALBOT_POINTS, speed_deviation, talbot_contour, talbot_sum
from .quadrature import gauss_jacobi_01, gauss_legendre_01

#: Geometric grading: ratio of successive element sizes. Each graded sequence (towards the
#: surface, the bed, either side of a release height) stops at the element whose diffusion time
#: ``h^2/D`` falls below :data:`DIFFUSION_TIME_FLOOR` (smaller elements would resolve nothing
#: at the times served, tau >= 1e-8), whose stiffness ``D/h`` exceeds :data:`STIFFNESS_CEILING`
#: (rounding in such rows acts as a spurious flux of relative size 1e-16 D/h, so this bounds it
#: near 1e-11), or whose size is below :data:`SMALLEST_ELEMENT` (the tracer mass above it is
#: negligible).
GRADING_RATIO = 0.25
DIFFUSION_TIME_FLOOR = 1e-10
STIFFNESS_CEILING = 1e5
SMALLEST_ELEMENT = 1e-14
#: (coarse, fine) polynomial degrees per element: the fine one is reported, the difference of
#: the two is the error estimate.
FEM_DEGREES = (8, 10)
#: Extra Gauss points per element beyond the degree (the coefficients are smooth on each
#: graded element; the first element, touching the singular surface, uses a graded rule).
EXTRA_POINTS = 8


@cache
def _gauss(n: int):
    return np.polynomial.legendre.leggauss(n)


def _shape_functions(p: int, xi):
    """Hats and integrated-Legendre bubbles on [-1, 1] and their derivatives, (len(xi), p+1):
    column 0 the left hat, 1..p-1 the bubbles ``(P_j - P_(j-2))/sqrt(2(2j-1))``, p the right hat."""
    V = np.polynomial.legendre.legvander(xi, p)
    values = np.empty((xi.size, p + 1))
    slopes = np.empty((xi.size, p + 1))
    values[:, 0], values[:, p] = 0.5 * (1.0 - xi), 0.5 * (1.0 + xi)
    slopes[:, 0], slopes[:, p] = -0.5, 0.5
    for j in range(2, p + 1):
        values[:, j - 1] = (V[:, j] - V[:, j - 2]) / math.sqrt(2.0 * (2 * j - 1))
        slopes[:, j - 1] = V[:, j - 1] * math.sqrt((2 * j - 1) / 2.0)
    return values, slopes


def _small_enough(size: float, local_D: float) -> bool:
    """An element of this size where D/D0 is ``local_D`` needs no finer neighbour (see
    :data:`DIFFUSION_TIME_FLOOR`, :data:`STIFFNESS_CEILING`, :data:`SMALLEST_ELEMENT`)."""
    return (size < SMALLEST_ELEMENT or size * size < DIFFUSION_TIME_FLOOR * local_D
            or local_D > STIFFNESS_CEILING * size)


def _graded(start: float, direction: float, length: float, Dt_of_s) -> list:
    """Points ``start + direction * length * q^j`` for j = 0, 1, ... until the element they bound
    is small enough (:func:`_small_enough`)."""
    points = []
    size = length
    while True:
        points.append(start + direction * size)
        if _small_enough(size, float(Dt_of_s(np.array([start + direction * 0.5 * size]))[0])):
            return points
        size *= GRADING_RATIO


def graded_edges(Dt_of_s, release_s=None) -> np.ndarray:
    """Element edges in s: geometric towards the surface, the bed and a release height, points a
    rounding apart merged (:func:`~granudisp.physics.mixing.merged_edges`: a release at s0 = 1/4
    + 1 ulp made an element 1e-17 wide and a variance 2 % off, stated to 4e-9).

    A release where an element of half its distance to the nearer end is already small enough
    (:func:`_small_enough`: D diverging next to the surface, alpha < 1) is not graded to: its
    tracer crosses such an element faster than the earliest time served, and grading there made
    elements of 1e-7 with a stiffness D/h of 1e11 beside one of 5e-4, which put the release's
    mean (the Poisson shift) 0.8 % to 100 % off for s0 = 1e-7 .. 1e-9 (Savage–Dai alpha = 0.22),
    stated to 1e-9. Its load is then the shape functions at s0 (:func:`build`)."""
    points = [0.0, 1.0] + _graded(0.0, 1.0, 0.5, Dt_of_s) + _graded(1.0, -1.0, 0.5, Dt_of_s)
    if release_s is not None and 0.0 < release_s < 1.0:
        gap = 0.5 * min(release_s, 1.0 - release_s)
        if not _small_enough(gap, float(Dt_of_s(np.array([release_s]))[0])):
            points += [release_s] + _graded(release_s, -1.0, gap, Dt_of_s) + _graded(release_s, 1.0, gap, Dt_of_s)
    return merged_edges(points)


@dataclass(frozen=True)
class ResolventModel:
    """The moment hierarchy of one shape and release on a graded mesh (degree ``p``).

    ``M, K, Mw, MD`` in LAPACK banded form (bandwidth p); ``m = M 1``; ``a0`` the release load
    (None for a uniform release); ``n`` the number of unknowns.
    """

    p: int
    n: int
    M: np.ndarray
    K: np.ndarray
    Mw: np.ndarray
    MD: np.ndarray
    m: np.ndarray
    load: np.ndarray | None

    def _apply(self, banded, x):
        """Banded matrix (LAPACK band form, ``ab[p + i - j, j] = a[i, j]``) times the columns of x (n, m)."""
        p, n = self.p, self.n
        y = np.zeros(x.shape, dtype=np.result_type(x, banded))
        for d in range(-p, p + 1):  # the diagonal i - j = d
            if d >= 0:
                y[d:] += banded[p + d, :n - d, None] * x[:n - d]
            else:
                y[:n + d] += banded[p + d, -d:, None] * x[-d:]
        return y

    def _factors(self, z):
        """The LU factors of ``(z M + K)`` for each complex point of ``z`` (LAPACK band storage)."""
        from scipy.linalg.lapack import zgbtrf

        p = self.p
        factors = []
        for zi in z:  # LU of each (z M + K) once, in LAPACK's band storage with p extra rows
            band = np.zeros((3 * p + 1, self.n), dtype=complex)
            band[p:] = zi * self.M + self.K
            lu, pivots, info = zgbtrf(band, p, p)
            if info != 0:
                raise np.linalg.LinAlgError(f"singular resolvent matrix at z = {zi}")
            factors.append((lu, pivots))
        return factors

    def _solve(self, factors, z, rhs):
        """``(z M + K)^-1 rhs`` column by column, each solution's depth average set to the exact
        ``<1, rhs>/z`` (``1^T K = 0``): the constant mode is the one the solve resolves worst when
        |z| is small, rounding in the stiff near-surface rows lands there."""
        from scipy.linalg.lapack import zgbtrs

        p = self.p
        x = np.empty_like(rhs)
        for i, (lu, pivots) in enumerate(factors):
            x[:, i] = zgbtrs(lu, p, p, rhs[:, i], pivots)[0]
        x[::p] += (np.sum(rhs[::p], axis=0) / z - self.m @ x)[None, :]
        return x

    def _release(self, factors, z):
        """The Laplace transform of c_0: ``1/z`` (uniform) or ``(z M + K)^-1`` of the point load."""
        if self.load is None:
            return self._constant[:, None] / z[None, :]
        return self._solve(factors, z, np.repeat(self.load[:, None].astype(complex), z.size, axis=1))

    def laplace_parts(self, z, shift: float = 0.0, factors=None, a0=None):
        """Pe-free Laplace transforms at complex points z (1-d):
        ``(m1, m2, d2, m3, e3)`` with ``M1 = Pe m1``, ``M2 = Pe^2 m2 + d2``, ``M3 = Pe^3 m3 + Pe e3``,
        in the frame moving at ``v_mean (1 + shift)`` (the speed deviation taken as ``w - shift``).
        ``factors`` and ``a0`` (from :meth:`_factors` and :meth:`_release`) may be passed in to
        reuse them."""
        z = np.asarray(z, dtype=complex)
        factors = self._factors(z) if factors is None else factors
        a0 = self._release(factors, z) if a0 is None else a0
        Mw = self.Mw - shift * self.M if shift else self.Mw

        def solve(rhs):
            return self._solve(factors, z, rhs)

        # The depth average of each a_p is <1, rhs_p>/z, taken from the right-hand side.
        r1 = self._apply(Mw, a0)
        b1 = solve(r1)
        r2 = 2.0 * self._apply(Mw, b1)
        rd = 2.0 * self._apply(self.MD, a0)
        b2, d2 = solve(r2), solve(rd)
        r3 = 3.0 * self._apply(Mw, b2)
        re = 3.0 * self._apply(Mw, d2) + 6.0 * self._apply(self.MD, b1)
        return np.array([np.sum(r[::self.p], axis=0) / z for r in (r1, r2, rd, r3, re)])

    @property
    def _constant(self):
        """The coefficients of the function 1 (hats 1, bubbles 0)."""
        c = np.zeros(self.n)
        c[::self.p] = 1.0
        return c

    def central_parts(self, tau, points: int = TALBOT_POINTS):
        """Pe-free parts of the mean, variance and third central moment at times ``tau`` (array > 0):
        ``(m1, S2, Sd, A3, B3)`` with mean ``Pe m1``, variance ``Pe^2 S2 + Sd``, third central
        moment ``Pe^3 A3 + Pe B3`` (units h, h^2, h^3).

        Each time is solved in the frame moving with the tracer's mean over it (the speed deviation
        less ``m1(tau)/tau``), where the raw moments are the central ones: taking
        ``m2 - m1^2`` and ``m3 - 3 m1 m2 + 2 m1^3`` in the mean-speed frame cancels whenever the
        patch's offset dwarfs its spread (a release at one height before mixing) and loses Talbot's
        ~1e-13 times ``(m1^2/S2)^(3/2)``: a surface release, Savage–Dai alpha = 2.5 at tau = 0.035,
        Pe = 2857 (offset 40 h, spread 5e-4 h) came out with a skewness of -78 where an independent
        finite-volume solve and the particles give +0.03 (tests/test_moments.py)."""
        tau = np.atleast_1d(np.asarray(tau, dtype=float))
        raw = np.empty((5, tau.size))
        shifts = np.zeros(tau.size)
        for i, t in enumerate(tau):
            z, dz = talbot_contour(t, points)
            factors = self._factors(z)
            a0 = self._release(factors, z)
            if self.load is not None:  # a uniform release has m1 = 0: the mean-speed frame is its own
                mean = np.sum(self._apply(self.Mw, a0)[::self.p], axis=0) / z
                shifts[i] = talbot_sum(mean, z, dz, t) / t
            F = self.laplace_parts(z, shifts[i], factors, a0)
            raw[:, i] = talbot_sum(F, z, dz, t)
        m1, m2, d2, m3, e3 = raw  # in the shifted frame, m1 ~ 1e-13 of the offset: the central moments do not cancel
        return m1 + shifts * tau, m2 - m1**2, d2, m3 - 3.0 * m1 * m2 + 2.0 * m1**3, e3 - 3.0 * m1 * d2

    def central_moments(self, tau, Pe, points: int = TALBOT_POINTS):
        """Mean, variance and third central moment of X (units of h, h^2, h^3) at ``tau``,
        for Péclet number ``Pe`` (same interface as :meth:`MomentModel.central_moments`)."""
        m1, S2, Sd, A3, B3 = self.central_parts(tau, points)
        Pe = np.asarray(Pe, dtype=float)
        return Pe * m1, Pe**2 * S2 + Sd, Pe**3 * A3 + Pe * B3

    def skewness(self, tau, Pe):
        """Skewness of the depth-averaged concentration along the flow at ``tau``."""
        _, variance, third = self.central_moments(tau, Pe)
        return third / variance**1.5


def _banded(blocks, p: int, n: int) -> np.ndarray:
    """Assemble element blocks (K, p+1, p+1), element e at offset e p, into LAPACK band form."""
    ab = np.zeros((2 * p + 1, n))
    K = blocks.shape[0]
    for e in range(K):
        o = e * p
        for a in range(p + 1):
            for c in range(p + 1):
                ab[p + a - c, o + c] += blocks[e, a, c]
    return ab


def build(edges, Dt_of_s, w_of_s, p: int, release_s=None, surface_terms=None) -> ResolventModel:
    """The hierarchy on the mesh ``edges`` (0 ... 1) with degree ``p``; ``Dt_of_s``/``w_of_s`` give
    D/D0 and v/v_mean - 1 at arrays of s (the mean of w is removed on the mesh's own rule, so the
    frame moves with the discrete mean exactly). ``surface_terms``: optional ``(D_terms,
    w_terms)``, each a tuple of ``(coefficient, exponent)`` with ``f = sum coefficient s^exponent``
    on the first element, integrated there exactly by Gauss–Jacobi rules (the power family's
    ``s^(alpha-1)`` puts a quarter of its integral below s = 1e-12 h when alpha = 0.05, beyond
    any graded Gauss–Legendre rule); without them the first element uses a graded rule."""
    xi, wq = _gauss(p + EXTRA_POINTS)
    values, slopes = _shape_functions(p, xi)
    a, b = edges[:-1, None], edges[1:, None]
    h = b - a
    s = a + 0.5 * h * (xi + 1.0)  # (K, q)
    weights = 0.5 * h * wq
    h0 = float(edges[1])

    def first_block(terms, derivative):
        """int over the first element of f phi_a phi_b (or phi_a' phi_b'), f = sum c s^e."""
        block = np.zeros((p + 1, p + 1))
        for coefficient, exponent in terms:
            x, wx = gauss_jacobi_01(p + 2, float(exponent)) if exponent != 0.0 else gauss_legendre_01(p + 2)
            V, S = _shape_functions(p, 2.0 * x - 1.0)
            B = S * (2.0 / h0) if derivative else V
            block += coefficient * h0 ** (exponent + 1.0) * np.einsum("q,qa,qb->ab", wx, B, B)
        return block

    if surface_terms is None:
        from .mixing import geometric_rule

        xg, wg, _ = geometric_rule(p + EXTRA_POINTS)
        first_values, first_slopes = _shape_functions(p, 2.0 * xg - 1.0)
        first_s, first_w = h0 * xg, h0 * wg

        def generic_first(f_first, derivative):
            S = first_slopes * (2.0 / h0) if derivative else first_values
            return np.einsum("q,qa,qb->ab", f_first * first_w, S, S)

    def element_integrals(f_inner, first, derivative):
        V = slopes if derivative else values
        scale = (2.0 / h[:, 0]) ** 2 if derivative else np.ones(h.shape[0])
        blocks = np.einsum("kq,qa,qb->kab", f_inner * weights, V, V) * scale[:, None, None]
        blocks[0] = first_block(first, derivative) if surface_terms is not None else generic_first(first, derivative)
        return blocks

    w_inner, D_inner = w_of_s(s), Dt_of_s(s)
    if surface_terms is None:
        w_first, D_first, ones_first = w_of_s(first_s), Dt_of_s(first_s), np.ones_like(first_s)
        mean_w = np.sum(w_inner[1:] * weights[1:]) + np.sum(w_first * first_w)
        w_first = w_first - mean_w
    else:
        D_first, w_first = surface_terms
        ones_first = ((1.0, 0.0),)
        mean_w = np.sum(w_inner[1:] * weights[1:]) + sum(c * h0 ** (e + 1.0) / (e + 1.0) for c, e in w_first)
        w_first = tuple(w_first) + ((-mean_w, 0.0),)
    w_inner = w_inner - mean_w
    ones_inner = np.ones_like(s)
    n = (len(edges) - 1) * p + 1
    M = _banded(element_integrals(ones_inner, ones_first, False), p, n)
    K = _banded(element_integrals(D_inner, D_first, True), p, n)
    Mw = _banded(element_integrals(w_inner, w_first, False), p, n)
    MD = _banded(element_integrals(D_inner, D_first, False), p, n)
    constant = np.zeros(n)
    constant[::p] = 1.0
    model = ResolventModel(p=p, n=n, M=M, K=K, Mw=Mw, MD=MD, m=np.zeros(n), load=None)
    m = model._apply(M, constant[:, None])[:, 0]
    load = None
    if release_s is not None:
        load = np.zeros(n)
        vertex = int(np.argmin(np.abs(edges - release_s)))
        if abs(edges[vertex] - release_s) <= EDGE_MERGE * max(abs(release_s), 1.0 - release_s):
            load[vertex * p] = 1.0  # release_s is a mesh vertex (to merging): the point load is the hat there
        else:  # inside an element (graded_edges left it ungraded): the shape functions there
            e = min(int(np.searchsorted(edges, release_s, side="right")) - 1, len(edges) - 2)
            xi = 2.0 * (release_s - edges[e]) / (edges[e + 1] - edges[e]) - 1.0
            load[e * p:e * p + p + 1] = _shape_functions(p, np.array([xi]))[0][0]
    return ResolventModel(p=p, n=n, M=M, K=K, Mw=Mw, MD=MD, m=m, load=load)


@lru_cache(maxsize=128)
def power_resolvent_model(alpha: float, c: float, b: float, release_s, p: int) -> ResolventModel:
    """The graded-mesh hierarchy for ``D/D0 = c + b s^(alpha-1)`` on the power family (cached)."""
    def Dt(s):
        if b == 0.0:
            return np.full_like(s, c)
        return c + b * np.exp((alpha - 1.0) * np.log(s))

    D_terms = ((c, 0.0), (b, alpha - 1.0))
    w_terms = ((1.0 / alpha, 0.0), (-(1.0 + alpha) / alpha, alpha))
    return build(graded_edges(Dt, release_s), Dt, lambda s: speed_deviation(alpha, s), p, release_s,
                 surface_terms=(tuple(t for t in D_terms if t[0] != 0.0), w_terms))


@lru_cache(maxsize=32)
def floor_resolvent_model(alpha: float, phi: float, release_s, p: int = 10) -> ResolventModel:
    """The graded-mesh hierarchy for Savage–Dai with a floor, ``D/D0 = max(s^(alpha-1), phi)``,
    with the kink s* (:func:`~granudisp.physics.dispersion.floor_depth`) as an element edge:
    independent of the floored flux-form eigenbasis, the reference that basis is tested and
    benchmarked against (tests/test_floor.py, benchmarks/bench_distribution.py). Cached."""
    from .dispersion import floor_depth

    alpha, phi = float(alpha), float(phi)
    release_s = None if release_s is None else float(release_s)
    D = lambda s: np.maximum(np.power(np.maximum(s, 1e-300), alpha - 1.0), phi)  # noqa: E731
    edges = graded_edges(D, release_s)
    s_star = math.exp(float(floor_depth(alpha, phi)))
    # a kink inside the first element is left to its graded rule: an edge at s* = 1.8e-25
    # (alpha = 1.15, phi = 2e-4) made an element [s*, 1.9e-6] and a variance 24 % off
    if edges[1] < s_star < 1.0:
        edges = merged_edges(np.concatenate([edges, [s_star]]))
    return build(edges, D, lambda s: speed_deviation(alpha, s), p, release_s)


def power_resolvent_models(alpha: float, c: float, b: float, release_s=None) -> tuple[ResolventModel, ResolventModel]:
    """(coarse, fine) graded-mesh models (degrees :data:`FEM_DEGREES`) for a power-family shape:
    report the fine one, the difference of the two is its error."""
    alpha, c, b = float(alpha), float(c), float(b)
    release_s = None if release_s is None else float(release_s)
    return tuple(power_resolvent_model(alpha, c, b, release_s, p) for p in FEM_DEGREES)
