"""Aris's method of moments: the spread of the depth-averaged concentration at any time.

Taylor's 𝒟 holds only after transverse mixing (t >> t_mix). For all times, take moments of
paper Eq. (1) along the flow, ``c_p(z, t) = int x^p c dx`` in the frame moving with the mean
speed (``v' = v - v_mean``)::

    dc_p/dt = d/dz(D dc_p/dz) + p v' c_(p-1) + p (p - 1) D c_(p-2),   no flux at z = 0, h

(the last term is the axial diffusion of Eq. 1), with ``c_0(z, 0)`` the release profile and
``c_p(z, 0) = 0`` for p >= 1 (a line release at x = 0). The depth averages ``M_p = mean(c_p)``
give the mean, variance ``sigma^2 = M2 - M1^2`` and third central moment of the
depth-averaged concentration (Aris 1956, Proc. R. Soc. A 235:67).

Dimensionless form: ``s = 1 - z/h``, time ``tau = t D0/h^2``, ``x = h X``, ``w = v'/v_mean``,
``Dt = D/D0``, ``Pe = v_mean h/D0``; then ``dc_p/dtau = L c_p + p Pe w c_(p-1) + p(p-1) Dt c_(p-2)``
with ``L = d/ds(Dt d/ds)``. In the eigenbasis of L (:mod:`~granudisp.physics.mixing`:
``phi_0 = 1``, ``L phi_k = -mu_k phi_k``) the hierarchy is lower triangular and solves exactly
in terms of exponential divided differences ``E_n(l_0..l_n; tau) = tau^n int_simplex
exp(-tau sum l_i u_i) du`` (the n-fold convolutions of ``exp(-l_i tau)``)::

    M1 = Pe sum_k W_0k g_k E1(0, l_k)
    M2 = 2 Pe^2 sum_jk W_0j W_jk g_k E2(0, l_j, l_k) + 2 sum_k D_0k g_k E1(0, l_k)

with ``W_jk = <phi_j, w phi_k>``, ``D_jk = <phi_j, Dt phi_k>``, ``g_k = <phi_k, c_0(., 0)>``
(``g = e_0`` for a uniform release, ``phi_k(s0)`` for a release at ``s0``). These sums are what
:meth:`MomentModel.variance` evaluates, exactly (up to rounding) for every tau, with
:func:`exp_divided_difference` (series where the nodes are close, the divided-difference
recursion where they are not). The third moment, a triple sum, comes from the Laplace
transform instead: there the hierarchy is a chain of diagonal solves and matrix products
(``O(n^2)`` per point), inverted on a Talbot contour (Trefethen, Weideman & Schmelzer 2006,
BIT 46:653) to ~1e-13.

Checks (tests/test_moments.py): at long times ``sigma^2 -> 2 𝒟 t + const`` with 𝒟 from the
dispersion engine to 1e-8 and better; at short times a uniform release follows pure shear plus
axial diffusion, ``sigma^2 = 2 mean(D) t + var(v) t^2 + O(t^3)``, and a point release pure
diffusion, ``2 D(z0) t``; with no shear ``sigma^2 = 2 mean(D) t`` exactly.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from functools import lru_cache

from . import mixing
from .mixing import Spectrum

#: Terms of the series for the divided differences when the scaled nodes lie within 1.
_SERIES_TERMS = 26
_FACTORIALS = np.array([math.factorial(j) for j in range(_SERIES_TERMS + 4)], dtype=float)

#: Points on the Talbot contour (half of them are used, by symmetry).
TALBOT_POINTS = 32
#: The contour a release at one height is checked with: its moments can grow by many orders of
#: magnitude just after tau (a surface release where D vanishes at the surface, Savage–Dai
#: alpha > 2, before mixing: the lag grows like tau^6), which the 32-point contour does not
#: resolve (skewness 0.030 against -0.072 at tau = 0.035 on an independent finite-volume solve, that
#: solve's own 48 and 64 points agreeing to 1e-9); the difference is part of the error estimate.
TALBOT_CHECK_POINTS = 48
#: The optimised Talbot contour of Trefethen, Weideman & Schmelzer (2006, BIT 46:653, Sect. 3,
#: the "cot" contour with parameters from their Table 3.1 / Eq. 3.3): with N points and time t,
#: ``z(theta) = (N/t)(SIGMA + MU theta cot(ALPHA theta) + NU i theta)``, error ~ 3.89^-N.
TALBOT_SIGMA, TALBOT_MU, TALBOT_ALPHA, TALBOT_NU = -0.6122, 0.5017, 0.6407, 0.2645


def talbot_contour(t: float, points: int = TALBOT_POINTS):
    """Nodes ``z`` and derivatives ``dz/dtheta`` of the Talbot contour for time ``t`` > 0 at the
    midpoints ``theta`` of the upper half (0, pi); the inverse Laplace transform of F is then
    ``(2/points) sum Im(exp(z t) F(z) dz)`` (real F on the real axis)."""
    theta = (np.arange(points // 2) + 0.5) * 2.0 * np.pi / points
    scale = points / t
    cot = 1.0 / np.tan(TALBOT_ALPHA * theta)
    z = scale * (TALBOT_SIGMA + TALBOT_MU * theta * cot + TALBOT_NU * 1j * theta)
    dz = scale * (TALBOT_MU * cot - TALBOT_MU * TALBOT_ALPHA * theta / np.sin(TALBOT_ALPHA * theta) ** 2
                  + TALBOT_NU * 1j)
    return z, dz


def talbot_sum(values, z, dz, t: float):
    """The inverse Laplace transform at time ``t`` from a transform's ``values`` at the contour's
    points ``z`` (:func:`talbot_contour`, which holds half of them): ``(2/points) sum Im(exp(z t)
    F(z) dz)`` along the last axis."""
    return (2.0 / (2 * z.size)) * np.sum(np.imag(np.exp(z * t) * values * dz), axis=-1)


# ----------------------------------------------------------- exponential divided differences
def _simplex_integral(Z):
    """``I_n(Z) = int_simplex exp(-sum_i Z_i u_i) du`` for rows of Z (shape (M, n+1)), Z >= 0.

    Rows are sorted first; with ``z_min`` taken out (``exp(-z_min)`` factor), rows whose spread
    is at most 1 use the series ``sum_j (-1)^j h_j(Z)/(j + n)!`` (h_j: complete homogeneous
    symmetric polynomials), the others the divided-difference recursion on the two extreme
    nodes, ``I_n = (I_(n-1)(without max) - I_(n-1)(without min)) / spread``, which cancels at
    most a digit once the spread exceeds 1.
    """
    Z = np.sort(Z, axis=1)
    low = Z[:, 0]
    Z = Z - low[:, None]
    n = Z.shape[1] - 1
    if n == 0:
        return np.exp(-low)
    spread = Z[:, -1]
    out = np.empty(Z.shape[0])
    small = spread <= 1.0
    if small.any():
        Zs = Z[small]
        H = np.zeros((Zs.shape[0], _SERIES_TERMS))
        H[:, 0] = 1.0
        for r in range(n + 1):  # add the variables one by one: h_j += z_r h_(j-1)
            z = Zs[:, r:r + 1]
            for j in range(1, _SERIES_TERMS):
                H[:, j] = H[:, j] + z[:, 0] * H[:, j - 1]
        signs = (-1.0) ** np.arange(_SERIES_TERMS)
        out[small] = np.sum(H * (signs / _FACTORIALS[n:n + _SERIES_TERMS])[None, :], axis=1)  # row by row
    big = ~small
    if big.any():
        Zb = Z[big]
        out[big] = (_simplex_integral(Zb[:, :-1]) - _simplex_integral(Zb[:, 1:])) / spread[big]
    return np.exp(-low) * out


def exp_divided_difference(rates, tau):
    """``E_n(l_0, ..., l_n; tau) = tau^n int_simplex exp(-tau sum_i l_i u_i) du``.

    The n-fold time convolution of ``exp(-l_i tau)``; e.g. ``E_1(a, b) = (e^{-b tau} -
    e^{-a tau})/(a - b)`` and ``E_1(a, a) = tau e^{-a tau}``. ``rates``: array (..., n+1) of
    rates >= 0 (repeated values allowed); ``tau`` >= 0 broadcast against ``rates[..., 0]``.
    """
    rates = np.asarray(rates, dtype=float)
    tau = np.asarray(tau, dtype=float)
    shape = np.broadcast_shapes(rates.shape[:-1], tau.shape)
    n = rates.shape[-1] - 1
    R = np.broadcast_to(rates, shape + rates.shape[-1:]).reshape(-1, n + 1)
    T = np.broadcast_to(tau, shape).reshape(-1)
    return (T**n * _simplex_integral(R * T[:, None])).reshape(shape)


def exp_divided_difference_2(a, b, tau: float) -> np.ndarray:
    """``E_2(0, a, b; tau)`` (:func:`exp_divided_difference`) for arrays ``a``, ``b`` >= 0 and one
    time: the same rule written out for these three nodes (with ``x <= y`` the scaled nodes,
    the series where ``y <= 1``, else ``(I_1(0, x) - I_1(x, y))/y``), which the variance of a
    release at one height needs for every pair of modes at every time: measured 8.5 s of a
    19 s scene on a 165-mode basis with the general routine (a sort and a recursion per pair)."""
    x = np.minimum(a, b) * tau
    y = np.maximum(a, b) * tau
    out = np.empty(x.shape)
    small = y <= 1.0
    if small.any():  # sum_j (-1)^j h_j(x, y)/(j + 2)!, h_j the complete homogeneous polynomials
        xs, ys = x[small], y[small]
        h = np.ones(xs.shape)  # h_j(x, y) = y^j + x h_(j-1)(x, y), from h_0 = 1
        y_power = np.ones(xs.shape)
        total = h / _FACTORIALS[2]
        for j in range(1, _SERIES_TERMS):
            y_power = y_power * ys
            h = y_power + xs * h
            total = total + (-1.0) ** j * h / _FACTORIALS[j + 2]
        out[small] = total
    big = ~small
    if big.any():
        xb, yb = x[big], y[big]

        def first(z):  # I_1(0, z) = (1 - e^-z)/z, 1 at z = 0
            safe = np.where(z > 0.0, z, 1.0)
            return np.where(z > 0.0, -np.expm1(-safe) / safe, 1.0)

        out[big] = (first(xb) - np.exp(-xb) * first(yb - xb)) / yb
    return tau * tau * out


# ------------------------------------------------------------------------- the model
@dataclass(frozen=True)
class MomentModel:
    """The moment hierarchy of one profile shape and one release, in the eigenbasis of L.

    Index 0 is the depth-uniform mode (rate 0). ``rates`` (n+1,); ``W`` (n+1, n+1) speed
    deviation ``w = v'/v_mean`` between modes (``W[0, 0] = 0``: comoving frame); ``Dm`` the
    same for ``D/D0``; ``g`` (n+1,) the release in the modes (``g[0] = 1``).
    """

    rates: np.ndarray
    W: np.ndarray
    Dm: np.ndarray
    g: np.ndarray

    @property
    def uniform(self) -> bool:
        return bool(np.all(self.g[1:] == 0.0))

    @classmethod
    def from_spectrum(cls, spectrum: Spectrum, w, release_s=None) -> "MomentModel":
        """Build from a :class:`~granudisp.physics.mixing.Spectrum`, the speed deviation ``w``
        (``v/v_mean - 1``) at its nodes, and the release: ``None`` uniform over the depth, or
        ``s0 = 1 - z0/h`` in [0, 1] for a release at one height (0 surface, 1 bed)."""
        n = spectrum.mu.size
        W = spectrum.products(w)  # phi_0 = 1, then phi_k
        W = 0.5 * (W + W.T)
        W[0, 0] = 0.0  # mean(w) = 0 exactly: the frame moves with the mean speed
        Dm = spectrum.products(spectrum.Dt)
        Dm = 0.5 * (Dm + Dm.T)
        g = np.zeros(n + 1)
        g[0] = 1.0
        if release_s is not None:
            g[1:] = spectrum.values_at(float(release_s))[0]
        return cls(rates=np.concatenate([[0.0], spectrum.mu]), W=W, Dm=Dm, g=g)

    # --------------------------------------------------------------- exact E-function sums
    def parts(self, tau):
        """The Pe-free pieces of the first two moments at times ``tau`` (array):
        ``(m1, S2, Sd)`` with ``M1 = Pe m1``, ``M2 = Pe^2 S2 + Sd``."""
        tau = np.atleast_1d(np.asarray(tau, dtype=float))
        lam, W, Dm, g = self.rates, self.W, self.Dm, self.g
        zero = np.zeros_like(lam)
        # Sums along the last axis (numpy's pairwise summation, row by row) rather than BLAS
        # products, so a row's value does not depend on how many times are evaluated with it.
        E1 = exp_divided_difference(np.stack([zero, lam], axis=-1)[None, :, :], tau[:, None])  # (t, n+1)
        Sd = 2.0 * np.sum(E1 * (Dm[0] * g)[None, :], axis=1)
        if self.uniform:
            # M1 = 0; S2 = 2 sum_j W_0j^2 E2(0, l_j, 0)
            E2 = exp_divided_difference(np.stack([zero, lam, zero], axis=-1)[None, :, :], tau[:, None])
            return np.zeros_like(tau), 2.0 * np.sum(E2 * (W[0] ** 2)[None, :], axis=1), Sd
        m1 = np.sum(E1 * (W[0] * g)[None, :], axis=1)
        coefficient = W[0][:, None] * W * g[None, :]
        S2 = np.empty_like(tau)
        for i, t in enumerate(tau):
            S2[i] = 2.0 * np.sum(coefficient * exp_divided_difference_2(lam[:, None], lam[None, :], t))
        return m1, S2, Sd

    def variance(self, tau, Pe):
        """``sigma_X^2`` (in units of h^2) at times ``tau`` for Péclet number ``Pe``."""
        m1, S2, Sd = self.parts(tau)
        Pe = np.asarray(Pe, dtype=float)
        return Pe**2 * (S2 - m1**2) + Sd

    # -------------------------------------------------------------- Laplace and Talbot
    def laplace(self, z, Pe, shift: float = 0.0):
        """Laplace transforms ``(M1, M2, M3)(z)`` at complex points ``z`` (1-d array), in the frame
        moving at ``v_mean (1 + shift)`` (the speed deviation taken as ``w - shift``)."""
        z = np.asarray(z, dtype=complex)
        R = 1.0 / (z[None, :] + self.rates[:, None])  # (n+1, m): the resolvent, diagonal
        W, Dm = self.W, self.Dm
        if shift:
            W = W - shift * np.eye(W.shape[0])
        a0 = R * self.g[:, None]
        a1 = R * (Pe * (W @ a0))
        a2 = R * (2.0 * Pe * (W @ a1) + 2.0 * (Dm @ a0))
        a3 = R * (3.0 * Pe * (W @ a2) + 6.0 * (Dm @ a1))
        return a1[0], a2[0], a3[0]

    def raw_moments(self, tau, Pe, points: int = TALBOT_POINTS, shift=0.0):
        """``(M1, M2, M3)`` at times ``tau`` (array, > 0) by the Talbot contour, in the frame moving at
        ``v_mean (1 + shift)`` (``shift`` one value or one per time)."""
        tau = np.atleast_1d(np.asarray(tau, dtype=float))
        shift = np.broadcast_to(np.asarray(shift, dtype=float), tau.shape)
        out = np.empty((3, tau.size))
        for i, t in enumerate(tau):
            z, dz = talbot_contour(t, points)
            for p, F in enumerate(self.laplace(z, Pe, float(shift[i]))):
                out[p, i] = talbot_sum(F, z, dz, t)
        return out

    def central_moments(self, tau, Pe, points: int = TALBOT_POINTS):
        """Mean, variance and third central moment of X (units of h, h^2, h^3) at ``tau``.

        Each time is inverted in the frame moving with the tracer's mean over it (``shift = M1/(Pe
        tau)``), where the raw moments are the central ones; in the mean-speed frame the central
        moments cancel whenever the offset dwarfs the spread (a release at one height before
        mixing), as in :meth:`~granudisp.physics.resolvent.ResolventModel.central_parts`."""
        tau = np.atleast_1d(np.asarray(tau, dtype=float))
        Pe = float(np.asarray(Pe, dtype=float).reshape(-1)[0]) if np.size(Pe) == 1 else Pe
        shift = np.zeros(tau.size)
        if not self.uniform and np.all(np.asarray(Pe) != 0.0):  # the mean alone first: one product a point
            for i, t in enumerate(tau):
                z, dz = talbot_contour(t, points)
                R = 1.0 / (z[None, :] + self.rates[:, None])
                mean = (R * (self.W @ (R * self.g[:, None])))[0]
                shift[i] = talbot_sum(mean, z, dz, t) / t
        M1, M2, M3 = self.raw_moments(tau, Pe, points, shift)
        variance = M2 - M1**2
        third = M3 - 3.0 * M1 * M2 + 2.0 * M1**3
        return M1 + Pe * shift * tau, variance, third

    def skewness(self, tau, Pe):
        """Skewness of the depth-averaged concentration along the flow at ``tau``."""
        _, variance, third = self.central_moments(tau, Pe)
        return third / variance**1.5


# ------------------------------------------------------------- choosing the discretisation
#: Basis sizes of the moment method on the power family (mapped Jacobi basis,
#: :func:`~granudisp.physics.mixing.power_family_spectrum`), for a uniform release and for a
#: release at one height: the result uses the larger, the difference is its error estimate.
MOMENT_SIZES = {"uniform": (32, 48), "point": (40, 56)}
#: Savage–Dai with ``|3 - alpha|`` at most this uses the log-depth basis
#: (:func:`~granudisp.physics.mixing.log_depth_spectrum`) with these degrees: a uniform release
#: meets the Jacobi basis (size 64, where that is converged) to 1e-9 for alpha in [2.8, 2.95] and
#: tau >= 1e-3, and is independent of alpha -> 3 (tests/test_moments.py), at ~10 ms a model.
LOG_DEPTH_BELOW = 0.1
LOG_DEPTH_SIZES = {"uniform": (50, 60), "point": (60, 80)}
#: A release nearer the surface than ``s0 = e^-LOG_DEPTH_RELEASE`` keeps the (capped) Jacobi basis.
LOG_DEPTH_RELEASE = 20.0


def speed_deviation(alpha: float, s) -> np.ndarray:
    """``w = v/v_mean - 1 = 1/alpha - (1 + alpha)/alpha s^alpha`` on the power family (paper Eq. 6
    with the profile exponent alpha; s = 1 - z/h)."""
    return 1.0 / alpha - (1.0 + alpha) / alpha * np.power(s, alpha)


def power_moment_method(alpha: float, c: float, release_s=None):
    """Which basis :func:`power_moment_models` uses: ``("log-depth", depth)`` for Savage–Dai near
    alpha = 3 (``depth`` the cut-off in -ln s), else ``("jacobi", k)`` with the map exponent."""
    if c == 0.0 and abs(3.0 - alpha) <= LOG_DEPTH_BELOW:
        if release_s is None:
            return "log-depth", mixing.LOG_DEPTH
        if release_s > math.exp(-LOG_DEPTH_RELEASE):
            return "log-depth", mixing.LOG_DEPTH - math.log(release_s)
    return "jacobi", mixing.moment_map_exponent(alpha, c)


@lru_cache(maxsize=256)
def power_moment_model(alpha: float, c: float, b: float, release_s, size: int) -> MomentModel:
    """The moment hierarchy for a power-family shape ``D/D0 = c + b s^(alpha-1)`` with basis size
    ``size``, in the basis :func:`power_moment_method` chooses (cached). ``release_s`` None
    (uniform) or s0 in [0, 1]."""
    method, parameter = power_moment_method(alpha, c, release_s)
    if method == "log-depth":
        spectrum = mixing.log_depth_spectrum(alpha, b, size, parameter)
    else:
        spectrum = mixing.power_family_spectrum(alpha, c, b, size, k=parameter)
    return MomentModel.from_spectrum(spectrum, speed_deviation(alpha, spectrum.s), release_s)


@lru_cache(maxsize=256)
def floor_moment_model(alpha: float, phi: float, release_s, degree: int, widest: float = 1.0) -> MomentModel:
    """The moment hierarchy of Savage–Dai with a floor, ``D/D0 = max(s^(alpha-1), phi)`` (Fan et
    al. 2015), on the power-family profile: the floored spectrum
    (:func:`~granudisp.physics.mixing.floor_spectrum`, ``degree`` per element, no element wider
    than ``widest``, graded to where a release at one height starts; cached)."""
    spectrum = mixing.floor_spectrum(alpha, phi, degree, None if release_s is None else float(release_s), widest)
    return MomentModel.from_spectrum(spectrum, speed_deviation(alpha, spectrum.s), release_s)


def power_moment_models(alpha: float, c: float, b: float, release_s=None) -> tuple[MomentModel, MomentModel]:
    """The (coarse, fine) pair of moment models for a power-family shape: report the fine one,
    and the difference of the two as its error. Bounded in cost and memory for every alpha
    (~10-50 ms a model, cached); see :data:`MOMENT_SIZES` and :data:`LOG_DEPTH_SIZES`."""
    alpha, c, b = float(alpha), float(c), float(b)
    release_s = None if release_s is None else float(release_s)
    kind = "uniform" if release_s is None else "point"
    method, _ = power_moment_method(alpha, c, release_s)
    sizes = (LOG_DEPTH_SIZES if method == "log-depth" else MOMENT_SIZES)[kind]
    return tuple(power_moment_model(alpha, c, b, release_s, N) for N in sizes)


# --------------------------------------------------- all three moments, every alpha in (0, 4)
@dataclass(frozen=True)
class RunoutMoments:
    """Mean (units of h), variance (h^2), third central moment (h^3) and skewness of X at given
    times, from the fine model, with the coarse-fine differences as the error estimates:
    ``sigma_error`` relative in sigma, ``skewness_error`` absolute, ``third_error`` relative in
    the third central moment."""

    mean: np.ndarray
    variance: np.ndarray
    third: np.ndarray
    skewness: np.ndarray
    sigma_error: np.ndarray
    skewness_error: np.ndarray
    third_error: np.ndarray


def power_third_moment_models(alpha: float, c: float, b: float, release_s=None):
    """The (coarse, fine) pair of graded-mesh models
    (:class:`~granudisp.physics.resolvent.ResolventModel`) for a power-family shape: the moment
    hierarchy solved in the Laplace domain without an eigenbasis, right for the third moment
    where the eigenbasis is not (Savage–Dai alpha <~ 0.3, whose decay rates span > 1e12)."""
    from . import resolvent

    return resolvent.power_resolvent_models(alpha, c, b, release_s)


def power_runout_moments(alpha: float, c: float, b: float, release_s, tau, Pe) -> RunoutMoments:
    """Mean, variance, third central moment and skewness of the depth-averaged concentration of
    a power-family layer at times ``tau`` (array, > 0; ``tau = t D0/h^2``) for Péclet numbers
    ``Pe = v_mean h/D0`` (broadcast with tau), with error estimates.

    Shape ``D/D0 = c + b s^(alpha-1)``, speed ``w = v/v_mean - 1`` of the power family (paper
    Eq. 16), release ``release_s`` None (uniform over the depth) or ``s0 = 1 - z0/h``. All three
    moments come from one solve of the Aris hierarchy (paper Eq. 1 in moments) on a graded
    finite-element mesh (:mod:`~granudisp.physics.resolvent`), degrees 8 and 10; the differences
    of the two are the errors (typically 1e-9 and below in sigma and skewness; larger for a surface
    release with Savage–Dai alpha >~ 2 at t << t_mix, where the error says so). Valid for
    ``alpha`` in (0, 4) wherever the layer has a mixing time (Savage–Dai alpha <= 3, or c > 0),
    and tau >= 1e-8. Cost ~5 ms per time for a uniform release, ~20 ms for a height.

    >>> r = power_runout_moments(1.0, 1.0, 0.0, None, [1e-6], 1e4)  # constant D, linear profile
    >>> bool(abs(r.variance[0] / (1e8 * 1e-12 / 3.0 + 2e-6) - 1.0) < 1e-3)  # pure shear + axial
    True
    """
    coarse, fine = power_third_moment_models(alpha, c, b, release_s)
    tau = np.atleast_1d(np.asarray(tau, dtype=float))
    Pe = np.broadcast_to(np.asarray(Pe, dtype=float), tau.shape)
    mean, variance, third = fine.central_moments(tau, Pe)
    skewness = third / variance**1.5
    checks = [coarse.central_moments(tau, Pe)]
    if release_s is not None:  # the contour too: the moments of a release at one height can be steep in time
        checks.append(fine.central_moments(tau, Pe, TALBOT_CHECK_POINTS))
    sigma_error, skewness_error, third_error = check_errors(variance, third, checks)
    return RunoutMoments(mean=mean, variance=variance, third=third, skewness=skewness, sigma_error=sigma_error,
                         skewness_error=skewness_error, third_error=third_error)


def check_errors(variance, third, checks):
    """``(sigma_error, skewness_error, third_error)`` of a variance and third central moment (arrays
    over times) against each check ``(mean, variance, third)`` of ``checks`` (a coarser basis, a
    finer contour), the largest: relative in sigma, absolute in the skewness, relative in the third
    moment. A check whose variance is not positive gives nan, which is kept (np.maximum, not fmax:
    dropped, it had stated a row converged)."""
    variance, third = np.asarray(variance, dtype=float), np.asarray(third, dtype=float)
    skewness = third / variance**1.5
    sigma_error, skewness_error, third_error = (np.zeros(variance.shape) for _ in range(3))
    with np.errstate(invalid="ignore"):
        for _, rough_variance, rough_third in checks:
            sigma_error = np.maximum(sigma_error, np.abs(np.sqrt(rough_variance / variance) - 1.0))
            skewness_error = np.maximum(skewness_error, np.abs(skewness - rough_third / rough_variance**1.5))
            third_error = np.maximum(third_error, np.abs(rough_third - third) / np.maximum(np.abs(third), 1e-300))
    return sigma_error, skewness_error, third_error


def uniform_release_moments(alpha, c, b, tau, Pe):
    """Variance, third central moment and error estimate of a uniform release for many rows:
    see :func:`granudisp.physics.uniform_moments.uniform_release_moments` (tables for
    Savage–Dai and constant D, the graded-mesh solver for the rest)."""
    from .uniform_moments import uniform_release_moments as tabulated

    return tabulated(alpha, c, b, tau, Pe)
