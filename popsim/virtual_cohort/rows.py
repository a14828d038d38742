"""Cohort results as Arrow tables: one row per member (chunk_table), with the file's metadata
(output_metadata). popsim.io.chunks keeps the finished chunks of a run on disk."""

from __future__ import annotations

import functools

import numpy as np
import pandas as pd
import pyarrow as pa

from popsim.kernels import layout
from popsim.cohorts.grades import grade_of_area
from popsim.cohorts.spec import CohortSpec, load_spec
from popsim.cohorts.timing import ActivationTiming
from popsim.model.body import BODY_SIZE_NAMES
from popsim.virtual_cohort.request import CohortRequest, describe
from popsim.virtual_cohort.sampling import Members
from popsim.io.columns import (
    EJECTION_SHARE_COLUMN, EJECTION_TIME_REGRESSION, GRADE_CATEGORIES, categorical_columns,
    cohort_columns, column_index, column_units, initial_state_column,
)
from popsim.patient.echo import ECHO_COLUMNS, echo_measures
from popsim.solver import status_detail, status_name
from popsim.io.files import popsim_metadata
from popsim.model.cases import CASES, base_area_cm2
from popsim.model.parameters import PARAMETER_INDEX, PARAMETER_NAMES
from popsim.model.tables import COUNTER_NAMES, STATES, SUMMARY_NAMES

def reference_timing(spec: CohortSpec) -> ActivationTiming:
    """The regression a cohort's ejection times are read against."""
    return spec.timing if spec.timing is not None else default_timing()


@functools.cache
def default_timing() -> ActivationTiming:
    """The default definition's timing law, read once per process."""
    return load_spec().timing


def group_categories(request: CohortRequest) -> tuple[str, ...]:
    """The grade column's categories: every grade in clinical order (so tables of different
    grades, and sweeps, concatenate), or the paper's cases in order."""
    if request.case is not None:
        return tuple(f"case {case}" for case in sorted(CASES))
    return GRADE_CATEGORIES


def member_areas(request: CohortRequest, members: Members, lo: int, hi: int) -> np.ndarray:
    """Aortic opening area A_base Ar_max of members lo..hi-1 [cm2]; a sweep's exact areas."""
    if request.areas is not None:
        return np.asarray(request.areas, dtype=np.float64)[members.member_id[lo:hi] // request.n]
    return members.params[PARAMETER_INDEX["ar_max_ao"], lo:hi] * base_area_cm2(
        members.params[PARAMETER_INDEX["d_base_ao"], lo:hi])


def member_grades(request: CohortRequest, members: Members, lo: int, hi: int) -> np.ndarray:
    """The grade column: the member's group (a grade, or 'case N'); in a sweep the grade of the
    area the member is run at (area_cm2 holds the area itself)."""
    if request.areas is not None:
        return grade_of_area(member_areas(request, members, lo, hi))
    return members.group[lo:hi]


def patient_ids(request: CohortRequest, members: Members, lo: int, hi: int) -> np.ndarray:
    """The patient of each member: a sweep repeats its n patients at every area."""
    ids = members.member_id[lo:hi]
    return ids % request.n if request.areas is not None else ids.copy()


def column_array(name: str, values, categories: dict[str, tuple[str, ...]]) -> pa.Array:
    """One column as Arrow: an ordered dictionary for a categorical column."""
    if name not in categories:
        return pa.array(values)
    codes = pd.Categorical(np.asarray(values, dtype=str), categories=categories[name]).codes
    if np.any(codes < 0):
        raise AssertionError(f"{name}: a value outside its categories {categories[name]}")
    return pa.DictionaryArray.from_arrays(pa.array(codes.astype(np.int32)),
                                          pa.array(categories[name], pa.string()), ordered=True)


def with_field_metadata(table: pa.Table) -> pa.Table:
    """Each field's unit and meaning (popsim.io.columns) as field metadata."""
    index = column_index()
    fields = [field.with_metadata({"unit": index[field.name].unit,
                                   "meaning": index[field.name].meaning})
              for field in table.schema]
    return table.cast(pa.schema(fields, metadata=table.schema.metadata))


def chunk_table(request: CohortRequest, members: Members, lo: int, hi: int,
                out: dict) -> pa.Table:
    """One chunk's rows in the order of popsim.io.columns: identity, body size, every parameter,
    the initial state, every summary, the counters and the clinical measures."""
    codes = out["status"]
    columns = {
        "member_id": members.member_id[lo:hi],
        "patient_id": patient_ids(request, members, lo, hi),
        "grade": member_grades(request, members, lo, hi),
        "valve_model": np.full(hi - lo, request.valve.upper()),
        "sex": np.where(members.male[lo:hi], "male", "female"),
        "status": np.array([status_name(c) for c in codes]),
        "status_detail": np.array([status_detail(c) for c in codes]),
        "n_beats": out["beats"],
        "converged": codes == layout.STATUS_OK,
        "beat_to_beat_change": out["change"],
        "area_cm2": member_areas(request, members, lo, hi),
        **{name: members.body[name][lo:hi] for name in BODY_SIZE_NAMES},
        EJECTION_SHARE_COLUMN: members.ejection_shares(lo, hi),
    }
    for i, name in enumerate(PARAMETER_NAMES):
        columns[name] = members.params[i, lo:hi]
    for j, state in enumerate(STATES):
        columns[initial_state_column(state.name, state.unit)] = members.starts[lo:hi, j]
    for j, name in enumerate(SUMMARY_NAMES):
        columns[name] = out["summaries"][:, j]
    for j, name in enumerate(COUNTER_NAMES):
        columns[name] = out["counters"][:, j]
    echo = echo_measures(pd.DataFrame(columns))
    for name in ECHO_COLUMNS:
        columns[name] = echo[name].to_numpy()
    columns[EJECTION_TIME_REGRESSION] = reference_timing(request.spec).ejection_time_s(
        members.params[PARAMETER_INDEX["heart_period"], lo:hi], members.male[lo:hi])
    order = [column.name for column in cohort_columns()]
    assert list(columns) == order, "chunk_table's columns differ from popsim.io.columns"
    categories = {**categorical_columns(), "grade": group_categories(request)}
    table = pa.table({name: column_array(name, values, categories)
                      for name, values in columns.items()})
    return with_field_metadata(table)


def output_metadata(request: CohortRequest, command: str | None = None) -> dict[str, str]:
    """A cohort file's metadata: provenance, units, the definition, the seed and the request
    (popsim.io.files.popsim_metadata)."""
    return popsim_metadata({"units": column_units(), "cohort_definition": request.spec.text,
                            "seed": str(request.seed), "request": describe(request)}, command)
