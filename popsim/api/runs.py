"""Runs from Python: a cohort, a sweep or a valve-replacement trial as a DataFrame.

    import popsim
    severe = popsim.cohort(n=500, grade="severe")           # one row per virtual patient
    sweep = popsim.sweep(areas=[0.6, 0.8, 1.0], n=100)      # the same patients at each area
    dask = popsim.cohort(n=500, scheduler="dask", workers=2)  # the same rows, on a Dask cluster

The rows are those the command line writes for the same request (the same runner, the same
Parquet table), so a DataFrame from here and a file from ``popsim cohort`` agree.
"""

from __future__ import annotations

import inspect
import tempfile
from dataclasses import dataclass, fields, replace
from pathlib import Path
from typing import Callable

import pandas as pd

from popsim.api.schedule import MEMBER_OPTIONS, CohortRun, Executor, check_run_output
from popsim.errors import InputError
from popsim.io.read import read
from popsim.model.defaults import CHUNK_SIZE, COHORT_SIZE, DEFAULT_GRADE
from popsim.prosthesis.catalogue import shipped_catalogues

RUN_OPTIONS_TEXT = """Keyword options (popsim.CohortRun's fields): ``valve``, ``seed``, ``spec`` (a
    definition's path or shipped name), ``sets`` ({parameter: value} for every member),
    ``steady_tol``, ``max_beats``, ``rtol``, ``atol``, ``start``, ``chunk_size``, ``device``
    ("cuda": an NVIDIA GPU, popsim[cuda]); ``out`` (the Parquet file, kept; an existing one
    replaced only with ``overwrite=True``; ``resume=True`` continues an interrupted run);
    ``threads``, or a Dask cluster: ``client`` (a dask.distributed Client), ``address``
    (tcp://HOST:PORT) or ``workers`` (local processes), ``scheduler="dask"`` (popsim[dask]);
    ``progress`` shows the stages on standard error."""


def with_run_options(function):
    """``function``'s signature with the run's keyword options (CohortRun's fields) in place of
    its ``**options``, so that help(), inspect and tab completion show them."""
    signature = inspect.signature(function)
    own = [p for p in signature.parameters.values() if p.kind is not p.VAR_KEYWORD]
    taken = {p.name for p in own}
    where = [f.name for f in fields(Executor)]  # last: what decides the rows first
    ordered = sorted(fields(CohortRun), key=lambda f: f.name in where)
    options = [inspect.Parameter(f.name, inspect.Parameter.KEYWORD_ONLY, default=f.default,
                                 annotation=f.type)
               for f in ordered if f.name not in MEMBER_OPTIONS + tuple(taken)]
    function.__signature__ = signature.replace(parameters=own + options)
    function.__doc__ = (function.__doc__ or "") + "\n\n    " + RUN_OPTIONS_TEXT
    return function


@with_run_options
def cohort(n: int = COHORT_SIZE, grade: str | None = DEFAULT_GRADE, *, case: int | None = None,
           progress: bool = False, **options) -> pd.DataFrame:
    """A virtual cohort at steady state, one row per member (docs/columns.md), as
    ``popsim cohort`` computes it: ``n`` members per grade (``grade`` one of none, mild,
    moderate, severe, critical or all) or of the paper's ``case`` 1..5."""
    return _rows(CohortRun.of(n=n, grade=None if case is not None else grade, case=case,
                              **run_options(options)), progress, "cohort.parquet")


@with_run_options
def sweep(areas, n: int = 200, *, progress: bool = False, **options) -> pd.DataFrame:
    """The same ``n`` patients at every aortic opening area of ``areas`` [cm2], as
    ``popsim sweep`` computes them: one row per patient and area, ``patient_id`` shared across
    the areas, ``area_cm2`` exactly as given."""
    try:
        areas = tuple(float(a) for a in areas)
    except (TypeError, ValueError):
        raise InputError("areas", "a sequence of opening areas in cm2", areas) from None
    return _rows(CohortRun.of(n=n, grade=None, areas=areas, **run_options(options)), progress,
                 "sweep.parquet")


def run_options(options: dict) -> dict:
    """The run's keyword options, without those that say which members run (the function's
    own arguments say that)."""
    for name in MEMBER_OPTIONS:
        if name in options:
            raise TypeError(f"unexpected keyword argument {name!r} (the members are the "
                            "function's own arguments: cohort's n, grade and case, sweep's "
                            "areas and n)")
    return options


def _rows(run: CohortRun, progress: bool, name: str) -> pd.DataFrame:
    """The rows of ``run``: written to its ``out`` where given (kept), else to a temporary
    file ``name`` (where no run can be resumed)."""
    return rows_of(lambda path, resume: replace(run, out=path, resume=resume).run(
        quiet=not progress), run.out, run.resume, name)


def rows_of(write, out, resume: bool, name: str) -> pd.DataFrame:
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


@dataclass(frozen=True, kw_only=True)
class TrialRun(Executor):
    """A valve-replacement trial as popsim.implant and the command line take it: the cohort
    file, the prostheses (shipped family names or catalogue files; ``catalogues`` more
    files), the seed of the drawn effective areas, the output and where the members run
    (``threads`` here, or a Dask cluster: Executor's ``client``, ``address``, ``workers``,
    ``scheduler``)."""
    cohort: str | Path
    prostheses: tuple = ()
    catalogues: tuple = ()
    seed: int = 0
    chunk_size: int | None = None
    out: str | Path | None = None
    resume: bool = False
    overwrite: bool = False

    def run(self, quiet: bool = True, command: str | None = None,
            announce: Callable[[str], None] | None = None) -> Path:
        """Check everything once (the executor, the request, the output and an interrupted
        trial), then run the pairs not yet saved into ``out``. Returns ``out``."""
        from popsim.progress import Progress
        from popsim.prosthesis.request import load_trial_request
        from popsim.prosthesis.trial import prepare_trial, run_trial

        if not self.prostheses and not self.catalogues:
            raise InputError("prostheses", "given at least once (" + ", ".join(
                shipped_catalogues()) + " or a catalogue file)")
        out = check_run_output(self.out)
        self.check("cpu")
        request = load_trial_request(self.cohort, list(self.prostheses), self.seed,
                                     CHUNK_SIZE if self.chunk_size is None else self.chunk_size,
                                     list(self.catalogues))
        plan = prepare_trial(request, out, self.resume, self.overwrite)
        progress = Progress(request.size, quiet=quiet)
        about = (f"popsim implant: {request.n} members x {len(request.prostheses)} prostheses ("
                 + ", ".join(p.name for p in request.prostheses) + f"), seed {self.seed}")

        def remote(client) -> Path:
            from popsim.cluster.client import warmed_workers
            with warmed_workers(client):  # before anything is written
                return run_trial(request, out, resume=self.resume, progress=progress,
                                 command=command, plan=plan, client=client,
                                 threads=self.threads)
        try:
            return self.dispatch(about, out, lambda: run_trial(
                request, out, resume=self.resume, progress=progress, command=command,
                plan=plan), remote, announce)
        finally:
            progress.close()


def implant(cohort: str | Path, prostheses, *, seed: int = 0, out: str | Path | None = None,
            resume: bool = False, overwrite: bool = False, chunk_size: int | None = None,
            threads: int | None = None, scheduler: str | None = None, client=None,
            address: str | None = None, workers: int | None = None,
            progress: bool = False) -> pd.DataFrame:
    """A valve-replacement trial of a cohort file, as ``popsim implant`` runs it: each member
    sized each prosthesis of ``prostheses`` (shipped family names, ``sapien3``, ``evolut_pro``,
    ``perimount_magna``, or catalogue .toml files), one row per member and prosthesis
    (docs/valve_replacement.md). With ``out`` the Parquet file is written there too (an
    existing file replaced only with ``overwrite=True``; an interrupted trial continues with
    ``resume=True``). On a Dask cluster (``client``, ``address``, ``workers`` or
    ``scheduler="dask"``) the members run on its workers and the rows are the same."""
    if isinstance(prostheses, (str, Path)):
        prostheses = [prostheses]
    trial = TrialRun(cohort=cohort, prostheses=tuple(prostheses), seed=seed,
                     chunk_size=chunk_size, out=out, resume=resume, overwrite=overwrite,
                     threads=threads, scheduler=scheduler, client=client, address=address,
                     workers=workers)
    return rows_of(lambda path, again: replace(trial, out=path, resume=again).run(
        quiet=not progress), out, resume, "trial.parquet")
