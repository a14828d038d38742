"""Waveform observables: the algebraic quantities of the model at recorded states."""

import math

import numpy as np
from numba import njit

from popsim.kernels.jit import ERROR_MODEL

from popsim.kernels import layout as L
from popsim.kernels.constants import member_constants
from popsim.kernels.rhs import rhs

# per valve, after the N_AUX right-hand-side outputs
(OBS_K_CONTRACTION, OBS_K_FRICTION, OBS_K_EXPANSION, OBS_FRICTION_FACTOR,
 OBS_VELOCITY) = range(5)
N_PER_VALVE = 5


@njit(error_model=ERROR_MODEL, cache=True)
def observe_rows(wave, n_rows, p, valve_model, out):
    """For each recorded row (t, state, hold flags) the right-hand-side outputs and, per valve,
    the valve-3 loss coefficients K_c, K_f, K_se, the friction factor and the vena-contracta
    velocity Q / (A_base A_r) [m/s]."""
    const = np.empty(L.N_CONSTANTS)
    member_constants(p, valve_model, const)
    cache = np.full((L.N_VALVES, L.N_CACHE), math.nan)
    cache[:, L.CACHE_X] = 0.0
    y = np.empty(L.N_STATES)
    dydt = np.empty((1, L.N_STATES))
    aux = np.empty((1, L.N_AUX))
    held = np.zeros(L.N_VALVES, dtype=np.int64)
    for r in range(n_rows):
        t = wave[r, 0]
        for j in range(L.N_STATES):
            y[j] = wave[r, 1 + j]
        for v in range(L.N_VALVES):
            held[v] = np.int64(wave[r, 1 + L.N_STATES + v])
        rhs(t, y, dydt, aux, 0, p, const, held, valve_model, cache)
        for j in range(L.N_AUX):
            out[r, j] = aux[0, j]
        for v in range(L.N_VALVES):
            base = L.N_AUX + N_PER_VALVE * v
            ar = aux[0, L.AUX_AR + v]
            q = aux[0, L.AUX_Q + v]
            out[r, base + OBS_VELOCITY] = q * 1e-6 / (const[L.AREA_BASE_AO + v] * ar) \
                if ar > 0.0 else math.nan
            if L.NOZZLE_LAW[valve_model] and aux[0, L.AUX_RE + v] > 0.0:
                x = cache[v, L.CACHE_X]
                f = 1.0 / (x * x)
                out[r, base + OBS_K_CONTRACTION] = cache[v, L.CACHE_K_CONTRACTION]
                out[r, base + OBS_K_FRICTION] = f * cache[v, L.CACHE_FRICTION_LENGTH]
                out[r, base + OBS_K_EXPANSION] = cache[v, L.CACHE_K_EXPANSION]
                out[r, base + OBS_FRICTION_FACTOR] = f
            else:
                for i in range(4):
                    out[r, base + i] = math.nan
