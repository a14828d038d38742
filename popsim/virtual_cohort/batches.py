"""A chunk of members run to steady state on the CPU, in batches a progress report can follow,
and the Numba threads the kernels use."""

from __future__ import annotations

from typing import Callable

import numba
import numpy as np

from popsim.errors import InputError
from popsim.model.defaults import CHUNK_SIZE
from popsim.solver import run_cohort
from popsim.virtual_cohort.request import CohortRequest, is_integer
from popsim.virtual_cohort.sampling import Members


def run_chunk(request: CohortRequest, members: Members, lo: int, hi: int,
              on_batch: Callable[[int], None] | None = None) -> dict:
    """Integrate members lo..hi-1 to their steady state. With ``on_batch`` (a progress
    report) the chunk runs in batches of progress_batch() members on the CPU, each reported as
    it ends, and in one call on a GPU; every member's row is the same either way (members are
    independent)."""
    if on_batch is not None and request.settings.device == "cuda":
        result = run_chunk(request, members, lo, hi)
        on_batch(hi - lo)
        return result
    if on_batch is None:
        return run_cohort(members.params[:, lo:hi], request.valve_code, request.settings,
                          request.min_beats, request.max_beats, request.steady_tol,
                          members.starts[lo:hi])
    parts = []
    step = progress_batch()
    for first in range(lo, hi, step):
        last = min(first + step, hi)
        parts.append(run_chunk(request, members, first, last))
        on_batch(last - first)
    return {key: np.concatenate([part[key] for part in parts]) for key in parts[0]}


def progress_batch() -> int:
    """Members per kernel call when progress is shown: prange gives each thread an equal share
    of a call's members, and members take different numbers of beats, so a call needs many
    members per thread to keep them all busy (docs/performance.md, "Progress batches"). A
    cohort's chunk is one batch; a sensitivity analysis's Saltelli points come in batches of
    this size."""
    return max(CHUNK_SIZE, 64 * numba.get_num_threads())


def check_threads(threads: int | None) -> None:
    """Numba threads for the kernels: None (as they are) or an integer in [1, the cores]."""
    limit = numba.config.NUMBA_NUM_THREADS
    if threads is not None and not (is_integer(threads) and 1 <= threads <= limit):
        raise InputError("threads", f"an integer in [1, {limit}]", threads)


def set_threads(threads: int | None) -> int:
    """Numba's threads for this thread's kernels (None: as they are); returns the count."""
    check_threads(threads)
    if threads is None:
        return numba.get_num_threads()
    numba.set_num_threads(threads)
    return threads
