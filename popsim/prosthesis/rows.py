"""A trial's rows as Arrow tables: the trial's own columns (prosthesis, size, effective area,
mismatch), the post-implant member as a cohort row holds it, and each paired measure before
the implant and its change; and the trial file's metadata."""

from __future__ import annotations

import numpy as np
import pandas as pd
import pyarrow as pa

from popsim.io.columns import (
    STATUS_CATEGORIES, TRIAL_COLUMNS, TRIAL_PAIRED_COLUMNS, TRIAL_STATUS_CATEGORIES,
    column_index,
)
from popsim.io.files import popsim_metadata
from popsim.model.cases import base_area_cm2
from popsim.model.clinical import PPM_SOURCE, TRIAL_PAIRED
from popsim.model.parameters import PARAMETER_INDEX
from popsim.prosthesis.plan import TrialPlan
from popsim.prosthesis.request import DVI, TrialRequest
from popsim.virtual_cohort.request import CohortRequest
from popsim.virtual_cohort.rows import chunk_table


def doppler_velocity_index(open_area_cm2, d_base_mm) -> np.ndarray:
    """DVI = v_LVOT / v_jet, by continuity the effective area over the outflow tract's, here
    the annulus's (the model has no outflow tract of its own) [-]."""
    return np.asarray(open_area_cm2, dtype=float) / base_area_cm2(np.asarray(d_base_mm, float))


def _dictionary(values, categories: tuple[str, ...]) -> pa.Array:
    """An ordered dictionary column, null where the value is empty."""
    values = np.asarray(values, dtype=object).astype(str)
    codes = pd.Categorical(np.where(values == "", None, values), categories=categories).codes
    if np.any((codes < 0) & (values != "")):
        raise AssertionError(f"a value outside the categories {categories}")
    return pa.DictionaryArray.from_arrays(
        pa.array(codes.astype(np.int32), mask=codes < 0), pa.array(categories, pa.string()),
        ordered=True)


def trial_table(request: TrialRequest, cohort: CohortRequest, plan: TrialPlan, lo: int,
                hi: int, kernel_rows: dict) -> pa.Table:
    """Pairs lo..hi-1 as rows: the trial's columns, the post-implant member as a cohort row
    holds it (its status the trial's: not_sized and not_run for the pairs that do not run),
    then each paired measure before the implant and its change."""
    post = chunk_table(cohort, plan.members, lo, hi, kernel_rows)
    status = np.where(plan.status[lo:hi] == "", post.column("status").to_numpy(
        zero_copy_only=False).astype(str), plan.status[lo:hi])
    detail = np.where(plan.status[lo:hi] == "", post.column("status_detail").to_numpy(
        zero_copy_only=False).astype(str), plan.detail[lo:hi])
    post = post.set_column(post.schema.get_field_index("status"),
                           post.schema.field("status").with_type(
                               pa.dictionary(pa.int32(), pa.string(), ordered=True)),
                           _dictionary(status, TRIAL_STATUS_CATEGORIES))
    post = post.set_column(post.schema.get_field_index("status_detail"),
                           post.schema.field("status_detail"), pa.array(detail.astype(str)))
    names = [p.name for p in request.prostheses]
    own = {key: values[lo:hi] for key, values in plan.columns.items()}
    categories = {c.name: c.categories for c in TRIAL_COLUMNS if c.categories is not None}
    categories["prosthesis"] = tuple(names)
    arrays = {}
    for key, values in own.items():
        arrays[key] = _dictionary(values, categories[key]) if key in categories else \
            pa.array(values if values.dtype != object else values.astype(str))
    assert list(arrays) == [c.name for c in TRIAL_COLUMNS], "trial columns out of order"
    source = request.source.frame
    rows = np.arange(lo, hi) % request.n
    after = {name: post.column(name).to_numpy(zero_copy_only=False).astype(float)
             for name in TRIAL_PAIRED if name != DVI}
    after[DVI] = doppler_velocity_index(
        post.column("ao_open_area_cm2").to_numpy(zero_copy_only=False).astype(float),
        plan.members.params[PARAMETER_INDEX["d_base_ao"], lo:hi])
    before = {name: source[name].to_numpy(float)[rows] for name in TRIAL_PAIRED if name != DVI}
    before[DVI] = doppler_velocity_index(source["ao_open_area_cm2"].to_numpy(float)[rows],
                                         source["d_base_ao"].to_numpy(float)[rows])
    paired = {DVI: pa.array(after[DVI]),
              "pre_status": _dictionary(source["status"].astype(str).to_numpy()[rows],
                                        STATUS_CATEGORIES),
              **{f"pre_{name}": pa.array(before[name]) for name in TRIAL_PAIRED},
              **{f"change_{name}": pa.array(after[name] - before[name])
                 for name in TRIAL_PAIRED}}
    assert list(paired) == [c.name for c in TRIAL_PAIRED_COLUMNS], "paired columns out of order"
    index = column_index()

    def field(name: str, array: pa.Array) -> pa.Field:
        return pa.field(name, array.type, metadata={"unit": index[name].unit,
                                                    "meaning": index[name].meaning})

    table = pa.table(arrays).cast(pa.schema([field(k, a) for k, a in arrays.items()]))
    for name in post.column_names:
        table = table.append_column(post.schema.field(name), post.column(name))
    for name, array in paired.items():
        table = table.append_column(field(name, array), array)
    return table


def trial_metadata(request: TrialRequest, command: str | None) -> dict[str, str]:
    """A trial file's metadata: the source's request with the trial's (so popsim simulate
    --member re-runs a row), the catalogues as written, the mismatch thresholds."""
    source = request.source.frame.attrs.get("popsim", {})
    return popsim_metadata({
        "units": source.get("units", {}),
        "cohort_definition": source.get("cohort_definition", ""),
        "seed": source.get("seed", ""),
        "trial_seed": str(request.seed),
        "request": {"fingerprint": request.fingerprint(), "source": str(request.source.path)},
        "trial": {"prostheses": {p.name: p.text for p in request.prostheses},
                  "ppm": PPM_SOURCE}}, command)
