"""A patient's posterior as members (popsim calibrate patient's table): distinct draws of the
thinned chain run to steady state, written as a cohort table with the posterior in its
metadata, and the posterior predictive check of each measurement."""

from __future__ import annotations

import json
import math

import numpy as np
import pandas as pd
import pyarrow as pa

from popsim.calibration.observables import OBSERVABLE_INDEX
from popsim.calibration.patient import PatientModel
from popsim.calibration.posterior import Posterior
from popsim.cohorts.grades import grade_of_area
from popsim.io.files import METADATA_PREFIX, with_metadata
from popsim.solver import run_cohort
from popsim.model.defaults import MAX_BEATS, MIN_BEATS, STEADY_TOL
from popsim.virtual_cohort.request import CohortRequest
from popsim.virtual_cohort.sampling import Members
from popsim.virtual_cohort.rows import chunk_table, output_metadata



def posterior_members(model: PatientModel, posterior: Posterior, n: int,
                      seed: int = 0) -> tuple[CohortRequest, Members, dict]:
    """n distinct posterior draws of the thinned chain (Posterior.draws; all of them where it
    holds fewer) as a cohort's members, run to steady state: what
    popsim.virtual_cohort.rows.chunk_table writes as a table."""
    rng = np.random.default_rng(seed)
    draws = posterior.draws()
    pick = np.sort(rng.choice(len(draws), size=min(n, len(draws)), replace=False))
    theta = draws[pick]
    params, valid = model.parameters(theta)
    theta, params = theta[valid], params[:, valid]
    starts = model.starts(theta, params)
    out = run_cohort(params, model.code, model.settings, MIN_BEATS, MAX_BEATS, STEADY_TOL,
                     starts)
    count = params.shape[1]
    request = CohortRequest(n=count, grade="severe", valve=model.valve, spec=model.spec,
                            settings=model.settings)
    male = np.full(count, model.patient.male)
    bmi = model.patient.weight_kg / (model.patient.height_cm / 100) ** 2
    body = {"height_cm": np.full(count, model.patient.height_cm),
            "weight_kg": np.full(count, model.patient.weight_kg),
            "bmi_kg_m2": np.full(count, bmi)}
    timing = model.spec.timing  # the law's central share: the posterior draws none
    members = Members(params, starts, grade_of_area(theta[:, -1]), male,
                      np.arange(count, dtype=np.int64), body,
                      None if timing is None else np.full(count, timing.share_at_60_bpm))
    return request, members, out


PREDICTIVE_TAIL = 0.025  # a measurement beyond this tail of its predictive is not reproduced


def predictive_check(model: PatientModel, members: pd.DataFrame, seed: int = 0) -> pd.DataFrame:
    """Posterior predictive check of each measurement: the members' value of its observable
    plus the measurement's own error, N(0, sd); the measured value's place in that
    distribution (its percentile), and whether it lies within its central 95%."""
    rng = np.random.default_rng(seed)
    ok = members[members["status"].astype(str) == "ok"]
    rows = []
    for m in model.patient.measurements:
        values = OBSERVABLE_INDEX[m.observable].values(ok)
        values = values[np.isfinite(values)]
        predicted = values + rng.normal(0.0, m.sd, values.size) if values.size else values
        share = float((predicted < m.value).mean()) if predicted.size else math.nan
        low, median, high = (np.quantile(predicted, [0.05, 0.5, 0.95]) if predicted.size
                             else (math.nan,) * 3)
        rows.append({"observable": m.observable, "measured": m.value, "sd": m.sd,
                     "predicted_median": median, "predicted_low_90": low,
                     "predicted_high_90": high, "percentile": 100 * share,
                     "reproduced": PREDICTIVE_TAIL <= share <= 1 - PREDICTIVE_TAIL})
    return pd.DataFrame(rows)


def posterior_table(model: PatientModel, posterior: Posterior, n: int, seed: int = 0,
                    command: str | None = None) -> tuple[pa.Table, pd.DataFrame]:
    """n posterior members (posterior_members) as a cohort table, with the patient, the
    sampler's settings and diagnostics, the predictive check of each measurement and the
    posterior summary in its metadata (popsim.posterior); and that predictive check."""
    request, members, out = posterior_members(model, posterior, n, seed)
    table = chunk_table(request, members, 0, members.params.shape[1], out)
    check = predictive_check(model, table.to_pandas())
    meta = output_metadata(request, command)
    meta[METADATA_PREFIX + "posterior"] = json.dumps({
        "patient": model.patient.text, "valve": model.valve, "walkers": posterior.walkers,
        "steps": posterior.steps, "acceptance": posterior.acceptance,
        "diagnostics": posterior.diagnostics(),
        "predictive_check": json.loads(check.to_json(orient="records")),
        "summary": json.loads(posterior.summary().to_json(orient="records"))})
    return with_metadata(table, meta), check


def predictive_check_text(check: pd.DataFrame) -> str:
    """Each measurement beside the posterior's prediction of it, with its percentile there:
    what popsim calibrate patient prints."""
    lines = ["posterior predictive check (members' values plus each measurement's error):"]
    for r in check.itertuples():
        verdict = "" if r.reproduced else "  <- not reproduced (outside the central 95%)"
        lines.append(f"  {r.observable:<32} measured {r.measured:8.3g} ± {r.sd:<6.3g} predicted "
                     f"{r.predicted_median:8.3g} [{r.predicted_low_90:.3g}, "
                     f"{r.predicted_high_90:.3g}]  percentile {r.percentile:5.1f}{verdict}")
    return "\n".join(lines)


def written_text(out, figure, members: int, thin: int, asked: int) -> str:
    """What calibrate patient wrote: the table ``out`` of ``members`` members (of ``asked``)
    and the corner plot ``figure``, either None where not written."""
    table = (f"{out} ({members} members: the distinct draws of the chain thinned every "
             f"{thin} steps, of --members {asked})") if out is not None else None
    written = [str(path) for path in (table, figure) if path is not None]
    return "wrote " + " and ".join(written) if written else ""
