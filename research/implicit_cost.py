"""What a beat would cost with Radau IIA (order 5, implicit), from its measured parts.

    python research/implicit_cost.py [--valve M3] [--case 3] [--steps-per-beat 559]

research/stiffness.py shows that Tsit5's steps are held by stability during ejection and
that scipy's Radau takes about 4x fewer steps per beat (559 at rtol 1e-4 on M3 case 3, for
less error than popsim at 1e-5). Whether an implicit kernel would pay depends on what each of
those steps costs. A Radau IIA step with simplified Newton (Hairer & Wanner's RADAU5) needs,
per Newton iteration, the right-hand side at 3 stages and one real and one complex n x n
back-substitution (n = 22 states), and, whenever h or the Jacobian changes, a real and a
complex LU factorisation. This script times those parts here, in Numba (dense LU with partial
pivoting; LAPACK through numpy is no faster at this size), and the right-hand side on the
states of a recorded beat, then prints the cost per beat for Newton iterations per step and
refactorisation intervals, next to popsim's Tsit5 beat measured in the same run.
"""

from __future__ import annotations

import argparse
import sys
import time
from pathlib import Path

import numpy as np
from numba import njit

from popsim.kernels import layout as L
from popsim.kernels.constants import member_constants_py
from popsim.solver import SolverSettings, run_cohort, run_member_with_waveform
from popsim.model.cases import patient_vector

sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "benchmarks"))
from bench_core import _rhs_loop  # noqa: E402  the right-hand side on recorded states

BEATS = 5


@njit(cache=True)
def lu_factor(a, pivots):
    """In place, partial pivoting (the LU of a RADAU5 iteration matrix)."""
    n = a.shape[0]
    for k in range(n):
        p = k
        largest = abs(a[k, k])
        for i in range(k + 1, n):
            if abs(a[i, k]) > largest:
                largest = abs(a[i, k])
                p = i
        pivots[k] = p
        if p != k:
            for j in range(n):
                a[k, j], a[p, j] = a[p, j], a[k, j]
        inverse = 1.0 / a[k, k]
        for i in range(k + 1, n):
            a[i, k] *= inverse
            f = a[i, k]
            for j in range(k + 1, n):
                a[i, j] -= f * a[k, j]


@njit(cache=True)
def lu_solve(a, pivots, b):
    n = a.shape[0]
    for k in range(n):
        p = pivots[k]
        if p != k:
            b[k], b[p] = b[p], b[k]
    for i in range(n):
        for j in range(i):
            b[i] -= a[i, j] * b[j]
    for i in range(n - 1, -1, -1):
        for j in range(i + 1, n):
            b[i] -= a[i, j] * b[j]
        b[i] /= a[i, i]


@njit(cache=True)
def time_factor(matrix, work, pivots, repeats):
    total = 0.0
    for _ in range(repeats):
        work[:, :] = matrix
        lu_factor(work, pivots)
        total += work[0, 0].real
    return total


@njit(cache=True)
def time_solve(factored, pivots, b, repeats):
    total = 0.0
    for _ in range(repeats):
        b[:] = 1.0
        lu_solve(factored, pivots, b)
        total += b[0].real
    return total


def seconds_per_call(function, args, repeats) -> float:
    function(*args[:-1], 10)
    best = np.inf
    for _ in range(5):
        start = time.perf_counter()
        function(*args[:-1], repeats)
        best = min(best, time.perf_counter() - start)
    return best / repeats


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--valve", default="M3", choices=("M1", "M2", "M3"))
    parser.add_argument("--case", type=int, default=3)
    parser.add_argument("--steps-per-beat", type=float, default=559.0)
    args = parser.parse_args()
    code = getattr(L, args.valve)
    n = L.N_STATES if code != L.M1 else L.N_CIRCULATION_STATES
    rng = np.random.default_rng(0)
    costs = {}
    for dtype in (np.float64, np.complex128):
        matrix = (rng.random((n, n)) + n * np.eye(n)).astype(dtype)
        work = np.empty_like(matrix)
        pivots = np.zeros(n, dtype=np.int64)
        costs[dtype] = (seconds_per_call(time_factor, (matrix, work, pivots, 0), 20_000),
                        seconds_per_call(time_solve, (work, pivots, np.empty(n, dtype), 0),
                                         100_000))

    p = patient_vector(args.case)
    c = member_constants_py(p, code)
    settings = SolverSettings(rtol=1e-5, atol=1e-7)
    wave = run_member_with_waveform(p, code, settings, BEATS)["wave"]
    rhs_s = seconds_per_call(_rhs_loop, (wave, p, c, code, 0), 20) / wave.shape[0]
    params = np.tile(p[:, None], (1, 1))
    run_cohort(params, code, settings, BEATS, BEATS, 0.0)
    start = time.perf_counter()
    run_cohort(params, code, settings, BEATS, BEATS, 0.0)
    tsit5_beat = (time.perf_counter() - start) / BEATS

    factor = costs[np.float64][0] + costs[np.complex128][0]
    solve = costs[np.float64][1] + costs[np.complex128][1]
    print(f"python research/implicit_cost.py --valve {args.valve} --case {args.case} "
          f"--steps-per-beat {args.steps_per_beat:g}  (n = {n})")
    print(f"  LU real + complex {factor * 1e6:.2f} us, back-substitution real + complex "
          f"{solve * 1e6:.2f} us, right-hand side {rhs_s * 1e9:.0f} ns")
    print(f"  popsim Tsit5 (rtol 1e-5), measured: {tsit5_beat * 1e3:.2f} ms per beat")
    print("  Radau IIA estimate, ms per beat (no Jacobian cost counted):")
    print("    Newton iterations   LU every step   every 5 steps   never")
    for iterations in (1, 2, 3):
        newton = iterations * (3 * rhs_s + solve)
        row = [args.steps_per_beat * (newton + factor / every) * 1e3 for every in (1, 5, np.inf)]
        print(f"    {iterations:>17}   {row[0]:13.2f}   {row[1]:13.2f}   {row[2]:5.2f}")


if __name__ == "__main__":
    main()
