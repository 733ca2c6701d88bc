"""physics/rheology.py: the mu(I) law on an incline (paper Eq. 7, 9)."""

from __future__ import annotations

import math

import pytest

from granudisp.physics import rheology

# Glass beads (the chute scenario's constants): I0, theta0, theta2
I0, THETA0, THETA2 = 0.279, math.radians(20.9), math.radians(32.76)


def test_inertial_number_vanishes_at_theta0_and_diverges_at_theta2():
    assert rheology.inertial_number(THETA0, I0, THETA0, THETA2) == 0.0
    assert rheology.inertial_number(THETA2 - 1e-9, I0, THETA0, THETA2) > 1e6


def test_mean_speed_is_two_fifths_A_h_to_the_three_halves():
    incline, d, phi, g, h = math.radians(25.0), 1e-3, 0.6, 9.81, 0.02
    A = rheology.bagnold_coefficient(incline, d, phi, g, I0, THETA0, THETA2)
    expected = 0.4 * A * h**1.5  # paper Eq. (9)
    # the same formula evaluated the same way: equal to rounding
    assert rheology.mean_speed(h, incline, d, phi, g, I0, THETA0, THETA2) == pytest.approx(expected, rel=1e-15)


def test_steady_flow_only_between_the_two_angles():
    assert rheology.steady_flow_possible(math.radians(25.0), THETA0, THETA2)
    assert not rheology.steady_flow_possible(THETA0, THETA0, THETA2)
    assert not rheology.steady_flow_possible(math.radians(40.0), THETA0, THETA2)
    low, high = rheology.DENSE_INERTIAL_RANGE
    assert 0 < low < high < 1
