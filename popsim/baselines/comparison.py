"""popsim against the solvers a Python user would otherwise pick, same model, same machine.

For each member (M1 and M3, healthy and severe: the paper's cases 1 and 3) and each method at a
ladder of tolerances: the error of the state at the end of 10 beats against a tight reference
(popsim at rtol 1e-10), the time per member, right-hand-side evaluations and steps. Methods:
popsim's Tsit5 kernel on one thread and over 2 threads (a cohort of copies), and
scipy.integrate.solve_ivp RK45 and LSODA driving the same right-hand side compiled with Numba
(popsim/baselines/scipy_solver.py), the leaflet stops as terminal events with restarts,
restarting at the beat ends and activation kinks too. Compile time is kept out (every method
runs once first).

Error: RMS over the 14 circulation states of (y - y_ref) / max(|y_ref|, 1), at t = 10 beats.
Matched accuracy: for a competitor, the cheapest of its runs whose error is at most popsim's at
the default tolerance; the ratio is that run's time over popsim's.
"""

from __future__ import annotations

import os
import platform
import time

import numba
import numpy as np

from popsim.baselines.numbalsoda_solver import numbalsoda_available, numbalsoda_member
from popsim.baselines import BEATS
from popsim.baselines.scipy_solver import scipy_member
from popsim.solver import SolverSettings, run_cohort, run_member_with_waveform
from popsim.kernels import layout as L
from popsim.model.cases import patient_vector
from popsim.model.valve_models import valve_model_code

MEMBERS = (("M1", 1), ("M1", 3), ("M3", 1), ("M3", 3))
POPSIM_RTOLS = (1e-3, 1e-4, 1e-5, 1e-6)
SCIPY_RTOLS = (1e-3, 1e-4, 1e-5, 1e-6, 1e-7)
QUICK_MEMBERS = (("M1", 3), ("M3", 3))
QUICK_POPSIM_RTOLS = (1e-4, 1e-5)
QUICK_SCIPY_RTOLS = (1e-4, 1e-5)
REFERENCE_RTOL = 1e-10
COPIES = 16  # members of the 2-thread cohort


def state_error(y, reference) -> float:
    scaled = (y[:L.N_CIRCULATION_STATES] - reference[:L.N_CIRCULATION_STATES]) / np.maximum(
        np.abs(reference[:L.N_CIRCULATION_STATES]), 1.0)
    return float(np.sqrt(np.mean(scaled**2)))


def popsim_final_state(vector, code, rtol) -> np.ndarray:
    settings = SolverSettings(rtol=rtol, atol=rtol / 100)
    return run_member_with_waveform(vector, code, settings, BEATS)["wave"][-1, 1:1 + L.N_STATES]


def time_popsim(vector, code, rtol, threads, repeats=3) -> dict:
    settings = SolverSettings(rtol=rtol, atol=rtol / 100)
    copies = 1 if threads == 1 else COPIES
    params = np.tile(vector[:, None], (1, copies))
    numba.set_num_threads(threads)
    run_cohort(params, code, settings, BEATS, BEATS, 0.0)
    times = []
    for _ in range(repeats):
        start = time.perf_counter()
        out = run_cohort(params, code, settings, BEATS, BEATS, 0.0)
        times.append((time.perf_counter() - start) / copies)
    return {"seconds": float(np.median(times)), "rhs_evaluations": int(out["counters"][0, 2]),
            "steps": int(out["counters"][0, 0])}


def time_scipy(vector, code, method, rtol, repeats=1):
    member = scipy_member
    if method.startswith("numbalsoda "):
        member, method = numbalsoda_member, method.split()[1]
    times = []
    for _ in range(repeats):
        start = time.perf_counter()
        y, evaluations, steps = member(vector, code, method, rtol)
        times.append(time.perf_counter() - start)
    return {"seconds": float(np.median(times)), "rhs_evaluations": evaluations,
            "steps": steps}, y


def run_benchmark(quick: bool = False, log=print) -> dict:
    members = QUICK_MEMBERS if quick else MEMBERS
    popsim_rtols = QUICK_POPSIM_RTOLS if quick else POPSIM_RTOLS
    scipy_rtols = QUICK_SCIPY_RTOLS if quick else SCIPY_RTOLS
    threads = min(2, numba.config.NUMBA_NUM_THREADS)
    rows = []
    for valve, case in members:
        code = valve_model_code(valve)
        vector = patient_vector(case)
        reference = popsim_final_state(vector, code, REFERENCE_RTOL)
        scipy_member(vector, code, "RK45", 1e-3)  # compile the external right-hand side
        for rtol in popsim_rtols:
            error = state_error(popsim_final_state(vector, code, rtol), reference)
            for n_threads, label in ((1, "popsim tsit5, 1 thread"),
                                     (threads, f"popsim tsit5, {threads} threads")):
                timing = time_popsim(vector, code, rtol, n_threads)
                rows.append({"valve": valve, "case": case, "method": label, "rtol": rtol,
                             "error": error, **timing})
                log(_row_text(rows[-1]))
        methods = ["scipy RK45", "scipy LSODA"]
        if not L.HAS_LEAFLETS[code] and numbalsoda_available():
            numbalsoda_member(vector, code, "DOP853", 1e-3)  # compile or load the callback
            methods += ["numbalsoda DOP853", "numbalsoda LSODA"]
        for method in methods:
            for rtol in scipy_rtols:
                timing, y = time_scipy(vector, code, method.removeprefix("scipy "), rtol,
                                       repeats=3 if method.startswith("numbalsoda") else 1)
                rows.append({"valve": valve, "case": case, "method": method,
                             "rtol": rtol, "error": state_error(y, reference), **timing})
                log(_row_text(rows[-1]))
    numba.set_num_threads(threads)
    return {"rows": rows, "matched": matched_accuracy(rows), "machine": machine()}


def matched_accuracy(rows) -> list[dict]:
    """Per member and competitor: its cheapest run at least as accurate as popsim (1 thread)
    at rtol 1e-4, and the time ratio to popsim."""
    out = []
    for valve, case in {(r["valve"], r["case"]) for r in rows}:
        mine = [r for r in rows if (r["valve"], r["case"]) == (valve, case)]
        base = [r for r in mine if r["method"] == "popsim tsit5, 1 thread" and r["rtol"] == 1e-4]
        if not base:
            continue
        base = base[0]
        for method in sorted({r["method"] for r in mine} - {base["method"]}):
            good = [r for r in mine if r["method"] == method and r["error"] <= base["error"]]
            best = min(good, key=lambda r: r["seconds"]) if good else None
            out.append({"valve": valve, "case": case, "method": method,
                        "popsim_error": base["error"], "popsim_ms": base["seconds"] * 1e3,
                        "method_rtol": best["rtol"] if best else None,
                        "method_error": best["error"] if best else None,
                        "method_ms": best["seconds"] * 1e3 if best else None,
                        "ratio": best["seconds"] / base["seconds"] if best else None})
    return sorted(out, key=lambda r: (r["valve"], r["case"], r["method"]))


def machine() -> dict:
    import scipy
    return {"cpu": platform.processor() or platform.machine(), "cpus": os.cpu_count(),
            "python": platform.python_version(), "numba": numba.__version__,
            "numpy": np.__version__, "scipy": scipy.__version__,
            "numbalsoda": _version("numbalsoda")}


def _version(package: str) -> str | None:
    from importlib.metadata import PackageNotFoundError, version
    try:
        return version(package)
    except PackageNotFoundError:
        return None


def _row_text(r) -> str:
    return (f"{r['valve']} case {r['case']}  {r['method']:<26} rtol {r['rtol']:.0e}  "
            f"error {r['error']:.2e}  {r['seconds'] * 1e3:9.2f} ms  "
            f"{r['rhs_evaluations']:>9} rhs  "
            f"{'?' if r['steps'] is None else r['steps']:>7} steps")


def matched_text(matched) -> str:
    lines = ["matched accuracy (competitor's cheapest run at least as accurate as popsim, "
             "1 thread, rtol 1e-4):"]
    for m in matched:
        if m["ratio"] is None:
            lines.append(f"  {m['valve']} case {m['case']}  {m['method']:<26} never as "
                         f"accurate as popsim's {m['popsim_error']:.1e} in its ladder")
            continue
        lines.append(f"  {m['valve']} case {m['case']}  {m['method']:<26} at rtol "
                     f"{m['method_rtol']:.0e}: {m['method_ms']:.1f} ms against popsim "
                     f"{m['popsim_ms']:.2f} ms  ratio {m['ratio']:.1f}")
    return "\n".join(lines)


__all__ = ["run_benchmark", "matched_text"]
