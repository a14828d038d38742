"""Where the GPU kernel's compile time goes: the cohort kernel compiled to PTX for compute
capability 9.0 (no device needed), its twins inlined by NVVM (popsim's way, kernels/gpu.py) or
at Numba's IR level (the way before), under cProfile:

    python research/gpu_compile_profile.py nvvm [--top 30]
    python research/gpu_compile_profile.py ir          # about 12-18 min on a 2-core machine

prints the compile's wall time, the PTX's size and the profile's top entries by cumulative
time, and writes the PTX to research/out/<mode>.ptx (``ptxas -arch=sm_90 -v`` on it gives the
registers and spills per thread). Results: benchmarks/results/gpu_compile.md.
"""

from __future__ import annotations

import argparse
import cProfile
import pstats
import time
import types
from pathlib import Path

from numba import njit

import popsim.kernels.gpu as gpu
from popsim.kernels import targets
from popsim.kernels.tableaus import TSIT5

OUT = Path(__file__).resolve().parent / "out"


def ir_inlined_kernel():
    """cohort_kernel with every twin declared inline="always": one function for Numba."""
    namespace = dict(vars(gpu))
    namespace["integrate_member"] = targets.inline_twins(njit(inline="always"))[
        "popsim.kernels.integrate"]["integrate_member"]
    return types.FunctionType(gpu.cohort_kernel.__code__, namespace, "cohort_kernel")


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("mode", choices=("nvvm", "ir"))
    parser.add_argument("--top", type=int, default=30)
    args = parser.parse_args()
    if args.mode == "ir":
        gpu.kernel_function = ir_inlined_kernel
    profile = cProfile.Profile()
    start = time.perf_counter()
    profile.enable()
    ptx = gpu.compile_cohort_ptx((9, 0), n_stages=TSIT5.c.shape[0])
    profile.disable()
    wall = time.perf_counter() - start
    OUT.mkdir(exist_ok=True)
    (OUT / f"{args.mode}.ptx").write_text(ptx)
    print(f"{args.mode}: compiled in {wall:.1f} s (under cProfile), PTX {len(ptx):,} characters,"
          f" {ptx.count('.entry')} entry, {ptx.count('.func ')} other functions")
    pstats.Stats(profile).sort_stats("cumulative").print_stats(args.top)


if __name__ == "__main__":
    main()
