"""The beat summary, accumulated step by step inside the kernel (no solution is kept).

Extrema of pressures, volumes and gradients are taken over the step ends and the midpoints of
the steps' continuous extensions, refined by a parabola around each sampled extremum; the jet
velocity over the step ends. Integrals use the step quadratures of kernels/stepper.py, so
stroke volume and mean gradient are integrated to the method's order. Definitions: MODEL.md,
"What a beat's summary means"; popsim/model/tables.py (SUMMARIES) declares each column.
"""

import math


from popsim.kernels.jit import hot_kernel

from popsim.kernels import layout as L
from popsim.kernels.heart import elastances

N_SUMMARIES = L.N_SUMMARIES  # the slots S_* of kernels/layout.py, from popsim.model.tables

# Simplified Bernoulli: a pressure difference [mmHg] of 4 v^2 for a jet of v [m/s].
BERNOULLI_FACTOR = 4.0

# Accumulator slots beyond the summary slots.
(
    A_FORWARD_DP,        # integral of the forward gradient [mmHg s]
    A_DOPPLER_INTEGRAL,  # integral of 4 e(t)^2 over the forward time, e the Doppler envelope
    A_JET_PHASE,         # JET_CLOSED, JET_SURGE or JET_ESTABLISHED
    A_SURGE_END,         # beat-local time at which the opening surge window ends [s]
    A_LAST_T, A_LAST_V, A_LAST_AR,  # the previous observed point: t, jet velocity, A_r
    A_AREA_RATIO_OPEN,   # the aortic area ratio of a fully open valve
) = range(N_SUMMARIES, N_SUMMARIES + 8)
N_ACCUMULATORS = N_SUMMARIES + 8
# The aortic valve counts as open once its area reaches this fraction of its fully open area.
OPEN_AREA_FRACTION = 0.5
# Phases of the aortic jet within a beat (observe_aortic_jet).
JET_CLOSED, JET_SURGE, JET_ESTABLISHED = 0.0, 1.0, 2.0

_MAXIMA = (L.S_LV_SYSTOLIC_PRESSURE_MMHG, L.S_LV_END_DIASTOLIC_VOLUME_ML,
           L.S_RV_SYSTOLIC_PRESSURE_MMHG, L.S_RV_END_DIASTOLIC_VOLUME_ML,
           L.S_SYSTEMIC_ARTERIAL_SYSTOLIC_MMHG, L.S_PULMONARY_ARTERIAL_SYSTOLIC_MMHG,
           L.S_AO_PEAK_GRADIENT_MMHG, L.S_MI_PEAK_GRADIENT_MMHG, L.S_PO_PEAK_GRADIENT_MMHG,
           L.S_TI_PEAK_GRADIENT_MMHG, L.S_AO_PEAK_VELOCITY_M_S,
           L.S_AO_PEAK_VELOCITY_INSTANTANEOUS_M_S, L.S_AO_PEAK_REYNOLDS, L.S_AO_OPEN_AREA_CM2,
           L.S_AO_PEAK_FLOW_ML_S)
_UNSET = (L.S_AO_OPENING_TIME_S, L.S_AO_SURGE_WINDOW_S, A_SURGE_END, A_LAST_T, A_LAST_V, A_LAST_AR)
_MINIMA = (L.S_LV_DIASTOLIC_PRESSURE_MMHG, L.S_LV_END_SYSTOLIC_VOLUME_ML,
           L.S_RV_DIASTOLIC_PRESSURE_MMHG, L.S_RV_END_SYSTOLIC_VOLUME_ML,
           L.S_SYSTEMIC_ARTERIAL_DIASTOLIC_MMHG, L.S_PULMONARY_ARTERIAL_DIASTOLIC_MMHG)


@hot_kernel
def beat_reset(acc, area_ratio_open):
    for i in range(N_ACCUMULATORS):
        acc[i] = 0.0
    for i in _MAXIMA:
        acc[i] = -math.inf
    for i in _MINIMA:
        acc[i] = math.inf
    for i in _UNSET:
        acc[i] = math.nan
    acc[A_JET_PHASE] = JET_CLOSED
    acc[A_AREA_RATIO_OPEN] = area_ratio_open


# Extrema tracked with peak refinement: (summary slot of the maximum, of the minimum), -1: none.
N_TRACKED = 10
_TRACKED_MAX = (L.S_LV_SYSTOLIC_PRESSURE_MMHG, L.S_LV_END_DIASTOLIC_VOLUME_ML,
                L.S_RV_SYSTOLIC_PRESSURE_MMHG, L.S_RV_END_DIASTOLIC_VOLUME_ML,
                L.S_SYSTEMIC_ARTERIAL_SYSTOLIC_MMHG, L.S_PULMONARY_ARTERIAL_SYSTOLIC_MMHG,
                L.S_AO_PEAK_GRADIENT_MMHG, L.S_MI_PEAK_GRADIENT_MMHG, L.S_PO_PEAK_GRADIENT_MMHG,
                L.S_TI_PEAK_GRADIENT_MMHG)
_TRACKED_MIN = (L.S_LV_DIASTOLIC_PRESSURE_MMHG, L.S_LV_END_SYSTOLIC_VOLUME_ML,
                L.S_RV_DIASTOLIC_PRESSURE_MMHG, L.S_RV_END_SYSTOLIC_VOLUME_ML,
                L.S_SYSTEMIC_ARTERIAL_DIASTOLIC_MMHG, L.S_PULMONARY_ARTERIAL_DIASTOLIC_MMHG, -1,
                -1, -1, -1)
# trail: the last three accepted points, rows oldest first; column 0 time, then the quantities.
TRAIL_COLUMNS = 1 + N_TRACKED


@hot_kernel
def parabola_vertex(t0, v0, t1, v1, t2, v2):
    """Value at the vertex of the parabola through three points around a sampled extremum at
    (t1, v1), or v1 when the vertex is not between t0 and t2. The correction is capped at the
    rise seen between the samples, so a kink (a leaflet landing) cannot overshoot."""
    d0 = t0 - t1
    d2 = t2 - t1
    if d0 >= 0.0 or d2 <= 0.0:
        return v1
    s0 = (v0 - v1) / d0
    s2 = (v2 - v1) / d2
    a = (s0 - s2) / (d0 - d2)
    if a == 0.0:
        return v1
    b = s0 - a * d0
    vertex = -b / (2.0 * a)
    if not (d0 < vertex < d2):
        return v1
    refined = v1 - b * b / (4.0 * a)
    cap = max(abs(v1 - v0), abs(v1 - v2))
    return min(max(refined, v1 - cap), v1 + cap)


@hot_kernel
def tracked_values(y, aux, row, out, col):
    out[col + 0] = aux[row, L.AUX_P_LV]
    out[col + 1] = y[L.V_LV]
    out[col + 2] = aux[row, L.AUX_P_RV]
    out[col + 3] = y[L.V_RV]
    out[col + 4] = y[L.P_SAT]
    out[col + 5] = y[L.P_PAT]
    out[col + 6] = aux[row, L.AUX_DP_AO]
    out[col + 7] = aux[row, L.AUX_DP_MI]
    out[col + 8] = aux[row, L.AUX_DP_PO]
    out[col + 9] = aux[row, L.AUX_DP_TI]


@hot_kernel
def observe_tracked(t, y, aux, row, acc, trail, n_trail):
    """Fold a point's pressures, volumes and gradients (aux[row] needs the pressures only) into
    the beat's extrema. Where the middle one of the last three points is a local extremum it is
    refined by the parabola through the three. Returns the new trail length."""
    if n_trail == 3:
        for r in range(2):
            for j in range(TRAIL_COLUMNS):
                trail[r, j] = trail[r + 1, j]
        n_trail = 2
    trail[n_trail, 0] = t
    tracked_values(y, aux, row, trail[n_trail], 1)
    n_trail += 1
    for q in range(N_TRACKED):
        value = trail[n_trail - 1, 1 + q]
        i_max = _TRACKED_MAX[q]
        i_min = _TRACKED_MIN[q]
        acc[i_max] = max(acc[i_max], value)
        if i_min >= 0:
            acc[i_min] = min(acc[i_min], value)
        if n_trail < 3:
            continue
        v0 = trail[0, 1 + q]
        v1 = trail[1, 1 + q]
        if (v1 >= v0 and v1 > value) or (v1 <= v0 and v1 < value):
            refined = parabola_vertex(trail[0, 0], v0, trail[1, 0], v1, trail[2, 0], value)
            acc[i_max] = max(acc[i_max], refined)
            if i_min >= 0:
                acc[i_min] = min(acc[i_min], refined)
    return n_trail


@hot_kernel
def opening_surge_period(e_lv, c_sinus, l_sinus, c_arteries):
    """2 pi sqrt(L_AS C) [s], the period of the ringing that the opening of the aortic valve
    sets off: the sinus inertance L_AS [mmHg s^2/mL] between the ventricle with the sinus
    (1/e_LV + C_AS, in parallel through the open valve) and the systemic arteries (C_SAT), the
    two compliances [mL/mmHg] in series. docs/clinical_measures.md derives it and shows the
    surge it bounds."""
    c_proximal = 1.0 / e_lv + c_sinus
    c_series = c_proximal * c_arteries / (c_proximal + c_arteries)
    return 2.0 * math.pi * math.sqrt(l_sinus * c_series)


@hot_kernel
def jet_velocity(q, area_ratio_, area_base):
    """Vena-contracta velocity Q / (A_base A_r) [m/s] while the flow is forward, else 0."""
    if q > 0.0 and area_ratio_ > 0.0:
        return q * 1e-6 / (area_base * area_ratio_)
    return 0.0


@hot_kernel
def observe_aortic_jet(t, aux, row, p, const, acc):
    """Fold a point's aortic opening, jet velocity and Reynolds number into the beat.

    The Doppler reading (ao_peak_velocity_m_s) starts one opening-surge period after the valve
    opens. The valve opens when, with forward flow, its area first reaches OPEN_AREA_FRACTION
    of its fully open area (placed between the points by linear interpolation of the area);
    the period is computed from the ventricle's elastance at that instant
    (opening_surge_period), and the jet counts from the end of that window on. Over the
    window the Doppler envelope is the straight line from 0 at opening to the velocity at the
    window's end, whose square integrates to 4 v_end^2 (window) / 3 in the mean gradient. The
    raw maximum of Q / (A_base A_r) over all forward flow is kept apart."""
    ar = aux[row, L.AUX_AR_AO]
    q_ao = aux[row, L.AUX_Q_AO]
    acc[L.S_AO_OPEN_AREA_CM2] = max(acc[L.S_AO_OPEN_AREA_CM2], ar * const[L.AREA_BASE_AO] * 1e4)
    acc[L.S_AO_PEAK_FLOW_ML_S] = max(acc[L.S_AO_PEAK_FLOW_ML_S], q_ao)
    velocity = jet_velocity(q_ao, ar, const[L.AREA_BASE_AO])
    if q_ao > 0.0:
        acc[L.S_AO_PEAK_VELOCITY_INSTANTANEOUS_M_S] = max(
            acc[L.S_AO_PEAK_VELOCITY_INSTANTANEOUS_M_S], velocity)
        re = aux[row, L.AUX_RE_AO]
        if math.isfinite(re):
            acc[L.S_AO_PEAK_REYNOLDS] = max(acc[L.S_AO_PEAK_REYNOLDS], re)
    last_t = acc[A_LAST_T]
    threshold = OPEN_AREA_FRACTION * acc[A_AREA_RATIO_OPEN]
    if acc[A_JET_PHASE] == JET_CLOSED and q_ao > 0.0 and ar >= threshold:
        t_open = t
        last_ar = acc[A_LAST_AR]
        if t > last_t and last_ar < threshold:  # both NaN at the beat's first point
            t_open = last_t + (t - last_t) * (threshold - last_ar) / (ar - last_ar)
        e_lv = elastances(t_open, p, const)[1]
        window = opening_surge_period(e_lv, p[L.C_AS], p[L.L_AS], p[L.C_SAT])
        acc[L.S_AO_OPENING_TIME_S] = t_open
        acc[L.S_AO_SURGE_WINDOW_S] = window
        acc[A_SURGE_END] = t_open + window
        acc[A_JET_PHASE] = JET_SURGE
    if acc[A_JET_PHASE] == JET_SURGE and t >= acc[A_SURGE_END]:
        v_end = velocity
        if t > last_t and last_t < acc[A_SURGE_END]:
            share = (acc[A_SURGE_END] - last_t) / (t - last_t)
            v_end = acc[A_LAST_V] + share * (velocity - acc[A_LAST_V])
        acc[A_DOPPLER_INTEGRAL] += BERNOULLI_FACTOR * v_end * v_end \
            * acc[L.S_AO_SURGE_WINDOW_S] / 3.0
        acc[L.S_AO_PEAK_VELOCITY_M_S] = max(acc[L.S_AO_PEAK_VELOCITY_M_S], v_end)
        acc[A_JET_PHASE] = JET_ESTABLISHED
    if acc[A_JET_PHASE] == JET_ESTABLISHED and q_ao > 0.0:
        acc[L.S_AO_PEAK_VELOCITY_M_S] = max(acc[L.S_AO_PEAK_VELOCITY_M_S], velocity)
    acc[A_LAST_T] = t
    acc[A_LAST_V] = velocity
    acc[A_LAST_AR] = ar


@hot_kernel
def forward_fraction(dp_start, dp_end):
    """Fraction of a step with forward aortic flow (dP_AO > 0), from the gradient at its ends,
    the crossing placed by linear interpolation. (A Runge-Kutta quadrature of the indicator
    would be wrong by up to the sum of |b_i| steps: Tsit5's weights reach -3.3.)"""
    if dp_start > 0.0 and dp_end > 0.0:
        return 1.0
    if dp_start <= 0.0 and dp_end <= 0.0:
        return 0.0
    if dp_start > 0.0:
        return dp_start / (dp_start - dp_end)
    return dp_end / (dp_end - dp_start)


@hot_kernel
def beat_integrate(quadratures, t, h, dp_start, dp_end, acc):
    """Add one accepted step's integrals (kernels/stepper.step_quadratures) and its forward
    time; the step runs from t to t + h. The squared jet velocity counts from the end of the
    opening-surge window on (observe_aortic_jet), the share of the step past it where the
    window ends inside the step."""
    acc[L.S_STROKE_VOLUME_ML] += quadratures[L.AUX_Q_AO]
    acc[L.S_MI_NET_VOLUME_ML] += quadratures[L.AUX_Q_MI]
    acc[L.S_PO_NET_VOLUME_ML] += quadratures[L.AUX_Q_PO]
    acc[L.S_TI_NET_VOLUME_ML] += quadratures[L.AUX_Q_TI]
    acc[L.S_AO_FORWARD_TIME_S] += h * forward_fraction(dp_start, dp_end)
    acc[A_FORWARD_DP] += quadratures[L.AUX_FORWARD_DP_AO]
    acc[L.S_AO_FORWARD_VOLUME_ML] += quadratures[L.AUX_FORWARD_Q_AO]
    v2 = quadratures[L.AUX_FORWARD_V2_AO]
    if acc[A_JET_PHASE] == JET_ESTABLISHED:
        acc[A_DOPPLER_INTEGRAL] += BERNOULLI_FACTOR * v2
    elif acc[A_JET_PHASE] == JET_SURGE and t + h > acc[A_SURGE_END] and h > 0.0:
        share = min((t + h - acc[A_SURGE_END]) / h, 1.0)
        acc[A_DOPPLER_INTEGRAL] += BERNOULLI_FACTOR * v2 * share


@hot_kernel
def beat_finalize(acc, period, out):
    """The beat's summary vector (length N_SUMMARIES) from its accumulator."""
    for i in range(N_SUMMARIES):
        out[i] = acc[i]
    out[L.S_CARDIAC_OUTPUT_L_MIN] = acc[L.S_STROKE_VOLUME_ML] * 60.0 / period / 1000.0
    if acc[L.S_AO_FORWARD_TIME_S] > 0.0:
        out[L.S_AO_MEAN_GRADIENT_MMHG] = acc[A_FORWARD_DP] / acc[L.S_AO_FORWARD_TIME_S]
    else:
        out[L.S_AO_MEAN_GRADIENT_MMHG] = math.nan
    if acc[A_JET_PHASE] == JET_ESTABLISHED and acc[L.S_AO_FORWARD_TIME_S] > 0.0:
        out[L.S_DOPPLER_MEAN_GRADIENT_MMHG] = acc[A_DOPPLER_INTEGRAL] / acc[L.S_AO_FORWARD_TIME_S]
    else:  # no flow established in the beat: no Doppler reading
        out[L.S_DOPPLER_MEAN_GRADIENT_MMHG] = math.nan
        out[L.S_AO_PEAK_VELOCITY_M_S] = math.nan
    for i in (L.S_AO_PEAK_VELOCITY_M_S, L.S_AO_PEAK_VELOCITY_INSTANTANEOUS_M_S,
              L.S_AO_PEAK_REYNOLDS):
        if out[i] == -math.inf:
            out[i] = math.nan


@hot_kernel
def relative_change(current, previous):
    """Largest relative change between two beat summaries (entries that are NaN in both are
    skipped)."""
    worst = 0.0
    for i in range(current.shape[0]):
        a = current[i]
        b = previous[i]
        if math.isnan(a) and math.isnan(b):
            continue
        scale = max(abs(a), abs(b))
        if scale == 0.0:
            continue
        change = abs(a - b) / scale
        if not (change <= worst):  # also catches NaN on one side
            worst = change if math.isfinite(change) else math.inf
    return worst
