"""Draw a cohort's varying parameters from its definition: one array per parameter."""

from __future__ import annotations

import numpy as np

from popsim.cohorts.copula import (
    cholesky_factor, copula_uniforms, log_scale, per_member, truncated_quantile,
)
from popsim.cohorts.spec import CohortSpec, ParameterDistribution
from popsim.model.body import complete_body
from popsim.errors import InputError
from popsim.model.parameters import PARAMETER_INDEX

MAX_REDRAWS = 200


def draw_distribution(dist: ParameterDistribution, male: np.ndarray,
                      rng: np.random.Generator) -> np.ndarray:
    """One draw of a definition's distribution per member (its sex in ``male``), truncated to
    its range; a relative_to distribution gives the ratio."""
    with np.errstate(over="ignore", invalid="ignore"):  # a non-finite draw is redrawn
        return _draw_truncated(dist, male, rng)


def _draw_truncated(dist: ParameterDistribution, male: np.ndarray,
                    rng: np.random.Generator) -> np.ndarray:
    low = per_member(dist.low, male)
    high = per_member(dist.high, male)
    if dist.distribution == "uniform":
        return rng.uniform(low, high)
    mean = per_member(dist.mean, male)
    sd = per_member(dist.sd, male)
    if dist.distribution == "lognormal":
        mu, sigma = log_scale(mean, sd)

        def draw(index):
            return np.exp(rng.normal(mu[index], sigma[index]))
    else:
        def draw(index):
            return rng.normal(mean[index], sd[index])
    values = draw(np.arange(male.size))
    for _ in range(MAX_REDRAWS):  # truncation by redrawing what falls outside [low, high]
        outside = np.flatnonzero(~((values >= low) & (values <= high)))  # NaN too
        if outside.size == 0:
            return values
        values[outside] = draw(outside)
    raise InputError(f"{dist.section}.{dist.name}.low",
                     "a range holding a fair share of the distribution", (dist.low, dist.high))


def _draw(dist: ParameterDistribution, male: np.ndarray, rng: np.random.Generator,
          uniforms: dict[str, np.ndarray] | None) -> np.ndarray:
    """One member's draw of ``dist``; a correlated one (in ``uniforms``, copula_uniforms) is
    its quantile at the copula's u. The independent draw is made either way, so that a
    correlation changes only the quantities it names."""
    draw = draw_distribution(dist, male, rng)
    if uniforms is not None and dist.name in uniforms:
        draw = truncated_quantile(dist, male, uniforms[dist.name])
    return draw


def correlated_uniforms(spec: CohortSpec, n: int,
                        rng: np.random.Generator) -> dict[str, np.ndarray] | None:
    """The copula's u for n members (cohorts/copula.py), None for a definition without
    [[correlations]]."""
    if not spec.correlations:
        return None
    return copula_uniforms(spec.correlated, cholesky_factor(spec.correlation_matrix()), n, rng)


def sample_body(spec: CohortSpec, male: np.ndarray, rng: np.random.Generator,
                uniforms: dict[str, np.ndarray] | None = None) -> dict[str, np.ndarray]:
    """Height, weight and body-mass index of the members (popsim.model.body.complete_body: the
    definition draws height and one of the other two; NaN where it draws none)."""
    drawn: dict[str, np.ndarray] = {}
    for dist in spec.body:
        draw = _draw(dist, male, rng, uniforms)
        if dist.relative_to is not None:
            draw = draw * drawn[dist.relative_to]
        drawn[dist.name] = draw
    return complete_body(drawn, male.size)


def sample_ejection_share(spec: CohortSpec, male: np.ndarray, rng: np.random.Generator,
                          uniforms: dict[str, np.ndarray] | None = None) -> np.ndarray | None:
    """Each member's ejection share at 60 beats/min where the definition's timing law draws
    it (cohorts/timing.py), else None (the law's own share for every member)."""
    if spec.timing is None or spec.timing.share_distribution is None:
        return None
    return _draw(spec.timing.share_distribution, male, rng, uniforms)


def sample(spec: CohortSpec, n: int, rng: np.random.Generator, nominal: np.ndarray,
           uniforms: dict[str, np.ndarray] | None = None
           ) -> tuple[np.ndarray, dict[str, np.ndarray]]:
    """Sex (True: male) and the varying parameters of n members, in the definition's order;
    the correlated ones at the copula's ``uniforms`` (correlated_uniforms).

    A ``relative_to`` parameter is its draw times the other parameter (its sampled value, or
    its nominal one when that is not varied)."""
    male = rng.random(n) < spec.male_fraction
    draws = {dist.name: _draw(dist, male, rng, uniforms) for dist in spec.parameters}
    return male, parameter_values(spec, draws, nominal)


def parameter_values(spec: CohortSpec, draws: dict[str, np.ndarray],
                     nominal: np.ndarray) -> dict[str, np.ndarray]:
    """The parameters of the definition's draws, in its order: a ``relative_to`` parameter is
    its draw times the other parameter (its value here, or its nominal one when that is not
    varied)."""
    values: dict[str, np.ndarray] = {}
    for dist in spec.parameters:
        draw = draws[dist.name]
        if dist.relative_to is not None:
            base = values.get(dist.relative_to)
            if base is None:
                base = np.full(draw.shape, nominal[PARAMETER_INDEX[dist.relative_to]])
            draw = draw * base
        values[dist.name] = draw
    return values
