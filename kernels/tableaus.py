"""Runge-Kutta methods as data: Butcher tableaux with an end stage and a continuous extension.

Every tableau here ends with an *end stage*: c = 1 and a row equal to b, so that its
evaluation is f(t + h, y_new). For Tsit5 that is the method's own FSAL stage; for classic RK4 it
is the derivative the next step starts from anyway. One shared stepper (kernels/stepper.py) then
runs both, and both have the end-point derivative their continuous extension needs.

The continuous extension is y(t + tau h) = y + h * sum_i b_i(tau) k_i with
b_i(tau) = sum_m dense[i, m] * tau^(m+1).
"""

from typing import NamedTuple

import numpy as np


class ButcherTableau(NamedTuple):
    name: str
    c: np.ndarray          # (s,)
    a: np.ndarray          # (s, s), strictly lower triangular
    b: np.ndarray          # (s,) weights of the propagated solution
    b_error: np.ndarray    # (s,) b - b_hat; zeros for a fixed-step method
    dense: np.ndarray      # (s, 4) polynomial coefficients of b_i(tau), powers 1..4
    order: int             # order of the propagated solution
    error_order: int       # order of the embedded solution (0: none, fixed step)

    @property
    def adaptive(self) -> bool:
        return self.error_order > 0


def _tsit5() -> ButcherTableau:
    """Tsitouras 5(4) (Tsitouras 2011, Comput. Math. Appl. 62:770), coefficients as in
    OrdinaryDiffEq.jl's Tsit5 (the solver the paper used), b_error = b - b_hat."""
    c = np.array([0.0, 0.161, 0.327, 0.9, 0.9800255409045097, 1.0, 1.0])
    a = np.zeros((7, 7))
    a[1, 0] = 0.161
    a[2, :2] = [-0.008480655492356989, 0.335480655492357]
    a[3, :3] = [2.897153057105493, -6.359448489975075, 4.3622954328695815]
    a[4, :4] = [5.325864828439257, -11.748883564062828, 7.4955393428898365, -0.09249506636175525]
    a[5, :5] = [5.86145544294642, -12.92096931784711, 8.159367898576159, -0.071584973281401,
                -0.028269050394068383]
    a[6, :6] = [0.09646076681806523, 0.01, 0.4798896504144996, 1.379008574103742,
                -3.290069515436081, 2.324710524099774]
    b = a[6].copy()
    b_error = np.array([-0.00178001105222577714, -0.0008164344596567469, 0.007880878010261995,
                        -0.1447110071732629, 0.5823571654525552, -0.45808210592918697,
                        1.0 / 66.0])
    dense = np.array([
        [1.0, -2.763706197274826, 2.9132554618219126, -1.0530884977290216],
        [0.0, 0.13169999999999998, -0.2234, 0.1017],
        [0.0, 3.9302962368947516, -5.941033872131505, 2.490627285651253],
        [0.0, -12.411077166933676, 30.33818863028232, -16.548102889244902],
        [0.0, 37.50931341651104, -88.1789048947664, 47.37952196281928],
        [0.0, -27.896526289197286, 65.09189467479366, -34.87065786149661],
        [0.0, 1.5, -4.0, 2.5],
    ])
    return ButcherTableau("tsit5", c, a, b, b_error, dense, order=5, error_order=4)


def _rk4() -> ButcherTableau:
    """Classic fourth-order Runge-Kutta with its end-point derivative as a fifth stage, and the
    cubic Hermite interpolant through (y0, f0) and (y1, f1) as continuous extension:
    b_i(tau) = (3tau^2 - 2tau^3) b_i + [i = 1](tau - 2tau^2 + tau^3) + [i = end](tau^3 - tau^2)."""
    b4 = np.array([1 / 6, 1 / 3, 1 / 3, 1 / 6, 0.0])
    c = np.array([0.0, 0.5, 0.5, 1.0, 1.0])
    a = np.zeros((5, 5))
    a[1, 0] = 0.5
    a[2, 1] = 0.5
    a[3, 2] = 1.0
    a[4, :4] = b4[:4]
    dense = np.zeros((5, 4))
    dense[:, 1] = 3 * b4
    dense[:, 2] = -2 * b4
    dense[0, :3] += [1.0, -2.0, 1.0]
    dense[4, 1:3] += [-1.0, 1.0]
    return ButcherTableau("rk4", c, a, b4.copy(), np.zeros(5), dense, order=4, error_order=0)


TSIT5 = _tsit5()
RK4 = _rk4()
METHODS = {"tsit5": TSIT5, "rk4": RK4}
