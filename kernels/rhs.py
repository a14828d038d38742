"""The 22-state right-hand side of the closed loop, assembled from heart, vessels and valves.

Work is split by what it depends on: per-member constants ``const`` (kernels/constants.py) are
fixed; the geometry of a leaflet angle (area ratio, loss terms of valve 3) is cached per valve
and recomputed only when the angle changes (a leaflet held at a stop keeps it); only the
pressures and flows are computed at every call.
"""

import math

from numba import njit

from popsim.kernels.jit import ERROR_MODEL, hot_kernel

from popsim.kernels import layout as L
from popsim.kernels.heart import chamber_pressure, elastances
from popsim.kernels.valves import (
    area_ratio, bidirectional_orifice_flow, contraction_loss, expansion_loss, friction_length,
    leaflet_angular_acceleration, nozzle_flow, orifice_flow,
)
from popsim.kernels.vessels import compliance_pressure_rate, inertance_flow_rate, resistive_flow

@njit(error_model=ERROR_MODEL, cache=True, inline="always")
def clipped_angle(theta, const, valve):
    """theta clipped to the valve's stops: Runge-Kutta stages probe states past the stops, and
    the area and loss laws are only defined between them (MODEL.md, Area ratio)."""
    return min(max(theta, const[L.STOP_CLOSED_AO + valve]), const[L.STOP_OPEN_AO + valve])


@hot_kernel
def update_leaflet_geometry(valve, theta, valve_model, const, cache):
    """Area ratio and (under the nozzle law) the angle-dependent loss terms of one valve at
    angle theta."""
    ar = area_ratio(theta, const[L.AREA_RATIO_NORM])
    cache[valve, L.CACHE_THETA] = theta
    cache[valve, L.CACHE_AREA_RATIO] = ar
    if not L.NOZZLE_LAW[valve_model]:
        return
    beta = math.sqrt(ar)
    d_base = const[L.DIAM_BASE_AO + valve]
    d_vc = d_base * beta
    alpha = 0.5 * math.pi - theta
    cache[valve, L.CACHE_D_VC] = d_vc
    cache[valve, L.CACHE_FRICTION_LENGTH] = friction_length(
        alpha, beta, const[L.CUSP_HEIGHT_AO + valve], d_base, d_vc)
    if valve == L.AO or valve == L.PO:
        k_c = contraction_loss(alpha, beta)
        k_se = expansion_loss(d_vc, const[L.SINUS_DIAM_AO + valve])
        cache[valve, L.CACHE_K_CONTRACTION] = k_c
        cache[valve, L.CACHE_K_EXPANSION] = k_se
        cache[valve, L.CACHE_K_GEOMETRIC] = k_c + k_se  # eq. k_semilunar: K_c + K_f + K_se
    else:
        cache[valve, L.CACHE_K_CONTRACTION] = 0.0
        cache[valve, L.CACHE_K_EXPANSION] = 1.0  # discharge into a large volume
        cache[valve, L.CACHE_K_GEOMETRIC] = 1.0  # eq. k_semilunar (AV): K_f + 1


@njit(error_model=ERROR_MODEL, cache=True, inline="always")
def valve_flow(valve, dp, theta, valve_model, p, const, cache, aux, row):
    """Flow through one valve [mL/s]; writes its area ratio, Reynolds number and K_t to aux."""
    if not L.HAS_LEAFLETS[valve_model]:  # a fixed orifice, open while dP > 0
        ar = p[L.AR_MAX_AO + valve]
        aux[row, L.AUX_AR + valve] = ar if dp > 0.0 else 0.0
        aux[row, L.AUX_RE + valve] = math.nan
        aux[row, L.AUX_KT + valve] = math.nan
        return orifice_flow(p[L.CQ_AO + valve], ar, dp)
    theta_c = clipped_angle(theta, const, valve)
    if cache[valve, L.CACHE_THETA] != theta_c:
        update_leaflet_geometry(valve, theta_c, valve_model, const, cache)
    ar = cache[valve, L.CACHE_AREA_RATIO]
    aux[row, L.AUX_AR + valve] = ar
    if not L.NOZZLE_LAW[valve_model]:
        aux[row, L.AUX_RE + valve] = math.nan
        aux[row, L.AUX_KT + valve] = math.nan
        return bidirectional_orifice_flow(p[L.CQ_AO + valve], ar, dp)
    fric = cache[valve, L.CACHE_FRICTION_LENGTH]
    k_geo = cache[valve, L.CACHE_K_GEOMETRIC]
    q, re, x, log_q = nozzle_flow(dp, cache[valve, L.CACHE_D_VC], k_geo, fric,
                                  const[L.REYNOLDS_TARGET_COEFF], const[L.FLOW_PER_REYNOLDS],
                                  cache[valve, L.CACHE_X], cache[valve, L.CACHE_LOG_Q])
    cache[valve, L.CACHE_X] = x
    cache[valve, L.CACHE_LOG_Q] = log_q
    aux[row, L.AUX_RE + valve] = re
    aux[row, L.AUX_KT + valve] = k_geo + fric / (x * x) if re > 0.0 else math.nan
    return q


@njit(error_model=ERROR_MODEL, cache=True, inline="always")
def forward_velocity_squared(q, area_ratio_, area_base):
    """v^2 of the vena-contracta velocity v = Q / (A_base A_r) while the flow is forward, else
    0 [m^2/s^2] (Q in mL/s, A_base in m^2). Continuous in time: v goes to 0 with Q at opening
    and closing in every valve model."""
    if not (q > 0.0 and area_ratio_ > 0.0):
        return 0.0
    v = q * 1e-6 / (area_base * area_ratio_)
    return v * v


@njit(error_model=ERROR_MODEL, cache=True, inline="always")
def valve_pressure_differences(t, y, p, const, out, row):
    """Chamber pressures and dP = P_in - P_out of AO, MI, PO, TI into out (aux layout)."""
    e_la, e_lv, e_ra, e_rv = elastances(t, p, const)
    p_la = chamber_pressure(p[L.LA_P0], e_la, y[L.V_LA], p[L.LA_V0])
    p_lv = chamber_pressure(p[L.LV_P0], e_lv, y[L.V_LV], p[L.LV_V0])
    p_ra = chamber_pressure(p[L.RA_P0], e_ra, y[L.V_RA], p[L.RA_V0])
    p_rv = chamber_pressure(p[L.RV_P0], e_rv, y[L.V_RV], p[L.RV_V0])
    out[row, L.AUX_P_LA] = p_la
    out[row, L.AUX_P_LV] = p_lv
    out[row, L.AUX_P_RA] = p_ra
    out[row, L.AUX_P_RV] = p_rv
    out[row, L.AUX_DP_AO] = p_lv - y[L.P_AS]
    out[row, L.AUX_DP_MI] = p_la - p_lv
    out[row, L.AUX_DP_PO] = p_rv - y[L.P_PS]
    out[row, L.AUX_DP_TI] = p_ra - p_rv


@njit(error_model=ERROR_MODEL, cache=True, inline="always")
def rhs(t, y, dydt, aux, row, p, const, held, valve_model, cache):
    """dy/dt of one member at beat-local time t into dydt[row]; aux[row] receives pressures,
    flows and valve terms. (Rows of 2-D arrays rather than 1-D views: a view per call costs
    two atomic reference-count updates; docs/performance.md.)

    held[v] is FREE, HELD_OPEN or HELD_CLOSED: a held leaflet has d theta = d omega = 0
    (MODEL.md, Stops)."""
    valve_pressure_differences(t, y, p, const, aux, row)
    for v in range(L.N_VALVES):
        aux[row, L.AUX_Q + v] = valve_flow(v, aux[row, L.AUX_DP + v], y[L.THETA_AO + 2 * v],
                                           valve_model, p, const, cache, aux, row)
    q_ao = aux[row, L.AUX_Q_AO]
    q_mi = aux[row, L.AUX_Q_MI]
    q_po = aux[row, L.AUX_Q_PO]
    q_ti = aux[row, L.AUX_Q_TI]
    aux[row, L.AUX_FORWARD_DP_AO] = max(aux[row, L.AUX_DP_AO], 0.0)
    aux[row, L.AUX_FORWARD_Q_AO] = max(q_ao, 0.0)
    aux[row, L.AUX_FORWARD_V2_AO] = forward_velocity_squared(q_ao, aux[row, L.AUX_AR_AO],
                                                             const[L.AREA_BASE_AO])

    q_svn = resistive_flow(y[L.P_SVN], aux[row, L.AUX_P_RA], p[L.R_SVN])
    q_pvn = resistive_flow(y[L.P_PVN], aux[row, L.AUX_P_LA], p[L.R_PVN])
    dydt[row, L.V_LA] = q_pvn - q_mi
    dydt[row, L.V_LV] = q_mi - q_ao
    dydt[row, L.V_RA] = q_svn - q_ti
    dydt[row, L.V_RV] = q_ti - q_po

    dydt[row, L.P_AS] = compliance_pressure_rate(q_ao, y[L.Q_AS], p[L.C_AS])
    dydt[row, L.Q_AS] = inertance_flow_rate(y[L.P_AS], y[L.P_SAT], p[L.R_AS], y[L.Q_AS],
                                            p[L.L_AS])
    dydt[row, L.P_SAT] = compliance_pressure_rate(y[L.Q_AS], y[L.Q_SAT], p[L.C_SAT])
    dydt[row, L.Q_SAT] = inertance_flow_rate(y[L.P_SAT], y[L.P_SVN],
                                             p[L.R_SAT] + p[L.R_SAR] + p[L.R_SCP], y[L.Q_SAT],
                                             p[L.L_SAT])
    dydt[row, L.P_SVN] = compliance_pressure_rate(y[L.Q_SAT], q_svn, p[L.C_SVN])

    dydt[row, L.P_PS] = compliance_pressure_rate(q_po, y[L.Q_PS], p[L.C_PS])
    dydt[row, L.Q_PS] = inertance_flow_rate(y[L.P_PS], y[L.P_PAT], p[L.R_PS], y[L.Q_PS],
                                            p[L.L_PS])
    dydt[row, L.P_PAT] = compliance_pressure_rate(y[L.Q_PS], y[L.Q_PAT], p[L.C_PAT])
    dydt[row, L.Q_PAT] = inertance_flow_rate(y[L.P_PAT], y[L.P_PVN],
                                             p[L.R_PAT] + p[L.R_PAR] + p[L.R_PCP], y[L.Q_PAT],
                                             p[L.L_PAT])
    dydt[row, L.P_PVN] = compliance_pressure_rate(y[L.Q_PAT], q_pvn, p[L.C_PVN])

    for v in range(L.N_VALVES):
        i = L.THETA_AO + 2 * v
        if not L.HAS_LEAFLETS[valve_model] or held[v] != L.FREE:
            dydt[row, i] = 0.0
            dydt[row, i + 1] = 0.0
        else:
            dydt[row, i] = y[i + 1]
            dydt[row, i + 1] = leaflet_angular_acceleration(
                const[L.LEAFLET_GAIN_AO + v], aux[row, L.AUX_DP + v], y[i])


@njit(error_model=ERROR_MODEL, cache=True)
def volumes_nonnegative(y):
    """Every chamber volume [mL] at or above zero. Vessel pressures are not asked: from the
    paper's start (every vessel at 1 mmHg, 800 mL in the LV) the veins pass below zero in
    the first beats of healthy members, and a steady member's are well above."""
    if y[L.V_LA] < 0.0 or y[L.V_LV] < 0.0 or y[L.V_RA] < 0.0 or y[L.V_RV] < 0.0:
        return False
    return True
