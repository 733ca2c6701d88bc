"""physics/spreading.py: time scales, regimes and the Gaussian width (paper Eq. 14)."""

from __future__ import annotations

import math

import pytest

from granudisp import defaults
from granudisp.physics import spreading


def test_time_scales():
    assert spreading.diffusion_time(2.0, 0.5) == 8.0
    assert spreading.advection_time(100.0, 4.0) == 25.0


def test_regime_thresholds_come_from_defaults():
    assert (spreading.TAYLOR_RATIO, spreading.MARGINAL_RATIO) == (defaults.TAYLOR_RATIO, defaults.MARGINAL_RATIO)
    verdicts = spreading.regime([20.0, 10.0, 5.0, 1.0, 0.5])
    assert list(verdicts) == ["taylor", "taylor", "marginal", "marginal", "pre-asymptotic"]


def test_gaussian_width_and_fwhm():
    sigma, fwhm = spreading.gaussian_width(2.0, 4.0)
    assert sigma == 4.0  # sqrt(2 * 2 * 4)
    # FWHM of a Gaussian: 2 sqrt(2 ln 2) sigma, to rounding
    assert fwhm == pytest.approx(2.0 * math.sqrt(2.0 * math.log(2.0)) * 4.0, rel=1e-15)
