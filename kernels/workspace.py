"""The member integrator's workspace: every array integrate_member works in, passed in by its
caller so that the integrator allocates nothing.

``WORKSPACE_KINDS`` declares the arrays, each by name; ``cohort_workspace`` makes a
``Workspace`` (a named tuple: the integrator reads each array by its name) of one array per
quantity with a member axis: members first for the CPU driver (each member's slice
contiguous), members last for a GPU (thread m's element j of a quantity at j * n + m:
neighbouring threads read neighbouring words); kernels/bundles.py slices it to one member.
``reset_workspace`` gives a member's slice the values the integrator starts from.
"""

import math
from collections import namedtuple

import numpy as np

from popsim.kernels import layout as L
from popsim.kernels.cycle import EXTRAPOLATION_MODES
from popsim.kernels.jit import hot_kernel
from popsim.kernels.summary import N_ACCUMULATORS, N_SUMMARIES, TRAIL_COLUMNS

N_BREAKPOINTS = 5  # T1, T2, the atrial kinks D and D + Ta (mod T), the beat end T
STAGES = None  # a length that is the method's number of stages
# Every array integrate_member works in, declared once: name -> (dtype, a member's shape).
WORKSPACE_KINDS = {
    "constants": (np.float64, (L.N_CONSTANTS,)),       # member_constants
    "breakpoints": (np.float64, (N_BREAKPOINTS,)),     # breakpoints of a beat
    "y": (np.float64, (L.N_STATES,)),
    "y_new": (np.float64, (L.N_STATES,)),
    "scratch_state": (np.float64, (L.N_STATES,)),
    "scratch_aux": (np.float64, (1, L.N_AUX)),
    "k": (np.float64, (STAGES, L.N_STATES)),           # stage derivatives
    "aux_stages": (np.float64, (STAGES, L.N_AUX)),     # stage outputs
    "cache": (np.float64, (L.N_VALVES, L.N_CACHE)),    # Colebrook's warm start
    "held": (np.int64, (L.N_VALVES,)),                 # leaflets at a stop
    "kinds": (np.int64, (L.N_VALVES,)),                # events of a step
    "taus": (np.float64, (L.N_VALVES,)),               # event times of a step
    "quad": (np.float64, (L.N_QUADRATURES,)),          # a step's integrals
    "acc": (np.float64, (N_ACCUMULATORS,)),            # the beat's summary so far
    "trail": (np.float64, (3, TRAIL_COLUMNS)),         # the last accepted points
    "current": (np.float64, (N_SUMMARIES,)),           # the last beat's summary
    "history": (np.float64, (EXTRAPOLATION_MODES + 2, L.N_CIRCULATION_STATES)),  # beat starts
    "gram": (np.float64, (EXTRAPOLATION_MODES + 1, EXTRAPOLATION_MODES + 1)),
    "coefficients": (np.float64, (EXTRAPOLATION_MODES + 1,)),  # of the jump to the cycle
}
WORKSPACE_NAMES = tuple(WORKSPACE_KINDS)
Workspace = namedtuple("Workspace", WORKSPACE_NAMES)


def workspace_kinds(n_stages: int) -> dict:
    """WORKSPACE_KINDS with the method's number of stages in place of STAGES."""
    return {name: (dtype, tuple(n_stages if n is STAGES else n for n in shape))
            for name, (dtype, shape) in WORKSPACE_KINDS.items()}


def cohort_workspace(n_members: int, n_stages: int, members_last: bool = False) -> Workspace:
    """One array per workspace quantity with a member axis: first (CPU: a member's slice is
    contiguous) or last (GPU: coalesced across threads)."""
    return Workspace(**{
        name: np.empty((*shape, n_members) if members_last else (n_members, *shape), dtype)
        for name, (dtype, shape) in workspace_kinds(n_stages).items()})


@hot_kernel
def reset_workspace(k, aux_stages, cache, held, kinds, taus, quad, current):
    """The values a member starts from; the other arrays are written before they are read."""
    for i in range(k.shape[0]):
        for j in range(k.shape[1]):
            k[i, j] = 0.0
        for j in range(aux_stages.shape[1]):
            aux_stages[i, j] = 0.0
    for v in range(L.N_VALVES):
        for j in range(L.N_CACHE):
            cache[v, j] = math.nan
        cache[v, L.CACHE_X] = 0.0
        held[v] = 0
        kinds[v] = 0
        taus[v] = 0.0
    for j in range(quad.shape[0]):
        quad[j] = 0.0
    for j in range(current.shape[0]):
        current[j] = math.nan
