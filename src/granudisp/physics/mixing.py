"""Transverse mixing: the slowest decay rate of depth variations, and the spectrum behind it.

Depth variations of a tracer in the layer relax under (paper Eq. 1 without the streamwise terms)

    dc/dt = d/dz (D(z) dc/dz),       D dc/dz = 0 at the bed z = 0 and the surface z = h,

whose decay rates are the eigenvalues ``0 = lambda_0 < lambda_1 < lambda_2 < ...`` of
``-d/dz(D d/dz)`` with no-flux ends. The slowest non-zero one sets the true transverse mixing
time ``t_mix = 1/lambda_1``; the paper's ``h^2/D0`` (Sect. 2) is its order of magnitude only.
In units of the scale D0 and with ``s = 1 - z/h`` (0 at the surface, 1 at the bed),
``lambda_1 = mu_1 D0/h^2`` where ``mu_1`` depends on the shape ``D/D0`` alone; on the power
family (see :mod:`~granudisp.physics.diffusivity`) ``D/D0 = c + b s**(alpha - 1)``, so
``mu_1 = mu_1(alpha, c, b)``.

Closed forms and limits
-----------------------
* D constant: ``mu_1 = pi^2`` (cosine modes).
* D = D0 s^(alpha-1) (Savage–Dai on the power family), alpha < 3: with ``nu = 1/(3 - alpha)``
  the eigenfunctions are ``s^((2-alpha)/2) J_(nu-1)(k s^((3-alpha)/2))`` and the flux condition
  at the bed gives ``J_nu(k) = 0``, so ``mu_1 = ((3 - alpha)/2)^2 j_(nu,1)^2`` (j the first zero
  of the Bessel function; tests/test_mixing.py checks the solver against scipy's J). As
  alpha -> 3, ``mu_1 -> 1/4``.
* D = D0 s^(alpha-1), alpha > 3: **no finite mixing time.** In the travel-time variable
  ``int ds/sqrt(D)`` the free surface lies infinitely far away once D vanishes faster than s^2;
  the spectrum above 0 is then continuous down to 0 (no gap), and any discretisation's
  ``mu_1`` goes to 0 as it resolves the surface better (``mu_1 ~ (surface resolution)^(alpha-3)``;
  :func:`refinement_sequence` shows it). Depth variations then decay slower than any
  exponential. At alpha = 3 exactly the continuous spectrum starts at 1/4, the limit from below.
  Every other case here has a gap: D bounded below (constant, Hwang–Hogg, the affine models on a
  table), or vanishing at most linearly at an end (a measured table).

Method (the flux form)
----------------------
The flux ``Q = D dphi/ds`` of an eigenfunction obeys ``-Q'' = mu Q/D`` with ``Q(0) = Q(1) = 0``:
the singular D appears only as the weight 1/D, and ``mu_1`` is the minimum of the Rayleigh
quotient ``int Q'^2 ds / int Q^2/D ds`` over ``Q`` in H^1_0. The Ritz method on a subspace gives
upper bounds that decrease monotonically to ``mu_1``; the eigenfunctions are recovered as
``phi_k = -Q_k'/sqrt(mu_k)``, orthonormal in ``int_0^1 . ds``, which the moment method needs
(:mod:`~granudisp.physics.moments`).

*Power family.* The basis lives in ``x`` with ``s = x**k``: ``Q_n = x^k (1 - x) P_(n-1)^(1,k)(2x-1)``
with derivative ``dQ_n/ds`` proportional to the Jacobi polynomial ``P_n^(0,k-1)(2x-1)``, which
makes the stiffness matrix exactly the identity (Rodrigues' formula), so only the mass matrix
``int Q_a Q_b / D ds`` is computed, by composite Gauss–Legendre on geometric panels towards the
surface, and ``eigh`` of one symmetric matrix gives everything. For Savage–Dai the eigenfunctions
are analytic in ``s^(3-alpha)``, so ``k = n/(3 - alpha)`` (n integer) makes them analytic in x:
the error falls exponentially with the basis size N (1e-15 at N = 16-32 for alpha in
[0.05, 2.999]). For c > 0, ``k = 2``. :func:`power_family_mixing` raises N until two successive
values agree to ``rtol`` (1e-11 by default), far inside the 1e-8 the issue asks for.

*Tables.* A measured D is linear between the table heights (an affine model on a table is
constant there), so the eigenfunctions are analytic inside each interval but not across: the
basis is continuous piecewise polynomials of degree p on the table's own intervals (hats and
integrated-Legendre bubbles), and p is raised until two values agree.

Everything is dimensionless (s, ``D/D0``, ``mu`` in units of ``D0/h^2``) and pure numpy.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from functools import cache, lru_cache

import numpy as np

from .quadrature import gauss_jacobi_01, gauss_legendre_01

#: Relative agreement of two successive refinements at which mu_1 is accepted.
DEFAULT_RTOL = 1e-11
#: Basis sizes tried, in order, on the power family.
POWER_SIZES = (12, 16, 24, 32, 48, 64)
#: Polynomial degrees tried per interval on a table.
TABLE_DEGREES = (3, 5, 7, 9, 12)
#: Below this distance from alpha = 3 (Savage–Dai) mu_1 comes from the large-order expansion of
#: the Bessel zero (order nu = 1/(3 - alpha) > 100), accurate there to 2e-10 (tests/test_mixing.py).
ASYMPTOTIC_BELOW = 1e-2

PI2 = math.pi**2


# --------------------------------------------------------------------------- quadrature
@cache
def geometric_rule(n_points: int, panels: int = 20, ratio: float = 0.25):
    """Composite Gauss–Legendre on [0, 1] with panels shrinking geometrically towards x = 0.

    Edges ``0, ratio**panels, ..., ratio, 1``; ``n_points`` per panel. Integrands with an
    algebraic end point behaviour at x = 0 (``x**gamma``, gamma > -1) converge exponentially in
    the number of panels, and polynomials of degree < 2 n_points are integrated exactly on each
    panel. Returns ``(x, w, log_x)`` (read-only arrays).
    """
    xg, wg = gauss_legendre_01(n_points)
    edges = np.concatenate([[0.0], ratio ** np.arange(panels, 0, -1, dtype=float), [1.0]])
    a, b = edges[:-1, None], edges[1:, None]
    x = (a + (b - a) * xg).ravel()
    w = ((b - a) * wg).ravel()
    log_x = np.log(x)
    for array in (x, w, log_x):
        array.setflags(write=False)
    return x, w, log_x


def jacobi(n_max: int, a: float, b: float, y) -> np.ndarray:
    """Jacobi polynomials ``P_n^(a,b)(y)`` for n = 0..n_max, shape ``(len(y), n_max + 1)``.

    Three-term recurrence (stable for y in [-1, 1]); a, b > -1.
    """
    y = np.asarray(y, dtype=float)
    P = np.empty((y.size, n_max + 1))
    P[:, 0] = 1.0
    if n_max >= 1:
        P[:, 1] = (a + 1.0) + (a + b + 2.0) * (y - 1.0) / 2.0
    for n in range(2, n_max + 1):
        t = 2.0 * n + a + b
        c1 = 2.0 * n * (n + a + b) * (t - 2.0)
        c2 = (t - 1.0) * (t * (t - 2.0) * y + a * a - b * b)
        c3 = 2.0 * (n + a - 1.0) * (n + b - 1.0) * t
        P[:, n] = (c2 * P[:, n - 1] - c3 * P[:, n - 2]) / c1
    return P


# ----------------------------------------------------------------------------- spectrum
@dataclass(frozen=True)
class Spectrum:
    """Discrete spectrum of ``-d/ds(D/D0 d/ds)`` with no-flux ends, in units of D0/h^2.

    ``mu`` (n,) ascending, the non-zero eigenvalues (the zero mode, phi_0 = 1, is implicit);
    ``s``, ``weights`` (m,) quadrature nodes and weights for ``int_0^1 . ds``; ``phi`` (m, n)
    the eigenfunctions at the nodes, orthonormal under that rule, or None where they are only
    computed when asked for (:meth:`eigenfunctions_at_nodes`); ``Dt`` (m,) D/D0 at the nodes.
    :meth:`values_at` evaluates the eigenfunctions anywhere in [0, 1]; :meth:`products` gives
    their weighted products.
    """

    mu: np.ndarray
    s: np.ndarray
    weights: np.ndarray
    phi: np.ndarray | None
    Dt: np.ndarray
    _evaluate: object  # callable s0 (array) -> (len(s0), n)
    #: callable f (m,) -> products (n+1, n+1), or None for the dense sum over the nodes
    _products: object = None
    #: callable () -> phi (m, n) where ``phi`` is None
    _phi_at_nodes: object = None

    def eigenfunctions_at_nodes(self) -> np.ndarray:
        """``phi`` (m, n), computed now where the spectrum did not keep it (a profile table's:
        only the dense fallback of :meth:`products` and the tests read it, and at 5000 rows it
        is 40,000 x 743, 240 MB)."""
        return self.phi if self.phi is not None else self._phi_at_nodes()

    def values_at(self, s0) -> np.ndarray:
        """``phi_k(s0)`` for each k, shape ``(len(s0), n)`` (s0 in [0, 1])."""
        return self._evaluate(np.atleast_1d(np.asarray(s0, dtype=float)))

    def products(self, f) -> np.ndarray:
        """``int f phi_j phi_k ds`` by the spectrum's rule, j, k = 0 .. n with phi_0 = 1, for
        ``f`` given at the nodes: shape (n+1, n+1). A dense sum over the nodes (m (n+1)^2), unless
        the spectrum knows a cheaper way to the same sum (a profile table's finite elements:
        :func:`~granudisp.physics.table_modes.table_spectrum`)."""
        f = np.asarray(f, dtype=float)
        if self._products is not None:
            return self._products(f)
        basis = np.column_stack([np.ones(self.s.size), self.eigenfunctions_at_nodes()])
        return (basis * self.weights[:, None]).T @ (basis * f[:, None])


def _log_shape(log_s, alpha, c, b):
    """``log(D/D0) = log(c + b s**(alpha - 1))`` from log s, without overflow or underflow."""
    if b == 0.0:
        return np.full_like(log_s, math.log(c))
    shear = math.log(b) + (alpha - 1.0) * log_s
    if c == 0.0:
        return shear
    return np.logaddexp(math.log(c), shear)


def mixing_map_exponent(alpha: float, c: float) -> float:
    """Exponent k of the map ``s = x**k`` used for mu_1 on the power family.

    Savage–Dai (c = 0, alpha < 3): ``k = n/(3 - alpha)`` with the smallest integer n giving
    k >= 1, so the eigenfunctions (series in s^(3-alpha)) are analytic in x. Otherwise k = 2.
    """
    if c == 0.0 and alpha < 3.0:
        n = max(1, math.ceil(3.0 - alpha - 1e-12))
        return n / (3.0 - alpha)
    return 2.0


#: Largest map exponent the moment method uses. Savage–Dai just below alpha = 3 would ask for
#: ``k = 1/(3 - alpha)`` (1e6 at alpha = 2.999999: a quadrature of ~1e7 nodes per basis
#: function); there :func:`log_depth_spectrum` serves instead, and a capped k keeps any direct
#: call bounded in memory (the coarse/fine difference then reports the lost accuracy).
MAX_MAP_EXPONENT = 200.0


def moment_map_exponent(alpha: float, c: float) -> float:
    """Exponent k of ``s = x**k`` for the moment method, which also needs the speed profile
    ``s**alpha`` to be smooth in x (``k alpha >= 3``) while keeping the Savage–Dai eigenfunctions
    analytic (k a multiple of ``1/(3 - alpha)``) and k moderate (<= 16 where possible; never
    above :data:`MAX_MAP_EXPONENT`)."""
    if c == 0.0 and alpha < 3.0:
        gap = 3.0 - alpha
        n_min = max(1, math.ceil(gap - 1e-12))
        n_smooth = math.ceil(3.0 * gap / alpha - 1e-12)
        n = max(n_min, min(n_smooth, math.floor(16.0 * gap)))
        return min(n / gap, MAX_MAP_EXPONENT)
    return float(max(2, min(8, math.ceil(3.0 / alpha - 1e-12))))


#: Ritz values theta = 1/mu below this fraction of the largest are rounding noise (they can
#: even come out negative); those modes (mu > 1e12 mu_1) are dropped. Their weight in any
#: moment is of order mu_1/mu, below 1e-12.
RESOLVED_FRACTION = 1e-12


def _resolved(theta, vectors):
    keep = theta > RESOLVED_FRACTION * theta[0]
    return theta[keep], vectors[:, keep]


def power_family_spectrum(alpha: float, c: float, b: float, N: int, k: float | None = None) -> Spectrum:
    """Ritz spectrum of the flux form on the power family with an N-function Jacobi basis.

    Parameters: ``alpha > 0`` profile exponent; ``c, b >= 0`` with ``D/D0 = c + b s**(alpha-1)``;
    ``N`` basis size; ``k`` map exponent (default :func:`mixing_map_exponent`). The integrals
    use :func:`geometric_rule` with ``N + k/2 + 20`` points per panel. (A Gauss–Jacobi rule for the
    weight x^(k-1) would be exact for Savage–Dai, but its weights lose accuracy for large k.)
    """
    alpha, c, b = float(alpha), float(c), float(b)
    if k is None:
        k = mixing_map_exponent(alpha, c)
    n_points = int(N + math.ceil(k / 2.0) + 20)
    x, wx, log_x = geometric_rule(n_points)
    log_ds = np.log(wx * k) + (k - 1.0) * log_x
    log_s = k * log_x
    log_D = _log_shape(log_s, alpha, c, b)
    n = np.arange(1, N + 1, dtype=float)
    y = 2.0 * x - 1.0
    norm = np.sqrt((2.0 * n + k) / k)
    f = norm * jacobi(N, 0.0, k - 1.0, y)[:, 1:]  # dQ_n/ds: orthonormal in int . ds
    Q_over_xk = -(norm * k / n) * (1.0 - x)[:, None] * jacobi(N - 1, 1.0, k, y)  # Q_n / x^k
    mass_weight = np.exp(log_ds + 2.0 * log_s - log_D)
    A = (Q_over_xk * mass_weight[:, None]).T @ Q_over_xk  # int Q_a Q_b / D ds; stiffness = I
    theta, Y = np.linalg.eigh(A)  # theta = 1/mu, ascending
    theta, Y = _resolved(theta[::-1], Y[:, ::-1])
    mu = 1.0 / theta
    phi = -(f @ Y)  # phi_k = -Q_k' (unit norm: the stiffness is the identity)

    def evaluate(s0, N=N, k=k, Y=Y, norm=norm):
        x0 = np.power(np.clip(s0, 0.0, 1.0), 1.0 / k)
        return -(norm * jacobi(N, 0.0, k - 1.0, 2.0 * x0 - 1.0)[:, 1:]) @ Y

    s = np.exp(log_s)
    return Spectrum(mu=mu, s=s, weights=np.exp(log_ds), phi=phi, Dt=np.exp(log_D), _evaluate=evaluate)


# ------------------------------------------------- Savage–Dai near alpha = 3: log depth
#: Depth of the log-depth domain, ``t = -ln s`` in [0, LOG_DEPTH]: the layer above
#: ``s = e^-40`` is cut off by a no-flux wall. A uniformly mixed tracer has mass e^-40 there
#: and, for alpha near 3, the drift in t (about -(alpha - 2) per unit time) pushes tracers away
#: from it, so the moments change by a relative O(e^-40) (tests/test_moments.py: the moments at
#: depths 30 and 40 agree to rounding).
LOG_DEPTH = 40.0


def log_depth_spectrum(alpha: float, b: float, N: int, depth: float = LOG_DEPTH) -> Spectrum:
    """Galerkin spectrum of ``-d/ds(b s^(alpha-1) d/ds)`` (Savage–Dai) in the log depth ``t = -ln s``.

    Near alpha = 3 the eigenfunctions grow like ``s^(-1/2)`` towards the surface (at alpha = 3
    the spectrum is continuous, with generalised eigenfunctions ``s^(-1/2 +- i kappa)``) and
    the mapped Jacobi basis of :func:`power_family_spectrum` needs ``k ~ 1/(3 - alpha)``. Here
    ``phi = e^(t/2) psi(t)``, so ``int phi^2 ds = int psi^2 dt`` and the energy is
    ``int D phi_s^2 ds = b int e^((3-alpha) t) (psi' + psi/2)^2 dt``: smooth, bounded
    coefficients for alpha near 3 (valid for ``|3 - alpha| <~ 0.1``: the factor
    ``e^((3-alpha) depth)`` must stay moderate). ``psi`` is a polynomial of degree N in
    ``y = sqrt(t/depth)`` (which resolves the bed's boundary layer at short times), made
    orthogonal to the exact zero mode ``psi_0 = e^(-t/2)`` (phi_0 = 1). Parameters: alpha
    (near 3), b > 0 (D/D0 = b s^(alpha-1)), N basis degree, depth the cut-off in t.
    """
    alpha, b = float(alpha), float(b)
    gap = 3.0 - alpha
    xg, wg = gauss_legendre_01(2 * N + 40)
    u = 2.0 * xg - 1.0  # Legendre variable on [-1, 1]
    t = depth * xg**2
    wt = 2.0 * depth * xg * wg  # dt = 2 depth y dy
    V = np.polynomial.legendre.legvander(u, N)
    derivative = np.polynomial.legendre.legder(np.eye(N + 1))  # coefficients of P_n'(u)
    dV = np.polynomial.legendre.legvander(u, N - 1) @ derivative * (1.0 / (depth * xg))[:, None]  # d/dt
    psi0 = np.exp(-0.5 * t) / math.sqrt(-math.expm1(-depth))
    overlap = (V * wt[:, None]).T @ psi0
    P = V - np.outer(psi0, overlap)
    dP = dV + np.outer(0.5 * psi0, overlap)
    gram_values, gram_vectors = np.linalg.eigh((P * wt[:, None]).T @ P)
    keep = gram_values > 1e-14 * gram_values[-1]  # drops the direction of psi_0 itself
    to_orthonormal = gram_vectors[:, keep] / np.sqrt(gram_values[keep])
    P, dP = P @ to_orthonormal, dP @ to_orthonormal
    F = dP + 0.5 * P
    K = b * (F * (wt * np.exp(gap * t))[:, None]).T @ F
    mu, Y = np.linalg.eigh(0.5 * (K + K.T))
    growth = np.exp(0.5 * t)
    phi = growth[:, None] * (P @ Y)
    coefficients = to_orthonormal @ Y
    overlap_Y = overlap @ coefficients

    def evaluate(s0, coefficients=coefficients, overlap_Y=overlap_Y):
        with np.errstate(divide="ignore"):
            t0 = -np.log(np.clip(s0, 0.0, 1.0))
        if np.any(t0 > depth):
            raise ValueError(f"a release above s = e^-{depth:g} lies outside the log-depth domain")
        u0 = 2.0 * np.sqrt(t0 / depth) - 1.0
        psi0_at = np.exp(-0.5 * t0) / math.sqrt(-math.expm1(-depth))
        rows = np.polynomial.legendre.legvander(u0, N) @ coefficients - np.outer(psi0_at, overlap_Y)
        return np.exp(0.5 * t0)[:, None] * rows

    s = np.exp(-t)
    return Spectrum(mu=mu, s=s, weights=s * wt, phi=phi, Dt=b * np.exp(-(alpha - 1.0) * t), _evaluate=evaluate)


# ------------------------------------------------------------------------------ tables
def _lobatto(p: int, xi):
    """Shape functions on [-1, 1]: hats (1-xi)/2, (1+xi)/2, then bubbles j = 2..p, scaled so
    that their derivatives (Legendre polynomials) are orthonormal. Values and d/dxi."""
    xi = np.asarray(xi, dtype=float)
    P = np.polynomial.legendre.legvander(xi, p)  # P_0..P_p
    values = [0.5 * (1.0 - xi), 0.5 * (1.0 + xi)]
    slopes = [np.full_like(xi, -0.5), np.full_like(xi, 0.5)]
    for j in range(2, p + 1):
        scale = math.sqrt((2.0 * j - 1.0) / 2.0)
        values.append(scale * (P[:, j] - P[:, j - 2]) / (2.0 * j - 1.0))
        slopes.append(scale * P[:, j - 1])
    return np.array(values).T, np.array(slopes).T


def table_spectrum(s_edges, Dt_left, Dt_right, p: int, focus=None) -> Spectrum:
    """Ritz spectrum of the flux form for a piecewise-linear D/D0 on the intervals of a table.

    Parameters: ``s_edges`` (K+1,) increasing from 0 (surface) to 1 (bed); ``Dt_left``,
    ``Dt_right`` (K,) D/D0 at the two ends of each interval (equal for a piecewise-constant D;
    zero allowed only at s = 0 or s = 1); ``p`` polynomial degree per element (>= 2);
    ``focus`` optional release height s0 to grade the elements towards. Tables of more than
    :data:`~granudisp.physics.table_modes.MAX_ELEMENTS` intervals use graded macro elements
    (:mod:`~granudisp.physics.table_modes`), so the cost stays bounded in the rows.
    """
    from .table_modes import table_spectrum as graded_spectrum

    return graded_spectrum(s_edges, Dt_left, Dt_right, p, focus=focus)


# ------------------------------------------------------------------------ mixing rates
@dataclass(frozen=True)
class MixingRate:
    """``mu_1`` in units of D0/h^2 (0.0 when there is no finite mixing time), the estimated
    error of the accepted value (difference of the last two refinements), and the size used."""

    mu: float
    error: float
    size: int
    method: str

    @property
    def finite(self) -> bool:
        return self.mu > 0.0


#: ``a = -a_1 / 2^(1/3)`` with a_1 the first zero of the Airy function Ai.
_AIRY = 2.338107410459767038489197 / 2.0 ** (1.0 / 3.0)


def bessel_zero_large_order(nu):
    """First positive zero of J_nu for large nu: Olver's expansion (DLMF 10.21.40; the numbers in
    Abramowitz & Stegun 9.5.14) with its coefficients from the Airy zero, ``t = nu^(-2/3)``::

        j/nu = 1 + a t + (3/10) a^2 t^2 + ((5 - a^3)/350) t^3 - ((479 a^4 + 20 a)/63000) t^4 + 0.043 t^5

    Relative error below 1e-12 for nu >= 1000 (tests/test_mixing.py, against scipy).
    """
    nu = np.asarray(nu, dtype=float)
    t = nu ** (-2.0 / 3.0)
    a = _AIRY
    series = (1.0 + a * t + 0.3 * a**2 * t**2 + (5.0 - a**3) / 350.0 * t**3
              - (479.0 * a**4 + 20.0 * a) / 63000.0 * t**4 + 0.043 * t**5)
    return nu * series


def savage_dai_closed(alpha):
    """``mu_1`` for D = D0 s^(alpha-1) near alpha = 3 from the large-order Bessel zero:
    ``((3 - alpha)/2)^2 j_(nu,1)^2 = (j_(nu,1)/(2 nu))^2``, nu = 1/(3 - alpha)."""
    nu = 1.0 / (3.0 - np.asarray(alpha, dtype=float))
    return (bessel_zero_large_order(nu) / (2.0 * nu)) ** 2


def power_family_mixing(alpha: float, c: float, b: float, rtol: float = DEFAULT_RTOL) -> MixingRate:
    """``mu_1(alpha, c, b)``, with ``lambda_1 = mu_1 D0/h^2``, for D/D0 = c + b s^(alpha-1).

    Closed forms where they exist (constant D: pi^2; Savage–Dai at alpha = 3: 1/4 and just
    below it the Bessel expansion), no finite mixing time for Savage–Dai with alpha > 3
    (``mu = 0``), otherwise the Ritz solver with the basis grown until two sizes agree to rtol.
    """
    alpha, c, b = float(alpha), float(c), float(b)
    if b == 0.0:  # D/D0 = c: the rate scales with it (c = 1 unless a floor binds everywhere)
        return MixingRate(PI2 * c, 0.0, 0, "closed: constant D")
    if c == 0.0:
        if alpha > 3.0:
            return MixingRate(0.0, 0.0, 0, "none: D vanishes faster than s^2 at the surface")
        if alpha == 3.0:
            return MixingRate(0.25, 0.0, 0, "closed: bottom of the continuous spectrum")
        if 3.0 - alpha < ASYMPTOTIC_BELOW:
            return MixingRate(float(savage_dai_closed(alpha)), 1e-12, 0, "closed: Bessel zero, large order")
    return _ritz_mixing(alpha, c, b, rtol)


def _refined(levels, first_eigenvalue, rtol: float, converged: str, not_converged: str) -> MixingRate:
    """Raise the basis through ``levels`` until two successive ``mu_1`` agree to ``rtol``
    (the Ritz values are upper bounds that fall towards the limit; the last difference is the
    error estimate reported)."""
    previous = None
    for level in levels:
        mu = float(first_eigenvalue(level))
        if previous is not None and abs(mu - previous) <= rtol * mu:
            return MixingRate(mu, abs(mu - previous), level, converged)
        previous = mu
    return MixingRate(mu, abs(mu - previous), level, not_converged)


@lru_cache(maxsize=65536)
def _ritz_mixing(alpha: float, c: float, b: float, rtol: float) -> MixingRate:
    return _refined(POWER_SIZES, lambda N: power_family_spectrum(alpha, c, b, N).mu[0], rtol,
                    "ritz", "ritz (not converged)")


#: Sizes and rule of the vectorised solver for many shapes with c > 0 (k = 2): the mass weight
#: carries x^5, so panels below x ~ 1e-3 add less than 1e-15 and are left out.
MANY_SIZES = (24, 40)
MANY_PANELS = 5
#: A vectorised value is accepted when the last four coefficients of its eigenvector (in the
#: orthonormal Jacobi basis) are below this: on 20,000 random Hwang–Hogg shapes (alpha 0.3-3.9,
#: K shear 0.01-200) the accepted values at size 24 (99 %) were within 1e-11 of size 40.
MANY_TAIL = 1e-5
#: Power iterations for the largest Ritz value theta = 1/mu (convergence (mu_1/mu_2)^2 per step).
MANY_ITERATIONS = 80
#: Above this many unique shapes, :func:`mixing_rates` uses the vectorised solver (results
#: equal the one-at-a-time solver's to ~1e-11, not always to the last digit).
VECTORISE_ABOVE = 64


@cache
def _many_basis(N: int):
    x, wx, log_x = geometric_rule(N + 21, panels=MANY_PANELS)
    k = 2.0
    n = np.arange(1, N + 1, dtype=float)
    norm = np.sqrt((2.0 * n + k) / k)
    Qt = -(norm * k / n) * (1.0 - x)[:, None] * jacobi(N - 1, 1.0, k, 2.0 * x - 1.0)
    upper = np.triu_indices(N)
    products = Qt[:, upper[0]] * Qt[:, upper[1]]  # (nodes, N(N+1)/2)
    base_weight = wx * k * x ** (k - 1.0) * x ** (2.0 * k)  # ds and Q = x^k Qt
    return products, upper, base_weight, k * log_x


def _ritz_many(alpha, c, b, N: int, chunk: int = 4096):
    """Smallest Ritz value mu for many shapes with c > 0 at once (k = 2, basis size N), by power
    iteration on the mass matrix (its largest eigenvalue is 1/mu), started from the first basis
    function, which is close to the eigenvector. Returns ``(mu, accepted)``: settled, and the
    eigenvector's tail below :data:`MANY_TAIL`."""
    products, upper, base_weight, log_s = _many_basis(N)
    mu = np.empty(alpha.size)
    accepted = np.empty(alpha.size, dtype=bool)
    for start in range(0, alpha.size, chunk):
        a, cc, bb = (v[start:start + chunk, None] for v in (alpha, c, b))
        D = cc + bb * np.exp((a - 1.0) * log_s[None, :])
        packed = (base_weight[None, :] / D) @ products  # (m, N(N+1)/2)
        A = np.zeros((packed.shape[0], N, N))
        A[:, upper[0], upper[1]] = packed
        A[:, upper[1], upper[0]] = packed
        y = np.zeros((packed.shape[0], N))
        y[:, 0] = 1.0
        theta = np.zeros(packed.shape[0])
        for _ in range(MANY_ITERATIONS):
            z = np.einsum("mij,mj->mi", A, y)
            previous, theta = theta, np.einsum("mi,mi->m", z, y)  # Rayleigh quotient (|y| = 1)
            y = z / np.sqrt(np.einsum("mi,mi->m", z, z))[:, None]
            settled = np.abs(theta - previous) <= 1e-15 * theta
            if settled.all():
                break
        mu[start:start + chunk] = 1.0 / theta
        accepted[start:start + chunk] = settled & (np.max(np.abs(y[:, -4:]), axis=1) < MANY_TAIL)
    return mu, accepted


def power_family_mixing_many(alpha, c, b, rtol: float = DEFAULT_RTOL):
    """``mu_1`` for many power-family shapes with c > 0 (1-d arrays): the vectorised Ritz solver
    at size 24, again at 40 where its eigenvector's tail is not small, and the one-at-a-time
    adaptive solver for whatever is left."""
    alpha, c, b = (np.asarray(v, dtype=float) for v in (alpha, c, b))
    out, accepted = _ritz_many(alpha, c, b, MANY_SIZES[0])
    rest = np.flatnonzero(~accepted)
    if rest.size:
        again, ok = _ritz_many(alpha[rest], c[rest], b[rest], MANY_SIZES[1])
        out[rest[ok]] = again[ok]
        for i in rest[~ok]:
            out[i] = power_family_mixing(alpha[i], c[i], b[i], rtol).mu
    return out


def refinement_sequence(alpha: float, c: float, b: float, sizes=(8, 16, 32, 64, 128), k: float = 2.0):
    """``mu_1`` of the Ritz method for growing basis sizes with a fixed map ``s = x**k``.

    Where a gap exists the values settle; where it does not (Savage–Dai, alpha > 3) they fall
    towards 0 without bound (roughly like a power of the size). Used by the tests to check the
    analytic verdict of :func:`power_family_mixing`.
    """
    return np.array([power_family_spectrum(alpha, c, b, N, k=k).mu[0] for N in sizes])


# ------------------------------------------------------ Savage–Dai, many alphas at once
#: Chebyshev interpolant of mu_1 in w = (3 - alpha)^(2/3) on [W_LOW, W_HIGH], i.e. alpha from
#: 3 - ASYMPTOTIC_BELOW down to 0. The variable w makes the alpha -> 3 behaviour (a series in
#: nu^(-2/3)) smooth: degree 24 already meets the solver to 4e-14 on a 300-point grid.
W_LOW, W_HIGH = ASYMPTOTIC_BELOW ** (2.0 / 3.0), 3.0 ** (2.0 / 3.0)
CHEBYSHEV_DEGREE = 28


def _w_to_u(w):
    return (2.0 * w - (W_HIGH + W_LOW)) / (W_HIGH - W_LOW)


#: Chebyshev coefficients of mu_1(alpha) for Savage–Dai in u = (2w - W_HIGH - W_LOW)/(W_HIGH - W_LOW),
#: as :func:`build_savage_dai_interpolant` makes them from the Ritz solver (stored, so a
#: closed-form scene pays no start-up cost; tests/test_mixing.py rebuilds them and checks both
#: the coefficients and the interpolant against the solver and against scipy's Bessel zeros).
SAVAGE_DAI_CHEBYSHEV = np.array([
    6.879837455734701, 8.979097970447878, 2.7417611412613203, 0.35181165942118586,
    0.004446615192361322, -0.0008179882541609071, 0.00015090719934348292, -2.5208718931628517e-05,
    3.199724691847053e-06, -7.630715176968251e-08, -1.2425377009958467e-07, 5.029415563012298e-08,
    -1.1892662603741766e-08, 1.423592473493996e-09, 2.525234253082934e-10, -2.0607840376840138e-10,
    6.405321241463635e-11, -9.05302651398202e-12, -2.0543492855759165e-12, 1.821025938219509e-12,
    -6.184195722147126e-13, 8.175213288799553e-14, 2.9915698361281973e-14, -2.614930084794288e-14,
    7.119405684240602e-15, -4.096886181539856e-15, 5.230026127282381e-16, -4.563662784512644e-15,
    -8.693989467083219e-16,
])
SAVAGE_DAI_CHEBYSHEV.setflags(write=False)


def build_savage_dai_interpolant(degree: int = CHEBYSHEV_DEGREE):
    """Chebyshev coefficients of ``mu_1(alpha)`` for Savage–Dai from the Ritz solver at the
    Chebyshev points of the first kind (about 0.05 s), validated: at every fifth point halfway
    between nodes it must agree with the solver to 1e-11, or this raises."""
    j = np.arange(degree + 1)
    u = np.cos(np.pi * (j + 0.5) / (degree + 1))
    w = 0.5 * (u * (W_HIGH - W_LOW) + W_HIGH + W_LOW)
    alpha = 3.0 - w**1.5
    values = np.array([_ritz_mixing(float(a), 0.0, 1.0, DEFAULT_RTOL).mu for a in alpha])
    coef = np.polynomial.chebyshev.chebfit(u, values, degree)
    check_u = np.cos(np.pi * (np.arange(degree) + 1.0) / (degree + 1))[::5]
    check_alpha = 3.0 - (0.5 * (check_u * (W_HIGH - W_LOW) + W_HIGH + W_LOW)) ** 1.5
    exact = np.array([_ritz_mixing(float(a), 0.0, 1.0, DEFAULT_RTOL).mu for a in check_alpha])
    error = np.max(np.abs(np.polynomial.chebyshev.chebval(check_u, coef) / exact - 1.0))
    if not error < 1e-11:
        raise RuntimeError(f"Savage–Dai mixing interpolant misses the solver by {error:.2e}")
    return coef


def savage_dai_mixing(alpha):
    """``mu_1`` for D = D0 s^(alpha-1), vectorised over alpha > 0: the Chebyshev interpolant on
    (0, 3 - ASYMPTOTIC_BELOW], the Bessel expansion above, 1/4 at 3 and 0 (no finite mixing
    time) beyond. The same arithmetic serves one scene and a million rows."""
    alpha = np.asarray(alpha, dtype=float)
    out = np.zeros(alpha.shape)
    gap = 3.0 - alpha
    middle = gap >= ASYMPTOTIC_BELOW
    near = (gap > 0.0) & ~middle
    if middle.any():
        u = _w_to_u(gap[middle] ** (2.0 / 3.0))
        out[middle] = np.polynomial.chebyshev.chebval(u, SAVAGE_DAI_CHEBYSHEV)
    if near.any():
        out[near] = savage_dai_closed(alpha[near])
    out[gap == 0.0] = 0.25
    out[~np.isfinite(alpha)] = np.nan
    return out


def mixing_rates(alpha, c, b, floor=0.0):
    """``mu_1`` for each entry of the power family (arrays broadcast together); 0.0 where there
    is no finite mixing time. Constant D and Savage–Dai are vectorised (closed form, interpolant);
    other shapes are solved once per unique (alpha, c, b): one at a time for a few, by the
    vectorised solver for many (:func:`power_family_mixing_many`). ``floor`` (phi = D_floor/D0,
    0 for none; Savage–Dai rows only) gives ``D/D0 = max(s**(alpha-1), phi)``, solved once per
    unique (alpha, phi) by :func:`floor_mixing`."""
    alpha, c, b, floor = (np.asarray(v, dtype=float) for v in np.broadcast_arrays(alpha, c, b, floor))
    out = np.full(alpha.shape, np.nan)
    constant = b == 0.0
    out[constant] = PI2 * c[constant]  # D/D0 = c
    floored = (c == 0.0) & ~constant & (floor > 0.0)
    if floored.any():
        pairs, inverse = np.unique(np.stack([alpha[floored], floor[floored]], axis=1), axis=0, return_inverse=True)
        out[floored] = np.array([floor_mixing(float(a), float(f)).mu for a, f in pairs])[inverse.ravel()]
    savage_dai = (c == 0.0) & ~constant & ~floored
    if savage_dai.any():
        out[savage_dai] = savage_dai_mixing(alpha[savage_dai])
    rest = ~constant & ~savage_dai & ~floored & np.isfinite(alpha) & np.isfinite(c)
    if rest.any():
        keys = np.stack([alpha[rest], c[rest], b[rest]], axis=1)
        unique, inverse = np.unique(keys, axis=0, return_inverse=True)
        if len(unique) > VECTORISE_ABOVE:
            values = power_family_mixing_many(unique[:, 0], unique[:, 1], unique[:, 2])
        else:
            values = np.array([power_family_mixing(*row).mu for row in unique])
        out[rest] = values[inverse.ravel()]
    return out


def table_mixing(s_edges, Dt_left, Dt_right, rtol: float = DEFAULT_RTOL) -> MixingRate:
    """``mu_1`` for a piecewise-linear D/D0 on a table's intervals (see :func:`table_spectrum`),
    the degree per interval raised until two values agree to rtol."""
    from .table_modes import first_rate

    return _refined(TABLE_DEGREES, lambda p: first_rate(s_edges, Dt_left, Dt_right, p), rtol,
                    "ritz (table)", "ritz (table, not converged)")


# ------------------------------------------------------------- Savage–Dai with a floor
#: Polynomial degrees per element tried for the floored shape, and the ratio of the geometric
#: elements on the power-law side (D changes by ratio^(alpha-1) across one element).
FLOOR_DEGREES = (8, 12, 16, 20)
FLOOR_RATIO = 4.0
#: Elements graded towards s = 0 on the power-law side when alpha < 1 (D -> infinity there),
#: as in :func:`geometric_rule`; and the most elements on the side of s* (a floor far below D0).
FLOOR_SURFACE_LAYERS, FLOOR_MAX_ELEMENTS = 20, 60


def surface_graded_edges(top: float) -> np.ndarray:
    """0, then ``top 4^-FLOOR_SURFACE_LAYERS``, ..., ``top/4``, ``top``: elements shrinking by 1/4
    towards s = 0, where D diverges (alpha < 1)."""
    return np.concatenate([[0.0], top * 0.25 ** np.arange(FLOOR_SURFACE_LAYERS, -1, -1, dtype=float)])


#: No edge of the floored basis lies closer to the surface than this (4^-20, the singular
#: layer's smallest element, :func:`surface_graded_edges` of 1), the kink s* included
#: (:func:`floor_element_edges`). A surface release takes ``phi_k(0) = -Q_k'(0)/sqrt(mu_k)``
#: from the first element, whose rounding grows like 1/width: with s* = 1e-150 (alpha = 1.018,
#: phi = 2e-3) the release's projections came out 1e55 and the variance -1e106; and at 1e-352
#: s* underflowed to 0 (edges not increasing: an internal error).
SMALLEST_EDGE = 0.25**FLOOR_SURFACE_LAYERS


def floor_element_edges(alpha: float, floor: float, widest: float = 1.0) -> np.ndarray:
    """Element edges in s for ``D/D0 = max(s**(alpha-1), phi)``: an edge at the kink s*
    (:func:`~granudisp.physics.dispersion.floor_depth`), one element where D is the floor
    (constant: the eigenfunctions are trigonometric there), and on the power-law side elements
    growing geometrically away from s* by :data:`FLOOR_RATIO` (alpha > 1), or shrinking
    geometrically towards s = 0 (alpha < 1, where D -> infinity); every element wider than
    ``widest`` split into equal parts (the finer basis of the distribution, whose modes before
    mixing oscillate across the whole depth: :data:`FLOOR_FINER_WIDEST`)."""
    return split_wide(_floor_edges(alpha, floor), widest)


#: The widest element of the distribution's finer floored basis (:func:`floor_element_edges`,
#: ``distribution.floor_layer``).
FLOOR_FINER_WIDEST = 0.25


def split_wide(edges, widest: float):
    """``edges`` (increasing) with every element wider than ``widest`` split into equal parts; the
    edges given are kept exactly (also a profile table's intervals, ``transverse.table_shape``)."""
    parts = [np.linspace(a, b, max(1, math.ceil((b - a) / widest - 1e-9)) + 1)[:-1]
             for a, b in zip(edges[:-1], edges[1:])]
    return np.concatenate(parts + [edges[-1:]])


def _floor_edges(alpha: float, floor: float) -> np.ndarray:
    """:func:`floor_element_edges` before any split."""
    from .dispersion import floor_depth

    # no edge above the surface closer than SMALLEST_EDGE: a kink nearer the surface lies inside
    # the first element, where D stays max(s^(alpha-1), phi) (the layer above s* carries less
    # than 1e-12 of any depth integral there)
    log_s_star = max(float(floor_depth(alpha, floor)), math.log(SMALLEST_EDGE))
    if alpha > 1.0:
        count = min(FLOOR_MAX_ELEMENTS, max(1, math.ceil(-log_s_star / math.log(FLOOR_RATIO))))
        power_side = np.exp(log_s_star * (1.0 - np.arange(count + 1) / count))  # s* ... 1
        return np.concatenate([[0.0], power_side]) if log_s_star < 0.0 else np.array([0.0, 1.0])
    s_star = math.exp(log_s_star)
    power_side = surface_graded_edges(s_star)
    power_side = power_side[(power_side == 0.0) | (power_side >= SMALLEST_EDGE * (1.0 - 1e-12))]
    return power_side if s_star >= 1.0 else np.concatenate([power_side, [1.0]])


#: Elements graded geometrically (ratio 1/4) towards where a release at one height starts, in
#: the flux-form bases (:func:`release_graded_edges`).
RELEASE_GRADED = 4
#: A first element narrower than this is already graded to the surface (D diverging there): a
#: surface release adds no elements inside it.
GRADED_SURFACE = 1e-6


#: Element edges closer than this times their size merge (:func:`merged_edges`).
EDGE_MERGE = 1e-9


def merged_edges(points) -> np.ndarray:
    """Sorted edges in [0, 1] with a point dropped where it lies within :data:`EDGE_MERGE` of its
    own size above the one before it, 0 and 1 kept exact. A release a rounding away from an
    edge (h = 10 cm, z0 = 7.5 cm: s0 = 0.25 + 1 ulp against the grading's 1/4) made an element
    1e-17 wide, a stiffness matrix singular in practice, and variances off by 0.5 to 12 that the
    check basis (the same mesh) did not see; merged, they are the neighbours' to 1e-7."""
    points = np.unique(np.clip(np.asarray(points, dtype=float), 0.0, 1.0))
    kept = [float(points[0])]
    for point in points[1:].tolist():
        if point - kept[-1] > EDGE_MERGE * point:
            kept.append(point)
    if points[-1] == 1.0:
        kept[-1] = 1.0  # the bed stays an edge, in place of a point a rounding below it
    return np.array(kept)


def release_graded_edges(edges, release_s) -> np.ndarray:
    """``edges`` (0 ... 1) with the elements a release at one height ``release_s`` needs, where
    the tracer is a spike of width ``sqrt(2 D t)``: :data:`RELEASE_GRADED` elements shrinking by
    1/4 towards the bed (from 1/2), towards the release height from either side (from half its
    distance to the nearer end), and for a surface release inside the first element (unless
    narrower than :data:`GRADED_SURFACE`), as the moments' graded mesh does
    (:mod:`~granudisp.physics.resolvent`). Measured on Savage–Dai with a floor (alpha = 0.5, 1.5,
    2, phi = 2, 0.05, 0.05), against that mesh: the variance of a bed or mid-depth release off by
    14 % .. 3x at tau mu_1 = 1e-3 .. 10 on the floor's own edges, 1e-7 .. 3e-10 on these; at the
    surface (alpha = 2) 2e-2 against 1e-5."""
    edges = np.asarray(edges, dtype=float)
    if release_s is None:
        return edges
    release_s = float(release_s)
    shrink = 0.25 ** np.arange(RELEASE_GRADED)
    points = [edges, 1.0 - 0.5 * shrink]
    first = float(np.min(edges[edges > 0.0]))
    if release_s == 0.0 and first > GRADED_SURFACE:
        points.append(0.5 * first * shrink)
    if 0.0 < release_s < 1.0:
        gap = 0.5 * min(release_s, 1.0 - release_s)
        points += [np.array([release_s]), release_s - gap * shrink, release_s + gap * shrink]
    return merged_edges(np.concatenate(points))


@lru_cache(maxsize=64)  # the mixing time and the moments of one row build the same degrees
def floor_spectrum(alpha: float, floor: float, p: int, release_s=None, widest: float = 1.0) -> Spectrum:
    """Ritz spectrum of the flux form for ``D/D0 = max(s**(alpha-1), phi)`` (Savage–Dai with a
    floor; Fan, Umbanhowar, Ottino & Lueptow, PRL 115, 088001, 2015).

    D has a kink at s*, so the eigenfunctions are smooth on either side but not across: the
    basis is continuous piecewise polynomials of degree ``p`` (hats and integrated-Legendre
    bubbles, :func:`_lobatto`) on :func:`floor_element_edges`, which puts an element edge at
    s*; each element's integrals by Gauss–Legendre with p + 12 points (D is smooth inside
    each). The Ritz values converge exponentially in p; ``phi_k = -Q_k'`` with the eigenvectors
    orthonormal in the stiffness ``int Q' Q' ds`` (:class:`Spectrum`). Parameters: ``alpha > 0``,
    ``floor`` = phi = D_floor/D0 > 0, ``p >= 2``; ``release_s`` None, or a release at one height,
    whose start the elements are graded to (:func:`release_graded_edges`); ``widest`` the widest
    element (:func:`floor_element_edges`).
    """
    edges = release_graded_edges(floor_element_edges(alpha, floor, widest), release_s)
    return flux_form_spectrum(float(alpha), 0.0, 1.0, float(floor), p, tuple(edges.tolist()))


def _floored_log_shape(log_s, alpha, c, b, floor):
    """``log(D/D0) = log max(c + b s^(alpha-1), phi)`` from log s (no floor where ``floor = 0``)."""
    shape = _log_shape(log_s, alpha, c, b)
    return shape if floor <= 0.0 else np.maximum(shape, math.log(floor))


@lru_cache(maxsize=64)
def flux_form_spectrum(alpha: float, c: float, b: float, floor: float, p: int, edges: tuple) -> Spectrum:
    """:func:`floor_spectrum` for ``D/D0 = max(c + b s^(alpha-1), phi)`` on the element ``edges``
    (0 ... 1, D smooth inside each element; a tuple, for the cache). With ``floor = 0`` the power
    family itself, where the flux form needs only ``1/D``, bounded for alpha < 1 where D
    diverges at the surface.

    For alpha < 1 the nodes and weights of the first element (the spectrum's rule, with which
    :class:`~granudisp.physics.moments.MomentModel` integrates ``phi_i phi_j D``) are Gauss–Jacobi
    for the weight ``s^(alpha-1)``, so that D's singular part is integrated exactly: Gauss–Legendre
    got ``int D ds`` wrong by 1.5e-4 (relative) on a first element of 1e-12 at alpha = 1/4, and
    by 2 % on one of 1e-3 (D puts ``4 s^(1/4)`` of its integral below s). The stiffness
    ``int Q' Q'`` (polynomial) stays Gauss–Legendre."""
    alpha, c, b, floor = float(alpha), float(c), float(b), float(floor)
    edges = np.asarray(edges, dtype=float)
    if not (edges[0] == 0.0 and edges[-1] == 1.0 and np.all(np.diff(edges) > 0.0)):
        raise ValueError("the element edges must increase from 0 to 1")
    E = edges.size - 1
    xg, wg = gauss_legendre_01(p + 12)
    xi = 2.0 * xg - 1.0
    values, slopes = _lobatto(p, xi)  # (q, p + 1): hats (left, right), then bubbles
    singular = alpha < 1.0 and b > 0.0  # D ~ b s^(alpha-1) diverges at the surface
    if singular:  # the plain weights of a rule exact for s^(alpha-1) times a polynomial
        x_surface, w_jacobi = gauss_jacobi_01(p + 12, alpha - 1.0)
        w_surface = w_jacobi * x_surface ** (1.0 - alpha)
        values_surface, slopes_surface = _lobatto(p, 2.0 * x_surface - 1.0)
    n_dofs = (E - 1) + E * (p - 1)  # interior vertices, then the bubbles of each element

    def dofs(e):
        hats = [e - 1 if e > 0 else -1, e if e < E - 1 else -1]
        return np.array(hats + list(range(E - 1 + e * (p - 1), E - 1 + (e + 1) * (p - 1))))

    K = np.zeros((n_dofs, n_dofs))
    M = np.zeros((n_dofs, n_dofs))
    s_all, w_all, logD_all, slope_rows = [], [], [], []
    for e in range(E):
        left, right = edges[e], edges[e + 1]
        half = 0.5 * (right - left)
        s = left + (right - left) * xg
        w = (right - left) * wg
        log_D = _floored_log_shape(np.log(s), alpha, c, b, floor)
        dQ = slopes / half  # d/ds
        index = dofs(e)
        keep = index >= 0
        local_K = (dQ * w[:, None]).T @ dQ
        if e == 0 and singular:  # the rule of the integrals with D (and 1/D) in them
            s, w = left + (right - left) * x_surface, (right - left) * w_surface
            log_D = _floored_log_shape(np.log(s), alpha, c, b, floor)
            dQ = slopes_surface / half
            local_M = (values_surface * (w * np.exp(-log_D))[:, None]).T @ values_surface
        else:
            local_M = (values * (w * np.exp(-log_D))[:, None]).T @ values
        grid = np.ix_(index[keep], index[keep])
        K[grid] += local_K[np.ix_(keep, keep)]
        M[grid] += local_M[np.ix_(keep, keep)]
        s_all.append(s)
        w_all.append(w)
        logD_all.append(log_D)
        row = np.zeros((s.size, n_dofs))
        row[:, index[keep]] = dQ[:, keep]
        slope_rows.append(row)
    from .distribution import _one_blas_thread  # small dense matrices: BLAS threads only cost here

    with _one_blas_thread():
        L = np.linalg.cholesky(K)
        L_inv = np.linalg.inv(L)
        C = L_inv @ M @ L_inv.T
        theta, Z = np.linalg.eigh(0.5 * (C + C.T))
    theta, Z = _resolved(theta[::-1], Z[:, ::-1])
    Y = L_inv.T @ Z  # K-orthonormal: int Q_i' Q_j' ds = delta_ij
    mu = 1.0 / theta
    phi = -(np.vstack(slope_rows) @ Y)

    def evaluate(s0, edges=edges, Y=Y):
        s0 = np.clip(s0, 0.0, 1.0)
        e = np.clip(np.searchsorted(edges, s0, side="right") - 1, 0, E - 1)
        out = np.empty((s0.size, Y.shape[1]))
        for element in np.unique(e):
            at = e == element
            left, right = edges[element], edges[element + 1]
            _, local_slopes = _lobatto(p, 2.0 * (s0[at] - left) / (right - left) - 1.0)
            index = dofs(element)
            keep = index >= 0
            out[at] = -(local_slopes[:, keep] / (0.5 * (right - left))) @ Y[index[keep]]
        return out

    return Spectrum(mu=mu, s=np.concatenate(s_all), weights=np.concatenate(w_all), phi=phi,
                    Dt=np.exp(np.concatenate(logD_all)), _evaluate=evaluate)


@lru_cache(maxsize=4096)
def floor_mixing(alpha: float, floor: float, rtol: float = DEFAULT_RTOL) -> MixingRate:
    """``mu_1`` (units of D0/h^2) for ``D/D0 = max(s**(alpha-1), phi)``, ``phi = floor > 0``:
    a finite mixing time for every alpha (the floor bounds D below). Constant D where the floor
    or the shear holds over the whole depth (``pi^2 max(1, phi)`` at alpha = 1, ``pi^2 phi``
    for alpha > 1 and phi >= 1); the unfloored solver for alpha < 1 and phi <= 1 (D >= D0 >=
    floor); otherwise :func:`floor_spectrum` with the degree raised until two agree to rtol."""
    alpha, floor = float(alpha), float(floor)
    if alpha == 1.0:
        return MixingRate(PI2 * max(1.0, floor), 0.0, 0, "closed: constant D")
    if alpha > 1.0 and floor >= 1.0:
        return MixingRate(PI2 * floor, 0.0, 0, "closed: the floor over the whole depth")
    if alpha < 1.0 and floor <= 1.0:
        return power_family_mixing(alpha, 0.0, 1.0, rtol)
    return _refined(FLOOR_DEGREES, lambda p: floor_spectrum(alpha, floor, p).mu[0], rtol,
                    "ritz (floor)", "ritz (floor, not converged)")
