"""Two ways to fewer beats that do not pay, measured: better pilots and a learned jump.

    python research/bench_starts.py [--n 1024] [--json out.json]

A cohort member costs beats times the cost of a beat, and the beat is held by stiffness
(research/stiffness.py). From the fitted start a severe M3 member needs about 4.8 beats, and
the steady-state test needs two beats after the last change of state, so the floor is 3. This
script tests the two levers left on the beats, on the members of `popsim cohort --n N` (severe,
M3, seed 0): the group's pilots (its first pilot_count(N) members, 256 at the default N) learn,
the other members test:

1. Pilots exact: the fitted start learns from pilots run to the steady tolerance (1e-3), so
   their end states are off the cycle by about 0.1%, the size of the fit's error. Refit the
   same quadratic ridge regression (popsim.virtual_cohort.starts.cycle_state_fit) on exact cycle
   states (each learning member run to a beat-to-beat change of 1e-6) and count the beats
   from its starts.
2. A learned jump after two beats: regress the remaining distance to the cycle, y* - y2, on
   the two beat-to-beat state changes y1 - y0 and y2 - y1 (scaled, linear, ridge) over the
   learning members, jump every test member there after its second beat, and count 2 + the
   beats from the jump. This is a group-wide Anderson-type step: it learns how the fast and
   the slow modes show in the first two changes, which a per-member extrapolation cannot.

Prints the median start error per state group and the mean beats with their distribution.
"""

from __future__ import annotations

import argparse
import json
import time
from pathlib import Path

import numpy as np

from popsim.kernels import layout as L
from popsim.virtual_cohort.request import CohortRequest
from popsim.virtual_cohort.starts import (
    build_members, conform_starts, cycle_state_fit, pilot_count,
)
from popsim.solver import run_cohort

EXACT_TOL = 1e-6
EXACT_MAX_BEATS = 60
JUMP_RIDGE = 1e-6


def beats_from(request, params, starts) -> np.ndarray:
    out = run_cohort(np.ascontiguousarray(params), request.valve_code, request.settings,
                     request.min_beats, request.max_beats, request.steady_tol,
                     np.ascontiguousarray(starts))
    return out["beats"]


def ends_after(request, params, starts, beats: int) -> np.ndarray:
    out = run_cohort(np.ascontiguousarray(params), request.valve_code, request.settings,
                     beats, beats, 0.0, np.ascontiguousarray(starts))
    return out["ends"]


def median_error(states, exact, scale) -> dict:
    """Median relative distance to the cycle: chamber volumes, pressures, flows."""
    err = np.abs(states[:, :L.N_CIRCULATION_STATES] - exact[:, :L.N_CIRCULATION_STATES]) / scale
    names = L.STATE_NAMES[:L.N_CIRCULATION_STATES]
    groups = {"volumes": [i for i, s in enumerate(names) if s.startswith("v_")],
              "pressures": [i for i, s in enumerate(names) if s.startswith("p_")],
              "flows": [i for i, s in enumerate(names) if s.startswith("q_")]}
    return {g: float(np.median(err[:, idx])) for g, idx in groups.items()}


def summary(beats) -> dict:
    return {"mean_beats": float(np.mean(beats)),
            "distribution": {int(b): int(c) for b, c in zip(*np.unique(beats, return_counts=True))}}


def print_results(results: dict) -> None:
    """The table of start errors and beats, one row per start."""
    n, n_learn = results["n"], results["learning_members"]
    print(f"python research/bench_starts.py --n {n}: severe M3, learn on the "
          f"{n_learn} pilots, test on the other {n - n_learn} members")
    print("                               median distance to the cycle        mean beats")
    print("                               volumes  pressures  flows")
    for label, key, err_key in (("fitted start (popsim)", "fitted_start", "start_error"),
                                ("fit on exact cycles", "fit_on_exact_cycles", "start_error"),
                                ("learned jump after 2 beats", "learned_jump_after_two_beats",
                                 "state_error")):
        e = results[key][err_key]
        print(f"  {label:<28} {e['volumes']:8.2e} {e['pressures']:9.2e} {e['flows']:8.2e}"
              f"   {results[key]['mean_beats']:5.2f}  {results[key]['distribution']}")
    for label, key in (("(fit in sample, every member)", "fit_on_every_exact_cycle_in_sample"),
                       ("(after two beats, no jump)", "after_two_beats")):
        e = next(iter(results[key].values()))
        print(f"  {label:<28} {e['volumes']:8.2e} {e['pressures']:9.2e} {e['flows']:8.2e}")
    print(f"  exact cycles: {results['exact_cycle_beats_mean']:.1f} beats on average to a "
          f"change of {EXACT_TOL:g}")


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--n", type=int, default=1024)
    parser.add_argument("--json", type=Path)
    args = parser.parse_args()
    request = CohortRequest(n=args.n)
    members = build_members(request)
    params, fitted = members.params, members.starts
    n_learn = pilot_count(args.n)
    learn, test = slice(0, n_learn), slice(n_learn, args.n)
    started = time.perf_counter()
    exact_run = run_cohort(params, request.valve_code, request.settings, request.min_beats,
                           EXACT_MAX_BEATS, EXACT_TOL, fitted)
    exact = exact_run["ends"]
    scale = np.abs(exact[:, :L.N_CIRCULATION_STATES]).mean(axis=0)
    n_circ = L.N_CIRCULATION_STATES

    baseline = beats_from(request, params[:, test], fitted[test])

    # 1. the fitted start's regression on exact cycle states
    exact_fit = conform_starts(cycle_state_fit(params, learn, exact[learn], quadratic=True),
                               params)
    from_exact = beats_from(request, params[:, test], exact_fit[test])
    # the fit's own capacity: learned on every member's exact state, judged on the same
    every = slice(None)
    in_sample = conform_starts(cycle_state_fit(params, every, exact, quadratic=True), params)

    # 2. the learned jump after two beats
    y1 = ends_after(request, params, fitted, 1)
    y2 = ends_after(request, params, y1, 1)
    changes = np.hstack([(y1 - fitted)[:, :n_circ] / scale, (y2 - y1)[:, :n_circ] / scale])
    remaining = (exact - y2)[:, :n_circ] / scale
    x = changes[learn]
    operator = np.linalg.solve(x.T @ x + JUMP_RIDGE * np.eye(x.shape[1]), x.T @ remaining[learn])
    jumped = y2.copy()
    jumped[:, :n_circ] += (changes @ operator) * scale
    jumped = conform_starts(jumped, params)
    after_jump = 2 + beats_from(request, params[:, test], jumped[test])

    results = {
        "n": args.n, "learning_members": n_learn, "test_members": args.n - n_learn,
        "exact_cycle_beats_mean": float(exact_run["beats"].mean()),
        "fitted_start": {"start_error": median_error(fitted[test], exact[test], scale),
                         **summary(baseline)},
        "fit_on_exact_cycles": {"start_error": median_error(exact_fit[test], exact[test], scale),
                                **summary(from_exact)},
        "fit_on_every_exact_cycle_in_sample": {
            "start_error": median_error(in_sample, exact, scale)},
        "after_two_beats": {"state_error": median_error(y2[test], exact[test], scale)},
        "learned_jump_after_two_beats": {
            "state_error": median_error(jumped[test], exact[test], scale), **summary(after_jump)},
        "seconds": time.perf_counter() - started,
    }
    print_results(results)
    if args.json:
        args.json.write_text(json.dumps(results, indent=1))


if __name__ == "__main__":
    main()
