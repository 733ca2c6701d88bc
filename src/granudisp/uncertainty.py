"""Uncertain inputs: ranges in a scenario, Monte Carlo over the vectorised engine, bands and drivers.

A numeric scenario field may be a distribution instead of a value (README, "Uncertain inputs")::

    d   = { dist = "loguniform", low = "1 cm", high = "10 cm" }
    chi = { dist = "uniform", low = 0.01, high = 0.05 }
    h   = { dist = "normal", mean = "1 m", sd = "0.2 m" }
    length = { dist = "lognormal", median = "20 km", gsd = 2 }

=============  =================  ===============================================================
dist           parameters         meaning
=============  =================  ===============================================================
uniform        low, high          every value in [low, high) equally likely
loguniform     low, high          log x uniform: each factor of ten equally likely (0 < low)
normal         mean, sd           Gaussian; its tails may leave the valid range (counted, below)
lognormal      median, gsd        ln x ~ Normal(ln median, ln gsd); gsd is the geometric standard
                                  deviation, a factor > 1: 68 % of the values lie within
                                  median/gsd .. median*gsd, 90 % within median/gsd^1.645 ..
=============  =================  ===============================================================

Parameters carry the field's unit (plain numbers for dimensionless fields such as chi, phi,
alpha); ``gsd`` is always a plain number. Inputs are sampled independently.

Samples are drawn for all ranges at once and run through :func:`granudisp.pipeline.run` as
columns (one row per sample; no Python loop over scenes). A sample that falls outside the valid
range of its field (a normal depth below zero, an incline outside the steady range of the
rheology, ...) is judged by :func:`granudisp.pipeline.row_errors` like any batch row: it is
counted, its reasons are reported, it appears as ``invalid`` in the regime shares, and the
median and 5-95 % band are taken over the valid samples only — never clipped or redrawn.

Which inputs drive the spread: Spearman's rank correlation between each uncertain input and
each output over the valid samples. It measures monotone association (1 or -1: the output
rises or falls with the input alone), which fits these power-law outputs (D_eff goes as
about v h^3/d^2 for Savage–Dai); rho^2 is close to the share of the (rank) variance that the
input explains when the inputs are independent.
"""

from __future__ import annotations

import csv
import io
import json
import math
import zlib
from dataclasses import dataclass, field, fields, replace

import numpy as np

from . import defaults
from .ranges import DISTRIBUTIONS, Distribution, RangeError, UncertainScene, parse_range  # noqa: F401

#: The reported quantities, by :class:`granudisp.pipeline.Result` field name (CSV order).
#: ``sigma_runout`` is Taylor's √(2𝒟t_adv), kept for comparison (marked where it exceeds what
#: the flow can reach); ``sigma_moments`` is the spread at the runout σ(t_adv), from the moments
#: on every sample (a uniform release on the power family: a table look-up, ~20,000 samples/s;
#: otherwise milliseconds per distinct shape and release); ``x_p05``, ``x_p95`` the 5 % and 95 %
#: positions of the tracer at t_adv, on a random subsample (:data:`POSITION_SAMPLES`).
QUANTITIES = ("D_eff", "sigma_runout", "time_ratio", "sigma_moments", "x_p05", "x_p95")
#: The quantities computed on a random subsample of the valid samples: the distribution costs
#: ~0.02-1 s a sample (more at large Pe before mixing; benchmarks/results/distribution.md).
SUBSAMPLED = ("x_p05", "x_p95")
#: Size of that subsample (:data:`granudisp.defaults.POSITION_SAMPLES`, shown by the CLI).
POSITION_SAMPLES = defaults.POSITION_SAMPLES
#: CDF tolerance of each subsampled distribution: its 5/95 % positions are then good to about
#: 1e-3 of the patch length, far inside the sampling error of the band edges from 200 samples
#: (several per cent). Measured: at Pe = 9e5 before mixing 1.8 s a sample at 1e-3, 5.6 s at 1e-4.
POSITION_TOL = 1e-3
#: A subsampled sample's positions enter the bands only where its distribution is good to this
#: (its CDF error, or its spread against the moments' sigma where larger, relative); others count
#: as not computed, and the bands are over the rest. Found: surface releases before mixing whose
#: series had not converged (stated good to 3e6 of the mass) put positions 0.7 m apart into the
#: bands of samples whose whole spread was 4e-8 m; Savage–Dai alpha >= 4 put x_p05 at -10 km for
#: a 20 km runout. A quarter, not less: alpha = 3.5 .. 4.1 is good to 0.01 .. 0.11 (warned), near
#: half of a range alpha = 2.5 .. 4.5, and leaving those out would bias the bands more than their
#: error moves them.
POSITION_USABLE = 0.25
#: z of a two-sided 95 % interval (the sampling error of the subsampled band edges).
Z95 = 1.959963984540054
#: Regime shares, in CSV order; ``invalid`` counts samples outside the valid range.
SHARES = ("taylor", "marginal", "pre-asymptotic", "invalid")
#: CSV header of ``granudisp estimate --samples`` (the contract).
CSV_COLUMNS = ("quantity", "unit", "median", "p05", "p95")
#: Band quantiles.
LOW_Q, HIGH_Q = 0.05, 0.95
#: An output whose relative spread over the samples is below this does not vary (its
#: differences are rounding), so no input drives it.
CONSTANT_SPREAD = 1e-12


# ----------------------------------------------------------------------------- statistics
def quantiles(x: np.ndarray, q) -> np.ndarray:
    """Sample quantiles with linear interpolation (numpy's default rule), exact where values
    are infinite: a quantile that falls among the infinite values is ``inf``, never nan."""
    x = np.sort(np.asarray(x, dtype=float))
    q = np.atleast_1d(np.asarray(q, dtype=float))
    if x.size == 0:
        return np.full(q.shape, np.nan)
    position = q * (x.size - 1)
    lo = np.floor(position).astype(int)
    hi = np.minimum(lo + 1, x.size - 1)
    frac = position - lo
    a, b = x[lo], x[hi]
    with np.errstate(invalid="ignore"):
        mixed = a + (b - a) * frac
    return np.where(np.isinf(a), a, np.where(np.isinf(b) & (frac > 0), b, mixed))


def spearman(x: np.ndarray, y: np.ndarray) -> float | None:
    """Spearman's rank correlation of two samples (scipy.stats.spearmanr: ties at their mean
    rank); None when either does not vary or fewer than two are given."""
    x, y = np.asarray(x, dtype=float), np.asarray(y, dtype=float)
    if x.size < 2 or np.all(x == x[0]) or np.all(y == y[0]):
        return None
    from scipy import stats

    return float(stats.spearmanr(x, y).statistic)


# -------------------------------------------------------------------------------- results
@dataclass(frozen=True)
class Band:
    """Median and 5-95 % band of one output over the valid samples (SI units; None when not
    computed, e.g. runout outputs without a length)."""

    name: str
    unit: str
    symbol: str
    label: str
    median: float | None
    p05: float | None
    p95: float | None
    #: Samples the band is over when it comes from a random subsample (None: all valid samples).
    subsample: int | None = None
    #: Approximate 95 % intervals (order statistics) of the p05 and p95 edges when subsampled.
    p05_interval: tuple | None = None
    p95_interval: tuple | None = None
    #: Share of the valid samples where this width is impossible (Taylor's σ above half of what
    #: the flow can reach, (v_surface − v_bed) t_adv / 2); None where not judged.
    impossible_share: float | None = None


@dataclass(frozen=True)
class UncertaintyResult:
    """The Monte Carlo summary of one uncertain scene.

    ``regime_shares`` are fractions of *all* samples (``invalid`` included, so they add up to
    one; None for the regimes when there is no runout length); bands and ``sensitivity`` are
    over the valid samples. ``sensitivity[quantity][field]`` is Spearman's rho (None where the
    quantity does not vary). ``draws`` holds the sampled inputs (by schema path) and the
    outputs of :func:`granudisp.pipeline.run`, for plots and further analysis.
    """

    scenario: str
    kind: str
    source: str
    samples: int
    seed: int
    method: str
    ranges: tuple[Distribution, ...]
    bands: tuple[Band, ...]
    regime_shares: dict
    invalid: int
    invalid_reasons: dict  # field path -> number of samples judged invalid by it
    invalid_examples: dict  # field path -> the first such message
    sensitivity: dict
    warnings: tuple[str, ...] = ()
    draws: dict = field(default_factory=dict, repr=False, compare=False)
    #: ``sobol[quantity][field]``: first-order and total Sobol indices of ln(quantity) with their
    #: 95 % intervals (:func:`granudisp.sensitivity.sobol_indices`); empty without SALib or
    #: below :data:`SOBOL_MIN_SAMPLES` samples
    sobol: dict = field(default_factory=dict, compare=False)

    def band(self, name: str) -> Band:
        return next(b for b in self.bands if b.name == name)

    def drivers(self, quantity: str = "D_eff") -> list[tuple[str, float]]:
        """Uncertain inputs by how strongly they drive ``quantity``: ``(field, rho)``, largest
        ``|rho|`` first (inputs with no rank correlation left out)."""
        rhos = [(f, r) for f, r in self.sensitivity.get(quantity, {}).items() if r is not None]
        return sorted(rhos, key=lambda item: -abs(item[1]))


def _result_metadata():
    from .pipeline import Result

    return {f.name: f.metadata for f in fields(Result)}


def new_seed() -> int:
    """A fresh 32-bit seed from the operating system's entropy (reported, so a run can be repeated)."""
    return int(np.random.SeedSequence().generate_state(1)[0])


def _generator(seed: int, path: str) -> np.random.Generator:
    """One stream per field, keyed by its schema path: adding a range on another field leaves
    this field's draws unchanged for the same seed."""
    return np.random.default_rng(np.random.SeedSequence(seed, spawn_key=(zlib.crc32(path.encode()),)))


def sample_columns(uncertain: UncertainScene, samples: int, seed: int):
    """The central scene repeated ``samples`` times as :class:`~granudisp.pipeline.SceneColumns`,
    each uncertain field replaced by its draws."""
    from .pipeline import SceneColumns

    base = SceneColumns.from_scenes([uncertain.scene])
    numeric = {name: np.full(samples, column[0]) for name, column in base.numeric.items()}
    for attribute, dist in uncertain.ranges.items():
        numeric[attribute] = dist.sample(_generator(seed, dist.field), samples)
    return SceneColumns(profile=np.repeat(base.profile, samples), diffusivity=np.repeat(base.diffusivity, samples),
                        numeric=numeric, table=base.table)


def run_uncertainty(uncertain: UncertainScene, samples: int, seed: int | None = None, method: str = "auto",
                    taylor_ratio: float | None = None, marginal_ratio: float | None = None,
                    position_samples: int | None = None) -> UncertaintyResult:
    """Sample the ranges of ``uncertain`` and summarise the outputs (see the module docstring).

    The moments at the runout (σ(t_adv)) run on every sample; the 5 % and 95 % positions on a
    random subsample of ``position_samples`` (default :data:`POSITION_SAMPLES`) valid samples
    with a runout (all of them when fewer; 0 skips them: empty bands), drawn from the seed.

    Raises :class:`~granudisp.pipeline.EstimateError` when the central scene cannot be
    estimated with ``method`` (e.g. ``closed`` for Hwang–Hogg) or ``samples`` < 2.
    """
    from .physics import spreading
    from .pipeline import EstimateError, NUMERIC_FIELDS, SceneColumns, row_errors, run

    if samples < 2:
        raise EstimateError(f"--samples {samples}: need at least 2 samples for a band")
    taylor_ratio = spreading.TAYLOR_RATIO if taylor_ratio is None else taylor_ratio
    marginal_ratio = spreading.MARGINAL_RATIO if marginal_ratio is None else marginal_ratio
    scene = uncertain.scene
    central_problem = row_errors(SceneColumns.from_scenes([scene]), method)[0]
    if central_problem:
        raise EstimateError(central_problem)
    seed = new_seed() if seed is None else int(seed)

    columns = sample_columns(uncertain, samples, seed)
    errors = row_errors(columns, method)
    out = run(columns, method, taylor_ratio, marginal_ratio, errors)
    valid = errors == ""
    n_valid = int(valid.sum())
    position_samples = POSITION_SAMPLES if position_samples is None else int(position_samples)
    candidates = valid & np.isfinite(out.t_advection) & np.isfinite(out.D0)
    subsample = _subsample(candidates, position_samples, seed)
    moments_subsampled = _runout_moments(out, columns, candidates, subsample)

    reasons, examples = _invalid_reasons(errors[~valid])
    meta = _result_metadata()
    inputs = {dist.field: columns.numeric[attribute] for attribute, dist in uncertain.ranges.items()}
    positions, worst = runout_positions(out, columns, subsample)
    if moments_subsampled:
        positions["sigma_moments"] = np.where(np.isin(np.arange(samples), subsample), out.sigma_moments, np.nan)
    bands, sensitivity, undefined = _bands_and_drivers(out, valid, inputs, meta, positions, subsample)
    bands, impossible = _mark_impossible_taylor(bands, out, columns, valid)
    with_runout = bool(np.any(out.regime[valid] != ""))
    shares: dict[str, float | None] = {}
    for regime in SHARES[:-1]:
        shares[regime] = float(np.count_nonzero(out.regime[valid] == regime)) / samples if with_runout else None
    shares["invalid"] = (samples - n_valid) / samples

    warnings = list(_warnings(uncertain, columns, out, valid, samples, reasons))
    for name, count in undefined.items():
        if name in SUBSAMPLED:
            warnings.append(f"{meta[name]['label']} ({name}) could not be computed, or not to {POSITION_USABLE:g} "
                            f"or better, for {count} of the {subsample.size} subsampled samples; its band is over "
                            "the others.")
            continue
        if name == "sigma_moments" and moments_subsampled:  # (computed on the subsample only)
            warnings.append(f"{meta[name]['label']} ({name}) is not defined for {count} of the {subsample.size} "
                            "subsampled samples; its band is over the others.")
            continue
        warnings.append(f"{meta[name]['label']} ({name}) is not defined for {count} valid samples "
                        f"({_percent(count, samples)}); its band is over the others.")
    if impossible:
        from .pipeline import reach_formula

        widths = np.flatnonzero(valid & np.isfinite(out.sigma_runout))
        with_width = int(widths.size)
        formulas = reach_formula(columns, widths)
        formula = formulas[0] if len(set(formulas)) == 1 else "v_max − v_min"
        warnings.append("Taylor's σ = √(2𝒟t_adv) exceeds what the flow can reach "
                        f"(√((({formula})·t_adv/2)² + 2D̄·t_adv)) in {impossible} of {with_width} "
                        f"valid samples ({_percent(impossible, with_width)}): there its band (sigma_runout) is "
                        "impossible; the spread at the runout is σ(t_adv) (sigma_moments).")
    if subsample.size:
        which = "σ(t_adv) (sigma_moments) and the" if moments_subsampled else "The"
        warnings.append(f"{which} 5 % and 95 % positions (x_p05, x_p95) are computed on a random subsample of "
                        f"{subsample.size} of the {n_valid} valid samples (the distribution costs up to ~1 s a "
                        "sample); the table gives the approximate 95 % interval of each band edge.")
        if worst > 1e-3:
            warnings.append(f"The distribution of some subsampled samples is good only to about {worst:.1g} (of the "
                            "mass, or its spread against σ(t_adv)); read x_p05 and x_p95 to that accuracy.")
    sobol = _sobol(uncertain, samples, seed, method, taylor_ratio, marginal_ratio, warnings)
    draws = {"inputs": inputs, "outputs": out, "valid": valid, "positions": positions, "subsample": subsample}
    return UncertaintyResult(
        scenario=scene.name, kind=scene.kind, source=scene.source, samples=samples, seed=seed, method=method,
        ranges=tuple(uncertain.ranges[a] for a in NUMERIC_FIELDS if a in uncertain.ranges),
        bands=tuple(bands), regime_shares=shares, invalid=samples - n_valid, invalid_reasons=reasons,
        invalid_examples=examples, sensitivity=sensitivity, warnings=tuple(warnings), draws=draws, sobol=sobol)


def _invalid_reasons(bad: np.ndarray) -> tuple[dict[str, int], dict[str, str]]:
    """Invalid samples counted by the field that judged them (most first), with one message each."""
    from .checks import problems_of

    reasons: dict[str, int] = {}
    examples: dict[str, str] = {}
    if bad.size:
        fields_of = np.array([message.partition(": ")[0] for message in bad], dtype=object)
        names, first, counts = np.unique(fields_of, return_index=True, return_counts=True)
        for name, index, count in sorted(zip(names, first, counts), key=lambda item: -item[2]):
            reasons[str(name)] = int(count)
            examples[str(name)] = problems_of(str(bad[index]))[0]  # (that field's own message, one line)
    return reasons, examples


def _bands_and_drivers(out, valid: np.ndarray, inputs: dict[str, np.ndarray], meta: dict, positions=None,
                       subsample=None):
    """Per output quantity: its band over the valid samples that have it, each input's Spearman
    rho with it (None where the output does not vary), and how many valid samples lack it.
    ``positions`` holds the subsampled quantities (nan off the subsample rows ``subsample``);
    their bands and rhos are over the subsample, their band edges carry their sampling error."""
    bands, sensitivity = [], {}
    undefined: dict[str, int] = {}
    positions = positions or {}
    for name in QUANTITIES:
        if name in positions:
            if subsample is None or subsample.size < 2:  # no runout length, or skipped: an empty row
                bands.append(Band(name, meta[name]["unit"], meta[name]["symbol"], meta[name]["label"], None, None,
                                  None))
                continue
            rows = np.zeros(valid.shape, dtype=bool)
            rows[subsample] = True
            values = positions[name][rows]
            band, rho, missing = _band(name, values, {p: x[rows] for p, x in inputs.items()}, meta)
            n = int(np.count_nonzero(~np.isnan(values)))
            band = replace(band, subsample=n, p05_interval=_edge_interval(values, LOW_Q),
                           p95_interval=_edge_interval(values, HIGH_Q))
        else:
            if not hasattr(out, name) or name not in meta:
                continue  # not computed by this engine
            band, rho, missing = _band(name, getattr(out, name)[valid], {p: x[valid] for p, x in inputs.items()},
                                       meta)
        bands.append(band)
        if rho is not None:
            sensitivity[name] = rho
        if missing:
            undefined[name] = missing
    return bands, sensitivity, undefined


def _edge_interval(values, q):
    """Approximate 95 % interval of the sample q-quantile (distribution-free: the order
    statistics ``n q ± 1.96 sqrt(n q (1 - q))`` ranks either side), or None with fewer than 2."""
    x = np.sort(values[~np.isnan(values)])
    n = x.size
    if n < 2:
        return None
    half = Z95 * math.sqrt(n * q * (1.0 - q))
    lo = int(min(max(math.floor(q * (n - 1) - half), 0), n - 1))
    hi = int(min(max(math.ceil(q * (n - 1) + half), 0), n - 1))
    return float(x[lo]), float(x[hi])


def _band(name, values, inputs, meta):
    """The band of ``values`` (samples, nan where undefined), the inputs' rhos (None where it
    is not computed), and the number of undefined samples."""
    missing = 0
    defined = ~np.isnan(values)
    computed = bool(defined.any())
    if computed and not defined.all():
        # e.g. sigma_moments without a finite mixing time: the band is over the samples
        # that have the quantity, and the others are counted in the warnings
        missing = int(np.count_nonzero(~defined))
        values = values[defined]
    low, mid, high = quantiles(values, (LOW_Q, 0.5, HIGH_Q)) if computed else (np.nan,) * 3
    band = Band(name, meta[name]["unit"], meta[name]["symbol"], meta[name]["label"],
                *(None if np.isnan(v) else float(v) for v in (mid, low, high)))
    if not computed:
        return band, None, 0
    finite = values[np.isfinite(values)]
    varies = finite.size > 0 and (finite.size < values.size or float(finite.max() - finite.min())
                                  > CONSTANT_SPREAD * float(np.max(np.abs(finite))))
    rho = {path: (spearman(x[defined], values) if varies else None) for path, x in inputs.items()}
    return band, rho, missing


def _subsample(candidates, size: int, seed: int) -> np.ndarray:
    """Sorted row indices of a random subsample (without replacement, from the seed's own
    stream) of ``size`` of the candidate rows (mask); all of them when fewer."""
    index = np.flatnonzero(candidates)
    if size <= 0 or index.size == 0:
        return np.zeros(0, dtype=int)
    rng = _generator(seed, "subsample:positions")
    return np.sort(rng.choice(index, size=min(size, index.size), replace=False))


def tabulated_moments(columns) -> np.ndarray:
    """Rows whose moments at the runout are a table look-up
    (:func:`~granudisp.physics.moments.uniform_release_moments`: a uniform release on the power
    family with Savage–Dai up to alpha = 3 or constant D); the others need a direct solve of
    milliseconds to ~0.1 s per distinct shape and release (a release height, a table,
    Hwang–Hogg, alpha > 3)."""
    alpha = columns.numeric["alpha"]
    release_z = columns.numeric.get("release_z", np.full(len(columns), np.nan))
    model = columns.diffusivity
    with np.errstate(invalid="ignore"):
        shape_ok = ((model == "savage-dai") & (alpha <= 3.0)) | (model == "constant")
    return (columns.profile != "table") & np.isnan(release_z) & shape_ok


def _runout_moments(out, columns, candidates, subsample) -> bool:
    """σ(t_adv) and the other moments at the runout (:func:`granudisp.transverse.runout_moments`,
    the engine's step): on every candidate row when all are table look-ups, else on the random
    subsample only (returns True then)."""
    from . import transverse

    release_z = columns.numeric.get("release_z", np.full(len(columns), np.nan))
    everywhere = not np.any(candidates & ~tabulated_moments(columns))
    rows = candidates.copy()
    if not everywhere:
        rows[:] = False
        rows[subsample] = True
    if rows.any():
        transverse.runout_moments(out, columns, rows, out.h, release_z)
    return not everywhere


def runout_positions(out, columns, chosen):
    """The 5 % and 95 % positions of the tracer at t_adv, measured from the release point [m], on
    the subsample rows ``chosen``: ``({"x_p05": array, "x_p95": array} (nan off the subsample
    and where the distribution fails), largest estimated CDF error)``, from
    :func:`~granudisp.physics.distribution.concentration` at :data:`POSITION_TOL`
    (``x = ℓ + h X_q``)."""
    from . import transverse
    from .physics.distribution import concentration

    n = len(columns)
    positions = {name: np.full(n, np.nan) for name in SUBSAMPLED}
    if chosen.size == 0:
        return positions, 0.0
    rows = np.zeros(n, dtype=bool)
    rows[chosen] = True
    h = out.h
    shapes = transverse.row_shapes(out, columns, rows, h)
    release_z = columns.numeric.get("release_z", np.full(n, np.nan))
    worst = 0.0
    for i in chosen:
        hi, D0 = float(h[i]), float(out.D0[i])
        s0 = None if np.isnan(release_z[i]) else transverse.release_s(float(release_z[i]), hi)
        if transverse.stays_at_surface(shapes[int(i)], s0):  # a point at the surface speed
            x = transverse.surface_speed(shapes[int(i)][0], out.v_mean[i]) * float(out.t_advection[i])
            positions["x_p05"][i] = positions["x_p95"][i] = x
            continue
        try:
            layer = transverse.distribution_layer(shapes[int(i)], s0)
            tau, sigma = float(out.t_advection[i]) * D0 / hi**2, float(out.sigma_moments[i])
            found = concentration(layer, float(out.Pe[i]), tau, tol=POSITION_TOL)
            x05, x95 = found.quantile([LOW_Q, HIGH_Q])
        except (ValueError, ArithmeticError, np.linalg.LinAlgError):
            continue  # counted as undefined in the subsample
        try:
            transverse.check_basis(hi, found.exact_variance, sigma, float(out.moment_error[i]))
        except ValueError:
            continue  # its basis does not carry this sample (as the engine says of a scene): undefined
        # the series' (or the kernel's) spread against the moments', as the engine checks a scene's
        # (transverse._fill_positions): a cheap, independent check of the whole distribution
        spread = transverse.spread_gap(hi, found.variance, sigma)
        if not max(found.error, spread) <= POSITION_USABLE:
            continue  # not good enough to enter a band: counted as not computed
        worst = max(worst, found.error, spread)
        positions["x_p05"][i] = float(out.length[i]) + hi * x05
        positions["x_p95"][i] = float(out.length[i]) + hi * x95
    return positions, worst


def _mark_impossible_taylor(bands, out, columns, valid):
    """Mark the ``sigma_runout`` band with the share of valid samples where Taylor's σ exceeds
    what the flow can reach (:func:`granudisp.pipeline.largest_spread`); returns the bands
    and that number of samples."""
    from .pipeline import largest_spread

    rows = valid & np.isfinite(out.sigma_runout)
    if not rows.any():
        return bands, 0
    largest = largest_spread(out, columns, rows)
    with np.errstate(invalid="ignore"):
        impossible = int(np.count_nonzero(rows & (out.sigma_runout > largest)))
    share = impossible / int(np.count_nonzero(rows))
    return [replace(b, impossible_share=share) if b.name == "sigma_runout" else b for b in bands], impossible


def _percent(count, total) -> str:
    return f"{100.0 * count / total:.3g} %"


def _warnings(uncertain, columns, out, valid, samples, reasons):
    from .checks import doubtful
    from .model import MAX_ASPECT_RATIO, MIN_GRAINS_DEEP
    from .physics.rheology import DENSE_INERTIAL_RANGE

    yield from uncertain.scene.notes
    n_invalid = samples - int(valid.sum())
    if n_invalid:
        detail = ", ".join(f"{name}: {count}" for name, count in reasons.items())
        yield (f"{n_invalid} of {samples} samples ({_percent(n_invalid, samples)}) fall outside the valid range "
               f"and are left out of the median and band ({detail}); they are the 'invalid' share.")
    if not valid.any():
        return
    infinite = int(np.count_nonzero(doubtful(None, None, None, None, out.D_eff[valid])["infinite"]))
    if infinite:
        yield (f"{infinite} valid samples ({_percent(infinite, samples)}) have an infinite 𝒟 (D ∝ |dv/dz| with "
               "α ≥ 4): Taylor–Aris dispersion does not apply to them, and the band includes ∞.")
    flags = doubtful(out.h[valid], columns.numeric["d"][valid], columns.numeric["length"][valid],
                     out.inertial_number[valid], out.D_eff[valid])
    shallow, thick, outside = (int(np.count_nonzero(flags[k])) for k in ("shallow", "thick", "not_dense"))
    if shallow:
        yield (f"{shallow} samples ({_percent(shallow, samples)}) have a layer fewer than {MIN_GRAINS_DEEP:g} grains "
               "deep, where the continuum description is doubtful.")
    if thick:
        yield (f"{thick} samples ({_percent(thick, samples)}) have h/ℓ above {MAX_ASPECT_RATIO:g}: the layer is "
               "not thin compared with the runout, which Taylor's theory needs.")
    if outside:
        low, high = DENSE_INERTIAL_RANGE
        yield (f"{outside} samples ({_percent(outside, samples)}) have an inertial number outside the "
               f"dense-flow range ({low:g} to {high:g}) of the μ(I) law; their speed is doubtful.")


# -------------------------------------------------------------------------------- writers
def csv_text(result: UncertaintyResult) -> str:
    """CSV with the columns :data:`CSV_COLUMNS`: one row per quantity (SI units, ``1`` for a
    dimensionless one), then one row per regime share, ``share:<regime>`` with the fraction of
    all samples in ``median`` and ``p05``/``p95`` empty; ``share:invalid`` is the fraction
    outside the valid range. Numbers in full precision (repr), ``inf`` where infinite, empty
    where not computed."""
    from .report import format_number

    buffer = io.StringIO()
    writer = csv.writer(buffer, lineterminator="\n")
    writer.writerow(CSV_COLUMNS)
    for band in result.bands:
        writer.writerow([band.name, band.unit or "1", format_number(band.median), format_number(band.p05),
                         format_number(band.p95)])
    for regime in SHARES:
        writer.writerow([f"share:{regime}", "1", format_number(result.regime_shares[regime]), "", ""])
    return buffer.getvalue()


#: Sobol indices are computed beside rho when SALib is installed and --samples is at least this:
#: N (D + 2) extra engine runs with N >= 128 base points for up to 5 ranges, enough for
#: intervals of about +-0.05 on the larger indices (tests/test_sensitivity.py).
SOBOL_MIN_SAMPLES = 1000


def _sobol(uncertain, samples, seed, method, taylor_ratio, marginal_ratio, warnings) -> dict:
    """The Sobol indices of the run (see :data:`SOBOL_MIN_SAMPLES`); a note in ``warnings`` when
    some of their points were invalid."""
    from . import sensitivity

    if samples < SOBOL_MIN_SAMPLES or len(uncertain.ranges) < 2 or not sensitivity.salib_available():
        return {}
    base = sensitivity.base_samples(samples, len(uncertain.ranges))
    indices, runs, invalid = sensitivity.sobol_indices(uncertain, base, seed, method, taylor_ratio, marginal_ratio)
    if invalid:
        warnings.append(f"The Sobol indices are approximate: {invalid} of their {runs} points are invalid inputs "
                        "(set to the median output).")
    return indices


def as_dict(result: UncertaintyResult) -> dict:
    """Plain-data form (JSON-ready)."""
    from .report import json_value

    return {
        "scenario": result.scenario, "kind": result.kind, "samples": result.samples, "seed": result.seed,
        "method": result.method,
        "inputs": {d.field: {"dist": d.dist, **dict(d.given), "median_si": d.median} for d in result.ranges},
        "quantities": {b.name: _band_dict(b, json_value) for b in result.bands},
        "regime_shares": {k: json_value(v) for k, v in result.regime_shares.items()},
        "invalid": {"count": result.invalid, "by_field": result.invalid_reasons,
                    "examples": result.invalid_examples},
        "sensitivity": {"method": "spearman rank correlation",
                        **{q: {f: json_value(r) for f, r in rho.items()} for q, rho in result.sensitivity.items()}},
        "sobol": {q: {f: {key: json_value(getattr(index, key)) for key in ("S1", "S1_conf", "ST", "ST_conf")}
                      for f, index in by_field.items()} for q, by_field in result.sobol.items()},
        "warnings": list(result.warnings),
    }


def _band_dict(band: Band, json_value) -> dict:
    """A band as plain data; a subsampled band adds ``subsample`` and the 95 % intervals of its
    edges, Taylor's width the share of samples where it is impossible."""
    data = {"unit": band.unit or "1", "symbol": band.symbol, "label": band.label, "median": json_value(band.median),
            "p05": json_value(band.p05), "p95": json_value(band.p95)}
    if band.subsample is not None:
        data["subsample"] = band.subsample
        for key in ("p05_interval", "p95_interval"):
            interval = getattr(band, key)
            data[key] = None if interval is None else [json_value(v) for v in interval]
    if band.impossible_share is not None:
        data["impossible_share"] = band.impossible_share
    return data


def json_text(results: list[UncertaintyResult]) -> str:
    """Strict JSON, always a list (one object per scenario file, whatever their number, as
    ``estimate`` without samples writes it: one file gave a bare object)."""
    return json.dumps([as_dict(r) for r in results], indent=2, ensure_ascii=False, allow_nan=False) + "\n"


def print_table(result: UncertaintyResult, console) -> None:
    """Inputs, bands, regime shares and drivers as rich tables, then the warnings in words."""
    from .display import print_warnings

    _print_inputs(result, console)
    _print_bands(result, console)
    _print_shares(result, console)
    if result.sensitivity and result.ranges:
        _print_drivers(result, console)
    if result.sobol:
        _print_sobol(result, console)
    print_warnings(console, result.warnings)


def _print_inputs(result: UncertaintyResult, console) -> None:
    from rich.markup import escape
    from rich.table import Table

    title = f"{result.scenario}" + (f"  ({result.kind})" if result.kind else "")
    title += f": {result.samples} samples, seed {result.seed}"
    title = escape(title)
    inputs = Table(title=title, title_justify="left", header_style="bold")
    inputs.add_column("uncertain input")
    inputs.add_column("distribution")
    inputs.add_column("median", justify="right")
    for dist in result.ranges:
        inputs.add_row(dist.field, dist.describe(), dist.median_text())
    if result.ranges:
        console.print(inputs)
    else:
        console.print(f"[bold]{title}[/bold]\nNo input is given as a range: every sample is the same scene.")


def _print_bands(result: UncertaintyResult, console) -> None:
    from rich.markup import escape
    from rich.table import Table

    from .report import readable

    bands = Table(header_style="bold")
    for name, justify in (("quantity", "left"), ("symbol", "center"), ("median", "right"), ("5 %", "right"),
                          ("95 %", "right")):
        bands.add_column(name, justify=justify)
    notes = []
    for band in result.bands:
        label = band.label
        if band.impossible_share:
            label += f" (impossible in {100 * band.impossible_share:.3g} % of the samples)"
        if band.subsample is not None:
            label += f" ({band.subsample} subsampled)"
            for edge, interval in (("5 %", band.p05_interval), ("95 %", band.p95_interval)):
                if interval is not None:
                    notes.append(f"{band.name}: the {edge} edge lies within {readable(interval[0], band.unit)} .. "
                                 f"{readable(interval[1], band.unit)} (approximate 95 % interval, subsample of "
                                 f"{band.subsample})")
        if band.median is None:
            bands.add_row(label, band.symbol, "—", "—", "—")
            continue
        bands.add_row(label, band.symbol, *(readable(v, band.unit) for v in (band.median, band.p05, band.p95)))
    console.print(bands)
    for note in notes:
        console.print(f"  {escape(note)}")


def _print_shares(result: UncertaintyResult, console) -> None:
    shares = result.regime_shares
    if shares["taylor"] is None:
        console.print("No runout length given (flow.length): no regime shares.")
        return
    text = ", ".join(f"{regime} {100 * shares[regime]:.1f} %" for regime in SHARES[:-1])
    console.print(f"[bold]Regime of the samples:[/bold] {text}"
                  + (f", invalid {100 * shares['invalid']:.1f} %" if result.invalid else ""))


def _print_drivers(result: UncertaintyResult, console) -> None:
    from rich.table import Table

    drivers = Table(title="What drives the spread (Spearman rank correlation, −1 to 1)", title_justify="left",
                    header_style="bold")
    meta = {b.name: b for b in result.bands}
    names = [q for q in QUANTITIES if q in result.sensitivity]
    paths = list(dict.fromkeys([f for f, _ in result.drivers(names[0])] + [d.field for d in result.ranges]))
    # the paths whole (material.d and material.chi were both "material…" at 80 columns); the
    # numbers' columns give way instead
    drivers.add_column("uncertain input", no_wrap=True, min_width=max(map(len, paths), default=0))
    for name in names:
        drivers.add_column(meta[name].symbol, justify="right")
    for path in paths:
        cells = []
        for name in names:
            rho = result.sensitivity[name].get(path)
            cells.append("—" if rho is None else f"{rho:+.2f}")
        drivers.add_row(path, *cells)
    console.print(drivers)


def _print_sobol(result: UncertaintyResult, console) -> None:
    from rich.table import Table

    sobol = Table(title="Share of the variance of ln(quantity) (Sobol: first-order S1, total ST, ± 95 %)",
                  title_justify="left", header_style="bold")
    names = [q for q in QUANTITIES if q in result.sobol]
    sobol.add_column("uncertain input", no_wrap=True, min_width=max(map(len, result.sobol[names[0]]), default=0))
    meta = {b.name: b for b in result.bands}
    for name in names:
        sobol.add_column(f"{meta[name].symbol} S1", justify="right")
        sobol.add_column(f"{meta[name].symbol} ST", justify="right")
    for path in result.sobol[names[0]]:
        cells = []
        for name in names:
            index = result.sobol[name].get(path)
            cells += ["—", "—"] if index is None else [f"{index.S1:.2f} ± {index.S1_conf:.2f}",
                                                       f"{index.ST:.2f} ± {index.ST_conf:.2f}"]
        sobol.add_row(path, *cells)
    console.print(sobol)
