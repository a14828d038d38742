"""What a clinic measures, declared once: each observable's unit, meaning and how it is read
from a cohort table's columns (docs/columns.md)."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import pandas as pd

from popsim.errors import InputError
from popsim.model.parameters import PARAMETER_INDEX
from popsim.model.tables import SUMMARY_NAMES
from popsim.patient.echo import echo_measures


@dataclass(frozen=True)
class Observable:
    name: str
    unit: str
    meaning: str
    column: str              # the cohort table's column it is read from
    transform: str = "identity"  # identity, per_minute (60 / x), percent (100 x), milli (1000 x)
    # a range that every adult's measurement falls inside, in ``unit``: a value outside it is
    # a typo or a wrong unit, refused before any work
    plausible: tuple[float, float] = (-float("inf"), float("inf"))
    # False for what the model predicts from the valve (gradient, jet velocity) and for the
    # valve area (the grade sets it): calibrate definition fits a population's hearts,
    # vessels and bodies to the others and judges the model by these
    fits_definition: bool = True

    def values(self, table: pd.DataFrame) -> np.ndarray:
        x = table[self.column].to_numpy(dtype=float)
        if self.transform == "per_minute":
            return 60.0 / x
        if self.transform == "percent":
            return 100.0 * x
        if self.transform == "milli":
            return 1000.0 * x
        return x


OBSERVABLES: tuple[Observable, ...] = (
    Observable("heart_rate_bpm", "1/min", "heart rate, 60 / heart period", "heart_period",
               "per_minute", plausible=(20.0, 250.0)),
    Observable("systolic_pressure_mmhg", "mmHg", "systolic arterial pressure (the model's "
               "systemic arterial pressure P_SAT at its maximum; a cuff reads the brachial "
               "artery)", "systemic_arterial_systolic_mmhg",
               plausible=(40.0, 300.0)),
    Observable("diastolic_pressure_mmhg", "mmHg", "diastolic arterial pressure (P_SAT at its "
               "minimum)", "systemic_arterial_diastolic_mmhg",
               plausible=(10.0, 200.0)),
    Observable("stroke_volume_ml", "mL", "forward stroke volume, as Doppler measures it in the "
               "outflow tract", "ao_forward_volume_ml",
               plausible=(5.0, 250.0)),
    Observable("stroke_volume_index_ml_m2", "mL/m2", "forward stroke volume / body surface "
               "area", "stroke_volume_index_ml_m2",
               plausible=(3.0, 150.0)),
    Observable("cardiac_output_l_min", "L/min", "net stroke volume times heart rate",
               "cardiac_output_l_min",
               plausible=(0.5, 20.0)),
    Observable("lv_ejection_fraction_percent", "%", "LV ejection fraction, (EDV - ESV) / EDV",
               "lv_ejection_fraction", "percent", plausible=(5.0, 95.0)),
    Observable("ejection_time_ms", "ms", "LV ejection time, aortic valve opening to closure "
               "(as Doppler reads it in the outflow tract)", "ejection_time_s", "milli",
               plausible=(100.0, 600.0)),
    Observable("mean_gradient_mmhg", "mmHg", "Doppler mean transvalvular gradient, mean of "
               "4 v^2 over ejection", "doppler_mean_gradient_mmhg", fits_definition=False,
               plausible=(0.0, 200.0)),
    Observable("peak_velocity_m_s", "m/s", "peak aortic jet velocity (continuous-wave Doppler)",
               "ao_peak_velocity_m_s", fits_definition=False,
               plausible=(0.0, 10.0)),
    Observable("valve_area_cm2", "cm2", "aortic valve area (the model's opening A_base A_r, "
               "which it treats as the vena contracta: an effective area)", "ao_open_area_cm2",
               fits_definition=False, plausible=(0.1, 6.0)),
    Observable("bsa_m2", "m2", "body surface area (Mosteller)", "bsa_m2", plausible=(0.5, 3.5)),
    Observable("height_cm", "cm", "body height", "height_cm", plausible=(100.0, 230.0)),
    Observable("weight_kg", "kg", "body weight", "weight_kg", plausible=(25.0, 250.0)),
)
OBSERVABLE_INDEX = {o.name: o for o in OBSERVABLES}
# a measurement's or a target's sd at least this share of its value's magnitude: finer than
# any clinical instrument or population, and a likelihood that no chain could move in
MIN_RELATIVE_SD = 1e-3


def check_plausible(name: str, value: float, field: str) -> float:
    """``value`` of observable ``name`` inside its plausible range, or an InputError naming
    ``field``, the range and the unit."""
    known = OBSERVABLE_INDEX[name]
    low, high = known.plausible
    if not low <= value <= high:
        raise InputError(field, f"in [{low:g}, {high:g}] {known.unit} (a measurement of "
                         f"{known.meaning.split(' (')[0]}; outside it, a typo or another unit)",
                         value)
    return value


def observable(name: str, field: str = "observable") -> Observable:
    """The observable called ``name``, or an InputError listing them."""
    try:
        return OBSERVABLE_INDEX[name]
    except KeyError:
        raise InputError(field, "one of " + ", ".join(OBSERVABLE_INDEX), name) from None


def observed(table: pd.DataFrame, names) -> np.ndarray:
    """The observables ``names`` of every row of a cohort table, [row, observable]."""
    missing = [observable(n).column for n in names if observable(n).column not in table]
    if missing:
        raise InputError("results", f"a popsim cohort table (column {missing[0]} is missing)")
    return np.column_stack([observable(n).values(table) for n in names])


def model_frame(summaries: np.ndarray, params: np.ndarray, height_cm, weight_kg
                ) -> pd.DataFrame:
    """What the observables read of members run as a cohort: their beat summaries
    [member, summary], heart period and sinus diameter (from params[parameter, member]), body
    size, and the clinical columns an echo reads from them (popsim.patient.echo)."""
    frame = pd.DataFrame(summaries, columns=SUMMARY_NAMES)
    for name in ("heart_period", "d_sinus_ao"):
        frame[name] = params[PARAMETER_INDEX[name]]
    frame["height_cm"] = height_cm
    frame["weight_kg"] = weight_kg
    echo = echo_measures(frame)
    for name in echo.columns:
        frame[name] = echo[name].to_numpy()
    return frame
