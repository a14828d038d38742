"""One member, beat by beat: the beat loop and the step loop that drive the parts.

A step is attempted (kernels/stepper.py: rk_step over the method's tableau, error_norm and the
controller), accepted or rejected; an accepted step's stops are handled (kernels/events.py:
handle_stops), then it is observed (kernels/step_observers.py: the summary's integrals and extrema,
the waveform). At each beat's end the summary's change decides steady state, and the jump to
the cycle (kernels/cycle.py) may move the start. The clock restarts at every beat (t in
[0, T]); steps land exactly on the beat end and on the kinks of the activation functions (T1,
T2, D, D + Ta), so every beat's summary covers exactly one period and no step straddles a kink.
"""

import math

import numpy as np
from numba import njit

from popsim.kernels import layout as L
from popsim.kernels.bundles import members_first
from popsim.kernels.constants import member_constants
from popsim.kernels.cycle import (
    EXTRAPOLATION_MIN_CHANGE, extrapolate_to_cycle, record_beat_start,
)
from popsim.kernels.events import handle_stops, initial_holds
from popsim.kernels.jit import ERROR_MODEL, hot_kernel
from popsim.kernels.step_observers import observe_point, observe_step
from popsim.kernels.rhs import volumes_nonnegative
from popsim.kernels.stepper import (
    MAX_SHRINK, all_finite, controller_factor, error_norm, evaluate_rhs, rk_step, step_factor,
    step_quadratures,
)
from popsim.kernels.summary import N_SUMMARIES, beat_finalize, beat_reset, relative_change
from popsim.kernels.valves import area_ratio
from popsim.kernels.workspace import N_BREAKPOINTS, reset_workspace

# waveform rows: beat-local time, the 22 states, the 4 hold flags
N_WAVE_COLUMNS = 1 + L.N_STATES + L.N_VALVES
INITIAL_STEP = 1e-5  # s; the controller grows it by up to 10x per step
MIN_STEP_FRACTION = 1e-14  # of the period: below this a step has underflowed


@hot_kernel
def initial_state(p, const, y):
    """The paper's start (MODEL.md, Numerics and start): semilunar valves open, AV valves
    closed, ventricles at 800 / 500 mL, atria at 2.5 mL, pressures 1 mmHg, flows and omega 0."""
    for j in range(L.N_STATES):
        y[j] = 0.0
    y[L.V_LA] = p[L.V_LA_START]
    y[L.V_LV] = p[L.V_LV_START]
    y[L.V_RA] = p[L.V_RA_START]
    y[L.V_RV] = p[L.V_RV_START]
    for j in (L.P_AS, L.P_SAT, L.P_SVN, L.P_PS, L.P_PAT, L.P_PVN):
        y[j] = p[L.P_START]
    y[L.THETA_AO] = const[L.STOP_OPEN_AO]
    y[L.THETA_PO] = const[L.STOP_OPEN_PO]
    y[L.THETA_MI] = const[L.STOP_CLOSED_MI]
    y[L.THETA_TI] = const[L.STOP_CLOSED_TI]


@hot_kernel
def start_state(p, const, y_start, y):
    """y = y_start, or the paper's start (initial_state) where its first entry is NaN."""
    if math.isnan(y_start[0]):
        initial_state(p, const, y)
    else:
        for j in range(L.N_STATES):
            y[j] = y_start[j]


@hot_kernel
def fill_breakpoints(p, const, out):
    """The sorted times in (0, T] where a step must end (activation kinks and the beat end)
    into out[:n], without building an array; returns n (near-equal times count once)."""
    period = p[L.HEART_PERIOD]
    delay = p[L.ATRIAL_DELAY]
    out[0] = const[L.T1]
    out[1] = const[L.T2]
    out[2] = delay % period
    out[3] = (delay + const[L.TA]) % period
    out[4] = period
    for i in range(1, N_BREAKPOINTS):  # insertion sort of five numbers
        x = out[i]
        j = i - 1
        while j >= 0 and out[j] > x:
            out[j + 1] = out[j]
            j -= 1
        out[j + 1] = x
    n = 0
    for i in range(N_BREAKPOINTS):
        x = out[i]
        if x > 0.0 and (n == 0 or x > out[n - 1] + 1e-12 * period):
            out[n] = x
            n += 1
    return n


@njit(error_model=ERROR_MODEL, cache=True)
def beat_breakpoints(p, const):
    """fill_breakpoints as a new array, for callers outside the step loop."""
    out = np.empty(N_BREAKPOINTS)
    n = fill_breakpoints(p, const, out)
    return out[:n]


@hot_kernel
def integrate_beat(p, valve_model, method, controls, workspace, n_breakpoints, h, n_trail,
                   tally, waveform):
    """One beat, t from 0 to T: steps, stops, quadratures and extrema into workspace.acc;
    counters into ``tally``. ``method`` (kernels/bundles.py: Method) is the tableau,
    ``controls`` the tolerances and limits, ``workspace`` one member's (kernels/workspace.py),
    whose first n_breakpoints breakpoints are the beat's. Compiled without reference
    counting, like everything it calls (kernels/jit.py). Returns (status, the next step size,
    the trail length)."""
    tab_c, tab_a, tab_b, tab_b_error, tab_dense = (method.c, method.a, method.b,
                                                   method.b_error, method.dense)
    error_order = method.error_order
    rtol, atol, dt_fixed = controls.rtol, controls.atol, controls.dt_fixed
    max_steps_per_beat = controls.max_steps_per_beat
    const, breakpoints, acc, trail = (workspace.constants, workspace.breakpoints, workspace.acc,
                                  workspace.trail)
    y, y_new, k, aux_stages = workspace.y, workspace.y_new, workspace.k, workspace.aux_stages
    scratch_state, scratch_aux, cache = (workspace.scratch_state, workspace.scratch_aux,
                                         workspace.cache)
    held, kinds, taus, quad = workspace.held, workspace.kinds, workspace.taus, workspace.quad
    record, wave, wave_count = waveform.record, waveform.wave, waveform.wave_count
    n_active = L.N_STATES if L.HAS_LEAFLETS[valve_model] else L.N_CIRCULATION_STATES
    min_step = MIN_STEP_FRACTION * p[L.HEART_PERIOD]
    n_stages = tab_c.shape[0]
    end = n_stages - 1
    adaptive = error_order > 0
    t = 0.0
    bp_index = 0
    beat_steps = 0
    rejected_last = False
    while bp_index < n_breakpoints:
        t_break = breakpoints[bp_index]
        remaining = t_break - t
        h_try = h if adaptive else dt_fixed
        lands = False
        if h_try >= remaining * (1.0 - 1e-12):
            h_try = remaining
            lands = True
        rk_step(tab_c, tab_a, t, y, h_try, k, aux_stages, y_new, p, const, held, valve_model,
                cache, n_active)
        tally[L.C_RHS_EVALUATIONS] += end
        if adaptive:
            err = error_norm(tab_b_error, y, y_new, k, h_try, rtol, atol, n_active,
                             scratch_state, aux_stages, end, p)
            if not (err <= 1.0) or not all_finite(y_new):
                tally[L.C_REJECTED_STEPS] += 1
                rejected_last = True
                if math.isfinite(err):
                    h = h_try * max(MAX_SHRINK,
                                    controller_factor(err, error_order))
                else:
                    h = h_try * MAX_SHRINK
                if h < min_step:
                    return (L.STATUS_STEP_UNDERFLOW if math.isfinite(err)
                            else L.STATUS_NONFINITE), h, n_trail
                continue
            h_next = h_try * step_factor(err, error_order, rejected_last)
            rejected_last = False
        else:
            if not all_finite(y_new):
                return L.STATUS_NONFINITE, h, n_trail
            h_next = dt_fixed
        h_used = h_try
        t_new = t_break if lands else t + h_try

        if L.HAS_LEAFLETS[valve_model]:
            h_used, t_new, lands = handle_stops(
                tab_c, tab_a, tab_b, tab_dense, t, y, y_new, k, aux_stages, h_try, h_used,
                t_new, lands, p, const, held, valve_model, cache, n_active, kinds, taus, quad,
                rtol, atol, min_step, scratch_state, scratch_aux, tally)
        else:
            step_quadratures(tab_b, aux_stages, h_used, quad)

        n_trail = observe_step(tab_dense, t, h_used, y, k, aux_stages, end, p, const, quad, acc,
                               trail, n_trail, scratch_state, scratch_aux)
        t = t_new
        for j in range(L.N_STATES):
            y[j] = y_new[j]
            k[0, j] = k[end, j]
        for j in range(L.N_AUX):
            aux_stages[0, j] = aux_stages[end, j]
        n_trail = observe_point(t, y, held, aux_stages, p, const, acc, trail, n_trail, record,
                                wave, wave_count)
        tally[L.C_STEPS] += 1
        beat_steps += 1
        if not volumes_nonnegative(y):
            return L.STATUS_NEGATIVE_VOLUME, h, n_trail
        h = h_next
        if lands:
            bp_index += 1
        if beat_steps > max_steps_per_beat:
            return L.STATUS_TOO_MANY_STEPS, h, n_trail
    return L.STATUS_OK, h, n_trail


@njit(error_model=ERROR_MODEL, cache=True, nogil=True)
def simulate_member(p, valve_model, method, controls, y_start, outputs, waveform, workspace):
    """integrate_member for one member, whose outputs and workspace are a cohort of one
    (kernels/bundles.py, members first). It releases the GIL (nogil), so a caller waiting on
    it still acts on signals."""
    integrate_member(p, valve_model, method, controls, y_start, members_first(outputs, 0),
                     waveform, members_first(workspace, 0))


@njit(error_model=ERROR_MODEL, cache=True)
def integrate_member(p, valve_model, method, controls, y_start, outputs, waveform, workspace):
    """Simulate one member to the end of its last beat, allocating nothing: ``workspace``
    (kernels/workspace.py, a Workspace) is one member's slice, passed in.

    method (kernels/bundles.py: Method) is the tableau; controls (Controls): rtol, atol,
    dt_fixed, n_beats_min, n_beats_max, steady_tol, max_steps_per_beat; outputs (Outputs) one
    member's slice: ends (the state at the end of the last beat run), summaries (last beat),
    previous (the beat before), counters, and one-element status, beats and change (the last
    beat-to-beat change); waveform (Waveform): with record, wave holds the last beat's
    accepted points.
    y_start is the state at the start of the first beat; NaN in its first entry means the
    paper's start (initial_state).
    Runs at least n_beats_min and at most n_beats_max beats, stopping early once the largest
    beat-to-beat relative change of the summary is at most steady_tol (steady_tol <= 0: run
    exactly n_beats_max)."""
    error_order = method.error_order
    n_beats_min, n_beats_max, steady_tol = (controls.n_beats_min, controls.n_beats_max,
                                            controls.steady_tol)
    dt_fixed = controls.dt_fixed
    y_end_out, summary_out, previous_out, counters_out = (outputs.ends, outputs.summaries,
                                                          outputs.previous, outputs.counters)
    record, wave, wave_count = waveform.record, waveform.wave, waveform.wave_count
    const, breakpoints, y, y_new = (workspace.constants, workspace.breakpoints, workspace.y,
                                workspace.y_new)
    k, aux_stages, cache, held = workspace.k, workspace.aux_stages, workspace.cache, workspace.held
    acc, trail, current = workspace.acc, workspace.trail, workspace.current
    history, gram, coefficients = workspace.history, workspace.gram, workspace.coefficients
    adaptive = error_order > 0
    period = p[L.HEART_PERIOD]

    member_constants(p, valve_model, const)
    n_breakpoints = fill_breakpoints(p, const, breakpoints)
    reset_workspace(k, aux_stages, cache, held, workspace.kinds, workspace.taus, workspace.quad,
                    current)
    n_history = 0
    for i in range(N_SUMMARIES):
        summary_out[i] = math.nan
        previous_out[i] = math.nan
    for i in range(counters_out.shape[0]):
        counters_out[i] = 0

    if L.HAS_LEAFLETS[valve_model]:
        ar_open = area_ratio(const[L.STOP_OPEN_AO], const[L.AREA_RATIO_NORM])
    else:
        ar_open = p[L.AR_MAX_AO]

    start_state(p, const, y_start, y)
    for j in range(L.N_STATES):
        y_new[j] = y[j]  # rk_step leaves the states past n_active as they are
    evaluate_rhs(0.0, y, k, aux_stages, 0, p, const, held, valve_model, cache)
    if L.HAS_LEAFLETS[valve_model]:
        initial_holds(y, aux_stages, const, held)
        evaluate_rhs(0.0, y, k, aux_stages, 0, p, const, held, valve_model, cache)
    counters_out[L.C_RHS_EVALUATIONS] = 2
    h = INITIAL_STEP if adaptive else dt_fixed
    status = L.STATUS_OK
    change = math.inf
    beats_run = 0
    converged = False

    for beat in range(n_beats_max):
        if steady_tol > 0.0 and beat > 0:
            n_history = record_beat_start(y, history, n_history)
            if n_history == history.shape[0] and change > EXTRAPOLATION_MIN_CHANGE * steady_tol \
                    and extrapolate_to_cycle(history, gram, coefficients, y):
                # the last beat's summary is stale now: two more beats before a verdict
                for i in range(N_SUMMARIES):
                    current[i] = math.nan
                n_history = 0
                evaluate_rhs(0.0, y, k, aux_stages, 0, p, const, held, valve_model, cache)
                counters_out[L.C_RHS_EVALUATIONS] += 1
        beat_reset(acc, ar_open)
        if record:
            wave_count[0] = 0
        n_trail = observe_point(0.0, y, held, aux_stages, p, const, acc, trail, 0, record, wave,
                                wave_count)
        status, h, n_trail = integrate_beat(p, valve_model, method, controls, workspace,
                                            n_breakpoints, h, n_trail, counters_out, waveform)
        if status != L.STATUS_OK:
            break
        beats_run = beat + 1
        for i in range(N_SUMMARIES):
            previous_out[i] = current[i]
        beat_finalize(acc, period, current)
        if beat > 0:
            change = relative_change(current, previous_out)
            if steady_tol > 0.0 and beats_run >= n_beats_min and change <= steady_tol:
                converged = True
                break

    for j in range(L.N_STATES):
        y_end_out[j] = y[j]
    if status == L.STATUS_OK:
        for i in range(N_SUMMARIES):
            summary_out[i] = current[i]
        if steady_tol > 0.0 and not converged:
            status = L.STATUS_NOT_CONVERGED
    outputs.status[0] = status
    outputs.beats[0] = beats_run
    outputs.change[0] = change
