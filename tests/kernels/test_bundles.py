"""The kernel boundary's named bundles (kernels/bundles.py): fields read by name, a swapped
pair refused before any kernel runs, one member's slice a view of the cohort's arrays, and
kernels of at most eight parameters."""

import inspect

import numpy as np
import pytest
from numba import njit

from popsim.kernels.bundles import (
    Controls, Outputs, Waveform, check_bundle, members_first, members_last,
)
from popsim.kernels.cohort import allocate_outputs, simulate_cohort
from popsim.kernels.integrate import integrate_member, simulate_member
from popsim.kernels.workspace import cohort_workspace, workspace_kinds
from popsim.solver import (
    SolverSettings, checked_bundles, controls_bundle, method_bundle, run_cohort,
)
from popsim.model.cases import patient_vector
from popsim.model.valve_models import valve_model_code


@njit(cache=True)
def first_compiled(bundle, m):
    return members_first(bundle, m)


@njit(cache=True)
def last_compiled(bundle, m):
    return members_last(bundle, m)


def test_controls_with_two_fields_swapped_are_refused_naming_the_field():
    good = controls_bundle(SolverSettings(), 2, 30, 1e-3)
    check_bundle(good)
    swapped = Controls(good.rtol, good.atol, good.dt_fixed, good.steady_tol, good.n_beats_max,
                       good.n_beats_min, good.max_steps_per_beat)
    with pytest.raises(TypeError, match=r"Controls\.n_beats_min must be a Python int, got "
                                        r"float 0\.001"):
        check_bundle(swapped)
    with pytest.raises(TypeError, match=r"Controls\.rtol must be a Python float"):
        check_bundle(good._replace(rtol=np.float32(1e-5)))


def test_a_workspace_with_two_arrays_swapped_is_refused_before_the_kernel_runs():
    settings = SolverSettings()
    method = method_bundle(settings)
    workspace = cohort_workspace(3, method.c.shape[0])
    swapped = workspace._replace(history=workspace.gram, gram=workspace.history)
    outputs = allocate_outputs(3)
    controls = controls_bundle(settings, 2, 4, 1e-3)
    checked_bundles(method, controls, outputs, workspace)
    with pytest.raises(TypeError, match=r"Workspace\.history must have a member's shape "
                                        r"\(4, 14\), got \(3, 3\)"):
        checked_bundles(method, controls, outputs, swapped)
    with pytest.raises(TypeError, match=r"Outputs\.status must be a int64 array"):
        checked_bundles(method, controls, outputs._replace(status=outputs.change,
                                                           change=outputs.status), workspace)
    with pytest.raises(TypeError, match=r"Workspace\.constants must have a member's shape "
                                        r"\(35,\), got \(3,\)"):
        check_bundle(workspace, workspace_kinds(7), members="last")  # members first


def test_the_kernel_refuses_fields_in_the_wrong_order_through_the_solver(monkeypatch):
    import popsim.solver as solver

    def swapped(settings, beats_min, beats_max, steady_tol):
        c = controls_bundle(settings, beats_min, beats_max, steady_tol)
        return Controls(c.rtol, c.atol, c.dt_fixed, c.n_beats_min, c.n_beats_max,
                        c.max_steps_per_beat, c.steady_tol)

    monkeypatch.setattr(solver, "controls_bundle", swapped)
    params = patient_vector(3)[:, None]
    with pytest.raises(TypeError, match=r"Controls\.steady_tol must be a Python float"):
        run_cohort(params, valve_model_code("M1"), SolverSettings(), 2, 3, 1e-3)


@pytest.mark.parametrize("slicer, compiled, last", [
    (members_first, first_compiled, False), (members_last, last_compiled, True)])
def test_one_members_slice_is_a_view_compiled_or_not(slicer, compiled, last):
    outputs = allocate_outputs(4)
    if last:
        outputs = Outputs(*(np.ascontiguousarray(np.moveaxis(a, 0, -1)) for a in outputs))
    waveform = Waveform(False, np.zeros((4, 2, 3)) if not last else np.zeros((2, 3, 4)),
                        np.zeros((4, 1) if not last else (1, 4), dtype=np.int64))
    for bundle in (outputs, waveform):
        python, numba_ = slicer(bundle, 2), compiled(bundle, 2)
        assert type(python) is type(numba_) is type(bundle)
        for a, b in zip(python, numba_):
            if isinstance(a, np.ndarray):
                assert a.shape == b.shape and np.array_equal(a, b, equal_nan=True)
            else:
                assert a == b
    member = compiled(outputs, 2)
    member.status[0] = 5
    member.ends[1] = 7.0
    assert outputs.status[2] == 5 and outputs.status.sum() == 5
    assert (outputs.ends[2, 1] if not last else outputs.ends[1, 2]) == 7.0


def test_the_cohort_and_member_kernels_take_at_most_eight_parameters():
    for kernel in (simulate_cohort, simulate_member, integrate_member):
        parameters = inspect.signature(kernel.py_func).parameters
        assert len(parameters) <= 8, (kernel.py_func.__name__, list(parameters))
