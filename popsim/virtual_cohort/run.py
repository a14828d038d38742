"""Run a cohort request to its Parquet file, chunk by chunk, resumable, one writer at a time."""

from __future__ import annotations

from pathlib import Path

from popsim.virtual_cohort.members import (
    CohortRequest, Members, run_chunks, sample_members, start_members,
)
from popsim.io.guard import RUN_SIBLINGS, OutputLock, check_parquet_target, check_unlocked
from popsim.progress import Progress
from popsim.io.chunks import ChunkStore
from popsim.virtual_cohort.rows import chunk_table, output_metadata


def chunk_bounds(request: CohortRequest) -> list[tuple[int, int]]:
    """(first, past-last) member of every chunk (or Dask partition)."""
    return [(lo, min(lo + request.chunk_size, request.size))
            for lo in range(0, request.size, request.chunk_size)]


def prepare_run(request: CohortRequest, out: Path, resume: bool,
                store: type[ChunkStore] = ChunkStore, overwrite: bool = False) -> Members:
    """Everything that can refuse a run, before anything is created: the output path (an
    existing result only with ``overwrite``), its lock, an interrupted run in ``OUT.parts/``
    and the members' parameters (sampled here, started later). Raises InputError; returns
    the sampled members."""
    out = Path(out)
    if store.layout == "file":
        check_parquet_target(out, beside=RUN_SIBLINGS, overwrite=overwrite or resume)
    check_unlocked(out)
    store.check(out, request.fingerprint(), resume)
    return sample_members(request)


def run_to_parquet(request: CohortRequest, out: Path, resume: bool = False,
                   progress: Progress | None = None, command: str | None = None,
                   members: Members | None = None, overwrite: bool = False) -> Path:
    """Sample the cohort, integrate the chunks not yet saved, and write ``out``.

    Every chunk is saved as it finishes; an interrupted run (Ctrl-C, a kill, a crash) keeps
    them, and ``resume=True`` computes only the missing ones. An existing ``out`` is
    replaced only with ``overwrite``. ``members`` are those prepare_run returned, if it was
    called first. Returns ``out``."""
    out = Path(out)
    if members is None:
        members = prepare_run(request, out, resume, overwrite=overwrite)
    with OutputLock(out, command):
        store = ChunkStore(out, request.fingerprint(), resume)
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
    return out
