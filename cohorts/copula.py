"""Correlated parameters of a cohort definition: a Gaussian copula over its marginals.

A definition's ``[[correlations]]`` entries give, for pairs of drawn quantities, the correlation
r of their normal scores. Each member draws independent standard normals e from the copula's own
random stream, z = L e (L the Cholesky factor of the correlation matrix R), u = Phi(z), and each
correlated quantity is the u-quantile of its own distribution truncated to [low, high]. So every
marginal stays exactly what its ``[parameters.NAME]`` or ``[body.NAME]`` table says, and only
the dependence is added (Nelsen, An Introduction to Copulas, 2006, section 2.3; the NORTA method
of Cario & Nelson 1997). For normal marginals with little truncation r is also the Pearson
correlation of the values; for lognormal or strongly truncated ones the values' correlation is
a little smaller in magnitude.
"""

from __future__ import annotations

import math
from statistics import NormalDist

import numpy as np

_STANDARD_NORMAL = NormalDist()
_CDF = np.frompyfunc(_STANDARD_NORMAL.cdf, 1, 1)
_QUANTILE = np.frompyfunc(_STANDARD_NORMAL.inv_cdf, 1, 1)
_TINY = 1e-300  # the quantile of 0 or 1 is infinite: probabilities are kept inside (0, 1)


def normal_cdf(x) -> np.ndarray:
    """Phi(x), the standard normal distribution function, elementwise."""
    return _CDF(np.asarray(x, dtype=float)).astype(float)


def normal_quantile(p) -> np.ndarray:
    """Phi^-1(p), elementwise, for p in [0, 1] (clipped just inside)."""
    p = np.clip(np.asarray(p, dtype=float), _TINY, 1.0 - 2.0 ** -53)
    return _QUANTILE(p).astype(float)


def per_member(pair: tuple[float, float], male: np.ndarray) -> np.ndarray:
    """A definition's (female, male) value for each member."""
    return np.where(male, pair[1], pair[0])


def log_scale(mean, sd):
    """(mu, sigma) of log X for a lognormal X of this mean and SD (the definition's
    parametrisation of a lognormal: the value's own mean and SD); value_moments inverts it."""
    sigma = np.sqrt(np.log1p((np.asarray(sd) / np.asarray(mean)) ** 2))
    return np.log(mean) - 0.5 * sigma ** 2, sigma


def value_moments(mu: float, sigma: float) -> tuple[float, float]:
    """(mean, SD) of a lognormal X whose log X is N(mu, sigma): what log_scale inverts."""
    mean = math.exp(mu + 0.5 * sigma ** 2)
    return mean, mean * math.sqrt(math.expm1(sigma ** 2))


def _standardised_bounds(dist, male: np.ndarray):
    """(location, scale, a, b, to_value): the distribution as a standard normal on [a, b]
    mapped by to_value(location + scale z); uniforms have a = b = None."""
    low = per_member(dist.low, male)
    high = per_member(dist.high, male)
    mean = per_member(dist.mean, male)
    sd = per_member(dist.sd, male)
    if dist.distribution == "lognormal":
        mu, sigma = log_scale(mean, sd)
        with np.errstate(divide="ignore"):
            log_low = np.where(low > 0, np.log(np.maximum(low, _TINY)), -np.inf)
        return mu, sigma, (log_low - mu) / sigma, (np.log(high) - mu) / sigma, np.exp
    return mean, sd, (low - mean) / sd, (high - mean) / sd, lambda v: v


def truncated_quantile(dist, male: np.ndarray, u: np.ndarray) -> np.ndarray:
    """The u-quantile of a definition's distribution truncated to its [low, high], per member
    (its sex in ``male``); a relative_to distribution gives the ratio."""
    if dist.distribution == "uniform":
        low = per_member(dist.low, male)
        return low + u * (per_member(dist.high, male) - low)
    location, scale, a, b, to_value = _standardised_bounds(dist, male)
    fa, fb = normal_cdf(a), normal_cdf(b)
    return to_value(location + scale * normal_quantile(fa + u * (fb - fa)))


def truncated_cdf(dist, male: np.ndarray, x: np.ndarray) -> np.ndarray:
    """F(x) of a definition's distribution truncated to its [low, high], per member."""
    x = np.asarray(x, dtype=float)
    if dist.distribution == "uniform":
        low = per_member(dist.low, male)
        return np.clip((x - low) / (per_member(dist.high, male) - low), 0.0, 1.0)
    location, scale, a, b, _ = _standardised_bounds(dist, male)
    with np.errstate(divide="ignore", invalid="ignore"):
        value = np.log(x) if dist.distribution == "lognormal" else x
    fa, fb = normal_cdf(a), normal_cdf(b)
    return np.clip((normal_cdf((value - location) / scale) - fa) / (fb - fa), 0.0, 1.0)


def correlation_matrix(names: tuple[str, ...], pairs) -> np.ndarray:
    """R over ``names`` from (a, b, r) pairs; 1 on the diagonal, 0 for pairs not given."""
    index = {name: i for i, name in enumerate(names)}
    matrix = np.eye(len(names))
    for a, b, r in pairs:
        matrix[index[a], index[b]] = matrix[index[b], index[a]] = r
    return matrix


# A correlation matrix whose smallest eigenvalue is below this makes a parameter (almost) a
# linear function of others: its draws are, and a posterior's chain in that direction cannot
# move; rounding alone leaves eigenvalues of 1e-16, which Cholesky still factors.
MIN_EIGENVALUE = 1e-6


def cholesky_factor(matrix: np.ndarray) -> np.ndarray | None:
    """The lower Cholesky factor of a correlation matrix, None where it is not positive
    definite by a margin (its smallest eigenvalue below MIN_EIGENVALUE)."""
    if not np.linalg.eigvalsh(matrix).min() >= MIN_EIGENVALUE:
        return None
    try:
        return np.linalg.cholesky(matrix)
    except np.linalg.LinAlgError:
        return None


def copula_uniforms(names: tuple[str, ...], factor: np.ndarray, n: int,
                    rng: np.random.Generator) -> dict[str, np.ndarray]:
    """u = Phi(L e) for n members: one array in (0, 1) per correlated name."""
    z = rng.standard_normal((n, len(names))) @ factor.T
    u = normal_cdf(z)
    return {name: u[:, i] for i, name in enumerate(names)}


def log_copula_density(z: np.ndarray, matrix: np.ndarray) -> np.ndarray:
    """log c(u) of the Gaussian copula at normal scores z[row, name] (z = Phi^-1(u)):
    -1/2 z (R^-1 - I) z - 1/2 log det R."""
    inverse = np.linalg.inv(matrix) - np.eye(matrix.shape[0])
    sign, log_det = np.linalg.slogdet(matrix)
    return -0.5 * np.einsum("ij,jk,ik->i", z, inverse, z) - 0.5 * log_det


def is_degenerate(dist) -> bool:
    """True where a distribution draws one value for each sex (a uniform with low = high)."""
    return dist.distribution == "uniform" and all(
        math.isclose(lo, hi) for lo, hi in zip(dist.low, dist.high))
