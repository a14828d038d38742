"""The member integrator allocates nothing: its workspace comes from the caller, and a member's
result does not depend on what the workspace held before."""

import numpy as np
import pytest

from popsim.solver import SolverSettings, controls_bundle, method_bundle, paper_starts
from popsim.kernels import layout as L
from popsim.kernels.cohort import allocate_outputs, simulate_cohort
from popsim.kernels.constants import member_constants_py
from popsim.kernels.integrate import beat_breakpoints, fill_breakpoints
from popsim.kernels.workspace import (
    N_BREAKPOINTS, WORKSPACE_NAMES, Workspace, cohort_workspace, workspace_kinds,
)
from popsim.model.cases import patient_vector
from popsim.model.valve_models import valve_model_code


def reference_breakpoints(p, c):
    """The breakpoints as numpy builds them: sorted, positive, near-equal ones once."""
    period = p[L.HEART_PERIOD]
    delay = p[L.ATRIAL_DELAY]
    raw = np.sort([c[L.T1], c[L.T2], delay % period, (delay + c[L.TA]) % period, period])
    out = []
    for x in raw:
        if x > 0.0 and (not out or x > out[-1] + 1e-12 * period):
            out.append(x)
    return np.array(out)


@pytest.mark.parametrize("delay, period", [(0.85, 1.0), (0.0, 0.8), (0.3, 0.6), (0.95, 1.2)])
def test_breakpoints_are_sorted_without_building_an_array(delay, period):
    p = patient_vector(3)
    p[L.ATRIAL_DELAY] = delay
    p[L.HEART_PERIOD] = period
    c = member_constants_py(p, valve_model_code("M3"))
    out = np.full(N_BREAKPOINTS, np.nan)
    n = fill_breakpoints(p, c, out)
    expected = reference_breakpoints(p, c)
    assert n == expected.size and np.array_equal(out[:n], expected)
    assert np.array_equal(beat_breakpoints(p, c), expected)
    assert np.all(np.diff(out[:n]) > 0) and out[n - 1] == period


def test_workspace_declares_every_array_once():
    kinds = workspace_kinds(7)
    assert tuple(kinds) == WORKSPACE_NAMES == Workspace._fields
    assert kinds["k"][1] == (7, L.N_STATES) and kinds["aux_stages"][1] == (7, L.N_AUX)
    first = cohort_workspace(5, 7)
    last = cohort_workspace(5, 7, members_last=True)
    for name, (dtype, shape) in kinds.items():
        f, z = getattr(first, name), getattr(last, name)
        assert f.shape == (5, *shape) and z.shape == (*shape, 5), name
        assert f.dtype == dtype == z.dtype, name


@pytest.mark.parametrize("model", ["M1", "M3"])
def test_a_members_rows_do_not_depend_on_what_its_workspace_held(model):
    settings = SolverSettings(rtol=1e-5, atol=1e-7)
    params = np.stack([patient_vector(case) for case in (1, 3, 4)], axis=1)
    code = valve_model_code(model)

    def run(fill):
        out = allocate_outputs(3)
        workspace = cohort_workspace(3, settings.tableau.c.shape[0])
        for array in workspace:
            array.fill(fill)
        simulate_cohort(params, code, method_bundle(settings),
                        controls_bundle(settings, 2, 6, 1e-3), paper_starts(3), out, workspace)
        return out._asdict()

    clean, dirty = run(0), run(-7)
    for key in clean:
        assert clean[key].tobytes() == dirty[key].tobytes(), key
    assert (clean["status"] != L.STATUS_NONFINITE).all() and np.isfinite(clean["change"]).all()
