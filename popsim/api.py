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

__all__ = ["cohort", "sweep", "read"]


def cohort(n: int = 10_000, grade: str | None = "severe", *, case: int | None = None,
           valve: str = "M3", seed: int = 0, spec: str | Path | None = None,
           sets: dict[str, float] | None = None, out: str | Path | None = None,
           resume: bool = False, threads: int | None = None, steady_tol: float = STEADY_TOL,
           max_beats: int = MAX_BEATS, rtol: float = COHORT_RTOL, atol: float = COHORT_ATOL,
           start: str = "fitted", chunk_size: int | None = None, device: str = "cpu",
           progress: bool = False) -> pd.DataFrame:
    """A virtual cohort at steady state, one row per member (docs/columns.md), as
    ``popsim cohort`` computes it: ``n`` members per grade (``grade`` one of none, mild,
    moderate, severe, critical or all) or of the paper's ``case`` 1..5. With ``out`` the
    Parquet file is written there too (and an interrupted run continues with
    ``resume=True``); ``device="cuda"`` runs the members on an NVIDIA GPU (popsim[cuda]);
    ``progress`` shows the stages on standard error."""
    if case is not None:
        grade = None
    return _run(dict(n=n, grade=grade, case=case), valve, seed, spec, sets, out, resume,
                threads, steady_tol, max_beats, rtol, atol, start, chunk_size, device, progress)


def sweep(areas, n: int = 200, *, valve: str = "M3", seed: int = 0,
          spec: str | Path | None = None, sets: dict[str, float] | None = None,
          out: str | Path | None = None, resume: bool = False, threads: int | None = None,
          steady_tol: float = STEADY_TOL, max_beats: int = MAX_BEATS, rtol: float = COHORT_RTOL,
          atol: float = COHORT_ATOL, start: str = "fitted", chunk_size: int | None = None,
          device: str = "cpu", progress: bool = False) -> pd.DataFrame:
    """The same ``n`` patients at every aortic opening area of ``areas`` [cm2], as
    ``popsim sweep`` computes them: one row per patient and area, ``patient_id`` shared across
    the areas, ``area_cm2`` exactly as given."""
    try:
        areas = tuple(float(a) for a in areas)
    except (TypeError, ValueError):
        raise InputError("areas", "a sequence of opening areas in cm2", areas) from None
    return _run(dict(n=n, grade=None, areas=areas), valve, seed, spec, sets, out, resume,
                threads, steady_tol, max_beats, rtol, atol, start, chunk_size, device, progress)


def cohort_request(kind: dict, valve, seed, spec, sets, steady_tol, max_beats, rtol, atol,
                   start, chunk_size, device="cpu") -> CohortRequest:
    """The request of a cohort or sweep (``kind``: n and grade, case or areas), validated;
    ``spec`` a definition's path or None for the default one (for the paper's cases, the
    nominal definition around the paper's patient)."""
    if spec is None and kind.get("case") is not None:
        spec = NOMINAL_SPEC
    return CohortRequest(valve=valve, seed=seed, spec=load_spec(spec), sets=dict(sets or {}),
                         settings=SolverSettings(rtol=rtol, atol=atol, device=device),
                         steady_tol=steady_tol,
                         max_beats=max_beats, start=start, chunk_size=chunk_size, **kind)


def _run(kind, valve, seed, spec, sets, out, resume, threads, steady_tol, max_beats, rtol,
         atol, start, chunk_size, device, progress) -> pd.DataFrame:
    request = cohort_request(kind, valve, seed, spec, sets, steady_tol, max_beats, rtol, atol,
                             start, chunk_size, device)
    if out is not None and Path(out).suffix != ".parquet":
        raise InputError("out", "a path ending in .parquet", str(out))
    set_threads(threads)
    report = Progress(request.size, quiet=not progress)
    try:
        if out is not None:
            run_to_parquet(request, Path(out), resume=resume, progress=report)
            return read(out)
        with tempfile.TemporaryDirectory(prefix="popsim-") as folder:
            path = Path(folder) / "cohort.parquet"
            run_to_parquet(request, path, progress=report)
            return read(path)
    finally:
        report.close()
