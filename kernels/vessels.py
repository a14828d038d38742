"""Systemic and pulmonary networks (paper section 2.2, Table sys_pul_net_pars).

Sinus and arteries are R-L-C segments; arterioles and capillaries are resistors in series with
the arteries (they carry the arterial flow); veins are R-C segments draining into an atrium.
"""

from numba import njit

from popsim.kernels.jit import ERROR_MODEL


@njit(error_model=ERROR_MODEL, cache=True, inline="always")
def compliance_pressure_rate(inflow, outflow, compliance):
    """C dP/dt = Q_in - Q_out, eqs. AS_P, PS_P, SAT_P, PAT_P, SVN_P, PVN_P [mmHg/s]."""
    return (inflow - outflow) / compliance


@njit(error_model=ERROR_MODEL, cache=True, inline="always")
def inertance_flow_rate(p_in, p_out, resistance, flow, inertance):
    """L dQ/dt = P_in - P_out - R Q, eqs. AS_flow, PS_flow, SAT_flow, PAT_flow [mL/s^2].

    For the arteries, R is the sum of the arterial, arteriolar and capillary resistances and
    P_out the venous pressure (eqs. SAR_P, SCP_P, PAR_P, PCP_P eliminate the pressures between)."""
    return (p_in - p_out - resistance * flow) / inertance


@njit(error_model=ERROR_MODEL, cache=True, inline="always")
def resistive_flow(p_in, p_out, resistance):
    """Q R = P_in - P_out, eqs. SVN_Q and its pulmonary twin [mL/s]."""
    return (p_in - p_out) / resistance
