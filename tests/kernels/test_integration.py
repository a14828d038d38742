"""The integrator on the model: periodicity, stops as events, determinism, fixed versus
adaptive steps, failures."""

import numba
import numpy as np
import pytest

from popsim.kernels import layout as L
from popsim.kernels.events import RELEASE_HYSTERESIS
from popsim import simulate
from popsim.solver import SolverSettings, run_cohort
from popsim.model.cases import patient_vector


@pytest.mark.parametrize("model", ["M1", "M2", "M3"])
@pytest.mark.parametrize("case", [1, 3, 5])
def test_beat_ten_against_beat_nine(model, case):
    """From the paper's start (800 / 500 mL in the ventricles) beat 10 is not yet periodic:
    it differs from beat 9 by up to 1.9% (M3 case 5: stroke volume +1.5%, peak gradient +1.9%),
    more than 0.5%. The independent implementation of
    tests/data/independent_reference.json finds the same drift (stroke volume +0.5 to +0.9 mL
    from beat 9 to 10): blood still moves between the systemic and pulmonary veins (time
    constants of seconds). The test asserts what holds: under 2% at beat 10, and under 0.5%
    once the transient has decayed (25 beats)."""
    result = simulate(model, case)
    assert result.beat_to_beat_change < 0.02
    for name, value in result.summary.items():
        if not np.isnan(value):
            assert value == pytest.approx(result.previous[name], rel=0.02), name
    settled = simulate(model, case, beats=25, rtol=1e-6, atol=1e-8)
    assert settled.beat_to_beat_change < 0.005
    assert settled.beat_to_beat_change < result.beat_to_beat_change


@pytest.mark.parametrize("model", ["M1", "M2", "M3"])
def test_blood_volume_is_conserved(model):
    w = simulate(model, 4, waveform=True).waveform
    p = simulate(model, 4).parameters
    compliances = {"p_as": L.C_AS, "p_sat": L.C_SAT, "p_svn": L.C_SVN, "p_ps": L.C_PS,
                   "p_pat": L.C_PAT, "p_pvn": L.C_PVN}
    volume = w.v_la + w.v_lv + w.v_ra + w.v_rv
    for column, index in compliances.items():
        volume = volume + p[index] * w[column]
    start = p[L.V_LA_START] + p[L.V_LV_START] + p[L.V_RA_START] + p[L.V_RV_START] \
        + sum(p[i] for i in compliances.values()) * p[L.P_START]
    np.testing.assert_allclose(volume, start, rtol=1e-9)


@pytest.mark.parametrize("model, case", [("M2", 1), ("M2", 4), ("M3", 1), ("M3", 5)])
def test_leaflets_land_with_zero_velocity_and_leave_when_pressure_reverses(model, case):
    result = simulate(model, case, waveform=True)
    w = result.waveform
    vector = result.parameters
    for v, name in enumerate(L.VALVE_NAMES):
        held = w[f"held_{name}"].to_numpy()
        theta = w[f"theta_{name}"].to_numpy()
        omega = w[f"omega_{name}"].to_numpy()
        dp = w[f"dp_{name}"].to_numpy()
        stop_open = vector[L.THETA_MAX_AO + v]
        stop_closed = vector[L.THETA_MIN_AO + v]
        on_open, on_closed = held == L.HELD_OPEN, held == L.HELD_CLOSED
        # held: exactly on the stop, at rest, with the pressure pushing into the stop
        assert np.all(omega[on_open | on_closed] == 0.0), name
        np.testing.assert_allclose(theta[on_open], stop_open, rtol=1e-12)
        np.testing.assert_allclose(theta[on_closed], stop_closed, rtol=1e-12)
        assert np.all(dp[on_open] >= -RELEASE_HYSTERESIS * 1.001), name
        assert np.all(dp[on_closed] <= RELEASE_HYSTERESIS * 1.001), name
        landings = np.flatnonzero((held[1:] != L.FREE) & (held[:-1] == L.FREE)) + 1
        releases = np.flatnonzero((held[1:] == L.FREE) & (held[:-1] != L.FREE)) + 1
        assert len(landings) > 0 and len(releases) > 0, name
        # a release happens where dP reverses: located on the continuous extension, so at the
        # redone step's end dP is reversed or within the pressures' tolerance of zero
        was_open = held[releases - 1] == L.HELD_OPEN
        assert np.all(dp[releases][was_open] <= 0.05), name
        assert np.all(dp[releases][~was_open] >= -0.05), name
        # free leaflets never sit past a stop at an accepted point
        free = held == L.FREE
        assert np.all(theta[free] <= stop_open + 1e-9)
        assert np.all(theta[free] >= stop_closed - 1e-9)


def _cohort_params():
    vectors = [patient_vector(case) for case in (1, 2, 3, 4, 5)]
    vectors.append(patient_vector(3, sets={"heart_period": 0.8, "lv_es": 3.0}))
    return np.stack(vectors, axis=1)


@pytest.mark.parametrize("code", [L.M1, L.M2, L.M3])
def test_parallel_equals_serial_bit_for_bit(code):
    params = _cohort_params()
    settings = SolverSettings()
    before = numba.get_num_threads()
    try:
        numba.set_num_threads(1)
        serial = run_cohort(params, code, settings, 10, 10, 0.0)
        numba.set_num_threads(min(2, numba.config.NUMBA_NUM_THREADS))
        parallel = run_cohort(params, code, settings, 10, 10, 0.0)
    finally:
        numba.set_num_threads(before)
    alone = [run_cohort(params[:, [m]], code, settings, 10, 10, 0.0)
             for m in range(params.shape[1])]
    for key in ("summaries", "previous", "counters", "status", "beats"):
        assert np.array_equal(serial[key], parallel[key], equal_nan=True), key
        stacked = np.concatenate([a[key] for a in alone])
        assert np.array_equal(serial[key], stacked, equal_nan=True), key


@pytest.mark.parametrize("model", ["M1", "M2", "M3"])
def test_fixed_step_rk4_agrees_with_tsit5(model):
    rk4 = simulate(model, 3, method="rk4", dt=2e-5)
    tsit5 = simulate(model, 3, rtol=1e-7, atol=1e-9)
    assert rk4.counters["rejected_steps"] == 0
    for name, value in tsit5.summary.items():
        if np.isnan(value):
            continue
        assert rk4.summary[name] == pytest.approx(value, rel=2e-3), name


def test_tighter_tolerances_converge():
    loose = simulate("M3", 4).summary
    tight = simulate("M3", 4, rtol=1e-7, atol=1e-9).summary
    for name, value in tight.items():
        assert loose[name] == pytest.approx(value, rel=0.02), name


def test_a_failing_member_is_flagged_and_the_others_are_not_touched():
    params = _cohort_params()
    broken = params.copy()
    broken[L.C_AS, 2] = 1e-9  # an absurdly small sinus compliance: impossibly stiff
    settings = SolverSettings(max_steps_per_beat=20_000)
    good = run_cohort(params, L.M3, settings, 10, 10, 0.0)
    mixed = run_cohort(broken, L.M3, settings, 10, 10, 0.0)
    assert mixed["status"][2] in (L.STATUS_TOO_MANY_STEPS, L.STATUS_STEP_UNDERFLOW,
                                  L.STATUS_NONFINITE)
    assert np.all(np.isnan(mixed["summaries"][2]))
    others = [m for m in range(params.shape[1]) if m != 2]
    assert np.all(mixed["status"][others] == L.STATUS_OK)
    assert np.array_equal(mixed["summaries"][others], good["summaries"][others], equal_nan=True)


def test_steady_state_stops_early_and_flags_non_convergence():
    params = _cohort_params()[:, :2]
    settings = SolverSettings(rtol=1e-6, atol=1e-8)  # beat summaries' noise below 1e-3
    converged = run_cohort(params, L.M2, settings, 2, 60, 1e-3)
    assert np.all(converged["status"] == L.STATUS_OK)
    assert np.all(converged["beats"] < 60) and np.all(converged["change"] <= 1e-3)
    capped = run_cohort(params, L.M2, settings, 2, 3, 1e-9)
    assert np.all(capped["status"] == L.STATUS_NOT_CONVERGED)
    assert np.all(capped["beats"] == 3)


@numba.njit(parallel=True, cache=True)
def threads_used(n):
    """The Numba thread ids a prange loop of n iterations ran on."""
    ids = np.zeros(n, dtype=np.int64)
    for i in numba.prange(n):
        ids[i] = numba.get_thread_id()
    return np.unique(ids)


def test_the_kernels_thread_runs_on_the_callers_thread_count():
    """set_num_threads holds for the calling thread only, and the solver runs a kernel in a
    thread of its own (call_interruptibly): --threads 1 must reach it."""
    from popsim.solver import call_interruptibly

    before = numba.get_num_threads()
    try:
        numba.set_num_threads(1)
        assert call_interruptibly(numba.get_num_threads) == 1
        assert call_interruptibly(threads_used, 10_000).tolist() == [0]
        if numba.config.NUMBA_NUM_THREADS >= 2:
            numba.set_num_threads(2)
            assert call_interruptibly(numba.get_num_threads) == 2
    finally:
        numba.set_num_threads(before)


def test_a_division_by_zero_fails_its_member_not_the_cohort():
    """An allowed but extreme parameter (theta_reference 1e-30 deg: 1 - cos theta is 0; blood
    viscosity 1e-300) divides by zero: the member fails with a non-finite state and the
    others run (found by the fuzz of popsim.simulate(parameters=...); it raised a SystemError
    from the cohort kernel)."""
    from popsim.model.parameters import PARAMETER_INDEX

    params = _cohort_params()[:, :3].copy()
    params[PARAMETER_INDEX["theta_reference"], 1] = 1e-30
    params[PARAMETER_INDEX["blood_viscosity"], 2] = 1e-300
    out = run_cohort(params, L.M3, SolverSettings(), 2, 2, 0.0)
    assert out["status"].tolist() == [L.STATUS_OK, L.STATUS_NONFINITE, L.STATUS_NONFINITE]
