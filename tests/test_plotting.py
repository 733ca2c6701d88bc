"""Figures: Fig. 2 and scenario plots render at the stated size; the curves behind them are right."""

import math
import re
import struct
import subprocess
import sys
from pathlib import Path
from types import SimpleNamespace

import numpy as np
import pytest
from click.testing import CliRunner

from granudisp import estimate, load_scenario, scenario_from_dict
from granudisp.cli import main
from granudisp.physics.dispersion import enhancement_constant, enhancement_savage_dai
from granudisp.plotting import (ENHANCEMENT_SIZE, SCENARIO_SIZE, PlotError, depth_profiles, enhancement_curves,
                                finite_time_overlays, image_format, runout_concentration,
                                three_moment_density)

ROOT = Path(__file__).resolve().parents[1]
SCENARIOS = ROOT / "scenarios"
DPI = 40  # small images keep the tests fast; the size arithmetic is the same at any dpi


def invoke(*args):
    return CliRunner().invoke(main, ["plot", *map(str, args)], catch_exceptions=False)


def png_size(path: Path):
    data = path.read_bytes()
    assert data[:8] == b"\x89PNG\r\n\x1a\n" and data[12:16] == b"IHDR"
    return struct.unpack(">II", data[16:24])


def svg_size(path: Path):
    head = re.search(r"<svg[^>]*>", path.read_text()).group(0)
    return tuple(float(re.search(rf'{key}="([0-9.]+)pt"', head).group(1)) for key in ("width", "height"))


def pixels(size, dpi):
    return round(size[0] * dpi), round(size[1] * dpi)


# ----------------------------------------------------------------------------- rendering
def test_enhancement_png_has_the_figure_size(tmp_path):
    target = tmp_path / "fig2.png"
    result = invoke("enhancement", "-o", target, "--dpi", DPI)
    assert result.exit_code == 0, result.output
    assert target.stat().st_size > 5000  # a blank 256x176 PNG compresses to well under 1 kB
    assert png_size(target) == pixels(ENHANCEMENT_SIZE, DPI)


def test_enhancement_svg_by_extension(tmp_path):
    target = tmp_path / "fig2.SVG"
    assert invoke("enhancement", "-o", target).exit_code == 0
    assert svg_size(target) == pytest.approx((ENHANCEMENT_SIZE[0] * 72, ENHANCEMENT_SIZE[1] * 72), abs=1e-9)
    text = target.read_text()
    assert text.count("<path") > 10  # curves, guides, ticks drawn


@pytest.mark.parametrize("name", ["landslide", "chute", "powder_dryer", "chute_hwang_hogg", "dem_profile",
                                  "uncertain/landslide"])
def test_scenario_png(tmp_path, name):
    target = tmp_path / "s.png"
    result = invoke(SCENARIOS / f"{name}.toml", "-o", target, "--dpi", DPI)
    assert result.exit_code == 0, result.output
    assert target.stat().st_size > 5000
    assert png_size(target) == pixels(SCENARIO_SIZE, DPI)


def test_scenario_svg_and_default_dpi(tmp_path):
    target = tmp_path / "s.svg"
    assert invoke(SCENARIOS / "landslide.toml", "-o", target).exit_code == 0
    assert svg_size(target) == pytest.approx((SCENARIO_SIZE[0] * 72, SCENARIO_SIZE[1] * 72), abs=1e-9)
    target = tmp_path / "s.png"
    assert invoke(SCENARIOS / "chute.toml", "-o", target).exit_code == 0
    assert png_size(target) == pixels(SCENARIO_SIZE, 150)


SLIDE = """[material]
d = "10 cm"
chi = 0.04
[flow]
h = "1 m"
mean_speed = "10 m/s"
{length}
[flow.profile]
{profile}
[diffusivity]
model = "savage-dai"
"""


@pytest.mark.parametrize("length, profile", [
    ("", 'shape = "bagnold"'),  # no runout: the panel says so
    ('length = "1 km"', 'shape = "power"\nalpha = 4.5'),  # D_eff infinite: no Gaussian
    ('length = "1 km"', 'shape = "power"\nalpha = 0.5'),  # convex: D infinite at the surface
])
def test_scenario_without_runout_or_with_infinite_dispersivity(tmp_path, length, profile):
    path = tmp_path / "s.toml"
    path.write_text(SLIDE.format(length=length, profile=profile))
    target = tmp_path / "s.png"
    result = invoke(path, "-o", target, "--dpi", DPI)
    assert result.exit_code == 0, result.output
    assert png_size(target) == pixels(SCENARIO_SIZE, DPI)


# -------------------------------------------------------------------------------- errors
@pytest.mark.parametrize("name", ["fig.pdf", "fig", "fig.jpeg"])
def test_unknown_extension_is_one_line(tmp_path, name):
    result = invoke("enhancement", "-o", tmp_path / name)
    assert result.exit_code == 2
    lines = result.stderr.strip().splitlines()
    assert len(lines) == 1 and "expected a file name ending in .png or .svg" in lines[0]
    assert not (tmp_path / name).exists()
    with pytest.raises(PlotError):
        image_format(name)


def test_missing_matplotlib_names_the_extra(tmp_path, monkeypatch):
    for module in [m for m in sys.modules if m == "matplotlib" or m.startswith("matplotlib.")]:
        monkeypatch.delitem(sys.modules, module)
    monkeypatch.setitem(sys.modules, "matplotlib", None)  # import matplotlib -> ImportError
    for target in ("enhancement", SCENARIOS / "landslide.toml"):
        result = invoke(target, "-o", tmp_path / "f.png")
        assert result.exit_code == 2
        assert result.stderr.strip() == ("error: plotting needs matplotlib, which is not installed "
                                         "(pip install 'granudisp[plot]')")
    assert not (tmp_path / "f.png").exists()


def test_bad_scenario_is_one_line(tmp_path):
    result = invoke(tmp_path / "missing.toml", "-o", tmp_path / "f.png")
    assert result.exit_code == 2 and result.stderr.strip() == f"error: {tmp_path / 'missing.toml'}: file not found"


def test_unwritable_output_is_one_line(tmp_path):
    result = invoke("enhancement", "-o", tmp_path / "no" / "such" / "dir" / "f.png", "--dpi", DPI)
    assert result.exit_code == 2 and "cannot be written" in result.stderr and len(result.stderr.splitlines()) == 1


def test_help_does_not_import_matplotlib():
    code = "import sys; from granudisp.cli import main; import click; " \
           "main(['--help'], standalone_mode=False); print('matplotlib' in sys.modules)"
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True).stdout
    assert out.strip().splitlines()[-1] == "False"


# ------------------------------------------------------------------------------- curves
def test_enhancement_curves_are_the_closed_forms_from_zero_to_near_four():
    alpha, f_sd, f_const = enhancement_curves()
    assert alpha[0] == 0.0 and 3.9 < alpha[-1] < 4.0
    assert np.array_equal(f_sd, enhancement_savage_dai(alpha)) and np.array_equal(f_const, enhancement_constant(alpha))
    # the curves cross at Couette, alpha = 1 (both 1/30, paper Eq. 15 and 17)
    crossing = alpha[np.argmin(np.abs(f_sd - f_const))]
    assert abs(crossing - 1.0) <= alpha[1] - alpha[0]


def test_power_family_profiles():
    scene = load_scenario(SCENARIOS / "landslide.toml")
    result = estimate(scene)
    p = depth_profiles(scene, result, n=2001)
    z, v, D = p["z_v"], p["v"], p["D"]
    assert z[0] == 0.0 and z[-1] == pytest.approx(result.h, rel=1e-15)
    assert v[0] == 0.0
    # trapezoid mean of a smooth profile on 2001 points: error ~ h^2 v'' / 12 / n^2 ≈ 1e-7 relative
    assert np.trapezoid(v, z) / result.h == pytest.approx(result.v_mean, rel=1e-6)
    # D ∝ s^(1/2) has a square-root cusp at the surface: the trapezoid error there is ~ n^-1.5 ≈ 1e-5
    assert np.trapezoid(D, z) / result.h == pytest.approx(result.D_mean, rel=2e-5)
    assert D[0] == pytest.approx(result.D0, rel=1e-14)  # bed value is the scale D0 (Eq. 16)
    assert D[-1] == 0.0  # Savage–Dai: D ∝ shear vanishes at the free surface for alpha > 1


def test_convex_profile_has_no_infinite_diffusivity_drawn():
    scene = scenario_from_dict({"material": {"d": "1 cm", "chi": 0.04},
                                "flow": {"h": "1 m", "mean_speed": "1 m/s", "profile": {"shape": "power", "alpha": 0.5}},
                                "diffusivity": {"model": "savage-dai"}})
    p = depth_profiles(scene, estimate(scene))
    assert np.isnan(p["D"][-1]) and np.isfinite(p["D"][:-1]).all()


def test_table_profiles_are_the_measured_points_or_steps():
    scene = load_scenario(SCENARIOS / "dem_profile.toml")
    result = estimate(scene)
    p = depth_profiles(scene, result)
    assert np.array_equal(p["z_v"], scene.table.z) and np.array_equal(p["D"], scene.table.D)
    import dataclasses

    affine = dataclasses.replace(scene, diffusivity="savage-dai", chi=0.04)
    q = depth_profiles(affine, estimate(affine))
    assert q["z_D"].size == q["D"].size == 2 * (scene.table.z.size - 1)
    assert np.array_equal(q["D"][::2], q["D"][1::2])  # constant on each interval


def test_runout_gaussian_is_normalised_and_centred():
    result = estimate(load_scenario(SCENARIOS / "landslide.toml"))
    x, c = runout_concentration(result)
    # +-4 sigma holds erf(4/sqrt 2) = 0.999937 of the mass; trapezoid error on 601 points is far smaller
    assert np.trapezoid(c, x) == pytest.approx(math.erf(4 / math.sqrt(2)), rel=1e-6)
    assert x[np.argmax(c)] == pytest.approx(result.length, rel=1e-12)
    assert runout_concentration(SimpleNamespace(sigma_runout=None, length=None)) is None


def test_finite_time_overlay_appears_when_the_result_has_moments():
    result = estimate(load_scenario(SCENARIOS / "chute.toml"))
    # the chute's own moments give one overlay; without them (no sigma_moments) there is none
    assert result.sigma_moments is not None and len(finite_time_overlays(None, result)) == 1
    assert finite_time_overlays(None, SimpleNamespace(**{**result.__dict__, "sigma_moments": None})) == []
    with_moments = SimpleNamespace(**{**result.__dict__, "sigma_moments": 0.5, "skewness": 0.8})
    overlays = finite_time_overlays(None, with_moments)
    assert len(overlays) == 1 and "skewness 0.8" in overlays[0].label
    x, c = overlays[0].x, overlays[0].c
    # a skewness of 0.8 leaves 1 - P(gamma(6.25) <= 6.25 + 4 * 2.5) ≈ 3e-3 of the mass beyond +4 sigma
    assert 0.99 < np.trapezoid(c, x) < 1.0
    assert x[np.argmax(c)] < result.length  # positive skew: the mode lags the mean
    no_skew = SimpleNamespace(**{**result.__dict__, "sigma_moments": 0.5, "skewness": None,
                                 "mean_shift_moments": 0.25})
    (overlay,) = finite_time_overlays(None, no_skew)
    assert overlay.x[np.argmax(overlay.c)] == pytest.approx(result.length + 0.25, abs=0.01)  # grid step 5e-3


@pytest.mark.parametrize("skewness", [-1.5, -0.3, 0.0, 5e-4, 0.3, 1.5])
def test_three_moment_density_has_the_three_moments(skewness):
    mean, sigma = 2.0, 0.5
    x = np.linspace(mean - 30 * sigma, mean + 30 * sigma, 600_001)
    c = three_moment_density(x, mean, sigma, skewness)
    mass = np.trapezoid(c, x)
    m1 = np.trapezoid(x * c, x)
    var = np.trapezoid((x - m1) ** 2 * c, x)
    third = np.trapezoid((x - m1) ** 3 * c, x)
    # a fine trapezoid rule on a smooth density (the gamma cusp at the support edge is of order
    # y^(k-1), k >= 1.8 here): errors far below the 1e-6 asked
    assert mass == pytest.approx(1.0, abs=1e-6)
    assert m1 == pytest.approx(mean, abs=1e-6)
    assert math.sqrt(var) == pytest.approx(sigma, rel=1e-6)
    expected = 0.0 if abs(skewness) < 1e-3 else skewness  # below 1e-3 it is drawn as the Gaussian
    assert third / var**1.5 == pytest.approx(expected, abs=1e-5)
    assert (c >= 0).all()


# ------------------------------------------------------------------- particle overlay
def test_particle_overlay_in_the_pre_asymptotic_chute_is_the_sheared_streak():
    from granudisp.plotting import particle_overlay

    scene = load_scenario(SCENARIOS / "chute.toml")
    result = estimate(scene)
    overlay, reason = particle_overlay(scene, result, 2000, seed=3)
    assert reason == "" and overlay.histogram
    edges, density = overlay.x, overlay.c
    assert np.sum(density * np.diff(edges)) == pytest.approx(1.0, rel=1e-12)  # a density histogram
    # Long before mixing (t_adv/t_diff = 0.025) tracers are carried at their own speed: between
    # the bed (x = 0) and the Bagnold surface speed 5/3 v_mean (x = 5/3 l), widened only by the
    # axial diffusion sqrt(2 D0 t) ≈ 1 mm. 1 cm of slack covers many such widths.
    assert edges[0] > -0.01 and edges[-1] < 5 / 3 * result.length + 0.01
    # and its spread is far below the Taylor estimate (1.7 m), which does not apply yet: the
    # streak of length 5/3 l - 0 has sigma about 0.5 m
    centres, weights = 0.5 * (edges[1:] + edges[:-1]), density * np.diff(edges)
    spread = math.sqrt(np.sum(weights * (centres - np.sum(weights * centres)) ** 2))
    assert 0.3 < spread < 0.5 * result.sigma_runout
    assert "particle tracking (2000 tracers)" in overlay.label


def test_particle_overlay_gaps_are_stated():
    from granudisp.plotting import particle_overlay, tracer_model

    dem = load_scenario(SCENARIOS / "dem_profile.toml")
    import dataclasses

    affine = dataclasses.replace(dem, diffusivity="savage-dai", chi=0.04)
    model, reason = tracer_model(affine, estimate(affine))
    assert model is None and "not supported" in reason
    steep = scenario_from_dict({"material": {"d": "1 cm", "chi": 0.04},
                                "flow": {"h": "1 m", "mean_speed": "1 m/s", "length": "100 m",
                                         "profile": {"shape": "power", "alpha": 3.5}},
                                "diffusivity": {"model": "savage-dai"}})
    overlay, reason = particle_overlay(steep, estimate(steep), 500)
    assert overlay is None and "alpha >= 3" in reason
    no_length = scenario_from_dict({"material": {"d": "1 cm", "chi": 0.04},
                                    "flow": {"h": "1 m", "mean_speed": "1 m/s", "profile": {"shape": "bagnold"}},
                                    "diffusivity": {"model": "savage-dai"}})
    assert particle_overlay(no_length, estimate(no_length), 500) == (None, "no runout length")


def test_cli_particles(tmp_path):
    target = tmp_path / "p.png"
    result = invoke(SCENARIOS / "chute.toml", "-o", target, "--dpi", DPI, "--particles", 1000)
    assert result.exit_code == 0, result.output
    assert png_size(target) == pixels(SCENARIO_SIZE, DPI)
    assert invoke("enhancement", "-o", target, "--particles", 1000).exit_code == 2


def test_particle_overlay_follows_the_release_height():
    pytest.importorskip("granudisp.physics.particles")
    import dataclasses

    scene = load_scenario(SCENARIOS / "chute.toml")
    if "release_z" not in {f.name for f in dataclasses.fields(scene)}:
        pytest.skip("no release height in this version (issue 5)")
    from granudisp.plotting import particle_overlay

    surface = dataclasses.replace(scene, release_z=0.01)  # at the free surface, z0 = h = 1 cm
    result = estimate(surface)
    overlay, _ = particle_overlay(surface, result, 2000, seed=2)
    centres, weights = 0.5 * (overlay.x[1:] + overlay.x[:-1]), overlay.c * np.diff(overlay.x)
    # released where the speed is 5/3 v_mean and barely mixed by the runout (t_adv/t_diff = 0.025):
    # the centre runs well ahead of v_mean t_adv = l
    assert np.sum(weights * centres) > 1.2 * result.length
