"""Time scales, the validity of Taylor's limit, and the width of a released patch.

Taylor's regime (paper Sect. 2 and its footnote on the laboratory chute) needs transverse
mixing to finish long before the material reaches the runout: ``t_adv = length / v_mean``
much longer than ``t_diff = h^2 / D0``, and a thin layer, ``h << length``. A point release then
spreads as a Gaussian about ``x = v_mean t`` with variance ``sigma^2 = 2 D_eff t``
(paper Eq. 14, the solution of Eq. 13).
"""

from __future__ import annotations

import numpy as np

# Default regime thresholds on t_adv/t_mix, with their reasons
from ..defaults import MARGINAL_RATIO, TAYLOR_RATIO  # noqa: F401


#: ``FWHM = 2 sqrt(2 ln 2) sigma`` for a Gaussian.
FWHM_PER_SIGMA = 2.0 * np.sqrt(2.0 * np.log(2.0))


def diffusion_time(h, D0):
    """Transverse diffusion time ``h^2 / D0`` [s] (paper Sect. 2)."""
    return h**2 / D0


def advection_time(length, v_mean):
    """Time to reach the runout, ``length / v_mean`` [s]."""
    return length / v_mean


def regime(time_ratio, taylor=TAYLOR_RATIO, marginal=MARGINAL_RATIO):
    """Verdict per entry: ``taylor`` (ratio >= taylor), ``marginal`` (>= marginal) or
    ``pre-asymptotic`` (below), as an array of str."""
    ratio = np.asarray(time_ratio, dtype=float)
    # the three words as objects, indexed: a batch row gets a reference, not a new str (10x
    # faster than numpy's fixed-width strings converted back to objects)
    return _REGIMES[np.where(ratio >= taylor, 2, (ratio >= marginal).astype(np.intp))]


_REGIMES = np.array(["pre-asymptotic", "marginal", "taylor"], dtype=object)


def gaussian_width(D_eff, time):
    """Standard deviation ``sqrt(2 D_eff t)`` [m] and FWHM [m] of a point release after ``time``."""
    sigma = np.sqrt(2.0 * D_eff * time)
    return sigma, FWHM_PER_SIGMA * sigma


def largest_spread(reach, D_mean, time):
    """The largest standard deviation [m] a released tracer can have after ``time``:
    ``sqrt((reach/2)^2 + 2 D_mean t)``. Its position is its shear displacement plus its axial
    diffusion. The first lies between the bed's and the surface's travel (``reach`` apart), so its
    variance is at most ``(reach/2)^2``. The second has variance ``2 t`` times the time-mean D
    along the path, ``D_mean`` for a tracer mixed over the depth, uncorrelated with the first
    (the axial steps are independent of the depth walk). Taylor's width above it puts tracer
    where none can be."""
    return np.sqrt((0.5 * np.asarray(reach, dtype=float)) ** 2 + 2.0 * np.asarray(D_mean, dtype=float) * time)
