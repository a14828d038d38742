"""Cohort benchmark: an M3 severe cohort end to end, on 1 and on 2 threads.

    python benchmarks/bench_cohort.py [--n 2000] [--json out.json]

Times popsim's kernel over the same sampled members with 1 and 2 threads (parallel efficiency =
t1 / (2 t2)) and, as the machine's own ceiling, two independent one-thread processes running
the two halves of the members at the same moment (t1 / (t_a + t_b): nothing shared but the
machine, so what a shared or hyper-threaded host takes off two busy cores), the whole `popsim
cohort` path (sampling, start states, kernel, Parquet) in a fresh process, and compile time
apart (a fresh process with an empty cache). It also counts the beats each member needs from
each start strategy (fitted, the default; limit-cycle; the paper's), with the fitted start's
pilot runs timed apart.
"""

from __future__ import annotations

import argparse
import json
import os
import platform
import subprocess
import sys
import tempfile
import time

import numba
import numpy as np

from popsim.virtual_cohort.batches import run_chunk
from popsim.virtual_cohort.request import CohortRequest
from popsim.virtual_cohort.starts import build_members


def kernel_seconds(request, members, threads: int) -> tuple[float, dict]:
    numba.set_num_threads(threads)
    run_chunk(request, members, 0, min(4, request.size))  # compiled or loaded: not timed
    start = time.perf_counter()
    out = run_chunk(request, members, 0, request.size)
    return time.perf_counter() - start, out


PAIR_HALF = r"""
import pathlib, sys, time
import numba
numba.set_num_threads(1)
from popsim.virtual_cohort.batches import run_chunk
from popsim.virtual_cohort.request import CohortRequest
from popsim.virtual_cohort.starts import build_members
n, half, barrier = int(sys.argv[1]), int(sys.argv[2]), pathlib.Path(sys.argv[3])
request = CohortRequest(n=n, grade="severe", valve="M3", seed=0)
members = build_members(request)
run_chunk(request, members, 0, min(4, n))
(barrier / f"ready{half}").touch()
while len(list(barrier.glob("ready*"))) < 2:  # start both halves together
    time.sleep(0.001)
start = time.perf_counter()
run_chunk(request, members, half * (n // 2), n // 2 if half == 0 else n)
print(time.perf_counter() - start)
"""


def independent_pair_seconds(n: int) -> tuple[float, float]:
    """Kernel seconds of each half of the members, run at once by two one-thread processes."""
    with tempfile.TemporaryDirectory() as barrier:
        procs = [subprocess.Popen([sys.executable, "-c", PAIR_HALF, str(n), str(half), barrier],
                                  stdout=subprocess.PIPE, text=True) for half in (0, 1)]
        outs = [proc.communicate()[0] for proc in procs]
    if any(proc.returncode for proc in procs):
        raise RuntimeError("an independent half failed")
    return float(outs[0].split()[-1]), float(outs[1].split()[-1])


def end_to_end(n: int, cache_dir: str | None) -> float:
    with tempfile.TemporaryDirectory() as work:
        env = dict(os.environ)
        if cache_dir is not None:
            env["NUMBA_CACHE_DIR"] = cache_dir
        start = time.perf_counter()
        subprocess.run([sys.executable, "-m", "popsim", "cohort", "--n", str(n),
                        "--grade", "severe", "--quiet", "--out",
                        os.path.join(work, "out.parquet")], env=env, check=True,
                       cwd=work)
        return time.perf_counter() - start


def print_report(report: dict, pair: tuple[float, float]) -> None:
    """The benchmark's figures, one line each."""
    r, n = report, report["n"]
    first = r["beats_mean_first_400"]
    print(f"popsim cohort benchmark: M3, severe, n = {n}, this machine ({r['cpus']} cpus)")
    print(f"command: python benchmarks/bench_cohort.py --n {n}")
    print(f"kernel, 1 thread: {r['kernel_1_thread_s']:.1f} s; 2 threads: "
          f"{r['kernel_2_threads_s']:.1f} s; parallel efficiency {r['parallel_efficiency']:.0%}; "
          f"{r['members_per_s_2_threads']:.0f} members/s")
    print(f"the machine's ceiling: two independent 1-thread processes on the two halves at once "
          f"took {pair[0]:.1f} s and {pair[1]:.1f} s, efficiency t1 / (t_a + t_b) "
          f"{r['independent_pair_efficiency']:.0%}")
    print(f"popsim cohort end to end (cached kernels): {r['end_to_end_s']:.1f} s, "
          f"projected {r['projected_10000_s']:.0f} s for 10,000 members (the pilots once)")
    print(f"beats to steady state (0.1%): {r['beats_mean_fitted_start']:.2f} from the fitted "
          f"start (the default); over the first 400 members {first['fitted']:.2f} fitted, "
          f"{first['limit-cycle']:.2f} limit-cycle, {first['paper']:.2f} paper; "
          f"{r['not_converged']} of {n} not converged in 30 beats")
    print(f"sampling, nominal cycle and pilots (build_members): {r['build_members_s']:.1f} s")
    print(f"compile apart: a fresh process with an empty cache takes "
          f"{r['compile_and_20_members_fresh_cache_s']:.0f} s for 20 members (almost all of it "
          "compiling)")


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--n", type=int, default=2000)
    parser.add_argument("--json", dest="json_path")
    args = parser.parse_args()
    request = CohortRequest(n=args.n, grade="severe", valve="M3", seed=0)
    members = build_members(request)
    t1, out = kernel_seconds(request, members, 1)
    t2, out2 = kernel_seconds(request, members, min(2, numba.config.NUMBA_NUM_THREADS))
    assert np.array_equal(out["summaries"], out2["summaries"], equal_nan=True)
    pair = independent_pair_seconds(args.n)
    started = time.perf_counter()
    build_members(request)  # sampling, the nominal limit cycle and the fitted start's pilots
    build_s = time.perf_counter() - started
    other_beats = {}
    for start in ("limit-cycle", "paper"):
        other = CohortRequest(n=min(args.n, 400), grade="severe", valve="M3", seed=0,
                              start=start)
        other_beats[start] = float(run_chunk(other, build_members(other), 0,
                                             other.size)["beats"].mean())
    fitted_same = float(out["beats"][:min(args.n, 400)].mean())
    with tempfile.TemporaryDirectory() as cold:
        whole_cold = end_to_end(20, cold)
    whole = end_to_end(args.n, None)
    report = {
        "n": args.n, "machine": platform.processor() or platform.machine(),
        "cpus": os.cpu_count(), "numba": numba.__version__,
        "kernel_1_thread_s": t1, "kernel_2_threads_s": t2,
        "parallel_efficiency": t1 / (2 * t2),
        "independent_halves_s": list(pair),
        "independent_pair_efficiency": t1 / sum(pair),
        "members_per_s_2_threads": args.n / t2,
        "end_to_end_s": whole,
        # the pilots (at most 256 per group) do not grow with n: counted once
        "projected_10000_s": build_s + (whole - build_s) * 10_000 / args.n,
        "build_members_s": build_s,
        "beats_mean_fitted_start": float(out["beats"].mean()),
        "beats_mean_first_400": {"fitted": fitted_same, **other_beats},
        "not_converged": int((out["status"] != 0).sum()),
        "compile_and_20_members_fresh_cache_s": whole_cold,
    }
    print_report(report, pair)
    if args.json_path:
        with open(args.json_path, "w") as fh:
            json.dump(report, fh, indent=1)


if __name__ == "__main__":
    main()
