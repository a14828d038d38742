"""The benchmark's competitors drive the same model: scipy's solve_ivp with popsim's
right-hand side and stops as events reaches popsim's state, and the matched-accuracy rule."""

import pytest

from kernels import layout as L
from popsim.benchmark import (
    matched_accuracy, popsim_final_state, scipy_member, state_error,
)
from popsim.model import patient_vector


@pytest.mark.parametrize("code, case", [(L.M1, 3), (L.M3, 3)])
def test_scipy_with_the_same_right_hand_side_reaches_popsims_state(code, case):
    vector = patient_vector(case)
    reference = popsim_final_state(vector, code, 1e-10)
    y, evaluations, steps = scipy_member(vector, code, "LSODA", 1e-6)
    assert state_error(y, reference) < 1e-4
    assert evaluations > steps > 1000
    assert state_error(popsim_final_state(vector, code, 1e-4), reference) < 2e-3


def test_matched_accuracy_takes_the_cheapest_run_at_least_as_accurate():
    rows = [
        {"valve": "M1", "case": 3, "method": "popsim tsit5, 1 thread", "rtol": 1e-4,
         "error": 1e-3, "seconds": 0.004},
        {"valve": "M1", "case": 3, "method": "scipy RK45", "rtol": 1e-4, "error": 5e-3,
         "seconds": 0.2},
        {"valve": "M1", "case": 3, "method": "scipy RK45", "rtol": 1e-5, "error": 8e-4,
         "seconds": 0.3},
        {"valve": "M1", "case": 3, "method": "scipy RK45", "rtol": 1e-6, "error": 1e-5,
         "seconds": 0.5},
        {"valve": "M1", "case": 3, "method": "scipy LSODA", "rtol": 1e-4, "error": 2e-3,
         "seconds": 0.1},
    ]
    matched = {m["method"]: m for m in matched_accuracy(rows)}
    assert matched["scipy RK45"]["method_rtol"] == 1e-5
    assert matched["scipy RK45"]["ratio"] == pytest.approx(75.0)
    assert matched["scipy LSODA"]["ratio"] is None
