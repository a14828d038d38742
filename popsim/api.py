"""popsim from Python: a cohort or a sweep as a DataFrame, and any popsim file read back.

    import popsim
    severe = popsim.cohort(n=500, grade="severe")           # one row per virtual patient
    sweep = popsim.sweep(areas=[0.6, 0.8, 1.0], n=100)      # the same patients at each area
    again = popsim.read("severe.parquet")                   # categories and units restored

The rows are those the command line writes for the same request (the same runner, the same
Parquet table), so a DataFrame from here and a file from ``popsim cohort`` agree.
"""

from __future__ import annotations

import tempfile
from dataclasses import dataclass
from pathlib import Path

import pandas as pd

from popsim.virtual_cohort.members import (
    COHORT_ATOL, COHORT_RTOL, MAX_BEATS, STEADY_TOL, CohortRequest, set_threads,
)
from popsim.cohorts.spec import NOMINAL_SPEC, load_spec
from popsim.solver import SolverSettings
from popsim.errors import InputError
from popsim.progress import Progress
from popsim.io.read import read
from popsim.virtual_cohort.run import run_to_parquet

__all__ = ["cohort", "sweep", "read", "implant"]


@dataclass(frozen=True)
class RunRequest:
    """A cohort or sweep as popsim.cohort, popsim.sweep and the command line take it: what
    decides the rows (``kind``: n and grade, case or areas; then the valve model, seed,
    definition, --set values and solver settings) and where this run writes them."""
    kind: dict
    valve: str = "M3"
    seed: int = 0
    spec: str | Path | None = None    # None: the default definition (a case: the nominal one)
    sets: dict[str, float] | None = None
    steady_tol: float = STEADY_TOL
    max_beats: int = MAX_BEATS
    rtol: float = COHORT_RTOL
    atol: float = COHORT_ATOL
    start: str = "fitted"
    chunk_size: int | None = None
    device: str = "cpu"
    out: str | Path | None = None     # None: the rows only (a temporary file)
    resume: bool = False
    threads: int | None = None
    overwrite: bool = False           # replace an existing ``out``

    def cohort_request(self) -> CohortRequest:
        """The validated CohortRequest (a case without ``spec``: the nominal definition
        around the paper's patient)."""
        spec = NOMINAL_SPEC if self.spec is None and self.kind.get("case") is not None \
            else self.spec
        return CohortRequest(valve=self.valve, seed=self.seed, spec=load_spec(spec),
                             sets=dict(self.sets or {}),
                             settings=SolverSettings(rtol=self.rtol, atol=self.atol,
                                                     device=self.device),
                             steady_tol=self.steady_tol, max_beats=self.max_beats,
                             start=self.start, chunk_size=self.chunk_size, **self.kind)


def cohort(n: int = 10_000, grade: str | None = "severe", *, case: int | None = None,
           valve: str = "M3", seed: int = 0, spec: str | Path | None = None,
           sets: dict[str, float] | None = None, out: str | Path | None = None,
           resume: bool = False, threads: int | None = None, steady_tol: float = STEADY_TOL,
           max_beats: int = MAX_BEATS, rtol: float = COHORT_RTOL, atol: float = COHORT_ATOL,
           start: str = "fitted", chunk_size: int | None = None, device: str = "cpu",
           progress: bool = False, overwrite: bool = False) -> pd.DataFrame:
    """A virtual cohort at steady state, one row per member (docs/columns.md), as
    ``popsim cohort`` computes it: ``n`` members per grade (``grade`` one of none, mild,
    moderate, severe, critical or all) or of the paper's ``case`` 1..5. With ``out`` the
    Parquet file is written there too (an existing file is replaced only with
    ``overwrite=True``, and an interrupted run continues with ``resume=True``);
    ``device="cuda"`` runs the members on an NVIDIA GPU (popsim[cuda]);
    ``progress`` shows the stages on standard error."""
    if case is not None:
        grade = None
    return _run(RunRequest(
        dict(n=n, grade=grade, case=case), valve=valve, seed=seed, spec=spec, sets=sets,
        steady_tol=steady_tol, max_beats=max_beats, rtol=rtol, atol=atol, start=start,
        chunk_size=chunk_size, device=device, out=out, resume=resume, threads=threads,
        overwrite=overwrite), progress)


def sweep(areas, n: int = 200, *, valve: str = "M3", seed: int = 0,
          spec: str | Path | None = None, sets: dict[str, float] | None = None,
          out: str | Path | None = None, resume: bool = False, threads: int | None = None,
          steady_tol: float = STEADY_TOL, max_beats: int = MAX_BEATS, rtol: float = COHORT_RTOL,
          atol: float = COHORT_ATOL, start: str = "fitted", chunk_size: int | None = None,
          device: str = "cpu", progress: bool = False,
          overwrite: bool = False) -> pd.DataFrame:
    """The same ``n`` patients at every aortic opening area of ``areas`` [cm2], as
    ``popsim sweep`` computes them: one row per patient and area, ``patient_id`` shared across
    the areas, ``area_cm2`` exactly as given."""
    try:
        areas = tuple(float(a) for a in areas)
    except (TypeError, ValueError):
        raise InputError("areas", "a sequence of opening areas in cm2", areas) from None
    return _run(RunRequest(
        dict(n=n, grade=None, areas=areas), valve=valve, seed=seed, spec=spec, sets=sets,
        steady_tol=steady_tol, max_beats=max_beats, rtol=rtol, atol=atol, start=start,
        chunk_size=chunk_size, device=device, out=out, resume=resume, threads=threads,
        overwrite=overwrite), progress)


def _run(run: RunRequest, progress: bool) -> pd.DataFrame:
    request = run.cohort_request()
    out = run.out
    if out is not None and Path(out).suffix != ".parquet":
        raise InputError("out", "a path ending in .parquet", str(out))
    set_threads(run.threads)
    report = Progress(request.size, quiet=not progress)
    try:
        return _rows_of(lambda path, resume: run_to_parquet(
            request, path, resume=resume, progress=report, overwrite=run.overwrite),
            out, run.resume, "cohort.parquet")
    finally:
        report.close()


def _rows_of(write, out, resume: bool, name: str) -> pd.DataFrame:
    """The rows ``write(path, resume)`` writes: to ``out`` where given (kept), else to a
    temporary file ``name`` (where no run can be resumed)."""
    if resume and out is None:
        raise InputError("resume", "given with out: a resumed run continues its own file")
    if out is not None:
        write(Path(out), resume)
        return read(out)
    with tempfile.TemporaryDirectory(prefix="popsim-") as folder:
        path = Path(folder) / name
        write(path, False)
        return read(path)


def implant(cohort: str | Path, prostheses, *, seed: int = 0, out: str | Path | None = None,
            resume: bool = False, threads: int | None = None, chunk_size: int | None = None,
            progress: bool = False, overwrite: bool = False) -> pd.DataFrame:
    """A valve-replacement trial of a cohort file, as ``popsim implant`` runs it: each member
    sized each prosthesis of ``prostheses`` (shipped family names, ``sapien3``, ``evolut_pro``,
    ``perimount_magna``, or catalogue .toml files), one row per member and prosthesis
    (docs/valve_replacement.md). With ``out`` the Parquet file is written there too (an
    existing file replaced only with ``overwrite=True``; an interrupted trial continues with
    ``resume=True``)."""
    from popsim.prosthesis.trial import CHUNK_SIZE, load_trial_request, run_trial

    if isinstance(prostheses, (str, Path)):
        prostheses = [prostheses]
    request = load_trial_request(cohort, list(prostheses), seed,
                                 CHUNK_SIZE if chunk_size is None else chunk_size)
    if out is not None and Path(out).suffix != ".parquet":
        raise InputError("out", "a path ending in .parquet", str(out))
    set_threads(threads)
    report = Progress(request.size, quiet=not progress)
    try:
        return _rows_of(lambda path, again: run_trial(request, path, resume=again,
                                                      progress=report, overwrite=overwrite),
                        out, resume, "trial.parquet")
    finally:
        report.close()
