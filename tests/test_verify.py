"""verify.py: the particle check of a scene — its time plan, its agreement with the engine, its
refusals, and the ``granudisp verify`` command. Small particle numbers; tolerances in standard
errors (the 95 % half-widths the check reports)."""

import copy
import dataclasses
import math
from pathlib import Path

import numpy as np
import pytest

from granudisp import EstimateError, estimate, load_scenario, scenario_from_dict, transverse
from granudisp.physics import particles
from granudisp.verify import (VERIFY_BUDGET, VERIFY_BURN_IN, VERIFY_LAG, VERIFY_PARTICLES, VERIFY_STEPS_PER_MIX,
                              VERIFY_WINDOW, tracking_plan, verify)

SCENARIOS = Path(__file__).resolve().parents[1] / "scenarios"


def chute():
    scene = load_scenario(SCENARIOS / "chute.toml")
    result = estimate(scene)
    model, _ = transverse.tracer_model(scene, result)
    return scene, result, model


def test_the_default_plan_follows_the_mixing_time_and_the_budget():
    scene, result, model = chute()
    plan = tracking_plan(result, model.exact_depth)
    t_mix = result.t_mix / plan.T
    assert plan.T == result.h**2 / result.D0 and plan.kind == ("exact" if model.exact_depth else "euler")
    # products and sums of a few floats: equal to a few ulps
    assert plan.dtau == pytest.approx(t_mix / VERIFY_STEPS_PER_MIX[plan.kind], rel=1e-15)
    assert plan.grid[0] == plan.start == pytest.approx(VERIFY_BURN_IN * t_mix, rel=1e-15)
    assert plan.grid[-1] == pytest.approx((VERIFY_BURN_IN + VERIFY_WINDOW) * t_mix, rel=1e-12)
    assert np.diff(plan.grid) == pytest.approx(np.full(plan.grid.size - 1, VERIFY_LAG * t_mix / 6), rel=1e-12)
    assert plan.tau_adv == result.t_advection / plan.T and plan.tau_adv in plan.records
    assert set(plan.grid) <= set(plan.records)
    # the particle number fills the budget to within half a chunk of particles, in whole chunks
    assert plan.n_particles % particles.CHUNK == 0
    assert VERIFY_PARTICLES[0] <= plan.n_particles <= VERIFY_PARTICLES[1]
    if VERIFY_PARTICLES[0] < plan.n_particles < VERIFY_PARTICLES[1]:
        assert abs(plan.n_particles * plan.n_steps - VERIFY_BUDGET[plan.kind]) <= particles.CHUNK * plan.n_steps / 2


def test_a_given_step_and_particle_number_are_kept_and_no_length_means_no_runout_record():
    scene, result, model = chute()
    plan = tracking_plan(result, model.exact_depth, n_particles=512, time_step=1e-3)
    assert plan.n_particles == 512 and plan.dtau * plan.T == pytest.approx(1e-3, rel=1e-15)
    without_length = estimate(dataclasses.replace(scene, length=None))
    plan = tracking_plan(without_length, model.exact_depth)
    assert plan.tau_adv is None and np.array_equal(plan.records, plan.grid)
    assert math.isclose(plan.early, plan.dtau, rel_tol=0.0)


def test_verify_agrees_with_the_engine_on_the_chute_with_few_particles():
    """The whole check with 4,096 particles (~1 s): the engine's 𝒟 and the moments' sigma and
    skewness inside twice the particles' 95 % half-widths (about 4 standard errors)."""
    scene = load_scenario(SCENARIOS / "chute.toml")
    report = verify(scene, n_particles=4096, seed=5, threads=2)

    def inside(engine, measured):
        half = measured.high - measured.value
        return abs(measured.value - engine) <= 2 * half

    assert inside(report.D_eff, report.D_measured)
    assert inside(report.sigma_moments, report.sigma_measured)
    assert inside(report.skewness_moments, report.skewness_measured)
    assert report.particles == 4096 and report.steps > 1000


def test_verify_with_a_floor_agrees_where_without_it_there_is_nothing_to_mix():
    """Savage–Dai at alpha = 3.5 has no mixing time; with a floor (Fan et al. 2015) it mixes, and
    the tracker (Lamperti steps on D = max(s^(alpha-1), phi), a grid node at the kink) agrees with
    the engine's floored 𝒟 and moments within twice the particles' 95 % half-widths."""
    data = {"material": {"d": "1 mm", "chi": 0.04},
            "flow": {"h": "1 cm", "mean_speed": "1 m/s", "length": "50 m", "profile": {"shape": "power", "alpha": 3.5}},
            "diffusivity": {"model": "savage-dai", "floor": "1e-6 m^2/s"}}
    report = verify(scenario_from_dict(data), n_particles=2048, seed=3, threads=2)

    def inside(engine, measured):
        return abs(measured.value - engine) <= 2 * (measured.high - measured.value)

    assert inside(report.D_eff, report.D_measured)
    assert inside(report.sigma_moments, report.sigma_measured)
    assert inside(report.skewness_moments, report.skewness_measured)


def test_floored_tracer_means_are_the_integrals_of_its_diffusivity():
    """The tracer model's mean D/D0 and mean (D/D0)^2 in closed form (split at the kink) against
    adaptive quadrature of max(s^(alpha-1), phi) and its square, either side of alpha = 1."""
    from scipy import integrate

    from granudisp.physics import particles

    for alpha, phi in ((3.5, 1e-2), (1.5, 0.3), (0.8, 1.5), (0.8, 0.5), (2.0, 2.0)):
        model = particles.TracerModel.floored(alpha, phi)
        s_star = phi ** (1.0 / (alpha - 1.0))
        points = [min(max(s_star, 0.0), 1.0)]
        D = lambda s: max(s ** (alpha - 1.0), phi)  # noqa: E731
        mean = integrate.quad(D, 0.0, 1.0, points=points, epsabs=0, epsrel=1e-13)[0]
        square = integrate.quad(lambda s: D(s) ** 2, 0.0, 1.0, points=points, epsabs=0, epsrel=1e-13)[0]
        assert model.mean_Dt == pytest.approx(mean, rel=1e-11) and model.mean_square_Dt == pytest.approx(square, rel=1e-11)


def test_verify_refuses_a_layer_without_mixing_time():
    data = {"material": {"d": "10 cm", "chi": 0.04},
            "flow": {"h": "1 m", "mean_speed": "10 m/s", "length": "2 km",
                     "profile": {"shape": "power", "alpha": 3.5}},
            "diffusivity": {"model": "savage-dai"}}
    with pytest.raises(EstimateError, match="no finite mixing time"):
        verify(scenario_from_dict(copy.deepcopy(data)), n_particles=256)


def test_verify_at_alpha_three_is_a_refusal_not_a_bug():
    # alpha = 3 exactly has a mixing time (the engine's t_mix is finite) but no exact Bessel
    # stepping: it was an internal error (a ValueError from the tracker, exit 3)
    data = {"material": {"d": "10 cm", "chi": 0.04},
            "flow": {"h": "1 m", "mean_speed": "10 m/s", "length": "2 km",
                     "profile": {"shape": "power", "alpha": 3.0}},
            "diffusivity": {"model": "savage-dai"}}
    scene = scenario_from_dict(data)
    assert estimate(scene, distribution=False).t_mix is not None
    with pytest.raises(EstimateError, match="cannot track this scene: .*needs alpha < 3"):
        verify(scene, n_particles=256)


def test_a_time_step_too_large_to_measure_is_refused(monkeypatch):
    # the lab chute released at the bed (t_mix 6.2 s): 100 s steps are coarser than the window's
    # records, refused before tracking; steps whose tracked displacements are not finite (4 s
    # here, measured with 512 particles: the large depth steps leave some not finite) are refused
    # after it. Both were reported as a disagreement "expected once in 20 by chance" (exit 1).
    import granudisp.verify as verify_module

    path = Path(__file__).resolve().parents[1] / "scenarios" / "lab_chute.toml"
    scene = dataclasses.replace(load_scenario(path), release_z=0.0)
    with pytest.raises(EstimateError, match="--time-step 100 s is too large to measure 𝒟: the window's records"):
        verify(scene, n_particles=256, time_step=100.0)
    real = verify_module._measured

    def not_finite(*args):
        D, sigma, skew = real(*args)
        return dataclasses.replace(D, value=math.nan), sigma, skew

    monkeypatch.setattr(verify_module, "_measured", not_finite)
    with pytest.raises(EstimateError, match="--time-step 3 s is too large to measure 𝒟 .*not finite"):
        verify(scene, n_particles=256, time_step=3.0)


def test_the_verify_command(tmp_path):
    """`granudisp verify`: the table and the agreement line, exit 0 (fixed seed, small N); a
    bad --time-step is a usage error (2); a layer without mixing time is one error line (2)."""
    from click.testing import CliRunner

    from granudisp.cli import main

    runner = CliRunner()
    done = runner.invoke(main, ["verify", str(SCENARIOS / "chute.toml"), "-n", "4096", "--seed", "5"])
    assert done.exit_code == 0, done.output
    assert "particles (95 % interval)" in done.stdout and "agree with the engine" in done.stdout
    bad = runner.invoke(main, ["verify", str(SCENARIOS / "chute.toml"), "--time-step", "3 kg"])
    assert bad.exit_code == 2 and "--time-step" in bad.output
    text = (SCENARIOS / "landslide.toml").read_text().replace('shape = "bagnold"', 'shape = "power"\nalpha = 3.5')
    (tmp_path / "s.toml").write_text(text)
    none = runner.invoke(main, ["verify", str(tmp_path / "s.toml"), "-n", "256"])
    assert none.exit_code == 2 and "no finite mixing time" in none.output




def test_a_floor_that_binds_nowhere_tracks_the_unfloored_model():
    """alpha = 0.7 with a floor below D0: s^(alpha-1) >= 1 everywhere, so the floor binds nowhere
    and the tracker is the power family's own (the shape transverse.row_shapes gives), not the
    floored one (this crashed: the floored constructor was called on the unfloored shape)."""
    data = {"material": {"d": "1 mm", "chi": 0.04},
            "flow": {"h": "1 cm", "mean_speed": "1 m/s", "length": "5 m", "profile": {"shape": "power", "alpha": 0.7}},
            "diffusivity": {"model": "savage-dai"}}
    plain_scene = scenario_from_dict(copy.deepcopy(data))
    plain = estimate(plain_scene, distribution=False)
    data["diffusivity"]["floor"] = f"{0.5 * plain.D0!r} m^2/s"
    floored_scene = scenario_from_dict(data)
    model, shape = transverse.tracer_model(floored_scene, estimate(floored_scene, distribution=False))
    plain_model, plain_shape = transverse.tracer_model(plain_scene, plain)
    assert shape == plain_shape and model.kind == plain_model.kind
    assert (model.mean_Dt, model.mean_square_Dt) == (plain_model.mean_Dt, plain_model.mean_square_Dt)


SURFACE_RELEASE = {"name": "surface release", "kind": "chute", "material": {"d": "0.5 mm", "chi": 0.04},
                   "flow": {"h": "1 cm", "mean_speed": "1 m/s", "length": "3 m", "release": "surface",
                            "profile": {"shape": "power", "alpha": 2.5}},
                   "diffusivity": {"model": "savage-dai"}}


def test_a_skewness_set_by_a_few_tracers_is_not_judged(tmp_path):
    """Savage–Dai alpha = 2.5 released at the surface, 3 m of chute (t_adv/t_mix = 0.17): the lag
    behind the surface grows like t^6 with a stretched-exponential tail, so a few tracers carry
    the third moment. The particles' skewness (-10.7 [-13.1, -8.4] with 40960 of them) is far
    from the engine's -26.3, which an independent finite-volume solve confirms (-26.6,
    tests/test_moments.py); it was reported as a disagreement, exit 1. Now it is not judged, the
    note says why, and 𝒟 and sigma are still checked (exit 0); the JSON says the same."""
    import json

    from click.testing import CliRunner

    from granudisp.cli import main

    report = verify(scenario_from_dict(SURFACE_RELEASE), n_particles=8192, seed=3)
    assert not report.skewness_measured.judged and "set by a few tracers" in report.skewness_measured.caveat
    assert report.D_measured.judged and report.sigma_measured.judged
    path = tmp_path / "surface.toml"
    path.write_text('name = "surface release"\nkind = "chute"\n[material]\nd = "0.5 mm"\nchi = 0.04\n'
                    '[flow]\nh = "1 cm"\nmean_speed = "1 m/s"\nlength = "3 m"\nrelease = "surface"\n'
                    '[flow.profile]\nshape = "power"\nalpha = 2.5\n[diffusivity]\nmodel = "savage-dai"\n')
    runner = CliRunner()
    done = runner.invoke(main, ["verify", str(path), "-n", "8192", "--seed", "3"])
    assert done.exit_code == 0, done.output
    assert "not judged" in done.stdout and "set by a few tracers" in " ".join(done.stdout.split())
    done = runner.invoke(main, ["verify", str(path), "-n", "8192", "--seed", "3", "--format", "json"])
    record = json.loads(done.stdout)
    skew = next(check for check in record["checks"] if check["quantity"] == "skewness")
    assert done.exit_code == 0 and record["agree"] and not skew["judged"] and not skew["agree"]
    assert "few tracers" in skew["caveat"]


def test_where_d_squared_is_not_integrable_the_dispersivity_is_split_and_the_caveat_shown():
    """Savage–Dai alpha = 0.3 (D ~ s^-0.7 at the surface, D^2 not integrable): the full
    displacements' batch intervals are not guaranteed (particles.TracerModel.interval_caveat),
    so verify measures 𝒟 as mean(D) exactly plus the bounded shear part from the particles
    (split_dispersivity, honest there) and states the caveat on sigma and the skewness; the
    table prints it once, naming both. (Its coverage is measured in tests/test_particles.py at
    Pe = 10, where the axial part matters; here it is the structure that is checked.)"""
    from granudisp import report as report_module
    from rich.console import Console

    scene = copy.deepcopy(SURFACE_RELEASE)
    scene["flow"].update(release="uniform", length="20 m", profile={"shape": "power", "alpha": 0.3})
    report = verify(scenario_from_dict(scene), n_particles=4096, seed=2)
    assert report.D_measured.caveat == "" and report.D_measured.judged
    assert "infinite variance" in report.sigma_measured.caveat and report.sigma_measured.judged
    console = Console(record=True, width=200)
    report_module.print_verify(report, console)
    text = console.export_text()
    assert text.count("infinite variance") == 1 and "σ(t_adv), skewness" in " ".join(text.split())
    assert text.count("yes*") + text.count("no*") == 2
