"""Cohort results as Parquet: one row per member, written chunk by chunk, resumable.

While a run goes on, every finished chunk is a complete Parquet file of its own in
``OUT.parts/`` (written to a temporary name and renamed, so a kill never leaves half a chunk),
next to a manifest with the request's fingerprint. At the end the chunks become the row groups
of ``OUT``, written to a temporary file and renamed into place: a file under the final name is
always complete. ``--resume`` reads the manifest, keeps the chunks already there and computes the
rest.
"""

from __future__ import annotations

import functools
import json
import shutil
import warnings
from pathlib import Path

import numpy as np
import pandas as pd
import pyarrow as pa
import pyarrow.parquet as pq

from popsim.kernels import layout
from popsim.cohorts.spec import CohortSpec, load_spec
from popsim.cohorts.timing import ActivationTiming
from popsim.model.body import BODY_SIZE_NAMES
from popsim.virtual_cohort.members import CohortRequest, Members, describe
from popsim.io.columns import (
    EJECTION_TIME_REGRESSION, GRADE_CATEGORIES, categorical_columns, cohort_columns,
    column_index, column_units, initial_state_column,
)
from popsim.patient.echo import ECHO_COLUMNS, echo_measures
from popsim.solver import status_detail, status_name
from popsim.errors import InputError, PopsimWarning
from popsim.io.guard import PARTS_SUFFIX
from popsim.io.files import atomic_path, popsim_metadata, write_table_atomically
from popsim.model.cases import CASES, base_area_cm2
from popsim.model.parameters import PARAMETER_INDEX, PARAMETER_NAMES
from popsim.model.tables import COUNTER_NAMES, STATES, SUMMARY_NAMES

MANIFEST = "manifest.json"


def reference_timing(spec: CohortSpec) -> ActivationTiming:
    """The regression a cohort's ejection times are read against."""
    return spec.timing if spec.timing is not None else default_timing()


@functools.cache
def default_timing() -> ActivationTiming:
    """The default definition's timing law, read once per process."""
    return load_spec().timing


def group_categories(request: CohortRequest) -> tuple[str, ...]:
    """The grade column's categories: every grade in clinical order (so tables of different
    grades concatenate), the paper's cases in order, or a sweep's areas in its order."""
    if request.areas is not None:
        return tuple(request.groups)
    if request.case is not None:
        return tuple(f"case {case}" for case in sorted(CASES))
    return GRADE_CATEGORIES


def member_areas(request: CohortRequest, members: Members, lo: int, hi: int) -> np.ndarray:
    """Aortic opening area A_base Ar_max of members lo..hi-1 [cm2]; a sweep's exact areas."""
    if request.areas is not None:
        return np.asarray(request.areas, dtype=np.float64)[members.member_id[lo:hi] // request.n]
    return members.params[PARAMETER_INDEX["ar_max_ao"], lo:hi] * base_area_cm2(
        members.params[PARAMETER_INDEX["d_base_ao"], lo:hi])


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
        "grade": members.group[lo:hi],
        "valve_model": np.full(hi - lo, request.valve.upper()),
        "sex": np.where(members.male[lo:hi], "male", "female"),
        "status": np.array([status_name(c) for c in codes]),
        "status_detail": np.array([status_detail(c) for c in codes]),
        "n_beats": out["beats"],
        "converged": codes == layout.STATUS_OK,
        "beat_to_beat_change": out["change"],
        "area_cm2": member_areas(request, members, lo, hi),
        **{name: members.body[name][lo:hi] for name in BODY_SIZE_NAMES},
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


def parts_directory(out: Path) -> Path:
    return Path(out).with_name(Path(out).name + PARTS_SUFFIX)


class ChunkStore:
    """The ``OUT.parts/`` directory of a run in progress."""

    # What OUT becomes: "file" (this store: one Parquet file) or "dataset" (the Dask run's
    # directory, popsim.cluster.dataset). Recorded in the manifest only when not "file", so a local
    # manifest reads as before; a resume by the other kind of run is refused by name.
    layout = "file"
    pattern = "chunk-*.parquet"

    def __init__(self, out: Path, request: CohortRequest, resume: bool):
        """Take over ``OUT.parts/`` (the caller holds OUT's lock): keep it for a resume of
        the same request, start it afresh where nothing of value is in it."""
        self.out = Path(out)
        self.dir = parts_directory(self.out)
        self.fingerprint = self.fingerprint_of(request)
        keep = self.check(self.out, request, resume)
        if self.dir.exists() and not keep:
            shutil.rmtree(self.dir)
        self.dir.mkdir(parents=True, exist_ok=True)
        manifest = self.dir / MANIFEST
        if not manifest.exists():
            tmp = manifest.with_suffix(".tmp")
            tmp.write_text(json.dumps(self.fingerprint, indent=1, sort_keys=True))
            tmp.replace(manifest)

    @classmethod
    def fingerprint_of(cls, request: CohortRequest) -> dict:
        fingerprint = request.fingerprint()
        if cls.layout != "file":
            fingerprint["layout"] = cls.layout
        return fingerprint

    @classmethod
    def saved_parts(cls, out: Path) -> list[Path]:
        folder = parts_directory(out)
        return sorted(folder.glob(cls.pattern)) if folder.is_dir() else []

    @classmethod
    def check_parts(cls, out: Path, resume: bool) -> None:
        parts = parts_directory(out)
        if parts.exists() and not parts.is_dir():
            raise InputError("out", f"a path whose {parts.name} is free (it is a file)", str(out))
        if cls.saved_parts(out) and not resume:
            raise InputError("resume", f"given to continue the interrupted run in {parts} "
                             "(or remove that directory to start again)")

    @classmethod
    def check(cls, out: Path, request: CohortRequest, resume: bool) -> bool:
        """Whether ``OUT.parts/`` is to be kept (a resume of this request with saved chunks),
        or an InputError saying why the run cannot start. Reads only."""
        out = Path(out)
        folder = parts_directory(out)
        cls.check_parts(out, resume)
        if not resume:
            return False
        if not folder.exists():
            if out.exists():
                raise InputError("resume", f"an interrupted run: {out} is already complete")
            return False
        saved = cls.saved_parts(out)
        manifest = folder / MANIFEST
        try:
            recorded = json.loads(manifest.read_text())
            if not isinstance(recorded, dict):
                raise ValueError("not a JSON object")
        except FileNotFoundError:
            if not saved:
                return False
            raise InputError("resume", f"a run whose manifest is there: {folder} holds "
                             f"{len(saved)} saved chunks but no {MANIFEST}, so the request "
                             "that made them is unknown (remove that directory to start "
                             "again)") from None
        except (OSError, ValueError) as err:
            if not saved:
                return False
            raise InputError("resume", f"a run with a readable manifest: {manifest} is "
                             f"damaged ({err}; remove {folder} to start again)") from None
        if recorded.get("layout", "file") != cls.layout:
            started = "dask" if recorded.get("layout") == "dataset" else "local"
            raise InputError("scheduler", f"{started} to resume the run in {folder} (it "
                             f"was started with --scheduler {started})")
        for key, value in cls.fingerprint_of(request).items():
            if json.dumps(recorded.get(key), sort_keys=True) != json.dumps(value,
                                                                           sort_keys=True):
                raise InputError("resume", f"the same request as the run in {folder} "
                                 f"({key} was {recorded.get(key)!r})", value)
        return True

    def path(self, index: int) -> Path:
        return self.dir / f"chunk-{index:06d}.parquet"

    def done(self, bounds: list[tuple[int, int]]) -> set[int]:
        """The chunks already saved whole; a damaged one (unreadable, or with the wrong row
        count) is removed, named in a warning, and computed again."""
        done, damaged = set(), []
        for index, (lo, hi) in enumerate(bounds):
            path = self.path(index)
            if not path.exists():
                continue
            try:
                whole = pq.read_metadata(path).num_rows == hi - lo
            except (OSError, pa.ArrowInvalid):
                whole = False
            if whole:
                done.add(index)
            else:
                damaged.append(path.name)
                path.unlink()
        if damaged:
            warnings.warn(f"{len(damaged)} saved parts of {self.dir} were damaged and are "
                          f"computed again: {', '.join(damaged[:5])}"
                          + (" ..." if len(damaged) > 5 else ""), PopsimWarning, stacklevel=2)
        return done

    def save(self, index: int, table: pa.Table) -> None:
        write_table_atomically(table, self.path(index))

    def finish(self, n_chunks: int, metadata: dict[str, str]) -> None:
        """All chunks as the row groups of the final file, renamed into place."""
        first = pq.read_table(self.path(0))
        schema = first.schema.with_metadata({k.encode(): v.encode()
                                             for k, v in metadata.items()})
        with atomic_path(self.out) as tmp, pq.ParquetWriter(tmp, schema) as writer:
            for i in range(n_chunks):
                table = first if i == 0 else pq.read_table(self.path(i))
                writer.write_table(table.cast(schema), row_group_size=max(table.num_rows, 1))
        shutil.rmtree(self.dir)


def output_metadata(request: CohortRequest, command: str | None = None) -> dict[str, str]:
    """A cohort file's metadata: provenance, units, the definition, the seed and the request
    (popsim.io.files.popsim_metadata)."""
    return popsim_metadata({"units": column_units(), "cohort_definition": request.spec.text,
                            "seed": str(request.seed), "request": describe(request)}, command)
