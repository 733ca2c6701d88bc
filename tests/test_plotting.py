"""Figures: Fig. 2 and scenario plots render at the stated size; the curves behind them are right."""

import dataclasses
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
from granudisp import plotting
from granudisp.plotting import (ENHANCEMENT_SIZE, RTD_SIZE, SCENARIO_SIZE, PlotError, depth_profiles,
                                enhancement_curves, image_format, runout_concentration, runout_distribution)

ROOT = Path(__file__).resolve().parents[1]
SCENARIOS = ROOT / "scenarios"
DPI = 40  # small images keep the tests fast; the size arithmetic is the same at any dpi


def quick_estimate(scene):
    """``estimate(scene)`` without the distribution and residence-time columns, which cost seconds
    to a minute on the chutes and the DEM table and which the figure functions recompute
    themselves: the same engine (pipeline.run with the moments), the fields the figures read."""
    import dataclasses

    from granudisp.model import SceneColumns
    from granudisp.pipeline import run

    out = run(SceneColumns.from_scenes([scene]), moments=True)
    values = {f.name: out.value(f.name, 0) for f in dataclasses.fields(out)}
    values.update(scenario=scene.name, kind=scene.kind, profile=scene.profile, diffusivity=scene.diffusivity,
                  length=scene.length)
    return SimpleNamespace(**values)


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


# The chutes and the DEM table are drawn through their figure functions below (estimate() there
# computes the residence-time curve too, seconds to a minute each): the command is exercised on
# the quick scenes.
@pytest.mark.parametrize("name", ["landslide", "powder_dryer", "uncertain/landslide"])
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
    assert invoke(SCENARIOS / "powder_dryer.toml", "-o", target).exit_code == 0
    assert png_size(target) == pixels(SCENARIO_SIZE, 150)
    target = tmp_path / "s.pdf"
    assert invoke(SCENARIOS / "landslide.toml", "-o", target, "--dpi", DPI).exit_code == 0
    assert target.read_bytes()[:5] == b"%PDF-"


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
@pytest.mark.parametrize("name", ["fig.eps", "fig", "fig.jpeg"])
def test_unknown_extension_is_one_line(tmp_path, name):
    result = invoke("enhancement", "-o", tmp_path / name)
    assert result.exit_code == 2
    lines = result.stderr.strip().splitlines()
    assert len(lines) == 1 and "expected a file name ending in .png, .svg or .pdf" in lines[0]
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
    assert result.exit_code == 2 and "cannot write: No such file or directory (the folder" in result.stderr
    assert len(result.stderr.splitlines()) == 1


def test_a_failed_plot_leaves_the_previous_image_whole(tmp_path, monkeypatch):
    """The image goes to a temporary file renamed over the target (safeio): a savefig that dies
    half-way leaves the previous file byte for byte, and no temporary file behind."""
    target = tmp_path / "f.png"
    assert invoke("enhancement", "-o", target, "--dpi", DPI).exit_code == 0
    before = target.read_bytes()
    import matplotlib.figure

    def half_then_fail(self, handle, **options):
        handle.write(b"\x89PNG half an image")
        raise OSError(28, "No space left on device")

    monkeypatch.setattr(matplotlib.figure.Figure, "savefig", half_then_fail)
    result = invoke("enhancement", "-o", target, "--dpi", DPI)
    assert result.stderr == f"error: {target}: cannot write: No space left on device\n" and result.exit_code == 2
    assert target.read_bytes() == before and sorted(p.name for p in tmp_path.iterdir()) == ["f.png"]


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
    # with a floor the panel draws D = max(chi d^2 |dv/dz|, floor): the floor at the surface, the
    # shear's D where it is larger, and the floored mean D̄ of the engine
    floored = dataclasses.replace(scene, D_floor=0.2 * result.D0)
    floored_result = estimate(floored, distribution=False)
    q = depth_profiles(floored, floored_result, n=2001)
    assert q["D"][-1] == 0.2 * result.D0 and q["D"][0] == pytest.approx(result.D0, rel=1e-14)
    assert np.all(q["D"] >= 0.2 * result.D0)
    assert np.trapezoid(q["D"], z) / result.h == pytest.approx(floored_result.D_mean, rel=1e-5)


def test_convex_profile_has_no_infinite_diffusivity_drawn():
    scene = scenario_from_dict({"material": {"d": "1 cm", "chi": 0.04},
                                "flow": {"h": "1 m", "mean_speed": "1 m/s", "profile": {"shape": "power", "alpha": 0.5}},
                                "diffusivity": {"model": "savage-dai"}})
    p = depth_profiles(scene, estimate(scene))
    assert np.isnan(p["D"][-1]) and np.isfinite(p["D"][:-1]).all()


def test_table_profiles_are_the_measured_points_or_steps():
    scene = load_scenario(SCENARIOS / "dem_profile.toml")
    result = quick_estimate(scene)
    p = depth_profiles(scene, result)
    assert np.array_equal(p["z_v"], scene.table.z) and np.array_equal(p["D"], scene.table.D)
    import dataclasses

    affine = dataclasses.replace(scene, diffusivity="savage-dai", chi=0.04)
    q = depth_profiles(affine, quick_estimate(affine))
    assert q["z_D"].size == q["D"].size == 2 * (scene.table.z.size - 1)
    assert np.array_equal(q["D"][::2], q["D"][1::2])  # constant on each interval


def test_runout_gaussian_is_normalised_and_centred():
    result = estimate(load_scenario(SCENARIOS / "landslide.toml"))
    x, c = runout_concentration(result)
    # +-4 sigma holds erf(4/sqrt 2) = 0.999937 of the mass; trapezoid error on 601 points is far smaller
    assert np.trapezoid(c, x) == pytest.approx(math.erf(4 / math.sqrt(2)), rel=1e-6)
    assert x[np.argmax(c)] == pytest.approx(result.length, rel=1e-12)
    assert runout_concentration(SimpleNamespace(sigma_runout=None, length=None)) is None


# ------------------------------------------------------------------- particle overlay
def test_particle_overlay_in_the_pre_asymptotic_chute_is_the_sheared_streak():
    from granudisp.plotting import particle_overlay

    scene = load_scenario(SCENARIOS / "chute.toml")
    result = quick_estimate(scene)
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
    model, reason = tracer_model(affine, quick_estimate(affine))
    assert model is None and "not supported" in reason
    steep = scenario_from_dict({"material": {"d": "1 cm", "chi": 0.04},
                                "flow": {"h": "1 m", "mean_speed": "1 m/s", "length": "100 m",
                                         "profile": {"shape": "power", "alpha": 3.5}},
                                "diffusivity": {"model": "savage-dai"}})
    overlay, reason = particle_overlay(steep, quick_estimate(steep), 500)
    assert overlay is None and "needs alpha < 3" in reason  # (the tracker's own reason)
    no_length = scenario_from_dict({"material": {"d": "1 cm", "chi": 0.04},
                                    "flow": {"h": "1 m", "mean_speed": "1 m/s", "profile": {"shape": "bagnold"}},
                                    "diffusivity": {"model": "savage-dai"}})
    assert particle_overlay(no_length, estimate(no_length), 500) == (None, "no runout length")


def test_cli_particles(tmp_path):
    target = tmp_path / "p.png"
    result = invoke(SCENARIOS / "landslide.toml", "-o", target, "--dpi", DPI, "--particles", 1000)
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
    result = quick_estimate(surface)
    overlay, _ = particle_overlay(surface, result, 2000, seed=2)
    centres, weights = 0.5 * (overlay.x[1:] + overlay.x[:-1]), overlay.c * np.diff(overlay.x)
    # released where the speed is 5/3 v_mean and barely mixed by the runout (t_adv/t_diff = 0.025):
    # the centre runs well ahead of v_mean t_adv = l
    assert np.sum(weights * centres) > 1.2 * result.length


# ------------------------------------------------------------- the computed distribution
@pytest.fixture(scope="module")
def marginal_chute():
    """The laboratory chute made long enough (6.25 m instead of 1 m) that t_adv/t_mix ≈ 1: the
    marginal regime, where the tracer forms two humps (the bed's slow and the surface's fast)."""
    import dataclasses

    scene = dataclasses.replace(load_scenario(SCENARIOS / "chute.toml"), length=6.25)
    result = quick_estimate(scene)
    assert result.regime == "marginal" and 0.9 < result.mixing_ratio < 1.1
    return scene, result, runout_distribution(scene, result)


def drawn(figure, gid):
    """The artists of ``figure`` with that gid."""
    return [a for ax in figure.axes for a in ax.get_children() if a.get_gid() == gid]


def hump_count(c):
    """Local maxima above a fifth of the peak (ripples of the series are below 1e-5 of it)."""
    return int(np.count_nonzero((c[1:-1] > c[:-2]) & (c[1:-1] >= c[2:]) & (c[1:-1] > 0.2 * c.max())))


def tail_allowance(result):
    """Axial diffusion carries tracer beyond the bed and surface travel by a few sqrt(2 D t):
    the physics' own allowance (9 widths with the largest D, physics/distribution.TAIL_WIDTHS)."""
    from granudisp.physics.distribution import TAIL_WIDTHS

    return TAIL_WIDTHS * math.sqrt(2.0 * result.D0 * result.t_advection)


def test_marginal_chute_panel_draws_two_bounded_humps_that_integrate_to_one(marginal_chute):
    scene, result, curve = marginal_chute
    figure = plotting.scenario_figure(scene, result, DPI, curve=curve)
    (line,) = drawn(figure, plotting.COMPUTED_GID)
    x, c = (np.asarray(v, dtype=float) for v in line.get_data())  # display units, c x = the same mass
    # the series' density on its uniform grid of 2J+2 points or more: the trapezoid rule on the
    # periodic window is spectrally accurate, so 1e-6 is loose against the CDF tolerance 1e-6
    assert np.trapezoid(c, x) == pytest.approx(1.0, abs=1e-5)
    assert hump_count(c) == 2
    # where there is tracer (above 1e-6 of the peak), it lies between the bed travel (x = 0) and
    # the surface travel 5/3 l (Bagnold, paper Eq. 16), widened by the axial-diffusion tails
    _, factor = plotting._axis_unit([line.axes.get_xlim()[1]], "m")
    there = x[c > 1e-6 * c.max()] * factor
    slack = tail_allowance(result)
    assert curve.x_bed == 0.0 and curve.x_surface == pytest.approx(5 / 3 * result.length, rel=1e-12)
    assert there.min() > curve.x_bed - slack and there.max() < curve.x_surface + slack
    # the computed spread is the moments' σ(t_adv) (the distribution's moments agree to 1e-8 where
    # converged; 1e-6 allows for the grid-free CDF error of the plotted series)
    assert curve.sigma == pytest.approx(result.sigma_moments, rel=1e-6)
    # marginal regime and Taylor's σ within half the reach: drawn as a comparison, not "not valid"
    (taylor,) = drawn(figure, plotting.TAYLOR_GID)
    assert "not valid" not in taylor.get_label() and plotting.taylor_applies(result, curve)
    # the 5/50/95 % marks are the distribution's quantiles
    (marks,) = drawn(figure, plotting.QUANTILES_GID)
    positions = sorted(segment[0, 0] * factor for segment in marks.get_segments())
    assert positions == pytest.approx([curve.x_p05, curve.x_p50, curve.x_p95], rel=1e-12)


def test_pre_asymptotic_chute_headline_is_sigma_moments_and_taylor_is_marked_impossible():
    scene = load_scenario(SCENARIOS / "chute.toml")
    result = quick_estimate(scene)
    curve = runout_distribution(scene, result)
    figure = plotting.scenario_figure(scene, result, DPI, curve=curve)
    title = figure.get_suptitle()
    # t_adv/t_mix = 0.16: Taylor's 1.706 m exceeds what the flow can reach (5/6 m with ~1 mm of axial diffusion), and the
    # headline gives the moments' 48.28 cm
    assert plotting._readable(result.sigma_moments, "m") in title and "impossible here" in title
    assert result.sigma_runout > 0.5 * curve.reach and not plotting.taylor_applies(result, curve)
    (taylor,) = drawn(figure, plotting.TAYLOR_GID)
    assert "(not valid here)" in taylor.get_label()
    (line,) = drawn(figure, plotting.COMPUTED_GID)
    x, c = (np.asarray(v, dtype=float) for v in line.get_data())
    assert np.trapezoid(c, x) == pytest.approx(1.0, abs=1e-5)  # as above


def test_taylor_regime_panel_is_the_gaussian_and_the_headline_names_no_taylor_width():
    scene = load_scenario(SCENARIOS / "landslide.toml")
    result = estimate(scene)
    curve = runout_distribution(scene, result)
    figure = plotting.scenario_figure(scene, result, DPI, curve=curve)
    # t_adv/t_mix = 128: the computed spread is within 0.4 % of Taylor's (the t_mix/t_adv
    # correction), so the headline states σ(t_adv) alone
    assert abs(result.sigma_runout / result.sigma_moments - 1.0) < plotting.TAYLOR_DIFFERS
    assert "Taylor" not in figure.get_suptitle()
    assert hump_count(curve.c) == 1
    (taylor,) = drawn(figure, plotting.TAYLOR_GID)
    assert "not valid" not in taylor.get_label()


def test_particle_histogram_is_drawn_over_the_computed_curve(marginal_chute):
    from granudisp.plotting import particle_overlay

    scene, result, curve = marginal_chute
    overlay, reason = particle_overlay(scene, result, 4000, seed=5)
    assert reason == ""
    figure = plotting.scenario_figure(scene, result, DPI, extra_overlays=[overlay], curve=curve)
    (stairs,) = drawn(figure, plotting.PARTICLES_GID)
    (line,) = drawn(figure, plotting.COMPUTED_GID)
    assert stairs.get_zorder() >= line.get_zorder()
    density, edges = stairs.get_data().values, stairs.get_data().edges
    _, factor = plotting._axis_unit([line.axes.get_xlim()[1]], "m")
    # the histogram's bin masses against the computed CDF's: 4000 tracers in ~32 bins, a bin of
    # mass p has a binomial sd sqrt(p(1-p)/n) <= 0.008; 0.05 is over 6 of them (plus the time
    # step's bias, far smaller)
    mass = density * np.diff(edges)
    x = np.asarray(line.get_data()[0], dtype=float) * factor
    cdf = np.interp(edges * factor, x, np.r_[0.0, np.cumsum(0.5 * (curve.c[1:] + curve.c[:-1]) * np.diff(x))])
    assert np.max(np.abs(mass - np.diff(cdf))) < 0.05


def test_scenario_without_a_distribution_says_why():
    scene = load_scenario(SCENARIOS / "landslide.toml")
    result = estimate(scene)
    figure = plotting.scenario_figure(scene, result, DPI, curve=None, curve_problem="the tracer never mixes")
    texts = [t.get_text() for t in figure.axes[2].texts]
    assert texts == ["no distribution: the tracer never mixes"]


# ------------------------------------------------------------------ residence-time figure
def test_rtd_figure_draws_E_and_F_with_the_marked_times(tmp_path):
    scene = load_scenario(SCENARIOS / "powder_dryer.toml")
    result = estimate(scene)
    curve = plotting.residence_curve(scene, result)
    figure = plotting.rtd_figure(scene, result, curve, DPI)
    (E,) = drawn(figure, plotting.E_GID)
    (F,) = drawn(figure, plotting.F_GID)
    t, e = (np.asarray(v, dtype=float) for v in E.get_data())
    tF, f = (np.asarray(v, dtype=float) for v in F.get_data())
    assert np.array_equal(t, tF)
    # E and F over the 0.1-99.9 % window of arrivals (400 uniform times; a smooth near-Gaussian
    # curve, trapezoid error ~1e-5): the area under E is F's rise there, 0.998
    assert np.trapezoid(e, t) == pytest.approx(f[-1] - f[0], abs=1e-4)
    assert f[0] == pytest.approx(1e-3, abs=1e-6) and f[-1] == pytest.approx(1 - 1e-3, abs=1e-6)
    assert np.all(np.diff(f) > -1e-7)  # F rises (to the tolerance of the series, 1e-7)
    (marks,) = drawn(figure, plotting.RTD_MARKS_GID)
    times = sorted(segment[0, 0] for segment in marks.get_segments())
    _, factor = plotting._axis_unit([curve.p95], "s")
    assert np.array(times) * factor == pytest.approx([curve.p05, curve.p50, curve.p95], rel=1e-12)
    # F at the marked times is 5/50/95 % (interpolated on the drawn curve: 400 points over ~6 sd)
    assert np.interp(np.array(times), tF, f) == pytest.approx([0.05, 0.5, 0.95], abs=2e-3)
    target = plotting.save(figure, tmp_path / "rtd.png", DPI)
    assert png_size(target) == pixels(RTD_SIZE, DPI)


def test_cli_rtd(tmp_path):
    target = tmp_path / "rtd.svg"
    result = invoke(SCENARIOS / "powder_dryer.toml", "-o", target, "--rtd", "--points", 50)
    assert result.exit_code == 0, result.output
    assert svg_size(target) == pytest.approx((RTD_SIZE[0] * 72, RTD_SIZE[1] * 72), abs=1e-9)
    assert invoke("enhancement", "-o", target, "--rtd").exit_code == 2
    assert invoke(SCENARIOS / "powder_dryer.toml", "-o", target, "--rtd", "--particles", 1000).exit_code == 2


def test_a_tracer_that_stays_at_the_surface_is_plotted_and_its_rtd_refused_plainly(tmp_path):
    # Savage–Dai alpha = 3.5 released exactly at the surface: sigma(t_adv) = 0 (the tracer never
    # leaves it, transverse.stays_at_surface). The headline divided Taylor's width by it
    # (ZeroDivisionError: exit 3, "internal error"); the curves now say why there is none.
    scene = tmp_path / "trap.toml"
    scene.write_text('name = "trap"\n[material]\nd = "1 mm"\nchi = 0.04\n[flow]\nh = "1 cm"\nmean_speed = "0.1 m/s"\n'
                     'length = "20 cm"\nrelease = "surface"\n[flow.profile]\nshape = "power"\nalpha = 3.5\n'
                     '[diffusivity]\nmodel = "savage-dai"\n', encoding="utf-8")
    result = invoke(scene, "-o", tmp_path / "trap.png")
    assert result.exit_code == 0 and "never leaves it" in result.output
    assert (tmp_path / "trap.png").stat().st_size > 0
    rtd = CliRunner().invoke(main, ["rtd", str(scene)], catch_exceptions=False)
    assert rtd.exit_code == 2 and "every arrival is at ℓ/v_surface = 1.556 s" in rtd.output


def test_an_output_that_cannot_be_written_is_refused_before_the_figure(tmp_path, monkeypatch, scenarios_dir):
    # a missing folder or a folder as the target was said only after the figure was computed
    import granudisp.plotting as plotting

    monkeypatch.setattr(plotting, "plot_scenario", lambda *a, **k: pytest.fail("computed before the check"))
    (tmp_path / "folder").mkdir()
    for target, words in ((tmp_path / "missing" / "l.png", "does not exist"), (tmp_path / "folder", "is a folder")):
        result = invoke(scenarios_dir / "landslide.toml", "-o", target)
        assert result.exit_code == 2 and words in result.output


def test_points_without_rtd_is_refused(tmp_path, scenarios_dir):
    # (it was silently ignored, while --rtd and --particles with `enhancement` are refused)
    result = invoke(scenarios_dir / "landslide.toml", "-o", tmp_path / "l.png", "--points", "50")
    assert result.exit_code == 2 and "--points" in result.output and "only applies with --rtd" in result.output
    assert not (tmp_path / "l.png").exists()
