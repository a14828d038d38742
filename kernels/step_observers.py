"""Observers of the accepted steps: the beat summary's integrals and extrema
(kernels/summary.py) and the waveform recorder, called once per step by the beat loop."""

from popsim.kernels import layout as L
from popsim.kernels.jit import hot_kernel, hot_part
from popsim.kernels.rhs import valve_pressure_differences
from popsim.kernels.stepper import interpolate_components
from popsim.kernels.summary import beat_integrate, observe_aortic_jet, observe_tracked

# the states that the chamber pressures, gradients and tracked extrema depend on
PRESSURE_STATES = (L.V_LA, L.V_LV, L.V_RA, L.V_RV, L.P_AS, L.P_SAT, L.P_PS, L.P_PAT)


@hot_part
def observe_step(tab_dense, t, h_used, y, k, aux_stages, end, p, const, quad, acc, trail, n_trail,
                 scratch_state, scratch_aux):
    """The step from (t, y) of size h_used, before the state moves on: its quadratures into
    the beat's integrals, and its midpoint, on the continuous extension, into the tracked
    extrema. Returns the trail length."""
    beat_integrate(quad, t, h_used, aux_stages[0, L.AUX_DP_AO], aux_stages[end, L.AUX_DP_AO],
                   acc)
    if h_used > 0.0:
        interpolate_components(tab_dense, y, k, h_used, 0.5, PRESSURE_STATES, scratch_state)
        valve_pressure_differences(t + 0.5 * h_used, scratch_state, p, const, scratch_aux, 0)
        n_trail = observe_tracked(t + 0.5 * h_used, scratch_state, scratch_aux, 0, acc, trail,
                                  n_trail)
    return n_trail


@hot_part
def observe_point(t, y, held, aux_stages, p, const, acc, trail, n_trail, record, wave, wave_count):
    """The accepted point (t, y), its outputs in aux_stages[0]: tracked extrema, the aortic jet
    and, when recording, the waveform row. Returns the trail length."""
    n_trail = observe_tracked(t, y, aux_stages, 0, acc, trail, n_trail)
    observe_aortic_jet(t, aux_stages, 0, p, const, acc)
    if record:
        record_point(t, y, held, wave, wave_count)
    return n_trail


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
