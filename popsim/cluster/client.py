"""Cohorts past one machine: partitions of members run on a Dask cluster, one Parquet dataset.

The client samples every member (the same ``sample_members`` and ``start_members`` as a local
run, so the rows do not depend on where or in how many pieces they run), splits them into
partitions of ``request.chunk_size`` members and submits each partition with its slice of the
members. A worker runs the same Numba kernel on it and sends the rows back as Parquet bytes;
the client saves each partition as it completes (popsim.cluster.dataset.DatasetStore). Dask
reschedules the tasks of a lost worker; a partition's file is named by its index and written
once, by the client, so no row is lost or doubled. Dask is imported only here and in
popsim.cluster.worker, never by a local run: ``pip install "popsim[dask]"``.
"""

from __future__ import annotations

import hashlib
import json
import logging
import math
import numbers
import os
import time
from collections import deque
from contextlib import closing, contextmanager, suppress
from pathlib import Path
from typing import Iterator
from urllib.parse import urlsplit

from popsim._version import __version__
from popsim.virtual_cohort.request import CohortRequest
from popsim.virtual_cohort.starts import start_members
from popsim.progress import Progress
from popsim.cluster.dataset import DatasetStore, check_replaceable
from popsim.errors import InputError
from popsim.model.defaults import SCHEDULERS
from popsim.virtual_cohort.rows import output_metadata
from popsim.virtual_cohort.run import RunPlan

ADDRESS_SCHEMES = ("tcp", "tls", "ucx", "ws", "wss")
CONNECT_TIMEOUT = "5s"       # a scheduler answers in milliseconds; a wrong address fails fast
PLUGIN_NAME = "popsim-warm-kernels"
IN_FLIGHT_PER_WORKER = 2     # one partition running, one waiting: a short tail, little held
INSTALL_HINT = 'pip install "popsim[dask]"'


def check_options(scheduler: str, address: str | None, workers: int | None,
                  threads: int | None) -> None:
    """The Dask options, before anything is imported or started."""
    if scheduler not in SCHEDULERS:
        raise InputError("scheduler", "one of " + ", ".join(SCHEDULERS), scheduler)
    if scheduler == "local":
        for name, value in (("address", address), ("workers", workers)):
            if value is not None:
                raise InputError(name, "given only with the dask scheduler", value)
        return
    if workers is not None and address is not None:
        raise InputError("workers", "left out with an address (the cluster's own workers run "
                         "the partitions)", workers)
    for name, value in (("workers", workers), ("threads", threads)):
        if value is not None and not (isinstance(value, numbers.Integral)
                                      and not isinstance(value, bool) and value >= 1):
            raise InputError(name, "an integer >= 1", value)
    if address is not None:
        check_address(address)


def check_address(address: str) -> str:
    allowed = "a Dask scheduler address, SCHEME://HOST:PORT with SCHEME one of " + \
        ", ".join(ADDRESS_SCHEMES)
    try:
        parts = urlsplit(address)
        port = parts.port
    except ValueError:
        raise InputError("address", allowed, address) from None
    if parts.scheme not in ADDRESS_SCHEMES or not parts.hostname or port is None \
            or parts.path not in ("", "/"):
        raise InputError("address", allowed, address)
    return address


def import_distributed():
    try:
        import distributed
    except ImportError:
        raise InputError("scheduler", f"local, or dask once Dask is installed ({INSTALL_HINT})",
                         "dask") from None
    return distributed


def local_cores() -> int:
    try:
        return len(os.sched_getaffinity(0))
    except AttributeError:  # not on Linux
        return os.cpu_count() or 1


@contextmanager
def open_client(address: str | None = None, workers: int | None = None,
                quiet_logs: bool = True) -> Iterator:
    """A client of the scheduler at ``address``, or of a local cluster of ``workers`` worker
    processes (default: one per core) sharing the cores; closed (and the cluster stopped)
    on exit."""
    distributed = import_distributed()
    if quiet_logs:  # the command line reports progress itself
        logging.getLogger("distributed").setLevel(logging.ERROR)
    if address is not None:
        check_address(address)
        try:
            client = distributed.Client(address, timeout=CONNECT_TIMEOUT)
        except (OSError, TimeoutError) as err:
            reason = str(err).splitlines()[0] if str(err) else type(err).__name__
            raise InputError("address", f"a reachable Dask scheduler, SCHEME://HOST:PORT "
                             f"({reason})", address) from None
        try:
            yield client
        finally:
            client.close()
        return
    # Compile (or load) the kernel here first: the workers then load it from the on-disk
    # cache this machine shares with them, instead of each compiling it at once.
    from popsim.cluster.worker import warm_kernels
    warm_kernels()
    cores = local_cores()
    workers = workers or cores
    with distributed.LocalCluster(n_workers=workers, threads_per_worker=max(1, cores // workers),
                                  processes=True, dashboard_address=None,
                                  silence_logs=logging.ERROR) as cluster, \
            distributed.Client(cluster) as client:
        from popsim.cluster.worker import LeaveInterruptsToTheClient
        client.register_plugin(LeaveInterruptsToTheClient(), name="popsim-leave-interrupts")
        yield client


def describe_cluster(client) -> str:
    threads = client.nthreads()
    return f"{len(threads)} Dask workers, {sum(threads.values())} threads at " \
        f"{client.scheduler.address}"


def task_key_prefix(fingerprint: dict, what: str = "partition") -> str:
    """Task keys are this and the task's index: the same piece of the same request is the
    same task (a rescheduled task stays itself), and two requests on one cluster never share
    a key."""
    digest = hashlib.sha256(json.dumps(fingerprint, sort_keys=True).encode())
    return f"popsim-{what}-{digest.hexdigest()[:16]}"


@contextmanager
def warmed_workers(client) -> Iterator[None]:
    """Every worker (and every one that joins during the run) loads the kernel once, before
    its first partition; a cluster whose workers cannot even import popsim is told apart here,
    in one line. The plugin is removed after the run: the scheduler would otherwise hand it to
    every worker that joins later, whatever that worker is for."""
    from popsim.cluster.worker import WarmKernels
    try:
        client.register_plugin(WarmKernels(), name=PLUGIN_NAME)
    except Exception as err:  # the worker's own error, whatever it is, is the reason
        _unregister(client)
        reason = (str(err).splitlines() or [type(err).__name__])[0]
        raise InputError("address", f"a Dask cluster whose workers run popsim {__version__} "
                         f"(a worker: {type(err).__name__}: {reason})",
                         client.scheduler.address) from None
    try:
        yield
    finally:
        _unregister(client)


def _unregister(client) -> None:
    with suppress(Exception):  # a cluster already gone needs no clean-up
        client.unregister_worker_plugin(PLUGIN_NAME)


def prepare_dask_run(request: CohortRequest, out: Path, resume: bool,
                     overwrite: bool = False) -> RunPlan:
    """popsim.virtual_cohort.run.prepare_run for a dataset directory: every refusal once,
    before a cluster is started or contacted, and before anything is created."""
    from popsim.io.guard import RUN_SIBLINGS, check_output_path, check_parquet_target
    from popsim.virtual_cohort.run import prepare_run
    out = Path(out)
    if out.is_file():  # a dataset replaces a file only where that file is popsim's Parquet
        check_parquet_target(out, beside=RUN_SIBLINGS, overwrite=overwrite or resume)
    else:
        check_output_path(out, "out", (".parquet",), directory=True, beside=RUN_SIBLINGS,
                          overwrite=overwrite or resume)
    check_replaceable(out)  # the partial run in OUT.parts/: prepare_run, as for a local run
    return prepare_run(request, out, resume, DatasetStore)


def run_plan_on_dask(plan: RunPlan, client, progress: Progress | None = None,
                     command: str | None = None, threads: int | None = None) -> Path:
    """Run a prepared plan (prepare_dask_run) on the cluster of ``client`` into its dataset
    directory. Partitions saved by an interrupted run are kept and, for a resumed plan, not
    computed again. Returns the directory."""
    from popsim.io.guard import OutputLock
    request = plan.request
    # the workers warmed before anything is written: a cluster that cannot run leaves no trace
    with warmed_workers(client), OutputLock(plan.out, command):
        store = DatasetStore(plan.out, request.fingerprint(), plan.resume, keep=plan.keep_parts)
        start_members(request, plan.members, progress)
        _run_partitions(request, plan.members, store, client, progress, command, threads)
    return plan.out


def run_on_dask(request: CohortRequest, out: Path, client, resume: bool = False,
                progress: Progress | None = None, command: str | None = None,
                threads: int | None = None, overwrite: bool = False) -> Path:
    """prepare_dask_run, then run_plan_on_dask: ``request`` run on the cluster of ``client``
    into the dataset directory ``out``. Returns ``out``."""
    return run_plan_on_dask(prepare_dask_run(request, out, resume, overwrite), client,
                            progress, command, threads)


def _run_partitions(request: CohortRequest, members, store: DatasetStore, client,
                    progress: Progress | None, command: str | None, threads: int | None):
    from popsim.cluster.worker import Partition, code_identity, run_partition, slice_members

    from popsim.virtual_cohort.run import chunk_bounds
    bounds = chunk_bounds(request)
    done = store.done(bounds)
    metadata = output_metadata(request, command)
    progress = progress or Progress(request.size, quiet=True)
    progress.begin(sum(hi - lo for i, (lo, hi) in enumerate(bounds) if i in done))
    code = code_identity()
    key_prefix = task_key_prefix(request.fingerprint())

    def submit(index: int):
        lo, hi = bounds[index]
        part = Partition(index, lo, hi, request, slice_members(members, lo, hi), metadata,
                         code, threads)
        return client.submit(run_partition, part, retries=0, pure=False,
                             key=f"{key_prefix}-{index:06d}")

    pending = [i for i in range(len(bounds)) if i not in done]
    with closing(completed_tasks(client, pending, submit)) as completed:
        for index, (_, data) in completed:
            lo, hi = bounds[index]
            store.save_bytes(index, data, hi - lo)
            progress.update(hi - lo)
    progress.update(0, final=True)
    store.finish(len(bounds), metadata)


def completed_tasks(client, indices, submit) -> Iterator[tuple[int, object]]:
    """(index, result) of the task ``submit(index)`` returns for each of ``indices``, as each
    completes. About IN_FLIGHT_PER_WORKER tasks a worker are submitted at a time (the
    scheduler and the client hold only those, a worker that joins gets work, the tail stays
    short); a result is released once the caller is done with it. On an error or Ctrl-C the
    remaining tasks are cancelled: what the caller saved stays for a resume (a caller holds
    the generator in contextlib.closing, so that its error closes it at once)."""
    # with_results: the results are fetched from the workers in the background while the
    # caller saves the previous one
    running = import_distributed().as_completed(loop=client.loop, with_results=True)
    waiting = deque(indices)
    submitted = {}  # future key -> (index, future), until the caller is done with its result
    workers = _WorkerCount(client)

    def launch(index: int):
        future = submit(index)
        submitted[future.key] = index, future
        return future

    try:
        _top_up(workers, running, waiting, launch)
        for future, result in running:
            index, _ = submitted[future.key]
            yield index, result
            del submitted[future.key]
            future.release()  # the scheduler forgets the result once it is saved
            _top_up(workers, running, waiting, launch)
    except BaseException:
        client.cancel([future for _, future in submitted.values()])
        raise


def run_kernels_on_dask(client, request: CohortRequest, tasks: dict, key_prefix: str,
                        threads: int | None = None) -> Iterator[tuple[int, dict]]:
    """(index, kernel result) of each task {index: (params, starts)} of ``request``'s valve
    model and solver settings, run on the cluster of ``client`` (popsim.cluster.worker
    run_kernel_task), as each completes; the caller warms the workers first (warmed_workers),
    before it writes anything."""
    from popsim.cluster.worker import KernelTask, code_identity, run_kernel_task
    code = code_identity()

    def submit(index: int):
        params, starts = tasks[index]
        return client.submit(run_kernel_task, KernelTask(index, params, starts, request, code,
                                                         threads),
                             retries=0, pure=False, key=f"{key_prefix}-{index:06d}")

    with closing(completed_tasks(client, list(tasks), submit)) as done:
        for index, (_, result) in done:
            yield index, result


class _WorkerCount:
    """Workers on the cluster, asked of the scheduler at most once a second."""

    def __init__(self, client, every_s: float = 1.0):
        self.client, self.every_s = client, every_s
        self._count, self._asked = 0, -math.inf

    def __call__(self) -> int:
        if time.monotonic() - self._asked >= self.every_s:
            self._count, self._asked = len(self.client.nthreads()), time.monotonic()
        return self._count


def _top_up(workers: _WorkerCount, running, waiting: deque, submit) -> None:
    """Keep about IN_FLIGHT_PER_WORKER partitions per worker submitted: the scheduler and the
    client hold only those, a worker that joins gets work, and the run's tail stays short."""
    limit = IN_FLIGHT_PER_WORKER * max(1, workers())
    while waiting and running.count() < limit:
        running.add(submit(waiting.popleft()))
