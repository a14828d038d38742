"""Clinical measures: the Doppler reading of the jet past the opening surge, the Doppler mean
gradient, body size and indexed measures, flow-gradient classes (docs/clinical_measures.md)."""

import math

import numpy as np
import pandas as pd
import pytest

from popsim.kernels import layout as L
from popsim.kernels.constants import member_constants_py
from popsim.kernels.layout import (
    S_AO_FORWARD_TIME_S, S_AO_OPENING_TIME_S, S_AO_PEAK_VELOCITY_INSTANTANEOUS_M_S,
    S_AO_PEAK_VELOCITY_M_S, S_AO_SURGE_WINDOW_S, S_DOPPLER_MEAN_GRADIENT_MMHG,
)
from popsim.kernels.summary import (
    N_ACCUMULATORS, N_SUMMARIES, beat_finalize, beat_integrate, beat_reset, observe_aortic_jet,
    opening_surge_period,
)
from popsim import simulate
from popsim.model.body import body_surface_area, complete_body
from popsim.cohorts.spec import NOMINAL_SPEC, load_spec
from popsim.virtual_cohort.request import CohortRequest
from popsim.patient.echo import FLOW_GRADIENT_CLASSES, flow_gradient_class
from popsim.model.parameters import PARAMETER_INDEX, default_vector
from popsim.virtual_cohort.run import run_to_parquet

# ------------------------------------------------------------------ the rule on synthetic traces

PARAMS = default_vector()
CONSTANTS = member_constants_py(PARAMS, L.M1)
A_BASE = CONSTANTS[L.AREA_BASE_AO]
DT = 2e-5
# Flow starts midway between two samples, where the kernel places the opening (the area ratio
# jumps from 0 to 1 between them, and the crossing of half open is interpolated).
T_FIRST_FLOW = 0.1 + DT / 2


def surge_window_at(t):
    """The window by its definition, from the activation law written out here."""
    p = lambda name: PARAMS[PARAMETER_INDEX[name]]  # noqa: E731
    t1 = p("t1_fraction") * p("heart_period")
    e_lv = p("lv_ed") + 0.5 * (p("lv_es") - p("lv_ed")) * (1 - math.cos(math.pi * t / t1))
    c_proximal = 1 / e_lv + p("c_as")
    c_series = c_proximal * p("c_sat") / (c_proximal + p("c_sat"))
    return 2 * math.pi * math.sqrt(p("l_as") * c_series)


def read_trace(velocity):
    """Run a velocity trace v(t) [m/s] (forward from T_FIRST_FLOW on, an open valve of area
    ratio 1) through the kernel's observers; returns the summary vector and the sample times."""
    t = np.arange(25000) * DT
    v = np.where(t > T_FIRST_FLOW, velocity(t), 0.0)
    v = np.clip(v, 0.0, None)
    aux = np.zeros((len(t), L.N_AUX))
    aux[:, L.AUX_Q_AO] = v * A_BASE * 1e6
    aux[:, L.AUX_AR_AO] = np.where(v > 0, 1.0, 0.0)
    aux[:, L.AUX_DP_AO] = np.where(v > 0, 1.0, -1.0)
    aux[:, L.AUX_RE_AO] = np.nan
    acc = np.zeros(N_ACCUMULATORS)
    beat_reset(acc, 1.0)
    quad = np.zeros(L.N_QUADRATURES)
    observe_aortic_jet(t[0], aux, 0, PARAMS, CONSTANTS, acc)
    for i in range(1, len(t)):
        h = t[i] - t[i - 1]
        quad[L.AUX_FORWARD_V2_AO] = 0.5 * h * (v[i - 1] ** 2 + v[i] ** 2)
        beat_integrate(quad, t[i - 1], h, aux[i - 1, L.AUX_DP_AO], aux[i, L.AUX_DP_AO], acc)
        observe_aortic_jet(t[i], aux, i, PARAMS, CONSTANTS, acc)
    out = np.empty(N_SUMMARIES)
    beat_finalize(acc, 1.0, out)
    return out, t, v


def envelope(peak, t_peak, ejection):
    """A smooth ejection: 0 at T_FIRST_FLOW, rising as sin^2 to ``peak`` at t_peak, falling as
    cos^2 to 0 at T_FIRST_FLOW + ejection."""
    end = T_FIRST_FLOW + ejection

    def e(t):
        rise = np.sin(0.5 * np.pi * (t - T_FIRST_FLOW) / (t_peak - T_FIRST_FLOW)) ** 2
        fall = np.cos(0.5 * np.pi * (t - t_peak) / (end - t_peak)) ** 2
        shape = np.where(t <= t_peak, rise, np.where(t <= end, fall, 0.0))
        return peak * np.where(t >= T_FIRST_FLOW, shape, 0.0)
    return e


def surge(amplitude, period):
    """One period of ringing, starting at opening and gone after it."""
    def s(t):
        x = (t - T_FIRST_FLOW) / period
        return np.where((x >= 0) & (x < 1), amplitude * np.sin(2 * np.pi * x) ** 2 *
                        np.exp(-3 * x), 0.0)
    return s


def test_opening_surge_period_is_the_lc_period_of_the_open_valve():
    e_lv, c_as, l_as, c_sat = 0.58, 0.08, 6.2e-5, 1.6
    c = 1 / (1 / (1 / e_lv + c_as) + 1 / c_sat)
    assert opening_surge_period(e_lv, c_as, l_as, c_sat) == pytest.approx(
        2 * math.pi * math.sqrt(l_as * c), rel=1e-14)
    # a stiffer ventricle or stiffer arteries ring faster
    assert opening_surge_period(2.0, c_as, l_as, c_sat) < opening_surge_period(e_lv, c_as, l_as,
                                                                                c_sat)


def test_a_surge_before_the_peak_is_excluded_and_the_envelope_peak_read():
    t_open = T_FIRST_FLOW
    window = surge_window_at(t_open)
    e = envelope(1.3, T_FIRST_FLOW + 0.06, 0.25)  # the peak 1.3 window lengths after opening
    out, _, v = read_trace(lambda t: e(t) + surge(6.0, window)(t))
    assert out[S_AO_OPENING_TIME_S] == pytest.approx(t_open, abs=1e-12)
    assert out[S_AO_SURGE_WINDOW_S] == pytest.approx(window, rel=1e-12)
    assert out[S_AO_PEAK_VELOCITY_INSTANTANEOUS_M_S] == pytest.approx(v.max()) and v.max() > 2.5
    assert out[S_AO_PEAK_VELOCITY_M_S] == pytest.approx(1.3, rel=1e-4)


def test_without_a_surge_the_reading_is_the_raw_maximum():
    e = envelope(4.5, T_FIRST_FLOW + 0.1, 0.3)
    out, _, v = read_trace(e)
    assert out[S_AO_PEAK_VELOCITY_M_S] == out[S_AO_PEAK_VELOCITY_INSTANTANEOUS_M_S] == \
        pytest.approx(v.max())


def test_where_surge_and_peak_merge_the_reading_is_the_envelope_at_the_window_end():
    # the envelope peaks inside the window: the reading is the established velocity one window
    # after opening, continuous in the surge's size (no jump as the surge vanishes)
    t_open = T_FIRST_FLOW
    window = surge_window_at(t_open)
    e = envelope(2.0, T_FIRST_FLOW + 0.7 * window, 0.2)
    at_end = float(e(np.array([t_open + window]))[0])
    readings = [read_trace(lambda t, a=a: e(t) + surge(a, window)(t))[0][S_AO_PEAK_VELOCITY_M_S]
                for a in (2.0, 0.5, 0.05, 0.0)]
    for reading in readings:
        assert reading == pytest.approx(at_end, rel=2e-3)
    assert at_end < 2.0  # what the rule gives up where the two merge


def test_doppler_mean_gradient_traces_a_line_across_the_window():
    t_open = T_FIRST_FLOW
    window = surge_window_at(t_open)
    e = envelope(1.5, T_FIRST_FLOW + 0.08, 0.25)
    out, t, v = read_trace(lambda t: e(t) + surge(2.0, window)(t))
    established = t >= t_open + window
    v_end = float(e(np.array([t_open + window]))[0])
    tail = np.trapezoid(4 * v[established] ** 2, t[established])
    forward_time = out[S_AO_FORWARD_TIME_S]
    assert forward_time == pytest.approx(0.25, abs=DT)
    expected = (4 * v_end ** 2 * window / 3 + tail) / forward_time
    assert out[S_DOPPLER_MEAN_GRADIENT_MMHG] == pytest.approx(expected, rel=3e-3)


# ------------------------------------------------------------------ the goals on the model

@pytest.fixture(scope="module")
def m3_cases():
    return {case: simulate("M3", case, beats=20).summary for case in (1, 4, 5)}


def test_m3_case_1_reads_the_established_jet(m3_cases, paper_tables):
    summary = m3_cases[1]
    assert 1.0 <= summary["ao_peak_velocity_m_s"] <= 1.6
    assert summary["ao_peak_velocity_m_s"] == pytest.approx(
        paper_tables["jet_velocity"]["case1_established_peak_m_s"], rel=0.1)
    assert summary["ao_peak_velocity_instantaneous_m_s"] > 2.5  # the surge, kept apart


def test_severe_cases_read_their_smooth_peak(m3_cases, paper_tables):
    for case in (4, 5):
        summary = m3_cases[case]
        assert summary["ao_peak_velocity_m_s"] > \
            paper_tables["jet_velocity"]["severe_and_very_severe_peak_m_s_above"]
        assert summary["ao_peak_velocity_m_s"] >= 0.95 * \
            summary["ao_peak_velocity_instantaneous_m_s"]


def test_normal_valves_of_a_cohort_read_as_normal(tmp_path):
    out = tmp_path / "none.parquet"  # on the definition docs/clinical_measures.md measured
    run_to_parquet(CohortRequest(n=200, grade="none", spec=load_spec(NOMINAL_SPEC)), out)
    frame = pd.read_parquet(out)
    ok = frame[frame.status == "ok"]
    assert len(ok) >= 195
    velocity = ok.ao_peak_velocity_m_s
    assert velocity.median() < 2.0 and velocity.quantile(0.95) < 2.5
    assert not (ok.grade_by_peak_velocity == "severe").any()
    assert np.allclose(ok.doppler_peak_gradient_mmhg, 4 * velocity ** 2, rtol=1e-12)
    # the raw maximum holds the surge
    assert ok.ao_peak_velocity_instantaneous_m_s.median() > 2 * velocity.median()


# ------------------------------------------------------------------ body size, classes

@pytest.mark.parametrize("height, weight, bsa", [
    (170, 75, 1.882), (185, 90, 2.151),   # admiral (R) unit tests of compute_bsa, Mosteller
    (180, 80, 2.000),                     # sqrt(180 * 80 / 3600) = 2 exactly
])
def test_mosteller_bsa_against_worked_examples(height, weight, bsa):
    assert body_surface_area(height, weight) == pytest.approx(bsa, abs=5e-4)


def test_weight_follows_from_height_and_bmi_and_back():
    from_bmi = complete_body({"height_cm": np.array([160.0]), "bmi_kg_m2": np.array([25.0])}, 1)
    assert from_bmi["weight_kg"][0] == pytest.approx(64.0)
    from_weight = complete_body({"height_cm": np.array([160.0]),
                                 "weight_kg": np.array([64.0])}, 1)
    assert from_weight["bmi_kg_m2"][0] == pytest.approx(25.0)
    assert np.isnan(complete_body({}, 3)["height_cm"]).all()


HIGH, CLASSICAL, PARADOXICAL, NORMAL_FLOW = FLOW_GRADIENT_CLASSES


@pytest.mark.parametrize("area, mg, vmax, ef, svi, expected", [
    (1.0, 40.0, 3.0, 0.6, 40.0, HIGH),          # area exactly 1.0 is severe; MG exactly 40 high
    (0.8, 39.9, 4.0, 0.6, 40.0, HIGH),          # v_max exactly 4.0 is high
    (1.01, 60.0, 5.0, 0.6, 40.0, ""),           # not severe by area: no class
    (0.8, 39.9, 3.99, 0.499, 20.0, CLASSICAL),  # LVEF below 50%
    (0.8, 39.9, 3.99, 0.50, 35.0, PARADOXICAL),  # LVEF exactly 50% preserved, SVi 35 low
    (0.8, 39.9, 3.99, 0.50, 35.01, NORMAL_FLOW),
    (0.8, 30.0, 3.5, 0.6, np.nan, ""),          # no body size: flow unknown
    (0.8, 45.0, 3.5, 0.6, np.nan, HIGH),        # ... not needed for a high gradient
    (np.nan, 45.0, 3.5, 0.6, 40.0, ""),
])
def test_flow_gradient_classes_at_their_thresholds(area, mg, vmax, ef, svi, expected):
    assert flow_gradient_class([area], [mg], [vmax], [ef], [svi])[0] == expected
