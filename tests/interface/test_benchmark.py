"""The benchmark's competitors drive the same model: scipy's solve_ivp with popsim's
right-hand side and stops as events reaches popsim's state, and the matched-accuracy rule."""

import pytest

from popsim.kernels import layout as L
from popsim.baselines.comparison import matched_accuracy, popsim_final_state, state_error
from popsim.baselines.scipy_solver import scipy_member
from popsim.model.cases import patient_vector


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


def test_numbalsoda_callback_is_popsims_right_hand_side():
    """The C callback that numbalsoda calls returns rhs_vector's dy/dt and counts its calls
    (called here through ctypes, so the test needs no numbalsoda)."""
    import ctypes

    import numpy as np

    from popsim.kernels.constants import member_constants_py
    from popsim.baselines.numbalsoda_solver import CALLS, orifice_model_rhs, pack_data
    from popsim.baselines.scipy_solver import rhs_vector
    from popsim.kernels.integrate import initial_state

    p = patient_vector(3)
    c = member_constants_py(p, L.M1)
    y = np.empty(L.N_STATES)
    initial_state(p, c, y)
    y[L.P_AS] = 90.0  # the aortic valve shut, the mitral valve open: both branches
    data = pack_data(p, c)
    dydt = np.full(L.N_STATES, np.nan)
    pointer = ctypes.POINTER(ctypes.c_double)
    for t in (0.05, 0.2):
        orifice_model_rhs.ctypes(t, y.ctypes.data_as(pointer), dydt.ctypes.data_as(pointer),
                                 data.ctypes.data_as(pointer))
        cache = np.full((L.N_VALVES, L.N_CACHE), np.nan)
        expected = rhs_vector(t, y, p, c, np.zeros(L.N_VALVES, dtype=np.int64), L.M1, cache)
        np.testing.assert_array_equal(dydt, expected)
    assert data[CALLS] == 2


def test_numbalsoda_reaches_popsims_state_where_it_installs():
    pytest.importorskip("numbalsoda")
    from popsim.baselines.numbalsoda_solver import numbalsoda_member

    vector = patient_vector(3)
    reference = popsim_final_state(vector, L.M1, 1e-10)
    for method in ("DOP853", "LSODA"):
        y, evaluations, _ = numbalsoda_member(vector, L.M1, method, 1e-7)
        assert state_error(y, reference) < 1e-5
        assert evaluations > 10_000
