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
from popsim.body import BODY_SIZE, BODY_SIZE_NAMES
from popsim.cohort import CohortRequest, Members, describe
from popsim.echo import ECHO_COLUMNS, echo_measures
from popsim.engine import status_detail, status_name
from popsim.errors import InputError, PopsimWarning
from popsim.io import provenance, write_table_atomically
from popsim.parameters import PARAMETER_INDEX, PARAMETER_NAMES, PARAMETERS
from popsim.tables import COUNTER_NAMES, STATES, SUMMARY_NAMES, SUMMARY_UNITS

MANIFEST = "manifest.json"
START_PREFIX = "start_"


def column_units() -> dict[str, str]:
    units = {"member_id": "", "grade": "", "valve_model": "", "sex": "", "status": "",
             "status_detail": "", "n_beats": "beats", "converged": "",
             "beat_to_beat_change": "1", "area_cm2": "cm2"}
    units.update({name: BODY_SIZE[name].unit for name in BODY_SIZE_NAMES})
    units.update({name: PARAMETERS[name].unit for name in PARAMETER_NAMES})
    units.update({START_PREFIX + row.name: row.unit for row in STATES})
    units.update(SUMMARY_UNITS)
    units.update({name: "1" for name in COUNTER_NAMES})
    units.update({name: unit for name, (unit, _) in ECHO_COLUMNS.items()})
    units[EJECTION_TIME_REGRESSION] = "s"
    return units


EJECTION_TIME_REGRESSION = "ejection_time_regression_s"
EJECTION_TIME_REGRESSION_DEFINITION = (
    "ejection time that the timing law's regression (the definition's [timing], else the "
    "default definition's: Weissler 1968, normal adults) predicts for the member's heart rate "
    "and sex, without its spread")


def reference_timing(spec: CohortSpec) -> ActivationTiming:
    """The regression a cohort's ejection times are read against."""
    return spec.timing if spec.timing is not None else default_timing()


@functools.cache
def default_timing() -> ActivationTiming:
    """The default definition's timing law, read once per process."""
    return load_spec().timing


def chunk_table(request: CohortRequest, members: Members, lo: int, hi: int,
                out: dict) -> pa.Table:
    """One chunk's rows: identity, status, every parameter, the start, every summary."""
    codes = out["status"]
    columns = {
        "member_id": members.member_id[lo:hi],
        "grade": members.group[lo:hi],
        "valve_model": np.full(hi - lo, request.valve.upper()),
        "sex": np.where(members.male[lo:hi], "male", "female"),
        **{name: members.body[name][lo:hi] for name in BODY_SIZE_NAMES},
        "status": np.array([status_name(c) for c in codes]),
        "status_detail": np.array([status_detail(c) for c in codes]),
        "n_beats": out["beats"],
        "converged": codes == layout.STATUS_OK,
        "beat_to_beat_change": out["change"],
        "area_cm2": members.params[PARAMETER_INDEX["ar_max_ao"], lo:hi] * np.pi * (
            0.1 * members.params[PARAMETER_INDEX["d_base_ao"], lo:hi]) ** 2 / 4,
    }
    for i, name in enumerate(PARAMETER_NAMES):
        columns[name] = members.params[i, lo:hi]
    for j, name in enumerate(layout.STATE_NAMES):
        columns[START_PREFIX + name] = members.starts[lo:hi, j]
    for j, name in enumerate(SUMMARY_NAMES):
        columns[name] = out["summaries"][:, j]
    for j, name in enumerate(COUNTER_NAMES):
        columns[name] = out["counters"][:, j]
    frame = pd.DataFrame(columns)
    echo = echo_measures(frame)
    for name in ECHO_COLUMNS:
        columns[name] = echo[name].to_numpy()
    columns[EJECTION_TIME_REGRESSION] = reference_timing(request.spec).ejection_time_s(
        members.params[PARAMETER_INDEX["heart_period"], lo:hi], members.male[lo:hi])
    return pa.table({k: pa.array(v) for k, v in columns.items()})


def parts_directory(out: Path) -> Path:
    return Path(out).with_name(Path(out).name + ".parts")


class ChunkStore:
    """The ``OUT.parts/`` directory of a run in progress."""

    # What OUT becomes: "file" (this store: one Parquet file) or "dataset" (the Dask run's
    # directory, popsim.dataset). Recorded in the manifest only when not "file", so a local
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
        tmp = self.out.with_name(f".{self.out.name}.partial")
        with pq.ParquetWriter(tmp, schema) as writer:
            for i in range(n_chunks):
                table = first if i == 0 else pq.read_table(self.path(i))
                writer.write_table(table.cast(schema), row_group_size=max(table.num_rows, 1))
        tmp.replace(self.out)
        shutil.rmtree(self.dir)


def output_metadata(request: CohortRequest, command: str | None = None) -> dict[str, str]:
    meta = {f"popsim.{k}": v for k, v in provenance().items()}
    if command is not None:
        meta["popsim.command"] = command
    meta.update({
        "popsim.units": json.dumps(column_units()),
        "popsim.cohort_definition": request.spec.text,
        "popsim.seed": str(request.seed),
        "popsim.request": json.dumps(describe(request)),
    })
    return meta
