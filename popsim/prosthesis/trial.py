"""An in-silico valve-replacement trial (popsim implant): every member of a cohort table gets the
size of each prosthesis its annulus calls for, an effective orifice area drawn from that size's
distribution, and its own heart, vessels and heart rate run to steady state with it, from its
pre-implant start. One row per member and prosthesis: the post-implant member as a cohort row
holds it, the prosthesis and its mismatch, and the measures before and their change.

A trial is a run like a cohort: checked in full before any work, saved chunk by chunk in
OUT.parts/ (popsim.io.chunks), one writer at a time, resumable with the same request.

One module per job: popsim.prosthesis.request (the cohort, the families, the fingerprint),
plan (sizes, drawn areas, the post-implant members), rows (the trial's table); this one runs
the pairs, chunk by chunk.
"""

from __future__ import annotations

from contextlib import closing
from dataclasses import replace
from pathlib import Path

import numpy as np

from popsim.io.chunks import ChunkStore
from popsim.io.guard import (
    RUN_SIBLINGS, OutputLock, check_not_an_input, check_parquet_target, check_unlocked,
)
from popsim.kernels import layout
from popsim.model.tables import COUNTER_NAMES, SUMMARY_NAMES
from popsim.progress import Progress
from popsim.prosthesis.plan import TrialPlan, plan_trial
from popsim.prosthesis.request import TrialRequest
from popsim.prosthesis.rows import trial_metadata, trial_table
from popsim.solver import run_cohort
from popsim.virtual_cohort.request import CohortRequest
from popsim.virtual_cohort.run import chunk_bounds
from popsim.virtual_cohort.starts import fitted_starts


def running_pairs(plan: TrialPlan, lo: int, hi: int) -> np.ndarray:
    """The pairs of lo..hi-1 that run (a size fits), as indices into the chunk."""
    return np.flatnonzero(plan.runs[lo:hi])


def chunk_result(count: int, rows: np.ndarray, result: dict | None) -> dict:
    """The kernel's result for a chunk of ``count`` pairs: ``result`` at the ``rows`` that
    ran, no summary for the others."""
    out = {"status": np.full(count, layout.STATUS_NONFINITE, dtype=np.int64),
           "beats": np.zeros(count, dtype=np.int64), "change": np.full(count, np.nan),
           "summaries": np.full((count, len(SUMMARY_NAMES)), np.nan),
           "counters": np.zeros((count, len(COUNTER_NAMES)))}
    if result is not None:
        for key in out:
            out[key][rows] = result[key]
    return out


def chunk_results(request: TrialRequest, plan: TrialPlan, bounds, pending: list[int],
                  client=None, threads: int | None = None):
    """(index, kernel result) of each pending chunk: run here, in order, or on the cluster of
    ``client`` as each completes (chunks where no pair runs need no kernel)."""
    cohort = request.source.cohort
    members = plan.members
    work = {}
    for index in pending:
        lo, hi = bounds[index]
        rows = running_pairs(plan, lo, hi)
        if not rows.size:
            yield index, chunk_result(hi - lo, rows, None)
        elif client is None:
            yield index, chunk_result(hi - lo, rows, run_cohort(
                members.params[:, lo + rows], cohort.valve_code, cohort.settings,
                cohort.min_beats, cohort.max_beats, cohort.steady_tol, members.starts[lo + rows]))
        else:
            work[index] = (members.params[:, lo + rows].copy(), members.starts[lo + rows].copy())
    if work:
        from popsim.cluster.client import run_kernels_on_dask, task_key_prefix
        prefix = task_key_prefix(request.fingerprint(), "trial")
        with closing(run_kernels_on_dask(client, cohort, work, prefix, threads)) as done:
            for index, result in done:
                lo, hi = bounds[index]
                yield index, chunk_result(hi - lo, running_pairs(plan, lo, hi), result)


def start_trial(request: TrialRequest, cohort: CohortRequest, plan: TrialPlan,
                progress: Progress) -> None:
    """Each prosthesis' post-implant starts, in place: the pre-implant starts conformed to the
    new valve for its first pilots, then every member's from the regression of the pilots'
    cycle states on its parameters (popsim.virtual_cohort.starts.fitted_starts), as a cohort
    starts its members. Why: from the pre-implant start a member needs about 10 beats to its
    new cycle, from the fitted one fewer (docs/valve_replacement.md)."""
    with progress.stage("starts (pre-implant starts, then pilots per prosthesis)",
                        len(request.prostheses), "prostheses") as advance:
        for k in range(len(request.prostheses)):
            pairs = k * request.n + np.flatnonzero(plan.runs[k * request.n:(k + 1) * request.n])
            starts = plan.members.starts[pairs]
            if pairs.size and np.isfinite(starts).all():
                plan.members.starts[pairs] = fitted_starts(
                    cohort, plan.members.params[:, pairs], starts)
            advance(1)


def prepare_trial(request: TrialRequest, out: Path, resume: bool,
                  overwrite: bool = False) -> TrialPlan:
    """Everything that can refuse a trial, before anything is created: the output path, its
    lock, an interrupted trial in OUT.parts/, the members' sizes and areas."""
    out = Path(out)
    check_not_an_input(out, (request.source.path,))
    check_parquet_target(out, beside=RUN_SIBLINGS, overwrite=overwrite or resume)
    check_unlocked(out)
    keep = ChunkStore.check(out, request.fingerprint(), resume)
    return replace(plan_trial(request), keep_parts=keep)


def run_trial(request: TrialRequest, out: Path, resume: bool = False,
              progress: Progress | None = None, command: str | None = None,
              plan: TrialPlan | None = None, overwrite: bool = False, client=None,
              threads: int | None = None) -> Path:
    """Run every pair not yet saved, chunk by chunk, and write ``out`` (resumable as a
    cohort is: popsim.virtual_cohort.run; an existing ``out`` replaced only with
    ``overwrite``). With a Dask ``client`` (its workers warmed: popsim.cluster.client
    warmed_workers) the chunks' members run on its cluster (``threads`` Numba threads a task)
    and this process writes the file; the rows are the same."""
    out = Path(out)
    if plan is None:
        plan = prepare_trial(request, out, resume, overwrite)
    cohort = request.source.cohort
    with OutputLock(out, command):
        store = ChunkStore(out, request.fingerprint(), resume, keep=plan.keep_parts)
        bounds = chunk_bounds(request)
        done = store.done(bounds)
        progress = progress or Progress(request.size, quiet=True)
        start_trial(request, cohort, plan, progress)
        progress.begin(sum(hi - lo for i, (lo, hi) in enumerate(bounds) if i in done))
        pending = [index for index in range(len(bounds)) if index not in done]
        with closing(chunk_results(request, plan, bounds, pending, client, threads)) as results:
            for index, rows in results:
                lo, hi = bounds[index]
                store.save(index, trial_table(request, cohort, plan, lo, hi, rows))
                progress.update(hi - lo)
        progress.update(0, final=True)
        store.finish(len(bounds), trial_metadata(request, command))
    return out
