"""Valve laws: M1 orifice, M2 leaflet-angle orifice (Korakianitis & Shi), M3 nozzle (paper 2.3).

Pressures in mmHg, flows in mL/s, angles in rad, valve-3 geometry in m.
"""

import math

from numba import njit

from popsim.kernels.jit import ERROR_MODEL

from popsim.kernels.colebrook import solve_reynolds

PASCAL_PER_MMHG = 400.0 / 3.0  # the paper's 133.3...


@njit(error_model=ERROR_MODEL, cache=True, inline="always")
def area_ratio(theta, area_ratio_norm):
    """A_r = (1 - cos theta)^2 / (1 - cos theta_ref)^2, eq. ar_theta [-].

    theta_ref is the healthy opening (75 deg) for every valve and case (MODEL.md)."""
    one_minus_cos = 1.0 - math.cos(theta)
    return one_minus_cos * one_minus_cos * area_ratio_norm


@njit(error_model=ERROR_MODEL, cache=True, inline="always")
def orifice_flow(cq, ar, dp):
    """Q = CQ A_r sqrt(dP) for dP >= 0, else 0: valve model 1, eqs. korak_q, korak_ar [mL/s]."""
    if dp <= 0.0:
        return 0.0
    return cq * ar * math.sqrt(dp)


@njit(error_model=ERROR_MODEL, cache=True, inline="always")
def bidirectional_orifice_flow(cq, ar, dp):
    """Q = CQ A_r(theta) sign(dP) sqrt|dP|: valve model 2, eq. korak_q with A_r(theta) [mL/s]."""
    if dp >= 0.0:
        return cq * ar * math.sqrt(dp)
    return -cq * ar * math.sqrt(-dp)


@njit(error_model=ERROR_MODEL, cache=True, inline="always")
def leaflet_angular_acceleration(gain, dp, theta):
    """d omega/dt = gain dP cos theta [rad/s^2]: eq. theta_valve with eq. korak_force (M2,
    gain = K_p) or eq. new_motion_2 (M3, gain = 133.3 A_base L_bar / I_o)."""
    return gain * dp * math.cos(theta)


@njit(error_model=ERROR_MODEL, cache=True, inline="always")
def contraction_ratio(alpha, beta):
    """lambda = 1 + 0.622 (alpha/180)^(4/5) (1 - 0.215 beta^2 - 0.785 beta^5), below eq.
    k_contract [-]; alpha in degrees here (Rennels' form, MODEL.md)."""
    alpha_deg = math.degrees(alpha)
    beta2 = beta * beta
    beta5 = beta2 * beta2 * beta
    return 1.0 + 0.622 * math.exp(0.8 * math.log(alpha_deg / 180.0)) * (
        1.0 - 0.215 * beta2 - 0.785 * beta5)


@njit(error_model=ERROR_MODEL, cache=True, inline="always")
def contraction_loss(alpha, beta):
    """K_c = 0.0696 sin(alpha) (1 - beta^5) lambda^2 + (lambda - 1)^2, eq. k_contract [-]."""
    lam = contraction_ratio(alpha, beta)
    beta5 = beta * beta * beta * beta * beta
    return 0.0696 * math.sin(alpha) * (1.0 - beta5) * lam * lam + (lam - 1.0) * (lam - 1.0)


@njit(error_model=ERROR_MODEL, cache=True, inline="always")
def friction_length(alpha, beta, cusp_height, d_base, d_vc):
    """K_f / f = (1 - beta^4) / (8 sin(alpha/2)) + beta^4 H / (0.5 (d_base + d_vc)),
    eq. k_friction [-]."""
    beta4 = beta * beta * beta * beta
    return (1.0 - beta4) / (8.0 * math.sin(0.5 * alpha)) \
        + beta4 * cusp_height / (0.5 * (d_base + d_vc))


@njit(error_model=ERROR_MODEL, cache=True, inline="always")
def expansion_loss(d_vc, d_sinus):
    """K_se = (1 - beta_2^2)^2 with beta_2 = d_vc / d_wall,vc, eq. se_loss [-]."""
    beta2 = d_vc / d_sinus
    s = 1.0 - beta2 * beta2
    return s * s


@njit(error_model=ERROR_MODEL, cache=True, inline="always")
def nozzle_flow(dp, d_vc, k_geometric, fric_length, target_coeff, flow_per_re, x_guess,
                log_q_guess):
    """Valve-3 flow through the nozzle at pressure difference dP [mmHg], eq. new_q_valve.

    K_t = k_geometric + f(Re) fric_length is solved together with Re = rho v d_vc / mu
    (eq. Re_number) by ``solve_reynolds``. Returns (Q [mL/s], Re, x = 1/sqrt(f), ln q), the last
    two to warm-start the next solve."""
    target = target_coeff * abs(dp) * d_vc * d_vc
    if target == 0.0:
        return 0.0, 0.0, x_guess, log_q_guess
    re, x, log_q = solve_reynolds(k_geometric, fric_length, target, x_guess, log_q_guess)
    q = flow_per_re * re * d_vc
    if dp < 0.0:
        q = -q
    return q, re, x, log_q
