"""Stiff-phase steps against Tsit5 at matched error, in one process, one thread: RKC
(research/rkc.py, stabilized explicit, order 2), ROS34PW2 (research/rosenbrock.py, linearly
implicit with the valves' Jacobian, a W-method of order 3) and Rodas5P (research/rodas.py,
order 5 with the exact Jacobian, here with the valves') on popsim's right-hand side.

    python research/bench_stiff_steps.py [--valve M1|M3] [--members 200] [--json FILE.json]

Valve model 1 runs all four; valve model 3 runs Tsit5 and RKC, the one of the three with
leaflet stops (the two linearly implicit steps have a Jacobian of the orifice flows only).

Members: the paper's cases 1, 3 and 5 and ``--members`` members of the default severe cohort
(seed 1, their parameters under M1), each 10 beats from the paper's start over a ladder of
tolerances (atol = rtol / 100). Error: popsim.baselines.comparison.state_error of the final state
against Tsit5 at rtol 1e-10 (for the cohort, the median over its members). Time: the median of
3 runs for a case, one run of all members for the cohort; compile apart. "Time at matched
error" interpolates each method's log time against its log error. RKC runs twice: with its
spectral radius estimated at every step, and every 25 steps as rkc.f does.
"""

from __future__ import annotations

import argparse
import json
import platform
import statistics
import time

import numba
import numpy as np

from bench_rosenbrock import case_vector, matched_time, rosenbrock_run  # beside
from rkc import rkc_beats  # research/rkc.py, beside this
from rodas import rodas_beats, tableau_args as rodas_args  # research/rodas.py
from popsim.baselines.comparison import state_error
from popsim.solver import SolverSettings, run_cohort
from popsim.kernels import layout as L
from popsim.virtual_cohort.request import CohortRequest
from popsim.virtual_cohort.sampling import sample_members

BEATS = 10
RTOLS = (1e-3, 1e-4, 1e-5, 1e-6, 1e-7)
MATCHED_ERRORS = (1e-4, 1e-5)
REFERENCE_RTOL = 1e-10


def tsit5_runner(valve: int):
    def run(vector, rtol):
        out = run_cohort(vector[:, None], valve, SolverSettings(rtol=rtol, atol=rtol / 100),
                         BEATS, BEATS, 0.0)
        counters = out["counters"][0]
        return out["ends"][0], counters[0], counters[2]
    return run


def rkc_runner(valve: int, spectral_every: int):
    def run(vector, rtol):
        end = np.empty(L.N_STATES)
        counters = np.zeros(5, dtype=np.int64)
        stages = np.zeros(1, dtype=np.int64)
        status = rkc_beats(vector, valve, BEATS, rtol, rtol / 100, spectral_every,
                           np.full(L.N_STATES, np.nan), end, counters, stages)
        if status != L.STATUS_OK:
            raise RuntimeError(f"rkc failed at rtol {rtol}: status {status}")
        return end, counters[0], counters[2]
    return run


def rodas_run(vector, rtol):
    end = np.empty(L.N_STATES)
    counters = np.zeros(3, dtype=np.int64)
    status = rodas_beats(vector, BEATS, *rodas_args(), rtol, rtol / 100,
                         np.full(L.N_STATES, np.nan), end, counters)
    if status != L.STATUS_OK:
        raise RuntimeError(f"rodas5p failed at rtol {rtol}: status {status}")
    return end, counters[0], counters[2]


def methods_for(valve_name: str) -> dict:
    """The methods measured for a valve model: the linearly implicit ones only without
    leaflets (their Jacobian is the orifice flows')."""
    valve = getattr(L, valve_name.upper())
    methods = {"tsit5": tsit5_runner(valve), "rkc": rkc_runner(valve, 1),
               "rkc-every-25": rkc_runner(valve, 25)}
    if not L.HAS_LEAFLETS[valve]:
        methods.update({"ros34pw2": rosenbrock_run, "rodas5p": rodas_run})
    return methods


def ladder(methods: dict, vectors: list[np.ndarray], references: list[np.ndarray],
           repeats: int) -> dict:
    """Per method and tolerance: error (median over vectors), ms for all vectors (median of
    repeats), steps and evaluations per beat (mean over vectors)."""
    rows = {name: [] for name in methods}
    for rtol in RTOLS:
        for name, run in methods.items():
            run(vectors[0], rtol)  # compiled or loaded: not timed
            times = []
            for _ in range(repeats):
                start = time.perf_counter()
                results = [run(v, rtol) for v in vectors]
                times.append(time.perf_counter() - start)
            errors = [state_error(end, ref) for (end, _, _), ref in zip(results, references)]
            rows[name].append({
                "rtol": rtol, "error": float(np.median(errors)),
                "ms": statistics.median(times) * 1e3,
                "steps_per_beat": float(np.mean([r[1] for r in results])) / BEATS,
                "evaluations_per_beat": float(np.mean([r[2] for r in results])) / BEATS})
    return rows


def report_rows(title: str, rows: dict) -> dict:
    print(f"\n{title}: | method | rtol | error | ms | steps/beat | rhs evals/beat |")
    for name, entries in rows.items():
        for r in entries:
            print(f"  | {name} | {r['rtol']:.0e} | {r['error']:.1e} | {r['ms']:.1f} | "
                  f"{r['steps_per_beat']:.0f} | {r['evaluations_per_beat']:.0f} |")
    matched = {}
    for error in MATCHED_ERRORS:
        t_ts = matched_time(rows["tsit5"], error)
        matched[f"{error:.0e}"] = {}
        for name in rows:
            if name == "tsit5":
                continue
            t_m = matched_time(rows[name], error)
            ratio = None if None in (t_m, t_ts) else t_m / t_ts
            matched[f"{error:.0e}"][name] = ratio
            text = "outside the ladders" if ratio is None else f"{ratio:.2f}"
            print(f"  at error {error:.0e}: {name} / tsit5 time = {text}")
    return matched


def cohort_vectors(n: int, valve_name: str) -> list[np.ndarray]:
    members = sample_members(CohortRequest(n=n, grade="severe", seed=1, valve=valve_name))
    return [np.ascontiguousarray(members.params[:, m]) for m in range(n)]


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--valve", choices=("M1", "M3"), default="M1")
    parser.add_argument("--members", type=int, default=200)
    parser.add_argument("--json", dest="json_path")
    args = parser.parse_args()
    numba.set_num_threads(1)
    methods = methods_for(args.valve)
    reference_run = methods["tsit5"]
    report = {"machine": platform.processor() or platform.machine(),
              "numba": numba.__version__, "beats": BEATS, "valve": args.valve, "cases": {}}
    print(f"Stiff-phase steps against Tsit5, valve model {args.valve}, {BEATS} beats, one thread")
    print(f"command: python research/bench_stiff_steps.py --valve {args.valve} "
          f"--members {args.members}")
    for case in (1, 3, 5):
        vector = case_vector(case)
        reference = reference_run(vector, REFERENCE_RTOL)[0]
        rows = ladder(methods, [vector], [reference], repeats=3)
        report["cases"][case] = {"rows": rows,
                                 "time_ratio_at_matched_error": report_rows(f"case {case}",
                                                                            rows)}
    if args.members:
        vectors = cohort_vectors(args.members, args.valve)
        references = [reference_run(v, REFERENCE_RTOL)[0] for v in vectors]
        rows = ladder(methods, vectors, references, repeats=1)
        report["cohort"] = {"members": args.members, "rows": rows,
                            "time_ratio_at_matched_error": report_rows(
                                f"{args.members} severe cohort members ({args.valve})", rows)}
    if args.json_path:
        with open(args.json_path, "w") as fh:
            json.dump(report, fh, indent=1)


if __name__ == "__main__":
    main()
