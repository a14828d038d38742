"""The model's right-hand side as a plain function of (t, y), for general-purpose solvers
(scipy's solve_ivp in the benchmark): the path a Python user would take with popsim's physics."""

import numpy as np
from numba import njit

from kernels import layout as L
from kernels.rhs import rhs, valve_pressure_differences


@njit(cache=True)
def rhs_vector(t_local, y, p, c, held, valve_model, cache):
    """dy/dt at beat-local time t_local as a new array."""
    dydt = np.empty((1, L.N_STATES))
    aux = np.empty((1, L.N_AUX))
    rhs(t_local, y, dydt, aux, 0, p, c, held, valve_model, cache)
    return dydt[0]


@njit(cache=True)
def pressure_differences(t_local, y, p, c):
    """dP of AO, MI, PO, TI at beat-local time t_local [mmHg]."""
    aux = np.empty((1, L.N_AUX))
    valve_pressure_differences(t_local, y, p, c, aux, 0)
    return aux[0, L.AUX_DP:L.AUX_DP + L.N_VALVES].copy()
