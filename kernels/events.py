"""Leaflet stops as events (MODEL.md, Stops and Numerics).

A free leaflet that crosses a stop lands on it: the crossing is located on the step's continuous
extension, the step is redone to end there, theta is projected onto the stop and omega set to 0.
It is then held (d theta = d omega = 0) while the pressure pushes it into the stop, and freed at
the located time where dP reverses (with a hysteresis of RELEASE_HYSTERESIS mmHg).

An impact whose overshoot at the end of an accepted step is within that step's error tolerance
is projected at the step end instead of located: the projection then moves theta less than the
error the step was allowed, and the flow laws, evaluated at theta clipped to the stops, do not
see the overshoot at all. This makes the many short excursions of a leaflet that flutters at its
stop while dP hovers around zero (the pulmonary valve during ejection) cost nothing extra.
"""


from popsim.kernels.jit import hot_kernel, hot_part

from popsim.kernels import layout as L
from popsim.kernels.rhs import valve_pressure_differences
from popsim.kernels.stepper import (
    evaluate_rhs, interpolate_component, interpolate_state, rk_step, step_quadratures,
)

RELEASE_HYSTERESIS = 1e-7  # mmHg

NO_EVENT, IMPACT_OPEN, IMPACT_CLOSED, RELEASE_OPEN, RELEASE_CLOSED = range(5)
LOCATION_TOLERANCE = 1e-10  # s: width of the bracket a located event time is known within
MAX_LOCATION_ITERATIONS = 60


@hot_kernel
def pending_event(valve, y_end, dp_end, const, held):
    """Which event (if any) valve ``valve`` has undergone by the end of an accepted step."""
    i = L.THETA_AO + 2 * valve
    if held[valve] == L.FREE:
        if y_end[i] > const[L.STOP_OPEN_AO + valve]:
            return IMPACT_OPEN
        if y_end[i] < const[L.STOP_CLOSED_AO + valve]:
            return IMPACT_CLOSED
        return NO_EVENT
    if held[valve] == L.HELD_OPEN and dp_end < -RELEASE_HYSTERESIS:
        return RELEASE_OPEN
    if held[valve] == L.HELD_CLOSED and dp_end > RELEASE_HYSTERESIS:
        return RELEASE_CLOSED
    return NO_EVENT


@hot_kernel
def impact_within_tolerance(valve, kind, y_end, const, rtol, atol):
    """True when a leaflet's overshoot past its stop is no larger than the step's tolerance."""
    theta = y_end[L.THETA_AO + 2 * valve]
    if kind == IMPACT_OPEN:
        stop = const[L.STOP_OPEN_AO + valve]
    else:
        stop = const[L.STOP_CLOSED_AO + valve]
    return abs(theta - stop) <= atol + rtol * abs(stop)


@hot_kernel
def event_function(valve, kind, tau, t, y, k, h, tab_dense, p, const, scratch_state, scratch_aux):
    """g(tau) along the step, negative before the event and positive after it."""
    if kind == IMPACT_OPEN:
        theta = interpolate_component(tab_dense, y, k, h, tau, L.THETA_AO + 2 * valve)
        return theta - const[L.STOP_OPEN_AO + valve]
    if kind == IMPACT_CLOSED:
        theta = interpolate_component(tab_dense, y, k, h, tau, L.THETA_AO + 2 * valve)
        return const[L.STOP_CLOSED_AO + valve] - theta
    interpolate_state(tab_dense, y, k, h, tau, scratch_state)
    valve_pressure_differences(t + tau * h, scratch_state, p, const, scratch_aux, 0)
    dp = scratch_aux[0, L.AUX_DP + valve]
    if kind == RELEASE_OPEN:
        return -dp - RELEASE_HYSTERESIS
    return dp - RELEASE_HYSTERESIS


@hot_kernel
def locate_event(valve, kind, t, y, k, h, tab_dense, p, const, scratch_state, scratch_aux):
    """Fraction tau in (0, 1] of the step at which g crosses zero (Illinois method); returns the
    end of the final bracket on the after-event side."""
    lo, hi = 0.0, 1.0
    g_lo = event_function(valve, kind, lo, t, y, k, h, tab_dense, p, const, scratch_state,
                          scratch_aux)
    g_hi = event_function(valve, kind, hi, t, y, k, h, tab_dense, p, const, scratch_state,
                          scratch_aux)
    if g_lo > 0.0:  # already past at the start (can only be round-off): the event is now
        return 0.0
    if g_hi <= 0.0:  # the interpolant disagrees with the step's end: take the end
        return 1.0
    side = 0
    for _ in range(MAX_LOCATION_ITERATIONS):
        if (hi - lo) * h <= LOCATION_TOLERANCE:
            break
        tau = (lo * g_hi - hi * g_lo) / (g_hi - g_lo)
        if not (lo < tau < hi):
            tau = 0.5 * (lo + hi)
        g = event_function(valve, kind, tau, t, y, k, h, tab_dense, p, const, scratch_state,
                           scratch_aux)
        if g > 0.0:
            hi, g_hi = tau, g
            if side == 1:
                g_lo *= 0.5
            side = 1
        else:
            lo, g_lo = tau, g
            if side == -1:
                g_hi *= 0.5
            side = -1
    return hi


@hot_kernel
def confirm_events(kinds, taus, tau_first, y_end, aux, row, const, held):
    """After a step was redone to end at the first located event: that event (or those located
    at the same time) is applied there; every later one is re-checked at the new end. The redone
    step and the continuous extension that located the event differ by their errors, so at the
    new end a located release can find dP a hair short of reversed; it is applied regardless
    (re-checking it would let the two chase each other into ever shorter steps), and a leaflet
    freed a hair early is pushed straight back and lands again at no cost."""
    for v in range(L.N_VALVES):
        if kinds[v] != NO_EVENT and taus[v] > tau_first:
            kinds[v] = pending_event(v, y_end, aux[row, L.AUX_DP + v], const, held)


@hot_kernel
def apply_event(valve, kind, y, dp, const, held):
    """Free a leaflet from its stop, or land it: theta projected onto the stop hit, omega = 0,
    held while dP pushes it into the stop."""
    if kind == RELEASE_OPEN or kind == RELEASE_CLOSED:
        held[valve] = L.FREE
        return
    i = L.THETA_AO + 2 * valve
    if kind == IMPACT_OPEN:
        y[i] = const[L.STOP_OPEN_AO + valve]
    else:
        y[i] = const[L.STOP_CLOSED_AO + valve]
    y[i + 1] = 0.0
    held[valve] = L.FREE
    if kind == IMPACT_OPEN and dp >= -RELEASE_HYSTERESIS:
        held[valve] = L.HELD_OPEN
    elif kind == IMPACT_CLOSED and dp <= RELEASE_HYSTERESIS:
        held[valve] = L.HELD_CLOSED


@hot_kernel
def initial_holds(y, aux, const, held):
    """Hold the leaflets that start on a stop with dP pushing them into it."""
    for v in range(L.N_VALVES):
        i = L.THETA_AO + 2 * v
        held[v] = L.FREE
        dp = aux[0, L.AUX_DP + v]
        if y[i] >= const[L.STOP_OPEN_AO + v] and dp >= -RELEASE_HYSTERESIS:
            y[i] = const[L.STOP_OPEN_AO + v]
            y[i + 1] = 0.0
            held[v] = L.HELD_OPEN
        elif y[i] <= const[L.STOP_CLOSED_AO + v] and dp <= RELEASE_HYSTERESIS:
            y[i] = const[L.STOP_CLOSED_AO + v]
            y[i + 1] = 0.0
            held[v] = L.HELD_CLOSED


@hot_part
def handle_stops(tab_c, tab_a, tab_b, tab_dense, t, y, y_new, k, aux_stages, h_try, h_used,
                 t_new, lands, p, const, held, valve_model, cache, n_active, kinds, taus, quad,
                 rtol, atol, min_step, scratch_state, scratch_aux, tally):
    """After an accepted step of size h_try from (t, y) to y_new: locate the stop impacts and
    releases it crossed, redo the step to end at the first of them, project and hold (or free)
    the leaflets there, and integrate the step's quadratures into quad. Returns the step as
    taken: (its size, its end time, whether it lands on the breakpoint)."""
    end = tab_c.shape[0] - 1
    tau_first = 2.0
    for v in range(L.N_VALVES):
        kinds[v] = pending_event(v, y_new, aux_stages[end, L.AUX_DP + v], const, held)
        if kinds[v] == NO_EVENT:
            continue
        if (kinds[v] == IMPACT_OPEN or kinds[v] == IMPACT_CLOSED) and \
                impact_within_tolerance(v, kinds[v], y_new, const, rtol, atol):
            taus[v] = 1.0
        else:
            taus[v] = locate_event(v, kinds[v], t, y, k, h_try, tab_dense, p, const,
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
            rk_step(tab_c, tab_a, t, y, h_used, k, aux_stages, y_new, p, const, held,
                    valve_model, cache, n_active)
            tally[L.C_RHS_EVALUATIONS] += end
            step_quadratures(tab_b, aux_stages, h_used, quad)
        confirm_events(kinds, taus, tau_first, y_new, aux_stages, end, const, held)
    else:
        step_quadratures(tab_b, aux_stages, h_used, quad)
    if tau_first <= 1.0:
        for v in range(L.N_VALVES):
            if kinds[v] != NO_EVENT:
                apply_event(v, kinds[v], y_new, aux_stages[end, L.AUX_DP + v], const,
                            held)
                tally[L.C_EVENTS] += 1
        evaluate_rhs(t_new, y_new, k, aux_stages, end, p, const, held,
                     valve_model, cache)
        tally[L.C_RHS_EVALUATIONS] += 1
    return h_used, t_new, lands
