"""Run a cohort request to its Parquet file, chunk by chunk, resumable."""

from __future__ import annotations

from pathlib import Path

from popsim.cohort import CohortRequest, Progress, build_members, run_chunk
from popsim.results import ChunkStore, chunk_table, output_metadata


def run_to_parquet(request: CohortRequest, out: Path, resume: bool = False,
                   progress: Progress | None = None, command: str | None = None) -> Path:
    """Sample the cohort, integrate the chunks not yet saved, and write ``out``.

    Every chunk is saved as it finishes; an interrupted run (Ctrl-C, a kill, a crash) keeps
    them, and ``resume=True`` computes only the missing ones. Returns ``out``."""
    out = Path(out)
    store = ChunkStore(out, request, resume)
    members = build_members(request)
    total = request.size
    bounds = [(lo, min(lo + request.chunk_size, total))
              for lo in range(0, total, request.chunk_size)]
    done = store.done(len(bounds))
    progress = progress or Progress(total, quiet=True)
    progress.begin(sum(hi - lo for i, (lo, hi) in enumerate(bounds) if i in done))
    for index, (lo, hi) in enumerate(bounds):
        if index in done:
            continue
        result = run_chunk(request, members, lo, hi)
        store.save(index, chunk_table(request, members, lo, hi, result))
        progress.update(hi - lo)
    progress.update(0, final=True)
    store.finish(len(bounds), output_metadata(request, command))
    return out
