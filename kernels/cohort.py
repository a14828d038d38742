"""The parallel driver: one member per loop iteration, prange over members.

Members are independent and each is integrated by the same serial code, so a member's result
does not depend on the number of threads or on which other members share the call. The driver
releases the GIL (nogil): a Dask worker running a partition still answers its scheduler.
"""

import numpy as np
from numba import njit, prange

from popsim.kernels import layout as L
from popsim.kernels.integrate import N_WAVE_COLUMNS, integrate_member
from popsim.kernels.summary import N_SUMMARIES


@njit(parallel=True, cache=True, nogil=True)
def simulate_cohort(params, valve_model, tab_c, tab_a, tab_b, tab_b_error, tab_dense,
                    error_order, rtol, atol, dt_fixed, n_beats_min, n_beats_max, steady_tol,
                    max_steps_per_beat, starts, ends, summaries, previous, counters, status,
                    beats, change, workspace):
    """Integrate every column of params[parameter, member] (see integrate_member), member m
    from the state starts[m] (NaN first entry: the paper's start), in its slice of workspace
    (kernels/workspace.py, cohort_workspace with members first: a member's slice contiguous).

    Outputs, one row per member: ends (the state at the end of the last beat run),
    summaries and previous (N_SUMMARIES), counters (N_COUNTERS), status, beats, change."""
    n_members = params.shape[1]
    members = np.ascontiguousarray(params.T)  # one member's parameters contiguous
    wave = np.empty((n_members, 1, N_WAVE_COLUMNS))
    wave_count = np.zeros((n_members, 1), dtype=np.int64)
    w = workspace
    tableau = (tab_c, tab_a, tab_b, tab_b_error, tab_dense, error_order)
    controls = (rtol, atol, dt_fixed, n_beats_min, n_beats_max, steady_tol, max_steps_per_beat)
    # False, typed as a boolean rather than as the literal False: simulate_member passes a
    # boolean too, so both drivers call one compiled integrator (compiled once, not twice)
    record = n_members < 0
    for m in prange(n_members):
        st, nb, ch = integrate_member(
            members[m], valve_model, tableau, controls, starts[m],
            (ends[m], summaries[m], previous[m], counters[m]), record, wave[m], wave_count[m],
            (w[0][m], w[1][m], w[2][m], w[3][m], w[4][m], w[5][m], w[6][m], w[7][m], w[8][m],
             w[9][m], w[10][m], w[11][m], w[12][m], w[13][m], w[14][m], w[15][m], w[16][m],
             w[17][m], w[18][m]))
        status[m] = st
        beats[m] = nb
        change[m] = ch


def allocate_outputs(n_members):
    """Output arrays for simulate_cohort."""
    return dict(
        ends=np.full((n_members, L.N_STATES), np.nan),
        summaries=np.full((n_members, N_SUMMARIES), np.nan),
        previous=np.full((n_members, N_SUMMARIES), np.nan),
        counters=np.zeros((n_members, L.N_COUNTERS), dtype=np.int64),
        status=np.full(n_members, L.STATUS_OK, dtype=np.int64),
        beats=np.zeros(n_members, dtype=np.int64),
        change=np.full(n_members, np.nan),
    )
