"""Why the explicit kernel takes the steps it takes: stability, not accuracy, during ejection.

    python research/stiffness.py [--valve M3] [--case 3] [--samples 40]

Runs one member for 10 beats at the cohort tolerances (rtol 1e-5, atol 1e-7), then along the
last beat's accepted steps: the step size h, the eigenvalue of largest modulus of the
right-hand side's Jacobian (central differences) and h |lambda|. Tsit5's stability interval on
the negative real axis ends near 3.5: where h |lambda| sits at 2-3.3 step after step, the
controller is held by stability and a cheaper error estimate or a looser tolerance buys
nothing; only a method that treats the stiff mode implicitly takes longer steps. Also prints
how the steps spread over the beat, and what an implicit method gains in steps: scipy's Radau
(order 5, implicit) on the same right-hand side and stops, against popsim's Tsit5, steps per
beat and error after 10 beats (as in popsim bench).
"""

from __future__ import annotations

import argparse

import numpy as np

from popsim.kernels import layout as L
from popsim.kernels.constants import member_constants_py
from popsim.baselines.scipy_solver import rhs_vector
from popsim.baselines.comparison import popsim_final_state, state_error, time_popsim
from popsim.baselines.scipy_solver import scipy_member
from popsim.solver import SolverSettings, run_member_with_waveform
from popsim.model.cases import patient_vector

BEATS = 10


def jacobian(t, y, p, c, held, code) -> np.ndarray:
    cache = np.full((L.N_VALVES, L.N_CACHE), np.nan)
    cache[:, L.CACHE_X] = 0.0
    jac = np.empty((L.N_STATES, L.N_STATES))
    for j in range(L.N_STATES):
        step = 1e-7 * max(1.0, abs(y[j]))
        up, down = y.copy(), y.copy()
        up[j] += step
        down[j] -= step
        jac[:, j] = (rhs_vector(t, up, p, c, held, code, cache)
                     - rhs_vector(t, down, p, c, held, code, cache)) / (2 * step)
    return jac


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--valve", default="M3", choices=("M1", "M2", "M3"))
    parser.add_argument("--case", type=int, default=3)
    parser.add_argument("--samples", type=int, default=40)
    args = parser.parse_args()
    code = getattr(L, args.valve)
    p = patient_vector(args.case)
    c = member_constants_py(p, code)
    wave = run_member_with_waveform(p, code, SolverSettings(rtol=1e-5, atol=1e-7), BEATS)["wave"]
    t = wave[:, 0]
    print(f"python research/stiffness.py --valve {args.valve} --case {args.case}: "
          f"{len(t) - 1} accepted steps in beat {BEATS}")
    print("   t [s]      h [s]   lambda_max [1/s]  h|lambda|  holds (AO MI PO TI)")
    for i in range(0, len(t) - 1, max(1, (len(t) - 1) // args.samples)):
        y = wave[i, 1:1 + L.N_STATES].copy()
        held = wave[i, 1 + L.N_STATES:].astype(np.int64)
        eigenvalues = np.linalg.eigvals(jacobian(t[i], y, p, c, held, code))
        lam = eigenvalues[np.argmax(np.abs(eigenvalues))]
        h = t[i + 1] - t[i]
        print(f"  {t[i]:.4f}  {h:9.2e}  {lam.real:16.3g}  {h * abs(lam):9.2f}  {held}")
    period = t[-1]
    edges = np.linspace(0.0, period, 11)
    counts, _ = np.histogram(t[1:], edges)
    print("steps per tenth of the beat: " + " ".join(str(n) for n in counts))

    reference = popsim_final_state(p, code, 1e-10)
    print("steps per beat over 10 beats from the paper's start, and the error after them:")
    for rtol in (1e-4, 1e-5):
        mine = time_popsim(p, code, rtol, threads=1, repeats=1)
        error = state_error(popsim_final_state(p, code, rtol), reference)
        y, _, steps = scipy_member(p, code, "Radau", rtol)
        print(f"  rtol {rtol:.0e}: popsim tsit5 {mine['steps'] / BEATS:6.0f} (error {error:.1e}), "
              f"scipy Radau {steps / BEATS:6.0f} (error {state_error(y, reference):.1e})")


if __name__ == "__main__":
    main()
