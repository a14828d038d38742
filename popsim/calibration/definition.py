"""A cohort definition fitted to a real population (popsim calibrate definition): a generator
whose unweighted draws match published statistics, where calibrate population leaves weights.
The numerics only: weights in, a definition's text out, no files and no printing (the run,
with its files and its words, is calibration/definition_run.py).

One step: weight a cohort to the targets (maximum-entropy weights, calibration/population.py);
fit each chosen parameter's weighted draws by maximum likelihood in the definition's families,
truncated to the wide range it was explored on (fit_marginal); fit their dependence as a
Gaussian copula on the normal scores of the fitted marginals (fit_copula). Then draw a cohort
from the new definition and weight it again (calibrate_definition): where the weights are near
equal (effective sample size near the cohort's size) the definition needs none, otherwise the
step repeats from the new cohort. docs/population.md argues the method and shows what it gives.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Callable

import numpy as np
import pandas as pd
from scipy import optimize, special

from popsim.analysis.statistics import weighted_mean_sd
from popsim.calibration.population import PopulationFit, applicable, fit_population, selected
from popsim.calibration.toml_text import definition_text
from popsim.cohorts.copula import cholesky_factor, normal_quantile, truncated_cdf, value_moments
from popsim.cohorts.spec import CohortSpec, ParameterDistribution, parse_spec
from popsim.errors import InputError, RunFailed
from popsim.model.defaults import ACCEPT_SHARE

FAMILIES = ("normal", "lognormal")
CORRELATION_DIGITS = 3
MIN_CORRELATION = 0.02   # normal-score correlations smaller than this are left out (noise)
SHARED_SLACK = 0.02      # of a standardised moment: how far groups' populations may differ


@dataclass(frozen=True)
class FittedMarginal:
    name: str
    distribution: str
    mean: tuple[float, float]  # (female, male), as the definition writes a distribution:
    sd: tuple[float, float]    # the value's own mean and SD
    log_likelihood: float      # per unit weight, in the value's own units


def fittable(spec: CohortSpec) -> list[str]:
    """The quantities calibrate definition fits by default: those a wide definition spreads
    uniformly over a range (its widened ones, the timing law's ejection share among them
    where it is drawn), not a ratio to another, not fixed."""
    return [d.name for d in spec.drawn
            if d.distribution == "uniform" and d.relative_to is None
            and any(lo < hi for lo, hi in zip(d.low, d.high))]


def coupled_body(spec: CohortSpec, names: list[str]) -> list[str]:
    """The body size the copula couples to the fitted quantities though their marginals stay
    the wide definition's: the [body] quantities drawn in their own units, with a spread, and
    not fitted themselves. Why: stroke volume is indexed to body surface area, and a body
    drawn apart from the heart gives the index the spread of both (docs/population.md)."""
    return [d.name for d in spec.body if d.name not in names and d.relative_to is None
            and any(lo < hi for lo, hi in zip(d.low, d.high))]


def check_fit_names(spec: CohortSpec, names: list[str]) -> list[str]:
    drawn = {d.name: d for d in spec.drawn}
    for name in names:
        if name not in drawn:
            raise InputError("fit", "names the wide definition draws (" + ", ".join(drawn)
                             + ")", name)
        if drawn[name].relative_to is not None:
            raise InputError("fit", f"parameters drawn in their own units ({name} is a ratio "
                             f"to {drawn[name].relative_to})", name)
        if not all(math.isfinite(v) for v in drawn[name].low + drawn[name].high):
            raise InputError("fit", f"parameters with a finite range (give {name} low and "
                             "high in the wide definition)", name)
    if not names:
        raise InputError("fit", "at least one parameter to fit")
    return names


def _truncated_log_likelihood(y: np.ndarray, w: np.ndarray, mu: float, sigma: float,
                              a: float, b: float) -> float:
    """Weighted mean log density of y under N(mu, sigma) truncated to [a, b]."""
    mass = special.ndtr((b - mu) / sigma) - special.ndtr((a - mu) / sigma)
    z = (y - mu) / sigma
    return float(np.sum(w * (-0.5 * z ** 2)) - math.log(sigma) - math.log(max(mass, 1e-300))
                 - 0.5 * math.log(2 * math.pi))


def _fit_family(family: str, x: np.ndarray, w: np.ndarray, low: float,
                high: float) -> tuple[float, float, float] | None:
    """(mean, sd, log likelihood) of the weighted maximum-likelihood fit of x in one family
    truncated to [low, high]; None where the family cannot describe x there."""
    if family == "lognormal" and not (low > 0 or np.all(x > 0)):
        return None
    y = np.log(x) if family == "lognormal" else x
    a = (math.log(low) if low > 0 else -math.inf) if family == "lognormal" else low
    b = math.log(high) if family == "lognormal" else high
    m0, s0 = weighted_mean_sd(y, w)
    span = float(np.ptp(y)) or 1.0

    def objective(p):
        return -_truncated_log_likelihood(y, w, p[0], math.exp(p[1]), a, b)

    lo_mu = a if math.isfinite(a) else m0 - 10 * span
    hi_mu = b if math.isfinite(b) else m0 + 10 * span
    result = optimize.minimize(objective, [m0, math.log(max(s0, 1e-6 * span))],
                               method="L-BFGS-B", bounds=[(lo_mu, hi_mu), (
                                   math.log(1e-4 * span), math.log(10 * span))])
    mu, sigma = float(result.x[0]), math.exp(result.x[1])
    log_likelihood = -float(result.fun)
    if family == "normal":
        return mu, sigma, log_likelihood
    mean, sd = value_moments(mu, sigma)
    if not low <= mean <= high:  # the definition needs the mean inside the range
        return None
    return mean, sd, log_likelihood - float(np.sum(w * y))


def fit_marginal(name: str, x: np.ndarray, w: np.ndarray, low, high, male=None,
                 families=FAMILIES) -> FittedMarginal:
    """The weighted maximum-likelihood fit of x (weights w) among ``families``, each truncated
    to [low, high]; the family of the higher likelihood, in x's units (a lognormal's includes
    its Jacobian, so the two compare). With ``male`` (each member's sex) and (female, male)
    pairs of low and high, each sex is fitted on its own members, in one family."""
    w = np.asarray(w, dtype=float)
    if male is None:
        low, high, male = (low, low), (high, high), np.zeros(x.size, dtype=bool)
        groups = [np.ones(x.size, dtype=bool)]
    else:
        groups = [~male, male]
    best = None
    for family in families:
        fits = [_fit_family(family, x[g], w[g] / w[g].sum(), low[i], high[i])
                for i, g in enumerate(groups)]
        if any(f is None for f in fits):
            continue
        if len(fits) == 1:
            fits = fits * 2
        shares = [w[g].sum() / w.sum() for g in groups] if len(groups) == 2 else [0.5, 0.5]
        total = sum(share * f[2] for share, f in zip(shares, fits))
        fitted = FittedMarginal(name, family, (fits[0][0], fits[1][0]),
                                (fits[0][1], fits[1][1]), total)
        if best is None or fitted.log_likelihood > best.log_likelihood:
            best = fitted
    return best


def _distribution(fit: FittedMarginal, wide: ParameterDistribution) -> ParameterDistribution:
    return ParameterDistribution(fit.name, fit.distribution, fit.mean, fit.sd, wide.low,
                                 wide.high, None, "", wide.section)


def by_sex(dist: ParameterDistribution) -> bool:
    """Whether a wide distribution differs between the sexes (so its fit is by sex too)."""
    return any(a != b for a, b in (dist.mean, dist.sd, dist.low, dist.high)
               if not (math.isnan(a) and math.isnan(b)))


SCORE_CLIP = 1e-12  # F(x) kept in [SCORE_CLIP, 1 - SCORE_CLIP]: scores within +-7.03


def normal_scores(dist: ParameterDistribution, male: np.ndarray, x: np.ndarray) -> np.ndarray:
    """Phi^-1(F(x)) under a fitted truncated marginal: the coordinates of the copula. A member
    at or past the fitted marginal's truncation (F of 0 or 1, which the wide range allows) has
    a finite score at the edge: an infinite one would make every correlation with it
    infinite."""
    return normal_quantile(np.clip(truncated_cdf(dist, male, x), SCORE_CLIP, 1 - SCORE_CLIP))


def fit_copula(scores: np.ndarray, w: np.ndarray, names) -> np.ndarray:
    """The weighted correlation matrix of normal scores [member, name] (the names of its
    columns), rounded to CORRELATION_DIGITS, small entries set to 0, shrunk towards the
    identity until it is positive definite; RunFailed where the weights leave a name no
    spread (no correlation is defined)."""
    w = np.asarray(w, dtype=float) / np.sum(w)
    centred = scores - w @ scores
    covariance = (centred * w[:, None]).T @ centred
    sd = np.sqrt(np.diag(covariance))
    if not (np.isfinite(covariance).all() and (sd > 0).all()):
        flat = [name for name, s in zip(names, sd) if not s > 0] or list(names)
        raise RunFailed("the targets cannot be met from this wide cohort: its weights leave "
                        "no spread in " + ", ".join(flat) + " (a wider cohort, or targets "
                        "nearer what it draws, would)")
    r = covariance / np.outer(sd, sd)
    r = np.round(r, CORRELATION_DIGITS)
    r[np.abs(r) < MIN_CORRELATION] = 0.0
    np.fill_diagonal(r, 1.0)
    while cholesky_factor(r) is None:
        r = np.round(0.95 * r, CORRELATION_DIGITS)
        np.fill_diagonal(r, 1.0)
    return r


@dataclass(frozen=True)
class FittedDefinition:
    text: str
    spec: CohortSpec
    marginals: tuple[FittedMarginal, ...]
    correlation: np.ndarray
    male_fraction: float | None


def fit_definition(wide: CohortSpec, table: pd.DataFrame, fit: PopulationFit,
                   covered: np.ndarray, names: list[str], provenance: str,
                   male_fraction_wanted: bool, couple_body: bool = False) -> FittedDefinition:
    """The definition that draws ``names`` as the weighted members of ``table`` (the rows
    ``covered`` by a targets file, weights from ``fit``) fall, everything else as ``wide``
    draws it (with ``couple_body``, body size in the copula too: coupled_body);
    ``provenance`` says in each fitted source how the number was obtained."""
    rows = covered & fit.usable
    w = fit.weight[rows]
    if w.sum() <= 0:
        raise InputError("targets", "populations that some usable members belong to")
    male = (table["sex"].astype(str) == "male").to_numpy()[rows]
    drawn = {d.name: d for d in wide.drawn}
    marginals, scores = [], []
    for name in names:
        x = table[name].to_numpy(dtype=float)[rows]
        d = drawn[name]
        fitted = fit_marginal(name, x, w, d.low, d.high, male) if by_sex(d) else \
            fit_marginal(name, x, w, d.low[0], d.high[0])
        marginals.append(fitted)
        scores.append(normal_scores(_distribution(fitted, d), male, x))
    coupled = coupled_body(wide, names) if couple_body else []
    for name in coupled:  # body size keeps its marginal; only its correlations are fitted
        scores.append(normal_scores(drawn[name], male, table[name].to_numpy(float)[rows]))
    copula_names = names + coupled
    correlation = fit_copula(np.column_stack(scores), w, copula_names) \
        if len(copula_names) > 1 else \
        np.eye(1)
    share = float(np.sum(w * male) / np.sum(w)) if male_fraction_wanted else None
    text = definition_text(wide, marginals, copula_names, correlation, share, provenance)
    return FittedDefinition(text, parse_spec(text, "the fitted definition"), tuple(marginals),
                            correlation, share)


def shared_population(table: pd.DataFrame, groups: list[np.ndarray], names: list[str],
                      slack: float = SHARED_SLACK) -> tuple[np.ndarray, np.ndarray] | None:
    """Constraints that make the weighted members of every group one population in the
    fitted parameters, as the definition draws them at every grade and sex: each group's
    weighted means and second moments of the standardised log parameters equal the first
    group's, and each group keeps its share of the weight. None for a single group.

    Why: a targets file constrains only the members it describes, and only in what it
    measures; without these, a group measured in fewer observables keeps the prior's
    spread in the others, and pooling the groups into one definition mixes that spread in."""
    if len(groups) < 2:
        return None
    x = np.log(table[names].to_numpy(dtype=float))
    covered = np.logical_or.reduce(groups)
    z = (x - x[covered].mean(axis=0)) / x[covered].std(axis=0)
    pairs = [(i, j) for i in range(len(names)) for j in range(i, len(names))]
    features = np.column_stack([z] + [z[:, i] * z[:, j] for i, j in pairs])
    shares = [g[covered].mean() for g in groups]
    first = groups[0][:, None] * features / shares[0]
    columns = []
    for group, share in zip(groups[1:], shares[1:]):
        columns.append(group[:, None] * features / share - first)
        columns.append((group.astype(float) - share)[:, None] * covered[:, None])
    moments = np.column_stack(columns)
    return moments * covered[:, None], np.full(moments.shape[1], slack)


# ------------------------------------------------------------------------- the iterations

@dataclass(frozen=True)
class Iteration:
    number: int
    text: str                 # the definition this iteration fitted
    members: int              # usable members of its cohort that a targets file describes
                              # (its selection applied)
    effective_size: float     # of the weights that cohort needs to meet the targets
    report: pd.DataFrame      # calibrate population's report on that cohort

    @property
    def share(self) -> float:
        return self.effective_size / max(self.members, 1)


@dataclass(frozen=True)
class Stage:
    """Where the iterations are, as they tell their ``report``: the wide cohort weighed
    (number 0), iteration k's definition fitted (its ``text``; its cohort not drawn yet), or
    iteration k's cohort weighed (the ``effective_size`` of the weights it needs, of
    ``members``)."""
    number: int
    text: str | None = None
    effective_size: float | None = None
    members: int | None = None


def _rows_of_any(table: pd.DataFrame, target_sets, rows_of) -> np.ndarray:
    """The rows that ``rows_of(table, targets)`` gives for at least one targets file."""
    mask = np.zeros(len(table), dtype=bool)
    for targets in target_sets:
        mask |= rows_of(table, targets)
    return mask


def covered_rows(table: pd.DataFrame, target_sets) -> np.ndarray:
    """The rows that at least one targets file describes."""
    return _rows_of_any(table, target_sets, applicable)


def member_groups(table: pd.DataFrame, target_sets) -> list[np.ndarray]:
    """The covered rows split by which targets files describe them (one group per set of
    files), the largest first."""
    cover = np.column_stack([applicable(table, t) for t in target_sets])
    keys = {tuple(row) for row in cover if row.any()}
    groups = [np.all(cover == np.array(key), axis=1) for key in keys]
    return sorted(groups, key=lambda g: -g.sum())


def weigh(table: pd.DataFrame, target_sets, names: list[str]) -> PopulationFit:
    """Maximum-entropy weights to the targets, the groups of members held to one population
    in the parameters ``names`` (shared_population)."""
    extra = shared_population(table, member_groups(table, target_sets), names) if names \
        else None
    return fit_population(table, target_sets, extra)


def selected_rows(table: pd.DataFrame, target_sets) -> np.ndarray:
    """The rows that at least one targets file's statistics describe (its selection kept)."""
    return _rows_of_any(table, target_sets, selected)


def effective_size(fit: PopulationFit, covered: np.ndarray) -> tuple[float, int]:
    """Kish's effective size of the weights over the usable ``covered`` rows (those the
    targets constrain: selected_rows), and their count."""
    w = fit.weight[covered & fit.usable]
    return (float(w.sum() ** 2 / np.sum(w ** 2)) if w.sum() > 0 else 0.0), int(w.size)


def calibrate_definition(wide: CohortSpec, table: pd.DataFrame, target_sets, names: list[str],
                         simulate: Callable[[str, int], pd.DataFrame], iterations: int,
                         about: str, report: Callable[[Stage], None] = lambda stage: None,
                         accept_share: float = ACCEPT_SHARE,
                         couple_body: bool = False) -> list[Iteration]:
    """Up to ``iterations`` fits of ``names`` in the wide definition to ``target_sets``,
    starting from ``table`` (a cohort drawn from ``wide``); ``simulate(text, k)`` draws and
    runs iteration k's cohort from a definition's text. ``about`` names the wide cohort and
    the targets in every fitted source. Stops early where an iteration's cohort needs weights
    (to the targets alone) of an effective size of at least ``accept_share`` of its
    members. ``couple_body``: body size joins the copula (coupled_body). ``report`` is told
    each Stage as it is reached."""
    male_wanted = any(t.male_fraction is not None for t in target_sets)
    # the circulation's parameters and the timing law's share are held to one population
    # across groups; body size (a covariate of the indexed measures only), where fitted, is
    # not: holding it too costs most of the effective sample size (docs/population.md)
    shared = [name for name in names if name not in {d.name for d in wide.body}]
    fit = weigh(table, target_sets, shared)
    covered = covered_rows(table, target_sets)
    size, members = effective_size(fit, selected_rows(table, target_sets))
    report(Stage(0, None, size, members))
    history: list[Iteration] = []
    for k in range(1, iterations + 1):
        provenance = f"iteration {k}, {about}"
        fitted = fit_definition(wide, table, fit, covered, names, provenance, male_wanted,
                                couple_body)
        report(Stage(k, fitted.text))
        table = simulate(fitted.text, k)
        fit = weigh(table, target_sets, shared)
        covered = covered_rows(table, target_sets)
        # how near the definition is: the weights its cohort needs to meet the targets alone
        # (the shared-population constraints are the fit's, and a cohort drawn from one
        # definition meets them but for sampling noise)
        plain = fit_population(table, target_sets)
        size, members = effective_size(plain, selected_rows(table, target_sets))
        history.append(Iteration(k, fitted.text, members, size, plain.report))
        report(Stage(k, fitted.text, size, members))
        if size >= accept_share * members:
            break
    return history


def best_iteration(history: list[Iteration]) -> Iteration:
    """The iteration the fit ends at: the last. (Where the targets conflict under the model,
    the effective sample size settles near a level of its own and wanders by sampling noise,
    while the cohort's SDs go on approaching the targets': docs/population.md.)"""
    return history[-1]
