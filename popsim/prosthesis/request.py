"""A valve-replacement trial's request: the pre-implant cohort table as read (and the request
that made it), the prosthesis families and the seed of their effective areas; what decides a
trial's rows (its fingerprint, which a resume must match)."""

from __future__ import annotations

import hashlib
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import pandas as pd

from popsim.cohorts.spec import parse_spec
from popsim.errors import InputError
from popsim.io.columns import initial_state_column
from popsim.io.read import read
from popsim.model.clinical import TRIAL_PAIRED
from popsim.model.defaults import CHUNK_SIZE
from popsim.model.parameters import PARAMETER_NAMES
from popsim.model.tables import STATES
from popsim.prosthesis.catalogue import Prosthesis, load_catalogue
from popsim.solver import SolverSettings
from popsim.virtual_cohort.request import CohortRequest

TRIAL_VERSION = 1  # what decides a trial's rows beyond its inputs; a resume must match it
DVI = "doppler_velocity_index"
NEEDED = (*PARAMETER_NAMES, "member_id", "patient_id", "grade", "sex", "status", "valve_model",
          "bsa_m2", "bmi_kg_m2", *(p for p in TRIAL_PAIRED if p != DVI),
          "ao_open_area_cm2", *(initial_state_column(s.name, s.unit) for s in STATES))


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
        frame = read(path, "cohort")
        about = frame.attrs.get("popsim", {})
        request = about.get("request")
        fingerprint = request.get("fingerprint") if isinstance(request, dict) else None
        if not isinstance(fingerprint, dict) or "cohort_definition" not in about:
            raise InputError("cohort", "a popsim cohort file (its request metadata is missing)",
                             str(path))
        if "trial" in fingerprint:
            raise InputError("cohort", "a cohort file, not a trial's", str(path))
        missing = [name for name in NEEDED if name not in frame]
        if missing:
            raise InputError("cohort", f"a popsim cohort table with body size (column "
                             f"{missing[0]} is missing, {len(missing)} in all)", str(path))
        if frame.empty:
            raise InputError("cohort", "a table with members", str(path))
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
        raise InputError("cohort", f"a cohort file whose request is complete ({err!r} in "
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


def load_trial_request(cohort: str | Path, prostheses, seed: int = 0,
                       chunk_size: int = CHUNK_SIZE, catalogues=()) -> TrialRequest:
    """A trial request from a cohort file, prosthesis names or catalogue files, and further
    catalogue files (``catalogues``: the command line's --catalogue)."""
    families = tuple(load_catalogue(p) for p in prostheses) + tuple(
        load_catalogue(p, "catalogue") for p in catalogues)
    return TrialRequest(SourceCohort.read(Path(cohort)), families, seed, chunk_size)
