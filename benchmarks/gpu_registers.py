"""The GPU kernel's registers, stack and spills for a compute capability, without a device:
the cohort kernel compiled to PTX (kernels/gpu.py, compile_cohort_ptx), then assembled by
ptxas, which reports what each thread uses.

    python benchmarks/gpu_registers.py [--cc 9.0] [--ptxas PATH] [--json OUT.json]

Needs numba-cuda (pip install -e ".[cuda]") and a ptxas: the one that numba-cuda's CUDA 12
wheels bring (nvidia/cuda_nvcc/bin/ptxas), else the first on PATH. Prints and writes the
registers per thread, the stack frame and the spill stores and loads, with the PTX compile's
and ptxas's wall times. Results: benchmarks/results/gpu_registers.json.
"""

from __future__ import annotations

import argparse
import json
import re
import shutil
import subprocess
import sys
import tempfile
import time
from pathlib import Path

REPORT = {
    "registers_per_thread": r"Used (\d+) registers",
    "stack_frame_bytes": r"(\d+) bytes stack frame",
    "spill_stores_bytes": r"(\d+) bytes spill stores",
    "spill_loads_bytes": r"(\d+) bytes spill loads",
}


def find_ptxas(given: str | None) -> str:
    if given:
        return given
    try:
        import nvidia.cuda_nvcc as nvcc  # the CUDA 12 wheel numba-cuda[cu12] installs
        bundled = Path(next(iter(nvcc.__path__))) / "bin" / "ptxas"
        if bundled.exists():
            return str(bundled)
    except ImportError:
        pass
    found = shutil.which("ptxas")
    if found is None:
        sys.exit("no ptxas: install popsim's cuda extra or give --ptxas")
    return found


def kernel_usage(ptxas_output: str) -> dict:
    """The kernel's own entry of ptxas -v (the first function reported: the kernel's)."""
    block = ptxas_output.split("Function properties for")[1]
    usage = {}
    for name, pattern in REPORT.items():
        match = re.search(pattern, block if name != "registers_per_thread" else ptxas_output)
        usage[name] = int(match.group(1))
    return usage


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--cc", default="9.0", help="compute capability, as 9.0")
    parser.add_argument("--ptxas", default=None)
    parser.add_argument("--json", type=Path, default=None)
    args = parser.parse_args()
    cc = tuple(int(part) for part in args.cc.split("."))
    from popsim.kernels.gpu import compile_cohort_ptx

    start = time.perf_counter()
    ptx = compile_cohort_ptx(cc)
    ptx_s = time.perf_counter() - start
    with tempfile.TemporaryDirectory() as folder:
        source = Path(folder) / "cohort.ptx"
        source.write_text(ptx)
        start = time.perf_counter()
        done = subprocess.run([find_ptxas(args.ptxas), f"-arch=sm_{cc[0]}{cc[1]}", "-v",
                               str(source), "-o", str(Path(folder) / "cohort.cubin")],
                              capture_output=True, text=True, check=True)
        ptxas_s = time.perf_counter() - start
    usage = {"compute_capability": args.cc, **kernel_usage(done.stdout + done.stderr),
             "ptx_characters": len(ptx), "ptx_compile_s": round(ptx_s, 1),
             "ptxas_s": round(ptxas_s, 1)}
    for name, value in usage.items():
        print(f"{name:24s} {value}")
    if args.json:
        args.json.write_text(json.dumps(usage, indent=2) + "\n")


if __name__ == "__main__":
    main()
