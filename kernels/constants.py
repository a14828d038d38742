"""Per-member constants: everything that depends on the parameters alone, computed once
before a member's first beat (valve geometry in SI, leaflet inertia and gain, stops, timing)."""

import math

import numpy as np
from numba import njit

from popsim.kernels.jit import ERROR_MODEL, hot_kernel

from popsim.kernels import layout as L
from popsim.kernels.valves import PASCAL_PER_MMHG


@njit(error_model=ERROR_MODEL, cache=True, inline="always")
def cusp_mass(d_base, cusp_height, cusp_thickness, cusp_density):
    """m = pi d_base H_cusp t_cusp rho_cusp, below eq. new_motion_2 [kg] (SI inputs)."""
    return math.pi * d_base * cusp_height * cusp_thickness * cusp_density


@njit(error_model=ERROR_MODEL, cache=True, inline="always")
def cusp_moment_of_inertia(mass, cusp_height, cusp_thickness):
    """I_o = m/12 (H^2 - t^2) + m L_bar^2 with L_bar = H/2, eq. new_motion_3 as printed
    [kg m^2]."""
    lever = 0.5 * cusp_height
    return mass / 12.0 * (cusp_height * cusp_height - cusp_thickness * cusp_thickness) \
        + mass * lever * lever


@njit(error_model=ERROR_MODEL, cache=True, inline="always")
def geometric_leaflet_gain(area_base, cusp_height, inertia):
    """133.3 A_base L_bar / I_o, the valve-3 angular acceleration per mmHg at theta = 0,
    eq. new_motion_2 [rad/(s^2 mmHg)]."""
    return PASCAL_PER_MMHG * area_base * 0.5 * cusp_height / inertia


@hot_kernel
def member_constants(p, valve_model, const):
    """Fill const (length N_CONSTANTS) from the parameter vector p of one member."""
    mm = 1e-3
    for v in range(L.N_VALVES):
        d_base = p[L.D_BASE_AO + v] * mm
        height = p[L.H_CUSP_AO + v] * mm
        thickness = p[L.T_CUSP_AO + v] * mm
        area = 0.25 * math.pi * d_base * d_base
        const[L.AREA_BASE_AO + v] = area
        const[L.DIAM_BASE_AO + v] = d_base
        const[L.CUSP_HEIGHT_AO + v] = height
        const[L.STOP_OPEN_AO + v] = math.radians(p[L.THETA_MAX_AO + v])
        const[L.STOP_CLOSED_AO + v] = math.radians(p[L.THETA_MIN_AO + v])
        if not L.HAS_LEAFLETS[valve_model]:
            const[L.LEAFLET_GAIN_AO + v] = 0.0
        elif L.GEOMETRIC_LEAFLET_GAIN[valve_model]:
            mass = cusp_mass(d_base, height, thickness, p[L.CUSP_DENSITY])
            inertia = cusp_moment_of_inertia(mass, height, thickness)
            const[L.LEAFLET_GAIN_AO + v] = geometric_leaflet_gain(area, height, inertia)
        else:
            const[L.LEAFLET_GAIN_AO + v] = p[L.KP_AO + v]
    const[L.SINUS_DIAM_AO] = p[L.D_SINUS_AO] * mm
    const[L.SINUS_DIAM_PO] = p[L.D_SINUS_PO] * mm
    const[L.SINUS_DIAM_MI] = 0.0
    const[L.SINUS_DIAM_TI] = 0.0
    one_minus_cos = 1.0 - math.cos(math.radians(p[L.THETA_REFERENCE]))
    const[L.AREA_RATIO_NORM] = 1.0 / (one_minus_cos * one_minus_cos)
    mu = p[L.BLOOD_VISCOSITY]
    rho = p[L.BLOOD_DENSITY]
    const[L.REYNOLDS_TARGET_COEFF] = 2.0 * rho * PASCAL_PER_MMHG / (mu * mu)
    const[L.FLOW_PER_REYNOLDS] = mu * math.pi / (4.0 * rho) * 1e6
    const[L.REYNOLDS_PER_VELOCITY] = rho / mu
    period = p[L.HEART_PERIOD]
    const[L.T1] = p[L.T1_FRACTION] * period
    const[L.T2] = p[L.T2_FRACTION] * period
    const[L.TA] = p[L.TA_FRACTION] * period


def member_constants_py(p, valve_model):
    """Python-side convenience: the constants vector of one member."""
    const = np.zeros(L.N_CONSTANTS)
    member_constants(np.ascontiguousarray(p, dtype=np.float64), valve_model, const)
    return const
