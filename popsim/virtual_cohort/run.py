"""Run a cohort request to its Parquet file, chunk by chunk, resumable, one writer at a time."""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

from popsim.io.chunks import ChunkStore
from popsim.io.guard import RUN_SIBLINGS, OutputLock, check_parquet_target, check_unlocked
from popsim.progress import Progress
from popsim.virtual_cohort.pipeline import run_chunks
from popsim.virtual_cohort.request import CohortRequest
from popsim.virtual_cohort.rows import chunk_table, output_metadata
from popsim.virtual_cohort.sampling import Members, sample_members
from popsim.virtual_cohort.starts import start_members


@dataclass
class RunPlan:
    """A run that passed every check (prepare_run): its request, its output, whether it
    resumes, its sampled members (started later) and whether ``OUT.parts/`` is kept."""
    request: CohortRequest
    out: Path
    resume: bool
    members: Members
    keep_parts: bool


def chunk_bounds(request) -> list[tuple[int, int]]:
    """(first, past-last) member of every chunk (or Dask partition) of a request of
    ``size`` members in chunks of ``chunk_size`` (a cohort's or a trial's)."""
    return [(lo, min(lo + request.chunk_size, request.size))
            for lo in range(0, request.size, request.chunk_size)]


def prepare_run(request: CohortRequest, out: Path, resume: bool,
                store: type[ChunkStore] = ChunkStore, overwrite: bool = False) -> RunPlan:
    """Everything that can refuse a run, once and before anything is created: the output path
    (an existing result only with ``overwrite``), its lock, an interrupted run in
    ``OUT.parts/`` and the members' parameters (sampled here, started later). Raises
    InputError."""
    out = Path(out)
    if store.layout == "file":
        check_parquet_target(out, beside=RUN_SIBLINGS, overwrite=overwrite or resume)
    check_unlocked(out)
    keep = store.check(out, request.fingerprint(), resume)
    return RunPlan(request, out, resume, sample_members(request), keep)


def run_plan(plan: RunPlan, progress: Progress | None = None,
             command: str | None = None) -> Path:
    """Integrate the chunks of a prepared run not yet saved, and write its output.

    Every chunk is saved as it finishes; an interrupted run (Ctrl-C, a kill, a crash) keeps
    them, and a resumed plan computes only the missing ones. Returns the output's path."""
    request, members = plan.request, plan.members
    with OutputLock(plan.out, command):
        store = ChunkStore(plan.out, request.fingerprint(), plan.resume, keep=plan.keep_parts)
        bounds = chunk_bounds(request)
        done = store.done(bounds)
        progress = progress or Progress(request.size, quiet=True)
        start_members(request, members, progress)
        progress.begin(sum(hi - lo for i, (lo, hi) in enumerate(bounds) if i in done))
        on_batch = None if progress.quiet else progress.update
        pending = {index: b for index, b in enumerate(bounds) if index not in done}
        for index, result in run_chunks(request, members, pending, on_batch):
            lo, hi = pending[index]
            store.save(index, chunk_table(request, members, lo, hi, result))
            if on_batch is None:
                progress.update(hi - lo)
        progress.update(0, final=True)
        store.finish(len(bounds), output_metadata(request, command))
    return plan.out


def run_to_parquet(request: CohortRequest, out: Path, resume: bool = False,
                   progress: Progress | None = None, command: str | None = None,
                   overwrite: bool = False) -> Path:
    """prepare_run, then run_plan: the cohort of ``request`` written to ``out`` (an existing
    ``out`` replaced only with ``overwrite``; ``resume=True`` continues an interrupted run).
    Returns ``out``."""
    return run_plan(prepare_run(request, out, resume, overwrite=overwrite), progress, command)
