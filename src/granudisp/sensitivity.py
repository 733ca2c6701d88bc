"""Variance-based sensitivity: first-order and total Sobol indices of the uncertain inputs.

Spearman's rho (:mod:`granudisp.uncertainty`) says how monotonically an output follows one
input; Sobol's indices split the output's variance: the first-order index S1 of an input is
the share of the variance it explains alone, the total index ST the share it takes part in,
interactions included (ST - S1 is its share through interactions; sum of S1 = 1 for an
additive model). Estimated with Saltelli's scheme (Saltelli et al. 2010, Comput. Phys. Commun.
181:259; Jansen's estimator of ST) through SALib (Herman & Usher 2017, J. Open Source Softw.
2:97), with bootstrap 95 % confidence intervals: N (D + 2) engine runs for D inputs, on a
scrambled Sobol sequence in the unit cube mapped to each range by its inverse CDF.

The indices are of the natural logarithm of each output: D_eff and the spreads span decades
over typical ranges (D_eff ~ chi d^2 v^3 h / ... for Savage–Dai), so the variance of the raw
value is that of its largest few samples, while the variance of its logarithm is what a band
on a log axis shows. Optional: ``pip install granudisp[sensitivity]`` (SALib, imported here only).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

#: Outputs whose indices are computed (the ones the uncertainty table ranks drivers for).
SOBOL_QUANTITIES = ("D_eff", "sigma_moments", "t_mix")
#: The confidence level of the intervals (SALib's bootstrap over the N base samples).
CONFIDENCE = 0.95
#: Bootstrap resamples for the intervals (SALib's default is 100; 200 steadies the interval's
#: own noise at a cost far below the engine runs).
BOOTSTRAP = 200


@dataclass(frozen=True)
class SobolIndex:
    """One input's indices for one output: first-order and total, each with the half-width of
    its 95 % confidence interval (the estimate +- conf)."""

    S1: float
    S1_conf: float
    ST: float
    ST_conf: float


def salib_available() -> bool:
    """Whether SALib can be imported (the optional extra ``granudisp[sensitivity]``)."""
    import importlib.util

    return importlib.util.find_spec("SALib") is not None


def base_samples(samples: int, inputs: int) -> int:
    """The largest power of two N with N (inputs + 2) <= ``samples`` (Sobol sequences balance at
    powers of two), at least 2."""
    n = max(samples // (inputs + 2), 2)
    return 1 << (n.bit_length() - 1)


def sobol_indices(uncertain, base: int, seed: int, method: str = "auto", taylor_ratio: float | None = None,
                  marginal_ratio: float | None = None, quantities=SOBOL_QUANTITIES):
    """First-order and total Sobol indices of ln(quantity) for every range of ``uncertain``.

    ``base``: N, a power of two (N (D + 2) engine runs for D ranges). Returns ``(indices,
    runs, invalid)``: ``indices[quantity][field]`` a :class:`SobolIndex` (a quantity that is not
    finite and positive at every valid point is left out), the number of engine runs, and how
    many points were invalid (an invalid point, a sample the rules refuse, is replaced by the
    median of the valid outputs: its share of the variance is lost, so with any invalid the
    indices are approximate). Raises ImportError without SALib.
    """
    from SALib.analyze import sobol as analyze
    from SALib.sample import sobol as sample

    from .physics import spreading
    from .pipeline import SceneColumns, row_errors, run

    ranges = list(uncertain.ranges.items())
    problem = {"num_vars": len(ranges), "names": [dist.field for _, dist in ranges],
               "bounds": [[0.0, 1.0]] * len(ranges)}
    unit = sample.sample(problem, base, calc_second_order=False, scramble=True, seed=seed)
    # keep the inverse CDF finite: a point of the scrambled sequence never sits on 0 or 1, but
    # guard the float edge so a normal range cannot produce inf
    unit = np.clip(unit, 1e-12, 1.0 - 1e-12)
    central = SceneColumns.from_scenes([uncertain.scene])
    n = unit.shape[0]
    numeric = {name: np.full(n, column[0]) for name, column in central.numeric.items()}
    for j, (attribute, dist) in enumerate(ranges):
        numeric[attribute] = dist.frozen().ppf(unit[:, j])
    columns = SceneColumns(profile=np.repeat(central.profile, n), diffusivity=np.repeat(central.diffusivity, n),
                           numeric=numeric, table=central.table)
    errors = row_errors(columns, method)
    out = run(columns, method, spreading.TAYLOR_RATIO if taylor_ratio is None else taylor_ratio,
              spreading.MARGINAL_RATIO if marginal_ratio is None else marginal_ratio, errors, moments=True)
    valid = errors == ""
    indices: dict[str, dict[str, SobolIndex]] = {}
    for quantity in quantities:
        values = np.asarray(getattr(out, quantity), dtype=float)
        good = valid & np.isfinite(values) & (values > 0)
        if not np.array_equal(good, valid) or not good.any():
            continue
        logs = np.where(good, np.log(np.where(good, values, 1.0)), 0.0)
        logs[~good] = np.median(logs[good])
        if np.ptp(logs[good]) == 0.0:
            continue  # the quantity does not vary: no variance to split
        found = analyze.analyze(problem, logs, calc_second_order=False, conf_level=CONFIDENCE,
                                num_resamples=BOOTSTRAP, seed=seed)
        indices[quantity] = {name: SobolIndex(float(found["S1"][j]), float(found["S1_conf"][j]),
                                              float(found["ST"][j]), float(found["ST_conf"][j]))
                             for j, name in enumerate(problem["names"])}
    return indices, n, int(np.count_nonzero(~valid))
