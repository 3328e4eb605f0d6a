"""Interval estimates for ratios: Wilson for one scenario, a stratified Wilson for the suite."""

from __future__ import annotations

import math

Z95 = 1.959963984540054  # two-sided 95% normal quantile


def wilson(successes: int, n: int, z: float = Z95) -> tuple[float, float]:
    """Wilson score interval of a binomial proportion; (0, 1) with no trials."""
    if n <= 0:
        return 0.0, 1.0
    return _wilson_from(successes / n, n, z)


def _wilson_from(p: float, n: float, z: float) -> tuple[float, float]:
    z2 = z * z
    centre = (p + z2 / (2 * n)) / (1 + z2 / n)
    half = z * math.sqrt(p * (1 - p) / n + z2 / (4 * n * n)) / (1 + z2 / n)
    return max(0.0, centre - half), min(1.0, centre + half)


def stratified_wilson(counts: list[tuple[int, int, bool]], z: float = Z95) -> tuple[float, float]:
    """95% interval of the mean of per-stratum ratios ``x / n`` (each stratum weighted equally).

    ``counts``: ``(x, n, exact)`` per stratum; an exact stratum (a deterministic scenario, whose
    ratio is known, not sampled) adds no variance. Wilson's interval at Kish's effective sample
    size ``p (1 - p) / Var``, the variance of the stratified mean taken from Agresti-Coull
    estimates ``(x + 2) / (n + 4)`` so that a stratum at 0/n or n/n still carries uncertainty.
    """
    strata = [(x, n, exact) for x, n, exact in counts if n > 0]
    if not strata:
        return 0.0, 1.0
    k = len(strata)
    p = sum(x / n for x, n, _ in strata) / k
    sampled = [((x + 2) / (n + 4), n + 4) for x, n, exact in strata if not exact]
    if not sampled:
        return p, p
    variance = sum(q * (1 - q) / m for q, m in sampled) / (k * k)
    q_mean = (sum(q for q, _ in sampled) + sum(x / n for x, n, exact in strata if exact)) / k
    n_eff = q_mean * (1 - q_mean) / variance
    return _wilson_from(p, n_eff, z)
