"""checks.py: the value rules, judged once for files, batch rows and samples alike."""

import dataclasses

import numpy as np

from granudisp.checks import row_errors
from granudisp.model import Scene, SceneColumns

#: A power-family scene fed by a throughput: every part given.
THROUGHPUT = Scene(name="plant", profile="bagnold", diffusivity="savage-dai", alpha=1.5, d=1e-3, chi=0.04, phi=0.6,
                   h=0.01, mass_flow_rate=3.0, width=0.2, density=2500.0, length=2.0)


def _errors(*scenes):
    return list(row_errors(SceneColumns.from_scenes(list(scenes))))


def test_throughput_rules_name_the_missing_part_or_the_extra_speed_source():
    change = lambda **kw: dataclasses.replace(THROUGHPUT, **kw)  # noqa: E731
    errors = _errors(THROUGHPUT, change(width=None), change(density=None), change(phi=None),
                     change(mean_speed=1.0), change(incline=0.4), change(mass_flow_rate=-1.0),
                     change(mass_flow_rate=None))
    assert errors[0] == ""
    assert errors[1].startswith("flow.width: missing (flow.mass_flow_rate needs the width of the flow")
    assert errors[2].startswith("material.density: missing (flow.mass_flow_rate needs the grain density")
    assert errors[3].startswith("material.phi: missing (flow.mass_flow_rate needs the solids fraction")
    assert errors[4] == ("flow.mass_flow_rate: give one speed source, not mean_speed and mass_flow_rate (expected "
                         "one of mean_speed, incline, mass_flow_rate)")
    assert errors[5].startswith("flow.mass_flow_rate: give one speed source, not incline and mass_flow_rate")
    assert errors[6] == "flow.mass_flow_rate: -1.0 kg/s is not positive (expected a positive throughput)"
    assert errors[7].startswith("flow.mean_speed: missing (expected mean_speed, or incline with a [rheology] table, "
                                "or mass_flow_rate with flow.width and material.density)")
    assert all("\n" not in e for e in errors)  # one line each


def test_a_negative_floor_is_refused_and_zero_is_none():
    floored = dataclasses.replace(THROUGHPUT, D_floor=-1e-7)
    assert _errors(floored, dataclasses.replace(THROUGHPUT, D_floor=0.0)) == [
        "diffusivity.floor: -1e-07 m^2/s is negative (expected a diffusivity >= 0)", ""]
    assert np.isnan(SceneColumns.from_scenes([THROUGHPUT]).numeric["D_floor"][0])  # not given: nan
