"""95 % confidence intervals for the held-out figures: proportions and event rates.

- `proportion_ci(k, n)`: the exact (Clopper-Pearson) interval of a proportion k / n. It never
  claims more than the rows can show: with 313 rows and no error at all the lower bound is
  98.8 %, so a 99.75 % goal can be reached on 313 rows but not demonstrated.
- `rate_ci(count, exposure)`: the exact (Garwood) Poisson interval of `count` events in
  `exposure` units (false commands in minutes of stream), as events per unit.
"""

from __future__ import annotations

from scipy.stats import beta, chi2


def proportion_ci(k: int, n: int, level: float = 0.95) -> tuple[float, float] | None:
    """(low, high) of the proportion k / n (None when n = 0)."""
    if n <= 0:
        return None
    if not 0 <= k <= n:
        raise ValueError(f"need 0 <= k <= n, got k={k}, n={n}")
    a = (1.0 - level) / 2.0
    lo = 0.0 if k == 0 else float(beta.ppf(a, k, n - k + 1))
    hi = 1.0 if k == n else float(beta.ppf(1.0 - a, k + 1, n - k))
    return lo, hi


def rate_ci(count: int, exposure: float, level: float = 0.95) -> tuple[float, float] | None:
    """(low, high) events per unit of `count` events seen in `exposure` units (None if 0)."""
    if exposure <= 0:
        return None
    if count < 0:
        raise ValueError(f"count must be >= 0, got {count}")
    a = (1.0 - level) / 2.0
    lo = 0.0 if count == 0 else float(chi2.ppf(a, 2 * count)) / 2.0
    hi = float(chi2.ppf(1.0 - a, 2 * count + 2)) / 2.0
    return lo / exposure, hi / exposure
