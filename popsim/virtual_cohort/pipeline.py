"""A run's chunks in order as each is done: one after another on the CPU, and on a GPU the
next launched before this one is collected."""

from __future__ import annotations

from typing import Callable, Iterator

from popsim.solver import launch_cohort
from popsim.virtual_cohort.batches import run_chunk
from popsim.virtual_cohort.request import CohortRequest
from popsim.virtual_cohort.sampling import Members


def run_chunks(request: CohortRequest, members: Members, bounds: dict[int, tuple[int, int]],
               on_batch: Callable[[int], None] | None = None) -> Iterator[tuple[int, dict]]:
    """(index, rows) of each chunk of ``bounds`` {index: (lo, hi)}, in order, as each is
    done (run_chunk). On a GPU the next chunk is launched before this one is collected, so
    its members start in the slots this one's last members free (launch_cohort)."""
    if request.settings.device != "cuda":
        for index, (lo, hi) in bounds.items():
            yield index, run_chunk(request, members, lo, hi, on_batch)
        return
    in_flight = None
    for index, (lo, hi) in bounds.items():
        launched = index, hi - lo, launch_cohort(
            members.params[:, lo:hi], request.valve_code, request.settings, request.min_beats,
            request.max_beats, request.steady_tol, members.starts[lo:hi])
        if in_flight is not None:
            yield _collected(in_flight, on_batch)
        in_flight = launched
    if in_flight is not None:
        yield _collected(in_flight, on_batch)


def _collected(launched, on_batch) -> tuple[int, dict]:
    index, size, collect = launched
    rows = collect()
    if on_batch is not None:
        on_batch(size)
    return index, rows
