"""Minimum of 15 runs of one member (10 beats, one thread) per valve model and case, for the
before / after comparison of benchmarks/results/package_refactor.md. OLD=1 imports the layout
of the code before it (top-level kernels package). A record: it runs against the code of that
time (popsim.valve_models has since moved to popsim.model.valve_models)."""

import os
import time

import numpy as np

if os.environ.get("OLD"):
    from kernels import layout as L
    from kernels.integrate import N_WAVE_COLUMNS, simulate_member
    from kernels.tableaus import TSIT5

    def valve_model_code(name):
        return int(name[1])
else:
    from popsim.kernels import layout as L
    from popsim.kernels.integrate import N_WAVE_COLUMNS, simulate_member
    from popsim.kernels.tableaus import TSIT5
    from popsim.valve_models import valve_model_code
from popsim.model import patient_vector

out = []
for name in ("M1", "M2", "M3"):
    for case in (1, 3):
        p = patient_vector(case)
        args = (p, valve_model_code(name), TSIT5.c, TSIT5.a, TSIT5.b, TSIT5.b_error, TSIT5.dense,
                TSIT5.error_order, 1e-4, 1e-6, 0.0, 10, 10, 0.0, 200_000,
                np.full(L.N_STATES, np.nan), np.empty(L.N_STATES), np.zeros(32), np.zeros(32),
                np.zeros(4, dtype=np.int64), False, np.empty((1, N_WAVE_COLUMNS)),
                np.zeros(1, dtype=np.int64))
        simulate_member(*args)
        times = []
        for _ in range(15):
            start = time.perf_counter()
            simulate_member(*args)
            times.append(time.perf_counter() - start)
        out.append(f"{name}c{case} {min(times) * 1e3:.2f}")
print(" ".join(out))
