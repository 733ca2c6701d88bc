"""Modes of the transverse mixing operator on a measured profile table, at a cost bounded in the rows.

The problem is that of :mod:`~granudisp.physics.mixing` (flux form): the flux ``Q = Dt dphi/ds``
of an eigenfunction minimises the Rayleigh quotient ``int Q'^2 ds / int Q^2/Dt ds`` over
``Q in H^1_0(0, 1)``, with ``Dt = D/D0`` piecewise linear between the table heights (constant on
each interval for an affine model on a table). The eigenfunctions are ``phi_k = -Q_k'/sqrt(mu_k)``,
orthonormal in ``int_0^1 . ds``.

Discretisation: continuous piecewise polynomials of degree p (hats and integrated-Legendre
bubbles) on *macro elements*, each a run of consecutive table intervals. The integrals are
taken by Gauss–Legendre on every table interval separately, so the piecewise-linear Dt and the
speed (between the nodes) are integrated as given, kinks and all. With one table interval per
element (tables of at most :data:`MAX_ELEMENTS` intervals) this is exactly the basis on the table's
own intervals. A finer table gets graded macro elements (:func:`element_edges`): the
eigenfunctions of a piecewise-linear Dt are C^2 across the table heights (``-Q'' = mu Q/Dt``
with Dt continuous), and the jump of the third derivative at a node is of the order of the
slope change of Dt there, relative to Dt, which is small inside a fine table; so a polynomial
spanning many intervals converges to the same answer. Next to an end where D vanishes (and
next to a release height, where the moments have a kink at short times) the relative slope
changes are not small: there the elements shrink geometrically down to the table's own
intervals. The dense eigen-decomposition then has ``~p (MAX_ELEMENTS + 4 log(rows))`` unknowns
whatever the rows; only the quadrature nodes (p per table interval) grow with them.
Measured against one element per table interval (tests/test_table_modes.py): 1e-13 for mu_1
and a uniform release, 1e-11 for a release at one height given as ``focus``.

Validity: Dt > 0 inside (0, 1); zero allowed at s = 0 or s = 1 only (``Q^2/Dt`` stays integrable
because Q vanishes there). Dimensionless throughout (s = 1 - z/h, mu in units of D0/h^2).
"""

from __future__ import annotations

import numpy as np

from .mixing import RESOLVED_FRACTION, Spectrum, _lobatto
from .quadrature import gauss_legendre_01

#: A table with more intervals than this groups them into macro elements at most 1/MAX_ELEMENTS
#: wide, and (:data:`GRADING`) at most this fraction of their distance to the nearer end.
MAX_ELEMENTS = 40
GRADING = 0.5
#: Gauss points per table interval for the mass matrix, on top of p: p + 8 on the table's own
#: intervals (one interval carries a whole polynomial and Dt may vanish at an end), p + 2 on a
#: sub-interval of a macro element (the polynomial varies little over it; the stiffness
#: integrand, degree 2p - 2, is exact from p points).
EXTRA_POINTS_SINGLE, EXTRA_POINTS_GROUPED = 8, 2


def element_edges(s_edges, elements: int | None = None, grading: float | None = None, focus=None) -> np.ndarray:
    """Indices into the table's edges where the macro elements start and end.

    Greedy from the surface: an element grows over whole table intervals while its width stays
    at most ``min(1/elements, grading * distance)``, with ``distance`` that of the element to the
    nearer end (s = 0 or 1), and always takes at least one interval. So the table's own
    intervals are kept next to both ends, where D may vanish and its kinks are large relative
    to D, and grow geometrically (ratio ``1 + grading``) into the interior up to
    ``1/elements``. Defaults :data:`MAX_ELEMENTS` and :data:`GRADING`; a table with at most
    ``elements`` intervals is not grouped at all. ``focus`` (s0 in [0, 1], optional) is graded
    towards like an end: a release at one height, whose moments have a kink there at short times.
    """
    s_edges = np.asarray(s_edges, dtype=float)
    K = s_edges.size - 1
    elements = MAX_ELEMENTS if elements is None else max(1, int(elements))
    if K <= elements:
        return np.arange(K + 1)
    grading = GRADING if grading is None else float(grading)
    cap = 1.0 / elements
    cuts = [0]
    while cuts[-1] < K:
        a = cuts[-1]
        b = a + 1
        while b < K:
            width = s_edges[b + 1] - s_edges[a]
            distance = min(s_edges[a], 1.0 - s_edges[b + 1])
            if focus is not None:
                distance = min(distance, max(s_edges[a] - focus, focus - s_edges[b + 1], 0.0))
            if width > min(cap, grading * distance):
                break
            b += 1
        cuts.append(b)
    return np.array(cuts)


def _interval_rule(s_edges, Dl, Dr, n_q: int):
    """Gauss–Legendre with n_q points on every table interval: nodes, weights, Dt there (K * n_q,)."""
    u, wg = gauss_legendre_01(n_q)
    width = np.diff(s_edges)
    s = s_edges[:-1, None] + width[:, None] * u[None, :]
    w = width[:, None] * wg[None, :]
    Dt = Dl[:, None] + (Dr - Dl)[:, None] * u[None, :]
    return s.ravel(), w.ravel(), Dt.ravel()


class _Discretisation:
    """Basis, quadrature and matrices of one table at degree p on given macro elements.

    ``s, weights, Dt``: the rule the spectrum carries (for the moments, whose integrands are
    ``phi_j phi_k`` times 1, w or Dt: degree 2p - 2 times a linear function on each table
    interval, so p points there are exact; p + 8 on the table's own intervals, as before).
    The mass matrix, whose integrand ``Q^2/Dt`` is not polynomial, has its own p + 2 points per
    interval when grouped.
    """

    def __init__(self, s_edges, Dt_left, Dt_right, p: int, elements: int | None = None, focus=None,
                 grading: float | None = None):
        s_edges = np.asarray(s_edges, dtype=float)
        Dl, Dr = np.asarray(Dt_left, dtype=float), np.asarray(Dt_right, dtype=float)
        if p < 2:
            raise ValueError("degree p must be at least 2")
        cuts = element_edges(s_edges, elements, grading, focus=focus)
        M = cuts.size - 1
        grouped = bool(np.any(np.diff(cuts) > 1))
        n_mass = p + (EXTRA_POINTS_GROUPED if grouped else EXTRA_POINTS_SINGLE)
        n_q = p if grouped else n_mass
        self.s, self.weights, self.Dt = _interval_rule(s_edges, Dl, Dr, n_q)
        mass_s, mass_w, mass_Dt = _interval_rule(s_edges, Dl, Dr, n_mass)
        self.edges = s_edges[cuts]  # macro element edges (M+1,)
        self.p, self.M = p, M
        self.n_dof = (M - 1) + M * (p - 1)
        self.cuts, self.n_q = cuts, n_q
        self._slopes = None
        self.B = np.zeros((self.n_dof, self.n_dof))
        self.A = np.zeros((self.n_dof, self.n_dof))
        H = np.diff(self.edges)
        for e in range(M):
            take = slice(cuts[e] * n_mass, cuts[e + 1] * n_mass)
            xi = 2.0 * (mass_s[take] - self.edges[e]) / H[e] - 1.0
            values, slopes = _lobatto(p, xi)
            keep, g = self._local(e)
            values, slopes = values[:, keep], slopes[:, keep] * (2.0 / H[e])
            we = mass_w[take]
            self.B[np.ix_(g, g)] += (slopes * we[:, None]).T @ slopes
            self.A[np.ix_(g, g)] += (values * (we / mass_Dt[take])[:, None]).T @ values

    def _node_slopes(self):
        """Per element: the rule's nodes in it, d/ds of its kept shape functions there
        (nodes, <= p + 1) and their global indices. Computed once."""
        if self._slopes is None:
            H = np.diff(self.edges)
            self._slopes = []
            for e in range(self.M):
                take = slice(self.cuts[e] * self.n_q, self.cuts[e + 1] * self.n_q)
                xi = 2.0 * (self.s[take] - self.edges[e]) / H[e] - 1.0
                _, slopes = _lobatto(self.p, xi)
                keep, g = self._local(e)
                self._slopes.append((take, slopes[:, keep] * (2.0 / H[e]), g))
        return self._slopes

    def derivatives_at_nodes(self, Y) -> np.ndarray:
        """``sum_i Y[i] * d/ds(basis_i)`` at the rule's nodes, element by element (each node sees
        only the p + 1 shape functions of its element), shape (nodes, Y.shape[1])."""
        out = np.empty((self.s.size, Y.shape[1]))
        for take, slopes, g in self._node_slopes():
            out[take] = slopes @ Y[g]
        return out

    def slope_products(self, f):
        """``sum over the rule's nodes of weight f b_i' b_j'`` for the global basis functions
        b_i (element by element: banded, n_dof x n_dof), and ``sum weight f b_i'`` (n_dof,)."""
        G = np.zeros((self.n_dof, self.n_dof))
        r = np.zeros(self.n_dof)
        for take, slopes, g in self._node_slopes():
            wf = self.weights[take] * f[take]
            G[np.ix_(g, g)] += (slopes * wf[:, None]).T @ slopes
            r[g] += slopes.T @ wf
        return G, r

    def _local(self, e: int):
        """Local shape functions of element e that are kept (Q = 0 at both ends) and their
        global indices: interior vertices first, then the bubbles element by element."""
        M, p = self.M, self.p
        index = [e - 1 if e > 0 else -1, e if e < M - 1 else -1,
                 *range(M - 1 + e * (p - 1), M - 1 + (e + 1) * (p - 1))]
        keep = [i for i, g in enumerate(index) if g >= 0]
        return keep, [index[i] for i in keep]

    def derivative_rows(self, s0) -> np.ndarray:
        """d/ds of every global basis function at the points s0, shape (len(s0), n_dof)."""
        s0 = np.asarray(s0, dtype=float)
        e = np.clip(np.searchsorted(self.edges, s0, side="right") - 1, 0, self.M - 1)
        H = np.diff(self.edges)
        rows = np.zeros((s0.size, self.n_dof))
        for element in np.unique(e):
            at = np.flatnonzero(e == element)
            xi = 2.0 * (s0[at] - self.edges[element]) / H[element] - 1.0
            _, slopes = _lobatto(self.p, xi)
            keep, g = self._local(int(element))
            rows[np.ix_(at, g)] += slopes[:, keep] * (2.0 / H[element])
        return rows

    def ritz(self, eigenvectors: bool = True):
        """Ritz pairs of ``B y = mu A y`` (all of them), ascending in mu; y B-orthonormal."""
        L = np.linalg.cholesky(self.B)
        Linv = np.linalg.inv(L)
        C = Linv @ self.A @ Linv.T
        if not eigenvectors:
            theta = np.linalg.eigvalsh(C)[::-1]
            return 1.0 / theta[theta > RESOLVED_FRACTION * theta[0]], None
        theta, Z = np.linalg.eigh(C)
        theta, Z = theta[::-1], Z[:, ::-1]
        keep = theta > RESOLVED_FRACTION * theta[0]
        return 1.0 / theta[keep], Linv.T @ Z[:, keep]


def first_rate(s_edges, Dt_left, Dt_right, p: int, elements: int | None = None) -> float:
    """``mu_1`` (units of D0/h^2) of the Ritz problem at degree p: eigenvalues only."""
    mu, _ = _Discretisation(s_edges, Dt_left, Dt_right, p, elements).ritz(eigenvectors=False)
    return float(mu[0])


def table_spectrum(s_edges, Dt_left, Dt_right, p: int, elements: int | None = None, focus=None,
                   grading: float | None = None) -> Spectrum:
    """Ritz spectrum of the flux form for a piecewise-linear D/D0 on a table's intervals.

    Parameters: ``s_edges`` (K+1,) increasing from 0 (surface) to 1 (bed); ``Dt_left``,
    ``Dt_right`` (K,) D/D0 at the two ends of each interval; ``p`` polynomial degree per macro
    element (>= 2); ``elements`` the interior width limit of the macro elements, 1/elements
    (default :data:`MAX_ELEMENTS`; see :func:`element_edges`); ``focus`` a release height s0 to
    grade the elements towards (the moments of a release at one height converge much faster);
    ``grading`` the growth of the elements away from the ends (default :data:`GRADING`).
    Returns every Ritz mode (``p * (macro elements) - 1`` of them), with quadrature nodes on each table
    interval: ``(p + 8) K`` nodes on the table's own intervals, ``(p + 2) K`` on macro elements.
    """
    disc = _Discretisation(s_edges, Dt_left, Dt_right, p, elements, focus, grading)
    mu, Y = disc.ritz()
    def phi_at_nodes(disc=disc, Y=Y):
        # phi_k = -Q_k': y^T B y = int Q'^2 ds = 1, so the phi_k are orthonormal in int . ds
        # (the mixing module's convention; the sign is arbitrary). Not kept: the moments need
        # only the products below
        return -disc.derivatives_at_nodes(Y)

    def evaluate(s0, disc=disc, Y=Y):
        return -(disc.derivative_rows(np.clip(s0, 0.0, 1.0)) @ Y)

    def products(f, disc=disc, Y=Y):
        # The same sums as the dense phi^T diag(weights f) phi over the nodes, through the
        # element matrices: Y^T G Y costs n_dof^2 modes instead of nodes modes^2, which for
        # 800 rows (5593 nodes, 531 modes) took 0.23 s a model and for 5000 rows 2.4 s.
        G, r = disc.slope_products(f)
        out = np.empty((Y.shape[1] + 1,) * 2)
        out[0, 0] = np.sum(disc.weights * f)
        out[0, 1:] = out[1:, 0] = -(Y.T @ r)
        out[1:, 1:] = Y.T @ (G @ Y)
        return out

    return Spectrum(mu=mu, s=disc.s, weights=disc.weights, phi=None, Dt=disc.Dt, _evaluate=evaluate,
                    _products=products, _phi_at_nodes=phi_at_nodes)



# ------------------------------------------------------------------ table resolution
#: Order of the error of a profile table in its row spacing (v and D linear between the rows):
#: second order, measured on the sampled power family (tests/test_table_modes.py).
TABLE_ORDER = 2.0
#: Recommended warning level for :func:`table_resolution_error`: above 1 % the row spacing alone
#: moves 𝒟 or t_mix by more than the percent-level digits a user reads from the output (and
#: by far more than the 1e-8 of the moments); a measured table's own noise is usually larger.
COARSE_TABLE = 1e-2


def _table_answers(z, v, D, D_c, beta):
    """``(D_eff, lambda_1)`` of a table in SI units (m^2/s and 1/s)."""
    from .dispersion import table_integrals
    from .mixing import table_mixing

    z, v = np.asarray(z, dtype=float), np.asarray(v, dtype=float)
    h = z[-1] - z[0]
    if D is not None:
        D = np.asarray(D, dtype=float)
        _, D_mean, shear_integral = table_integrals(z - z[0], v, D_table=D)
        D_nodes = D[::-1]
        left, right = D_nodes[:-1], D_nodes[1:]
    else:
        _, D_mean, shear_integral = table_integrals(z - z[0], v, D_c=D_c, beta=beta)
        left = right = (D_c + beta * np.abs(np.diff(v) / np.diff(z)))[::-1]
    D0 = float(D_mean[0])
    s = (1.0 - (z - z[0]) / h)[::-1]
    mu = table_mixing(s, left / D0, right / D0).mu
    return float(D_mean[0] + shear_integral[0]), mu * D0 / h**2


def table_resolution_error(z, v, D=None, D_c: float | None = None, beta: float | None = None) -> float:
    """Estimated relative error that a table's row spacing puts into 𝒟 and the mixing rate.

    The table is taken as piecewise linear between its rows (paper Eq. 5 on it, and the
    mixing operator of :mod:`~granudisp.physics.mixing`), an error of order (spacing)^2 against
    the smooth profile it samples. Richardson: with ``q`` from the table and ``q_2`` from the
    same table with every other row dropped (first and last kept),
    ``error(q) ~ |q - q_2| / (2^2 - 1)``; returned is the larger of the two relative estimates,
    for ``q = D_eff`` and ``q = lambda_1``.

    Parameters: ``z`` [m] increasing heights from the bed to the surface, ``v`` [m/s] at them;
    the diffusivity either measured, ``D`` [m^2/s] at the heights, or affine on the table's
    shear, ``D = D_c + beta |dv/dz|`` (``D_c`` [m^2/s], ``beta`` [m^2]). Needs 5 rows or more.
    On a noisy table the estimate also measures the noise (dropping rows changes it): then it
    is an upper bound of the spacing error, which is what a warning wants.
    """
    z = np.asarray(z, dtype=float)
    if z.size < 5:
        raise ValueError("a resolution estimate needs at least 5 rows")
    keep = np.unique(np.concatenate([np.arange(0, z.size, 2), [z.size - 1]]))
    if D_c is None and beta is None and D is None:
        raise ValueError("give the measured D or the affine model (D_c, beta)")
    D_c = 0.0 if D_c is None else float(D_c)
    beta = 0.0 if beta is None else float(beta)
    full = _table_answers(z, v, D, D_c, beta)
    half = _table_answers(z[keep], np.asarray(v, dtype=float)[keep], None if D is None else np.asarray(D)[keep],
                          D_c, beta)
    factor = 2.0**TABLE_ORDER - 1.0
    return max(abs(a - b) / (factor * abs(a)) for a, b in zip(full, half))
