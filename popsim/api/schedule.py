"""Where a cohort or sweep runs, and the one entry point that runs it: a request, an output and
an executor (this process's threads, or a Dask cluster given as a client, an address or a
count of local workers), every check done once before anything starts."""

from __future__ import annotations

from contextlib import contextmanager, nullcontext
from dataclasses import dataclass, fields
from pathlib import Path
from typing import Any, Callable, Iterator

from popsim.errors import InputError, did_you_mean
from popsim.model.defaults import (
    COHORT_ATOL, COHORT_RTOL, COHORT_SIZE, DEFAULT_GRADE, DEFAULT_START, DEFAULT_VALVE,
    MAX_BEATS, SCHEDULERS, STEADY_TOL,
)
from popsim.progress import Progress
from popsim.virtual_cohort.batches import check_threads, set_threads
from popsim.virtual_cohort.request import CohortRequest


@dataclass(frozen=True, kw_only=True)
class Executor:
    """Where the members run: ``scheduler`` "local" (this process, ``threads`` Numba threads)
    or "dask" (partitions on a cluster: ``client``, a dask.distributed Client the caller keeps
    open; or ``address``, an existing scheduler; or ``workers`` local worker processes, one per
    core by default). None: "dask" where a client, an address or workers are given. A run
    (CohortRun, TrialRun) carries these as options of its own."""
    threads: int | None = None
    scheduler: str | None = None
    client: Any = None
    address: str | None = None
    workers: int | None = None

    @property
    def name(self) -> str:
        if self.scheduler is not None:
            return self.scheduler
        given = (self.client, self.address, self.workers)
        return "dask" if any(value is not None for value in given) else "local"

    @property
    def on_dask(self) -> bool:
        return self.name == "dask"

    def check(self, device: str) -> None:
        """The executor's options, before Dask is imported or a cluster started or contacted."""
        from popsim.cluster.client import check_options
        if self.name not in SCHEDULERS:
            raise InputError("scheduler", "one of " + ", ".join(SCHEDULERS), self.name)
        if self.client is not None and self.name == "local":
            raise InputError("client", "given only with the dask scheduler (or without "
                             "scheduler)", type(self.client).__name__)
        if self.client is not None and (self.address is not None or self.workers is not None):
            raise InputError("client", "given without address and workers (the client's "
                             "cluster runs the partitions)")
        if self.client is not None and not hasattr(self.client, "submit"):
            raise InputError("client", "a dask.distributed Client", type(self.client).__name__)
        check_options(self.name, self.address, self.workers, self.threads)
        if not self.on_dask:
            check_threads(self.threads)
        if self.on_dask and device != "cpu":
            raise InputError("device", "cpu with the dask scheduler", device)

    def dispatch(self, summary: str, out, local: Callable[[], Path] | None,
                 remote: Callable[[Any], Path] | None,
                 announce: Callable[[str], None] | None = None, device: str = "cpu") -> Path:
        """Run here, ``local()`` on ``threads`` Numba threads, or ``remote(client)`` on the
        cluster; ``announce`` first receives ``summary``, where it runs and ``out``."""
        if not self.on_dask:
            used = set_threads(self.threads)
            where = "a GPU" if device == "cuda" else f"{used} threads"
            say(announce, f"{summary}, {where} -> {out}")
            return local()
        from popsim.cluster.client import describe_cluster
        with self.dask_client() as client:
            say(announce, f"{summary}, {describe_cluster(client)} -> {out}")
            return remote(client)

    @contextmanager
    def dask_client(self) -> Iterator:
        """The cluster's client: the caller's own (left open), or one opened for the run."""
        if self.client is not None:
            with nullcontext(self.client) as client:
                yield client
            return
        from popsim.cluster.client import open_client
        with open_client(self.address, self.workers) as client:
            yield client


def check_run_output(out: Path | None) -> Path:
    """A run's output: a .parquet path (a file, or a Dask run's dataset)."""
    if out is None:
        raise InputError("out", "a path ending in .parquet")
    out = Path(out)
    if out.suffix != ".parquet":
        raise InputError("out", "a path ending in .parquet (for CSV, popsim export converts "
                         "the Parquet file)", str(out))
    return out


def run_summary(request: CohortRequest) -> str:
    """One line on what a run computes: members, groups, valve model and seed."""
    groups = request.groups if len(request.groups) <= 6 else [
        *request.groups[:2], "...", request.groups[-1]]
    return (f"popsim: {request.size} members ({len(request.groups)} groups of {request.n}: "
            f"{', '.join(groups)}), valve {request.valve.upper()}, seed {request.seed}")


def say(announce: Callable[[str], None] | None, line: str) -> None:
    """Hand ``line`` to ``announce`` where one is given (print, say)."""
    if announce is not None:
        announce(line)


def run_request(request: CohortRequest, out: Path, executor: Executor | None = None, *,
                resume: bool = False, overwrite: bool = False,
                progress: Progress | None = None, command: str | None = None,
                announce: Callable[[str], None] | None = None) -> Path:
    """Run ``request`` into ``out`` on ``executor``: the output and the executor checked,
    then run_checked. ``resume`` continues an interrupted run of the same request,
    ``overwrite`` replaces an existing result, ``announce`` receives one line on what runs
    where before the work starts. Returns ``out``; the rows are the same whichever executor
    runs them."""
    executor = executor or Executor()
    out = check_run_output(out)
    executor.check(request.settings.device)
    return run_checked(request, out, executor, resume=resume, overwrite=overwrite,
                       progress=progress, command=command, announce=announce)


def run_checked(request: CohortRequest, out: Path, executor: Executor, *, resume: bool,
                overwrite: bool, progress: Progress | None, command: str | None,
                announce: Callable[[str], None] | None) -> Path:
    """run_request once its output and executor are checked: everything else that can
    refuse the run (prepare_run), then the members sampled, started and integrated chunk by
    chunk (on Dask partition by partition, into a dataset directory)."""
    if not executor.on_dask:
        from popsim.virtual_cohort.run import prepare_run, run_plan
        plan = prepare_run(request, out, resume, overwrite=overwrite)
        return executor.dispatch(run_summary(request), out, lambda: run_plan(
            plan, progress, command), None, announce, request.settings.device)
    from popsim.cluster.client import prepare_dask_run, run_plan_on_dask
    plan = prepare_dask_run(request, out, resume, overwrite)
    return executor.dispatch(run_summary(request), f"{out}/", None, lambda client: (
        run_plan_on_dask(plan, client, progress, command, executor.threads)), announce)


@dataclass(frozen=True, kw_only=True)
class CohortRun(Executor):
    """A cohort or sweep run as popsim.cohort, popsim.sweep and the command line take it: its
    members (``n`` per group; the groups a ``grade``, the paper's ``case`` or a sweep's
    ``areas``), what else decides the rows (valve model, seed, definition, ``sets`` of fixed
    parameters, solver settings), where it writes them (``out``; ``resume`` an interrupted
    run, ``overwrite`` an existing result) and where it runs (``threads`` here, or a Dask
    cluster: ``client``, ``address``, ``workers``, ``scheduler``; Executor)."""
    n: int = COHORT_SIZE
    grade: str | None = DEFAULT_GRADE
    case: int | None = None
    areas: tuple[float, ...] | None = None
    valve: str = DEFAULT_VALVE
    seed: int = 0
    spec: str | Path | None = None    # None: the default definition (a case: the nominal one)
    sets: dict[str, float] | None = None
    steady_tol: float = STEADY_TOL
    max_beats: int = MAX_BEATS
    rtol: float = COHORT_RTOL
    atol: float = COHORT_ATOL
    start: str = DEFAULT_START
    chunk_size: int | None = None
    device: str = "cpu"
    out: str | Path | None = None
    resume: bool = False
    overwrite: bool = False

    @classmethod
    def of(cls, **options) -> "CohortRun":
        """A run from keyword options; an unknown one is a TypeError naming it, with the
        nearest option's name."""
        known = [f.name for f in fields(cls)]
        for name in options:
            if name not in known:
                raise TypeError(f"unexpected keyword argument {name!r}"
                                f"{did_you_mean(name, known)}")
        return cls(**options)

    def request(self) -> CohortRequest:
        """The validated CohortRequest (a case without ``spec``: the nominal definition around
        the paper's patient)."""
        from popsim.cohorts.spec import NOMINAL_SPEC, load_spec
        from popsim.solver import SolverSettings
        if self.sets is not None and not isinstance(self.sets, dict):
            raise InputError("sets", "a dict of parameter names and values",
                             type(self.sets).__name__)
        spec = NOMINAL_SPEC if self.spec is None and self.case is not None else self.spec
        return CohortRequest(
            n=self.n, grade=self.grade, case=self.case, areas=self.areas, valve=self.valve,
            seed=self.seed, spec=load_spec(spec), sets=dict(self.sets or {}),
            settings=SolverSettings(rtol=self.rtol, atol=self.atol, device=self.device),
            steady_tol=self.steady_tol, max_beats=self.max_beats, start=self.start,
            chunk_size=self.chunk_size)

    def run(self, quiet: bool = True, command: str | None = None,
            announce: Callable[[str], None] | None = None) -> Path:
        """Check the output and the executor, then the request, each once, and run it into
        ``out`` (run_request), its stages shown on standard error unless ``quiet``. Returns
        ``out``."""
        out = check_run_output(self.out)
        self.check(self.device)
        request = self.request()
        progress = Progress(request.size, quiet=quiet)
        try:
            return run_checked(request, out, self, resume=self.resume,
                               overwrite=self.overwrite, progress=progress, command=command,
                               announce=announce)
        finally:
            progress.close()


MEMBER_OPTIONS = ("n", "grade", "case", "areas")


def run_option_names() -> tuple[str, ...]:
    """CohortRun's fields other than its members': the keyword options of a run."""
    return tuple(f.name for f in fields(CohortRun) if f.name not in MEMBER_OPTIONS)
