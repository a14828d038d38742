"""One member, beat by beat: the integration loop with stops, breakpoints and the summary.

The clock restarts at every beat (t in [0, T]); steps land exactly on the beat end and on the
kinks of the activation functions (T1, T2, D, D + Ta), so every beat's summary covers exactly
one period and no step straddles a kink. Leaflet stops are events (kernels/events.py).
"""

import math

import numpy as np
from numba import njit

from kernels.jit import hot_kernel

from kernels import layout as L
from kernels.constants import member_constants
from kernels.rhs import valve_pressure_differences
from kernels.events import (
    IMPACT_CLOSED, IMPACT_OPEN, NO_EVENT, apply_event, confirm_events,
    impact_within_tolerance, initial_holds,
    locate_event, pending_event,
)
from kernels.stepper import (
    MAX_SHRINK, all_finite, controller_factor, error_norm, evaluate_rhs, interpolate_components,
    rk_step, step_factor, step_quadratures, volumes_nonnegative,
)
from kernels.summary import (
    N_ACCUMULATORS, N_SUMMARIES, TRAIL_COLUMNS, beat_finalize, beat_integrate, beat_reset,
    observe_aortic_jet, observe_tracked, relative_change,
)
from kernels.valves import area_ratio

# counters_out slots
C_STEPS, C_REJECTED, C_RHS_EVALUATIONS, C_EVENTS = range(4)
N_COUNTERS = 4
# waveform rows: beat-local time, the 22 states, the 4 hold flags
N_WAVE_COLUMNS = 1 + L.N_STATES + L.N_VALVES
# the states that the chamber pressures, gradients and tracked extrema depend on
PRESSURE_STATES = (L.V_LA, L.V_LV, L.V_RA, L.V_RV, L.P_AS, L.P_SAT, L.P_PS, L.P_PAT)
EXTRAPOLATION_MODES = 2  # slow modes of the beat map that the jump to the cycle removes
EXTRAPOLATION_MAX_RESIDUAL = 0.5
EXTRAPOLATION_MAX_JUMP = 20.0
# Jump only while the last beat-to-beat change exceeds this many steady_tol: a jump costs two
# beats before the next verdict, and from a change of 2 tol the slow modes (0.57 to 0.7 per
# beat) get below tol in about two beats anyway (docs/performance.md).
EXTRAPOLATION_MIN_CHANGE = 2.0
INITIAL_STEP = 1e-5  # s; the controller grows it by up to 10x per step
MIN_STEP_FRACTION = 1e-14  # of the period: below this a step has underflowed


@hot_kernel
def initial_state(p, c, y):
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
    y[L.THETA_AO] = c[L.STOP_OPEN_AO]
    y[L.THETA_PO] = c[L.STOP_OPEN_PO]
    y[L.THETA_MI] = c[L.STOP_CLOSED_MI]
    y[L.THETA_TI] = c[L.STOP_CLOSED_TI]


@hot_kernel
def start_state(p, c, y_start, y):
    """y = y_start, or the paper's start (initial_state) where its first entry is NaN."""
    if math.isnan(y_start[0]):
        initial_state(p, c, y)
    else:
        for j in range(L.N_STATES):
            y[j] = y_start[j]


@njit(cache=True)
def beat_breakpoints(p, c):
    """Sorted times in (0, T] where a step must end: activation kinks and the beat end."""
    period = p[L.HEART_PERIOD]
    delay = p[L.ATRIAL_DELAY]
    raw = np.array([c[L.T1], c[L.T2], delay % period, (delay + c[L.TA]) % period, period])
    raw.sort()
    out = np.empty(raw.shape[0])
    n = 0
    for x in raw:
        if x > 0.0 and (n == 0 or x > out[n - 1] + 1e-12 * period):
            out[n] = x
            n += 1
    return out[:n]


@hot_kernel
def record_beat_start(y, history, n_history):
    """Keep the circulation states at the last history.shape[0] beat starts; returns how many
    are kept."""
    n_rows = history.shape[0]
    if n_history == n_rows:
        for r in range(n_rows - 1):
            for j in range(L.N_CIRCULATION_STATES):
                history[r, j] = history[r + 1, j]
        n_history = n_rows - 1
    for j in range(L.N_CIRCULATION_STATES):
        history[n_history, j] = y[j]
    return n_history + 1


@hot_kernel
def solve_small(gram, rhs, n):
    """Solve gram[:n, :n] x = rhs[:n] in place (Gaussian elimination with partial pivoting,
    n <= EXTRAPOLATION_MODES); returns False when the matrix is singular to working precision."""
    for col in range(n):
        pivot = col
        for r in range(col + 1, n):
            if abs(gram[r, col]) > abs(gram[pivot, col]):
                pivot = r
        if not abs(gram[pivot, col]) > 1e-14 * abs(gram[0, 0]):
            return False
        if pivot != col:
            for j in range(n):
                gram[col, j], gram[pivot, j] = gram[pivot, j], gram[col, j]
            rhs[col], rhs[pivot] = rhs[pivot], rhs[col]
        for r in range(col + 1, n):
            f = gram[r, col] / gram[col, col]
            for j in range(col, n):
                gram[r, j] -= f * gram[col, j]
            rhs[r] -= f * rhs[col]
    for col in range(n - 1, -1, -1):
        s = rhs[col]
        for j in range(col + 1, n):
            s -= gram[col, j] * rhs[j]
        rhs[col] = s / gram[col, col]
    return True


@hot_kernel
def extrapolate_to_cycle(history, gram, coefficients, y):
    """Jump the beat-start state to the limit cycle by minimal polynomial extrapolation (MPE;
    Cabay & Jackson 1976, Sidi 2017) over the last m + 2 = history.shape[0] beat starts s_0..s_m+1.

    Near the cycle the beat map is linear, s_k+1 - s* = M (s_k - s*); its slow eigenvalues
    (on the severe M3 nominal patient a complex pair of modulus 0.57, then 0.15) set how many
    beats the start needs. With differences u_j = s_j+1 - s_j, the coefficients c (c_m = 1)
    minimising |sum_j c_j u_j| annihilate the m slowest modes, and s* = sum_j g_j s_j+1 with
    g = c / sum(c). The differences are in the states' own units (mL, mmHg, mL/s), so the
    large venous volumes and pressures that carry the slow modes weigh most. The weights sum
    to one, so the jump keeps the blood volume. The jump is taken only where the fit explains
    the differences (residual below EXTRAPOLATION_MAX_RESIDUAL of |u_m|) and moves the state by
    at most EXTRAPOLATION_MAX_JUMP |u_m|; returns whether it was taken. y's circulation
    states must hold the last start, s_m+1 (they are written in place and restored on a
    refusal)."""
    m = history.shape[0] - 2
    n = L.N_CIRCULATION_STATES
    for i in range(m + 1):
        for j in range(i, m + 1):
            s = 0.0
            for q in range(n):
                s += (history[i + 1, q] - history[i, q]) * (history[j + 1, q] - history[j, q])
            gram[i, j] = s
            gram[j, i] = s
    last = gram[m, m]
    if not last > 0.0:
        return False
    for i in range(m):
        coefficients[i] = -gram[i, m]
    if not solve_small(gram, coefficients, m):
        return False
    coefficients[m] = 1.0
    total = 0.0
    for i in range(m + 1):
        total += coefficients[i]
    if not abs(total) > 1e-12:
        return False
    # the fit's residual |sum_j c_j u_j|^2 and the jump from the last start, both against |u_m|
    residual = 0.0
    jump = 0.0
    for q in range(n):
        r = 0.0
        target = 0.0
        for i in range(m + 1):
            r += coefficients[i] * (history[i + 1, q] - history[i, q])
            target += coefficients[i] * history[i + 1, q]
        residual += r * r
        y[q] = target / total
        d = y[q] - history[m + 1, q]
        jump += d * d
    if not (residual <= EXTRAPOLATION_MAX_RESIDUAL ** 2 * last
            and jump <= EXTRAPOLATION_MAX_JUMP ** 2 * last):
        for q in range(n):
            y[q] = history[m + 1, q]  # the last start, which y held
        return False
    return True


@hot_kernel
def record_point(t, y, held, wave, wave_count):
    row = wave_count[0]
    if row >= wave.shape[0]:
        return
    wave[row, 0] = t
    for j in range(L.N_STATES):
        wave[row, 1 + j] = y[j]
    for v in range(L.N_VALVES):
        wave[row, 1 + L.N_STATES + v] = held[v]
    wave_count[0] = row + 1


@hot_kernel
def integrate_beat(p, c, valve_model, tab_c, tab_a, tab_b, tab_b_error, tab_dense, error_order,
                   rtol, atol, dt_fixed, max_steps_per_beat, n_active, min_step, breakpoints,
                   y, y_new, k, aux_stages, scratch_state, scratch_aux, cache, held, kinds, taus,
                   quad, acc, trail, n_trail, h, tally, record, wave, wave_count):
    """One beat, t from 0 to T: steps, stops, quadratures and extrema into acc; counters into
    tally. Compiled without reference counting, like everything it calls (kernels/jit.py).
    Returns (status, the next step size, the trail length)."""
    n_stages = tab_c.shape[0]
    end = n_stages - 1
    adaptive = error_order > 0
    t = 0.0
    bp_index = 0
    beat_steps = 0
    rejected_last = False
    while bp_index < breakpoints.shape[0]:
        t_break = breakpoints[bp_index]
        remaining = t_break - t
        h_try = h if adaptive else dt_fixed
        lands = False
        if h_try >= remaining * (1.0 - 1e-12):
            h_try = remaining
            lands = True
        rk_step(tab_c, tab_a, t, y, h_try, k, aux_stages, y_new, p, c, held, valve_model,
                cache, n_active)
        tally[C_RHS_EVALUATIONS] += end
        if adaptive:
            e_lv = (aux_stages[end, L.AUX_P_LV] - p[L.LV_P0]) / (y_new[L.V_LV] - p[L.LV_V0])
            e_rv = (aux_stages[end, L.AUX_P_RV] - p[L.RV_P0]) / (y_new[L.V_RV] - p[L.RV_V0])
            err = error_norm(tab_b_error, y, y_new, k, h_try, rtol, atol, n_active,
                             scratch_state, e_lv, aux_stages[end, L.AUX_DP_AO], e_rv,
                             aux_stages[end, L.AUX_DP_PO])
            if not (err <= 1.0) or not all_finite(y_new):
                tally[C_REJECTED] += 1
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

        if valve_model != L.M1:
            tau_first = 2.0
            for v in range(L.N_VALVES):
                kinds[v] = pending_event(v, y_new, aux_stages[end, L.AUX_DP + v], c, held)
                if kinds[v] == NO_EVENT:
                    continue
                if (kinds[v] == IMPACT_OPEN or kinds[v] == IMPACT_CLOSED) and \
                        impact_within_tolerance(v, kinds[v], y_new, c, rtol, atol):
                    taus[v] = 1.0
                else:
                    taus[v] = locate_event(v, kinds[v], t, y, k, h_try, tab_dense, p, c,
                                           scratch_state, scratch_aux)
                tau_first = min(tau_first, taus[v])
            if tau_first < 1.0 - 1e-9:
                # redo the step to end at the first located event
                h_used = tau_first * h_try
                lands = False
                t_new = t + h_used
                if h_used <= min_step:
                    h_used = 0.0
                    t_new = t
                    for j in range(L.N_STATES):
                        y_new[j] = y[j]
                    for j in range(L.N_AUX):
                        aux_stages[end, j] = aux_stages[0, j]
                    for i in range(L.N_QUADRATURES):
                        quad[i] = 0.0
                else:
                    rk_step(tab_c, tab_a, t, y, h_used, k, aux_stages, y_new, p, c, held,
                            valve_model, cache, n_active)
                    tally[C_RHS_EVALUATIONS] += end
                    step_quadratures(tab_b, aux_stages, h_used, quad)
                confirm_events(kinds, taus, tau_first, y_new, aux_stages, end, c, held)
            else:
                step_quadratures(tab_b, aux_stages, h_used, quad)
            if tau_first <= 1.0:
                for v in range(L.N_VALVES):
                    if kinds[v] != NO_EVENT:
                        apply_event(v, kinds[v], y_new, aux_stages[end, L.AUX_DP + v], c,
                                    held)
                        tally[C_EVENTS] += 1
                evaluate_rhs(t_new, y_new, k, aux_stages, end, p, c, held,
                             valve_model, cache)
                tally[C_RHS_EVALUATIONS] += 1
        else:
            step_quadratures(tab_b, aux_stages, h_used, quad)

        beat_integrate(quad, t, h_used, aux_stages[0, L.AUX_DP_AO],
                       aux_stages[end, L.AUX_DP_AO], acc)
        if h_used > 0.0:  # the midpoint of the step, on its continuous extension
            interpolate_components(tab_dense, y, k, h_used, 0.5, PRESSURE_STATES,
                                   scratch_state)
            valve_pressure_differences(t + 0.5 * h_used, scratch_state, p, c, scratch_aux, 0)
            n_trail = observe_tracked(t + 0.5 * h_used, scratch_state, scratch_aux, 0, acc,
                                      trail, n_trail)
        t = t_new
        for j in range(L.N_STATES):
            y[j] = y_new[j]
            k[0, j] = k[end, j]
        for j in range(L.N_AUX):
            aux_stages[0, j] = aux_stages[end, j]
        n_trail = observe_tracked(t, y, aux_stages, 0, acc, trail, n_trail)
        observe_aortic_jet(t, aux_stages, 0, p, c, acc)
        if record:
            record_point(t, y, held, wave, wave_count)
        tally[C_STEPS] += 1
        beat_steps += 1
        if not volumes_nonnegative(y):
            return L.STATUS_NEGATIVE_VOLUME, h, n_trail
        h = h_next
        if lands:
            bp_index += 1
        if beat_steps > max_steps_per_beat:
            return L.STATUS_TOO_MANY_STEPS, h, n_trail
    return L.STATUS_OK, h, n_trail


@njit(cache=True)
def simulate_member(p, valve_model, tab_c, tab_a, tab_b, tab_b_error, tab_dense, error_order,
                    rtol, atol, dt_fixed, n_beats_min, n_beats_max, steady_tol,
                    max_steps_per_beat, y_start, y_end_out, summary_out, previous_out,
                    counters_out, record, wave, wave_count):
    """Simulate one member to the end of its last beat.

    y_start is the state at the start of the first beat; NaN in its first entry means the
    paper's start (initial_state).
    Runs at least n_beats_min and at most n_beats_max beats, stopping early once the largest
    beat-to-beat relative change of the summary is at most steady_tol (steady_tol <= 0: run
    exactly n_beats_max). Fills y_end_out (the state at the end of the last beat run),
    summary_out (last beat), previous_out (the beat before) and counters_out; with record,
    wave holds the last beat's accepted points.
    Returns (status, beats run, last beat-to-beat change)."""
    n_stages = tab_c.shape[0]
    adaptive = error_order > 0
    n_active = L.N_CIRCULATION_STATES if valve_model == L.M1 else L.N_STATES
    period = p[L.HEART_PERIOD]
    min_step = MIN_STEP_FRACTION * period

    c = np.empty(L.N_CONSTANTS)
    member_constants(p, valve_model, c)
    breakpoints = beat_breakpoints(p, c)
    y = np.empty(L.N_STATES)
    y_new = np.empty(L.N_STATES)
    scratch_state = np.empty(L.N_STATES)
    scratch_aux = np.empty((1, L.N_AUX))
    k = np.zeros((n_stages, L.N_STATES))
    aux_stages = np.zeros((n_stages, L.N_AUX))
    cache = np.full((L.N_VALVES, L.N_CACHE), math.nan)
    cache[:, L.CACHE_X] = 0.0
    held = np.zeros(L.N_VALVES, dtype=np.int64)
    kinds = np.zeros(L.N_VALVES, dtype=np.int64)
    taus = np.zeros(L.N_VALVES)
    quad = np.zeros(L.N_QUADRATURES)
    acc = np.empty(N_ACCUMULATORS)
    trail = np.empty((3, TRAIL_COLUMNS))
    current = np.full(N_SUMMARIES, math.nan)
    history = np.empty((EXTRAPOLATION_MODES + 2, L.N_CIRCULATION_STATES))
    gram = np.empty((EXTRAPOLATION_MODES + 1, EXTRAPOLATION_MODES + 1))
    coefficients = np.empty(EXTRAPOLATION_MODES + 1)
    n_history = 0
    for i in range(N_SUMMARIES):
        summary_out[i] = math.nan
        previous_out[i] = math.nan
    for i in range(counters_out.shape[0]):
        counters_out[i] = 0

    if valve_model == L.M1:
        ar_open = p[L.AR_MAX_AO]
    else:
        ar_open = area_ratio(c[L.STOP_OPEN_AO], c[L.AREA_RATIO_NORM])

    start_state(p, c, y_start, y)
    for j in range(L.N_STATES):
        y_new[j] = y[j]  # rk_step leaves the states past n_active as they are
    evaluate_rhs(0.0, y, k, aux_stages, 0, p, c, held, valve_model, cache)
    if valve_model != L.M1:
        initial_holds(y, aux_stages, c, held)
        evaluate_rhs(0.0, y, k, aux_stages, 0, p, c, held, valve_model, cache)
    counters_out[C_RHS_EVALUATIONS] = 2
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
                evaluate_rhs(0.0, y, k, aux_stages, 0, p, c, held, valve_model, cache)
                counters_out[C_RHS_EVALUATIONS] += 1
        beat_reset(acc, ar_open)
        if record:
            wave_count[0] = 0
            record_point(0.0, y, held, wave, wave_count)
        n_trail = observe_tracked(0.0, y, aux_stages, 0, acc, trail, 0)
        observe_aortic_jet(0.0, aux_stages, 0, p, c, acc)
        status, h, n_trail = integrate_beat(
            p, c, valve_model, tab_c, tab_a, tab_b, tab_b_error, tab_dense, error_order, rtol,
            atol, dt_fixed, max_steps_per_beat, n_active, min_step, breakpoints, y, y_new, k,
            aux_stages, scratch_state, scratch_aux, cache, held, kinds, taus, quad, acc, trail,
            n_trail, h, counters_out, record, wave, wave_count)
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
    if status != L.STATUS_OK:
        return status, beats_run, change
    for i in range(N_SUMMARIES):
        summary_out[i] = current[i]
    if steady_tol > 0.0 and not converged:
        return L.STATUS_NOT_CONVERGED, beats_run, change
    return L.STATUS_OK, beats_run, change
