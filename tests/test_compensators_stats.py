"""The paired statistics of `derot compensators` against independent computations."""

import itertools

import numpy as np
import pytest
from scipy import stats

from jaxsim.rl.stats import median_ci, paired_comparison, quantiles, rank_biserial, wilcoxon_p


def exact_signed_rank_p(d):
    """Two-sided p of the signed-rank statistic by enumerating all 2^n sign assignments (no ties, no zeros)."""
    ranks = stats.rankdata(np.abs(d))
    w_obs = ranks[d > 0].sum()
    total = ranks.sum()
    ws = np.array([sum(r for r, s in zip(ranks, signs, strict=True) if s)
                   for signs in itertools.product([0, 1], repeat=len(d))])
    dev = abs(w_obs - total / 2)
    return np.mean(np.abs(ws - total / 2) >= dev - 1e-12)


def test_wilcoxon_p_equals_the_enumerated_exact_distribution():
    rng = np.random.default_rng(0)
    for n in (6, 9, 12):
        b = rng.uniform(0.01, 0.05, n)
        a = b + rng.normal(0.004, 0.01, n)
        assert wilcoxon_p(a, b) == pytest.approx(exact_signed_rank_p(a - b), rel=1e-9)


def test_wilcoxon_known_answers():
    # all n = 10 differences of one sign: the exact two-sided p is 2 / 2^10
    b = np.linspace(1.0, 2.0, 10)
    assert wilcoxon_p(b - np.arange(1, 11) * 0.01, b) == pytest.approx(2 / 1024, rel=1e-12)
    assert wilcoxon_p(b, b) == 1.0  # no difference at all


def test_rank_biserial_equals_walsh_average_sign_balance():
    """Independent form: R+ = number of positive Walsh averages (d_i + d_j)/2, i <= j (no ties, no zeros)."""
    rng = np.random.default_rng(1)
    for _ in range(5):
        d = rng.normal(0.3, 1.0, 15)
        walsh = np.array([(d[i] + d[j]) / 2 for i in range(len(d)) for j in range(i, len(d))])
        expected = (np.sum(walsh > 0) - np.sum(walsh < 0)) / len(walsh)
        assert rank_biserial(d) == pytest.approx(expected, abs=1e-12)
    assert rank_biserial(np.array([-1.0, -2.0, -0.5])) == -1.0
    assert rank_biserial(np.array([0.0, 0.0])) == 0.0


def test_bootstrap_ci_matches_the_exact_bootstrap_distribution_of_the_median():
    """n = 5: all 5^5 equally likely resamples enumerated; the 2.5 / 97.5 % quantiles of their medians."""
    d = np.array([-0.3, -0.1, 0.05, 0.2, 0.6])
    meds = np.sort([np.median(d[list(idx)]) for idx in itertools.product(range(5), repeat=5)])
    lo, hi = np.quantile(meds, 0.025), np.quantile(meds, 0.975)
    # precondition: 0.025 and 0.975 are not at a jump of the exact distribution's CDF (else the
    # Monte-Carlo percentile could land on either neighbour)
    cdf = {v: np.mean(meds <= v) for v in d}
    assert all(abs(c - 0.025) > 0.01 and abs(c - 0.975) > 0.01 for c in cdf.values())
    assert median_ci(d) == (pytest.approx(lo), pytest.approx(hi))


def test_pair_entry_when_a_is_better_everywhere():
    b = np.linspace(0.01, 0.02, 40)
    a = b - 0.001 * (1 + np.arange(40) / 100)  # distinct differences: no ties, the exact distribution (n <= 50)
    q = paired_comparison("A", a, "B", b)
    assert q["median_diff_arcsec"] == pytest.approx(np.median(a - b))
    lo, hi = q["ci95"]
    assert -0.0014 < lo <= q["median_diff_arcsec"] <= hi < -0.001
    assert q["effect_size"] == -1.0
    assert q["wilcoxon_p"] == pytest.approx(2 / 2**40, rel=1e-6)
    assert set(q) == {"a", "b", "n", "median_diff_arcsec", "ci95", "wilcoxon_p", "effect_size"}


def test_quantiles():
    x = np.arange(1.0, 101.0)
    assert quantiles(x) == {"p50": 50.5, "p90": pytest.approx(90.1), "max": 100.0}
