"""Figures: the paper's Fig. 2 (enhancement factors) and a scenario's profiles and runout.

matplotlib is an optional extra (``pip install 'granudisp[plot]'``) and is imported only here,
inside the functions that draw, through its object-oriented API on the Agg canvas (no pyplot,
no global backend state). The image format follows the file's extension: ``.png``, ``.svg`` or
``.pdf``. A PNG has ``figure size x dpi`` pixels exactly (:data:`ENHANCEMENT_SIZE`,
:data:`SCENARIO_SIZE`, :data:`RTD_SIZE`, in inches); an SVG or PDF has the figure size in points
(72 per inch).

The runout panel draws the computed distribution c̄(x, t_adv)
(:func:`runout_distribution`, from :mod:`granudisp.physics.distribution`: bounded by the bed
and surface travel, two humps where they exist), the tracked particles over it when asked, and
Taylor's Gaussian dashed for comparison (labelled "not valid here" outside the Taylor and
marginal regimes or where its σ exceeds what the flow can reach). ``--rtd`` draws the
residence-time curve E(t), F(t) at the runout station (:func:`residence_curve`). The curves
come from helpers the tests check without drawing, and the drawn artists carry a ``gid``
(:data:`COMPUTED_GID`, ...) so the tests can read back what was plotted.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from .defaults import DPI as DEFAULT_DPI, PLOT_SEED
from .physics.dispersion import enhancement_constant, enhancement_savage_dai
from .physics.spreading import largest_spread

#: Figure sizes in inches (width, height).
ENHANCEMENT_SIZE = (6.4, 4.4)
SCENARIO_SIZE = (12.0, 4.4)
FORMATS = {".png": "png", ".svg": "svg", ".pdf": "pdf"}
MISSING_MATPLOTLIB = "plotting needs matplotlib, which is not installed (pip install 'granudisp[plot]')"


class PlotError(ValueError):
    """A figure that cannot be made (matplotlib missing, unknown format, unwritable file); one line."""


def image_format(path) -> str:
    """``png``, ``svg`` or ``pdf`` from the file name; raises :class:`PlotError` otherwise (an
    empty path or one ending in ``/`` too: :func:`granudisp.safeio.check_target`)."""
    from .safeio import OutputError, check_target

    try:
        check_target(path)
    except OutputError as error:
        raise PlotError(str(error)) from None
    suffix = Path(path).suffix.lower()
    if suffix not in FORMATS:
        raise PlotError(f"{path}: cannot tell the image format from {suffix or 'no extension'!r} "
                        "(expected a file name ending in .png, .svg or .pdf)")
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
    """Write ``figure`` to ``path`` in the format of its extension, at exactly its size, whole or
    not at all (:func:`granudisp.safeio.open_output`: a temporary file renamed over the target,
    so a failure or an interruption leaves the previous image intact)."""
    from .safeio import OutputError, open_output

    path = Path(path)
    fmt = image_format(path)
    try:
        with open_output(path, "wb") as handle:
            figure.savefig(handle, format=fmt, dpi=dpi)
    except OutputError as error:
        raise PlotError(str(error)) from None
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
    """Draw :func:`enhancement_figure` to ``path`` (.png, .svg or .pdf)."""
    image_format(path)
    require_matplotlib()
    return save(enhancement_figure(dpi), path, dpi)


# --------------------------------------------------------------------------- scenario figure
def _value(x) -> float:
    return np.nan if x is None else float(x)


def depth_profiles(scene, result, n: int = 401) -> dict:
    """v(z) and D(z) across the layer, SI units: ``{"z_v", "v", "z_D", "D"}``.

    Power family: paper Eq. (16) with the result's depth and mean speed, and ``D = D_c + beta
    |dv/dz|`` of the scene's model, at least the floor where one is given (nan where D is
    infinite, at the surface of a convex profile with D ∝ γ̇). Table: the measured points; an
    affine model's D is piecewise constant there (the table is piecewise linear), drawn as steps.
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
    if scene.D_floor:  # Savage–Dai with a floor: D = max(chi d^2 |dv/dz|, floor)
        D = np.maximum(D, scene.D_floor)
    D = np.where(np.isfinite(D), D, np.nan)
    return {"z_v": z, "v": power_velocity(z, h, v_mean, alpha), "z_D": z, "D": D}


def gaussian(x, centre, sigma):
    """Normal density [1/m] of a unit release, the Taylor solution (paper Eq. 14) at one time."""
    from scipy import stats

    return stats.norm.pdf(x, loc=centre, scale=sigma)


def runout_concentration(result, n: int = 601):
    """Taylor's long-time answer at the runout, for comparison: a Gaussian about ``x = length``
    with ``sigma = sqrt(2 D_eff t_adv)`` (paper Eq. 14), over ``length ± 4 sigma``. Returns
    ``(x [m], c [1/m])`` per unit released amount, or None without a finite width."""
    sigma, length = result.sigma_runout, result.length
    if sigma is None or length is None or not math.isfinite(sigma) or sigma <= 0:
        return None
    x = np.linspace(length - 4.0 * sigma, length + 4.0 * sigma, n)
    return x, gaussian(x, length, sigma)


#: CDF tolerance of the plotted distribution. The density is the derivative of the Fourier
#: series, so its truncation ripples near sharp fronts are far larger than the CDF's: measured
#: on the Bagnold chute (Pe = 4000, t_adv/t_mix = 0.16-1), tolerance 1e-4 leaves ripples of
#: 0.3-0.5 % of the peak (and spurious humps), 1e-6 leaves them below 1e-5 of the peak.
PLOT_TOL = 1e-6
#: The plotted range: between these fractions of the mass, widened by PLOT_MARGIN of its width.
PLOT_MASS, PLOT_MARGIN = 1e-4, 0.08
#: Above this estimated CDF error the runout panel says how good the computed curve is (a
#: thousandth of the mass is about a line width on the panel).
PLOT_WARN_ERROR = 1e-3


@dataclass(frozen=True)
class RunoutDistribution:
    """The computed depth-averaged concentration c̄(x, t_adv) of the scene's release, lab frame,
    x measured from the release point [m], c per unit released amount [1/m].

    ``x_bed``, ``x_surface`` how far the bed and the surface speeds carry a tracer in t_adv
    (with axial diffusion the tracer stays within a few sqrt(2 D t) of them); ``x_p05 .. x_p95``
    its 5/50/95 % positions; ``sigma`` its standard deviation; ``method`` and ``error`` as
    :class:`~granudisp.physics.distribution.Distribution` reports them.
    """

    x: np.ndarray
    c: np.ndarray
    x_bed: float
    x_surface: float
    x_p05: float
    x_p50: float
    x_p95: float
    x_mean: float
    sigma: float
    view: tuple
    method: str
    error: float

    @property
    def reach(self) -> float:
        """``(v_surface - v_bed) t_adv`` [m]: how far apart the fastest and slowest tracer can be."""
        return self.x_surface - self.x_bed


def runout_distribution(scene, result, points: int = 1024, tol: float = PLOT_TOL) -> RunoutDistribution:
    """c̄(x, t_adv) of ``scene`` at its runout from
    :func:`~granudisp.physics.distribution.concentration` (``x = ℓ + h X``, ``c = density/h``).
    Raises ValueError (no runout length, or the physics cannot compute it) or LinAlgError."""
    from .physics.distribution import concentration
    from .transverse import check_carried, scene_layer

    layer, Pe, tau, X_L = scene_layer(scene, result)
    found = concentration(layer, Pe, tau, points=points, tol=tol)
    check_carried(result, found)
    h, length = result.h, result.length
    x05, x50, x95, lo, hi = length + h * found.quantile([0.05, 0.5, 0.95, PLOT_MASS, 1.0 - PLOT_MASS])
    margin = PLOT_MARGIN * (hi - lo)
    return RunoutDistribution(x=length + h * found.X, c=found.density / h, x_bed=length * (1.0 + layer.w_min),
                              x_surface=length * (1.0 + layer.w_max), x_p05=float(x05), x_p50=float(x50),
                              x_p95=float(x95), x_mean=float(length + h * found.mean),
                              sigma=float(h * math.sqrt(max(found.variance, 0.0))),
                              view=(float(lo - margin), float(hi + margin)), method=found.method,
                              error=float(found.error))


def taylor_applies(result, curve: RunoutDistribution | None) -> bool:
    """Whether Taylor's Gaussian is a fair comparison: the Taylor or marginal regime, and its σ
    no larger than what the flow can reach (beyond that it puts tracer where none can be; see
    :func:`granudisp.pipeline.largest_spread`)."""
    if result.regime not in ("taylor", "marginal") or result.sigma_runout is None:
        return False
    return curve is None or not taylor_impossible(result, curve)


def taylor_impossible(result, curve: RunoutDistribution) -> bool:
    """Taylor's σ above the largest spread the flow allows
    (:func:`granudisp.physics.spreading.largest_spread`)."""
    return result.sigma_runout > float(largest_spread(curve.reach, result.D_mean, result.t_advection))


@dataclass(frozen=True)
class Overlay:
    """A curve drawn over the computed distribution in the runout panel."""

    label: str
    x: np.ndarray  # [m]; for a histogram, the bin edges
    c: np.ndarray  # [1/m]; for a histogram, the density in each bin
    style: str = "--"
    histogram: bool = False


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


def _head(result, uncertain: bool) -> str:
    shape = "measured profile" if result.alpha is None else f"{result.profile}, α = {result.alpha:g}"
    name = result.scenario.replace("$", r"\$")  # a user's $ must not start mathtext
    return f"{name} ({shape}, {result.diffusivity})" + ("; ranges at their medians" if uncertain else "")


#: Taylor's width is named beside σ(t_adv) in the headline when the two differ by more than this.
TAYLOR_DIFFERS = 0.01


def headline_sigma(result, curve: RunoutDistribution | None):
    """The spread at the runout the headline states: σ(t_adv) from the moments, else the computed
    distribution's, else None."""
    sigma = result.sigma_moments
    if sigma is not None and math.isfinite(sigma):
        return sigma
    return None if curve is None else curve.sigma


def _title(scene, result, uncertain: bool, curve: RunoutDistribution | None = None) -> str:
    parts = [rf"$\mathcal{{D}}$ = {_readable(result.D_eff, 'm^2/s')}", f"Pe = {result.Pe:.4g}"]
    if result.sigma_runout is not None:
        sigma = headline_sigma(result, curve)
        taylor = result.sigma_runout
        if sigma is None:
            parts.append(rf"Taylor's $\sigma$ at the runout = {_readable(taylor, 'm')}")
        else:
            parts.append(rf"$\sigma(t_{{adv}})$ = {_readable(sigma, 'm')}")
            if not math.isfinite(taylor) or sigma == 0.0 or abs(taylor / sigma - 1.0) > TAYLOR_DIFFERS:
                impossible = curve is not None and taylor_impossible(result, curve)
                verdict = ", impossible here" if impossible else ("" if taylor_applies(result, curve)
                                                                 else ", not valid here")
                parts.append(rf"(Taylor $\sqrt{{2\mathcal{{D}}t}}$ = {_readable(taylor, 'm')}{verdict})")
        mixing_ratio = result.mixing_ratio  # the regime follows t_adv/t_mix where a mixing time exists
        if mixing_ratio is not None and math.isfinite(mixing_ratio):
            parts.append(rf"$t_{{adv}}/t_{{mix}}$ = {mixing_ratio:.3g} ({result.regime})")
        else:
            parts.append(rf"$t_{{adv}}/t_{{diff}}$ = {result.time_ratio:.3g} ({result.regime})")
    return _head(result, uncertain) + "\n" + ",  ".join(parts)


def scenario_figure(scene, result, dpi: int = DEFAULT_DPI, uncertain: bool = False, extra_overlays=(),
                    curve: RunoutDistribution | None = None, curve_problem: str = ""):
    """v(z), D(z) and the concentration along the flow at the runout (``curve``, from
    :func:`runout_distribution`; ``curve_problem`` says why it is missing), numbers in the title."""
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

    _runout_panel(ax_c, scene, result, curve, curve_problem, list(extra_overlays))
    figure.suptitle(_title(scene, result, uncertain, curve), fontsize=9)
    return figure


#: gid of the artists the tests look up (matplotlib keeps it on the artist).
COMPUTED_GID, TAYLOR_GID, PARTICLES_GID, BOUNDS_GID, QUANTILES_GID = (
    "computed", "taylor", "particles", "flow-bounds", "quantiles")


def _runout_panel(ax, scene, result, curve, curve_problem="", extra_overlays=()):
    ax.set_title("depth-averaged concentration at the runout", fontsize=9)
    if curve is None:
        why = curve_problem or "no runout length (flow.length) in the scenario"
        ax.text(0.5, 0.5, f"no distribution: {why}".replace("𝒟", r"$\mathcal{D}$"), ha="center", va="center",
                transform=ax.transAxes, fontsize=9, wrap=True)
        ax.set_xticks([])
        ax.set_yticks([])
        return
    overlays = list(extra_overlays)
    lo, hi = curve.view
    for overlay in overlays:  # the histogram may reach further than 1e-4 of the mass
        lo, hi = min(lo, float(overlay.x[0])), max(hi, float(overlay.x[-1]))
    x_name, x_factor = _axis_unit([lo, hi], "m")
    ax.plot(curve.x / x_factor, curve.c * x_factor, "k-", lw=1.6, gid=COMPUTED_GID,
            label=rf"computed $\bar c(x, t_{{adv}})$: $\sigma$ = {_readable(curve.sigma, 'm')}")
    peaks = [float(np.max(curve.c))]
    for overlay in overlays:
        if overlay.histogram:
            ax.stairs(overlay.c * x_factor, overlay.x / x_factor, color="tab:orange", alpha=0.85, lw=1.2,
                      label=overlay.label, gid=PARTICLES_GID, zorder=3)  # over the computed curve
        else:
            ax.plot(overlay.x / x_factor, overlay.c * x_factor, overlay.style, lw=1.4, label=overlay.label)
        peaks.append(float(np.max(overlay.c)))
    taylor = runout_concentration(result)
    if taylor is not None:
        valid = taylor_applies(result, curve)
        label = (rf"Taylor's Gaussian, $\sigma = \sqrt{{2\mathcal{{D}}t}}$ = {_readable(result.sigma_runout, 'm')}"
                 + ("" if valid else " (not valid here)"))
        ax.plot(taylor[0] / x_factor, taylor[1] * x_factor, "--", color="tab:blue" if valid else "0.55", lw=1.2,
                label=label, gid=TAYLOR_GID)
        if valid:
            peaks.append(float(np.max(taylor[1])))
    for edge, name in ((curve.x_bed, "bed"), (curve.x_surface, "surface")):
        if lo <= edge <= hi:
            ax.axvline(edge / x_factor, color="firebrick", ls=":", lw=1, gid=BOUNDS_GID,
                       label="travel of the bed and the surface" if name == "bed" else None)
    ax.vlines([curve.x_p05 / x_factor, curve.x_p50 / x_factor, curve.x_p95 / x_factor], 0,
              0.12 * max(peaks) * x_factor, colors="k", lw=1.2, gid=QUANTILES_GID, label="5 / 50 / 95 % of the tracer")
    ax.set_xlim(lo / x_factor, hi / x_factor)
    ax.set_xlabel(f"distance from the release along the flow x [{x_name}]")
    ax.set_ylabel(f"concentration per unit release [1/{x_name}]")
    ax.set_ylim(0, 1.6 * max(peaks) * x_factor)  # room above the peak for the legend and the regime note
    notes = {"pre-asymptotic": "pre-asymptotic: not yet mixed across the depth",
             "marginal": "marginal: partly mixed across the depth"}
    title = notes.get(result.regime)
    if curve.error > PLOT_WARN_ERROR:
        title = (title + "\n" if title else "") + f"computed curve good to about {curve.error:.1g} of the mass"
    legend = ax.legend(frameon=False, loc="upper right", fontsize=7, title=title, title_fontsize=7)
    legend.get_title().set_color("firebrick")


# --------------------------------------------------------------------------- residence time
RTD_SIZE = (7.2, 4.4)
#: gids of the residence-time figure's artists.
E_GID, F_GID, RTD_MARKS_GID = "E", "F", "rtd-marks"


@dataclass(frozen=True)
class ResidenceCurve:
    """The residence-time curve at the runout station in SI units: ``t`` [s], ``E`` [1/s], ``F``;
    ``mean``, ``sd``, ``p05``, ``p50``, ``p95`` [s]; ``bodenstein``, ``tanks``; ``error`` of F."""

    t: np.ndarray
    E: np.ndarray
    F: np.ndarray
    mean: float
    sd: float
    p05: float
    p50: float
    p95: float
    bodenstein: float
    tanks: float
    error: float


def residence_curve(scene, result, points: int = 400) -> ResidenceCurve:
    """The net tracer flux through the runout station x = ℓ over time, normalised to unit area
    (:func:`~granudisp.physics.distribution.residence_time`; times ``t = tau h^2/D0``). Raises
    ValueError without a runout length or where the tracer never passes the station."""
    from .transverse import residence_curve as scene_residence_curve

    t, E, F, rtd = scene_residence_curve(scene, result, points)
    scale = result.h**2 / result.D0
    return ResidenceCurve(t=t, E=E, F=F, mean=rtd.mean * scale, sd=rtd.sd * scale,
                          p05=rtd.p05 * scale, p50=rtd.p50 * scale, p95=rtd.p95 * scale,
                          bodenstein=rtd.bodenstein, tanks=rtd.tanks, error=rtd.error)


def rtd_figure(scene, result, curve: ResidenceCurve, dpi: int = DEFAULT_DPI, uncertain: bool = False):
    """E(t) at the runout station (solid, left axis) and F(t) (dashed, right axis), the mean
    arrival time and the 5/50/95 % times marked, the summary in the title."""
    figure = _new_figure(RTD_SIZE, dpi)
    ax = figure.add_subplot()
    t_name, t_factor = _axis_unit([curve.p95], "s")
    ax.plot(curve.t / t_factor, curve.E * t_factor, "k-", lw=1.6, gid=E_GID, label="E(t): flux through x = ℓ")
    ax.set_xlabel(f"time since the release t [{t_name}]")
    ax.set_ylabel(f"E(t) [1/{t_name}]")
    ax.set_ylim(bottom=0)
    top = float(np.max(curve.E)) * t_factor
    ax.axvline(curve.mean / t_factor, color="tab:blue", lw=1.2, label=f"mean {_readable(curve.mean, 's')}")
    ax.vlines([curve.p05 / t_factor, curve.p50 / t_factor, curve.p95 / t_factor], 0, 1.05 * top, colors="0.35",
              linestyles=":", lw=1.2, gid=RTD_MARKS_GID, label="5 / 50 / 95 % passed")
    ax.axvline(result.t_advection / t_factor, color="0.6", ls="--", lw=0.8, label=r"$t_{adv} = \ell/\bar v$")
    twin = ax.twinx()
    twin.plot(curve.t / t_factor, curve.F, "--", color="tab:orange", lw=1.2, gid=F_GID, label="F(t) (right axis)")
    twin.set_ylim(0, 1.05)
    twin.set_ylabel("F(t): fraction passed")
    handles = ax.get_legend_handles_labels()
    more = twin.get_legend_handles_labels()
    ax.legend(handles[0] + more[0], handles[1] + more[1], frameon=False, loc="center right", fontsize=8)
    parts = [f"t̄ = {_readable(curve.mean, 's')}", f"sd {_readable(curve.sd, 's')}",
             f"5/50/95 %: {', '.join(_readable(v, 's') for v in (curve.p05, curve.p50, curve.p95))}",
             f"tanks {curve.tanks:.3g}"]
    if math.isfinite(curve.bodenstein):
        parts.append(f"Bo = {curve.bodenstein:.3g}")
    figure.suptitle(_head(result, uncertain) + f"\nresidence time at the runout station ℓ = "
                    f"{_readable(result.length, 'm')} (net tracer flux, unit area)\n" + ",  ".join(parts), fontsize=9)
    return figure


def plot_scenario(source, path, dpi: int = DEFAULT_DPI, method: str = "auto", particles: int | None = None,
                  seed: int = PLOT_SEED, notes: list | None = None, rtd: bool = False, points: int = 400) -> Path:
    """Load the scenario file ``source`` (ranges at their medians), estimate it and draw
    :func:`scenario_figure` (or, with ``rtd``, :func:`rtd_figure` from ``points`` times) to
    ``path``; with ``particles``, overlay that many tracked tracers (a note is appended to
    ``notes`` where they cannot be tracked or a curve cannot be computed). Raises ScenarioError,
    EstimateError or PlotError."""
    from .pipeline import estimate
    from .scenario import load_uncertain_scenario

    image_format(path)
    require_matplotlib()
    uncertain = load_uncertain_scenario(source)
    scene = uncertain.at_median()
    result = estimate(scene, method=method)
    if rtd:
        try:
            curve = residence_curve(scene, result, points)
        except (ValueError, ArithmeticError, np.linalg.LinAlgError) as error:
            raise PlotError(f"{source}: no residence-time curve: {error}") from None
        return save(rtd_figure(scene, result, curve, dpi, uncertain=bool(uncertain.ranges)), path, dpi)
    extra = []
    if particles:
        overlay, reason = particle_overlay(scene, result, particles, seed)
        if overlay is None:
            if notes is not None:
                notes.append(f"no particle overlay: {reason}")
        else:
            extra.append(overlay)
    curve, problem = None, ""
    try:
        curve = runout_distribution(scene, result)
    except (ValueError, ArithmeticError, np.linalg.LinAlgError) as error:
        problem = str(error)
        if notes is not None and result.length is not None:
            notes.append(f"no computed distribution: {problem}")
    return save(scenario_figure(scene, result, dpi, uncertain=bool(uncertain.ranges), extra_overlays=extra,
                                curve=curve, curve_problem=problem), path, dpi)
