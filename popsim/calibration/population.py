"""A wide cohort weighted to a real population (popsim calibrate population): every member of
status ok gets a maximum-entropy weight (popsim.calibration.weights) so that the weighted
cohort has the targets' means, standard deviations and correlations; the others weight 0."""

from __future__ import annotations

import json
from dataclasses import dataclass

import numpy as np
import pandas as pd
import pyarrow as pa

from popsim.calibration.observables import observable, observed
from popsim.calibration.targets import MIN_SELECTED, TargetSet
from popsim.calibration.weights import Weights, maximum_entropy_weights
from popsim.io.columns import WEIGHT
from popsim.errors import InputError
from popsim.io.files import with_metadata
from popsim.analysis.statistics import weighted_mean_sd

# A target is matched where the weighted mean is within this share of the target's SD of the
# target's mean, and the weighted SD within this share of the target's SD.
MATCH_SHARE = 0.1
WEIGHT_COLUMN = WEIGHT.name
# The fit in a weighted table's metadata (JSON; the name is older than the popsim. entries)
CALIBRATION_KEY = "popsim_calibration"


@dataclass(frozen=True)
class PopulationFit:
    weight: np.ndarray         # per row of the table; mean 1 over the usable rows, 0 elsewhere
    usable: np.ndarray         # rows of status ok with every observable finite
    solution: Weights
    report: pd.DataFrame       # one row per target (and correlation, and share of men)

    @property
    def matched(self) -> bool:
        return bool(self.report["matched"].all())


def moment_functions(values: np.ndarray, targets: TargetSet, names: list[str]) -> np.ndarray:
    """Each member's constraint residuals [member, constraint]: (x - m) / s and
    ((x - m) / s)^2 - 1 per target, z_x z_y - r per correlation."""
    z = {}
    columns = []
    for j, name in enumerate(names):
        t = targets.target(name)
        z[name] = (values[:, j] - t.mean) / t.sd
        columns += [z[name], z[name] ** 2 - 1.0]
    for c in targets.correlations:
        columns.append(z[c.between[0]] * z[c.between[1]] - c.r)
    return np.column_stack(columns)


def standard_errors(targets: TargetSet) -> np.ndarray:
    """Each constraint's standard error for a population of targets.n (moment_functions'
    order): 1/sqrt(n) for a standardised mean, sqrt(2/n) for a standardised variance (normal
    data), (1 - r^2)/sqrt(n) for a correlation."""
    n = targets.n
    per_target = [1.0 / np.sqrt(n), np.sqrt(2.0 / n)] * len(targets.targets)
    return np.array(per_target + [(1 - c.r ** 2) / np.sqrt(n) for c in targets.correlations])


def applicable(table: pd.DataFrame, targets: TargetSet) -> np.ndarray:
    """The rows a targets file describes (its population's sex and grades)."""
    for column, given in (("sex", targets.sex), ("grade", targets.grades)):
        if given is not None and column not in table:
            raise InputError("results", f"a popsim cohort table (column {column} is missing)")
    n = len(table)
    return targets.applies_to(table["sex"] if "sex" in table else np.full(n, ""),
                              table["grade"] if "grade" in table else np.full(n, ""))


def selected(table: pd.DataFrame, targets: TargetSet) -> np.ndarray:
    """The rows a targets file's statistics describe: those its study screened (applicable)
    that meet its inclusion criteria (TargetSet.selection)."""
    mask = applicable(table, targets)
    if targets.selection:
        values = observed(table, [c.observable for c in targets.selection])
        for j, criterion in enumerate(targets.selection):
            mask &= criterion.keeps(values[:, j])
    return mask


def check_selection(table: pd.DataFrame, targets: TargetSet, usable: np.ndarray) -> np.ndarray:
    """selected() among the usable rows; a selection that keeps fewer than MIN_SELECTED
    usable members is refused, naming it."""
    mask = selected(table, targets)[usable]
    if targets.selection and mask.sum() < MIN_SELECTED:
        raise InputError(f"selection of {targets.name}", f"criteria that keep at least "
                         f"{MIN_SELECTED} usable members ({targets.selection_text} keeps "
                         f"{int(mask.sum())})")
    return mask


def _constraints(table: pd.DataFrame, target_sets, usable: np.ndarray):
    """The moment functions [member, constraint] and their slacks over every targets file:
    each file's constraints hold on the members it selects (zero elsewhere), so each is met
    among those members; a share of men adds the constraint male - share, a selection the
    constraint selected - share among the screened (the share the paper gives, from
    TargetSet.screened, or the cohort's own)."""
    columns, slacks = [], []
    for targets in target_sets:
        mask = check_selection(table, targets, usable)
        share = mask.mean()
        needed = 2 * len(targets.targets) + 2
        if mask.sum() < needed:
            raise InputError("targets", f"a population that at least {needed} usable members "
                             f"belong to ({targets.name})", int(mask.sum()))
        values = observed(table, targets.observables)[usable]
        columns.append(moment_functions(values, targets, targets.observables) * mask[:, None])
        slacks.append(standard_errors(targets) * share)
        if targets.selection:
            # the share selected among the screened: the paper's where it gives one, else the
            # cohort's own (tilting the selected members must not move weight out of them)
            screened = applicable(table, targets)[usable]
            f, count = (targets.selected_share, targets.screened) \
                if targets.selected_share is not None else (mask[screened].mean(),
                                                            screened.sum())
            columns.append(((mask - f) * screened)[:, None])
            slacks.append(np.array([np.sqrt(f * (1 - f) / count) * screened.mean()]))
        if targets.male_fraction is not None:
            male = (table["sex"].astype(str) == "male").to_numpy()[usable]
            f = targets.male_fraction
            columns.append(((male - f) * mask)[:, None])
            slacks.append(np.array([np.sqrt(f * (1 - f) / targets.n) * share]))
    return np.column_stack(columns), np.concatenate(slacks)


def fitted_observables(target_sets) -> list[str]:
    """Every observable the targets fit or select on."""
    return sorted({n for t in target_sets for n in t.observables}
                  | {c.observable for t in target_sets for c in t.selection})


def minimum_members(target_sets) -> int:
    """Members of status ok a fit to ``target_sets`` needs at least: two per observable and
    two more."""
    return 2 * len(fitted_observables(target_sets)) + 2


def fit_population(table: pd.DataFrame, targets, extra=None) -> PopulationFit:
    """Weights of the rows of a cohort table that match ``targets`` (one TargetSet or
    several, each on the members it applies to), and the fit's report. ``extra`` adds
    constraints: (moment functions [row, constraint] over every row of the table, their
    slacks)."""
    target_sets = (targets,) if isinstance(targets, TargetSet) else tuple(targets)
    if "status" not in table:
        raise InputError("results", "a popsim cohort table (column status is missing)")
    names = fitted_observables(target_sets)
    values = observed(table, names)
    usable = (table["status"].astype(str) == "ok").to_numpy() & np.isfinite(values).all(axis=1)
    if usable.sum() < minimum_members(target_sets):
        raise InputError("results", f"a cohort with at least {minimum_members(target_sets)} "
                         "members of status ok and every observable finite", int(usable.sum()))
    moments, slack = _constraints(table, target_sets, usable)
    if extra is not None:
        moments = np.column_stack([moments, extra[0][usable]])
        slack = np.concatenate([slack, extra[1]])
    solution = maximum_entropy_weights(moments, slack)
    weight = np.zeros(len(table))
    weight[usable] = solution.weights * usable.sum()
    rows = [row for t in target_sets for row in _report(table, t, usable, weight)]
    return PopulationFit(weight, usable, solution, pd.DataFrame(rows))


def _report(table: pd.DataFrame, targets: TargetSet, usable: np.ndarray,
            weight: np.ndarray) -> list[dict]:
    """One row per target, correlation, share selected and share of men of one targets file:
    the cohort's and the weighted cohort's statistics over the members it selects."""
    rows = []
    rows_of = usable & selected(table, targets)
    w = weight[rows_of]
    values = observed(table, targets.observables)[rows_of]
    for j, name in enumerate(targets.observables):
        t = targets.target(name)
        x = values[:, j]
        mean, sd = weighted_mean_sd(x, w)
        distance = abs(mean - t.mean) / t.sd
        rows.append({"population": targets.name, "observable": name, "unit": t.unit,
                     "target_mean": t.mean, "target_sd": t.sd, "cohort_mean": x.mean(),
                     "cohort_sd": x.std(), "weighted_mean": mean, "weighted_sd": sd,
                     "mean_distance_sd": distance, "sd_ratio": sd / t.sd,
                     "matched": distance <= MATCH_SHARE and abs(sd / t.sd - 1) <= MATCH_SHARE,
                     "source": t.source})
    for c in targets.correlations:
        a, b = (values[:, targets.observables.index(n)] for n in c.between)
        rows.append(_number_row(targets.name, f"r({c.between[0]}, {c.between[1]})", c.r,
                                np.corrcoef(a, b)[0, 1], weighted_correlation(a, b, w),
                                MATCH_SHARE, c.source))
    if targets.selected_share is not None:
        screened = usable & applicable(table, targets)
        kept = rows_of[screened]
        f = targets.selected_share
        share = float(np.sum(weight[screened] * kept) / np.sum(weight[screened]))
        rows.append(_number_row(targets.name, "share selected", f, kept.mean(), share,
                                MATCH_SHARE * 0.5, f"{targets.n} of {targets.screened} screened"))
    if targets.male_fraction is not None:
        male = (table["sex"].astype(str) == "male").to_numpy()[rows_of]
        share = float(np.sum(w * male) / np.sum(w))
        rows.append(_number_row(targets.name, "share of men", targets.male_fraction,
                                male.mean(), share, MATCH_SHARE * 0.5, targets.source))
    return rows


def _number_row(population: str, name: str, target: float, cohort: float, weighted: float,
                tolerance: float, source: str) -> dict:
    """A report row of a number without an SD (a correlation, a share): matched where the
    weighted cohort's is within ``tolerance`` of the target."""
    return {"population": population, "observable": name, "unit": "1",
            "target_mean": target, "target_sd": np.nan, "cohort_mean": cohort,
            "cohort_sd": np.nan, "weighted_mean": weighted, "weighted_sd": np.nan,
            "mean_distance_sd": abs(weighted - target), "sd_ratio": np.nan,
            "matched": abs(weighted - target) <= tolerance, "source": source}


def weighted_correlation(a: np.ndarray, b: np.ndarray, w: np.ndarray) -> float:
    ma, sa = weighted_mean_sd(a, w)
    mb, sb = weighted_mean_sd(b, w)
    return float(np.sum(w * (a - ma) * (b - mb)) / (np.sum(w) * sa * sb))


def describe_fit(fit: PopulationFit) -> str:
    """The fit as text: one block of lines per population (a line per target), then the
    effective sample size."""
    def pair(m, s):
        return f"{m:8.3g} ± {s:<6.3g}" if np.isfinite(s) else f"{m:8.3g}         "

    lines = []
    for population, rows in fit.report.groupby("population", sort=False):
        lines += [f"{population}", f"{'observable':<34} {'target':>17} {'cohort':>17} "
                  f"{'weighted':>17} {'distance':>8}  matched"]
        for r in rows.itertuples():
            lines.append(f"{r.observable:<34} {pair(r.target_mean, r.target_sd):>17} "
                         f"{pair(r.cohort_mean, r.cohort_sd):>17} "
                         f"{pair(r.weighted_mean, r.weighted_sd):>17} "
                         f"{r.mean_distance_sd:8.3f}  {'yes' if r.matched else 'NO'}")
    n = int(fit.usable.sum())
    state = "converged" if fit.solution.converged else "NOT converged"
    lines.append(f"effective sample size {fit.solution.effective_size:.0f} of {n} members "
                 f"(maximum-entropy weights, {state})")
    return "\n".join(lines)


def figure_panels(table: pd.DataFrame, fit: PopulationFit, targets) -> list[dict]:
    """The fit's figure (popsim.plots.figures.population_fit): per target of the first
    targets file, its values over the usable members, with the target's mean and SD."""
    first = targets if isinstance(targets, TargetSet) else tuple(targets)[0]
    return [{"name": t.observable, "unit": t.unit, "mean": t.mean, "sd": t.sd,
             "values": observable(t.observable).values(table)[fit.usable]}
            for t in first.targets]


def weighted_table(source: pa.Table, fit: PopulationFit, targets) -> pa.Table:
    """The cohort table with the ``weight`` column appended and the fit in its metadata
    (popsim_calibration: the targets files, the report, the effective sample size). A table
    calibrated before has its weights replaced: the fit never reads them."""
    target_sets = (targets,) if isinstance(targets, TargetSet) else tuple(targets)
    field = pa.field(WEIGHT.name, pa.float64(), metadata={
        "unit": WEIGHT.unit, "meaning": WEIGHT.meaning})
    if WEIGHT.name in source.schema.names:
        source = source.remove_column(source.schema.get_field_index(WEIGHT.name))
    table = source.append_column(field, pa.array(fit.weight))
    about = {"targets": "; ".join(t.name for t in target_sets),
             "targets_source": "; ".join(t.source for t in target_sets),
             "targets_file": "\n".join(t.text for t in target_sets),
             "effective_size": fit.solution.effective_size,
             "converged": fit.solution.converged,
             "report": json.loads(fit.report.to_json(orient="records"))}
    return with_metadata(table, {CALIBRATION_KEY: json.dumps(about)})
