"""Butcher tableaux: consistency, order conditions, continuous extension, measured order."""

import math

import numpy as np
import pytest

from popsim.kernels.tableaus import RK4, TSIT5

TABLEAUS = [TSIT5, RK4]


@pytest.mark.parametrize("tab", TABLEAUS, ids=lambda t: t.name)
def test_rows_sum_to_nodes_and_weights_to_one(tab):
    np.testing.assert_allclose(tab.a.sum(axis=1), tab.c, atol=1e-14)
    assert tab.b.sum() == pytest.approx(1.0, abs=1e-14)
    assert np.all(np.triu(tab.a) == 0.0), "explicit methods only"


@pytest.mark.parametrize("tab", TABLEAUS, ids=lambda t: t.name)
def test_last_stage_is_the_end_stage(tab):
    assert tab.c[-1] == 1.0
    np.testing.assert_array_equal(tab.a[-1], tab.b)
    assert tab.b[-1] == 0.0


def _order_conditions(a, b, c):
    """Residuals of the order conditions up to order 5 (Butcher's rooted trees)."""
    ac = a @ c
    ac2 = a @ c**2
    aac = a @ ac
    return {
        1: [b.sum() - 1],
        2: [b @ c - 1 / 2],
        3: [b @ c**2 - 1 / 3, b @ ac - 1 / 6],
        4: [b @ c**3 - 1 / 4, b @ (c * ac) - 1 / 8, b @ ac2 - 1 / 12, b @ aac - 1 / 24],
        5: [b @ c**4 - 1 / 5, b @ (c**2 * ac) - 1 / 10, b @ (c * ac2) - 1 / 15,
            b @ (c * aac) - 1 / 30, b @ (ac**2) - 1 / 20, b @ (a @ c**3) - 1 / 20,
            b @ (a @ (c * ac)) - 1 / 40, b @ (a @ ac2) - 1 / 60, b @ (a @ aac) - 1 / 120],
    }


@pytest.mark.parametrize("tab", TABLEAUS, ids=lambda t: t.name)
def test_order_conditions_of_the_propagated_solution(tab):
    conditions = _order_conditions(tab.a, tab.b, tab.c)
    for order in range(1, tab.order + 1):
        np.testing.assert_allclose(conditions[order], 0.0, atol=1e-12,
                                   err_msg=f"{tab.name} order {order}")
    if tab.order < 5:
        assert max(map(abs, conditions[tab.order + 1])) > 1e-3


def test_tsit5_embedded_solution_is_fourth_order():
    b_hat = TSIT5.b - TSIT5.b_error
    conditions = _order_conditions(TSIT5.a, b_hat, TSIT5.c)
    for order in range(1, 5):
        np.testing.assert_allclose(conditions[order], 0.0, atol=1e-10)
    assert max(map(abs, conditions[5])) > 1e-6
    assert TSIT5.b_error.sum() == pytest.approx(0.0, abs=1e-14)


@pytest.mark.parametrize("tab", TABLEAUS, ids=lambda t: t.name)
def test_continuous_extension_matches_the_step_at_both_ends(tab):
    weights_at_one = tab.dense.sum(axis=1)
    np.testing.assert_allclose(weights_at_one, tab.b, atol=1e-12)
    # derivative of b_i(tau) at tau = 0 is [i = 0]: the extension starts with slope f(t, y)
    np.testing.assert_allclose(tab.dense[:, 0], np.eye(len(tab.b))[0], atol=1e-14)


def _integrate(tab, f, y0, t_end, n_steps):
    """A plain numpy run of the explicit Runge-Kutta formula of a tableau."""
    h = t_end / n_steps
    t, y = 0.0, float(y0)
    for _ in range(n_steps):
        k = np.zeros(len(tab.c))
        for i in range(len(tab.c)):
            k[i] = f(t + tab.c[i] * h, y + h * (tab.a[i, :i] @ k[:i]))
        y = y + h * (tab.b @ k)
        t += h
    return y


@pytest.mark.parametrize("tab, steps", [(TSIT5, (100, 200, 400)), (RK4, (400, 800, 1600))],
                         ids=["tsit5", "rk4"])
def test_measured_order_of_convergence(tab, steps):
    # y' = 3 y cos 3t, y(0) = 1 has the solution y = exp(sin 3t); step counts chosen in the
    # asymptotic range of each method and above round-off
    f = lambda t, y: 3.0 * y * math.cos(3.0 * t)  # noqa: E731
    exact = math.exp(math.sin(12.0))
    errors = [abs(_integrate(tab, f, 1.0, 4.0, n) - exact) for n in steps]
    orders = [math.log2(e0 / e1) for e0, e1 in zip(errors, errors[1:])]
    for order in orders:
        assert order == pytest.approx(tab.order, abs=0.25), orders


def test_tsit5_error_estimate_has_fourth_order():
    f = lambda t, y: y * math.cos(t)  # noqa: E731
    estimates = []
    for h in (0.1, 0.05):
        k = np.zeros(7)
        for i in range(7):
            k[i] = f(TSIT5.c[i] * h, 1.0 + h * (TSIT5.a[i, :i] @ k[:i]))
        estimates.append(abs(h * (TSIT5.b_error @ k)))
    assert math.log2(estimates[0] / estimates[1]) == pytest.approx(5.0, abs=0.5)
