"""The parallel driver: one member per loop iteration, prange over members.

Members are independent and each is integrated by the same serial code, so a member's result
does not depend on the number of threads or on which other members share the call. The driver
releases the GIL (nogil): a Dask worker running a partition still answers its scheduler.
"""

import numpy as np
from numba import njit, prange

from popsim.kernels.jit import ERROR_MODEL

from popsim.kernels import layout as L
from popsim.kernels.integrate import N_WAVE_COLUMNS, integrate_member
from popsim.kernels.summary import N_SUMMARIES
from popsim.kernels.bundles import Outputs, Waveform, members_first


@njit(error_model=ERROR_MODEL, parallel=True, cache=True, nogil=True)
def simulate_cohort(params, valve_model, method, controls, starts, outputs, workspace):
    """Integrate every column of params[parameter, member] (see integrate_member), member m
    from the state starts[m] (NaN first entry: the paper's start), in its slice of workspace
    (kernels/workspace.py, cohort_workspace with members first: a member's slice contiguous).
    method and controls are kernels/bundles.py's Method and Controls; outputs (Outputs,
    allocate_outputs) has one row per member."""
    n_members = params.shape[1]
    members = np.ascontiguousarray(params.T)  # one member's parameters contiguous
    # record is False, typed as a boolean rather than as the literal False: simulate_member
    # passes a boolean too, so both drivers call one compiled integrator (compiled once)
    waveform = Waveform(n_members < 0, np.empty((n_members, 1, N_WAVE_COLUMNS)),
                        np.zeros((n_members, 1), dtype=np.int64))
    for m in prange(n_members):
        integrate_member(members[m], valve_model, method, controls, starts[m],
                         members_first(outputs, m), members_first(waveform, m),
                         members_first(workspace, m))


def allocate_outputs(n_members) -> Outputs:
    """Output arrays for simulate_cohort, one row per member."""
    return Outputs(
        ends=np.full((n_members, L.N_STATES), np.nan),
        summaries=np.full((n_members, N_SUMMARIES), np.nan),
        previous=np.full((n_members, N_SUMMARIES), np.nan),
        counters=np.zeros((n_members, L.N_COUNTERS), dtype=np.int64),
        status=np.full(n_members, L.STATUS_OK, dtype=np.int64),
        beats=np.zeros(n_members, dtype=np.int64),
        change=np.full(n_members, np.nan),
    )
