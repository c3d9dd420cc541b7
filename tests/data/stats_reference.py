"""Reference values of tests/stats.rs, computed with scipy and statsmodels:

    python3 -m venv /tmp/scipy && /tmp/scipy/bin/pip install scipy statsmodels
    /tmp/scipy/bin/python tests/data/stats_reference.py
"""
import numpy as np
import scipy
import statsmodels
from scipy import stats
from statsmodels.stats.multitest import multipletests

print(f"# scipy {scipy.__version__}, statsmodels {statsmodels.__version__}")
a = np.array([0.74, 0.61, 0.90, 0.55, 0.82])
b = np.array([0.52, 0.66, 0.41, 0.43, 0.60])
for name, x in [("a", a), ("b", b)]:
    m, se = x.mean(), stats.sem(x)
    lo, hi = stats.t.interval(0.95, len(x) - 1, loc=m, scale=se)
    print(f"ci95 {name}: mean {float(m)!r} se {float(se)!r} -> ({float(lo)!r}, {float(hi)!r})")
t = stats.ttest_rel(a, b)
ci = t.confidence_interval(0.95)
print(f"paired t a-b: t {float(t.statistic)!r} p {float(t.pvalue)!r} ci ({float(ci.low)!r}, {float(ci.high)!r})")
perm = stats.permutation_test(
    (a, b), lambda x, y: np.mean(x - y), permutation_type="samples",
    n_resamples=np.inf, alternative="two-sided")
print(f"sign-flip a-b: p {float(perm.pvalue)!r}")
d7 = np.array([1.2, -0.4, 2.5, 0.8, 1.9, -0.2, 1.1])
perm7 = stats.permutation_test(
    (d7,), np.mean, permutation_type="samples", n_resamples=np.inf, alternative="two-sided")
t7 = stats.ttest_1samp(d7, 0.0)
print(f"d7: sign-flip p {float(perm7.pvalue)!r}; t {float(t7.statistic)!r} p {float(t7.pvalue)!r}")
p = [0.01, 0.04, 0.03, 0.005, 0.5]
print(f"holm {p}: {[float(x) for x in multipletests(p, method='holm')[1]]!r}")
