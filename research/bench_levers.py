"""Each speed lever measured alone: popsim as it is against copies with one lever changed.

    python research/bench_levers.py [--rounds 6] [--json out.json] [--only LEVER ...]

Every variant is a copy of the kernels with one textual change (LEVERS below), compiled in its
own Numba cache. Rounds run the variants one after the other, each in a fresh process timing
M1, M2 and M3 (case 3, 10 beats from the paper's start, rtol 1e-5, one thread, 4 members per
call); the median over rounds is reported as a ratio to popsim as it is, so the machine's
noise falls on all variants alike, and so is the best call of each (noise only adds time).
A ratio above 1 means the change is slower: a lever that popsim keeps shows above 1 when
undone. The first round includes compiling every variant (about a minute each), outside the
timings. M1 and M2 run no Colebrook solve: their rows for a Colebrook lever show the noise.
"""

from __future__ import annotations

import argparse
import json
import shutil
import statistics
import subprocess
import sys
import tempfile
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent
PACKAGES = ("kernels", "popsim", "cohorts")

# name: (what the variant changes, [(file, text in popsim, text in the variant)])
LEVERS = {
    "controller without exp and log": (
        "add: 0.9 err^(-1/q) by two square roots instead of 0.9 err^(-1/(q+1)) by exp and log",
        [("kernels/stepper.py",
          "    return SAFETY * math.exp(-math.log(err_norm) / (error_order + 1.0))",
          "    return SAFETY / math.sqrt(math.sqrt(err_norm))")]),
    "all 22 states in the stages": (
        "undo: the stage sums over every state, also valve model 1's idle leaflet states",
        [("kernels/stepper.py", "    n = n_active\n", "    n = y.shape[0]\n")]),
    "no midpoint samples": (
        "ablation: extrema from the step ends only (popsim also samples each step's midpoint)",
        [("kernels/integrate.py", "        if h_used > 0.0:  # the midpoint",
          "        if False:  # the midpoint")]),
    "fastmath (no nnan, ninf)": (
        "add: LLVM fast-math flags nsz, arcp, contract, reassoc on every hot kernel",
        [("kernels/jit.py", "hot_kernel = njit(cache=True, _nrt=False)",
          "hot_kernel = njit(cache=True, _nrt=False, "
          "fastmath={'nsz', 'arcp', 'contract', 'reassoc'})")]),
    "Colebrook: confirming iteration": (
        "undo: Newton stops once a step is below 1e-7 x (a second, confirming iteration on "
        "most warm calls) and takes ln q by its logarithm, instead of stopping below 3e-6 x "
        "with ln q by its series",
        [("kernels/colebrook.py",
          "        if abs(step) <= 3e-6 * x:\n"
          "            r = (q_new - q) / q\n"
          "            log_q += r - 0.5 * r * r\n"
          "            break\n"
          "        log_q = math.log(q_new)\n",
          "        log_q = math.log(q_new)\n"
          "        if abs(step) <= 1e-7 * x:\n"
          "            break\n")]),
    "PI step controller": (
        "add: 0.9 err_n^(-0.17) err_(n-1)^(0.04) after an accepted step (Hairer's DOPRI5 "
        "PI control, meant for steps on the stability boundary) instead of 0.9 err_n^(-1/5)",
        [("kernels/stepper.py",
          "def step_factor(err_norm, error_order, rejected_before):",
          "def step_factor(err_norm, error_order, rejected_before, err_previous=1e-4):"),
         ("kernels/stepper.py",
          "        factor = controller_factor(err_norm, error_order)\n    upper",
          "        factor = SAFETY * math.exp(-0.17 * math.log(err_norm)\n"
          "                                   + 0.04 * math.log(err_previous))\n    upper"),
         ("kernels/integrate.py",
          "    rejected_last = False\n    while bp_index",
          "    rejected_last = False\n    err_previous = 1e-4\n    while bp_index"),
         ("kernels/integrate.py",
          "            h_next = h_try * step_factor(err, error_order, rejected_last)\n",
          "            h_next = h_try * step_factor(err, error_order, rejected_last, "
          "err_previous)\n            err_previous = max(err, 1e-4)\n")]),
}

TIMING = r"""
import json, sys, time
import numba
import numpy as np
numba.set_num_threads(1)
from popsim.kernels import layout as L
from popsim.solver import SolverSettings, run_cohort
from popsim.model.cases import patient_vector
settings = SolverSettings(rtol=1e-5, atol=1e-7)
result = {}
for valve in ("M1", "M2", "M3"):
    code = getattr(L, valve)
    params = np.tile(patient_vector(3)[:, None], (1, 4))
    out = run_cohort(params, code, settings, 10, 10, 0.0)
    times = []
    for _ in range(5):
        start = time.perf_counter()
        out = run_cohort(params, code, settings, 10, 10, 0.0)
        times.append((time.perf_counter() - start) / 4)
    result[valve] = {"ms": float(np.median(times)) * 1e3, "best_ms": float(min(times)) * 1e3,
                     "rhs_evaluations": int(out["counters"][0, 2]),
                     "stroke_volume_ml": float(out["summaries"][0, 0])}
print(json.dumps(result))
"""


def make_variant(base: Path, name: str, changes) -> Path:
    target = base / name.replace(" ", "_").replace(":", "").replace(",", "")
    for package in PACKAGES:
        shutil.copytree(ROOT / package, target / package,
                        ignore=shutil.ignore_patterns("__pycache__"))
    for file, old, new in changes:
        path = target / file
        text = path.read_text()
        if text.count(old) != 1:
            raise SystemExit(f"lever {name!r}: its text is no longer in {file}; update LEVERS")
        path.write_text(text.replace(old, new))
    return target


def time_variant(directory: Path) -> dict:
    done = subprocess.run([sys.executable, "-c", TIMING], cwd=directory, capture_output=True,
                          text=True, check=False)
    if done.returncode != 0:
        raise SystemExit(f"{directory.name} failed:\n{done.stderr[-3000:]}")
    return json.loads(done.stdout.strip().splitlines()[-1])


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--rounds", type=int, default=6)
    parser.add_argument("--json", type=Path)
    parser.add_argument("--only", nargs="+", choices=tuple(LEVERS), metavar="LEVER",
                        help="time these levers only (default: all)")
    args = parser.parse_args()
    levers = {name: LEVERS[name] for name in (args.only or LEVERS)}
    with tempfile.TemporaryDirectory() as work:
        base = Path(work)
        variants = {"popsim": make_variant(base, "popsim", [])}
        for name, (_, changes) in levers.items():
            variants[name] = make_variant(base, name, changes)
        for directory in variants.values():  # compile every variant before any timing
            time_variant(directory)
        runs = {name: [] for name in variants}
        for _ in range(args.rounds):
            for name, directory in variants.items():
                runs[name].append(time_variant(directory))
    print(f"python research/bench_levers.py --rounds {args.rounds}: ms per member (10 beats, "
          "case 3, rtol 1e-5, 1 thread), median of the rounds and ratio to popsim, then the "
          "best of all calls and its ratio (a shared machine only ever slows a run down, so "
          "the best is the steadier figure)")
    rows = []
    for valve in ("M1", "M2", "M3"):
        base_ms = statistics.median(r[valve]["ms"] for r in runs["popsim"])
        base_best = min(r[valve]["best_ms"] for r in runs["popsim"])
        for name in variants:
            ms = statistics.median(r[valve]["ms"] for r in runs[name])
            best = min(r[valve]["best_ms"] for r in runs[name])
            first = runs[name][0][valve]
            rows.append({"valve": valve, "variant": name,
                         "change": LEVERS[name][0] if name in LEVERS else "as it is",
                         "ms": ms, "ratio": ms / base_ms,
                         "best_ms": best, "best_ratio": best / base_best,
                         "rhs_evaluations": first["rhs_evaluations"],
                         "stroke_volume_ml": first["stroke_volume_ml"]})
            print(f"{valve}  {name:<46} {ms:7.2f} ms  {ms / base_ms:5.3f}  best {best:7.2f} ms  "
                  f"{best / base_best:5.3f}  {first['rhs_evaluations']:>7} rhs  "
                  f"SV {first['stroke_volume_ml']:.6f} mL")
    if args.json:
        args.json.write_text(json.dumps({"rounds": args.rounds, "rows": rows}, indent=1))


if __name__ == "__main__":
    main()
