"""Sobol indices (SALib) of the uncertain landslide: against the shares of a log-additive model,
and beside Spearman's rho in the uncertainty output."""

from __future__ import annotations

import numpy as np
import pytest

pytest.importorskip("SALib")

from granudisp.scenario import load_uncertain_scenario  # noqa: E402
from granudisp.sensitivity import base_samples, sobol_indices  # noqa: E402
from granudisp.uncertainty import SOBOL_MIN_SAMPLES, as_dict, run_uncertainty  # noqa: E402


@pytest.fixture(scope="module")
def uncertain(scenarios_dir):
    return load_uncertain_scenario(scenarios_dir / "uncertain" / "landslide.toml")


def test_first_order_indices_are_the_log_additive_shares(uncertain):
    # Taylor regime, Savage–Dai on the Bagnold profile: D_eff = D_mean (1 + f Pe^2) with
    # Pe = h^2/(chi d^2), so ln D_eff = ln v + 3 ln h - ln chi - 2 ln d + const + ln(1 + 1/(f Pe^2)),
    # the last term below 2 % here: additive in the logs, so S1 = ST = each term's share of the
    # variance, computed here from 400,000 draws of each range (sampling error ~0.3 % of a share).
    rng = np.random.default_rng(5)
    weights = {"material.d": -2.0, "material.chi": -1.0, "flow.h": 3.0, "flow.mean_speed": 1.0, "flow.length": 0.0}
    draws = {dist.field: dist.sample(rng, 400_000) for dist in uncertain.ranges.values()}
    # the normal speed's few draws below zero (3e-5 of them) are invalid inputs: left out
    parts = {field: weights[field] ** 2 * np.var(np.log(x[x > 0])) for field, x in draws.items()}
    total = sum(parts.values())
    indices, runs, invalid = sobol_indices(uncertain, 512, seed=2)
    assert runs == 512 * (len(uncertain.ranges) + 2) and invalid == 0
    for field, index in indices["D_eff"].items():
        share = parts[field] / total
        # the estimate's own 95 % interval, plus 0.02 for the non-additive ln(1 + 1/(f Pe^2)) term
        assert abs(index.S1 - share) <= index.S1_conf + 0.02, (field, index, share)
        assert abs(index.ST - share) <= index.ST_conf + 0.02, (field, index, share)
    assert indices["D_eff"]["flow.length"].ST == pytest.approx(0.0, abs=1e-12)  # D_eff does not read it
    assert indices["sigma_moments"]["flow.length"].ST > 0.05  # the spread at the runout does


def test_base_samples_is_a_power_of_two_within_the_budget():
    assert base_samples(10_000, 5) == 1024 and base_samples(1000, 5) == 128 and base_samples(10, 8) == 2


def test_uncertainty_output_carries_sobol_beside_rho(uncertain):
    result = run_uncertainty(uncertain, SOBOL_MIN_SAMPLES, seed=1, position_samples=0)
    assert set(result.sobol["D_eff"]) == {d.field for d in result.ranges}
    assert result.sensitivity["D_eff"]["material.d"] < 0  # rho: larger grains, smaller D_eff
    data = as_dict(result)
    assert set(data["sobol"]["D_eff"]["material.d"]) == {"S1", "S1_conf", "ST", "ST_conf"}
    small = run_uncertainty(uncertain, SOBOL_MIN_SAMPLES - 1, seed=1, position_samples=0)
    assert small.sobol == {}  # too few samples for the indices: rho only
