"""Model-core benchmark: one member, one core, 10 beats at the default tolerances.

    python benchmarks/bench_core.py [--repeats 7] [--json out.json]

For M1, M2, M3 (cases 1 and 3) it prints the median time per member, steps, rejected steps and
right-hand-side evaluations per beat, the cost of one right-hand-side evaluation measured alone
(on states recorded from the same run, so the mix of held and moving leaflets is the real one),
the kernel's time over that floor, and the compile time apart (in a fresh cache directory, in a
subprocess). Ratios matter, not the absolute seconds: this machine is shared and noisy.
"""

from __future__ import annotations

import argparse
import json
import os
import platform
import statistics
import subprocess
import sys
import tempfile
import time

import numba
import numpy as np
from numba import njit

from popsim.kernels import layout as L
from popsim.kernels.constants import member_constants_py
from popsim.kernels.integrate import simulate_member
from popsim.kernels.stepper import evaluate_rhs
from popsim.solver import SolverSettings, member_arguments, run_member_with_waveform
from popsim.model.cases import patient_vector
from popsim.model.valve_models import VALVE_MODEL_TABLE

BEATS = 10


@njit
def _rhs_loop(wave, p, c, valve_model, repeats):
    """Evaluate the right-hand side at every recorded state, ``repeats`` times over."""
    n = wave.shape[0]
    k = np.zeros((1, L.N_STATES))
    aux = np.zeros((1, L.N_AUX))
    y = np.zeros(L.N_STATES)
    held = np.zeros(L.N_VALVES, dtype=np.int64)
    cache = np.full((L.N_VALVES, L.N_CACHE), np.nan)
    cache[:, L.CACHE_X] = 0.0
    total = 0.0
    for _ in range(repeats):
        for r in range(n):
            for j in range(L.N_STATES):
                y[j] = wave[r, 1 + j]
            for v in range(L.N_VALVES):
                held[v] = np.int64(wave[r, 1 + L.N_STATES + v])
            evaluate_rhs(wave[r, 0], y, k, aux, 0, p, c, held, valve_model, cache)
            total += k[0, L.V_LV]
    return total


def time_member(code: int, case: int, repeats: int) -> dict:
    p = patient_vector(case)
    args = member_arguments(p, code, SolverSettings(rtol=1e-4, atol=1e-6), BEATS, BEATS, 0.0,
                            None, 1, record=False)
    counters = args[5].counters[0]
    simulate_member(*args)  # compiled or loaded from the cache: not timed
    times = []
    for _ in range(repeats):
        start = time.perf_counter()
        simulate_member(*args)
        times.append(time.perf_counter() - start)
    member_s = statistics.median(times)
    recorded = run_member_with_waveform(p, code, SolverSettings(), BEATS)["wave"]
    c = member_constants_py(p, code)
    rhs_repeats = max(1, 200_000 // len(recorded))
    _rhs_loop(recorded, p, c, code, 1)
    rhs_times = []
    for _ in range(5):
        start = time.perf_counter()
        _rhs_loop(recorded, p, c, code, rhs_repeats)
        rhs_times.append((time.perf_counter() - start) / (rhs_repeats * len(recorded)))
    rhs_s = statistics.median(rhs_times)
    evaluations = int(counters[2])
    return {
        "valve": VALVE_MODEL_TABLE[code].name, "case": case, "member_ms": member_s * 1e3,
        "steps_per_beat": counters[0] / BEATS, "rejected_per_beat": counters[1] / BEATS,
        "rhs_evaluations_per_beat": evaluations / BEATS, "events_per_beat": counters[3] / BEATS,
        "rhs_ns": rhs_s * 1e9, "floor_ms": evaluations * rhs_s * 1e3,
        "kernel_over_floor": member_s / (evaluations * rhs_s),
    }


COMPILE_SNIPPET = """
import time
t0 = time.perf_counter()
from popsim import simulate
t1 = time.perf_counter()
simulate("M3", 3)
t2 = time.perf_counter()
print(t1 - t0, t2 - t1)
"""


def compile_seconds() -> dict:
    """Import and first-call time in a fresh process: with an empty cache (compile), then with
    the cache it left (load)."""
    out = {}
    with tempfile.TemporaryDirectory() as cache:
        env = dict(os.environ, NUMBA_CACHE_DIR=cache)
        for label in ("cold_cache", "warm_cache"):
            run = subprocess.run([sys.executable, "-c", COMPILE_SNIPPET], env=env,
                                 capture_output=True, text=True, check=True)
            imported, first_call = map(float, run.stdout.split())
            out[label] = {"import_s": imported, "first_call_s": first_call}
    return out


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--repeats", type=int, default=7)
    parser.add_argument("--json", dest="json_path")
    parser.add_argument("--no-compile", action="store_true", help="skip the compile timing")
    args = parser.parse_args()
    numba.set_num_threads(1)
    rows = [time_member(code, case, args.repeats) for code in (L.M1, L.M2, L.M3)
            for case in (1, 3)]
    print(f"popsim model core, one member, one thread, {BEATS} beats, Tsit5 rtol 1e-4 atol 1e-6")
    print(f"command: python benchmarks/bench_core.py --repeats {args.repeats}")
    header = ("valve", "case", "ms/member", "steps/beat", "rejected/beat", "rhs/beat",
              "events/beat", "ns/rhs", "floor ms", "kernel/floor")
    print(("{:>6}{:>6}{:>11}{:>12}{:>15}{:>10}{:>13}{:>8}{:>10}{:>14}").format(*header))
    for r in rows:
        print(f"{r['valve']:>6}{r['case']:>6}{r['member_ms']:>11.2f}{r['steps_per_beat']:>12.0f}"
              f"{r['rejected_per_beat']:>15.0f}{r['rhs_evaluations_per_beat']:>10.0f}"
              f"{r['events_per_beat']:>13.1f}{r['rhs_ns']:>8.0f}{r['floor_ms']:>10.2f}"
              f"{r['kernel_over_floor']:>14.2f}")
    report = {"machine": platform.processor() or platform.machine(), "cpus": os.cpu_count(),
              "python": platform.python_version(), "numba": numba.__version__,
              "numpy": np.__version__, "rows": rows}
    if not args.no_compile:
        report["compile"] = compile_seconds()
        cold, warm = report["compile"]["cold_cache"], report["compile"]["warm_cache"]
        print(f"compile (fresh process, empty cache): first call {cold['first_call_s']:.1f} s; "
              f"with the cache: {warm['first_call_s']:.2f} s (import {warm['import_s']:.2f} s)")
    if args.json_path:
        with open(args.json_path, "w") as fh:
            json.dump(report, fh, indent=1)


if __name__ == "__main__":
    main()
