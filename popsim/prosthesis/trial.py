"""An in-silico valve-replacement trial (popsim implant): every member of a cohort table gets the
size of each prosthesis its annulus calls for, an effective orifice area drawn from that size's
distribution, and its own heart, vessels and heart rate run to steady state with it, from its
pre-implant start. One row per member and prosthesis: the post-implant member as a cohort row
holds it, the prosthesis and its mismatch, and the measures before and their change.

A trial is a run like a cohort: checked in full before any work, saved chunk by chunk in
OUT.parts/ (popsim.io.chunks), one writer at a time, resumable with the same request.
"""

from __future__ import annotations

import hashlib
import zlib
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import pandas as pd
import pyarrow as pa

from popsim.cohorts.spec import parse_spec
from popsim.cohorts.timing import truncated_normals
from popsim.errors import InputError
from popsim.prosthesis.catalogue import Prosthesis, load_catalogue
from popsim.prosthesis.model import open_to_prosthesis
from popsim.model.clinical import PPM_SOURCE, TRIAL_PAIRED
from popsim.prosthesis.sizing import (
    NO_SIZE, annulus_measure, chosen_sizes, not_sized_reason, ppm_grade,
)
from popsim.io.chunks import ChunkStore
from popsim.io.columns import (
    NOT_RUN, NOT_SIZED, STATUS_CATEGORIES, TRIAL_COLUMNS, TRIAL_PAIRED_COLUMNS,
    TRIAL_STATUS_CATEGORIES, column_index, initial_state_column,
)
from popsim.io.files import popsim_metadata
from popsim.io.guard import (
    RUN_SIBLINGS, OutputLock, check_not_an_input, check_parquet_target, check_unlocked,
)
from popsim.io.read import read
from popsim.kernels import layout
from popsim.model.body import BODY_SIZE_NAMES
from popsim.model.cases import base_area_cm2
from popsim.model.parameters import PARAMETER_INDEX, PARAMETER_NAMES, check_vector
from popsim.model.tables import COUNTER_NAMES, STATES, SUMMARY_NAMES
from popsim.progress import Progress
from popsim.solver import SolverSettings, run_cohort
from popsim.virtual_cohort.members import (
    CHUNK_SIZE, CohortRequest, Members, conform_starts, fitted_starts,
)
from popsim.virtual_cohort.rows import chunk_table

TRIAL_VERSION = 1  # what decides a trial's rows beyond its inputs; a resume must match it
EOA_SPREAD_LIMIT = 3.0  # an effective area is drawn within 3 SDs of its size's mean
DVI = "doppler_velocity_index"
NEEDED = (*PARAMETER_NAMES, "member_id", "patient_id", "grade", "sex", "status", "valve_model",
          "bsa_m2", "bmi_kg_m2", *(p for p in TRIAL_PAIRED if p != DVI),
          "ao_open_area_cm2", *(initial_state_column(s.name, s.unit) for s in STATES))


def doppler_velocity_index(open_area_cm2, d_base_mm) -> np.ndarray:
    """DVI = v_LVOT / v_jet, by continuity the effective area over the outflow tract's, here
    the annulus's (the model has no outflow tract of its own) [-]."""
    return np.asarray(open_area_cm2, dtype=float) / base_area_cm2(np.asarray(d_base_mm, float))


@dataclass(frozen=True)
class SourceCohort:
    """The pre-implant cohort table, the request that made it (as recorded, and rebuilt:
    ``cohort``) and the digest of what a trial takes from it, each made once, on reading."""
    path: Path
    frame: pd.DataFrame
    fingerprint: dict
    cohort: CohortRequest
    sha256: str

    @classmethod
    def read(cls, path: Path) -> "SourceCohort":
        frame = read(path, "COHORT")
        about = frame.attrs.get("popsim", {})
        request = about.get("request")
        fingerprint = request.get("fingerprint") if isinstance(request, dict) else None
        if not isinstance(fingerprint, dict) or "cohort_definition" not in about:
            raise InputError("COHORT", "a popsim cohort file (its request metadata is missing)",
                             str(path))
        if "trial" in fingerprint:
            raise InputError("COHORT", "a cohort file, not a trial's", str(path))
        missing = [name for name in NEEDED if name not in frame]
        if missing:
            raise InputError("COHORT", f"a popsim cohort table with body size (column "
                             f"{missing[0]} is missing, {len(missing)} in all)", str(path))
        if frame.empty:
            raise InputError("COHORT", "a table with members", str(path))
        return cls(Path(path), frame, fingerprint, source_request(frame, fingerprint, path),
                   source_digest(frame))


def source_request(frame: pd.DataFrame, f: dict, path) -> CohortRequest:
    """A cohort table's request (its definition, valve, solver and steady criterion)."""
    try:
        return CohortRequest(
            n=f["n"], grade=f["grade"], case=f["case"], valve=f["valve"], seed=f["seed"],
            spec=parse_spec(frame.attrs["popsim"]["cohort_definition"]),
            sets=f["sets"], settings=SolverSettings(**f["settings"]),
            steady_tol=f["steady_tol"], min_beats=f["min_beats"],
            max_beats=f["max_beats"], start=f["start"], chunk_size=f["chunk_size"],
            areas=None if f.get("areas") is None else tuple(f["areas"]))
    except (KeyError, TypeError) as err:
        raise InputError("COHORT", f"a cohort file whose request is complete ({err!r} in "
                         "popsim.request)", str(path)) from None


def source_digest(frame: pd.DataFrame) -> str:
    """What decides a trial's inputs from a cohort table: its members' ids, parameters,
    starts, status and body size."""
    columns = ["member_id", *PARAMETER_NAMES, "bsa_m2", "bmi_kg_m2",
               *(initial_state_column(s.name, s.unit) for s in STATES)]
    values = frame[columns].to_numpy(float)
    status = frame["status"].astype(str).to_numpy()
    return hashlib.sha256(values.tobytes() + "|".join(status).encode()).hexdigest()


@dataclass(frozen=True)
class TrialRequest:
    """A trial: the pre-implant cohort, the prostheses, the seed of the effective areas."""
    source: SourceCohort
    prostheses: tuple[Prosthesis, ...]
    seed: int = 0
    chunk_size: int = CHUNK_SIZE

    def __post_init__(self):
        if not self.prostheses:
            raise InputError("prosthesis", "at least one prosthesis")
        names = [p.name for p in self.prostheses]
        if len(set(names)) != len(names):
            raise InputError("prosthesis", "different families", names)
        if isinstance(self.seed, bool) or not isinstance(self.seed, (int, np.integer)) or \
                not 0 <= self.seed < 2 ** 63:
            raise InputError("seed", "an integer in [0, 2^63)", self.seed)
        if isinstance(self.chunk_size, bool) or not isinstance(self.chunk_size, int) or \
                self.chunk_size < 1:
            raise InputError("chunk-size", "an integer >= 1", self.chunk_size)

    @property
    def n(self) -> int:
        return len(self.source.frame)

    @property
    def size(self) -> int:
        return self.n * len(self.prostheses)

    def fingerprint(self) -> dict:
        """Everything that decides the rows, with the source's request (so that a trial row
        re-simulates with its settings: popsim simulate --member)."""
        return {**self.source.fingerprint, "trial": {
            "version": TRIAL_VERSION, "source_sha256": self.source.sha256,
            "prostheses": [{"name": p.name, "sha256": hashlib.sha256(p.text.encode())
                            .hexdigest()} for p in self.prostheses],
            "seed": self.seed, "chunk_size": self.chunk_size}}


def eoa_normal_scores(name: str, seed: int, n: int) -> np.ndarray:
    """n standard normals truncated to +-EOA_SPREAD_LIMIT, one per member in the table's order,
    from a stream of the seed and the family's name (so a family's draws do not depend on
    which others the trial has, nor on which members a size fits)."""
    return truncated_normals(n, np.random.default_rng([seed, zlib.crc32(name.encode())]),
                             EOA_SPREAD_LIMIT)


@dataclass
class TrialPlan:
    """Every (prosthesis, member) pair of a trial, prosthesis by prosthesis: the post-implant
    members (struct of arrays, as a cohort's), which of them run, and the trial's columns."""
    members: Members
    runs: np.ndarray           # bool per pair: sized, and its pre-implant member ran
    status: np.ndarray         # the trial status of a pair that does not run, else ""
    detail: np.ndarray
    columns: dict[str, np.ndarray]   # the trial's own columns (trial_columns)


def source_arrays(frame: pd.DataFrame) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """The cohort's parameters [parameter, member], starts and which members ran ok (whose
    parameters are checked as a cohort checks its members)."""
    params = frame[list(PARAMETER_NAMES)].to_numpy(float).T
    starts = frame[[initial_state_column(s.name, s.unit) for s in STATES]].to_numpy(float)
    pre_ok = frame["status"].astype(str).to_numpy() == "ok"
    for row in np.flatnonzero(pre_ok):
        try:
            check_vector(params[:, row])
        except InputError as err:
            raise InputError("COHORT", f"rows a cohort could have made (row {row}: {err})"
                             ) from None
    return params, starts, pre_ok


def pair_statuses(prosthesis: Prosthesis, chosen: np.ndarray, eoa: np.ndarray,
                  d_base: np.ndarray, pre_status: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """(status, detail) of each member with this family: not_sized (no size's range holds
    its annulus), not_run (the drawn area does not fit inside the model's annulus, whose
    valve cannot open past its base, or the cohort's member did not end ok), else empty (it
    runs)."""
    status = np.full(chosen.size, "", dtype=object)
    detail = np.full(chosen.size, "", dtype=object)
    for row in np.flatnonzero(chosen == NO_SIZE):
        status[row] = NOT_SIZED
        detail[row] = not_sized_reason(prosthesis, float(d_base[row]))
    for row in np.flatnonzero((chosen != NO_SIZE) & ~(eoa < base_area_cm2(d_base))):
        status[row] = NOT_RUN
        detail[row] = (f"effective area {eoa[row]:.2f} cm2 of the "
                       f"{prosthesis.sizes[chosen[row]].name} size at least the annulus's "
                       f"{base_area_cm2(d_base[row]):.2f} cm2 (the model's valve cannot open "
                       "past its base)")
    for row in np.flatnonzero((pre_status != "ok") & (status == "")):
        status[row] = NOT_RUN
        detail[row] = f"the pre-implant member's status is {pre_status[row]}"
    return status, detail


def family_plan(request: TrialRequest, prosthesis: Prosthesis, params: np.ndarray,
                starts: np.ndarray) -> dict:
    """One family's pairs: sizes, drawn areas, statuses, post-implant parameters and starts
    (the pre-implant ones conformed to the new valve), and the trial's columns."""
    frame = request.source.frame
    d_base = params[PARAMETER_INDEX["d_base_ao"]]
    bsa, bmi = frame["bsa_m2"].to_numpy(float), frame["bmi_kg_m2"].to_numpy(float)
    chosen = chosen_sizes(prosthesis, d_base)
    sized = chosen != NO_SIZE
    index = np.where(sized, chosen, 0)
    mean = np.where(sized, np.array([s.eoa_mean_cm2 for s in prosthesis.sizes])[index], np.nan)
    sd = np.array([s.eoa_sd_cm2 for s in prosthesis.sizes])[index]
    eoa = mean + sd * eoa_normal_scores(prosthesis.name, request.seed, request.n)
    status, detail = pair_statuses(prosthesis, chosen, eoa, d_base,
                                   frame["status"].astype(str).to_numpy())
    runs = status == ""
    post, begin = params.copy(), starts.copy()
    opened = post[:, runs]
    open_to_prosthesis(opened, eoa[runs])
    post[:, runs] = opened
    if runs.any() and np.isfinite(starts[runs]).all():
        begin[runs] = conform_starts(starts[runs], post[:, runs])
    labels = np.array([s.label for s in prosthesis.sizes])[index]
    columns = {
        "prosthesis": np.full(request.n, prosthesis.name, dtype=object),
        "prosthesis_kind": np.full(request.n, prosthesis.kind, dtype=object),
        "size_mm": np.where(sized, labels, np.nan),
        "sizing_annulus": annulus_measure(d_base, prosthesis.sizing),
        "sizing_measure": np.full(request.n, f"{prosthesis.sizing} ({prosthesis.sizing_unit})",
                                  dtype=object),
        "eoa_cm2": eoa, "eoa_reference_cm2": mean,
        "eoa_index_cm2_m2": eoa / bsa, "eoa_index_predicted_cm2_m2": mean / bsa,
        "ppm": ppm_grade(eoa / bsa, bmi), "ppm_predicted": ppm_grade(mean / bsa, bmi),
    }
    return dict(params=post, starts=begin, runs=runs, status=status, detail=detail,
                columns=columns)


def plan_trial(request: TrialRequest) -> TrialPlan:
    """Size every member for every prosthesis and draw its effective area; the post-implant
    members of every pair, family by family. Raises InputError (a member a cohort could not
    have made)."""
    frame = request.source.frame
    params, starts, _ = source_arrays(frame)
    parts = [family_plan(request, p, params, starts) for p in request.prostheses]
    k = len(parts)
    members = Members(
        np.concatenate([p["params"] for p in parts], axis=1),
        np.concatenate([p["starts"] for p in parts]),
        np.tile(frame["grade"].astype(str).to_numpy(), k),
        np.tile((frame["sex"].astype(str) == "male").to_numpy(), k),
        np.tile(frame["member_id"].to_numpy(np.int64), k),
        {name: np.tile(frame[name].to_numpy(float), k) for name in BODY_SIZE_NAMES},
        np.tile(frame["ejection_share"].to_numpy(float), k) if "ejection_share" in frame
        else None)
    columns = {key: np.concatenate([p["columns"][key] for p in parts])
               for key in parts[0]["columns"]}
    return TrialPlan(members, *(np.concatenate([p[key] for p in parts])
                                for key in ("runs", "status", "detail")), columns)


def _kernel_rows(cohort: CohortRequest, plan: TrialPlan, lo: int, hi: int) -> dict:
    """The kernel's result for pairs lo..hi-1: the pairs that run are integrated (from their
    pre-implant start), the others get no summary."""
    count = hi - lo
    out = {"status": np.full(count, layout.STATUS_NONFINITE, dtype=np.int64),
           "beats": np.zeros(count, dtype=np.int64), "change": np.full(count, np.nan),
           "summaries": np.full((count, len(SUMMARY_NAMES)), np.nan),
           "counters": np.zeros((count, len(COUNTER_NAMES)))}
    rows = np.flatnonzero(plan.runs[lo:hi])
    if rows.size:
        pairs = lo + rows
        result = run_cohort(plan.members.params[:, pairs], cohort.valve_code, cohort.settings,
                            cohort.min_beats, cohort.max_beats, cohort.steady_tol,
                            plan.members.starts[pairs])
        for key in out:
            out[key][rows] = result[key]
    return out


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


def trial_bounds(request: TrialRequest) -> list[tuple[int, int]]:
    return [(lo, min(lo + request.chunk_size, request.size))
            for lo in range(0, request.size, request.chunk_size)]


def start_trial(request: TrialRequest, cohort: CohortRequest, plan: TrialPlan,
                progress: Progress) -> None:
    """Each prosthesis' post-implant starts, in place: the pre-implant starts conformed to the
    new valve for its first pilots, then every member's from the regression of the pilots'
    cycle states on its parameters (popsim.virtual_cohort.members.fitted_starts), as a cohort
    starts its members. Why: from the pre-implant start a member needs about 10 beats to its
    new cycle, from the fitted one fewer (docs/valve_replacement.md)."""
    with progress.stage("starts (pre-implant starts, then pilots per prosthesis)",
                        len(request.prostheses), "prostheses") as advance:
        for k in range(len(request.prostheses)):
            pairs = k * request.n + np.flatnonzero(plan.runs[k * request.n:(k + 1) * request.n])
            starts = plan.members.starts[pairs]
            if pairs.size and np.isfinite(starts).all():
                plan.members.starts[pairs] = fitted_starts(
                    cohort, plan.members.params[:, pairs], starts)
            advance(1)


def prepare_trial(request: TrialRequest, out: Path, resume: bool,
                  overwrite: bool = False) -> TrialPlan:
    """Everything that can refuse a trial, before anything is created: the output path, its
    lock, an interrupted trial in OUT.parts/, the members' sizes and areas."""
    out = Path(out)
    check_not_an_input(out, (request.source.path,))
    check_parquet_target(out, beside=RUN_SIBLINGS, overwrite=overwrite or resume)
    check_unlocked(out)
    ChunkStore.check(out, request.fingerprint(), resume)
    return plan_trial(request)


def run_trial(request: TrialRequest, out: Path, resume: bool = False,
              progress: Progress | None = None, command: str | None = None,
              plan: TrialPlan | None = None, overwrite: bool = False) -> Path:
    """Run every pair not yet saved, chunk by chunk, and write ``out`` (resumable as a
    cohort is: popsim.virtual_cohort.run; an existing ``out`` replaced only with
    ``overwrite``)."""
    out = Path(out)
    if plan is None:
        plan = prepare_trial(request, out, resume, overwrite)
    cohort = request.source.cohort
    with OutputLock(out, command):
        store = ChunkStore(out, request.fingerprint(), resume)
        bounds = trial_bounds(request)
        done = store.done(bounds)
        progress = progress or Progress(request.size, quiet=True)
        start_trial(request, cohort, plan, progress)
        progress.begin(sum(hi - lo for i, (lo, hi) in enumerate(bounds) if i in done))
        for index, (lo, hi) in enumerate(bounds):
            if index in done:
                continue
            rows = _kernel_rows(cohort, plan, lo, hi)
            store.save(index, trial_table(request, cohort, plan, lo, hi, rows))
            progress.update(hi - lo)
        progress.update(0, final=True)
        store.finish(len(bounds), trial_metadata(request, command))
    return out


def load_trial_request(cohort: str | Path, prostheses, seed: int = 0,
                       chunk_size: int = CHUNK_SIZE, catalogues=()) -> TrialRequest:
    """A trial request from a cohort file, prosthesis names or catalogue files, and further
    catalogue files (``catalogues``: the command line's --catalogue)."""
    families = tuple(load_catalogue(p) for p in prostheses) + tuple(
        load_catalogue(p, "catalogue") for p in catalogues)
    return TrialRequest(SourceCohort.read(Path(cohort)), families, seed, chunk_size)
