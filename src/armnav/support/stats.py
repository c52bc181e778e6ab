"""The statistics of many runs: success-rate intervals and quantiles (sweep summaries, tune
reports and the sweep figures all read them here)."""

from __future__ import annotations

import math

import numpy as np

Z95 = 1.959963984540054   # the 97.5% quantile of the standard normal
QUANTILES = {"q05": 0.05, "q25": 0.25, "median": 0.5, "q75": 0.75, "q95": 0.95}


def wilson_interval(successes: int, n: int, z: float = Z95) -> tuple[float, float]:
    """The Wilson score interval for a binomial proportion (95% by default); (0, 1) if n == 0."""
    if n == 0:
        return 0.0, 1.0
    p = successes / n
    denom = 1 + z * z / n
    centre = (p + z * z / (2 * n)) / denom
    half = z * math.sqrt(p * (1 - p) / n + z * z / (4 * n * n)) / denom
    # at p = 0 (or 1) the bound is 0 (or 1) exactly; centre - half only rounds to it
    low = 0.0 if successes == 0 else max(0.0, centre - half)
    high = 1.0 if successes == n else min(1.0, centre + half)
    return low, high


def quantiles(values) -> dict | None:
    """min, q05, q25, median, q75, q95, max and mean of some numbers; None if there are none."""
    v = np.asarray(list(values), float)
    if v.size == 0:
        return None
    out = {"count": int(v.size), "min": float(v.min())}
    out.update({k: float(np.quantile(v, q)) for k, q in QUANTILES.items()})
    out.update({"max": float(v.max()), "mean": float(v.mean())})
    return out
