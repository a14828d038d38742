"""One explicit Runge-Kutta step over any tableau of kernels/tableaus.py, its embedded error
estimate and norm (the norm's model terms in kernels/error_norm.py, beside the right-hand
side), the step-size controller, the continuous extension and the step quadratures.

Stage derivatives live in k[stage, state]; k[0] must hold f(t, y) on entry (the previous step's
end stage), so each step costs s - 1 new evaluations.
"""

import math

from numba import njit

from popsim.kernels.jit import ERROR_MODEL, hot_kernel, hot_part

from popsim.kernels import layout as L
from popsim.kernels.error_norm import step_error_norm
from popsim.kernels.rhs import rhs

SAFETY = 0.9
MAX_GROWTH = 10.0
MAX_SHRINK = 0.2


@hot_part
def stage_input(tab_a, i, y, h, k, y_new, n):
    """y_new = y + h sum_{m<i} a[i, m] k[m] over the first n states: the input of stage i
    (of the end stage, the propagated solution)."""
    for j in range(n):
        y_new[j] = y[j]
    for m in range(i):  # state index innermost: contiguous, vectorisable
        weight = h * tab_a[i, m]
        if weight != 0.0:
            for j in range(n):
                y_new[j] += weight * k[m, j]


@hot_kernel
def rk_step(tab_c, tab_a, t, y, h, k, aux_stages, y_new, p, const, held, valve_model, cache,
            n_active):
    """Stages 1..s-1 of one step of size h from (t, y); y_new receives the propagated solution.

    The last stage of every tableau is the end stage (its a-row is b), so its input is y_new and
    k[s-1], aux_stages[s-1] are f and the algebraic outputs at (t + h, y_new). Only the first
    n_active states move (a model without leaflets integrates the circulation only): y_new
    keeps the others, which the caller set equal to y once. The right-hand side is the model's,
    a module global: Numba's cache cannot key a kernel on a function passed in."""
    for i in range(1, tab_c.shape[0]):
        stage_input(tab_a, i, y, h, k, y_new, n_active)
        rhs(t + tab_c[i] * h, y_new, k, aux_stages, i, p, const, held, valve_model, cache)


@hot_part
def embedded_error(tab_b_error, k, h, n_active, err):
    """err = h sum_i (b_i - b_hat_i) k_i over the active states: the embedded pair's estimate
    of the step's local error."""
    for j in range(n_active):
        err[j] = 0.0
    for i in range(tab_b_error.shape[0]):
        weight = h * tab_b_error[i]
        if weight != 0.0:
            for j in range(n_active):
                err[j] += weight * k[i, j]


@hot_part
def error_norm(tab_b_error, y, y_new, k, h, rtol, atol, n_active, scratch, aux_stages, end, p):
    """The norm (kernels/error_norm.py) of the embedded error estimate
    h sum_i (b_i - b_hat_i) k_i of the step y -> y_new, whose end stage's outputs are
    aux_stages[end]."""
    embedded_error(tab_b_error, k, h, n_active, scratch)
    return step_error_norm(scratch, y, y_new, rtol, atol, n_active, aux_stages, end, p)


@hot_kernel
def controller_factor(err_norm, error_order):
    """0.9 err^(-1/(q+1)), q the order of the embedded error estimate, unclipped.

    An exp and a log: the cheaper exponent 1/q (two square roots for Tsit5) saves no time and
    rejects more steps (docs/performance.md)."""
    return SAFETY * math.exp(-math.log(err_norm) / (error_order + 1.0))


@hot_kernel
def step_factor(err_norm, error_order, rejected_before):
    """Factor for the next step size after an accepted step, controller_factor clipped to
    [0.2, 10] (no growth right after a rejection)."""
    if err_norm <= 0.0:
        factor = MAX_GROWTH
    else:
        factor = controller_factor(err_norm, error_order)
    upper = 1.0 if rejected_before else MAX_GROWTH
    return min(upper, max(MAX_SHRINK, factor))


@hot_kernel
def evaluate_rhs(t, y, dydt, aux, row, p, const, held, valve_model, cache):
    """The right-hand side outside the stage loop (start, after events)."""
    rhs(t, y, dydt, aux, row, p, const, held, valve_model, cache)


@njit(error_model=ERROR_MODEL, cache=True, inline="always")
def dense_weight(tab_dense, i, tau):
    """b_i(tau) = sum_m dense[i, m] tau^(m+1) of the continuous extension."""
    return tau * (tab_dense[i, 0] + tau * (tab_dense[i, 1] + tau * (
        tab_dense[i, 2] + tau * tab_dense[i, 3])))


@hot_kernel
def interpolate_state(tab_dense, y, k, h, tau, out):
    """Continuous extension y(t + tau h) = y + h sum_i b_i(tau) k_i into out."""
    for j in range(y.shape[0]):
        out[j] = y[j]
    for i in range(tab_dense.shape[0]):
        bi = h * dense_weight(tab_dense, i, tau)
        if bi != 0.0:
            for j in range(y.shape[0]):
                out[j] += bi * k[i, j]


@hot_kernel
def interpolate_components(tab_dense, y, k, h, tau, components, out):
    """The continuous extension of the listed components only (others in out untouched)."""
    for j in components:
        out[j] = y[j]
    for i in range(tab_dense.shape[0]):
        bi = h * dense_weight(tab_dense, i, tau)
        if bi != 0.0:
            for j in components:
                out[j] += bi * k[i, j]


@hot_kernel
def interpolate_component(tab_dense, y, k, h, tau, j):
    """One component of the continuous extension."""
    value = y[j]
    for i in range(tab_dense.shape[0]):
        value += h * dense_weight(tab_dense, i, tau) * k[i, j]
    return value


@hot_kernel
def step_quadratures(weights, aux_stages, h, out):
    """Integrals over the step of the first N_QUADRATURES algebraic outputs, with the weights b
    that the method applies to the state derivatives."""
    n_stages = weights.shape[0]
    for m in range(L.N_QUADRATURES):
        acc = 0.0
        for i in range(n_stages):
            acc += weights[i] * aux_stages[i, m]
        out[m] = h * acc


@hot_kernel
def all_finite(y):
    for j in range(y.shape[0]):
        if not math.isfinite(y[j]):
            return False
    return True
