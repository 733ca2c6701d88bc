"""granudisp design: each answer checked by running estimate on the returned scene (the target
met there) and on a value just beyond it on the other side (the target not met there).

"Just beyond": brentq stops within 1e-6 in ln(value) (design.XTOL), so a step of 1e-3 (a
thousand times that) on the unmet side must fail the target for a monotone quantity.
"""

from __future__ import annotations

import csv
import dataclasses
import io
import math

import pytest
from click.testing import CliRunner

from granudisp import design as D
from granudisp.cli import main
from granudisp.model import Result
from granudisp.pipeline import estimate
from granudisp.scenario import load_scenario

BEYOND = 1e-3


@pytest.fixture(scope="module")
def lab(scenarios_dir):
    return load_scenario(scenarios_dir / "lab_chute.toml")


def _met(result, target: D.Target) -> bool:
    value = (result.sigma_moments / result.sigma_runout if target.field == "sigma_ratio"
             else getattr(result, target.field))
    return value is not None and (value >= target.threshold if target.op == ">=" else value <= target.threshold)


@pytest.mark.parametrize("variable, text, extreme", [
    ("flow.length", "regime=taylor", "smallest"),
    ("flow.length", "time_ratio>=10", "smallest"),
    ("flow.length", "sigma_moments>=5 cm", "smallest"),
    ("flow.length", "ratio>=0.9", "smallest"),
    ("flow.length", "sigma_moments<=5 cm", "largest"),
    ("flow.h", "regime=taylor", "largest"),
    ("material.d", "regime=marginal", "smallest"),
])
def test_answer_meets_the_target_and_just_beyond_does_not(lab, variable, text, extreme):
    target = D.parse_target(text)
    answer = D.design(lab, variable, target, distribution=False)
    assert answer.extreme == extreme
    assert _met(estimate(answer.scene, distribution=False), target)
    beyond = answer.value * (1 - BEYOND if extreme == "smallest" else 1 + BEYOND)
    assert not _met(estimate(D.with_value(lab, variable, beyond), distribution=False), target)
    if text == "regime=taylor":
        assert answer.result.regime == "taylor"


def test_taylor_length_of_the_lab_chute(lab):
    # t_mix = h^2/(D0 mu_1) = 6.24 s at v = 1 m/s, Taylor from t_adv/t_mix = 10: 62.4 m
    answer = D.design(lab, "flow.length", D.parse_target("regime=taylor"), distribution=False)
    assert answer.value == pytest.approx(10 * answer.result.t_mix * answer.result.v_mean, rel=1e-5)
    assert 60 < answer.value < 65


def test_incline_varies_the_speed_through_the_rheology(scenarios_dir):
    chute = load_scenario(scenarios_dir / "chute.toml")
    answer = D.design(chute, "flow.incline", D.parse_target("sigma_moments>=2 cm"), distribution=False)
    assert answer.scene.mean_speed is None and answer.scene.incline == answer.value
    assert _met(estimate(answer.scene, distribution=False), answer.target)
    assert math.radians(20.9) < answer.value < math.radians(32.76)  # inside the dense-flow range


def test_no_value_meets_it(lab):
    # Savage–Dai: D0 grows with the speed as the advection does, so t_adv/t_mix does not change
    with pytest.raises(D.DesignError, match=r"no flow.mean_speed in \[0.0001, 1000\] m/s meets regime taylor"):
        D.design(lab, "flow.mean_speed", D.parse_target("regime=taylor"), distribution=False)


def test_target_errors():
    for text, words in [("regime=fast", "regime=taylor"), ("foo>=1", "not an estimate column"),
                        ("sigma_moments>=5 s", "length"), ("time_ratio=3", ">= or <=")]:
        with pytest.raises(D.DesignError, match=words):
            D.parse_target(text)
    assert D.parse_target("sigma_moments>=5 mm").threshold == pytest.approx(5e-3)


def test_cli_csv_is_the_estimate_row(lab, scenarios_dir, tmp_path):
    scenario = str(scenarios_dir / "lab_chute.toml")
    runner = CliRunner()
    run = runner.invoke(main, ["design", scenario, "--vary", "flow.length", "--target", "regime=taylor",
                               "--format", "csv", "--no-distribution"], catch_exceptions=False)
    assert run.exit_code == 0, run.output
    header, row = list(csv.reader(io.StringIO(run.output)))[:2]
    assert header == [*Result.columns(), "warnings"]
    assert 60 < float(row[header.index("length [m]")]) < 65
    table = runner.invoke(main, ["design", scenario, "--vary", "flow.length", "--target", "regime=taylor",
                                 "--no-distribution"])
    assert table.exit_code == 0 and "smallest flow.length" in table.output
    none = runner.invoke(main, ["design", scenario, "--vary", "flow.mean_speed", "--target", "regime=taylor"])
    assert none.exit_code == 2 and len(none.output.splitlines()) == 1 and "no flow.mean_speed" in none.output



def test_cli_range_limits_the_search(scenarios_dir):
    scenario = str(scenarios_dir / "lab_chute.toml")
    runner = CliRunner()
    inside = runner.invoke(main, ["design", scenario, "--vary", "flow.length", "--target", "regime=taylor",
                                  "--range", "10 m:1 km", "--format", "json", "--no-distribution"])
    assert inside.exit_code == 0, inside.output
    import json

    answer = json.loads(inside.output)
    assert answer["searched"] == [10.0, 1000.0] and 60 < answer["value"] < 65
    # the answer (62 m) lies above this range: one error line naming the range searched
    outside = runner.invoke(main, ["design", scenario, "--vary", "flow.length", "--target", "regime=taylor",
                                   "--range", "1 m:50 m"])
    assert outside.exit_code == 2 and "[1, 50] m" in outside.output and len(outside.output.splitlines()) == 1
    wrong = runner.invoke(main, ["design", scenario, "--vary", "flow.length", "--target", "regime=taylor",
                                 "--range", "1 s:50 m"])
    assert wrong.exit_code == 2 and "--range" in wrong.output
