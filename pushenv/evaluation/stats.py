"""Statistics for success counts: Wilson intervals and exact tests on the same seeds.

Every policy of a protocol runs on the same seeds, so two policies' outcomes come in pairs and
the right test of "A succeeds more often than B" is McNemar's exact test on the discordant
pairs (episodes where exactly one of them succeeded). For a per-episode number such as the
return (time, with a failure's cost) the paired permutation test compares the mean
(``paired_permutation_test``). Fisher's exact test treats the two
samples as independent; it is here for comparing against the paper's numbers (Table 2), where
only counts are known. Pure Python and numpy: no scipy needed at run time.
"""

from __future__ import annotations

import math
import numbers
from collections.abc import Sequence
from typing import Any

import numpy as np

__all__ = [
    "Z95",
    "wilson_interval",
    "mcnemar_exact",
    "fisher_exact",
    "discordant_pairs",
    "paired_permutation_test",
    "permutation_floor",
    "PERMUTATIONS",
]

Z95 = 1.959963984540054  # two-sided 95 % quantile of the standard normal


def _is_integer(value: Any) -> bool:
    """A Python or numpy integer (counts summed with numpy are np.int64), not a bool."""
    return isinstance(value, numbers.Integral) and not isinstance(value, (bool, np.bool_))


def _check_counts(successes: int, n: int) -> None:
    if isinstance(successes, (bool, np.bool_)) or isinstance(n, (bool, np.bool_)):
        raise TypeError("counts must be integers, not bools")
    if not (_is_integer(successes) and _is_integer(n)):
        raise TypeError(f"counts must be integers, got successes={successes!r}, n={n!r}")
    if n < 0 or not 0 <= successes <= n:
        raise ValueError(f"need 0 <= successes <= n, got successes={successes}, n={n}")


def wilson_interval(successes: int, n: int, z: float = Z95) -> tuple[float, float]:
    """Wilson score interval (default 95 %) for a binomial proportion ``successes / n``.

    Unlike the normal (Wald) interval it stays inside [0, 1] and is sensible at 0/n and n/n.
    ``n = 0`` gives the uninformative (0, 1).
    """
    _check_counts(successes, n)
    if n == 0:
        return 0.0, 1.0
    p = successes / n
    z2 = z * z
    denom = 1.0 + z2 / n
    centre = (p + z2 / (2 * n)) / denom
    half = z / denom * math.sqrt(p * (1.0 - p) / n + z2 / (4.0 * n * n))
    low = 0.0 if successes == 0 else max(0.0, centre - half)  # exact ends: no rounding past p
    high = 1.0 if successes == n else min(1.0, centre + half)
    return min(low, p), max(high, p)


def discordant_pairs(a: Sequence[bool], b: Sequence[bool]) -> tuple[int, int]:
    """``(n_a_only, n_b_only)``: paired episodes where only ``a``, resp. only ``b``, succeeded."""
    if len(a) != len(b):
        raise ValueError(f"paired outcomes must have the same length, got {len(a)} and {len(b)}")
    a_only = sum(1 for x, y in zip(a, b) if x and not y)
    b_only = sum(1 for x, y in zip(a, b) if y and not x)
    return a_only, b_only


MCNEMAR_EXACT_MAX = 20_000  # discordant pairs summed exactly (about 0.1 s at the bound)


def mcnemar_exact(a_only: int, b_only: int) -> float:
    """Two-sided exact McNemar p-value from the discordant counts.

    Under the null hypothesis each discordant pair favours either side with probability 1/2,
    so the smaller count is Binomial(a_only + b_only, 1/2); p = 2 P(X <= min), capped at 1.
    Exact integer arithmetic up to ``MCNEMAR_EXACT_MAX`` discordant pairs (one rounding, at the
    end), log-space sums beyond (relative error about 1e-12): never an overflow, at any count.
    """
    for name, value in (("a_only", a_only), ("b_only", b_only)):
        if not _is_integer(value) or value < 0:
            raise ValueError(f"{name} must be a non-negative integer, got {value!r}")
    a_only, b_only = int(a_only), int(b_only)  # exact Python integers below, never np.int64's overflow
    n = a_only + b_only
    if n == 0:
        return 1.0
    k = min(a_only, b_only)
    if n <= MCNEMAR_EXACT_MAX:
        term = total = 1  # C(n, 0)
        for i in range(1, k + 1):
            term = term * (n - i + 1) // i
            total += term
        return min(1.0, (2 * total) / (1 << n))  # int / int: correctly rounded, however large

    # log C(n, i) - n log 2, summed from the largest term (i = k, as k <= n / 2) down
    def log_term(i: int) -> float:
        return math.lgamma(n + 1) - math.lgamma(i + 1) - math.lgamma(n - i + 1) - n * math.log(2.0)

    top = log_term(k)
    total_f, ratio, i = 0.0, 1.0, k
    while i >= 0 and ratio > 1e-18 * total_f:
        total_f += ratio
        ratio *= i / (n - i + 1)  # C(n, i-1) / C(n, i)
        i -= 1
    return min(1.0, 2.0 * math.exp(top + math.log(total_f)))


def fisher_exact(successes_a: int, n_a: int, successes_b: int, n_b: int) -> float:
    """Two-sided Fisher exact p-value for two independent success counts.

    Sums the hypergeometric probabilities of all tables with the same margins that are no more
    likely than the observed one (the convention of R and scipy).
    """
    _check_counts(successes_a, n_a)
    _check_counts(successes_b, n_b)
    total_success = successes_a + successes_b
    total = n_a + n_b
    if total == 0:
        return 1.0

    def prob(x: int) -> float:
        return math.comb(n_a, x) * math.comb(n_b, total_success - x) / math.comb(total, total_success)

    lo, hi = max(0, total_success - n_b), min(n_a, total_success)
    observed = prob(successes_a)
    p = sum(q for q in (prob(x) for x in range(lo, hi + 1)) if q <= observed * (1.0 + 1e-7))
    return min(1.0, p)


PERMUTATIONS = 20_000  # sign flips drawn by ``paired_permutation_test``


def paired_permutation_test(
    a: Sequence[float], b: Sequence[float], resamples: int = PERMUTATIONS, seed: int = 0
) -> tuple[float, float]:
    """``(mean(a - b), p)``: two-sided paired permutation (sign-flip) test of a zero mean difference.

    Under the null hypothesis each pair's difference is as likely to have either sign. With at
    most log2(``resamples``) nonzero differences every sign pattern is enumerated (exact p);
    otherwise the observed mean is compared with those of ``resamples`` seeded random flips
    (the same data give the same p), p = (1 + hits) / (1 + resamples), so p >= 1 / (1 +
    resamples) (``permutation_floor``). Unlike a sign test it weighs each pair by its size: a
    failure's cost counts in full against many one-step gains, as in an expected return.
    """
    if len(a) != len(b):
        raise ValueError(f"paired values must have the same length, got {len(a)} and {len(b)}")
    x = np.asarray(a, dtype=np.float64) - np.asarray(b, dtype=np.float64)
    if x.ndim != 1:
        raise ValueError(f"paired values must be flat sequences, got shape {x.shape}")
    if not np.isfinite(x).all():
        raise ValueError("paired_permutation_test: values must be finite")
    if isinstance(resamples, bool) or not isinstance(resamples, int) or resamples < 1:
        raise ValueError(f"resamples must be an int >= 1, got {resamples!r}")
    nonzero = x[x != 0.0]
    if nonzero.size == 0:
        return 0.0, 1.0
    observed = float(x.mean())
    limit = abs(float(nonzero.sum())) * (1 - 1e-12)  # |sum| of the observed signs, rounding-tolerant
    if 2**nonzero.size <= resamples:
        patterns = (np.arange(2**nonzero.size)[:, None] >> np.arange(nonzero.size)[None, :]) & 1
        sums = (2 * patterns - 1) @ nonzero
        return observed, float(np.count_nonzero(np.abs(sums) >= limit)) / 2**nonzero.size
    rng = np.random.default_rng(seed)
    hits = 0
    for start in range(0, resamples, 1000):  # chunks: memory n x 1000
        k = min(1000, resamples - start)
        signs = rng.integers(0, 2, size=(k, nonzero.size), dtype=np.int8) * 2 - 1
        hits += int(np.count_nonzero(np.abs(signs @ nonzero) >= limit))
    return observed, (1 + hits) / (1 + resamples)


def permutation_floor(resamples: int = PERMUTATIONS) -> float:
    """The smallest p ``paired_permutation_test`` reports when it samples: 1 / (1 + resamples)."""
    return 1.0 / (1 + resamples)


def mcnemar_power(n: int, p_a: float, p_b: float, alpha: float = 0.05) -> float:
    """Power of ``mcnemar_exact`` at level ``alpha`` on ``n`` paired episodes whose success rates
    are ``p_a`` and ``p_b``, the two outcomes of an episode independent.

    Independence gives the most discordant pairs for the two rates (positively correlated
    outcomes give fewer, and more power), so this is the power to plan a protocol's size with.
    Exact: the discordant count D ~ Binomial(n, p_a (1 - p_b) + (1 - p_a) p_b) and, given D = d,
    A's share ~ Binomial(d, p_a (1 - p_b) / that); the power sums the probability of every
    (d, share) whose exact p-value is <= ``alpha``.
    """
    if not _is_integer(n) or n < 1:
        raise ValueError(f"n must be an integer >= 1, got {n!r}")
    n = int(n)
    for name, value in (("p_a", p_a), ("p_b", p_b), ("alpha", alpha)):
        if not 0.0 <= value <= 1.0:
            raise ValueError(f"{name} must be in [0, 1], got {value!r}")
    a_only, b_only = p_a * (1.0 - p_b), (1.0 - p_a) * p_b
    discordant = a_only + b_only
    if discordant == 0.0:
        return 0.0
    share = a_only / discordant

    def log_pmf(k: int, m: int, p: float) -> float:
        if p in (0.0, 1.0):
            return 0.0 if k == (m if p == 1.0 else 0) else -math.inf
        return (
            math.lgamma(m + 1)
            - math.lgamma(k + 1)
            - math.lgamma(m - k + 1)
            + k * math.log(p)
            + (m - k) * math.log(1 - p)
        )

    power = 0.0
    for d in range(1, n + 1):
        weight = math.exp(log_pmf(d, n, discordant))
        if weight < 1e-15 and d > n * discordant:
            break
        # the exact test rejects the shares b with p <= alpha: both tails, found from the centre out
        tail, limit = 0.0, 0
        pmf0 = [math.comb(d, i) / 2.0**d for i in range(d + 1)] if d <= 1000 else None
        for b in range(d // 2 + 1):
            tail += pmf0[b] if pmf0 is not None else math.exp(log_pmf(b, d, 0.5))
            if min(1.0, 2.0 * tail) > alpha:
                break
            limit = b + 1  # shares 0 .. limit - 1 (and d - limit + 1 .. d) are rejected
        if limit:
            power += weight * sum(
                math.exp(log_pmf(b, d, share)) + math.exp(log_pmf(d - b, d, share)) for b in range(limit)
            )
    return min(power, 1.0)
