"""The GPU check (issues 17 and 26): compile, 10,000 and 1,000,000 severe M3 members on the
GPU, and 1,000 members on the GPU against the same members on two CPU cores, in one run of at
most about 8 minutes; writes JSON after every step (times with compile apart, members per
second, occupancy, the largest differences) and prints it. The GPU kernel compiles in about a
minute (kernels/gpu.py: device functions inlined by NVVM), the CPU's kernels meanwhile in the
comparison's own process.

    bash benchmarks/gpu_check.sh                 # on a machine with an NVIDIA GPU
    python benchmarks/gpu_check.py --out DIR --members 10000 --large 1000000 --compare 1000

The large run shrinks to what the time left allows (from the 10,000-member rate) and says so.
A step that fails is recorded with its error and the check goes on. Under the CUDA simulator
(NUMBA_ENABLE_CUDASIM=1, tiny sizes) the same script checks itself without a GPU.
"""

from __future__ import annotations

import argparse
import json
import os
import platform
import subprocess
import sys
import tempfile
import time
import traceback
from pathlib import Path

REQUEST = dict(grade="severe", valve="M3", seed=17)
CPU_THREADS = 2  # the baseline: two CPU cores


def run_cohort(n: int, device: str, out: Path) -> float:
    """Seconds to run the severe M3 cohort of n members on device to ``out`` (end to end:
    sampling, starts, members, Parquet)."""
    from popsim.api import RunRequest
    from popsim.virtual_cohort.run import run_to_parquet

    request = RunRequest(dict(n=n, grade=REQUEST["grade"]), valve=REQUEST["valve"],
                         seed=REQUEST["seed"], device=device).cohort_request()
    began = time.perf_counter()
    run_to_parquet(request, out)
    return time.perf_counter() - began


def cpu_reference(n: int, out: Path, report: Path) -> None:
    """The CPU side, in its own process (it compiles while the GPU kernel compiles): a
    two-member warm-up (compile), then n members on CPU_THREADS threads."""
    import numba
    numba.set_num_threads(CPU_THREADS)
    with tempfile.TemporaryDirectory() as folder:
        compile_s = run_cohort(min(2, n), "cpu", Path(folder) / "warm.parquet")
    seconds = run_cohort(n, "cpu", out)
    report.write_text(json.dumps({"compile_and_warm_up_s": compile_s, "members": n,
                                  "threads": CPU_THREADS, "seconds": seconds,
                                  "members_per_s": n / seconds}))


def differences(cpu_file: Path, gpu_file: Path) -> dict:
    """Per summary, the relative differences of the GPU rows from the CPU rows; the members
    whose status differs."""
    import numpy as np
    import pandas as pd

    from popsim.model.tables import SUMMARY_NAMES

    cpu = pd.read_parquet(cpu_file).set_index("member_id")
    gpu = pd.read_parquet(gpu_file).set_index("member_id").loc[cpu.index]
    same_status = (cpu["status"].astype(str) == gpu["status"].astype(str)).to_numpy()
    both_ok = same_status & (cpu["status"].astype(str) == "ok").to_numpy()
    per_summary = {}
    worst = []
    for name in SUMMARY_NAMES:
        if name not in cpu:
            continue
        c, g = cpu[name].to_numpy()[both_ok], gpu[name].to_numpy()[both_ok]
        scale = np.maximum(np.abs(c), 1e-12)
        relative = np.abs(g - c) / scale
        relative = relative[np.isfinite(relative)]
        if relative.size == 0:
            continue
        per_summary[name] = {"max": float(relative.max()),
                             "p99": float(np.quantile(relative, 0.99)),
                             "median": float(np.median(relative)),
                             "over_0.1%": int((relative > 1e-3).sum())}
        worst.append((float(relative.max()), name))
    return {
        "members": int(len(cpu)),
        "status_differs": [int(m) for m in cpu.index[~same_status]],
        "statuses_cpu": cpu["status"].astype(str).value_counts().to_dict(),
        "statuses_gpu": gpu["status"].astype(str).value_counts().to_dict(),
        "largest": sorted(worst, reverse=True)[:5],
        "within_0.1%": all(v["max"] <= 1e-3 for v in per_summary.values()),
        "per_summary": per_summary,
    }


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--out", type=Path, default=Path("gpu-check"))
    parser.add_argument("--members", type=int, default=10_000)
    parser.add_argument("--large", type=int, default=1_000_000)
    parser.add_argument("--compare", type=int, default=1_000)
    parser.add_argument("--valve", default=REQUEST["valve"],
                        help="valve model (M1 for a quick self-check under the simulator)")
    parser.add_argument("--budget-s", type=float, default=450.0,
                        help="wall time the whole check may take")
    parser.add_argument("--cpu-reference", nargs=2, type=Path, metavar=("OUT", "REPORT"),
                        help=argparse.SUPPRESS)
    args = parser.parse_args()
    REQUEST["valve"] = args.valve
    if args.cpu_reference:
        cpu_reference(args.compare, *args.cpu_reference)
        return

    began = time.perf_counter()
    args.out.mkdir(parents=True, exist_ok=True)
    report_file = args.out / "gpu_check.json"
    scratch = Path(tempfile.mkdtemp(prefix="popsim-gpu-check-"))
    result = {"command": "bash benchmarks/gpu_check.sh", "python": platform.python_version(),
              "request": REQUEST, "steps": {}}

    def save():
        result["wall_s"] = time.perf_counter() - began
        report_file.write_text(json.dumps(result, indent=2, default=str))

    def step(name, action):
        try:
            result["steps"][name] = action()
        except Exception as error:  # recorded; the check goes on
            result["steps"][name] = {"error": f"{type(error).__name__}: {error}",
                                     "traceback": traceback.format_exc(limit=6)}
        save()
        print(f"[{time.perf_counter() - began:6.1f} s] {name}: {result['steps'][name]}",
              flush=True)

    cpu_rows, cpu_report = scratch / "cpu.parquet", scratch / "cpu.json"
    cpu_process = subprocess.Popen(
        [sys.executable, __file__, "--cpu-reference", str(cpu_rows), str(cpu_report),
         "--compare", str(args.compare), "--valve", args.valve], env=dict(os.environ))

    def versions():
        import numba
        import numba_cuda
        from numba import cuda
        device = cuda.get_current_device()
        return {"numba": numba.__version__, "numba_cuda": numba_cuda.__version__,
                "device": str(getattr(device, "name", "the CUDA simulator")),
                "compute_capability": getattr(device, "compute_capability", None)}

    def compile_kernel():
        from popsim.kernels.gpu import cohort_kernel_for, occupancy
        from popsim.kernels.tableaus import TSIT5
        t = time.perf_counter()
        cohort_kernel_for(TSIT5.c.shape[0])
        return {"compile_s": time.perf_counter() - t, **occupancy(TSIT5.c.shape[0])}

    def warm_up():
        n = min(4, args.members)
        return {"seconds": run_cohort(n, "cuda", scratch / "warm.parquet"),
                "what": f"{n} members: the CPU kernels of the starts compile here"}

    def members_run(n):
        seconds = run_cohort(n, "cuda", scratch / f"gpu-{n}.parquet")
        (scratch / f"gpu-{n}.parquet").unlink()
        return {"members": n, "seconds": seconds, "members_per_s": n / seconds}

    step("versions", versions)
    step("compile", compile_kernel)
    step("warm_up", warm_up)
    step(f"gpu_{args.members}", lambda: members_run(args.members))

    def large_run():
        rate = result["steps"][f"gpu_{args.members}"].get("members_per_s")
        left = args.budget_s - (time.perf_counter() - began) - 60.0  # the comparison's time
        n = args.large
        if rate and n / rate > 0.8 * left:
            n = max(args.members, int(0.8 * left * rate) // 1000 * 1000)
        return {"asked": args.large, **members_run(n)}

    step("gpu_large", large_run)

    def compare():
        gpu_rows = scratch / "gpu-compare.parquet"
        seconds = run_cohort(args.compare, "cuda", gpu_rows)
        cpu_process.wait(timeout=max(10.0, args.budget_s - (time.perf_counter() - began)))
        cpu = json.loads(cpu_report.read_text())
        return {"gpu_seconds": seconds, "gpu_members_per_s": args.compare / seconds,
                "cpu": cpu, "gpu_over_two_cpu_cores": cpu["seconds"] / seconds,
                "differences": differences(cpu_rows, gpu_rows)}

    step(f"compare_{args.compare}", compare)
    ten = result["steps"].get(f"gpu_{args.members}", {})
    cpu = result["steps"].get(f"compare_{args.compare}", {}).get("cpu", {})
    if "members_per_s" in ten and "members_per_s" in cpu:
        result["gpu_rate_over_two_cpu_cores_rate"] = ten["members_per_s"] / cpu["members_per_s"]
    if cpu_process.poll() is None:
        cpu_process.kill()
    save()
    print(json.dumps(result, indent=2, default=str))


if __name__ == "__main__":
    main()
