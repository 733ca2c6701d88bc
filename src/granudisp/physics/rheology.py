"""The mu(I) rheology of dense granular flow down an incline (Jop, Forterre & Pouliquen 2006).

Paper Eq. (6)-(7) [``eq:const_rel``, ``eq:Bagnold``]: with a hydrostatic pressure the shear rate
is ``A sqrt(h - z)``, which gives the Bagnold profile (alpha = 3/2) with

    A = (I0/d) (tan(theta) - tan(theta0)) / (tan(theta2) - tan(theta)) sqrt(phi g cos(theta))
    v_mean = (2/5) A h**(3/2)                                     (paper Eq. 9 [eq:Bagnold2])

Steady flow exists only for ``theta0 < theta < theta2``: below theta0 the layer stops, above
theta2 it accelerates. The inertial number ``I = I0 (tan theta - tan theta0)/(tan theta2 - tan theta)``
says whether the flow is dense (roughly 1e-3 to 1e-1). Angles in radians, SI units.
"""

from __future__ import annotations

import numpy as np

#: Range of the inertial number where the mu(I) law is calibrated for dense flows (DESIGN.md: "roughly
#: 1e-3 to 1e-1"): below it the flow creeps quasi-statically, above it turns collisional; the ends
#: are orders of magnitude, so being outside only warns.
DENSE_INERTIAL_RANGE = (1e-3, 1e-1)


def steady_flow_possible(incline, theta0, theta2):
    """True where ``theta0 < incline < theta2`` (all in radians)."""
    return (theta0 < incline) & (incline < theta2)


def inertial_number(incline, I0, theta0, theta2):
    """Inertial number ``I = I0 (tan theta - tan theta0)/(tan theta2 - tan theta)`` [-]."""
    return I0 * (np.tan(incline) - np.tan(theta0)) / (np.tan(theta2) - np.tan(incline))


def bagnold_coefficient(incline, d, phi, g, I0, theta0, theta2):
    """``A`` of paper Eq. (7) [1/(m^0.5 s)]: the shear rate is ``A sqrt(h - z)``.

    Parameters: ``incline``, ``theta0``, ``theta2`` [rad]; ``d`` grain diameter [m]; ``phi``
    solids fraction [-]; ``g`` gravity [m/s^2]; ``I0`` [-].
    """
    return inertial_number(incline, I0, theta0, theta2) / d * np.sqrt(phi * g * np.cos(incline))


def mean_speed(h, incline, d, phi, g, I0, theta0, theta2):
    """Depth-averaged speed of the steady Bagnold flow, ``(2/5) A h**1.5`` [m/s] (paper Eq. 9)."""
    return 0.4 * bagnold_coefficient(incline, d, phi, g, I0, theta0, theta2) * h**1.5
