"""Scenario files: units carried through pint, and every kind of bad input as one clear line."""

import copy
import math
from pathlib import Path

import pytest

from granudisp import ScenarioError, estimate, load_scenario, scenario_from_dict

SCENARIOS = Path(__file__).resolve().parents[1] / "scenarios"

LANDSLIDE = {
    "name": "slide",
    "material": {"d": "10 cm", "chi": 0.04},
    "flow": {"h": "1 m", "mean_speed": "10 m/s", "length": "10 km", "profile": {"shape": "bagnold"}},
    "diffusivity": {"model": "savage-dai"},
}

#: Unit conversions are exact or a couple of roundings (ft = 0.3048 m exactly, km/h = 1/3.6),
#: and the results are products of powers of them: agreement to 1e-12 leaves a wide margin
#: over the ~1e-15 actually seen.
UNIT_TOL = 1e-12


def _numbers(result):
    names = ("v_mean", "D0", "D_mean", "Pe", "enhancement", "D_eff", "t_diffusion", "t_advection",
             "time_ratio", "sigma_runout", "fwhm_runout", "h", "length")
    return {n: getattr(result, n) for n in names}


def _assert_same(a, b, tol=UNIT_TOL):
    for name, value in _numbers(a).items():
        assert getattr(b, name) == pytest.approx(value, rel=tol), name


def test_same_scenario_in_other_units_gives_the_same_result():
    si = estimate(scenario_from_dict(LANDSLIDE))
    other = copy.deepcopy(LANDSLIDE)
    other["material"]["d"] = "100 mm"
    other["flow"]["h"] = f"{1 / 0.3048!r} ft"
    other["flow"]["mean_speed"] = "36 km/h"
    other["flow"]["length"] = "10000000 mm"
    _assert_same(si, estimate(scenario_from_dict(other)))


def test_constant_and_hwang_hogg_values_in_other_units():
    base = copy.deepcopy(LANDSLIDE)
    del base["material"]["chi"]  # read by savage-dai only: beside another model it is an error
    base["diffusivity"] = {"model": "hwang-hogg", "base": "1e-2 m^2/s", "K": "0.01 s"}
    other = copy.deepcopy(base)
    other["diffusivity"] = {"model": "hwang-hogg", "base": "100 cm²/s", "K": "10 ms"}
    _assert_same(estimate(scenario_from_dict(base)), estimate(scenario_from_dict(other)))
    base["diffusivity"] = {"model": "constant", "value": "1e-2 m^2/s"}
    other["diffusivity"] = {"model": "constant", "value": "100 cm^2/s"}
    _assert_same(estimate(scenario_from_dict(base)), estimate(scenario_from_dict(other)))


def test_incline_in_degrees_or_radians():
    chute = load_scenario(SCENARIOS / "chute.toml")
    text = (SCENARIOS / "chute.toml").read_text().replace('incline = "24 deg"', f'incline = "{math.radians(24)!r} rad"')
    path = Path(__file__).parent / "_tmp_chute_rad.toml"
    try:
        path.write_text(text)
        # the speed from the incline is under test (the distribution reads the same scales)
        _assert_same(estimate(chute, distribution=False), estimate(load_scenario(path), distribution=False))
    finally:
        path.unlink()


@pytest.mark.parametrize("path", sorted(SCENARIOS.glob("*.toml")), ids=lambda p: p.stem)
def test_shipped_scenarios_load_and_estimate(path):
    result = estimate(load_scenario(path))
    assert result.D_eff > result.D_mean > 0
    assert result.regime in ("taylor", "marginal", "pre-asymptotic")


def test_name_defaults_to_the_file_stem(tmp_path):
    text = (SCENARIOS / "landslide.toml").read_text().replace('name = "Debris avalanche, fine debris"\n', "")
    (tmp_path / "my_slide.toml").write_text(text)
    assert load_scenario(tmp_path / "my_slide.toml").name == "my_slide"


def test_profile_table_relative_to_the_scenario_and_agreement_check(tmp_path):
    scene = load_scenario(SCENARIOS / "dem_profile.toml")
    assert scene.h == pytest.approx(0.02) and scene.table is not None
    # a given depth that disagrees with the table by more than 1 % is an error
    text = (SCENARIOS / "dem_profile.toml").read_text().replace('[flow]\n', '[flow]\nh = "2.1 cm"\n')
    text = text.replace('file = "profiles/dem_bagnold.csv"', f'file = "{SCENARIOS / "profiles/dem_bagnold.csv"}"')
    (tmp_path / "s.toml").write_text(text)
    with pytest.raises(ScenarioError, match=r"flow\.h: .*disagrees with the profile table"):
        load_scenario(tmp_path / "s.toml")
    # within 1 % is accepted
    (tmp_path / "s.toml").write_text(text.replace('h = "2.1 cm"', 'h = "2.01 cm"'))
    assert load_scenario(tmp_path / "s.toml").h == pytest.approx(0.02)


# ------------------------------------------------------------------------------ bad input
def _with(path, value):
    data = copy.deepcopy(LANDSLIDE)
    *parents, last = path.split(".")
    node = data
    for key in parents:
        node = node.setdefault(key, {})
    if value is None:
        del node[last]
    else:
        node[last] = value
    return data


BAD = [
    ("flow.h", None, r"flow\.h: missing"),
    ("flow.h", 1.0, r"flow\.h: bare number 1\.0 has no unit \(expected a length"),
    ("flow.h", "1", r"flow\.h: '1' has no unit \(expected a length"),
    ("flow.h", "1 s", r"flow\.h: '1 s' has dimension \[time\] \(expected a length"),
    ("flow.h", "1 parsec/s", r"flow\.h: .*expected a length"),
    ("flow.h", "1 blorp", r"flow\.h: cannot read '1 blorp'"),
    ("flow.h", "-1 m", r"flow\.h: -1\.0 m is not positive \(expected a positive depth\)"),
    ("flow.h", "0 m", r"flow\.h: 0\.0 m is not positive"),
    ("flow.h", "nan m", r"flow\.h: 'nan m' is not a finite number"),
    ("flow.mean_speed", "-3 m/s", r"flow\.mean_speed: .*not positive"),
    ("flow.mean_speed", None, r"flow\.mean_speed: missing \(expected mean_speed, or incline"),
    ("flow.length", "0 km", r"flow\.length: .*not positive"),
    ("material.d", "-1 cm", r"material\.d: .*not positive \(expected a positive grain diameter\)"),
    ("material.d", None, r"material\.d: missing \(diffusivity model savage-dai needs it\)"),
    ("material.chi", None, r"material\.chi: missing"),
    ("material.chi", "0.04 m", r"material\.chi: '0\.04 m' has a unit, but the field is a plain number"),
    ("material.chi", "1,5", r"material\.chi: '1,5' is not a number with a unit \(expected a decimal point"),
    ("material.chi", 10 ** 400, r"material\.chi: an integer of about 401 digits is too large for a float"),
    ("material.chi", float("nan"), r"material\.chi: nan is not a finite number"),
    ("material.phi", 1.5, r"material\.phi: 1\.5 is not a solids fraction"),
    ("material.colour", "red", r"material\.colour: unknown key \(expected one of: d, chi, phi, density\)"),
    ("flow.lenght", "1 km", r"flow\.lenght: unknown key \(expected one of: h, mean_speed"),
    ("flow.profile.shape", "parabolic", r"flow\.profile\.shape: 'parabolic' is not allowed \(expected bagnold"),
    ("flow.profile.alpha", 2.0, r"flow\.profile\.alpha: given with shape = 'bagnold'"),
    ("diffusivity.model", "magic", r"diffusivity\.model: 'magic' is not allowed"),
    ("diffusivity", None, r"diffusivity: missing"),
    ("flow.incline", "25 deg", r"flow\.incline: give either mean_speed or incline, not both"),
]


@pytest.mark.parametrize("path, value, message", BAD, ids=[f"{p}={v!r}" for p, v, _ in BAD])
def test_bad_input_names_the_field_and_what_was_expected(path, value, message):
    with pytest.raises(ScenarioError, match=message) as caught:
        scenario_from_dict(_with(path, value), source="s.toml")
    text = str(caught.value)
    assert text.startswith("s.toml: ") and "\n" not in text


def _power(alpha):
    data = copy.deepcopy(LANDSLIDE)
    data["flow"]["profile"] = {"shape": "power", "alpha": alpha}
    return data


@pytest.mark.parametrize("alpha", [0.0, -1.0])
def test_alpha_must_be_positive(alpha):
    with pytest.raises(ScenarioError, match=r"flow\.profile\.alpha: .*not positive"):
        scenario_from_dict(_power(alpha))


def test_power_needs_alpha():
    data = _power(1.0)
    del data["flow"]["profile"]["alpha"]
    with pytest.raises(ScenarioError, match=r"flow\.profile\.alpha: missing"):
        scenario_from_dict(data)


def _rheology(incline):
    data = copy.deepcopy(LANDSLIDE)
    del data["flow"]["mean_speed"]
    data["flow"]["incline"] = incline
    data["material"]["phi"] = 0.6
    data["rheology"] = {"I0": 0.279, "theta0": "20.9 deg", "theta2": "32.76 deg"}
    return data


@pytest.mark.parametrize("incline", ["20 deg", "20.9 deg", "33 deg", "80 deg"])
def test_incline_outside_the_steady_range(incline):
    with pytest.raises(ScenarioError, match=r"flow\.incline: .* outside the steady-flow range \(20\.9 deg, 32\.76 deg\)"):
        scenario_from_dict(_rheology(incline))


def test_incline_without_rheology_or_with_a_bare_number():
    data = _rheology("25 deg")
    del data["rheology"]
    with pytest.raises(ScenarioError, match=r"rheology\.I0: missing"):
        scenario_from_dict(data)
    with pytest.raises(ScenarioError, match=r"flow\.incline: '25' has no unit \(expected an angle"):
        scenario_from_dict(_rheology("25"))


def test_an_incomplete_rheology_beside_a_mean_speed_says_it_may_be_left_out():
    """A [rheology] table is not used when the mean speed is given, but its keys are still
    required (the schema's contract): the message says it can simply go."""
    data = copy.deepcopy(LANDSLIDE)
    data["rheology"] = {"I0": 0.279}
    with pytest.raises(ScenarioError) as caught:
        scenario_from_dict(data)
    lines = str(caught.value).splitlines()
    assert len(lines) == 2 and all("rheology.theta" in line for line in lines)
    assert all(line.endswith("or leave out the [rheology] table: the mean speed is given, so it is not used")
               for line in lines)
    with pytest.raises(ScenarioError) as caught:  # where the speed comes from the rheology: no such hint
        scenario_from_dict({**_rheology("25 deg"), "rheology": {"I0": 0.279}})
    assert "leave out" not in str(caught.value)


def test_inertial_number_is_reported():
    result = estimate(scenario_from_dict(_rheology("24 deg")))
    expected = 0.279 * (math.tan(math.radians(24)) - math.tan(math.radians(20.9))) / (
        math.tan(math.radians(32.76)) - math.tan(math.radians(24)))
    assert result.inertial_number == pytest.approx(expected, rel=1e-14)


def _write_table(tmp_path, text, model="table"):
    (tmp_path / "p.csv").write_text(text)
    scenario = (
        '[flow]\nlength = "1 m"\n[flow.profile]\nshape = "table"\nfile = "p.csv"\n'
        f'[diffusivity]\nmodel = "{model}"\n'
    )
    (tmp_path / "s.toml").write_text(scenario)
    return tmp_path / "s.toml"


TABLES = [
    ("z [m],v [m/s],D [m^2/s]\n0.001,0,1e-6\n0.01,1,1e-6\n", r"must start at the bed, z = 0 \(first z is 0\.001 m\); "
     r"a table of bin centres \(e\.g\. from a DEM\) needs a row at the bed: add a first row with z = 0 and v = 0"),
    # (line 4 of the file, as an editor numbers it)
    ("z [m],v [m/s],D [m^2/s]\n0,0,1e-6\n0.01,1,1e-6\n0.005,1,1e-6\n", r"z must be strictly increasing \(line 4 "),
    ("z [m],v [m/s],D [m^2/s]\n0,0,1e-6\n0.01,1,1e-6\n0.01,1,1e-6\n", r"z must be strictly increasing"),
    ("z [m],v [m/s],D [m^2/s]\n0,0,1e-6\n0.005,1,0\n0.01,1,1e-6\n",
     r"D must be positive inside the layer \(line 3 has D = 0;"),
    ("z [m],v [m/s],D [m^2/s]\n0,0,1e-6\n0.005,1,-1e-6\n0.01,1,1e-6\n",
     r"D must not be negative \(line 3 has D = -1e-06 m\^2/s\)"),
    ("z [m],v [m/s],D [m^2/s]\n0,0,1e-6\n0.01,abc,1e-6\n", r"line 3: column v: cannot read 'abc' \(expected a speed"),
    ("z [m],v [m/s]\n0,0\n0.01,1_000\n", r"line 3: column v: cannot read '1_000'"),
    ("z [m],v [m/s]\n0,0\n0.01,inf\n", r"line 3: column v: 'inf' is not a finite number"),
    ("z [m],v [m/s],D [m^2/s]\n0,0,1e-6\n0.01,1\n", r"line 3 has 2 values \(expected 3\)"),
    ("z [m],v [s],D [m^2/s]\n0,0,1e-6\n0.01,1,1e-6\n", r"column v: .*expected a speed"),
    ("z,v [m/s]\n0,0\n0.01,1\n", r"column z has no unit"),
    ("z [m],w [m/s]\n0,0\n0.01,1\n", r"unknown column 'w \[m/s\]'"),
    ("z [m],v [m/s],D [m^2/s]\n0,0,1e-6\n", r"needs at least two rows"),
    ("z [m],v [m/s],D [m^2/s]\n0,0,1e-6\n0.01,nan,1e-6\n", r"line 3: column v: 'nan' is not a finite number"),
    ("", r"is empty"),
]


@pytest.mark.parametrize("text, message", TABLES, ids=range(len(TABLES)))
def test_malformed_profile_tables(tmp_path, text, message):
    with pytest.raises(ScenarioError, match=r"flow\.profile\.file: p\.csv: " + message):
        load_scenario(_write_table(tmp_path, text))


@pytest.mark.parametrize("text, message", [
    # a comment and a blank line before the bad row: counting kept rows had said "row 5"
    ("z [mm],v [m/s]\n# measured 2026-12-01\n\n0,0\n1,0.5\n2,abc\n", r"line 6: column v: cannot read 'abc'"),
    ("z [mm],v [m/s]\n0,0\n# z steps back below\n2,0.5\n1,0.6\n", r"z must be strictly increasing \(line 5 "),
    ("z [mm],v [m/s],D [m^2/s]\n0,0,1e-6\n\n1,0.5\n", r"line 4 has 2 values \(expected 3\)"),
    # a quoted cell over two lines: the row is named by the line it starts on
    ('z [mm],v [m/s]\n0,0\n1,"0.5\nx"\n2,0.6\n', r"line 3: column v: .0\.5"),
])
def test_profile_table_errors_name_the_files_line(tmp_path, text, message):
    with pytest.raises(ScenarioError, match=r"flow\.profile\.file: p\.csv: " + message):
        load_scenario(_write_table(tmp_path, text))


def test_an_unsheared_table_interval_is_named_by_its_file_lines(tmp_path):
    path = _write_table(tmp_path, "z [m],v [m/s]\n# bed\n0,0\n0.005,1\n# plug\n0.01,1\n", model="savage-dai")
    path.write_text(path.read_text() + '[material]\nd = "1 mm"\nchi = 0.04\n')
    with pytest.raises(ScenarioError, match=r"v is the same on table line 4 and line 6"):
        load_scenario(path)


def test_table_model_needs_a_D_column(tmp_path):
    path = _write_table(tmp_path, "z [m],v [m/s]\n0,0\n0.01,1\n")
    with pytest.raises(ScenarioError, match=r"diffusivity\.model: 'table' needs a profile table .* with a D column"):
        load_scenario(path)


def test_savage_dai_on_a_table_with_an_unsheared_interval(tmp_path):
    """D = chi d^2 |dv/dz| would vanish on the plug interval: an error, not a division by zero."""
    path = _write_table(tmp_path, "z [m],v [m/s]\n0,0\n0.005,1\n0.01,1\n", model="savage-dai")
    path.write_text(path.read_text() + '[material]\nd = "1 mm"\nchi = 0.04\n')
    with pytest.raises(ScenarioError, match=r"flow\.profile\.file: v is the same on table line 3 and line 4"):
        load_scenario(path)


def test_table_with_a_vanishing_surface_D_is_accepted(tmp_path):
    """D may vanish at the bed or the surface (DESIGN.md: a measured D at the bed may be zero)."""
    path = _write_table(tmp_path, "z [cm],v [cm/s],D [mm^2/s]\n0,0,0\n0.5,8,1\n1,10,0\n")
    result = estimate(load_scenario(path))
    assert math.isfinite(result.D_eff) and result.D_eff > result.D_mean > 0


def test_file_level_errors(tmp_path):
    with pytest.raises(ScenarioError, match=r"nope\.toml: file not found"):
        load_scenario(tmp_path / "nope.toml")
    (tmp_path / "bad.toml").write_text("name = \n")
    with pytest.raises(ScenarioError, match=r"bad\.toml: TOML syntax: .*line 1"):
        load_scenario(tmp_path / "bad.toml")


def test_a_parameter_the_model_does_not_read_is_an_error_as_in_a_batch_row():
    data = copy.deepcopy(LANDSLIDE)
    data["diffusivity"]["value"] = "1e-6 m^2/s"
    with pytest.raises(ScenarioError) as caught:
        scenario_from_dict(data)
    assert str(caught.value) == ("<dict>: diffusivity.value: given, but diffusivity model savage-dai does not use "
                                 "it (expected diffusivity.model = constant)")


# ------------------------------------------------------------------- files that are not files
def _special_files(tmp_path):
    """A folder, a FIFO with no writer and a zero device (1, 5), all made in tmp_path."""
    import os
    import stat

    (tmp_path / "folder").mkdir()
    os.mkfifo(tmp_path / "fifo")
    made = {"folder": "is a folder", "fifo": "is a FIFO (named pipe)"}
    try:
        os.mknod(tmp_path / "zero", 0o600 | stat.S_IFCHR, os.makedev(1, 5))
        made["zero"] = "is a character device"
    except PermissionError:  # not root: the FIFO and the folder still show the rule
        pass
    return made


def test_a_folder_a_fifo_and_a_device_are_refused_without_blocking(tmp_path):
    for name, words in _special_files(tmp_path).items():
        with pytest.raises(ScenarioError) as caught:
            load_scenario(tmp_path / name)
        assert str(caught.value).startswith(f"{tmp_path / name}: {words}, not a regular file"), str(caught.value)


def test_the_cli_estimates_the_good_files_among_special_ones(tmp_path):
    from click.testing import CliRunner

    from granudisp.cli import main

    made = _special_files(tmp_path)
    good = Path(__file__).resolve().parents[1] / "scenarios" / "landslide.toml"
    result = CliRunner().invoke(main, ["estimate", *(str(tmp_path / n) for n in made), str(good), "--format", "csv"],
                                catch_exceptions=False)
    assert result.exit_code == 2
    assert len(result.stdout.splitlines()) == 2  # the header and the good file's row
    assert [line.split(": ")[1] for line in result.stderr.splitlines()] == [str(tmp_path / n) for n in made]


def test_a_huge_file_and_deep_nesting_are_one_line_each(tmp_path, monkeypatch):
    from granudisp import scenario

    monkeypatch.setattr(scenario, "MAX_FILE_BYTES", 1 << 10)  # the rule, without writing megabytes
    (tmp_path / "big.toml").write_text("# padding\n" * 200)
    with pytest.raises(ScenarioError, match=r"big\.toml: is larger than 1 KiB \(expected a scenario file"):
        load_scenario(tmp_path / "big.toml")
    monkeypatch.undo()
    (tmp_path / "deep.toml").write_text("a = " + "[" * 2000 + "]" * 2000 + "\n")  # beyond tomllib's stack
    with pytest.raises(ScenarioError, match=r"deep\.toml: TOML syntax: arrays or tables nested too deeply"):
        load_scenario(tmp_path / "deep.toml")
    (tmp_path / "nested.toml").write_text("[flow]\nh = " + "[" * 40 + "]" * 40 + "\n")  # parsed, then refused
    with pytest.raises(ScenarioError, match=r"nested\.toml: flow\.h(\[0\])+: arrays or tables nested more than 16"):
        load_scenario(tmp_path / "nested.toml")


def test_standard_input_as_dash(monkeypatch):
    import io
    import sys

    text = (Path(__file__).resolve().parents[1] / "scenarios" / "landslide.toml").read_bytes()
    monkeypatch.setattr(sys, "stdin", io.TextIOWrapper(io.BytesIO(text)))
    scene = load_scenario("-")
    assert scene.source == "<stdin>" and scene.h == 1.0


def test_all_mistakes_of_one_file_in_one_run():
    data = copy.deepcopy(LANDSLIDE)
    data["material"]["d"] = "1,5 cm"
    data["material"]["chi"] = "x"
    data["flow"]["h"] = "2^2 m"
    data["flow"]["colour"] = "red"
    data["flow"]["length"] = {"dist": [], "low": "1 km"}
    with pytest.raises(ScenarioError) as caught:
        scenario_from_dict(data, source="s.toml")
    lines = str(caught.value).splitlines()
    assert sorted(line.split(": ")[1] for line in lines) == ["flow.colour", "flow.h", "flow.length.dist",
                                                             "material.chi", "material.d"]
    assert all(line.startswith("s.toml: ") for line in lines)


@pytest.mark.parametrize("path, value, words", [
    ("material.chi", 10 ** 400, "an integer of about 401 digits is too large for a float"),
    ("flow.h", {"dist": "lognormal", "median": "1 m", "gsd": 10 ** 400}, "an integer of about 401 digits"),
    ("material.chi", "0.04", None),  # a quoted plain number reads as the batch cell 0.04 does
])
def test_huge_integers_anywhere_and_quoted_plain_numbers(path, value, words):
    data = _with(path, value)
    if words is None:
        assert scenario_from_dict(data).chi == 0.04
        return
    with pytest.raises(ScenarioError) as caught:
        scenario_from_dict(data, source="s.toml")
    assert words in str(caught.value) and "\n" not in str(caught.value)


def _throughput(**changes):
    """The landslide fed by a throughput instead of a mean speed (every part given)."""
    data = copy.deepcopy(LANDSLIDE)
    del data["flow"]["mean_speed"]
    data["material"].update(phi=0.6, density="2.5 g/cm^3")
    data["flow"].update(mass_flow_rate="15 t/s", width="1 m")
    for path, value in changes.items():
        section, key = path.split("__")
        if value is None:
            del data[section][key]
        else:
            data[section][key] = value
    return data


def test_throughput_gives_the_mean_speed_and_each_missing_part_is_named():
    # 15 t/s over 1 m wide, 1 m deep, at 2500 kg/m^3 x 0.6: v = 15000/1500 = 10 m/s, the
    # landslide's own speed; a couple of roundings in the unit factors (t, g/cm^3), so 1e-12.
    scene = scenario_from_dict(_throughput())
    assert scene.mass_flow_rate == 15000.0 and scene.width == 1.0 and math.isclose(scene.density, 2500.0)
    result = estimate(scene)
    assert math.isclose(result.v_mean, 10.0, rel_tol=1e-12)
    assert math.isclose(result.D_eff, estimate(scenario_from_dict(LANDSLIDE)).D_eff, rel_tol=1e-12)
    assert result.steps[0].startswith("mean speed: from the throughput")
    for path, message in (("flow__width", "flow.width: missing (flow.mass_flow_rate needs the width"),
                          ("material__density", "material.density: missing (flow.mass_flow_rate needs the grain"),
                          ("material__phi", "material.phi: missing (flow.mass_flow_rate needs the solids")):
        with pytest.raises(ScenarioError) as caught:
            scenario_from_dict(_throughput(**{path: None}))
        assert str(caught.value).startswith(f"<dict>: {message}") and "\n" not in str(caught.value)  # one line
    with pytest.raises(ScenarioError, match="flow.mass_flow_rate: give one speed source, not mean_speed and "
                                            "mass_flow_rate"):
        scenario_from_dict(_throughput(flow__mean_speed="10 m/s"))
    with pytest.raises(ScenarioError, match=r"flow.mass_flow_rate: .*expected a mass flow rate"):
        scenario_from_dict(_throughput(flow__mass_flow_rate="15 m/s"))
    unused = scenario_from_dict(_throughput(flow__mass_flow_rate=None, flow__mean_speed="10 m/s"))
    assert any("flow.width and material.density are not used" in note for note in unused.notes)
