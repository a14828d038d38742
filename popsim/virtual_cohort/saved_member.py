"""Re-simulate one row of a cohort file from the parameters, start and settings it records."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pyarrow as pa
import pyarrow.parquet as pq

from popsim.model.body import BODY_SIZE_NAMES
from popsim.solver import BEATS_LIMIT, SolverSettings, run_member_with_waveform
from popsim.errors import InputError, MissingInput
from popsim.model.cases import VALVE_MODELS
from popsim.io.columns import NOT_RUN, NOT_SIZED, initial_state_column
from popsim.io.files import PARTS_PATTERN, REQUEST_KEY, load_json
from popsim.io.guard import arrow_path, check_name_lengths
from popsim.model.parameters import PARAMETER_NAMES, parameter_vector
from popsim.patient.simulate import SimulationResult
from popsim.model.tables import STATES


def member_file(reference: str) -> Path:
    """FILE of a member reference FILE.parquet:ROW."""
    path, sep, _ = reference.rpartition(":")
    if not sep or not path:
        raise InputError("member", "FILE.parquet:ROW", reference)
    return Path(path)


def read_member(reference: str) -> tuple[dict, dict]:
    """(row, request fingerprint) of FILE.parquet:ROW, FILE a cohort file or the dataset
    directory of a Dask run (ROW counts over its parts in name order, as readers see them)."""
    path = str(member_file(reference))
    row = reference.rpartition(":")[2]
    try:
        index = int(row)
    except ValueError:
        raise InputError("member", "FILE.parquet:ROW with ROW an integer", reference) from None
    check_name_lengths(Path(path), "member")
    if not Path(path).exists():
        raise MissingInput("member", "FILE.parquet:ROW of an existing popsim cohort file",
                           reference)
    files = sorted(Path(path).glob(PARTS_PATTERN)) if Path(path).is_dir() else [Path(path)]
    if not files:
        raise InputError("member", "a popsim cohort file or dataset directory", path)
    try:
        parts = [pq.ParquetFile(arrow_path(file)) for file in files]
    except (OSError, pa.ArrowInvalid) as err:
        raise InputError("member", "a readable popsim cohort file", f"{path}: {err}") from None
    n_rows = sum(part.metadata.num_rows for part in parts)
    if not 0 <= index < n_rows:
        raise InputError("member", f"a row in [0, {n_rows - 1}]", index)
    meta = parts[0].schema_arrow.metadata or {}
    if REQUEST_KEY.encode() not in meta:
        raise InputError("member", "a popsim cohort file (no popsim.request metadata)", path)
    try:
        fingerprint = load_json(meta[REQUEST_KEY.encode()])["fingerprint"]
    except (ValueError, KeyError, TypeError):
        raise InputError("member", "a popsim cohort file (its popsim.request metadata is "
                         "damaged)", path) from None
    for part in parts:
        if index < part.metadata.num_rows:
            return part.read().slice(index, 1).to_pylist()[0], fingerprint
        index -= part.metadata.num_rows
    raise AssertionError("unreachable: index checked against the row count")


def member_inputs(row: dict, fingerprint: dict, reference: str):
    """(parameters, start, valve code, settings) of a cohort row, checked as a cohort checks
    its members: an error naming the row's file where a column is missing or a value is out
    of range."""
    starts = [initial_state_column(state.name, state.unit) for state in STATES]
    needed = [*PARAMETER_NAMES, *starts, "valve_model"]
    missing = [name for name in needed if name not in row]
    if missing:
        raise InputError("member", f"a row of a popsim cohort file (column {missing[0]} is "
                         f"missing, {len(missing)} in all)", reference)
    if row.get("status") in (NOT_SIZED, NOT_RUN):
        raise InputError("member", "a row that ran (this trial row has status "
                         f"{row['status']}: {row.get('status_detail', '')})", reference)
    if row["valve_model"] not in VALVE_MODELS:
        raise InputError("member", "a row whose valve_model is one of " + ", ".join(
            VALVE_MODELS), row["valve_model"])
    try:
        start = np.array([row[name] for name in starts], dtype=np.float64)
    except (TypeError, ValueError):
        raise InputError("member", "a row whose start is numbers", reference) from None
    try:
        vector = parameter_vector([row[name] for name in PARAMETER_NAMES])
        settings = SolverSettings(**fingerprint["settings"])
        beats_max = int(fingerprint["max_beats"])
        beats_min = int(fingerprint["min_beats"])
        steady_tol = float(fingerprint["steady_tol"])
    except InputError as err:
        raise InputError("member", f"a row a cohort could have made ({err})",
                         reference) from None
    except (KeyError, TypeError, ValueError) as err:
        raise InputError("member", f"a cohort file with its request's settings ({err!r} in "
                         "popsim.request)", reference) from None
    if not (2 <= beats_min <= beats_max <= BEATS_LIMIT and 0 <= steady_tol < 1):
        raise InputError("member", "a cohort file with its request's settings (beats or "
                         "steady tolerance out of range in popsim.request)", reference)
    return vector, start, VALVE_MODELS[row["valve_model"]], settings, \
        (beats_min, beats_max, steady_tol)


def simulate_member_row(reference: str, waveform: bool = False) -> SimulationResult:
    row, fingerprint = read_member(reference)
    vector, start, code, settings, (beats_min, beats_max, steady_tol) = member_inputs(
        row, fingerprint, reference)
    out = run_member_with_waveform(vector, code, settings, beats_max, start=start,
                                   steady_tol=steady_tol, beats_min=beats_min)
    body = {name: float(row[name]) for name in BODY_SIZE_NAMES if row.get(name) is not None}
    return SimulationResult.from_run(out, row["valve_model"], vector, code, beats_max,
                                     steady_tol, waveform, body)
