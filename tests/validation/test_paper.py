"""The paper's tables, reproduced within 10%, each remaining deviation named.

Reference: tests/data/paper_tables.json (Laubscher, Liebenberg & Herbst 2022). Known deviations
that the equations of MODEL.md do not close (the independent implementation of
tests/data/independent_reference.json shows the same ones, so they are the model's, not
popsim's numerics):
- RV end-systolic volume: 33.0-33.3 mL against the paper's 36.7-37 (about -10%, all models).
- M1 tricuspid peak gradient: 2.56 against 2.2 mmHg (+16%); M1 mitral: 4.52 against 4.2 (+8%).
- M1 pulmonary arterial diastolic pressure: 17.0 against 15.9 mmHg (+7%).
- M3 peak aortic gradient, cases 4 and 5: 105 and 157 against 113.1 and 170.1 mmHg (-7%, -8%).
"""

import pytest

from popsim import simulate

PHYSIOLOGY_COLUMNS = {
    "lv_stroke_volume": "stroke_volume_ml",
    "cardiac_output": "cardiac_output_l_min",
    "lv_systolic_pressure": "lv_systolic_pressure_mmhg",
    "lv_diastolic_pressure": "lv_diastolic_pressure_mmhg",
    "lv_systolic_volume": "lv_end_systolic_volume_ml",
    "lv_diastolic_volume": "lv_end_diastolic_volume_ml",
    "rv_systolic_pressure": "rv_systolic_pressure_mmhg",
    "rv_diastolic_pressure": "rv_diastolic_pressure_mmhg",
    "rv_systolic_volume": "rv_end_systolic_volume_ml",
    "rv_diastolic_volume": "rv_end_diastolic_volume_ml",
    "systemic_arterial_systolic": "systemic_arterial_systolic_mmhg",
    "systemic_arterial_diastolic": "systemic_arterial_diastolic_mmhg",
    "pulmonary_arterial_systolic": "pulmonary_arterial_systolic_mmhg",
    "pulmonary_arterial_diastolic": "pulmonary_arterial_diastolic_mmhg",
}
MODELS = ("M1", "M2", "M3")
WITHIN = 0.10
# (row, model) -> (popsim's value within this range, why): named deviations beyond 10%
NAMED_DEVIATIONS = {
    ("rv_systolic_volume", "M1"): ((32.5, 34.0), "RV end-systolic volume gap of MODEL.md"),
    ("rv_systolic_volume", "M2"): ((32.5, 34.0), "RV end-systolic volume gap of MODEL.md"),
    ("rv_systolic_volume", "M3"): ((32.5, 34.0), "RV end-systolic volume gap of MODEL.md"),
    ("TI", "M1"): ((2.45, 2.65), "M1 tricuspid gradient: the model gives 2.56 (independent "
                   "implementation 2.56), the paper 2.2"),
}


@pytest.fixture(scope="module")
def case1():
    return {m: simulate(m, 1).summary for m in MODELS}


def _check(value, paper, key):
    if key in NAMED_DEVIATIONS:
        (lo, hi), why = NAMED_DEVIATIONS[key]
        assert lo <= value <= hi, f"{key}: {value} outside the named deviation ({why})"
    else:
        assert value == pytest.approx(paper, rel=WITHIN), key


@pytest.mark.parametrize("row", PHYSIOLOGY_COLUMNS)
def test_comparison_to_physio(case1, paper_tables, row):
    paper = paper_tables["case1_physiology"]["rows"][row]
    for i, model in enumerate(MODELS):
        _check(case1[model][PHYSIOLOGY_COLUMNS[row]], paper[i], (row, model))
        low, high = paper[3]
        assert low * 0.9 <= case1[model][PHYSIOLOGY_COLUMNS[row]] <= high * 1.1


@pytest.mark.parametrize("valve", ["AO", "PO", "MI", "TI"])
def test_peak_valve_gradients_case_1(case1, paper_tables, valve):
    paper = paper_tables["case1_peak_valve_gradients"]["rows"][valve]
    for i, model in enumerate(MODELS):
        _check(case1[model][f"{valve.lower()}_peak_gradient_mmhg"], paper[i], (valve, model))


def test_peak_aortic_gradient_by_case(paper_tables):
    for model in ("M2", "M3"):
        for case, paper in paper_tables["peak_aortic_gradient_by_case"][model].items():
            value = simulate(model, int(case)).summary["ao_peak_gradient_mmhg"]
            assert value == pytest.approx(paper, rel=WITHIN), (model, case)


def test_mean_aortic_gradient_at_area(paper_tables):
    quoted = paper_tables["mean_aortic_gradient_at_area"]
    for model in MODELS:
        for area, paper in quoted[model].items():
            value = simulate(model, area_cm2=float(area)).summary["ao_mean_gradient_mmhg"]
            assert value == pytest.approx(paper, rel=WITHIN), (model, area)


def test_m3_gives_the_largest_gradients_under_stenosis():
    # the paper's conclusion: M3 predicts higher stenotic gradients than M1 and M2
    for case in (3, 4, 5):
        peak = {m: simulate(m, case).summary["ao_peak_gradient_mmhg"] for m in MODELS}
        assert peak["M3"] > peak["M1"] > peak["M2"], case


def test_severe_jet_velocities_exceed_four_metres_per_second(paper_tables):
    threshold = paper_tables["jet_velocity"]["severe_and_very_severe_peak_m_s_above"]
    for case in (3, 4):
        assert simulate("M3", case).summary["ao_peak_velocity_m_s"] > threshold
