"""What runs on a Dask worker: one partition of a cohort, and the kernels' warm-up.

A task carries everything its rows depend on (the request and the partition's slice of the
sampled members), runs the same Numba kernel as a local run and returns the partition as
Parquet bytes. The worker writes nothing: the client saves what comes back, so a task that Dask
runs again after a worker was lost cannot write a row twice, and workers need no filesystem
shared with the client. Imported only on the Dask path (it needs ``distributed``).
"""

from __future__ import annotations

import asyncio
import functools
import hashlib
import importlib.util
import os
import signal
import threading
from dataclasses import dataclass
from pathlib import Path

import numba
import numpy as np
import pyarrow as pa
import pyarrow.parquet as pq
from distributed import WorkerPlugin, get_worker

from popsim._version import __version__
from popsim.io.files import encoded_metadata
from popsim.solver import run_cohort
from popsim.virtual_cohort.batches import run_chunk
from popsim.virtual_cohort.request import CohortRequest
from popsim.virtual_cohort.sampling import Members
from popsim.virtual_cohort.rows import chunk_table

# The kernel runs its own prange threads: two tasks of one worker calling it at once would
# oversubscribe the cores (and compete for a first compile). Tasks of a worker
# therefore take turns, each with the worker's threads as Numba threads.
_KERNEL_LOCK = threading.Lock()
_PARTITIONS_RUN = 0


@dataclass(frozen=True)
class Partition:
    """Members lo..hi-1 of a request, as sampled by the client."""
    index: int
    lo: int
    hi: int
    request: CohortRequest
    members: Members
    metadata: dict[str, str]       # the output's schema metadata (units, provenance, ...)
    code: str                      # code_identity() of the client
    threads: int | None = None     # Numba threads per task; None: the worker's threads

    @property
    def rows(self) -> int:
        return self.hi - self.lo


def slice_members(members: Members, lo: int, hi: int) -> Members:
    """Copies, so that a task pickles its own members and not the whole cohort."""
    return Members(members.params[:, lo:hi].copy(), members.starts[lo:hi].copy(),
                   members.group[lo:hi].copy(), members.male[lo:hi].copy(),
                   members.member_id[lo:hi].copy(),
                   {name: column[lo:hi].copy() for name, column in members.body.items()},
                   members.ejection_shares(lo, hi).copy())


def _numba_threads(requested: int | None) -> int:
    try:
        threads = requested or get_worker().state.nthreads
    except ValueError:  # not on a worker (called directly, in tests)
        threads = requested or numba.config.NUMBA_NUM_THREADS
    return max(1, min(int(threads), numba.config.NUMBA_NUM_THREADS))


@functools.cache
def code_identity() -> str:
    """What the rows depend on besides the request: popsim's sources (every module of popsim
    and its subpackages, of kernels and of cohorts, so that none that computes or writes a
    row is missed) and the numerical
    libraries' versions. Client and workers must agree, or the dataset could mix rows of
    different code."""
    digest = hashlib.sha256()
    for package in ("popsim", "popsim.kernels", "popsim.cohorts"):
        folder = Path(importlib.util.find_spec(package).origin).parent
        sources = folder.rglob("*.py") if package == "popsim" else folder.glob("*.py")
        for source in sorted(sources):  # popsim's subpackages; kernels and cohorts are flat
            if package == "popsim" and (source.is_relative_to(folder / "kernels")
                                        or source.is_relative_to(folder / "cohorts")):
                continue  # installed inside popsim/: counted as their own packages below
            name = source.relative_to(folder).as_posix()
            digest.update(f"{package}/{name}".encode() + source.read_bytes())
    return f"popsim {__version__} (sources {digest.hexdigest()[:12]}), numba " \
        f"{numba.__version__}, numpy {np.__version__}, pyarrow {pa.__version__}"


def _check_code(code: str) -> None:
    if code != code_identity():
        raise RuntimeError(f"this worker runs {code_identity()}, the client {code}: "
                           "install the same popsim and libraries on every worker")


def run_partition(part: Partition) -> tuple[int, bytes]:
    """Integrate one partition; returns (index, its rows as Parquet bytes)."""
    global _PARTITIONS_RUN
    _check_code(part.code)
    with _KERNEL_LOCK:
        numba.set_num_threads(_numba_threads(part.threads))  # thread-local in Numba
        result = run_chunk(part.request, part.members, 0, part.rows)
        _PARTITIONS_RUN += 1
    table = chunk_table(part.request, part.members, 0, part.rows, result)
    table = table.replace_schema_metadata(encoded_metadata(part.metadata))
    sink = pa.BufferOutputStream()
    pq.write_table(table, sink)
    return part.index, sink.getvalue().to_pybytes()


@dataclass(frozen=True)
class KernelTask:
    """Members run to steady state on a worker, their rows built by the client (a trial's
    chunk): parameters [parameter, member] and starts [member, state], with the valve model,
    solver settings and steady criterion of ``request``."""
    index: int
    params: np.ndarray
    starts: np.ndarray
    request: CohortRequest
    code: str                      # code_identity() of the client
    threads: int | None = None


def run_kernel_task(task: KernelTask) -> tuple[int, dict]:
    """Integrate a task's members; returns (index, the kernel's result arrays)."""
    global _PARTITIONS_RUN
    _check_code(task.code)
    request = task.request
    with _KERNEL_LOCK:
        numba.set_num_threads(_numba_threads(task.threads))
        result = run_cohort(task.params, request.valve_code, request.settings,
                            request.min_beats, request.max_beats, request.steady_tol,
                            task.starts)
        _PARTITIONS_RUN += 1
    return task.index, result


def warm_kernels() -> None:
    """Load (from Numba's on-disk cache) or compile the cohort kernel: one member, two beats
    of M1, with the argument types of every real call, so one compile serves every request."""
    from popsim.solver import SolverSettings
    from popsim.model.cases import VALVE_MODELS
    from popsim.model.parameters import default_vector

    with _KERNEL_LOCK:
        run_cohort(default_vector()[:, None], VALVE_MODELS["M1"], SolverSettings(), 2, 2, 1e-3)


class WarmKernels(WorkerPlugin):
    """Registered by the client: every worker, and every worker that joins or is restarted
    later, loads the kernel once before its first partition. The warm-up runs in a thread so
    that the worker keeps answering the scheduler during a cold compile."""

    async def setup(self, worker) -> None:
        await asyncio.to_thread(warm_kernels)


class LeaveInterruptsToTheClient(WorkerPlugin):
    """For the workers of a local cluster popsim starts: they share the terminal's process
    group, so Ctrl-C reaches them too. The client stops them itself after saving what is
    done; without this each worker would print its own KeyboardInterrupt traceback."""

    def setup(self, worker) -> None:
        if threading.current_thread() is threading.main_thread():
            signal.signal(signal.SIGINT, signal.SIG_IGN)


def worker_stats() -> dict:
    """For tests and diagnostics, run with ``client.run``: partitions (and trial chunks) this
    worker process ran, and how often the cohort kernel was compiled or loaded from the disk
    cache."""
    from popsim.kernels.cohort import simulate_cohort

    stats = simulate_cohort.stats
    return {"pid": os.getpid(), "partitions": _PARTITIONS_RUN,
            "signatures": len(simulate_cohort.signatures),
            "kernel_loads": sum(stats.cache_hits.values()) + sum(stats.cache_misses.values())}

