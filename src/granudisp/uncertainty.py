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

from .ranges import DISTRIBUTIONS, Distribution, RangeError, UncertainScene, parse_range  # noqa: F401

#: The reported quantities, by :class:`granudisp.pipeline.Result` field name (CSV order).
#: (The finite-time moments are not sampled: they cost ~5 ms per distinct profile shape, and a
#: range on alpha or on the Hwang–Hogg coefficients makes every sample a distinct shape.)
QUANTITIES = ("D_eff", "sigma_runout", "time_ratio")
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
                    taylor_ratio: float | None = None, marginal_ratio: float | None = None) -> UncertaintyResult:
    """Sample the ranges of ``uncertain`` and summarise the outputs (see the module docstring).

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

    reasons, examples = _invalid_reasons(errors[~valid])
    meta = _result_metadata()
    inputs = {dist.field: columns.numeric[attribute] for attribute, dist in uncertain.ranges.items()}
    bands, sensitivity, undefined = _bands_and_drivers(out, valid, inputs, meta)
    with_runout = bool(np.any(out.regime[valid] != ""))
    shares: dict[str, float | None] = {}
    for regime in SHARES[:-1]:
        shares[regime] = float(np.count_nonzero(out.regime[valid] == regime)) / samples if with_runout else None
    shares["invalid"] = (samples - n_valid) / samples

    warnings = list(_warnings(uncertain, columns, out, valid, samples, reasons))
    for name, count in undefined.items():
        warnings.append(f"{meta[name]['label']} ({name}) is not defined for {count} valid samples "
                        f"({_percent(count, samples)}); its band is over the others.")
    sobol = _sobol(uncertain, samples, seed, method, taylor_ratio, marginal_ratio, warnings)
    draws = {"inputs": inputs, "outputs": out, "valid": valid}
    return UncertaintyResult(
        scenario=scene.name, kind=scene.kind, source=scene.source, samples=samples, seed=seed, method=method,
        ranges=tuple(uncertain.ranges[a] for a in NUMERIC_FIELDS if a in uncertain.ranges),
        bands=tuple(bands), regime_shares=shares, invalid=samples - n_valid, invalid_reasons=reasons,
        invalid_examples=examples, sensitivity=sensitivity, warnings=tuple(warnings), draws=draws, sobol=sobol)


def _invalid_reasons(bad: np.ndarray) -> tuple[dict[str, int], dict[str, str]]:
    """Invalid samples counted by the field that judged them (most first), with one message each."""
    reasons: dict[str, int] = {}
    examples: dict[str, str] = {}
    if bad.size:
        fields_of = np.array([message.partition(": ")[0] for message in bad], dtype=object)
        names, first, counts = np.unique(fields_of, return_index=True, return_counts=True)
        for name, index, count in sorted(zip(names, first, counts), key=lambda item: -item[2]):
            reasons[str(name)] = int(count)
            examples[str(name)] = str(bad[index])
    return reasons, examples


def _bands_and_drivers(out, valid: np.ndarray, inputs: dict[str, np.ndarray], meta: dict):
    """Per output quantity: its band over the valid samples that have it, each input's Spearman
    rho with it (None where the output does not vary), and how many valid samples lack it."""
    bands, sensitivity = [], {}
    undefined: dict[str, int] = {}
    for name in QUANTITIES:
        if not hasattr(out, name) or name not in meta:
            continue  # not computed by this engine
        values = getattr(out, name)[valid]
        defined = ~np.isnan(values)
        computed = bool(defined.any())
        if computed and not defined.all():
            # e.g. sigma_moments without a finite mixing time: the band is over the samples
            # that have the quantity, and the others are counted in the warnings
            undefined[name] = int(np.count_nonzero(~defined))
            values = values[defined]
        low, mid, high = quantiles(values, (LOW_Q, 0.5, HIGH_Q)) if computed else (np.nan,) * 3
        bands.append(Band(name, meta[name]["unit"], meta[name]["symbol"], meta[name]["label"],
                          *(None if np.isnan(v) else float(v) for v in (mid, low, high))))
        if not computed:
            continue
        finite = values[np.isfinite(values)]
        varies = finite.size > 0 and (finite.size < values.size or float(finite.max() - finite.min())
                                      > CONSTANT_SPREAD * float(np.max(np.abs(finite))))
        sensitivity[name] = {path: (spearman(x[valid][defined], values) if varies else None)
                             for path, x in inputs.items()}
    return bands, sensitivity, undefined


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
        "quantities": {b.name: {"unit": b.unit or "1", "symbol": b.symbol, "label": b.label,
                                "median": json_value(b.median), "p05": json_value(b.p05),
                                "p95": json_value(b.p95)} for b in result.bands},
        "regime_shares": {k: json_value(v) for k, v in result.regime_shares.items()},
        "invalid": {"count": result.invalid, "by_field": result.invalid_reasons,
                    "examples": result.invalid_examples},
        "sensitivity": {"method": "spearman rank correlation",
                        **{q: {f: json_value(r) for f, r in rho.items()} for q, rho in result.sensitivity.items()}},
        "sobol": {q: {f: {key: json_value(getattr(index, key)) for key in ("S1", "S1_conf", "ST", "ST_conf")}
                      for f, index in by_field.items()} for q, by_field in result.sobol.items()},
        "warnings": list(result.warnings),
    }


def json_text(results: list[UncertaintyResult]) -> str:
    data = [as_dict(r) for r in results]
    return json.dumps(data[0] if len(data) == 1 else data, indent=2, ensure_ascii=False, allow_nan=False) + "\n"


def print_table(result: UncertaintyResult, console) -> None:
    """Inputs, bands, regime shares and drivers as rich tables, then the warnings in words."""
    from rich.table import Table

    from .report import readable

    title = f"{result.scenario}" + (f"  ({result.kind})" if result.kind else "")
    title += f": {result.samples} samples, seed {result.seed}"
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

    bands = Table(header_style="bold")
    for name, justify in (("quantity", "left"), ("symbol", "center"), ("median", "right"), ("5 %", "right"),
                          ("95 %", "right")):
        bands.add_column(name, justify=justify)
    for band in result.bands:
        if band.median is None:
            bands.add_row(band.label, band.symbol, "—", "—", "—")
            continue
        bands.add_row(band.label, band.symbol, *(readable(v, band.unit) for v in (band.median, band.p05, band.p95)))
    console.print(bands)

    shares = result.regime_shares
    if shares["taylor"] is None:
        console.print("No runout length given (flow.length): no regime shares.")
    else:
        text = ", ".join(f"{regime} {100 * shares[regime]:.1f} %" for regime in SHARES[:-1])
        console.print(f"[bold]Regime of the samples:[/bold] {text}"
                      + (f", invalid {100 * shares['invalid']:.1f} %" if result.invalid else ""))

    if result.sensitivity and result.ranges:
        drivers = Table(title="What drives the spread (Spearman rank correlation, −1 to 1)", title_justify="left",
                        header_style="bold")
        drivers.add_column("uncertain input")
        meta = {b.name: b for b in result.bands}
        names = [q for q in QUANTITIES if q in result.sensitivity]
        for name in names:
            drivers.add_column(meta[name].symbol, justify="right")
        order = [f for f, _ in result.drivers(names[0])] + [d.field for d in result.ranges]
        for path in dict.fromkeys(order):
            cells = []
            for name in names:
                rho = result.sensitivity[name].get(path)
                cells.append("—" if rho is None else f"{rho:+.2f}")
            drivers.add_row(path, *cells)
        console.print(drivers)
    if result.sobol:
        sobol = Table(title="Share of the variance of ln(quantity) (Sobol: first-order S1, total ST, ± 95 %)",
                      title_justify="left", header_style="bold")
        sobol.add_column("uncertain input")
        names = [q for q in QUANTITIES if q in result.sobol]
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
    for warning in result.warnings:
        console.print(f"[yellow]warning:[/yellow] {warning}")
