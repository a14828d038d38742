"""The cohort kernel compiles for a GPU: PTX for an H100 (compute capability 9.0), without a
device, with numba-cuda's own compiler. Runs where numba-cuda is installed (pip install -e
".[cuda]"; .ci/run does so for one Python)."""

import pytest

pytest.importorskip("numba_cuda")


def test_the_cohort_kernel_compiles_to_ptx_for_compute_capability_9():
    from popsim.kernels.gpu import compile_cohort_ptx
    from popsim.kernels.tableaus import TSIT5
    ptx = compile_cohort_ptx((9, 0), n_stages=TSIT5.c.shape[0])
    assert ".target sm_90" in ptx
    assert ".entry" in ptx and "cohort_kernel" in ptx
    # NVVM inlines every device function into the kernel: none of popsim's is left apart
    functions = [line for line in ptx.splitlines()
                 if line.startswith((".func", ".visible .func", ".weak .func"))]
    assert not [line for line in functions if "popsim" in line], functions


def test_the_kernels_disk_cache_entry_is_named_by_every_kernel_source(tmp_path):
    """numba-cuda finds a cached kernel by its qualified name: the name carries the key of
    every source file of the kernels package, so a change to any of them misses the cache."""
    import shutil

    import popsim.kernels as kernels_package
    from popsim.kernels import kernel_cache_key
    from popsim.kernels.gpu import kernel_function

    key = kernel_cache_key()
    assert kernel_function().__qualname__ == f"cohort_kernel_{key}"
    copy = tmp_path / "kernels"
    shutil.copytree(kernels_package.__path__[0], copy,
                    ignore=shutil.ignore_patterns("__pycache__"))
    assert kernel_cache_key(copy) == key
    rhs = copy / "rhs.py"
    rhs.write_text(rhs.read_text() + "\n# changed\n")
    assert kernel_cache_key(copy) != key


# The cohort, members on the GPU under the CUDA simulator (the kernel's Python source run by
# Python, one thread per slot) and on the CPU: two members of M1, a few beats (the simulator
# runs a member-beat in about 10 s).
SIMULATED_COHORTS = """
import sys
import popsim
request = dict(n=2, grade="severe", valve="M1", seed=5, max_beats=4)
popsim.cohort(**request, out=sys.argv[1])
# chunks of one member: the second chunk's kernel is launched before the first is collected
popsim.cohort(**request, device="cuda", chunk_size=1, out=sys.argv[2])
"""


def test_the_cuda_kernel_gives_the_cpu_rows_under_the_cuda_simulator(tmp_path):
    import os
    import subprocess
    import sys

    import numpy as np
    import pandas as pd

    cpu, gpu = tmp_path / "cpu.parquet", tmp_path / "gpu.parquet"
    env = dict(os.environ, NUMBA_ENABLE_CUDASIM="1")
    subprocess.run([sys.executable, "-c", SIMULATED_COHORTS, str(cpu), str(gpu)], env=env,
                   check=True, timeout=900)
    cpu_rows, gpu_rows = pd.read_parquet(cpu), pd.read_parquet(gpu)
    assert list(cpu_rows.columns) == list(gpu_rows.columns)
    for name in cpu_rows.columns:
        if cpu_rows[name].dtype.kind == "f":
            # Python's math library against the compiled kernel's: the same to the last bits
            np.testing.assert_allclose(gpu_rows[name], cpu_rows[name], rtol=1e-12, atol=0,
                                       err_msg=name)
        else:
            assert (gpu_rows[name] == cpu_rows[name]).all(), name
