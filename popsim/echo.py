"""Echo-style measures of a member, from its beat summary (added to every cohort row).

Thresholds: EACVI/ASE 2017 (Baumgartner et al., JASE 30:372), ACC/AHA 2020 and ESC/EACTS 2021,
as collected in docs/clinical_reference.md. Three levels: below the moderate threshold counts
as "mild" (mild or none: the guidelines' tables start at mild).
"""

from __future__ import annotations

import math

import numpy as np
import pandas as pd

GORLIN_CONSTANT = 44.3           # Gorlin: area = Q / (44.3 sqrt(MG)), Q mL/s, MG mmHg, cm^2
BERNOULLI_FACTOR = 4.0           # simplified Bernoulli: dP = 4 v^2, v m/s, dP mmHg
LEVELS = ("mild", "moderate", "severe")
# measure -> (moderate threshold, severe threshold, larger is worse)
THRESHOLDS = {
    "area": (1.5, 1.0, False),           # cm^2: moderate 1.0-1.5, severe < 1.0
    "mean_gradient": (20.0, 40.0, True),  # mmHg: moderate 20-40, severe >= 40
    "peak_velocity": (3.0, 4.0, True),    # m/s: moderate 3.0-4.0, severe >= 4.0
}
ECHO_COLUMNS = {
    "doppler_peak_gradient_mmhg": ("mmHg", "4 v_max^2 from ao_peak_velocity_m_s"),
    "ejection_time_s": ("s", "time with forward aortic flow (= ao_forward_time_s)"),
    "mean_systolic_flow_ml_s": ("mL/s", "stroke volume / ejection time (the Gorlin flow)"),
    "mean_forward_flow_ml_s": ("mL/s", "forward aortic volume / ejection time"),
    "peak_forward_flow_ml_s": ("mL/s", "maximum aortic flow (= ao_peak_flow_ml_s)"),
    "gorlin_area_cm2": ("cm2", "mean systolic flow / (44.3 sqrt(mean gradient))"),
    "energy_loss_coefficient_cm2": ("cm2", "EOA A_a / (A_a - EOA), EOA = ao_open_area_cm2, "
                                    "A_a the sinus cross-section pi d_sinus_ao^2 / 4"),
    "grade_by_area": ("", "mild (> 1.5 cm2), moderate (1.0-1.5) or severe (< 1.0) by "
                      "ao_open_area_cm2"),
    "grade_by_mean_gradient": ("", "mild (< 20 mmHg), moderate (20-40) or severe (>= 40)"),
    "grade_by_peak_velocity": ("", "mild (< 3 m/s), moderate (3-4) or severe (>= 4)"),
    "grades_disagree": ("", "the three grades are not all the same"),
}


def grade_of(values: np.ndarray, measure: str) -> np.ndarray:
    """Guideline level of each value (NaN: empty string)."""
    moderate, severe, larger_worse = THRESHOLDS[measure]
    values = np.asarray(values, dtype=float)
    if larger_worse:
        level = np.where(values >= severe, 2, np.where(values >= moderate, 1, 0))
    else:
        level = np.where(values < severe, 2, np.where(values <= moderate, 1, 0))
    out = np.array(LEVELS, dtype=object)[level]
    out[~np.isfinite(values)] = ""
    return out.astype(str)


def gorlin_area(mean_flow_ml_s, mean_gradient_mmhg):
    """Gorlin valve area [cm^2] from the mean systolic flow and the mean gradient."""
    return np.asarray(mean_flow_ml_s) / (GORLIN_CONSTANT * np.sqrt(mean_gradient_mmhg))


def energy_loss_coefficient(eoa_cm2, downstream_area_cm2):
    """ELCo = EOA A_a / (A_a - EOA) [cm^2] (Garcia et al., Circulation 2000)."""
    eoa = np.asarray(eoa_cm2, dtype=float)
    return eoa * downstream_area_cm2 / (downstream_area_cm2 - eoa)


def echo_measures(frame: pd.DataFrame) -> pd.DataFrame:
    """The echo columns of a table holding the summaries and d_sinus_ao."""
    et = frame["ao_forward_time_s"].to_numpy(float)
    with np.errstate(divide="ignore", invalid="ignore"):
        mean_systolic = frame["stroke_volume_ml"].to_numpy(float) / et
        mean_forward = frame["ao_forward_volume_ml"].to_numpy(float) / et
        gorlin = gorlin_area(mean_systolic, frame["ao_mean_gradient_mmhg"].to_numpy(float))
        sinus_area = math.pi * (0.1 * frame["d_sinus_ao"].to_numpy(float)) ** 2 / 4
        elco = energy_loss_coefficient(frame["ao_open_area_cm2"].to_numpy(float), sinus_area)
    out = pd.DataFrame({
        "doppler_peak_gradient_mmhg": BERNOULLI_FACTOR * frame["ao_peak_velocity_m_s"] ** 2,
        "ejection_time_s": et,
        "mean_systolic_flow_ml_s": mean_systolic,
        "mean_forward_flow_ml_s": mean_forward,
        "peak_forward_flow_ml_s": frame["ao_peak_flow_ml_s"].to_numpy(float),
        "gorlin_area_cm2": gorlin,
        "energy_loss_coefficient_cm2": elco,
        "grade_by_area": grade_of(frame["ao_open_area_cm2"], "area"),
        "grade_by_mean_gradient": grade_of(frame["ao_mean_gradient_mmhg"], "mean_gradient"),
        "grade_by_peak_velocity": grade_of(frame["ao_peak_velocity_m_s"], "peak_velocity"),
    }, index=frame.index)
    grades = out[["grade_by_area", "grade_by_mean_gradient", "grade_by_peak_velocity"]]
    out["grades_disagree"] = grades.nunique(axis=1).to_numpy() > 1
    return out
