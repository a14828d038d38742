"""Friction factor and the valve-3 Reynolds number (paper eqs. colebrook, Re_number).

Smooth Colebrook-White, 1/sqrt(f) = -2 log10(2.51 / (Re sqrt(f))), is implicit in f but explicit
in Re: with x = 1/sqrt(f), Re = 2.51 x 10^(x/2). So instead of a Newton loop for f nested in a
Newton loop for Re, valve 3 solves one monotone equation in x (see ``solve_reynolds``).
Below Re* (where 64/Re meets Colebrook, MODEL.md) the laminar law f = 64/Re applies and the
flow equation is a quadratic with a closed-form root.
"""

import math

from numba import njit

from popsim.kernels.jit import ERROR_MODEL

LN10 = math.log(10.0)
LN_COLEBROOK_CONSTANT_SQUARED = 2.0 * math.log(2.51)


def _laminar_limit():
    """x* and Re* = 64 x*^2 where 64/Re = f_Colebrook(Re), by bisection (import time only)."""
    lo, hi = 2.0, 8.0  # 64 x - 2.51 * 10^(x/2) changes sign once on this bracket
    for _ in range(200):
        mid = 0.5 * (lo + hi)
        if 64.0 * mid - 2.51 * 10.0 ** (0.5 * mid) > 0.0:
            lo = mid
        else:
            hi = mid
    x = 0.5 * (lo + hi)
    return x, 64.0 * x * x


X_LAMINAR_LIMIT, REYNOLDS_LAMINAR_LIMIT = _laminar_limit()  # ~4.022, ~1035.2


@njit(error_model=ERROR_MODEL, cache=True, inline="always")
def colebrook_reynolds(x):
    """Re at which smooth Colebrook gives 1/sqrt(f) = x: Re = 2.51 x 10^(x/2), eq. colebrook [-]."""
    return 2.51 * x * math.exp(0.5 * LN10 * x)


@njit(error_model=ERROR_MODEL, cache=True)
def colebrook_friction_factor(reynolds):
    """Darcy friction factor f of smooth Colebrook-White at Re, eq. colebrook [-].

    Newton on g(x) = x + 2 log10(2.51 x / Re) with x = 1/sqrt(f). For the output columns and the
    tests; the right-hand side uses ``solve_reynolds``, which needs no inner solve."""
    x = 8.0
    for _ in range(100):
        g = x + 2.0 * math.log(2.51 * x / reynolds) / LN10
        step = g / (1.0 + 2.0 / (x * LN10))
        x -= step
        if abs(step) <= 1e-14 * x:
            break
    return 1.0 / (x * x)


@njit(error_model=ERROR_MODEL, cache=True)
def friction_factor(reynolds):
    """f = 64/Re below Re*, smooth Colebrook above (MODEL.md, Friction factor) [-]."""
    if reynolds < REYNOLDS_LAMINAR_LIMIT:
        return 64.0 / max(reynolds, 1e-300)
    return colebrook_friction_factor(reynolds)


@njit(error_model=ERROR_MODEL, cache=True, inline="always")
def solve_reynolds(k_geometric, friction_length, target, x_guess, log_q_guess):
    """Re solving (k_geometric + f(Re) friction_length) Re^2 = target, and its x = 1/sqrt(f).

    This is eq. new_q_valve rearranged: with v = Re mu/(rho d_vc), dP = K_t rho v^2/2 becomes
    K_t Re^2 = 2 rho dP d_vc^2 / mu^2 = target, where K_t = k_geometric + f * friction_length
    (K_c + K_se and K_f/f for a semilunar valve, 1 and K_f/f for an AV valve).

    Laminar (Re < Re*): k Re^2 + 64 L Re = target, a quadratic, solved in its cancellation-free
    form. Turbulent: with Re = 2.51 x 10^(x/2) and f = 1/x^2 the equation is
    h(x) = x ln10 + ln(q) + 2 ln 2.51 - ln(target) = 0 with q = k x^2 + L, strictly increasing
    with ln10 <= h' <= ln10 + sqrt(k/L): Newton converges from any x >= x* in a few steps.
    Warm-started from the previous solution (x_guess and its ln q, log_q_guess), the first step
    needs no logarithm, a step below 3e-6 x is the last, with ln q then following from its
    series, and at the root Re = sqrt(target / (k + L/x^2)) needs no exponential: a warm call
    costs one logarithm, of the target.
    Returns (Re, x, ln q); on the laminar branch x = sqrt(Re/64) and ln q = 0 (no warm start).
    """
    laminar_target = (k_geometric * REYNOLDS_LAMINAR_LIMIT + 64.0 * friction_length) \
        * REYNOLDS_LAMINAR_LIMIT
    if target <= laminar_target:
        lin = 64.0 * friction_length
        re = 2.0 * target / (lin + math.sqrt(lin * lin + 4.0 * k_geometric * target))
        return re, math.sqrt(re / 64.0), 0.0
    x = x_guess
    if x <= X_LAMINAR_LIMIT:
        x = X_LAMINAR_LIMIT + 1.0
        log_q = math.log(k_geometric * x * x + friction_length)
    else:
        log_q = log_q_guess
    log_target = math.log(target) - LN_COLEBROOK_CONSTANT_SQUARED
    for _ in range(50):
        q = k_geometric * x * x + friction_length
        h = x * LN10 + log_q - log_target
        step = h / (LN10 + 2.0 * k_geometric * x / q)
        x -= step
        if x < X_LAMINAR_LIMIT:
            x = X_LAMINAR_LIMIT
        q_new = k_geometric * x * x + friction_length
        # Newton's error after a step is about |h''/(2h')| step^2 <= 0.1 step^2 here, so a
        # step below 3e-6 x leaves x correct to 1e-11 x: no confirming iteration. Then ln q
        # moves by ln(1 + r), r = dq/q < 1e-5, which r - r^2/2 gives to r^3/3 < 1e-15 (over a
        # member's ~1e5 calls at most 1e-10 in ln q). A confirming iteration and a logarithm
        # per step cost more than this (docs/performance.md, "Kernels")
        if abs(step) <= 3e-6 * x:
            r = (q_new - q) / q
            log_q += r - 0.5 * r * r
            break
        log_q = math.log(q_new)
    return math.sqrt(target / (k_geometric + friction_length / (x * x))), x, log_q
