"""Does treating the valves implicitly pay? ROS34PW2 (research/rosenbrock.py) against popsim's
Tsit5 on valve model 1, at matched accuracy, in one process.

    python research/bench_rosenbrock.py [--json benchmarks/results/rosenbrock.json]

Both run 10 beats from the paper's start for the paper's case 1 (healthy) and case 3 (severe)
over a ladder of tolerances (atol = rtol / 100). Error: popsim.benchmark.state_error of the
final state against Tsit5 at rtol 1e-10. Time: median of 3 runs, one thread, compile apart.
"Time at matched error" interpolates each method's log time against its log error.
"""

from __future__ import annotations

import argparse
import json
import platform
import statistics
import time

import numba
import numpy as np

from popsim.kernels import layout as L
from rosenbrock import rosenbrock_beats, tableau_args  # research/rosenbrock.py, beside this
from popsim.baselines.comparison import state_error
from popsim.solver import SolverSettings, run_cohort
from popsim.model.cases import set_case_opening
from popsim.model.parameters import default_vector

BEATS = 10
RTOLS = (1e-3, 1e-4, 1e-5, 1e-6, 1e-7)
MATCHED_ERRORS = (1e-4, 1e-5)


def case_vector(case: int) -> np.ndarray:
    vector = default_vector()
    set_case_opening(vector, case)
    return vector


def tsit5_run(vector, rtol):
    out = run_cohort(vector[:, None], L.M1, SolverSettings(rtol=rtol, atol=rtol / 100), BEATS,
                     BEATS, 0.0)
    counters = out["counters"][0]
    return out["ends"][0], counters[0], counters[2]


def rosenbrock_run(vector, rtol):
    end = np.empty(L.N_STATES)
    counters = np.zeros(3, dtype=np.int64)
    status = rosenbrock_beats(vector, BEATS, *tableau_args(), rtol, rtol / 100,
                              np.full(L.N_STATES, np.nan), end, counters)
    if status != L.STATUS_OK:
        raise RuntimeError(f"ros34pw2 failed at rtol {rtol}: status {status}")
    return end, counters[0], counters[2]


def timed(run, vector, rtol, repeats=3):
    run(vector, rtol)  # compiled or loaded: not timed
    times = []
    for _ in range(repeats):
        start = time.perf_counter()
        result = run(vector, rtol)
        times.append(time.perf_counter() - start)
    return statistics.median(times), result


def matched_time(rows, error):
    """log-log interpolation of time at a given error; None outside the ladder."""
    pairs = sorted((r["error"], r["ms"]) for r in rows)
    errors = np.log([p[0] for p in pairs])
    if not (errors[0] <= np.log(error) <= errors[-1]):
        return None
    return float(np.exp(np.interp(np.log(error), errors, np.log([p[1] for p in pairs]))))


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--json", dest="json_path")
    args = parser.parse_args()
    numba.set_num_threads(1)
    report = {"machine": platform.processor() or platform.machine(),
              "numba": numba.__version__, "beats": BEATS, "cases": {}}
    print("ROS34PW2 (valves implicit) against Tsit5, valve model 1, 10 beats, one thread")
    print("command: python research/bench_rosenbrock.py")
    for case in (1, 3):
        vector = case_vector(case)
        reference = tsit5_run(vector, 1e-10)[0]
        rows = {"tsit5": [], "ros34pw2": []}
        for rtol in RTOLS:
            for name, run in (("tsit5", tsit5_run), ("ros34pw2", rosenbrock_run)):
                seconds, (end, steps, evaluations) = timed(run, vector, rtol)
                rows[name].append({"rtol": rtol, "error": state_error(end, reference),
                                   "ms": seconds * 1e3, "steps_per_beat": steps / BEATS,
                                   "evaluations_per_beat": evaluations / BEATS})
        print(f"\ncase {case}: | method | rtol | error | ms | steps/beat | rhs evals/beat |")
        for name, ladder in rows.items():
            for r in ladder:
                print(f"  | {name} | {r['rtol']:.0e} | {r['error']:.1e} | {r['ms']:.1f} | "
                      f"{r['steps_per_beat']:.0f} | {r['evaluations_per_beat']:.0f} |")
        matched = {}
        for error in MATCHED_ERRORS:
            t_rw = matched_time(rows["ros34pw2"], error)
            t_ts = matched_time(rows["tsit5"], error)
            matched[f"{error:.0e}"] = None if None in (t_rw, t_ts) else t_rw / t_ts
            text = "outside both ladders" if matched[f"{error:.0e}"] is None else \
                f"ros34pw2 / tsit5 time = {t_rw / t_ts:.2f}"
            print(f"  at error {error:.0e}: {text}")
        report["cases"][case] = {"rows": rows, "time_ratio_at_matched_error": matched}
    if args.json_path:
        with open(args.json_path, "w") as fh:
            json.dump(report, fh, indent=1)


if __name__ == "__main__":
    main()
