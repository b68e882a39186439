"""Paired statistics of two compensators on the same scenarios.

For rms errors a_i, b_i (arcsec) of compensators A and B on scenario i, d_i = a_i - b_i:

- `wilcoxon_p`: two-sided paired Wilcoxon signed-rank test (scipy.stats.wilcoxon, zero_method
  "wilcox": zero differences dropped; exact distribution for n <= 50 without ties, else the normal
  approximation); 1.0 when every difference is zero;
- `median_diff_arcsec`: median of d; `ci95`: its 95 % bootstrap confidence interval
  (scipy.stats.bootstrap, percentile method, 2000 resamples, a fixed generator seed: reproducible);
- `effect_size`: matched-pairs rank-biserial correlation r = (R+ - R-) / (R+ + R-), R+- the sums of the
  ranks of |d_i| over the positive / negative differences (Kerby 2014), in [-1, 1]: -1 when A is
  better (smaller rms) on every scenario, +1 when B is.
"""

from __future__ import annotations

import numpy as np
from scipy import stats

BOOTSTRAP_RESAMPLES = 2000
BOOTSTRAP_SEED = 0


def rank_biserial(d: np.ndarray) -> float:
    d = np.asarray(d, float)
    d = d[d != 0]
    if not len(d):
        return 0.0
    ranks = stats.rankdata(np.abs(d))
    plus, minus = ranks[d > 0].sum(), ranks[d < 0].sum()
    return float((plus - minus) / (plus + minus))


def median_ci(d: np.ndarray, confidence: float = 0.95, n_resamples: int = BOOTSTRAP_RESAMPLES,
              seed: int = BOOTSTRAP_SEED) -> tuple[float, float]:
    d = np.asarray(d, float)
    if len(d) < 2 or np.all(d == d[0]):
        return float(np.median(d)), float(np.median(d))
    res = stats.bootstrap((d,), np.median, confidence_level=confidence, n_resamples=n_resamples,
                          method="percentile", rng=np.random.default_rng(seed), vectorized=True)
    return float(res.confidence_interval.low), float(res.confidence_interval.high)


def wilcoxon_p(a: np.ndarray, b: np.ndarray) -> float:
    d = np.asarray(a, float) - np.asarray(b, float)
    if not np.any(d != 0):
        return 1.0
    return float(stats.wilcoxon(a, b, zero_method="wilcox", alternative="two-sided").pvalue)


def paired_comparison(name_a: str, a: np.ndarray, name_b: str, b: np.ndarray) -> dict:
    """The JSON "pairs" entry of `derot compensators` (rms a - rms b)."""
    a, b = np.asarray(a, float), np.asarray(b, float)
    ok = np.isfinite(a) & np.isfinite(b)
    d = a[ok] - b[ok]
    lo, hi = median_ci(d)
    return {"a": name_a, "b": name_b, "n": int(ok.sum()), "median_diff_arcsec": float(np.median(d)),
            "ci95": [lo, hi], "wilcoxon_p": wilcoxon_p(a[ok], b[ok]), "effect_size": rank_biserial(d)}


def quantiles(x: np.ndarray) -> dict:
    x = np.asarray(x, float)
    x = x[np.isfinite(x)]
    if not len(x):
        return {"p50": None, "p90": None, "max": None}
    return {"p50": float(np.percentile(x, 50)), "p90": float(np.percentile(x, 90)), "max": float(np.max(x))}
