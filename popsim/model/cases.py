"""The paper's stenosis cases and the relation between aortic opening area and stop angle.

Base layer: plain Python and numpy, no kernels."""

from __future__ import annotations

import math

import numpy as np

from popsim.errors import InputError
from popsim.model.parameters import PARAMETER_INDEX, PARAMETERS, check_vector, default_vector
from popsim.model.valve_models import VALVE_MODEL_TABLE, valve_model_code  # noqa: F401

# The kernels' code of each valve model, by name.
VALVE_MODELS = {model.name: code for code, model in enumerate(VALVE_MODEL_TABLE)}
# The aortic opening, which a cohort's grade, case or area sets (set_aortic_opening): a cohort
# refuses them as --set or as a definition's parameters rather than drop them.
OPENING_PARAMETERS = ("ar_max_ao", "theta_max_ao")

# Table cases of the paper: description, valve area [cm^2], Ar_max,AO (M1), theta_max,AO [deg].
CASES = {
    1: ("none", 4.81, 1.0, 74.9),
    2: ("moderate", 1.63, 0.333, 55.1),
    3: ("severe", 1.06, 0.222, 49.4),
    4: ("very severe", 0.64, 0.1333, 43.2),
    5: ("critical", 0.43, 0.0899, 38.8),
}


def check_case(case: int) -> int:
    if case not in CASES:
        raise InputError("case", "one of 1, 2, 3, 4, 5", case)
    return case


def area_ratio_of_angle(theta_deg: float, theta_reference_deg: float = 75.0) -> float:
    """A_r(theta) = (1 - cos theta)^2 / (1 - cos theta_ref)^2, eq. ar_theta [-]."""
    return ((1 - math.cos(math.radians(theta_deg)))
            / (1 - math.cos(math.radians(theta_reference_deg)))) ** 2


def angle_of_area_ratio(area_ratio: float, theta_reference_deg: float = 75.0) -> float:
    """The stop angle theta_max [deg] that opens a valve to area ratio A_r (inverse of
    eq. ar_theta)."""
    one_minus_cos = math.sqrt(area_ratio) * (1 - math.cos(math.radians(theta_reference_deg)))
    return math.degrees(math.acos(1 - one_minus_cos))


def base_area_cm2(d_base_mm: float) -> float:
    """A_base = pi d_base^2 / 4 [cm^2]."""
    return math.pi * (0.1 * d_base_mm) ** 2 / 4


def set_aortic_opening(vector: np.ndarray, area_cm2: float) -> None:
    """Make the aortic valve open to area_cm2 = A_base A_r: both opening parameters are set,
    ar_max_ao (read by a model without leaflets) and theta_max_ao (by one with leaflets)."""
    d_base = float(vector[PARAMETER_INDEX["d_base_ao"]])
    a_base = base_area_cm2(d_base)
    theta_ref = float(vector[PARAMETER_INDEX["theta_reference"]])
    theta_min = float(vector[PARAMETER_INDEX["theta_min_ao"]])
    a_closed = a_base * area_ratio_of_angle(theta_min, theta_ref)
    if not (a_closed < area_cm2 <= a_base * (1 + 1e-12)):
        raise InputError("area", f"in ({a_closed:.2g}, {a_base:.4g}] cm2 (above the area of "
                         f"the closed stop theta_min_ao = {theta_min:g} deg, at most A_base of "
                         f"a {d_base:g} mm valve)", area_cm2)
    ratio = min(area_cm2 / a_base, 1.0)
    vector[PARAMETER_INDEX["ar_max_ao"]] = ratio
    vector[PARAMETER_INDEX["theta_max_ao"]] = angle_of_area_ratio(ratio, theta_ref)


def patient_vector(case: int = 1, area_cm2: float | None = None,
                   parameter_set: str = "default",
                   overrides: dict[str, float] | None = None) -> np.ndarray:
    """Parameter vector of the paper's patient under stenosis case ``case`` (Table cases), or
    with the aortic valve opened to ``area_cm2`` instead; ``overrides`` set single parameters."""
    check_case(case)
    vector = default_vector(parameter_set)
    _, _, ar_max, theta_max = CASES[case]
    vector[PARAMETER_INDEX["ar_max_ao"]] = ar_max
    vector[PARAMETER_INDEX["theta_max_ao"]] = theta_max
    for name, value in (overrides or {}).items():
        if name not in PARAMETERS:
            raise InputError("set", "NAME=VALUE with NAME a parameter of "
                             "popsim.model.parameters.PARAMETER_TABLE", name)
        if name in OPENING_PARAMETERS:
            raise InputError("set", "a parameter other than " + " and ".join(
                OPENING_PARAMETERS) + ": the aortic opening comes from --case or --area", name)
        vector[PARAMETER_INDEX[name]] = float(value)
    if area_cm2 is not None:
        set_aortic_opening(vector, float(area_cm2))
    check_vector(vector)
    return vector
