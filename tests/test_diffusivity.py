"""physics/diffusivity.py: the model registry, its coefficients, and the README table it feeds."""

from __future__ import annotations

import re
from pathlib import Path

import numpy as np
import pytest

from granudisp.physics.diffusivity import (MODEL_ONLY_PARAMETERS, MODELS, ModelParameters, power_family_mean_ratio,
                                           power_family_scale, unused_parameter, users_of)

README = Path(__file__).resolve().parents[1] / "README.md"


def test_affine_coefficients_of_each_model():
    p = ModelParameters(chi=0.04, d=0.01, value=2e-6, base=3e-6, K=0.5)
    # exact arithmetic on these inputs: chi d^2 = 4e-6 up to one rounding of each product
    assert MODELS["savage-dai"].affine_coefficients(p) == (0.0, 0.04 * 0.01**2)
    assert MODELS["constant"].affine_coefficients(p) == (2e-6, 0.0)
    assert MODELS["hwang-hogg"].affine_coefficients(p) == (3e-6, 3e-6 * 0.5)
    with pytest.raises(ValueError, match="not an affine model"):
        MODELS["table"].affine_coefficients(p)


def test_power_family_scale_is_exact_for_the_pure_models():
    # b is computed as beta*shear/D0 so that it is exactly 1 (Savage–Dai) and 0 (constant)
    D0, c, b = power_family_scale(np.array([0.0]), np.array([4e-6]), 1.0, 10.0, 1.5)
    assert (c[0], b[0]) == (0.0, 1.0) and D0[0] == pytest.approx(2.5 * 4e-6 * 10.0, rel=1e-15)
    D0, c, b = power_family_scale(np.array([2e-6]), np.array([0.0]), 1.0, 10.0, 1.5)
    assert (c[0], b[0], D0[0]) == (1.0, 0.0, 2e-6)
    assert power_family_mean_ratio(1.5, 0.0, 1.0) == 1 / 1.5  # D = D0 s^(alpha-1): mean D0/alpha


def test_every_input_has_a_unit_and_every_model_a_source():
    for model in MODELS.values():
        assert len(model.units) == len(model.needs) and model.source and model.validity
        assert len(model.optional_units) == len(model.optional)
    assert MODEL_ONLY_PARAMETERS == ("diffusivity.K", "diffusivity.base", "diffusivity.floor", "diffusivity.value",
                                     "material.chi")
    assert users_of("diffusivity.floor") == ["savage-dai"]
    assert users_of("material.d") == ["savage-dai"]
    assert unused_parameter("diffusivity.value", "savage-dai") == (
        "diffusivity.value: given, but diffusivity model savage-dai does not use it (expected diffusivity.model = "
        "constant")


def test_the_readme_table_lists_what_each_model_reads():
    text = README.read_text(encoding="utf-8")
    rows = dict(re.findall(r"^\| `([a-z-]+)` \| [^|]*(?:\\\|[^|]*)*\| ([^|]+) \|", text, flags=re.MULTILINE))
    for name, model in MODELS.items():
        assert name in rows, name
        listed = re.findall(r"`([a-z]+\.[A-Za-z]+)`", rows[name])
        assert listed == list(model.needs), (name, listed)
