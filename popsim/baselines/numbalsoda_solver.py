"""The model's right-hand side as a C callback for numbalsoda, an optional competitor in
``popsim bench``.

numbalsoda's solvers call ``rhs(t, u, du, data)`` through a C function pointer. ``data`` carries
one member's parameters, constants and the scratch the right-hand side writes (``pack_data``),
and counts the calls in its last slot. Valve model 1 only: numbalsoda has no event location,
and the leaflet stops of models 2 and 3 are events.
"""

import numpy as np
from numba import carray, cfunc, types

from popsim.baselines import BEATS
from popsim.kernels import layout as L
from popsim.kernels.constants import member_constants_py
from popsim.kernels.integrate import beat_breakpoints, initial_state
from popsim.kernels.rhs import rhs

NUMBALSODA_SIGNATURE = types.void(types.double, types.CPointer(types.double),
                                  types.CPointer(types.double), types.CPointer(types.double))
_P = 0
_C = _P + L.N_PARAMS
_CACHE = _C + L.N_CONSTANTS
_AUX = _CACHE + L.N_VALVES * L.N_CACHE
_DYDT = _AUX + L.N_AUX
CALLS = _DYDT + L.N_STATES
DATA_SIZE = CALLS + 1
FREE_HOLDS = np.zeros(L.N_VALVES, dtype=np.int64)  # valve model 1 has no leaflets to hold


def pack_data(p: np.ndarray, c: np.ndarray) -> np.ndarray:
    """The ``data`` array of one member: parameters, constants, scratch, call counter."""
    data = np.zeros(DATA_SIZE)
    data[_P:_C] = p
    data[_C:_CACHE] = c
    data[_CACHE:_AUX] = np.nan
    return data


@cfunc(NUMBALSODA_SIGNATURE, cache=True)
def orifice_model_rhs(t, u, du, data):
    """dy/dt of valve model 1 at beat-local time t, for numbalsoda's lsoda and dop853."""
    y = carray(u, (L.N_STATES,))
    dydt = carray(du, (L.N_STATES,))
    d = carray(data, (DATA_SIZE,))
    cache = d[_CACHE:_AUX].reshape((L.N_VALVES, L.N_CACHE))
    aux = d[_AUX:_DYDT].reshape((1, L.N_AUX))
    k = d[_DYDT:CALLS].reshape((1, L.N_STATES))
    rhs(t, y, k, aux, 0, d[_P:_C], d[_C:_CACHE], FREE_HOLDS, L.M1, cache)
    for j in range(L.N_STATES):
        dydt[j] = k[0, j]
    d[CALLS] += 1.0


def numbalsoda_available() -> bool:
    try:
        import numbalsoda  # noqa: F401
    except ImportError:
        return False
    return True


def numbalsoda_member(vector, code, method, rtol):
    """Ten beats of valve model 1 with numbalsoda's lsoda or dop853, restarted at the beat ends
    and activation kinks like solve_ivp; returns (final state, evaluations, None: numbalsoda
    does not report its steps)."""
    import numbalsoda

    if L.HAS_LEAFLETS[code]:
        raise ValueError("numbalsoda has no event location: valve models without leaflets only")
    solve = numbalsoda.lsoda if method == "LSODA" else numbalsoda.dop853
    p = np.ascontiguousarray(vector)
    c = member_constants_py(p, code)
    y = np.empty(L.N_STATES)
    initial_state(p, c, y)
    data = pack_data(p, c)
    breakpoints = beat_breakpoints(p, c)
    for _ in range(BEATS):
        t0 = 0.0
        for t_break in breakpoints:
            solution, ok = solve(orifice_model_rhs.address, y, np.array([t0, t_break]),
                                 data=data, rtol=rtol, atol=rtol / 100, mxstep=10**7)
            if not ok:
                raise RuntimeError(f"numbalsoda {method} failed at rtol {rtol}")
            y = solution[-1].copy()
            t0 = t_break
    return y, int(data[CALLS]), None
