"""Sobol sensitivity indices (SALib) of cohort outputs to the sampled parameters.

SALib does the Saltelli sampling and the Sobol estimators (first-order and total indices with
bootstrap confidence intervals): a well-kept implementation of a method that is easy to get
subtly wrong. popsim supplies the evaluation: every Saltelli point is one member of a cohort run
through the same kernel as any other.
"""

from __future__ import annotations

from typing import Callable

import numpy as np
import pandas as pd
from SALib.analyze import sobol as sobol_analyze
from SALib.sample import sobol as sobol_sample

from popsim.cohorts.spec import CohortSpec
from popsim.model.body import complete_body
from popsim.virtual_cohort.batches import run_chunk
from popsim.virtual_cohort.request import CohortRequest
from popsim.virtual_cohort.sampling import Members, set_activation_timing, set_opening
from popsim.virtual_cohort.starts import group_starts, start_description
from popsim.model.matrix import check_members, parameter_matrix
from popsim.errors import InputError, RunFailed
from popsim.model.parameters import PARAMETER_INDEX, PARAMETERS, default_vector
from popsim.progress import Progress
from popsim.model.tables import SUMMARY_NAMES

OUTPUTS = ("ao_mean_gradient_mmhg", "ao_peak_velocity_m_s")


def problem_from_spec(spec: CohortSpec, names: list[str] | None = None,
                      fixed: tuple[str, ...] = ()) -> dict:
    """SALib problem: each varied parameter (not a relative_to ratio, not one of ``fixed``,
    the --set ones) over its support, the truncation range, or mean +- 2 sd (pooled over sex)
    where the definition has none. A parameter both fixed and asked for is refused."""
    for name in names or ():
        if name in fixed:
            raise InputError("parameters", "parameters not fixed by --set", name)
    chosen, bounds = [], []
    for dist in spec.parameters:
        if dist.relative_to is not None or (names and dist.name not in names) or \
                dist.name in fixed:
            continue
        if dist.distribution == "uniform":
            low, high = min(dist.low), max(dist.high)
        else:
            low = max(min(dist.low), min(dist.mean) - 2 * max(dist.sd))
            high = min(max(dist.high), max(dist.mean) + 2 * max(dist.sd))
            if dist.distribution == "lognormal":
                low = max(low, 1e-3 * min(dist.mean))
        if high <= low:
            continue
        chosen.append(dist.name)
        bounds.append([low, high])
    if names:
        unknown = sorted(set(names) - set(chosen))
        if unknown:
            raise InputError("parameters", "parameters the definition varies", unknown[0])
    if not chosen:
        raise InputError("parameters", "at least one varied parameter")
    return {"num_vars": len(chosen), "names": chosen, "bounds": bounds}


MAX_BASE_SAMPLES = 2**16  # N (D + 2) members: 1.1 million for the default definition's 15


def check_base_samples(base_samples: int) -> None:
    """Saltelli base samples N: a power of two (Sobol sequences), at most MAX_BASE_SAMPLES."""
    if not 2 <= base_samples <= MAX_BASE_SAMPLES or base_samples & (base_samples - 1):
        raise InputError("samples", f"a power of two in [2, {MAX_BASE_SAMPLES}] (Sobol "
                         "sequences)", base_samples)


def sobol_indices(problem: dict, evaluate: Callable[[np.ndarray], dict[str, np.ndarray]],
                  base_samples: int, seed: int = 0) -> pd.DataFrame:
    """First-order and total Sobol indices with 95% confidence intervals of every output that
    ``evaluate`` returns for the Saltelli points X [point, variable]. One row per output and
    parameter: S1, S1_conf, ST, ST_conf."""
    check_base_samples(base_samples)
    points = sobol_sample.sample(problem, base_samples, calc_second_order=False, seed=seed)
    outputs = evaluate(points)
    rows = []
    for output, values in outputs.items():
        values = np.asarray(values, dtype=float)
        if not np.all(np.isfinite(values)):
            raise RunFailed(f"{output}: {np.sum(~np.isfinite(values))} of {values.size} "
                            "Saltelli points gave no value (failed members), so no Sobol "
                            "index can be estimated; narrow the ranges of --spec")
        # SALib seeds its bootstrap only where the seed is truthy (a seed of 0 would leave
        # the confidence intervals random): seed + 1 is nonzero and one-to-one
        result = sobol_analyze.analyze(problem, values, calc_second_order=False,
                                       seed=seed + 1)
        for i, name in enumerate(problem["names"]):
            low, high = problem["bounds"][i]
            rows.append({"output": output, "parameter": name, "S1": result["S1"][i],
                         "S1_conf": result["S1_conf"][i], "ST": result["ST"][i],
                         "ST_conf": result["ST_conf"][i], "low": float(low),
                         "high": float(high)})
    return pd.DataFrame(rows)


def run_count(problem: dict, base_samples: int) -> int:
    """Model runs of a Saltelli design without second-order indices: N (D + 2)."""
    return base_samples * (problem["num_vars"] + 2)


def parameter_label(name: str) -> str:
    """A readable name of a parameter for tables and plots: its description and unit."""
    if name not in PARAMETERS:
        return name
    parameter = PARAMETERS[name]
    unit = f" [{parameter.unit}]" if parameter.unit and parameter.unit != "1" else ""
    return f"{parameter.description}{unit}"


def describe_indices(indices: pd.DataFrame, problem: dict, request: CohortRequest,
                     base_samples: int, seed: int) -> pd.DataFrame:
    """The indices with what they were computed for on every row: the parameter's readable
    label and unit, its bounds, the opening area (or paper case), the valve model, N, the
    number of model runs and the seed."""
    group = request.groups[0]
    out = indices.copy()
    out.insert(2, "label", [parameter_label(name) for name in out.parameter])
    out.insert(3, "unit", [PARAMETERS[name].unit if name in PARAMETERS else ""
                           for name in out.parameter])
    out["area_cm2"] = float(request.areas[0]) if request.areas is not None else np.nan
    out["case"] = request.case if request.case is not None else pd.NA
    out["case"] = out["case"].astype("Int64")
    out["group"] = group
    out["valve_model"] = request.valve.upper()
    out["base_samples"] = base_samples
    out["runs"] = run_count(problem, base_samples)
    out["seed"] = seed
    return out


def cohort_evaluator(request: CohortRequest, problem: dict,
                     outputs: tuple[str, ...] = OUTPUTS, progress: Progress | None = None):
    """Evaluate Saltelli points with popsim's kernel: each point is one member whose varied
    parameters are the point's (ratios such as the sinus following the annulus kept at their
    mean), the others nominal, at the request's single opening area or paper case. The
    ``progress`` shows the starts and then the points as they finish."""
    if len(request.groups) != 1:
        raise InputError("area", "one opening area or one case for a sensitivity analysis")
    group = request.groups[0]
    ratios = {d.name: (d.relative_to, float(np.mean(d.mean)) if d.distribution != "uniform"
                       else 0.5 * (min(d.low) + max(d.high)))
              for d in request.spec.parameters if d.relative_to is not None}

    def evaluate(points: np.ndarray) -> dict[str, np.ndarray]:
        n = points.shape[0]
        values = {name: points[:, j] for j, name in enumerate(problem["names"])}
        nominal = default_vector()
        for name, (base, ratio) in ratios.items():
            values[name] = ratio * values.get(base, request.sets.get(
                base, nominal[PARAMETER_INDEX[base]]))
        params = parameter_matrix(n, values, request.sets)
        if request.spec.timing is not None:  # the sexes' relations weighed by the male share
            set_activation_timing(params, request.spec.timing, request.spec.male_fraction,
                                  np.zeros(n), request.sets)
        set_opening(params, group, None, field="area")
        check_members(params)
        report = progress or Progress(n, quiet=True)
        with report.stage(start_description(request), 1, "groups") as advance:
            starts = group_starts(request, group, params)
            advance(1)
        members = Members(params, starts, np.full(n, group), np.zeros(n, bool),
                          np.arange(n, dtype=np.int64), complete_body({}, n))
        with report.stage("Saltelli points", n, "runs") as advance:
            results = run_chunk(request, members, 0, n, None if report.quiet else advance)
        return {name: results["summaries"][:, SUMMARY_NAMES.index(name)] for name in outputs}

    return evaluate
