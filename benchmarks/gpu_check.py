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
    from popsim.api.schedule import CohortRun
    from popsim.virtual_cohort.run import run_to_parquet

    request = CohortRun(n=n, grade=REQUEST["grade"], valve=REQUEST["valve"],
                        seed=REQUEST["seed"], device=device).request()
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


class GpuCheck:
    """One run of the check: its steps, each recorded (or its error) and saved at once."""

    def __init__(self, args: argparse.Namespace):
        self.args = args
        self.began = time.perf_counter()
        args.out.mkdir(parents=True, exist_ok=True)
        self.report_file = args.out / "gpu_check.json"
        self.scratch = Path(tempfile.mkdtemp(prefix="popsim-gpu-check-"))
        self.result = {"command": "bash benchmarks/gpu_check.sh",
                       "python": platform.python_version(), "request": REQUEST, "steps": {}}
        self.cpu_rows, self.cpu_report = self.scratch / "cpu.parquet", self.scratch / "cpu.json"
        self.cpu_process = subprocess.Popen(
            [sys.executable, __file__, "--cpu-reference", str(self.cpu_rows),
             str(self.cpu_report), "--compare", str(args.compare), "--valve", args.valve],
            env=dict(os.environ))

    def elapsed(self) -> float:
        return time.perf_counter() - self.began

    def save(self) -> None:
        self.result["wall_s"] = self.elapsed()
        self.report_file.write_text(json.dumps(self.result, indent=2, default=str))

    def step(self, name: str, action) -> None:
        try:
            self.result["steps"][name] = action()
        except Exception as error:  # recorded; the check goes on
            self.result["steps"][name] = {"error": f"{type(error).__name__}: {error}",
                                          "traceback": traceback.format_exc(limit=6)}
        self.save()
        print(f"[{self.elapsed():6.1f} s] {name}: {self.result['steps'][name]}", flush=True)

    def versions(self) -> dict:
        import numba
        import numba_cuda
        from numba import cuda
        device = cuda.get_current_device()
        return {"numba": numba.__version__, "numba_cuda": numba_cuda.__version__,
                "device": str(getattr(device, "name", "the CUDA simulator")),
                "compute_capability": getattr(device, "compute_capability", None)}

    def compile_kernel(self) -> dict:
        from popsim.kernels.gpu import cohort_kernel_for, occupancy
        from popsim.kernels.tableaus import TSIT5
        t = time.perf_counter()
        cohort_kernel_for(TSIT5.c.shape[0])
        return {"compile_s": time.perf_counter() - t, **occupancy(TSIT5.c.shape[0])}

    def warm_up(self) -> dict:
        n = min(4, self.args.members)
        return {"seconds": run_cohort(n, "cuda", self.scratch / "warm.parquet"),
                "what": f"{n} members: the CPU kernels of the starts compile here"}

    def members_run(self, n: int) -> dict:
        seconds = run_cohort(n, "cuda", self.scratch / f"gpu-{n}.parquet")
        (self.scratch / f"gpu-{n}.parquet").unlink()
        return {"members": n, "seconds": seconds, "members_per_s": n / seconds}

    def large_run(self) -> dict:
        """The large run, shrunk to what the time left allows at the measured rate."""
        rate = self.result["steps"][f"gpu_{self.args.members}"].get("members_per_s")
        left = self.args.budget_s - self.elapsed() - 60.0  # the comparison's time
        n = self.args.large
        if rate and n / rate > 0.8 * left:
            n = max(self.args.members, int(0.8 * left * rate) // 1000 * 1000)
        return {"asked": self.args.large, **self.members_run(n)}

    def compare(self) -> dict:
        gpu_rows = self.scratch / "gpu-compare.parquet"
        seconds = run_cohort(self.args.compare, "cuda", gpu_rows)
        self.cpu_process.wait(timeout=max(10.0, self.args.budget_s - self.elapsed()))
        cpu = json.loads(self.cpu_report.read_text())
        return {"gpu_seconds": seconds, "gpu_members_per_s": self.args.compare / seconds,
                "cpu": cpu, "gpu_over_two_cpu_cores": cpu["seconds"] / seconds,
                "differences": differences(self.cpu_rows, gpu_rows)}

    def run(self) -> dict:
        members, compared = f"gpu_{self.args.members}", f"compare_{self.args.compare}"
        self.step("versions", self.versions)
        self.step("compile", self.compile_kernel)
        self.step("warm_up", self.warm_up)
        self.step(members, lambda: self.members_run(self.args.members))
        self.step("gpu_large", self.large_run)
        self.step(compared, self.compare)
        ten = self.result["steps"].get(members, {})
        cpu = self.result["steps"].get(compared, {}).get("cpu", {})
        if "members_per_s" in ten and "members_per_s" in cpu:
            self.result["gpu_rate_over_two_cpu_cores_rate"] = \
                ten["members_per_s"] / cpu["members_per_s"]
        if self.cpu_process.poll() is None:
            self.cpu_process.kill()
        self.save()
        return self.result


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
    print(json.dumps(GpuCheck(args).run(), indent=2, default=str))


if __name__ == "__main__":
    main()
