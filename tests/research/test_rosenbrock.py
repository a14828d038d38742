"""The experimental Rosenbrock-W method (research/rosenbrock.py): its tableau's order for any
W-matrix, and its valve-model-1 kernel against a tight Tsit5 reference."""

import sys

import numpy as np
import pytest
from helpers import ROOT

from popsim.kernels import layout as L
from popsim.baselines.comparison import state_error
from popsim.solver import SolverSettings, run_member_with_waveform
from popsim.model.parameters import default_vector

sys.path.insert(0, str(ROOT / "research"))  # an experiment, outside the package
from rosenbrock import ROS34PW2, rosenbrock_beats, tableau_args  # noqa: E402


def rosenbrock_w_solve(tableau, f, jac, y0, t_end, n_steps, weights):
    """Integrate y' = f(y) with W = I - h gamma J_approx, J_approx = jac(y) (any matrix)."""
    h = t_end / n_steps
    y = np.array(y0, dtype=float)
    s = len(tableau.b)
    eye = np.eye(len(y))
    for _ in range(n_steps):
        j_approx = jac(y)
        w = eye - h * tableau.gamma * j_approx
        k = np.zeros((s, len(y)))
        for i in range(s):
            stage = y + tableau.a[i, :i] @ k[:i]
            rhs = h * f(stage) + h * j_approx @ (tableau.gamma_lower[i, :i] @ k[:i])
            k[i] = np.linalg.solve(w, rhs)
        y = y + weights @ k
    return y


def brusselator(y):
    u, v = y
    return np.array([1 + u * u * v - 4 * u, 3 * u - u * u * v])


def brusselator_jacobian(y):
    u, v = y
    return np.array([[2 * u * v - 4, u * u], [3 - 2 * u * v, -u * u]])


def observed_order(weights, jac):
    y0 = np.array([1.5, 3.0])
    reference = rosenbrock_w_solve(ROS34PW2, brusselator, brusselator_jacobian, y0, 1.0, 8192,
                                   ROS34PW2.b)
    errors = [np.abs(rosenbrock_w_solve(ROS34PW2, brusselator, jac, y0, 1.0, n, weights)
                     - reference).max() for n in (128, 256)]
    return np.log2(errors[0] / errors[1])


def test_tableau_is_consistent_and_stiffly_accurate():
    t = ROS34PW2
    assert t.b.sum() == pytest.approx(1.0, abs=1e-14)
    assert t.b_embedded.sum() == pytest.approx(1.0, abs=1e-14)
    # stiffly accurate: b is the last row of A + Gamma
    np.testing.assert_allclose(t.b, t.a[-1] + t.gamma_lower[-1] + np.eye(4)[-1] * t.gamma,
                               atol=1e-14)
    # L-stable: R(z) = 1 + z b^T (I - z (A + Gamma))^-1 1 vanishes at infinity
    big = t.a + t.gamma_lower + t.gamma * np.eye(4)
    z = -1e10
    r = 1 + z * t.b @ np.linalg.solve(np.eye(4) - z * big, np.ones(4))
    assert abs(r) < 1e-6


@pytest.mark.parametrize("jacobian", ["exact", "zero", "perturbed"])
def test_order_three_with_any_w_matrix(jacobian):
    """The W-property: the order does not depend on the Jacobian used in W."""
    jac = {"exact": brusselator_jacobian,
           "zero": lambda y: np.zeros((2, 2)),
           "perturbed": lambda y: brusselator_jacobian(y) + np.array([[0.7, -2.0], [1.5, 0.3]])
           }[jacobian]
    assert observed_order(ROS34PW2.b, jac) == pytest.approx(3.0, abs=0.3)
    assert observed_order(ROS34PW2.b_embedded, jac) == pytest.approx(2.0, abs=0.3)


@pytest.mark.slow  # compiles the research step's kernels
def test_valve_model_1_kernel_matches_a_tight_tsit5_reference():
    p = default_vector()
    reference = run_member_with_waveform(p, L.M1, SolverSettings(rtol=1e-10, atol=1e-12),
                                         3)["ends"][0]
    errors = []
    for rtol in (1e-4, 1e-6):
        end = np.empty(L.N_STATES)
        counters = np.zeros(3, dtype=np.int64)
        status = rosenbrock_beats(p, 3, *tableau_args(), rtol, rtol / 100,
                                  np.full(L.N_STATES, np.nan), end, counters)
        assert status == L.STATUS_OK
        errors.append(state_error(end, reference))
    assert errors[0] < 1e-3
    assert errors[1] < errors[0] / 10
