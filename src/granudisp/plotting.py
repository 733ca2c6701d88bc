"""Figures: the paper's Fig. 2 (enhancement factors) and a scenario's profiles and runout.

matplotlib is an optional extra (``pip install 'granudisp[plot]'``) and is imported only here,
inside the functions that draw, through its object-oriented API on the Agg canvas (no pyplot,
no global backend state). The image format follows the file's extension: ``.png`` or ``.svg``.
A PNG has ``figure size x dpi`` pixels exactly (:data:`ENHANCEMENT_SIZE`,
:data:`SCENARIO_SIZE`, in inches); an SVG has the figure size in points (72 per inch).

The curves themselves come from pure-numpy helpers (:func:`enhancement_curves`,
:func:`depth_profiles`, :func:`runout_concentration`), which the tests check without drawing.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from .defaults import DPI as DEFAULT_DPI, PLOT_SEED
from .physics.dispersion import enhancement_constant, enhancement_savage_dai

#: Figure sizes in inches (width, height).
ENHANCEMENT_SIZE = (6.4, 4.4)
SCENARIO_SIZE = (12.0, 4.4)
FORMATS = {".png": "png", ".svg": "svg"}
MISSING_MATPLOTLIB = "plotting needs matplotlib, which is not installed (pip install 'granudisp[plot]')"


class PlotError(ValueError):
    """A figure that cannot be made (matplotlib missing, unknown format, unwritable file); one line."""


def image_format(path) -> str:
    """``png`` or ``svg`` from the file name; raises :class:`PlotError` otherwise."""
    suffix = Path(path).suffix.lower()
    if suffix not in FORMATS:
        raise PlotError(f"{path}: cannot tell the image format from {suffix or 'no extension'!r} "
                        "(expected a file name ending in .png or .svg)")
    return FORMATS[suffix]


def require_matplotlib() -> None:
    """Raise :class:`PlotError` naming the extra to install when matplotlib is missing."""
    try:
        import matplotlib  # noqa: F401
    except ImportError:
        raise PlotError(MISSING_MATPLOTLIB) from None


def _new_figure(size, dpi):
    require_matplotlib()
    from matplotlib.backends.backend_agg import FigureCanvasAgg
    from matplotlib.figure import Figure

    figure = Figure(figsize=size, dpi=dpi, layout="constrained")
    FigureCanvasAgg(figure)
    return figure


def save(figure, path, dpi: int = DEFAULT_DPI) -> Path:
    """Write ``figure`` to ``path`` in the format of its extension, at exactly its size."""
    path = Path(path)
    fmt = image_format(path)
    try:
        figure.savefig(path, format=fmt, dpi=dpi)
    except OSError as error:
        raise PlotError(f"{path}: cannot be written ({error.strerror or error})") from None
    return path


# ----------------------------------------------------------------------- Fig. 2 (enhancement)
def enhancement_curves(alpha_max: float = 3.99, n: int = 800):
    """``alpha`` from 0 to ``alpha_max`` and f for D ∝ |dv/dz| and constant D (paper Eq. 17)."""
    alpha = np.linspace(0.0, alpha_max, n)
    return alpha, enhancement_savage_dai(alpha), enhancement_constant(alpha)


def enhancement_figure(dpi: int = DEFAULT_DPI):
    """The paper's Fig. 2: f(alpha), solid for D ∝ γ̇, dashed for constant D, dotted guides at
    alpha = 1 (plane Couette) and 3/2 (Bagnold)."""
    figure = _new_figure(ENHANCEMENT_SIZE, dpi)
    ax = figure.add_subplot()
    alpha, f_sd, f_const = enhancement_curves()
    ax.plot(alpha, f_sd, "k-", lw=1.8, label=r"$D \propto \dot\gamma$ (Savage–Dai)")
    ax.plot(alpha, f_const, "k--", lw=1.8, label=r"$D$ = const.")
    top = 0.2
    for guide, name in ((1.0, "Couette"), (1.5, "Bagnold")):
        ax.axvline(guide, color="0.35", ls=":", lw=1.2)
        ax.text(guide, top * 0.97, f" {name}", rotation=90, va="top", ha="right", fontsize=8, color="0.3")
    exit_alpha = (math.sqrt(1.0 + 256.0 * top**2) - 1.0) / (4.0 * top)  # f_SD(exit_alpha) = top
    ax.annotate(r"$f \to \infty$ as $\alpha \to 4$", xy=(exit_alpha, top), xytext=(3.05, 0.15), fontsize=9,
                arrowprops={"arrowstyle": "->", "color": "0.3"})
    ax.set_xlim(0.0, 4.0)
    ax.set_ylim(0.0, top)
    ax.set_xlabel(r"shear profile exponent $\alpha$,  $v \propto 1 - (1 - z/h)^{\alpha}$")
    ax.set_ylabel(r"enhancement factor $f$,  $\mathcal{D} = \bar D\,(1 + f\,Pe^2)$")
    ax.set_title("Enhancement factors (Christov & Stone 2014, Eq. 17, Fig. 2)", fontsize=10)
    ax.legend(loc="center right", frameon=False)
    return figure


def plot_enhancement(path, dpi: int = DEFAULT_DPI) -> Path:
    """Draw :func:`enhancement_figure` to ``path`` (.png or .svg)."""
    image_format(path)
    require_matplotlib()
    return save(enhancement_figure(dpi), path, dpi)


# --------------------------------------------------------------------------- scenario figure
def _value(x) -> float:
    return np.nan if x is None else float(x)


def depth_profiles(scene, result, n: int = 401) -> dict:
    """v(z) and D(z) across the layer, SI units: ``{"z_v", "v", "z_D", "D"}``.

    Power family: paper Eq. (16) with the result's depth and mean speed, and ``D = D_c + beta
    |dv/dz|`` of the scene's model (nan where D is infinite, at the surface of a convex
    profile with D ∝ γ̇). Table: the measured points; an affine model's D is piecewise
    constant there (the table is piecewise linear), drawn as steps.
    """
    from .physics.diffusivity import MODELS
    from .physics.profiles import power_velocity

    model = MODELS[scene.diffusivity]
    coefficients = scene.model_parameters()
    table = scene.table
    if table is not None:
        if scene.diffusivity == "table":
            return {"z_v": table.z, "v": table.v, "z_D": table.z, "D": table.D}
        D_c, beta = model.affine_coefficients(coefficients)
        D_intervals = D_c + beta * table.shear_rate
        return {"z_v": table.z, "v": table.v, "z_D": np.repeat(table.z, 2)[1:-1], "D": np.repeat(D_intervals, 2)}
    h, v_mean, alpha = result.h, result.v_mean, result.alpha
    s = np.linspace(1.0, 0.0, n)
    z = h * (1.0 - s)
    with np.errstate(divide="ignore"):
        shear = (1.0 + alpha) * v_mean / h * s ** (alpha - 1.0)
    D_c, beta = model.affine_coefficients(coefficients)
    with np.errstate(invalid="ignore"):
        D = D_c + beta * shear
    D = np.where(np.isfinite(D), D, np.nan)
    return {"z_v": z, "v": power_velocity(z, h, v_mean, alpha), "z_D": z, "D": D}


def gaussian(x, centre, sigma):
    """Normal density [1/m] of a unit release, the Taylor solution (paper Eq. 14) at one time."""
    from scipy import stats

    return stats.norm.pdf(x, loc=centre, scale=sigma)


def runout_concentration(result, n: int = 601):
    """The depth-averaged concentration along the flow at the runout, from 𝒟: a Gaussian about
    ``x = length`` with ``sigma = sqrt(2 D_eff t_adv)``, over ``length ± 4 sigma``. Returns
    ``(x [m], c [1/m])`` per unit released amount, or None without a finite width."""
    sigma, length = result.sigma_runout, result.length
    if sigma is None or length is None or not math.isfinite(sigma) or sigma <= 0:
        return None
    x = np.linspace(length - 4.0 * sigma, length + 4.0 * sigma, n)
    return x, gaussian(x, length, sigma)


@dataclass(frozen=True)
class Overlay:
    """A curve drawn over the Taylor Gaussian in the runout panel."""

    label: str
    x: np.ndarray  # [m]; for a histogram, the bin edges
    c: np.ndarray  # [1/m]; for a histogram, the density in each bin
    style: str = "--"
    histogram: bool = False


#: Below this |skewness| the three-moment curve is drawn as the Gaussian it tends to.
GAUSSIAN_SKEWNESS = 1e-3


def three_moment_density(x, mean, sigma, skewness):
    """The Pearson type III (shifted gamma) density with the given mean, standard deviation
    and skewness [1/m]: the simplest unimodal curve with exactly the first three moments of
    the depth-averaged concentration (``scipy.stats.pearson3``: a gamma of shape ``4/skewness^2``,
    scaled and shifted); zero outside its support; the Gaussian when ``|skewness| < GAUSSIAN_SKEWNESS``.
    It shows the asymmetry the moments imply; it is not the exact concentration profile.
    """
    from scipy import stats

    x = np.asarray(x, dtype=float)
    if abs(skewness) < GAUSSIAN_SKEWNESS:
        return gaussian(x, mean, sigma)
    return stats.pearson3.pdf(x, skewness, loc=mean, scale=sigma)


def finite_time_overlays(scene, result) -> list[Overlay]:
    """Curves beyond Taylor's limit, where the engine provides them.

    Finite-time moments (Aris): when the result carries ``sigma_moments`` (the exact σ at the
    runout from the moment equations), the curve with that σ and, when the result carries it,
    its ``skewness`` (:func:`three_moment_density`), centred on the runout shifted by
    ``mean_shift_moments`` when given (a release that is not uniform over the depth drifts
    ahead of or behind the mean speed; for a uniform release the shift is zero).

    Particle tracking is not drawn: ``granudisp verify`` runs it (seconds to tens of seconds),
    too slow for a plot command; its σ is printed beside the moments' by that command.
    """
    overlays = []
    sigma = result.sigma_moments
    if sigma is None or not math.isfinite(sigma) or sigma <= 0 or result.length is None:
        return overlays
    shift = result.mean_shift_moments
    centre = result.length + (shift if shift is not None and math.isfinite(shift) else 0.0)
    skewness = result.skewness
    label = rf"finite-time moments (3-moment curve): $\sigma$ = {_readable(sigma, 'm')}"
    if skewness is not None and math.isfinite(skewness):
        label += f", skewness {skewness:.2g}"
    else:
        skewness = 0.0
    x = np.linspace(centre - 4.0 * sigma, centre + 4.0 * sigma, 801)
    overlays.append(Overlay(label, x, three_moment_density(x, centre, sigma, skewness), "--"))
    return overlays


#: Steps over the advection time for the tracers: at least this many, and dtau <= 0.05 (in units
#: of h^2/D0) where that needs at most PARTICLE_MAX_STEPS. Measured on the landslide (Taylor
#: regime, tau = 20, 2e4 tracers): 200, 500 and 2000 steps all give sigma within its 95 % interval
#: of the Taylor value; the chute (tau = 0.025) is resolved far finer than its mixing.
PARTICLE_MIN_STEPS, PARTICLE_MAX_STEPS, PARTICLE_MAX_DTAU = 400, 2000, 0.05


def tracer_model(scene, result):
    """The :class:`granudisp.physics.particles.TracerModel` of a scene and its diffusivity scale
    D0 (:func:`granudisp.transverse.tracer_model`), or ``(None, reason)`` where the tracker
    cannot run it."""
    from .transverse import TracerUnsupported, tracer_model as model_of

    try:
        model, _ = model_of(scene, result)
    except (TracerUnsupported, ValueError) as error:
        return None, str(error)
    return model, result.D0


def particle_overlay(scene, result, n_particles: int, seed: int = PLOT_SEED) -> tuple[Overlay | None, str]:
    """Track ``n_particles`` tracers (physics/particles.py) from the scene's release
    (``release_z``: uniform over the depth when absent) to the runout and return their histogram
    along the flow, with the measured σ and its 95 % interval in the label; ``(None, reason)``
    where that is not possible."""
    from .physics import particles
    from .transverse import release_s

    if result.length is None or result.t_advection is None:
        return None, "no runout length"
    model, D0 = tracer_model(scene, result)
    if model is None:
        return None, D0
    h = result.h
    tau = result.t_advection * D0 / h**2
    steps = int(min(PARTICLE_MAX_STEPS, max(PARTICLE_MIN_STEPS, math.ceil(tau / PARTICLE_MAX_DTAU))))
    X, _ = particles.track(model, result.Pe, int(n_particles), [tau], tau / steps, seed,
                           release_s=release_s(scene.release_z, h))
    x = result.length + h * X[:, 0]
    sigma, _ = particles.spread(X[:, 0])
    density, edges = np.histogram(x, bins=min(80, max(10, int(round(math.sqrt(n_particles) / 2)))), density=True)
    half = 0.5 * (sigma.high - sigma.low) * h
    label = (rf"particle tracking ({n_particles} tracers): $\sigma$ = {_readable(sigma.value * h, 'm')}"
             f" ± {_readable(half, 'm')}")
    return Overlay(label, edges, density, "-", histogram=True), ""


def _readable(value, unit):
    from .report import readable

    return readable(value, unit)


def _axis_unit(values, si_unit: str):
    """(name, factor) of the display unit that keeps the largest |value| near 1-1000."""
    from .report import DISPLAY_UNITS

    finite = np.abs(np.asarray(values, dtype=float))
    finite = finite[np.isfinite(finite)]
    largest = float(finite.max()) if finite.size else 1.0
    choices = DISPLAY_UNITS[si_unit]
    for name, factor in choices:
        if largest >= factor:
            return name, factor
    return choices[-1]


def _title(scene, result, uncertain: bool) -> str:
    parts = [rf"$\mathcal{{D}}$ = {_readable(result.D_eff, 'm^2/s')}", f"Pe = {result.Pe:.4g}"]
    if result.sigma_runout is not None:
        parts.append(rf"$\sigma$ at the runout = {_readable(result.sigma_runout, 'm')}")
        mixing_ratio = result.mixing_ratio  # the regime follows t_adv/t_mix where a mixing time exists
        if mixing_ratio is not None and math.isfinite(mixing_ratio):
            parts.append(rf"$t_{{adv}}/t_{{mix}}$ = {mixing_ratio:.3g} ({result.regime})")
        else:
            parts.append(rf"$t_{{adv}}/t_{{diff}}$ = {result.time_ratio:.3g} ({result.regime})")
    shape = "measured profile" if result.alpha is None else f"{result.profile}, α = {result.alpha:g}"
    name = result.scenario.replace("$", r"\$")  # a user's $ must not start mathtext
    head = f"{name} ({shape}, {result.diffusivity})" + ("; ranges at their medians" if uncertain else "")
    return head + "\n" + ",  ".join(parts)


def scenario_figure(scene, result, dpi: int = DEFAULT_DPI, uncertain: bool = False, extra_overlays=()):
    """v(z), D(z) and the concentration along the flow at the runout, numbers in the title."""
    figure = _new_figure(SCENARIO_SIZE, dpi)
    ax_v, ax_D, ax_c = figure.subplots(1, 3, gridspec_kw={"width_ratios": [1, 1, 1.6]})
    profiles = depth_profiles(scene, result)
    z_name, z_factor = _axis_unit([result.h], "m")

    v_name, v_factor = _axis_unit(profiles["v"], "m/s")
    ax_v.plot(profiles["v"] / v_factor, profiles["z_v"] / z_factor, "k-", lw=1.6,
              marker="o" if scene.table is not None else None, ms=3)
    ax_v.axvline(result.v_mean / v_factor, color="0.5", ls="--", lw=1, label=r"$\bar v$")
    ax_v.set_xlabel(f"speed v [{v_name}]")
    ax_v.set_ylabel(f"height above the bed z [{z_name}]")
    ax_v.set_ylim(0, result.h / z_factor)
    ax_v.set_xlim(left=0)
    ax_v.legend(frameon=False, loc="upper left")
    ax_v.set_title("velocity profile", fontsize=9)

    D_name, D_factor = _axis_unit(profiles["D"], "m^2/s")
    ax_D.plot(profiles["D"] / D_factor, profiles["z_D"] / z_factor, "k-", lw=1.6)
    ax_D.axvline(result.D_mean / D_factor, color="0.5", ls="--", lw=1, label=r"$\bar D$")
    ax_D.set_xlabel(f"diffusivity D [{D_name}]")
    ax_D.set_ylim(0, result.h / z_factor)
    ax_D.set_xlim(left=0)
    ax_D.legend(frameon=False, loc="upper right")
    ax_D.set_title(f"tracer diffusivity ({result.diffusivity})", fontsize=9)

    _runout_panel(ax_c, scene, result, list(extra_overlays))
    figure.suptitle(_title(scene, result, uncertain), fontsize=9)
    return figure


def _runout_panel(ax, scene, result, extra_overlays=()):
    ax.set_title("depth-averaged concentration at the runout", fontsize=9)
    curve = runout_concentration(result)
    if curve is None:
        why = ("no runout length (flow.length) in the scenario" if result.length is None
               else "𝒟 is infinite (D ∝ γ̇ with α ≥ 4): no Taylor spreading")
        ax.text(0.5, 0.5, why.replace("𝒟", r"$\mathcal{D}$"), ha="center", va="center", transform=ax.transAxes,
                fontsize=9, wrap=True)
        ax.set_xticks([])
        ax.set_yticks([])
        return
    x, c = curve
    overlays = finite_time_overlays(scene, result) + list(extra_overlays)
    x_name, x_factor = _axis_unit(np.r_[x, *(o.x for o in overlays)], "m")
    ax.plot(x / x_factor, c * x_factor, "k-", lw=1.6,
            label=rf"Taylor: Gaussian from $\mathcal{{D}}$, $\sigma = \sqrt{{2\mathcal{{D}}t}}$")
    for overlay in overlays:
        if overlay.histogram:
            ax.stairs(overlay.c * x_factor, overlay.x / x_factor, color="tab:orange", alpha=0.8, lw=1.2,
                      label=overlay.label)
        else:
            ax.plot(overlay.x / x_factor, overlay.c * x_factor, overlay.style, lw=1.4, label=overlay.label)
    ax.axvline(result.length / x_factor, color="0.5", ls=":", lw=1, label=r"runout $\ell = \bar v\,t$")
    ax.set_xlabel(f"distance along the flow x [{x_name}]")
    ax.set_ylabel(f"concentration per unit release [1/{x_name}]")
    peak = max([float(np.max(c))] + [float(np.max(o.c)) for o in overlays]) * x_factor
    ax.set_ylim(0, 1.6 * peak)  # room above the peak for the legend and the regime note
    ax.legend(frameon=False, loc="upper right", fontsize=8)
    notes = {"pre-asymptotic": ("pre-asymptotic: not yet mixed across the depth;\n"
                                "the Gaussian is only indicative", "firebrick"),
             "marginal": ("marginal: the real patch may still be skewed", "darkorange")}
    if result.regime in notes:
        text, colour = notes[result.regime]
        ax.text(0.98, 0.74, text, transform=ax.transAxes, ha="right", va="top", fontsize=8, color=colour)


def plot_scenario(source, path, dpi: int = DEFAULT_DPI, method: str = "auto", particles: int | None = None,
                  seed: int = PLOT_SEED, notes: list | None = None) -> Path:
    """Load the scenario file ``source`` (ranges at their medians), estimate it and draw
    :func:`scenario_figure` to ``path``; with ``particles``, overlay that many tracked tracers
    (a note is appended to ``notes`` where they cannot be tracked). Raises ScenarioError,
    EstimateError or PlotError."""
    from .pipeline import estimate
    from .scenario import load_uncertain_scenario

    image_format(path)
    require_matplotlib()
    uncertain = load_uncertain_scenario(source)
    scene = uncertain.at_median()
    result = estimate(scene, method=method)
    extra = []
    if particles:
        overlay, reason = particle_overlay(scene, result, particles, seed)
        if overlay is None:
            if notes is not None:
                notes.append(f"no particle overlay: {reason}")
        else:
            extra.append(overlay)
    return save(scenario_figure(scene, result, dpi, uncertain=bool(uncertain.ranges), extra_overlays=extra),
                path, dpi)
