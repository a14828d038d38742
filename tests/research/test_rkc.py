"""The experimental Runge-Kutta-Chebyshev step (research/rkc.py), with the leaflet stops of
valve model 3, against a tight Tsit5 reference."""

import sys

import numpy as np
import pytest
from helpers import ROOT

from popsim.baselines.comparison import state_error
from popsim.solver import SolverSettings, run_cohort
from popsim.kernels import layout as L
from popsim.kernels.constants import member_constants
from popsim.model.cases import set_case_opening
from popsim.model.parameters import default_vector

sys.path.insert(0, str(ROOT / "research"))  # an experiment, outside the package
from rkc import rkc_beats  # noqa: E402

BEATS = 2


def case_3() -> np.ndarray:
    vector = default_vector()
    set_case_opening(vector, 3)
    return vector


@pytest.mark.slow  # compiles the research step's kernels
@pytest.mark.parametrize("valve", [L.M1, L.M3])
def test_rkc_converges_to_tsit5_and_lands_its_leaflets(valve):
    vector = case_3()
    reference = run_cohort(vector[:, None], valve, SolverSettings(rtol=1e-10, atol=1e-12),
                           BEATS, BEATS, 0.0)["ends"][0]
    errors = []
    for rtol in (1e-4, 1e-6):
        end = np.empty(L.N_STATES)
        counters = np.zeros(5, dtype=np.int64)
        status = rkc_beats(vector, valve, BEATS, rtol, rtol / 100, 25,
                           np.full(L.N_STATES, np.nan), end, counters, np.zeros(1, np.int64))
        assert status == L.STATUS_OK
        errors.append(state_error(end, reference))
        if L.HAS_LEAFLETS[valve]:
            assert counters[4] > 0  # steps redone to end at a leaflet event
            c = np.empty(L.N_CONSTANTS)
            member_constants(vector, valve, c)
            for v in range(L.N_VALVES):  # every angle on or between its stops
                theta = end[L.THETA_AO + 2 * v]
                assert c[L.STOP_CLOSED_AO + v] - 1e-6 <= theta <= c[L.STOP_OPEN_AO + v] + 1e-6
    assert errors[1] < errors[0] / 3 and errors[1] < 1e-3, errors
