"""Echo-style measures of a member, from its beat summary and body size (added to every cohort
row): indexed measures, Doppler gradients, guideline grades and flow-gradient classes.

Thresholds: EACVI/ASE 2017 (Baumgartner et al., JASE 30:372), ACC/AHA 2020 and ESC/EACTS 2021,
as collected in docs/clinical_reference.md. Three levels: below the moderate threshold counts
as "mild" (mild or none: the guidelines' tables start at mild). What each measure is in the
model and in the clinic: docs/clinical_measures.md.
"""

from __future__ import annotations

import numpy as np
import pandas as pd

from popsim.kernels.summary import BERNOULLI_FACTOR
from popsim.model.body import body_surface_area
from popsim.model.cases import base_area_cm2
from popsim.model.clinical import ECHO_COLUMNS, ECHO_GRADE_LEVELS, FLOW_GRADIENT_CLASSES

GORLIN_CONSTANT = 44.3           # Gorlin: area = Q / (44.3 sqrt(MG)), Q mL/s, MG mmHg, cm^2
LEVELS = ECHO_GRADE_LEVELS       # mild, moderate, severe (popsim.model.clinical)
# measure -> (moderate threshold, severe threshold, larger is worse)
THRESHOLDS = {
    "area": (1.5, 1.0, False),           # cm^2: moderate 1.0-1.5, severe < 1.0
    "mean_gradient": (20.0, 40.0, True),  # mmHg: moderate 20-40, severe >= 40
    "peak_velocity": (3.0, 4.0, True),    # m/s: moderate 3.0-4.0, severe >= 4.0
}
# Flow-gradient classes of severe aortic stenosis (ESC/EACTS 2021 section 5.1.1; ACC/AHA 2020
# Table 13, stages D1-D3), as docs/clinical_reference.md quotes them.
SEVERE_AREA_CM2 = 1.0          # severe by area: A <= 1.0 cm2 (both guidelines)
HIGH_MEAN_GRADIENT_MMHG = 40.0  # high gradient: MG >= 40 mmHg ...
HIGH_PEAK_VELOCITY_M_S = 4.0    # ... or v_max >= 4.0 m/s
REDUCED_EJECTION_FRACTION = 0.50  # LVEF < 50%: classical low-flow low-gradient
LOW_FLOW_SVI_ML_M2 = 35.0       # low flow: SVi <= 35 mL/m2 (ESC/EACTS 2021)
# FLOW_GRADIENT_CLASSES (popsim.model.clinical): high-gradient, classical, paradoxical and
# normal-flow low-gradient, in that order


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


def flow_gradient_class(area_cm2, mean_gradient_mmhg, peak_velocity_m_s, ejection_fraction,
                        stroke_volume_index_ml_m2) -> np.ndarray:
    """Flow-gradient class of each member (FLOW_GRADIENT_CLASSES; empty string for a valve not
    severe by area, or where a measure the class needs is NaN). The gradient and velocity are
    the Doppler readings, the flow the stroke volume index."""
    area, mg, vmax, ef, svi = (np.asarray(x, dtype=float) for x in (
        area_cm2, mean_gradient_mmhg, peak_velocity_m_s, ejection_fraction,
        stroke_volume_index_ml_m2))
    high = (mg >= HIGH_MEAN_GRADIENT_MMHG) | (vmax >= HIGH_PEAK_VELOCITY_M_S)
    low = (mg < HIGH_MEAN_GRADIENT_MMHG) & (vmax < HIGH_PEAK_VELOCITY_M_S)
    reduced = ef < REDUCED_EJECTION_FRACTION
    preserved = ef >= REDUCED_EJECTION_FRACTION
    out = np.full(area.shape, "", dtype=object)
    severe = area <= SEVERE_AREA_CM2
    out[severe & low & preserved & (svi > LOW_FLOW_SVI_ML_M2)] = FLOW_GRADIENT_CLASSES[3]
    out[severe & low & preserved & (svi <= LOW_FLOW_SVI_ML_M2)] = FLOW_GRADIENT_CLASSES[2]
    out[severe & low & reduced] = FLOW_GRADIENT_CLASSES[1]
    out[severe & high] = FLOW_GRADIENT_CLASSES[0]
    return out.astype(str)


def gorlin_area(mean_flow_ml_s, mean_gradient_mmhg):
    """Gorlin valve area [cm^2] from the mean systolic flow and the mean gradient."""
    return np.asarray(mean_flow_ml_s) / (GORLIN_CONSTANT * np.sqrt(mean_gradient_mmhg))


def energy_loss_coefficient(eoa_cm2, downstream_area_cm2):
    """ELCo = EOA A_a / (A_a - EOA) [cm^2] (Garcia et al., Circulation 2000)."""
    eoa = np.asarray(eoa_cm2, dtype=float)
    return eoa * downstream_area_cm2 / (downstream_area_cm2 - eoa)


def _column(frame: pd.DataFrame, name: str) -> np.ndarray:
    """A float column, NaN where the table has none (body size of a definition without it)."""
    if name not in frame:
        return np.full(len(frame), np.nan)
    return frame[name].to_numpy(float)


def echo_measures(frame: pd.DataFrame) -> pd.DataFrame:
    """The echo columns (ECHO_COLUMNS) of a table holding the summaries, d_sinus_ao and, where
    the cohort has body size, height_cm and weight_kg."""
    et = frame["ao_forward_time_s"].to_numpy(float)
    area = frame["ao_open_area_cm2"].to_numpy(float)
    edv = frame["lv_end_diastolic_volume_ml"].to_numpy(float)
    esv = frame["lv_end_systolic_volume_ml"].to_numpy(float)
    doppler_mg = frame["doppler_mean_gradient_mmhg"].to_numpy(float)
    doppler_v = frame["ao_peak_velocity_m_s"].to_numpy(float)
    bsa = body_surface_area(_column(frame, "height_cm"), _column(frame, "weight_kg"))
    with np.errstate(divide="ignore", invalid="ignore"):
        mean_systolic = frame["stroke_volume_ml"].to_numpy(float) / et
        mean_forward = frame["ao_forward_volume_ml"].to_numpy(float) / et
        gorlin = gorlin_area(mean_systolic, frame["ao_mean_gradient_mmhg"].to_numpy(float))
        sinus_area = base_area_cm2(frame["d_sinus_ao"].to_numpy(float))
        elco = energy_loss_coefficient(area, sinus_area)
        svi = frame["ao_forward_volume_ml"].to_numpy(float) / bsa
        ejection_fraction = (edv - esv) / edv
    out = pd.DataFrame({
        "bsa_m2": bsa,
        "stroke_volume_index_ml_m2": svi,
        "lv_ejection_fraction": ejection_fraction,
        "ao_open_area_index_cm2_m2": area / bsa,
        "doppler_peak_gradient_mmhg": BERNOULLI_FACTOR * doppler_v ** 2,
        "ejection_time_s": et,
        "mean_systolic_flow_ml_s": mean_systolic,
        "mean_forward_flow_ml_s": mean_forward,
        "peak_forward_flow_ml_s": frame["ao_peak_flow_ml_s"].to_numpy(float),
        "gorlin_area_cm2": gorlin,
        "energy_loss_coefficient_cm2": elco,
        "grade_by_area": grade_of(area, "area"),
        "grade_by_mean_gradient": grade_of(doppler_mg, "mean_gradient"),
        "grade_by_peak_velocity": grade_of(doppler_v, "peak_velocity"),
    }, index=frame.index)
    grades = out[["grade_by_area", "grade_by_mean_gradient", "grade_by_peak_velocity"]]
    out["grades_disagree"] = grades.nunique(axis=1).to_numpy() > 1
    out["flow_gradient_class"] = flow_gradient_class(area, doppler_mg, doppler_v,
                                                     ejection_fraction, svi)
    return out


def member_echo(summary: dict[str, float], d_sinus_ao_mm: float,
                body: dict[str, float] | None = None) -> dict:
    """The echo columns of one simulated member (its summary, sinus diameter and, for a cohort
    member, its body size), as a cohort row holds them."""
    row = dict(summary, d_sinus_ao=d_sinus_ao_mm, **(body or {}))
    frame = echo_measures(pd.DataFrame([row]))
    values = frame.iloc[0]
    return {name: getattr(values[name], "item", lambda v=values[name]: v)()
            for name in ECHO_COLUMNS}
