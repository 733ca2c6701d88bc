"""physics/profiles.py: the power family (paper Eq. 15-16) and measured profile tables."""

from __future__ import annotations

import re
from fractions import Fraction
from pathlib import Path

import numpy as np
import pytest
from scipy import integrate

from granudisp.physics.profiles import NAMED_SHAPES, SHAPES, TableProfile, one_minus_power, power_velocity

README = Path(__file__).resolve().parents[1] / "README.md"


@pytest.mark.parametrize("alpha", [0.3, 1.0, 1.5, 2.0, 3.7])
def test_power_velocity_has_the_given_mean_and_a_no_slip_bed(alpha):
    h, v_mean = 2.0, 3.0
    mean = integrate.quad(lambda z: power_velocity(z, h, v_mean, alpha), 0.0, h, epsabs=0, epsrel=1e-13)[0] / h
    # quad on a smooth integrand (a cusp only at the surface for alpha < 1, integrable): 1e-12 relative
    assert mean == pytest.approx(v_mean, rel=1e-12)
    assert power_velocity(0.0, h, v_mean, alpha) == 0.0


def test_one_minus_power_keeps_its_digits_as_alpha_goes_to_zero():
    # (1 - s^alpha)/alpha -> -log s as alpha -> 0; the first correction is -alpha log(s)^2 / 2, so at
    # alpha = 1e-12 the value equals -log s to 1e-12 relative (the naive form loses ~12 digits)
    assert one_minus_power(np.log(0.5), 1e-12) == pytest.approx(np.log(2.0), rel=1e-12)


def test_named_shapes_are_the_papers_cases():
    assert NAMED_SHAPES == {"couette": 1.0, "bagnold": 1.5, "poiseuille": 2.0}
    # the shapes that fix no alpha read one extra input each
    assert {name: shape.needs for name, shape in SHAPES.items() if shape.alpha is None} == {
        "power": "flow.profile.alpha", "table": "flow.profile.file"}
    assert all(shape.source and shape.description for shape in SHAPES.values())


def test_readme_lists_the_registrys_shapes_with_their_alpha():
    row = re.search(r"^\| `flow\.profile\.shape` \| (.*?) \| always \|$", README.read_text(encoding="utf-8"),
                    flags=re.MULTILINE).group(1)
    listed = re.findall(r"`([a-z]+)`(?: \((?:\u03b1 = )?([0-9/]+)\))?", row)
    assert [name for name, _ in listed] == list(SHAPES)
    assert {name: float(Fraction(alpha)) for name, alpha in listed if alpha} == NAMED_SHAPES


def test_table_depth_mean_speed_and_shear():
    table = TableProfile([0.0, 0.5, 1.0], [0.0, 1.0, 1.5])
    assert table.check() is None
    assert table.h == 1.0
    assert table.v_mean == 0.5 * (0.5 * 1.0 + 0.5 * 2.5) / 1.0 * 1.0  # trapezoids: (0.25 + 0.625)
    assert list(table.shear_rate) == [2.0, 1.0]


@pytest.mark.parametrize("z, v, D, words", [
    ([0.0], [0.0], None, "at least two rows"),
    ([0.1, 1.0], [0.0, 1.0], None, "must start at the bed"),
    ([0.0, 1.0, 0.5], [0.0, 1.0, 2.0], None, "strictly increasing"),
    ([0.0, 1.0], [0.0, 0.0], None, "speed must be positive"),
    ([0.0, 0.5, 1.0], [0.0, 1.0, 2.0], [1.0, 0.0, 1.0], "positive inside the layer"),
])
def test_table_check_names_what_is_wrong(z, v, D, words):
    assert words in TableProfile(z, v, D).check()
